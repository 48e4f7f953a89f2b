//! ICP accuracy and degeneracy properties on structured synthetic scenes.

use icp_slam::synthetic::{Surface, sample, structured_scene};
use icp_slam::{IcpConfig, IcpError, IcpMethod, IcpStatus, Target, register, register_best};
use nalgebra::{Isometry3, Point3, Vector3};
use proptest::prelude::*;
use std::sync::OnceLock;

fn target() -> &'static Target {
    static T: OnceLock<Target> = OnceLock::new();
    T.get_or_init(|| Target::new(sample(&structured_scene(), 400.0, 0.01, 1), 20).unwrap())
}

fn errors(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let d = a.inverse() * b;
    (d.translation.vector.norm(), d.rotation.angle().to_degrees())
}

fn random_transform(t: [f64; 3], axis: [f64; 3], angle_deg: f64) -> Isometry3<f64> {
    let mut tv = Vector3::from(t);
    if tv.norm() > 0.5 {
        tv *= 0.5 / tv.norm();
    }
    let ax = Vector3::from(axis);
    let ax = if ax.norm() < 1e-3 {
        Vector3::z()
    } else {
        ax.normalize()
    };
    Isometry3::new(tv, ax * angle_deg.to_radians())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// Point-to-plane ICP recovers rigid transforms (≤ 0.5 m, ≤ 15°) to ≤ 5 mm, ≤ 0.2°.
    #[test]
    fn recovers_rigid_transforms(
        t in proptest::array::uniform3(-0.5f64..0.5),
        axis in proptest::array::uniform3(-1.0f64..1.0),
        angle in 0.0f64..15.0,
        seed in 2u64..1000,
    ) {
        let truth = random_transform(t, axis, angle);
        let world = sample(&structured_scene(), 60.0, 0.01, seed);
        let source: Vec<_> = world.iter().map(|p| truth.inverse() * p).collect();
        let r = register(&source, target(), &Isometry3::identity(), &IcpConfig::default()).unwrap();
        let (et, er) = errors(&r.transform, &truth);
        prop_assert!(r.converged(), "status {:?}", r.status);
        prop_assert!(et <= 0.005 && er <= 0.2, "error {et} m {er} deg, {:?}", r.status);
        prop_assert!(r.rmse < 0.05 && r.inlier_ratio > 0.95, "rmse {} inliers {}", r.rmse, r.inlier_ratio);
    }

    /// A single plane is reported as degenerate (3 free directions), and the estimate is
    /// not moved along the plane.
    #[test]
    fn single_plane_is_degenerate(
        dx in -0.3f64..0.3, dy in -0.3f64..0.3, yaw in -10.0f64..10.0, seed in 2u64..1000,
    ) {
        let plane = [Surface::Rect { origin: Point3::new(-3.0, -3.0, 0.0), u: Vector3::x() * 6.0, v: Vector3::y() * 6.0 }];
        let tgt = Target::new(sample(&plane, 200.0, 0.01, 1), 20).unwrap();
        let truth = Isometry3::new(Vector3::new(dx, dy, 0.05), Vector3::z() * yaw.to_radians());
        let source: Vec<_> = sample(&plane, 50.0, 0.01, seed).iter().map(|p| truth.inverse() * p).collect();
        let r = register(&source, &tgt, &Isometry3::identity(), &IcpConfig::default()).unwrap();
        match r.status {
            IcpStatus::Degenerate { unconstrained, .. } => prop_assert_eq!(unconstrained, 3),
            ref s => prop_assert!(false, "expected degenerate, got {:?}", s),
        }
        // in-plane components untouched, out-of-plane (z) recovered
        prop_assert!(r.transform.translation.vector.xy().norm() < 1e-3);
        prop_assert!(r.transform.rotation.euler_angles().2.abs() < 1e-3);
        prop_assert!((r.transform.translation.z - 0.05).abs() < 0.005);
    }
}

#[test]
fn point_to_point_and_multi_guess() {
    let truth = Isometry3::new(Vector3::new(0.1, -0.05, 0.02), Vector3::new(0.0, 0.0, 0.08));
    let world = sample(&structured_scene(), 60.0, 0.01, 5);
    let source: Vec<_> = world.iter().map(|p| truth.inverse() * p).collect();
    let cfg = IcpConfig {
        method: IcpMethod::PointToPoint,
        max_iterations: 100,
        ..IcpConfig::default()
    };
    let r = register(&source, target(), &Isometry3::identity(), &cfg).unwrap();
    let (et, er) = errors(&r.transform, &truth);
    assert!(et < 0.01 && er < 0.3, "{et} {er} {:?}", r.status);
    // a 180° yaw error is unrecoverable from identity; trying 4 yaws finds it
    let turned = truth * Isometry3::rotation(Vector3::z() * std::f64::consts::PI);
    let src2: Vec<_> = world.iter().map(|p| turned.inverse() * p).collect();
    let guesses: Vec<_> = (0..4)
        .map(|k| Isometry3::rotation(Vector3::z() * (k as f64 * std::f64::consts::FRAC_PI_2)))
        .collect();
    let single = register(
        &src2,
        target(),
        &Isometry3::identity(),
        &IcpConfig::default(),
    )
    .unwrap();
    let best = register_best(&src2, target(), &guesses, &IcpConfig::default()).unwrap();
    let (et, er) = errors(&best.transform, &turned);
    assert!(et < 0.005 && er < 0.2, "{et} {er}");
    assert!(best.inlier_ratio > single.inlier_ratio);
}

