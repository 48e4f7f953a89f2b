//! Chapter 3 experiments in simulation (dissertation §3.5) on `fixtures/urdf/sea_arm.urdf`:
//! pick-and-place tracking with the nominal 1.46 kg payload, the same with an unmodelled
//! +0.92 kg, and 10 cm reference steps, for the inverse-dynamics baseline, MPC-τ and
//! MPC-v_m at 250 Hz and 1 kHz control rates. Writes `mpc_report.json` and SVG figures to
//! `--out` (default `target/mpc_experiments`).
//!
//! `cargo run --release -p mpc_experiments -- [--out DIR] [--quick]`

mod svg;

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, SMatrix, SVector, Vector3, Vector6};
use sea_mpc::controller::{
    ControlStatus, Controller, IdConfig, InverseDynamics, JointPd, MpcTauController,
    MpcVmController,
};
use sea_mpc::feedforward::{FeedforwardConfig, FeedforwardPlan};
use sea_mpc::ik::pinv_thresholded;
use sea_mpc::mpc::{MpcConfig, MpcKind, MpcStatus, MpcVm, VmInputReference};
use sea_mpc::observer::ObserverConfig;
use sea_mpc::sea::{ActuatorCommand, PlantState, SeaParams, SeaPlant};
use sea_mpc::task::{TaskRef, TaskReference, orientation_error};
use sea_mpc::{Data, Model, SeaMpcError, dynamics};
use serde_json::{Value, json};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

const Q0: [f64; 6] = [0.0, 0.5, 1.3, -0.3, 0.0, 0.0];

fn min_jerk(s: f64) -> (f64, f64, f64) {
    let s = s.clamp(0.0, 1.0);
    let p = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
    let v = 30.0 * s * s * (1.0 - s) * (1.0 - s);
    let a = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s);
    (p, v, a)
}

/// Pick-and-place: out and back along a lifted arc with a yaw change, 2 s each way.
struct PickPlace {
    p0: Vector3<f64>,
    r0: Matrix3<f64>,
    t_half: f64,
}

impl TaskReference for PickPlace {
    fn at(&self, t: f64) -> TaskRef {
        // phase s in [0, 1] out, back to 0; ds/dt, d2s/dt2
        let (s, sd, sdd) = if t < self.t_half {
            let (p, v, a) = min_jerk(t / self.t_half);
            (p, v / self.t_half, a / self.t_half.powi(2))
        } else {
            let (p, v, a) = min_jerk((t - self.t_half) / self.t_half);
            (1.0 - p, -v / self.t_half, -a / self.t_half.powi(2))
        };
        let d = Vector3::new(0.10, 0.25, 0.0);
        let lift = 0.12;
        let pi = std::f64::consts::PI;
        let pos = self.p0 + d * s + Vector3::new(0.0, 0.0, lift * (pi * s).sin());
        let dp_ds = d + Vector3::new(0.0, 0.0, lift * pi * (pi * s).cos());
        let d2p_ds2 = Vector3::new(0.0, 0.0, -lift * pi * pi * (pi * s).sin());
        let vel = dp_ds * sd;
        let acc = d2p_ds2 * sd * sd + dp_ds * sdd;
        let yaw = 0.4;
        let rot = *Rotation3::from_axis_angle(&Vector3::z_axis(), yaw * s).matrix() * self.r0;
        TaskRef {
            position: pos,
            rotation: rot,
            twist: Vector6::new(vel.x, vel.y, vel.z, 0.0, 0.0, yaw * sd),
            accel: Vector6::new(acc.x, acc.y, acc.z, 0.0, 0.0, yaw * sdd),
            wrench: Vector6::zeros(),
            contact: false,
        }
    }
}

/// 10 cm reference steps: +x, +z, −x, −z, one per `period` seconds.
struct Steps {
    p0: Vector3<f64>,
    r0: Matrix3<f64>,
    period: f64,
}

impl TaskReference for Steps {
    fn at(&self, t: f64) -> TaskRef {
        let k = (t / self.period).floor().max(0.0) as usize;
        let off = match k {
            0 => Vector3::zeros(),
            1 => Vector3::new(0.1, 0.0, 0.0),
            2 => Vector3::new(0.1, 0.0, 0.1),
            3 => Vector3::new(0.0, 0.0, 0.1),
            _ => Vector3::zeros(),
        };
        TaskRef {
            position: self.p0 + off,
            rotation: self.r0,
            twist: Vector6::zeros(),
            accel: Vector6::zeros(),
            wrench: Vector6::zeros(),
            contact: false,
        }
    }
}

/// Everything that can stop the experiments; each message says what and where.
#[derive(thiserror::Error)]
enum ExpError {
    /// Bad command line.
    #[error(
        "{0}\nusage: mpc_experiments [--out DIR] [--quick] [--only mpc_vm,inverse_dynamics,...] [--rates 250,1000] [--csv] [--mpc-nodes N] [--mpc-horizon T] [--mpc-substeps N] [--mpc-theta θ] [--observer-gain K_O] [--r-nu-motor-side]"
    )]
    Usage(String),
    /// A fixture or output file could not be read or written.
    #[error("cannot {action} {}: {source}", path.display())]
    Io {
        /// "read", "write" or "create".
        action: &'static str,
        /// The file or folder.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A sea-mpc call failed while setting up or analysing an experiment.
    #[error("{what}: {source}")]
    SeaMpc {
        /// What was being done.
        what: String,
        /// The library error.
        source: SeaMpcError,
    },
    /// The report could not be serialised.
    #[error("cannot serialise mpc_report.json: {0}")]
    Json(#[from] serde_json::Error),
}

// `main` returns `Result<(), ExpError>`; the runtime prints errors with `Debug`, so `Debug`
// gives the readable message (and its cause) instead of the derived struct dump.
impl std::fmt::Debug for ExpError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{self}")
    }
}

/// Attach "what was being done" to a sea-mpc error.
trait Context<T> {
    fn context(self, what: impl Into<String>) -> Result<T, ExpError>;
}

impl<T> Context<T> for Result<T, SeaMpcError> {
    fn context(self, what: impl Into<String>) -> Result<T, ExpError> {
        self.map_err(|source| ExpError::SeaMpc {
            what: what.into(),
            source,
        })
    }
}

/// The added-stiffness matrix of a controller at one update.
type Stiffness = SMatrix<f64, 6, 6>;

#[derive(Default)]
struct RunLog {
    t: Vec<f64>,
    p: Vec<Vector3<f64>>,
    p_ref: Vec<Vector3<f64>>,
    e_o: Vec<Vector3<f64>>,
    tau_cmd_j2: Vec<f64>,
    tau_meas_j2: Vec<f64>,
    solve_us: Vec<f64>,
    /// The same updates in thread-CPU time (µs): not advanced while the thread is
    /// preempted, so it is the cost of the update itself on one core.
    solve_cpu_us: Vec<f64>,
    diverged: bool,
    diverged_at: Option<f64>,
    /// Why the run stopped early (controller error or status, distance, plant error).
    diverged_reason: Option<String>,
    /// MPC-v_m-ff only: size of its feedforward plan over the run.
    ff_plan: Option<Value>,
    /// Added stiffness (eq. 3.11 / LQR gain / eq. 3.12) at the representative time point
    /// (half-way through the run), as the controller reports it.
    stiffness: Option<Stiffness>,
    /// The same, by central differences of the whole controller update (observer, PD
    /// references and integrators included) w.r.t. the measured `q`, taken on clones of
    /// the controller just before its update at the representative time point.
    stiffness_fd: Option<Stiffness>,
    /// Time and plant state of the representative point.
    stiffness_at: Option<(f64, PlantState)>,
    /// Added stiffness at every update (for the evolution, Fig. 3.3).
    stiffness_trace: Vec<(f64, Stiffness)>,
}

#[derive(Clone, Copy, PartialEq)]
enum Ctl {
    Id,
    MpcTau,
    /// MPC-v_m with the momentum disturbance observer (offset-free; the crate's recommended
    /// configuration).
    MpcVm,
    /// MPC-v_m exactly as formulated in the dissertation (no disturbance estimate).
    MpcVmNoObserver,
    /// Study variant, not the dissertation's formulation: MPC-v_m (with observer) with the
    /// input reference `v_m,ref = r q̇` and Table A.2's `R_ν` on the motor-side `v_m`
    /// (`VmInputReference::HoldTorque`, `r_nu_joint_side = false`).
    MpcVmHoldTorque,
    /// Variant declared before it was measured (session 4), not the dissertation's
    /// formulation: "MPC-v_m-ff", MPC-v_m with the state-independent feedforward input
    /// reference `v_m,ref = r q̇_g,ref(t)` (`VmInputReference::Feedforward`, a
    /// `FeedforwardPlan` from the baseline's IK of the reference) and Table A.2's `R_ν` on
    /// the motor-side `v_m`; with the momentum observer.
    MpcVmFf,
    /// The same without the observer.
    MpcVmFfNoObserver,
    /// Variant declared before it was measured (session 5), not the dissertation's
    /// formulation: "MPC-v_m-ff2", MPC-v_m-ff with the actuator-consistent plan
    /// (`FeedforwardConfig::actuator_consistent`: `τ_ref`, `v_m,ref` clipped to the
    /// actuator limits and the gear plan integrated from the clipped `v_m,ref`; the joint
    /// losses the controller's model knows, i.e. none; the 80 Hz motor-loop lag
    /// compensated); with the momentum observer.
    MpcVmFf2,
    /// The same without the observer.
    MpcVmFf2NoObserver,
    /// Study row declared before it was measured (session 6), not the dissertation's
    /// formulation: "MPC-v_m-ff3", the ff2 plan's `q_ref` with the input reference of each
    /// interval computed from the MPC's own discrete prediction step
    /// (`FeedforwardPlan::discrete_step_consistent`); with the momentum observer.
    MpcVmFf3,
    /// Ablation study of MPC-v_m-ff2 (250 Hz only): without item 1 (no clipping).
    Ff2StudyNoLimits,
    /// Ablation study of MPC-v_m-ff2 (250 Hz only): without item 3 (no lag compensation).
    Ff2StudyNoLagCompensation,
    /// Study for item 2 of MPC-v_m-ff2 (250 Hz only): the plan also contains the *plant's*
    /// damping and friction, which the controller's model does not know (not admissible as
    /// the variant; it shows what that term would be worth).
    Ff2StudyPlantLosses,
    /// Diagnostic (250 Hz only): MPC-v_m-ff2 on a plant without joint damping and friction.
    Ff2DiagPlantNoLosses,
    /// Diagnostic (250 Hz only): MPC-v_m-ff2 on a plant (and with an actuator model) whose
    /// motor-velocity loop is 1 kHz instead of 80 Hz (plant RK4 at 0.1 ms).
    Ff2DiagPlantFastMotor,
    /// Diagnostic (250 Hz only): both of the above (ideal actuator, no joint losses).
    Ff2DiagPlantIdeal,
    /// Diagnostic (250 Hz only): the MPC-v_m-ff2 plan alone, in open loop
    /// (`v_m = r (q_g,ref(t + δt) − q_g,ref(t)) / δt`, no feedback, no MPC).
    Ff2DiagOpenLoop,
    /// Diagnostic (250 Hz only): MPC-v_m-ff2 whose prediction model integrates each 10 ms
    /// interval with 2 semi-implicit Euler steps instead of 1 (more RTI cost).
    Ff2DiagMpcSubsteps2,
    /// Diagnostic (250 Hz only): the same with 4 steps per interval.
    Ff2DiagMpcSubsteps4,
    /// Diagnostic (250 Hz only): 4 steps per interval, no observer.
    Ff2DiagMpcSubsteps4NoObserver,
}

