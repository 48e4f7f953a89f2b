//! Criterion benches of the rigid-body algorithms on sea_arm.urdf and ur5.urdf.
#![allow(clippy::needless_range_loop)]
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::DVector;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sea_mpc::{Data, Model, dynamics};
use std::hint::black_box;

fn load(name: &str) -> Model {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/urdf")
        .join(name);
    Model::from_urdf_file(p).expect("fixture URDF")
}

fn bench(c: &mut Criterion) {
    for robot in ["sea_arm", "ur5"] {
        let model = load(&format!("{robot}.urdf"));
        let mut data = Data::new(&model);
        let n = model.nv();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut r = |s: f64| DVector::from_fn(n, |_, _| rng.random_range(-s..s));
        let (q, v, a) = (r(3.0), r(2.0), r(5.0));
        c.bench_function(&format!("{robot}/rnea"), |b| {
            b.iter(|| {
                dynamics::rnea(
                    &model,
                    &mut data,
                    black_box(&q),
                    black_box(&v),
                    black_box(&a),
                )
                .map(|t| t[0])
            })
        });
        c.bench_function(&format!("{robot}/crba"), |b| {
            b.iter(|| dynamics::crba(&model, &mut data, black_box(&q)).map(|m| m[(0, 0)]))
        });
        c.bench_function(&format!("{robot}/aba"), |b| {
            b.iter(|| {
                dynamics::aba(
                    &model,
                    &mut data,
                    black_box(&q),
                    black_box(&v),
                    black_box(&a),
                )
                .map(|t| t[0])
            })
        });
        c.bench_function(&format!("{robot}/rnea_derivatives"), |b| {
            b.iter(|| {
                dynamics::rnea_derivatives(
                    &model,
                    &mut data,
                    black_box(&q),
                    black_box(&v),
                    black_box(&a),
                )
            })
        });
        c.bench_function(&format!("{robot}/aba_derivatives"), |b| {
            b.iter(|| {
                dynamics::aba_derivatives(
                    &model,
                    &mut data,
                    black_box(&q),
                    black_box(&v),
                    black_box(&a),
                )
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
