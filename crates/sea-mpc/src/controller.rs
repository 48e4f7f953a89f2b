//! One `Controller` interface (state in, command out) for the three controllers of
//! chapter 3 — the inverse-dynamics task-space PID baseline, MPC-τ and MPC-v_m — and the
//! joint-space stiffness each one adds (§3.4, eqs. 3.9–3.16).

use crate::dynamics::{self, Data};
use crate::error::{Result, SeaMpcError, check_vec};
use crate::feedforward::FeedforwardPlan;
use crate::ik::{Ik, IkConfig, pinv_thresholded};
use crate::model::Model;
use crate::mpc::{MpcConfig, MpcKind, MpcStatus, MpcTau, MpcVm};
use crate::observer::{MomentumObserver, ObserverConfig};
use crate::sea::{ActuatorCommand, PlantState, SeaParams};
use crate::task::{TaskRef, TaskReference, orientation_error};
use nalgebra::{DMatrix, DVector, SMatrix, SVector, Vector6};

/// Health of a controller update.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ControlStatus {
    /// Normal operation.
    Ok,
    /// The solver diverged; the command is a safe hold (zero motor velocity, or gravity
    /// compensation with damping for torque control).
    Diverged,
}

/// Command and status of one update.
#[derive(Clone, Debug)]
pub struct ControlOutput {
    /// Actuator command to hold until the next update.
    pub command: ActuatorCommand,
    /// Status.
    pub status: ControlStatus,
}

/// A controller: measured plant state and reference in, actuator command out.
pub trait Controller {
    /// Short name ("inverse dynamics", "MPC tau", "MPC v_m").
    fn name(&self) -> &'static str;
    /// Compute the command at time `t`.
    fn update(
        &mut self,
        t: f64,
        state: &PlantState,
        reference: &dyn TaskReference,
    ) -> Result<ControlOutput>;
    /// Joint-space stiffness added by the controller at its last update (Nm/rad), i.e.
    /// `K_q − k_s` for motor-velocity control (eq. 3.12) and `K_q` of eq. 3.11 for torque
    /// control (added to the stiffness of the torque loop).
    fn added_stiffness(
        &mut self,
        t: f64,
        state: &PlantState,
        reference: &dyn TaskReference,
    ) -> Result<SMatrix<f64, 6, 6>>;
}

/// Joint-level PD on the wrist joints (eq. 3.10).
#[derive(Clone, Debug, PartialEq)]
pub struct JointPd {
    /// `k_P` per joint (Nm/rad) (zero = no feedback on that joint).
    pub kp: [f64; 6],
    /// `k_D` per joint (Nm s/rad).
    pub kd: [f64; 6],
}

impl Default for JointPd {
    /// PD on the three wrist joints only: `k_P = 20 Nm/rad`, `k_D = 0.5 Nm s/rad` (the
    /// dissertation does not list its wrist gains; these are this crate's choice).
    fn default() -> Self {
        JointPd {
            kp: [0.0, 0.0, 0.0, 20.0, 20.0, 20.0],
            kd: [0.0, 0.0, 0.0, 0.5, 0.5, 0.5],
        }
    }
}

/// Parameters of the inverse-dynamics baseline.
#[derive(Clone, Debug, PartialEq)]
pub struct IdConfig {
    /// Task-space PID gains (Table A.1): position entries first, then rotation.
    pub kp: [f64; 6],
    /// Integral gains (Table A.1).
    pub ki: [f64; 6],
    /// Derivative gains (Table A.1).
    pub kd: [f64; 6],
    /// Joint-level wrist PD (eq. 3.10).
    pub joint_pd: JointPd,
    /// IK used for the joint references of the PD.
    pub ik: IkConfig,
    /// Singular-value threshold for solving eq. 3.3.
    pub sigma_min: f64,
}

impl Default for IdConfig {
    fn default() -> Self {
        IdConfig {
            kp: [150.0, 150.0, 150.0, 50.0, 50.0, 50.0],
            ki: [15.0, 15.0, 15.0, 1.0, 1.0, 1.0],
            kd: [5.0, 5.0, 5.0, 1.0, 1.0, 1.0],
            joint_pd: JointPd::default(),
            ik: IkConfig::default(),
            sigma_min: 1e-3,
        }
    }
}

/// Task-space inverse-dynamics PID baseline (eqs. 3.2–3.3, 3.10, 2.5–2.6).
#[derive(Clone, Debug)]
pub struct InverseDynamics {
    model: Model,
    data: Data,
    config: IdConfig,
    frame: usize,
    ik: Ik,
    integral: Vector6<f64>,
    last_t: Option<f64>,
    jac: DMatrix<f64>,
    djac: DMatrix<f64>,
    last_ik: (DVector<f64>, DVector<f64>),
}

