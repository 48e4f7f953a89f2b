//! Series-elastic actuator parameters and the SEA arm plant simulator (eq. 3.1).
//!
//! Per joint: spring torque `τ = k_s (q_g − q)`, gear velocity `q̇_g = v_m / r`, and an
//! inner motor-velocity loop modelled as a first-order lag of bandwidth `f_b`
//! (`v̇_m = 2π f_b (sat(v_m,cmd) − v_m)`). In torque mode (used by the inverse-dynamics
//! baseline and MPC-τ) a torque loop on top commands
//! `v_m,cmd = r (q̇ + 2π f_τ (τ_des − τ) / k_s)`, so the torque follows the command with
//! finite bandwidth and cannot jump. Link-side viscous damping and a smooth Coulomb
//! friction act on the joints. The arm (optionally with a payload the controller does not
//! know) follows eq. 2.4 with the spring torques as input; the state
//! `(q, q̇, q_g, v_m)` is integrated with classical RK4 at a fixed step (1 kHz default).

use crate::dynamics::{self, Data};
use crate::error::{Result, SeaMpcError, check_vec};
use crate::model::Model;
use nalgebra::DVector;
use serde::Deserialize;

/// Per-joint SEA parameters (defaults: `fixtures/urdf/sea_arm.sea.toml`, eq. 3.13).
#[derive(Clone, Debug, Deserialize, PartialEq)]
pub struct SeaParams {
    /// Joint names the arrays refer to (URDF order).
    #[serde(default)]
    pub joints: Vec<String>,
    /// Spring stiffness `k_s` (Nm/rad).
    pub spring_stiffness: Vec<f64>,
    /// Gear ratio `r`.
    pub gear_ratio: Vec<f64>,
    /// Motor velocity limit (rad/s) (motor side).
    pub max_motor_velocity: Vec<f64>,
    /// Joint torque limit (Nm); the drive stops winding the spring further beyond it.
    pub max_torque: Vec<f64>,
    /// Bandwidth of the inner motor-velocity loop (Hz).
    pub motor_velocity_bandwidth_hz: Vec<f64>,
    /// Viscous link damping (Nm s/rad).
    pub joint_damping: Vec<f64>,
    /// Coulomb friction (Nm).
    pub joint_friction: Vec<f64>,
    /// Bandwidth of the torque loop used in torque mode (Hz).
    #[serde(default = "default_torque_bw")]
    pub torque_bandwidth_hz: f64,
}

fn default_torque_bw() -> f64 {
    30.0
}

impl Default for SeaParams {
    /// The values of `fixtures/urdf/sea_arm.sea.toml` (k_s of eq. 3.13).
    fn default() -> Self {
        SeaParams {
            joints: ["sh_rot", "sh_fle", "el_fle", "wr_fle", "wr_rot", "wr_pro"]
                .map(String::from)
                .to_vec(),
            spring_stiffness: vec![433.0, 433.0, 433.0, 166.0, 166.0, 166.0],
            gear_ratio: vec![50.0; 6],
            max_motor_velocity: vec![600.0; 6],
            max_torque: vec![40.0, 40.0, 40.0, 12.0, 12.0, 12.0],
            motor_velocity_bandwidth_hz: vec![80.0; 6],
            joint_damping: vec![0.05, 0.05, 0.05, 0.02, 0.02, 0.02],
            joint_friction: vec![0.2, 0.2, 0.2, 0.08, 0.08, 0.08],
            torque_bandwidth_hz: default_torque_bw(),
        }
    }
}

impl SeaParams {
    /// Parse the side-car TOML format of `fixtures/urdf/sea_arm.sea.toml`.
    pub fn from_toml_str(text: &str) -> Result<SeaParams> {
        let p: SeaParams = toml::from_str(text).map_err(|e| SeaMpcError::InvalidParameter {
            name: "sea toml".into(),
            reason: e.to_string(),
        })?;
        Ok(p)
    }

    /// Number of actuated joints.
    pub fn n(&self) -> usize {
        self.spring_stiffness.len()
    }

