//! Chapter 3 experiments in simulation (dissertation §3.5) on `fixtures/urdf/sea_arm.urdf`:
//! pick-and-place tracking with the nominal 1.46 kg payload, the same with an unmodelled
//! +0.92 kg, and 10 cm reference steps, for the inverse-dynamics baseline, MPC-τ and
//! MPC-v_m at 250 Hz and 1 kHz control rates. Writes `mpc_report.json` and SVG figures to
//! `--out` (default `target/mpc_experiments`).
//!
//! `cargo run --release -p mpc_experiments -- [--out DIR] [--quick]`

mod svg;

use nalgebra::{DVector, Matrix3, Rotation3, SMatrix, Vector3, Vector6};
use sea_mpc::controller::{
    ControlStatus, Controller, IdConfig, InverseDynamics, JointPd, MpcTauController,
    MpcVmController,
};
use sea_mpc::mpc::{MpcConfig, MpcKind};
use sea_mpc::observer::ObserverConfig;
use sea_mpc::sea::{ActuatorCommand, PlantState, SeaParams, SeaPlant};
use sea_mpc::task::{TaskRef, TaskReference, orientation_error};
use sea_mpc::{Data, Model, dynamics};
use serde_json::{Value, json};
use std::path::PathBuf;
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

#[derive(Default)]
struct RunLog {
    t: Vec<f64>,
    p: Vec<Vector3<f64>>,
    p_ref: Vec<Vector3<f64>>,
    e_o: Vec<Vector3<f64>>,
    tau_cmd_j2: Vec<f64>,
    tau_meas_j2: Vec<f64>,
    solve_us: Vec<f64>,
    diverged: bool,
    diverged_at: Option<f64>,
    stiffness: Option<SMatrix<f64, 6, 6>>,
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
}

impl Ctl {
    fn name(self) -> &'static str {
        match self {
            Ctl::Id => "inverse_dynamics",
            Ctl::MpcTau => "mpc_tau",
            Ctl::MpcVm => "mpc_vm",
            Ctl::MpcVmNoObserver => "mpc_vm_no_observer",
        }
    }
    fn is_mpc(self) -> bool {
        self != Ctl::Id
    }
    fn kind(self) -> MpcKind {
        if self == Ctl::MpcTau {
            MpcKind::Torque
        } else {
            MpcKind::MotorVelocity
        }
    }
}

/// Observer gain `K_O` (1/s) overridden on the command line (`--observer-gain`).
static OBSERVER_GAIN: std::sync::OnceLock<f64> = std::sync::OnceLock::new();

/// The observer configuration used for `mpc_vm` (crate default unless overridden).
fn observer_config(sea: &SeaParams) -> ObserverConfig {
    let mut c = ObserverConfig::new(&sea.max_torque);
    if let Some(k) = OBSERVER_GAIN.get() {
        c.gain = vec![*k; c.gain.len()];
    }
    c
}

/// MPC settings overridden on the command line (`--mpc-nodes`, `--mpc-substeps`).
#[allow(clippy::type_complexity)]
static MPC_OVERRIDES: std::sync::OnceLock<(Option<usize>, Option<usize>, Option<f64>)> =
    std::sync::OnceLock::new();

/// The crate's default MPC configuration with the command-line overrides applied (the
/// horizon stays 0.5 s).
fn mpc_config(kind: MpcKind) -> MpcConfig {
    let mut c = MpcConfig::new(kind);
    if let Some((nodes, substeps, theta)) = MPC_OVERRIDES.get() {
        if let Some(n) = nodes {
            c.nodes = *n;
        }
        if let Some(s) = substeps {
            c.substeps = *s;
        }
        if let Some(th) = theta {
            c.spring_implicitness = *th;
        }
    }
    c
}

