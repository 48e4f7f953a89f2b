//! Plans and "builds" a double-faced wall from fixture boulders with the planner and
//! rapier only (no robot): plan the next stone, place it (with optional pose noise),
//! let the whole wall settle, repeat; then settle 5 s more and measure.
//!
//! `cargo run --release -p drystone-planner --example plan_wall -- --seed 1`
//!
//! Flags: `--seed S`, `--stones N` (40), `--min-kg`/`--max-kg` (230/1550), `--length`
//! (5), `--height` (3), `--base` (1.6), `--top` (0.9), `--knn K` (10; 0 = all),
//! `--phys N`, `--max-place N` (stop after N placements), `--no-rest` (no resting of
//! unsupported fits), `--noise-mm`, `--noise-deg` (0), `--settle S` (2 s after each
//! placement), `--final S` (5), `--w-rotation W` (0), `--svg PATH`, `--no-equilibrium`,
//! `--max-tilt DEG` (180 = off) and `--w-tilt W` (0): the tilt of the stone's vertical from
//! its start orientation (session 21; each placed stone's `tilt_deg`, totals' `tilt_deg`),
//! `--robust N` (0 = off), `--robust-tilt DEG` (4), `--robust-shift M` (0.025),
//! `--robust-max-move M` (0.05): the plan robustness check (session 22, `WallConfig::robust_variants`),
//! `--rest-stock` (start orientation = resting on the largest stable hull facet instead of
//! the seed's random turn; only the tilt terms see it),
//! `--roll-damping D` (0 = off): damping (1/s) of the rolled candidates' run-on (session 24,
//! `WallConfig::roll_damping`),
//! `--drop N` (12 since session 25; 0 = off = the build before it): the drop fallback over
//! the N lowest ground nodes inside the target when a call would end the build
//! (`WallConfig::drop_fallback`),
//! `--drop-spacing M` (0.3) and `--drop-checks N` (12): its drop points' spacing and its
//! whole-wall check budget,
//! `--no-valley` (no valley candidates), `--no-route-rest` (do not rest the resting
//! route's unsupported fits), `--verify N` (whole-wall checks per call, 0 = off),
//! `--valley-inset M` (0.1), `--valley-insets N` (1: inset levels behind the face),
//! `--widenings N` (3: rim-band doublings), `--rim-per-face N` (8), `--no-planar` (plain convex hulls as physics shapes
//! instead of planarised ones), `--planar-offset M` (0.003), `--physics-tolerance M` (0 = off; session 34: each
//! physics shape simplified to the tolerance hull of its vertices, `WallStone::with_physics_tolerance`), `--no-face-quads` (parry's own face
//! manifolds in every rapier world), `--no-polygon-contacts` (equilibrium on rapier's
//! manifolds), `--no-seats` (no seat candidates), `--roll N` (12; rolled candidates per
//! failed call, 0 = off), `--w-size W` (size term weight), session 7: `--course` / `--no-course` (course rule on / off; default off),
//! `--course-band M` (0.3), `--course-window M` (0.4), `--w-course-size W` (0.5); session 8:
//! `--rim-course` (course level from the rim as in session 7 instead of the section),
//! `--course-section-window M` (0.6), `--hearting` / `--no-hearting`, `--hearting-cost C`
//! (0.25), `--hearting-depth M` (0.2), `--hearting-fallback` (hearting only in a last pass
//! after every band widening failed); session 10: `--edge` (on-edge orientations, default
//! off), `--edge-ratio R` (0.8), `--gap` (gap bedding, default off), `--gap-width M` (0.3),
//! `--gap-bearing M` (0.15); session 11: `--hole-width M` (0 = off; narrow-hole skipping),
//! `--hole-depth M` (0.15), `--hole-across M` (0.3), `--final-abs` / `--no-final-abs` (absolute long check),
//! `--final-creep V` (0.0005 m/s), `--final-check-time S` (5), `--diag` (candidate outcomes by route over all
//! calls in `diagnosis`), `--probe-long S` (after every placement a further S-second
//! settle of a copy of the wall, reported in `diagnosis.long_probes`); session 12:
//! `--settle-as-built` (settle the as-built wall once before each call's checks, off),
//! `--support-probe N` (0; per rim band N fits the ground-map support test rejected are
//! judged by the later stages anyway, summed in `diagnosis.support_probe`),
//! `--bottom-support` (bottom-surface support test as a second chance, off),
//! `--wall-check-rounds N` (1; rounds of whole-wall checks over the feasible list),
//! `--physics-rounds N` (`max_physics_rounds`, 4), `--neighbour-move M`
//! (`max_neighbour_move`, 0.005 m),
//! session 13: `--rescue F` (`rescue_budget`, 0 = off: one more pass with the search
//! budgets x F when a call finds nothing), `--min-feasible N` (`min_feasible`, 1),
//! `--contact-start` (`contact_start`, off: every candidate settle starts at contact),
//! `--check-from-settled` / `--no-check-from-settled` (`wall_check_from_settled`, on
//! since session 13: whole-wall checks start the neighbours where the candidate's
//! settle left them),
//! session 14: `--w-course-mass W` (`w_course_mass`, 0 = off), `--placement-check` /
//! `--no-placement-check` (`placement_check`, off; stderr `placement checks N refused M` per call); session 15:
//! `--clustering` (`terrain_contact_clustering` on: rapier's contact clustering in every
//! wall world; default off), `--terrain FILE` (an elevation-map file in the wall frame, e.g.
//! fixtures/terrain/wall_seedS.json, the wall mission's ground; default: flat at z = 0),
//! `--margin-trace` (in `diagnosis.margin_trace`: the whole-wall margin of every prefix
//! of the wall, per direction, and the final wall in rapier for 3 s under gravity tilted
//! by α = 0.01 / 0.03 / 0.05 / 0.1 in the weakest direction, and the final margin with
//! `contact_gap` 0.01 / 0.02 m instead of 0.005). Per stone and in the totals, `cpu_seconds` is the process
//! CPU time of the planning call (both threads; about twice the unloaded wall time on
//! the 2 cores when both are busy). Session 16: `--resampled-region` /
//! `--no-resampled-region` (`resampled_region_collider`, on: a planar terrain region of
//! the candidate settle as in session 13; off: the map's own nodes as in sessions 14-15),
//! `--final-credit` (`final_check_credit`: the absolute long check credits a placed
//! stone's own motion in the wall alone; stderr `credit checks N passed M` per call),
//! `--final-move M` (`max_final_move`, 0.01 m), `--check-recycling M`
//! (`wall_check_recycling`, 0 = off: rapier's contact recycling in the whole-wall checks
//! below this drift, m); the failure JSON's `unsettled` counts which settle limit the
//! unsettled candidates of the last call broke; `--settle-extend S` (`settle_extend`, 0 =
//! off: a candidate still moving faster than `max_wall_creep` at the end of its settle
//! settles S s more), `--check-first` (`wall_check_first` on: the first stone goes
//! through the whole-wall checks too). Session 17: `--check-budget N`
//! (`wall_check_budget`, 0 = off: whole-wall check rounds go on until N feasible
//! candidates per rim band went through the short check; stderr `wall checks N long M
//! blamed ...` per call); the failure JSON's `blocking_stone` is the placed stone every
//! failed whole-wall check of the last call blamed; `--no-physics-support`
//! (`physics_support` off: no fits that failed the ground-map support test fill the
//! pre-screen). Session 18: with `--diag`, `diagnosis.fit_support` bins every simulated
//! candidate by its fitted-pose support (`CandidateReport::fit_support`: CoM inside the
//! touching polygon, steepest slope, supporters) into came to rest / fell; every call that
//! names a blocking stone settles the as-built wall alone for `final_check_time` and
//! reports that stone's displacement in `diagnosis.blocking_stone_alone`. Session 19:
//! `--support-first M` (`support_first_com`, 0 = off: the fits whose CoM lies at least M
//! inside their touching polygon go first into physics), `--rough-recycling M`
//! (`rough_check_recycling`, 0.002; 0 = off: `wall_check_recycling` = M when the terrain is
//! rough), `--rough-rms M` (`rough_terrain_rms`, 0.002: the roughness threshold); the
//! config JSON's `terrain_roughness_m` and `rough_recycling_active`. Session 20: `--slide M`
//! (`slide_com`, 0 = off: fits whose CoM lies less than M inside their touching polygon
//! slide inward up to `--slide-max M` (`slide_max`, 0.1) until it lies M inside), stderr
//! `slid N` per call. Session 27: `--reserve W` (`w_reserve`, 0 = off: the candidates of
//! stones too wide to lie flat under the top cost 1 − W (1 − r) times their total, r the
//! share of the height left in which they still can), `--heavy-trace KG` (per call, in
//! `diagnosis.heavy_trace`: the chosen candidate and, for every stone heavier than KG, its
//! candidates by outcome, its cheapest geometric and physics survivors and how many
//! cheaper geometric survivors the call had), `--face-miss-open-top` (`face_miss_open_top`,
//! off: the face-miss share leaves out the set-back open top edge), `--face-miss-scaled`
//! (`face_miss_scaled`, off: stones above the median volume are judged at a tolerance
//! scaled by (V ÷ V_median)^⅓). Session 28: `--edge-drop` (`edge_drop`, off: when the
//! drop fallback found nothing, one more pass over its drop points with the stones wider
//! than the target there in on-edge orientations), `--edge-drop-top` (`edge_drop_top`,
//! off: with `--edge-drop`, the stones wider than the target's top at every drop point),
//! `--edge-trace` (in
//! `diagnosis.edge_trace`: the candidates of the stones wider than the top (middle
//! principal extent > `--top`) over every call's returned pass, by the angle of the
//! stone's smallest principal axis to the across-wall direction (15° bins) and by stage,
//! for the stones left unplaced and the ones placed, and the final call's alone).
//! Prints one JSON object on stdout, progress on stderr.

