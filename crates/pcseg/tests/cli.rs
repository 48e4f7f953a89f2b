//! The four command-line examples (`segment`, `register`, `reconstruct`, `detect`)
//! run on real PLY files written with pcseg's own writer: each returns the one
//! JSON object its `main` prints, with the fields issue 5 lists, and the numbers
//! in it are checked against the known ground truth.
// `register` and `detect` include tests/common themselves (for the test ICP)
#![allow(clippy::duplicate_mod)]

mod common;

#[allow(dead_code)]
#[path = "../examples/detect.rs"]
mod detect_cmd;
#[allow(dead_code)]
#[path = "../examples/reconstruct.rs"]
mod reconstruct_cmd;
#[allow(dead_code)]
#[path = "../examples/register.rs"]
mod register_cmd;
#[allow(dead_code)]
#[path = "../examples/segment.rs"]
mod segment_cmd;

use common::*;
use nalgebra::{Isometry3, Matrix4, Point3, Translation3, UnitQuaternion, Vector3};
use pcseg::PointCloud;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;
use std::path::PathBuf;

/// A fresh directory under the system temp dir for this test; with
/// `PCSEG_CLI_DIR=DIR` the files go to DIR/NAME and are kept (to run the release
/// examples on them by hand).
fn tmp_dir(name: &str) -> PathBuf {
    let d = match std::env::var("PCSEG_CLI_DIR") {
        Ok(root) => PathBuf::from(root).join(name),
        Err(_) => std::env::temp_dir().join(format!("pcseg_cli_{}_{name}", std::process::id())),
    };
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Removes a test directory unless the files are to be kept.
fn cleanup(dir: &std::path::Path) {
    if std::env::var("PCSEG_CLI_DIR").is_err() {
        std::fs::remove_dir_all(dir).ok();
    }
}

fn write(dir: &std::path::Path, file: &str, points: Vec<Point3<f64>>) -> String {
    let p = dir.join(file);
    pcseg::io::write_cloud(&p, &PointCloud::from_points(points)).unwrap();
    p.to_string_lossy().into_owned()
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("field {key} missing or not a number in {v}"))
}

fn point(v: &Value) -> Point3<f64> {
    let a = v.as_array().unwrap_or_else(|| panic!("not an array: {v}"));
    assert_eq!(a.len(), 3, "{v}");
    Point3::new(
        a[0].as_f64().unwrap(),
        a[1].as_f64().unwrap(),
        a[2].as_f64().unwrap(),
    )
}

/// A 4×4 row-major JSON matrix as an isometry (checks the last row and orthonormality).
fn isometry(v: &Value) -> Isometry3<f64> {
    let rows = v.as_array().unwrap_or_else(|| panic!("not a matrix: {v}"));
    assert_eq!(rows.len(), 4, "{v}");
    let mut m = Matrix4::zeros();
    for (i, r) in rows.iter().enumerate() {
        let r = r.as_array().unwrap();
        assert_eq!(r.len(), 4, "{v}");
        for (j, x) in r.iter().enumerate() {
            m[(i, j)] = x.as_f64().unwrap();
        }
    }
    assert!(
        (m.fixed_view::<1, 4>(3, 0) - Matrix4::identity().fixed_view::<1, 4>(3, 0)).norm() < 1e-12
    );
    let r = m.fixed_view::<3, 3>(0, 0).into_owned();
    assert!((r.transpose() * r - nalgebra::Matrix3::identity()).norm() < 1e-9);
    Isometry3::from_parts(
        Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        UnitQuaternion::from_matrix(&r),
    )
}

fn args(a: &[&str]) -> Vec<String> {
    a.iter().map(|s| s.to_string()).collect()
}

