//! Measurements of the "Done when" items on seeded synthetic scenes.
//! `cargo run --release -p pcseg --example scene_eval -- [segment|register|reconstruct|all]`
#[path = "../tests/common/mod.rs"]
mod common;

use common::*;
use nalgebra::{Point3, Vector3};
use pcseg::registration::{RegistrationParams, RegistrationStatus, register};
use pcseg::segment::{SegmentParams, segment};
use rand::SeedableRng;
use std::time::Instant;

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn eval_segment() {
    let mut ok = 0;
    let mut times = Vec::new();
    let mut npts = Vec::new();
    for seed in 0..20u64 {
        let scene = Scene::random(seed, 7);
        let scan = voxelize(
            &lidar_scan(&scene, seed, 20, 0.2f64.to_radians(), 0.01),
            0.03,
        );
        let t = Instant::now();
        let seg = segment(
            &scan.points,
            &SegmentParams {
                seed,
                ..Default::default()
            },
        )
        .unwrap();
        times.push(t.elapsed().as_secs_f64() * 1e3);
        npts.push(scan.points.len() as f64);
        match each_stone_own_segment(&scan, &seg, 7, 60) {
            Ok(()) => ok += 1,
            Err(e) => eprintln!("seed {seed}: {e}"),
        }
    }
    println!(
        "{{\"stage\":\"segment\",\"seeds\":20,\"all_stones_separate\":{ok},\"median_points\":{:.0},\"median_ms\":{:.2}}}",
        median(&mut npts),
        median(&mut times)
    );
}

fn eval_register() {
    let mut ok = 0;
    let mut times = Vec::new();
    let mut errs = Vec::new();
    let icp = TestIcp::default();
    for trial in 0..20u64 {
        let scene = Scene::random(100 + trial, 7);
        let target = voxelize(
            &lidar_scan(&scene, trial, 20, 0.2f64.to_radians(), 0.01),
            0.03,
        );
        let drone = drone_scan(&scene, trial, 10.0, 290, 0.005);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(trial);
        let off = random_offset(&mut rng, 5.0, std::f64::consts::PI);
        let source: Vec<Point3<f64>> = drone.points.iter().map(|p| off * p).collect();
        let t = Instant::now();
        let r = register(
            &source,
            &target.points,
            &RegistrationParams::default(),
            &icp,
        )
        .unwrap();
        times.push(t.elapsed().as_secs_f64() * 1e3);
        let truth = off.inverse();
        let err = r.transform * truth.inverse();
        let (et, er) = (
            err.translation.vector.norm(),
            err.rotation.angle().to_degrees(),
        );
        let good = r.status == RegistrationStatus::Success && et <= 0.03 && er <= 1.0;
        if good {
            ok += 1;
        }
        errs.push(et);
        eprintln!(
            "trial {trial}: src {} tgt {} status {:?} err {:.3} m {:.2} deg rmse {:.4} kp {:?} segs {}/{} {:?}",
            source.len(),
            target.points.len(),
            r.status,
            et,
            er,
            r.rmse,
            r.counts,
            r.source_segments.segments.len(),
            r.target_segments.segments.len(),
            r.timings
        );
    }
    println!(
        "{{\"stage\":\"register\",\"trials\":20,\"success\":{ok},\"median_ms\":{:.1}}}",
        median(&mut times)
    );
}

fn eval_reconstruct() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let stone = Stone::random(&mut rng, 0.52); // ~1 m across
    let mut pts = Vec::new();
    // spin scan: stone rotates about z in front of a LiDAR 3 m away; 72 views
    let scan_scene = Scene {
        terrain: Terrain {
            waves: vec![],
            slope: (0.0, 0.0),
        },
        stones: vec![],
    };
    let _ = scan_scene;
    let mut nrm = Vec::new();
    for v in 0..72 {
        let a = v as f64 * 5f64.to_radians();
        let o = Point3::new(3.0 * a.cos(), 3.0 * a.sin(), 0.4 * (v as f64 * 0.7).sin());
        for i in 0..60 {
            for j in 0..60 {
                let tgt = Point3::new(0.0, 0.0, 0.0)
                    + Vector3::new(
                        (i as f64 - 30.0) * 0.025,
                        (j as f64 - 30.0) * 0.025,
                        (j as f64 - 30.0) * 0.025,
                    );
                let dir = (Point3::new(tgt.x * a.sin(), -tgt.x * a.cos(), tgt.z) - o).normalize();
                if let Some(t) = stone.raycast(&o, &dir, 10.0) {
                    pts.push(
                        o + dir * (t + 0.003 * (((i * 31 + j * 17 + v) % 7) as f64 - 3.0) / 3.0),
                    );
                    nrm.push(o);
                }
            }
        }
    }
    let (pts, _) = pcseg::filters::voxel_grid(&pts, 0.01, 1).unwrap();
    let t = Instant::now();
    let n =
        pcseg::normals::estimate_normals(&pts, &pcseg::normals::NormalParams::default()).unwrap();
    let rec =
        pcseg::recon::reconstruct(&pts, &n.normals, &pcseg::recon::ReconParams::default()).unwrap();
    let ms = t.elapsed().as_secs_f64() * 1e3;
    let mp = pcseg::recon::mass_properties(&rec.mesh, 2700.0).unwrap();
    let (tv, tt) = stone.mesh(200, 400);
    let truth = pcseg::Mesh {
        vertices: tv,
        triangles: tt,
    };
    let tmp = pcseg::recon::mass_properties(&truth, 2700.0).unwrap();
    let h = hausdorff(&rec.mesh.vertices, &truth.vertices);
    println!(
        "{{\"stage\":\"reconstruct\",\"points\":{},\"watertight\":{},\"volume_m3\":{:.4},\"true_volume_m3\":{:.4},\"volume_err\":{:.4},\"hausdorff_m\":{:.4},\"com_err_m\":{:.4},\"ms\":{:.0}}}",
        pts.len(),
        rec.watertight,
        mp.volume,
        tmp.volume,
        (mp.volume - tmp.volume).abs() / tmp.volume,
        h,
        (mp.com - tmp.com).norm(),
        ms
    );
}

/// Symmetric Hausdorff distance between two dense vertex sets.
fn hausdorff(a: &[Point3<f64>], b: &[Point3<f64>]) -> f64 {
    let one = |x: &[Point3<f64>], y: &[Point3<f64>]| {
        let t = pcseg::KdTree::new(y);
        x.iter()
            .map(|p| t.nearest(p).map_or(f64::INFINITY, |e| e.1.sqrt()))
            .fold(0.0, f64::max)
    };
    one(a, b).max(one(b, a))
}

fn main() {
    let what = std::env::args().nth(1).unwrap_or_else(|| "all".into());
    if what == "segment" || what == "all" {
        eval_segment();
    }
    if what == "reconstruct" || what == "all" {
        eval_reconstruct();
    }
    if what == "register" || what == "all" {
        eval_register();
    }
}
