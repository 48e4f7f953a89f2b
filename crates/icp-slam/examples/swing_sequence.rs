//! Simulated excavator: two orthogonal VLP-16s on a cabin that swings back and forth for
//! 60 s while the base stays put, then the base drives 20 m. Runs the mapper and prints
//! one JSON object with accuracy and timing.
//!
//! `cargo run --release -p icp-slam --features sim --example swing_sequence [-- --scans N]
//! [--export DIR] [--cache DIR] [--last-m] [--no-refresh] [--default-sigmas] [--icp-info-scale S] [--normal-k K]
//! [--diag] [--verbose]`

use std::io::Write;
use std::time::Instant;

use icp_slam::sim::LidarModel;
use icp_slam::{
    Mapper, MapperConfig, Scan, StampedPose, assemble_pair, ate_rmse, interpolate, rpe_trans_pct,
    write_tum,
};
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

mod common;
use common::quarry::{build_scene, t_base_h, truth_base};

fn write_ply(path: &std::path::Path, pts: &[Point3<f64>]) -> std::io::Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    write!(
        f,
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
        pts.len()
    )?;
    for p in pts {
        for c in [p.x, p.y, p.z] {
            f.write_all(&(c as f32).to_le_bytes())?;
        }
    }
    Ok(())
}

/// `--pairdiag`: truth pose, assembled pair and horizontal scan of the reference node.
type DiagRef = (Isometry3<f64>, Vec<Point3<f64>>, Vec<Point3<f64>>);

/// `--diag`: a node's estimate-assembled pair, truth-assembled pair and true pose.
type DiagPair = (Vec<Point3<f64>>, Vec<Point3<f64>>, Isometry3<f64>);

/// `--cache DIR`: simulated scans are read from / written to DIR (raw little-endian f64
/// x, y, z triples), so repeated runs skip the raycasting.
fn cached_scan(
    dir: Option<&std::path::Path>,
    name: &str,
    simulate: impl FnOnce() -> Vec<Point3<f64>>,
) -> Vec<Point3<f64>> {
    let Some(dir) = dir else {
        return simulate();
    };
    let path = dir.join(name);
    if let Ok(bytes) = std::fs::read(&path) {
        return bytes
            .chunks_exact(24)
            .map(|c| {
                let f = |i: usize| {
                    let mut b = [0u8; 8];
                    b.copy_from_slice(&c[i * 8..i * 8 + 8]);
                    f64::from_le_bytes(b)
                };
                Point3::new(f(0), f(1), f(2))
            })
            .collect();
    }
    let pts = simulate();
    let mut bytes = Vec::with_capacity(pts.len() * 24);
    for p in &pts {
        for c in [p.x, p.y, p.z] {
            bytes.extend_from_slice(&c.to_le_bytes());
        }
    }
    std::fs::write(&path, bytes).unwrap_or_else(|e| panic!("write {}: {e}", path.display()));
    pts
}

