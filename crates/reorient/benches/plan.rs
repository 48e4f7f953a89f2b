//! Criterion bench: one full reorientation plan (intermediate pose + reorientation grasp +
//! flip sequence) on a seeded synthetic stone, and its building blocks.

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use reorient::*;

fn setup() -> (ObjectModel, Isometry3<f64>, Grasp, GripperGeometry) {
    let (v, t) = synthetic::stone(7, Vector3::new(0.6, 0.45, 0.32), 0.12, 160);
    let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
    let start = Isometry3::new(Vector3::new(5.0, 0.0, 1.0), Vector3::new(0.4, 1.1, 0.2));
    let t0 = settle(&m, &Ground::default(), &start, &SettleConfig::default())
        .unwrap()
        .t_world_object;
    // desired grasp approaching along the initial pose's horizontal world x (needs a flip)
    let a = t0.rotation.inverse() * Vector3::x();
    let rot = UnitQuaternion::rotation_between(&Vector3::z(), &a).unwrap();
    let tcp = m.com() - a * (m.radius() + 0.4);
    let g = Grasp {
        t_object_tcp: Isometry3::from_parts(Translation3::from(tcp.coords), rot),
        opening: 0.3,
    };
    (m, t0, g, GripperGeometry::heap_like())
}

fn bench(c: &mut Criterion) {
    let (m, t0, desired, gripper) = setup();
    let g2 = gripper.clone();
    let check = move |o: &ObjectModel, tw: &Isometry3<f64>, gr: &Grasp| {
        let ground = Plane::horizontal(0.0).transformed(&tw.inverse());
        let back = gr.t_object_tcp * Translation3::new(0.0, 0.0, -0.5);
        let (c1, _) = gripper_clearance(&g2, gr.opening, &gr.t_object_tcp, o, &[ground]);
        let (c2, _) = gripper_clearance(&g2, gr.opening, &back, o, &[ground]);
        if c1 > 0.01 && c2 > 0.01 {
            Verdict::Feasible
        } else {
            Verdict::Collides
        }
    };
    let reach = |_: &Isometry3<f64>, _: f64| true;
    let cfg = ReorientConfig::default();
    c.bench_function("plan_reorientation/synthetic_stone", |b| {
        b.iter(|| {
            plan_reorientation(&m, &t0, 0.0, &desired, &gripper, &check, &reach, &cfg).unwrap()
        })
    });
    let plan = plan_reorientation(&m, &t0, 0.0, &desired, &gripper, &check, &reach, &cfg).unwrap();
    eprintln!(
        "plan: feasible {} ({:?}), {} drops",
        plan.is_feasible(),
        plan.failure,
        plan.intermediate.attempts.len()
    );
    // the reorientation grasp towards the chosen intermediate pose, or else towards the
    // last settled drop
    let t1 = plan.intermediate.t_world_object.or_else(|| {
        plan.intermediate
            .attempts
            .iter()
            .rev()
            .find(|a| a.settled)
            .map(|a| a.t_world_object)
    });
    if let Some(t1) = t1 {
        c.bench_function("reorientation_grasp/synthetic_stone", |b| {
            b.iter(|| reorientation_grasp(&m, &t0, 0.0, &t1, 0.0, &gripper, &cfg.regrasp).unwrap())
        });
    }
    c.bench_function("settle/synthetic_stone", |b| {
        let start = Translation3::new(0.0, 0.0, 0.05) * t0;
        b.iter(|| settle(&m, &Ground::default(), &start, &cfg.intermediate.settle).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
