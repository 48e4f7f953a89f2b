//! Turn-risk check: quasi-static indicators at the pick and the re-ranking
//! by roll risk.

use grasp2jaw::synthetic::{min_z, stone_mesh};
use grasp2jaw::*;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

fn ground() -> Plane {
    Plane::new(Vector3::z(), Point3::origin()).unwrap()
}

struct Scene {
    obj: ObjectModel,
    pick: Isometry3<f64>,
    place: Isometry3<f64>,
}

/// A 0.9 m synthetic stone resting on the ground at the pick, yawed and
/// moved to the place.
fn scene() -> Scene {
    let (v, f) = stone_mesh(0.9, 5);
    let obj = ObjectModel::new(v.clone(), f, 0.04, 5).unwrap();
    let mk = |x: f64, yaw: f64| {
        let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
        let dz = -min_z(&v.iter().map(|p| r * p).collect::<Vec<_>>());
        Isometry3::from_parts(Translation3::new(x, 0.0, dz), r)
    };
    Scene {
        obj,
        pick: mk(0.0, 0.4),
        place: mk(5.0, -0.9),
    }
}

fn plan(s: &Scene, top: usize, max: f64) -> GraspPlan {
    let site = |t| SiteInputs {
        map: &[],
        models: &[],
        ground: Some(ground()),
        t_map_object: t,
    };
    let p = PlannerParams {
        num_samples: 200,
        turn_risk_top: top,
        turn_risk_max: max,
        compute_epsilon: false,
        epsilon_top: 0,
        cloud: CloudParams {
            voxel_size: 0.05,
            ..CloudParams::default()
        },
        ..PlannerParams::default()
    };
    plan_grasps(
        &Gripper::heap(),
        &p,
        &PlanRequest {
            object: &s.obj,
            pick: site(s.pick),
            place: site(s.place),
        },
    )
    .unwrap()
}

fn key(g: &RankedGrasp) -> [u64; 4] {
    let t = g.t_map_tcp_pick.translation.vector;
    [
        t.x.to_bits(),
        t.y.to_bits(),
        t.z.to_bits(),
        g.opening_angle.to_bits(),
    ]
}

#[test]
fn indicators_are_computed_at_the_pick() {
    let s = scene();
    let p = plan(&s, 0, 0.008);
    assert!(p.grasps.len() >= 20, "{} grasps", p.grasps.len());
    let t_pick_place = s.pick * s.place.inverse();
    let c_pick = t_pick_place * (s.place * s.obj.centroid());
    for g in &p.grasps {
        let c = g.contacts_place.map(|c| Contact {
            point: t_pick_place * c.point,
            normal: t_pick_place.rotation * c.normal,
        });
        let want = turn_indicators(
            &c,
            &g.t_map_tcp_pick,
            g.closing_shift,
            &c_pick,
            Some(&ground()),
        )
        .unwrap();
        let got = g.turn;
        for (a, b) in [
            (got.segment_angle, want.segment_angle),
            (got.axis_tilt, want.axis_tilt),
            (got.lift_arm, want.lift_arm),
            (got.push_roll_arm, want.push_roll_arm),
            (got.push_yaw_arm, want.push_yaw_arm),
            (got.shift, want.shift),
        ] {
            assert!((a - b).abs() < 1e-6, "{got:?} vs {want:?}");
        }
        assert!(got.roll_risk().is_finite() && got.roll_risk() >= 0.0);
    }
    // The check is off by default here: no rank was looked at.
    assert_eq!(p.stats.turn_risk_checked, 0);
    assert_eq!(p.stats.turn_risk_rejected, 0);
}

#[test]
fn turn_risk_check_reorders_as_documented() {
    let s = scene();
    let base = plan(&s, 0, 0.008);
    // A threshold that splits the best 20: the median of their risks.
    let mut r: Vec<f64> = base.grasps[..20]
        .iter()
        .map(|g| g.turn.roll_risk())
        .collect();
    r.sort_by(f64::total_cmp);
    let max = r[10];
    let on = plan(&s, 20, max);
    assert_eq!(on.grasps.len(), base.grasps.len());
    let n = on.stats.turn_risk_checked;
    assert!(n > 0 && n <= 20);
    assert!(on.stats.turn_risk_rejected > 0 && on.stats.turn_risk_rejected < n);
    // Expected order from the base plan.
    let (ok, mut bad): (Vec<&RankedGrasp>, Vec<&RankedGrasp>) = base.grasps[..n]
        .iter()
        .partition(|g| g.turn.roll_risk() <= max);
    assert_eq!(bad.len(), on.stats.turn_risk_rejected);
    bad.sort_by(|a, b| a.turn.roll_risk().total_cmp(&b.turn.roll_risk()));
    let want: Vec<[u64; 4]> = ok
        .into_iter()
        .chain(bad)
        .chain(base.grasps[n..].iter())
        .map(key)
        .collect();
    let got: Vec<[u64; 4]> = on.grasps.iter().map(key).collect();
    assert_eq!(got, want);
    assert!(on.grasps[0].turn.roll_risk() <= max);
    assert!(on.grasps.iter().enumerate().all(|(i, g)| g.rank == i));
}

#[test]
fn bad_turn_risk_parameter_is_an_error() {
    let p = PlannerParams {
        turn_risk_max: f64::NAN,
        ..PlannerParams::default()
    };
    assert!(p.validate().is_err());
    let p = PlannerParams {
        turn_risk_max: -1.0,
        ..PlannerParams::default()
    };
    assert!(p.validate().is_err());
}
