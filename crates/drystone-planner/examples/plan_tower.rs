//! Tower pose search on fixture limestones, with placement noise, judged by rapier.
//!
//! `cargo run --release -p drystone-planner --example plan_tower -- --runs 20 --seed 1`
//!
//! Setup (as §6.4): a pool of `--pool` (6) limestones is drawn once from
//! fixtures/stones/limestones by `--pool-seed` (0); every run draws `--stones` (4) of the
//! pool, each lying on a random stable face with a random yaw (its "detected"
//! orientation), and stacks them greedily: at every level the planner chooses the stone
//! and pose among the remaining ones. Each chosen pose is placed with noise (`--noise-mm`
//! 2 mm in a random direction, `--noise-deg` 1° about a random axis, released 1 mm high)
//! and judged by [`tower_stands`] with the default [`StandCriterion`] (3 s, every stone
//! dynamic: no stone moves > 10 mm or turns > 5°, all at rest at the end). A run counts
//! as "all four" when every placement stood and a final 5 s settle of the whole tower
//! moves no stone more than 5 mm / 2°.
//!
//! Other flags: `--set limestones_bedded` (fixture set, default `limestones`),
//! `--contact-hz HZ` (rapier contact natural frequency; overrides the default session-6
//! rule `--contact-matched 1`: f = 0.125 · solver_iterations / dt = 240 Hz, see README),
//! `--face-quads 0|1`,
//! `--rest-window S` (the judge's at-rest window, default 1 s; 0 = the pre-session-6 test of
//! rapier's end velocity ≤ 5 mm/s), `--only-runs 3,7` (run only these run indices; each run's draws depend only on `--seed`
//! and the index), `--trace-failures 1` (print the settle of every failed judgement over
//! time, session 6), `--rapier-sweep 1 [--sweep-quads 1]` (the rapier-setting sweep on the five fixture seats of
//! `tests/tower_seats.rs`, session 5), `--ids l004,l007,...` (explicit pool), `--threads N` (rayon pool), `--friction`, `--n-local`, `--n-face-seeds`,
//! `--w-top`, `--noise-trials`, `--verify-seconds`, `--com-margin`, `--n-seat-seeds`,
//! `--w-margin`, `--top-tilt-deg`, `--analyse 1` (analytic bound of every 4-stone tower:
//! no simulation),
//! `--check-last-support 0|1`, `--dissertation 1` (Table 6.1 search only: no face or seat seeds, no margin term,
//! no look-ahead, no settling or noise checks).
//!
//! Prints one JSON object: {runs, all_four_fraction, seconds_per_stone_median (wall),
//! cpu_seconds_per_stone_median (process CPU, all threads), per_run}.

mod common;

use std::time::Instant;

