//! Profiling driver for `valgrind --tool=callgrind`: the same ICP problem as the
//! `icp_one_iteration` / `icp_full` benches, run `REPS` times (first argument, default 5).
//!
//! `cargo build --profile bench -p icp-slam --example icp_profile && valgrind
//! --tool=callgrind target/release/examples/icp_profile 5`

use icp_slam::synthetic::{sample, structured_scene};
use icp_slam::{IcpConfig, Target, register, voxel_downsample};
use nalgebra::{Isometry3, Vector3};

fn main() {
    let reps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let full = std::env::args().any(|a| a == "--full");
    let scene = structured_scene();
    let raw = sample(&scene, 560.0, 0.01, 1);
    let map = voxel_downsample(&raw, 0.05, 1).expect("voxel");
    let mut target = Target::new(map, 10).expect("target");
    if std::env::args().any(|a| a == "--grid") {
        target.set_grid_cell(0.2).expect("grid");
    }
    let truth = Isometry3::new(
        Vector3::new(0.1, -0.05, 0.02),
        Vector3::new(0.01, 0.0, 0.05),
    );
    let source: Vec<_> = voxel_downsample(&sample(&scene, 200.0, 0.01, 2), 0.15, 1)
        .expect("voxel")
        .iter()
        .map(|p| truth.inverse() * p)
        .collect();
    let cfg = IcpConfig {
        max_iterations: if full { 50 } else { 1 },
        ..IcpConfig::default()
    };
    let mut it = 0;
    for _ in 0..reps {
        let r = register(&source, &target, &Isometry3::identity(), &cfg).expect("icp");
        it += r.iterations;
    }
    println!(
        "source {} target {} iterations {it}",
        source.len(),
        target.points().len()
    );
}
