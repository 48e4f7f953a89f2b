//! Same timing method as tools/pinocchio_timing.cpp (median over 201 batches of the mean
//! time per call), so the Rust and C++ numbers can be taken back to back under the same
//! machine load: `cargo run --release -p sea-mpc --example timing`.
use nalgebra::DVector;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sea_mpc::{Data, Model, dynamics};
use std::time::Instant;

fn median_ns(mut f: impl FnMut(), batches: usize, per_batch: usize) -> f64 {
    for _ in 0..per_batch {
        f();
    }
    let mut t: Vec<f64> = (0..batches)
        .map(|_| {
            let t0 = Instant::now();
            for _ in 0..per_batch {
                f();
            }
            t0.elapsed().as_secs_f64() * 1e9 / per_batch as f64
        })
        .collect();
    t.sort_by(|a, b| a.total_cmp(b));
    t[t.len() / 2]
}

fn main() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/urdf");
    println!("{{");
    for (k, robot) in ["sea_arm", "ur5"].iter().enumerate() {
        let model = Model::from_urdf_file(root.join(format!("{robot}.urdf"))).expect("fixture");
        let mut d = Data::new(&model);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = model.nv();
        let mut r = |s: f64| DVector::from_fn(n, |_, _| rng.random_range(-s..s));
        let (q, v, a) = (r(3.0), r(2.0), r(5.0));
        let (b, nb) = (201, 2000);
        let rnea = median_ns(|| drop(std::hint::black_box(dynamics::rnea(&model, &mut d, &q, &v, &a).map(|t| t[0]))), b, nb);
        let crba = median_ns(|| drop(std::hint::black_box(dynamics::crba(&model, &mut d, &q).map(|m| m[(0, 0)]))), b, nb);
        let aba = median_ns(|| drop(std::hint::black_box(dynamics::aba(&model, &mut d, &q, &v, &a).map(|t| t[0]))), b, nb);
        let drnea = median_ns(|| drop(std::hint::black_box(dynamics::rnea_derivatives(&model, &mut d, &q, &v, &a))), b, nb / 4);
        let daba = median_ns(|| drop(std::hint::black_box(dynamics::aba_derivatives(&model, &mut d, &q, &v, &a))), b, nb / 4);
        println!(
            "  \"{robot}\": {{\"rnea_ns\": {rnea:.1}, \"crba_ns\": {crba:.1}, \"aba_ns\": {aba:.1}, \"rnea_derivatives_ns\": {drnea:.1}, \"aba_derivatives_ns\": {daba:.1}}}{}",
            if k == 0 { "," } else { "" }
        );
    }
    println!("}}");
}
