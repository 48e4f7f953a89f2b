//! The tilt of the stone's vertical (session 21): the analytic cases of
//! `vertical_tilt` and the planner's tilt cap and cost.

use drystone_planner::mesh::StoneMesh;
use drystone_planner::wall::{
    AsBuilt, CandidateOutcome, DefaultPorts, ElevationMap, WallConfig, WallPlanStatus, WallStone,
    WallTarget, plan_next_stone, vertical_tilt,
};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

#[test]
fn yaw_does_not_tilt_and_a_quarter_roll_tilts_by_a_right_angle() {
    let id = UnitQuaternion::identity();
    let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.3);
    let roll = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), FRAC_PI_2);
    assert!(vertical_tilt(&id, &yaw).abs() < 1e-9);
    assert!((vertical_tilt(&id, &roll) - FRAC_PI_2).abs() < 1e-9);
    // upside down
    let flip = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), PI);
    assert!((vertical_tilt(&id, &flip) - PI).abs() < 1e-9);
    // relative to the current orientation: a yaw after a roll adds nothing, and a
    // stone already rolled that is planned rolled is not tilted
    assert!((vertical_tilt(&id, &(yaw * roll)) - FRAC_PI_2).abs() < 1e-9);
    assert!(vertical_tilt(&roll, &(yaw * roll)).abs() < 1e-9);
    // a roll by 45° about any horizontal axis after a current orientation
    let c = UnitQuaternion::from_euler_angles(0.3, -0.7, 2.0);
    let ax = Vector3::new(0.6, 0.8, 0.0);
    let r = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(ax), FRAC_PI_4);
    assert!((vertical_tilt(&c, &(r * c)) - FRAC_PI_4).abs() < 1e-9);
}

fn plan_box(cfg: &WallConfig) -> drystone_planner::wall::WallPlan {
    let target = WallTarget::double_faced(2.0, 1.0, 0.8, 0.6, Isometry3::identity()).unwrap();
    let ab = AsBuilt {
        terrain: ElevationMap::flat(-1.0, -2.0, 3.0, 2.0, 0.1, 0.0).unwrap(),
        placed: vec![],
    };
    // a box 0.5 × 0.4 × 0.3 m standing on its 0.3 × 0.4 end: its stock vertical is its
    // long axis, so the planner's flat poses tilt it by a right angle
    let mut s = WallStone::new(
        "box",
        &StoneMesh::cuboid(Vector3::new(0.5, 0.4, 0.3)),
        2700.0,
    )
    .unwrap();
    s.current_orientation = Some(UnitQuaternion::from_axis_angle(
        &Vector3::y_axis(),
        FRAC_PI_2,
    ));
    let cfg = WallConfig {
        max_physics_candidates: 2,
        prescreen_candidates: 4,
        ..*cfg
    };
    plan_next_stone(&target, &ab, &[s], &cfg, &mut DefaultPorts).unwrap()
}

#[test]
fn the_cap_drops_tilted_poses_before_physics_and_counts_them() {
    let free = plan_box(&WallConfig::default());
    assert_eq!(free.status, WallPlanStatus::Planned, "{}", free.reason);
    assert_eq!(free.stats.tilted, 0);
    let tilts: Vec<f64> = free.candidates.iter().map(|c| c.terms.tilt_rad).collect();
    // the box has poses at 0 and at a right angle (on its end and on its sides)
    assert!(tilts.iter().any(|&t| t > 1.0), "{tilts:?}");
    assert!(tilts.iter().any(|&t| t < 0.2), "{tilts:?}");
    let cap = 45f64.to_radians();
    let capped = plan_box(&WallConfig {
        max_tilt: cap,
        ..WallConfig::default()
    });
    assert!(capped.stats.tilted > 0);
    let n_tilted = capped
        .candidates
        .iter()
        .filter(|c| matches!(c.outcome, CandidateOutcome::Tilted(_)))
        .count();
    for c in &capped.candidates {
        match c.outcome {
            CandidateOutcome::Tilted(t) => assert!(t > cap && t == c.terms.tilt_rad),
            _ => assert!(
                c.terms.tilt_rad <= cap,
                "{:?} {}",
                c.outcome,
                c.terms.tilt_rad
            ),
        }
    }
    assert!(n_tilted > 0 && n_tilted <= capped.stats.tilted);
    if capped.status == WallPlanStatus::Planned {
        let q = capped.t_world_stone.rotation;
        let c = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), FRAC_PI_2);
        // the settled pose may turn a little in physics (max_settle_rotation 5°)
        assert!(vertical_tilt(&c, &q) < cap + 0.1);
    }
}

#[test]
fn the_tilt_cost_enters_the_total() {
    let w = 2.0;
    let p0 = plan_box(&WallConfig::default());
    let p1 = plan_box(&WallConfig {
        w_tilt: w,
        ..WallConfig::default()
    });
    // the candidates that reached the cost (those dropped by a geometric test carry no
    // total), matched by their fitted pose
    let mut compared = 0;
    for (a, b) in p0.candidates.iter().zip(&p1.candidates) {
        if a.t_world_stone == b.t_world_stone
            && a.terms.tilt_rad == b.terms.tilt_rad
            && a.terms.total > 0.0
        {
            compared += 1;
            let d = b.terms.total - a.terms.total;
            assert!(
                (d - w * a.terms.tilt_rad).abs() < 1e-9,
                "{d} vs {}",
                a.terms.tilt_rad
            );
        }
    }
    assert!(compared > 0);
    assert!(
        p0.candidates
            .iter()
            .any(|c| c.terms.tilt_rad > 1.0 && c.terms.total > 0.0)
    );
}
