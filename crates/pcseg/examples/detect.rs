//! `cargo run --release -p pcseg --example detect -- model.ply scene.ply`
//! Prints {"detected", "transform" (model -> scene, 4x4 row-major), "inlier_ratio", "rmse_m", "ms"}.
#[path = "../tests/common/mod.rs"]
mod common;
use nalgebra::Point3;
use pcseg::detection::{DetectionParams, ModelFeatures, detect};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    println!("{}", run(&args)?);
    Ok(())
}

/// The command: parses `args` (without the program name) and returns the JSON object
/// that `main` prints (also called by `tests/cli.rs`).
pub fn run(args: &[String]) -> Result<serde_json::Value, Box<dyn std::error::Error>> {
    let mut a = args.iter().cloned();
    let (m, s) = (
        a.next().ok_or("usage: detect MODEL SCENE")?,
        a.next().ok_or("usage: detect MODEL SCENE")?,
    );
    let model = pcseg::io::read_cloud(&m)?;
    let scene = pcseg::io::read_cloud(&s)?;
    let t = std::time::Instant::now();
    let p = DetectionParams::default();
    let mf = ModelFeatures::new(&model.points, &p)?;
    let icp = common::TestIcp {
        iterations: 40,
        max_distance: 0.02,
        min_distance: 0.003,
    };
    let d = detect(&mf, &scene.points, &Point3::origin(), &p, &icp)?;
    let ms = t.elapsed().as_secs_f64() * 1e3;
    let out = match d {
        Some(d) => {
            let h = d.transform.to_homogeneous();
            let rows: Vec<Vec<f64>> = (0..4)
                .map(|i| (0..4).map(|j| h[(i, j)]).collect())
                .collect();
            serde_json::json!({"detected": true, "transform": rows, "inlier_ratio": d.inlier_ratio, "rmse_m": d.rmse, "ms": ms})
        }
        None => serde_json::json!({"detected": false, "ms": ms}),
    };
    Ok(out)
}