mod common;

use std::time::Instant;

use drystone_planner::faces::FaceConfig;
use drystone_planner::wall::{
    AsBuilt, CandidateOutcome, CandidateReport, DefaultPorts, ElevationMap, FitSupport,
    PlacedWallStone, WallConfig, WallPlanStatus, WallStone, WallTarget, face_deviation,
    plan_next_stone, rim_path, settle_wall, settle_wall_tilted, stage_counts, terrain_roughness,
    wall_equilibrium,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde_json::json;

fn arg<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> T {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn random_rotation(rng: &mut ChaCha8Rng) -> UnitQuaternion<f64> {
    let u: [f64; 3] = [rng.random(), rng.random(), rng.random()];
    let (s1, s2) = ((1.0 - u[0]).sqrt(), u[0].sqrt());
    let t = std::f64::consts::TAU;
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        s2 * (t * u[2]).cos(),
        s1 * (t * u[1]).sin(),
        s1 * (t * u[1]).cos(),
        s2 * (t * u[2]).sin(),
    ))
}

/// Reads an elevation-map file (`"drystone elevation map v1"`, JSON with `x0`, `y0`,
/// `cell`, `nx`, `ny` and row-major `heights`, in the wall frame), as written by
/// mission-sim's `export_terrain` example.
fn read_terrain(path: &str) -> Result<ElevationMap, String> {
    let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
    if v["format"] != "drystone elevation map v1" {
        return Err(format!("unknown format {}", v["format"]));
    }
    let num = |k: &str| v[k].as_f64().ok_or_else(|| format!("field {k} missing"));
    let cnt = |k: &str| {
        v[k].as_u64()
            .map(|n| n as usize)
            .ok_or_else(|| format!("field {k} missing"))
    };
    let heights: Vec<f64> = v["heights"]
        .as_array()
        .ok_or("field heights missing")?
        .iter()
        .map(|h| h.as_f64().unwrap_or(f64::NAN))
        .collect();
    ElevationMap::new(
        num("x0")?,
        num("y0")?,
        num("cell")?,
        cnt("nx")?,
        cnt("ny")?,
        heights,
    )
    .map_err(|e| e.to_string())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = arg(&args, "--seed", 1);
    let n_stones: usize = arg(&args, "--stones", 40);
    let min_kg: f64 = arg(&args, "--min-kg", 230.0);
    let max_kg: f64 = arg(&args, "--max-kg", 1550.0);
    let length: f64 = arg(&args, "--length", 5.0);
    let height: f64 = arg(&args, "--height", 3.0);
    let base: f64 = arg(&args, "--base", 1.6);
    let top: f64 = arg(&args, "--top", 0.9);
    let noise_mm: f64 = arg(&args, "--noise-mm", 0.0);
    let noise_deg: f64 = arg(&args, "--noise-deg", 0.0);
    let settle_s: f64 = arg(&args, "--settle", 2.0);
    let final_s: f64 = arg(&args, "--final", 5.0);
    let svg: String = arg(&args, "--svg", String::new());
    let verbose = args.iter().any(|a| a == "--verbose");
    let rest_stock = args.iter().any(|a| a == "--rest-stock");
    // session 11 diagnosis: candidate outcomes by route over all calls, and a long
    // settle of the as-built wall after every placement (does not change the wall)
    let diag = args.iter().any(|a| a == "--diag");
    let margin_trace = args.iter().any(|a| a == "--margin-trace");
    let probe_long: f64 = arg(&args, "--probe-long", 0.0);
    // session 27: per call, the heavy stones' best candidates against the chosen one
    let heavy_kg: f64 = arg(&args, "--heavy-trace", 0.0);
    // session 28: the wide stones' candidates by orientation (reporting only)
    let edge_trace = args.iter().any(|a| a == "--edge-trace");
    let mut edge_tab: EdgeTable = std::collections::BTreeMap::new();
    let mut edge_cache: std::collections::HashMap<String, (Vector3<f64>, [f64; 3])> =
        std::collections::HashMap::new();
    let mut heavy_calls: Vec<serde_json::Value> = Vec::new();
    let mut diag_table: std::collections::BTreeMap<(String, String), usize> =
        std::collections::BTreeMap::new();
    // session 18: simulated candidates by their fitted-pose support features,
    // (feature, bin) -> (came to rest, fell)
    let mut fall_table: std::collections::BTreeMap<(String, String), (usize, usize)> =
        std::collections::BTreeMap::new();
    // session 18: per call that named a blocking stone, that stone in the wall alone
    let mut blocker_alone: Vec<serde_json::Value> = Vec::new();
    let mut probes: Vec<serde_json::Value> = Vec::new();
    let mut cfg = WallConfig {
        knn_k: arg(&args, "--knn", WallConfig::default().knn_k),
        max_physics_candidates: arg(
            &args,
            "--phys",
            WallConfig::default().max_physics_candidates,
        ),
        w_rotation: arg(&args, "--w-rotation", 0.0),
        // session 21: the tilt of the stone's vertical (cost per rad; cap in degrees)
        w_tilt: arg(&args, "--w-tilt", 0.0),
        max_tilt: arg(&args, "--max-tilt", 180.0f64).to_radians(),
        ..WallConfig::default()
    };
    let max_place: usize = arg(&args, "--max-place", usize::MAX);
    if args.iter().any(|a| a == "--no-rest") {
        cfg.rest_unsupported = false;
    }
    if args.iter().any(|a| a == "--no-equilibrium") {
        cfg.use_equilibrium = false;
    }
    if args.iter().any(|a| a == "--no-valley") {
        cfg.valley_candidates = false;
    }
    if args.iter().any(|a| a == "--no-seats") {
        cfg.seat_candidates = false;
    }
    if args.iter().any(|a| a == "--no-polygon-contacts") {
        cfg.polygon_contacts = false;
    }
    cfg.roll_candidates = arg(&args, "--roll", cfg.roll_candidates);
    cfg.w_size = arg(&args, "--w-size", cfg.w_size);
    if args.iter().any(|a| a == "--course") {
        cfg.course_rule = true;
    }
    if args.iter().any(|a| a == "--no-course") {
        cfg.course_rule = false;
    }
    cfg.course_band = arg(&args, "--course-band", cfg.course_band);
    cfg.course_window = arg(&args, "--course-window", cfg.course_window);
    cfg.w_course_size = arg(&args, "--w-course-size", cfg.w_course_size);
    if args.iter().any(|a| a == "--rim-course") {
        cfg.course_section = false;
    }
    cfg.course_section_window = arg(&args, "--course-section-window", cfg.course_section_window);
    cfg.course_section_percentile =
        arg(&args, "--course-percentile", cfg.course_section_percentile);
    cfg.hearting_share = arg(&args, "--hearting-share", cfg.hearting_share);
    cfg.big_first_quantile = arg(&args, "--big-first", cfg.big_first_quantile);
    cfg.big_first_height = arg(&args, "--big-first-height", cfg.big_first_height);
    if args.iter().any(|a| a == "--hearting") {
        cfg.hearting_candidates = true;
    }
    if args.iter().any(|a| a == "--no-hearting") {
        cfg.hearting_candidates = false;
    }
    cfg.hearting_cost = arg(&args, "--hearting-cost", cfg.hearting_cost);
    if args.iter().any(|a| a == "--hearting-fallback") {
        cfg.hearting_fallback = true;
    }
    cfg.hearting_min_depth = arg(&args, "--hearting-depth", cfg.hearting_min_depth);
    if args.iter().any(|a| a == "--edge") {
        cfg.edge_candidates = true;
    }
    cfg.edge_width_ratio = arg(&args, "--edge-ratio", cfg.edge_width_ratio);
    if args.iter().any(|a| a == "--gap") {
        cfg.gap_candidates = true;
    }
    cfg.gap_max_width = arg(&args, "--gap-width", cfg.gap_max_width);
    cfg.gap_bearing = arg(&args, "--gap-bearing", cfg.gap_bearing);
    cfg.hole_skip_width = arg(&args, "--hole-width", cfg.hole_skip_width);
    if args.iter().any(|a| a == "--final-abs") {
        cfg.final_check_absolute = true;
    }
    cfg.support_probe = arg(&args, "--support-probe", cfg.support_probe);
    cfg.wall_check_rounds = arg(&args, "--wall-check-rounds", cfg.wall_check_rounds);
    cfg.max_physics_rounds = arg(&args, "--physics-rounds", cfg.max_physics_rounds);
    cfg.rescue_budget = arg(&args, "--rescue", cfg.rescue_budget);
    cfg.min_feasible = arg(&args, "--min-feasible", cfg.min_feasible);
    cfg.contact_start = args.iter().any(|a| a == "--contact-start");
    if args.iter().any(|a| a == "--check-from-settled") {
        cfg.wall_check_from_settled = true;
    }
    if args.iter().any(|a| a == "--no-check-from-settled") {
        cfg.wall_check_from_settled = false;
    }
    cfg.max_neighbour_move = arg(&args, "--neighbour-move", cfg.max_neighbour_move);
    cfg.w_course_mass = arg(&args, "--w-course-mass", cfg.w_course_mass);
    // session 27: the course-aware reserve
    cfg.w_reserve = arg(&args, "--reserve", cfg.w_reserve);
    // session 27 (planner2): the face-miss share without the open top edge
    if args.iter().any(|a| a == "--face-miss-open-top") {
        cfg.face_miss_open_top = true;
    }
    if args.iter().any(|a| a == "--face-miss-scaled") {
        cfg.face_miss_scaled = true;
    }
    if args.iter().any(|a| a == "--placement-check") {
        cfg.placement_check = true;
    }
    if args.iter().any(|a| a == "--no-placement-check") {
        cfg.placement_check = false;
    }
    if args.iter().any(|a| a == "--clustering") {
        cfg.terrain_contact_clustering = true;
    }
    if args.iter().any(|a| a == "--resampled-region") {
        cfg.resampled_region_collider = true;
    }
    if args.iter().any(|a| a == "--no-resampled-region") {
        cfg.resampled_region_collider = false;
    }
    if args.iter().any(|a| a == "--final-credit") {
        cfg.final_check_credit = true;
    }
    cfg.max_final_move = arg(&args, "--final-move", cfg.max_final_move);
    cfg.wall_check_recycling = arg(&args, "--check-recycling", cfg.wall_check_recycling);
    cfg.settle_extend = arg(&args, "--settle-extend", cfg.settle_extend);
    cfg.wall_check_budget = arg(&args, "--check-budget", cfg.wall_check_budget);
    if args.iter().any(|a| a == "--no-physics-support") {
        cfg.physics_support = false;
    }
    cfg.support_first_com = arg(&args, "--support-first", cfg.support_first_com);
    cfg.slide_com = arg(&args, "--slide", cfg.slide_com);
    cfg.slide_max = arg(&args, "--slide-max", cfg.slide_max);
    cfg.rough_check_recycling = arg(&args, "--rough-recycling", cfg.rough_check_recycling);
    cfg.rough_terrain_rms = arg(&args, "--rough-rms", cfg.rough_terrain_rms);
    // session 22: the plan robustness check
    cfg.robust_variants = arg(&args, "--robust", cfg.robust_variants);
    cfg.robust_tilt = arg(&args, "--robust-tilt", cfg.robust_tilt.to_degrees()).to_radians();
    cfg.robust_shift = arg(&args, "--robust-shift", cfg.robust_shift);
    cfg.robust_max_move = arg(&args, "--robust-max-move", cfg.robust_max_move);
    // session 24: damped rolled candidates
    cfg.roll_damping = arg(&args, "--roll-damping", cfg.roll_damping);
    // session 25: the drop fallback
    cfg.drop_fallback = arg(&args, "--drop", cfg.drop_fallback);
    // session 28: stones on edge over the drop points
    if args.iter().any(|a| a == "--edge-drop") {
        cfg.edge_drop = true;
    }
    if args.iter().any(|a| a == "--edge-drop-top") {
        cfg.edge_drop_top = true;
    }
    cfg.drop_spacing = arg(&args, "--drop-spacing", cfg.drop_spacing);
    cfg.drop_checks = arg(&args, "--drop-checks", cfg.drop_checks);
    if args.iter().any(|a| a == "--check-first") {
        cfg.wall_check_first = true;
    }
    if args.iter().any(|a| a == "--bottom-support") {
        cfg.bottom_support = true;
    }
    if args.iter().any(|a| a == "--settle-as-built") {
        cfg.settle_as_built = true;
    }
    if args.iter().any(|a| a == "--no-final-abs") {
        cfg.final_check_absolute = false;
    }
    cfg.max_final_creep = arg(&args, "--final-creep", cfg.max_final_creep);
    cfg.final_check_time = arg(&args, "--final-check-time", cfg.final_check_time);
    cfg.hole_skip_depth = arg(&args, "--hole-depth", cfg.hole_skip_depth);
    cfg.hole_skip_across = arg(&args, "--hole-across", cfg.hole_skip_across);
    if args.iter().any(|a| a == "--no-face-quads") {
        cfg.face_quads = false;
    }
    if args.iter().any(|a| a == "--no-route-rest") {
        cfg.rest_resting_route = false;
    }
    cfg.verify_candidates = arg(&args, "--verify", cfg.verify_candidates);
    cfg.valley_inset = arg(&args, "--valley-inset", cfg.valley_inset);
    cfg.valley_inset_steps = arg(&args, "--valley-insets", cfg.valley_inset_steps);
    cfg.band_widenings = arg(&args, "--widenings", cfg.band_widenings);
    cfg.max_rim_points_per_face = arg(&args, "--rim-per-face", cfg.max_rim_points_per_face);

    let planar = if args.iter().any(|a| a == "--no-planar") {
        None
    } else {
        Some(arg(&args, "--planar-offset", WallStone::PLANAR_OFFSET))
    };
    // session 34: `--physics-tolerance T` simplifies each stone's physics shape (m; 0 = off)
    let phys_tol: f64 = arg(&args, "--physics-tolerance", 0.0);
    let set = match common::load_fixture_set("boulders") {
        Some(Ok(s)) => s,
        Some(Err(e)) => {
            eprintln!("fixture error: {e}");
            std::process::exit(1);
        }
        None => {
            eprintln!("fixtures/stones/boulders is missing");
            std::process::exit(1);
        }
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut pool: Vec<_> = set
        .into_iter()
        .filter(|s| {
            let m = s
                .mesh
                .mass_properties(s.density)
                .map(|p| p.mass)
                .unwrap_or(0.0);
            m >= min_kg - 1.0 && m <= max_kg
        })
        .collect();
    pool.shuffle(&mut rng);
    pool.truncate(n_stones);
    // "turned by the seed": each stone lies in a random orientation
    let turns: Vec<UnitQuaternion<f64>> = pool.iter().map(|_| random_rotation(&mut rng)).collect();
    let prepared: Vec<_> = pool
        .par_iter()
        .zip(&turns)
        .map(|(s, q)| {
            let mesh = s
                .mesh
                .transformed(&Isometry3::from_parts(Translation3::identity(), *q));
            (
                s.id.clone(),
                WallStone::with_physics_shape(
                    s.id.clone(),
                    &mesh,
                    s.density,
                    FaceConfig::default().max_normal_deviation,
                    planar,
                )
                .and_then(|w| {
                    if phys_tol > 0.0 {
                        w.with_physics_tolerance(phys_tol)
                    } else {
                        Ok(w)
                    }
                }),
            )
        })
        .collect();
    let mut inventory: Vec<WallStone> = Vec::new();
    for (id, w) in prepared {
        match w {
            Ok(mut w) => {
                w.current_orientation = Some(UnitQuaternion::identity());
                // session 21, `--rest-stock`: the stone lies on its largest stable hull
                // facet (as a stone in a stock pile), not in the seed's random turn
                if rest_stock && let Some(n) = w.rest_normals().first() {
                    let down = -Vector3::z();
                    w.current_orientation = Some(
                        UnitQuaternion::rotation_between(n, &down).unwrap_or_else(|| {
                            UnitQuaternion::from_axis_angle(
                                &Vector3::x_axis(),
                                std::f64::consts::PI,
                            )
                        }),
                    );
                }
                inventory.push(w);
            }
            Err(e) => eprintln!("skipping {id}: {e}"),
        }
    }
    let n_inventory = inventory.len();
    let target = WallTarget::double_faced(length, height, base, top, Isometry3::identity())
        .expect("valid wall");
    let terrain_file: String = arg(&args, "--terrain", String::new());
    let terrain = if terrain_file.is_empty() {
        ElevationMap::flat(-2.0, -3.0, length + 2.0, 3.0, 0.1, 0.0).expect("terrain")
    } else {
        match read_terrain(&terrain_file) {
            Ok(m) => m,
            Err(e) => {
                eprintln!("terrain file {terrain_file}: {e}");
                std::process::exit(1);
            }
        }
    };
    let roughness = terrain_roughness(&target, &terrain);
    eprintln!("terrain roughness under the target: {roughness:?} m");
    let mut as_built = AsBuilt {
        terrain,
        placed: Vec::new(),
    };
    let mut per_stone = Vec::new();
    let mut tilts_deg: Vec<f64> = Vec::new();
    let mut seconds = Vec::new();
    let mut cpus: Vec<f64> = Vec::new();
    let mut max_place_settle: f64 = 0.0;
    let mut stop_reason = String::from("inventory empty");
    let mut failure = serde_json::Value::Null;
    let t_all = Instant::now();
    let mut probe_sum = drystone_planner::wall::SupportProbe::default();
    // contact starts over all calls: raised, lowered, largest raise, largest lowering
    let mut start_sum = (0usize, 0usize, 0.0f64, 0.0f64);
    // deepest candidate/placed overlap at the start of the whole-wall checks, per call
    let mut overlap_max = 0.0f64;
    let mut overlaps: Vec<f64> = Vec::new();
    while !inventory.is_empty() && as_built.placed.len() < max_place {
        let cpu0 = cpu_seconds();
        let plan = match plan_next_stone(&target, &as_built, &inventory, &cfg, &mut DefaultPorts) {
            Ok(p) => p,
            Err(e) => {
                stop_reason = format!("error: {e}");
                break;
            }
        };
        seconds.push(plan.seconds);
        if cfg.final_check_credit {
            eprintln!(
                "  credit checks {} passed {} alone worst {:?}",
                plan.stats.credit_checks, plan.stats.credit_passed, plan.stats.credit_alone_worst
            );
        }
        if cfg.wall_check_budget > 0 {
            eprintln!(
                "  wall checks {} long {} blamed {:?} x{} other {}",
                plan.stats.wall_checks,
                plan.stats.final_checks,
                plan.stats.wall_blamed_stone,
                plan.stats.wall_blamed_checks,
                plan.stats.wall_blamed_other
            );
        }
        if cfg.slide_com > 0.0 {
            eprintln!("  slid {}", plan.stats.slid);
        }
        if cfg.drop_fallback > 0 && plan.reason.contains("drop fallback") {
            eprintln!(
                "  drop fallback ran: rechecked {} passed {}",
                plan.stats.drop_rechecked.0, plan.stats.drop_rechecked.1
            );
        }
        if cfg.placement_check {
            eprintln!(
                "  placement checks {} refused {}",
                plan.stats.placement_checks, plan.stats.placement_refused
            );
        }
        start_sum.0 += plan.stats.start_raised;
        start_sum.1 += plan.stats.start_lowered;
        start_sum.2 = start_sum.2.max(plan.stats.start_raised_max);
        start_sum.3 = start_sum.3.max(plan.stats.start_lowered_max);
        overlap_max = overlap_max.max(plan.stats.wall_check_overlap);
        overlaps.push(plan.stats.wall_check_overlap);
        let cpu = cpu_seconds() - cpu0;
        cpus.push(cpu);
        if verbose {
            eprintln!("stats {:?}", plan.stats);
            for c in plan.candidates.iter().take(plan.stats.simulated + 3) {
                eprintln!(
                    "  stone {} face {} {:?} total {:.3} margin {:?} {:?}",
                    c.stone, c.face, c.route, c.terms.total, c.margin, c.outcome
                );
            }
            let mut counts = std::collections::BTreeMap::new();
            for c in &plan.candidates {
                let k = format!("{:?}", c.outcome);
                let k = k.split('(').next().unwrap_or("").to_string();
                *counts.entry(k).or_insert(0usize) += 1;
            }
            eprintln!("  outcomes {counts:?}");
        }
        probe_sum = probe_sum.plus(plan.stats.support_probe);
        if heavy_kg > 0.0 {
            heavy_calls.push(heavy_call(
                &plan,
                &inventory,
                heavy_kg,
                (base, top, height),
                as_built.placed.len() + 1,
            ));
        }
        if edge_trace {
            let last = plan.status != WallPlanStatus::Planned;
            edge_trace_call(
                &plan,
                &inventory,
                top,
                last,
                &cfg,
                &mut edge_cache,
                &mut edge_tab,
            );
        }
        if diag {
            for c in &plan.candidates {
                *diag_table
                    .entry((route_label(c), outcome_class(&c.outcome, &cfg)))
                    .or_insert(0) += 1;
            }
            *diag_table
                .entry(("Resting+edge".into(), "dropped as too low".into()))
                .or_insert(0) += plan.stats.edge_low;
            for c in &plan.candidates {
                let Some(fs) = c.fit_support else { continue };
                let fell = matches!(c.outcome, CandidateOutcome::Unsettled(..));
                for key in fall_bins(c, &fs) {
                    let e = fall_table.entry(key).or_insert((0, 0));
                    if fell {
                        e.1 += 1;
                    } else {
                        e.0 += 1;
                    }
                }
            }
        }
        // session 18: is the stone every failed whole-wall check blamed unstable in the
        // as-built wall alone (no candidate)? Then the wall model is at fault.
        if let Some(k) = plan.stats.blocking_stone() {
            match settle_wall(&as_built, &cfg, cfg.final_check_time) {
                Ok(ws) => {
                    let d = ws.displacement.get(k).copied();
                    eprintln!(
                        "  blocking stone #{k} alone: moved {:?} m in {} s (wall max {:.4} m)",
                        d, cfg.final_check_time, ws.max_displacement
                    );
                    blocker_alone.push(json!({
                        "call": as_built.placed.len() + 1,
                        "placed_index": k,
                        "stone_id": as_built.placed.get(k).map(|p| p.stone.id.clone()),
                        "checks": plan.stats.wall_blamed_checks,
                        "planned": plan.status == WallPlanStatus::Planned,
                        "alone_seconds": cfg.final_check_time,
                        "alone_displacement_m": d,
                        "alone_wall_max_m": ws.max_displacement,
                        "unstable_alone": d.map(|d| d > cfg.max_final_move),
                    }));
                }
                Err(e) => eprintln!("  blocking stone #{k} alone: settle error {e}"),
            }
        }
        if plan.status != WallPlanStatus::Planned {
            stop_reason = plan.reason.clone();
            // why each remaining stone failed: the furthest stage it reached
            let mut outcome_counts = std::collections::BTreeMap::new();
            for c in &plan.candidates {
                let k = format!("{:?}", c.outcome);
                let k = k.split('(').next().unwrap_or("").to_string();
                *outcome_counts.entry(k).or_insert(0usize) += 1;
            }
            // session 16: which settle limit the unsettled candidates broke
            let (mut un, mut far, mut turned, mut slow_only) = (0usize, 0usize, 0usize, 0usize);
            let mut moved_m: Vec<f64> = Vec::new();
            for c in &plan.candidates {
                if let CandidateOutcome::Unsettled(d, r, v) = c.outcome {
                    un += 1;
                    far += usize::from(d > cfg.max_settle_move);
                    turned += usize::from(r > cfg.max_settle_rotation);
                    slow_only += usize::from(
                        d <= cfg.max_settle_move
                            && r <= cfg.max_settle_rotation
                            && v > cfg.rest_speed,
                    );
                    moved_m.push(d);
                }
            }
            moved_m.sort_by(f64::total_cmp);
            // session 17: the last call's outcomes by route ("+ps": physics-judged support)
            let mut by_route = std::collections::BTreeMap::new();
            for c in &plan.candidates {
                *by_route
                    .entry(format!(
                        "{} {}",
                        route_label(c),
                        outcome_class(&c.outcome, &cfg)
                    ))
                    .or_insert(0usize) += 1;
            }
            failure = json!({
                "last_call_by_route": by_route,
                "unsettled": {
                    "candidates": un,
                    "moved_too_far": far,
                    "rotated_too_far": turned,
                    "only_still_moving": slow_only,
                    "moved_m_median": moved_m.get(moved_m.len() / 2),
                },
                "placed_before": as_built.placed.len(),
                // session 17: the placed stone every failed whole-wall check blamed
                "blocking_stone": plan.stats.blocking_stone(),
                "wall_blamed": [plan.stats.wall_blamed_stone, Some(plan.stats.wall_blamed_checks), Some(plan.stats.wall_blamed_other)],
                "stones_by_furthest_stage": stage_counts(&plan.stone_stages),
                "last_band_outcomes": outcome_counts,
                "per_stone": plan.stone_stages.iter().map(|s| json!({
                    "stone_id": inventory[s.stone].id,
                    "mass_kg": inventory[s.stone].mass().mass,
                    "stage": format!("{:?}", s.stage),
                    "candidates": s.candidates,
                    "by_stage": s.by_stage,
                })).collect::<Vec<_>>(),
            });
            eprintln!("no solution: {}", plan.reason);
            break;
        }
        let Some(si) = plan.stone else { break };
        let chosen = plan
            .candidates
            .iter()
            .find(|c| c.outcome == CandidateOutcome::Chosen);
        let route = chosen.map(|c| format!("{:?}", c.route)).unwrap_or_default();
        let rim_z = chosen.map(|c| c.rim_point[2]);
        let physics_support = chosen.is_some_and(|c| c.physics_support);
        let stone = inventory.remove(si);
        // placement error
        let dq = if noise_deg > 0.0 {
            let axis = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            UnitQuaternion::from_scaled_axis(
                axis.try_normalize(1e-9).unwrap_or_else(Vector3::z) * noise_deg.to_radians(),
            )
        } else {
            UnitQuaternion::identity()
        };
        let dp = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(0.0..1.0),
        ) * noise_mm
            * 1e-3;
        let t_com = stone.com_pose(&plan.t_world_stone);
        let t_noisy = Isometry3::from_parts(
            Translation3::from(t_com.translation.vector + dp),
            dq * t_com.rotation,
        );
        let placed_pose = stone.mesh_pose(&t_noisy);
        let id = stone.id.clone();
        as_built.placed.push(PlacedWallStone {
            stone,
            t_world_stone: placed_pose,
        });
        let st = settle_wall(&as_built, &cfg, settle_s).expect("settle");
        let new_disp = st.displacement.last().copied().unwrap_or(0.0);
        max_place_settle = max_place_settle.max(new_disp);
        for (p, t) in as_built.placed.iter_mut().zip(&st.poses) {
            p.t_world_stone = *t;
        }
        if probe_long > 0.0 {
            let pr = settle_wall(&as_built, &cfg, probe_long).expect("probe settle");
            let mut d: Vec<(usize, f64)> = pr.displacement.iter().copied().enumerate().collect();
            d.sort_by(|a, b| b.1.total_cmp(&a.1));
            eprintln!(
                "  probe {probe_long} s after placement {}: max {:.4} m, worst {:?}",
                as_built.placed.len(),
                pr.max_displacement,
                d.iter()
                    .take(3)
                    .map(|&(i, m)| (i + 1, (m * 1e4).round() / 1e4))
                    .collect::<Vec<_>>()
            );
            probes.push(json!({
                "placement": as_built.placed.len(),
                "max_m": pr.max_displacement,
                "worst": d.iter().take(3).map(|&(i, m)| json!([i + 1, m])).collect::<Vec<_>>(),
            }));
        }
        let t = plan.t_world_stone;
        let (r, pch, y) = t.rotation.euler_angles();
        // session 21: the tilt of the stone's vertical at the returned pose from its
        // start orientation (the identity, or its rest on the largest facet)
        let start = as_built
            .placed
            .last()
            .and_then(|p| p.stone.current_orientation)
            .unwrap_or_else(UnitQuaternion::identity);
        let tilt_deg = drystone_planner::wall::vertical_tilt(&start, &t.rotation).to_degrees();
        tilts_deg.push(tilt_deg);
        // how the stone sits: its extent across the wall (y) against its principal extents
        let across_wall_m = as_built.placed.last().map(|p| {
            let (lo, hi) = p.stone.mesh().transformed(&t).aabb();
            hi.y - lo.y
        });
        let principal_m = as_built.placed.last().map(|p| {
            let fr = drystone_planner::mesh::principal_frame(p.stone.mass());
            let e = drystone_planner::mesh::extents_in_frame(p.stone.mesh(), &fr);
            [e.x, e.y, e.z]
        });
        eprintln!(
            "[{:>2}] {id} {route}{} face-miss {:.2} gap-under {:.3} m³ margin {:?} settle {:.3} m  {:.2} s",
            as_built.placed.len(),
            if physics_support {
                " (physics support)"
            } else {
                ""
            },
            plan.terms.face_miss_fraction,
            plan.terms.gap_under_m3,
            plan.stability_margin.map(|m| (m * 1000.0).round() / 1000.0),
            new_disp,
            plan.seconds
        );
        per_stone.push(json!({
            "stone_id": id,
            "route": route,
            "rim_z": rim_z,
            "course_level_m": plan.stats.course_level_m,
            "course_band_m": plan.stats.course_band_m,
            "mass_kg": as_built.placed.last().map(|p| p.stone.mass().mass),
            "support_judged_by_physics": physics_support,
            "pose": {"xyz": [t.translation.x, t.translation.y, t.translation.z], "rpy": [r, pch, y]},
            "across_wall_m": across_wall_m,
            "tilt_deg": tilt_deg,
            "principal_extents_m": principal_m,
            "score_terms": plan.terms,
            "stability_margin": plan.stability_margin,
            "settle_after_placement_m": new_disp,
            "placement_direction": [plan.placement_direction.x, plan.placement_direction.y, plan.placement_direction.z],
            "candidates": plan.stats,
            "seconds": plan.seconds,
            "cpu_seconds": cpu,
        }));
    }
    // final check: 5 s more of the settled wall
    let fin = if as_built.placed.is_empty() {
        None
    } else {
        settle_wall(&as_built, &cfg, final_s).ok()
    };
    let eq = if as_built.placed.is_empty() {
        None
    } else {
        wall_equilibrium(&as_built, &cfg).ok()
    };
    // a negative whole-wall margin: the first placement after which it turns negative
    let first_negative = match &eq {
        Some(e) if e.margin < 0.0 => (1..=as_built.placed.len()).find(|&k| {
            let prefix = AsBuilt {
                terrain: as_built.terrain.clone(),
                placed: as_built.placed[..k].to_vec(),
            };
            wall_equilibrium(&prefix, &cfg).is_ok_and(|e| e.margin < 0.0)
        }),
        _ => None,
    };
    // session 12: where the whole-wall margin comes from (`--margin-trace`): the margin of
    // every prefix of the wall, the per-direction load factors, and rapier under gravity
    // tilted by α in the weakest direction
    let margin_trace = match (&eq, margin_trace) {
        (Some(e), true) => {
            let prefix: Vec<Option<f64>> = (1..=as_built.placed.len())
                .map(|k| {
                    let prefix = AsBuilt {
                        terrain: as_built.terrain.clone(),
                        placed: as_built.placed[..k].to_vec(),
                    };
                    wall_equilibrium(&prefix, &cfg).ok().map(|e| e.margin)
                })
                .collect();
            let tilts: Vec<serde_json::Value> = [0.01, 0.03, 0.05, 0.1]
                .iter()
                .map(|&a| {
                    let r =
                        settle_wall_tilted(&as_built, &cfg, 3.0, &(e.weakest_direction * a)).ok();
                    let worst = r.as_ref().and_then(|r| {
                        r.displacement
                            .iter()
                            .copied()
                            .enumerate()
                            .max_by(|x, y| x.1.total_cmp(&y.1))
                    });
                    json!({"alpha": a, "seconds": 3.0,
                           "max_displacement_m": worst.map(|w| w.1),
                           "stone_id": worst.map(|w| as_built.placed[w.0].stone.id.clone()),
                           "placed_index": worst.map(|w| w.0)})
                })
                .collect();
            // the contact set: stones that close a gap of a few mm under load
            let by_gap: Vec<serde_json::Value> = [0.01, 0.02]
                .iter()
                .map(|&g| {
                    let c = WallConfig {
                        contact_gap: g,
                        ..cfg
                    };
                    json!({"contact_gap_m": g,
                           "margin": wall_equilibrium(&as_built, &c).ok().map(|e| e.margin)})
                })
                .collect();
            json!({
                "margin_by_contact_gap": by_gap,
                "prefix_margins": prefix,
                "weakest_direction": [e.weakest_direction.x, e.weakest_direction.y, e.weakest_direction.z],
                "per_direction": e.per_direction.iter().map(|(d, a)| json!([d.x, d.y, *a])).collect::<Vec<_>>(),
                "rapier_tilted": tilts,
            })
        }
        _ => serde_json::Value::Null,
    };
    let devs: Vec<_> = (0..target.faces.len())
        .filter_map(|f| face_deviation(&target, &as_built, f, 0.05, 0.10, &cfg).ok())
        .collect();
    let built: usize = devs.iter().map(|d| d.built_cells).sum();
    let within = if built > 0 {
        devs.iter()
            .map(|d| d.within_fraction * d.built_cells as f64)
            .sum::<f64>()
            / built as f64
    } else {
        0.0
    };
    let mean_dev = if devs.is_empty() {
        0.0
    } else {
        devs.iter().map(|d| d.mean_abs_distance).sum::<f64>() / devs.len() as f64
    };
    let mut sorted = seconds.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted.get(sorted.len() / 2).copied().unwrap_or(0.0);
    let max_h = as_built
        .placed
        .iter()
        .map(|p| p.stone.mesh().transformed(&p.t_world_stone).aabb().1.z)
        .fold(0.0, f64::max);
    if !svg.is_empty()
        && let Some(d) = devs.first()
    {
        let _ = std::fs::write(&svg, elevation_svg(d));
    }
    // item 4: how much of the target can these stones fill?
    let target_volume = length * height * (base + top) / 2.0;
    let placed_volume: f64 = as_built.placed.iter().map(|p| p.stone.mass().volume).sum();
    let remaining_volumes: Vec<f64> = inventory.iter().map(|s| s.mass().volume).collect();
    let inventory_volume = placed_volume + remaining_volumes.iter().sum::<f64>();
    let filled = filled_target_volume(&as_built, length, height, base, top, 0.05);
    let solid = if filled > 0.0 {
        placed_volume / filled
    } else {
        0.0
    };
    let capacity = solid * target_volume;
    let fit_count = |mut v: Vec<f64>, smallest_first: bool| {
        v.sort_by(f64::total_cmp);
        if !smallest_first {
            v.reverse();
        }
        let mut room = capacity - placed_volume;
        let mut n = 0usize;
        for x in v {
            if x > room {
                break;
            }
            room -= x;
            n += 1;
        }
        as_built.placed.len() + n
    };
    let capacity_json = json!({
        "target_volume_m3": target_volume,
        "inventory_volume_m3": inventory_volume,
        "placed_volume_m3": placed_volume,
        "filled_target_volume_m3": filled,
        "built_solid_fraction": solid,
        "solid_fraction_needed_for_all": inventory_volume / target_volume,
        "stone_volume_that_fits_at_built_packing_m3": capacity,
        "stones_that_fit_at_built_packing_smallest_first": fit_count(remaining_volumes.clone(), true),
        "stones_that_fit_at_built_packing_largest_first": fit_count(remaining_volumes.clone(), false),
    });
    cpus.sort_by(f64::total_cmp);
    let cpu_median = cpus.get(cpus.len() / 2).copied().unwrap_or(0.0);
    // the final rim path (face, u, z, owner): where the course rule's level sits
    let final_rim: Vec<serde_json::Value> = rim_path(&target, &as_built, &cfg)
        .map(|r| {
            r.iter()
                .map(|p| json!([p.face, p.u, p.point.z, p.owner]))
                .collect()
        })
        .unwrap_or_default();
    let diag_json: Vec<serde_json::Value> = diag_table
        .iter()
        .map(|((r, o), n)| json!({"route": r, "outcome": o, "count": n}))
        .collect();
    let fall_json: Vec<serde_json::Value> = fall_table
        .iter()
        .map(|((f, b), (rest, fell))| json!({"feature": f, "bin": b, "rest": rest, "fell": fell}))
        .collect();
    let diagnosis = json!({"outcomes_by_route": diag_json, "long_probes": probes, "support_probe": probe_sum, "margin_trace": margin_trace, "fit_support": fall_json, "blocking_stone_alone": blocker_alone});
    let out = json!({
        "diagnosis": diagnosis,
        "final_rim_face_u_z_owner": final_rim,
        "seed": seed,
        "wall": {"length": length, "height": height, "base_width": base, "top_width": top},
        "config": {"edge_candidates": cfg.edge_candidates, "edge_width_ratio": cfg.edge_width_ratio,
                   "gap_candidates": cfg.gap_candidates, "hole_skip_width": cfg.hole_skip_width, "hole_skip_depth": cfg.hole_skip_depth, "hole_skip_across": cfg.hole_skip_across, "final_check_absolute": cfg.final_check_absolute, "settle_as_built": cfg.settle_as_built, "bottom_support": cfg.bottom_support, "wall_check_rounds": cfg.wall_check_rounds, "max_physics_rounds": cfg.max_physics_rounds, "max_neighbour_move": cfg.max_neighbour_move, "support_probe": cfg.support_probe, "max_final_creep": cfg.max_final_creep, "final_check_time": cfg.final_check_time, "gap_max_width": cfg.gap_max_width, "gap_bearing": cfg.gap_bearing,
                   "course_section": cfg.course_section, "hearting": cfg.hearting_candidates, "hearting_fallback": cfg.hearting_fallback, "course_rule": cfg.course_rule, "course_band": cfg.course_band,
                   "course_window": cfg.course_window, "w_course_size": cfg.w_course_size,
                   "w_size": cfg.w_size, "knn_k": cfg.knn_k, "max_physics_candidates": cfg.max_physics_candidates,
                   "w_rotation": cfg.w_rotation, "use_equilibrium": cfg.use_equilibrium,
                   "noise_mm": noise_mm, "noise_deg": noise_deg, "planar_offset": planar,
                   "valley_inset_steps": cfg.valley_inset_steps, "band_widenings": cfg.band_widenings,
                   "max_rim_points_per_face": cfg.max_rim_points_per_face, "verify_candidates": cfg.verify_candidates},
        "per_stone": per_stone,
        "totals": {
            "inventory": n_inventory,
            "placed": as_built.placed.len(),
            "unplaced": n_inventory - as_built.placed.len(),
            "placed_fraction": as_built.placed.len() as f64 / n_inventory.max(1) as f64,
            "stop_reason": stop_reason,
            "failure_breakdown": failure,
            "capacity": capacity_json,
            "built_height_m": max_h,
            "face_deviation_mean_m": mean_dev,
            "face_within_10cm_fraction": within,
            "face_built_cells": built,
            "max_settle_after_placement_m": max_place_settle,
            "max_settle_displacement_m": fin.as_ref().map(|f| f.max_displacement),
            "final_settle_largest": fin.as_ref().map(|f| {
                let mut d: Vec<(usize, f64)> = f.displacement.iter().copied().enumerate().collect();
                d.sort_by(|a, b| b.1.total_cmp(&a.1));
                d.iter().take(3).map(|&(i, m)| json!({"placed_index": i, "stone_id": as_built.placed[i].stone.id, "displacement_m": m})).collect::<Vec<_>>()
            }),
            "final_settle_seconds": final_s,
            "stability_margin": eq.as_ref().map(|e| e.margin),
            "equilibrium_solver_failures": eq.as_ref().map(|e| e.solver_failures),
            "margin_negative_from_placement": first_negative.map(|k| json!({
                "placement": k, "stone_id": as_built.placed[k - 1].stone.id})),
            "seconds_per_stone_median": median,
            "cpu_seconds_per_stone_median": cpu_median,
            "seconds_total": t_all.elapsed().as_secs_f64(),
        }
    });
    let mut out = out;
    if let Some(t) = out.get_mut("totals").and_then(|c| c.as_object_mut()) {
        t.insert("tilt_deg".into(), tilt_summary(&tilts_deg));
    }
    if let Some(c) = out.get_mut("config").and_then(|c| c.as_object_mut()) {
        c.insert("rescue_budget".into(), json!(cfg.rescue_budget));
        c.insert("w_tilt".into(), json!(cfg.w_tilt));
        c.insert("rest_stock".into(), json!(rest_stock));
        c.insert("max_tilt_deg".into(), json!(cfg.max_tilt.to_degrees()));
        c.insert("wall_check_budget".into(), json!(cfg.wall_check_budget));
        c.insert("min_feasible".into(), json!(cfg.min_feasible));
        c.insert("contact_start".into(), json!(cfg.contact_start));
        c.insert("w_course_mass".into(), json!(cfg.w_course_mass));
        c.insert("placement_check".into(), json!(cfg.placement_check));
        c.insert("support_first_com".into(), json!(cfg.support_first_com));
        c.insert("slide_com".into(), json!(cfg.slide_com));
        c.insert("slide_max".into(), json!(cfg.slide_max));
        c.insert("w_reserve".into(), json!(cfg.w_reserve));
        c.insert("face_miss_open_top".into(), json!(cfg.face_miss_open_top));
        c.insert("face_miss_scaled".into(), json!(cfg.face_miss_scaled));
        c.insert("drop_fallback".into(), json!(cfg.drop_fallback));
        c.insert("drop_spacing".into(), json!(cfg.drop_spacing));
        c.insert("drop_checks".into(), json!(cfg.drop_checks));
        c.insert("edge_drop".into(), json!(cfg.edge_drop));
        c.insert("edge_drop_top".into(), json!(cfg.edge_drop_top));
        c.insert("roll_damping".into(), json!(cfg.roll_damping));
        c.insert(
            "rough_check_recycling".into(),
            json!(cfg.rough_check_recycling),
        );
        c.insert("rough_terrain_rms".into(), json!(cfg.rough_terrain_rms));
        c.insert("terrain_roughness_m".into(), json!(roughness));
        c.insert(
            "rough_recycling_active".into(),
            json!(
                cfg.wall_check_recycling == 0.0
                    && cfg.rough_check_recycling > 0.0
                    && roughness.is_some_and(|r| r > cfg.rough_terrain_rms)
            ),
        );
        c.insert(
            "terrain".into(),
            json!(if terrain_file.is_empty() {
                "flat"
            } else {
                terrain_file.as_str()
            }),
        );
        c.insert(
            "wall_check_from_settled".into(),
            json!(cfg.wall_check_from_settled),
        );
    }
    if let Some(d) = out.get_mut("diagnosis").and_then(|c| c.as_object_mut()) {
        if heavy_kg > 0.0 {
            d.insert("heavy_trace".into(), json!(heavy_calls));
        }
        if edge_trace {
            let left: std::collections::HashSet<String> =
                inventory.iter().map(|s| s.id.clone()).collect();
            d.insert(
                "edge_trace".into(),
                edge_trace_json(&edge_tab, &edge_cache, &left, &as_built, top),
            );
        }
        d.insert(
            "contact_start".into(),
            json!({"raised": start_sum.0, "lowered": start_sum.1,
                   "raised_max_m": start_sum.2, "lowered_max_m": start_sum.3}),
        );
        d.insert(
            "wall_check_overlap".into(),
            json!({"max_m": overlap_max, "per_call_m": overlaps}),
        );
    }
    println!("{}", serde_json::to_string_pretty(&out).expect("json"));
}

