//! Turn check: rapier simulation of the coupled jaws closing at the pick.

use grasp2jaw::object::box_mesh;
use grasp2jaw::*;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

fn ground() -> Plane {
    Plane::new(Vector3::z(), Point3::origin()).unwrap()
}

/// A 0.5 × 0.9 × 0.4 m box resting on the ground and its planned grasps.
fn box_plan(turn_check_top: usize) -> (ObjectModel, Isometry3<f64>, GraspPlan) {
    let (v, f) = box_mesh(Vector3::new(0.25, 0.45, 0.2));
    let obj = ObjectModel::new(v, f, 0.03, 3).unwrap();
    let pose = Isometry3::translation(0.0, 0.0, 0.2);
    let site = SiteInputs {
        map: &[],
        models: &[],
        ground: Some(ground()),
        t_map_object: pose,
    };
    // Wedge check off: these tests take the plan's top grasp as the
    // closing simulation's test case (the one they were written for).
    let p = PlannerParams {
        num_samples: 150,
        turn_check_top,
        wedge_max_fraction: None,
        cloud: CloudParams {
            voxel_size: 0.05,
            ..CloudParams::default()
        },
        ..PlannerParams::default()
    };
    let plan = plan_grasps(
        &Gripper::heap(),
        &p,
        &PlanRequest {
            object: &obj,
            pick: site,
            place: site,
        },
    )
    .unwrap();
    assert!(plan.no_grasp.is_none());
    (obj, pose, plan)
}

fn sim(
    obj: &ObjectModel,
    pose: &Isometry3<f64>,
    t_map_tcp: &Isometry3<f64>,
    theta: f64,
) -> Result<ClosingSimResult> {
    let verts: Vec<Point3<f64>> = obj.vertices().iter().map(|v| pose * v).collect();
    simulate_closing(
        &Gripper::heap(),
        &ClosingSimParams::default(),
        &verts,
        &(pose * obj.centroid()),
        2700.0 * obj.volume(),
        0.6,
        &ground(),
        t_map_tcp,
        theta,
    )
}

#[test]
fn squeezing_a_box_square_does_not_turn_it_but_a_skewed_squeeze_does() {
    let (obj, pose, plan) = box_plan(0);
    // The best planned grasp squeezes two parallel faces: the box is
    // gripped and barely turns.
    let best = &plan.grasps[0];
    let r = sim(&obj, &pose, &best.t_map_tcp_pick, best.opening_angle).unwrap();
    assert!(r.checked && r.stalled && !r.closed_through, "{r:?}");
    assert!(
        r.turn < 5f64.to_radians(),
        "turn {:.2} deg",
        r.turn.to_degrees()
    );
    assert!(r.settle_turn < 1f64.to_radians(), "{r:?}");
    // A flat box needs no raised footprint beyond the first step.
    assert!(r.support_height <= 0.005 + 1e-12, "{r:?}");
    // The same grasp yawed by 40° about the vertical through the box centre
    // (the jaws meet the faces at an angle beyond the 26.6° friction angle
    // of μ = 0.5): the squeeze turns the box towards the jaws (≈ 14° here;
    // at 25°, inside the cone, it turned < 3°).
    let yaw = Translation3::new(0.0, 0.0, 0.2)
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 40f64.to_radians())
        * Translation3::new(0.0, 0.0, -0.2);
    let skew = Isometry3::from_parts(yaw.translation, yaw.rotation) * best.t_map_tcp_pick;
    let r2 = sim(&obj, &pose, &skew, best.opening_angle).unwrap();
    assert!(r2.checked && !r2.closed_through, "{r2:?}");
    assert!(
        r2.turn > 10f64.to_radians(),
        "turn {:.2} deg",
        r2.turn.to_degrees()
    );
}

