//! Regenerates the committed stone sets under `fixtures/stones/` (or a given folder).
//!
//! `cargo run -p mission-sim --bin gen-stones [-- [--set NAME] [OUT_DIR]]`
//!
//! Without `--set` every set is written (boulders, limestones, limestones_bedded); with
//! `--set NAME` only that one.

use std::path::PathBuf;

use mission_sim::stones::{StoneSetSpec, fixtures_dir};

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let only = args.iter().position(|a| a == "--set").map(|i| {
        let name = args.get(i + 1).cloned().unwrap_or_default();
        args.drain(i..(i + 2).min(args.len()));
        name
    });
    let out: PathBuf = args.first().map(PathBuf::from).unwrap_or_else(fixtures_dir);
    let specs = [
        StoneSetSpec::boulders(),
        StoneSetSpec::limestones(),
        StoneSetSpec::limestones_bedded(),
    ];
    if let Some(name) = &only
        && !specs.iter().any(|s| s.name == name)
    {
        eprintln!("gen-stones: unknown set {name:?}");
        std::process::exit(2);
    }
    for spec in specs {
        if only.as_ref().is_some_and(|n| n != spec.name) {
            continue;
        }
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
