//! `ReorientConfig::two_flip_rest_faces`: a 180° turn that a machine reaching the zone only
//! with a steep tool cannot do in one flip is split through a stable face of the object.

use nalgebra::{Isometry3, Vector3};
use reorient::*;

mod common;
use common::{ground_check, half_turn_box};

#[test]
fn rest_face_via_splits_a_half_turn_into_two_steep_flips() {
    let (m, t0, g, desired) = half_turn_box();
    let check = ground_check(&g);
    // a reach port that takes only approaches (TCP z) at least 30° below the horizontal:
    // a flip of θ has its middle-plane approach about (180° − θ) / 2 below it
    let reach = |t: &Isometry3<f64>, _: f64| (t.rotation * Vector3::z()).z <= -0.5;
    let off = ReorientConfig {
        two_flip_via_poses: 0,
        ..Default::default()
    };
    let direct = plan_reorientation(&m, &t0, 0.0, &desired, &g, &check, &reach, &off).unwrap();
    assert!(!direct.is_feasible(), "{:?}", direct.flips.len());
    // one via pose of each kind: the rest faces come first, the best pair of flips first
    let cfg = ReorientConfig {
        two_flip_via_poses: 1,
        two_flip_rest_faces: true,
        ..Default::default()
    };
    let plan = plan_reorientation(&m, &t0, 0.0, &desired, &g, &check, &reach, &cfg).unwrap();
    assert!(plan.is_feasible(), "{:?}", plan.failure);
    assert_eq!(plan.flips.len(), 2);
    for f in &plan.flips {
        assert!(
            (f.regrasp.flip_angle - std::f64::consts::FRAC_PI_2).abs() < 0.1,
            "{}",
            f.regrasp.flip_angle
        );
        assert!(f.sequence.first_unreachable.is_none());
        // every gripper pose of the sequence keeps the steep approach
        for s in &f.sequence.steps {
            if s.kind != StepKind::InZone {
                assert!(reach(&s.t_world_tcp, s.opening), "{:?}", s.kind);
            }
        }
    }
    let end = plan.flips[1].sequence.t_world_final;
    assert!((end.rotation * desired.approach().into_inner()).z < -0.99);
}
