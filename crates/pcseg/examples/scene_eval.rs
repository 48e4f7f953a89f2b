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

/// Registration parameters; `PCSEG_SHOT_R`, `PCSEG_ISS_R`, `PCSEG_NMS_R` override the
/// SHOT radius and the ISS salient / non-maximum radii (for parameter studies).
fn reg_params() -> RegistrationParams {
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
    let mut p = RegistrationParams::default();
    if let Some(v) = env("PCSEG_SHOT_R") {
        p.shot_radius = v;
    }
    if let Some(v) = env("PCSEG_ISS_R") {
        p.iss.salient_radius = v;
    }
    if let Some(v) = env("PCSEG_NMS_R") {
        p.iss.non_max_radius = v;
    }
    if let Some(v) = env("PCSEG_GC") {
        p.gc.consensus_size = v;
    }
    if let Some(v) = env("PCSEG_NK") {
        p.normal_k = v as usize;
    }
    if let Some(v) = env("PCSEG_DD") {
        p.max_descriptor_distance2 = v as f32;
    }
    if let Some(v) = env("PCSEG_REFINE") {
        p.max_refinements = v as usize;
    }
    p
}

fn eval_register(n_trials: u64) {
    let mut ok = 0;
    let mut times = Vec::new();
    let mut errs = Vec::new();
    let (mut sum_inl, mut sum_corr) = (0usize, 0usize);
    let icp = TestIcp::default();
    for trial in 0..n_trials {
        let scene = if std::env::var("PCSEG_SCENE").as_deref() == Ok("star") {
            Scene::random(100 + trial, 7)
        } else {
            Scene::random_boulders(100 + trial, 7)
        };
        let target = voxelize(
            &lidar_scan(&scene, trial, 20, 0.2f64.to_radians(), 0.01),
            0.03,
        );
        let drone = drone_scan(&scene, trial, 10.0, 290, 0.005);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(trial);
        let off = random_offset(&mut rng, 5.0, std::f64::consts::PI);
        let source: Vec<Point3<f64>> = drone.points.iter().map(|p| off * p).collect();
        let t = Instant::now();
        let r = register(&source, &target.points, &reg_params(), &icp).unwrap();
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
        // diagnostics against the ground truth
        let inl = r
            .correspondences
            .iter()
            .filter(|c| {
                (truth * r.source_keypoints[c.source] - r.target_keypoints[c.target]).norm() < 0.1
            })
            .count();
        sum_inl += inl;
        sum_corr += r.correspondences.len();
        let best_h = r
            .hypotheses
            .iter()
            .map(|h| {
                let e = h.transform * truth.inverse();
                (e.translation.vector.norm(), e.rotation.angle().to_degrees())
            })
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let sm: Vec<Point3<f64>> = r
            .source_segments
            .segments
            .iter()
            .flat_map(|s| s.indices.iter().map(|&i| r.source_points[i]))
            .collect();
        let (trmse, tov) = pcseg::registration::rmse_overlap(&sm, &target.points, &truth, 0.1);
        eprintln!(
            "trial {trial}: {:?} err {:.3} m {:.2} deg rmse {:.4} ov {:.2} conv {} ref {} | kp {:?} true-inl {inl} hyps {} best {:?} matched {} | truth rmse {:.4} ov {:.2} | segs {}/{} | ms seg {:.0} kp {:.0} match {:.0} ver {:.0} icp {:.0}",
            r.status,
            et,
            er,
            r.rmse,
            r.overlap,
            r.icp_converged,
            r.refinements,
            r.counts,
            r.hypotheses.len(),
            best_h,
            r.matched_segments.len(),
            trmse,
            tov,
            r.source_segments.segments.len(),
            r.target_segments.segments.len(),
            r.timings.segmentation,
            r.timings.keypoints,
            r.timings.matching,
            r.timings.verification,
            r.timings.refinement,
        );
    }
    println!(
        "{{\"stage\":\"register\",\"trials\":{n_trials},\"success\":{ok},\"true_inlier_correspondences\":{sum_inl},\"correspondences\":{sum_corr},\"median_ms\":{:.1}}}",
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
    let normals_ms = t.elapsed().as_secs_f64() * 1e3;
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
        "{{\"stage\":\"reconstruct\",\"points\":{},\"watertight\":{},\"volume_m3\":{:.4},\"true_volume_m3\":{:.4},\"volume_err\":{:.4},\"hausdorff_m\":{:.4},\"com_err_m\":{:.4},\"normals_ms\":{:.0},\"ms\":{:.0}}}",
        pts.len(),
        rec.watertight,
        mp.volume,
        tmp.volume,
        (mp.volume - tmp.volume).abs() / tmp.volume,
        h,
        (mp.com - tmp.com).norm(),
        normals_ms,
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

/// Detection parameters with `PCSEG_DET_*` overrides (parameter studies).
fn det_params() -> pcseg::detection::DetectionParams {
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
    let mut p = pcseg::detection::DetectionParams::default();
    if let Some(v) = env("PCSEG_DET_KP") {
        p.uniform_keypoints = (v > 0.0).then_some(v);
    }
    if let Some(v) = env("PCSEG_DET_DD") {
        p.max_descriptor_distance2 = v as f32;
    }
    if let Some(v) = env("PCSEG_DET_R") {
        p.descriptor_radius = v;
    }
    if let Some(v) = env("PCSEG_DET_GC") {
        p.gc.consensus_size = v;
    }
    if let Some(v) = env("PCSEG_DET_SUPPORT") {
        p.min_support = v;
    }
    if let Some(v) = env("PCSEG_DET_VIOL") {
        p.max_violation = v;
    }
    if let Some(v) = env("PCSEG_DET_CELL") {
        p.visibility_cell = v;
    }
    if let Some(v) = env("PCSEG_DET_TOL") {
        p.visibility_tolerance = v;
    }
    if let Some(v) = env("PCSEG_DET_B") {
        p.gc.max_transforms = v as usize;
    }
    if let Some(v) = env("PCSEG_DET_FIT") {
        p.min_fit_ratio = v;
    }
    if let Some(v) = env("PCSEG_DET_UNOCC") {
        p.min_unoccluded = v;
    }
    if let Some(v) = env("PCSEG_DET_VIEWS") {
        p.model_views = v as usize;
    }
    if let Some(v) = env("PCSEG_DET_FINE") {
        p.fine_icp = v > 0.0;
    }
    if let Some(v) = env("PCSEG_DET_ROUNDS") {
        p.icp_rounds = v as usize;
    }
    p
}

/// What [`detect_trial`] returns: (report, true model pose if present, model id,
/// ms of `detect_report`, scene points, model points).
type Trial = (
    pcseg::detection::DetectionReport,
    Option<nalgebra::Isometry3<f64>>,
    String,
    f64,
    Vec<Point3<f64>>,
    Vec<Point3<f64>>,
);

/// One detection trial: a fixture limestone (the model) among 5 other limestones
/// on a table, seen by a depth camera; without the model when `with_model` is false.
/// Returns (report, true model pose if present, model id, ms of `detect_report`).
fn detect_trial(
    shapes: &[std::sync::Arc<MeshShape>],
    seed: u64,
    with_model: bool,
    p: &pcseg::detection::DetectionParams,
) -> Trial {
    use pcseg::detection::{ModelFeatures, detect_report};
    use rand::Rng;
    use rayon::prelude::*;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mi = rng.random_range(0..shapes.len());
    let mut pick: Vec<usize> = (0..shapes.len()).filter(|&k| k != mi).collect();
    for k in (1..pick.len()).rev() {
        pick.swap(k, rng.random_range(0..=k));
    }
    pick.truncate(5);
    if with_model {
        pick.insert(0, mi);
    }
    let mut stones: Vec<Stone> = Vec::new();
    for &k in &pick {
        for _ in 0..1000 {
            let mut s = Stone::from_shape(shapes[k].clone());
            let (x, y) = (rng.random_range(-0.16..0.16), rng.random_range(-0.12..0.12));
            let r = s.bound_radius();
            if stones.iter().any(|o| {
                (o.pose.translation.vector.xy() - nalgebra::Vector2::new(x, y)).norm()
                    < r + o.bound_radius()
            }) {
                continue;
            }
            let rot = nalgebra::UnitQuaternion::from_euler_angles(
                rng.random_range(-0.4..0.4),
                rng.random_range(-0.4..0.4),
                rng.random_range(0.0..2.0 * std::f64::consts::PI),
            );
            s.pose = nalgebra::Isometry3::from_parts(nalgebra::Translation3::new(x, y, 0.0), rot);
            s.pose.translation.vector.z = -s.min_z();
            stones.push(s);
            break;
        }
    }
    // depth camera 0.6 m from the table centre, 45° down, 480x360 px, 58°x45° fov,
    // range noise σ = 1 mm (sum of 4 uniforms), rows rendered in parallel
    let cam = Point3::new(0.0, -0.42, 0.42);
    let fwd = (Point3::origin() - cam).normalize();
    let right = fwd.cross(&Vector3::z()).normalize();
    let up = right.cross(&fwd);
    let (w, h) = (480usize, 360usize);
    let (fx, fy) = ((29f64).to_radians().tan(), (22.5f64).to_radians().tan());
    let scene_pts: Vec<Point3<f64>> = (0..h)
        .into_par_iter()
        .flat_map_iter(|v| {
            let mut rr = rand_chacha::ChaCha8Rng::seed_from_u64(seed * 1000 + v as u64);
            let mut row = Vec::new();
            for u in 0..w {
                let a = (2.0 * (u as f64 + 0.5) / w as f64 - 1.0) * fx;
                let b = (1.0 - 2.0 * (v as f64 + 0.5) / h as f64) * fy;
                let d = (fwd + right * a + up * b).normalize();
                let mut best = if d.z < 0.0 {
                    -cam.z / d.z
                } else {
                    f64::INFINITY
                };
                for s in &stones {
                    if let Some(t) = s.raycast(&cam, &d, best) {
                        best = best.min(t);
                    }
                }
                if best.is_finite() && best < 2.0 {
                    let noise: f64 =
                        (0..4).map(|_| rr.random_range(-1.0..1.0)).sum::<f64>() * 0.001 * 0.866;
                    row.push(cam + d * (best + noise));
                }
            }
            row
        })
        .collect();
    // the table plane is removed first (RANSAC, 4 mm), as a user of `detect` would
    let fit = pcseg::ransac::ransac_plane(
        &scene_pts,
        &pcseg::ransac::RansacParams {
            distance: 0.004,
            iterations: 100,
            score_samples: 4000,
            axis: Some((Vector3::z(), 0.3)),
            seed,
        },
    )
    .unwrap()
    .unwrap();
    let mut is_table = vec![false; scene_pts.len()];
    for &i in &fit.inliers {
        is_table[i] = true;
    }
    let objects: Vec<Point3<f64>> = scene_pts
        .iter()
        .zip(&is_table)
        .filter(|e| !e.1)
        .map(|e| *e.0)
        .collect();
    let (objects, _) = pcseg::filters::voxel_grid(&objects, 0.002, 1).unwrap();
    // model cloud: dense surface samples of the known mesh, object frame
    let model_pts = shapes[mi].sample_surface(20_000, &mut rng);
    let (model_pts, _) = pcseg::filters::voxel_grid(&model_pts, 0.002, 1).unwrap();
    let mf = ModelFeatures::new(&model_pts, p).unwrap();
    let icp = TestIcp {
        iterations: 40,
        max_distance: 0.02,
        min_distance: 0.003,
    };
    let t = Instant::now();
    let rep = detect_report(&mf, &objects, &cam, p, &icp).unwrap();
    let ms = t.elapsed().as_secs_f64() * 1e3;
    (
        rep,
        with_model.then(|| stones[0].pose),
        shapes[mi].id.clone(),
        ms,
        objects,
        mf.points.clone(),
    )
}

fn pose_err(a: &nalgebra::Isometry3<f64>, b: &nalgebra::Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        (a.rotation * b.rotation.inverse()).angle().to_degrees(),
    )
}

/// Training scenes (seeds 900.., disjoint from the evaluation's 500..): prints one
/// line per refined hypothesis with its scores and whether it is the true pose, so
/// that acceptance thresholds can be chosen without looking at the evaluation.
fn train_detect(n_trials: u64) {
    let shapes = load_fixture_stones("limestones", 0.0, 1.0);
    if shapes.len() < 6 {
        println!("{{\"stage\":\"detect-train\",\"error\":\"fixtures/stones/limestones missing\"}}");
        return;
    }
    let p = det_params();
    for trial in 0..n_trials {
        let with_model = trial % 5 != 4;
        let (rep, truth, id, ms, scene, model) = detect_trial(&shapes, 900 + trial, with_model, &p);
        // diagnostic: where does the refinement converge when started at the truth?
        if let (Some(t), Ok(_)) = (truth, std::env::var("PCSEG_DET_TRUTHICP")) {
            let icp = TestIcp {
                iterations: 40,
                max_distance: 0.02,
                min_distance: 0.003,
            };
            let cam = Point3::new(0.0, -0.42, 0.42);
            let front = if std::env::var("PCSEG_DET_TRUTHICP").as_deref() == Ok("s") {
                pcseg::detection::supported_front(&model, &t, &scene, &cam, 0.004, 0.0025)
            } else {
                pcseg::detection::visibility_check(&model, &t, &scene, &cam, 0.004, 0.0025).1
            };
            let src: Vec<Point3<f64>> = front.iter().map(|&i| model[i]).collect();
            let c = t * pcseg::types::centroid(&model);
            let local: Vec<Point3<f64>> = scene
                .iter()
                .filter(|q| (*q - c).norm() < 0.1)
                .copied()
                .collect();
            use pcseg::registration::Align;
            let r = icp.align(&src, &local, &t);
            let (et, er) = pose_err(&r.transform, &t);
            // predicted noise floor of the rotation: point-to-plane information
            // matrix of the aligned points with σ = 1 mm
            let nrm = pcseg::normals::estimate_normals(
                &model,
                &pcseg::normals::NormalParams {
                    neighbourhood: pcseg::normals::Neighbourhood::Knn(10),
                    orientation: pcseg::normals::Orientation::Outward,
                },
            )
            .unwrap()
            .normals;
            let mut h = nalgebra::Matrix6::<f64>::zeros();
            for &i in &front {
                let q = t * model[i] - c;
                let n = t * nrm[i];
                let cr = q.cross(&n);
                let j = nalgebra::Vector6::new(cr.x, cr.y, cr.z, n.x, n.y, n.z);
                h += j * j.transpose();
            }
            let cov = h.try_inverse().unwrap_or_else(nalgebra::Matrix6::zeros) * 1e-6;
            let rot = cov
                .fixed_view::<3, 3>(0, 0)
                .symmetric_eigenvalues()
                .max()
                .sqrt();
            eprintln!(
                "truth-icp trial {trial}: {} front pts -> {:.2} mm {er:.2} deg conv {}; predicted rotation sd {:.2} deg",
                src.len(),
                et * 1e3,
                r.converged,
                rot.to_degrees()
            );
        }
        // correspondences consistent with the true pose (model keypoint within 5 mm)
        let true_corr = truth.map_or(0, |t| {
            rep.correspondences
                .iter()
                .filter(|c| {
                    (t * rep.model_keypoints[c.source] - rep.scene_keypoints[c.target]).norm()
                        < 0.005
                })
                .count()
        });
        eprintln!(
            "train trial {trial}: model {id} {ms:.0} ms {:.0?}, kp {} {}, corr {} (true {true_corr}), hyps {}, correct {}",
            rep.timings,
            rep.model_keypoints.len(),
            rep.scene_keypoints.len(),
            rep.correspondences.len(),
            rep.hypotheses.len(),
            truth.map_or(0, |t| rep
                .refined
                .iter()
                .filter(|d| {
                    let (et, er) = pose_err(&d.transform, &t);
                    et <= 0.005 && er <= 1.0
                })
                .count())
        );
        for (d, hy) in rep.refined.iter().zip(&rep.hypotheses) {
            let (et, er) = truth.map_or((f64::NAN, f64::NAN), |t| pose_err(&d.transform, &t));
            let (ct, cr) = truth.map_or((f64::NAN, f64::NAN), |t| pose_err(&hy.transform, &t));
            let correct = et <= 0.005 && er <= 1.0;
            println!(
                "{{\"trial\":{trial},\"model_present\":{with_model},\"correct\":{correct},\"err_mm\":{:.2},\"err_deg\":{er:.2},\"coarse_mm\":{:.1},\"coarse_deg\":{cr:.1},\"votes\":{},\"rmse_mm\":{:.3},\"fit\":{:.3},\"inlier_ratio\":{:.3},\"support\":{:.3},\"violation\":{:.3},\"unoccluded\":{:.3},\"cells\":{}}}",
                et * 1e3,
                ct * 1e3,
                hy.group.len(),
                d.rmse * 1e3,
                d.fit_ratio,
                d.inlier_ratio,
                d.visibility.support,
                d.visibility.violation,
                d.visibility.unoccluded,
                d.visibility.cells
            );
        }
    }
}

/// Known limestones (fixtures/stones/limestones) in clutter on a table, seen by a
/// depth camera; the model is one of them (or absent, to count false detections).
/// Evaluation seeds 500.. (thresholds were chosen on `detect-train`, seeds 900..).
fn eval_detect(n_trials: u64) {
    let shapes = load_fixture_stones("limestones", 0.0, 1.0);
    if shapes.len() < 6 {
        println!("{{\"stage\":\"detect\",\"error\":\"fixtures/stones/limestones missing\"}}");
        return;
    }
    let p = det_params();
    let (mut ok, mut present, mut false_pos, mut absent, mut wrong) = (0, 0, 0, 0, 0);
    let mut times = Vec::new();
    let mut errs_mm = Vec::new();
    for trial in 0..n_trials {
        // every 5th trial the model is absent
        let with_model = trial % 5 != 4;
        let (rep, truth, id, ms, _, _) = detect_trial(&shapes, 500 + trial, with_model, &p);
        times.push(ms);
        let d = rep.best.clone();
        let hyp: Vec<String> = rep
            .refined
            .iter()
            .map(|r| {
                let e = truth.map_or(f64::NAN, |t| pose_err(&r.transform, &t).0 * 1e3);
                format!(
                    "{e:.1}mm f{:.2} i{:.2} s{:.2} v{:.2} u{:.2}{}",
                    r.fit_ratio,
                    r.inlier_ratio,
                    r.visibility.support,
                    r.visibility.violation,
                    r.visibility.unoccluded,
                    if r.accepted { " A" } else { "" }
                )
            })
            .collect();
        eprintln!(
            "  trial {trial}: kp model {} scene {}, corr {}, {ms:.0} ms, hyps {hyp:?}",
            rep.model_keypoints.len(),
            rep.scene_keypoints.len(),
            rep.correspondences.len(),
        );
        match (truth, d) {
            (Some(truth), Some(d)) => {
                present += 1;
                let (et, er) = pose_err(&d.transform, &truth);
                let good = et <= 0.005 && er <= 1.0;
                ok += usize::from(good);
                wrong += usize::from(!good);
                errs_mm.push(et * 1e3);
                eprintln!(
                    "detect trial {trial}: model {id} err {:.2} mm {er:.2} deg inliers {:.2} support {:.2} {}",
                    et * 1e3,
                    d.inlier_ratio,
                    d.visibility.support,
                    if good { "ok" } else { "WRONG" }
                );
            }
            (Some(_), None) => {
                present += 1;
                eprintln!("detect trial {trial}: model {id} not detected");
            }
            (None, d) => {
                absent += 1;
                if let Some(d) = d {
                    false_pos += 1;
                    eprintln!(
                        "detect trial {trial}: model absent but detected (support {:.2})",
                        d.visibility.support
                    );
                }
            }
        }
    }
    println!(
        "{{\"stage\":\"detect\",\"trials_with_model\":{present},\"within_5mm_1deg\":{ok},\"wrong_pose_accepted\":{wrong},\"trials_without_model\":{absent},\"false_detections\":{false_pos},\"median_err_mm\":{:.2},\"median_ms\":{:.1}}}",
        if errs_mm.is_empty() {
            f64::NAN
        } else {
            median(&mut errs_mm)
        },
        median(&mut times)
    );
}

fn main() {
    let what = std::env::args().nth(1).unwrap_or_else(|| "all".into());
    if what == "segment" || what == "all" {
        eval_segment();
    }
    if what == "reconstruct" || what == "all" {
        eval_reconstruct();
    }
    if what == "detect" || what == "all" {
        let n = std::env::args()
            .nth(2)
            .and_then(|a| a.parse().ok())
            .unwrap_or(25);
        eval_detect(n);
    }
    if what == "detect-train" {
        let n = std::env::args()
            .nth(2)
            .and_then(|a| a.parse().ok())
            .unwrap_or(20);
        train_detect(n);
    }
    if what == "register" || what == "all" {
        let n = std::env::args()
            .nth(2)
            .and_then(|a| a.parse().ok())
            .unwrap_or(20);
        eval_register(n);
    }
}