fn make_controller(c: Ctl, model: &Model, sea: &SeaParams, rate: f64) -> Box<dyn Controller> {
    let q0 = DVector::from_column_slice(&Q0);
    match c {
        Ctl::Id => Box::new(
            InverseDynamics::new(model.clone(), IdConfig::default(), &q0).expect("ID controller"),
        ),
        Ctl::MpcTau => Box::new(
            MpcTauController::new(
                model.clone(),
                sea.clone(),
                mpc_config(MpcKind::Torque),
                JointPd::default(),
                1.0 / rate,
            )
            .expect("MPC tau"),
        ),
        Ctl::MpcVm => Box::new(
            MpcVmController::new(
                model.clone(),
                sea.clone(),
                mpc_config(MpcKind::MotorVelocity),
                1.0 / rate,
            )
            .and_then(|c| c.with_disturbance_observer(model.clone(), observer_config(sea)))
            .expect("MPC v_m"),
        ),
        Ctl::MpcVmNoObserver => Box::new(
            MpcVmController::new(
                model.clone(),
                sea.clone(),
                mpc_config(MpcKind::MotorVelocity),
                1.0 / rate,
            )
            .expect("MPC v_m"),
        ),
    }
}

fn run(
    c: Ctl,
    ctrl_model: &Model,
    plant_model: &Model,
    sea: &SeaParams,
    rate: f64,
    reference: &dyn TaskReference,
    t_end: f64,
) -> RunLog {
    let mut ctrl = make_controller(c, ctrl_model, sea, rate);
    let q0 = DVector::from_column_slice(&Q0);
    let st = PlantState::at_rest(plant_model, sea, &q0).expect("rest state");
    let mut plant = SeaPlant::new(plant_model.clone(), sea.clone(), st, 1e-3).expect("plant");
    let mut d = Data::new(plant_model);
    let fid = plant_model.frame_id("ee").expect("ee frame");
    let steps = (t_end * rate).round() as usize;
    let mut log = RunLog::default();
    let k_stiff = steps / 2;
    for k in 0..steps {
        let t = k as f64 / rate;
        let t0 = Instant::now();
        let out = match ctrl.update(t, &plant.state, reference) {
            Ok(o) => o,
            Err(_) => {
                log.diverged = true;
                log.diverged_at = Some(t);
                break;
            }
        };
        let el = t0.elapsed().as_secs_f64() * 1e6;
        if c.is_mpc() {
            log.solve_us.push(el);
        }
        if k == k_stiff {
            log.stiffness = ctrl.added_stiffness(t, &plant.state, reference).ok();
        }
        let tau_meas = plant.state.spring_torque(plant.params());
        log.tau_cmd_j2.push(match &out.command {
            ActuatorCommand::Torque(tq) => tq[1],
            ActuatorCommand::MotorVelocity(_) => f64::NAN,
        });
        log.tau_meas_j2.push(tau_meas[1]);
        dynamics::forward_kinematics(plant_model, &mut d, &plant.state.q).expect("fk");
        let pl = dynamics::frame_placement(plant_model, &d, fid);
        let r = reference.at(t);
        log.t.push(t);
        log.p.push(pl.trans);
        log.p_ref.push(r.position);
        log.e_o.push(orientation_error(&r.rotation, &pl.rot));
        let far = (pl.trans - r.position).norm() > 0.5;
        if out.status == ControlStatus::Diverged
            || far
            || plant.step(&out.command, 1.0 / rate).is_err()
        {
            log.diverged = true;
            log.diverged_at = Some(t);
            break;
        }
    }
    log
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

fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let mut out = PathBuf::from("target/mpc_experiments");
    let mut quick = false;
    let mut csv = false;
    let mut overrides: (Option<usize>, Option<usize>, Option<f64>) = (None, None, None);
    let mut only: Option<Vec<String>> = None;
    let mut rates = vec![250.0, 1000.0];
    let mut i = 1;
    while i < args.len() {
        match args[i].as_str() {
            "--out" if i + 1 < args.len() => {
                out = PathBuf::from(&args[i + 1]);
                i += 1;
            }
            "--quick" => quick = true,
            "--csv" => csv = true,
            "--mpc-theta" if i + 1 < args.len() => {
                overrides.2 = args[i + 1].parse::<f64>().ok();
                i += 1;
            }
            "--observer-gain" if i + 1 < args.len() => {
                if let Ok(k) = args[i + 1].parse::<f64>() {
                    let _ = OBSERVER_GAIN.set(k);
                }
                i += 1;
            }
            "--mpc-nodes" | "--mpc-substeps" if i + 1 < args.len() => {
                let v = args[i + 1].parse::<usize>().ok();
                if args[i] == "--mpc-nodes" {
                    overrides.0 = v;
                } else {
                    overrides.1 = v;
                }
                i += 1;
            }
            "--only" if i + 1 < args.len() => {
                only = Some(args[i + 1].split(',').map(String::from).collect());
                i += 1;
            }
            "--rates" if i + 1 < args.len() => {
                rates = args[i + 1]
                    .split(',')
                    .filter_map(|r| r.parse::<f64>().ok())
                    .collect();
                i += 1;
            }
            other => {
                eprintln!(
                    "unknown argument {other}; usage: mpc_experiments [--out DIR] [--quick] [--only mpc_vm,inverse_dynamics,...] [--rates 250,1000] [--csv] [--mpc-nodes N] [--mpc-substeps N] [--mpc-theta θ] [--observer-gain K_O]"
                );
                return std::process::ExitCode::from(2);
            }
        }
        i += 1;
    }
    let _ = MPC_OVERRIDES.set(overrides);
    if let Err(e) = std::fs::create_dir_all(&out) {
        eprintln!("cannot create {}: {e}", out.display());
        return std::process::ExitCode::from(1);
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let model = match Model::from_urdf_file(root.join("fixtures/urdf/sea_arm.urdf")) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("{e}");
            return std::process::ExitCode::from(1);
        }
    };
    let sea = match std::fs::read_to_string(root.join("fixtures/urdf/sea_arm.sea.toml"))
        .map_err(|e| e.to_string())
        .and_then(|t| SeaParams::from_toml_str(&t).map_err(|e| e.to_string()))
    {
        Ok(p) => p,
        Err(e) => {
            eprintln!("sea toml: {e}");
            return std::process::ExitCode::from(1);
        }
    };
    let heavy = model
        .with_extra_mass(
            "payload",
            0.92,
            Vector3::new(0.0, 0.0, 0.05),
            Matrix3::identity() * 1e-3,
        )
        .expect("payload frame");
    let mut d = Data::new(&model);
    dynamics::forward_kinematics(&model, &mut d, &DVector::from_column_slice(&Q0)).expect("fk");
    let pl = dynamics::frame_placement(&model, &d, model.frame_id("ee").expect("ee"));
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

    let ctls: Vec<Ctl> = [Ctl::Id, Ctl::MpcTau, Ctl::MpcVm, Ctl::MpcVmNoObserver]
        .into_iter()
        .filter(|c| {
            only.as_ref()
                .is_none_or(|o| o.iter().any(|n| n == c.name()))
        })
        .collect();
    let mut runs = Vec::new();
    let mut logs: Vec<(Ctl, &'static str, f64, RunLog)> = Vec::new();
    for &rate in &rates {
        for &c in &ctls {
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
                let log = run(c, &model, plant_model, &sea, rate, reference, t_end);
                let (pi, ri) = ise(&log);
                let kmax = log.stiffness.map(|k| k.amax());
                eprintln!(
                    "{:>16} {:>32} {:>5} Hz: pos ISE [{:.2e} {:.2e} {:.2e}] rot ISE [{:.2e} {:.2e} {:.2e}] max|dK| {:>8.2} diverged {} ({:.1} s)",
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
                    "diverged": log.diverged,
                    "diverged_at_s": log.diverged_at,
                    "joint_level_feedback": c == Ctl::Id || c == Ctl::MpcTau,
                    "disturbance_observer": c == Ctl::MpcVm,
                });
                if c.is_mpc() {
                    let cfg = mpc_config(c.kind());
                    entry["mpc"] = json!({
                        "solve_time_us": {"median": pct(&log.solve_us, 0.5), "p99": pct(&log.solve_us, 0.99), "max": pct(&log.solve_us, 1.0)},
                        "horizon_nodes": cfg.nodes,
                        "node_dt_s": cfg.horizon / cfg.nodes as f64,
                        "horizon_s": cfg.horizon,
                        "substeps": cfg.substeps,
                        "spring_implicitness_theta": cfg.spring_implicitness,
                        "weights": format!("{:?}", cfg.weights),
                        "updates": log.solve_us.len(),
                    });
                }
                runs.push(entry);
                if csv {
                    let mut text = String::from("t,ex,ey,ez,eox,eoy,eoz,tau_meas_sh_fle\n");
                    for k in 0..log.t.len() {
                        let e = log.p_ref[k] - log.p[k];
                        text.push_str(&format!(
                            "{},{},{},{},{},{},{},{}\n",
                            log.t[k],
                            e.x,
                            e.y,
                            e.z,
                            log.e_o[k].x,
                            log.e_o[k].y,
                            log.e_o[k].z,
                            log.tau_meas_j2[k]
                        ));
                    }
                    let f = out.join(format!("{}_{}_{}hz.csv", c.name(), exp, rate));
                    if let Err(e) = std::fs::write(&f, text) {
                        eprintln!("cannot write {}: {e}", f.display());
                    }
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
    let sum = |r: &Value, key: &str| -> f64 {
        ["x", "y", "z"]
            .iter()
            .map(|a| r[key][a].as_f64().unwrap_or(f64::NAN))
            .sum()
    };
    let mut checks = Vec::new();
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
            "mpc_tau_diverged_with_unmodeled_mass": tau_m["diverged"],
            "mass_mpc_vm_no_observer_z_ise_growth": match (
                find(Ctl::MpcVmNoObserver, "pick_and_place", rate),
                find(Ctl::MpcVmNoObserver, "pick_and_place_unmodeled_0.92kg", rate),
            ) {
                (Some(n), Some(m)) => json!(z(m) / z(n) - 1.0),
                _ => Value::Null,
            },
        }));
    }
    let k250 = find(Ctl::MpcVm, "pick_and_place", 250.0)
        .and_then(|r| r["max_abs_added_stiffness_nm_per_rad"].as_f64());
    let k1000 = find(Ctl::MpcVm, "pick_and_place", 1000.0)
        .and_then(|r| r["max_abs_added_stiffness_nm_per_rad"].as_f64());
    let report = json!({
        "generator": "cargo run --release -p mpc_experiments",
        "urdf": "fixtures/urdf/sea_arm.urdf",
        "sea_params": "fixtures/urdf/sea_arm.sea.toml",
        "payload_kg": 1.46,
        "unmodeled_extra_mass_kg": 0.92,
        "plant_integrator": "RK4, 1 ms",
        "ise_definition": "eq. 3.17: mean over the run of the squared error per axis (position m^2, orientation error e_o of eq. 3.6)",
        "stiffness_time": "half-way through each run (representative time point, section 3.5.1)",
        "mpc_vm_disturbance_observer": {
            "kind": "generalized-momentum observer on the controller's model, fed with the measured spring torque k_s (q_g - q); estimate added to the MPC prediction model as a constant joint torque over the horizon (offset-free MPC)",
            "gain_per_s": observer_config(&sea).gain,
            "static_init": true,
            "controllers": ["mpc_vm"],
        },
        "runs": runs,
        "checks": checks,
        "mpc_vm_stiffness_shrinks_with_dt": json!({"dt_4ms": k250, "dt_1ms": k1000, "shrinks": match (k250, k1000) { (Some(a), Some(b)) => b < a, _ => false }}),
    });
    let path = out.join("mpc_report.json");
    if let Err(e) = std::fs::write(
        &path,
        serde_json::to_string_pretty(&report).unwrap_or_default(),
    ) {
        eprintln!("cannot write {}: {e}", path.display());
        return std::process::ExitCode::from(1);
    }
    if let Err(e) = figures(&out, &logs, &runs) {
        eprintln!("figures: {e}");
        return std::process::ExitCode::from(1);
    }
    eprintln!("wrote {}", path.display());
    std::process::ExitCode::SUCCESS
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
    let all = [Ctl::Id, Ctl::MpcTau, Ctl::MpcVm, Ctl::MpcVmNoObserver];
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
                    &[Ctl::Id, Ctl::MpcVm, Ctl::MpcVmNoObserver],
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
    for c in all {
        if let Some(k) = get(c, "pick_and_place", 250.0).and_then(|l| l.stiffness) {
            let m: [[f64; 6]; 6] = std::array::from_fn(|i| std::array::from_fn(|j| k[(i, j)]));
            std::fs::write(
                out.join(format!("fig3_4_stiffness_{}.svg", c.name())),
                svg::heatmap(
                    &format!("Fig. 3.4: |ΔK_q| {} [Nm/rad]", label(c)),
                    &m,
                    170.0,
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
    if let Some(l) = get(Ctl::MpcVm, "reference_steps_10cm", 250.0) {
        series.push((
            "MPC v_m measured".to_string(),
            l.t.clone(),
            l.tau_meas_j2.clone(),
            false,
        ));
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