use drystone_planner::tower::seed::{bottleneck, rest_states};
use drystone_planner::tower::{
    PlacedStone, StandCriterion, TowerConfig, TowerState, TowerStone, perturb_pose,
    search_tower_pose, settle_trace, top_support, tower_stands,
};
use nalgebra::{UnitQuaternion, Vector3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn arg(args: &[String], name: &str, default: f64) -> f64 {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// CPU time (user + system, s) of the whole process, all threads, from /proc/self/stat
/// (Linux; clock ticks of 10 ms). `None` elsewhere. Wall time on a loaded 2-core machine
/// says little about the search itself; this is what `cpu_seconds_per_stone_*` report.
fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // fields after the parenthesised command name; utime, stime are fields 14, 15
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = f.get(11)?.parse().ok()?;
    let stime: f64 = f.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

fn median_or_none(v: &mut [f64]) -> Option<f64> {
    (!v.is_empty()).then(|| median(v))
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        0.0
    } else if v.len() % 2 == 1 {
        v[v.len() / 2]
    } else {
        (v[v.len() / 2 - 1] + v[v.len() / 2]) / 2.0
    }
}

/// A "detected" orientation: the stone lying on one of its stable hull faces, random yaw.
fn lying_orientation(s: &TowerStone, rng: &mut ChaCha8Rng) -> UnitQuaternion<f64> {
    let stable: Vec<_> = s.faces.iter().filter(|f| f.com_margin > 2e-3).collect();
    let down = stable
        .get(rng.random_range(0..stable.len().clamp(1, 3)))
        .and_then(|f| UnitQuaternion::rotation_between(&f.normal, &-Vector3::z()))
        .unwrap_or_else(UnitQuaternion::identity);
    let yaw = UnitQuaternion::from_axis_angle(
        &Vector3::z_axis(),
        rng.random_range(0.0..std::f64::consts::TAU),
    );
    yaw * down
}

/// The analytic bound of every tower: the best smallest seat margin over all orders and
/// rest faces of its stones (convex hulls: a contact polygon lies inside the lower stone's
/// top face, so its inradius bounds the margin). Prints, for every 4-stone subset of the
/// inventory and for the runs of pool seeds 0..20 as `main` draws them, how many admit a
/// margin of at least 1, 2, 3, 5 mm.
fn analyse(
    inv: &[TowerStone],
    cfg: &TowerConfig,
    k: usize,
    pool_size: usize,
    seed: u64,
    runs: usize,
) {
    let states: Vec<_> = inv
        .iter()
        .map(|s| rest_states(s, cfg.top_max_tilt))
        .collect();
    let bound = |ids: &[usize]| {
        let refs: Vec<&[_]> = ids.iter().map(|&i| states[i].as_slice()).collect();
        bottleneck(f64::INFINITY, &refs, ids.len(), cfg.noise_translation)
    };
    let thresholds = [1e-3, 2e-3, 3e-3, 5e-3];
    let mut subsets = Vec::new();
    let n = inv.len();
    let mut idx: Vec<usize> = (0..k.min(n)).collect();
    loop {
        subsets.push(bound(&idx));
        // next combination
        let mut i = idx.len();
        while i > 0 && idx[i - 1] == n - idx.len() + i - 1 {
            i -= 1;
        }
        if i == 0 {
            break;
        }
        idx[i - 1] += 1;
        for j in i..idx.len() {
            idx[j] = idx[j - 1] + 1;
        }
    }
    let count = |v: &[f64], t: f64| v.iter().filter(|&&b| b >= t).count();
    let mut per_pool = Vec::new();
    for pool_seed in 0..20u64 {
        let mut pool: Vec<usize> = (0..n).collect();
        pool.shuffle(&mut ChaCha8Rng::seed_from_u64(pool_seed));
        pool.truncate(pool_size.clamp(1, n));
        pool.sort_unstable();
        let mut run_bounds = Vec::new();
        for run in 0..runs {
            let mut rng =
                ChaCha8Rng::seed_from_u64(seed.wrapping_mul(1000).wrapping_add(run as u64));
            let mut ids = pool.clone();
            ids.shuffle(&mut rng);
            ids.truncate(k.min(pool.len()));
            run_bounds.push(bound(&ids));
        }
        let mut b = run_bounds.clone();
        b.sort_by(f64::total_cmp);
        let median = b.get(b.len() / 2).copied().unwrap_or(0.0) * 1e3;
        let ge: Vec<(f64, usize)> = thresholds
            .iter()
            .map(|&t| (t * 1e3, count(&run_bounds, t)))
            .collect();
        per_pool.push(serde_json::json!({
            "pool_seed": pool_seed,
            "pool": pool.iter().map(|&i| inv[i].id.clone()).collect::<Vec<_>>(),
            "runs_bound_mm_median": median,
            "runs_with_bound_ge_mm": ge,
        }));
    }
    let mut sorted = subsets.clone();
    sorted.sort_by(f64::total_cmp);
    let ge: Vec<(f64, usize)> = thresholds
        .iter()
        .map(|&t| (t * 1e3, count(&subsets, t)))
        .collect();
    let out = serde_json::json!({
        "stones_per_tower": k,
        "subsets": subsets.len(),
        "subset_bound_mm_median": sorted[sorted.len() / 2] * 1e3,
        "subset_bound_mm_max": sorted.last().copied().unwrap_or(0.0) * 1e3,
        "subsets_with_bound_ge_mm": ge,
        "runs_per_pool": runs,
        "run_seed": seed,
        "pools": per_pool,
    });
    println!("{}", serde_json::to_string_pretty(&out).expect("json"));
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let runs = arg(&args, "--runs", 20.0) as usize;
    let seed = arg(&args, "--seed", 1.0) as u64;
    let n_stones = arg(&args, "--stones", 4.0) as usize;
    let pool_size = arg(&args, "--pool", 6.0) as usize;
    let pool_seed = arg(&args, "--pool-seed", 0.0) as u64;
    let noise_m = arg(&args, "--noise-mm", 2.0) * 1e-3;
    let noise_rad = arg(&args, "--noise-deg", 1.0).to_radians();
    let threads = arg(&args, "--threads", 0.0) as usize;
    if threads > 0 {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build_global()
            .expect("rayon pool");
    }
    let mut cfg = TowerConfig::default();
    if arg(&args, "--dissertation", 0.0) > 0.5 {
        cfg.n_face_seeds = 0;
        cfg.n_seat_seeds = 0;
        cfg.w_margin = 0.0;
        cfg.w_top = 0.0;
        cfg.verify_seconds = 0.0;
        cfg.noise_trials = 0;
        cfg.com_margin = 0.0;
    }
    cfg.friction = arg(&args, "--friction", cfg.friction);
    if args.iter().any(|a| a == "--contact-hz") {
        // An explicit frequency overrides the session-6 substep-matched rule.
        cfg.contact_hz = arg(&args, "--contact-hz", cfg.contact_hz);
        cfg.contact_substep_matched = false;
    }
    cfg.contact_substep_matched = arg(
        &args,
        "--contact-matched",
        f64::from(u8::from(cfg.contact_substep_matched)),
    ) > 0.5;
    cfg.face_quads = arg(&args, "--face-quads", f64::from(u8::from(cfg.face_quads))) > 0.5;
    cfg.n_local = arg(&args, "--n-local", cfg.n_local as f64) as usize;
    cfg.n_face_seeds = arg(&args, "--n-face-seeds", cfg.n_face_seeds as f64) as usize;
    cfg.w_top = arg(&args, "--w-top", cfg.w_top);
    cfg.n_seat_seeds = arg(&args, "--n-seat-seeds", cfg.n_seat_seeds as f64) as usize;
    cfg.w_margin = arg(&args, "--w-margin", cfg.w_margin);
    cfg.top_max_tilt = arg(&args, "--top-tilt-deg", cfg.top_max_tilt.to_degrees()).to_radians();
    cfg.noise_trials = arg(&args, "--noise-trials", cfg.noise_trials as f64) as usize;
    cfg.verify_seconds = arg(&args, "--verify-seconds", cfg.verify_seconds);
    cfg.com_margin = arg(&args, "--com-margin", cfg.com_margin);
    cfg.check_last_support = arg(
        &args,
        "--check-last-support",
        cfg.check_last_support as u8 as f64,
    ) > 0.5;

    let set_name = args
        .iter()
        .position(|a| a == "--set")
        .and_then(|i| args.get(i + 1))
        .cloned()
        .unwrap_or_else(|| "limestones".to_string());
    let (source, set) = match common::load_fixture_set(&set_name) {
        Some(Ok(s)) => (format!("fixtures/stones/{set_name}"), s),
        Some(Err(e)) => {
            eprintln!("error reading fixtures/stones/{set_name}: {e}");
            std::process::exit(1);
        }
        None => {
            eprintln!("fixtures/stones/{set_name} missing: using synthetic stones");
            ("synthetic".to_string(), common::synthetic_limestones(seed))
        }
    };
    let inventory: Vec<TowerStone> = set
        .iter()
        .map(|s| TowerStone::new(s.id.clone(), &s.mesh, s.density).expect("valid fixture stone"))
        .collect();
    if arg(&args, "--faces", 0.0) > 0.5 {
        for s in &inventory {
            let f: Vec<String> = s
                .faces
                .iter()
                .take(6)
                .map(|f| format!("{:.1}cm2/{:.1}mm", f.area * 1e4, f.com_margin * 1e3))
                .collect();
            eprintln!("{} {:.3} kg: {}", s.id, s.mass.mass, f.join(" "));
            let r: Vec<String> = rest_states(s, cfg.top_max_tilt)
                .iter()
                .map(|r| {
                    format!(
                        "face{} margin {:.1}mm top_r {:.1}mm",
                        r.face,
                        r.margin * 1e3,
                        r.top_radius * 1e3
                    )
                })
                .collect();
            eprintln!("    rests: {}", r.join(", "));
        }
        return;
    }
    if arg(&args, "--rapier-sweep", 0.0) > 0.5 {
        rapier_sweep(&inventory, &cfg);
        return;
    }
    if arg(&args, "--analyse", 0.0) > 0.5 {
        analyse(&inventory, &cfg, n_stones, pool_size, seed, runs);
        return;
    }
    let mut pool: Vec<usize> = (0..inventory.len()).collect();
    pool.shuffle(&mut ChaCha8Rng::seed_from_u64(pool_seed));
    pool.truncate(pool_size.clamp(1, inventory.len()));
    if let Some(list) = args
        .iter()
        .position(|a| a == "--ids")
        .and_then(|i| args.get(i + 1))
    {
        pool = list
            .split(',')
            .filter_map(|id| inventory.iter().position(|s| s.id == id))
            .collect();
    }
    pool.sort_unstable();

    let crit = StandCriterion {
        rest_window: arg(
            &args,
            "--rest-window",
            StandCriterion::default().rest_window,
        ),
        ..StandCriterion::default()
    };
    let final_crit = StandCriterion {
        seconds: 5.0,
        max_displacement: 5e-3,
        max_rotation: 2f64.to_radians(),
        ..crit
    };
    let mut per_run = Vec::new();
    let mut secs = Vec::new();
    let mut cpu_secs = Vec::new();
    let mut all_four = 0;
    let mut stacked_hist = vec![0usize; n_stones + 1];
    let only_runs: Option<Vec<usize>> = args
        .iter()
        .position(|a| a == "--only-runs")
        .and_then(|i| args.get(i + 1))
        .map(|l| l.split(',').filter_map(|x| x.parse().ok()).collect());
    let trace_failures = arg(&args, "--trace-failures", 0.0) > 0.5;
    let print_trace = |label: &str, placed: &[PlacedStone], seconds: f64| {
        let every = (0.1 / cfg.dt).round().max(1.0) as usize;
        let tr = settle_trace(&inventory, 0.0, placed, seconds, every, &cfg);
        eprintln!("  trace {label} (t s: per stone speed mm/s / displacement mm)");
        for smp in &tr {
            let cells: Vec<String> = smp
                .speeds
                .iter()
                .zip(&smp.displacements)
                .map(|(v, d)| format!("{:6.2}/{:5.2}", v * 1e3, d * 1e3))
                .collect();
            eprintln!("    {:4.1} {}", smp.t, cells.join("  "));
        }
    };
    for run in 0..runs {
        if only_runs.as_ref().is_some_and(|l| !l.contains(&run)) {
            continue;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(1000).wrapping_add(run as u64));
        let mut ids = pool.clone();
        ids.shuffle(&mut rng);
        ids.truncate(n_stones.min(pool.len()));
        ids.sort_unstable();
        let current: Vec<UnitQuaternion<f64>> = inventory
            .iter()
            .map(|s| lying_orientation(s, &mut rng))
            .collect();
        let mut state = TowerState::new(0.0, 0.0, 0.0);
        let mut avail = ids.clone();
        let mut levels = Vec::new();
        let mut failure: Option<String> = None;
        while !avail.is_empty() {
            let t0 = Instant::now();
            let c0 = process_cpu_seconds();
            let plan = search_tower_pose(&inventory, &avail, &current, &state, &cfg, rng.random())
                .expect("valid search input");
            let dt = t0.elapsed().as_secs_f64();
            let cpu = c0.zip(process_cpu_seconds()).map(|(a, b)| b - a);
            secs.push(dt);
            cpu_secs.extend(cpu);
            let Some(best) = plan.best else {
                failure = Some(format!(
                    "no valid pose at level {}: {:?}",
                    state.placed.len(),
                    plan.rejections
                ));
                break;
            };
            let noisy = perturb_pose(&best.pose, noise_m, noise_rad, 1e-3, &mut rng);
            let mut trial = state.placed.clone();
            trial.push(PlacedStone {
                stone: best.stone,
                pose: noisy,
            });
            let rep = tower_stands(&inventory, 0.0, &trial, &cfg, &crit);
            levels.push(serde_json::json!({
                "stone_id": inventory[best.stone].id,
                "terms": best.terms,
                "evaluations": plan.evaluations,
                "rejections": plan.rejections,
                "seats_tried": plan.seats_tried,
                "seats_accepted": plan.seats_accepted,
                "seat_rejections": plan.seat_rejections,
                "candidates": plan.per_stone.len(),
                "seconds": dt,
                "cpu_seconds": cpu,
                "stand": rep,
            }));
            if !rep.stands {
                if trace_failures {
                    print_trace(
                        &format!("run {run} level {}", state.placed.len()),
                        &trial,
                        crit.seconds,
                    );
                }
                failure = Some(format!(
                    "stone {} did not stand at level {} (moved {:.1} mm, turned {:.1} deg, speed {:.1} mm/s, last-window mean {:.2} mm/s)",
                    inventory[best.stone].id,
                    state.placed.len(),
                    rep.max_displacement * 1e3,
                    rep.max_rotation.to_degrees(),
                    rep.final_speed * 1e3,
                    rep.window_speed * 1e3
                ));
                break;
            }
            for (p, s) in trial.iter_mut().zip(&rep.poses) {
                p.pose = *s;
            }
            state.placed = trial;
            state.last_support = top_support(&inventory, 0.0, &state.placed, &cfg);
            avail.retain(|&i| i != best.stone);
        }
        let mut stands = failure.is_none() && state.placed.len() == ids.len();
        let mut final_move = None;
        if stands {
            let rep = tower_stands(&inventory, 0.0, &state.placed, &cfg, &final_crit);
            if !rep.stands {
                if trace_failures {
                    print_trace(
                        &format!("run {run} final"),
                        &state.placed,
                        final_crit.seconds,
                    );
                }
                stands = false;
                failure = Some(format!(
                    "final settle: moved {:.1} mm / {:.1} deg, speed {:.1} mm/s, last-window mean {:.2} mm/s",
                    rep.max_displacement * 1e3,
                    rep.max_rotation.to_degrees(),
                    rep.final_speed * 1e3,
                    rep.window_speed * 1e3
                ));
            }
            final_move = Some(rep);
        }
        let stood = if stands {
            state.placed.len()
        } else {
            levels.len().saturating_sub(1)
        };
        stacked_hist[stood.min(n_stones)] += 1;
        if stands {
            all_four += 1;
        }
        eprintln!(
            "run {run}: stones {:?} stands {stands} stood {stood} {:?}",
            ids.iter().map(|&i| &inventory[i].id).collect::<Vec<_>>(),
            failure
        );
        let states: Vec<_> = ids
            .iter()
            .map(|&i| rest_states(&inventory[i], cfg.top_max_tilt))
            .collect();
        let refs: Vec<&[_]> = states.iter().map(|v| v.as_slice()).collect();
        let analytic = bottleneck(f64::INFINITY, &refs, ids.len(), cfg.noise_translation);
        per_run.push(serde_json::json!({
            "run": run,
            "analytic_bottleneck_mm": analytic * 1e3,
            "stones": ids.iter().map(|&i| inventory[i].id.clone()).collect::<Vec<_>>(),
            "stones_standing": stood,
            "all_stand": stands,
            "final_settle": final_move,
            "failure": failure,
            "levels": levels,
        }));
    }
    let median = median(&mut secs);
    let cpu_median = median_or_none(&mut cpu_secs);
    let out = serde_json::json!({
        "stone_source": source,
        "pool": pool.iter().map(|&i| inventory[i].id.clone()).collect::<Vec<_>>(),
        "noise_mm": noise_m * 1e3,
        "noise_deg": noise_rad.to_degrees(),
        "config": format!("{cfg:?}"),
        "threads": rayon::current_num_threads(),
        "runs": per_run.len(),
        "all_four_fraction": all_four as f64 / per_run.len().max(1) as f64,
        "stones_standing_histogram": stacked_hist,
        "seconds_per_stone_median": median,
        "seconds_per_stone_max": secs.last().copied().unwrap_or(0.0),
        "cpu_seconds_per_stone_median": cpu_median,
        "cpu_seconds_per_stone_max": cpu_secs.last().copied(),
        "load_average_at_end": std::fs::read_to_string("/proc/loadavg").ok(),
        "per_run": per_run,
    });
    println!("{}", serde_json::to_string_pretty(&out).expect("json"));
}

/// One rapier setting of `--rapier-sweep` (each differs from `base` in one field).
#[derive(Clone, Copy, Debug)]
struct Variant {
    name: &'static str,
    dt: f64,
    length_unit: f64,
    iters: usize,
    pgs: usize,
    coulomb: bool,
    raw_hull: bool,
    restitution: f64,
    ccd: bool,
    prediction: f64,
    skin: f64,
    soft_hz: f64,
    soft_zeta: f64,
    clustering: bool,
    friction: f64,
    base_fixed: bool,
    face_quads: bool,
}

impl Variant {
    fn base(cfg: &TowerConfig) -> Self {
        let ip = rapier3d_f64::prelude::IntegrationParameters::default();
        Self {
            name: "base (tower defaults)",
            dt: cfg.dt,
            length_unit: cfg.length_unit,
            iters: cfg.solver_iterations,
            pgs: ip.num_internal_pgs_iterations,
            coulomb: false,
            raw_hull: false,
            restitution: 0.0,
            ccd: false,
            prediction: ip.normalized_prediction_distance,
            skin: 0.0,
            soft_hz: cfg.effective_contact_hz(),
            soft_zeta: ip.contact_softness.damping_ratio,
            clustering: ip.contact_clustering,
            friction: cfg.friction,
            base_fixed: false,
            face_quads: false,
        }
    }
}

/// Simulates `placed` for `seconds` with the setting `v`; returns, per stone, the CoM
/// displacement (m) and rotation (rad) from the start, and prints the contact manifolds
/// between the last two stones after `print_after` steps (if given).
fn run_variant(
    inv: &[TowerStone],
    placed: &[PlacedStone],
    v: &Variant,
    seconds: f64,
    print_after: Option<usize>,
) -> Vec<(f64, f64)> {
    use rapier3d_f64::math::{Pose, Rotation, Vector};
    use rapier3d_f64::parry::mass_properties::MassProperties as RM;
    use rapier3d_f64::prelude::*;
    let to_pose = |t: &nalgebra::Isometry3<f64>| {
        let q = t.rotation.quaternion();
        let p = t.translation.vector;
        Pose::from_parts(
            Vector::new(p.x, p.y, p.z),
            Rotation::from_xyzw(q.i, q.j, q.k, q.w),
        )
    };
    let mut w = PhysicsWorld::new();
    if v.face_quads {
        w.narrow_phase = NarrowPhase::with_query_dispatcher(
            drystone_planner::tower::contact::tower_dispatcher(),
        );
    }
    w.gravity = Vector::new(0.0, 0.0, -9.81);
    let ip = &mut w.integration_parameters;
    ip.dt = v.dt;
    ip.contact_recycling = false;
    ip.length_unit = v.length_unit;
    ip.num_solver_iterations = v.iters;
    ip.num_internal_pgs_iterations = v.pgs;
    ip.friction_model = if v.coulomb {
        FrictionModel::Coulomb
    } else {
        FrictionModel::Simplified
    };
    ip.normalized_prediction_distance = v.prediction;
    ip.contact_softness.natural_frequency = v.soft_hz;
    ip.contact_softness.damping_ratio = v.soft_zeta;
    ip.static_contact_softness.natural_frequency = 2.0 * v.soft_hz;
    ip.static_contact_softness.damping_ratio = v.soft_zeta;
    ip.contact_clustering = v.clustering;
    w.insert(
        RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, -0.5)),
        ColliderBuilder::cuboid(50.0, 50.0, 0.5)
            .friction(v.friction)
            .restitution(v.restitution)
            .contact_skin(v.skin),
    );
    let mut handles = Vec::new();
    let mut colls = Vec::new();
    for (k, p) in placed.iter().enumerate() {
        let s = &inv[p.stone];
        let shape = if v.raw_hull {
            let pts: Vec<Vector> = s
                .mesh
                .vertices
                .iter()
                .map(|q| Vector::new(q.x, q.y, q.z))
                .collect();
            SharedShape::convex_hull(&pts).expect("hull")
        } else {
            s.collision_shape().clone()
        };
        let i = s.mass.inertia_com;
        let mp = RM::with_inertia_matrix(
            Vector::ZERO,
            s.mass.mass,
            rapier3d_f64::math::Matrix::from_cols_array(&[
                i[(0, 0)],
                i[(1, 0)],
                i[(2, 0)],
                i[(0, 1)],
                i[(1, 1)],
                i[(2, 1)],
                i[(0, 2)],
                i[(1, 2)],
                i[(2, 2)],
            ]),
        );
        let ty = if v.base_fixed && k + 1 < placed.len() {
            RigidBodyType::Fixed
        } else {
            RigidBodyType::Dynamic
        };
        let body = RigidBodyBuilder::new(ty)
            .pose(to_pose(&p.pose))
            .ccd_enabled(v.ccd)
            .can_sleep(false);
        let coll = ColliderBuilder::new(shape)
            .friction(v.friction)
            .restitution(v.restitution)
            .contact_skin(v.skin)
            .mass_properties(mp);
        let (h, c) = w.insert(body, coll);
        handles.push(h);
        colls.push(c);
    }
    let steps = (seconds / v.dt).ceil() as usize;
    for step in 0..steps {
        w.step();
        if print_after == Some(step + 1) && colls.len() >= 2 {
            let (c1, c2) = (colls[colls.len() - 2], colls[colls.len() - 1]);
            if let Some(pair) = w.contact_pair(c1, c2) {
                let pos1 = *w
                    .colliders
                    .get(pair.collider1)
                    .expect("collider")
                    .position();
                let pos2 = *w
                    .colliders
                    .get(pair.collider2)
                    .expect("collider")
                    .position();
                eprintln!(
                    "    manifolds after {} steps: {} (solver {})",
                    step + 1,
                    pair.manifolds().len(),
                    pair.solver_manifolds().len()
                );
                for m in pair.manifolds() {
                    let n = pos1.rotation * m.local_n1;
                    let imp: f64 = m.points.iter().map(|p| p.data.impulse).sum();
                    eprintln!(
                        "      normal ({:.3} {:.3} {:.3}) features {:?}/{:?}, {} points, {} solver contacts, normal impulse {:.2e} N s (m g dt = {:.2e})",
                        n.x,
                        n.y,
                        n.z,
                        m.points.first().map(|p| p.fid1),
                        m.points.first().map(|p| p.fid2),
                        m.points.len(),
                        m.data.solver_contacts.len(),
                        imp,
                        inv[placed[placed.len() - 1].stone].mass.mass * 9.81 * v.dt
                    );
                    for p in &m.points {
                        let a = pos1.transform_point(p.local_p1);
                        let b = pos2.transform_point(p.local_p2);
                        eprintln!(
                            "        p ({:+.4} {:+.4} {:+.4}) dist {:+.2} mm impulse {:.2e}",
                            (a.x + b.x) / 2.0,
                            (a.y + b.y) / 2.0,
                            (a.z + b.z) / 2.0,
                            p.dist * 1e3,
                            p.data.impulse
                        );
                    }
                }
            }
        }
    }
    handles
        .iter()
        .zip(placed)
        .map(|(h, p)| {
            let b = w.bodies.get(*h).expect("body");
            let t = b.position().translation;
            let r = b.position().rotation;
            let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                r.w, r.x, r.y, r.z,
            ));
            (
                (nalgebra::Vector3::new(t.x, t.y, t.z) - p.pose.translation.vector).norm(),
                q.angle_to(&p.pose.rotation),
            )
        })
        .collect()
}

