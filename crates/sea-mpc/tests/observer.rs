//! Momentum disturbance observer: zero estimate when the model is exact, convergence to the
//! unmodelled payload's gravity torque, bad input.
mod common;

use common::{q0, sea_arm as model, with_payload};
use nalgebra::DVector;
use sea_mpc::observer::{MomentumObserver, ObserverConfig};
use sea_mpc::sea::{ActuatorCommand, PlantState, SeaParams, SeaPlant};
use sea_mpc::{Data, dynamics};

fn frictionless() -> SeaParams {
    SeaParams {
        joint_damping: vec![0.0; 6],
        joint_friction: vec![0.0; 6],
        ..Default::default()
    }
}

/// Plant = model, no friction: while the arm swings under changing motor commands the
/// estimate stays near zero (only the trapezoidal-integration error of 4 ms samples), so
/// `Cᵀ q̇` and the momentum are right; the spring torques themselves are tens of Nm.
#[test]
fn exact_model_gives_near_zero_estimate() {
    let m = model();
    let sea = frictionless();
    let q0 = q0();
    let st = PlantState::at_rest(&m, &sea, &q0).unwrap();
    let mut plant = SeaPlant::new(m.clone(), sea.clone(), st, 1e-3).unwrap();
    let mut obs = MomentumObserver::new(m, ObserverConfig::new(&sea.max_torque)).unwrap();
    let dt = 0.004;
    let mut worst = 0.0f64;
    let mut max_v = 0.0f64;
    for k in 0..150 {
        let t = k as f64 * dt;
        let s = &plant.state;
        let r = obs.update(t, &s.q, &s.v, &s.spring_torque(&sea)).unwrap();
        if k > 0 {
            worst = worst.max(r.amax());
        }
        max_v = max_v.max(s.v.amax());
        let cmd = DVector::from_fn(6, |i, _| 40.0 * (3.0 * t + i as f64).sin());
        plant
            .step(&ActuatorCommand::MotorVelocity(cmd), dt)
            .unwrap();
    }
    assert!(max_v > 0.3, "the arm should move (max |v| = {max_v})");
    eprintln!("exact-model estimate: max {worst:.3e} Nm, max velocity {max_v:.2} rad/s");
    assert!(worst < 0.05, "estimate with an exact model: {worst:.3e} Nm");
}

/// Unmodelled 0.92 kg payload, arm held at rest, observer started at zero (no static
/// initialisation): the estimate converges to g_model(q) − g_plant(q) with the time constant
/// 1 / K_O; with static initialisation it is right from the first sample.
#[test]
fn converges_to_unmodelled_payload_gravity() {
    let m = model();
    let heavy = with_payload(&m);
    let sea = SeaParams::default();
    let q0 = q0();
    let st = PlantState::at_rest(&heavy, &sea, &q0).unwrap();
    let mut d = Data::new(&m);
    let truth = dynamics::gravity(&m, &mut d, &q0).unwrap() - st.spring_torque(&sea);
    assert!(truth.amax() > 1.0, "the payload must matter: {truth}");
    let mut plant = SeaPlant::new(heavy, sea.clone(), st, 1e-3).unwrap();
    let mut cfg = ObserverConfig::new(&sea.max_torque);
    cfg.static_init = false;
    let mut obs = MomentumObserver::new(m.clone(), cfg).unwrap();
    let mut stat = MomentumObserver::new(m, ObserverConfig::new(&sea.max_torque)).unwrap();
    let s = plant.state.clone();
    let r0 = stat
        .update(0.0, &s.q, &s.v, &s.spring_torque(&sea))
        .unwrap();
    assert!((r0 - &truth).amax() < 1e-9);
    for k in 0..=125 {
        let t = k as f64 * 0.004;
        let s = &plant.state;
        obs.update(t, &s.q, &s.v, &s.spring_torque(&sea)).unwrap();
        if k == 10 {
            // after 1 time constant (40 ms) roughly 1 − e⁻¹ of the way
            let frac = obs.estimate().dot(&truth) / truth.norm_squared();
            assert!((0.5..0.75).contains(&frac), "fraction after 40 ms: {frac}");
        }
        plant
            .step(&ActuatorCommand::MotorVelocity(DVector::zeros(6)), 0.004)
            .unwrap();
    }
    let err = (obs.estimate() - &truth).amax();
    assert!(err < 1e-3 * truth.amax(), "after 0.5 s: error {err:.3e}");
}

#[test]
fn bad_input_is_an_error() {
    let m = model();
    let sea = SeaParams::default();
    let mut cfg = ObserverConfig::new(&sea.max_torque);
    cfg.gain[2] = -1.0;
    assert!(MomentumObserver::new(m.clone(), cfg).is_err());
    let cfg = ObserverConfig::new(&sea.max_torque[..5]);
    assert!(MomentumObserver::new(m.clone(), cfg).is_err());
    let mut obs = MomentumObserver::new(m, ObserverConfig::new(&sea.max_torque)).unwrap();
    let z = DVector::zeros(6);
    let mut q = DVector::zeros(6);
    q[3] = f64::NAN;
    assert!(obs.update(0.0, &q, &z, &z).is_err());
    assert!(obs.update(0.0, &z, &z, &DVector::zeros(5)).is_err());
    assert!(obs.update(f64::NAN, &z, &z, &z).is_err());
}
