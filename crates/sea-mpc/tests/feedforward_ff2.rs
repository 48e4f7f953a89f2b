//! The actuator-consistent plan of "MPC-v_m-ff2" (`FeedforwardConfig::actuator_consistent`):
//! on a 10 cm reference step it stays within the actuator limits (where the session-4 plan
//! asks for thousands of Nm), its gears follow its own clipped motor velocity, the
//! lag compensation helps against the 80 Hz motor loop, and the closed loop on the step
//! does not diverge.
mod common;

use common::{joint_move, plant, q0, sea, sea_arm};
use nalgebra::{DVector, Matrix3, Vector3, Vector6};
use sea_mpc::controller::{ControlStatus, Controller, MpcVmController};
use sea_mpc::feedforward::{FeedforwardConfig, FeedforwardPlan};
use sea_mpc::ik::IkConfig;
use sea_mpc::mpc::{MpcConfig, MpcKind};
use sea_mpc::observer::ObserverConfig;
use sea_mpc::sea::{ActuatorCommand, PlantState, SeaParams, SeaPlant};
use sea_mpc::task::{TaskRef, TaskReference};
use sea_mpc::{Data, Model, dynamics};
use std::sync::Arc;

/// 10 cm steps of the end-effector reference, +x at `t_step` and +z 1 s later (the first
/// two steps of the experiment), orientation held. The second target is close to the
/// stretched-elbow singularity: there the baseline's IK, and so the plan's `q_ref`, chatters
/// (the unclipped plan then asks for |v_m| of 1e5 rad/s for as long as it lasts).
struct Step {
    p0: Vector3<f64>,
    r0: Matrix3<f64>,
    t_step: f64,
}

impl Step {
    fn from_q0(model: &Model, t_step: f64) -> Step {
        let mut d = Data::new(model);
        dynamics::forward_kinematics(model, &mut d, &q0()).unwrap();
        let pl = dynamics::frame_placement(model, &d, model.frame_id("ee").unwrap());
        Step {
            p0: pl.trans,
            r0: pl.rot,
            t_step,
        }
    }
}

impl TaskReference for Step {
    fn at(&self, t: f64) -> TaskRef {
        let x = if t >= self.t_step { 0.1 } else { 0.0 };
        let z = if t >= self.t_step + 1.0 { 0.1 } else { 0.0 };
        TaskRef {
            position: self.p0 + Vector3::new(x, 0.0, z),
            rotation: self.r0,
            twist: Vector6::zeros(),
            accel: Vector6::zeros(),
            wrench: Vector6::zeros(),
            contact: false,
        }
    }
}

fn step_plan(model: &Model, sea: &SeaParams, cfg: &FeedforwardConfig, r: &Step) -> FeedforwardPlan {
    FeedforwardPlan::from_task_reference_with(
        model,
        sea,
        cfg,
        &IkConfig::default(),
        &q0(),
        r,
        0.0,
        2.6,
        1e-3,
    )
    .unwrap()
}

