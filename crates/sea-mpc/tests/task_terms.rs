//! Cost-term derivatives (eqs. 3.5–3.8) against central differences.
#![allow(clippy::needless_range_loop)]
use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector3};
use sea_mpc::task::{ee_terms, orientation_error, orientation_error_jacobian};
use sea_mpc::{Data, Model};

#[test]
fn twist_and_orientation_derivatives() {
    let p =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/urdf/sea_arm.urdf");
    let m = Model::from_urdf_file(p).unwrap();
    let mut d = Data::new(&m);
    let fid = m.frame_id("ee").unwrap();
    let mut jac = DMatrix::zeros(6, 6);
    let q = DVector::from_vec(vec![0.4, -0.6, 1.0, 0.5, -0.3, 0.8]);
    let v = DVector::from_vec(vec![0.9, -0.4, 0.7, 1.1, -0.8, 0.5]);
    let r_des: Matrix3<f64> = *Rotation3::from_euler_angles(0.3, -0.2, 0.9).matrix();
    let t0 = ee_terms(&m, &mut d, fid, &q, &v, &mut jac).unwrap();
    let h = 1e-6;
    let mut worst_tw = 0.0f64;
    let mut worst_eo = 0.0f64;
    let deo = orientation_error_jacobian(&r_des, &t0.rotation, &t0.jacobian);
    for k in 0..6 {
        let mut qp = q.clone();
        let mut qm = q.clone();
        qp[k] += h;
        qm[k] -= h;
        let tp = ee_terms(&m, &mut d, fid, &qp, &v, &mut jac).unwrap();
        let tm = ee_terms(&m, &mut d, fid, &qm, &v, &mut jac).unwrap();
        let num = (tp.twist - tm.twist) / (2.0 * h);
        worst_tw = worst_tw.max((num - t0.dtwist_dq.column(k)).amax());
        let ne: Vector3<f64> = (orientation_error(&r_des, &tp.rotation)
            - orientation_error(&r_des, &tm.rotation))
            / (2.0 * h);
        worst_eo = worst_eo.max((ne - deo.column(k)).amax());
    }
    assert!(worst_tw < 1e-8, "twist derivative error {worst_tw:.3e}");
    assert!(
        worst_eo < 1e-8,
        "orientation error derivative error {worst_eo:.3e}"
    );
}
