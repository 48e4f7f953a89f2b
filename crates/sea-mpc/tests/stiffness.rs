//! §3.4: the added stiffness each controller reports (eq. 3.11, eq. 3.12) equals the
//! sensitivity of its actual command to the measured joint positions, obtained by central
//! differences of the whole controller update on clones of the controller.
mod common;

use common::{Move, drive, plant, q0, sea_arm};
use nalgebra::{DVector, SMatrix};
use sea_mpc::controller::{Controller, IdConfig, InverseDynamics, MpcVmController};
use sea_mpc::mpc::{MpcConfig, MpcKind};
use sea_mpc::sea::{ActuatorCommand, PlantState, SeaParams};
use sea_mpc::task::TaskReference;

/// `−∂(command)/∂q` by central differences, the motor-velocity command mapped to the
/// spring torque it winds up within `period` (eq. 3.12: `−k_s (∂v_m/∂q) δt / r`).
fn fd<C: Controller + Clone>(
    c: &C,
    t: f64,
    s: &PlantState,
    r: &dyn TaskReference,
    sea: &SeaParams,
    period: f64,
) -> SMatrix<f64, 6, 6> {
    let h = 1e-6;
    let mut k = SMatrix::<f64, 6, 6>::zeros();
    for j in 0..6 {
        let mut cmd = [DVector::zeros(6), DVector::zeros(6)];
        for (slot, sign) in [(0, 1.0), (1, -1.0)] {
            let mut ci = c.clone();
            let mut si = s.clone();
            si.q[j] += sign * h;
            cmd[slot] = match ci.update(t, &si, r).unwrap().command {
                ActuatorCommand::Torque(tq) => tq,
                ActuatorCommand::MotorVelocity(v) => DVector::from_fn(6, |i, _| {
                    sea.spring_stiffness[i] * v[i] * period / sea.gear_ratio[i]
                }),
            };
        }
        for i in 0..6 {
            k[(i, j)] = -(cmd[0][i] - cmd[1][i]) / (2.0 * h);
        }
    }
    k
}

/// Drive `c` to mid-move, then compare its reported stiffness with the finite differences
/// of its next update; returns (reported, finite difference).
fn compare<C: Controller + Clone>(
    c: &mut C,
    rate: f64,
) -> (SMatrix<f64, 6, 6>, SMatrix<f64, 6, 6>) {
    let (model, sea) = (sea_arm(), SeaParams::default());
    let mv = Move::from_q0(&model);
    let mut p = plant(&model, &sea);
    let t_mid = 0.3;
    drive(c, &mut p, &mv, rate, 0.0, t_mid);
    let k_fd = fd(c, t_mid, &p.state, &mv, &sea, 1.0 / rate);
    c.update(t_mid, &p.state, &mv).unwrap();
    let k = c.added_stiffness(t_mid, &p.state, &mv).unwrap();
    (k, k_fd)
}

/// Eq. 3.12 with the position block of the first-stage Riccati gain, `δt` = control
/// period and `1/r`: exactly the controller's own `∂v_m/∂q` (the RTI policy is affine in
/// the measured state).
#[test]
fn mpc_vm_eq_3_12_is_the_policy_sensitivity() {
    let sea = SeaParams::default();
    let mut c = MpcVmController::new(
        sea_arm(),
        sea,
        MpcConfig::new(MpcKind::MotorVelocity),
        1.0 / 250.0,
    )
    .unwrap();
    let (k, k_fd) = compare(&mut c, 250.0);
    let err = (k - k_fd).amax() / k.amax();
    eprintln!(
        "MPC v_m: max |dK| {:.2}, finite differences {:.2}, rel. error {err:.2e}",
        k.amax(),
        k_fd.amax()
    );
    assert!(k.amax() > 1.0, "the MPC must add some stiffness: {k}");
    assert!(
        err < 1e-5,
        "eq. 3.12 vs policy sensitivity: {err:.3e}\n{k}\n{k_fd}"
    );
}

/// Eq. 3.11 (`−∂τ_ff/∂q` + wrist `k_P`) equals the baseline's command sensitivity up to
/// the integral term, which eq. 3.11 holds fixed (`K_I δt / K_P` = 4e-4 at 250 Hz).
#[test]
fn inverse_dynamics_eq_3_11_is_the_command_sensitivity() {
    let mut c = InverseDynamics::new(sea_arm(), IdConfig::default(), &q0()).unwrap();
    let (k, k_fd) = compare(&mut c, 250.0);
    let err = (k - k_fd).amax() / k.amax();
    eprintln!(
        "ID: max |dK| {:.2}, finite differences {:.2}, rel. error {err:.2e}",
        k.amax(),
        k_fd.amax()
    );
    assert!(k.amax() > 50.0, "Table A.1 gains must add stiffness: {k}");
    assert!(
        err < 2e-3,
        "eq. 3.11 vs command sensitivity: {err:.3e}\n{k}\n{k_fd}"
    );
}
