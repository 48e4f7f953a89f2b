//! `cargo run --release -p relocate_mission -- [--stones N] [--rounds R] [--seed S] [--out DIR]
//! [--targets x,y;x,y;...] [--quick] [--quiet]`
//!
//! Maps a field of large stones with HEAP, segments them into the inventory and relocates
//! every stone to the target positions and back, round after round, realigning the
//! inventory after every release. Writes `report.json` and the as-built scene to `--out`
//! (default `target/missions/relocate-<seed>`), then prints the tracking error of every
//! inventory object against the simulator's truth (evaluation only). Exit code 0 on a
//! finished mission, 2 on bad input, 1 if the mission broke.

use std::path::PathBuf;
use std::process::ExitCode;

use mission_sim::cli::Cli;
use mission_sim::field::CentreClosing;
use relocate_mission::{RelocateConfig, RelocateError, centroid_errors, run};

const USAGE: &str = "usage: relocate_mission [--stones N] [--rounds R] [--seed S] [--out DIR] \
[--targets x,y;x,y;...] [--grasp-samples N] [--quick] [--quiet] [--no-carry-check] \
[--carry-clearance M] [--no-unwind] [--first-touch-normal] \
[--grasp-hull ground|cloud] [--inhand-relocalize] [--drop-release] [--no-rebuild-cloud] \
[--first-look] [--stick-look|--no-stick-look] [--prior-gate M] \
[--no-prior-gate] [--neighbour-clearance M] [--no-neighbour-rule] [--sensed-squeeze-margin DEG] [--edge-squeeze-margin DEG] \
[--no-distinct-retry] [--seen-contacts M|--no-seen-contacts] [--tip-contacts M|--no-tip-contacts] [--jaw-terrain M|--no-jaw-terrain] \
[--grasp-footprint F] \
[--park-recovery|--no-park-recovery] [--no-inhand-relocalize] \
[--rebuild-min-explained F] [--centre-closing off|flagged|all] \
[--no-similar-retry|--similar-retry] [--part-starts|--no-part-starts] \
[--realign-neighbours M|--no-realign-neighbours] [--near-belief-accept M|--no-near-belief-accept] [--far-fit-explained F|--no-far-fit-explained] [--belief-at-drop|--no-belief-at-drop] [--final-look|--no-final-look] [--final-look-min-move M]";