/// The plan alone as a controller (diagnostic `diag_ff2_plan_open_loop`): holds the plan's
/// average motor velocity over each control period; adds no stiffness.
#[derive(Clone)]
struct OpenLoopPlan {
    plan: Arc<FeedforwardPlan>,
    period: f64,
}

impl Controller for OpenLoopPlan {
    fn name(&self) -> &'static str {
        "feedforward plan, open loop"
    }
    fn update(
        &mut self,
        t: f64,
        _s: &PlantState,
        _r: &dyn TaskReference,
    ) -> sea_mpc::Result<sea_mpc::controller::ControlOutput> {
        let v = self.plan.motor_velocity_over(t, self.period);
        Ok(sea_mpc::controller::ControlOutput {
            command: ActuatorCommand::MotorVelocity(DVector::from_column_slice(v.as_slice())),
            status: ControlStatus::Ok,
        })
    }
    fn added_stiffness(
        &mut self,
        _t: f64,
        _s: &PlantState,
        _r: &dyn TaskReference,
    ) -> sea_mpc::Result<Stiffness> {
        Ok(Stiffness::zeros())
    }
}

/// The FF2 study and diagnostic variants, in the order they run and are reported.
const FF2_STUDIES: [Ctl; 10] = [
    Ctl::Ff2StudyNoLimits,
    Ctl::Ff2StudyNoLagCompensation,
    Ctl::Ff2StudyPlantLosses,
    Ctl::Ff2DiagPlantNoLosses,
    Ctl::Ff2DiagPlantFastMotor,
    Ctl::Ff2DiagPlantIdeal,
    Ctl::Ff2DiagOpenLoop,
    Ctl::Ff2DiagMpcSubsteps2,
    Ctl::Ff2DiagMpcSubsteps4,
    Ctl::Ff2DiagMpcSubsteps4NoObserver,
];

impl Ctl {
    fn name(self) -> &'static str {
        match self {
            Ctl::Id => "inverse_dynamics",
            Ctl::MpcTau => "mpc_tau",
            Ctl::MpcVm => "mpc_vm",
            Ctl::MpcVmNoObserver => "mpc_vm_no_observer",
            Ctl::MpcVmHoldTorque => "mpc_vm_hold_torque_ref",
            Ctl::MpcVmFf => "mpc_vm_ff",
            Ctl::MpcVmFfNoObserver => "mpc_vm_ff_no_observer",
            Ctl::MpcVmFf2 => "mpc_vm_ff2",
            Ctl::MpcVmFf2NoObserver => "mpc_vm_ff2_no_observer",
            Ctl::MpcVmFf3 => "mpc_vm_ff3",
            Ctl::Ff2StudyNoLimits => "study_ff2_without_limits",
            Ctl::Ff2StudyNoLagCompensation => "study_ff2_without_lag_compensation",
            Ctl::Ff2StudyPlantLosses => "study_ff2_with_plant_losses_in_plan",
            Ctl::Ff2DiagPlantNoLosses => "diag_ff2_plant_without_losses",
            Ctl::Ff2DiagPlantFastMotor => "diag_ff2_plant_1khz_motor_loop",
            Ctl::Ff2DiagPlantIdeal => "diag_ff2_plant_ideal_actuator",
            Ctl::Ff2DiagOpenLoop => "diag_ff2_plan_open_loop",
            Ctl::Ff2DiagMpcSubsteps2 => "diag_ff2_mpc_2_substeps",
            Ctl::Ff2DiagMpcSubsteps4 => "diag_ff2_mpc_4_substeps",
            Ctl::Ff2DiagMpcSubsteps4NoObserver => "diag_ff2_mpc_4_substeps_no_observer",
        }
    }
    /// Study and diagnostic rows run at 250 Hz only.
    fn study_only(self) -> bool {
        matches!(
            self,
            Ctl::Ff2StudyNoLimits
                | Ctl::Ff2StudyNoLagCompensation
                | Ctl::Ff2StudyPlantLosses
                | Ctl::Ff2DiagPlantNoLosses
                | Ctl::Ff2DiagPlantFastMotor
                | Ctl::Ff2DiagPlantIdeal
                | Ctl::Ff2DiagOpenLoop
                | Ctl::Ff2DiagMpcSubsteps2
                | Ctl::Ff2DiagMpcSubsteps4
                | Ctl::Ff2DiagMpcSubsteps4NoObserver
        )
    }
    /// How the feedforward plan of a `is_ff` controller is built; `sea` = the
    /// controller's actuator parameters ([`Ctl::ctrl_sea`]), `plant` = the plant's.
    fn ff_config(self, plant: &SeaParams) -> FeedforwardConfig {
        match self {
            Ctl::MpcVmFf | Ctl::MpcVmFfNoObserver => FeedforwardConfig::default(),
            Ctl::Ff2StudyNoLimits => FeedforwardConfig {
                actuator_limits: false,
                ..FeedforwardConfig::actuator_consistent()
            },
            Ctl::Ff2StudyNoLagCompensation => FeedforwardConfig {
                motor_lag_compensation: false,
                ..FeedforwardConfig::actuator_consistent()
            },
            Ctl::Ff2StudyPlantLosses => FeedforwardConfig {
                joint_damping: plant.joint_damping.clone(),
                joint_friction: plant.joint_friction.clone(),
                ..FeedforwardConfig::actuator_consistent()
            },
            _ => FeedforwardConfig::actuator_consistent(),
        }
    }
    /// The actuator parameters the controller (and its plan) is given.
    fn ctrl_sea(self, sea: &SeaParams) -> SeaParams {
        let mut s = sea.clone();
        if matches!(self, Ctl::Ff2DiagPlantFastMotor | Ctl::Ff2DiagPlantIdeal) {
            s.motor_velocity_bandwidth_hz = vec![1000.0; s.n()];
        }
        s
    }
    /// The plant's actuator parameters.
    fn plant_sea(self, sea: &SeaParams) -> SeaParams {
        let mut s = self.ctrl_sea(sea);
        if matches!(self, Ctl::Ff2DiagPlantNoLosses | Ctl::Ff2DiagPlantIdeal) {
            s.joint_damping = vec![0.0; s.n()];
            s.joint_friction = vec![0.0; s.n()];
        }
        s
    }
    /// Plant integrator step (s).
    fn plant_dt(self) -> f64 {
        if matches!(self, Ctl::Ff2DiagPlantFastMotor | Ctl::Ff2DiagPlantIdeal) {
            1e-4
        } else {
            1e-3
        }
    }
    fn is_mpc(self) -> bool {
        !matches!(self, Ctl::Id | Ctl::Ff2DiagOpenLoop)
    }
    fn is_ff(self) -> bool {
        !matches!(
            self,
            Ctl::Id | Ctl::MpcTau | Ctl::MpcVm | Ctl::MpcVmNoObserver | Ctl::MpcVmHoldTorque
        )
    }
    fn has_observer(self) -> bool {
        !matches!(
            self,
            Ctl::Id
                | Ctl::MpcTau
                | Ctl::MpcVmNoObserver
                | Ctl::MpcVmFfNoObserver
                | Ctl::MpcVmFf2NoObserver
                | Ctl::Ff2DiagOpenLoop
                | Ctl::Ff2DiagMpcSubsteps4NoObserver
        )
    }
    /// The MPC configuration this controller runs with.
    fn mpc_config(self, settings: &Settings) -> MpcConfig {
        let c = settings.mpc_config(self.kind());
        match self {
            Ctl::MpcVmHoldTorque => hold_torque_config(c),
            Ctl::Id | Ctl::MpcTau | Ctl::MpcVm | Ctl::MpcVmNoObserver => c,
            Ctl::Ff2DiagMpcSubsteps2 => MpcConfig {
                substeps: 2,
                ..c.with_feedforward_reference()
            },
            Ctl::Ff2DiagMpcSubsteps4 | Ctl::Ff2DiagMpcSubsteps4NoObserver => MpcConfig {
                substeps: 4,
                ..c.with_feedforward_reference()
            },
            // every other MPC-v_m-ff / -ff2 row: the same MPC configuration, only the plan
            // differs
            _ => c.with_feedforward_reference(),
        }
    }
    fn kind(self) -> MpcKind {
        if self == Ctl::MpcTau {
            MpcKind::Torque
        } else {
            MpcKind::MotorVelocity
        }
    }
}

/// Settings shared by every run: the crate defaults, or the command-line overrides of the
/// studies (`--mpc-nodes`, `--mpc-horizon`, `--mpc-substeps`, `--mpc-theta`,
/// `--observer-gain`).
#[derive(Clone, Default)]
struct Settings {
    nodes: Option<usize>,
    horizon: Option<f64>,
    substeps: Option<usize>,
    theta: Option<f64>,
    observer_gain: Option<f64>,
    /// Apply Table A.2's `R_ν` to the motor-side `v_m` (the literal reading).
    r_nu_motor_side: bool,
}

impl Settings {
    /// The observer configuration used for `mpc_vm`.
    fn observer_config(&self, sea: &SeaParams) -> ObserverConfig {
        let mut c = ObserverConfig::new(&sea.max_torque);
        if let Some(k) = self.observer_gain {
            c.gain = vec![k; c.gain.len()];
        }
        c
    }

    /// The crate's default MPC configuration with the overrides applied (the horizon
    /// stays 0.5 s unless `--mpc-horizon` is given).
    fn mpc_config(&self, kind: MpcKind) -> MpcConfig {
        let mut c = MpcConfig::new(kind);
        if let Some(n) = self.nodes {
            c.nodes = n;
        }
        if let Some(h) = self.horizon {
            c.horizon = h;
        }
        if let Some(s) = self.substeps {
            c.substeps = s;
        }
        if let Some(th) = self.theta {
            c.spring_implicitness = th;
        }
        if self.r_nu_motor_side {
            c.weights.r_nu_joint_side = false;
        }
        c
    }
}

/// The three controllers as concrete types, so a controller can be cloned for the
/// finite-difference stiffness check (boxed: the MPCs carry their whole horizon).
#[derive(Clone)]
enum AnyController {
    Id(Box<InverseDynamics>),
    Tau(Box<MpcTauController>),
    Vm(Box<MpcVmController>),
    Open(Box<OpenLoopPlan>),
}

impl AnyController {
    fn get(&mut self) -> &mut dyn Controller {
        match self {
            AnyController::Id(c) => c.as_mut(),
            AnyController::Tau(c) => c.as_mut(),
            AnyController::Vm(c) => c.as_mut(),
            AnyController::Open(c) => c.as_mut(),
        }
    }
}

fn make_controller(
    c: Ctl,
    model: &Model,
    sea: &SeaParams,
    rate: f64,
    settings: &Settings,
    plan: Option<Arc<FeedforwardPlan>>,
) -> Result<AnyController, ExpError> {
    if c.is_ff() {
        let plan = plan.ok_or_else(|| {
            ExpError::Usage(format!("{}: no feedforward plan was built", c.name()))
        })?;
        if c == Ctl::Ff2DiagOpenLoop {
            return Ok(AnyController::Open(Box::new(OpenLoopPlan {
                plan,
                period: 1.0 / rate,
            })));
        }
        let label = format!("{} controller", c.name());
        let mut ctrl = MpcVmController::new(
            model.clone(),
            sea.clone(),
            c.mpc_config(settings),
            1.0 / rate,
        )
        .context(label.clone())?
        .with_feedforward(plan);
        if c.has_observer() {
            ctrl = ctrl
                .with_disturbance_observer(model.clone(), settings.observer_config(sea))
                .context(format!("{label}: observer"))?;
        }
        return Ok(AnyController::Vm(Box::new(ctrl)));
    }
    let q0 = DVector::from_column_slice(&Q0);
    let vm = |cfg: MpcConfig| MpcVmController::new(model.clone(), sea.clone(), cfg, 1.0 / rate);
    let vm_cfg = settings.mpc_config(MpcKind::MotorVelocity);
    Ok(match c {
        Ctl::Id => AnyController::Id(Box::new(
            InverseDynamics::new(model.clone(), IdConfig::default(), &q0)
                .context("inverse-dynamics controller")?,
        )),
        Ctl::MpcTau => AnyController::Tau(
            MpcTauController::new(
                model.clone(),
                sea.clone(),
                settings.mpc_config(MpcKind::Torque),
                JointPd::default(),
                1.0 / rate,
            )
            .context("MPC-tau controller")?
            .into(),
        ),
        Ctl::MpcVm => AnyController::Vm(
            vm(vm_cfg)
                .and_then(|c| {
                    c.with_disturbance_observer(model.clone(), settings.observer_config(sea))
                })
                .context("MPC-v_m controller with observer")?
                .into(),
        ),
        Ctl::MpcVmNoObserver => AnyController::Vm(vm(vm_cfg).context("MPC-v_m controller")?.into()),
        Ctl::MpcVmHoldTorque => AnyController::Vm(
            vm(hold_torque_config(vm_cfg))
                .and_then(|c| {
                    c.with_disturbance_observer(model.clone(), settings.observer_config(sea))
                })
                .context("MPC-v_m controller (hold-torque reference) with observer")?
                .into(),
        ),
        _ => unreachable!("feedforward controllers are handled above"),
    })
}

