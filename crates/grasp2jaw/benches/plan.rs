//! `cargo bench -p grasp2jaw -- full_plan_2000x10`: the full plan for a ~1 m
//! stone in cluttered 3.6 m crops, 2000 samples × 10 orientations, HEAP
//! gripper, 3 cm voxels. Also the sequential variant for the rayon speed-up
//! and the stage split (printed once).

use criterion::{Criterion, criterion_group, criterion_main};
use grasp2jaw::synthetic::BenchmarkSetup;
use grasp2jaw::*;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let setup = BenchmarkSetup::new().expect("benchmark setup");
    let req = setup.request();
    let g = Gripper::heap();
    let par = PlannerParams::default();
    let seq = PlannerParams {
        parallel: false,
        ..PlannerParams::default()
    };
    for (name, p) in [("parallel", &par), ("sequential", &seq)] {
        let plan = plan_grasps(&g, p, &req).expect("plan");
        eprintln!(
            "{name}: {} grasps, reason {:?}\n  stats {:?}\n  timings {:?}",
            plan.grasps.len(),
            plan.no_grasp,
            plan.stats,
            plan.timings
        );
    }
    let mut group = c.benchmark_group("grasp2jaw");
    group.sample_size(10);
    group.bench_function("full_plan_2000x10", |b| {
        b.iter(|| black_box(plan_grasps(&g, &par, &req).expect("plan")))
    });
    group.bench_function("full_plan_2000x10_sequential", |b| {
        b.iter(|| black_box(plan_grasps(&g, &seq, &req).expect("plan")))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
