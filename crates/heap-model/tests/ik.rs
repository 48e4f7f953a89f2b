//! IK over poses sampled by FK of random joint states inside the limits.

use heap_model::{
    Data, HeapArm, HeapError, IkConfig, Model, TiltQuery, approach_tilt_range, can_reach,
    forward_kinematics, pose_error, solve_ik,
};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_q(model: &Model, rng: &mut ChaCha8Rng) -> Vec<f64> {
    model
        .lower_limits()
        .iter()
        .zip(model.upper_limits())
        .map(|(lo, hi)| rng.random_range(*lo..=hi))
        .collect()
}

/// Independent check of a claimed solution: FK error and limits.
fn verify(model: &Model, arm: &HeapArm, q: &[f64], target: &Isometry3<f64>) -> (f64, f64, bool) {
    let mut d = Data::new(model);
    forward_kinematics(model, &mut d, q).unwrap();
    let e = pose_error(target, &d.link_poses[arm.tcp_frame]);
    (
        e.fixed_rows::<3>(0).norm(),
        e.fixed_rows::<3>(3).norm(),
        model.within_limits(q, 0.0),
    )
}

#[test]
fn ik_converges_for_at_least_99_5_percent_of_2000_fk_poses() {
    let (model, arm) = HeapArm::heap().unwrap();
    let mut data = Data::new(&model);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let cfg = IkConfig::default();
    let n = 2000;
    let mut ok = 0;
    let mut failures: Vec<String> = Vec::new();
    for _ in 0..n {
        let q = random_q(&model, &mut rng);
        forward_kinematics(&model, &mut data, &q).unwrap();
        let target = data.link_poses[arm.tcp_frame];
        match solve_ik(&model, &arm, &mut data, &target, None, &cfg) {
            Ok(sol) => {
                let (pe, re, inside) = verify(&model, &arm, &sol.q, &target);
                assert!(
                    pe <= 1e-6 && re <= 1e-6 && inside,
                    "wrong answer reported as success: {pe} {re} {inside}"
                );
                ok += 1;
            }
            Err(
                e @ (HeapError::JointLimit { .. }
                | HeapError::OutOfReach { .. }
                | HeapError::Singular { .. }
                | HeapError::NotConverged { .. }),
            ) => failures.push(e.to_string()),
            Err(e) => panic!("unexpected error kind for a valid pose: {e}"),
        }
    }
    let rate = ok as f64 / n as f64;
    eprintln!(
        "IK success {ok}/{n} = {:.2} %; failures: {failures:?}",
        100.0 * rate
    );
    assert!(rate >= 0.995, "success rate {rate}, failures {failures:?}");
}

#[test]
fn ik_prefers_reference_configuration() {
    let (model, arm) = HeapArm::heap().unwrap();
    let mut data = Data::new(&model);
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let mut same = 0;
    for _ in 0..200 {
        let q = random_q(&model, &mut rng);
        forward_kinematics(&model, &mut data, &q).unwrap();
        let target = data.link_poses[arm.tcp_frame];
        if let Ok(sol) = solve_ik(
            &model,
            &arm,
            &mut data,
            &target,
            Some(&q),
            &IkConfig::default(),
        ) {
            let d: f64 = sol
                .q
                .iter()
                .zip(&q)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            if d < 1e-6 {
                same += 1;
            }
        }
    }
    // with the true state as reference, the solver must return (nearly always) that state
    assert!(same >= 190, "{same}/200 recovered the reference state");
}

#[test]
fn far_pose_is_out_of_reach() {
    let (model, arm) = HeapArm::heap().unwrap();
    let mut data = Data::new(&model);
    let t = Isometry3::from_parts(
        Translation3::new(30.0, 0.0, 2.0),
        UnitQuaternion::identity(),
    );
    match solve_ik(&model, &arm, &mut data, &t, None, &IkConfig::default()) {
        Err(HeapError::OutOfReach {
            distance,
            max_reach,
            ..
        }) => assert!(distance > max_reach),
        other => panic!("expected OutOfReach, got {other:?}"),
    }
    assert!(!can_reach(&model, &arm, &mut data, &t));
}

