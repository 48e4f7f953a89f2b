//! Per-call *thread CPU time* (from /proc/thread-self/schedstat, Linux) of the benchmarked
//! operations, to complement criterion's wall-clock medians on a loaded shared machine.
//!
//! `cargo run --release -p heap-model --example cpu_time`

use std::hint::black_box;

use heap_model::{
    Data, HeapArm, IkConfig, SelfFilter, forward_kinematics, frame_jacobian, solve_ik,
};
use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

fn per_call(name: &str, n: usize, mut f: impl FnMut(usize)) {
    let mut samples = Vec::new();
    for _ in 0..7 {
        let (Some(t0), w0) = (cpu_ns(), std::time::Instant::now()) else {
            println!("{name}: /proc/thread-self/schedstat unavailable");
            return;
        };
        for i in 0..n {
            f(i);
        }
        let t1 = cpu_ns().unwrap_or(t0);
        samples.push((
            (t1 - t0) as f64 / n as f64,
            w0.elapsed().as_nanos() as f64 / n as f64,
        ));
    }
    samples.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (cpu, wall) = samples[samples.len() / 2];
    println!(
        "{name}: median thread CPU {:.3} us/call (wall {:.3} us/call)",
        cpu / 1e3,
        wall / 1e3
    );
}

fn main() {
    let (model, arm) = HeapArm::heap().expect("fixture");
    let mut data = Data::new(&model);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let qs: Vec<Vec<f64>> = (0..64)
        .map(|_| {
            model
                .lower_limits()
                .iter()
                .zip(model.upper_limits())
                .map(|(a, b)| rng.random_range(*a..b))
                .collect()
        })
        .collect();
    per_call("fk_plus_tcp_jacobian", 200_000, |i| {
        forward_kinematics(&model, &mut data, black_box(&qs[i % 64])).expect("fk");
        black_box(frame_jacobian(&model, &mut data, arm.tcp_frame).expect("jac")[(0, 0)]);
    });
    let targets: Vec<_> = qs
        .iter()
        .map(|q| {
            forward_kinematics(&model, &mut data, q).expect("fk");
            data.link_poses[arm.tcp_frame]
        })
        .collect();
    let cfg = IkConfig::default();
    per_call("ik_fk_pose", 20_000, |i| {
        black_box(solve_ik(&model, &arm, &mut data, &targets[i % 64], None, &cfg).is_ok());
    });
    forward_kinematics(&model, &mut data, &model.neutral()).expect("fk");
    let mut pts = Vec::with_capacity(30_000);
    for n in 0..30_000 {
        let p = if n % 5 == 0 {
            Point3::new(
                rng.random_range(-3.0..8.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(0.0..5.0),
            )
        } else {
            let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let r: f64 = rng.random_range(2.0..40.0);
            Point3::new(r * a.cos(), r * a.sin(), rng.random_range(-0.2..0.5))
        };
        pts.push(p);
    }
    let prepared = SelfFilter::new(&model, &data, 0.1).expect("filter");
    per_call("self_filter_build_only", 2000, |_| {
        black_box(
            SelfFilter::new(&model, &data, 0.1)
                .expect("filter")
                .num_primitives(),
        );
    });
    per_call("self_filter_30k_query_only", 200, |_| {
        black_box(prepared.filter(black_box(&pts)).len());
    });
    per_call("self_filter_30k", 200, |_| {
        let f = SelfFilter::new(&model, &data, 0.1).expect("filter");
        black_box(f.filter(black_box(&pts)).len());
    });
}