/// Largest entries of a feedforward plan over `[0, t_end]` (1 ms samples; the motor
/// velocity as the MPC uses it, held over 10 ms intervals).
fn plan_stats(plan: &FeedforwardPlan, t_end: f64) -> Value {
    let n = (t_end / FF_PLAN_DT).round() as usize;
    let (mut v, mut vh, mut tau, mut t_v) = (0.0f64, 0.0f64, 0.0f64, 0.0);
    for k in 0..=n {
        let t = k as f64 * FF_PLAN_DT;
        let a = plan.motor_velocity(t).amax();
        if a > v {
            v = a;
            t_v = t;
        }
        vh = vh.max(plan.motor_velocity_over(t, 0.01).amax());
        tau = tau.max(plan.joint_torque(t).amax());
    }
    json!({
        "max_abs_motor_velocity_ref_rad_s": v,
        "at_s": t_v,
        "max_abs_motor_velocity_ref_over_10ms_rad_s": vh,
        "max_abs_torque_ref_nm": tau,
    })
}

/// Sample interval of the feedforward plans (s): the 1 kHz IK loop of §2.5.3.
const FF_PLAN_DT: f64 = 1e-3;

/// Feedforward plan for `reference`: the baseline's IK (`IdConfig::default().ik`) from
/// [`Q0`], stepped every [`FF_PLAN_DT`] over the run plus one MPC horizon, built as
/// `config` says.
fn ff_plan(
    model: &Model,
    sea: &SeaParams,
    config: &FeedforwardConfig,
    reference: &dyn TaskReference,
    t_end: f64,
    horizon: f64,
) -> Result<FeedforwardPlan, ExpError> {
    FeedforwardPlan::from_task_reference_with(
        model,
        sea,
        config,
        &IdConfig::default().ik,
        &DVector::from_column_slice(&Q0),
        reference,
        0.0,
        t_end + horizon + 0.02,
        FF_PLAN_DT,
    )
    .context("feedforward plan (IK + RNEA of the reference)")
}

/// The `mpc_vm_hold_torque_ref` variant of a MPC-v_m configuration.
fn hold_torque_config(mut c: MpcConfig) -> MpcConfig {
    c.vm_input_reference = VmInputReference::HoldTorque;
    c.weights.r_nu_joint_side = false;
    c
}

/// `K_q − (natural stiffness)` by central differences of the controller's whole update
/// w.r.t. the measured joint positions (step 1e-6 rad), on clones of `ctrl` taken before
/// its update at `t`. Torque commands: `−∂τ_cmd/∂q` (eq. 3.11 incl. everything the
/// controller does); motor-velocity commands: `−k_s (∂v_m/∂q) δt / r` (eq. 3.12).
fn fd_stiffness(
    ctrl: &AnyController,
    t: f64,
    state: &PlantState,
    reference: &dyn TaskReference,
    sea: &SeaParams,
    period: f64,
) -> sea_mpc::Result<Stiffness> {
    let h = 1e-6;
    let mut k = Stiffness::zeros();
    for j in 0..6 {
        let mut cmd = [DVector::zeros(6), DVector::zeros(6)];
        for (slot, sign) in [(0, 1.0), (1, -1.0)] {
            let mut c = ctrl.clone();
            let mut s = state.clone();
            s.q[j] += sign * h;
            cmd[slot] = match c.get().update(t, &s, reference)?.command {
                ActuatorCommand::Torque(tq) => tq,
                ActuatorCommand::MotorVelocity(vm) => DVector::from_fn(6, |i, _| {
                    sea.spring_stiffness[i] * vm[i] * period / sea.gear_ratio[i]
                }),
            };
        }
        for i in 0..6 {
            k[(i, j)] = -(cmd[0][i] - cmd[1][i]) / (2.0 * h);
        }
    }
    Ok(k)
}

struct Experiment<'a> {
    ctrl_model: &'a Model,
    plant_model: &'a Model,
    /// The nominal actuator parameters (`sea_arm.sea.toml`); diagnostic rows derive the
    /// controller's and the plant's from them ([`Ctl::ctrl_sea`], [`Ctl::plant_sea`]).
    sea: &'a SeaParams,
    rate: f64,
    reference: &'a dyn TaskReference,
    t_end: f64,
}

fn run(c: Ctl, e: &Experiment, settings: &Settings) -> Result<RunLog, ExpError> {
    let (plant_model, rate, reference) = (e.plant_model, e.rate, e.reference);
    let ctrl_sea = c.ctrl_sea(e.sea);
    let plant_sea = c.plant_sea(e.sea);
    let sea = &ctrl_sea;
    let plan = if c.is_ff() {
        let cfg = c.mpc_config(settings);
        let p = ff_plan(
            e.ctrl_model,
            sea,
            &c.ff_config(&plant_sea),
            reference,
            e.t_end,
            cfg.horizon,
        )?;
        let p = if c == Ctl::MpcVmFf3 {
            // MPC-v_m-ff3: the interval input from the MPC's own prediction step
            let h = cfg.horizon / cfg.nodes as f64 / cfg.substeps as f64;
            p.discrete_step_consistent(e.ctrl_model, sea, h, cfg.spring_implicitness)
                .context("MPC-v_m-ff3 plan (discrete prediction step)")?
        } else {
            p
        };
        Some(Arc::new(p))
    } else {
        None
    };
    let ff_stats = plan.as_ref().map(|p| plan_stats(p, e.t_end));
    let mut ctrl = make_controller(c, e.ctrl_model, sea, rate, settings, plan)?;
    let q0 = DVector::from_column_slice(&Q0);
    let st = PlantState::at_rest(plant_model, &plant_sea, &q0).context("plant rest state at Q0")?;
    let mut plant = SeaPlant::new(plant_model.clone(), plant_sea.clone(), st, c.plant_dt())
        .context("SEA plant")?;
    let mut d = Data::new(plant_model);
    let fid = plant_model
        .frame_id("ee")
        .context("end-effector frame of the plant")?;
    let steps = (e.t_end * rate).round() as usize;
    let mut log = RunLog {
        ff_plan: ff_stats,
        ..RunLog::default()
    };
    let k_stiff = steps / 2;
    for k in 0..steps {
        let t = k as f64 / rate;
        if k == k_stiff {
            log.stiffness_fd =
                fd_stiffness(&ctrl, t, &plant.state, reference, sea, 1.0 / rate).ok();
            log.stiffness_at = Some((t, plant.state.clone()));
        }
        let t0 = Instant::now();
        let c0 = thread_cpu_us();
        let out = match ctrl.get().update(t, &plant.state, reference) {
            Ok(o) => o,
            Err(err) => {
                log.diverged = true;
                log.diverged_at = Some(t);
                log.diverged_reason = Some(format!("controller error: {err}"));
                break;
            }
        };
        let el = t0.elapsed().as_secs_f64() * 1e6;
        let el_cpu = thread_cpu_us() - c0;
        if c.is_mpc() {
            log.solve_us.push(el);
            log.solve_cpu_us.push(el_cpu);
        }
        if let Ok(ks) = ctrl.get().added_stiffness(t, &plant.state, reference) {
            log.stiffness_trace.push((t, ks));
            if k == k_stiff {
                log.stiffness = Some(ks);
            }
        }
        let tau_meas = plant.state.spring_torque(plant.params());
        log.tau_cmd_j2.push(match &out.command {
            ActuatorCommand::Torque(tq) => tq[1],
            ActuatorCommand::MotorVelocity(_) => f64::NAN,
        });
        log.tau_meas_j2.push(tau_meas[1]);
        dynamics::forward_kinematics(plant_model, &mut d, &plant.state.q)
            .context("plant forward kinematics")?;
        let pl = dynamics::frame_placement(plant_model, &d, fid);
        let r = reference.at(t);
        log.t.push(t);
        log.p.push(pl.trans);
        log.p_ref.push(r.position);
        log.e_o.push(orientation_error(&r.rotation, &pl.rot));
        let far = (pl.trans - r.position).norm() > 0.5;
        let reason = if out.status == ControlStatus::Diverged {
            Some("controller status Diverged (safe hold)".to_string())
        } else if far {
            Some("end effector more than 0.5 m from the reference".to_string())
        } else if let Err(err) = plant.step(&out.command, 1.0 / rate) {
            Some(format!("plant: {err}"))
        } else {
            None
        };
        if reason.is_some() {
            log.diverged = true;
            log.diverged_at = Some(t);
            log.diverged_reason = reason;
            break;
        }
    }
    Ok(log)
}

fn ise(log: &RunLog) -> ([f64; 3], [f64; 3]) {
    let n = log.t.len().max(1) as f64;
    let mut p = [0.0; 3];
    let mut r = [0.0; 3];
    for i in 0..log.t.len() {
        let e = log.p_ref[i] - log.p[i];
        for a in 0..3 {
            p[a] += e[a] * e[a] / n;
            r[a] += log.e_o[i][a] * log.e_o[i][a] / n;
        }
    }
    (p, r)
}

#[repr(C)]
struct Timespec {
    tv_sec: i64,
    tv_nsec: i64,
}

unsafe extern "C" {
    fn clock_gettime(clk: i32, ts: *mut Timespec) -> i32;
}

/// Thread CPU time in µs (Linux `CLOCK_THREAD_CPUTIME_ID` = 3), the clock of
/// `crates/sea-mpc/examples/timing.rs`; NaN if the clock is unavailable.
fn thread_cpu_us() -> f64 {
    let mut ts = Timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec into the valid pointer we pass.
    let rc = unsafe { clock_gettime(3, &mut ts) };
    if rc != 0 {
        return f64::NAN;
    }
    ts.tv_sec as f64 * 1e6 + ts.tv_nsec as f64 * 1e-3
}

/// `/proc/loadavg`'s 1/5/15-minute load averages (empty if unavailable).
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

fn pct(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    s[((s.len() - 1) as f64 * q).round() as usize]
}

fn mat_json(m: &SMatrix<f64, 6, 6>) -> Value {
    json!(
        (0..6)
            .map(|i| (0..6).map(|j| m[(i, j)]).collect::<Vec<_>>())
            .collect::<Vec<_>>()
    )
}

/// Command-line options.
struct Args {
    out: PathBuf,
    quick: bool,
    csv: bool,
    only: Option<Vec<String>>,
    rates: Vec<f64>,
    settings: Settings,
}

