//! Writes the wall mission's true terrain at the wall site as an elevation-map file that
//! drystone-planner's `plan_wall --terrain FILE` reads, so the planner can be measured on
//! the mission's rough ground without depending on mission-sim.
//!
//! `cargo run --release -p mission-sim --example export_terrain -- --seed 1 --out fixtures/terrain/wall_seed1.json`
//!
//! Flags (defaults are the wall mission's site): `--seed S` (1), `--out PATH` (stdout when
//! absent), `--size M` (22, terrain extent), `--site-cell M` (0.25, the generator's grid),
//! `--amplitude M` (0.03), `--wavelength M` (3), `--roughness M` (0.005), `--length M` (5,
//! wall length), `--wall-y M` (4.6, world y of the wall axis), `--cell M` (0.1, node
//! spacing of the exported map; with the generator's own cell, 0.25, the nodes are put
//! on the generator's nodes, so the map's triangles are the site's own), `--margin-x M` (2),
//! `--half-y M` (3).
//!
//! The map is in the frame of `WallTarget::double_faced(length, ..,
//! Isometry3::identity())`: x along the wall from its left end, y across it, z up. The
//! mission's wall frame is the world translated by `(-length / 2, wall_y, 0)` with no
//! rotation, so node (x, y) takes the generator's height at world `(x - length / 2, y +
//! wall_y)`, unchanged in z. The map covers at least `x ∈ [-margin_x, length + margin_x]`,
//! `y ∈ [-half_y, half_y]`.

use mission_sim::site::{Terrain, TerrainParams};
use serde_json::json;

fn arg<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> T {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = arg(&args, "--seed", 1);
    let out: String = arg(&args, "--out", String::new());
    let size: f64 = arg(&args, "--size", 22.0);
    // the wall mission's TerrainParams (examples/wall_mission/src/lib.rs, `run`)
    let params = TerrainParams {
        size_x: size,
        size_y: size,
        cell: arg(&args, "--site-cell", 0.25),
        amplitude: arg(&args, "--amplitude", 0.03),
        wavelength: arg(&args, "--wavelength", 3.0),
        roughness: arg(&args, "--roughness", 0.005),
        seed,
    };
    let length: f64 = arg(&args, "--length", 5.0);
    let wall_y: f64 = arg(&args, "--wall-y", 4.6);
    let cell: f64 = arg(&args, "--cell", 0.1);
    let margin_x: f64 = arg(&args, "--margin-x", 2.0);
    let half_y: f64 = arg(&args, "--half-y", 3.0);
    if !(cell.is_finite() && cell > 0.0 && length > 0.0 && margin_x >= 0.0 && half_y > 0.0) {
        return Err(format!(
            "bad grid: cell {cell}, length {length}, margin_x {margin_x}, half_y {half_y}"
        )
        .into());
    }
    let terrain = Terrain::generate(&params)?;
    // With the generator's own cell (the default) the nodes are snapped onto its nodes,
    // so the map's triangles are the site's; a finer cell resamples them.
    let (x0, y0, nx, ny) = if (cell - params.cell).abs() < 1e-9 {
        let snap = |w: f64, o: f64| o + ((w - o) / cell).floor() * cell;
        let wx0 = snap(-margin_x - 0.5 * length, terrain.origin[0]);
        let wy0 = snap(-half_y + wall_y, terrain.origin[1]);
        let x0 = wx0 + 0.5 * length;
        let y0 = wy0 - wall_y;
        let nx = ((length + margin_x - x0) / cell).ceil() as usize + 1;
        let ny = ((half_y - y0) / cell).ceil() as usize + 1;
        (x0, y0, nx, ny)
    } else {
        let nx = ((length + 2.0 * margin_x) / cell).round() as usize + 1;
        let ny = ((2.0 * half_y) / cell).round() as usize + 1;
        (-margin_x, -half_y, nx, ny)
    };
    let mut heights = Vec::with_capacity(nx * ny);
    for iy in 0..ny {
        for ix in 0..nx {
            let (x, y) = (x0 + ix as f64 * cell, y0 + iy as f64 * cell);
            let (wx, wy) = (x - 0.5 * length, y + wall_y);
            let h = terrain.height_at(wx, wy).ok_or_else(|| {
                format!(
                    "wall-frame node ({x:.2}, {y:.2}) = world ({wx:.2}, {wy:.2}) is off the terrain"
                )
            })?;
            // 0.1 mm is far below the terrain's 5 mm roughness
            heights.push((h * 1e4).round() / 1e4);
        }
    }
    let (lo, hi) = heights
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &h| (a.min(h), b.max(h)));
    let doc = json!({
        "format": "drystone elevation map v1",
        "source": format!(
            "mission-sim Terrain::generate(size {size} m, cell {} m, amplitude {} m, wavelength {} m, roughness {} m, seed {seed}) sampled by examples/export_terrain.rs",
            params.cell, params.amplitude, params.wavelength, params.roughness
        ),
        "frame": format!(
            "wall frame: x along the wall from its left end, y across, z up; world = wall + ({}, {wall_y}, 0)",
            -0.5 * length
        ),
        "seed": seed,
        "x0": x0,
        "y0": y0,
        "cell": cell,
        "nx": nx,
        "ny": ny,
        "z_min": lo,
        "z_max": hi,
        "heights": heights,
    });
    let text = serde_json::to_string(&doc)?;
    if out.is_empty() {
        println!("{text}");
    } else {
        std::fs::write(&out, text + "\n")?;
        eprintln!("wrote {out}: {nx} x {ny} nodes, z {lo:.4}..{hi:.4} m");
    }
    Ok(())
}
