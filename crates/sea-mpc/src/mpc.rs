//! Task-space MPC for SEA arms (§3.3.2): MPC-τ (state `(q, q̇)`, input `τ`, input reference
//! `g(q)`) and MPC-v_m (state `(q, q̇, q_g)`, input `v_m`, input reference 0).
//!
//! Multiple shooting over `nodes` intervals of the horizon; each interval is integrated by
//! `substeps` semi-implicit Euler steps of the rigid-body dynamics with exact sensitivities
//! (from [`crate::dynamics::forward_dynamics_derivatives_regularized`]); for MPC-v_m the
//! spring torque is taken implicitly at `q + θ h q̇⁺` (θ = 0.5 by default), which keeps the
//! stiff SEA springs stable at the 10 ms interval. The cost of eqs. 3.7/3.8 is
//! approximated by Gauss–Newton; the LQ subproblem is solved by the Riccati recursion of
//! [`crate::lq`]. The controller runs as a real-time iteration: one Gauss–Newton step per
//! update, warm-started from the previous solution shifted by the elapsed time (linear
//! interpolation between nodes). Input limits (|v_m| or |τ|) are enforced by clamping
//! the inputs in the Riccati forward pass.
//!
//! `Mpc<NX, 6>` designs the actuator input only; `Mpc<NX, 12>` ([`MpcTauWrench`],
//! [`MpcVmWrench`]) adds the end-effector wrench input `λ_ee` of eq. 3.7, which acts on the
//! arm as `J(q)ᵀ λ_ee` on nodes whose reference is in contact and is regularised to exactly
//! `λ_ee^des` elsewhere. A joint disturbance torque (e.g. from
//! [`crate::observer::MomentumObserver`]) can be added to the prediction model with
//! [`Mpc::set_disturbance`] (offset-free MPC).

use crate::dynamics::{self, Data};
use crate::error::{Result, SeaMpcError};
use crate::feedforward::FeedforwardPlan;
use crate::lq::{self, LqProblem, LqStage};
use crate::model::Model;
use crate::sea::SeaParams;
use crate::task::{
    self, TaskRef, TaskReference, jacobian_transpose_wrench_dq, orientation_error,
    orientation_error_jacobian,
};
use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use std::sync::Arc;

/// Which input the MPC designs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MpcKind {
    /// Joint torques (`NX = 12`).
    Torque,
    /// SEA motor velocities (`NX = 18`).
    MotorVelocity,
}

/// Cost weights of eqs. 3.7–3.8 (scalars times identity, input weights per joint).
#[derive(Clone, Debug, PartialEq)]
pub struct MpcWeights {
    /// `Q_pos`.
    pub q_pos: f64,
    /// `Q_o`.
    pub q_o: f64,
    /// `Q_w`.
    pub q_w: f64,
    /// `Q_pos^f`.
    pub qf_pos: f64,
    /// `Q_o^f`.
    pub qf_o: f64,
    /// `Q_w^f`.
    pub qf_w: f64,
    /// Diagonal of `R_ν`.
    pub r_nu: [f64; 6],
    /// MPC-v_m only: apply `R_ν` to the joint-side gear velocity `v_m / r` instead of the
    /// motor-side `v_m` (effective weight `R_ν / r²`). Default `true`: with the literal
    /// motor-side reading and `r = 50` the input cost dominates the Table A.2 task weights
    /// and the arm lags its reference by centimetres (see the crate README).
    pub r_nu_joint_side: bool,
    /// Diagonal of `R_λ` (wrench tracking weight of eq. 3.7, force entries first, in
    /// N⁻² / (Nm)⁻²); used only by the wrench-input variants ([`MpcTauWrench`],
    /// [`MpcVmWrench`]). Table A.2 does not list it; default 1e-2 on every entry.
    pub r_lambda: [f64; 6],
}

impl MpcWeights {
    /// Table A.2, MPC τ column.
    pub fn mpc_tau() -> Self {
        MpcWeights {
            q_pos: 300.0,
            q_o: 50.0,
            q_w: 0.01,
            qf_pos: 20.0,
            qf_o: 1.0,
            qf_w: 0.01,
            r_nu: [5e-3; 6],
            r_nu_joint_side: false,
            r_lambda: [1e-2; 6],
        }
    }
    /// Table A.2, MPC v_m column.
    pub fn mpc_vm() -> Self {
        MpcWeights {
            q_pos: 1600.0,
            q_o: 9600.0,
            q_w: 1.5,
            qf_pos: 25.0,
            qf_o: 0.5,
            qf_w: 1.7,
            r_nu: [1.25e-3, 1.25e-3, 1.25e-3, 2.5e-3, 2.5e-3, 2.5e-3],
            r_nu_joint_side: true,
            r_lambda: [1e-2; 6],
        }
    }
    fn validate(&self) -> Result<()> {
        let s = [
            self.q_pos,
            self.q_o,
            self.q_w,
            self.qf_pos,
            self.qf_o,
            self.qf_w,
        ];
        if s.iter().any(|w| !(w.is_finite() && *w >= 0.0)) {
            return Err(SeaMpcError::NotPositiveDefinite(
                "task weights must be finite and >= 0 (PSD)".into(),
            ));
        }
        if self.r_lambda.iter().any(|w| !(w.is_finite() && *w > 0.0)) {
            return Err(SeaMpcError::NotPositiveDefinite(
                "R_lambda must be positive definite".into(),
            ));
        }
        if self.r_nu.iter().any(|w| !(w.is_finite() && *w > 0.0)) {
            return Err(SeaMpcError::NotPositiveDefinite(
                "R_nu must be positive definite".into(),
            ));
        }
        Ok(())
    }
}

/// MPC configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct MpcConfig {
    /// Number of shooting intervals.
    pub nodes: usize,
    /// Horizon length (s).
    pub horizon: f64,
    /// Semi-implicit Euler steps per interval.
    pub substeps: usize,
    /// Cost weights.
    pub weights: MpcWeights,
    /// End-effector frame name.
    pub ee_frame: String,
    /// Clamp inputs to the actuator limits.
    pub input_limits: bool,
    /// MPC-v_m: the spring torque of a step is taken at `q + θ h q̇⁺` (θ in [0.5, 1]);
    /// θ = 1 is backward Euler in the spring, θ = 0.5 the least numerical inertia
    /// (`θ h² k_s` is added to the mass matrix) that is still unconditionally stable.
    pub spring_implicitness: f64,
    /// MPC-v_m only: the input reference `ν_ref` of the `R_ν` term of eq. 3.7.
    pub vm_input_reference: VmInputReference,
}

