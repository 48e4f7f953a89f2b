//! HEAP walks between stands along the stock field of `mission_sim::walk::stock_field` and
//! re-localises at each (docs/s54-preset.md, design item 2): per stand the walk's length,
//! the localisation error and the odometry's alone against the simulator's truth, as JSON
//! on stdout (one object).
//!
//! `cargo run --release -p mission-sim --example walk_stands -- --seed S [--stands X1,X2,…]`
//!
//! `--seed S` (default 1) seeds the terrain, the sensors and each walk's drift (walk k uses
//! S·1000 + k); `--stands` the stands' x along the field (default 3,-3,6: 3 m, 6 m and 9 m
//! walks, y 0, heading 0).

use mission_sim::walk::{Stand, WalkTo, stock_field, walk_to};
use serde_json::json;

fn main() {
    if let Err(e) = run() {
        eprintln!("walk_stands: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let seed: u64 = match value("--seed") {
        Some(s) => s.parse().map_err(|e| format!("--seed {s}: {e}"))?,
        None => 1,
    };
    let stands: Vec<f64> = match value("--stands") {
        Some(s) => s
            .split(',')
            .map(|x| x.trim().parse().map_err(|e| format!("--stands {x}: {e}")))
            .collect::<Result<_, _>>()?,
        None => vec![3.0, -3.0, 6.0],
    };
    let t0 = std::time::Instant::now();
    let (mut world, mut robot, _) = stock_field(seed).map_err(|e| e.to_string())?;
    let setup_s = t0.elapsed().as_secs_f64();
    let mut rows = Vec::new();
    for (k, x) in stands.iter().enumerate() {
        let p = WalkTo {
            seed: seed * 1000 + k as u64,
            ..WalkTo::default()
        };
        let t = std::time::Instant::now();
        let row = match walk_to(&mut world, &mut robot, &Stand::new(*x, 0.0, 0.0), &p) {
            Ok(r) => json!({
                "stand": k,
                "goal_x": x,
                "walk_m": r.path.length,
                "localisation_error_m": r.localisation_error_m,
                "localisation_error_deg": r.localisation_error_deg,
                "odometry_error_m": r.odometry_error_m,
                "odometry_error_deg": r.odometry_error_deg,
                "truth_xy_yaw": [r.truth.translation.x, r.truth.translation.y,
                    Stand::of_pose(&r.truth).yaw],
                "belief_xy_yaw": [r.belief.translation.x, r.belief.translation.y,
                    Stand::of_pose(&r.belief).yaw],
                "scan_points": r.scan_points,
                "corrections": r.corrections,
                "seconds": t.elapsed().as_secs_f64(),
            }),
            Err(e) => json!({"stand": k, "goal_x": x, "error": e.to_string()}),
        };
        rows.push(row);
    }
    let out = json!({
        "seed": seed,
        "setup_seconds": setup_s,
        "stands": rows,
    });
    println!(
        "{}",
        serde_json::to_string_pretty(&out).map_err(|e| e.to_string())?
    );
    Ok(())
}
