//! Diagnostic: ICP bias of one assembled pair against a submap built from earlier pairs
//! placed at their TRUE poses (so every error is the registration's own).
//!
//! `cargo run --release -p icp-slam --features sim --example icp_bias [-- --pairs N]`

use icp_slam::sim::LidarModel;
use icp_slam::{IcpConfig, IcpMethod, Scan, Target, assemble_pair, register, voxel_subsample};
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

mod common;
use common::quarry::{build_scene, t_base_h, truth_base};

#[derive(Clone, Copy)]
struct Variant {
    name: &'static str,
    m: usize,
    submap_voxel: f64,
    source_voxel: f64,
    method: IcpMethod,
    k: usize,
    /// Surface-variation gate on target normals (None: the library's `Target::new`).
    gate: Option<f64>,
    /// `IcpConfig::max_tangential_offset`.
    tangential: f64,
}

/// Normals with a planarity gate: zero where the k-neighbourhood's surface variation
/// λ0 / (λ0 + λ1 + λ2) exceeds `gate` or it is line-like.
fn gated_target(points: Vec<Point3<f64>>, k: usize, gate: f64) -> Target {
    let tree = icp_slam::PointTree::new(&points).unwrap();
    let normals: Vec<Vector3<f64>> = points
        .iter()
        .map(|p| {
            let nn = tree.knn(p, k);
            let it = nn.iter().map(|(i, _)| &points[*i]);
            let var = icp_slam::cloud::pca_normal(it.clone().copied()).map(|(_, v)| v);
            match (icp_slam::cloud::local_plane(it), var) {
                (Some((n, _)), Some(v)) if v <= gate => n,
                _ => Vector3::zeros(),
            }
        })
        .collect();
    Target::with_normals(points, normals).unwrap()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args
        .iter()
        .position(|a| a == "--pairs")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(24);
    let first: u64 = args
        .iter()
        .position(|a| a == "--start")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let scene = build_scene(7);
    let lidar = LidarModel::vlp16();
    let t_h_v = Isometry3::new(
        Vector3::new(0.0, 0.4, 0.1),
        Vector3::x() * std::f64::consts::FRAC_PI_2,
    );
    let h_pose_at = |t: f64| {
        let (b, y) = truth_base(t);
        b * t_base_h(y)
    };
    let mut pairs = Vec::new();
    let mut poses = Vec::new();
    for k in first..first + n as u64 {
        let th = 0.1 * k as f64 + 0.05;
        let tv = th - 0.03;
        let h = Scan {
            stamp: th,
            points: lidar.scan(&scene, &h_pose_at(th), 2 * k).unwrap(),
        };
        let v = Scan {
            stamp: tv,
            points: lidar
                .scan(&scene, &(h_pose_at(tv) * t_h_v), 2 * k + 1)
                .unwrap(),
        };
        let filt = |_: icp_slam::Lidar, p: &Point3<f64>| p.coords.norm() > 1.5;
        let pair = assemble_pair(&v, &h, &t_h_v, |t| Some(h_pose_at(t)), &filt).unwrap();
        pairs.push(pair.points);
        poses.push(h_pose_at(th));
    }
    let base = IcpConfig {
        max_correspondence_distance: 0.5,
        ..IcpConfig::default()
    };
    // the current settings; every other variant changes only the fields it names
    let current = Variant {
        name: "current m10 sv0.10 src0.15",
        m: 10,
        submap_voxel: 0.1,
        source_voxel: 0.15,
        method: IcpMethod::PointToPlane,
        k: 10,
        gate: None,
        tangential: f64::INFINITY,
    };
    let variants = [
        current,
        Variant {
            name: "m1",
            m: 1,
            ..current
        },
        Variant {
            name: "m2",
            m: 2,
            ..current
        },
        Variant {
            name: "m10 sv0.05",
            submap_voxel: 0.05,
            ..current
        },
        Variant {
            name: "m10 sv0.05 k20",
            submap_voxel: 0.05,
            k: 20,
            ..current
        },
        Variant {
            name: "m10 p2p",
            method: IcpMethod::PointToPoint,
            ..current
        },
        Variant {
            name: "m10 p2p sv0.05",
            submap_voxel: 0.05,
            method: IcpMethod::PointToPoint,
            ..current
        },
        Variant {
            name: "m1 gate0.02",
            m: 1,
            gate: Some(0.02),
            ..current
        },
        Variant {
            name: "m1 gate0.005",
            m: 1,
            gate: Some(0.005),
            ..current
        },
        Variant {
            name: "m10 gate0.005",
            gate: Some(0.005),
            ..current
        },
        Variant {
            name: "m10 gate0.002",
            gate: Some(0.002),
            ..current
        },
        Variant {
            name: "m10 tan0.05",
            tangential: 0.05,
            ..current
        },
        Variant {
            name: "m10 tan0.1",
            tangential: 0.1,
            ..current
        },
        Variant {
            name: "m10 k30",
            k: 30,
            ..current
        },
        Variant {
            name: "m10 sv0.05 tan0.05",
            submap_voxel: 0.05,
            tangential: 0.05,
            ..current
        },
    ];
    let only: Option<usize> = args
        .iter()
        .position(|a| a == "--variant")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok());
    let only_list: Vec<usize> = args
        .iter()
        .position(|a| a == "--variants")
        .and_then(|i| args.get(i + 1))
        .map(|s| s.split(',').filter_map(|x| x.parse().ok()).collect())
        .unwrap_or_default();
    // `--cap N`: thin the source like the mapper (`MapperConfig::max_source_points`)
    let cap: usize = args
        .iter()
        .position(|a| a == "--cap")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(usize::MAX);
    let per_pair = args.iter().any(|a| a == "--per-pair");
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for (vi, var) in variants.iter().enumerate() {
        if only.is_some_and(|o| o != vi) || (!only_list.is_empty() && !only_list.contains(&vi)) {
            continue;
        }
        let cfg = IcpConfig {
            method: var.method,
            max_tangential_offset: var.tangential,
            ..base.clone()
        };
        let (mut sum_t, mut sum_r, mut sq_t, mut sq_r, mut cnt) =
            (Vector3::zeros(), Vector3::zeros(), 0.0, 0.0, 0usize);
        let t0 = std::time::Instant::now();
        for k in 2.max(var.m + 1).min(n - 1)..n {
            let reference = k - 1;
            let inv = poses[reference].inverse();
            let mut merged = Vec::new();
            for j in (k - var.m.min(k)..k).rev() {
                let t = inv * poses[j];
                let sub = voxel_subsample(&pairs[j], var.submap_voxel).unwrap();
                merged.extend(sub.iter().map(|q| t * q));
            }
            let merged = voxel_subsample(&merged, var.submap_voxel).unwrap();
            let target = match var.gate {
                None => Target::new(merged, var.k).unwrap(),
                Some(g) => gated_target(merged, var.k, g),
            };
            let mut src = voxel_subsample(&pairs[k], var.source_voxel).unwrap();
            if src.len() > cap {
                let len = src.len();
                src = (0..cap).map(|i| src[i * len / cap]).collect();
            }
            let truth = inv * poses[k];
            let pert = Isometry3::new(
                Vector3::new(
                    rng.random_range(-0.01..0.01),
                    rng.random_range(-0.01..0.01),
                    0.0,
                ),
                Vector3::z() * rng.random_range(-0.005..0.005),
            );
            let r = register(&src, &target, &(truth * pert), &cfg).unwrap();
            let e = truth.inverse() * r.transform;
            if per_pair {
                println!(
                    "  pair {:3} src {:5} err t {:+.4?} r {:+.5?} it {}",
                    first as usize + k,
                    src.len(),
                    e.translation.vector.as_slice(),
                    e.rotation.scaled_axis().as_slice(),
                    r.iterations
                );
            }
            sum_t += e.translation.vector;
            sum_r += e.rotation.scaled_axis();
            sq_t += e.translation.vector.norm_squared();
            sq_r += e.rotation.scaled_axis().norm_squared();
            cnt += 1;
        }
        let c = cnt as f64;
        println!(
            "{:32} mean t [{:+.4} {:+.4} {:+.4}] r [{:+.5} {:+.5} {:+.5}] rms t {:.4} r {:.5}  ({:.2} s)",
            var.name,
            sum_t.x / c,
            sum_t.y / c,
            sum_t.z / c,
            sum_r.x / c,
            sum_r.y / c,
            sum_r.z / c,
            (sq_t / c).sqrt(),
            (sq_r / c).sqrt(),
            t0.elapsed().as_secs_f64()
        );
    }
}
