//! Executes the top-ranked grasp on fixture boulders in rapier and reports
//! how many are lifted 1.5 m without slip (harness: `tests/support/lift_sim.rs`).
//!
//! ```text
//! cargo run --release -p grasp2jaw --example lift_trials -- --stones 50 [--seed 1] [--samples 2000] [--rate 240] [--first 0]
//!     [--ids b008,b011] [--diag | --diag-failed] [--coulomb] [--load-top 40] [--max-push-cm 5] [--static-closing] [--friction-margin-deg 10]
//!     [--push] [--push-max-cm 10] [--push-tip-free-cm 1] [--turn-top 6] [--turn-max-deg 10]
//!     [--support-margin-pct 2] [--support-max-pct 30] [--support-step-mm 5] [--risk-top 20] [--risk-max-cm2 80]
//!     [--hold-safety-pct 150] [--ranks 5] [--hold-faces | --no-hold-faces] [--hold-margin-deg 5] [--hold-at-opening] [--hold-required] [--hold-top 100] [--hold-faces-min-kg 600]
//!     [--scan-at-rest] [--follow [--follow-dead-n 500] [--follow-damping 2000] [--follow-vmax-cm 60]]
//!     [--exec-rate 240] [--exec-iters 16] [--exec-pgs 1] [--contact-hz 30] [--contact-zeta 10] [--no-recycle]
//! ```
//!
//! `--ranks K` executes each of the best `K` ranks of the one plan on the same
//! (rebuilt) scene and prints one `row` line per executed grasp: outcome,
//! harness turn while closing, and the planner-side features of that grasp;
//! the summary then counts lifts per rank and stones with any lifting rank.

#[path = "../tests/support/lift_sim.rs"]
mod lift_sim;

