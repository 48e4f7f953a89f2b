//! Closed-loop smoke tests: each controller tracks a 4 cm move on the simulated SEA arm.
#![allow(clippy::needless_range_loop)]
use nalgebra::{DVector, Matrix3, Vector3, Vector6};
use sea_mpc::controller::{
    Controller, IdConfig, InverseDynamics, JointPd, MpcTauController, MpcVmController,
};
use sea_mpc::mpc::{MpcConfig, MpcKind};
use sea_mpc::observer::ObserverConfig;
use sea_mpc::sea::{PlantState, SeaParams, SeaPlant};
use sea_mpc::task::{TaskRef, TaskReference};
use sea_mpc::{Data, Model, dynamics};

struct Move {
    p0: Vector3<f64>,
    r0: Matrix3<f64>,
    d: Vector3<f64>,
    t_move: f64,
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

fn setup() -> (Model, SeaParams, DVector<f64>, Move) {
    let p =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/urdf/sea_arm.urdf");
    let model = Model::from_urdf_file(p).unwrap();
    let q0 = DVector::from_vec(vec![0.0, 0.5, 1.3, -0.3, 0.0, 0.0]);
    let mut d = Data::new(&model);
    dynamics::forward_kinematics(&model, &mut d, &q0).unwrap();
    let pl = dynamics::frame_placement(&model, &d, model.frame_id("ee").unwrap());
    let mv = Move {
        p0: pl.trans,
        r0: pl.rot,
        d: Vector3::new(0.04, 0.0, -0.03),
        t_move: 0.5,
    };
    (model, SeaParams::default(), q0, mv)
}

fn run(
    ctrl: &mut dyn Controller,
    model: &Model,
    sea: &SeaParams,
    q0: &DVector<f64>,
    r: &Move,
    rate: f64,
    t_end: f64,
) -> f64 {
    run_plant(ctrl, model, sea, q0, r, rate, t_end)
}

/// Like `run`, on a plant `model` that may differ from the controller's.
fn run_plant(
    ctrl: &mut dyn Controller,
    model: &Model,
    sea: &SeaParams,
    q0: &DVector<f64>,
    r: &Move,
    rate: f64,
    t_end: f64,
) -> f64 {
    let st = PlantState::at_rest(model, sea, q0).unwrap();
    let mut plant = SeaPlant::new(model.clone(), sea.clone(), st, 1e-3).unwrap();
    let mut d = Data::new(model);
    let fid = model.frame_id("ee").unwrap();
    let steps = (t_end * rate).round() as usize;
    let mut worst_late = 0.0f64;
    for k in 0..steps {
        let t = k as f64 / rate;
        let out = ctrl.update(t, &plant.state, r).unwrap();
        plant.step(&out.command, 1.0 / rate).unwrap();
        dynamics::forward_kinematics(model, &mut d, &plant.state.q).unwrap();
        let p = dynamics::frame_placement(model, &d, fid).trans;
        if t > 0.8 {
            worst_late = worst_late.max((p - r.at(t).position).norm());
        }
    }
    worst_late
}

#[test]
fn mpc_vm_tracks_a_move() {
    let (model, sea, q0, mv) = setup();
    let mut c = MpcVmController::new(
        model.clone(),
        sea.clone(),
        MpcConfig::new(MpcKind::MotorVelocity),
        1.0 / 250.0,
    )
    .unwrap();
    let e = run(&mut c, &model, &sea, &q0, &mv, 250.0, 1.2);
    eprintln!("MPC v_m late error {e:.4} m");
    assert!(e < 0.01, "MPC v_m final error {e} m");
}

#[test]
fn mpc_tau_tracks_a_move() {
    let (model, sea, q0, mv) = setup();
    let mut c = MpcTauController::new(
        model.clone(),
        sea.clone(),
        MpcConfig::new(MpcKind::Torque),
        JointPd::default(),
        1.0 / 250.0,
    )
    .unwrap();
    let e = run(&mut c, &model, &sea, &q0, &mv, 250.0, 1.2);
    eprintln!("MPC tau late error {e:.4} m");
    assert!(e < 0.01, "MPC tau final error {e} m");
}

#[test]
fn inverse_dynamics_tracks_a_move() {
    let (model, sea, q0, mv) = setup();
    let mut c = InverseDynamics::new(model.clone(), IdConfig::default(), &q0).unwrap();
    let e = run(&mut c, &model, &sea, &q0, &mv, 1000.0, 1.2);
    eprintln!("ID late error {e:.4} m");
    assert!(e < 0.01, "ID final error {e} m");
}

/// Unmodelled +0.92 kg payload on the plant: MPC-v_m with the momentum disturbance observer
/// tracks the move as if the model were right; the dissertation's formulation (no
/// disturbance estimate) keeps a steady sag.
#[test]
fn mpc_vm_observer_rejects_unmodelled_payload() {
    let (model, sea, q0, mv) = setup();
    let heavy = model
        .with_extra_mass(
            "payload",
            0.92,
            Vector3::new(0.0, 0.0, 0.05),
            Matrix3::identity() * 1e-3,
        )
        .unwrap();
    let make = || {
        MpcVmController::new(
            model.clone(),
            sea.clone(),
            MpcConfig::new(MpcKind::MotorVelocity),
            1.0 / 250.0,
        )
        .unwrap()
    };
    let mut with = make()
        .with_disturbance_observer(model.clone(), ObserverConfig::new(&sea.max_torque))
        .unwrap();
    let mut without = make();
    let e_with = run_plant(&mut with, &heavy, &sea, &q0, &mv, 250.0, 1.2);
    let e_without = run_plant(&mut without, &heavy, &sea, &q0, &mv, 250.0, 1.2);
    let e_nominal = run(&mut make(), &model, &sea, &q0, &mv, 250.0, 1.2);
    eprintln!(
        "late error with payload: observer {e_with:.2e} m, none {e_without:.2e} m (nominal model {e_nominal:.2e} m)"
    );
    assert!(e_with < 5e-4, "with observer {e_with} m");
    assert!(e_with < 0.1 * e_without, "{e_with} vs {e_without}");
    assert!(with.disturbance_estimate().amax() > 0.5);
}
