//! SEA plant: side-car TOML, energy conservation without damping/friction, holding torque.
#![allow(clippy::needless_range_loop)]
use nalgebra::DVector;
use proptest::prelude::*;
use sea_mpc::Model;
use sea_mpc::sea::{ActuatorCommand, PlantState, SeaParams, SeaPlant};

fn fixtures() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/urdf")
}

#[test]
fn toml_matches_defaults() {
    let text = std::fs::read_to_string(fixtures().join("sea_arm.sea.toml")).unwrap();
    let p = SeaParams::from_toml_str(&text).unwrap();
    assert_eq!(p, SeaParams::default());
    let model = Model::from_urdf_file(fixtures().join("sea_arm.urdf")).unwrap();
    assert_eq!(p.joints, model.joint_names());
    p.validate(6).unwrap();
    let mut bad = p.clone();
    bad.gear_ratio[2] = 0.0;
    assert!(bad.validate(6).is_err());
}

#[test]
fn gravity_preloaded_rest_state_stays_at_rest() {
    let model = Model::from_urdf_file(fixtures().join("sea_arm.urdf")).unwrap();
    let p = SeaParams::default();
    let q = DVector::from_vec(vec![0.2, 0.6, 0.9, -0.4, 0.3, 0.1]);
    let s = PlantState::at_rest(&model, &p, &q).unwrap();
    let mut plant = SeaPlant::new(model, p, s, 1e-3).unwrap();
    plant
        .step(&ActuatorCommand::MotorVelocity(DVector::zeros(6)), 0.5)
        .unwrap();
    assert!(
        (&plant.state.q - &q).amax() < 1e-9,
        "{}",
        (&plant.state.q - &q).amax()
    );
}

fn conservative_plant(q: Vec<f64>, defl: Vec<f64>, v: Vec<f64>) -> SeaPlant {
    let model = Model::from_urdf_file(fixtures().join("sea_arm.urdf")).unwrap();
    let p = SeaParams {
        joint_damping: vec![0.0; 6],
        joint_friction: vec![0.0; 6],
        max_torque: vec![1e9; 6],
        ..Default::default()
    };
    let q = DVector::from_vec(q);
    let s = PlantState {
        q_g: &q + DVector::from_vec(defl),
        q,
        v: DVector::from_vec(v),
        v_m: DVector::zeros(6),
    };
    SeaPlant::new(model, p, s, 2.5e-4).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(8))]
    /// With zero damping and friction and the motors held (v_m = 0), link + spring + gravity
    /// energy is conserved up to RK4 error.
    #[test]
    fn energy_is_conserved_without_damping(q in prop::collection::vec(-1.5f64..1.5, 6),
                                           defl in prop::collection::vec(-0.03f64..0.03, 6),
                                           v in prop::collection::vec(-0.5f64..0.5, 6)) {
        let mut plant = conservative_plant(q, defl, v);
        let e0 = plant.energy().unwrap();
        let mut worst = 0.0f64;
        for _ in 0..20 {
            plant.step(&ActuatorCommand::MotorVelocity(DVector::zeros(6)), 0.01).unwrap();
            worst = worst.max((plant.energy().unwrap() - e0).abs());
        }
        // energies are O(10 J); RK4 at 4 kHz keeps the drift far below 1 mJ over 0.2 s
        prop_assert!(worst < 1e-4, "energy drift {worst:.3e} J");
    }
}

#[test]
fn damping_dissipates_and_nan_command_is_error() {
    let model = Model::from_urdf_file(fixtures().join("sea_arm.urdf")).unwrap();
    let p = SeaParams::default();
    let q = DVector::from_vec(vec![0.0, 0.5, 0.5, 0.0, 0.0, 0.0]);
    let mut s = PlantState::at_rest(&model, &p, &q).unwrap();
    s.v = DVector::from_element(6, 0.5);
    let mut plant = SeaPlant::new(model, p, s, 1e-3).unwrap();
    let e0 = plant.energy().unwrap();
    plant
        .step(&ActuatorCommand::MotorVelocity(DVector::zeros(6)), 0.3)
        .unwrap();
    assert!(plant.energy().unwrap() < e0);
    let bad = DVector::from_element(6, f64::NAN);
    assert!(plant.step(&ActuatorCommand::Torque(bad), 0.01).is_err());
}
