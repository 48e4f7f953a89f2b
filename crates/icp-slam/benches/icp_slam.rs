//! Benchmarks: voxel filter, k-d tree build, one ICP iteration, full ICP, graph solve.

use criterion::{Criterion, criterion_group, criterion_main};
use icp_slam::synthetic::{sample, structured_scene};
use icp_slam::{
    Edge, GraphConfig, IcpConfig, PointTree, PoseGraph, Target, register, voxel_downsample,
};
use nalgebra::{Isometry3, Matrix6, Vector3};
use std::hint::black_box;

fn benches(c: &mut Criterion) {
    let scene = structured_scene();
    let raw = sample(&scene, 560.0, 0.01, 1); // ≈ 56 k points, like an assembled VLP-16 pair
    c.bench_function(
        &format!("voxel_downsample_3cm_{}k", raw.len() / 1000),
        |b| b.iter(|| voxel_downsample(black_box(&raw), 0.03, 1).unwrap()),
    );
    let map = voxel_downsample(&raw, 0.05, 1).unwrap();
    c.bench_function(&format!("kdtree_build_{}k", map.len() / 1000), |b| {
        b.iter(|| PointTree::new(black_box(&map)).unwrap())
    });
    let mut target = Target::new(map, 10).unwrap();
    // as the mapper does: the grid serves every iteration at the 0.1 m threshold floor
    target.set_grid_cell(0.2).unwrap();
    let truth = Isometry3::new(
        Vector3::new(0.1, -0.05, 0.02),
        Vector3::new(0.01, 0.0, 0.05),
    );
    let source: Vec<_> = voxel_downsample(&sample(&scene, 200.0, 0.01, 2), 0.15, 1)
        .unwrap()
        .iter()
        .map(|p| truth.inverse() * p)
        .collect();
    let one = IcpConfig {
        max_iterations: 1,
        ..IcpConfig::default()
    };
    c.bench_function(&format!("icp_one_iteration_{}pts", source.len()), |b| {
        b.iter(|| register(black_box(&source), &target, &Isometry3::identity(), &one).unwrap())
    });
    c.bench_function(&format!("icp_full_{}pts", source.len()), |b| {
        b.iter(|| {
            register(
                black_box(&source),
                &target,
                &Isometry3::identity(),
                &IcpConfig::default(),
            )
            .unwrap()
        })
    });

    // pose graph: 1000-node chain (odometry + scan matching), loop closures every 100
    let mut g = PoseGraph::new();
    g.add_node(Isometry3::identity()).unwrap();
    let step = Isometry3::new(Vector3::new(0.05, 0.0, 0.0), Vector3::z() * 0.01);
    let info = Matrix6::identity() * 1e4;
    for k in 1..1000 {
        let prev = g.nodes()[k - 1];
        g.add_node(prev * step * Isometry3::translation(0.001, 0.0, 0.0))
            .unwrap();
        g.add_edge(Edge {
            from: k - 1,
            to: k,
            measurement: step,
            information: info,
        })
        .unwrap();
        g.add_edge(Edge {
            from: k - 1,
            to: k,
            measurement: step,
            information: info * 10.0,
        })
        .unwrap();
        if k % 100 == 0 && k >= 200 {
            let rel = g.nodes()[k - 150].inverse() * g.nodes()[k];
            g.add_edge(Edge {
                from: k - 150,
                to: k,
                measurement: rel,
                information: info,
            })
            .unwrap();
        }
    }
    g.optimize(&GraphConfig::default()).unwrap();
    // warm-start update after appending one node, as the mapper does
    c.bench_function("graph_update_1000_nodes", |b| {
        b.iter_batched(
            || {
                let mut h = g.clone();
                let last = h.nodes().len() - 1;
                let p = h.nodes()[last] * step;
                let id = h
                    .add_node(p * Isometry3::translation(0.002, 0.0, 0.0))
                    .unwrap();
                h.add_edge(Edge {
                    from: last,
                    to: id,
                    measurement: step,
                    information: info,
                })
                .unwrap();
                h
            },
            |mut h| {
                h.optimize(&GraphConfig {
                    max_iterations: 3,
                    ..GraphConfig::default()
                })
                .unwrap()
            },
            criterion::BatchSize::LargeInput,
        )
    });
}

criterion_group! {
    name = icp_slam;
    config = Criterion::default().sample_size(20);
    targets = benches
}
criterion_main!(icp_slam);
