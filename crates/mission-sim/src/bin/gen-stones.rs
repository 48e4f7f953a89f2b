//! Regenerates the committed stone sets under `fixtures/stones/` (or a given folder).
//!
//! `cargo run -p mission-sim --bin gen-stones [-- OUT_DIR]`

use std::path::PathBuf;

use mission_sim::stones::{StoneSetSpec, fixtures_dir};

fn main() {
    let out: PathBuf = std::env::args_os()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(fixtures_dir);
    for spec in [StoneSetSpec::boulders(), StoneSetSpec::limestones()] {
        let dir = out.join(spec.name);
        match spec.write(&dir) {
            Ok(entries) => {
                let masses: Vec<f64> = entries.iter().map(|e| e.mass_kg).collect();
                let lo = masses.iter().cloned().fold(f64::INFINITY, f64::min);
                let hi = masses.iter().cloned().fold(0.0, f64::max);
                println!(
                    "{}: {} stones, {lo:.3}–{hi:.3} kg -> {}",
                    spec.name,
                    entries.len(),
                    dir.display()
                );
            }
            Err(e) => {
                eprintln!("gen-stones: {e}");
                std::process::exit(1);
            }
        }
    }
}
