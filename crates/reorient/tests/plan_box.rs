//! End to end on an analytic box: plan a 90° reorientation and execute it in rapier.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use reorient::*;

mod common;
use common::{ground_check, half_turn_box};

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
    let check = ground_check(&g);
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
        t_object_tcp: Isometry3::translation(0.0, 0.0, -1.1),
        opening: 0.5,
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

#[test]
fn ranked_desired_grasps_use_the_first_feasible_one() {
    let (v, t) = synthetic::cuboid(Vector3::new(0.5, 0.35, 0.3));
    let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
    let t0 = Isometry3::new(Vector3::new(5.0, 1.0, 0.3), Vector3::zeros());
    let g = GripperGeometry::heap_like();
    // TCP 0.4 m (x) / 0.8 m (z) outside the face, jaw tips within the object's extent
    let along = |a: Vector3<f64>, d: f64, opening: f64| Grasp {
        t_object_tcp: Isometry3::from_parts(
            Translation3::from(-a * d),
            UnitQuaternion::rotation_between(&Vector3::z(), &a).unwrap(),
        ),
        opening,
    };
    // best-ranked: approach along object -x; second: along object +z (box upside down)
    let ranked = [
        along(-Vector3::x(), 0.9, 0.3),
        along(Vector3::z(), 1.1, 0.5),
    ];
    // a port that rejects every grasp approaching along object x
    let inner = ground_check(&g);
    let check = move |o: &ObjectModel, tw: &Isometry3<f64>, gr: &Grasp| {
        if gr.approach().x.abs() > 0.5 {
            Verdict::Collides
        } else {
            inner(o, tw, gr)
        }
    };
    let reach = |_: &Isometry3<f64>, _: f64| true;
    let cfg = ReorientConfig::default();
    let plan = plan_reorientation_ranked(&m, &t0, 0.0, &ranked, &g, &check, &reach, &cfg).unwrap();
    assert!(plan.is_feasible(), "{:?}", plan.failure);
    assert_eq!(plan.desired_index, Some(1));
    // the planned intermediate pose has the second grasp approaching from the top
    let seq = plan.sequence.unwrap();
    let a = seq.t_world_final.rotation * ranked[1].approach().into_inner();
    assert!(a.z < -0.95, "{a:?}");
    // an empty list is bad input
    assert!(plan_reorientation_ranked(&m, &t0, 0.0, &[], &g, &check, &reach, &cfg).is_err());
}

#[test]
fn two_flip_fallback_when_the_direct_flip_is_unreachable() {
    let (m, t0, g, desired) = half_turn_box();
    let check = ground_check(&g);
    // a reach port that refuses jaw-plane normals (TCP y) pointing more than ~53° below the
    // horizontal: a direct 180° flip ends with it straight down, a 90° flip at 45°
    let reach = |t: &Isometry3<f64>, _: f64| (t.rotation * Vector3::y()).z > -0.8;
    let mut cfg = ReorientConfig {
        two_flip_via_poses: 0,
        ..Default::default()
    };
    let direct = plan_reorientation(&m, &t0, 0.0, &desired, &g, &check, &reach, &cfg).unwrap();
    assert!(!direct.is_feasible());
    assert!(
        matches!(direct.failure, Some(PlanFailure::FlipUnreachable(_))),
        "{:?}",
        direct.failure
    );
    cfg.two_flip_via_poses = 12;
    let plan = plan_reorientation(&m, &t0, 0.0, &desired, &g, &check, &reach, &cfg).unwrap();
    assert!(plan.is_feasible(), "{:?}", plan.failure);
    assert_eq!(plan.flips.len(), 2);
    // each flip is about 90°, the chain ends upside down with the desired grasp on top
    for f in &plan.flips {
        assert!((f.regrasp.flip_angle - std::f64::consts::FRAC_PI_2).abs() < 0.1);
        assert!(f.sequence.first_unreachable.is_none());
    }
    let end = plan.flips[1].sequence.t_world_final;
    assert!((end.rotation * desired.approach().into_inner()).z < -0.99);
    assert_eq!(check(&m, &end, &desired), Verdict::Feasible);
    // the second flip starts where the first one ends (same face up)
    let up1 = plan.flips[0].sequence.t_world_final.rotation.inverse() * Vector3::z();
    let up2 = plan.flips[1].sequence.t_world_zone.rotation.inverse() * Vector3::z();
    assert!(up1.dot(&up2) > 0.999);
    // and executing both flips in rapier lands each within 10°
    for f in &plan.flips {
        let ex = simulate_flip(
            &m,
            &f.sequence,
            &f.regrasp.grasp.t_object_tcp,
            f.regrasp.grasp.opening,
            &g,
            0.0,
            &ExecuteConfig::default(),
        )
        .unwrap();
        assert!(ex.orientation_error < 10f64.to_radians(), "{ex:?}");
    }
}