    /// Check lengths against `n` and signs of every entry.
    pub fn validate(&self, n: usize) -> Result<()> {
        let arrays: [(&str, &Vec<f64>, bool); 7] = [
            ("spring_stiffness", &self.spring_stiffness, true),
            ("gear_ratio", &self.gear_ratio, true),
            ("max_motor_velocity", &self.max_motor_velocity, true),
            ("max_torque", &self.max_torque, true),
            (
                "motor_velocity_bandwidth_hz",
                &self.motor_velocity_bandwidth_hz,
                true,
            ),
            ("joint_damping", &self.joint_damping, false),
            ("joint_friction", &self.joint_friction, false),
        ];
        for (name, a, strict) in arrays {
            if a.len() != n {
                return Err(SeaMpcError::InvalidParameter {
                    name: name.into(),
                    reason: format!("has {} entries, the model has {n} joints", a.len()),
                });
            }
            if let Some((i, v)) = a
                .iter()
                .enumerate()
                .find(|(_, v)| !(v.is_finite() && (**v > 0.0 || (!strict && **v >= 0.0))))
            {
                return Err(SeaMpcError::InvalidParameter {
                    name: format!("{name}[{i}]"),
                    reason: format!("{v} must be {}", if strict { "> 0" } else { ">= 0" }),
                });
            }
        }
        if !(self.torque_bandwidth_hz.is_finite() && self.torque_bandwidth_hz > 0.0) {
            return Err(SeaMpcError::InvalidParameter {
                name: "torque_bandwidth_hz".into(),
                reason: "must be > 0".into(),
            });
        }
        Ok(())
    }
}

/// Command sent to the actuators (held constant between control updates).
#[derive(Clone, Debug, PartialEq)]
pub enum ActuatorCommand {
    /// Motor velocities `v_m` (rad/s) (MPC-v_m).
    MotorVelocity(DVector<f64>),
    /// Desired joint torques (Nm), tracked by the actuator torque loop (ID, MPC-τ).
    Torque(DVector<f64>),
}

/// Full plant state.
#[derive(Clone, Debug, PartialEq)]
pub struct PlantState {
    /// Joint positions.
    pub q: DVector<f64>,
    /// Joint velocities.
    pub v: DVector<f64>,
    /// Gear (spring input) positions.
    pub q_g: DVector<f64>,
    /// Actual motor velocities.
    pub v_m: DVector<f64>,
}

impl PlantState {
    /// Rest state at `q` with relaxed springs... except for gravity: the gear positions are
    /// pre-loaded so that the spring torques hold `g(q)`.
    pub fn at_rest(model: &Model, params: &SeaParams, q: &DVector<f64>) -> Result<PlantState> {
        let mut d = Data::new(model);
        let g = dynamics::gravity(model, &mut d, q)?;
        let n = model.nv();
        let q_g = DVector::from_fn(n, |i, _| q[i] + g[i] / params.spring_stiffness[i]);
        Ok(PlantState {
            q: q.clone(),
            v: DVector::zeros(n),
            q_g,
            v_m: DVector::zeros(n),
        })
    }

    /// Spring torques `k_s (q_g − q)`.
    pub fn spring_torque(&self, params: &SeaParams) -> DVector<f64> {
        DVector::from_fn(self.q.len(), |i, _| {
            params.spring_stiffness[i] * (self.q_g[i] - self.q[i])
        })
    }
}

/// Simulator of an SEA arm; the plant model may differ from the controller's (payload).
#[derive(Clone, Debug)]
pub struct SeaPlant {
    model: Model,
    data: Data,
    params: SeaParams,
    /// Current state.
    pub state: PlantState,
    /// Simulated time (s).
    pub time: f64,
    /// Integrator step (s) (≤ 1 ms).
    pub dt: f64,
    /// Smoothing velocity of the Coulomb friction `μ tanh(v / v_eps)` (rad/s) (default 0.05;
    /// much smaller values make the friction term too stiff for RK4 at 1 kHz).
    pub friction_eps: f64,
}

impl SeaPlant {
    /// New simulator; `dt` must be in (0, 1e-3].
    pub fn new(model: Model, params: SeaParams, state: PlantState, dt: f64) -> Result<SeaPlant> {
        let n = model.nv();
        params.validate(n)?;
        if !(dt > 0.0 && dt <= 1e-3) {
            return Err(SeaMpcError::InvalidParameter {
                name: "dt".into(),
                reason: format!("{dt} not in (0, 1e-3]"),
            });
        }
        for (what, x) in [
            ("q", &state.q),
            ("v", &state.v),
            ("q_g", &state.q_g),
            ("v_m", &state.v_m),
        ] {
            check_vec(what, x.as_slice(), n)?;
        }
        let data = Data::new(&model);
        Ok(SeaPlant {
            model,
            data,
            params,
            state,
            time: 0.0,
            dt,
            friction_eps: 0.05,
        })
    }

    /// The plant's (true) model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The actuator parameters.
    pub fn params(&self) -> &SeaParams {
        &self.params
    }