/// Input reference of MPC-v_m's `‖ν − ν_ref‖²_{R_ν}` term.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VmInputReference {
    /// `v_m,ref = 0` (§3.3.2, the dissertation's choice; default).
    Zero,
    /// `v_m,ref = r q̇`: the motor velocity that keeps the spring deflection, i.e. the joint
    /// torque, constant (`τ̇ = k_s (v_m / r − q̇) = 0`), so `R_ν` penalises the torque rate
    /// rather than motion itself — the analogue for MPC-v_m of MPC-τ's `τ_ref = g(q)` (the
    /// input that holds the current state). Not in the dissertation.
    HoldTorque,
    /// `v_m,ref = r q̇_g,ref(t)` from a state-independent [`FeedforwardPlan`]
    /// (`q_g,ref = q_ref + k_s⁻¹ RNEA(q_ref, q̇_ref, q̈_ref)`), set with
    /// [`Mpc::set_feedforward`]; on each shooting interval the reference is the plan's held
    /// input over that interval ([`FeedforwardPlan::motor_velocity_over`]). `R_ν` then
    /// penalises the deviation from the feedforward plan. Not in the dissertation
    /// ("MPC-v_m-ff" in the crate README).
    Feedforward,
}

impl MpcConfig {
    /// Defaults for `kind`: 50 nodes over 0.5 s, 1 step per interval, Table A.2 weights,
    /// frame `ee`.
    pub fn new(kind: MpcKind) -> Self {
        MpcConfig {
            nodes: 50,
            horizon: 0.5,
            substeps: 1,
            weights: match kind {
                MpcKind::Torque => MpcWeights::mpc_tau(),
                MpcKind::MotorVelocity => MpcWeights::mpc_vm(),
            },
            ee_frame: "ee".into(),
            input_limits: true,
            spring_implicitness: 0.5,
            vm_input_reference: VmInputReference::Zero,
        }
    }

    /// The "MPC-v_m-ff" variant of this configuration: the [`VmInputReference::Feedforward`]
    /// input reference with Table A.2's `R_ν` on the motor-side `v_m`
    /// (`MpcWeights::r_nu_joint_side = false`). Needs a plan ([`Mpc::set_feedforward`]).
    pub fn with_feedforward_reference(mut self) -> Self {
        self.vm_input_reference = VmInputReference::Feedforward;
        self.weights.r_nu_joint_side = false;
        self
    }

    fn validate(&self) -> Result<()> {
        if self.nodes == 0 {
            return Err(SeaMpcError::InvalidParameter {
                name: "nodes".into(),
                reason: "horizon of zero nodes".into(),
            });
        }
        if !(self.horizon.is_finite() && self.horizon > 0.0) {
            return Err(SeaMpcError::InvalidParameter {
                name: "horizon".into(),
                reason: format!("{} must be > 0", self.horizon),
            });
        }
        if !(0.5..=1.0).contains(&self.spring_implicitness) {
            return Err(SeaMpcError::InvalidParameter {
                name: "spring_implicitness".into(),
                reason: format!("{} not in [0.5, 1]", self.spring_implicitness),
            });
        }
        if self.substeps == 0 {
            return Err(SeaMpcError::InvalidParameter {
                name: "substeps".into(),
                reason: "must be >= 1".into(),
            });
        }
        self.weights.validate()
    }
}

/// Solver status of one real-time iteration.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MpcStatus {
    /// The Gauss–Newton step was computed and applied.
    Ok,
    /// The step failed (non-finite numbers, indefinite Hessian, runaway prediction); the
    /// warm start was reset and the caller should hold a safe command.
    Diverged,
}

/// Result of one update.
#[derive(Clone, Debug)]
pub struct MpcOutput<const NX: usize, const NU: usize = 6> {
    /// Input for the first interval (`ν`, then `λ_ee` if `NU = 12`).
    pub u0: SVector<f64, NU>,
    /// LQR feedback gain `K_0 = ∂u_0/∂x_0`.
    pub gain: SMatrix<f64, NU, NX>,
    /// Predicted state after one control period (reference for joint-level PD).
    pub x_next: SVector<f64, NX>,
    /// Status.
    pub status: MpcStatus,
    /// Stages where an input bound was active.
    pub clamped_stages: usize,
}

/// Real-time-iteration MPC with `NX` states (12 for MPC-τ, 18 for MPC-v_m) on a 6-DoF arm.
#[derive(Clone, Debug)]
pub struct Mpc<const NX: usize, const NU: usize = 6> {
    model: Model,
    data: Data,
    sea: SeaParams,
    kind: MpcKind,
    config: MpcConfig,
    frame: usize,
    dt: f64,
    xs: Vec<SVector<f64, NX>>,
    us: Vec<SVector<f64, NU>>,
    last_t: Option<f64>,
    problem: LqProblem<NX, NU>,
    jac: DMatrix<f64>,
    refs: Vec<TaskRef>,
    // reused buffers (no allocation per real-time iteration)
    qbuf: DVector<f64>,
    vbuf: DVector<f64>,
    taubuf: DVector<f64>,
    bounds: Vec<(SVector<f64, NU>, SVector<f64, NU>)>,
    lq_ws: lq::LqWorkspace<NX, NU>,
    disturbance: SVector<f64, 6>,
    feedforward: Option<Arc<FeedforwardPlan>>,
    last_divergence: Option<String>,
}

/// MPC with torque input.
pub type MpcTau = Mpc<12>;
/// MPC with motor-velocity input.
pub type MpcVm = Mpc<18>;
/// MPC-τ with the end-effector wrench input: `u = (τ, λ_ee)`.
pub type MpcTauWrench = Mpc<12, 12>;
/// MPC-v_m with the end-effector wrench input: `u = (v_m, λ_ee)`.
pub type MpcVmWrench = Mpc<18, 12>;

fn missing_plan() -> SeaMpcError {
    SeaMpcError::InvalidParameter {
        name: "vm_input_reference".into(),
        reason: "Feedforward needs a plan: call Mpc::set_feedforward first".into(),
    }
}

fn scale_slice(x: &mut [f64], s: f64) {
    for v in x {
        *v *= s;
    }
}

fn dv6(x: &[f64]) -> DVector<f64> {
    DVector::from_column_slice(x)
}

