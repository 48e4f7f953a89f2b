//! Runs `n` MPC-v_m real-time iterations of one input-reference variant on the timing scene,
//! for instruction counts under callgrind (the set-up, including the feedforward plan, is the
//! same for both variants, so the difference of two runs with different `n` is the RTI cost):
//!
//! `valgrind --tool=callgrind target/release/examples/rti_count zero|ff|ff2 N`
//! (`ff2`: the MPC-v_m-ff configuration with the actuator-consistent plan).
use sea_mpc::feedforward::{FeedforwardConfig, FeedforwardPlan};
use sea_mpc::ik::IkConfig;
use sea_mpc::mpc::{MpcConfig, MpcKind, MpcVm};
use std::sync::Arc;

#[path = "../benches/common/scene.rs"]
mod scene;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let mode = args.get(1).map(String::as_str).unwrap_or("zero");
    let ff = mode == "ff" || mode == "ff2";
    let ff_config = if mode == "ff2" {
        FeedforwardConfig::actuator_consistent()
    } else {
        FeedforwardConfig::default()
    };
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(100);
    let scene::Scene {
        model,
        sea,
        state,
        x18: x,
        free: reference,
        ..
    } = scene::scene();
    let plan = FeedforwardPlan::from_task_reference_with(
        &model,
        &sea,
        &ff_config,
        &IkConfig::default(),
        &state.q,
        &reference,
        0.0,
        2.0,
        1e-3,
    )
    .expect("plan");
    let mut cfg = MpcConfig::new(MpcKind::MotorVelocity);
    if ff {
        cfg = cfg.with_feedforward_reference();
    }
    let mut mpc = MpcVm::new(model, sea, MpcKind::MotorVelocity, cfg).expect("mpc");
    mpc.set_feedforward(Arc::new(plan));
    let mut t = 0.0;
    let mut acc = 0.0;
    for _ in 0..n {
        t += 0.004;
        acc += mpc.update(t, &x, &reference).expect("rti").u0[0];
    }
    println!(
        "{} RTIs ({}), sum u0[0] = {acc:.6}",
        n,
        if ff { mode } else { "zero" }
    );
}
