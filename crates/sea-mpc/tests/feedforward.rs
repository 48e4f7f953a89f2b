//! The MPC-v_m-ff feedforward plan (`FeedforwardPlan`): driven by `v_m,ref` alone, in open
//! loop, the nominal plant follows the reference joint trajectory.
mod common;

use common::{Move, joint_move, q0, sea, sea_arm};
use nalgebra::DVector;
use sea_mpc::feedforward::FeedforwardPlan;
use sea_mpc::ik::IkConfig;
use sea_mpc::sea::{ActuatorCommand, PlantState, SeaParams, SeaPlant};
use sea_mpc::task::TaskReference;
use sea_mpc::{Data, Model, dynamics};

/// The plant as the plan's model sees it: no link damping or friction, and a motor
/// velocity loop fast enough (2 kHz, time constant 80 µs) to be close to `q̇_g = v_m / r`.
fn nominal_sea() -> SeaParams {
    let mut s = sea();
    s.joint_damping = vec![0.0; 6];
    s.joint_friction = vec![0.0; 6];
    s.motor_velocity_bandwidth_hz = vec![2000.0; 6];
    s
}

/// Drive a plant on `model` from rest at `q0()` with the plan's held motor velocity over
/// every 1 ms, `use_torque = false` replaces the plan by `v_m = r q̇_ref` (the gears merely
/// follow the links, ignoring the torque the motion needs). Returns the worst joint error.
fn open_loop(model: &Model, sea: &SeaParams, plan: &FeedforwardPlan, use_torque: bool) -> f64 {
    let st = PlantState::at_rest(model, sea, &q0()).unwrap();
    let mut plant = SeaPlant::new(model.clone(), sea.clone(), st, 1e-4).unwrap();
    let (_, t_end) = plan.time_span();
    let h = 1e-3;
    let steps = (t_end / h).round() as usize;
    let mut worst = 0.0f64;
    for k in 0..steps {
        let t = k as f64 * h;
        let v = if use_torque {
            plan.motor_velocity_over(t, h)
        } else {
            (plan.joint_position(t + h) - plan.joint_position(t)) * (50.0 / h)
        };
        let cmd = ActuatorCommand::MotorVelocity(DVector::from_column_slice(v.as_slice()));
        plant.step(&cmd, h).unwrap();
        let e = plant.state.q.clone()
            - DVector::from_column_slice(plan.joint_position(t + h).as_slice());
        worst = worst.max(e.amax());
    }
    worst
}

#[test]
fn plan_reproduces_reference_motion_in_open_loop() {
    let model = sea_arm();
    let sea = nominal_sea();
    // 1 s move of 0.3–0.5 rad per joint (peak joint speed ≈ 0.9 rad/s), then 0.3 s held
    let dq = [0.4, -0.3, 0.5, 0.4, 0.5, -0.4];
    let samples = joint_move(&dq, 1.0, 1.3, 1e-3);
    let plan = FeedforwardPlan::from_joint_samples(&model, &sea, 0.0, 1e-3, &samples).unwrap();
    // the plan starts at the plant's rest state, q_g,ref(0) = q0 + g(q0) / k_s, up to the
    // one-sided difference error of q̈ at the first sample (O(dt²) × jerk ≈ 1e-2 rad/s²)
    let st = PlantState::at_rest(&model, &sea, &q0()).unwrap();
    for i in 0..6 {
        let e = (plan.gear_position(0.0)[i] - st.q_g[i]).abs();
        assert!(e < 1e-4, "joint {i}: q_g,ref(0) off by {e}");
    }
    let err = open_loop(&model, &sea, &plan, true);
    let err_no_torque = open_loop(&model, &sea, &plan, false);
    eprintln!("open-loop worst joint error {err:.3e} rad, without torque term {err_no_torque:.3e}");
    // The only differences between plan and plant are the 80 µs motor lag (≈ 1e-4 rad of
    // gear position at the peak gear speed), O(dt²) central-difference errors and RK4 at
    // 0.1 ms; with undamped springs they stay in the arm as small oscillations (observed
    // 1.5e-4 rad). 5e-4 rad is 0.1 % of the 0.5 rad move; the control below (no torque
    // feedforward: the springs keep their initial deflection) misses by ≈ 2e-2 rad.
    assert!(err < 5e-4, "open-loop joint error {err} rad");
    assert!(
        err_no_torque > 10.0 * err && err_no_torque > 1e-2,
        "without the torque term: {err_no_torque} rad (with: {err})"
    );
}

#[test]
fn task_reference_plan_follows_the_end_effector_reference() {
    let model = sea_arm();
    let sea = sea();
    let mv = Move::from_q0(&model);
    let dt = 1e-3;
    let plan = FeedforwardPlan::from_task_reference(
        &model,
        &sea,
        &IkConfig::default(),
        &q0(),
        &mv,
        0.0,
        1.0,
        dt,
    )
    .unwrap();
    let mut d = Data::new(&model);
    let fid = model.frame_id("ee").unwrap();
    let mut worst = 0.0f64;
    for k in 0..=1000 {
        let t = k as f64 * dt;
        let q = DVector::from_column_slice(plan.joint_position(t).as_slice());
        dynamics::forward_kinematics(&model, &mut d, &q).unwrap();
        let p = dynamics::frame_placement(&model, &d, fid).trans;
        worst = worst.max((p - mv.at(t).position).norm());
    }
    // the IK (k_P = 50 /s with twist feed-forward) tracks the 5 cm move to well below 1 mm
    assert!(worst < 1e-3, "IK plan end-effector error {worst} m");
    // after the move everything is at rest: zero motor velocity, static gravity torque
    let v = plan.motor_velocity(0.99);
    assert!(v.amax() < 1e-3 * 50.0, "{v}");
    assert_eq!(plan.motor_velocity(5.0).amax(), 0.0);
}

#[test]
fn bad_plan_inputs_are_errors() {
    let model = sea_arm();
    let sea = sea();
    let few = vec![q0(); 2];
    assert!(FeedforwardPlan::from_joint_samples(&model, &sea, 0.0, 1e-3, &few).is_err());
    let mut bad = vec![q0(); 5];
    bad[2][3] = f64::NAN;
    assert!(FeedforwardPlan::from_joint_samples(&model, &sea, 0.0, 1e-3, &bad).is_err());
    let ok = vec![q0(); 5];
    assert!(FeedforwardPlan::from_joint_samples(&model, &sea, 0.0, 0.0, &ok).is_err());
    let short = vec![DVector::zeros(5); 5];
    assert!(FeedforwardPlan::from_joint_samples(&model, &sea, 0.0, 1e-3, &short).is_err());
}
