//! `cargo run --release -p pcseg --example segment -- scene.ply`
//! Prints {"segments":[{id, points, centroid, bbox_min, bbox_max}], "ground_points", "ms"}.
use pcseg::segment::{SegmentParams, segment};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    println!("{}", run(&args)?);
    Ok(())
}

/// The command: parses `args` (without the program name) and returns the JSON object
/// that `main` prints (also called by `tests/cli.rs`).
pub fn run(args: &[String]) -> Result<serde_json::Value, Box<dyn std::error::Error>> {
    let path = args.first().ok_or("usage: segment SCENE.(ply|pcd|xyz)")?;
    let cloud = pcseg::io::read_cloud(path)?;
    let t = std::time::Instant::now();
    let s = segment(&cloud.points, &SegmentParams::default())?;
    let ms = t.elapsed().as_secs_f64() * 1e3;
    let segs: Vec<serde_json::Value> = s
        .segments
        .iter()
        .map(|g| {
            serde_json::json!({
                "id": g.id, "points": g.indices.len(),
                "centroid": [g.centroid.x, g.centroid.y, g.centroid.z],
                "bbox_min": [g.bbox.0.x, g.bbox.0.y, g.bbox.0.z],
                "bbox_max": [g.bbox.1.x, g.bbox.1.y, g.bbox.1.z],
            })
        })
        .collect();
    Ok(serde_json::json!({"segments": segs, "ground_points": s.ground.len(), "ms": ms}))
}
