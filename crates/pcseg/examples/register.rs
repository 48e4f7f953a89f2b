//! `cargo run --release -p pcseg --example register -- source.ply target.ply`
//! Prints {"transform": 4x4 row-major (source -> target), "rmse_m", "inlier_segments", "success", "ms"};
//! "transform" is null when the registration failed ("no registration").
#[path = "../tests/common/mod.rs"]
mod common;
use pcseg::registration::{RegistrationParams, RegistrationStatus, register};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    println!("{}", run(&args)?);
    Ok(())
}

/// The command: parses `args` (without the program name) and returns the JSON object
/// that `main` prints (also called by `tests/cli.rs`).
pub fn run(args: &[String]) -> Result<serde_json::Value, Box<dyn std::error::Error>> {
    let mut a = args.iter().cloned();
    let (s, t) = (
        a.next().ok_or("usage: register SOURCE TARGET")?,
        a.next().ok_or("usage: register SOURCE TARGET")?,
    );
    let src = pcseg::io::read_cloud(&s)?;
    let tgt = pcseg::io::read_cloud(&t)?;
    let tm = std::time::Instant::now();
    let r = register(
        &src.points,
        &tgt.points,
        &RegistrationParams::default(),
        &common::TestIcp::default(),
    )?;
    let ms = tm.elapsed().as_secs_f64() * 1e3;
    let m = r.transform.to_homogeneous();
    let rows: Vec<Vec<f64>> = (0..4)
        .map(|i| (0..4).map(|j| m[(i, j)]).collect())
        .collect();
    let ok = r.status == RegistrationStatus::Success;
    // on failure the transform means nothing: print null ("no registration")
    let transform = if ok {
        serde_json::json!(rows)
    } else {
        serde_json::Value::Null
    };
    Ok(
        serde_json::json!({"transform": transform, "rmse_m": if r.rmse.is_finite() { r.rmse } else { -1.0 },
            "inlier_segments": r.matched_segments.len(), "success": ok, "status": format!("{:?}", r.status), "ms": ms}),
    )
}