#[test]
fn ff2_plan_respects_the_actuator_limits_on_a_step() {
    let (model, sea) = (sea_arm(), sea());
    let r = Step::from_q0(&model, 0.2);
    let ff2 = step_plan(&model, &sea, &FeedforwardConfig::actuator_consistent(), &r);
    let ff = step_plan(&model, &sea, &FeedforwardConfig::default(), &r);
    let dt = ff2.sample_interval();
    let (mut tau_ff, mut vm_ff) = (0.0f64, 0.0f64);
    let (mut worst_sum, mut clipped_vm, mut clipped_tau) = (0.0f64, 0, 0);
    for k in 0..2000 {
        let t = k as f64 * dt;
        let (tau, vm, vh) = (
            ff2.joint_torque(t),
            ff2.motor_velocity(t),
            ff2.motor_velocity_over(t, 0.01),
        );
        for i in 0..6 {
            assert!(
                tau[i].abs() <= sea.max_torque[i],
                "t = {t}: tau[{i}] = {}",
                tau[i]
            );
            assert!(
                vm[i].abs() <= sea.max_motor_velocity[i],
                "t = {t}: v_m[{i}] = {}",
                vm[i]
            );
            // the interval reference the MPC uses is an average of clipped samples
            assert!(
                vh[i].abs() <= sea.max_motor_velocity[i] * (1.0 + 1e-12),
                "t = {t}: v_m over 10 ms [{i}] = {}",
                vh[i]
            );
            clipped_vm += usize::from(vm[i].abs() >= sea.max_motor_velocity[i]);
            clipped_tau += usize::from(tau[i].abs() >= sea.max_torque[i]);
        }
        // the gears follow the plan's own motor velocity (forward sum on the samples)
        let dg = (ff2.gear_position(t + dt) - ff2.gear_position(t)) * (sea.gear_ratio[0] / dt);
        worst_sum = worst_sum.max((dg - vm).amax());
        tau_ff = tau_ff.max(ff.joint_torque(t).amax());
        vm_ff = vm_ff.max(ff.motor_velocity(t).amax());
    }
    eprintln!(
        "ff plan: |tau| up to {tau_ff:.0} Nm, |v_m| up to {vm_ff:.0} rad/s; ff2: {clipped_tau} torque / {clipped_vm} velocity samples at the limit, forward-sum mismatch {worst_sum:.2e}"
    );
    assert!(
        worst_sum < 1e-9,
        "q_g,ref is not the sum of v_m,ref: {worst_sum}"
    );
    // the step really needs the clipping: the session-4 plan asks for far more
    assert!(
        tau_ff > 2.0 * sea.max_torque[0],
        "ff plan |tau| only {tau_ff}"
    );
    assert!(
        vm_ff > 2.0 * sea.max_motor_velocity[0],
        "ff plan |v_m| only {vm_ff}"
    );
    assert!(clipped_vm > 0 && clipped_tau > 0);
    // before the step and long after it the plan is the static one
    let st = PlantState::at_rest(&model, &sea, &q0()).unwrap();
    for i in 0..6 {
        assert!((ff2.gear_position(0.0)[i] - st.q_g[i]).abs() < 1e-4);
    }
    assert!(ff2.motor_velocity(0.1).amax() < 1e-6);
    // settled 0.9 s after the first step (the IK converges; the second target is where it
    // chatters)
    assert!(ff2.motor_velocity(1.1).amax() < 0.05 * sea.gear_ratio[0]);
}

/// Worst joint error of the plan driven open loop (held `motor_velocity_over` per 1 ms) on a
/// plant with `sea`'s 80 Hz motor loop but no joint losses.
fn open_loop_error(model: &Model, sea: &SeaParams, plan: &FeedforwardPlan) -> f64 {
    let st = PlantState::at_rest(model, sea, &q0()).unwrap();
    let mut p = SeaPlant::new(model.clone(), sea.clone(), st, 1e-4).unwrap();
    let h = 1e-3;
    let mut worst = 0.0f64;
    for k in 0..1300 {
        let t = k as f64 * h;
        let v = plan.motor_velocity_over(t, h);
        p.step(
            &ActuatorCommand::MotorVelocity(DVector::from_column_slice(v.as_slice())),
            h,
        )
        .unwrap();
        let e =
            p.state.q.clone() - DVector::from_column_slice(plan.joint_position(t + h).as_slice());
        worst = worst.max(e.amax());
    }
    worst
}

#[test]
fn lag_compensation_helps_against_the_motor_loop() {
    let model = sea_arm();
    let mut sea = sea();
    sea.joint_damping = vec![0.0; 6];
    sea.joint_friction = vec![0.0; 6];
    let samples = joint_move(&[0.4, -0.3, 0.5, 0.4, 0.5, -0.4], 1.0, 1.3, 1e-3);
    let plan = |cfg: &FeedforwardConfig| {
        FeedforwardPlan::from_joint_samples_with(&model, &sea, cfg, 0.0, 1e-3, &samples).unwrap()
    };
    let with = open_loop_error(
        &model,
        &sea,
        &plan(&FeedforwardConfig::actuator_consistent()),
    );
    let without = open_loop_error(
        &model,
        &sea,
        &plan(&FeedforwardConfig {
            motor_lag_compensation: false,
            ..FeedforwardConfig::actuator_consistent()
        }),
    );
    eprintln!(
        "open loop vs an 80 Hz motor loop: {with:.2e} rad with, {without:.2e} without lag compensation"
    );
    assert!(with < 0.5 * without, "with {with}, without {without}");
}