/// Volume of the target below the upper envelope of the placed stones: over a grid
/// (`cell`) on the wall's footprint, the highest stone surface above each node, capped
/// by the battered target section there (x along the wall in [0, length], y across it,
/// faces from ±base/2 at z = 0 to ±top/2 at z = height). Columns no stone covers count 0.
fn filled_target_volume(
    as_built: &AsBuilt,
    length: f64,
    height: f64,
    base: f64,
    top: f64,
    cell: f64,
) -> f64 {
    let (b, t) = (base / 2.0, top / 2.0);
    let nx = (length / cell).ceil() as usize;
    let ny = (base / cell).ceil() as usize;
    let mut env = vec![f64::NEG_INFINITY; nx * ny];
    for p in &as_built.placed {
        let m = p.stone.mesh().transformed(&p.t_world_stone);
        for tri in &m.triangles {
            let [a, bb, c] = tri.map(|i| m.vertices[i as usize]);
            let (x0, x1) = (a.x.min(bb.x).min(c.x), a.x.max(bb.x).max(c.x));
            let (y0, y1) = (a.y.min(bb.y).min(c.y), a.y.max(bb.y).max(c.y));
            let det = (bb.x - a.x) * (c.y - a.y) - (c.x - a.x) * (bb.y - a.y);
            if det.abs() < 1e-14 {
                continue;
            }
            let i0 = ((x0 / cell - 0.5).ceil().max(0.0)) as usize;
            let j0 = (((y0 + b) / cell - 0.5).ceil().max(0.0)) as usize;
            for i in i0..nx {
                let x = (i as f64 + 0.5) * cell;
                if x > x1 {
                    break;
                }
                for j in j0..ny {
                    let y = (j as f64 + 0.5) * cell - b;
                    if y > y1 {
                        break;
                    }
                    let l1 = ((x - a.x) * (c.y - a.y) - (c.x - a.x) * (y - a.y)) / det;
                    let l2 = ((bb.x - a.x) * (y - a.y) - (x - a.x) * (bb.y - a.y)) / det;
                    if l1 >= 0.0 && l2 >= 0.0 && l1 + l2 <= 1.0 {
                        let z = a.z + l1 * (bb.z - a.z) + l2 * (c.z - a.z);
                        let e = &mut env[i + nx * j];
                        *e = e.max(z);
                    }
                }
            }
        }
    }
    let mut vol = 0.0;
    for j in 0..ny {
        let y = ((j as f64 + 0.5) * cell - b).abs();
        let z_face = if y <= t {
            height
        } else {
            height * (b - y) / (b - t)
        };
        for i in 0..nx {
            let h = env[i + nx * j];
            if h.is_finite() {
                vol += h.clamp(0.0, z_face) * cell * cell;
            }
        }
    }
    vol
}