impl InverseDynamics {
    /// New baseline controller starting at posture `q0`.
    pub fn new(model: Model, config: IdConfig, q0: &DVector<f64>) -> Result<Self> {
        if model.nv() != 6 {
            return Err(SeaMpcError::Dimension {
                what: "model joints",
                expected: 6,
                got: model.nv(),
            });
        }
        let frame = model.frame_id(&config.ik.ee_frame)?;
        let ik = Ik::new(model.clone(), config.ik.clone(), q0)?;
        Ok(InverseDynamics {
            data: Data::new(&model),
            frame,
            ik,
            integral: Vector6::zeros(),
            last_t: None,
            jac: DMatrix::zeros(6, 6),
            djac: DMatrix::zeros(6, 6),
            last_ik: (q0.clone(), DVector::zeros(6)),
            model,
            config,
        })
    }

    /// Feed-forward torque `τ_ff` of eq. 3.3 (task PID + feedback linearisation) for a given
    /// state, reference and integral state (no joint PD).
    pub fn feedforward(
        &mut self,
        q: &DVector<f64>,
        v: &DVector<f64>,
        r: &TaskRef,
        integral: &Vector6<f64>,
    ) -> Result<DVector<f64>> {
        dynamics::forward_kinematics_vel(&self.model, &mut self.data, q, v)?;
        dynamics::frame_jacobian(&self.model, &self.data, self.frame, &mut self.jac)?;
        dynamics::frame_jacobian_time_variation(
            &self.model,
            &self.data,
            self.frame,
            &mut self.djac,
        )?;
        let pl = dynamics::frame_placement(&self.model, &self.data, self.frame);
        let ep = r.position - pl.trans;
        let eo = orientation_error(&r.rotation, &pl.rot);
        let e = Vector6::new(ep.x, ep.y, ep.z, eo.x, eo.y, eo.z);
        let w = &self.jac * v;
        let ew = r.twist - Vector6::from_iterator(w.iter().copied());
        let c = &self.config;
        let acc = Vector6::from_fn(|i, _| {
            r.accel[i] + c.kd[i] * ew[i] + c.kp[i] * e[i] + c.ki[i] * integral[i]
        });
        let rhs = DVector::from_iterator(6, acc.iter().copied()) - &self.djac * v;
        let (jp, _) = pinv_thresholded(&self.jac, c.sigma_min);
        let qdd = jp * rhs;
        Ok(dynamics::rnea(&self.model, &mut self.data, q, v, &qdd)?.clone())
    }

    fn task_error(&mut self, q: &DVector<f64>, r: &TaskRef) -> Result<Vector6<f64>> {
        dynamics::forward_kinematics(&self.model, &mut self.data, q)?;
        let pl = dynamics::frame_placement(&self.model, &self.data, self.frame);
        let ep = r.position - pl.trans;
        let eo = orientation_error(&r.rotation, &pl.rot);
        Ok(Vector6::new(ep.x, ep.y, ep.z, eo.x, eo.y, eo.z))
    }
}

impl Controller for InverseDynamics {
    fn name(&self) -> &'static str {
        "inverse dynamics"
    }

    fn update(
        &mut self,
        t: f64,
        s: &PlantState,
        reference: &dyn TaskReference,
    ) -> Result<ControlOutput> {
        check_vec("q", s.q.as_slice(), 6)?;
        check_vec("v", s.v.as_slice(), 6)?;
        let r = reference.at(t);
        let dt = self.last_t.map(|t0| t - t0).unwrap_or(0.0);
        self.last_t = Some(t);
        let e = self.task_error(&s.q, &r)?;
        if dt > 0.0 {
            self.integral += e * dt;
        }
        let integral = self.integral;
        let mut tau = self.feedforward(&s.q, &s.v, &r, &integral)?;
        let (qd, vd) = if dt > 0.0 {
            let st = self.ik.step(&r, dt)?;
            (st.q_des, st.v_des)
        } else {
            (self.ik.q().clone(), DVector::zeros(6))
        };
        let pd = &self.config.joint_pd;
        for i in 0..6 {
            tau[i] += pd.kp[i] * (qd[i] - s.q[i]) + pd.kd[i] * (vd[i] - s.v[i]);
        }
        self.last_ik = (qd, vd);
        if tau.iter().any(|x| !x.is_finite()) {
            let g = dynamics::gravity(&self.model, &mut self.data, &s.q)?;
            return Ok(ControlOutput {
                command: ActuatorCommand::Torque(g),
                status: ControlStatus::Diverged,
            });
        }
        Ok(ControlOutput {
            command: ActuatorCommand::Torque(tau),
            status: ControlStatus::Ok,
        })
    }

    /// Eq. 3.11: `−∂τ_ff/∂q` by central differences (step 1e-6) plus the wrist `k_P`.
    fn added_stiffness(
        &mut self,
        t: f64,
        s: &PlantState,
        reference: &dyn TaskReference,
    ) -> Result<SMatrix<f64, 6, 6>> {
        let r = reference.at(t);
        let integral = self.integral;
        let h = 1e-6;
        let mut k = SMatrix::<f64, 6, 6>::zeros();
        for j in 0..6 {
            let mut qp = s.q.clone();
            let mut qm = s.q.clone();
            qp[j] += h;
            qm[j] -= h;
            let tp = self.feedforward(&qp, &s.v, &r, &integral)?;
            let tm = self.feedforward(&qm, &s.v, &r, &integral)?;
            for i in 0..6 {
                k[(i, j)] = -(tp[i] - tm[i]) / (2.0 * h);
            }
        }
        for i in 0..6 {
            k[(i, i)] += self.config.joint_pd.kp[i];
        }
        Ok(k)
    }
}

