//! Cost-term derivatives (eqs. 3.5–3.8) and the wrench-input force derivative against central
//! differences.
#![allow(clippy::needless_range_loop)]
use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector3, Vector6};
use sea_mpc::task::{
    ee_terms, jacobian_transpose_wrench_dq, orientation_error, orientation_error_jacobian,
};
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

fn jtl(m: &Model, d: &mut Data, fid: usize, q: &DVector<f64>, l: &Vector6<f64>) -> DVector<f64> {
    let mut jac = DMatrix::zeros(6, m.nv());
    sea_mpc::dynamics::forward_kinematics(m, d, q).unwrap();
    sea_mpc::dynamics::frame_jacobian(m, d, fid, &mut jac).unwrap();
    jac.transpose() * DVector::from_column_slice(l.as_slice())
}

fn check_wrench_derivative(m: &Model, frame: &str, q: DVector<f64>) {
    let mut d = Data::new(m);
    let fid = m.frame_id(frame).unwrap();
    let l = Vector6::new(3.0, -1.5, 2.0, 0.4, -0.7, 0.9);
    let mut jac = DMatrix::zeros(6, m.nv());
    sea_mpc::dynamics::forward_kinematics(m, &mut d, &q).unwrap();
    sea_mpc::dynamics::frame_jacobian(m, &d, fid, &mut jac).unwrap();
    let an = jacobian_transpose_wrench_dq(m, &d, fid, &jac, &l);
    let h = 1e-6;
    let mut worst = 0.0f64;
    for k in 0..m.nv() {
        let mut qp = q.clone();
        let mut qm = q.clone();
        qp[k] += h;
        qm[k] -= h;
        let num = (jtl(m, &mut d, fid, &qp, &l) - jtl(m, &mut d, fid, &qm, &l)) / (2.0 * h);
        for i in 0..m.nv() {
            worst = worst.max((num[i] - an[(i, k)]).abs());
        }
    }
    assert!(worst < 1e-8, "d(J^T lambda)/dq error {worst:.3e}");
}

/// `∂(Jᵀλ)/∂q` of the wrench input against central differences: the 6-DoF SEA arm and a
/// mixed prismatic/revolute chain (prismatic joints above and below revolute ones).
#[test]
fn wrench_generalized_force_derivative() {
    let p =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/urdf/sea_arm.urdf");
    let m = Model::from_urdf_file(p).unwrap();
    check_wrench_derivative(
        &m,
        "ee",
        DVector::from_vec(vec![0.4, -0.6, 1.0, 0.5, -0.3, 0.8]),
    );
    let link = |n: &str| {
        format!(
            r#"<link name="{n}"><inertial><origin xyz="0.1 0 0"/><mass value="1"/>
            <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>"#
        )
    };
    let joint = |n: &str, ty: &str, p: &str, c: &str, axis: &str| {
        format!(
            r#"<joint name="{n}" type="{ty}"><parent link="{p}"/><child link="{c}"/>
            <origin xyz="0.1 0.05 0.2" rpy="0.1 0.2 0.3"/><axis xyz="{axis}"/>
            <limit lower="-3" upper="3" effort="10" velocity="5"/></joint>"#
        )
    };
    let urdf = format!(
        r#"<robot name="mixed"><link name="base"/>{}{}{}{}{}{}{}{}{}{}<link name="tool"/>
        <joint name="fix" type="fixed"><parent link="l5"/><child link="tool"/>
        <origin xyz="0.2 0 0.1"/></joint></robot>"#,
        link("l1"),
        joint("j1", "prismatic", "base", "l1", "0 0 1"),
        link("l2"),
        joint("j2", "revolute", "l1", "l2", "0 1 0"),
        link("l3"),
        joint("j3", "prismatic", "l2", "l3", "1 0 0"),
        link("l4"),
        joint("j4", "revolute", "l3", "l4", "0 0 1"),
        link("l5"),
        joint("j5", "revolute", "l4", "l5", "1 0 0"),
    );
    let m = Model::from_urdf_str(&urdf).unwrap();
    check_wrench_derivative(
        &m,
        "tool",
        DVector::from_vec(vec![0.3, -0.7, 0.2, 0.9, -0.4]),
    );
}