/// A candidate's route for the diagnosis tables: "+edge" for an edge seat, "+ps" (session
/// 17) for a fit that failed the ground-map support test and went to physics
/// (`physics_support`).
/// Did the candidate pass every geometric test (it reached the physics stage or was
/// ranked out of it)?
fn geometric_survivor(o: &CandidateOutcome) -> bool {
    matches!(
        o,
        CandidateOutcome::Chosen
            | CandidateOutcome::Feasible
            | CandidateOutcome::NotSimulated
            | CandidateOutcome::Unsettled(..)
            | CandidateOutcome::NeighbourMoved(..)
            | CandidateOutcome::Unstable(..)
            | CandidateOutcome::WallMoved(..)
            | CandidateOutcome::NotRobust(..)
    )
}

/// Did the candidate pass physics and equilibrium?
fn physics_survivor(o: &CandidateOutcome) -> bool {
    matches!(
        o,
        CandidateOutcome::Chosen
            | CandidateOutcome::Feasible
            | CandidateOutcome::WallMoved(..)
            | CandidateOutcome::NotRobust(..)
    )
}

/// One candidate in the heavy trace: cost, terms, outcome, rim height and the target's
/// depth there.
fn heavy_cand(c: &CandidateReport, s: &WallStone, wall: (f64, f64, f64)) -> serde_json::Value {
    let (base, top, height) = wall;
    let z = s.com_pose(&c.t_world_stone).translation.z;
    let (lo, hi) = s.mesh().transformed(&c.t_world_stone).aabb();
    json!({
        "total": c.terms.total,
        "outcome": format!("{:?}", c.outcome),
        "route": route_label(c),
        "rim_z": c.rim_point[2],
        "com_z": z,
        "bottom_z": lo.z,
        "across_m": hi.y - lo.y,
        "target_depth_at_com_m": base - (base - top) * (z / height).clamp(0.0, 1.0),
        "gap_under_per_vol": c.terms.gap_under_m3,
        "face_miss": c.terms.face_miss_fraction,
        "height_m": c.terms.height_m,
        "terms": c.terms,
    })
}

