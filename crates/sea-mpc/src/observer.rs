//! Joint disturbance-torque estimation for offset-free MPC (generalized-momentum observer).
//!
//! The MPC models `M(q) q̈ + b(q, q̇) + g(q) = τ`, with `τ = k_s (q_g − q)` measured from the
//! spring deflection for SEAs. An unmodelled payload, friction or a model error adds a
//! torque `τ_d` that the model does not know:
//! `M q̈ + b + g = τ + τ_d`. With the generalized momentum `p = M(q) q̇` one has
//! `ṗ = τ + τ_d + C(q, q̇)ᵀ q̇ − g(q)`, so the residual
//!
//! `r(t) = K_O ( p(t) − p(t_0) − ∫ (τ + Cᵀ q̇ − g + r) ds ) + r(t_0)`
//!
//! obeys `ṙ = K_O (τ_d − r)`: a first-order low-pass estimate of `τ_d` that needs neither
//! joint accelerations nor a torque command (the measured spring torque is used). The
//! integral is taken with the trapezoidal rule over the controller's samples. `Cᵀ q̇` is
//! computed exactly as `Ṁ q̇ − C q̇`, with `Ṁ q̇ = (∂(M(q) a)/∂q)|_{a = q̇} q̇` from the
//! forward-mode RNEA derivatives (two derivative sweeps and one RNEA per update, a few µs).
//!
//! The MPC then predicts with `τ + r` held constant over its horizon (the standard
//! constant-disturbance model of offset-free MPC), so its steady state is consistent with the
//! measured deflection instead of fighting it.

use crate::dynamics::{self, Data};
use crate::error::{Result, SeaMpcError, check_vec};
use crate::model::Model;
use nalgebra::DVector;

/// Observer parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct ObserverConfig {
    /// Observer gain `K_O` per joint (1/s): bandwidth of the estimate (`ṙ = K_O (τ_d − r)`).
    pub gain: Vec<f64>,
    /// If the first measured state is at rest (`|q̇| < rest_velocity`), start from the static
    /// estimate `r_0 = g(q) − τ` (the torque the springs hold beyond the modelled gravity)
    /// instead of `r_0 = 0`.
    pub static_init: bool,
    /// Velocity below which the first sample counts as "at rest" (rad/s).
    pub rest_velocity: f64,
    /// Limit on `|r_i|` per joint (Nm): the estimate is clamped to it (a safety bound, e.g.
    /// the actuator torque limit).
    pub max_estimate: Vec<f64>,
}

impl ObserverConfig {
    /// `K_O = 25 1/s` on every joint (time constant 40 ms, well below the 0.5 s MPC horizon and
    /// above the 2 s pick-and-place motions), static initialisation, estimate bounded by
    /// `max_torque`.
    pub fn new(max_torque: &[f64]) -> Self {
        ObserverConfig {
            gain: vec![25.0; max_torque.len()],
            static_init: true,
            rest_velocity: 1e-3,
            max_estimate: max_torque.to_vec(),
        }
    }

    fn validate(&self, n: usize) -> Result<()> {
        for (name, a) in [
            ("observer gain", &self.gain),
            ("max_estimate", &self.max_estimate),
        ] {
            if a.len() != n {
                return Err(SeaMpcError::InvalidParameter {
                    name: name.into(),
                    reason: format!("has {} entries, the model has {n} joints", a.len()),
                });
            }
            if let Some((i, v)) = a
                .iter()
                .enumerate()
                .find(|(_, v)| !(v.is_finite() && **v > 0.0))
            {
                return Err(SeaMpcError::InvalidParameter {
                    name: format!("{name}[{i}]"),
                    reason: format!("{v} must be finite and > 0"),
                });
            }
        }
        if !(self.rest_velocity.is_finite() && self.rest_velocity >= 0.0) {
            return Err(SeaMpcError::InvalidParameter {
                name: "rest_velocity".into(),
                reason: format!("{} must be finite and >= 0", self.rest_velocity),
            });
        }
        Ok(())
    }
}