#[test]
fn segment_prints_every_scanned_stone_as_a_segment() {
    let dir = tmp_dir("segment");
    let scene = Scene::random(3, 5);
    let scan = voxelize(&lidar_scan(&scene, 3, 8, 0.4f64.to_radians(), 0.01), 0.03);
    let file = write(&dir, "scene.ply", scan.points.clone());
    let out = segment_cmd::run(&args(&[&file])).unwrap();
    let segs = out["segments"].as_array().expect("segments array");
    assert!(num(&out, "ground_points") > 0.0 && num(&out, "ms") >= 0.0);
    let mut total = 0usize;
    let mut boxes = Vec::new();
    for (k, s) in segs.iter().enumerate() {
        assert_eq!(s["id"].as_u64(), Some(k as u64), "{s}");
        let n = s["points"].as_u64().expect("points");
        assert!(n > 0);
        total += n as usize;
        let (c, lo, hi) = (
            point(&s["centroid"]),
            point(&s["bbox_min"]),
            point(&s["bbox_max"]),
        );
        for i in 0..3 {
            assert!(
                lo[i] <= c[i] && c[i] <= hi[i],
                "centroid outside its box: {s}"
            );
        }
        boxes.push((lo, hi));
    }
    assert!(total + num(&out, "ground_points") as usize <= scan.points.len());
    // every stone with ≥ 100 scanned points: the mean of its points lies in a segment's box
    let mut checked = 0;
    for k in 1..=scene.stones.len() {
        let mine: Vec<Point3<f64>> = (0..scan.points.len())
            .filter(|&i| scan.labels[i] == k)
            .map(|i| scan.points[i])
            .collect();
        if mine.len() < 100 {
            continue;
        }
        checked += 1;
        let c = pcseg::centroid(&mine);
        assert!(
            boxes
                .iter()
                .any(|(lo, hi)| (0..3).all(|i| lo[i] - 0.02 <= c[i] && c[i] <= hi[i] + 0.02)),
            "stone {k} (centroid {c}) is in no segment box"
        );
    }
    assert!(checked >= 3, "only {checked} stones were scanned");
    assert!(segment_cmd::run(&[]).is_err());
    assert!(segment_cmd::run(&args(&["/nonexistent/scene.ply"])).is_err());
    cleanup(&dir);
}

#[test]
fn register_maps_source_into_target_and_refuses_no_overlap() {
    let dir = tmp_dir("register");
    let scene = Scene::random(21, 6);
    let target = voxelize(&lidar_scan(&scene, 21, 6, 0.4f64.to_radians(), 0.01), 0.03);
    // another scan of the same scene (other noise and swing jitter), expressed in a
    // frame offset by t_true: t_true maps source points into the target frame
    let other = voxelize(&lidar_scan(&scene, 22, 6, 0.4f64.to_radians(), 0.01), 0.03);
    let t_true = Isometry3::from_parts(
        Translation3::new(2.0, -1.5, 0.3),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 2.0),
    );
    let src: Vec<Point3<f64>> = other.points.iter().map(|p| t_true.inverse() * p).collect();
    let (s, t) = (
        write(&dir, "source.ply", src.clone()),
        write(&dir, "target.ply", target.points.clone()),
    );
    let out = register_cmd::run(&args(&[&s, &t])).unwrap();
    for key in ["transform", "rmse_m", "inlier_segments", "success", "ms"] {
        assert!(out.get(key).is_some(), "missing {key} in {out}");
    }
    assert_eq!(out["success"], Value::Bool(true), "{out}");
    assert!(num(&out, "rmse_m") <= 0.03, "{out}");
    assert!(out["inlier_segments"].as_u64().unwrap() >= 3, "{out}");
    let t_est = isometry(&out["transform"]);
    let err = t_est * t_true.inverse();
    // the estimated transform maps the source into the target: error at the stones
    let worst = src
        .iter()
        .map(|p| (t_est * p - t_true * p).norm())
        .fold(0.0, f64::max);
    assert!(worst < 0.03, "max point error {worst} m, {err:?}");
    assert!(err.rotation.angle() < 1f64.to_radians(), "{err:?}");

    // two different scenes, 100 m apart: "no registration", no transform
    let far: Vec<Point3<f64>> = voxelize(
        &lidar_scan(&Scene::random(12, 6), 12, 6, 0.4f64.to_radians(), 0.01),
        0.03,
    )
    .points
    .iter()
    .map(|p| p + Vector3::new(100.0, 0.0, 0.0))
    .collect();
    let f = write(&dir, "far.ply", far);
    let out = register_cmd::run(&args(&[&f, &t])).unwrap();
    assert_eq!(out["success"], Value::Bool(false), "{out}");
    assert_eq!(out["transform"], Value::Null, "{out}");
    // missing file and missing argument are errors, not panics
    assert!(register_cmd::run(&args(&[&f])).is_err());
    assert!(register_cmd::run(&args(&[&f, "/nonexistent/x.ply"])).is_err());
    cleanup(&dir);
}

