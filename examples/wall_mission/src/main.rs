//! `cargo run --release -p wall_mission -- [--stones N] [--seed S] [--out DIR] [--target FILE.ply]`
//!
//! Builds a double-faced dry-stone wall with HEAP in a simulated site and writes
//! `report.json`, `elevation.svg`, `as_built.obj`/`.ply` and `target.ply` to `--out`
//! (default `target/missions/wall-<seed>`). Exit code 0 on a finished mission (whatever it
//! placed), 2 on bad input, 1 if the mission broke.

use std::path::PathBuf;
use std::process::ExitCode;

use wall_mission::{MissionError, WallMissionConfig, run};

const USAGE: &str = "usage: wall_mission [--stones N] [--seed S] [--out DIR] [--target FILE.ply] \
[--grasp-samples N] [--quick] [--quiet]";

fn parse(args: &[String]) -> Result<WallMissionConfig, String> {
    let mut cfg = WallMissionConfig::default();
    let mut out: Option<PathBuf> = None;
    let mut i = 0;
    let value = |i: usize| -> Result<&String, String> {
        args.get(i + 1)
            .ok_or_else(|| format!("{} needs a value\n{USAGE}", args[i]))
    };
    while i < args.len() {
        match args[i].as_str() {
            "--stones" => {
                cfg.stones = value(i)?.parse().map_err(|e| format!("--stones: {e}"))?;
                i += 1;
            }
            "--seed" => {
                cfg.seed = value(i)?.parse().map_err(|e| format!("--seed: {e}"))?;
                i += 1;
            }
            "--out" => {
                out = Some(PathBuf::from(value(i)?));
                i += 1;
            }
            "--target" => {
                cfg.target = Some(PathBuf::from(value(i)?));
                i += 1;
            }
            "--grasp-samples" => {
                cfg.grasp_samples = value(i)?
                    .parse()
                    .map_err(|e| format!("--grasp-samples: {e}"))?;
                i += 1;
            }
            "--quick" => {
                cfg.grasp_samples = 300;
                cfg.recon_cell = 0.06;
                cfg.planner_physics_candidates = 2;
                cfg.swing_step = 3f64.to_radians();
            }
            "--quiet" => cfg.quiet = true,
            "-h" | "--help" => return Err(USAGE.to_string()),
            other => return Err(format!("unknown argument {other}\n{USAGE}")),
        }
        i += 1;
    }
    cfg.out = out.unwrap_or_else(|| PathBuf::from(format!("target/missions/wall-{}", cfg.seed)));
    Ok(cfg)
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let cfg = match parse(&args) {
        Ok(c) => c,
        Err(m) => {
            eprintln!("wall_mission: {m}");
            return ExitCode::from(2);
        }
    };
    match run(&cfg) {
        Ok(r) => {
            println!("{}", cfg.out.join("report.json").display());
            if !r.complete {
                return ExitCode::from(1);
            }
            ExitCode::SUCCESS
        }
        Err(e @ (MissionError::Input(_) | MissionError::Output { .. })) => {
            eprintln!("wall_mission: {e}");
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!(
                "wall_mission: mission stopped: {e} (the last report.json in {} holds what was done)",
                cfg.out.display()
            );
            ExitCode::from(1)
        }
    }
}
