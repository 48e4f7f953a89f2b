//! Feedforward motor-velocity plan for MPC-v_m ("MPC-v_m-ff", not in the dissertation).
//!
//! From a reference joint trajectory `q_ref(t)` (sampled at a fixed interval, e.g. the IK
//! of the reference end-effector trajectory) the plan computes the joint torque the nominal
//! model needs, `τ_ref = RNEA(q_ref, q̇_ref, q̈_ref)`, the gear position that produces it
//! through the spring, `q_g,ref = q_ref + k_s⁻¹ τ_ref` (eq. 3.1), and the motor velocity
//! that moves the gear along it, `v_m,ref = r q̇_g,ref`. Derivatives are central
//! differences on the samples (one-sided second-order at the two ends): `q̇_ref`, `q̈_ref`
//! for the RNEA, then `q̇_g,ref` from the `q_g,ref` samples. Before the first and after the
//! last sample the plan holds its end posture (`v_m,ref = 0`).
//!
//! [`crate::mpc::VmInputReference::Feedforward`] uses it as the input reference of the
//! `R_ν` term: on a shooting interval `[t, t + h]` the reference is the held input that
//! moves the gear from `q_g,ref(t)` to `q_g,ref(t + h)`, `r (q_g,ref(t + h) − q_g,ref(t)) / h`
//! (the average of `r q̇_g,ref` over the interval). The plan does not depend on the
//! measured state, so it adds no stiffness (§3.1).

use crate::dynamics::{self, Data};
use crate::error::{Result, SeaMpcError, check_vec};
use crate::ik::{Ik, IkConfig};
use crate::model::Model;
use crate::sea::SeaParams;
use crate::task::TaskReference;
use nalgebra::{DVector, SVector};

/// Sampled feedforward plan `q_ref`, `q_g,ref`, `v_m,ref` on a uniform time grid (6 joints).
#[derive(Clone, Debug, PartialEq)]
pub struct FeedforwardPlan {
    t0: f64,
    dt: f64,
    q: Vec<SVector<f64, 6>>,
    q_g: Vec<SVector<f64, 6>>,
    v_m: Vec<SVector<f64, 6>>,
    tau: Vec<SVector<f64, 6>>,
    gear_ratio: SVector<f64, 6>,
}

/// Central differences on a uniform grid (second-order one-sided at the ends).
fn diff(x: &[SVector<f64, 6>], dt: f64) -> Vec<SVector<f64, 6>> {
    let n = x.len();
    (0..n)
        .map(|k| {
            if k == 0 {
                (x[1] * 4.0 - x[0] * 3.0 - x[2]) / (2.0 * dt)
            } else if k == n - 1 {
                (x[n - 3] - x[n - 2] * 4.0 + x[n - 1] * 3.0) / (2.0 * dt)
            } else {
                (x[k + 1] - x[k - 1]) / (2.0 * dt)
            }
        })
        .collect()
}

impl FeedforwardPlan {
    /// Plan from joint samples `q_samples[k] = q_ref(t0 + k dt)` on the nominal `model`
    /// (6 joints) with the SEA parameters `sea`. Needs at least 3 samples, `dt > 0`, finite
    /// samples of length 6.
    pub fn from_joint_samples(
        model: &Model,
        sea: &SeaParams,
        t0: f64,
        dt: f64,
        q_samples: &[DVector<f64>],
    ) -> Result<Self> {
        if model.nv() != 6 {
            return Err(SeaMpcError::Dimension {
                what: "model joints (feedforward plan needs 6)",
                expected: 6,
                got: model.nv(),
            });
        }
        sea.validate(6)?;
        if !(dt.is_finite() && dt > 0.0 && t0.is_finite()) {
            return Err(SeaMpcError::InvalidParameter {
                name: "feedforward plan grid".into(),
                reason: format!("t0 = {t0}, dt = {dt}: need finite t0 and dt > 0"),
            });
        }
        if q_samples.len() < 3 {
            return Err(SeaMpcError::InvalidParameter {
                name: "feedforward plan samples".into(),
                reason: format!("{} samples, need >= 3", q_samples.len()),
            });
        }
        for q in q_samples {
            check_vec("feedforward q_ref sample", q.as_slice(), 6)?;
        }
        let q: Vec<SVector<f64, 6>> = q_samples
            .iter()
            .map(|s| SVector::<f64, 6>::from_column_slice(s.as_slice()))
            .collect();
        let v = diff(&q, dt);
        let a = diff(&v, dt);
        let mut data = Data::new(model);
        let mut tau = Vec::with_capacity(q.len());
        let mut q_g = Vec::with_capacity(q.len());
        for k in 0..q.len() {
            let t = dynamics::rnea(
                model,
                &mut data,
                &DVector::from_column_slice(q[k].as_slice()),
                &DVector::from_column_slice(v[k].as_slice()),
                &DVector::from_column_slice(a[k].as_slice()),
            )?;
            let t = SVector::<f64, 6>::from_column_slice(t.as_slice());
            q_g.push(SVector::<f64, 6>::from_fn(|i, _| {
                q[k][i] + t[i] / sea.spring_stiffness[i]
            }));
            tau.push(t);
        }
        let gear_ratio = SVector::<f64, 6>::from_column_slice(&sea.gear_ratio[0..6]);
        let v_m = diff(&q_g, dt)
            .into_iter()
            .map(|d| d.component_mul(&gear_ratio))
            .collect();
        Ok(FeedforwardPlan {
            t0,
            dt,
            q,
            q_g,
            v_m,
            tau,
            gear_ratio,
        })
    }

