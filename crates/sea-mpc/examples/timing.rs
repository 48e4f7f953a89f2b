//! Same timing method as tools/pinocchio_timing.cpp (median over 201 batches of the mean
//! thread-CPU time per call), so the Rust and C++ numbers can be taken back to back under the same
//! machine load: `cargo run --release -p sea-mpc --example timing`.
use nalgebra::DVector;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sea_mpc::feedforward::{FeedforwardConfig, FeedforwardPlan};
use sea_mpc::ik::IkConfig;
use sea_mpc::mpc::{MpcConfig, MpcKind, MpcVm, MpcVmWrench};
use sea_mpc::observer::{MomentumObserver, ObserverConfig};
use sea_mpc::{Data, Model, dynamics};
use std::sync::Arc;

#[path = "../benches/common/scene.rs"]
mod scene;

#[repr(C)]
struct Timespec {
    tv_sec: i64,
    tv_nsec: i64,
}

unsafe extern "C" {
    fn clock_gettime(clk: i32, ts: *mut Timespec) -> i32;
}

/// Thread CPU time in ns (Linux `CLOCK_THREAD_CPUTIME_ID` = 3): not advanced while the
/// thread is preempted, so the comparison survives a shared, loaded machine.
fn cpu_ns() -> f64 {
    let mut ts = Timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec into the valid pointer we pass.
    unsafe { clock_gettime(3, &mut ts) };
    ts.tv_sec as f64 * 1e9 + ts.tv_nsec as f64
}

fn median_ns(mut f: impl FnMut(), batches: usize, per_batch: usize) -> f64 {
    for _ in 0..per_batch {
        f();
    }
    let mut t: Vec<f64> = (0..batches)
        .map(|_| {
            let t0 = cpu_ns();
            for _ in 0..per_batch {
                f();
            }
            (cpu_ns() - t0) / per_batch as f64
        })
        .collect();
    t.sort_by(|a, b| a.total_cmp(b));
    t[t.len() / 2]
}