impl<const NX: usize, const NU: usize> Mpc<NX, NU> {
    /// Build the controller; `NX` must be 12 for [`MpcKind::Torque`] and 18 for
    /// [`MpcKind::MotorVelocity`], and the model must have 6 joints.
    pub fn new(model: Model, sea: SeaParams, kind: MpcKind, config: MpcConfig) -> Result<Self> {
        config.validate()?;
        if model.nv() != 6 {
            return Err(SeaMpcError::Dimension {
                what: "model joints (MPC needs 6)",
                expected: 6,
                got: model.nv(),
            });
        }
        let want = match kind {
            MpcKind::Torque => 12,
            MpcKind::MotorVelocity => 18,
        };
        if NX != want {
            return Err(SeaMpcError::Dimension {
                what: "MPC state dimension",
                expected: want,
                got: NX,
            });
        }
        if NU != 6 && NU != 12 {
            return Err(SeaMpcError::Dimension {
                what: "MPC input dimension (6, or 12 with the wrench input)",
                expected: 6,
                got: NU,
            });
        }
        sea.validate(6)?;
        let frame = model.frame_id(&config.ee_frame)?;
        let n = config.nodes;
        let data = Data::new(&model);
        Ok(Mpc {
            dt: config.horizon / n as f64,
            problem: LqProblem {
                stages: vec![LqStage::default(); n],
                qf: SMatrix::zeros(),
                qf_v: SVector::zeros(),
                dx0: SVector::zeros(),
            },
            xs: vec![SVector::zeros(); n + 1],
            us: vec![SVector::zeros(); n],
            model,
            data,
            sea,
            kind,
            config,
            frame,
            last_t: None,
            last_divergence: None,
            jac: DMatrix::zeros(6, 6),
            refs: Vec::with_capacity(n + 1),
            qbuf: DVector::zeros(6),
            vbuf: DVector::zeros(6),
            taubuf: DVector::zeros(6),
            bounds: Vec::with_capacity(n),
            lq_ws: lq::LqWorkspace {
                dx: Vec::with_capacity(n + 1),
                du: Vec::with_capacity(n),
                gain: vec![SMatrix::zeros(); n],
                ff: vec![SVector::zeros(); n],
                clamped_stages: 0,
                entries: Vec::with_capacity(NX * NU),
            },
            disturbance: SVector::zeros(),
            feedforward: None,
        })
    }

    /// Interval length δt of the shooting grid (s).
    pub fn node_dt(&self) -> f64 {
        self.dt
    }

    /// Number of shooting intervals.
    pub fn nodes(&self) -> usize {
        self.config.nodes
    }

    /// Kind of input.
    pub fn kind(&self) -> MpcKind {
        self.kind
    }

    /// Predicted state trajectory of the current plan.
    pub fn predicted_states(&self) -> &[SVector<f64, NX>] {
        &self.xs
    }

    /// Joint disturbance torque `τ_d` (Nm) the prediction model adds to the actuator torque,
    /// held constant over the horizon: `M q̈ + b + g = τ + τ_d` (offset-free MPC, e.g. the
    /// estimate of [`crate::observer::MomentumObserver`]). For MPC-τ the input reference
    /// becomes `g(q) − τ_d`. Zero by default. Non-finite entries are an error.
    pub fn set_disturbance(&mut self, tau_d: &SVector<f64, 6>) -> Result<()> {
        if let Some(i) = tau_d.iter().position(|v| !v.is_finite()) {
            return Err(SeaMpcError::NonFinite {
                what: "MPC disturbance torque",
                index: i,
            });
        }
        self.disturbance = *tau_d;
        Ok(())
    }

    /// Why the last update that returned [`MpcStatus::Diverged`] failed (the solver's
    /// error message), if one did.
    pub fn last_divergence(&self) -> Option<&str> {
        self.last_divergence.as_deref()
    }

    /// The disturbance torque currently used by the prediction model.
    pub fn disturbance(&self) -> &SVector<f64, 6> {
        &self.disturbance
    }

    /// Feedforward plan for [`VmInputReference::Feedforward`] (ignored by the other input
    /// references). The plan's time axis is the one of [`Mpc::update`]'s `t`.
    pub fn set_feedforward(&mut self, plan: Arc<FeedforwardPlan>) {
        self.feedforward = Some(plan);
    }

    /// The feedforward plan, if one was set.
    pub fn feedforward(&self) -> Option<&FeedforwardPlan> {
        self.feedforward.as_deref()
    }

    /// Forget the warm start (next update re-initialises from the measurement).
    pub fn reset(&mut self) {
        self.last_t = None;
    }

    /// Input reference `(ν_ref, λ_des)` at state `x` on the interval starting at `t`, and
    /// `∂ν_ref/∂x` (6 × NX).
    fn input_ref(
        &mut self,
        x: &SVector<f64, NX>,
        r: &TaskRef,
        t: f64,
    ) -> Result<(SVector<f64, NU>, SMatrix<f64, 6, NX>)> {
        let mut uref = SVector::<f64, NU>::zeros();
        for i in 6..NU {
            uref[i] = r.wrench[i - 6];
        }
        let mut d = SMatrix::<f64, 6, NX>::zeros();
        match (self.kind, self.config.vm_input_reference) {
            (MpcKind::MotorVelocity, VmInputReference::Zero) => {}
            (MpcKind::MotorVelocity, VmInputReference::Feedforward) => {
                let plan = self.feedforward.as_ref().ok_or_else(missing_plan)?;
                let v = plan.motor_velocity_over(t, self.dt);
                for i in 0..6 {
                    uref[i] = v[i];
                }
            }
            (MpcKind::MotorVelocity, VmInputReference::HoldTorque) => {
                for i in 0..6 {
                    let g = self.sea.gear_ratio[i];
                    uref[i] = g * x[6 + i];
                    d[(i, 6 + i)] = g;
                }
            }
            (MpcKind::Torque, _) => {
                let z = DVector::zeros(6);
                let q = dv6(&x.as_slice()[0..6]);
                dynamics::rnea_derivatives(&self.model, &mut self.data, &q, &z, &z)?;
                for i in 0..6 {
                    uref[i] = self.data.tau[i] - self.disturbance[i];
                    for c in 0..6 {
                        d[(i, c)] = self.data.dtau_dq[(i, c)];
                    }
                }
            }
        }
        Ok((uref, d))
    }

    /// One semi-implicit Euler step with sensitivities, returned in full.
    #[allow(clippy::type_complexity)]
    fn step_lin(
        &mut self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        h: f64,
        contact: bool,
    ) -> Result<(SVector<f64, NX>, SMatrix<f64, NX, NX>, SMatrix<f64, NX, NU>)> {
        let mut xn = SVector::<f64, NX>::zeros();
        let mut a = SMatrix::<f64, NX, NX>::identity();
        let mut b = SMatrix::<f64, NX, NU>::zeros();
        self.step_lin_factored(x, u, h, contact, &mut xn, &mut a, &mut b)?;
        // A = T Â, B = T B̂: the position rows get h times the velocity rows (q⁺ = q + h v⁺)
        for r in 0..6 {
            for c in 0..NX {
                a[(r, c)] += a[(6 + r, c)] * h;
            }
            for c in 0..NU {
                b[(r, c)] += b[(6 + r, c)] * h;
            }
        }
        Ok((xn, a, b))
    }

