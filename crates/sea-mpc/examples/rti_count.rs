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
    let mut last = None;
    for _ in 0..n {
        t += 0.004;
        let out = mpc.update(t, &x, &reference).expect("rti");
        acc += out.u0[0];
        last = Some(out);
    }
    println!(
        "{} RTIs ({}), sum u0[0] = {acc:.6}",
        n,
        if ff { mode } else { "zero" }
    );
    // fingerprint of the solution (compare runs of the same n to ~1e-12 relative):
    // `RTI_FINGERPRINT=1 target/release/examples/rti_count zero 100`
    if let (Some(out), true) = (last, std::env::var_os("RTI_FINGERPRINT").is_some()) {
        println!("sum_u0[0] {acc:.17e}");
        for (i, u) in out.u0.iter().enumerate() {
            println!("u0[{i}] {u:.17e}");
        }
        for (i, g) in out.gain.iter().enumerate() {
            println!("gain[{i}] {g:.17e}");
        }
        for (i, xn) in out.x_next.iter().enumerate() {
            println!("x_next[{i}] {xn:.17e}");
        }
        let ps = mpc.predicted_states();
        for (i, v) in ps[ps.len() - 1].iter().enumerate() {
            println!("x_N[{i}] {v:.17e}");
        }
    }
}
