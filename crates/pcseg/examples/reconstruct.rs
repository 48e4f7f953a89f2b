//! `cargo run --release -p pcseg --example reconstruct -- cloud.ply out.ply`
//! Prints {"volume_m3", "watertight", "triangles", "com", "ms"}.
use pcseg::normals::{NormalParams, estimate_normals};
use pcseg::recon::{ReconParams, mass_properties, reconstruct};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    println!("{}", run(&args)?);
    Ok(())
}

/// The command: parses `args` (without the program name) and returns the JSON object
/// that `main` prints (also called by `tests/cli.rs`).
pub fn run(args: &[String]) -> Result<serde_json::Value, Box<dyn std::error::Error>> {
    let mut a = args.iter().cloned();
    let (i, o) = (
        a.next().ok_or("usage: reconstruct IN OUT")?,
        a.next().ok_or("usage: reconstruct IN OUT")?,
    );
    let c = pcseg::io::read_cloud(&i)?;
    let t = std::time::Instant::now();
    let normals = match c.normals {
        Some(n) => n,
        None => estimate_normals(&c.points, &NormalParams::default())?.normals,
    };
    let rec = reconstruct(&c.points, &normals, &ReconParams::default())?;
    let ms = t.elapsed().as_secs_f64() * 1e3;
    pcseg::io::write_mesh(&o, &rec.mesh)?;
    let mp = mass_properties(&rec.mesh, 2700.0).ok();
    Ok(
        serde_json::json!({"volume_m3": mp.map(|m| m.volume), "watertight": rec.watertight,
            "triangles": rec.mesh.triangles.len(), "com": mp.map(|m| [m.com.x, m.com.y, m.com.z]), "ms": ms}),
    )
}
