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
//!
//! Session 22: ingredients join with `+` (`truth-meshes+anchored`); `anchored` /
//! `unanchored` = every / no placed stone a fixed body (the mission's default `--anchor all`
//! anchors every placed stone; dumps before session 22 do not record it, so they replay
//! unanchored unless told); `settle-as-built`, `credit`, `contact-start`, `budgetN`,
//! `physN`, `roundsN`, `rescueN`, `finalN` (long checks), `extendS`, `finalmoveM`,
//! `finalcreepV`, `restspeedV`, `robustN` set the planner option of that name; `ptolM` (session
//! 34) builds the stones with that physics-shape tolerance (m; 0 = the full hull); `drop-movedD` leaves out the placed
//! stones whose believed pose is more than D m from the truth (diagnosis), `drop-indexK` the
//! placed stone K of the dump (a control); `norecycle`
//! runs the whole-wall checks without the rough-terrain contact recycling. `--check-budget N`
//! sets the mission's `wall_check_budget` for every variant (dumps before session 22 do not
//! record it); `--verbose` prints the wall alone's largest moves and the candidates that
//! reached the whole-wall check or did not come to rest.
//!
//! Session 24: `--classes` prints why the simulated candidates did not come to rest (fell /
//! slid / not at rest in time) and which geometric check rejected the fitted poses and by how
//! much; `rolldampD`, `rolltimeS`, `rollN` set `roll_damping`, `roll_time`, `roll_candidates`.

use std::time::Instant;

use drystone_planner::wall::{
    AsBuilt, CandidateOutcome, CandidateReport, DefaultPorts, WallConfig, WallPorts, WallStone,
    plan_next_stone,
};
use mission_sim::adapters::IcpAlign;
use wall_mission::replay::{PlanDump, ReplayInputs};
use wall_mission::{PlannerPorts, outcome_summary, target_from_mesh};

/// A built request: the as-built state, the inventory and the notes of [`PlanDump::request`].
type Request = (AsBuilt, Vec<WallStone>, Vec<String>);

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
    let check_budget: Option<usize> = args
        .iter()
        .position(|a| a == "--check-budget")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok());
    let verbose = args.iter().any(|a| a == "--verbose");
    let classes = args.iter().any(|a| a == "--classes");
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
    if let Some(b) = check_budget {
        println!(
            "check budget override: {b} (dumped: {:?})",
            dump.wall_check_budget
        );
    }
    let mut built: Option<(ReplayInputs, Request)> = None;
    for v in &variants {
        let mut mc = dump.mission_config();
        if let Some(b) = check_budget {
            mc.wall_check_budget = b;
        }
        // a variant is one or more ingredients joined by '+', applied in order
        let mut setup = (ReplayInputs::default(), mc, true);
        let mut bad = None;
        for part in v.split('+') {
            if let Err(e) = apply(part, &mut setup, &mc) {
                bad = Some(e);
                break;
            }
        }
        if let Some(e) = bad {
            eprintln!("{v}: {e}");
            continue;
        }
        let (inputs, cfg, icp) = setup;
        // variants that change only the config share the built request (session 33: the
        // stones' set-up is most of a replay's time)
        if built.as_ref().is_none_or(|(i, _)| *i != inputs) {
            built = match dump.request(inputs) {
                Ok(r) => Some((inputs, r)),
                Err(e) => {
                    println!("{v}: {e}");
                    None
                }
            };
        }
        let Some((_, (as_built, stones, notes))) = &built else {
            continue;
        };
        for n in notes {
            println!("{v}: {n}");
        }
        let mut icp_ports = PlannerPorts::new(IcpAlign::default());
        let ports: &mut dyn WallPorts = if icp {
            &mut icp_ports
        } else {
            &mut DefaultPorts
        };
        if verbose && !as_built.placed.is_empty() {
            print_wall_alone(v, as_built, &cfg);
        }
        let t0 = Instant::now();
        let r = plan_next_stone(&target, as_built, stones, &cfg, ports);
        let s = t0.elapsed().as_secs_f64();
        match r {
            Ok(p) => {
                let st = &p.status;
                println!(
                    "{v}: {st:?} in {s:.1} s; stone {:?}; fitted {}, geometric ok {}, simulated {}; reason: {}",
                    p.stone.map(|k| stones[k].id.clone()),
                    p.stats.fitted,
                    p.stats.geometric_ok,
                    p.stats.simulated,
                    p.reason
                );
                println!("{v}: outcomes {}", outcome_summary(&p.candidates));
                let t = p.t_world_stone.translation.vector;
                let q = p.t_world_stone.rotation.coords;
                println!(
                    "{v}: chosen cost {:.9} at ({:.6}, {:.6}, {:.6}) q ({:.6}, {:.6}, {:.6}, {:.6}); ICP calls {}",
                    p.terms.total,
                    t.x,
                    t.y,
                    t.z,
                    q.x,
                    q.y,
                    q.z,
                    q.w,
                    icp_ports.align_calls()
                );
                if verbose {
                    print_checked(v, &p.candidates, stones);
                }
                if classes {
                    print_classes(v, &p, &cfg);
                }
            }
            Err(e) => println!("{v}: error {e} after {s:.1} s"),
        }
    }
}