    /// One semi-implicit Euler step with sensitivities in the factored form
    /// `A = T Â`, `B = T B̂` of `lq::solve_shooting`: `Â` is the identity except in the
    /// velocity rows (`∂v⁺/∂x`), `B̂` holds `∂v⁺/∂u` and, for MPC-v_m, `∂q_g⁺/∂u`.
    #[allow(clippy::too_many_arguments)]
    fn step_lin_factored(
        &mut self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        h: f64,
        contact: bool,
        xn: &mut SVector<f64, NX>,
        a: &mut SMatrix<f64, NX, NX>,
        b: &mut SMatrix<f64, NX, NU>,
    ) -> Result<()> {
        for i in 0..6 {
            self.qbuf[i] = x[i];
            self.vbuf[i] = x[6 + i];
        }
        // wrench input (NU = 12, contact stages only): generalized force J(q)ᵀ λ and its
        // exact q-derivative
        let wrench = NU == 12 && contact;
        let mut jt = SMatrix::<f64, 6, 6>::zeros();
        let mut jtl = SVector::<f64, 6>::zeros();
        let mut djtl = SMatrix::<f64, 6, 6>::zeros();
        if wrench {
            let lam = SVector::<f64, 6>::from_fn(|i, _| u[6 + i]);
            dynamics::forward_kinematics(&self.model, &mut self.data, &self.qbuf)?;
            dynamics::frame_jacobian(&self.model, &self.data, self.frame, &mut self.jac)?;
            jt = SMatrix::<f64, 6, 6>::from_fn(|r, c| self.jac[(c, r)]);
            jtl = jt * lam;
            djtl =
                jacobian_transpose_wrench_dq(&self.model, &self.data, self.frame, &self.jac, &lam);
        }
        // MPC-v_m: the spring is integrated implicitly (its torque at q + h v), so the stiff
        // wrist springs stay stable at a 10 ms interval: (M + h²K) ã = K(q_g − q − h v) − b − g.
        let ks: [f64; 6] = std::array::from_fn(|i| self.sea.spring_stiffness[i]);
        let dist = self.disturbance;
        let th = self.config.spring_implicitness;
        let h2 = match self.kind {
            MpcKind::Torque => {
                for i in 0..6 {
                    self.taubuf[i] = u[i] + dist[i] + jtl[i];
                }
                0.0
            }
            MpcKind::MotorVelocity => {
                for i in 0..6 {
                    self.taubuf[i] =
                        ks[i] * (x[12 + i] - x[i] - th * h * x[6 + i]) + dist[i] + jtl[i];
                }
                th * h * h
            }
        };
        dynamics::forward_dynamics_derivatives_regularized(
            &self.model,
            &mut self.data,
            &self.qbuf,
            &self.vbuf,
            &self.taubuf,
            &ks,
            h2,
        )?;
        let d = &self.data;
        let mut da_q = SMatrix::<f64, 6, 6>::from_fn(|r, c| d.dddq_dq[(r, c)]);
        let mut da_v = SMatrix::<f64, 6, 6>::from_fn(|r, c| d.dddq_dv[(r, c)]);
        let minv = SMatrix::<f64, 6, 6>::from_fn(|r, c| d.minv[(r, c)]);
        let eye = SMatrix::<f64, 6, 6>::identity();
        *xn = *x;
        // only the velocity rows of Â and the rows of B̂ that can be non-zero are written:
        // the other rows of Â stay identity rows and rows 0..6 of B̂ stay zero (as created
        // in `Mpc::new` / `step_lin`)
        for c in 0..NU {
            for r in 6..NX {
                b[(r, c)] = 0.0;
            }
        }
        for i in 0..6 {
            let vn = x[6 + i] + h * d.ddq[i];
            xn[6 + i] = vn;
            xn[i] = x[i] + h * vn;
        }
        // dv+/dq, dv+/dv
        if wrench {
            da_q += minv * djtl;
            let bl = minv * jt;
            b.fixed_view_mut::<6, 6>(6, 6).copy_from(&(bl * h));
        }
        if self.kind == MpcKind::MotorVelocity {
            // Ã⁻¹ K with K diagonal: column scaling
            let mut mk = minv;
            for (c, k) in ks.iter().enumerate() {
                let mut col = mk.column_mut(c);
                col *= *k;
            }
            da_q -= mk;
            da_v -= mk * (th * h);
            a.fixed_view_mut::<6, 6>(6, 12).copy_from(&(mk * h));
        }
        a.fixed_view_mut::<6, 6>(6, 0).copy_from(&(da_q * h));
        a.fixed_view_mut::<6, 6>(6, 6).copy_from(&(eye + da_v * h));
        match self.kind {
            MpcKind::Torque => {
                b.fixed_view_mut::<6, 6>(6, 0).copy_from(&(minv * h));
            }
            MpcKind::MotorVelocity => {
                for i in 0..6 {
                    let r = self.sea.gear_ratio[i];
                    b[(12 + i, i)] = h / r;
                    xn[12 + i] = x[12 + i] + h * u[i] / r;
                }
            }
        }
        Ok(())
    }

    fn interval(
        &mut self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        contact: bool,
    ) -> Result<(SVector<f64, NX>, SMatrix<f64, NX, NX>, SMatrix<f64, NX, NU>)> {
        let h = self.dt / self.config.substeps as f64;
        let (mut xn, mut a, mut b) = self.step_lin(x, u, h, contact)?;
        for _ in 1..self.config.substeps {
            let (x2, a2, b2) = self.step_lin(&xn, u, h, contact)?;
            a = a2 * a;
            b = a2 * b + b2;
            xn = x2;
        }
        Ok((xn, a, b))
    }

    /// Gauss–Newton cost terms at `x` (and input `u` for stages).
    #[cfg(test)]
    #[allow(clippy::type_complexity)]
    fn cost_terms(
        &mut self,
        x: &SVector<f64, NX>,
        u: Option<&SVector<f64, NU>>,
        r: &TaskRef,
        t_node: f64,
    ) -> Result<(
        SMatrix<f64, NX, NX>,
        SVector<f64, NX>,
        SMatrix<f64, NU, NU>,
        SVector<f64, NU>,
        SMatrix<f64, NU, NX>,
    )> {
        let mut hq = SMatrix::<f64, NX, NX>::zeros();
        let mut g = SVector::<f64, NX>::zeros();
        let mut hr = SMatrix::<f64, NU, NU>::zeros();
        let mut gr = SVector::<f64, NU>::zeros();
        let mut s = SMatrix::<f64, NU, NX>::zeros();
        let input = u.map(|u| (u, &mut hr, &mut gr, &mut s));
        self.cost_terms_into(x, input, r, t_node, false, 1.0, &mut hq, &mut g)?;
        Ok((hq, g, hr, gr, s))
    }

