//! Closed-loop smoke tests: each controller tracks a 4 cm move on the simulated SEA arm.
mod common;

use common::{Move, closed_loop, q0, sea_arm, with_payload};
use sea_mpc::controller::{IdConfig, InverseDynamics, JointPd, MpcTauController, MpcVmController};
use sea_mpc::mpc::{MpcConfig, MpcKind};
use sea_mpc::observer::ObserverConfig;
use sea_mpc::sea::SeaParams;

fn mpc_vm(model: &sea_mpc::Model, sea: &SeaParams) -> MpcVmController {
    MpcVmController::new(
        model.clone(),
        sea.clone(),
        MpcConfig::new(MpcKind::MotorVelocity),
        1.0 / 250.0,
    )
    .unwrap()
}

#[test]
fn mpc_vm_tracks_a_move() {
    let (model, sea) = (sea_arm(), SeaParams::default());
    let mv = Move::from_q0(&model);
    let e = closed_loop(&mut mpc_vm(&model, &sea), &model, &sea, &mv, 250.0, 1.2);
    eprintln!("MPC v_m late error {e:.4} m");
    assert!(e < 0.01, "MPC v_m final error {e} m");
}

#[test]
fn mpc_tau_tracks_a_move() {
    let (model, sea) = (sea_arm(), SeaParams::default());
    let mv = Move::from_q0(&model);
    let mut c = MpcTauController::new(
        model.clone(),
        sea.clone(),
        MpcConfig::new(MpcKind::Torque),
        JointPd::default(),
        1.0 / 250.0,
    )
    .unwrap();
    let e = closed_loop(&mut c, &model, &sea, &mv, 250.0, 1.2);
    eprintln!("MPC tau late error {e:.4} m");
    assert!(e < 0.01, "MPC tau final error {e} m");
}

#[test]
fn inverse_dynamics_tracks_a_move() {
    let (model, sea) = (sea_arm(), SeaParams::default());
    let mv = Move::from_q0(&model);
    let mut c = InverseDynamics::new(model.clone(), IdConfig::default(), &q0()).unwrap();
    let e = closed_loop(&mut c, &model, &sea, &mv, 1000.0, 1.2);
    eprintln!("ID late error {e:.4} m");
    assert!(e < 0.01, "ID final error {e} m");
}

/// Unmodelled +0.92 kg payload on the plant: MPC-v_m with the momentum disturbance observer
/// tracks the move as if the model were right; the dissertation's formulation (no
/// disturbance estimate) keeps a steady sag.
#[test]
fn mpc_vm_observer_rejects_unmodelled_payload() {
    let (model, sea) = (sea_arm(), SeaParams::default());
    let mv = Move::from_q0(&model);
    let heavy = with_payload(&model);
    let mut with = mpc_vm(&model, &sea)
        .with_disturbance_observer(model.clone(), ObserverConfig::new(&sea.max_torque))
        .unwrap();
    let mut without = mpc_vm(&model, &sea);
    let e_with = closed_loop(&mut with, &heavy, &sea, &mv, 250.0, 1.2);
    let e_without = closed_loop(&mut without, &heavy, &sea, &mv, 250.0, 1.2);
    let e_nominal = closed_loop(&mut mpc_vm(&model, &sea), &model, &sea, &mv, 250.0, 1.2);
    eprintln!(
        "late error with payload: observer {e_with:.2e} m, none {e_without:.2e} m (nominal model {e_nominal:.2e} m)"
    );
    assert!(e_with < 5e-4, "with observer {e_with} m");
    assert!(e_with < 0.1 * e_without, "{e_with} vs {e_without}");
    assert!(with.disturbance_estimate().amax() > 0.5);
}