#[test]
fn reachable_but_limit_violating_pose_is_joint_limit() {
    let (model, arm) = HeapArm::heap().unwrap();
    let mut data = Data::new(&model);
    let q = model.neutral();
    forward_kinematics(&model, &mut data, &q).unwrap();
    let t = data.link_poses[arm.tcp_frame];
    // same position, tool tilted sideways by 80 deg about the approach-orthogonal axis: tilt limit is 40 deg
    let tilted = Isometry3::from_parts(
        t.translation,
        t.rotation * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 80f64.to_radians()),
    );
    match solve_ik(&model, &arm, &mut data, &tilted, None, &IkConfig::default()) {
        Err(HeapError::JointLimit { joint, violation }) => {
            assert!(violation > 0.0);
            assert!(!joint.is_empty());
        }
        Err(HeapError::OutOfReach { .. }) => {}
        other => panic!("expected a typed failure, got {other:?}"),
    }
}

#[test]
fn tilt_range_near_chassis_is_wider_than_far_away() {
    let (model, arm) = HeapArm::heap().unwrap();
    let mut data = Data::new(&model);
    let width = |d: f64, data: &mut Data| -> f64 {
        let q = TiltQuery {
            horizontal_distance: d,
            height: 1.0,
            toward_chassis: true,
            step: 3f64.to_radians(),
        };
        approach_tilt_range(&model, &arm, data, &q)
            .unwrap()
            .iter()
            .map(|(a, b)| b - a)
            .sum()
    };
    let near = width(4.0, &mut data);
    let far = width(8.0, &mut data);
    assert!(near > 0.0, "something reachable near the chassis");
    assert!(near > far, "near {near} far {far}");
    let bad = TiltQuery {
        step: f64::NAN,
        ..TiltQuery::default()
    };
    assert!(approach_tilt_range(&model, &arm, &mut data, &bad).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1000, .. ProptestConfig::default() })]

    /// Every IK answer is either verified by FK (≤1e-6) or a typed error.
    #[test]
    fn ik_answer_is_verified_or_typed_error(u in proptest::collection::vec(0.0f64..=1.0, 8)) {
        let (model, arm) = HeapArm::heap().unwrap();
        let mut data = Data::new(&model);
        let q: Vec<f64> = model.lower_limits().iter().zip(model.upper_limits()).zip(&u)
            .map(|((lo, hi), u)| lo + u * (hi - lo)).collect();
        forward_kinematics(&model, &mut data, &q).unwrap();
        let target = data.link_poses[arm.tcp_frame];
        match solve_ik(&model, &arm, &mut data, &target, None, &IkConfig::default()) {
            Ok(sol) => {
                let (pe, re, inside) = verify(&model, &arm, &sol.q, &target);
                prop_assert!(pe <= 1e-6 && re <= 1e-6 && inside);
            }
            Err(e) => prop_assert!(matches!(e, HeapError::JointLimit { .. } | HeapError::OutOfReach { .. }
                | HeapError::Singular { .. } | HeapError::NotConverged { .. }), "{e}"),
        }
    }

    /// Non-unit or non-finite quaternions and translations never panic.
    #[test]
    fn bad_poses_are_errors(w in -2.0f64..2.0, x in -2.0f64..2.0, y in -2.0f64..2.0, z in -2.0f64..2.0,
                            t in proptest::array::uniform3(prop_oneof![-20.0f64..20.0, Just(f64::NAN), Just(f64::INFINITY)])) {
        let (model, arm) = HeapArm::heap().unwrap();
        let mut data = Data::new(&model);
        let q = UnitQuaternion::new_unchecked(Quaternion::new(w, x, y, z));
        let pose = Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), q);
        let r = solve_ik(&model, &arm, &mut data, &pose, None, &IkConfig::default());
        let n = (w * w + x * x + y * y + z * z).sqrt();
        if (n - 1.0).abs() > 1e-9 || t.iter().any(|v| !v.is_finite()) {
            prop_assert!(matches!(r, Err(HeapError::NonUnitQuaternion { .. }) | Err(HeapError::NonFinitePose { .. })), "{r:?}");
        }
    }
}
