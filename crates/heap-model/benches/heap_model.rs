//! criterion benches: FK + TCP Jacobian, IK, self-filter of a 30 000-point scan.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use heap_model::{
    Data, HeapArm, IkConfig, SelfFilter, forward_kinematics, frame_jacobian, solve_ik,
};
use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn benches(c: &mut Criterion) {
    let (model, arm) = HeapArm::heap().unwrap();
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
    let mut i = 0;
    c.bench_function("fk_plus_tcp_jacobian", |b| {
        b.iter(|| {
            i = (i + 1) % qs.len();
            forward_kinematics(&model, &mut data, black_box(&qs[i])).unwrap();
            black_box(frame_jacobian(&model, &mut data, arm.tcp_frame).unwrap()[(0, 0)]);
        })
    });
    let targets: Vec<_> = qs
        .iter()
        .map(|q| {
            forward_kinematics(&model, &mut data, q).unwrap();
            data.link_poses[arm.tcp_frame]
        })
        .collect();
    let cfg = IkConfig::default();
    let mut k = 0;
    c.bench_function("ik_fk_pose", |b| {
        b.iter(|| {
            k = (k + 1) % targets.len();
            black_box(solve_ik(&model, &arm, &mut data, black_box(&targets[k]), None, &cfg).is_ok())
        })
    });
    // a 30 000-point scan around the machine: 20 % on/near the machine, the rest terrain
    forward_kinematics(&model, &mut data, &model.neutral()).unwrap();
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
    c.bench_function("self_filter_30k", |b| {
        b.iter(|| {
            let f = SelfFilter::new(&model, &data, 0.1).unwrap();
            black_box(f.filter(black_box(&pts)).len())
        })
    });
}

criterion_group!(heap, benches);
criterion_main!(heap);
