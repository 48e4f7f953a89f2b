//! Separates the planner from the reconstruction (diagnosis only): plans a whole wall from
//! one dumped mission request, stone after stone, once with the mission's reconstructions
//! and once with the simulated stones' true meshes (same model frames, same terrain map,
//! same planner config), and prints per variant how many stones were placed and why the
//! sequence stopped.
//!
//! ```text
//! WALL_MISSION_DUMP_PLAN=/tmp/dumps WALL_MISSION_DUMP_PLAN_ALL=1 \
//!     cargo run --release -p wall_mission -- --stones 12
//! cargo run --release -p wall_mission --example plan_sequence -- /tmp/dumps/plan-000.json \
//!     [--variants recon,truth] [--max N] [--planner key=value,...]
//! ```
//!
//! Variants: `recon` (the mission's inputs), `truth` (true meshes, placed ones at their
//! true poses), `truth-ground` (also the site's terrain instead of the LiDAR map),
//! `truth-defaults` (true meshes with the planner's default config, `--planner` ignored),
//! `truth-flat` / `recon-flat` (true meshes / reconstructions on a flat ground at the
//! terrain map's mean height).
//!
//! `--planner` changes the mission's planner config (the dump's) by field name:
//! `rescue_budget`, `min_feasible`, `wall_check_rounds`, `max_physics_rounds`,
//! `final_check_candidates` (integers), `contact_start`, `wall_check_from_settled`, `wall_check_first`, `terrain_contact_clustering`,
//! `final_check_absolute`, `settle_as_built` (true/false), `max_final_creep`,
//! `max_final_move`, `rest_speed`, `settle_time` (m/s, m, m/s, s).
//!
//! A planned stone is put at the planner's pose (no robot, no settling beyond the planner's
//! own) and the next call sees it there. In the `recon` variant each planned pose is also
//! checked against the truth: the true meshes of the stones planned so far, at their
//! planned poses, are settled for 2 s in the planner's physics (`settle_wall`) and the new
//! stone's displacement is printed ("truth at plan"), i.e. would the real stone stay where
//! the reconstruction was planned to rest.
//!
//! The truth is used here for measurement only; the mission never plans on it.

use std::time::Instant;

