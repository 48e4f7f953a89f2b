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
//!
//! [`FeedforwardConfig`] selects how the plan is built: the default is the plan above
//! ("MPC-v_m-ff"); [`FeedforwardConfig::actuator_consistent`] is "MPC-v_m-ff2" (crate
//! README), whose plan stays within the actuator limits (`τ_ref` and `v_m,ref` clipped, the
//! gear position integrated from the clipped motor velocity), adds the joint losses the
//! controller's model knows (none for this crate's MPC) and compensates the first-order
//! lag of the inner motor-velocity loop, `v_m,ref = r (q̇_g + T q̈_g)`.
//!
//! ```
//! use nalgebra::DVector;
//! use sea_mpc::Model;
//! use sea_mpc::feedforward::{FeedforwardConfig, FeedforwardPlan};
//! use sea_mpc::sea::SeaParams;
//! let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/urdf/sea_arm.urdf");
//! let model = Model::from_urdf_file(path)?;
//! let sea = SeaParams::default();
//! // a joint reference that jumps by 0.2 rad on sh_fle after 10 ms (1 ms samples)
//! let q: Vec<DVector<f64>> = (0..100)
//!     .map(|k| DVector::from_vec(vec![0.0, if k < 10 { 0.5 } else { 0.7 }, 1.3, -0.3, 0.0, 0.0]))
//!     .collect();
//! let cfg = FeedforwardConfig::actuator_consistent();
//! let plan = FeedforwardPlan::from_joint_samples_with(&model, &sea, &cfg, 0.0, 1e-3, &q)?;
//! for k in 0..100 {
//!     let t = k as f64 * 1e-3;
//!     assert!(plan.motor_velocity(t).amax() <= 600.0); // sea.max_motor_velocity
//!     assert!(plan.joint_torque(t)[1].abs() <= 40.0); // sea.max_torque
//! }
//! # Ok::<(), sea_mpc::SeaMpcError>(())
//! ```

use crate::dynamics::{self, Data};
use crate::error::{Result, SeaMpcError, check_vec};
use crate::ik::{Ik, IkConfig};
use crate::model::Model;
use crate::sea::SeaParams;
use crate::task::TaskReference;
use nalgebra::{DVector, SVector};

/// How a [`FeedforwardPlan`] is built. `Default` = the "MPC-v_m-ff" plan (no limits, no
/// losses, no lag compensation); [`FeedforwardConfig::actuator_consistent`] = "MPC-v_m-ff2".
#[derive(Clone, Debug, PartialEq)]
pub struct FeedforwardConfig {
    /// Clip `τ_ref` to `±SeaParams::max_torque` and `v_m,ref` to
    /// `±SeaParams::max_motor_velocity`, and integrate the plan's gear position from the
    /// clipped motor velocity, `q_g,ref(t + dt) = q_g,ref(t) + dt clip(v_m,ref(t)) / r`.
    /// Without it and without `motor_lag_compensation`, `q_g,ref = q_ref + τ_ref / k_s`
    /// sample by sample.
    pub actuator_limits: bool,
    /// Viscous joint damping (Nm s/rad) the controller's model knows, added to `τ_ref` as
    /// `d q̇_ref`; empty = none (6 entries otherwise).
    pub joint_damping: Vec<f64>,
    /// Coulomb friction (Nm) the controller's model knows, added to `τ_ref` as
    /// `μ tanh(q̇_ref / friction_smoothing)`; empty = none (6 entries otherwise).
    pub joint_friction: Vec<f64>,
    /// Smoothing velocity of the friction term (rad/s, > 0; the plant's default 0.05).
    pub friction_smoothing: f64,
    /// Compensate the first-order motor-velocity loop of `SeaParams` (time constant
    /// `T = 1 / (2π motor_velocity_bandwidth_hz)`): `v_m,ref = r (q̇_g + T q̈_g)` instead of
    /// `r q̇_g` (`q̇_g`, `q̈_g` central differences on the samples). With this or
    /// `actuator_limits` the plan's gear position is the forward sum of the plan's motor
    /// velocity (so the interval reference the MPC uses contains the compensation).
    pub motor_lag_compensation: bool,
}

impl Default for FeedforwardConfig {
    /// The "MPC-v_m-ff" plan of session 4.
    fn default() -> Self {
        FeedforwardConfig {
            actuator_limits: false,
            joint_damping: Vec::new(),
            joint_friction: Vec::new(),
            friction_smoothing: 0.05,
            motor_lag_compensation: false,
        }
    }
}