/// The five analytic seats of `tests/tower_seats.rs` (base on its best rest face, settled
/// 1 s; the new stone on the base's top face at the best seat, released 0.5 mm high).
fn fixture_seats(inv: &[TowerStone], cfg: &TowerConfig) -> Vec<(String, Vec<PlacedStone>)> {
    use drystone_planner::tower::seed::{seat_on_face, stack_top_faces};
    use drystone_planner::tower::{simulate_tower, stack_loads};
    use nalgebra::{Point3, Translation3};
    let mut out = Vec::new();
    for (a, b) in [(13, 2), (15, 10), (11, 7), (10, 5), (14, 3)] {
        if a >= inv.len() || b >= inv.len() {
            continue;
        }
        let ra = rest_states(&inv[a], cfg.top_max_tilt);
        let Some(best_a) = ra
            .iter()
            .max_by(|x, y| {
                x.top_radius
                    .total_cmp(&y.top_radius)
                    .then(x.margin.total_cmp(&y.margin))
            })
            .filter(|r| r.margin > 3e-3)
            .or_else(|| ra.iter().max_by(|x, y| x.margin.total_cmp(&y.margin)))
        else {
            continue;
        };
        let Some(seat_a) = seat_on_face(&inv[a], best_a.face, None, &Point3::origin(), &[], 1)
        else {
            continue;
        };
        let mut placed = vec![PlacedStone {
            stone: a,
            pose: seat_a.pose,
        }];
        placed[0].pose = simulate_tower(inv, 0.0, &placed, 1.0, cfg)[0];
        let tops = stack_top_faces(inv, &placed, &Vector3::z(), cfg.top_max_tilt, 1e-3);
        let mut state = TowerState::new(0.0, 0.0, 0.0);
        state.placed = placed.clone();
        let loads = stack_loads(inv, &state, cfg);
        let best = rest_states(&inv[b], cfg.top_max_tilt)
            .iter()
            .flat_map(|r| {
                tops.iter()
                    .filter_map(|t| {
                        seat_on_face(&inv[b], r.face, Some(t), &Point3::origin(), &loads, 24)
                    })
                    .collect::<Vec<_>>()
            })
            .max_by(|x, y| x.margin.total_cmp(&y.margin));
        let Some(seat) = best else { continue };
        let tilt = tops
            .iter()
            .find(|t| Some(t.face) == seat.top_face)
            .map_or(0.0, |t| t.normal.z.acos().to_degrees());
        placed.push(PlacedStone {
            stone: b,
            pose: Translation3::new(0.0, 0.0, 5e-4) * seat.pose,
        });
        out.push((
            format!(
                "{} on {} (margin {:.1} mm, area {:.2} cm2, tilt {:.1} deg)",
                inv[b].id,
                inv[a].id,
                seat.margin * 1e3,
                seat.area * 1e4,
                tilt
            ),
            placed,
        ));
    }
    out
}