#[test]
fn turn_check_in_the_planner() {
    let (_, _, base) = box_plan(0);
    let (_, _, plan) = box_plan(6);
    assert_eq!(base.stats.turn_checked, 0);
    assert!(base.grasps.iter().all(|g| !g.closing_sim.checked));
    assert!(plan.stats.turn_checked >= 1 && plan.stats.turn_checked <= 6);
    assert_eq!(plan.grasps.len(), base.grasps.len());
    // The top grasp was simulated and passed; the rejected ones follow the
    // passing ones, least turn first, then the unchecked rest.
    let top = &plan.grasps[0];
    assert!(
        top.closing_sim.checked && top.closing_sim.accepted,
        "{:?}",
        top.closing_sim
    );
    assert!(top.closing_sim.turn <= 10f64.to_radians());
    let n = plan.stats.turn_checked;
    let n_ok = n - plan.stats.turn_rejected;
    assert!(plan.grasps[..n_ok].iter().all(|g| g.closing_sim.accepted));
    let turns: Vec<f64> = plan.grasps[n_ok..n]
        .iter()
        .map(|g| g.closing_sim.turn)
        .collect();
    assert!(
        turns.windows(2).all(|w| w[0] <= w[1] || w[1].is_nan()),
        "{turns:?}"
    );
    assert!(plan.grasps[n..].iter().all(|g| !g.closing_sim.checked));
    // Same grasp set.
    let mut a: Vec<_> = base
        .grasps
        .iter()
        .map(|g| g.t_map_tcp_place.translation.vector.x)
        .collect();
    let mut b: Vec<_> = plan
        .grasps
        .iter()
        .map(|g| g.t_map_tcp_place.translation.vector.x)
        .collect();
    a.sort_by(f64::total_cmp);
    b.sort_by(f64::total_cmp);
    assert_eq!(a, b);
}

#[test]
fn closing_simulation_rejects_bad_input() {
    let (obj, pose, plan) = box_plan(0);
    let best = &plan.grasps[0];
    let t = best.t_map_tcp_pick;
    let th = best.opening_angle;
    let verts: Vec<Point3<f64>> = obj.vertices().iter().map(|v| pose * v).collect();
    let c = pose * obj.centroid();
    let g = Gripper::heap();
    let p = ClosingSimParams::default();
    let run = |g: &Gripper, p: &ClosingSimParams, v: &[Point3<f64>], m: f64| {
        simulate_closing(g, p, v, &c, m, 0.6, &ground(), &t, th)
    };
    assert!(run(&g, &p, &verts, f64::NAN).is_err());
    assert!(run(&g, &p, &verts, -1.0).is_err());
    assert!(run(&g, &p, &verts[..3], 100.0).is_err());
    let mut bad = verts.clone();
    bad[0].x = f64::NAN;
    assert!(matches!(
        run(&g, &p, &bad, 100.0),
        Err(GraspError::InvalidMesh(_))
    ));
    // Collinear vertices have no 3-D hull.
    let line: Vec<Point3<f64>> = (0..6)
        .map(|i| Point3::new(i as f64 * 0.1, 0.0, 0.1))
        .collect();
    assert!(run(&g, &p, &line, 100.0).is_err());
    let mut gp = g.params().clone();
    gp.max_closing_torque = 0.0;
    let g0 = Gripper::new(gp).unwrap();
    assert!(run(&g0, &p, &verts, 100.0).is_err());
    for bad in [
        ClosingSimParams {
            dt: 0.0,
            ..p.clone()
        },
        ClosingSimParams {
            solver_iterations: 0,
            ..p.clone()
        },
        ClosingSimParams {
            support_max_fraction: 1.0,
            ..p.clone()
        },
        ClosingSimParams {
            close_speed: f64::NAN,
            ..p.clone()
        },
    ] {
        assert!(run(&g, &bad, &verts, 100.0).is_err());
    }
    let nan_pose = Isometry3::translation(f64::NAN, 0.0, 0.0);
    assert!(simulate_closing(&g, &p, &verts, &c, 100.0, 0.6, &ground(), &nan_pose, th).is_err());
    let bad_params = PlannerParams {
        turn_max: -1.0,
        ..PlannerParams::default()
    };
    assert!(bad_params.validate().is_err());
}