impl FeedforwardConfig {
    /// The "MPC-v_m-ff2" plan: actuator limits and motor-lag compensation on; no joint
    /// losses, because the MPC's prediction model has no joint damping or friction.
    pub fn actuator_consistent() -> Self {
        FeedforwardConfig {
            actuator_limits: true,
            motor_lag_compensation: true,
            ..Self::default()
        }
    }

    /// Check the loss vectors (empty or 6 finite entries ≥ 0) and the smoothing (> 0).
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("feedforward joint_damping", &self.joint_damping),
            ("feedforward joint_friction", &self.joint_friction),
        ] {
            if !(v.is_empty() || v.len() == 6) {
                return Err(SeaMpcError::InvalidParameter {
                    name: name.into(),
                    reason: format!("{} entries, need 0 or 6", v.len()),
                });
            }
            if let Some((i, x)) = v
                .iter()
                .enumerate()
                .find(|(_, x)| !(x.is_finite() && **x >= 0.0))
            {
                return Err(SeaMpcError::InvalidParameter {
                    name: format!("{name}[{i}]"),
                    reason: format!("{x} must be finite and >= 0"),
                });
            }
        }
        if !(self.friction_smoothing.is_finite() && self.friction_smoothing > 0.0) {
            return Err(SeaMpcError::InvalidParameter {
                name: "feedforward friction_smoothing".into(),
                reason: format!("{} must be > 0", self.friction_smoothing),
            });
        }
        Ok(())
    }
}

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
    config: FeedforwardConfig,
    /// "MPC-v_m-ff3": the prediction step `h` the plan was made consistent with and the
    /// clipped interval input `v_m,ref` on the samples
    /// ([`FeedforwardPlan::discrete_step_consistent`]).
    interval_input: Option<(f64, Vec<SVector<f64, 6>>)>,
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
    /// (6 joints) with the SEA parameters `sea` ([`FeedforwardConfig::default`], the
    /// "MPC-v_m-ff" plan). Needs at least 3 samples, `dt > 0`, finite samples of length 6.
    pub fn from_joint_samples(
        model: &Model,
        sea: &SeaParams,
        t0: f64,
        dt: f64,
        q_samples: &[DVector<f64>],
    ) -> Result<Self> {
        Self::from_joint_samples_with(model, sea, &FeedforwardConfig::default(), t0, dt, q_samples)
    }

    /// [`FeedforwardPlan::from_joint_samples`] built as `config` says (e.g.
    /// [`FeedforwardConfig::actuator_consistent`] for "MPC-v_m-ff2").
    pub fn from_joint_samples_with(
        model: &Model,
        sea: &SeaParams,
        config: &FeedforwardConfig,
        t0: f64,
        dt: f64,
        q_samples: &[DVector<f64>],
    ) -> Result<Self> {
        check_six_joints(model, sea)?;
        config.validate()?;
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
        let v6 = |x: &[f64]| SVector::<f64, 6>::from_column_slice(&x[0..6]);
        let tau_max = v6(&sea.max_torque);
        let vm_max = v6(&sea.max_motor_velocity);
        let ks = v6(&sea.spring_stiffness);
        let gear_ratio = v6(&sea.gear_ratio);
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
            let mut t = SVector::<f64, 6>::from_column_slice(t.as_slice());
            for i in 0..6 {
                if let Some(d) = config.joint_damping.get(i) {
                    t[i] += d * v[k][i];
                }
                if let Some(mu) = config.joint_friction.get(i) {
                    t[i] += mu * (v[k][i] / config.friction_smoothing).tanh();
                }
                if config.actuator_limits {
                    t[i] = t[i].clamp(-tau_max[i], tau_max[i]);
                }
            }
            q_g.push(q[k] + t.component_div(&ks));
            tau.push(t);
        }
        let dq_g = diff(&q_g, dt);
        let mut v_m: Vec<SVector<f64, 6>> = if config.motor_lag_compensation {
            let lag = SVector::<f64, 6>::from_fn(|i, _| {
                1.0 / (2.0 * std::f64::consts::PI * sea.motor_velocity_bandwidth_hz[i])
            });
            let ddq_g = diff(&dq_g, dt);
            dq_g.iter()
                .zip(&ddq_g)
                .map(|(d, dd)| (d + dd.component_mul(&lag)).component_mul(&gear_ratio))
                .collect()
        } else {
            dq_g.iter().map(|d| d.component_mul(&gear_ratio)).collect()
        };
        if config.actuator_limits {
            for vk in v_m.iter_mut() {
                *vk = vk.zip_map(&vm_max, |x, m| x.clamp(-m, m));
            }
        }
        if config.actuator_limits || config.motor_lag_compensation {
            // the gears follow the (clipped, lag-compensated) motor velocity: forward sum
            // on the samples
            for k in 1..q_g.len() {
                q_g[k] = q_g[k - 1] + v_m[k - 1].component_div(&gear_ratio) * dt;
            }
        }
        Ok(FeedforwardPlan {
            t0,
            dt,
            q,
            q_g,
            v_m,
            tau,
            gear_ratio,
            config: config.clone(),
            interval_input: None,
        })
    }

    /// "MPC-v_m-ff3" (crate README, declared definition): the same `q_ref` samples with the
    /// velocity and gear components chosen so that the MPC's own prediction step (one
    /// semi-implicit Euler step of length `h` with the spring implicitness `theta`, see
    /// [`crate::mpc::MpcConfig::spring_implicitness`]) maps the reference state at `t` exactly
    /// onto the one at `t + h`:
    /// `v_k = (q_ref(t) − q_ref(t − h)) / h`, `v_k+1 = (q_ref(t + h) − q_ref(t)) / h`,
    /// `ã = (v_k+1 − v_k) / h`, `τ = clip(RNEA(q_ref, v_k, ã), ±max_torque)`,
    /// `q_g = q_ref + θ h v_k+1 + k_s⁻¹ τ`, and the interval input
    /// `v_m,ref(t) = clip(r (q_g(t + h) − q_g(t)) / h, ±max_motor_velocity)` — the
    /// least-squares input of that step (the input enters only its gear row). The result's
    /// [`FeedforwardPlan::motor_velocity_over`] returns this input for intervals of length
    /// `h` (and the gear-difference formula for any other length);
    /// [`FeedforwardPlan::joint_torque`], [`FeedforwardPlan::gear_position`] and
    /// [`FeedforwardPlan::motor_velocity`] return `τ`, `q_g` and `v_m,ref` of this plan.
    /// `q_ref` is held outside the sample span. Errors: `h` or `theta` not finite / `h ≤ 0`,
    /// `theta` outside `[0, 1]`, wrong model or actuator dimensions.
    pub fn discrete_step_consistent(
        &self,
        model: &Model,
        sea: &SeaParams,
        h: f64,
        theta: f64,
    ) -> Result<Self> {
        check_six_joints(model, sea)?;
        if !(h.is_finite() && h > 0.0) {
            return Err(SeaMpcError::InvalidParameter {
                name: "discrete-step plan interval h".into(),
                reason: format!("{h}: need a finite h > 0"),
            });
        }
        if !(theta.is_finite() && (0.0..=1.0).contains(&theta)) {
            return Err(SeaMpcError::InvalidParameter {
                name: "discrete-step plan spring implicitness theta".into(),
                reason: format!("{theta}: need 0 <= theta <= 1"),
            });
        }
        let v6 = |x: &[f64]| SVector::<f64, 6>::from_column_slice(&x[0..6]);
        let tau_max = v6(&sea.max_torque);
        let vm_max = v6(&sea.max_motor_velocity);
        let ks = v6(&sea.spring_stiffness);
        let gear_ratio = v6(&sea.gear_ratio);
        let mut data = Data::new(model);
        let n = self.q.len();
        let time = |k: usize| self.t0 + k as f64 * self.dt;
        let mut tau = Vec::with_capacity(n);
        let mut q_g = Vec::with_capacity(n);
        for k in 0..n {
            let t = time(k);
            let q = self.q[k];
            let v_k = (q - self.joint_position(t - h)) / h;
            let v_k1 = (self.joint_position(t + h) - q) / h;
            let a = (v_k1 - v_k) / h;
            let t_rnea = dynamics::rnea(
                model,
                &mut data,
                &DVector::from_column_slice(q.as_slice()),
                &DVector::from_column_slice(v_k.as_slice()),
                &DVector::from_column_slice(a.as_slice()),
            )?;
            let tk = SVector::<f64, 6>::from_fn(|i, _| t_rnea[i].clamp(-tau_max[i], tau_max[i]));
            q_g.push(q + v_k1 * (theta * h) + tk.component_div(&ks));
            tau.push(tk);
        }
        let mut plan = FeedforwardPlan {
            t0: self.t0,
            dt: self.dt,
            q: self.q.clone(),
            q_g,
            v_m: Vec::new(),
            tau,
            gear_ratio,
            config: self.config.clone(),
            interval_input: None,
        };
        let u: Vec<SVector<f64, 6>> = (0..n)
            .map(|k| {
                let t = time(k);
                ((plan.gear_position(t + h) - plan.q_g[k]) / h)
                    .component_mul(&gear_ratio)
                    .zip_map(&vm_max, |x, m| x.clamp(-m, m))
            })
            .collect();
        plan.v_m = u.clone();
        plan.interval_input = Some((h, u));
        Ok(plan)
    }

    /// The prediction step `h` this plan was made consistent with
    /// ([`FeedforwardPlan::discrete_step_consistent`], "MPC-v_m-ff3"), if any.
    pub fn discrete_step(&self) -> Option<f64> {
        self.interval_input.as_ref().map(|(h, _)| *h)
    }

    /// Plan for a task-space reference: the joint trajectory is the iterative IK
    /// ([`Ik`], eqs. 2.12–2.13, the one the inverse-dynamics baseline uses for its joint
    /// references) started at `q0` and stepped every `dt` from `t0` to `t_end`
    /// (sample `k + 1` = IK step toward `reference.at(t0 + (k + 1) dt)`), then
    /// [`FeedforwardPlan::from_joint_samples`] ([`FeedforwardConfig::default`]).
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
        Self::from_task_reference_with(
            model,
            sea,
            &FeedforwardConfig::default(),
            ik_config,
            q0,
            reference,
            t0,
            t_end,
            dt,
        )
    }

    /// [`FeedforwardPlan::from_task_reference`] built as `config` says (e.g.
    /// [`FeedforwardConfig::actuator_consistent`] for "MPC-v_m-ff2").
    #[allow(clippy::too_many_arguments)]
    pub fn from_task_reference_with(
        model: &Model,
        sea: &SeaParams,
        config: &FeedforwardConfig,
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
        Self::from_joint_samples_with(model, sea, config, t0, dt, &qs)
    }

    /// How the plan was built.
    pub fn config(&self) -> &FeedforwardConfig {
        &self.config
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

    /// Reference joint torques `τ_ref(t) = RNEA(q_ref, q̇_ref, q̈_ref)` (+ the configured
    /// joint losses, clipped to the torque limits if configured).
    pub fn joint_torque(&self, t: f64) -> SVector<f64, 6> {
        self.interp(&self.tau, t)
    }

    /// Reference gear positions `q_g,ref(t) = q_ref + k_s⁻¹ τ_ref` (with
    /// [`FeedforwardConfig::actuator_limits`] or
    /// [`FeedforwardConfig::motor_lag_compensation`]: the forward sum of the plan's motor
    /// velocities from `q_g,ref(t0) = q_ref(t0) + k_s⁻¹ τ_ref(t0)`).
    pub fn gear_position(&self, t: f64) -> SVector<f64, 6> {
        self.interp(&self.q_g, t)
    }

    /// Reference motor velocities `v_m,ref(t) = r q̇_g,ref(t)` (central differences on the
    /// samples, interpolated; zero outside the plan's time span; `+ r T q̈_g` and clipped
    /// when so configured).
    pub fn motor_velocity(&self, t: f64) -> SVector<f64, 6> {
        let (a, b) = self.time_span();
        if t < a || t > b {
            return SVector::zeros();
        }
        self.interp(&self.v_m, t)
    }

    /// Held motor velocity over `[t, t + h]` that moves the gears from `q_g,ref(t)` to
    /// `q_g,ref(t + h)`: `r (q_g,ref(t + h) − q_g,ref(t)) / h` (`h > 0`). For a plan from
    /// [`FeedforwardPlan::discrete_step_consistent`] and `h` equal to its step: the clipped
    /// least-squares input of that step, interpolated between samples.
    pub fn motor_velocity_over(&self, t: f64, h: f64) -> SVector<f64, 6> {
        if let Some((h0, u)) = &self.interval_input
            && (h - h0).abs() <= 1e-9 * h0
        {
            return self.interp(u, t);
        }
        ((self.gear_position(t + h) - self.gear_position(t)) / h).component_mul(&self.gear_ratio)
    }
}

/// The plans are built for the 6-joint arm: the model and the actuator parameters must
/// both have six joints.
fn check_six_joints(model: &Model, sea: &SeaParams) -> Result<()> {
    if model.nv() != 6 {
        return Err(SeaMpcError::Dimension {
            what: "model joints (feedforward plan needs 6)",
            expected: 6,
            got: model.nv(),
        });
    }
    sea.validate(6)
}