fn parse_args() -> Result<Args, ExpError> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut a = Args {
        out: PathBuf::from("target/mpc_experiments"),
        quick: false,
        csv: false,
        only: None,
        rates: vec![250.0, 1000.0],
        settings: Settings::default(),
    };
    fn num<T: std::str::FromStr>(flag: &str, v: Option<&String>) -> Result<T, ExpError> {
        let v = v.ok_or_else(|| ExpError::Usage(format!("{flag} needs a value")))?;
        v.parse()
            .map_err(|_| ExpError::Usage(format!("{flag}: cannot parse `{v}`")))
    }
    let mut it = args.iter();
    while let Some(flag) = it.next() {
        match flag.as_str() {
            "--out" => {
                a.out = PathBuf::from(
                    it.next()
                        .ok_or_else(|| ExpError::Usage("--out needs a folder".into()))?,
                )
            }
            "--quick" => a.quick = true,
            "--csv" => a.csv = true,
            "--r-nu-motor-side" => a.settings.r_nu_motor_side = true,
            "--mpc-theta" => a.settings.theta = Some(num(flag, it.next())?),
            "--observer-gain" => a.settings.observer_gain = Some(num(flag, it.next())?),
            "--mpc-nodes" => a.settings.nodes = Some(num(flag, it.next())?),
            "--mpc-horizon" => a.settings.horizon = Some(num(flag, it.next())?),
            "--mpc-substeps" => a.settings.substeps = Some(num(flag, it.next())?),
            "--only" => {
                let v = it
                    .next()
                    .ok_or_else(|| ExpError::Usage("--only needs a list".into()))?;
                a.only = Some(v.split(',').map(String::from).collect());
            }
            "--rates" => {
                let v = it
                    .next()
                    .ok_or_else(|| ExpError::Usage("--rates needs a list".into()))?;
                a.rates = v
                    .split(',')
                    .map(|r| {
                        r.parse::<f64>()
                            .ok()
                            .filter(|x| x.is_finite() && *x > 0.0)
                            .ok_or_else(|| ExpError::Usage(format!("--rates: bad rate `{r}`")))
                    })
                    .collect::<Result<_, _>>()?;
            }
            other => return Err(ExpError::Usage(format!("unknown argument `{other}`"))),
        }
    }
    Ok(a)
}

/// Summary of a run's added-stiffness evolution (largest entry at every update), plus a
/// copy decimated to one sample per `every` seconds.
fn stiffness_evolution(log: &RunLog, every: f64) -> Value {
    let amax: Vec<f64> = log.stiffness_trace.iter().map(|(_, k)| k.amax()).collect();
    let mut t = Vec::new();
    let mut m = Vec::new();
    let mut next = 0.0;
    for (i, (ti, _)) in log.stiffness_trace.iter().enumerate() {
        if *ti + 1e-9 >= next {
            t.push(*ti);
            m.push(amax[i]);
            next += every;
        }
    }
    json!({
        "max_abs_entry": {"median": pct(&amax, 0.5), "p10": pct(&amax, 0.1), "p90": pct(&amax, 0.9), "max": pct(&amax, 1.0), "min": pct(&amax, 0.0)},
        "sample_every_s": every,
        "t_s": t,
        "max_abs_entry_nm_per_rad": m,
    })
}

/// Parts of the inverse-dynamics stiffness (eq. 3.11) at the representative point:
/// gravity compensation `−∂g/∂q`, the linearised task-space PD `M J⁺ K_P J`, the wrist
/// `k_P`, and the rest (Coriolis, `∂M/∂q`, integral, …).
fn id_stiffness_parts(model: &Model, q: &DVector<f64>, k: &Stiffness) -> Result<Value, ExpError> {
    let mut d = Data::new(model);
    let z = DVector::zeros(6);
    dynamics::rnea_derivatives(model, &mut d, q, &z, &z).context("dg/dq for the analysis")?;
    let grav = Stiffness::from_fn(|i, j| -d.dtau_dq[(i, j)]);
    let m = dynamics::crba(model, &mut d, q)
        .context("mass matrix for the analysis")?
        .clone();
    dynamics::forward_kinematics(model, &mut d, q).context("FK for the analysis")?;
    let mut jac = DMatrix::zeros(6, 6);
    let fid = model.frame_id("ee").context("ee frame")?;
    dynamics::frame_jacobian(model, &d, fid, &mut jac).context("Jacobian for the analysis")?;
    let cfg = IdConfig::default();
    let (jp, _) = pinv_thresholded(&jac, cfg.sigma_min);
    let kp = DMatrix::from_diagonal(&DVector::from_column_slice(&cfg.kp));
    let task_dm = &m * jp * kp * &jac;
    let task = Stiffness::from_fn(|i, j| task_dm[(i, j)]);
    let wrist = Stiffness::from_diagonal(&Vector6::from_column_slice(&cfg.joint_pd.kp));
    let rest = k - grav - task - wrist;
    Ok(json!({
        "total": mat_json(k), "total_max_abs": k.amax(),
        "gravity_minus_dg_dq": mat_json(&grav), "gravity_max_abs": grav.amax(),
        "task_pd_m_jpinv_kp_j": mat_json(&task), "task_pd_max_abs": task.amax(),
        "wrist_kp": mat_json(&wrist), "wrist_kp_max_abs": wrist.amax(),
        "rest": mat_json(&rest), "rest_max_abs": rest.amax(),
        "mass_matrix_kg_m2": mat_json(&Stiffness::from_fn(|i, j| m[(i, j)])),
    }))
}

/// MPC-v_m's eq.-3.12 stiffness read as a gear-velocity feedback rate:
/// `−(∂v_m/∂q)/r = ΔK / (k_s δt)` (1/s), and `ΔK` relative to the natural `k_s`.
fn vm_stiffness_parts(k: &Stiffness, sea: &SeaParams, period: f64) -> Value {
    let rate = Stiffness::from_fn(|i, j| k[(i, j)] / (sea.spring_stiffness[i] * period));
    let rel = Stiffness::from_fn(|i, j| k[(i, j)] / sea.spring_stiffness[i]);
    json!({
        "total": mat_json(k), "total_max_abs": k.amax(),
        "gear_velocity_feedback_per_s": mat_json(&rate), "gear_velocity_feedback_max_abs": rate.amax(),
        "relative_to_k_s": mat_json(&rel), "relative_to_k_s_max_abs": rel.amax(),
        "control_period_s": period,
    })
}

/// MPC-v_m's 18-dimensional state of plant state `s`: joint positions, joint
/// velocities, gear positions.
fn vm_state(s: &PlantState) -> SVector<f64, 18> {
    SVector::<f64, 18>::from_fn(|i, _| match i {
        0..6 => s.q[i],
        6..12 => s.v[i - 6],
        _ => s.q_g[i - 12],
    })
}

/// Diagnostic for the analysis (not used to pick any default): MPC-v_m's eq.-3.12
/// stiffness at the representative state of the nominal run, with the Gauss–Newton
/// iterations run to convergence at that state (30 iterations at a frozen time), for the
/// default weights and for variants that remove one cost term or change the input weight
/// or the shooting grid. It shows which term of eq. 3.7 the stiffness comes from.
fn vm_weight_study(
    model: &Model,
    sea: &SeaParams,
    reference: &dyn TaskReference,
    t: f64,
    s: &PlantState,
    period: f64,
) -> Result<Value, ExpError> {
    let x = vm_state(s);
    let base = MpcConfig::new(MpcKind::MotorVelocity);
    let variant = |f: &dyn Fn(&mut MpcConfig)| {
        let mut c = base.clone();
        f(&mut c);
        c
    };
    let variants: Vec<(&str, MpcConfig)> = vec![
        ("default (Table A.2, R_nu on v_m / r)", base.clone()),
        ("Q_pos = 0", variant(&|c| c.weights.q_pos = 0.0)),
        ("Q_o = 0", variant(&|c| c.weights.q_o = 0.0)),
        ("Q_w = 0", variant(&|c| c.weights.q_w = 0.0)),
        (
            "terminal weights = 0",
            variant(&|c| {
                c.weights.qf_pos = 0.0;
                c.weights.qf_o = 0.0;
                c.weights.qf_w = 0.0;
            }),
        ),
        (
            "R_nu x 10",
            variant(&|c| c.weights.r_nu.iter_mut().for_each(|r| *r *= 10.0)),
        ),
        (
            "R_nu x 100",
            variant(&|c| c.weights.r_nu.iter_mut().for_each(|r| *r *= 100.0)),
        ),
        (
            "R_nu on motor-side v_m (literal Table A.2, = x r^2)",
            variant(&|c| c.weights.r_nu_joint_side = false),
        ),
        (
            "125 nodes (4 ms grid, same 0.5 s horizon)",
            variant(&|c| c.nodes = 125),
        ),
        (
            "25 nodes (20 ms grid, same 0.5 s horizon)",
            variant(&|c| c.nodes = 25),
        ),
    ];
    let mut rows = Vec::new();
    for (name, cfg) in variants {
        let mut mpc = MpcVm::new(model.clone(), sea.clone(), MpcKind::MotorVelocity, cfg)
            .context(format!("study MPC `{name}`"))?;
        let mut out = None;
        for _ in 0..30 {
            out = Some(mpc.update(t, &x, reference).context("study RTI")?);
        }
        let Some(o) = out else { continue };
        let k = Stiffness::from_fn(|i, j| {
            -sea.spring_stiffness[i] * o.gain[(i, j)] * period / sea.gear_ratio[i]
        });
        let (mut bi, mut bj) = (0, 0);
        for i in 0..6 {
            for j in 0..6 {
                if k[(i, j)].abs() > k[(bi, bj)].abs() {
                    (bi, bj) = (i, j);
                }
            }
        }
        rows.push(json!({
            "variant": name,
            "status_ok": o.status == MpcStatus::Ok,
            "max_abs_added_stiffness_nm_per_rad": k.amax(),
            "argmax_row_col": [bi, bj],
            "diagonal": (0..6).map(|i| k[(i, i)]).collect::<Vec<_>>(),
        }));
    }
    Ok(json!({
        "note": "diagnostic only: converged GN at the representative state of the nominal MPC-v_m run; no default was changed from it",
        "t_s": t,
        "control_period_s": period,
        "variants": rows,
    }))
}

/// Converged Gauss–Newton first-stage gain of MPC-v_m at state `x` and frozen time `t`:
/// iterate until the gain changes by less than 1e-9 relative (at most 80 iterations).
/// Returns the gain, the iterations used, the last relative change and the clamped stages.
fn converged_vm_gain(
    mpc: &mut MpcVm,
    t: f64,
    x: &SVector<f64, 18>,
    reference: &dyn TaskReference,
) -> Result<(SMatrix<f64, 6, 18>, usize, f64, usize, bool), ExpError> {
    let mut last: Option<SMatrix<f64, 6, 18>> = None;
    let (mut change, mut iters, mut clamped, mut ok) = (f64::INFINITY, 0, 0, true);
    for i in 0..80 {
        let o = mpc.update(t, x, reference).context("grid-study RTI")?;
        ok &= o.status == MpcStatus::Ok;
        clamped = o.clamped_stages;
        iters = i + 1;
        if let Some(g) = last {
            change = (o.gain - g).amax() / o.gain.amax().max(1e-12);
        }
        last = Some(o.gain);
        if change < 1e-9 {
            break;
        }
    }
    let g = last.unwrap_or_else(SMatrix::zeros);
    Ok((g, iters, change, clamped, ok))
}