    /// `Mpc::cost_terms` scaled by `scale_all`, written into the given matrices (every entry
    /// is overwritten). `fk_current`: `self.data` already holds the forward kinematics at
    /// `x`'s configuration (then it is not recomputed).
    #[allow(clippy::type_complexity, clippy::too_many_arguments)]
    fn cost_terms_into(
        &mut self,
        x: &SVector<f64, NX>,
        input: Option<(
            &SVector<f64, NU>,
            &mut SMatrix<f64, NU, NU>,
            &mut SVector<f64, NU>,
            &mut SMatrix<f64, NU, NX>,
        )>,
        r: &TaskRef,
        t_node: f64,
        fk_current: bool,
        scale_all: f64,
        hq: &mut SMatrix<f64, NX, NX>,
        g: &mut SVector<f64, NX>,
    ) -> Result<()> {
        let w = &self.config.weights;
        let (wp, wo, ww) = if input.is_some() {
            (w.q_pos, w.q_o, w.q_w)
        } else {
            (w.qf_pos, w.qf_o, w.qf_w)
        };
        for i in 0..6 {
            self.qbuf[i] = x[i];
            self.vbuf[i] = x[6 + i];
        }
        let t = task::ee_terms_impl(
            &self.model,
            &mut self.data,
            self.frame,
            &self.qbuf,
            &self.vbuf,
            &mut self.jac,
            !fk_current,
        )?;
        let jl = t.jacobian.fixed_view::<3, 6>(0, 0).into_owned();
        let rp = t.position - r.position;
        let eo = orientation_error(&r.rotation, &t.rotation);
        let jo = orientation_error_jacobian(&r.rotation, &t.rotation, &t.jacobian);
        let rw = t.twist - r.twist;
        let qqq = jl.transpose() * jl * wp
            + jo.transpose() * jo * wo
            + t.dtwist_dq.transpose() * t.dtwist_dq * ww;
        let qqv = t.dtwist_dq.transpose() * t.jacobian * ww;
        let qvv = t.jacobian.transpose() * t.jacobian * ww;
        let gq =
            jl.transpose() * rp * wp + jo.transpose() * eo * wo + t.dtwist_dq.transpose() * rw * ww;
        let gv = t.jacobian.transpose() * rw * ww;
        // the (q, v) blocks are overwritten below; zero the rest (the gear states of MPC-v_m)
        {
            let hs = hq.as_mut_slice();
            for c in 0..NX {
                let col = &mut hs[c * NX..(c + 1) * NX];
                if c < 12 {
                    col[12..].fill(0.0);
                } else {
                    col.fill(0.0);
                }
            }
        }
        g.as_mut_slice()[12..].fill(0.0);
        hq.fixed_view_mut::<6, 6>(0, 0).copy_from(&qqq);
        hq.fixed_view_mut::<6, 6>(0, 6).copy_from(&qqv);
        hq.fixed_view_mut::<6, 6>(6, 0).copy_from(&qqv.transpose());
        hq.fixed_view_mut::<6, 6>(6, 6).copy_from(&qvv);
        g.fixed_rows_mut::<6>(0).copy_from(&gq);
        g.fixed_rows_mut::<6>(6).copy_from(&gv);
        if let Some((u, hr, gr, s)) = input {
            hr.as_mut_slice().fill(0.0);
            gr.as_mut_slice().fill(0.0);
            s.as_mut_slice().fill(0.0);
            let r_lambda = self.config.weights.r_lambda;
            let joint_side =
                self.kind == MpcKind::MotorVelocity && self.config.weights.r_nu_joint_side;
            let rdiag = SMatrix::<f64, 6, 6>::from_diagonal(&SVector::<f64, 6>::from_fn(|i, _| {
                let sc = if joint_side {
                    1.0 / self.sea.gear_ratio[i].powi(2)
                } else {
                    1.0
                };
                self.config.weights.r_nu[i] * sc
            }));
            let (uref, duref) = self.input_ref(x, r, t_node)?;
            let ru_all = u - uref;
            let ru = ru_all.fixed_rows::<6>(0).into_owned();
            hr.fixed_view_mut::<6, 6>(0, 0).copy_from(&rdiag);
            gr.fixed_rows_mut::<6>(0).copy_from(&(rdiag * ru));
            // ‖λ_des − λ‖²_{R_λ} (eq. 3.7)
            for i in 6..NU {
                hr[(i, i)] = r_lambda[i - 6];
                gr[i] = r_lambda[i - 6] * ru_all[i];
            }
            if duref.as_slice().iter().any(|v| *v != 0.0) {
                // state-dependent reference (g(q) for MPC-τ, r q̇ for the hold-torque
                // MPC-v_m): residual u − ν_ref(x), d/dx = −∂ν_ref/∂x
                *hq += duref.transpose() * rdiag * duref;
                *g -= duref.transpose() * rdiag * ru;
                s.fixed_view_mut::<6, NX>(0, 0)
                    .copy_from(&(-(rdiag * duref)));
            }
            if scale_all != 1.0 {
                scale_slice(hr.as_mut_slice(), scale_all);
                scale_slice(gr.as_mut_slice(), scale_all);
                scale_slice(s.as_mut_slice(), scale_all);
            }
        }
        if scale_all != 1.0 {
            scale_slice(hq.as_mut_slice(), scale_all);
            scale_slice(g.as_mut_slice(), scale_all);
        }
        Ok(())
    }

    fn shift(&mut self, elapsed: f64) {
        let n = self.config.nodes;
        let s = (elapsed / self.dt).max(0.0);
        if s == 0.0 {
            return;
        }
        let whole = s.floor() as usize;
        let frac = s - s.floor();
        let xs = self.xs.clone();
        let us = self.us.clone();
        for k in 0..=n {
            let i0 = (k + whole).min(n);
            let i1 = (k + whole + 1).min(n);
            self.xs[k] = xs[i0] + (xs[i1] - xs[i0]) * frac;
        }
        for k in 0..n {
            let i0 = (k + whole).min(n - 1);
            let i1 = (k + whole + 1).min(n - 1);
            self.us[k] = us[i0] + (us[i1] - us[i0]) * frac;
        }
    }