/// MPC with torque input plus joint-level wrist PD toward the MPC's predicted state.
#[derive(Clone, Debug)]
pub struct MpcTauController {
    /// The MPC.
    pub mpc: MpcTau,
    /// Wrist PD (eq. 3.10).
    pub joint_pd: JointPd,
    /// Control period δt (s) (for the PD reference).
    pub period: f64,
    model: Model,
    data: Data,
    sea: SeaParams,
    observer: Option<MomentumObserver>,
    last_gain: SMatrix<f64, 6, 12>,
}

impl MpcTauController {
    /// New MPC-τ controller for control period `period`.
    pub fn new(
        model: Model,
        sea: SeaParams,
        config: MpcConfig,
        joint_pd: JointPd,
        period: f64,
    ) -> Result<Self> {
        let mpc = MpcTau::new(model.clone(), sea.clone(), MpcKind::Torque, config)?;
        Ok(MpcTauController {
            mpc,
            joint_pd,
            period,
            data: Data::new(&model),
            model,
            sea,
            observer: None,
            last_gain: SMatrix::zeros(),
        })
    }

    /// Make the MPC offset-free: estimate the unmodelled joint torque from the measured
    /// spring torque with a [`MomentumObserver`] and feed it to the prediction model
    /// ([`crate::mpc::Mpc::set_disturbance`]) at every update.
    pub fn with_disturbance_observer(mut self, config: ObserverConfig) -> Result<Self> {
        self.observer = Some(MomentumObserver::new(self.model.clone(), config)?);
        Ok(self)
    }

    /// Current disturbance estimate (zero without an observer).
    pub fn disturbance_estimate(&self) -> SVector<f64, 6> {
        *self.mpc.disturbance()
    }
}

/// Feed the observer (if any) with the measured state and spring torque, and hand its
/// estimate to the MPC.
fn observe<const NX: usize>(
    observer: &mut Option<MomentumObserver>,
    mpc: &mut crate::mpc::Mpc<NX>,
    sea: &SeaParams,
    t: f64,
    s: &PlantState,
) -> Result<()> {
    if let Some(obs) = observer {
        check_vec("q_g", s.q_g.as_slice(), 6)?;
        let tau = s.spring_torque(sea);
        let r = obs.update(t, &s.q, &s.v, &tau)?;
        let d = SVector::<f64, 6>::from_fn(|i, _| r[i]);
        mpc.set_disturbance(&d)?;
    }
    Ok(())
}

impl Controller for MpcTauController {
    fn name(&self) -> &'static str {
        "MPC tau"
    }

    fn update(
        &mut self,
        t: f64,
        s: &PlantState,
        reference: &dyn TaskReference,
    ) -> Result<ControlOutput> {
        check_vec("q", s.q.as_slice(), 6)?;
        check_vec("v", s.v.as_slice(), 6)?;
        observe(&mut self.observer, &mut self.mpc, &self.sea, t, s)?;
        let x = SVector::<f64, 12>::from_fn(|i, _| if i < 6 { s.q[i] } else { s.v[i - 6] });
        let out = self.mpc.update(t, &x, reference)?;
        if out.status == MpcStatus::Diverged {
            let mut g = dynamics::gravity(&self.model, &mut self.data, &s.q)?;
            for i in 0..6 {
                g[i] -= 2.0 * s.v[i];
            }
            return Ok(ControlOutput {
                command: ActuatorCommand::Torque(g),
                status: ControlStatus::Diverged,
            });
        }
        self.last_gain = out.gain;
        let xs = self.mpc.predicted_states();
        let f = (self.period / self.mpc.node_dt()).min(1.0);
        let xr = xs[0] + (xs[1] - xs[0]) * f;
        let tau = DVector::from_fn(6, |i, _| {
            out.u0[i]
                + self.joint_pd.kp[i] * (xr[i] - s.q[i])
                + self.joint_pd.kd[i] * (xr[6 + i] - s.v[i])
        });
        Ok(ControlOutput {
            command: ActuatorCommand::Torque(tau),
            status: ControlStatus::Ok,
        })
    }

    /// `−∂τ/∂q = −L_q + k_P` with `L_q` the position block of the LQR gain (§3.4).
    fn added_stiffness(
        &mut self,
        _t: f64,
        _s: &PlantState,
        _r: &dyn TaskReference,
    ) -> Result<SMatrix<f64, 6, 6>> {
        let mut k = -self.last_gain.fixed_view::<6, 6>(0, 0).into_owned();
        for i in 0..6 {
            k[(i, i)] += self.joint_pd.kp[i];
        }
        Ok(k)
    }
}