/// Diagnostic for reading (a) of the stiffness question (not used to pick any default):
/// MPC-v_m's first-stage feedback gain at the representative state of the nominal run,
/// converged, for shooting grids from 20 ms down to 0.5 ms over the same 0.5 s horizon.
/// The stage costs are the interval length times eq. 3.7 (a discretised integral), so as
/// the grid is refined the discrete Riccati gain converges to the continuous-time LQR gain
/// `L_lqr(t_0)` of the linearised problem, which is what eqs. 3.14–3.16 integrate over δt
/// (a continuous-time SLQ solver returns it directly). Two more rows keep the 10 ms input
/// interval (zero-order hold) but integrate it with 10 and 20 steps, separating the
/// integrator's error from the interval length. Eq. 3.12 is evaluated with the control
/// period `period` for every row.
fn vm_grid_study(
    model: &Model,
    sea: &SeaParams,
    reference: &dyn TaskReference,
    t: f64,
    s: &PlantState,
    period: f64,
) -> Result<Value, ExpError> {
    let x = vm_state(s);
    // (R_nu on the joint-side v_m / r = the crate default, nodes, substeps)
    let mut grids: Vec<(bool, usize, usize)> = [25, 50, 100, 125, 250, 500, 1000]
        .into_iter()
        .map(|n| (true, n, 1))
        .collect();
    grids.extend([(true, 50, 10), (true, 50, 20)]);
    // the literal motor-side R_nu reading, for comparison
    grids.extend([25, 50, 125, 500, 1000].into_iter().map(|n| (false, n, 1)));
    let mut rows = Vec::new();
    let mut fine: Vec<(bool, f64, Stiffness)> = Vec::new();
    for (joint_side, nodes, substeps) in grids {
        let mut cfg = MpcConfig::new(MpcKind::MotorVelocity);
        cfg.nodes = nodes;
        cfg.substeps = substeps;
        cfg.weights.r_nu_joint_side = joint_side;
        let h = cfg.horizon / nodes as f64;
        let mut mpc = MpcVm::new(model.clone(), sea.clone(), MpcKind::MotorVelocity, cfg).context(
            format!("grid-study MPC ({nodes} nodes, {substeps} substeps)"),
        )?;
        let (g, iters, change, clamped, ok) = converged_vm_gain(&mut mpc, t, &x, reference)?;
        let k = Stiffness::from_fn(|i, j| {
            -sea.spring_stiffness[i] * g[(i, j)] * period / sea.gear_ratio[i]
        });
        let rate = Stiffness::from_fn(|i, j| -g[(i, j)] / sea.gear_ratio[i]);
        if substeps == 1 && nodes >= 500 {
            fine.push((joint_side, h, k));
        }
        rows.push(json!({
            "r_nu": if joint_side { "joint side v_m / r (default)" } else { "motor side v_m (literal)" },
            "nodes": nodes,
            "substeps": substeps,
            "input_interval_s": h,
            "integration_step_s": h / substeps as f64,
            "gn_iterations": iters,
            "last_relative_gain_change": change,
            "clamped_stages": clamped,
            "status_ok": ok,
            "max_abs_added_stiffness_nm_per_rad": k.amax(),
            "max_abs_gear_velocity_feedback_per_s": rate.amax(),
            "max_abs_gear_velocity_feedback_times_period": rate.amax() * period,
            "sh_fle_diagonal_nm_per_rad": k[(1, 1)],
            "diagonal": (0..6).map(|i| k[(i, i)]).collect::<Vec<_>>(),
            "added_stiffness_nm_per_rad": mat_json(&k),
        }));
    }
    // first-order (Richardson) extrapolation h -> 0 from the two finest grids of each reading
    let mut extrapolated = Vec::new();
    for side in [true, false] {
        let f: Vec<&(bool, f64, Stiffness)> = fine.iter().filter(|r| r.0 == side).collect();
        if let [(_, h1, k1), (_, h2, k2)] = f.as_slice() {
            let k0 = k2 + (k2 - k1) * (h2 / (h1 - h2));
            extrapolated.push(json!({
                "r_nu": if side { "joint side v_m / r (default)" } else { "motor side v_m (literal)" },
                "from_input_intervals_s": [h1, h2],
                "max_abs_added_stiffness_nm_per_rad": k0.amax(),
                "sh_fle_diagonal_nm_per_rad": k0[(1, 1)],
                "added_stiffness_nm_per_rad": mat_json(&k0),
            }));
        }
    }
    Ok(json!({
        "note": "diagnostic only: converged GN first-stage gain at the representative state of the nominal MPC-v_m run (no observer) for shooting grids of the same 0.5 s horizon; stage costs are h * eq. 3.7, so the gain converges to the continuous-time LQR gain as h -> 0; eq. 3.12 evaluated with the control period for every row; no default was changed from it",
        "t_s": t,
        "control_period_s": period,
        "rows": rows,
        "continuous_time_extrapolation": extrapolated,
    }))
}

