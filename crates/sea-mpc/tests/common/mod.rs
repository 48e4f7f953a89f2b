//! Set-up shared by the integration tests: the sea_arm fixture, its start posture, a
//! smooth task-space move from there, and a closed-loop run of a controller on the plant.
#![allow(dead_code)] // each test file uses a different part
use nalgebra::{DVector, Matrix3, Vector3, Vector6};
use sea_mpc::controller::Controller;
use sea_mpc::sea::{PlantState, SeaParams, SeaPlant};
use sea_mpc::task::{TaskRef, TaskReference};
use sea_mpc::{Data, Model, dynamics};

/// Start posture of every sea_arm test (elbow bent, end effector in front of the base).
pub const Q0: [f64; 6] = [0.0, 0.5, 1.3, -0.3, 0.0, 0.0];

/// `fixtures/urdf/<name>`.
pub fn fixture(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/urdf")
        .join(name)
}

/// The 6-DoF SEA arm.
pub fn sea_arm() -> Model {
    Model::from_urdf_file(fixture("sea_arm.urdf")).unwrap()
}

/// [`Q0`] as a vector.
pub fn q0() -> DVector<f64> {
    DVector::from_column_slice(&Q0)
}

/// The sea_arm with the unmodelled 0.92 kg of §3.5.3 on its payload frame.
pub fn with_payload(model: &Model) -> Model {
    model
        .with_extra_mass(
            "payload",
            0.92,
            Vector3::new(0.0, 0.0, 0.05),
            Matrix3::identity() * 1e-3,
        )
        .unwrap()
}

/// Smoothstep move of the end effector by `d` in `t_move`, orientation held.
pub struct Move {
    pub p0: Vector3<f64>,
    pub r0: Matrix3<f64>,
    pub d: Vector3<f64>,
    pub t_move: f64,
}

impl Move {
    /// A 4 cm forward / 3 cm down move in 0.5 s from the end-effector pose at [`Q0`].
    pub fn from_q0(model: &Model) -> Move {
        let mut d = Data::new(model);
        dynamics::forward_kinematics(model, &mut d, &q0()).unwrap();
        let pl = dynamics::frame_placement(model, &d, model.frame_id("ee").unwrap());
        Move {
            p0: pl.trans,
            r0: pl.rot,
            d: Vector3::new(0.04, 0.0, -0.03),
            t_move: 0.5,
        }
    }
}

impl TaskReference for Move {
    fn at(&self, t: f64) -> TaskRef {
        let s = (t / self.t_move).clamp(0.0, 1.0);
        let sh = s * s * (3.0 - 2.0 * s);
        let dsh = if (0.0..1.0).contains(&s) {
            6.0 * s * (1.0 - s) / self.t_move
        } else {
            0.0
        };
        let v = self.d * dsh;
        TaskRef {
            position: self.p0 + self.d * sh,
            rotation: self.r0,
            twist: Vector6::new(v.x, v.y, v.z, 0.0, 0.0, 0.0),
            accel: Vector6::zeros(),
            wrench: Vector6::zeros(),
            contact: false,
        }
    }
}

/// The sea_arm's actuator parameters (`sea_arm.sea.toml`).
pub fn sea() -> SeaParams {
    let text = std::fs::read_to_string(fixture("sea_arm.sea.toml")).unwrap();
    SeaParams::from_toml_str(&text).unwrap()
}

/// Joint-space minimum-jerk move from [`Q0`] by `dq` in `t_move`, then held, sampled every
/// `dt` up to `t_end`.
pub fn joint_move(dq: &[f64; 6], t_move: f64, t_end: f64, dt: f64) -> Vec<DVector<f64>> {
    let n = (t_end / dt).round() as usize;
    (0..=n)
        .map(|k| {
            let s = (k as f64 * dt / t_move).clamp(0.0, 1.0);
            let p = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
            DVector::from_fn(6, |i, _| q0()[i] + dq[i] * p)
        })
        .collect()
}

/// A plant on `model` at rest at [`Q0`], 1 ms RK4.
pub fn plant(model: &Model, sea: &SeaParams) -> SeaPlant {
    let st = PlantState::at_rest(model, sea, &q0()).unwrap();
    SeaPlant::new(model.clone(), sea.clone(), st, 1e-3).unwrap()
}

/// Run `ctrl` at `rate` on `plant` from time `t0` to `t_end`; returns the worst
/// end-effector position error after 0.8 s.
pub fn drive(
    ctrl: &mut dyn Controller,
    plant: &mut SeaPlant,
    r: &dyn TaskReference,
    rate: f64,
    t0: f64,
    t_end: f64,
) -> f64 {
    let model = plant.model().clone();
    let mut d = Data::new(&model);
    let fid = model.frame_id("ee").unwrap();
    let mut worst_late = 0.0f64;
    let (k0, k1) = (
        (t0 * rate).round() as usize,
        (t_end * rate).round() as usize,
    );
    for k in k0..k1 {
        let t = k as f64 / rate;
        let out = ctrl.update(t, &plant.state, r).unwrap();
        plant.step(&out.command, 1.0 / rate).unwrap();
        dynamics::forward_kinematics(&model, &mut d, &plant.state.q).unwrap();
        let p = dynamics::frame_placement(&model, &d, fid).trans;
        if t > 0.8 {
            worst_late = worst_late.max((p - r.at(t).position).norm());
        }
    }
    worst_late
}

/// Closed loop on a fresh plant on `plant_model` (which may differ from the controller's
/// model) from rest at [`Q0`]; worst end-effector error after 0.8 s.
pub fn closed_loop(
    ctrl: &mut dyn Controller,
    plant_model: &Model,
    sea: &SeaParams,
    r: &dyn TaskReference,
    rate: f64,
    t_end: f64,
) -> f64 {
    let mut p = plant(plant_model, sea);
    drive(ctrl, &mut p, r, rate, 0.0, t_end)
}