    /// Time derivative of the state `(q, v, q_g, v_m)` under `cmd`.
    fn deriv(&mut self, x: &[f64], cmd: &ActuatorCommand, out: &mut [f64]) -> Result<()> {
        let n = self.model.nv();
        let p = &self.params;
        let q = DVector::from_column_slice(&x[0..n]);
        let v = DVector::from_column_slice(&x[n..2 * n]);
        let mut tau = DVector::zeros(n);
        let mut vm_dot = vec![0.0; n];
        for i in 0..n {
            let qg = x[2 * n + i];
            let vm = x[3 * n + i];
            let ts = p.spring_stiffness[i] * (qg - q[i]);
            tau[i] = ts
                - p.joint_damping[i] * v[i]
                - p.joint_friction[i] * (v[i] / self.friction_eps).tanh();
            let mut vcmd = match cmd {
                ActuatorCommand::MotorVelocity(u) => u[i],
                ActuatorCommand::Torque(t) => {
                    let wt = 2.0 * std::f64::consts::PI * p.torque_bandwidth_hz;
                    let td = t[i].clamp(-p.max_torque[i], p.max_torque[i]);
                    p.gear_ratio[i] * (v[i] + wt * (td - ts) / p.spring_stiffness[i])
                }
            };
            vcmd = vcmd.clamp(-p.max_motor_velocity[i], p.max_motor_velocity[i]);
            // torque limit: the drive does not wind the spring further beyond max_torque
            if (ts >= p.max_torque[i] && vcmd > 0.0) || (ts <= -p.max_torque[i] && vcmd < 0.0) {
                vcmd = 0.0;
            }
            let wb = 2.0 * std::f64::consts::PI * p.motor_velocity_bandwidth_hz[i];
            vm_dot[i] = wb * (vcmd - vm);
            out[2 * n + i] = vm / p.gear_ratio[i];
            out[3 * n + i] = vm_dot[i];
        }
        let a = dynamics::aba(&self.model, &mut self.data, &q, &v, &tau)?;
        for i in 0..n {
            out[i] = v[i];
            out[n + i] = a[i];
        }
        Ok(())
    }

    /// Advance by `duration` seconds holding `cmd` (RK4 steps of at most `dt`).
    /// Returns `Err` (state unchanged) if the command is malformed or the state would become
    /// non-finite.
    pub fn step(&mut self, cmd: &ActuatorCommand, duration: f64) -> Result<()> {
        let n = self.model.nv();
        match cmd {
            ActuatorCommand::MotorVelocity(u) => {
                check_vec("motor velocity command", u.as_slice(), n)?
            }
            ActuatorCommand::Torque(t) => check_vec("torque command", t.as_slice(), n)?,
        }
        if !(duration.is_finite() && duration >= 0.0) {
            return Err(SeaMpcError::InvalidParameter {
                name: "duration".into(),
                reason: format!("{duration}"),
            });
        }
        let steps = (duration / self.dt).ceil().max(1.0) as usize;
        let h = duration / steps as f64;
        let mut x: Vec<f64> = [
            &self.state.q,
            &self.state.v,
            &self.state.q_g,
            &self.state.v_m,
        ]
        .iter()
        .flat_map(|v| v.iter().copied())
        .collect();
        let m = x.len();
        let (mut k1, mut k2, mut k3, mut k4, mut xt) = (
            vec![0.0; m],
            vec![0.0; m],
            vec![0.0; m],
            vec![0.0; m],
            vec![0.0; m],
        );
        for _ in 0..steps {
            self.deriv(&x, cmd, &mut k1)?;
            for j in 0..m {
                xt[j] = x[j] + 0.5 * h * k1[j];
            }
            self.deriv(&xt, cmd, &mut k2)?;
            for j in 0..m {
                xt[j] = x[j] + 0.5 * h * k2[j];
            }
            self.deriv(&xt, cmd, &mut k3)?;
            for j in 0..m {
                xt[j] = x[j] + h * k3[j];
            }
            self.deriv(&xt, cmd, &mut k4)?;
            for j in 0..m {
                x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
            }
            if let Some(i) = x.iter().position(|v| !v.is_finite()) {
                return Err(SeaMpcError::Diverged(format!(
                    "plant state entry {i} became non-finite at t = {:.4} s",
                    self.time
                )));
            }
        }
        self.state.q.copy_from_slice(&x[0..n]);
        self.state.v.copy_from_slice(&x[n..2 * n]);
        self.state.q_g.copy_from_slice(&x[2 * n..3 * n]);
        self.state.v_m.copy_from_slice(&x[3 * n..4 * n]);
        self.time += duration;
        Ok(())
    }

    /// Total mechanical energy: link kinetic + gravitational potential + spring energy.
    pub fn energy(&mut self) -> Result<f64> {
        let s = &self.state;
        let m = dynamics::crba(&self.model, &mut self.data, &s.q)?.clone();
        let kin = 0.5 * (s.v.transpose() * &m * &s.v)[(0, 0)];
        let pot = dynamics::potential_energy(&self.model, &mut self.data, &s.q)?;
        let spring: f64 = (0..s.q.len())
            .map(|i| 0.5 * self.params.spring_stiffness[i] * (s.q_g[i] - s.q[i]).powi(2))
            .sum();
        Ok(kin + pot + spring)
    }
}