    /// One real-time iteration at time `t` from the measured state `x` (`(q, q̇)` or
    /// `(q, q̇, q_g)`).
    pub fn update(
        &mut self,
        t: f64,
        x: &SVector<f64, NX>,
        reference: &dyn TaskReference,
    ) -> Result<MpcOutput<NX, NU>> {
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(SeaMpcError::NonFinite {
                what: "MPC state",
                index: i,
            });
        }
        if !t.is_finite() {
            return Err(SeaMpcError::NonFinite {
                what: "MPC time",
                index: 0,
            });
        }
        if self.kind == MpcKind::MotorVelocity
            && self.config.vm_input_reference == VmInputReference::Feedforward
            && self.feedforward.is_none()
        {
            return Err(missing_plan());
        }
        let n = self.config.nodes;
        match self.last_t {
            None => {
                for xk in self.xs.iter_mut() {
                    *xk = *x;
                }
                let r0 = reference.at(t);
                let (uref, _) = self.input_ref(x, &r0, t)?;
                for uk in self.us.iter_mut() {
                    *uk = uref;
                }
            }
            Some(t0) => self.shift(t - t0),
        }
        self.last_t = Some(t);
        match self.rti(t, x, reference, n) {
            Ok(out) => Ok(out),
            Err(e @ (SeaMpcError::NonFinite { .. } | SeaMpcError::Dimension { .. })) => Err(e),
            Err(e) => {
                self.last_t = None;
                self.last_divergence = Some(e.to_string());
                Ok(MpcOutput {
                    u0: SVector::zeros(),
                    gain: SMatrix::zeros(),
                    x_next: *x,
                    status: MpcStatus::Diverged,
                    clamped_stages: 0,
                })
            }
        }
    }

    /// Linearise the dynamics and the cost along the current guess into `problem`.
    fn build_lq(
        &mut self,
        t: f64,
        x: &SVector<f64, NX>,
        refs: &[TaskRef],
        n: usize,
        factored: bool,
        problem: &mut LqProblem<NX, NU>,
    ) -> Result<()> {
        let w = 2.0 * self.dt;
        let mut xn = SVector::<f64, NX>::zeros();
        for k in 0..n {
            let (xk, uk) = (self.xs[k], self.us[k]);
            let st = &mut problem.stages[k];
            if factored {
                self.step_lin_factored(
                    &xk,
                    &uk,
                    self.dt,
                    refs[k].contact,
                    &mut xn,
                    &mut st.a,
                    &mut st.b,
                )?;
            } else {
                let (x2, a, b) = self.interval(&xk, &uk, refs[k].contact)?;
                xn = x2;
                st.a = a;
                st.b = b;
            }
            st.c = xn - self.xs[k + 1];
            // with one step per interval the kinematics in `data` are those of x_k
            self.cost_terms_into(
                &xk,
                Some((&uk, &mut st.r, &mut st.rv, &mut st.s)),
                &refs[k],
                t + k as f64 * self.dt,
                factored,
                w,
                &mut st.q,
                &mut st.qv,
            )?;
        }
        let xn = self.xs[n];
        self.cost_terms_into(
            &xn,
            None,
            &refs[n],
            t + n as f64 * self.dt,
            false,
            2.0,
            &mut problem.qf,
            &mut problem.qf_v,
        )?;
        problem.dx0 = x - self.xs[0];
        Ok(())
    }

    fn rti(
        &mut self,
        t: f64,
        x: &SVector<f64, NX>,
        reference: &dyn TaskReference,
        n: usize,
    ) -> Result<MpcOutput<NX, NU>> {
        self.refs.clear();
        for k in 0..=n {
            self.refs.push(reference.at(t + k as f64 * self.dt));
        }
        let refs = std::mem::take(&mut self.refs);
        let mut problem = std::mem::replace(
            &mut self.problem,
            LqProblem {
                stages: Vec::new(),
                qf: SMatrix::zeros(),
                qf_v: SMatrix::zeros(),
                dx0: SVector::zeros(),
            },
        );
        // one semi-implicit Euler step per interval: factored sensitivities and the
        // structured Riccati recursion (lq::solve_shooting); otherwise the dense one
        let factored = self.config.substeps == 1;
        let built = self.build_lq(t, x, &refs, n, factored, &mut problem);
        self.refs = refs;
        let solved = built.and_then(|()| {
            self.bounds.clear();
            if self.config.input_limits {
                // actuator limits on ν; the wrench input is unbounded
                let lim = SVector::<f64, NU>::from_fn(|i, _| match (i, self.kind) {
                    (6.., _) => f64::INFINITY,
                    (_, MpcKind::Torque) => self.sea.max_torque[i],
                    (_, MpcKind::MotorVelocity) => self.sea.max_motor_velocity[i],
                });
                self.bounds
                    .extend(self.us.iter().map(|u| (-lim - u, lim - u)));
            }
            let bounds = self.config.input_limits.then_some(self.bounds.as_slice());
            if factored {
                lq::solve_shooting(&problem, self.dt, bounds, &mut self.lq_ws)
            } else {
                let sol = lq::solve(&problem, bounds)?;
                self.lq_ws.dx = sol.dx;
                self.lq_ws.du = sol.du;
                self.lq_ws.gain = sol.gain;
                self.lq_ws.ff = sol.ff;
                self.lq_ws.clamped_stages = sol.clamped_stages;
                Ok(())
            }
        });
        self.problem = problem;
        solved?;
        let sol = &self.lq_ws;
        for k in 0..=n {
            self.xs[k] += sol.dx[k];
        }
        for k in 0..n {
            self.us[k] += sol.du[k];
        }
        let ok = self
            .xs
            .iter()
            .all(|x| x.iter().all(|v| v.is_finite() && v.abs() < 1e4))
            && self.us.iter().all(|u| u.iter().all(|v| v.is_finite()));
        if !ok {
            return Err(SeaMpcError::Diverged(
                "prediction left the finite range".into(),
            ));
        }
        Ok(MpcOutput {
            u0: self.us[0],
            gain: self.lq_ws.gain[0],
            x_next: self.xs[1],
            status: MpcStatus::Ok,
            clamped_stages: self.lq_ws.clamped_stages,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> Model {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../fixtures/urdf/sea_arm.urdf");
        Model::from_urdf_file(p).unwrap()
    }

    fn check_sensitivities<const NX: usize, const NU: usize>(kind: MpcKind, contact: bool) {
        let mut mpc =
            Mpc::<NX, NU>::new(model(), SeaParams::default(), kind, MpcConfig::new(kind)).unwrap();
        let x = SVector::<f64, NX>::from_fn(|i, _| {
            0.3 * ((i as f64) * 0.7).sin() + if i >= 12 { 0.05 } else { 0.0 }
        });
        let u = SVector::<f64, NU>::from_fn(|i, _| 2.0 * ((i as f64) * 1.3).cos());
        let (_, a, b) = mpc.interval(&x, &u, contact).unwrap();
        let h = 1e-6;
        let mut worst = 0.0f64;
        for k in 0..NX {
            let mut xp = x;
            let mut xm = x;
            xp[k] += h;
            xm[k] -= h;
            let d = (mpc.interval(&xp, &u, contact).unwrap().0
                - mpc.interval(&xm, &u, contact).unwrap().0)
                / (2.0 * h);
            worst = worst.max((d - a.column(k)).amax() / a.amax().max(1.0));
        }
        for k in 0..NU {
            let mut up = u;
            let mut um = u;
            up[k] += h;
            um[k] -= h;
            let d = (mpc.interval(&x, &up, contact).unwrap().0
                - mpc.interval(&x, &um, contact).unwrap().0)
                / (2.0 * h);
            worst = worst.max((d - b.column(k)).amax() / b.amax().max(1.0));
        }
        assert!(
            worst < 1e-7,
            "{kind:?}: shooting sensitivities off by {worst:.3e}"
        );
    }

    #[test]
    fn shooting_sensitivities_match_finite_differences() {
        check_sensitivities::<12, 6>(MpcKind::Torque, false);
        check_sensitivities::<18, 6>(MpcKind::MotorVelocity, false);
        // wrench input in contact: J(q)ᵀ λ and its q-derivative enter A and B
        check_sensitivities::<12, 12>(MpcKind::Torque, true);
        check_sensitivities::<18, 12>(MpcKind::MotorVelocity, true);
    }

    struct Hold {
        r: TaskRef,
    }
    impl TaskReference for Hold {
        fn at(&self, _t: f64) -> TaskRef {
            self.r.clone()
        }
    }

    /// Without contact the wrench input has no effect on the dynamics and is regularised to
    /// exactly λ_des; the joint inputs equal those of the 6-input MPC.
    #[test]
    fn wrench_input_without_contact_matches_six_input_mpc() {
        let m = model();
        let sea = SeaParams::default();
        let kind = MpcKind::MotorVelocity;
        let q0 = DVector::from_column_slice(&[0.0, 0.5, 1.3, -0.3, 0.0, 0.0]);
        let st = crate::sea::PlantState::at_rest(&m, &sea, &q0).unwrap();
        let mut d = Data::new(&m);
        dynamics::forward_kinematics(&m, &mut d, &q0).unwrap();
        let pl = dynamics::frame_placement(&m, &d, m.frame_id("ee").unwrap());
        let mut r = TaskRef::free_space(
            pl.trans + nalgebra::Vector3::new(0.02, 0.0, 0.01),
            pl.rot,
            nalgebra::Vector6::zeros(),
            nalgebra::Vector6::zeros(),
        );
        r.wrench = nalgebra::Vector6::new(1.0, -2.0, 3.0, 0.1, 0.2, -0.3);
        let reference = Hold { r };
        let x = SVector::<f64, 18>::from_fn(|i, _| match i {
            0..6 => st.q[i],
            6..12 => 0.0,
            _ => st.q_g[i - 12],
        });
        let mut six = MpcVm::new(m.clone(), sea.clone(), kind, MpcConfig::new(kind)).unwrap();
        let mut twelve = MpcVmWrench::new(m, sea, kind, MpcConfig::new(kind)).unwrap();
        for k in 0..3 {
            let t = k as f64 * 0.004;
            let a = six.update(t, &x, &reference).unwrap();
            let b = twelve.update(t, &x, &reference).unwrap();
            assert_eq!(b.status, MpcStatus::Ok);
            for i in 0..6 {
                assert!(
                    (a.u0[i] - b.u0[i]).abs() <= 1e-9 * a.u0.amax().max(1.0),
                    "v_m[{i}] {} vs {}",
                    a.u0[i],
                    b.u0[i]
                );
                assert!((b.u0[6 + i] - reference.r.wrench[i]).abs() < 1e-12);
            }
        }
    }

    /// `v_m,ref = r q̇`: the input residual, its gradients and the Gauss–Newton terms are
    /// those of `‖u − r q̇‖²_R` added on top of the task terms.
    #[test]
    fn hold_torque_reference_cost_terms() {
        let kind = MpcKind::MotorVelocity;
        let mut zero_cfg = MpcConfig::new(kind);
        zero_cfg.weights.r_nu_joint_side = false;
        let mut ht_cfg = zero_cfg.clone();
        ht_cfg.vm_input_reference = VmInputReference::HoldTorque;
        let sea = SeaParams::default();
        let mut zero = MpcVm::new(model(), sea.clone(), kind, zero_cfg.clone()).unwrap();
        let mut ht = MpcVm::new(model(), sea.clone(), kind, ht_cfg).unwrap();
        let x = SVector::<f64, 18>::from_fn(|i, _| 0.3 * ((i as f64) * 0.7).sin());
        let u = SVector::<f64, 6>::from_fn(|i, _| 20.0 * ((i as f64) * 1.3).cos());
        let m = model();
        let mut d = Data::new(&m);
        let q = DVector::from_column_slice(&x.as_slice()[0..6]);
        dynamics::forward_kinematics(&m, &mut d, &q).unwrap();
        let pl = dynamics::frame_placement(&m, &d, m.frame_id("ee").unwrap());
        let r = TaskRef::free_space(
            pl.trans,
            pl.rot,
            nalgebra::Vector6::zeros(),
            nalgebra::Vector6::zeros(),
        );
        let (hq0, g0, hr0, gr0, s0) = zero.cost_terms(&x, Some(&u), &r, 0.0).unwrap();
        let (hq1, g1, hr1, gr1, s1) = ht.cost_terms(&x, Some(&u), &r, 0.0).unwrap();
        assert_eq!(hr0, hr1);
        assert_eq!(s0, SMatrix::<f64, 6, 18>::zeros());
        for i in 0..6 {
            let (w, g) = (zero_cfg.weights.r_nu[i], sea.gear_ratio[i]);
            let res = u[i] - g * x[6 + i];
            assert!((gr0[i] - w * u[i]).abs() < 1e-12);
            assert!((gr1[i] - w * res).abs() < 1e-12 * (1.0 + (w * res).abs()));
            assert!((s1[(i, 6 + i)] + w * g).abs() < 1e-12);
            assert!((hq1[(6 + i, 6 + i)] - hq0[(6 + i, 6 + i)] - w * g * g).abs() < 1e-9);
            assert!((g1[6 + i] - g0[6 + i] + w * g * res).abs() < 1e-9);
        }
    }

    #[test]
    fn feedforward_reference_cost_terms() {
        let kind = MpcKind::MotorVelocity;
        let mut zero_cfg = MpcConfig::new(kind);
        zero_cfg.weights.r_nu_joint_side = false;
        let mut ff_cfg = zero_cfg.clone();
        ff_cfg.vm_input_reference = VmInputReference::Feedforward;
        let sea = SeaParams::default();
        let m = model();
        // plan: every joint moves linearly at 0.2 rad/s from 0 (static torque changes too)
        let samples: Vec<DVector<f64>> = (0..200)
            .map(|k| DVector::from_element(6, 0.2 * k as f64 * 1e-3))
            .collect();
        let plan =
            Arc::new(FeedforwardPlan::from_joint_samples(&m, &sea, 0.0, 1e-3, &samples).unwrap());
        let mut zero = MpcVm::new(m.clone(), sea.clone(), kind, zero_cfg.clone()).unwrap();
        let mut ff = MpcVm::new(m.clone(), sea.clone(), kind, ff_cfg).unwrap();
        let x = SVector::<f64, 18>::from_fn(|i, _| 0.3 * ((i as f64) * 0.7).sin());
        let u = SVector::<f64, 6>::from_fn(|i, _| 20.0 * ((i as f64) * 1.3).cos());
        let r = TaskRef::free_space(
            nalgebra::Vector3::new(0.3, 0.0, 0.4),
            nalgebra::Matrix3::identity(),
            nalgebra::Vector6::zeros(),
            nalgebra::Vector6::zeros(),
        );
        // without a plan the variant is an error, not a silent zero reference
        let refs = TaskRefConst(r.clone());
        assert!(ff.update(0.0, &x, &refs).is_err());
        ff.set_feedforward(plan.clone());
        let t = 0.05;
        let (hq0, g0, hr0, gr0, s0) = zero.cost_terms(&x, Some(&u), &r, t).unwrap();
        let (hq1, g1, hr1, gr1, s1) = ff.cost_terms(&x, Some(&u), &r, t).unwrap();
        // state-independent reference: same Hessians, no cross term, shifted gradient
        assert_eq!((hq0, g0, hr0, s0), (hq1, g1, hr1, s1));
        let vref = plan.motor_velocity_over(t, ff.node_dt());
        for i in 0..6 {
            let w = zero_cfg.weights.r_nu[i];
            assert!((gr0[i] - w * u[i]).abs() < 1e-12 * (1.0 + gr0[i].abs()));
            assert!((gr1[i] - w * (u[i] - vref[i])).abs() < 1e-12 * (1.0 + gr1[i].abs()));
            // 0.2 rad/s on the joint side → 10 rad/s on the motor side, plus the (small)
            // rate of the gravity-torque deflection
            assert!((vref[i] - 10.0).abs() < 2.0, "joint {i}: {}", vref[i]);
        }
        assert!(ff.update(0.0, &x, &refs).is_ok());
    }

    /// "MPC-v_m-ff3": from the plan's reference state at `t`, the MPC's own prediction
    /// step with the plan's interval input lands on the plan's reference state at `t + h`
    /// (the defining property of `FeedforwardPlan::discrete_step_consistent`); the ff2
    /// plan's states do not.
    #[test]
    fn ff3_plan_input_makes_the_prediction_step_exact() {
        use crate::feedforward::FeedforwardConfig;
        let kind = MpcKind::MotorVelocity;
        let cfg = MpcConfig::new(kind).with_feedforward_reference();
        let (m, sea) = (model(), SeaParams::default());
        let mut mpc = MpcVm::new(m.clone(), sea.clone(), kind, cfg.clone()).unwrap();
        let h = mpc.node_dt() / cfg.substeps as f64;
        let th = cfg.spring_implicitness;
        // minimum-jerk joint move of 0.2–0.45 rad in 0.6 s, 1 ms samples
        let q0 = [0.0, 0.5, 1.3, -0.3, 0.0, 0.0];
        let samples: Vec<DVector<f64>> = (0..=1000)
            .map(|k| {
                let s = (k as f64 * 1e-3 / 0.6).min(1.0);
                let p = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
                DVector::from_fn(6, |i, _| q0[i] + (0.2 + 0.05 * i as f64) * p)
            })
            .collect();
        let ff2 = FeedforwardPlan::from_joint_samples_with(
            &m,
            &sea,
            &FeedforwardConfig::actuator_consistent(),
            0.0,
            1e-3,
            &samples,
        )
        .unwrap();
        let ff3 = ff2.discrete_step_consistent(&m, &sea, h, th).unwrap();
        assert_eq!(ff3.discrete_step(), Some(h));
        assert_eq!(ff2.discrete_step(), None);
        let state = |p: &FeedforwardPlan, t: f64| {
            let q = p.joint_position(t);
            let v = (q - p.joint_position(t - h)) / h;
            let g = p.gear_position(t);
            SVector::<f64, 18>::from_fn(|i, _| match i {
                0..6 => q[i],
                6..12 => v[i - 6],
                _ => g[i - 12],
            })
        };
        let (mut worst3, mut worst2) = (0.0f64, 0.0f64);
        for t in [0.05, 0.15, 0.3, 0.42, 0.55] {
            let u3 = ff3.motor_velocity_over(t, h);
            // not clipped here, so the residual must vanish
            assert!(u3.amax() < 0.9 * sea.max_motor_velocity[0], "{u3}");
            let tau = ff3.joint_torque(t);
            assert!(
                (0..6).all(|i| tau[i].abs() < 0.9 * sea.max_torque[i]),
                "{tau}"
            );
            let (x3, _, _) = mpc.step_lin(&state(&ff3, t), &u3, h, false).unwrap();
            let e3 = state(&ff3, t + h) - x3;
            worst3 = worst3.max(e3.amax());
            let u2 = ff2.motor_velocity_over(t, h);
            let (x2, _, _) = mpc.step_lin(&state(&ff2, t), &u2, h, false).unwrap();
            worst2 = worst2.max((state(&ff2, t + h) - x2).amax());
        }
        eprintln!("prediction-step residual: ff3 {worst3:.2e}, ff2 {worst2:.2e}");
        assert!(worst3 < 1e-10, "ff3 residual {worst3:.3e}");
        assert!(worst2 > 1e-6, "ff2 residual {worst2:.3e}");
    }

    struct TaskRefConst(TaskRef);
    impl TaskReference for TaskRefConst {
        fn at(&self, _t: f64) -> TaskRef {
            self.0.clone()
        }
    }

    #[test]
    fn bad_config_is_error() {
        let mut c = MpcConfig::new(MpcKind::MotorVelocity);
        c.nodes = 0;
        assert!(MpcVm::new(model(), SeaParams::default(), MpcKind::MotorVelocity, c).is_err());
        let mut c = MpcConfig::new(MpcKind::MotorVelocity);
        c.weights.q_pos = -1.0;
        assert!(matches!(
            MpcVm::new(model(), SeaParams::default(), MpcKind::MotorVelocity, c),
            Err(SeaMpcError::NotPositiveDefinite(_))
        ));
        assert!(
            MpcTau::new(
                model(),
                SeaParams::default(),
                MpcKind::MotorVelocity,
                MpcConfig::new(MpcKind::Torque)
            )
            .is_err()
        );
    }
}