/// The session-27 heavy trace of one planning call (`--heavy-trace KG`): the chosen
/// candidate, and for every stone heavier than `kg` its candidates by stage, its cheapest
/// geometric survivor and cheapest physics survivor, how many geometric survivors of
/// other stones were cheaper, and its smallest protrusion among the OutsideTarget fits.
/// Only the call's last pass is seen (`WallPlan::candidates`).
fn heavy_call(
    plan: &drystone_planner::wall::WallPlan,
    inventory: &[WallStone],
    kg: f64,
    wall: (f64, f64, f64),
    call: usize,
) -> serde_json::Value {
    let chosen = plan
        .candidates
        .iter()
        .find(|c| c.outcome == CandidateOutcome::Chosen);
    let mut survivors: Vec<f64> = plan
        .candidates
        .iter()
        .filter(|c| geometric_survivor(&c.outcome))
        .map(|c| c.terms.total)
        .collect();
    survivors.sort_by(f64::total_cmp);
    let mut stones = Vec::new();
    for (i, s) in inventory.iter().enumerate() {
        let m = s.mass().mass;
        if m <= kg {
            continue;
        }
        let mine: Vec<&CandidateReport> = plan.candidates.iter().filter(|c| c.stone == i).collect();
        let mut by = std::collections::BTreeMap::new();
        for c in &mine {
            let k = format!("{:?}", c.outcome);
            let k = k.split('(').next().unwrap_or("").to_string();
            *by.entry(k).or_insert(0usize) += 1;
        }
        let best = |f: &dyn Fn(&CandidateOutcome) -> bool| {
            mine.iter()
                .filter(|c| f(&c.outcome))
                .min_by(|a, b| a.terms.total.total_cmp(&b.terms.total))
                .copied()
        };
        let best_geo = best(&geometric_survivor);
        let best_phys = best(&physics_survivor);
        let least_out = mine
            .iter()
            .filter_map(|c| match c.outcome {
                CandidateOutcome::OutsideTarget(d) => {
                    Some((d, s.com_pose(&c.t_world_stone).translation.z))
                }
                _ => None,
            })
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let fr = drystone_planner::mesh::principal_frame(s.mass());
        let e = drystone_planner::mesh::extents_in_frame(s.mesh(), &fr);
        stones.push(json!({
            "stone": i,
            "stone_id": s.id,
            "mass_kg": m,
            "volume_m3": s.mass().volume,
            "principal_extents_m": [e.x, e.y, e.z],
            "candidates": mine.len(),
            "by_outcome": by,
            "best_geometric": best_geo.map(|c| heavy_cand(c, s, wall)),
            "cheaper_survivors_of_others": best_geo.map(|c| {
                survivors.partition_point(|&t| t < c.terms.total)
            }),
            "best_physics": best_phys.map(|c| heavy_cand(c, s, wall)),
            "least_outside_m": least_out.map(|(d, z)| json!({"m": d, "rim_z": z})),
        }));
    }
    json!({
        "call": call,
        "status": format!("{:?}", plan.status),
        "geometric_survivors": survivors.len(),
        "chosen": chosen.map(|c| {
            let s = &inventory[c.stone];
            json!({"stone_id": s.id, "mass_kg": s.mass().mass, "cand": heavy_cand(c, s, wall)})
        }),
        "heavy": stones,
    })
}

