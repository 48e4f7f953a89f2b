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
//!     [--variants recon,truth] [--max N] [--planner key=value,...] [--scans DIR]
//!     [--max-unmeasured-support F] [--support-replans N] [--unmeasured-support-anywhere]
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
//! the reconstruction was planned to rest. With it, "contact:" gives the reconstruction's
//! error where it touches its support at the plan (`contact_error`); with `--scans DIR` (the
//! same mission's `WALL_MISSION_DUMP_SCAN` folder) it also says what made that surface.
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
    // spin scans of the same mission (`WALL_MISSION_DUMP_SCAN`), for the contact check
    let scans = opt("--scans");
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
    // session 15: `WallStone::new` centres each mesh at its own centre of mass, so the true
    // stone's frame is not the reconstruction's: the true mesh sits at `truth_offsets[k]`
    // (its CoM minus the reconstruction's, model frame) in the reconstruction's centred
    // frame. Before, the truth was placed with its CoM at the reconstruction's, shifted by
    // that offset against where the rigid grasp really puts it.
    let truth_offsets: Vec<Option<nalgebra::Vector3<f64>>> = dump
        .stones
        .iter()
        .map(|d| {
            let com = |m: &wall_mission::replay::DumpMesh| {
                mission_sim::mesh::Mesh::new(m.points(), m.triangles.clone())
                    .and_then(|m| m.mass_properties(wall_mission::DENSITY))
                    .ok()
                    .map(|p| p.com.coords)
            };
            Some(com(d.truth.as_ref()?)? - com(&d.believed)?)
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
    // the spin scans by dump stone (`--scans`), for the contact check and the rule below
    let frames: Vec<Option<ScanFrame>> = dump
        .stones
        .iter()
        .map(|d| {
            let dir = scans.as_deref()?;
            scan_frame(dir, &d.id, d.truth.as_ref()?)
        })
        .collect();
    // `--max-unmeasured-support F`: the mission's rule of the same name (needs `--scans`)
    let max_unmeasured: Option<f64> = opt("--max-unmeasured-support").and_then(|s| s.parse().ok());
    // `--unmeasured-support-anywhere`: count the unseen bottom too (default: only within
    // 0.2 m of the gripper boxes, the mission's default)
    let near_gripper = (!args.iter().any(|a| a == "--unmeasured-support-anywhere")).then_some(0.2);
    let support_replans: usize = opt("--support-replans")
        .and_then(|s| s.parse().ok())
        .unwrap_or(2);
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
            let mut plan = match plan_next_stone(&target, &as_built, &ws, &cfg, &mut ports) {
                Ok(p) => p,
                Err(e) => {
                    stop = format!("planner error: {e}");
                    break;
                }
            };
            // the mission's `max_unmeasured_support` rule: index map into `inventory`
            let mut map: Vec<usize> = (0..inventory.len()).collect();
            if let Some(max_f) = max_unmeasured {
                let mut first: Option<(drystone_planner::wall::WallPlan, Vec<usize>)> = None;
                let mut excluded: Vec<usize> = Vec::new();
                loop {
                    let verdict = plan
                        .stone
                        .filter(|_| plan.status == WallPlanStatus::Planned)
                        .and_then(|i| map.get(i).copied())
                        .and_then(|j| {
                            let (st, k) = &inventory[j];
                            let f = frames.get(*k)?.as_ref()?;
                            wall_mission::unmeasured_support(
                                &st.mesh().vertices,
                                &f.measured,
                                &plan.t_world_stone,
                                &as_built,
                                0.02,
                                0.06,
                                near_gripper.map(|n| (&f.boxes[..], n)),
                            )
                            .ok()
                            .map(|c| (j, c))
                        });
                    let Some((j, c)) = verdict.filter(|(_, c)| c.unmeasured_fraction() > max_f)
                    else {
                        if plan.status != WallPlanStatus::Planned
                            && let Some((p0, m0)) = first.take()
                        {
                            plan = p0;
                            map = m0;
                        }
                        break;
                    };
                    println!(
                        "{v}: call {calls}: {} set aside ({} of {} contact samples unmeasured)",
                        inventory[j].0.id, c.unmeasured, c.contact
                    );
                    excluded.push(j);
                    let m: Vec<usize> = (0..inventory.len())
                        .filter(|i| !excluded.contains(i))
                        .collect();
                    if excluded.len() > support_replans || m.is_empty() {
                        if let Some((p0, m0)) = first.take() {
                            plan = p0;
                            map = m0;
                        }
                        break;
                    }
                    let sub: Vec<WallStone> = m.iter().map(|&i| inventory[i].0.clone()).collect();
                    let Ok(next) = plan_next_stone(&target, &as_built, &sub, &cfg, &mut ports)
                    else {
                        if let Some((p0, m0)) = first.take() {
                            plan = p0;
                            map = m0;
                        }
                        break;
                    };
                    let prev = std::mem::replace(&mut plan, next);
                    let prev_map = std::mem::replace(&mut map, m);
                    if first.is_none() {
                        first = Some((prev, prev_map));
                    }
                }
            }
            let secs = t.elapsed().as_secs_f64();
            let chosen = plan
                .stone
                .filter(|_| plan.status == WallPlanStatus::Planned)
                .and_then(|i| map.get(i).copied());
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
                let off = truth_offsets.get(k).copied().flatten().unwrap_or_default();
                let t_truth = plan.t_world_stone * nalgebra::Translation3::from(off);
                truth_wall.push(PlacedWallStone {
                    stone: tw.clone(),
                    t_world_stone: t_truth,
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
                let scan = frames.get(k).and_then(Option::as_ref);
                for (label, region) in [("anywhere", None), ("near gripper", Some(0.2))] {
                    if let Some(c) = scan.and_then(|f| {
                        wall_mission::unmeasured_support(
                            &stone.mesh().vertices,
                            &f.measured,
                            &plan.t_world_stone,
                            &as_built,
                            0.02,
                            0.06,
                            region.map(|n| (&f.boxes[..], n)),
                        )
                        .ok()
                    }) {
                        line.push_str(&format!(
                            "; support unmeasured {label} {} of {} ({:.2})",
                            c.unmeasured,
                            c.contact,
                            c.unmeasured_fraction()
                        ));
                    }
                }
                line.push_str(&format!(
                    "; {}",
                    contact_error(&stone, tw, &off, &plan.t_world_stone, &as_built, scan)
                ));
                // session 15: where the true stone's centre of mass lies against the
                // reconstruction's (world frame at the plan pose; the planner judged the
                // balance with the reconstruction's) and the volume ratio truth / recon
                let vol = |m: &StoneMesh| {
                    mission_sim::mesh::Mesh::new(m.vertices.clone(), m.triangles.clone())
                        .and_then(|m| m.mass_properties(wall_mission::DENSITY))
                        .ok()
                        .map(|p| p.volume)
                };
                let d = plan.t_world_stone.rotation * off;
                line.push_str(&format!(
                    "; CoM truth - recon (world) ({:+.3}, {:+.3}, {:+.3}) m, horizontal {:.3} m, volume truth/recon {:.2}",
                    d.x,
                    d.y,
                    d.z,
                    d.xy().norm(),
                    vol(tw.mesh()).unwrap_or(f64::NAN) / vol(stone.mesh()).unwrap_or(f64::NAN)
                ));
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

/// One inventory stone's spin scan (`WALL_MISSION_DUMP_SCAN` file `scan-NNN.json` of
/// `invNNN`): the scan and the gripper boxes in the model frame (the TCP frame of the spin
/// scan shifted by the reconstruction's CoM, found from the dumped true mesh, which is in
/// both frames).
struct ScanFrame {
    tree: icp_slam::PointTree,
    boxes: Vec<(nalgebra::Point3<f64>, nalgebra::Point3<f64>)>,
    hull: Vec<(nalgebra::Vector3<f64>, f64)>,
    /// The scan thinned to 3 cm (the mission's `InventoryStone::measured`).
    measured: Vec<nalgebra::Point3<f64>>,
}

fn scan_frame(
    dir: &str,
    id: &str,
    truth_model: &wall_mission::replay::DumpMesh,
) -> Option<ScanFrame> {
    let n: usize = id.strip_prefix("inv")?.parse().ok()?;
    let text = std::fs::read_to_string(format!("{dir}/scan-{n:03}.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    let t_tcp = wall_mission::points_from_json(&v["truth_tcp"]["vertices"]);
    let t_model = truth_model.points();
    // model = TCP − CoM: a pure shift
    let shift = t_model.first()? - t_tcp.first()?;
    let cloud: Vec<_> = wall_mission::points_from_json(&v["points"])
        .iter()
        .map(|p| p + shift)
        .collect();
    let boxes = v["gripper_boxes_tcp"]
        .as_array()?
        .iter()
        .filter_map(|b| {
            let c = wall_mission::points_from_json(b);
            if c.len() != 8 {
                return None;
            }
            let (lo, hi) = mission_sim::sensors::corner_bounds(&c);
            Some((lo + shift, hi + shift))
        })
        .collect();
    Some(ScanFrame {
        measured: pcseg::filters::voxel_grid(&cloud, 0.03, 1).ok()?.0,
        hull: wall_mission::hull_halfspaces(&cloud).ok()?,
        tree: icp_slam::PointTree::new(&cloud).ok()?,
        boxes,
    })
}

/// Signed distance of `p` from a convex hull given by its face planes (positive outside;
/// exact inside, a lower bound outside).
fn hull_offset(planes: &[(nalgebra::Vector3<f64>, f64)], p: &nalgebra::Point3<f64>) -> f64 {
    planes
        .iter()
        .map(|(n, d)| n.dot(&p.coords) - d)
        .fold(f64::NEG_INFINITY, f64::max)
}

/// The recon-vs-truth error where the planned stone touches its support: samples of the
/// reconstruction's hull (what the planner's physics simulates) that lie within 2 cm of the
/// terrain map or of another placed stone's hull, their offset from the true stone's hull at
/// the same pose (positive: the reconstruction reaches past the true stone, which then
/// hangs or tips), and for the ones more than 2 cm out, what made that surface: the scan
/// (a point within 6 cm), the hole fill under the gripper (within 0.2 m of a gripper box),
/// the scan-hull clip (on a face of the scan's hull) or another gap.
fn contact_error(
    recon: &WallStone,
    truth: &WallStone,
    truth_offset: &nalgebra::Vector3<f64>,
    t: &nalgebra::Isometry3<f64>,
    as_built: &AsBuilt,
    scan: Option<&ScanFrame>,
) -> String {
    use mission_sim::mesh::Mesh;
    let hull = |v: &[nalgebra::Point3<f64>]| Mesh::convex_hull(v).ok();
    // the true mesh in the reconstruction's centred frame
    let truth_v: Vec<_> = truth
        .mesh()
        .vertices
        .iter()
        .map(|p| p + truth_offset)
        .collect();
    let (Some(rh), Some(th)) = (hull(&recon.mesh().vertices), hull(&truth_v)) else {
        return "contact: no hull".into();
    };
    let Ok(tplanes) = wall_mission::hull_halfspaces(&th.vertices) else {
        return "contact: no truth planes".into();
    };
    let others = wall_mission::placed_hull_halfspaces(as_built);
    let samples = mission_sim::field::sample_surface(&rh, 0.02);
    let (mut n_contact, mut worst, mut sum) = (0usize, f64::NEG_INFINITY, 0.0);
    let mut kinds = [0usize; 4]; // scan, fill, clip, gap
    let mut lowest_r = f64::INFINITY;
    for p in &samples {
        let w = t * p;
        lowest_r = lowest_r.min(w.z - as_built.terrain.height_at(w.x, w.y));
        let ground = w.z - as_built.terrain.height_at(w.x, w.y) < 0.02;
        let stone = others.iter().any(|pl| hull_offset(pl, &w) < 0.02);
        if !(ground || stone) {
            continue;
        }
        n_contact += 1;
        let off = hull_offset(&tplanes, p);
        worst = worst.max(off);
        sum += off;
        if off > 0.02
            && let Some(s) = scan
        {
            let k = if s.tree.nearest(p).1.sqrt() < 0.06 {
                0
            } else if s
                .boxes
                .iter()
                .any(|(lo, hi)| (0..3).all(|k| p[k] >= lo[k] - 0.2 && p[k] <= hi[k] + 0.2))
            {
                1
            } else if hull_offset(&s.hull, p) > -0.005 {
                2
            } else {
                3
            };
            kinds[k] += 1;
        }
    }
    let lowest_t = truth_v
        .iter()
        .map(|v| {
            let w = t * v;
            w.z - as_built.terrain.height_at(w.x, w.y)
        })
        .fold(f64::INFINITY, f64::min);
    // the other way: the true stone where it sinks into the map or a neighbour (the recon
    // was too small there); the deepest such sample, and where it is in the spin scan
    let Ok(rplanes) = wall_mission::hull_halfspaces(&rh.vertices) else {
        return "contact: no recon planes".into();
    };
    let (tmin, tmax) = th
        .vertices
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.x), b.max(p.x))
        });
    let mut sink: Option<(f64, f64, nalgebra::Point3<f64>)> = None; // (depth, past recon, p)
    let mut n_sink = 0usize;
    for p in mission_sim::field::sample_surface(&th, 0.02) {
        let w = t * p;
        let depth = (as_built.terrain.height_at(w.x, w.y) - w.z).max(
            others
                .iter()
                .map(|pl| -hull_offset(pl, &w))
                .fold(f64::NEG_INFINITY, f64::max),
        );
        if depth > 0.01 {
            n_sink += 1;
            if sink.is_none_or(|s| depth > s.0) {
                sink = Some((depth, hull_offset(&rplanes, &p), p));
            }
        }
    }
    let sink_s = match sink {
        None => "none".to_string(),
        Some((d, past, p)) => {
            let at = scan.map_or_else(String::new, |s| {
                let gd = s
                    .boxes
                    .iter()
                    .map(|(lo, hi)| {
                        (0..3)
                            .map(|k| (lo[k] - p[k]).max(p[k] - hi[k]).max(0.0).powi(2))
                            .sum::<f64>()
                            .sqrt()
                    })
                    .fold(f64::INFINITY, f64::min);
                format!(
                    ", nearest scan point {:.3} m, gripper box {:.3} m, scan hull {:+.3} m",
                    s.tree.nearest(&p).1.sqrt(),
                    gd,
                    hull_offset(&s.hull, &p)
                )
            });
            format!(
                "{n_sink} samples, deepest {d:.3} m, {past:+.3} m past the recon hull, at tool-axis fraction {:.2} (0 bottom, 1 top as held){at}",
                (p.x - tmin) / (tmax - tmin).max(1e-9)
            )
        }
    };
    format!(
        "contact: {n_contact} of {} recon-hull samples, recon past truth max {:.3} m mean {:+.3} m; of > 2 cm: scan {} fill {} clip {} gap {}; lowest above map recon {:+.3} truth {:+.3} m; truth sinks: {sink_s}",
        samples.len(),
        worst,
        sum / n_contact.max(1) as f64,
        kinds[0],
        kinds[1],
        kinds[2],
        kinds[3],
        lowest_r,
        lowest_t
    )
}