    /// Plan for a task-space reference: the joint trajectory is the iterative IK
    /// ([`Ik`], eqs. 2.12–2.13, the one the inverse-dynamics baseline uses for its joint
    /// references) started at `q0` and stepped every `dt` from `t0` to `t_end`
    /// (sample `k + 1` = IK step toward `reference.at(t0 + (k + 1) dt)`), then
    /// [`FeedforwardPlan::from_joint_samples`].
    #[allow(clippy::too_many_arguments)]
    pub fn from_task_reference(
        model: &Model,
        sea: &SeaParams,
        ik_config: &IkConfig,
        q0: &DVector<f64>,
        reference: &dyn TaskReference,
        t0: f64,
        t_end: f64,
        dt: f64,
    ) -> Result<Self> {
        if !(dt.is_finite() && dt > 0.0 && t0.is_finite() && t_end.is_finite() && t_end > t0) {
            return Err(SeaMpcError::InvalidParameter {
                name: "feedforward plan interval".into(),
                reason: format!("t0 = {t0}, t_end = {t_end}, dt = {dt}"),
            });
        }
        let mut ik = Ik::new(model.clone(), ik_config.clone(), q0)?;
        let n = ((t_end - t0) / dt).ceil() as usize;
        let mut qs = Vec::with_capacity(n + 1);
        qs.push(q0.clone());
        for k in 1..=n {
            let r = reference.at(t0 + k as f64 * dt);
            qs.push(ik.step(&r, dt)?.q_des);
        }
        Self::from_joint_samples(model, sea, t0, dt, &qs)
    }

    /// Sample interval (s).
    pub fn sample_interval(&self) -> f64 {
        self.dt
    }

    /// Time of the first and of the last sample (s).
    pub fn time_span(&self) -> (f64, f64) {
        (self.t0, self.t0 + (self.q.len() - 1) as f64 * self.dt)
    }

    /// Linear interpolation of `x` at `t`, held at the ends.
    fn interp(&self, x: &[SVector<f64, 6>], t: f64) -> SVector<f64, 6> {
        let s = ((t - self.t0) / self.dt).max(0.0);
        let last = x.len() - 1;
        let i = (s.floor() as usize).min(last);
        if i == last {
            return x[last];
        }
        let f = s - i as f64;
        x[i] + (x[i + 1] - x[i]) * f
    }

    /// Reference joint positions `q_ref(t)`.
    pub fn joint_position(&self, t: f64) -> SVector<f64, 6> {
        self.interp(&self.q, t)
    }

    /// Reference joint torques `τ_ref(t) = RNEA(q_ref, q̇_ref, q̈_ref)`.
    pub fn joint_torque(&self, t: f64) -> SVector<f64, 6> {
        self.interp(&self.tau, t)
    }

    /// Reference gear positions `q_g,ref(t) = q_ref + k_s⁻¹ τ_ref`.
    pub fn gear_position(&self, t: f64) -> SVector<f64, 6> {
        self.interp(&self.q_g, t)
    }

    /// Reference motor velocities `v_m,ref(t) = r q̇_g,ref(t)` (central differences on the
    /// samples, interpolated; zero outside the plan's time span).
    pub fn motor_velocity(&self, t: f64) -> SVector<f64, 6> {
        let (a, b) = self.time_span();
        if t < a || t > b {
            return SVector::zeros();
        }
        self.interp(&self.v_m, t)
    }

    /// Held motor velocity over `[t, t + h]` that moves the gears from `q_g,ref(t)` to
    /// `q_g,ref(t + h)`: `r (q_g,ref(t + h) − q_g,ref(t)) / h` (`h > 0`).
    pub fn motor_velocity_over(&self, t: f64, h: f64) -> SVector<f64, 6> {
        ((self.gear_position(t + h) - self.gear_position(t)) / h).component_mul(&self.gear_ratio)
    }
}