/// The edge trace (session 28, `--edge-trace`): (stone id, angle bin, outcome class,
/// final call) -> candidates.
type EdgeTable = std::collections::BTreeMap<(String, u32, String, bool), usize>;

/// The stone's smallest principal axis in its mesh frame and its principal extents
/// (longest, middle, smallest).
fn smallest_axis(s: &WallStone) -> (Vector3<f64>, [f64; 3]) {
    let fr = drystone_planner::mesh::principal_frame(s.mass());
    let e = drystone_planner::mesh::extents_in_frame(s.mesh(), &fr);
    (fr.rotation * Vector3::z(), [e.x, e.y, e.z])
}

/// Angle (degrees, 0-90) of the smallest principal axis `a` (mesh frame) at `t` to the
/// across-wall direction (world y), and its 15° bin (0 = within 15° of across: on edge).
fn across_angle(t: &Isometry3<f64>, a: &Vector3<f64>) -> (f64, u32) {
    let w = t.rotation * a;
    let deg = w.y.abs().clamp(0.0, 1.0).acos().to_degrees();
    (deg, ((deg / 15.0).floor() as u32).min(5))
}

/// Adds one call's candidates of the stones wider than `top` to the edge trace.
fn edge_trace_call(
    plan: &drystone_planner::wall::WallPlan,
    inventory: &[WallStone],
    top: f64,
    last: bool,
    cfg: &WallConfig,
    cache: &mut std::collections::HashMap<String, (Vector3<f64>, [f64; 3])>,
    tab: &mut EdgeTable,
) {
    for c in &plan.candidates {
        let Some(s) = inventory.get(c.stone) else {
            continue;
        };
        let (a, e) = *cache
            .entry(s.id.clone())
            .or_insert_with(|| smallest_axis(s));
        if e[1] <= top {
            continue;
        }
        let (_, bin) = across_angle(&c.t_world_stone, &a);
        *tab.entry((s.id.clone(), bin, outcome_class(&c.outcome, cfg), last))
            .or_insert(0) += 1;
    }
}