fn parse(args: &[String]) -> Result<RelocateConfig, String> {
    let mut cfg = RelocateConfig::default();
    let mut out: Option<PathBuf> = None;
    let mut cli = Cli::new(args, USAGE);
    while let Some(flag) = cli.next_flag() {
        match flag {
            "--stones" => cfg.stones = cli.value()?,
            "--rounds" => cfg.rounds = cli.value()?,
            "--seed" => cfg.seed = cli.value()?,
            "--out" => out = Some(cli.value()?),
            "--grasp-samples" => cfg.grasp_samples = cli.value()?,
            "--targets" => {
                let mut t = Vec::new();
                for pair in cli.raw_value()?.split(';').filter(|s| !s.trim().is_empty()) {
                    let xy: Vec<f64> = pair
                        .split(',')
                        .map(|v| v.trim().parse::<f64>())
                        .collect::<Result<_, _>>()
                        .map_err(|e| format!("--targets {pair:?}: {e}"))?;
                    if xy.len() != 2 {
                        return Err(format!("--targets: {pair:?} is not x,y"));
                    }
                    t.push([xy[0], xy[1]]);
                }
                cfg.targets = Some(t);
            }
            "--quick" => {
                cfg.grasp_samples = 300;
                cfg.swing_step = 3f64.to_radians();
            }
            "--quiet" => cfg.quiet = true,
            "--no-carry-check" => cfg.carry_check = false,
            "--no-unwind" => cfg.unwind_tool = false,
            "--inhand-relocalize" => cfg.inhand_relocalize = true,
            "--drop-release" => cfg.lower_to_contact = false,
            "--no-rebuild-cloud" => cfg.rebuild_cloud = false,
            "--first-look" => cfg.initial_look = true,
            "--neighbour-clearance" => {
                cfg.pick_rules.neighbour_clearance = Some(cli.value()?);
            }
            "--no-neighbour-rule" => cfg.pick_rules.neighbour_clearance = None,
            "--no-prior-gate" => cfg.prior_gate = None,
            "--sensed-squeeze-margin" => {
                let deg: f64 = cli.value()?;
                cfg.pick_rules.sensed_squeeze_margin = Some(deg.to_radians());
            }
            "--edge-squeeze-margin" => {
                let deg: f64 = cli.value()?;
                cfg.pick_rules.edge_squeeze_margin = Some(deg.to_radians());
            }
            "--no-distinct-retry" => cfg.pick_rules.distinct_retry = None,
            "--seen-contacts" => cfg.pick_rules.seen_contact_radius = Some(cli.value()?),
            "--no-seen-contacts" => cfg.pick_rules.seen_contact_radius = None,
            "--tip-contacts" => cfg.pick_rules.tip_contact_depth = Some(cli.value()?),
            "--no-tip-contacts" => cfg.pick_rules.tip_contact_depth = None,
            "--jaw-terrain" => cfg.pick_rules.jaw_terrain_clearance = Some(cli.value()?),
            "--no-jaw-terrain" => cfg.pick_rules.jaw_terrain_clearance = None,
            "--grasp-footprint" => cfg.grasp_footprint = cli.value()?,
            "--centre-closing" => {
                cfg.pick_rules.centre_closing = match cli.raw_value()? {
                    "off" => CentreClosing::Off,
                    "flagged" => CentreClosing::Flagged,
                    "all" => CentreClosing::All,
                    v => {
                        return Err(format!(
                            "--centre-closing must be off, flagged or all, got {v:?}"
                        ));
                    }
                }
            }
            "--no-similar-retry" => cfg.pick_rules.no_similar_retry = true,
            "--similar-retry" => cfg.pick_rules.no_similar_retry = false,
            "--realign-neighbours" => {
                let r: f64 = cli.value()?;
                cfg.realign_neighbours = (r > 0.0).then_some(r);
            }
            "--no-realign-neighbours" => cfg.realign_neighbours = None,
            "--near-belief-accept" => {
                let m: f64 = cli.value()?;
                cfg.near_belief_accept = (m > 0.0).then_some(m);
            }
            "--no-near-belief-accept" => cfg.near_belief_accept = None,
            "--far-fit-explained" => cfg.far_fit_min_explained = Some(cli.value()?),
            "--no-far-fit-explained" => cfg.far_fit_min_explained = None,
            "--belief-at-drop" => cfg.belief_at_drop = true,
            "--no-belief-at-drop" => cfg.belief_at_drop = false,
            "--final-look" => cfg.final_look = true,
            "--no-final-look" => cfg.final_look = false,
            "--final-look-min-move" => cfg.final_look_min_move = Some(cli.value()?),
            "--part-starts" => cfg.pick_rules.relocalize_part_starts = true,
            "--no-part-starts" => cfg.pick_rules.relocalize_part_starts = false,
            "--rebuild-min-explained" => {
                let f: f64 = cli.value()?;
                cfg.rebuild_min_explained = (f > 0.0).then_some(f);
            }
            "--park-recovery" => cfg.park_recovery = true,
            "--no-park-recovery" => cfg.park_recovery = false,
            "--no-inhand-relocalize" => cfg.inhand_relocalize = false,
            "--stick-look" => cfg.stick_look = true,
            "--no-stick-look" => cfg.stick_look = false,
            "--prior-gate" => {
                let g: f64 = cli.value()?;
                cfg.prior_gate = (g > 0.0).then_some(g);
            }
            "--first-touch-normal" => cfg.first_touch_normal = true,
            "--grasp-hull" => {
                cfg.grasp_hull_to_ground = match cli.raw_value()? {
                    "ground" => true,
                    "cloud" => false,
                    v => return Err(format!("--grasp-hull must be ground or cloud, got {v:?}")),
                }
            }
            "--carry-clearance" => cfg.carry_clearance = cli.value()?,
            other => return Err(cli.unknown(other)),
        }
    }
    cfg.out =
        out.unwrap_or_else(|| PathBuf::from(format!("target/missions/relocate-{}", cfg.seed)));
    Ok(cfg)
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let cfg = match parse(&args) {
        Ok(c) => c,
        Err(m) => {
            eprintln!("relocate_mission: {m}");
            return ExitCode::from(2);
        }
    };
    match run(&cfg) {
        Ok(o) => {
            println!("{}", cfg.out.join("report.json").display());
            println!("tracking error against the simulator's truth (evaluation only):");
            let errs = centroid_errors(&o);
            for (name, e) in &errs {
                let claimed = o
                    .truth
                    .iter()
                    .any(|l| &l.name == name && o.tracked_ids.contains(&l.inventory_id));
                let mark = if claimed { " (robot: tracked)" } else { "" };
                println!("  {name}: {e:.3} m{mark}");
            }
            if let Some(max) = errs.iter().map(|e| e.1).reduce(f64::max) {
                let mean = errs.iter().map(|e| e.1).sum::<f64>() / errs.len() as f64;
                println!(
                    "  mean {mean:.3} m, max {max:.3} m over {} objects",
                    errs.len()
                );
            }
            ExitCode::SUCCESS
        }
        Err(e @ (RelocateError::Input(_) | RelocateError::Output { .. })) => {
            eprintln!("relocate_mission: {e}");
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!(
                "relocate_mission: mission stopped: {e} (the last report.json in {} holds what was done)",
                cfg.out.display()
            );
            ExitCode::from(1)
        }
    }
}