#[test]
fn reconstruct_gives_a_watertight_ellipsoid_of_the_right_volume() {
    let dir = tmp_dir("reconstruct");
    let (a, b, c) = (0.25, 0.18, 0.12);
    // Fibonacci sphere mapped onto the ellipsoid, outward normals ∝ (x/a², y/b², z/c²)
    let n = 6000;
    let mut pts = Vec::new();
    let mut nrm = Vec::new();
    for i in 0..n {
        let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
        let r = (1.0 - z * z).sqrt();
        let phi = i as f64 * std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let u = Vector3::new(r * phi.cos(), r * phi.sin(), z);
        pts.push(Point3::new(a * u.x, b * u.y, c * u.z) + Vector3::new(1.0, 2.0, 0.5));
        nrm.push(Vector3::new(u.x / a, u.y / b, u.z / c).normalize());
    }
    let cloud = PointCloud {
        points: pts,
        normals: Some(nrm),
        colors: None,
    };
    let inp = dir.join("cloud.ply");
    pcseg::io::write_cloud(&inp, &cloud).unwrap();
    let outp = dir.join("mesh.ply");
    let out =
        reconstruct_cmd::run(&args(&[inp.to_str().unwrap(), outp.to_str().unwrap()])).unwrap();
    assert_eq!(out["watertight"], Value::Bool(true), "{out}");
    let v_true = 4.0 / 3.0 * std::f64::consts::PI * a * b * c;
    let v = num(&out, "volume_m3");
    assert!((v - v_true).abs() / v_true < 0.03, "volume {v} vs {v_true}");
    let com = point(&out["com"]);
    assert!((com - Point3::new(1.0, 2.0, 0.5)).norm() < 0.005, "{out}");
    // the written mesh is the one reported
    let mesh = pcseg::io::read_mesh(&outp).unwrap();
    assert_eq!(
        mesh.triangles.len() as u64,
        out["triangles"].as_u64().unwrap()
    );
    assert!(pcseg::recon::is_watertight(&mesh));
    cleanup(&dir);
}

#[test]
fn detect_finds_the_model_at_its_known_pose() {
    let dir = tmp_dir("detect");
    // model: a bumpy 10 cm cap, 1 mm sampling, in its own frame, +z its front
    let mut model = Vec::new();
    for i in 0..100 {
        for j in 0..100 {
            let (x, y) = (-0.05 + i as f64 * 0.001, -0.05 + j as f64 * 0.001);
            let r2 = x * x + y * y;
            model.push(Point3::new(
                x,
                y,
                0.02 * (-r2 / 0.001).exp() + 0.004 * (x * 90.0).sin(),
            ));
        }
    }
    // scene: the model 0.5 m in front of the camera (origin), turned about the
    // viewing axis, next to a flat distractor patch
    let t_true = Isometry3::from_parts(
        Translation3::new(0.01, -0.02, -0.5),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.4),
    );
    // (scene points resampled: every other model point, σ ≈ 1 mm isotropic noise)
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut noise = || (0..4).map(|_| rng.random_range(-1.0..1.0)).sum::<f64>() * 0.001 * 0.866;
    let mut scene: Vec<Point3<f64>> = model
        .iter()
        .step_by(2)
        .map(|p| t_true * p + Vector3::new(noise(), noise(), noise()))
        .collect();
    for i in 0..80 {
        for j in 0..80 {
            scene.push(Point3::new(
                0.08 + i as f64 * 0.001,
                -0.04 + j as f64 * 0.001,
                -0.5,
            ));
        }
    }
    let (m, s) = (
        write(&dir, "model.ply", model.clone()),
        write(&dir, "scene.ply", scene),
    );
    let out = detect_cmd::run(&args(&[&m, &s])).unwrap();
    assert_eq!(out["detected"], Value::Bool(true), "{out}");
    assert!(num(&out, "inlier_ratio") >= 0.2, "{out}");
    assert!(num(&out, "ms") >= 0.0 && num(&out, "rmse_m") >= 0.0);
    let t_est = isometry(&out["transform"]);
    let worst = model
        .iter()
        .map(|p| (t_est * p - t_true * p).norm())
        .fold(0.0, f64::max);
    assert!(worst < 0.005, "max model point error {worst} m: {out}");
    assert!(
        (t_est.rotation * t_true.rotation.inverse()).angle() < 1f64.to_radians(),
        "{out}"
    );
    cleanup(&dir);
}