use grasp2jaw::Gripper;
use lift_sim::{LiftConfig, Outcome, boulder_dir, load_stones, run_trial, run_trial_ranks};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |k: &str| {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1))
            .and_then(|s| s.parse::<u64>().ok())
    };
    let n = get("--stones").unwrap_or(50) as usize;
    let seed = get("--seed").unwrap_or(1);
    let stones = load_stones(&boulder_dir())?;
    let mut cfg = LiftConfig::default();
    if let Some(s) = get("--samples") {
        cfg.planner.num_samples = s as usize;
    }
    if let Some(hz) = get("--rate") {
        cfg.dt = 1.0 / hz as f64;
    }
    cfg.coulomb_friction = args.iter().any(|a| a == "--coulomb");
    // Execution-phase physics (convergence study; settle and scan unchanged):
    // `--exec-rate HZ`, `--exec-iters N`, `--exec-pgs N`, `--contact-hz N`,
    // `--contact-zeta N`, `--no-recycle`.
    if let Some(hz) = get("--exec-rate") {
        cfg.exec.dt = Some(1.0 / hz as f64);
    }
    if let Some(k) = get("--exec-iters") {
        cfg.exec.solver_iterations = Some(k as usize);
    }
    if let Some(k) = get("--exec-pgs") {
        cfg.exec.pgs_iterations = Some(k as usize);
    }
    if let Some(f) = get("--contact-hz") {
        cfg.exec.contact_frequency = Some(f as f64);
    }
    if let Some(z) = get("--contact-zeta") {
        cfg.exec.contact_damping = Some(z as f64);
    }
    cfg.exec.contact_recycling = !args.iter().any(|a| a == "--no-recycle");
    // Planner ablations: `--load-top 0` keeps the dissertation's order,
    // `--max-push-cm N` sets `max_closing_push`.
    if let Some(k) = get("--load-top") {
        cfg.planner.load_rank_top = k as usize;
    }
    // `--static-closing` switches the coupled-closing contact model off
    // (each jaw closes onto the static object).
    cfg.planner.coupled_closing = !args.iter().any(|a| a == "--static-closing");
    // `--friction-margin-deg N` sets `friction_margin`.
    if let Some(d) = get("--friction-margin-deg") {
        cfg.planner.friction_margin = (d as f64).to_radians();
    }
    // Push check (off by default): `--push` switches it on (`--no-push`
    // off), `--push-max-cm N` sets `push_max_distance`,
    // `--push-tip-free-cm N` sets `push_tip_free`.
    if args.iter().any(|a| a == "--push") {
        cfg.planner.push_check = true;
    }
    if args.iter().any(|a| a == "--no-push") {
        cfg.planner.push_check = false;
    }
    if let Some(cm) = get("--push-max-cm") {
        cfg.planner.push_max_distance = cm as f64 / 100.0;
    }
    if let Some(cm) = get("--push-tip-free-cm") {
        cfg.planner.push_tip_free = cm as f64 / 100.0;
    }
    // Turn check: `--turn-top N` sets `turn_check_top` (0 = off),
    // `--turn-max-deg N` sets `turn_max`.
    if let Some(k) = get("--turn-top") {
        cfg.planner.turn_check_top = k as usize;
    }
    if let Some(d) = get("--turn-max-deg") {
        cfg.planner.turn_max = (d as f64).to_radians();
    }
    // Closing simulation ablations: `--support-margin-pct N` sets
    // `closing_sim.support_margin` (percent of the object size),
    // `--support-step-mm N` sets `closing_sim.support_step`.
    if let Some(pc) = get("--support-margin-pct") {
        cfg.planner.closing_sim.support_margin = pc as f64 / 100.0;
    }
    if let Some(pc) = get("--support-max-pct") {
        cfg.planner.closing_sim.support_max_fraction = pc as f64 / 100.0;
    }
    if let Some(mm) = get("--support-step-mm") {
        cfg.planner.closing_sim.support_step = mm as f64 / 1000.0;
    }
    // Turn-risk check: `--risk-top N` sets `turn_risk_top` (0 = off),
    // `--risk-max-cm2 N` sets `turn_risk_max` (cm²).
    if let Some(k) = get("--risk-top") {
        cfg.planner.turn_risk_top = k as usize;
    }
    if let Some(a) = get("--risk-max-cm2") {
        cfg.planner.turn_risk_max = a as f64 * 1e-4;
    }
    // `--hold-safety-pct N` sets `hold_safety` (percent of the weight).
    if let Some(pc) = get("--hold-safety-pct") {
        cfg.planner.hold_safety = pc as f64 / 100.0;
    }
    // Jaw-face holding model: `--hold-faces` on, `--no-hold-faces` off,
    // `--hold-margin-deg N` sets `hold_angle_margin`; `--hold-required`
    // returns no grasp when no checked rank is predicted to hold.
    if args.iter().any(|a| a == "--hold-faces") {
        cfg.planner.hold_jaw_faces = true;
    }
    if args.iter().any(|a| a == "--no-hold-faces") {
        cfg.planner.hold_jaw_faces = false;
    }
    if let Some(d) = get("--hold-margin-deg") {
        cfg.planner.hold_angle_margin = (d as f64).to_radians();
    }
    // `--hold-top N` sets `hold_check_top` (0 = holding check off).
    if let Some(k) = get("--hold-top") {
        cfg.planner.hold_check_top = k as usize;
    }
    // `--hold-at-opening`: the jaw-face model at the opening angle.
    if args.iter().any(|a| a == "--hold-at-opening") {
        cfg.planner.hold_at_opening = true;
    }
    // `--hold-faces-min-kg N` sets `hold_faces_min_mass` (per-object
    // switch; 0 = off).
    if let Some(kg) = get("--hold-faces-min-kg") {
        cfg.planner.hold_faces_min_mass = (kg > 0).then_some(kg as f64);
    }
    // `--wedge-pct N` sets `wedge_max_fraction` to N % of the friction
    // angle (0 = off).
    if let Some(pc) = get("--wedge-pct") {
        cfg.planner.wedge_max_fraction = (pc > 0).then_some(pc as f64 / 100.0);
    }
    if args.iter().any(|a| a == "--hold-required") {
        cfg.planner.hold_required = true;
    }
    if let Some(cm) = get("--max-push-cm") {
        cfg.planner.max_closing_push = cm as f64 / 100.0;
    }
    // The arm follows the closing (lateral admittance) and the target is
    // scanned at rest: both the harness default since session 12.
    // `--no-follow` / `--no-scan-at-rest` give the old harness;
    // `--follow-dead-n N` / `--follow-damping N` (N s/m) /
    // `--follow-vmax-cm N` (cm/s) change the follow constants. `--follow`
    // and `--scan-at-rest` are accepted and change nothing.
    if args.iter().any(|a| a == "--no-follow") {
        cfg.follow_closing = None;
    }
    if let Some(fc) = cfg.follow_closing.as_mut() {
        if let Some(n) = get("--follow-dead-n") {
            fc.deadband = n as f64;
        }
        if let Some(b) = get("--follow-damping") {
            fc.damping = b as f64;
        }
        if let Some(v) = get("--follow-vmax-cm") {
            fc.max_speed = v as f64 / 100.0;
        }
    }
    if args.iter().any(|a| a == "--no-scan-at-rest") {
        cfg.scan_at_rest = None;
    }
    let g = Gripper::heap();
    let n = n.min(stones.len());
    let first = get("--first").unwrap_or(0) as usize;
    let (first, n) = if args.iter().any(|a| a == "--ids") {
        (0, stones.len())
    } else {
        (first, n)
    };
    let mut ok = 0;
    let mut runs = 0usize;
    // `--ids b008,b011` runs only the listed stones.
    let ids: Option<Vec<String>> = args
        .iter()
        .position(|a| a == "--ids")
        .and_then(|i| args.get(i + 1))
        .map(|s| s.split(',').map(str::to_string).collect());
    let ranks = get("--ranks").unwrap_or(0) as usize;
    if ranks > 0 {
        let mut per_rank = vec![(0usize, 0usize); ranks];
        let (mut any, mut stones_run, mut top_ok) = (0usize, 0usize, 0usize);
        for i in first..(first + n).min(stones.len()) {
            if ids.as_ref().is_some_and(|l| !l.contains(&stones[i].id)) {
                continue;
            }
            stones_run += 1;
            let rs = run_trial_ranks(
                &stones,
                i,
                &g,
                &cfg,
                seed.wrapping_mul(1000) + i as u64,
                ranks,
            );
            let mut lifted_any = false;
            for r in &rs {
                let ok = r.outcome == Outcome::Lifted;
                lifted_any |= ok;
                if r.rank == 0 && ok {
                    top_ok += 1;
                }
                if let Some(pr) = per_rank.get_mut(r.rank) {
                    pr.0 += 1;
                    pr.1 += ok as usize;
                }
                let f: Vec<String> = r
                    .features
                    .iter()
                    .map(|(k, v)| format!("{k}={v:.4}"))
                    .collect();
                println!(
                    "row id={} mass={:.0} rank={} lifted={} outcome={:?} slip={:.3} turn_deg={:.2} contact_off={:.3} grasps={} {}",
                    r.id,
                    r.mass,
                    r.rank,
                    ok as u8,
                    r.outcome,
                    r.max_slip,
                    r.turn_closing.to_degrees(),
                    r.contact_offset,
                    r.grasps,
                    f.join(" ")
                );
            }
            any += lifted_any as usize;
        }
        for (k, (tried, ok)) in per_rank.iter().enumerate() {
            println!("rank {k}: lifted {ok}/{tried}");
        }
        println!(
            "top grasp lifted {top_ok}/{stones_run}; some rank < {ranks} lifted on {any}/{stones_run} stones (seed {seed})"
        );
        return Ok(());
    }
    for i in first..(first + n).min(stones.len()) {
        if ids.as_ref().is_some_and(|l| !l.contains(&stones[i].id)) {
            continue;
        }
        runs += 1;
        let r = run_trial(&stones, i, &g, &cfg, seed.wrapping_mul(1000) + i as u64);
        if r.outcome == Outcome::Lifted {
            ok += 1;
        }
        let show = match args.iter().any(|a| a == "--diag") {
            true => true,
            false => args.iter().any(|a| a == "--diag-failed") && r.outcome != Outcome::Lifted,
        };
        if show {
            for l in &r.diag {
                println!("    {l}");
            }
        }
        println!(
            "{} {:7.0} kg  {:?}  slip {:.3} m  lifted {:.3} m  target pts {}  grasps {}  plan {:.2} s  slip at lift end {:.3} m  turn while closing {:.1} deg  palm follow {:+.3} m  turn at both-jaw touch {:.1} deg (t {:.2} s)  after approach {:.1} deg  approach force {:.1} kN  spin at scan {:.2} deg/s",
            r.id,
            r.mass,
            r.outcome,
            r.max_slip,
            r.lifted,
            r.target_points,
            r.grasps,
            r.plan_time,
            r.slip_lift_end,
            r.turn_closing.to_degrees(),
            r.follow_shift,
            r.turn_touch.to_degrees(),
            r.t_touch,
            r.turn_approach.to_degrees(),
            r.approach_force / 1e3,
            r.angvel_scan.to_degrees()
        );
    }
    println!(
        "lifted without slip: {ok}/{runs} = {:.1} % (seed {seed}, slip threshold {} m)",
        100.0 * ok as f64 / runs.max(1) as f64,
        cfg.slip_threshold
    );
    Ok(())
}