/// `--rapier-sweep 1`: the slide of each fixture seat under one-at-a-time changes of the
/// rapier setting, and the contact manifold of every seat under the base setting.
fn rapier_sweep(inv: &[TowerStone], cfg: &TowerConfig) {
    let seats = fixture_seats(inv, cfg);
    let mut base = Variant::base(cfg);
    base.face_quads = arg(&std::env::args().collect::<Vec<_>>(), "--sweep-quads", 0.0) > 0.5;
    if base.face_quads {
        base.name = "base + face quads";
    }
    for (name, placed) in &seats {
        eprintln!("{name}");
        run_variant(inv, placed, &base, 0.2, Some(2));
        run_variant(inv, placed, &base, 1.5, Some(240));
    }
    let v = |f: &dyn Fn(&mut Variant), name: &'static str| {
        let mut x = base;
        f(&mut x);
        x.name = name;
        x
    };
    let variants = [
        base,
        v(&|x| x.iters = 32, "solver_iterations 32"),
        v(&|x| x.pgs = 4, "internal PGS iterations 4"),
        v(&|x| x.dt = 1.0 / 1000.0, "dt 1 ms"),
        v(&|x| x.length_unit = 0.01, "length_unit 0.01"),
        v(&|x| x.length_unit = 1.0, "length_unit 1 (rapier default)"),
        v(&|x| x.coulomb = true, "friction model Coulomb"),
        v(&|x| x.friction = 1.0, "friction 1.0 (sanity)"),
        v(&|x| x.raw_hull = true, "raw convex hull (not planarised)"),
        v(&|x| x.restitution = 0.3, "restitution 0.3"),
        v(&|x| x.ccd = true, "CCD on"),
        v(&|x| x.prediction = 0.002, "prediction distance x0.1"),
        v(&|x| x.skin = 5e-4, "contact skin 0.5 mm"),
        v(&|x| x.soft_hz = 120.0, "contact natural frequency 120 Hz"),
        v(&|x| x.soft_hz = 30.0, "contact 30 Hz (rapier default)"),
        v(&|x| x.soft_zeta = 1.0, "contact damping ratio 1"),
        v(&|x| x.clustering = false, "contact clustering off"),
        v(&|x| x.base_fixed = true, "lower stone fixed"),
        v(&|x| x.face_quads = !x.face_quads, "face quads toggled"),
    ];
    let mut rows = Vec::new();
    for var in &variants {
        let mut cells = Vec::new();
        let mut stood = 0;
        for (_, placed) in &seats {
            let r = run_variant(inv, placed, var, 1.5, None);
            let top = r.last().copied().unwrap_or((0.0, 0.0));
            let base_move = r.first().copied().unwrap_or((0.0, 0.0));
            stood += usize::from(top.0 < 0.01 && top.1 < 5f64.to_radians());
            cells.push(format!(
                "{:.2} mm/{:.1}° (base {:.2})",
                top.0 * 1e3,
                top.1.to_degrees(),
                base_move.0 * 1e3
            ));
        }
        eprintln!("{:38} | {} | stood {stood}", var.name, cells.join(" | "));
        rows.push(serde_json::json!({"variant": var.name, "seats": cells, "stood": stood}));
    }
    println!(
        "{}",
        serde_json::to_string_pretty(&serde_json::json!({
            "seats": seats.iter().map(|s| s.0.clone()).collect::<Vec<_>>(),
            "rows": rows
        }))
        .expect("json")
    );
}
