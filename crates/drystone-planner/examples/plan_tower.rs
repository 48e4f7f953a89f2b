//! Tower pose search on fixture limestones, with placement noise, judged by rapier.
//!
//! `cargo run --release -p drystone-planner --example plan_tower -- --runs 20 --seed 1`
//!
//! Prints one JSON object: {runs, all_four_fraction, seconds_per_stone_median, per_run}.

mod common;

use std::time::Instant;

use drystone_planner::mesh::principal_frame;
use drystone_planner::tower::{
    PlacedStone, TowerConfig, TowerState, TowerStone, random_rotation, search_tower_pose,
    simulate_tower, top_support,
};
use nalgebra::{Translation3, UnitQuaternion, Vector3};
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

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let runs = arg(&args, "--runs", 20.0) as usize;
    let seed = arg(&args, "--seed", 1.0) as u64;
    let n_stones = arg(&args, "--stones", 4.0) as usize;
    let noise_m = arg(&args, "--noise-mm", 2.0) * 1e-3;
    let noise_rad = arg(&args, "--noise-deg", 1.0).to_radians();
    let mut cfg = TowerConfig::default();
    cfg.friction = arg(&args, "--friction", cfg.friction);
    cfg.n_local = arg(&args, "--n-local", cfg.n_local as f64) as usize;
    cfg.verify_seconds = arg(&args, "--verify-seconds", cfg.verify_seconds);
    cfg.com_margin = arg(&args, "--com-margin", cfg.com_margin);
    cfg.check_last_support = arg(&args, "--check-last-support", 1.0) > 0.5;

    let (source, set) = match common::load_fixture_set("limestones") {
        Some(Ok(s)) => ("fixtures/stones/limestones", s),
        Some(Err(e)) => {
            eprintln!("error reading fixtures/stones/limestones: {e}");
            std::process::exit(1);
        }
        None => {
            eprintln!("fixtures/stones/limestones missing: using synthetic stones");
            ("synthetic", common::synthetic_limestones(seed))
        }
    };
    let inventory: Vec<TowerStone> = set
        .iter()
        .map(|s| TowerStone::new(s.id.clone(), &s.mesh, s.density).expect("valid fixture stone"))
        .collect();

    let mut per_run = Vec::new();
    let mut secs = Vec::new();
    let mut all_four = 0;
    for run in 0..runs {
        let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(1000).wrapping_add(run as u64));
        let mut ids: Vec<usize> = (0..inventory.len()).collect();
        ids.shuffle(&mut rng);
        ids.truncate(n_stones.min(inventory.len()));
        // detected orientation: lying on its largest face (principal z up), random yaw
        let current: Vec<UnitQuaternion<f64>> = inventory
            .iter()
            .map(|s| {
                let pf = principal_frame(&s.mass).rotation;
                let yaw = UnitQuaternion::from_axis_angle(
                    &Vector3::z_axis(),
                    rng.random_range(0.0..std::f64::consts::TAU),
                );
                yaw * pf.inverse()
            })
            .collect();
        let mut state = TowerState::new(0.0, 0.0, 0.0);
        let mut avail = ids.clone();
        let mut levels = Vec::new();
        let mut failure: Option<String> = None;
        while !avail.is_empty() {
            let t0 = Instant::now();
            let plan = search_tower_pose(&inventory, &avail, &current, &state, &cfg, rng.random())
                .expect("valid search input");
            let dt = t0.elapsed().as_secs_f64();
            secs.push(dt);
            let Some(best) = plan.best else {
                failure = Some(format!("no valid pose at level {}", state.placed.len()));
                break;
            };
            // place with noise: 2 mm in a random direction, 1° about a random axis, 1 mm lift
            let dir = random_rotation(&mut rng, std::f64::consts::PI) * Vector3::x();
            let axis = nalgebra::Unit::new_normalize(
                random_rotation(&mut rng, std::f64::consts::PI) * Vector3::y(),
            );
            let noisy = Translation3::from(dir * noise_m + Vector3::z() * 1e-3)
                * best.pose.translation
                * (UnitQuaternion::from_axis_angle(&axis, noise_rad) * best.pose.rotation);
            let before: Vec<_> = state.placed.iter().map(|p| p.pose).collect();
            state.placed.push(PlacedStone {
                stone: best.stone,
                pose: noisy,
            });
            let settled = simulate_tower(&inventory, 0.0, &state.placed, 2.0, &cfg);
            let moved_old = before
                .iter()
                .zip(&settled)
                .map(|(a, b)| (a.translation.vector - b.translation.vector).norm())
                .fold(0.0, f64::max);
            let moved_new =
                (settled[settled.len() - 1].translation.vector - noisy.translation.vector).norm();
            levels.push(serde_json::json!({
                "stone_id": inventory[best.stone].id,
                "cost": best.terms.cost,
                "area_m2": best.terms.area,
                "e_kin_j": best.terms.e_kin,
                "evaluations": plan.evaluations,
                "seconds": dt,
                "settle_move_new_m": moved_new,
                "settle_move_below_m": moved_old,
            }));
            if moved_new > 0.02 || moved_old > 0.01 {
                failure = Some(format!(
                    "stone {} fell at level {}",
                    inventory[best.stone].id,
                    state.placed.len() - 1
                ));
                break;
            }
            for (p, s) in state.placed.iter_mut().zip(&settled) {
                p.pose = *s;
            }
            state.last_support = top_support(&inventory, 0.0, &state.placed, &cfg);
            avail.retain(|&i| i != best.stone);
        }
        let mut stands = failure.is_none() && state.placed.len() == ids.len();
        let mut final_move = 0.0;
        if stands {
            let end = simulate_tower(&inventory, 0.0, &state.placed, 5.0, &cfg);
            final_move = state
                .placed
                .iter()
                .zip(&end)
                .map(|(p, e)| (p.pose.translation.vector - e.translation.vector).norm())
                .fold(0.0, f64::max);
            if final_move > 0.01 {
                stands = false;
                failure = Some("tower moved > 1 cm in 5 s".into());
            }
        }
        if stands {
            all_four += 1;
        }
        eprintln!(
            "run {run}: stands {stands} levels {} {:?}",
            levels.len(),
            failure
        );
        per_run.push(serde_json::json!({
            "run": run,
            "stones": ids.iter().map(|&i| inventory[i].id.clone()).collect::<Vec<_>>(),
            "stacked": state.placed.len(),
            "all_stand": stands,
            "final_max_move_m": final_move,
            "failure": failure,
            "levels": levels,
        }));
    }
    secs.sort_by(f64::total_cmp);
    let median = if secs.is_empty() {
        0.0
    } else {
        secs[secs.len() / 2]
    };
    let out = serde_json::json!({
        "stone_source": source,
        "friction": cfg.friction,
        "verify_seconds": cfg.verify_seconds,
        "com_margin": cfg.com_margin,
        "check_last_support": cfg.check_last_support,
        "threads": rayon::current_num_threads(),
        "runs": runs,
        "all_four_fraction": all_four as f64 / runs.max(1) as f64,
        "seconds_per_stone_median": median,
        "per_run": per_run,
    });
    println!("{}", serde_json::to_string_pretty(&out).expect("json"));
}