/// The same 90° flip into the default flipping bed (a V-groove beside the pad): the box
/// settles on both flanks, the desired grasp (checked against the bed) is feasible there,
/// the reorientation grasp clears the bed at the release, and the executed flip lands
/// within 10° of the plan.
#[test]
fn box_flip_into_the_bed_plans_and_executes() {
    let (v, t) = synthetic::cuboid(Vector3::new(0.5, 0.35, 0.3));
    let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
    let t0 = Isometry3::new(Vector3::new(5.0, 1.0, 0.3), Vector3::z() * 0.3);
    let rot = UnitQuaternion::rotation_between(&Vector3::z(), &-Vector3::x()).unwrap();
    let desired = Grasp {
        t_object_tcp: Isometry3::from_parts(Translation3::new(0.9, 0.0, 0.0), rot),
        opening: 0.3,
    };
    let g = GripperGeometry::heap_like();
    let mut cfg = ReorientConfig::default();
    cfg.flip.bed = Some(FlipBed::default());
    let site = cfg
        .flip
        .bed
        .unwrap()
        .solid_world(&cfg.flip.t_world_base, cfg.flip.ground_height);
    let site2 = site.clone();
    let check = move |o: &ObjectModel, tw: &Isometry3<f64>, gr: &Grasp| {
        let solid = site2.transformed(&tw.inverse());
        let (clear, obj) = gripper_ground_clearance(&g, gr.opening, &gr.t_object_tcp, o, &solid);
        if clear > 0.01 && obj.is_some() {
            Verdict::Feasible
        } else {
            Verdict::Collides
        }
    };
    let reach = |_: &Isometry3<f64>, _: f64| true;
    let g = GripperGeometry::heap_like();
    let plan = plan_reorientation(&m, &t0, 0.0, &desired, &g, &check, &reach, &cfg).unwrap();
    assert!(plan.is_feasible(), "{:?}", plan.failure);
    let t1 = plan.intermediate.t_world_object.unwrap();
    // settled in the trench: below the site ground, supported by the bed
    let sup = support_on_ground(&m, &t1, &site, 0.01).unwrap();
    assert!(sup.is_supported(0.01), "{sup:?}");
    assert!(m.lowest_height(&t1) < 0.0);
    let rg = plan.regrasp.unwrap();
    let seq = plan.sequence.unwrap();
    // the reorientation grasp clears the bed at the planned release pose
    let release = seq
        .steps
        .iter()
        .find(|s| s.kind == StepKind::Place)
        .unwrap();
    let solid = site.transformed(&release.t_world_object.inverse());
    let (c, _) = gripper_ground_clearance(&g, rg.grasp.opening, &rg.grasp.t_object_tcp, &m, &solid);
    assert!(c > 0.0, "release clearance {c}");
    let ex = simulate_flip_on(
        &m,
        &seq,
        &rg.grasp.t_object_tcp,
        rg.grasp.opening,
        &g,
        &Ground::Solid(site.clone()),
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

/// The grasp-generator port: the desired grasp (from object +x, jaws reaching 4 cm below
/// the box) collides with the ground wherever the box settles, and the port's 30° tilt limit
/// rejects it at every other pose; the generator (standing in for the placement grasp
/// planner) offers a grasp from object +y that is feasible once +y points up. With the
/// generator the plan succeeds and records the regenerated grasp, which is feasible at the
/// planned final pose and after executing the flip in rapier; without it the plan fails.
#[test]
fn grasp_generator_rescues_a_desired_grasp_that_fails_after_settling() {
    let (v, t) = synthetic::cuboid(Vector3::new(0.5, 0.35, 0.3));
    let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
    let t0 = Isometry3::new(Vector3::new(5.0, 1.0, 0.3), Vector3::z() * 0.3);
    let g = GripperGeometry::heap_like();
    let along = |a: Vector3<f64>, d: f64, opening: f64| Grasp {
        t_object_tcp: Isometry3::from_parts(
            Translation3::from(-a * d),
            UnitQuaternion::rotation_between(&Vector3::z(), &a).unwrap(),
        ),
        opening,
    };
    let desired = along(-Vector3::x(), 0.7, 0.3);
    let regenerated = along(-Vector3::y(), 1.0, 0.5);
    let ground = ground_check(&g);
    // the port: ground clearance, and the approach within 30° of straight down
    let check = move |o: &ObjectModel, tw: &Isometry3<f64>, gr: &Grasp| {
        let a = tw.rotation * gr.approach().into_inner();
        if -a.z < 30f64.to_radians().cos() {
            Verdict::Unreachable
        } else {
            ground(o, tw, gr)
        }
    };
    // the fixture does what it claims: at the resting pose with the desired approach
    // vertical the desired grasp hits the ground; the regenerated one is clear with +y up
    let rest_with_up = |up: Vector3<f64>| {
        let r = UnitQuaternion::rotation_between(&up, &Vector3::z()).unwrap();
        let ri = Isometry3::from_parts(Translation3::identity(), r);
        Isometry3::from_parts(Translation3::new(0.0, 4.0, -m.lowest_height(&ri)), r)
    };
    assert_eq!(
        check(&m, &rest_with_up(Vector3::x()), &desired),
        Verdict::Collides
    );
    assert_eq!(
        check(&m, &rest_with_up(Vector3::y()), &regenerated),
        Verdict::Feasible
    );
    // the generator: its grasps at the placement pose, filtered by the pick check
    let generator = |o: &ObjectModel, tw: &Isometry3<f64>| -> Vec<Grasp> {
        [regenerated]
            .into_iter()
            .filter(|gr| check(o, tw, gr) == Verdict::Feasible)
            .collect()
    };
    let reach = |_: &Isometry3<f64>, _: f64| true;
    let cfg = ReorientConfig::default();
    let without = plan_reorientation(&m, &t0, 0.0, &desired, &g, &check, &reach, &cfg).unwrap();
    assert!(!without.is_feasible());
    assert!(
        matches!(without.failure, Some(PlanFailure::NoIntermediatePose(_))),
        "{:?}",
        without.failure
    );
    assert_eq!(without.after_flip, None);
    let plan = plan_reorientation_generating(
        &m,
        &t0,
        0.0,
        &[desired],
        &g,
        &check,
        &generator,
        &reach,
        &cfg,
    )
    .unwrap();
    assert!(plan.is_feasible(), "{:?}", plan.failure);
    let used = plan.after_flip.unwrap();
    assert_eq!(used.source, GraspSource::Regenerated);
    assert_eq!(used.grasp, regenerated);
    assert_eq!(plan.desired_index, None);
    assert_eq!(plan.intermediate.grasp_index, None);
    assert_eq!(plan.intermediate.regenerated, Some(regenerated));
    let k = plan.intermediate.chosen.unwrap();
    assert_eq!(plan.intermediate.attempts[k].regenerated, Some(regenerated));
    let seq = plan.sequence.clone().unwrap();
    assert_eq!(
        check(&m, &seq.t_world_final, &regenerated),
        Verdict::Feasible
    );
    assert_ne!(check(&m, &seq.t_world_final, &desired), Verdict::Feasible);
    // execute the flip: the regenerated grasp is feasible where the box lands
    let rg = plan.regrasp.unwrap();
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
    assert!(ex.orientation_error < 10f64.to_radians());
    assert_eq!(
        check(&m, &ex.t_world_object, &regenerated),
        Verdict::Feasible
    );
}

/// With a generator but a desired grasp that is feasible, the plan is the one without the
/// generator (same poses, same grasps), and it records the desired grasp.
#[test]
fn grasp_generator_does_not_change_a_plan_the_desired_grasp_already_makes() {
    let (v, t) = synthetic::cuboid(Vector3::new(0.5, 0.35, 0.3));
    let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
    let t0 = Isometry3::new(Vector3::new(5.0, 1.0, 0.3), Vector3::z() * 0.3);
    let g = GripperGeometry::heap_like();
    let rot = UnitQuaternion::rotation_between(&Vector3::z(), &-Vector3::x()).unwrap();
    let desired = Grasp {
        t_object_tcp: Isometry3::from_parts(Translation3::new(0.9, 0.0, 0.0), rot),
        opening: 0.3,
    };
    let other = Grasp {
        t_object_tcp: Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 1.1),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        ),
        opening: 0.5,
    };
    let check = ground_check(&g);
    let generator = |_: &ObjectModel, _: &Isometry3<f64>| vec![other];
    let reach = |_: &Isometry3<f64>, _: f64| true;
    let cfg = ReorientConfig::default();
    let a = plan_reorientation(&m, &t0, 0.0, &desired, &g, &check, &reach, &cfg).unwrap();
    let b = plan_reorientation_generating(
        &m,
        &t0,
        0.0,
        &[desired],
        &g,
        &check,
        &generator,
        &reach,
        &cfg,
    )
    .unwrap();
    assert!(a.is_feasible(), "{:?}", a.failure);
    let same = ReorientPlan {
        seconds: a.seconds,
        ..b.clone()
    };
    assert_eq!(a, same);
    assert_eq!(
        b.after_flip.map(|u| u.source),
        Some(GraspSource::Desired(0))
    );
    assert_eq!(b.desired_index, Some(0));
}