/// Mapper event counts over the run.
#[derive(Default)]
struct Counts {
    accepted: usize,
    matched: usize,
    rebuilds: usize,
    reassemblies: usize,
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let export = args
        .iter()
        .position(|a| a == "--export")
        .and_then(|i| args.get(i + 1))
        .map(std::path::PathBuf::from);
    if let Some(d) = &export {
        std::fs::create_dir_all(d).unwrap_or_else(|e| panic!("create {}: {e}", d.display()));
    }
    let cache = args
        .iter()
        .position(|a| a == "--cache")
        .and_then(|i| args.get(i + 1))
        .map(std::path::PathBuf::from);
    if let Some(d) = &cache {
        std::fs::create_dir_all(d).unwrap_or_else(|e| panic!("create {}: {e}", d.display()));
    }
    let verbose = args.iter().any(|a| a == "--verbose");
    let perfect = args.iter().any(|a| a == "--perfect-odom");
    let drift = if perfect { 0.0 } else { 1.0 };
    let scene = build_scene(7);
    let lidar = LidarModel::vlp16();
    // vertical LiDAR: 0.4 m to the side, spinning about the horizontal x axis
    let t_h_v = Isometry3::new(
        Vector3::new(0.0, 0.4, 0.1),
        Vector3::x() * std::f64::consts::FRAC_PI_2,
    );
    // state estimate: truth with a slowly growing drift (0.5 % of distance, 0.001 rad/s yaw bias)
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let dt_est = 0.01;
    let mut est: Vec<StampedPose> = Vec::new();
    let (mut est_base, mut prev_truth) = (truth_base(0.0).0, truth_base(0.0).0);
    for k in 0..=8200 {
        let t = k as f64 * dt_est;
        let (b, yaw) = truth_base(t);
        let d = prev_truth.inverse() * b;
        let noisy = Isometry3::new(
            d.translation.vector * (1.0 + 0.005 * drift)
                + Vector3::new(drift * rng.random_range(-1e-4..1e-4), 0.0, 0.0),
            Vector3::z() * 0.001 * dt_est * drift,
        );
        est_base *= noisy * Isometry3::from_parts(nalgebra::Translation3::identity(), d.rotation);
        prev_truth = b;
        est.push((t, est_base * t_base_h(yaw)));
    }
    let mut cfg = MapperConfig::default();
    if args.iter().any(|a| a == "--p2p") {
        cfg.icp.method = icp_slam::IcpMethod::PointToPoint;
    }
    // keyframe submaps are the default; `--last-m` selects §4.3.2's last m pairs
    // (`--keyframes` is accepted for older command lines)
    if args.iter().any(|a| a == "--last-m") {
        cfg.submap_from_keyframes = false;
    }
    // `--no-refresh`: never re-assemble a reused submap (sessions <= 5: stale keyframe poses)
    if args.iter().any(|a| a == "--no-refresh") {
        cfg.submap_refresh_translation = f64::INFINITY;
        cfg.submap_refresh_rotation = f64::INFINITY;
    }
    // the simulated state estimate drifts by 0.5 % of distance and 1 mrad/s of yaw, i.e.
    // ≈ 0.2 mm and 0.1 mrad per 0.1 s node: tell the mapper (conservatively, ~5× that)
    // unless `--default-sigmas` asks for MapperConfig's generic 1 cm / 5 mrad
    if !args.iter().any(|a| a == "--default-sigmas") {
        cfg.odom_sigma_translation = 0.002;
        cfg.odom_sigma_rotation = 0.0005;
    }
    if let Some(v) = args
        .iter()
        .position(|a| a == "--icp-info-scale")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
    {
        cfg.icp_information_scale = v;
    }
    if let Some(k) = args
        .iter()
        .position(|a| a == "--normal-k")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
    {
        cfg.normal_k = k;
    }
    if perfect {
        cfg.odom_sigma_translation = 1e-6;
        cfg.odom_sigma_rotation = 1e-6;
    }
    let mut mapper = Mapper::new(cfg).unwrap();
    let mut counts = Counts::default();
    // whole `Mapper::process` wall time of every scan that became a node
    let mut proc_all: Vec<f64> = Vec::new();
    let mut swing_map_rmse: Option<f64> = None;
    let map_rmse_of = |map: &[Point3<f64>]| {
        (map.iter().map(|p| scene.distance(p).powi(2)).sum::<f64>() / map.len().max(1) as f64)
            .sqrt()
    };
    let (mut reg_s, mut opt_s, mut npts) = (Vec::new(), Vec::new(), Vec::new());
    // per processed scan: submap build alone, and submap build + registration
    let (mut sub_s, mut total_s) = (Vec::new(), Vec::new());
    let (mut truth_nodes, mut est_nodes): (Vec<StampedPose>, Vec<StampedPose>) =
        (Vec::new(), Vec::new());
    let t_start = Instant::now();
    let mut diag_ref: Option<DiagRef> = None;
    // `--diag`: per node, the pair (estimate-assembled), the truth-assembled pair, truth pose
    let diag = args.iter().any(|a| a == "--diag");
    let mut diag_pairs: Vec<DiagPair> = Vec::new();
    let n_scans: u64 = args
        .iter()
        .position(|a| a == "--scans")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(800)
        .min(800);
    for k in 0..n_scans {
        let th = 0.1 * k as f64 + 0.05;
        let tv = th - 0.03;
        let (bh, yh) = truth_base(th);
        let (bv, yv) = truth_base(tv);
        let h_pose = bh * t_base_h(yh);
        let v_pose = bv * t_base_h(yv) * t_h_v;
        let h = Scan {
            stamp: th,
            points: cached_scan(cache.as_deref(), &format!("h{k:04}.bin"), || {
                lidar.scan(&scene, &h_pose, 2 * k).unwrap()
            }),
        };
        let v = Scan {
            stamp: tv,
            points: cached_scan(cache.as_deref(), &format!("v{k:04}.bin"), || {
                lidar.scan(&scene, &v_pose, 2 * k + 1).unwrap()
            }),
        };
        let raw = h.points.len() + v.points.len();
        // self-filter port: drop returns within 1.5 m of the horizontal LiDAR (cabin roof)
        let filt = |_: icp_slam::Lidar, p: &Point3<f64>| p.coords.norm() > 1.5;
        let pair = assemble_pair(&v, &h, &t_h_v, |t| interpolate(&est, t), &filt).unwrap();
        // the same pair assembled with the true LiDAR poses (diagnostics)
        let truth_pair = || {
            assemble_pair(
                &v,
                &h,
                &t_h_v,
                |t| {
                    let (b, y) = truth_base(t);
                    Some(b * t_base_h(y))
                },
                &filt,
            )
            .unwrap()
        };
        if let Some(d) = &export {
            write_ply(&d.join(format!("scan_{k:04}.ply")), &pair.points).unwrap();
        }
        let odom = interpolate(&est, th).unwrap();
        if diag && mapper.graph().nodes().len() >= 11 {
            // rebuild the mapper's submap (last 10 nodes) from graph / odometry / truth poses
            let nn = mapper.graph().nodes().len();
            let tpair = truth_pair();
            let g = mapper.graph().nodes();
            let odom_at = |i: usize| interpolate(&est, mapper.stamps()[i]).unwrap();
            let cfg = mapper.config();
            let mut line = format!("DIAG node {nn}");
            // graph vs odometry vs truth: relative yaw of each submap node to the newest
            let mut rel = String::new();
            for i in nn - 10..nn - 1 {
                let gr = (g[nn - 1].inverse() * g[i]).rotation.scaled_axis().z;
                let orl = (odom_at(nn - 1).inverse() * odom_at(i))
                    .rotation
                    .scaled_axis()
                    .z;
                let trl = (diag_pairs[nn - 1].2.inverse() * diag_pairs[i].2)
                    .rotation
                    .scaled_axis()
                    .z;
                let d = (odom_at(nn - 1).inverse() * odom_at(i)).inverse()
                    * (g[nn - 1].inverse() * g[i]);
                rel += &format!(
                    " {:+.1}/{:+.1}[{:.1}mm {:.1?}mr]",
                    (gr - trl) * 1e3,
                    (orl - trl) * 1e3,
                    d.translation.vector.norm() * 1e3,
                    (d.rotation.scaled_axis() * 1e3).as_slice()
                );
            }
            eprintln!(
                "DIAGCOST before {:.6} edges {}",
                mapper.graph().cost(),
                mapper.graph().edges().len()
            );
            eprintln!("DIAGREL node {nn} graph/odom yaw err mrad:{rel}");
            for (name, use_truth_pairs, src_pts) in [
                ("graph", 0u8, &pair.points),
                ("odom", 1, &pair.points),
                ("truth", 2, &pair.points),
                ("truth+tpairs", 3, &tpair.points),
            ] {
                let pose = |i: usize| match use_truth_pairs {
                    0 => g[i],
                    1 => odom_at(i),
                    _ => diag_pairs[i].2,
                };
                let inv = pose(nn - 1).inverse();
                let mut merged = Vec::new();
                for i in (nn - 10..nn).rev() {
                    let pts = if use_truth_pairs == 3 {
                        &diag_pairs[i].1
                    } else {
                        &diag_pairs[i].0
                    };
                    let t = inv * pose(i);
                    let sub = icp_slam::voxel_subsample(pts, cfg.submap_voxel).unwrap();
                    merged.extend(sub.iter().map(|q| t * q));
                }
                let merged = icp_slam::voxel_subsample(&merged, cfg.submap_voxel).unwrap();
                let tgt = icp_slam::Target::new(merged, cfg.normal_k).unwrap();
                let mut src = icp_slam::voxel_subsample(src_pts, cfg.scan_voxel).unwrap();
                if src.len() > cfg.max_source_points {
                    let len = src.len();
                    src = (0..cfg.max_source_points)
                        .map(|i| src[i * len / cfg.max_source_points])
                        .collect();
                }
                let init = match use_truth_pairs {
                    0 => inv * (g[nn - 1] * odom_at(nn - 1).inverse() * odom),
                    1 => odom_at(nn - 1).inverse() * odom,
                    _ => diag_pairs[nn - 1].2.inverse() * h_pose,
                };
                let r = icp_slam::register(&src, &tgt, &init, &cfg.icp).unwrap();
                let tr = diag_pairs[nn - 1].2.inverse() * h_pose;
                let e = tr.inverse() * r.transform;
                line += &format!(
                    " | {name} yaw {:+.5} t {:+.4?}",
                    e.rotation.scaled_axis().z,
                    e.translation.vector.as_slice()
                );
            }
            eprintln!("{line}");
        }
        let t_proc = Instant::now();
        let up = mapper.process(th, &pair.points, &odom).unwrap();
        let proc_ms = t_proc.elapsed().as_secs_f64() * 1e3;
        counts.rebuilds += usize::from(up.submap_rebuilt);
        counts.reassemblies += usize::from(up.submap_reassembled);
        if up.icp.is_some() {
            counts.matched += 1;
            counts.accepted += usize::from(up.icp_accepted);
        }
        if up.node.is_some() {
            proc_all.push(proc_ms);
        }
        // the map at the end of the swing phase (the drive then moves the r_map crop)
        if th < 60.0 && th + 0.1 >= 60.0 {
            swing_map_rmse = Some(map_rmse_of(&mapper.map()));
        }
        if diag && up.node.is_some() {
            let tpair = truth_pair();
            diag_pairs.push((pair.points.clone(), tpair.points, h_pose));
        }
        if up.node.is_some() && up.icp.is_some() {
            reg_s.push(up.register_seconds);
            sub_s.push(up.submap_seconds * 1e3);
            total_s.push((up.submap_seconds + up.register_seconds) * 1e3);
            opt_s.push(up.optimize_seconds * 1e3);
            npts.push(raw as f64);
        }
        if let Some(id) = up.node {
            if args.iter().any(|a| a == "--pairdiag") {
                if id == 29 {
                    diag_ref = Some((h_pose, pair.points.clone(), h.points.clone()));
                }
                if id > 29 && id % 5 == 0 {
                    let (rp, rpts, rh) = diag_ref.as_ref().unwrap();
                    let tr = rp.inverse() * h_pose;
                    for (name, tp, sp) in [("pair", rpts, &pair.points), ("honly", rh, &h.points)] {
                        let tgt =
                            icp_slam::Target::new(icp_slam::voxel_subsample(tp, 0.1).unwrap(), 10)
                                .unwrap();
                        let src = icp_slam::voxel_subsample(sp, 0.15).unwrap();
                        let r = icp_slam::register(&src, &tgt, &tr, &mapper.config().icp).unwrap();
                        let e = icp_slam::se3::pose_error(&tr, &r.transform);
                        eprintln!(
                            "PAIRDIAG {name} node {id} err {:.4} m {:.5} rad inl {:.3} prmse {:.4}",
                            e.0, e.1, r.inlier_ratio, r.plane_rmse
                        );
                    }
                }
            }
            if verbose {
                let tr = up
                    .submap_reference
                    .map(|r| truth_nodes[r].1.inverse() * h_pose);
                let (st, rm, ir, it, err) = match (&up.icp, tr) {
                    (Some(r), Some(tr)) => (
                        format!("{:?}", r.status)
                            .chars()
                            .take(30)
                            .collect::<String>(),
                        r.plane_rmse,
                        r.inlier_ratio,
                        r.iterations,
                        icp_slam::se3::pose_error(&tr, &r.transform),
                    ),
                    _ => ("-".into(), 0.0, 0.0, 0, (0.0, 0.0)),
                };
                if let (Some(r), Some(tr)) = (&up.icp, tr) {
                    let e = tr.inverse() * r.transform;
                    let r0 = up.submap_reference.unwrap_or(0);
                    let o = tr.inverse()
                        * (mapper.graph().nodes()[r0].inverse() * mapper.graph().nodes()[id]);
                    eprintln!(
                        "  icp err t {:.4?} r {:.5?} | used err t {:.4?} r {:.5?} | truth rel t {:.3?} r {:.4?}",
                        e.translation.vector.as_slice(),
                        e.rotation.scaled_axis().as_slice(),
                        o.translation.vector.as_slice(),
                        o.rotation.scaled_axis().as_slice(),
                        tr.translation.vector.as_slice(),
                        tr.rotation.scaled_axis().as_slice()
                    );
                }
                let gt = (mapper.graph().nodes()[id].translation.vector
                    - h_pose.translation.vector)
                    .norm();
                eprintln!(
                    "node {id:4} ref {:4} t {th:6.2} pts {} status {st:14} acc {} rmse {rm:.4} inl {ir:.3} it {it:2} relerr {:.4} m {:.5} rad abs {gt:.4}",
                    up.submap_reference.unwrap_or(0),
                    up.source_points,
                    up.icp_accepted as u8,
                    err.0,
                    err.1
                );
                if let Some(o) = &up.optimize {
                    eprintln!(
                        "  graph it {} cost {:.4e} -> {:.4e}",
                        o.iterations, o.initial_cost, o.final_cost
                    );
                }
            }
            truth_nodes.push((th, h_pose));
            est_nodes.push((th, mapper.graph().nodes()[id]));
        }
    }
    // final (optimised) node poses
    let est_final: Vec<StampedPose> = mapper
        .stamps()
        .iter()
        .copied()
        .zip(mapper.graph().nodes().iter().copied())
        .collect();
    let ate = ate_rmse(&truth_nodes, &est_final).unwrap();
    let rpe = rpe_trans_pct(&truth_nodes, &est_final).unwrap();
    let map = mapper.map();
    let map_rmse = map_rmse_of(&map);
    // per phase: swing (t < 60 s, base still) and drive (t >= 60 s)
    let phase_ate = |drive: bool| {
        let pick = |v: &[StampedPose]| -> Vec<StampedPose> {
            v.iter()
                .copied()
                .filter(|(t, _)| (*t >= 60.0) == drive)
                .collect()
        };
        ate_rmse(&pick(&truth_nodes), &pick(&est_final)).ok()
    };
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let (sub_mean, proc_mean) = (mean(&sub_s), mean(&proc_all));
    let odom_nodes: Vec<StampedPose> = truth_nodes
        .iter()
        .map(|(t, _)| (*t, interpolate(&est, *t).unwrap()))
        .collect();
    let odom_ate = ate_rmse(&truth_nodes, &odom_nodes).unwrap();
    if let Some(d) = &export {
        write_tum(
            std::fs::File::create(d.join("groundtruth.tum")).unwrap(),
            &truth_nodes,
        )
        .unwrap();
        write_tum(
            std::fs::File::create(d.join("estimate.tum")).unwrap(),
            &est_final,
        )
        .unwrap();
        write_ply(&d.join("map.ply"), &map).unwrap();
    }
    let out = serde_json::json!({
        "ate_rmse_m": ate,
        "rpe_trans_pct": rpe,
        "map_rmse_m": map_rmse,
        "registration_hz_median": 1.0 / median(&mut reg_s),
        "submap_ms_median": median(&mut sub_s),
        "submap_plus_registration_ms_median": median(&mut total_s),
        "scan_points_median": median(&mut npts),
        "nodes": mapper.graph().nodes().len(),
        "graph_optimize_ms_median": median(&mut opt_s),
        "odometry_only_ate_m": odom_ate,
        "map_points": map.len(),
        "ate_swing_m": phase_ate(false),
        "ate_drive_m": phase_ate(true),
        "map_rmse_end_of_swing_m": swing_map_rmse,
        "icp_accepted": counts.accepted,
        "icp_matched": counts.matched,
        "submap_rebuilds": counts.rebuilds,
        "submap_reassemblies": counts.reassemblies,
        "submap_ms_mean": sub_mean,
        "process_ms_median": median(&mut proc_all.clone()),
        "process_ms_mean": proc_mean,
        "wall_time_s": t_start.elapsed().as_secs_f64(),
    });
    println!("{out}");
    let _ = est_nodes;
}
