//! End-effector task quantities of the MPC cost (eqs. 3.5–3.8) and their exact derivatives.

use crate::dynamics::{self, Data};
use crate::error::Result;
use crate::model::{JointKind, Model};
use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, Vector3, Vector6};

/// A task-space reference sample: pose, twist (`LOCAL_WORLD_ALIGNED`: linear, angular) and
/// its time derivative (used as feed-forward by the inverse-dynamics baseline).
#[derive(Clone, Debug, PartialEq)]
pub struct TaskRef {
    /// Desired end-effector position in the world.
    pub position: Vector3<f64>,
    /// Desired end-effector orientation (world from end-effector).
    pub rotation: Matrix3<f64>,
    /// Desired twist (linear, angular).
    pub twist: Vector6<f64>,
    /// Desired twist derivative.
    pub accel: Vector6<f64>,
}

/// A time-parameterised reference.
pub trait TaskReference {
    /// Reference at time `t` (s).
    fn at(&self, t: f64) -> TaskRef;
}

/// Orientation error `e_o` of eq. 3.6 from `R_diff = R_des R_eeᵀ` (eq. 3.5).
pub fn orientation_error(r_des: &Matrix3<f64>, r_ee: &Matrix3<f64>) -> Vector3<f64> {
    let d = r_des * r_ee.transpose();
    0.5 * Vector3::new(
        d[(2, 1)] - d[(1, 2)],
        d[(0, 2)] - d[(2, 0)],
        d[(1, 0)] - d[(0, 1)],
    )
}

/// End-effector quantities at one state, with derivatives with respect to `q` and `v`.
#[derive(Clone, Debug)]
pub struct EeTerms {
    /// Position.
    pub position: Vector3<f64>,
    /// Rotation.
    pub rotation: Matrix3<f64>,
    /// `LOCAL_WORLD_ALIGNED` Jacobian (6 × 6).
    pub jacobian: SMatrix<f64, 6, 6>,
    /// Twist `J v`.
    pub twist: Vector6<f64>,
    /// `∂(J v)/∂q`.
    pub dtwist_dq: SMatrix<f64, 6, 6>,
}

/// Evaluate [`EeTerms`] for a 6-DoF model at `(q, v)` for frame `frame`.
pub fn ee_terms(
    model: &Model,
    data: &mut Data,
    frame: usize,
    q: &DVector<f64>,
    v: &DVector<f64>,
    jac: &mut DMatrix<f64>,
) -> Result<EeTerms> {
    dynamics::forward_kinematics(model, data, q)?;
    dynamics::frame_jacobian(model, data, frame, jac)?;
    let pl = dynamics::frame_placement(model, data, frame);
    let j = SMatrix::<f64, 6, 6>::from_fn(|r, c| jac[(r, c)]);
    let vv = Vector6::from_fn(|i, _| v[i]);
    let twist = j * vv;
    // d(J v)/dq_k: columns of joints j move with rotations about ancestor axes k
    let n = model.nv();
    let p = pl.trans;
    let mut dtw = SMatrix::<f64, 6, 6>::zeros();
    let supports: Vec<bool> = (0..n)
        .map(|c| jac.column(c).iter().any(|x| *x != 0.0) || is_support(model, frame, c))
        .collect();
    for k in 0..n {
        if !supports[k] || model.bodies[k].kind != JointKind::Revolute {
            // prismatic joint k: translations do not change axes nor lever arms
            continue;
        }
        let zk = Vector3::new(jac[(3, k)], jac[(4, k)], jac[(5, k)]);
        let ok = data.o_m_i[k].trans;
        let dp = zk.cross(&(p - ok)); // dp/dq_k
        let mut dlin = Vector3::zeros();
        let mut dang = Vector3::zeros();
        for jj in 0..n {
            if !supports[jj] || vv[jj] == 0.0 {
                continue;
            }
            let oj = data.o_m_i[jj].trans;
            let anc = jj > k && is_ancestor(model, k, jj);
            match model.bodies[jj].kind {
                JointKind::Revolute => {
                    let zj = Vector3::new(jac[(3, jj)], jac[(4, jj)], jac[(5, jj)]);
                    let (dz, d_lever) = if anc {
                        (zk.cross(&zj), zk.cross(&(p - oj)))
                    } else {
                        (Vector3::zeros(), dp)
                    };
                    dlin += (dz.cross(&(p - oj)) + zj.cross(&d_lever)) * vv[jj];
                    dang += dz * vv[jj];
                }
                JointKind::Prismatic => {
                    if anc {
                        let zj = Vector3::new(jac[(0, jj)], jac[(1, jj)], jac[(2, jj)]);
                        dlin += zk.cross(&zj) * vv[jj];
                    }
                }
            }
        }
        for r in 0..3 {
            dtw[(r, k)] = dlin[r];
            dtw[(r + 3, k)] = dang[r];
        }
    }
    Ok(EeTerms {
        position: p,
        rotation: pl.rot,
        jacobian: j,
        twist,
        dtwist_dq: dtw,
    })
}

fn is_ancestor(model: &Model, anc: usize, mut i: usize) -> bool {
    while let Some(p) = model.bodies[i].parent {
        if p == anc {
            return true;
        }
        i = p;
    }
    false
}

fn is_support(model: &Model, frame: usize, joint: usize) -> bool {
    match model.frames[frame].body {
        Some(b) => b == joint || is_ancestor(model, joint, b),
        None => false,
    }
}

/// `∂e_o/∂q = −½ (tr(R_diff) I − R_diffᵀ) J_ω`.
pub fn orientation_error_jacobian(
    r_des: &Matrix3<f64>,
    r_ee: &Matrix3<f64>,
    j: &SMatrix<f64, 6, 6>,
) -> SMatrix<f64, 3, 6> {
    let d = r_des * r_ee.transpose();
    let m = (Matrix3::identity() * d.trace() - d.transpose()) * -0.5;
    m * j.fixed_view::<3, 6>(3, 0)
}