/// Closed loop of MPC-v_m-ff(2) with the observer on the steps at 0.2 s and 1.2 s, 250 Hz, for
/// 2 s: `Ok((end-effector error 0.45 s after the first step — before the 0.5 s horizon sees
/// the second —, worst error after the second step))` or
/// `Err(time of the first Diverged status)`.
fn step_closed_loop(cfg: &FeedforwardConfig) -> Result<(f64, f64), f64> {
    let (model, sea) = (sea_arm(), sea());
    let r = Step::from_q0(&model, 0.2);
    let plan = Arc::new(step_plan(&model, &sea, cfg, &r));
    let rate = 250.0;
    let mut c = MpcVmController::new(
        model.clone(),
        sea.clone(),
        MpcConfig::new(MpcKind::MotorVelocity).with_feedforward_reference(),
        1.0 / rate,
    )
    .unwrap()
    .with_feedforward(plan)
    .with_disturbance_observer(model.clone(), ObserverConfig::new(&sea.max_torque))
    .unwrap();
    let mut p = plant(&model, &sea);
    let mut d = Data::new(&model);
    let fid = model.frame_id("ee").unwrap();
    let (mut before, mut after) = (f64::NAN, 0.0f64);
    for k in 0..(2.0 * rate) as usize {
        let t = k as f64 / rate;
        let out = c.update(t, &p.state, &r).unwrap();
        if out.status != ControlStatus::Ok {
            return Err(t);
        }
        p.step(&out.command, 1.0 / rate).unwrap();
        dynamics::forward_kinematics(&model, &mut d, &p.state.q).unwrap();
        let e = (dynamics::frame_placement(&model, &d, fid).trans - r.at(t).position).norm();
        assert!(e.is_finite() && p.state.q.iter().all(|x| x.is_finite()));
        if k == ((r.t_step + 0.45) * rate).round() as usize {
            before = e;
        } else if t >= r.t_step + 1.0 {
            after = after.max(e);
        }
    }
    Ok((before, after))
}

#[test]
fn ff2_closed_loop_on_a_10cm_step_does_not_diverge() {
    let ff2 = step_closed_loop(&FeedforwardConfig::actuator_consistent());
    // the session-4 plan (no limits) makes the MPC report Diverged after the step
    let ff = step_closed_loop(&FeedforwardConfig::default());
    eprintln!(
        "10 cm steps: ff2 {ff2:?} (Ok = end-effector error before the second step, worst after it, m), ff {ff:?} (Err = diverged at t, s)"
    );
    let (before, after) = ff2.unwrap_or_else(|t| panic!("MPC-v_m-ff2 diverged at t = {t} s"));
    // settled on the first step within 0.45 s; after the second one the arm stays near the
    // 10 cm step (the reference jumps by 0.1 m; 0.15 m would be a runaway)
    assert!(
        before < 5e-3,
        "end-effector error {before} m 0.45 s after the first step"
    );
    assert!(
        after < 0.15,
        "worst end-effector error {after} m after the second step"
    );
    assert!(ff.is_err(), "the unclipped plan did not diverge: {ff:?}");
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]
    /// On any joint reference with jumps (random sizes and times, 1 ms samples) the ff2 plan
    /// stays within the actuator limits and its gears are the forward sum of its motor
    /// velocities.
    #[test]
    fn ff2_plan_stays_within_limits_on_random_jumps(
        jumps in proptest::collection::vec((10usize..290, 0usize..6, -0.5f64..0.5), 1..5),
    ) {
        let (model, sea) = (sea_arm(), sea());
        let samples: Vec<DVector<f64>> = (0..300)
            .map(|k| {
                let mut q = q0();
                for &(at, j, dq) in &jumps {
                    if k >= at {
                        q[j] += dq;
                    }
                }
                q
            })
            .collect();
        let cfg = FeedforwardConfig::actuator_consistent();
        let plan =
            FeedforwardPlan::from_joint_samples_with(&model, &sea, &cfg, 0.0, 1e-3, &samples)
                .unwrap();
        for k in 0..300 {
            let t = k as f64 * 1e-3;
            let (tau, vm) = (plan.joint_torque(t), plan.motor_velocity(t));
            for i in 0..6 {
                proptest::prop_assert!(tau[i].abs() <= sea.max_torque[i]);
                proptest::prop_assert!(vm[i].abs() <= sea.max_motor_velocity[i]);
            }
            if k < 299 {
                let r = nalgebra::SVector::<f64, 6>::from_column_slice(&sea.gear_ratio);
                let dg = (plan.gear_position(t + 1e-3) - plan.gear_position(t)).component_mul(&r)
                    / 1e-3;
                proptest::prop_assert!((dg - vm).amax() < 1e-8 * (1.0 + vm.amax()));
            }
        }
    }
}
