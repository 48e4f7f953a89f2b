//! Runs `n` MPC-v_m real-time iterations of one input-reference variant on the timing scene,
//! for instruction counts under callgrind (the set-up, including the feedforward plan, is the
//! same for both variants, so the difference of two runs with different `n` is the RTI cost):
//!
//! `valgrind --tool=callgrind target/release/examples/rti_count zero|ff N`
use sea_mpc::feedforward::FeedforwardPlan;
use sea_mpc::ik::IkConfig;
use sea_mpc::mpc::{MpcConfig, MpcKind, MpcVm};
use std::sync::Arc;

#[path = "../benches/common/scene.rs"]
mod scene;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let ff = args.get(1).map(|s| s == "ff").unwrap_or(false);
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(100);
    let scene::Scene {
        model,
        sea,
        state,
        x18: x,
        free: reference,
        ..
    } = scene::scene();
    let plan = FeedforwardPlan::from_task_reference(
        &model,
        &sea,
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
        if ff { "ff" } else { "zero" }
    );
}
