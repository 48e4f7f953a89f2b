//! Task-space inverse kinematics with singularity handling (§2.5.3, eqs. 2.7–2.13).
//!
//! The Jacobian's SVD `J = U Σ Vᵀ` gives a pseudo-inverse in which singular values below
//! `σ_min` are set to zero (eqs. 2.8–2.9); the null space of the rank-reduced Jacobian is
//! used to drive the posture toward a preferred configuration (eqs. 2.10–2.12), and the
//! joint reference is the integral of the resulting velocity (eq. 2.13), run as a
//! fixed-rate iterative solver.

use crate::dynamics::{self, Data};
use crate::error::{Result, SeaMpcError, check_vec};
use crate::model::Model;
use crate::task::{TaskRef, orientation_error};
use nalgebra::{DMatrix, DVector, Vector6};

/// Parameters of the iterative IK.
#[derive(Clone, Debug, PartialEq)]
pub struct IkConfig {
    /// Singular-value threshold `σ_min` (eq. 2.9).
    pub sigma_min: f64,
    /// Proportional gain `k_P` of eq. 2.12 (1/s).
    pub k_p: f64,
    /// End-effector frame.
    pub ee_frame: String,
    /// Preferred posture for null-space reconfiguration; `None` = the initial posture.
    pub preferred: Option<Vec<f64>>,
}

impl Default for IkConfig {
    /// `σ_min = 0.02`, `k_P = 50 /s` (1 kHz loop of §2.5.3), frame `ee`.
    fn default() -> Self {
        IkConfig {
            sigma_min: 0.02,
            k_p: 50.0,
            ee_frame: "ee".into(),
            preferred: None,
        }
    }
}

/// Thresholded pseudo-inverse (eqs. 2.7–2.9); also returns the rank kept.
pub fn pinv_thresholded(j: &DMatrix<f64>, sigma_min: f64) -> (DMatrix<f64>, usize) {
    let svd = j.clone().svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return (DMatrix::zeros(j.ncols(), j.nrows()), 0);
    };
    let mut rank = 0;
    let s_inv = DVector::from_iterator(
        svd.singular_values.len(),
        svd.singular_values.iter().map(|&s| {
            if s > sigma_min {
                rank += 1;
                1.0 / s
            } else {
                0.0
            }
        }),
    );
    (
        vt.transpose() * DMatrix::from_diagonal(&s_inv) * u.transpose(),
        rank,
    )
}

/// Result of one IK iteration.
#[derive(Clone, Debug)]
pub struct IkStep {
    /// Desired joint positions (eq. 2.13).
    pub q_des: DVector<f64>,
    /// Desired joint velocities (eq. 2.12).
    pub v_des: DVector<f64>,
    /// Rank of the thresholded Jacobian.
    pub rank: usize,
    /// Remaining pose error norm (position (m) and orientation, stacked).
    pub error: f64,
}

/// Iterative IK state.
#[derive(Clone, Debug)]
pub struct Ik {
    model: Model,
    data: Data,
    config: IkConfig,
    frame: usize,
    q: DVector<f64>,
    preferred: DVector<f64>,
    jac: DMatrix<f64>,
}

impl Ik {
    /// Start from configuration `q0`.
    pub fn new(model: Model, config: IkConfig, q0: &DVector<f64>) -> Result<Ik> {
        check_vec("q0", q0.as_slice(), model.nv())?;
        if !(config.sigma_min.is_finite()
            && config.sigma_min >= 0.0
            && config.k_p.is_finite()
            && config.k_p > 0.0)
        {
            return Err(SeaMpcError::InvalidParameter {
                name: "IkConfig".into(),
                reason: "sigma_min >= 0 and k_p > 0 required".into(),
            });
        }
        let frame = model.frame_id(&config.ee_frame)?;
        let preferred = match &config.preferred {
            Some(p) => {
                check_vec("preferred posture", p, model.nv())?;
                DVector::from_column_slice(p)
            }
            None => q0.clone(),
        };
        let n = model.nv();
        Ok(Ik {
            data: Data::new(&model),
            model,
            config,
            frame,
            q: q0.clone(),
            preferred,
            jac: DMatrix::zeros(6, n),
        })
    }

    /// Current joint reference.
    pub fn q(&self) -> &DVector<f64> {
        &self.q
    }

    /// Reset the integrator state.
    pub fn set_q(&mut self, q: &DVector<f64>) -> Result<()> {
        check_vec("q", q.as_slice(), self.model.nv())?;
        self.q.copy_from(q);
        Ok(())
    }

    /// One iteration of eqs. 2.12–2.13 with time step `dt`: `q̇ = J† (w_des + k_P e) +
    /// k_P (I − J† J)(q_pref − q)`, `q ← q + q̇ dt` (the twist feed-forward `w_des` is added
    /// to the proportional law of eq. 2.12 so moving references are tracked without lag).
    pub fn step(&mut self, r: &TaskRef, dt: f64) -> Result<IkStep> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(SeaMpcError::InvalidParameter {
                name: "dt".into(),
                reason: format!("{dt}"),
            });
        }
        dynamics::forward_kinematics(&self.model, &mut self.data, &self.q)?;
        dynamics::frame_jacobian(&self.model, &self.data, self.frame, &mut self.jac)?;
        let pl = dynamics::frame_placement(&self.model, &self.data, self.frame);
        let ep = r.position - pl.trans;
        let eo = orientation_error(&r.rotation, &pl.rot);
        let e = Vector6::new(ep.x, ep.y, ep.z, eo.x, eo.y, eo.z);
        let (jp, rank) = pinv_thresholded(&self.jac, self.config.sigma_min);
        let n = self.model.nv();
        let null = DMatrix::identity(n, n) - &jp * &self.jac;
        let task = DVector::from_iterator(6, (r.twist + e * self.config.k_p).iter().copied());
        let v = &jp * task + null * (&self.preferred - &self.q) * self.config.k_p;
        self.q += &v * dt;
        Ok(IkStep {
            q_des: self.q.clone(),
            v_des: v,
            rank,
            error: e.norm(),
        })
    }

    /// Iterate [`Ik::step`] toward a fixed pose until the error is below `tol` or
    /// `max_iter` is reached (then `Err(Unreachable)`).
    pub fn solve(&mut self, r: &TaskRef, tol: f64, max_iter: usize) -> Result<DVector<f64>> {
        let fixed = TaskRef {
            twist: Vector6::zeros(),
            accel: Vector6::zeros(),
            wrench: Vector6::zeros(),
            contact: false,
            ..r.clone()
        };
        let dt = 1.0 / self.config.k_p;
        let mut last = f64::INFINITY;
        for _ in 0..max_iter {
            let s = self.step(&fixed, dt * 0.5)?;
            last = s.error;
            if s.error < tol {
                return Ok(self.q.clone());
            }
        }
        Err(SeaMpcError::Unreachable(format!(
            "IK did not converge: pose error {last:.3e} after {max_iter} iterations"
        )))
    }
}
