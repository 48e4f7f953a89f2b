//! Replays failing wall-planner requests of the mission offline (diagnosis only).
//!
//! ```text
//! WALL_MISSION_DUMP_PLAN=/tmp/dumps cargo run --release -p wall_mission -- --stones 12
//! cargo run --release -p wall_mission --example plan_replay -- /tmp/dumps/plan-000.json \
//!     [--variants mission,defaults,truth-meshes,truth-ground,hulls,no-icp,standalone]
//! ```
//!
//! Each variant sends the same request to `plan_next_stone` with one ingredient changed:
//! `mission` = as the mission sent it; `defaults` = the planner's default config
//! (`max_physics_candidates` 12, `w_rotation` 0; `phys12`, `wrot0`: only one of the two);
//! `truth-meshes` = the simulated stones'
//! exact meshes (placed ones at their true poses) instead of the reconstructions;
//! `truth-poses` = the placed stones' reconstructions at their true poses (pose error only);
//! `truth-ground` = the site's terrain instead of the LiDAR terrain map; `hulls` = the
//! reconstructions' convex hulls; `no-icp` = the planner's built-in ports instead of the
//! mission's ICP port; `standalone` = defaults + truth meshes + truth ground + no ICP port
//! (what `plan_wall` gives the planner, short of its flat ground).

use std::time::Instant;

use drystone_planner::wall::{DefaultPorts, WallConfig, WallPorts, plan_next_stone};
use mission_sim::adapters::IcpAlign;
use wall_mission::replay::{PlanDump, ReplayInputs};
use wall_mission::{PlannerPorts, outcome_summary, target_from_mesh};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let Some(file) = args.get(1).filter(|a| !a.starts_with("--")) else {
        eprintln!("usage: plan_replay FILE.json [--variants v1,v2,...]");
        std::process::exit(2);
    };
    let variants: Vec<String> = args
        .iter()
        .position(|a| a == "--variants")
        .and_then(|i| args.get(i + 1))
        .map_or_else(
            || {
                [
                    "mission",
                    "defaults",
                    "truth-meshes",
                    "truth-ground",
                    "hulls",
                    "no-icp",
                    "standalone",
                ]
                .iter()
                .map(|s| s.to_string())
                .collect()
            },
            |v| v.split(',').map(str::to_string).collect(),
        );
    let text = match std::fs::read_to_string(file) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("{file}: {e}");
            std::process::exit(1);
        }
    };
    let dump: PlanDump = match serde_json::from_str(&text) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("{file}: not a plan dump: {e}");
            std::process::exit(1);
        }
    };
    let target_mesh =
        match mission_sim::mesh::Mesh::new(dump.target.points(), dump.target.triangles.clone()) {
            Ok(m) => m,
            Err(e) => {
                eprintln!("target: {e}");
                std::process::exit(1);
            }
        };
    let target = match target_from_mesh(&target_mesh) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("target: {e}");
            std::process::exit(1);
        }
    };
    let ground_diff: Vec<f64> = dump
        .terrain_truth
        .iter()
        .zip(&dump.terrain.heights)
        .filter_map(|(t, m)| t.map(|t| m - t))
        .collect();
    let mean = ground_diff.iter().sum::<f64>() / ground_diff.len().max(1) as f64;
    let max = ground_diff.iter().fold(0.0f64, |a, d| a.max(d.abs()));
    println!(
        "{file}: {} placed, {} in the inventory; mission reason: {}",
        dump.placed.len(),
        dump.stones.len(),
        dump.reason
    );
    println!(
        "terrain map - truth over {} nodes: mean {mean:+.3} m, max |d| {max:.3} m",
        ground_diff.len()
    );
    for v in &variants {
        let base = ReplayInputs::default();
        let truth = ReplayInputs {
            truth_placed: true,
            truth_inventory: true,
            ..base
        };
        let mc = dump.mission_config();
        let (inputs, cfg, icp) = match v.as_str() {
            "mission" => (base, mc, true),
            "defaults" => (base, WallConfig::default(), true),
            // one of the mission's two overrides at a time
            "phys12" => (
                base,
                WallConfig {
                    max_physics_candidates: WallConfig::default().max_physics_candidates,
                    ..mc
                },
                true,
            ),
            "wrot0" => (
                base,
                WallConfig {
                    w_rotation: WallConfig::default().w_rotation,
                    ..mc
                },
                true,
            ),
            "truth-meshes" => (truth, mc, true),
            "truth-placed" => (
                ReplayInputs {
                    truth_placed: true,
                    ..base
                },
                mc,
                true,
            ),
            "truth-inventory" => (
                ReplayInputs {
                    truth_inventory: true,
                    ..base
                },
                mc,
                true,
            ),
            "truth-poses" => (
                ReplayInputs {
                    truth_placed_poses: true,
                    ..base
                },
                mc,
                true,
            ),
            "truth-ground" => (
                ReplayInputs {
                    truth_ground: true,
                    ..base
                },
                mc,
                true,
            ),
            "hulls" => (
                ReplayInputs {
                    hulls: true,
                    ..base
                },
                mc,
                true,
            ),
            s if s.starts_with("smooth") => (
                ReplayInputs {
                    smooth: s[6..].parse().unwrap_or(10),
                    ..base
                },
                mc,
                true,
            ),
            "no-icp" => (base, mc, false),
            "standalone" => (
                ReplayInputs {
                    truth_ground: true,
                    ..truth
                },
                WallConfig::default(),
                false,
            ),
            other => {
                eprintln!("unknown variant {other}");
                continue;
            }
        };
        let (as_built, stones, notes) = match dump.request(inputs) {
            Ok(r) => r,
            Err(e) => {
                println!("{v}: {e}");
                continue;
            }
        };
        for n in &notes {
            println!("{v}: {n}");
        }
        let mut icp_ports = PlannerPorts::new(IcpAlign::default());
        let ports: &mut dyn WallPorts = if icp {
            &mut icp_ports
        } else {
            &mut DefaultPorts
        };
        let t0 = Instant::now();
        let r = plan_next_stone(&target, &as_built, &stones, &cfg, ports);
        let s = t0.elapsed().as_secs_f64();
        match r {
            Ok(p) => {
                let st = p.status;
                println!(
                    "{v}: {st:?} in {s:.1} s; stone {:?}; fitted {}, geometric ok {}, simulated {}; reason: {}",
                    p.stone.map(|k| stones[k].id.clone()),
                    p.stats.fitted,
                    p.stats.geometric_ok,
                    p.stats.simulated,
                    p.reason
                );
                println!("{v}: outcomes {}", outcome_summary(&p.candidates));
            }
            Err(e) => println!("{v}: error {e} after {s:.1} s"),
        }
    }
}
