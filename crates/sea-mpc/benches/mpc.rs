//! One MPC-v_m real-time iteration (18 states, 50 nodes over 0.5 s) and one MPC-τ iteration
//! on sea_arm.urdf, the MPC-v_m iteration with the wrench input in contact (12 inputs), plus
//! one LQ Riccati solve of the same size.
#![allow(clippy::needless_range_loop)]
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::SVector;
use sea_mpc::lq;
use sea_mpc::mpc::{MpcConfig, MpcKind, MpcTau, MpcVm, MpcVmWrench};
use std::hint::black_box;

#[path = "common/scene.rs"]
mod scene;

fn bench(c: &mut Criterion) {
    let scene::Scene {
        model,
        sea,
        x18: x,
        x12,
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
    for _ in 0..20 {
        vm.update(t, &x, &reference).expect("warm-up");
        t += 0.004;
    }
    println!(
        "MPC v_m: {} nodes, node dt {} s, horizon {} s",
        vm.nodes(),
        vm.node_dt(),
        vm.nodes() as f64 * vm.node_dt()
    );
    c.bench_function("mpc_vm/rti_18x6_50nodes_0.5s", |b| {
        b.iter(|| {
            t += 0.004;
            black_box(vm.update(t, black_box(&x), &reference).expect("rti").u0[0])
        })
    });

    // with the wrench input (u = (v_m, λ_ee), 12 inputs), every node in contact
    let mut vmw = MpcVmWrench::new(
        model.clone(),
        sea.clone(),
        MpcKind::MotorVelocity,
        MpcConfig::new(MpcKind::MotorVelocity),
    )
    .expect("mpc");
    let mut tw = 0.0;
    for _ in 0..20 {
        vmw.update(tw, &x, &contact_ref).expect("warm-up");
        tw += 0.004;
    }
    c.bench_function("mpc_vm_wrench/rti_18x12_50nodes_0.5s_contact", |b| {
        b.iter(|| {
            tw += 0.004;
            black_box(vmw.update(tw, black_box(&x), &contact_ref).expect("rti").u0[0])
        })
    });

    let mut tau = MpcTau::new(
        model.clone(),
        sea.clone(),
        MpcKind::Torque,
        MpcConfig::new(MpcKind::Torque),
    )
    .expect("mpc");
    let mut t2 = 0.0;
    for _ in 0..20 {
        tau.update(t2, &x12, &reference).expect("warm-up");
        t2 += 0.004;
    }
    c.bench_function("mpc_tau/rti_12x6_50nodes_0.5s", |b| {
        b.iter(|| {
            t2 += 0.004;
            black_box(tau.update(t2, black_box(&x12), &reference).expect("rti").u0[0])
        })
    });

    // the LQ solve alone, 18 x 6, 50 stages
    let prob = lq::LqProblem::<18, 6> {
        stages: (0..50)
            .map(|k| lq::LqStage {
                a: nalgebra::SMatrix::identity() * 0.99
                    + nalgebra::SMatrix::from_fn(|i, j| 1e-3 * ((i * 7 + j * 3 + k) % 11) as f64),
                b: nalgebra::SMatrix::from_fn(|i, j| 1e-2 * ((i + 2 * j) % 5) as f64),
                q: nalgebra::SMatrix::identity(),
                r: nalgebra::SMatrix::identity() * 1e-3,
                ..Default::default()
            })
            .collect(),
        qf: nalgebra::SMatrix::identity(),
        qf_v: SVector::zeros(),
        dx0: SVector::from_element(0.1),
    };
    c.bench_function("lq/riccati_18x6_50", |b| {
        b.iter(|| black_box(lq::solve(black_box(&prob), None).expect("lq").du[0][0]))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