/// (session 10) A box resting on its −z face with a desired top grasp (approach −z in the
/// object frame): the first intermediate pose needs no flip. By default the plan ends
/// `NoFlipNeeded`; with `force_flip` a flip is planned anyway (every pose with the same
/// face up needs none, so it goes through a via pose: two flips, each a real rotation).
#[test]
fn force_flip_plans_a_flip_when_none_is_needed() {
    let (v, t) = synthetic::cuboid(Vector3::new(0.5, 0.35, 0.3));
    let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
    let t0 = Isometry3::new(Vector3::new(5.0, 1.0, 0.3), Vector3::z() * 0.3);
    // approach −z, jaws closing along the box's 0.7 m side (object y)
    let rot = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_basis_unchecked(&[
        Vector3::y(),
        Vector3::x(),
        -Vector3::z(),
    ]));
    let desired = Grasp {
        t_object_tcp: Isometry3::from_parts(Translation3::new(0.0, 0.0, 1.1), rot),
        opening: 0.5,
    };
    let g = GripperGeometry::heap_like();
    let check = ground_check(&g);
    let reach = |_: &Isometry3<f64>, _: f64| true;
    assert_eq!(check(&m, &t0, &desired), Verdict::Feasible);
    let cfg = ReorientConfig::default();
    assert!(!cfg.force_flip);
    let plan = plan_reorientation(&m, &t0, 0.0, &desired, &g, &check, &reach, &cfg).unwrap();
    assert_eq!(plan.failure, Some(PlanFailure::NoFlipNeeded));
    assert!(plan.no_flip_needed_first && !plan.is_feasible());
    let forced = ReorientConfig {
        force_flip: true,
        ..cfg
    };
    let plan = plan_reorientation(&m, &t0, 0.0, &desired, &g, &check, &reach, &forced).unwrap();
    assert!(plan.no_flip_needed_first);
    assert!(plan.is_feasible(), "{:?}", plan.failure);
    assert!(!plan.flips.is_empty());
    for f in &plan.flips {
        assert!(f.regrasp.flip_angle > cfg.regrasp.min_flip_angle);
    }
    // the last flip ends with the desired grasp feasible
    let last = plan.sequence.unwrap();
    assert_eq!(check(&m, &last.t_world_final, &desired), Verdict::Feasible);
}
