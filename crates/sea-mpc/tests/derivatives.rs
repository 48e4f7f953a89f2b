//! Analytic (forward-mode) RNEA/ABA derivatives against central differences, and the
//! time derivative of the frame Jacobian against differences of the Jacobian.

#![allow(clippy::needless_range_loop)]
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use sea_mpc::{Data, Model, dynamics};

fn model(name: &str) -> Model {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/urdf")
        .join(name);
    Model::from_urdf_file(p).unwrap()
}

fn rel_err(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).amax() / b.amax().max(1.0)
}

/// central difference of f along each coordinate
fn cd(f: &mut dyn FnMut(&DVector<f64>) -> DVector<f64>, x: &DVector<f64>, h: f64) -> DMatrix<f64> {
    let n = x.len();
    let m = f(x).len();
    let mut j = DMatrix::zeros(m, n);
    for k in 0..n {
        let mut xp = x.clone();
        let mut xm = x.clone();
        xp[k] += h;
        xm[k] -= h;
        let d = (f(&xp) - f(&xm)) / (2.0 * h);
        j.set_column(k, &d);
    }
    j
}

fn check(name: &str, q: DVector<f64>, v: DVector<f64>, a: DVector<f64>) -> f64 {
    let m = model(name);
    let mut d = Data::new(&m);
    // q: step 1e-6 (truncation ~1e-12, round-off ~1e-10 relative). tau and ddq are
    // quadratic in v and ddq is linear in tau, so central differences in v and tau are
    // exact up to round-off for any step: use large steps there.
    let h = 1e-6;
    let hv = 1e-2;
    let ht = 1.0;
    dynamics::rnea_derivatives(&m, &mut d, &q, &v, &a).unwrap();
    let (dq, dv) = (d.dtau_dq.clone(), d.dtau_dv.clone());
    let mut d2 = Data::new(&m);
    let nq = cd(
        &mut |x| dynamics::rnea(&m, &mut d2, x, &v, &a).unwrap().clone(),
        &q,
        h,
    );
    let nv = cd(
        &mut |x| dynamics::rnea(&m, &mut d2, &q, x, &a).unwrap().clone(),
        &v,
        hv,
    );
    let mut worst = rel_err(&dq, &nq).max(rel_err(&dv, &nv));
    // ABA derivatives (tau as the third argument)
    let tau = a.map(|x| 3.0 * x);
    dynamics::aba_derivatives(&m, &mut d, &q, &v, &tau).unwrap();
    let nq = cd(
        &mut |x| dynamics::aba(&m, &mut d2, x, &v, &tau).unwrap().clone(),
        &q,
        h,
    );
    let nv = cd(
        &mut |x| dynamics::aba(&m, &mut d2, &q, x, &tau).unwrap().clone(),
        &v,
        hv,
    );
    let nt = cd(
        &mut |x| dynamics::aba(&m, &mut d2, &q, &v, x).unwrap().clone(),
        &tau,
        ht,
    );
    worst = worst
        .max(rel_err(&d.dddq_dq, &nq))
        .max(rel_err(&d.dddq_dv, &nv))
        .max(rel_err(&d.minv, &nt));
    let ddq = dynamics::aba(&m, &mut d2, &q, &v, &tau).unwrap().clone();
    assert!((&d.ddq - &ddq).amax() < 1e-11 * ddq.amax().max(1.0));
    worst
}

#[test]
fn derivatives_match_central_differences_on_fixtures() {
    let mut worst = 0.0f64;
    for (name, s) in [("sea_arm.urdf", 0.3), ("ur5.urdf", 0.7)] {
        for k in 0..5 {
            let f = k as f64;
            let q = DVector::from_fn(6, |i, _| s * (1.0 + f) * ((i as f64) * 0.9 + f).sin());
            let v = DVector::from_fn(6, |i, _| 1.5 * ((i as f64) * 1.3 - f).cos());
            let a = DVector::from_fn(6, |i, _| 4.0 * ((i as f64) * 0.7 + 2.0 * f).sin());
            worst = worst.max(check(name, q, v, a));
        }
    }
    eprintln!("worst relative deviation from central differences: {worst:.3e}");
    assert!(worst < 1e-8, "derivative mismatch {worst:.3e}");
}

#[test]
fn jacobian_time_variation_matches_difference_of_jacobians() {
    let m = model("sea_arm.urdf");
    let mut d = Data::new(&m);
    let fid = m.frame_id("ee").unwrap();
    let q = DVector::from_vec(vec![0.3, -0.7, 1.1, 0.4, -0.2, 0.9]);
    let v = DVector::from_vec(vec![1.0, -0.5, 0.8, 1.2, -1.1, 0.6]);
    let h = 1e-6;
    let mut jac_at = |x: &DVector<f64>| {
        dynamics::forward_kinematics(&m, &mut d, x).unwrap();
        let mut j = DMatrix::zeros(6, 6);
        dynamics::frame_jacobian(&m, &d, fid, &mut j).unwrap();
        j
    };
    let num = (jac_at(&(&q + &v * h)) - jac_at(&(&q - &v * h))) / (2.0 * h);
    dynamics::forward_kinematics_vel(&m, &mut d, &q, &v).unwrap();
    let mut dj = DMatrix::zeros(6, 6);
    dynamics::frame_jacobian_time_variation(&m, &d, fid, &mut dj).unwrap();
    assert!(rel_err(&dj, &num) < 1e-8, "{}", rel_err(&dj, &num));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn rnea_derivatives_exact_random(q in prop::collection::vec(-3.0f64..3.0, 6),
                                     v in prop::collection::vec(-2.0f64..2.0, 6),
                                     a in prop::collection::vec(-5.0f64..5.0, 6)) {
        let w = check("sea_arm.urdf", DVector::from_vec(q), DVector::from_vec(v), DVector::from_vec(a));
        prop_assert!(w < 1e-8, "mismatch {w:.3e}");
    }

    #[test]
    fn rnea_aba_are_inverse(q in prop::collection::vec(-3.0f64..3.0, 6),
                            v in prop::collection::vec(-2.0f64..2.0, 6),
                            a in prop::collection::vec(-5.0f64..5.0, 6)) {
        let m = model("ur5.urdf");
        let mut d = Data::new(&m);
        let (q, v, a) = (DVector::from_vec(q), DVector::from_vec(v), DVector::from_vec(a));
        let tau = dynamics::rnea(&m, &mut d, &q, &v, &a).unwrap().clone();
        let back = dynamics::aba(&m, &mut d, &q, &v, &tau).unwrap().clone();
        prop_assert!((back - a).amax() < 1e-9);
    }
}
