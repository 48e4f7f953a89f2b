//! Segmentation on seeded synthetic stone scenes, and clustering invariants.
mod common;

use common::*;
use nalgebra::Point3;
use pcseg::cluster::{ClusterParams, euclidean_clustering};
use pcseg::segment::{SegmentParams, segment};
use proptest::prelude::*;

#[test]
fn seven_stones_each_own_segment() {
    // reduced density for the debug-profile test; the full 20-seed, ~100k-point
    // measurement is `cargo run --release -p pcseg --example scene_eval`
    let mut ok = 0;
    let seeds = 0..4u64;
    let n = seeds.clone().count();
    for seed in seeds {
        let scene = Scene::random(seed, 7);
        assert_eq!(scene.stones.len(), 7);
        let scan = voxelize(
            &lidar_scan(&scene, seed, 8, 0.4f64.to_radians(), 0.01),
            0.03,
        );
        let seg = segment(
            &scan.points,
            &SegmentParams {
                seed,
                ..Default::default()
            },
        )
        .unwrap();
        match each_stone_own_segment(&scan, &seg, 7, 60) {
            Ok(()) => ok += 1,
            Err(e) => eprintln!("seed {seed}: {e}"),
        }
        // segments, ground, planar, rejected partition the input
        let mut all: Vec<usize> = seg
            .segments
            .iter()
            .flat_map(|s| s.indices.clone())
            .collect();
        all.extend(&seg.ground);
        all.extend(seg.planar.iter().flatten());
        all.extend(&seg.rejected);
        all.sort();
        assert_eq!(all, (0..scan.points.len()).collect::<Vec<_>>());
    }
    assert!(ok >= n - 1, "{ok}/{n} seeds segmented correctly");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn clustering_is_a_partition(
        pts in prop::collection::vec((-2.0f64..2.0, -2.0f64..2.0, -0.5f64..0.5), 0..400),
        tol in 0.05f64..0.6, min in 1usize..10,
    ) {
        let pts: Vec<Point3<f64>> = pts.into_iter().map(|(x, y, z)| Point3::new(x, y, z)).collect();
        let c = euclidean_clustering(&pts, &ClusterParams { tolerance: tol, min_points: min, max_points: 10_000 }).unwrap();
        let mut all: Vec<usize> = c.clusters.iter().flatten().copied().collect();
        all.extend(&c.rejected);
        all.sort();
        prop_assert_eq!(all, (0..pts.len()).collect::<Vec<_>>());
        // points of different clusters are farther apart than the tolerance
        for (a, ca) in c.clusters.iter().enumerate() {
            for cb in &c.clusters[a + 1..] {
                for &i in ca { for &j in cb {
                    prop_assert!((pts[i] - pts[j]).norm() > tol);
                }}
            }
        }
    }
}