#[test]
fn bad_input_is_typed_error() {
    let cfg = IcpConfig::default();
    let id = Isometry3::identity();
    assert!(matches!(
        register(&[], target(), &id, &cfg),
        Err(IcpError::EmptyCloud { .. })
    ));
    let nan = vec![Point3::new(f64::NAN, 0.0, 0.0); 20];
    assert!(matches!(
        register(&nan, target(), &id, &cfg),
        Err(IcpError::NonFinitePoint { index: 0, .. })
    ));
    let few = vec![Point3::origin(); 3];
    assert!(matches!(
        register(&few, target(), &id, &cfg),
        Err(IcpError::TooFewPoints { got: 3, .. })
    ));
    let mut bad = id;
    bad.translation.x = f64::INFINITY;
    let ok: Vec<_> = target().points()[..100].to_vec();
    assert!(matches!(
        register(&ok, target(), &bad, &cfg),
        Err(IcpError::NonFinitePose { .. })
    ));
    assert!(Target::new(vec![], 10).is_err());
    // far away source: no correspondences -> status, not error
    let far: Vec<_> = ok
        .iter()
        .map(|p| p + Vector3::new(100.0, 0.0, 0.0))
        .collect();
    let r = register(&far, target(), &id, &cfg).unwrap();
    assert!(matches!(
        r.status,
        IcpStatus::TooFewCorrespondences { found: 0 }
    ));
}

/// `Target::with_grid_cell` is the same target as `Target::new` + `set_grid_cell`: same
/// normals, same fixed-radius answers, same registration result to the bit.
#[test]
fn with_grid_cell_matches_new_then_set_grid_cell() {
    let pts = sample(&structured_scene(), 150.0, 0.01, 3);
    let mut a = Target::new(pts.clone(), 10).unwrap();
    a.set_grid_cell(0.2).unwrap();
    let b = Target::with_grid_cell(pts.clone(), 10, 0.2).unwrap();
    assert_eq!(a.points(), b.points());
    assert_eq!(a.normals(), b.normals());
    let mut hits = 0;
    for (i, p) in pts.iter().enumerate().step_by(7) {
        let q = p + Vector3::new(0.03, -0.02, 0.01) * ((i % 5) as f64);
        let (ra, rb) = (a.nearest_within(&q, 0.1), b.nearest_within(&q, 0.1));
        assert_eq!(ra, rb, "query {i}");
        hits += usize::from(ra.is_some());
    }
    assert!(hits > 10, "only {hits} queries found a neighbour");
    let src: Vec<_> = pts.iter().step_by(3).copied().collect();
    let init = Isometry3::new(
        Vector3::new(0.05, -0.03, 0.02),
        Vector3::new(0.0, 0.0, 0.02),
    );
    let cfg = IcpConfig::default();
    let (ra, rb) = (
        register(&src, &a, &init, &cfg).unwrap(),
        register(&src, &b, &init, &cfg).unwrap(),
    );
    assert_eq!(ra.transform, rb.transform);
    assert_eq!(ra.iterations, rb.iterations);
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            Target::with_grid_cell(pts.clone(), 10, bad),
            Err(IcpError::InvalidConfig {
                field: "grid cell",
                ..
            })
        ));
    }
}

/// A non-unit initial-guess quaternion (what repeated nalgebra compositions produce) must
/// neither scale the source nor come back in the result: `register` renormalises.
#[test]
fn non_unit_initial_guess_is_renormalised() {
    let truth = Isometry3::new(Vector3::new(0.05, 0.02, 0.0), Vector3::new(0.0, 0.0, 0.03));
    let world = sample(&structured_scene(), 60.0, 0.01, 9);
    let source: Vec<_> = world.iter().map(|p| truth.inverse() * p).collect();
    let q = truth.rotation.into_inner() * 1.02;
    let init = Isometry3::from_parts(
        truth.translation,
        nalgebra::UnitQuaternion::new_unchecked(q),
    );
    let r = register(&source, target(), &init, &IcpConfig::default()).unwrap();
    assert!((r.transform.rotation.norm() - 1.0).abs() < 1e-12);
    let (et, er) = errors(&r.transform, &truth);
    assert!(et < 0.005 && er < 0.2, "{et} m {er}° {:?}", r.status);
}
