//! End to end on an analytic box: plan a 90° reorientation and execute it in rapier.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use reorient::*;

#[test]
fn box_flip_plans_and_executes_within_ten_degrees() {
    let (v, t) = synthetic::cuboid(Vector3::new(0.5, 0.35, 0.3));
    let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
    let t0 = Isometry3::new(Vector3::new(5.0, 1.0, 0.3), Vector3::z() * 0.3);
    // desired grasp approaches along object -x: must rest on its -x face
    let rot = UnitQuaternion::rotation_between(&Vector3::z(), &-Vector3::x()).unwrap();
    let desired = Grasp {
        t_object_tcp: Isometry3::from_parts(Translation3::new(0.9, 0.0, 0.0), rot),
        opening: 0.3,
    };
    let g = GripperGeometry::heap_like();
    let check = |o: &ObjectModel, tw: &Isometry3<f64>, gr: &Grasp| {
        let ground = Plane::horizontal(0.0).transformed(&tw.inverse());
        let (clear, obj) = gripper_clearance(&g, gr.opening, &gr.t_object_tcp, o, &[ground]);
        if clear > 0.01 && obj.is_some() {
            Verdict::Feasible
        } else {
            Verdict::Collides
        }
    };
    let reach = |_: &Isometry3<f64>, _: f64| true;
    let cfg = ReorientConfig::default();
    let plan = plan_reorientation(&m, &t0, 0.0, &desired, &g, &check, &reach, &cfg).unwrap();
    assert!(plan.is_feasible(), "{:?}", plan.failure);
    let rg = plan.regrasp.unwrap();
    let seq = plan.sequence.unwrap();
    assert!(
        (rg.flip_angle - std::f64::consts::FRAC_PI_2).abs() < 0.05,
        "{}",
        rg.flip_angle
    );
    // planned final pose: desired approach vertical from the top
    let a = seq.t_world_final.rotation * desired.approach().into_inner();
    assert!(a.z < -0.99, "{a:?}");
    let ex = simulate_flip(
        &m,
        &seq,
        &rg.grasp.t_object_tcp,
        rg.grasp.opening,
        &g,
        0.0,
        &ExecuteConfig::default(),
    )
    .unwrap();
    assert!(ex.settled);
    assert!(
        ex.orientation_error < 10f64.to_radians(),
        "error {} deg",
        ex.orientation_error.to_degrees()
    );
    assert_eq!(check(&m, &ex.t_world_object, &desired), Verdict::Feasible);
}

#[test]
fn bad_inputs_are_errors() {
    let (v, t) = synthetic::cuboid(Vector3::new(0.5, 0.35, 0.3));
    assert!(ObjectModel::new(v.clone(), t.clone(), 0.0, CollisionApprox::ConvexHull).is_err());
    assert!(ObjectModel::new(vec![], vec![], 2700.0, CollisionApprox::ConvexHull).is_err());
    let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
    let g = GripperGeometry::heap_like();
    let nan = Isometry3::translation(f64::NAN, 0.0, 0.0);
    let desired = Grasp {
        t_object_tcp: Isometry3::translation(0.0, 0.0, -1.0),
        opening: 0.3,
    };
    let ok = |_: &ObjectModel, _: &Isometry3<f64>, _: &Grasp| Verdict::Feasible;
    let reach = |_: &Isometry3<f64>, _: f64| true;
    let cfg = ReorientConfig::default();
    assert!(matches!(
        plan_reorientation(&m, &nan, 0.0, &desired, &g, &ok, &reach, &cfg),
        Err(ReorientError::NonFinite(_))
    ));
    let mut bad = cfg;
    bad.intermediate.settle.dt = -1.0;
    let t0 = Isometry3::translation(0.0, 0.0, 0.3);
    assert!(matches!(
        plan_reorientation(&m, &t0, 0.0, &desired, &g, &ok, &reach, &bad),
        Err(ReorientError::BadConfig { .. })
    ));
    let mut gb = g.clone();
    gb.palm.truncate(2);
    assert!(matches!(
        plan_reorientation(&m, &t0, 0.0, &desired, &gb, &ok, &reach, &cfg),
        Err(ReorientError::BadGripper(_))
    ));
    let far = Grasp {
        t_object_tcp: Isometry3::translation(3.0, 3.0, -1.0),
        opening: 0.3,
    };
    assert!(matches!(
        plan_reorientation(&m, &t0, 0.0, &far, &g, &ok, &reach, &cfg),
        Err(ReorientError::GraspNotOnObject(_))
    ));
    let ground = Ground::Mesh {
        vertices: vec![],
        triangles: vec![],
    };
    assert!(matches!(
        settle(&m, &ground, &t0, &SettleConfig::default()),
        Err(ReorientError::BadGround(_))
    ));
}