/// Applies one ingredient of a variant to (inputs, config, ICP port on).
fn apply(
    part: &str,
    (inputs, cfg, icp): &mut (ReplayInputs, WallConfig, bool),
    mc: &WallConfig,
) -> Result<(), String> {
    let d = WallConfig::default();
    let num = |prefix: &str| -> Result<f64, String> {
        part[prefix.len()..]
            .parse::<f64>()
            .map_err(|e| format!("{part}: {e}"))
    };
    match part {
        "mission" => {}
        "defaults" => *cfg = d,
        // one of the mission's two overrides at a time
        "phys12" => cfg.max_physics_candidates = d.max_physics_candidates,
        "wrot0" => cfg.w_rotation = d.w_rotation,
        "truth-meshes" => {
            inputs.truth_placed = true;
            inputs.truth_inventory = true;
        }
        "truth-placed" => inputs.truth_placed = true,
        "truth-inventory" => inputs.truth_inventory = true,
        "truth-poses" => inputs.truth_placed_poses = true,
        "truth-ground" => inputs.truth_ground = true,
        "hulls" => inputs.hulls = true,
        "no-icp" => *icp = false,
        "standalone" => {
            inputs.truth_placed = true;
            inputs.truth_inventory = true;
            inputs.truth_ground = true;
            *cfg = d;
            *icp = false;
        }
        // session 22: the placed stones anchored (fixed bodies) as the mission's default
        // `--anchor all` has them, or none anchored
        "anchored" => inputs.anchor = Some(true),
        "unanchored" => inputs.anchor = Some(false),
        "settle-as-built" => cfg.settle_as_built = true,
        "credit" => cfg.final_check_credit = true,
        "contact-start" => cfg.contact_start = true,
        "mission-cfg" => *cfg = *mc,
        s if s.starts_with("drop-index") => inputs.drop_index = Some(num("drop-index")? as usize),
        s if s.starts_with("drop-moved") => inputs.drop_moved = Some(num("drop-moved")?),
        "norecycle" => cfg.rough_check_recycling = 0.0,
        s if s.starts_with("robust") => cfg.robust_variants = num("robust")? as usize,
        s if s.starts_with("smooth") => inputs.smooth = s[6..].parse().unwrap_or(10),
        s if s.starts_with("budget") => cfg.wall_check_budget = num("budget")? as usize,
        s if s.starts_with("phys") => cfg.max_physics_candidates = num("phys")? as usize,
        s if s.starts_with("rounds") => cfg.max_physics_rounds = num("rounds")? as usize,
        s if s.starts_with("rescue") => cfg.rescue_budget = num("rescue")? as usize,
        s if s.starts_with("extend") => cfg.settle_extend = num("extend")?,
        s if s.starts_with("rolldamp") => cfg.roll_damping = num("rolldamp")?,
        s if s.starts_with("rolltime") => cfg.roll_time = num("rolltime")?,
        s if s.starts_with("roll") => cfg.roll_candidates = num("roll")? as usize,
        s if s.starts_with("finalmove") => cfg.max_final_move = num("finalmove")?,
        s if s.starts_with("finalcreep") => cfg.max_final_creep = num("finalcreep")?,
        s if s.starts_with("restspeed") => cfg.rest_speed = num("restspeed")?,
        s if s.starts_with("final") => cfg.final_check_candidates = num("final")? as usize,
        // session 34: the physics shapes' tolerance hull (m; 0 = the full hull)
        s if s.starts_with("ptol") => inputs.physics_tolerance = Some(num("ptol")?),
        // session 33: ICP for the N cheapest geometric survivors (0 = all)
        s if s.starts_with("align") => cfg.align_candidates = num("align")? as usize,
        other => return Err(format!("unknown variant ingredient {other}")),
    }
    Ok(())
}

