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
    /// Desired end-effector wrench `λ_ee^des` (force, moment; world-aligned, at the
    /// end-effector), the reference of the wrench input of eq. 3.7. Zero in free space.
    pub wrench: Vector6<f64>,
    /// Whether the end-effector is in contact at this time. Only then can the wrench input
    /// of [`crate::mpc::MpcVmWrench`] / [`crate::mpc::MpcTauWrench`] act on the arm
    /// (`J(q)ᵀ λ_ee` in the dynamics); without contact it has no effect and is regularised
    /// to exactly `λ_ee^des`.
    pub contact: bool,
}

impl TaskRef {
    /// A free-space reference (zero wrench, no contact).
    pub fn free_space(
        position: Vector3<f64>,
        rotation: Matrix3<f64>,
        twist: Vector6<f64>,
        accel: Vector6<f64>,
    ) -> Self {
        TaskRef {
            position,
            rotation,
            twist,
            accel,
            wrench: Vector6::zeros(),
            contact: false,
        }
    }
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
    ee_terms_impl(model, data, frame, q, v, jac, true)
}

/// [`ee_terms`]; with `do_fk = false` the forward kinematics in `data` must already be
/// those of `q` (they are not recomputed).
pub(crate) fn ee_terms_impl(
    model: &Model,
    data: &mut Data,
    frame: usize,
    q: &DVector<f64>,
    v: &DVector<f64>,
    jac: &mut DMatrix<f64>,
    do_fk: bool,
) -> Result<EeTerms> {
    if do_fk {
        dynamics::forward_kinematics(model, data, q)?;
    } else {
        crate::error::check_vec("q", q.as_slice(), model.nv())?;
    }
    dynamics::frame_jacobian(model, data, frame, jac)?;
    let pl = dynamics::frame_placement(model, data, frame);
    let j = SMatrix::<f64, 6, 6>::from_fn(|r, c| jac[(r, c)]);
    let vv = Vector6::from_fn(|i, _| v[i]);
    let twist = j * vv;
    // d(J v)/dq_k: columns of joints j move with rotations about ancestor axes k
    let n = model.nv().min(6);
    let p = pl.trans;
    let mut dtw = SMatrix::<f64, 6, 6>::zeros();
    let supports = support_mask(model, frame);
    let all_revolute = (0..n).all(|c| !supports[c] || model.bodies[c].kind == JointKind::Revolute);
    if all_revolute {
        // revolute chain: ∂(J v)_lin/∂q_k = z_k × Σ_{j>k} J_lin,j v_j + (Σ_{j≤k} z_j v_j) × J_lin,k
        // and ∂(J v)_ang/∂q_k = z_k × Σ_{j>k} z_j v_j (joints above k move p, below k also
        // rotate their axes and origins about z_k)
        let col = |c: usize| {
            (
                Vector3::new(jac[(0, c)], jac[(1, c)], jac[(2, c)]),
                Vector3::new(jac[(3, c)], jac[(4, c)], jac[(5, c)]),
            )
        };
        let mut suf_lin = [Vector3::zeros(); 7];
        let mut suf_ang = [Vector3::zeros(); 7];
        for c in (0..n).rev() {
            let (l, a) = col(c);
            let (l, a) = if supports[c] {
                (l * vv[c], a * vv[c])
            } else {
                (Vector3::zeros(), Vector3::zeros())
            };
            suf_lin[c] = suf_lin[c + 1] + l;
            suf_ang[c] = suf_ang[c + 1] + a;
        }
        let mut w_pre = Vector3::zeros();
        for k in 0..n {
            if !supports[k] {
                continue;
            }
            let (lk, zk) = col(k);
            w_pre += zk * vv[k];
            let dlin = zk.cross(&suf_lin[k + 1]) + w_pre.cross(&lk);
            let dang = zk.cross(&suf_ang[k + 1]);
            for r in 0..3 {
                dtw[(r, k)] = dlin[r];
                dtw[(r + 3, k)] = dang[r];
            }
        }
    } else {
        for k in 0..n {
            if !supports[k] {
                continue;
            }
            let mut dlin = Vector3::zeros();
            let mut dang = Vector3::zeros();
            for jj in 0..n {
                if !supports[jj] || vv[jj] == 0.0 {
                    continue;
                }
                let (l, a) = djac_column(model, data, jac, &p, jj, k);
                dlin += l * vv[jj];
                dang += a * vv[jj];
            }
            for r in 0..3 {
                dtw[(r, k)] = dlin[r];
                dtw[(r + 3, k)] = dang[r];
            }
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

/// Which of the first 6 joints support frame `frame` (lie on its path to the root).
fn support_mask(model: &Model, frame: usize) -> [bool; 6] {
    let mut m = [false; 6];
    let mut cur = model.frames[frame].body;
    while let Some(b) = cur {
        if b < 6 {
            m[b] = true;
        }
        cur = model.bodies[b].parent;
    }
    m
}

/// `∂J_{:,j}/∂q_k` (linear, angular) of the `LOCAL_WORLD_ALIGNED` Jacobian `jac` of a frame
/// at `p`, for joints `j` and `k` that both support the frame.
fn djac_column(
    model: &Model,
    data: &Data,
    jac: &DMatrix<f64>,
    p: &Vector3<f64>,
    j: usize,
    k: usize,
) -> (Vector3<f64>, Vector3<f64>) {
    let oj = data.o_m_i[j].trans;
    let ok = data.o_m_i[k].trans;
    // k strictly above j on the chain: q_k moves joint j's axis and origin (both support
    // the frame, so they lie on one path to the root, where parents have lower indices)
    let k_above_j = k < j;
    let zero = Vector3::zeros();
    match (model.bodies[k].kind, model.bodies[j].kind) {
        (JointKind::Revolute, JointKind::Revolute) => {
            let zk = Vector3::new(jac[(3, k)], jac[(4, k)], jac[(5, k)]);
            let zj = Vector3::new(jac[(3, j)], jac[(4, j)], jac[(5, j)]);
            if k_above_j {
                // z_j and the lever p − o_j both rotate about z_k
                let dz = zk.cross(&zj);
                (dz.cross(&(p - oj)) + zj.cross(&zk.cross(&(p - oj))), dz)
            } else {
                // only p moves: dp/dq_k = z_k × (p − o_k)
                (zj.cross(&zk.cross(&(p - ok))), zero)
            }
        }
        (JointKind::Revolute, JointKind::Prismatic) => {
            if k_above_j {
                let zj = Vector3::new(jac[(0, j)], jac[(1, j)], jac[(2, j)]);
                (zk_of(jac, k).cross(&zj), zero)
            } else {
                (zero, zero)
            }
        }
        (JointKind::Prismatic, JointKind::Revolute) => {
            if k_above_j || j == k {
                // the whole subtree (p and o_j) translates: nothing changes
                (zero, zero)
            } else {
                // p translates along z_k, o_j does not
                let zj = Vector3::new(jac[(3, j)], jac[(4, j)], jac[(5, j)]);
                let zk = Vector3::new(jac[(0, k)], jac[(1, k)], jac[(2, k)]);
                (zj.cross(&zk), zero)
            }
        }
        (JointKind::Prismatic, JointKind::Prismatic) => (zero, zero),
    }
}

fn zk_of(jac: &DMatrix<f64>, k: usize) -> Vector3<f64> {
    Vector3::new(jac[(3, k)], jac[(4, k)], jac[(5, k)])
}

/// `∂(J(q)ᵀ λ)/∂q` for a wrench `λ` (force, moment; world-aligned) applied at frame `frame`,
/// with `jac` its `LOCAL_WORLD_ALIGNED` Jacobian at the kinematics in `data` (after
/// [`dynamics::forward_kinematics`] and [`dynamics::frame_jacobian`]). Exact.
pub fn jacobian_transpose_wrench_dq(
    model: &Model,
    data: &Data,
    frame: usize,
    jac: &DMatrix<f64>,
    lambda: &Vector6<f64>,
) -> SMatrix<f64, 6, 6> {
    let n = model.nv().min(6);
    let p = dynamics::frame_placement(model, data, frame).trans;
    let supports = support_mask(model, frame);
    let f = Vector3::new(lambda[0], lambda[1], lambda[2]);
    let m = Vector3::new(lambda[3], lambda[4], lambda[5]);
    let mut d = SMatrix::<f64, 6, 6>::zeros();
    for j in 0..n {
        if !supports[j] {
            continue;
        }
        for k in 0..n {
            if !supports[k] {
                continue;
            }
            let (l, a) = djac_column(model, data, jac, &p, j, k);
            d[(j, k)] = l.dot(&f) + a.dot(&m);
        }
    }
    d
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
