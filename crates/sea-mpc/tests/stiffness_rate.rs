//! Issue 3's stiffness criterion at the criterion rate (1 kHz), checked cheaply: on a short
//! closed-loop move, MPC-v_m (the experiment's default: Table A.2, `v_m,ref = 0`, momentum
//! observer) adds a smaller largest joint-stiffness entry (eq. 3.12, `δt` = 1 ms) than the
//! inverse-dynamics baseline (eq. 3.11) at the same time point, and a smaller one than
//! itself at `δt` = 4 ms (eq. 3.12 is proportional to `δt`). The full-length version is
//! `done_when.at_1000_hz` in `mpc_experiments`' report.
mod common;

use common::{Move, drive, plant, q0, sea, sea_arm};
use sea_mpc::controller::{Controller, IdConfig, InverseDynamics, MpcVmController};
use sea_mpc::mpc::{MpcConfig, MpcKind};
use sea_mpc::observer::ObserverConfig;

/// Largest |entry| of the added stiffness `ctrl` reports after being driven on the move
/// from rest at `Q0` up to `t_mid` (mid-move) at `rate`.
fn max_added_stiffness(ctrl: &mut dyn Controller, rate: f64, t_mid: f64) -> f64 {
    let (model, sea) = (sea_arm(), sea());
    let mv = Move::from_q0(&model);
    let mut p = plant(&model, &sea);
    let err = drive(ctrl, &mut p, &mv, rate, 0.0, t_mid);
    assert!(err.is_finite());
    let out = ctrl.update(t_mid, &p.state, &mv).unwrap();
    assert_eq!(
        out.status,
        sea_mpc::controller::ControlStatus::Ok,
        "{} at {rate} Hz",
        ctrl.name()
    );
    let k = ctrl.added_stiffness(t_mid, &p.state, &mv).unwrap();
    assert!(k.iter().all(|v| v.is_finite()), "{k}");
    k.amax()
}

fn mpc_vm(rate: f64) -> MpcVmController {
    let (model, sea) = (sea_arm(), sea());
    MpcVmController::new(
        model.clone(),
        sea.clone(),
        MpcConfig::new(MpcKind::MotorVelocity),
        1.0 / rate,
    )
    .unwrap()
    .with_disturbance_observer(model, ObserverConfig::new(&sea.max_torque))
    .unwrap()
}

#[test]
fn mpc_vm_stiffness_at_1khz_is_below_id_and_below_its_4ms_value() {
    // mid-move of the 0.5 s move: the reference is accelerating, the arm is loaded
    let t_mid = 0.25;
    let k_vm_1k = max_added_stiffness(&mut mpc_vm(1000.0), 1000.0, t_mid);
    let k_vm_250 = max_added_stiffness(&mut mpc_vm(250.0), 250.0, t_mid);
    let mut id = InverseDynamics::new(sea_arm(), IdConfig::default(), &q0()).unwrap();
    let k_id_1k = max_added_stiffness(&mut id, 1000.0, t_mid);
    eprintln!(
        "max |dK| (Nm/rad) at t = {t_mid} s: MPC-v_m dt = 1 ms {k_vm_1k:.1}, dt = 4 ms \
         {k_vm_250:.1} (ratio {:.3}), ID at 1 kHz {k_id_1k:.1}",
        k_vm_1k / k_vm_250
    );
    // the MPC adds stiffness at all (the comparison is not between zeros)
    assert!(k_vm_1k > 1.0, "MPC-v_m adds no stiffness: {k_vm_1k}");
    assert!(
        k_vm_1k < k_id_1k,
        "1 kHz: MPC-v_m {k_vm_1k} Nm/rad is not below ID's {k_id_1k}"
    );
    assert!(
        k_vm_1k < k_vm_250,
        "MPC-v_m at dt = 1 ms ({k_vm_1k}) is not below its dt = 4 ms value ({k_vm_250})"
    );
}