/// The believed wall settled alone (2 s and the long check's time): its largest moves.
fn print_wall_alone(v: &str, as_built: &AsBuilt, cfg: &WallConfig) {
    let anchored = as_built
        .placed
        .iter()
        .filter(|p| p.stone.is_anchored())
        .count();
    for secs in [cfg.settle_time, cfg.final_check_time] {
        match drystone_planner::wall::settle_wall(as_built, cfg, secs) {
            Ok(st) => {
                let mut idx: Vec<usize> = (0..st.displacement.len()).collect();
                idx.sort_by(|&a, &b| st.displacement[b].total_cmp(&st.displacement[a]));
                let top: Vec<String> = idx
                    .iter()
                    .take(3)
                    .map(|&k| format!("{} {:.3}", as_built.placed[k].stone.id, st.displacement[k]))
                    .collect();
                println!(
                    "{v}: wall alone {secs:.1} s ({anchored} of {} anchored): largest moves {}",
                    as_built.placed.len(),
                    top.join(", ")
                );
            }
            Err(e) => println!("{v}: wall alone {secs:.1} s: {e}"),
        }
    }
}

/// The candidates that reached the whole-wall check or failed their settle: one line each.
fn print_checked(v: &str, cands: &[CandidateReport], stones: &[WallStone]) {
    let mut unsettled = 0;
    for c in cands {
        let id = stones.get(c.stone).map_or("?", |s| s.id.as_str());
        match c.outcome {
            CandidateOutcome::WallMoved(m, s) => println!(
                "{v}:   {id} {:?}{} wall-moved {m:.3} m {s:.4} m/s at ({:.2}, {:.2}, {:.2}) cost {:.3} margin {:?}",
                c.route,
                if c.physics_support { "+ps" } else { "" },
                c.t_world_stone.translation.x,
                c.t_world_stone.translation.y,
                c.t_world_stone.translation.z,
                c.terms.total,
                c.margin.map(|m| (m * 1000.0).round() / 1000.0),
            ),
            CandidateOutcome::Chosen | CandidateOutcome::Feasible => println!(
                "{v}:   {id} {:?} {:?} cost {:.3}",
                c.route, c.outcome, c.terms.total
            ),
            CandidateOutcome::Unsettled(m, r, s) => {
                unsettled += 1;
                if unsettled <= 8 {
                    println!(
                        "{v}:   {id} {:?}{} unsettled {m:.3} m {:.1} deg {s:.3} m/s",
                        c.route,
                        if c.physics_support { "+ps" } else { "" },
                        r.to_degrees()
                    );
                }
            }
            _ => {}
        }
    }
}