/// MPC with motor-velocity input (no joint-level gains).
#[derive(Clone, Debug)]
pub struct MpcVmController {
    /// The MPC.
    pub mpc: MpcVm,
    /// Control period δt (s) used in eq. 3.12.
    pub period: f64,
    sea: SeaParams,
    observer: Option<MomentumObserver>,
    last_gain: SMatrix<f64, 6, 18>,
}

impl MpcVmController {
    /// New MPC-v_m controller for control period `period`.
    pub fn new(model: Model, sea: SeaParams, config: MpcConfig, period: f64) -> Result<Self> {
        let mpc = MpcVm::new(model, sea.clone(), MpcKind::MotorVelocity, config)?;
        Ok(MpcVmController {
            mpc,
            period,
            sea,
            observer: None,
            last_gain: SMatrix::zeros(),
        })
    }

    /// Make the MPC offset-free: estimate the unmodelled joint torque from the measured
    /// spring deflection with a [`MomentumObserver`] on `model` and feed it to the prediction
    /// model ([`crate::mpc::Mpc::set_disturbance`]) at every update. This is what keeps
    /// MPC-v_m accurate with an unmodelled payload (see the crate README).
    pub fn with_disturbance_observer(
        mut self,
        model: Model,
        config: ObserverConfig,
    ) -> Result<Self> {
        self.observer = Some(MomentumObserver::new(model, config)?);
        Ok(self)
    }

    /// Current disturbance estimate (zero without an observer).
    pub fn disturbance_estimate(&self) -> SVector<f64, 6> {
        *self.mpc.disturbance()
    }

    /// Give the MPC the feedforward plan used by
    /// [`crate::mpc::VmInputReference::Feedforward`] ("MPC-v_m-ff"; see
    /// [`crate::feedforward`]). The configuration must select that input reference for
    /// the plan to have an effect.
    pub fn with_feedforward(mut self, plan: std::sync::Arc<FeedforwardPlan>) -> Self {
        self.mpc.set_feedforward(plan);
        self
    }
}

impl Controller for MpcVmController {
    fn name(&self) -> &'static str {
        "MPC v_m"
    }

    fn update(
        &mut self,
        t: f64,
        s: &PlantState,
        reference: &dyn TaskReference,
    ) -> Result<ControlOutput> {
        check_vec("q", s.q.as_slice(), 6)?;
        check_vec("v", s.v.as_slice(), 6)?;
        check_vec("q_g", s.q_g.as_slice(), 6)?;
        observe(&mut self.observer, &mut self.mpc, &self.sea, t, s)?;
        let x = SVector::<f64, 18>::from_fn(|i, _| match i {
            0..6 => s.q[i],
            6..12 => s.v[i - 6],
            _ => s.q_g[i - 12],
        });
        let out = self.mpc.update(t, &x, reference)?;
        if out.status == MpcStatus::Diverged {
            return Ok(ControlOutput {
                command: ActuatorCommand::MotorVelocity(DVector::zeros(6)),
                status: ControlStatus::Diverged,
            });
        }
        self.last_gain = out.gain;
        Ok(ControlOutput {
            command: ActuatorCommand::MotorVelocity(DVector::from_column_slice(out.u0.as_slice())),
            status: ControlStatus::Ok,
        })
    }

    /// Eq. 3.12: added stiffness `K_q − k_s = −k_s [I 0 0] L δt / r`.
    fn added_stiffness(
        &mut self,
        _t: f64,
        _s: &PlantState,
        _r: &dyn TaskReference,
    ) -> Result<SMatrix<f64, 6, 6>> {
        let lq = self.last_gain.fixed_view::<6, 6>(0, 0).into_owned();
        Ok(SMatrix::<f64, 6, 6>::from_fn(|i, j| {
            -self.sea.spring_stiffness[i] * lq[(i, j)] * self.period / self.sea.gear_ratio[i]
        }))
    }
}