use drystone_planner::mesh::StoneMesh;
use drystone_planner::wall::{
    AsBuilt, PlacedWallStone, WallPlanStatus, WallStone, plan_next_stone, settle_wall,
};
use mission_sim::adapters::IcpAlign;
use wall_mission::replay::{PlanDump, ReplayInputs};
use wall_mission::{PlannerPorts, outcome_summary, target_from_mesh};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let Some(file) = args.get(1).filter(|a| !a.starts_with("--")) else {
        eprintln!("usage: plan_sequence FILE.json [--variants recon,truth] [--max N]");
        std::process::exit(2);
    };
    let opt = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let variants: Vec<String> = opt("--variants")
        .unwrap_or_else(|| "recon,truth".into())
        .split(',')
        .map(str::to_string)
        .collect();
    let max_calls: usize = opt("--max")
        .and_then(|s| s.parse().ok())
        .unwrap_or(usize::MAX);
    let dump: PlanDump = match std::fs::read_to_string(file)
        .map_err(|e| e.to_string())
        .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
    {
        Ok(d) => d,
        Err(e) => {
            eprintln!("{file}: {e}");
            std::process::exit(1);
        }
    };
    let target =
        match mission_sim::mesh::Mesh::new(dump.target.points(), dump.target.triangles.clone())
            .map_err(|e| e.to_string())
            .and_then(|m| target_from_mesh(&m).map_err(|e| e.to_string()))
        {
            Ok(t) => t,
            Err(e) => {
                eprintln!("target: {e}");
                std::process::exit(1);
            }
        };
    println!(
        "{file}: {} placed, {} in the inventory",
        dump.placed.len(),
        dump.stones.len()
    );
    // the true meshes of the inventory, by id (for the truth-at-plan check)
    let truth_stones: Vec<Option<WallStone>> = dump
        .stones
        .iter()
        .map(|d| {
            let m = d.truth.as_ref()?;
            let sm = StoneMesh::new(m.points(), m.triangles.clone()).ok()?;
            WallStone::new(d.id.clone(), &sm, wall_mission::DENSITY).ok()
        })
        .collect();
    let mut cfg = dump.mission_config();
    if let Some(list) = opt("--planner") {
        for kv in list.split(',') {
            let Some((k, v)) = kv.split_once('=') else {
                eprintln!("--planner: {kv} is not key=value");
                std::process::exit(2);
            };
            let (n, b, f) = (v.parse::<usize>(), v.parse::<bool>(), v.parse::<f64>());
            let ok = match (k, n, b, f) {
                ("rescue_budget", Ok(n), _, _) => {
                    cfg.rescue_budget = n;
                    true
                }
                ("min_feasible", Ok(n), _, _) => {
                    cfg.min_feasible = n;
                    true
                }
                ("wall_check_rounds", Ok(n), _, _) => {
                    cfg.wall_check_rounds = n;
                    true
                }
                ("max_physics_rounds", Ok(n), _, _) => {
                    cfg.max_physics_rounds = n;
                    true
                }
                ("final_check_candidates", Ok(n), _, _) => {
                    cfg.final_check_candidates = n;
                    true
                }
                ("contact_start", _, Ok(b), _) => {
                    cfg.contact_start = b;
                    true
                }
                ("terrain_contact_clustering", _, Ok(b), _) => {
                    cfg.terrain_contact_clustering = b;
                    true
                }
                ("wall_check_first", _, Ok(b), _) => {
                    cfg.wall_check_first = b;
                    true
                }
                ("wall_check_from_settled", _, Ok(b), _) => {
                    cfg.wall_check_from_settled = b;
                    true
                }
                ("final_check_absolute", _, Ok(b), _) => {
                    cfg.final_check_absolute = b;
                    true
                }
                ("settle_as_built", _, Ok(b), _) => {
                    cfg.settle_as_built = b;
                    true
                }
                ("max_final_creep", _, _, Ok(f)) => {
                    cfg.max_final_creep = f;
                    true
                }
                ("max_final_move", _, _, Ok(f)) => {
                    cfg.max_final_move = f;
                    true
                }
                ("rest_speed", _, _, Ok(f)) => {
                    cfg.rest_speed = f;
                    true
                }
                ("settle_time", _, _, Ok(f)) => {
                    cfg.settle_time = f;
                    true
                }
                _ => false,
            };
            if !ok {
                eprintln!("--planner: unknown key or bad value: {kv}");
                std::process::exit(2);
            }
        }
    }
    println!(
        "planner: rescue_budget {}, min_feasible {}, wall_check_rounds {}, contact_start {}, wall_check_from_settled {}, wall_check_first {}, terrain_contact_clustering {}, final_check_absolute {}, max_final_creep {}, max_final_move {}, rest_speed {}, settle_time {}",
        cfg.rescue_budget,
        cfg.min_feasible,
        cfg.wall_check_rounds,
        cfg.contact_start,
        cfg.wall_check_from_settled,
        cfg.wall_check_first,
        cfg.terrain_contact_clustering,
        cfg.final_check_absolute,
        cfg.max_final_creep,
        cfg.max_final_move,
        cfg.rest_speed,
        cfg.settle_time
    );
    for v in &variants {
        let inputs = match v.as_str() {
            "recon" | "recon-flat" => ReplayInputs::default(),
            "truth" | "truth-defaults" | "truth-flat" => ReplayInputs {
                truth_placed: true,
                truth_inventory: true,
                ..ReplayInputs::default()
            },
            "truth-ground" => ReplayInputs {
                truth_placed: true,
                truth_inventory: true,
                truth_ground: true,
                ..ReplayInputs::default()
            },
            other => {
                eprintln!("unknown variant {other}");
                continue;
            }
        };
        // `truth-defaults`: the planner's default config instead of the mission's
        let cfg = if v == "truth-defaults" {
            drystone_planner::wall::WallConfig::default()
        } else {
            cfg
        };
        let (mut as_built, stones, notes) = match dump.request(inputs) {
            Ok(r) => r,
            Err(e) => {
                println!("{v}: {e}");
                continue;
            }
        };
        for n in &notes {
            println!("{v}: {n}");
        }
        if v.ends_with("-flat") {
            // flat ground at the map's mean height (the placed stones, if any, stay)
            let h = &mut as_built.terrain.heights;
            let mean = h.iter().sum::<f64>() / h.len().max(1) as f64;
            h.iter_mut().for_each(|x| *x = mean);
            println!("{v}: ground flattened at {mean:.3} m");
        }
        // (stone, index into dump.stones)
        let mut inventory: Vec<(WallStone, usize)> = stones
            .into_iter()
            .map(|s| {
                let k = dump.stones.iter().position(|d| d.id == s.id).unwrap_or(0);
                (s, k)
            })
            .collect();
        // the truth twins of the stones planned so far (recon variant's check)
        let mut truth_wall: Vec<PlacedWallStone> = Vec::new();
        let mut ports = PlannerPorts::new(IcpAlign::default());
        let (mut placed, mut calls, t0) = (0usize, 0usize, Instant::now());
        let mut stop = String::from("inventory empty");
        while !inventory.is_empty() && calls < max_calls {
            calls += 1;
            let ws: Vec<WallStone> = inventory.iter().map(|(s, _)| s.clone()).collect();
            let t = Instant::now();
            let plan = match plan_next_stone(&target, &as_built, &ws, &cfg, &mut ports) {
                Ok(p) => p,
                Err(e) => {
                    stop = format!("planner error: {e}");
                    break;
                }
            };
            let secs = t.elapsed().as_secs_f64();
            let chosen = plan
                .stone
                .filter(|_| plan.status == WallPlanStatus::Planned);
            let Some(idx) = chosen else {
                stop = format!(
                    "no solution: {} [{}]",
                    plan.reason,
                    outcome_summary(&plan.candidates)
                );
                println!("{v}: call {calls} ({secs:.0} s): {stop}");
                break;
            };
            let (stone, k) = inventory.remove(idx);
            let mut line = format!(
                "{v}: call {calls} ({secs:.0} s): {} at ({:.2}, {:.2}, {:.2})",
                stone.id,
                plan.t_world_stone.translation.vector.x,
                plan.t_world_stone.translation.vector.y,
                plan.t_world_stone.translation.vector.z
            );
            if v.starts_with("recon")
                && let Some(Some(tw)) = truth_stones.get(k)
            {
                truth_wall.push(PlacedWallStone {
                    stone: tw.clone(),
                    t_world_stone: plan.t_world_stone,
                });
                let ab = AsBuilt {
                    terrain: as_built.terrain.clone(),
                    placed: truth_wall.clone(),
                };
                if let Ok(st) = settle_wall(&ab, &cfg, 2.0) {
                    line.push_str(&format!(
                        "; truth at plan moves {:.3} m (wall max {:.3} m)",
                        st.displacement.last().copied().unwrap_or(f64::NAN),
                        st.max_displacement
                    ));
                }
            }
            // session 14: the planned wall itself (these meshes, this terrain) settled for
            // 2 s in the planner's physics: per stone its move (mm) and how far its lowest
            // vertex is above the terrain map (mm; ~0 = it rests on the ground)
            let mut with_new = as_built.clone();
            with_new.placed.push(PlacedWallStone {
                stone: stone.clone(),
                t_world_stone: plan.t_world_stone,
            });
            if let Ok(st) = settle_wall(&with_new, &cfg, 2.0) {
                let per: Vec<String> = with_new
                    .placed
                    .iter()
                    .zip(&st.displacement)
                    .map(|(p, d)| {
                        let gap = p
                            .stone
                            .mesh()
                            .vertices
                            .iter()
                            .map(|v| {
                                let w = p.t_world_stone * v;
                                w.z - with_new.terrain.height_at(w.x, w.y)
                            })
                            .fold(f64::INFINITY, f64::min);
                        format!(
                            "{} {:.1} mm (ground gap {:.1} mm)",
                            p.stone.id,
                            d * 1e3,
                            gap * 1e3
                        )
                    })
                    .collect();
                line.push_str(&format!("; wall at plan, 2 s: {}", per.join(", ")));
                // two more 2 s runs, each from the last one's end poses (fresh world, at
                // rest): a creep moves each time, a restart transient dies out
                let mut again = with_new.clone();
                let mut last = st;
                for run in 2..4 {
                    for (p, t) in again.placed.iter_mut().zip(&last.poses) {
                        p.t_world_stone = *t;
                    }
                    let Ok(next) = settle_wall(&again, &cfg, 2.0) else {
                        break;
                    };
                    line.push_str(&format!(
                        "; run {run} max {:.1} mm",
                        next.max_displacement * 1e3
                    ));
                    last = next;
                }
            }
            println!("{line}");
            as_built.placed.push(PlacedWallStone {
                stone,
                t_world_stone: plan.t_world_stone,
            });
            placed += 1;
        }
        println!(
            "{v}: placed {placed} of {} in {calls} calls, {:.0} s; stopped: {stop}",
            dump.stones.len(),
            t0.elapsed().as_secs_f64()
        );
    }
}