/// The edge trace's JSON: by angle bin and stage for the wide stones left unplaced
/// (`left`) and the ones placed, over all calls and over the final call alone, the
/// unplaced wide stones, and every placed wide stone's angle at its placed pose.
fn edge_trace_json(
    tab: &EdgeTable,
    cache: &std::collections::HashMap<String, (Vector3<f64>, [f64; 3])>,
    left: &std::collections::HashSet<String>,
    as_built: &AsBuilt,
    top: f64,
) -> serde_json::Value {
    let simulated = |o: &str| {
        o.starts_with("Unsettled")
            || matches!(
                o,
                "Chosen" | "Feasible" | "NeighbourMoved" | "Unstable" | "WallMoved" | "NotRobust"
            )
    };
    let geometric = |o: &str| simulated(o) || o == "NotSimulated";
    let table = |want_left: bool, final_only: bool| {
        let mut rows = Vec::new();
        for bin in 0..6u32 {
            let mut by: std::collections::BTreeMap<String, usize> = Default::default();
            let mut st = [0usize; 4];
            for ((id, b, o, fin), n) in tab {
                if *b != bin || left.contains(id) != want_left || (final_only && !*fin) {
                    continue;
                }
                *by.entry(o.clone()).or_insert(0) += n;
                st[0] += n;
                if geometric(o) {
                    st[1] += n;
                }
                if simulated(o) {
                    st[2] += n;
                    if !o.starts_with("Unsettled") {
                        st[3] += n;
                    }
                }
            }
            rows.push(
                json!({"angle_deg": [15 * bin, 15 * bin + 15], "candidates": st[0],
                "geometric_survivors": st[1], "simulated": st[2], "came_to_rest": st[3],
                "by_outcome": by}),
            );
        }
        rows
    };
    let mut unplaced: Vec<serde_json::Value> = cache
        .iter()
        .filter(|(id, (_, e))| left.contains(*id) && e[1] > top)
        .map(|(id, (_, e))| json!({"stone_id": id, "principal_extents_m": e}))
        .collect();
    unplaced.sort_by_key(|v| v["stone_id"].as_str().unwrap_or("").to_string());
    let placed: Vec<serde_json::Value> = as_built
        .placed
        .iter()
        .enumerate()
        .filter_map(|(k, p)| {
            let (a, e) = smallest_axis(&p.stone);
            (e[1] > top).then(|| {
                json!({"placement": k + 1, "stone_id": p.stone.id, "principal_extents_m": e,
                       "angle_deg": across_angle(&p.t_world_stone, &a).0})
            })
        })
        .collect();
    json!({
        "top_m": top,
        "unplaced_wide": unplaced,
        "unplaced_wide_all_calls": table(true, false),
        "unplaced_wide_final_call": table(true, true),
        "placed_wide_all_calls": table(false, false),
        "placed_wide": placed,
    })
}