/// Session 24 (`--classes`): why the simulated candidates of the last rim band did not come
/// to rest, and which geometric check rejected the fitted poses and by how much.
fn print_classes(v: &str, p: &drystone_planner::wall::WallPlan, cfg: &WallConfig) {
    let q = |x: &mut Vec<f64>| -> String {
        if x.is_empty() {
            return "-".into();
        }
        x.sort_by(f64::total_cmp);
        let at = |f: f64| x[((x.len() - 1) as f64 * f).round() as usize];
        format!(
            "p10 {:.3} / median {:.3} / p90 {:.3}",
            at(0.1),
            at(0.5),
            at(0.9)
        )
    };
    // unsettled: fell (rotated > 20 deg or moved > 0.25 m), slid (moved or rotated beyond
    // the limits, less than that), not at rest in time (within the move / rotation limits,
    // speed above rest_speed); near = moved <= 2 x max_settle_move, rotated <= 2 x the
    // rotation limit and speed <= 5 x rest_speed
    let mut n = [[0usize; 4]; 2];
    let (mut mv, mut rot, mut sp, mut inside) = (vec![], vec![], vec![], vec![]);
    for c in &p.candidates {
        if let CandidateOutcome::Unsettled(m, r, s) = c.outcome {
            let k = usize::from(c.physics_support);
            let class = if r > 20f64.to_radians() || m > 0.25 {
                0
            } else if m > cfg.max_settle_move || r > cfg.max_settle_rotation {
                1
            } else {
                2
            };
            n[k][class] += 1;
            if m <= 2.0 * cfg.max_settle_move
                && r <= 2.0 * cfg.max_settle_rotation
                && s <= 5.0 * cfg.rest_speed
            {
                n[k][3] += 1;
            }
            mv.push(m);
            rot.push(r.to_degrees());
            sp.push(s);
            if let Some(d) = c.fit_support.and_then(|f| f.com_inside_m) {
                inside.push(d);
            }
        }
    }
    for (k, name) in ["geometric survivors", "physics-support fits"]
        .iter()
        .enumerate()
    {
        println!(
            "{v}: classes unsettled {name}: fell {} / slid {} / not at rest in time {} (near a rest {})",
            n[k][0], n[k][1], n[k][2], n[k][3]
        );
    }
    println!("{v}: classes unsettled move m {}", q(&mut mv));
    println!("{v}: classes unsettled rotation deg {}", q(&mut rot));
    println!("{v}: classes unsettled speed m/s {}", q(&mut sp));
    println!(
        "{v}: classes unsettled CoM inside touching polygon m {}",
        q(&mut inside)
    );
    let (mut out, mut dh, mut top_y, mut top_z, mut touch) =
        (vec![], vec![], vec![], vec![], vec![]);
    let mut ends = 0usize;
    for c in &p.candidates {
        match c.outcome {
            CandidateOutcome::OutsideTarget(d) => out.push(d),
            CandidateOutcome::DepthRatio(r) => dh.push(r),
            CandidateOutcome::TopNormal(y, z) => {
                top_y.push(y);
                top_z.push(z);
            }
            CandidateOutcome::NoSupport(t) => touch.push(t as f64),
            CandidateOutcome::BeyondEnds => ends += 1,
            _ => {}
        }
    }
    println!(
        "{v}: classes geometric: OutsideTarget {} (m {}), BeyondEnds {ends}, DepthRatio {} (d/h {}), TopNormal {} (e_y.n {}; e_z.n {}), NoSupport {} (touching vertices {})",
        out.len(),
        q(&mut out.clone()),
        dh.len(),
        q(&mut dh.clone()),
        top_y.len(),
        q(&mut top_y),
        q(&mut top_z),
        touch.len(),
        q(&mut touch.clone()),
    );
    let st = &p.stats;
    println!(
        "{v}: classes stats: physics_support {}, rolled {}, start raised {} (max {:.3} m), lowered {} (max {:.3} m), feasible {}, wall checks {}",
        st.physics_support,
        st.rolled,
        st.start_raised,
        st.start_raised_max,
        st.start_lowered,
        st.start_lowered_max,
        st.feasible,
        st.wall_checks
    );
}