fn main() -> Result<(), ExpError> {
    let Args {
        out,
        quick,
        csv,
        only,
        rates,
        settings,
    } = parse_args()?;
    let (wall_start, load_start) = (Instant::now(), load_average());
    std::fs::create_dir_all(&out).map_err(|source| ExpError::Io {
        action: "create",
        path: out.clone(),
        source,
    })?;
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let urdf = root.join("fixtures/urdf/sea_arm.urdf");
    let model = Model::from_urdf_file(&urdf).context(format!("loading {}", urdf.display()))?;
    let toml_path = root.join("fixtures/urdf/sea_arm.sea.toml");
    let toml = std::fs::read_to_string(&toml_path).map_err(|source| ExpError::Io {
        action: "read",
        path: toml_path.clone(),
        source,
    })?;
    let sea =
        SeaParams::from_toml_str(&toml).context(format!("parsing {}", toml_path.display()))?;
    let heavy = model
        .with_extra_mass(
            "payload",
            0.92,
            Vector3::new(0.0, 0.0, 0.05),
            Matrix3::identity() * 1e-3,
        )
        .context("adding the unmodelled 0.92 kg to frame `payload`")?;
    let mut d = Data::new(&model);
    dynamics::forward_kinematics(&model, &mut d, &DVector::from_column_slice(&Q0))
        .context("forward kinematics at Q0")?;
    let ee = model.frame_id("ee").context("end-effector frame")?;
    let pl = dynamics::frame_placement(&model, &d, ee);
    let t_half = if quick { 1.0 } else { 2.0 };
    let pick = PickPlace {
        p0: pl.trans,
        r0: pl.rot,
        t_half,
    };
    let steps = Steps {
        p0: pl.trans,
        r0: pl.rot,
        period: if quick { 0.6 } else { 1.0 },
    };
    let t_pick = 2.0 * t_half + 0.5;
    let t_steps = 5.0 * steps.period;

    let ctls: Vec<Ctl> = [
        Ctl::Id,
        Ctl::MpcTau,
        Ctl::MpcVm,
        Ctl::MpcVmNoObserver,
        Ctl::MpcVmHoldTorque,
        Ctl::MpcVmFf,
        Ctl::MpcVmFfNoObserver,
        Ctl::MpcVmFf2,
        Ctl::MpcVmFf2NoObserver,
        Ctl::MpcVmFf3,
    ]
    .into_iter()
    .chain(FF2_STUDIES)
    .filter(|c| {
        only.as_ref()
            .is_none_or(|o| o.iter().any(|n| n == c.name()))
    })
    .collect();
    let mut runs = Vec::new();
    let mut logs: Vec<(Ctl, &'static str, f64, RunLog)> = Vec::new();
    for &rate in &rates {
        for &c in &ctls {
            if c.study_only() && rate != 250.0 {
                continue;
            }
            for (exp, plant_model, reference, t_end) in [
                (
                    "pick_and_place",
                    &model,
                    &pick as &dyn TaskReference,
                    t_pick,
                ),
                (
                    "pick_and_place_unmodeled_0.92kg",
                    &heavy,
                    &pick as &dyn TaskReference,
                    t_pick,
                ),
                (
                    "reference_steps_10cm",
                    &model,
                    &steps as &dyn TaskReference,
                    t_steps,
                ),
            ] {
                let wall = Instant::now();
                let e = Experiment {
                    ctrl_model: &model,
                    plant_model,
                    sea: &sea,
                    rate,
                    reference,
                    t_end,
                };
                let log = run(c, &e, &settings)?;
                let (pi, ri) = ise(&log);
                let kmax = log.stiffness.map(|k| k.amax());
                eprintln!(
                    "{:>18} {:>32} {:>5} Hz: pos ISE [{:.2e} {:.2e} {:.2e}] rot ISE [{:.2e} {:.2e} {:.2e}] max|dK| {:>8.2} (fd {:>8.2}) diverged {} ({:.1} s)",
                    c.name(),
                    exp,
                    rate,
                    pi[0],
                    pi[1],
                    pi[2],
                    ri[0],
                    ri[1],
                    ri[2],
                    kmax.unwrap_or(f64::NAN),
                    log.stiffness_fd.map(|k| k.amax()).unwrap_or(f64::NAN),
                    log.diverged,
                    wall.elapsed().as_secs_f64()
                );
                let mut entry = json!({
                    "controller": c.name(),
                    "experiment": exp,
                    "rate_hz": rate,
                    "duration_s": t_end,
                    "position_ise_m2": {"x": pi[0], "y": pi[1], "z": pi[2]},
                    "rotation_ise_rad2": {"x": ri[0], "y": ri[1], "z": ri[2]},
                    "max_abs_added_stiffness_nm_per_rad": kmax,
                    "added_stiffness_nm_per_rad": log.stiffness.as_ref().map(mat_json),
                    "added_stiffness_time_s": log.stiffness_at.as_ref().map(|s| s.0),
                    "added_stiffness_finite_difference_nm_per_rad": log.stiffness_fd.as_ref().map(mat_json),
                    "max_abs_added_stiffness_finite_difference": log.stiffness_fd.map(|k| k.amax()),
                    "added_stiffness_evolution": stiffness_evolution(&log, 0.02),
                    "diverged": log.diverged,
                    "diverged_at_s": log.diverged_at,
                    "diverged_reason": log.diverged_reason,
                    "feedforward_plan": log.ff_plan,
                    "joint_level_feedback": c == Ctl::Id || c == Ctl::MpcTau,
                    "disturbance_observer": c.has_observer(),
                });
                if c.is_mpc() {
                    let cfg = c.mpc_config(&settings);
                    entry["mpc"] = json!({
                        "solve_time_us": {"median": pct(&log.solve_us, 0.5), "p99": pct(&log.solve_us, 0.99), "max": pct(&log.solve_us, 1.0)},
                        "solve_thread_cpu_us": {"median": pct(&log.solve_cpu_us, 0.5), "p99": pct(&log.solve_cpu_us, 0.99), "max": pct(&log.solve_cpu_us, 1.0)},
                        "load_average_after_run": load_average(),
                        "horizon_nodes": cfg.nodes,
                        "node_dt_s": cfg.horizon / cfg.nodes as f64,
                        "horizon_s": cfg.horizon,
                        "substeps": cfg.substeps,
                        "spring_implicitness_theta": cfg.spring_implicitness,
                        "weights": format!("{:?}", cfg.weights),
                        "vm_input_reference": format!("{:?}", cfg.vm_input_reference),
                        "updates": log.solve_us.len(),
                    });
                }
                runs.push(entry);
                if csv {
                    write_csv(&out, c, exp, rate, &log)?;
                }
                logs.push((c, exp, rate, log));
            }
        }
    }

    // "done when" checks, evaluated on the 250 Hz and 1 kHz runs
    let find = |c: Ctl, exp: &str, rate: f64| {
        runs.iter()
            .find(|r| r["controller"] == c.name() && r["experiment"] == exp && r["rate_hz"] == rate)
    };
    let find_log = |c: Ctl, exp: &str, rate: f64| {
        logs.iter()
            .find(|l| l.0 == c && l.1 == exp && l.2 == rate)
            .map(|l| &l.3)
    };
    let sum = |r: &Value, key: &str| -> f64 {
        ["x", "y", "z"]
            .iter()
            .map(|a| r[key][a].as_f64().unwrap_or(f64::NAN))
            .sum()
    };
    let mut checks = Vec::new();
    let mut analysis = Vec::new();
    for &rate in &rates {
        let (Some(id_n), Some(vm_n), Some(id_m), Some(vm_m), Some(tau_m)) = (
            find(Ctl::Id, "pick_and_place", rate),
            find(Ctl::MpcVm, "pick_and_place", rate),
            find(Ctl::Id, "pick_and_place_unmodeled_0.92kg", rate),
            find(Ctl::MpcVm, "pick_and_place_unmodeled_0.92kg", rate),
            find(Ctl::MpcTau, "pick_and_place_unmodeled_0.92kg", rate),
        ) else {
            continue;
        };
        let z = |r: &Value| r["position_ise_m2"]["z"].as_f64().unwrap_or(f64::NAN);
        let vm_growth = z(vm_m) / z(vm_n) - 1.0;
        let id_growth = z(id_m) / z(id_n) - 1.0;
        let kvm = vm_n["max_abs_added_stiffness_nm_per_rad"]
            .as_f64()
            .unwrap_or(f64::NAN);
        let kid = id_n["max_abs_added_stiffness_nm_per_rad"]
            .as_f64()
            .unwrap_or(f64::NAN);
        // the same comparison at every update of the two runs (same time grid)
        let over_run = match (
            find_log(Ctl::MpcVm, "pick_and_place", rate),
            find_log(Ctl::Id, "pick_and_place", rate),
        ) {
            (Some(lv), Some(li)) => {
                let pairs: Vec<(f64, f64)> = lv
                    .stiffness_trace
                    .iter()
                    .zip(&li.stiffness_trace)
                    .map(|(a, b)| (a.1.amax(), b.1.amax()))
                    .collect();
                let n = pairs.len().max(1) as f64;
                let below = pairs.iter().filter(|(v, i)| v < i).count() as f64 / n;
                let vmax: Vec<f64> = pairs.iter().map(|p| p.0).collect();
                let imax: Vec<f64> = pairs.iter().map(|p| p.1).collect();
                json!({
                    "fraction_of_updates_mpc_vm_below_id": below,
                    "median_mpc_vm": pct(&vmax, 0.5),
                    "median_id": pct(&imax, 0.5),
                })
            }
            _ => Value::Null,
        };
        // the same criteria for the declared MPC-v_m-ff variant (session 4)
        let ff_checks = |c: Ctl| match (
            find(c, "pick_and_place", rate),
            find(c, "pick_and_place_unmodeled_0.92kg", rate),
        ) {
            (Some(n), Some(m)) => {
                let steps = find(c, "reference_steps_10cm", rate);
                let growth = z(m) / z(n) - 1.0;
                let k = n["max_abs_added_stiffness_nm_per_rad"]
                    .as_f64()
                    .unwrap_or(f64::NAN);
                json!({
                    "nominal_position_ise_le_id": sum(n, "position_ise_m2") <= sum(id_n, "position_ise_m2"),
                    "nominal_rotation_ise_le_id": sum(n, "rotation_ise_rad2") <= sum(id_n, "rotation_ise_rad2"),
                    "mass_z_ise_growth": growth,
                    "mass_growth_le_25pct_and_id_grows_more": growth <= 0.25 && id_growth > growth,
                    "max_added_stiffness": k,
                    "stiffness_smaller_than_id": k < kid,
                    "diverged_any": n["diverged"].as_bool().unwrap_or(true) || m["diverged"].as_bool().unwrap_or(true),
                    "nominal_position_ise": sum(n, "position_ise_m2"),
                    "nominal_rotation_ise": sum(n, "rotation_ise_rad2"),
                    "id_nominal_position_ise": sum(id_n, "position_ise_m2"),
                    "id_nominal_rotation_ise": sum(id_n, "rotation_ise_rad2"),
                    "steps_diverged": steps.map(|r| r["diverged"].clone()),
                    "steps_position_ise": steps.map(|r| sum(r, "position_ise_m2")),
                    "steps_rotation_ise": steps.map(|r| sum(r, "rotation_ise_rad2")),
                })
            }
            _ => Value::Null,
        };
        let ff2_studies: Vec<Value> = FF2_STUDIES
            .iter()
            .map(|&c| json!({"controller": c.name(), "checks": ff_checks(c)}))
            .collect();
        checks.push(json!({
            "rate_hz": rate,
            "nominal_mpc_vm_position_ise_le_id": sum(vm_n, "position_ise_m2") <= sum(id_n, "position_ise_m2"),
            "nominal_mpc_vm_rotation_ise_le_id": sum(vm_n, "rotation_ise_rad2") <= sum(id_n, "rotation_ise_rad2"),
            "mass_mpc_vm_z_ise_growth": vm_growth,
            "mass_id_z_ise_growth": id_growth,
            "mass_mpc_vm_growth_le_25pct_and_id_grows_more": vm_growth <= 0.25 && id_growth > vm_growth,
            "mpc_vm_max_added_stiffness": kvm,
            "id_max_added_stiffness": kid,
            "mpc_vm_stiffness_smaller_than_id": kvm < kid,
            "stiffness_over_the_whole_run": over_run,
            "mpc_tau_diverged_with_unmodeled_mass": tau_m["diverged"],
            "mpc_vm_ff": ff_checks(Ctl::MpcVmFf),
            "mpc_vm_ff_no_observer": ff_checks(Ctl::MpcVmFfNoObserver),
            "mpc_vm_ff2": ff_checks(Ctl::MpcVmFf2),
            "mpc_vm_ff2_no_observer": ff_checks(Ctl::MpcVmFf2NoObserver),
            "mpc_vm_ff3": ff_checks(Ctl::MpcVmFf3),
            "ff2_studies_and_diagnostics": ff2_studies,
            "mass_mpc_vm_no_observer_z_ise_growth": match (
                find(Ctl::MpcVmNoObserver, "pick_and_place", rate),
                find(Ctl::MpcVmNoObserver, "pick_and_place_unmodeled_0.92kg", rate),
            ) {
                (Some(n), Some(m)) => json!(z(m) / z(n) - 1.0),
                _ => Value::Null,
            },
        }));
        // what the two stiffness matrices are made of, at the representative point
        let id_parts = match find_log(Ctl::Id, "pick_and_place", rate) {
            Some(RunLog {
                stiffness: Some(k),
                stiffness_at: Some((_, s)),
                ..
            }) => id_stiffness_parts(&model, &s.q, k)?,
            _ => Value::Null,
        };
        let vm_parts = |c: Ctl| match find_log(c, "pick_and_place", rate) {
            Some(RunLog {
                stiffness: Some(k), ..
            }) => vm_stiffness_parts(k, &sea, 1.0 / rate),
            _ => Value::Null,
        };
        let study = match find_log(Ctl::MpcVmNoObserver, "pick_and_place", rate) {
            Some(RunLog {
                stiffness_at: Some((t, s)),
                ..
            }) => vm_weight_study(&model, &sea, &pick, *t, s, 1.0 / rate)?,
            _ => Value::Null,
        };
        let grid_study = match find_log(Ctl::MpcVmNoObserver, "pick_and_place", rate) {
            Some(RunLog {
                stiffness_at: Some((t, s)),
                ..
            }) => vm_grid_study(&model, &sea, &pick, *t, s, 1.0 / rate)?,
            _ => Value::Null,
        };
        analysis.push(json!({
            "rate_hz": rate,
            "mpc_vm_weight_study": study,
            "mpc_vm_grid_study": grid_study,
            "inverse_dynamics": id_parts,
            "mpc_vm": vm_parts(Ctl::MpcVm),
            "mpc_vm_no_observer": vm_parts(Ctl::MpcVmNoObserver),
            "mpc_vm_ff": vm_parts(Ctl::MpcVmFf),
            "mpc_vm_ff_no_observer": vm_parts(Ctl::MpcVmFfNoObserver),
            "mpc_vm_ff2": vm_parts(Ctl::MpcVmFf2),
            "mpc_vm_ff2_no_observer": vm_parts(Ctl::MpcVmFf2NoObserver),
            "mpc_vm_ff3": vm_parts(Ctl::MpcVmFf3),
        }));
    }
    let k250 = find(Ctl::MpcVm, "pick_and_place", 250.0)
        .and_then(|r| r["max_abs_added_stiffness_nm_per_rad"].as_f64());
    let k1000 = find(Ctl::MpcVm, "pick_and_place", 1000.0)
        .and_then(|r| r["max_abs_added_stiffness_nm_per_rad"].as_f64());
    let kff2 = |rate: f64| {
        find(Ctl::MpcVmFf2, "pick_and_place", rate)
            .and_then(|r| r["max_abs_added_stiffness_nm_per_rad"].as_f64())
    };
    let (kff2_250, kff2_1000) = (kff2(250.0), kff2(1000.0));
    let done_when = done_when_block(&runs, &logs, &rates, (k250, k1000));
    let report = json!({
        "generator": "cargo run --release -p mpc_experiments",
        "urdf": "fixtures/urdf/sea_arm.urdf",
        "sea_params": "fixtures/urdf/sea_arm.sea.toml",
        "payload_kg": 1.46,
        "unmodeled_extra_mass_kg": 0.92,
        "plant_integrator": "RK4, 1 ms",
        "ise_definition": "eq. 3.17: mean over the run of the squared error per axis (position m^2, orientation error e_o of eq. 3.6)",
        "stiffness_time": "half-way through each run (representative time point, section 3.5.1); the evolution over the run is in added_stiffness_evolution",
        "stiffness_definition": "added stiffness in Nm/rad: inverse dynamics -d(tau_ff)/dq (central differences) + wrist k_P (eq. 3.11); MPC tau -L_q + wrist k_P; MPC v_m -k_s L_q dt / r (eq. 3.12, L_q = position block of the first-stage Riccati gain dv_m/dq, dt = control period). *_finite_difference: central differences of the whole controller update w.r.t. the measured q (observer, PD references, integrators included)",
        "mpc_vm_disturbance_observer": {
            "kind": "generalized-momentum observer on the controller's model, fed with the measured spring torque k_s (q_g - q); estimate added to the MPC prediction model as a constant joint torque over the horizon (offset-free MPC)",
            "gain_per_s": settings.observer_config(&sea).gain,
            "static_init": true,
            "controllers": ["mpc_vm", "mpc_vm_hold_torque_ref", "mpc_vm_ff"],
        },
        "mpc_vm_ff": {
            "declared": "declared by the lead before any measurement (session 4); not in the dissertation",
            "input_reference": "v_m,ref = r dq_g,ref/dt with q_g,ref = q_ref + tau_ref / k_s, tau_ref = RNEA(q_ref, dq_ref, ddq_ref); q_ref = the baseline's IK (IdConfig::default().ik) of the reference stepped at 1 ms from Q0; dq_ref, ddq_ref central differences on the 1 ms samples; on each 10 ms shooting interval the reference is r (q_g,ref(t+h) - q_g,ref(t)) / h",
            "weights": "Table A.2 MPC v_m column, R_nu on the motor-side v_m (r_nu_joint_side = false)",
            "plan_sample_interval_s": FF_PLAN_DT,
        },
        "mpc_vm_ff2": {
            "declared": "declared by the lead before any measurement (session 5); not in the dissertation; definition in crates/sea-mpc/README.md, section 'MPC-v_m-ff2: declared definition'",
            "plan": "as mpc_vm_ff, plus: (1) tau_ref clipped to +-max_torque, v_m,ref clipped to +-max_motor_velocity, q_g,ref(t+dt) = q_g,ref(t) + dt clip(v_m,ref(t)) / r; (2) + the joint damping/friction of the controller's prediction model: none (the MPC model has none); (3) v_m,ref = r (dq_g + T ddq_g), T = 1 / (2 pi motor_velocity_bandwidth_hz), central differences on the 1 ms samples",
            "mpc_configuration": "identical to mpc_vm_ff (MpcConfig::with_feedforward_reference, observer as mpc_vm)",
            "study_rows": "study_ff2_without_limits (no item 1), study_ff2_without_lag_compensation (no item 3), study_ff2_with_plant_losses_in_plan (item 2 with the plant's damping/friction, which the controller does not know); 250 Hz only",
            "diagnostic_rows": "diag_ff2_plant_without_losses (plant joint damping/friction = 0), diag_ff2_plant_1khz_motor_loop (plant and actuator model with a 1 kHz motor-velocity loop, plant RK4 0.1 ms), diag_ff2_plant_ideal_actuator (both), diag_ff2_plan_open_loop (the plan alone, no feedback), diag_ff2_mpc_{2,4}_substeps(_no_observer) (the MPC's prediction model integrates each 10 ms interval with 2 / 4 steps); 250 Hz only",
            "stiffness_dt_4ms": kff2_250,
            "stiffness_dt_1ms": kff2_1000,
            "stiffness_shrinks_with_dt": match (kff2_250, kff2_1000) { (Some(a), Some(b)) => b < a, _ => false },
        },
        "done_when": done_when,
        "load_average_start": load_start,
        "load_average_end": load_average(),
        "wall_time_s": wall_start.elapsed().as_secs_f64(),
        "mpc_vm_ff3": {
            "declared": "study row declared in crates/sea-mpc/README.md ('MPC-v_m-ff3: declared definition', session 6) before it was measured; not in the dissertation; does not change the default",
            "plan": "q_ref of the ff2 plan; v_k = (q_ref(t) - q_ref(t-h))/h, v_k+1 = (q_ref(t+h) - q_ref(t))/h, a = (v_k+1 - v_k)/h, tau = clip(RNEA(q_ref, v_k, a), +-max_torque), q_g = q_ref + theta h v_k+1 + tau / k_s; interval input v_m,ref(t) = clip(r (q_g(t+h) - q_g(t)) / h, +-max_motor_velocity): the least-squares input of the MPC's semi-implicit step (h = horizon / nodes / substeps, theta = spring_implicitness) from x_ref(t) to x_ref(t+h)",
            "mpc_configuration": "identical to mpc_vm_ff2 (MpcConfig::with_feedforward_reference, observer as mpc_vm)",
        },
        "runs": runs,
        "checks": checks,
        "stiffness_analysis": analysis,
        "mpc_vm_stiffness_shrinks_with_dt": json!({"dt_4ms": k250, "dt_1ms": k1000, "shrinks": match (k250, k1000) { (Some(a), Some(b)) => b < a, _ => false }}),
    });
    let path = out.join("mpc_report.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report)?).map_err(|source| {
        ExpError::Io {
            action: "write",
            path: path.clone(),
            source,
        }
    })?;
    grid_study_figure(&out, &analysis, &runs).map_err(|source| ExpError::Io {
        action: "write the grid-study figure to",
        path: out.clone(),
        source,
    })?;
    figures(&out, &logs, &runs).map_err(|source| ExpError::Io {
        action: "write figures to",
        path: out.clone(),
        source,
    })?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

/// Issue 3's "done when" criteria as one block: evaluated at the criterion rate (1 kHz, the
/// rate the issue requires the closed loop to run at) and, beside it, at the dissertation's
/// 250 Hz (reported, not the criterion). Every entry holds the boolean and the numbers it
/// compares. Criteria this experiment cannot evaluate name the command that does.
fn done_when_block(
    runs: &[Value],
    logs: &[(Ctl, &'static str, f64, RunLog)],
    rates: &[f64],
    (k_4ms, k_1ms): (Option<f64>, Option<f64>),
) -> Value {
    let find = |c: Ctl, exp: &str, rate: f64| {
        runs.iter()
            .find(|r| r["controller"] == c.name() && r["experiment"] == exp && r["rate_hz"] == rate)
    };
    let sum = |r: &Value, key: &str| -> f64 {
        ["x", "y", "z"]
            .iter()
            .map(|a| r[key][a].as_f64().unwrap_or(f64::NAN))
            .sum()
    };
    let z = |r: &Value| r["position_ise_m2"]["z"].as_f64().unwrap_or(f64::NAN);
    let kmax = |r: &Value| {
        r["max_abs_added_stiffness_nm_per_rad"]
            .as_f64()
            .unwrap_or(f64::NAN)
    };
    let shrinks = json!({
        "met": matches!((k_4ms, k_1ms), (Some(a), Some(b)) if b < a),
        "mpc_vm_max_added_stiffness_dt_4ms": k_4ms,
        "mpc_vm_max_added_stiffness_dt_1ms": k_1ms,
        "ratio_1ms_over_4ms": match (k_4ms, k_1ms) { (Some(a), Some(b)) => json!(b / a), _ => Value::Null },
        "expected_by_eq_3_12": "proportional to dt: 0.25 if the Riccati gain were the same at both rates",
    });
    let at = |rate: f64, label: &str| -> Value {
        let (Some(id_n), Some(vm_n), Some(id_m), Some(vm_m)) = (
            find(Ctl::Id, "pick_and_place", rate),
            find(Ctl::MpcVm, "pick_and_place", rate),
            find(Ctl::Id, "pick_and_place_unmodeled_0.92kg", rate),
            find(Ctl::MpcVm, "pick_and_place_unmodeled_0.92kg", rate),
        ) else {
            return json!({"rate_hz": rate, "label": label, "evaluated": false,
                "why": "the inverse_dynamics / mpc_vm runs at this rate are missing (--only / --rates)"});
        };
        let (p_vm, p_id) = (sum(vm_n, "position_ise_m2"), sum(id_n, "position_ise_m2"));
        let (r_vm, r_id) = (
            sum(vm_n, "rotation_ise_rad2"),
            sum(id_n, "rotation_ise_rad2"),
        );
        let (g_vm, g_id) = (z(vm_m) / z(vm_n) - 1.0, z(id_m) / z(id_n) - 1.0);
        let (k_vm, k_id) = (kmax(vm_n), kmax(id_n));
        let below = match (
            logs.iter()
                .find(|l| l.0 == Ctl::MpcVm && l.1 == "pick_and_place" && l.2 == rate),
            logs.iter()
                .find(|l| l.0 == Ctl::Id && l.1 == "pick_and_place" && l.2 == rate),
        ) {
            (Some(v), Some(i)) => {
                let n = v.3.stiffness_trace.len().min(i.3.stiffness_trace.len());
                let b =
                    v.3.stiffness_trace
                        .iter()
                        .zip(&i.3.stiffness_trace)
                        .filter(|(a, b)| a.1.amax() < b.1.amax())
                        .count();
                json!(b as f64 / n.max(1) as f64)
            }
            _ => Value::Null,
        };
        // the closed loop at this rate: MPC-v_m updated once per control period over every
        // experiment's whole duration, none stopped early
        let vm_runs: Vec<&Value> = runs
            .iter()
            .filter(|r| r["controller"] == Ctl::MpcVm.name() && r["rate_hz"] == rate)
            .collect();
        let full = |r: &Value| {
            let expected = (r["duration_s"].as_f64().unwrap_or(f64::NAN) * rate).round();
            r["mpc"]["updates"].as_f64() == Some(expected) && r["diverged"] == false
        };
        let loop_ok = vm_runs.len() == 3 && vm_runs.iter().all(|r| full(r));
        let cpu = vm_n["mpc"]["solve_thread_cpu_us"]["median"]
            .as_f64()
            .unwrap_or(f64::NAN);
        let tau_m = find(Ctl::MpcTau, "pick_and_place_unmodeled_0.92kg", rate);
        let met = [
            loop_ok,
            cpu <= 1000.0,
            p_vm <= p_id,
            r_vm <= r_id,
            g_vm <= 0.25 && g_id > g_vm,
            k_vm < k_id,
            shrinks["met"] == true,
        ];
        json!({
            "rate_hz": rate,
            "control_period_s": 1.0 / rate,
            "label": label,
            "evaluated": true,
            "all_met": met.iter().all(|&m| m),
            "closed_loop_runs_at_this_rate": {
                "met": met[0],
                "what": "mpc_vm updated once per control period over the whole duration of all three experiments, none diverged",
                "mpc_vm_runs": vm_runs.iter().map(|r| json!({
                    "experiment": r["experiment"], "updates": r["mpc"]["updates"],
                    "duration_s": r["duration_s"], "diverged": r["diverged"]})).collect::<Vec<_>>(),
            },
            "rti_median_le_1ms_one_core": {
                "met": met[1],
                "what": "median thread-CPU time of mpc_vm's controller update (one RTI + observer) in the nominal pick-and-place run, one thread",
                "median_thread_cpu_us": cpu,
                "p99_thread_cpu_us": vm_n["mpc"]["solve_thread_cpu_us"]["p99"],
                "median_wall_us": vm_n["mpc"]["solve_time_us"]["median"],
                "load_average_after_run": vm_n["mpc"]["load_average_after_run"],
                "states": 18, "horizon_nodes": vm_n["mpc"]["horizon_nodes"], "horizon_s": vm_n["mpc"]["horizon_s"],
                "dedicated_measurement": "cargo run --release -p sea-mpc --example timing (mpc_vm_rti.median_cpu_us) and tools/same_run_timing.sh",
            },
            "nominal_position_ise_le_id": {
                "met": met[2], "mpc_vm_m2": p_vm, "inverse_dynamics_m2": p_id,
                "mpc_vm_joint_level_feedback": vm_n["joint_level_feedback"],
            },
            "nominal_rotation_ise_le_id": {
                "met": met[3], "mpc_vm_rad2": r_vm, "inverse_dynamics_rad2": r_id,
                "mpc_vm_joint_level_feedback": vm_n["joint_level_feedback"],
            },
            "payload_z_ise_growth_le_25pct_and_id_grows_more": {
                "met": met[4],
                "mpc_vm_growth": g_vm, "inverse_dynamics_growth": g_id,
                "mpc_vm_z_ise_nominal_m2": z(vm_n), "mpc_vm_z_ise_payload_m2": z(vm_m),
                "inverse_dynamics_z_ise_nominal_m2": z(id_n), "inverse_dynamics_z_ise_payload_m2": z(id_m),
                "mpc_vm_disturbance_observer": vm_n["disturbance_observer"],
            },
            "max_added_stiffness_smaller_than_id": {
                "met": met[5],
                "mpc_vm_nm_per_rad": k_vm, "inverse_dynamics_nm_per_rad": k_id,
                "at_s": vm_n["added_stiffness_time_s"],
                "fraction_of_updates_mpc_vm_below_id": below,
            },
            "max_added_stiffness_shrinks_with_dt": shrinks.clone(),
            "mpc_tau_with_unmodeled_mass": {
                "diverged": tau_m.map(|r| r["diverged"].clone()),
                "z_ise_growth": tau_m.zip(find(Ctl::MpcTau, "pick_and_place", rate))
                    .map(|(m, n)| z(m) / z(n) - 1.0),
            },
        })
    };
    json!({
        "issue": 3,
        "criterion_rate_hz": 1000.0,
        "reading": "issue 3 requires the closed loop to run at 1 kHz in the experiment; the criteria are evaluated at that rate. The dissertation's 250 Hz is evaluated beside it and is reported, not the criterion.",
        "at_1000_hz": if rates.contains(&1000.0) { at(1000.0, "criterion rate") } else { json!({"evaluated": false, "why": "--rates without 1000"}) },
        "at_250_hz": if rates.contains(&250.0) { at(250.0, "dissertation rate, reported, not the criterion") } else { json!({"evaluated": false, "why": "--rates without 250"}) },
        "not_evaluated_by_this_experiment": {
            "dynamics_vs_pinocchio_1e-9": "cargo test -p sea-mpc --test pinocchio_reference",
            "rnea_crba_within_2x_native_pinocchio": "tools/same_run_timing.sh (writes fixtures/reference/same_run_timing.json)",
            "rti_le_1ms_dedicated_timing": "cargo run --release -p sea-mpc --example timing",
            "proptest_riccati_equals_dense_kkt_1e-8": "cargo test -p sea-mpc --test riccati_kkt",
            "proptest_sea_energy_conservation": "cargo test -p sea-mpc --test sea_plant",
        },
    })
}

fn write_csv(
    out: &std::path::Path,
    c: Ctl,
    exp: &str,
    rate: f64,
    log: &RunLog,
) -> Result<(), ExpError> {
    let mut text = String::from("t,ex,ey,ez,eox,eoy,eoz,tau_meas_sh_fle,max_abs_added_stiffness\n");
    for k in 0..log.t.len() {
        let e = log.p_ref[k] - log.p[k];
        let ks = log
            .stiffness_trace
            .get(k)
            .map(|s| s.1.amax())
            .unwrap_or(f64::NAN);
        text.push_str(&format!(
            "{},{},{},{},{},{},{},{},{}\n",
            log.t[k],
            e.x,
            e.y,
            e.z,
            log.e_o[k].x,
            log.e_o[k].y,
            log.e_o[k].z,
            log.tau_meas_j2[k],
            ks
        ));
    }
    let f = out.join(format!("{}_{}_{}hz.csv", c.name(), exp, rate));
    std::fs::write(&f, text).map_err(|source| ExpError::Io {
        action: "write",
        path: f,
        source,
    })
}

/// `fig_grid_study_stiffness_vs_interval.svg`: MPC-v_m's eq.-3.12 stiffness at 250 Hz
/// (largest entry, converged gain at the representative state) against the shooting
/// interval, for both readings of `R_ν`, with the inverse-dynamics value as a reference line.
fn grid_study_figure(
    out: &std::path::Path,
    analysis: &[Value],
    runs: &[Value],
) -> std::io::Result<()> {
    let Some(a) = analysis.iter().find(|a| a["rate_hz"] == 250.0) else {
        return Ok(());
    };
    let Some(rows) = a["mpc_vm_grid_study"]["rows"].as_array() else {
        return Ok(());
    };
    let mut series = Vec::new();
    for (side, label) in [
        ("joint side v_m / r (default)", "R_nu on v_m / r (default)"),
        (
            "motor side v_m (literal)",
            "R_nu on motor-side v_m (literal)",
        ),
    ] {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r["r_nu"] == side && r["substeps"] == 1)
            .filter_map(|r| {
                Some((
                    r["input_interval_s"].as_f64()? * 1e3,
                    r["max_abs_added_stiffness_nm_per_rad"].as_f64()?,
                ))
            })
            .collect();
        series.push((
            label.to_string(),
            pts.iter().map(|p| p.0).collect(),
            pts.iter().map(|p| p.1).collect(),
            false,
        ));
    }
    let id = runs
        .iter()
        .find(|r| {
            r["controller"] == "inverse_dynamics"
                && r["experiment"] == "pick_and_place"
                && r["rate_hz"] == 250.0
        })
        .and_then(|r| r["max_abs_added_stiffness_nm_per_rad"].as_f64());
    if let Some(k) = id {
        series.push((
            "inverse dynamics (eq. 3.11)".to_string(),
            vec![0.5, 20.0],
            vec![k, k],
            true,
        ));
    }
    std::fs::write(
        out.join("fig_grid_study_stiffness_vs_interval.svg"),
        svg::lines(
            "MPC v_m added stiffness (eq. 3.12, dt = 4 ms) vs shooting interval",
            "shooting interval h (ms); h -> 0 is the continuous-time gain",
            "max |dK| (Nm/rad)",
            &series,
        ),
    )
}

fn figures(
    out: &std::path::Path,
    logs: &[(Ctl, &'static str, f64, RunLog)],
    runs: &[Value],
) -> std::io::Result<()> {
    let get = |c: Ctl, exp: &str, rate: f64| {
        logs.iter()
            .find(|l| l.0 == c && l.1 == exp && l.2 == rate)
            .map(|l| &l.3)
    };
    let label = |c: Ctl| match c {
        Ctl::Id => "inverse dynamics",
        Ctl::MpcTau => "MPC tau",
        Ctl::MpcVm => "MPC v_m",
        Ctl::MpcVmNoObserver => "MPC v_m, no observer",
        Ctl::MpcVmHoldTorque => "MPC v_m, v_m,ref = r dq (study)",
        Ctl::MpcVmFf => "MPC v_m-ff (declared variant)",
        Ctl::MpcVmFfNoObserver => "MPC v_m-ff, no observer",
        Ctl::MpcVmFf2 => "MPC v_m-ff2 (declared variant)",
        Ctl::MpcVmFf2NoObserver => "MPC v_m-ff2, no observer",
        Ctl::MpcVmFf3 => "MPC v_m-ff3 (study)",
        other => other.name(),
    };
    let track = |exp: &str, axis: usize, ctls: &[Ctl]| {
        let mut series = Vec::new();
        if let Some(l) = get(Ctl::Id, exp, 250.0) {
            series.push((
                "reference".to_string(),
                l.t.clone(),
                l.p_ref.iter().map(|p| p[axis]).collect(),
                true,
            ));
        }
        for &c in ctls {
            if let Some(l) = get(c, exp, 250.0) {
                series.push((
                    label(c).to_string(),
                    l.t.clone(),
                    l.p.iter().map(|p| p[axis]).collect(),
                    false,
                ));
            }
        }
        series
    };
    let all = [
        Ctl::Id,
        Ctl::MpcTau,
        Ctl::MpcVm,
        Ctl::MpcVmNoObserver,
        Ctl::MpcVmHoldTorque,
        Ctl::MpcVmFf2,
        Ctl::MpcVmFf2NoObserver,
        Ctl::MpcVmFf3,
    ];
    std::fs::write(
        out.join("fig3_5_tracking_x.svg"),
        svg::lines(
            "Fig. 3.5: x tracking, nominal model (250 Hz)",
            "t [s]",
            "x [m]",
            &track("pick_and_place", 0, &all),
        ),
    )?;
    for (axis, n) in [(0, "x"), (2, "z")] {
        std::fs::write(
            out.join(format!("fig3_8_tracking_{n}_unmodeled_mass.svg")),
            svg::lines(
                &format!("Fig. 3.8: {n} tracking, +0.92 kg unmodelled (250 Hz)"),
                "t [s]",
                &format!("{n} [m]"),
                &track(
                    "pick_and_place_unmodeled_0.92kg",
                    axis,
                    &[Ctl::Id, Ctl::MpcVm, Ctl::MpcVmNoObserver, Ctl::MpcVmFf2],
                ),
            ),
        )?;
        std::fs::write(
            out.join(format!("fig3_10_steps_{n}.svg")),
            svg::lines(
                &format!("Fig. 3.10: {n} response to 10 cm steps (250 Hz)"),
                "t [s]",
                &format!("{n} [m]"),
                &track("reference_steps_10cm", axis, &all),
            ),
        )?;
    }
    let groups: Vec<String> = ["pos x", "pos y", "pos z", "rot x", "rot y", "rot z"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    for (fig, exp) in [
        ("fig3_7_ise_nominal", "pick_and_place"),
        (
            "fig3_9_ise_unmodeled_mass",
            "pick_and_place_unmodeled_0.92kg",
        ),
        ("fig3_11_ise_steps", "reference_steps_10cm"),
    ] {
        let mut series = Vec::new();
        for c in all {
            if let Some(r) = runs.iter().find(|r| {
                r["controller"] == c.name() && r["experiment"] == exp && r["rate_hz"] == 250.0
            }) {
                let mut v: Vec<f64> = ["x", "y", "z"]
                    .iter()
                    .map(|a| r["position_ise_m2"][a].as_f64().unwrap_or(f64::NAN))
                    .collect();
                v.extend(
                    ["x", "y", "z"]
                        .iter()
                        .map(|a| r["rotation_ise_rad2"][a].as_f64().unwrap_or(f64::NAN)),
                );
                let div = if r["diverged"] == true {
                    " (diverged)"
                } else {
                    ""
                };
                series.push((format!("{}{div}", label(c)), v));
            }
        }
        std::fs::write(
            out.join(format!("{fig}.svg")),
            svg::bars(
                &format!("{exp}: ISE (250 Hz)"),
                "ISE [m^2 | rad^2]",
                &groups,
                &series,
            ),
        )?;
    }
    // one colour scale for all heat maps: the largest entry of any of them
    let vmax = all
        .iter()
        .filter_map(|&c| get(c, "pick_and_place", 250.0).and_then(|l| l.stiffness))
        .map(|k| k.amax())
        .fold(1.0, f64::max);
    for c in all {
        if let Some(k) = get(c, "pick_and_place", 250.0).and_then(|l| l.stiffness) {
            let m: [[f64; 6]; 6] = std::array::from_fn(|i| std::array::from_fn(|j| k[(i, j)]));
            std::fs::write(
                out.join(format!("fig3_4_stiffness_{}.svg", c.name())),
                svg::heatmap(&format!("Fig. 3.4: |ΔK_q| {} [Nm/rad]", label(c)), &m, vmax),
            )?;
        }
    }
    // Fig. 3.3: evolution of the added stiffness over the pick-and-place run
    let mut series = Vec::new();
    for c in all {
        if let Some(l) = get(c, "pick_and_place", 250.0) {
            series.push((
                label(c).to_string(),
                l.stiffness_trace.iter().map(|s| s.0).collect(),
                l.stiffness_trace.iter().map(|s| s.1.amax()).collect(),
                false,
            ));
        }
    }
    std::fs::write(
        out.join("fig3_3_stiffness_evolution_max_entry.svg"),
        svg::lines(
            "Fig. 3.3 (variant): largest |ΔK_q| entry over the run (250 Hz)",
            "t [s]",
            "max |ΔK_q| [Nm/rad]",
            &series,
        ),
    )?;
    for c in [Ctl::MpcTau, Ctl::MpcVm] {
        if let Some(l) = get(c, "pick_and_place", 250.0) {
            let t: Vec<f64> = l.stiffness_trace.iter().map(|s| s.0).collect();
            let rows: Vec<_> = (0..6)
                .map(|j| {
                    (
                        format!("dK(q1, q{})", j + 1),
                        t.clone(),
                        l.stiffness_trace.iter().map(|s| s.1[(0, j)]).collect(),
                        false,
                    )
                })
                .collect();
            std::fs::write(
                out.join(format!("fig3_3_stiffness_row_q1_{}.svg", c.name())),
                svg::lines(
                    &format!(
                        "Fig. 3.3: added stiffness of joint 1, {} (250 Hz)",
                        label(c)
                    ),
                    "t [s]",
                    "ΔK_q(1, j) [Nm/rad]",
                    &rows,
                ),
            )?;
        }
    }
    let mut series = Vec::new();
    if let Some(l) = get(Ctl::Id, "reference_steps_10cm", 250.0) {
        series.push((
            "ID commanded".to_string(),
            l.t.clone(),
            l.tau_cmd_j2.clone(),
            true,
        ));
        series.push((
            "ID measured".to_string(),
            l.t.clone(),
            l.tau_meas_j2.clone(),
            false,
        ));
    }
    for (c, name) in [
        (Ctl::MpcVm, "MPC v_m measured"),
        (Ctl::MpcVmFf2, "MPC v_m-ff2 measured"),
    ] {
        if let Some(l) = get(c, "reference_steps_10cm", 250.0) {
            series.push((name.to_string(), l.t.clone(), l.tau_meas_j2.clone(), false));
        }
    }
    std::fs::write(
        out.join("fig3_12_torque_sh_fle.svg"),
        svg::lines(
            "Fig. 3.12: shoulder flexion torque at reference steps",
            "t [s]",
            "tau [Nm]",
            &series,
        ),
    )?;
    Ok(())
}
