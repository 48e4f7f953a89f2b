//! Registration properties on small synthetic scenes (debug-profile friendly).
mod common;

use common::*;
use nalgebra::Point3;
use pcseg::registration::{RegistrationParams, RegistrationStatus, register};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3))]
    #[test]
    fn cloud_registered_with_itself_is_identity(seed in 0u64..1000) {
        let scene = Scene::random(seed, 5);
        let scan = voxelize(&lidar_scan(&scene, seed, 6, 0.4f64.to_radians(), 0.01), 0.03);
        let r = register(&scan.points, &scan.points, &RegistrationParams::default(), &TestIcp::default()).unwrap();
        prop_assert_eq!(r.status, RegistrationStatus::Success);
        prop_assert!(r.transform.translation.vector.norm() < 1e-3);
        prop_assert!(r.transform.rotation.angle() < 1e-3);
    }
}

#[test]
fn no_overlap_is_rejected() {
    // two different scenes: whatever the features say, the gate must refuse
    let a = voxelize(
        &lidar_scan(&Scene::random(11, 7), 11, 6, 0.4f64.to_radians(), 0.01),
        0.03,
    );
    let b = voxelize(
        &lidar_scan(&Scene::random(12, 7), 12, 6, 0.4f64.to_radians(), 0.01),
        0.03,
    );
    let far: Vec<Point3<f64>> = a
        .points
        .iter()
        .map(|p| p + nalgebra::Vector3::new(100.0, 0.0, 0.0))
        .collect();
    let r = register(
        &far,
        &b.points,
        &RegistrationParams::default(),
        &TestIcp::default(),
    )
    .unwrap();
    assert_ne!(
        r.status,
        RegistrationStatus::Success,
        "{:?} rmse {}",
        r.status,
        r.rmse
    );
}

#[test]
fn empty_and_nan_inputs_are_errors() {
    let p = vec![Point3::new(0.0, 0.0, 0.0); 10];
    assert!(register(&[], &p, &RegistrationParams::default(), &TestIcp::default()).is_err());
    let nan = vec![Point3::new(f64::NAN, 0.0, 0.0)];
    assert!(
        register(
            &nan,
            &p,
            &RegistrationParams::default(),
            &TestIcp::default()
        )
        .is_err()
    );
}