/// Generalized-momentum disturbance observer (see the module docs).
#[derive(Clone, Debug)]
pub struct MomentumObserver {
    model: Model,
    data: Data,
    config: ObserverConfig,
    /// `(t, p, β)` of the previous sample, `β = τ + Cᵀ q̇ − g`.
    last: Option<(f64, DVector<f64>, DVector<f64>)>,
    r: DVector<f64>,
}

impl MomentumObserver {
    /// New observer for `model` (the controller's model).
    pub fn new(model: Model, config: ObserverConfig) -> Result<Self> {
        config.validate(model.nv())?;
        let n = model.nv();
        Ok(MomentumObserver {
            data: Data::new(&model),
            model,
            config,
            last: None,
            r: DVector::zeros(n),
        })
    }

    /// Current estimate of the unmodelled joint torque `τ_d` (Nm).
    pub fn estimate(&self) -> &DVector<f64> {
        &self.r
    }

    /// Forget the history (the next sample re-initialises).
    pub fn reset(&mut self) {
        self.last = None;
        self.r.fill(0.0);
    }

    /// `(p, β)` at a state: momentum `M q̇` and `τ + Cᵀ q̇ − g`.
    fn momentum_terms(
        &mut self,
        q: &DVector<f64>,
        v: &DVector<f64>,
        tau: &DVector<f64>,
    ) -> Result<(DVector<f64>, DVector<f64>, DVector<f64>)> {
        let n = self.model.nv();
        let z = DVector::zeros(n);
        // ∂g/∂q and g
        dynamics::rnea_derivatives(&self.model, &mut self.data, q, &z, &z)?;
        let g = self.data.tau.clone();
        let dg = self.data.dtau_dq.clone();
        // ∂(M a + g)/∂q at a = v  →  Ṁ v = (that − ∂g/∂q) v
        dynamics::rnea_derivatives(&self.model, &mut self.data, q, &z, v)?;
        let mdot_v = (&self.data.dtau_dq - dg) * v;
        let p = &self.data.tau - &g; // M v
        let cv = dynamics::coriolis(&self.model, &mut self.data, q, v)?;
        let beta = tau + mdot_v - cv - &g;
        Ok((p, beta, g))
    }

    /// Feed one measurement: time `t`, joint state `(q, q̇)` and measured joint torque `τ`
    /// (the spring torque `k_s (q_g − q)` for an SEA). Returns the updated estimate.
    pub fn update(
        &mut self,
        t: f64,
        q: &DVector<f64>,
        v: &DVector<f64>,
        tau: &DVector<f64>,
    ) -> Result<&DVector<f64>> {
        let n = self.model.nv();
        check_vec("observer q", q.as_slice(), n)?;
        check_vec("observer v", v.as_slice(), n)?;
        check_vec("observer tau", tau.as_slice(), n)?;
        if !t.is_finite() {
            return Err(SeaMpcError::NonFinite {
                what: "observer time",
                index: 0,
            });
        }
        let (p, beta, g) = self.momentum_terms(q, v, tau)?;
        match self.last.take() {
            Some((t0, p0, beta0)) if t > t0 => {
                let h = t - t0;
                // r⁺ = r + K_O (Δp − h (β̄ + r)), trapezoidal β̄ (explicit in r: stable for
                // K_O h < 2)
                for i in 0..n {
                    let db = 0.5 * (beta0[i] + beta[i]);
                    let k = self.config.gain[i];
                    let ri = self.r[i] + k * ((p[i] - p0[i]) - h * (db + self.r[i]));
                    let m = self.config.max_estimate[i];
                    self.r[i] = ri.clamp(-m, m);
                }
            }
            Some(_) => {
                // repeated or out-of-order sample: keep the estimate, restart the integral
            }
            None => {
                if self.config.static_init && v.amax() < self.config.rest_velocity {
                    for i in 0..n {
                        let m = self.config.max_estimate[i];
                        self.r[i] = (g[i] - tau[i]).clamp(-m, m);
                    }
                } else {
                    self.r.fill(0.0);
                }
            }
        }
        self.last = Some((t, p, beta));
        Ok(&self.r)
    }
}