fn main() {
    println!("{{");
    for (k, robot) in ["sea_arm", "ur5"].iter().enumerate() {
        let model =
            Model::from_urdf_file(scene::fixture(&format!("{robot}.urdf"))).expect("fixture");
        let mut d = Data::new(&model);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = model.nv();
        let mut r = |s: f64| DVector::from_fn(n, |_, _| rng.random_range(-s..s));
        let (q, v, a) = (r(3.0), r(2.0), r(5.0));
        let (b, nb) = (201, 2000);
        let rnea = median_ns(
            || {
                drop(std::hint::black_box(
                    dynamics::rnea(&model, &mut d, &q, &v, &a).map(|t| t[0]),
                ))
            },
            b,
            nb,
        );
        let crba = median_ns(
            || {
                drop(std::hint::black_box(
                    dynamics::crba(&model, &mut d, &q).map(|m| m[(0, 0)]),
                ))
            },
            b,
            nb,
        );
        let aba = median_ns(
            || {
                drop(std::hint::black_box(
                    dynamics::aba(&model, &mut d, &q, &v, &a).map(|t| t[0]),
                ))
            },
            b,
            nb,
        );
        let drnea = median_ns(
            || {
                drop(std::hint::black_box(dynamics::rnea_derivatives(
                    &model, &mut d, &q, &v, &a,
                )))
            },
            b,
            nb / 4,
        );
        let daba = median_ns(
            || {
                drop(std::hint::black_box(dynamics::aba_derivatives(
                    &model, &mut d, &q, &v, &a,
                )))
            },
            b,
            nb / 4,
        );
        println!(
            "  \"{robot}\": {{\"rnea_ns\": {rnea:.1}, \"crba_ns\": {crba:.1}, \"aba_ns\": {aba:.1}, \"rnea_derivatives_ns\": {drnea:.1}, \"aba_derivatives_ns\": {daba:.1}}}{}",
            if k == 0 { "," } else { "" }
        );
    }
    // one MPC-v_m real-time iteration (18 states, 50 nodes over 0.5 s) on sea_arm
    let scene::Scene {
        model,
        sea,
        state: st,
        x18: x,
        free: reference,
        contact: contact_ref,
        ..
    } = scene::scene();
    let mut vm = MpcVm::new(
        model.clone(),
        sea.clone(),
        MpcKind::MotorVelocity,
        MpcConfig::new(MpcKind::MotorVelocity),
    )
    .expect("mpc");
    let mut t = 0.0;
    let rti = median_ns(
        || {
            t += 0.004;
            std::hint::black_box(vm.update(t, &x, &reference).expect("rti").u0[0]);
        },
        101,
        20,
    );
    println!(
        ",  \"mpc_vm_rti\": {{\"states\": 18, \"nodes\": {}, \"node_dt_s\": {}, \"median_cpu_us\": {:.1}}}",
        vm.nodes(),
        vm.node_dt(),
        rti / 1e3
    );
    // MPC-v_m-ff / -ff2: the same with the feedforward input reference (plan: IK + RNEA of
    // the same reference at 1 ms over the 8.1 s the loop covers) and motor-side R_ν; the two
    // differ only in how the plan is built (not in the per-RTI work)
    for (name, ff_config) in [
        ("mpc_vm_ff_rti", FeedforwardConfig::default()),
        ("mpc_vm_ff2_rti", FeedforwardConfig::actuator_consistent()),
    ] {
        let plan = FeedforwardPlan::from_task_reference_with(
            &model,
            &sea,
            &ff_config,
            &IkConfig::default(),
            &st.q,
            &reference,
            0.0,
            8.2,
            1e-3,
        )
        .expect("plan");
        let ff_cfg = MpcConfig::new(MpcKind::MotorVelocity).with_feedforward_reference();
        let mut vmf =
            MpcVm::new(model.clone(), sea.clone(), MpcKind::MotorVelocity, ff_cfg).expect("mpc");
        vmf.set_feedforward(Arc::new(plan));
        let mut tf = 0.0;
        let rti_ff = median_ns(
            || {
                tf += 0.004;
                std::hint::black_box(vmf.update(tf, &x, &reference).expect("rti").u0[0]);
            },
            101,
            20,
        );
        println!(
            ",  \"{name}\": {{\"states\": 18, \"nodes\": {}, \"median_cpu_us\": {:.1}}}",
            vmf.nodes(),
            rti_ff / 1e3
        );
    }
    // the same with the wrench input (12 inputs), every node in contact
    let mut vmw = MpcVmWrench::new(
        model.clone(),
        sea.clone(),
        MpcKind::MotorVelocity,
        MpcConfig::new(MpcKind::MotorVelocity),
    )
    .expect("mpc");
    let mut tw = 0.0;
    let rti_w = median_ns(
        || {
            tw += 0.004;
            std::hint::black_box(vmw.update(tw, &x, &contact_ref).expect("rti").u0[0]);
        },
        101,
        20,
    );
    println!(
        ",  \"mpc_vm_wrench_rti_contact\": {{\"states\": 18, \"inputs\": 12, \"nodes\": {}, \"median_cpu_us\": {:.1}}}",
        vmw.nodes(),
        rti_w / 1e3
    );
    // one disturbance-observer update
    let mut obs = MomentumObserver::new(model, ObserverConfig::new(&sea.max_torque)).expect("obs");
    let tau = st.spring_torque(&sea);
    let vq = DVector::from_element(6, 0.3);
    let mut to = 0.0;
    let obs_ns = median_ns(
        || {
            to += 0.004;
            std::hint::black_box(obs.update(to, &st.q, &vq, &tau).expect("obs")[0]);
        },
        201,
        200,
    );
    println!(",  \"observer_update_cpu_us\": {:.2}", obs_ns / 1e3);
    println!("}}");
}