fn route_label(c: &CandidateReport) -> String {
    format!(
        "{:?}{}{}",
        c.route,
        if c.on_edge { "+edge" } else { "" },
        if c.physics_support { "+ps" } else { "" }
    )
}

/// The bins of a simulated candidate's fitted-pose support features (session 18,
/// `--diag` `diagnosis.fit_support`): each (feature, bin) it falls in.
fn fall_bins(c: &CandidateReport, fs: &FitSupport) -> Vec<(String, String)> {
    let inside = match fs.com_inside_m {
        None => "no polygon".to_string(),
        Some(d) if d < 0.0 => "< 0".to_string(),
        Some(d) if d < 0.02 => "0-2 cm".to_string(),
        Some(d) if d < 0.05 => "2-5 cm".to_string(),
        Some(d) if d < 0.10 => "5-10 cm".to_string(),
        Some(_) => ">= 10 cm".to_string(),
    };
    let slope = match fs.max_slope_deg {
        a if a < 10.0 => "< 10 deg",
        a if a < 20.0 => "10-20 deg",
        a if a < 31.0 => "20-31 deg",
        _ => ">= 31 deg",
    };
    let steep = match fs.steep_fraction {
        f if f <= 0.0 => "none",
        f if f < 0.5 => "< half",
        _ => ">= half",
    };
    let supporters = match fs.supporters {
        0 => "0",
        1 => "1",
        2 => "2",
        _ => "3+",
    };
    let route = route_label(c);
    vec![
        ("all".into(), "all".into()),
        ("route".into(), route.clone()),
        ("com_inside".into(), inside.clone()),
        ("route x com_inside".into(), format!("{route} {inside}")),
        ("max_slope".into(), slope.into()),
        ("steep_fraction".into(), steep.into()),
        ("supporters".into(), supporters.into()),
        ("route x supporters".into(), format!("{route} {supporters}")),
    ]
}

/// The diagnosis class of a candidate outcome: the variant name, `Unsettled` split by
/// which limit it broke (moved too far, rotated, still moving).
fn outcome_class(o: &CandidateOutcome, cfg: &WallConfig) -> String {
    match o {
        CandidateOutcome::Unsettled(m, r, _) => {
            if *m > cfg.max_settle_move {
                "Unsettled: moved too far".into()
            } else if *r > cfg.max_settle_rotation {
                "Unsettled: rotated".into()
            } else {
                "Unsettled: still moving".into()
            }
        }
        other => format!("{other:?}")
            .split('(')
            .next()
            .unwrap_or("")
            .to_string(),
    }
}

/// CPU time of this process (user + system, all threads) from /proc/self/stat, in
/// seconds (0 where unavailable): under machine load it shows the work a planning call
/// does, independent of how long it waited for a core.
/// The tilt distribution of the placed stones (session 21): median and the shares
/// above 60° and 80° (degrees of the stone's vertical from its start orientation).
fn tilt_summary(t: &[f64]) -> serde_json::Value {
    let mut v = t.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let median = match n {
        0 => None,
        _ if n % 2 == 1 => Some(v[n / 2]),
        _ => Some(0.5 * (v[n / 2 - 1] + v[n / 2])),
    };
    let share =
        |lim: f64| (n > 0).then(|| v.iter().filter(|&&x| x > lim).count() as f64 / n as f64);
    json!({"median": median, "over_60_fraction": share(60.0), "over_80_fraction": share(80.0), "n": n})
}

fn cpu_seconds() -> f64 {
    let Ok(s) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    // fields after the ")" of the command name: state is field 3, utime 14, stime 15
    let Some(rest) = s.rsplit(')').next() else {
        return 0.0;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

/// Front elevation coloured by the distance of the stone surface from the goal face
/// (Fig. 7.8): green within the tolerance, to red at 3× the tolerance, blue protruding.
fn elevation_svg(d: &drystone_planner::wall::FaceDeviation) -> String {
    let px = 100.0; // pixels per metre
    let w = d.nu as f64 * d.cell * px;
    let h = d.nz as f64 * d.cell * px;
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w:.0}\" height=\"{h:.0}\" viewBox=\"0 0 {w:.0} {h:.0}\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    );
    for iz in 0..d.nz {
        for iu in 0..d.nu {
            let i = iu + d.nu * iz;
            let v = d.distance[i];
            if !v.is_finite() && !d.built[i] {
                continue;
            }
            let color = if !v.is_finite() {
                "#000000".to_string()
            } else if v < -d.tolerance {
                "#3050ff".to_string()
            } else {
                let t = ((v.abs() / d.tolerance - 1.0) / 2.0).clamp(0.0, 1.0);
                let t = if v.abs() <= d.tolerance {
                    0.0
                } else {
                    t.max(0.15)
                };
                format!(
                    "#{:02x}{:02x}40",
                    (255.0 * t) as u8,
                    (200.0 * (1.0 - t)) as u8
                )
            };
            let x = iu as f64 * d.cell * px;
            let y = h - (iz as f64 + 1.0) * d.cell * px;
            let c = d.cell * px;
            s.push_str(&format!(
                "<rect x=\"{x:.1}\" y=\"{y:.1}\" width=\"{c:.1}\" height=\"{c:.1}\" fill=\"{color}\"/>\n"
            ));
        }
    }
    s.push_str("</svg>\n");
    s
}
