//! The vertical stone tower mission with the 6-DoF SEA arm (§6.4), in simulation.
//!
//! `cargo run --release -p tower_mission -- --runs 20 --seed 1 --out DIR`
//!
//! Per run: 6 fixture limestones lie on a table (mission-sim `Site`, rapier); a depth
//! camera on the arm scans the table (ray casts into the site, σ = 1 mm range noise);
//! pcseg removes the table (RANSAC) and detects every known stone model; the
//! drystone-planner tower search picks the next stone and pose among the detected ones;
//! grasp2jaw plans a small-arm grasp feasible at the pick and at the place; sea-mpc's IK
//! checks that the arm reaches both TCP poses; the stone is released at the planned pose
//! with 2 mm / 1° noise (execution model, no arm in the physics) and the site settles; the
//! camera rescans and every tower stone is tracked from its last estimate (ICP onto its
//! model; session 7, `--redetect track`), and the estimates, settled in the planner's own
//! physics where that moves them by at most 3 mm / 2° (`--state settled`), are the as-built
//! state for the next search (never the truth). The simulator's truth is used only to
//! judge: did the tower stand, how far were the detections off.
//!
//! Writes `report.json` after every placement; progress goes to stderr.

mod arm_mpc;

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use drystone_planner::mesh::StoneMesh;
use drystone_planner::tower::{
    PlacedStone, TowerConfig, TowerState, TowerStone, perturb_pose, search_tower_pose,
    simulate_tower, top_support,
};
use grasp2jaw::{Gripper, ObjectModel, PlanRequest, PlannerParams, SiteInputs, plan_grasps};
use mission_sim::adapters::IcpAlign;
use mission_sim::cli::Cli;
use mission_sim::site::{Decomposition, SettleParams, Site, SiteParams, StoneId, TerrainParams};
use mission_sim::stones::{Stone, fixtures_dir, load_set};
use nalgebra::{DVector, Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use pcseg::detection::{
    DetectionParams, JointParams, ModelFeatures, MoreStarts, SceneDescription, SceneRegions,
    SupportPlane, ViewRegion, detect, detect_all, detect_all_joint, resolve_in_views,
};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;
use serde_json::{Value, json};

/// Stones on the table, stones in the tower.
const ON_TABLE: usize = 6;
const TOWER: usize = 4;
/// Where the tower stands and where the arm's base is (world = table frame, z up).
const TOWER_XY: (f64, f64) = (0.0, -0.10);
const ARM_BASE: [f64; 3] = [0.0, -0.42, 0.0];
/// The six table slots (x, y) the stones are dropped onto, m.
const TABLE_SLOTS: [(f64, f64); ON_TABLE] = [
    (-0.19, -0.27),
    (0.19, -0.27),
    (-0.21, -0.06),
    (0.21, -0.06),
    (-0.10, 0.10),
    (0.10, 0.10),
];
/// The depth camera's position and the point it looks at (world frame), m: behind and
/// above the arm's base, 60° below the horizon, so that its view covers the six slots and
/// the tower (`--reach-map` shows where the arm reaches top-down).
const CAMERA: [f64; 3] = [0.0, -0.45, 0.70];
const CAMERA_TARGET: [f64; 3] = [0.0, -0.05, 0.0];
/// `--second-look on`: the second view of the table, from the side opposite the first
/// (the first camera pose mirrored about the plane y = −0.05 m through its target), so it
/// sees the sides of the stones the first view does not. Not IK-checked, as the first.
const CAMERA2: [f64; 3] = [0.0, 0.35, 0.70];
const CAMERA2_TARGET: [f64; 3] = [0.0, -0.05, 0.0];
/// `--pool fits-gripper`: a stone is used if its middle principal extent is at most this
/// fraction of the gripper's maximum aperture (§6.4.1: "the size of the objects is selected
/// to fit in the finger stroke of the gripper"). Declared before any run with it.
const FIT_FRACTION: f64 = 0.85;
/// `--exclusive-detections on`: detections whose centres are closer than this claim the
/// same stone (the table slots are ≥ 0.19 m apart).
const SAME_STONE_M: f64 = 0.05;
/// `--execution mpc`: if some point of a stone's true surface lies farther than this from
/// its surface at the detected pose ([`surface_offset`]), the stone is not where the
/// closing jaws expect it and the grasp misses (the run ends there, as after any failure).
const GRASP_MISS_M: f64 = 0.01;
/// Placement noise of the execution model (the planner experiment's 2 mm / 1°).
const NOISE_M: f64 = 2e-3;
const NOISE_DEG: f64 = 1.0;

struct Args {
    runs: usize,
    seed: u64,
    out: PathBuf,
    /// Fixture set under fixtures/stones/.
    set: String,
    /// Draw the 6 table stones only from those that fit the gripper's stroke.
    fits_gripper: bool,
    /// Stone colliders and contacts of the site (the judge's physics).
    collider: ColliderModel,
    /// Write every failed grasp request of a run here (JSON), for diagnosis.
    dump: Option<PathBuf>,
    /// Print the arm's top-down reach over the table and exit.
    reach_map: bool,
    /// What the tower search is given as the poses of the placed stones.
    state: StateModel,
    /// How the placed stones are found again in the rescan.
    redetect: Redetect,
    /// grasp2jaw samples per grasp request.
    grasp_samples: usize,
    /// How the gripper sits on the arm's flange.
    mount: Mount,
    /// Also try each grasp with the jaws swapped.
    jaw_swap: bool,
    /// Extra tower searches when no candidate of a search has an executable grasp.
    search_retries: usize,
    /// Executable candidates per search whose next level is checked by a look-ahead
    /// search (0 = off).
    look_ahead: usize,
    /// Second physics model each candidate must also stand in before it is executed.
    check: CheckModel,
    /// `--check`: perturbed releases of each candidate simulated in the second model.
    check_copies: usize,
    /// `--min-view2`: a joint candidate whose second-view score is below this is not
    /// taken by the both-view assignment (None = no floor).
    min_view2: Option<f64>,
    /// How the chosen stone gets to its planned pose.
    execution: Execution,
    /// `--execution mpc`: a plant that differs from the controller's model, with noisy
    /// sensors (true), or the ideal plant of session 9 (false).
    plant_errors: bool,
    /// `--execution mpc`: MPC-v_m update rate (Hz).
    mpc_hz: u32,
    /// Two detections at one stone: keep the better one only.
    exclusive_detections: bool,
    /// Models to stones one to one by pcseg's joint assignment (true), or each model's
    /// best detection on its own (false, the session-10 behaviour).
    joint_assignment: bool,
    /// Joint assignment: also try each accepted pose turned over about the model's
    /// principal axes and keep the better one.
    turn_check: bool,
    /// Joint assignment: check every chosen pose against a second view of the table.
    second_look: bool,
    /// `--second-look`: upside-down flips of each chosen pose compared.
    look_flips: usize,
    /// `--second-look`: turns of each chosen pose about the table normal compared.
    look_yaws: usize,
    /// `--second-look`: the first view's poses also compared as they are.
    look_keep_starts: bool,
    /// Joint assignment: every candidate also scored in the second view (true), or in
    /// the first view only (false, the session-12 behaviour).
    assign_both_views: bool,
    /// `--second-look`: which chosen poses are looked at again.
    look_when: LookWhen,
    /// End every run after the detection (diagnosis of the detection only).
    detect_only: bool,
    /// Searches with the retry configuration after the support fallback while no
    /// candidate of a level is executable.
    more_retries: usize,
    /// One more search with the planned support polygon when a level has no candidate.
    support_fallback: bool,
    /// `--retry-support planned`: the `--more-retries` searches use the support fallback's
    /// state when every measured search of the level found no candidate.
    retry_support_planned: bool,
    /// `--state-fallback on`: a re-measured state the planner's physics does not rest is
    /// replaced by one built from the previous state (see [`fallback_state`]).
    state_fallback: bool,
    /// Index of the first run (runs `first_run .. first_run + runs`).
    first_run: usize,
}

/// `--look-when`: which chosen poses the second look compares again.
#[derive(Clone, Copy, PartialEq, Debug)]
enum LookWhen {
    /// Every chosen pose (the session-12 behaviour).
    Always,
    /// Only a chosen pose whose turn score in the first view (the turn check's) plus its
    /// turn score in the second view (unrefined, with its region there and the table
    /// plane) is above this many metres.
    Ambiguous(f64),
}

/// Default of `--look-when`: `above-8` (8 mm), set on dev seeds 4–6 (30 detection-only
/// runs, 158 chosen poses): the 6 poses more than 3 mm from the truth summed 9.4–12.5
/// mm, 80 of the 158 sum more than 8 mm.
const LOOK_ABOVE_M: f64 = 8e-3;

/// `--execution`: how the chosen stone is moved to the place.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Execution {
    /// The stone is set to the planned pose perturbed by 2 mm / 1° (no arm; the default
    /// until session 14).
    Teleport,
    /// Default since session 15: the arm carries it on sea-mpc's SEA plant under MPC-v_m ([`arm_mpc`]); the stone is
    /// released where the plant's TCP actually is at the end (no placement noise added).
    Mpc,
}

/// `--check`: a robot-side second physics model of the pre-scanned stones in which a
/// candidate, released with the execution noise onto the as-built state, must also stand.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum CheckModel {
    /// No second model (the planner's acceptance only; the default before session 14).
    Off,
    /// mission-sim's physics (rapier defaults, parry's default manifolds, a flat trimesh
    /// table) with V-HACD compounds of the models at [`CHECK_DECOMPOSITION`].
    Vhacd,
    /// The tower planner's own physics (its planarised hulls, face-quad contacts, its
    /// solver settings; the site's `planar-quads` model): a perturbation margin on the
    /// planner's acceptance. The default since session 14.
    Planar,
}

/// Default of `--check-copies`: perturbed releases per candidate in the second model.
const CHECK_COPIES: usize = 3;

/// Default of `--min-view2`, set on dev seeds 4–8 (detection-only runs, `--runs 10`)
/// before any measurement-seed run: the lowest second-view score of a chosen pose
/// within 3 mm of its stone, minus 0.2, rounded down to 0.1.
const MIN_VIEW2: f64 = -0.5;

/// `--check vhacd`: the decomposition of the robot's second model. Deliberately not the
/// site's `Decomposition::default()` (resolution 32): the robot builds its own model of
/// the pre-scanned stones and does not get the judge's colliders.
const CHECK_DECOMPOSITION: Decomposition = Decomposition::Vhacd {
    resolution: 48,
    concavity: 0.01,
    max_hulls: 16,
};
/// `--check vhacd`: simulated seconds for the state alone, then for the candidate; the
/// largest motion accepted (stricter than the judge's 1 cm / 5°, a margin for the model
/// difference).
const CHECK_STATE_S: f64 = 1.0;
const CHECK_SETTLE_S: f64 = 6.0;
const CHECK_MAX_M: f64 = 5e-3;
const CHECK_MAX_DEG: f64 = 3.0;

/// How the placed stones' poses are measured after every placement.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Redetect {
    /// pcseg `detect` of every placed model in the tower scan (global: descriptors,
    /// grouping, ICP, verification), no prior; a stone not found keeps its last estimate.
    Global,
    /// Tracking (default, session 7): ICP of the tower-scan points near each placed stone's last estimate (the
    /// planned pose for the new one) onto its model surface; an estimate that does not
    /// converge, has too few points or jumps farther than [`TRACK_MAX_M`] /
    /// [`TRACK_MAX_DEG`] is dropped and the last estimate kept.
    Track,
}

/// `--redetect track`: the largest correction accepted (a placement that moved more than
/// 1 cm has not stood anyway), the scan crop around the posed model, the fewest points.
const TRACK_MAX_M: f64 = 0.015;
const TRACK_MAX_DEG: f64 = 10.0;
const TRACK_CROP_M: f64 = 0.012;
const TRACK_MIN_POINTS: usize = 40;

/// The as-built state the tower search plans on (the poses of the placed stones).
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum StateModel {
    /// The re-detected poses (see `--redetect`), as they are.
    Detected,
    /// Default (session 7): the re-detected poses, settled for [`STATE_SETTLE_S`] in the tower planner's own
    /// physics (`simulate_tower`); a stone keeps its settled pose where that is within
    /// [`STATE_TOL_M`] / [`STATE_TOL_DEG`] of its detection, else its detected pose.
    Settled,
    /// DIAGNOSIS ONLY (an oracle): the simulator's true poses of the placed stones.
    Truth,
}

/// `--state settled`: simulated seconds, and how far the planner's physics may move a
/// detected stone for its settled pose to replace the detection (about the placement noise).
const STATE_SETTLE_S: f64 = 1.0;
const STATE_TOL_M: f64 = 3e-3;
const STATE_TOL_DEG: f64 = 2.0;

/// How the site's physics represents the stones (the truth the placements are judged by).
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum ColliderModel {
    /// Convex hull of each stone's exact mesh, a cuboid table, drystone-planner's
    /// `FaceQuadDispatcher` and its contact-stiffness rule (the tower planner's physics).
    HullFaceQuads,
    /// mission-sim's default physics (the mission's default until session 6): V-HACD
    /// compound colliders on the terrain trimesh, parry's default contact manifolds and
    /// rapier's default contact softness.
    Vhacd,
    /// As `HullFaceQuads`, but each stone's collider is drystone-planner's planarised hull
    /// (`TowerStone::collision_shape`): the judge then shares the planner's stone model.
    /// The default since session 7.
    PlanarFaceQuads,
}

const USAGE: &str = "usage: tower_mission [--runs N] [--seed S] [--out DIR] \
[--set limestones_bedded|limestones] [--pool fits-gripper|all] [--collider vhacd|hull-quads|planar-quads] \
[--state detected|settled|truth] [--redetect global|track] [--grasp-samples N] \
[--mount palm-back|preset] [--jaw-swap on|off] [--search-retries N (0..8)] [--look-ahead N (0..8)] \
[--check off|vhacd|planar] [--check-copies N (1..8)] [--min-view2 off|SCORE] [--execution teleport|mpc] [--plant errors|ideal] [--mpc-hz 1000|500|250|125] [--exclusive-detections on|off] [--assignment joint|independent] [--turn-check on|off] \
[--second-look on|off] [--assign-views both|first] [--look-when always|above-MM] [--detect-only] [--more-retries N (0..8)] [--look-flips N (0..36)] [--look-yaws N (0..36)] [--look-keep-starts on|off] [--support-fallback on|off] [--retry-support planned|measured] [--state-fallback on|off] [--first-run K] [--dump DIR] [--reach-map]";

fn parse_args(argv: &[String]) -> Result<Args, String> {
    let mut a = Args {
        runs: 1,
        seed: 1,
        out: PathBuf::new(),
        set: "limestones_bedded".into(),
        fits_gripper: true,
        collider: ColliderModel::PlanarFaceQuads,
        dump: None,
        reach_map: false,
        state: StateModel::Settled,
        redetect: Redetect::Track,
        grasp_samples: 500,
        mount: Mount::PalmBack,
        jaw_swap: true,
        search_retries: 2,
        look_ahead: 3,
        check: CheckModel::Planar,
        check_copies: CHECK_COPIES,
        min_view2: Some(MIN_VIEW2),
        execution: Execution::Mpc,
        plant_errors: true,
        mpc_hz: 250,
        exclusive_detections: false,
        joint_assignment: true,
        turn_check: true,
        second_look: true,
        look_flips: 12,
        look_yaws: 12,
        look_keep_starts: true,
        assign_both_views: true,
        look_when: LookWhen::Ambiguous(LOOK_ABOVE_M),
        detect_only: false,
        more_retries: 4,
        support_fallback: true,
        retry_support_planned: true,
        state_fallback: true,
        first_run: 0,
    };
    let mut out = None;
    let mut cli = Cli::new(argv, USAGE);
    while let Some(flag) = cli.next_flag() {
        match flag {
            "--runs" => {
                a.runs = cli.value()?;
                if a.runs == 0 {
                    return Err(format!("--runs must be at least 1\n{USAGE}"));
                }
            }
            "--seed" => a.seed = cli.value()?,
            "--out" => out = Some(cli.value()?),
            "--set" => {
                a.set = cli.value()?;
                if !matches!(a.set.as_str(), "limestones_bedded" | "limestones") {
                    return Err(format!(
                        "--set must be limestones_bedded or limestones, got {}\n{USAGE}",
                        a.set
                    ));
                }
            }
            "--pool" => a.fits_gripper = cli.choice(&[("fits-gripper", true), ("all", false)])?,
            "--collider" => {
                a.collider = cli.choice(&[
                    ("hull-quads", ColliderModel::HullFaceQuads),
                    ("vhacd", ColliderModel::Vhacd),
                    ("planar-quads", ColliderModel::PlanarFaceQuads),
                ])?
            }
            "--state" => {
                a.state = cli.choice(&[
                    ("detected", StateModel::Detected),
                    ("settled", StateModel::Settled),
                    ("truth", StateModel::Truth),
                ])?
            }
            "--redetect" => {
                a.redetect =
                    cli.choice(&[("global", Redetect::Global), ("track", Redetect::Track)])?
            }
            "--grasp-samples" => {
                a.grasp_samples = cli.value()?;
                if a.grasp_samples == 0 {
                    return Err(format!("--grasp-samples must be at least 1\n{USAGE}"));
                }
            }
            "--mount" => {
                a.mount =
                    cli.choice(&[("preset", Mount::Preset), ("palm-back", Mount::PalmBack)])?
            }
            "--jaw-swap" => a.jaw_swap = cli.choice(&[("on", true), ("off", false)])?,
            "--search-retries" => {
                a.search_retries = cli.value()?;
                if a.search_retries > 8 {
                    return Err(format!("--search-retries must be at most 8\n{USAGE}"));
                }
            }
            "--look-ahead" => {
                a.look_ahead = cli.value()?;
                if a.look_ahead > 8 {
                    return Err(format!("--look-ahead must be at most 8\n{USAGE}"));
                }
            }
            "--check" => {
                a.check = cli.choice(&[
                    ("off", CheckModel::Off),
                    ("vhacd", CheckModel::Vhacd),
                    ("planar", CheckModel::Planar),
                ])?
            }
            "--check-copies" => {
                a.check_copies = cli.value()?;
                if !(1..=8).contains(&a.check_copies) {
                    return Err(format!("--check-copies must be 1 to 8\n{USAGE}"));
                }
            }
            "--min-view2" => {
                let v: String = cli.value()?;
                a.min_view2 = match v.as_str() {
                    "off" => None,
                    _ => match v.parse::<f64>() {
                        Ok(f) if f.is_finite() => Some(f),
                        _ => {
                            return Err(format!(
                                "--min-view2 must be off or a number, got {v}\n{USAGE}"
                            ));
                        }
                    },
                };
            }
            "--execution" => {
                a.execution =
                    cli.choice(&[("teleport", Execution::Teleport), ("mpc", Execution::Mpc)])?
            }
            "--exclusive-detections" => {
                a.exclusive_detections = cli.choice(&[("on", true), ("off", false)])?
            }
            "--assignment" => {
                a.joint_assignment = cli.choice(&[("joint", true), ("independent", false)])?
            }
            "--turn-check" => a.turn_check = cli.choice(&[("on", true), ("off", false)])?,
            "--second-look" => a.second_look = cli.choice(&[("on", true), ("off", false)])?,
            "--assign-views" => {
                a.assign_both_views = cli.choice(&[("both", true), ("first", false)])?
            }
            "--detect-only" => a.detect_only = true,
            "--more-retries" => {
                a.more_retries = cli.value()?;
                if a.more_retries > 8 {
                    return Err(format!("--more-retries must be at most 8\n{USAGE}"));
                }
            }
            "--look-when" => {
                let v: String = cli.value()?;
                a.look_when = match v.as_str() {
                    "always" => LookWhen::Always,
                    _ => match v.strip_prefix("above-").map(str::parse::<f64>) {
                        Some(Ok(mm)) if mm.is_finite() && mm >= 0.0 => {
                            LookWhen::Ambiguous(mm * 1e-3)
                        }
                        _ => {
                            return Err(format!(
                                "--look-when must be always or above-MM (a turn score in mm), got {v}\n{USAGE}"
                            ));
                        }
                    },
                };
            }
            "--look-keep-starts" => {
                a.look_keep_starts = cli.choice(&[("on", true), ("off", false)])?
            }
            "--look-yaws" => {
                a.look_yaws = cli.value()?;
                if a.look_yaws > 36 {
                    return Err(format!("--look-yaws must be at most 36\n{USAGE}"));
                }
            }
            "--look-flips" => {
                a.look_flips = cli.value()?;
                if a.look_flips > 36 {
                    return Err(format!("--look-flips must be at most 36\n{USAGE}"));
                }
            }
            "--plant" => a.plant_errors = cli.choice(&[("errors", true), ("ideal", false)])?,
            "--mpc-hz" => {
                a.mpc_hz = cli.value()?;
                if ![1000, 500, 250, 125].contains(&a.mpc_hz) {
                    return Err(format!("--mpc-hz must be 1000, 500, 250 or 125\n{USAGE}"));
                }
            }
            "--support-fallback" => {
                a.support_fallback = cli.choice(&[("on", true), ("off", false)])?
            }
            "--retry-support" => {
                a.retry_support_planned = cli.choice(&[("planned", true), ("measured", false)])?
            }
            "--state-fallback" => a.state_fallback = cli.choice(&[("on", true), ("off", false)])?,
            "--first-run" => {
                a.first_run = cli.value()?;
                if a.first_run > 100_000 {
                    return Err(format!("--first-run must be at most 100000\n{USAGE}"));
                }
            }
            "--dump" => a.dump = Some(cli.value()?),
            "--reach-map" => a.reach_map = true,
            other => return Err(cli.unknown(other)),
        }
    }
    a.out = out.unwrap_or_else(|| PathBuf::from(format!("target/missions/tower-{}", a.seed)));
    Ok(a)
}

/// What the robot knows about a fixture stone before the mission (its pre-scanned model).
struct Known {
    id: String,
    stone: Stone,
    features: ModelFeatures,
    object: ObjectModel,
    /// Surface samples of the model on a 2 mm voxel grid (stone frame): the target's own
    /// scan points are cut out of the pick map with these.
    surface: Vec<Point3<f64>>,
    /// Principal extents of the stone (m), largest first.
    extents: [f64; 3],
}

fn load_models(set_name: &str) -> Result<(Vec<Known>, Vec<TowerStone>), String> {
    let dir = fixtures_dir().join(set_name);
    let set = load_set(&dir).map_err(|e| format!("cannot read {}: {e}", dir.display()))?;
    if set.len() < ON_TABLE {
        return Err(format!(
            "{} holds {} stones, need {ON_TABLE}",
            dir.display(),
            set.len()
        ));
    }
    let dp = detection_params();
    let mut known = Vec::new();
    let mut tower = Vec::new();
    for (k, (entry, stone)) in set.into_iter().enumerate() {
        let m = &stone.mesh;
        let samples = sample_surface(&m.vertices, &m.triangles, 20_000, k as u64);
        let (pts, _) = pcseg::filters::voxel_grid(&samples, 0.002, 1).map_err(|e| e.to_string())?;
        let features = ModelFeatures::new(&pts, &dp).map_err(|e| format!("{}: {e}", entry.id))?;
        let object = ObjectModel::new(m.vertices.clone(), m.triangles.clone(), 0.004, k as u64)
            .map_err(|e| format!("{}: {e}", entry.id))?;
        let mesh = StoneMesh::new(m.vertices.clone(), m.triangles.clone())
            .map_err(|e| format!("{}: {e}", entry.id))?;
        tower.push(
            TowerStone::new(entry.id.clone(), &mesh, entry.density_kg_m3)
                .map_err(|e| format!("{}: {e}", entry.id))?,
        );
        let mut extents = entry.principal_extents_m;
        extents.sort_by(|a, b| b.total_cmp(a));
        known.push(Known {
            id: entry.id,
            stone,
            features,
            object,
            surface: pts,
            extents,
        });
    }
    Ok((known, tower))
}

/// Area-weighted uniform samples of a triangle mesh surface.
fn sample_surface(v: &[Point3<f64>], t: &[[u32; 3]], n: usize, seed: u64) -> Vec<Point3<f64>> {
    let tri = |f: &[u32; 3]| (v[f[0] as usize], v[f[1] as usize], v[f[2] as usize]);
    let mut cum = Vec::with_capacity(t.len());
    let mut total = 0.0;
    for f in t {
        let (a, b, c) = tri(f);
        total += (b - a).cross(&(c - a)).norm() * 0.5;
        cum.push(total);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let k = cum
                .partition_point(|&c| c < rng.random_range(0.0..total))
                .min(t.len() - 1);
            let (a, b, c) = tri(&t[k]);
            let (mut r1, mut r2): (f64, f64) = (rng.random(), rng.random());
            if r1 + r2 > 1.0 {
                (r1, r2) = (1.0 - r1, 1.0 - r2);
            }
            a + (b - a) * r1 + (c - a) * r2
        })
        .collect()
}

/// pcseg's defaults, except the visible-surface fit gate: with this camera the correct
/// poses fit 0.71–0.73 of their front points within 2 mm (seed 1), below pcseg's 0.92.
fn detection_params() -> DetectionParams {
    DetectionParams {
        min_fit_ratio: 0.6,
        ..DetectionParams::default()
    }
}

/// The depth camera on the arm: 480 × 360 px, 58° × 45°, σ = 1 mm range noise.
struct Camera {
    origin: Point3<f64>,
    target: Point3<f64>,
}

/// A stone mesh at its pose: pose, vertices, triangles, bounding radius.
type PosedMesh<'a> = (Isometry3<f64>, &'a [Point3<f64>], &'a [[u32; 3]], f64);

impl Camera {
    /// Points (world frame) where the camera's pixels hit the table or a stone's exact
    /// mesh at its current pose in the site (the collider decomposition is for physics).
    fn scan(&self, site: &Site, seed: u64) -> Vec<Point3<f64>> {
        let table_z = site.terrain().height_at(0.0, 0.0).unwrap_or(0.0);
        let stones: Vec<PosedMesh> = (0..site.stones().len())
            .filter_map(|k| {
                let s = &site.stones()[k];
                let r = s
                    .mesh
                    .vertices
                    .iter()
                    .map(|v| v.coords.norm())
                    .fold(0.0, f64::max);
                Some((
                    site.stone_pose(StoneId(k)).ok()?,
                    &s.mesh.vertices[..],
                    &s.mesh.triangles[..],
                    r,
                ))
            })
            .collect();
        let fwd = (self.target - self.origin).normalize();
        let right = fwd.cross(&Vector3::z()).normalize();
        let up = right.cross(&fwd);
        let (w, h) = (480usize, 360usize);
        let (fx, fy) = (29f64.to_radians().tan(), 22.5f64.to_radians().tan());
        let noise = Normal::new(0.0, 1e-3).unwrap_or_else(|_| unreachable!());
        (0..h)
            .into_par_iter()
            .flat_map_iter(|v| {
                let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(7919) ^ v as u64);
                let mut row = Vec::new();
                for u in 0..w {
                    let a = (2.0 * (u as f64 + 0.5) / w as f64 - 1.0) * fx;
                    let b = (1.0 - 2.0 * (v as f64 + 0.5) / h as f64) * fy;
                    let d = (fwd + right * a + up * b).normalize();
                    let mut best = if d.z < 0.0 {
                        (table_z - self.origin.z) / d.z
                    } else {
                        f64::INFINITY
                    };
                    let p = self.origin + d * best;
                    if p.x.abs() > 0.6 || p.y.abs() > 0.6 {
                        best = f64::INFINITY;
                    }
                    for (t, vs, ts, r) in &stones {
                        // bounding sphere, then every triangle of the mesh in its own frame
                        let c = t.translation.vector - self.origin.coords;
                        let along = c.dot(&d);
                        if along < 0.0 || (c - d * along).norm() > *r {
                            continue;
                        }
                        let (o, dl) = (
                            t.inverse_transform_point(&self.origin),
                            t.inverse_transform_vector(&d),
                        );
                        for f in *ts {
                            if let Some(x) = ray_triangle(
                                &o,
                                &dl,
                                &vs[f[0] as usize],
                                &vs[f[1] as usize],
                                &vs[f[2] as usize],
                            ) && x < best
                            {
                                best = x;
                            }
                        }
                    }
                    if best.is_finite() && best < 2.0 {
                        row.push(self.origin + d * (best + noise.sample(&mut rng)));
                    }
                }
                row
            })
            .collect()
    }
}

/// Möller–Trumbore ray/triangle intersection distance (either side).
fn ray_triangle(
    o: &Point3<f64>,
    d: &Vector3<f64>,
    a: &Point3<f64>,
    b: &Point3<f64>,
    c: &Point3<f64>,
) -> Option<f64> {
    let (e1, e2) = (b - a, c - a);
    let p = d.cross(&e2);
    let det = e1.dot(&p);
    if det.abs() < 1e-15 {
        return None;
    }
    let s = o - a;
    let u = s.dot(&p) / det;
    let q = s.cross(&e1);
    let v = d.dot(&q) / det;
    let t = e2.dot(&q) / det;
    (u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > 0.0).then_some(t)
}

/// The scan without the table (RANSAC plane, 4 mm), thinned to 2 mm.
fn objects_above_table(
    scan: &[Point3<f64>],
    seed: u64,
) -> Result<(Vec<Point3<f64>>, SupportPlane), String> {
    let fit = pcseg::ransac::ransac_plane(
        scan,
        &pcseg::ransac::RansacParams {
            distance: 0.004,
            iterations: 100,
            score_samples: 4000,
            axis: Some((Vector3::z(), 0.3)),
            seed,
        },
    )
    .map_err(|e| e.to_string())?
    .ok_or("no table plane in the scan")?;
    let mut keep = vec![true; scan.len()];
    for &i in &fit.inliers {
        keep[i] = false;
    }
    let rest: Vec<_> = scan
        .iter()
        .zip(&keep)
        .filter(|e| *e.1)
        .map(|e| *e.0)
        .collect();
    // the table plane as the robot measured it, normal up
    let (n, d) = (fit.plane.normal, fit.plane.d);
    let up = if n.z >= 0.0 { 1.0 } else { -1.0 };
    let table = SupportPlane {
        normal: n * up,
        offset: d * up,
    };
    Ok((
        pcseg::filters::voxel_grid(&rest, 0.002, 1)
            .map_err(|e| e.to_string())?
            .0,
        table,
    ))
}

fn icp() -> IcpAlign {
    IcpAlign {
        config: icp_slam::icp::IcpConfig {
            max_iterations: 40,
            max_correspondence_distance: 0.02,
            min_correspondence_distance: 0.003,
            ..Default::default()
        },
        normal_k: 10,
    }
}

/// The tower planner's physics in the site: the stones are single convex hulls (set by
/// `Decomposition::ConvexHull`), the table trimesh is replaced by a cuboid slab with the same
/// top (z = 0) and friction, contact manifolds come from drystone-planner's
/// `tower::contact::tower_dispatcher` (max-area face quads), and the integration parameters
/// (length unit, solver iterations, contact natural frequency) follow `TowerConfig`. Called
/// right after `Site::new`, before any stone exists, so the fresh narrow phase has no pairs
/// to lose. parry's compound shapes (V-HACD) recurse with its default dispatcher, which is
/// why the hulls are needed for the face quads to act.
fn tower_physics(site: &mut Site, cfg: &TowerConfig) {
    use rapier3d_f64::prelude::{ColliderBuilder, NarrowPhase, RigidBodyBuilder, Vector};
    let friction = site.params().terrain_friction;
    let restitution = site.params().restitution;
    let world = site.world_mut();
    let ip = &mut world.integration_parameters;
    ip.length_unit = cfg.length_unit;
    ip.num_solver_iterations = cfg.solver_iterations;
    let hz = cfg.effective_contact_hz();
    ip.contact_softness.natural_frequency = hz;
    ip.static_contact_softness.natural_frequency = 2.0 * hz;
    if cfg.face_quads {
        world.narrow_phase = NarrowPhase::with_query_dispatcher(
            drystone_planner::tower::contact::tower_dispatcher(),
        );
    }
    for (_, co) in world.colliders.iter_mut() {
        if co.user_data == 1 {
            // mission-sim's terrain tag
            co.set_enabled(false);
        }
    }
    world.insert(
        RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, -0.05)),
        ColliderBuilder::cuboid(0.6, 0.6, 0.05)
            .friction(friction)
            .restitution(restitution)
            .user_data(1),
    );
    site.refresh_queries();
}

/// Why the arm's IK rejected a grasp (the last pose tried).
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum IkFail {
    PickNoConvergence,
    PickJointLimits,
    PlaceNoConvergence,
    PlaceJointLimits,
}

impl IkFail {
    fn classify(at_pick: bool, msg: &str) -> Self {
        let limits = msg.contains("outside its limits");
        match (at_pick, limits) {
            (true, false) => Self::PickNoConvergence,
            (true, true) => Self::PickJointLimits,
            (false, false) => Self::PlaceNoConvergence,
            (false, true) => Self::PlaceJointLimits,
        }
    }

    fn key(self) -> &'static str {
        match self {
            Self::PickNoConvergence => "pick_no_convergence",
            Self::PickJointLimits => "pick_joint_limits",
            Self::PlaceNoConvergence => "place_no_convergence",
            Self::PlaceJointLimits => "place_joint_limits",
        }
    }
}

/// How the gripper's TCP sits on the arm's flange (`--mount`).
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Mount {
    /// grasp2jaw's `Gripper::small_arm().t_flange_tcp` as it is: 8 cm along flange z with
    /// the flange's orientation, i.e. the flange beside the gripper on its hinge axis and
    /// the arm's tool axis parallel to the hinges (the mission's mount until session 7).
    Preset,
    /// Default (session 8): the flange on the back of the palm, 8 cm behind the TCP, its
    /// tool axis z along the grasp approach (TCP −x).
    PalmBack,
}

/// Joint angles at the pick and the place and the TCP poses they reach (jaws as used).
type Reached = (DVector<f64>, DVector<f64>, Isometry3<f64>, Isometry3<f64>);

/// The SEA arm's IK (sea-mpc) as a reachability check of TCP poses.
struct Arm {
    model: sea_mpc::Model,
    t_world_base: Isometry3<f64>,
    t_flange_tcp: Isometry3<f64>,
}

impl Arm {
    fn new(mount: Mount) -> Result<Self, String> {
        let urdf = fixtures_dir().join("../urdf/sea_arm.urdf");
        let model = sea_mpc::Model::from_urdf_file(&urdf)
            .map_err(|e| format!("cannot load {}: {e}", urdf.display()))?;
        let preset = Gripper::small_arm().params().t_flange_tcp;
        let t_flange_tcp = match mount {
            Mount::Preset => preset,
            // the flange at the back of the palm (tcp_to_palm + palm_depth = the preset's
            // 8 cm), its tool axis z along the approach (TCP −x), hinges along flange x
            Mount::PalmBack => {
                let p = Gripper::small_arm().params().clone();
                Isometry3::from_parts(
                    Translation3::new(0.0, 0.0, p.tcp_to_palm + p.palm_depth),
                    UnitQuaternion::from_axis_angle(
                        &Vector3::y_axis(),
                        std::f64::consts::FRAC_PI_2,
                    ),
                )
            }
        };
        Ok(Self {
            model,
            t_world_base: Isometry3::translation(ARM_BASE[0], ARM_BASE[1], ARM_BASE[2]),
            t_flange_tcp,
        })
    }

    /// Joint angles for a grasp's pick and place TCP poses. The small gripper is symmetric
    /// under a half turn about its approach axis (the two jaws swap), so each grasp is
    /// also tried with both TCP poses turned by π about TCP x (the same contacts, the
    /// wrist rolled by π). On failure: which pose failed and the IK's message.
    fn reach_grasp(
        &self,
        pick: &Isometry3<f64>,
        place: &Isometry3<f64>,
        jaw_swap: bool,
    ) -> Result<Reached, (IkFail, String)> {
        let swap = Isometry3::rotation(Vector3::x() * std::f64::consts::PI);
        let variants: &[bool] = if jaw_swap { &[false, true] } else { &[false] };
        let mut last = (IkFail::PickNoConvergence, String::from("no IK variant"));
        for &s in variants {
            let (a, b) = if s {
                (pick * swap, place * swap)
            } else {
                (*pick, *place)
            };
            let qa = match self.reach(&a) {
                Ok(q) => q,
                Err(e) => {
                    last = (IkFail::classify(true, &e), e);
                    continue;
                }
            };
            match self.reach(&b) {
                Ok(qb) => return Ok((qa, qb, a, b)),
                Err(e) => last = (IkFail::classify(false, &e), e),
            }
        }
        Err(last)
    }

    /// Joint angles putting the gripper TCP at `t_world_tcp`, within the joint limits.
    ///
    /// sea-mpc's IK is a local (Jacobian) method, so it is started from several postures:
    /// the shoulder turned towards the target, elbow up with the wrist pitched down, with
    /// three wrist rolls, plus the session-3 posture. Revolute angles are wrapped by ±2π into
    /// the limits where that is possible. The first solution within the limits is returned;
    /// otherwise the error of the last seed.
    fn reach(&self, t_world_tcp: &Isometry3<f64>) -> Result<DVector<f64>, String> {
        let t = self.t_world_base.inverse() * t_world_tcp * self.t_flange_tcp.inverse();
        let p = t.translation.vector;
        let yaw = p.y.atan2(p.x);
        let r = sea_mpc::task::TaskRef::free_space(
            p,
            *t.rotation.to_rotation_matrix().matrix(),
            Default::default(),
            Default::default(),
        );
        let seeds = [
            [0.0, 0.6, 1.2, 1.0, 0.0, 0.0],
            [yaw, 0.4, 1.4, 1.3, 0.0, 0.0],
            [yaw, 0.4, 1.4, 1.3, 0.0, 1.5],
            [yaw, 0.4, 1.4, 1.3, 0.0, -1.5],
            [yaw, 0.8, 1.0, 1.0, 0.0, 0.0],
            [yaw, 0.1, 1.8, 1.0, 0.0, 0.0],
        ];
        let mut last = String::from("no IK seed");
        for seed in seeds {
            let q0 = DVector::from_row_slice(&seed);
            let mut ik = sea_mpc::ik::Ik::new(self.model.clone(), Default::default(), &q0)
                .map_err(|e| e.to_string())?;
            let mut q = match ik.solve(&r, 1e-3, 400) {
                Ok(q) => q,
                Err(e) => {
                    last = e.to_string();
                    continue;
                }
            };
            let mut ok = true;
            for (b, v) in self.model.bodies.iter().zip(q.iter_mut()) {
                let tau = std::f64::consts::TAU;
                if *v < b.lower && *v + tau <= b.upper {
                    *v += tau;
                } else if *v > b.upper && *v - tau >= b.lower {
                    *v -= tau;
                }
                if *v < b.lower || *v > b.upper {
                    last = format!("joint {} at {v:.2} rad outside its limits", b.joint_name);
                    ok = false;
                    break;
                }
            }
            if ok {
                return Ok(q);
            }
        }
        Err(last)
    }
}

struct World {
    known: Vec<Known>,
    inv: Vec<TowerStone>,
    arm: Arm,
    cam: Camera,
    /// Indices of the stones the table scene is drawn from.
    pool: Vec<usize>,
    collider: ColliderModel,
    state: StateModel,
    redetect: Redetect,
    grasp_samples: usize,
    dump: Option<PathBuf>,
    /// Try each grasp also with the jaws swapped (TCP turned by π about its x axis).
    jaw_swap: bool,
    /// Extra tower searches when no candidate of the first has an executable grasp.
    search_retries: usize,
    /// `--look-ahead`: executable candidates per search checked for a next level.
    look_ahead: usize,
    /// `--check vhacd|planar`: the second model's collider per known stone (None = no check).
    check_shapes: Option<Vec<rapier3d_f64::prelude::SharedShape>>,
    /// `--check planar`: the second model runs the tower planner's physics settings.
    check_planar: bool,
    /// `--check-copies`.
    check_copies: usize,
    /// `--min-view2`.
    min_view2: Option<f64>,
    /// `--execution mpc`: the arm on the SEA plant (None = teleport).
    mpc_arm: Option<arm_mpc::MpcArm>,
    /// `--support-fallback`.
    support_fallback: bool,
    /// `--retry-support planned`.
    retry_support_planned: bool,
    /// `--state-fallback on`.
    state_fallback: bool,
    /// `--exclusive-detections`: see [`exclusive`].
    exclusive_detections: bool,
    /// `--assignment joint`: pcseg's one-to-one assignment of models to scene regions.
    joint_assignment: bool,
    /// `--turn-check`: turned-over alternatives in the joint assignment.
    turn_check: bool,
    /// `--second-look on`: the camera of the second view (None = off).
    cam2: Option<Camera>,
    /// `--look-flips`.
    look_flips: usize,
    /// `--look-yaws`.
    look_yaws: usize,
    /// `--look-keep-starts`.
    look_keep_starts: bool,
    /// `--second-look`: whether the chosen poses are compared again (the second view
    /// can also be taken for `--assign-views both` alone).
    second_look: bool,
    /// `--assign-views both`.
    assign_both_views: bool,
    /// `--look-when`.
    look_when: LookWhen,
    /// `--detect-only`.
    detect_only: bool,
    /// `--more-retries`.
    more_retries: usize,
}

fn iso_json(t: &Isometry3<f64>) -> Value {
    let (p, q) = (t.translation.vector, t.rotation.coords);
    json!([p.x, p.y, p.z, q.x, q.y, q.z, q.w])
}

fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation),
    )
}

/// A model's detection: its index and, if detected, (pose, inlier ratio, RMSE).
type Scored = (usize, Option<(Isometry3<f64>, f64, f64)>);
/// A model's index and its detected pose, if any.
type Detected = (usize, Option<Isometry3<f64>>);

/// `--exclusive-detections on`: two detected models whose centres lie closer than
/// [`SAME_STONE_M`] claim the same stone; the one with the higher inlier ratio (then the
/// lower RMSE) keeps it and the other is treated as not detected. Returns the detections
/// and the dropped models.
fn exclusive(scored: &[Scored]) -> (Vec<Detected>, Vec<usize>) {
    let better = |a: &(Isometry3<f64>, f64, f64), b: &(Isometry3<f64>, f64, f64)| {
        a.1 > b.1 || (a.1 == b.1 && a.2 < b.2)
    };
    let mut dropped = Vec::new();
    let det = scored
        .iter()
        .map(|(i, d)| {
            let keep = d.filter(|a| {
                !scored.iter().any(|(j, e)| {
                    j != i
                        && e.is_some_and(|b| {
                            (a.0.translation.vector - b.0.translation.vector).norm() < SAME_STONE_M
                                && better(&b, a)
                        })
                })
            });
            if d.is_some() && keep.is_none() {
                dropped.push(*i);
            }
            (*i, keep.map(|k| k.0))
        })
        .collect();
    (det, dropped)
}

/// The largest distance from a point of the model surface `surface` posed at `truth` to
/// the same surface posed at `detected` (one-sided Hausdorff distance over the samples; a
/// symmetric stone detected turned over onto itself gives ≈ 0).
fn surface_offset(
    surface: &[Point3<f64>],
    truth: &Isometry3<f64>,
    detected: &Isometry3<f64>,
) -> f64 {
    let posed: Vec<Point3<f64>> = surface.iter().map(|p| detected * p).collect();
    let tree = pcseg::kdtree::KdTree::new(&posed);
    surface
        .iter()
        .map(|p| {
            tree.nearest(&(truth * p))
                .map_or(f64::INFINITY, |(_, d2)| d2.sqrt())
        })
        .fold(0.0, f64::max)
}

/// Scan points farther than `cut` from the model surface `surface` placed at `t`.
fn without_target(
    pts: &[Point3<f64>],
    surface: &[Point3<f64>],
    t: &Isometry3<f64>,
    cut: f64,
) -> Vec<Point3<f64>> {
    let posed: Vec<Point3<f64>> = surface.iter().map(|p| t * p).collect();
    let tree = pcseg::kdtree::KdTree::new(&posed);
    pts.iter()
        .filter(|p| tree.nearest(p).is_none_or(|(_, d2)| d2 > cut * cut))
        .copied()
        .collect()
}

/// `--redetect track`: the pose of a stone near `prior`, from ICP of the scan points within
/// [`TRACK_CROP_M`] of the model surface `surface` posed at `prior` onto that surface
/// (scan → model, so the model's hidden sides do not matter), run twice (the second time
/// on a fresh crop around the first result). `None` if there are too few points, ICP does
/// not converge, or the result is farther than [`TRACK_MAX_M`] / [`TRACK_MAX_DEG`] from
/// the prior.
fn track(
    surface: &[Point3<f64>],
    scene: &[Point3<f64>],
    prior: &Isometry3<f64>,
) -> Option<Isometry3<f64>> {
    let mut t = *prior;
    for (crop_m, min_m) in [(TRACK_CROP_M, 0.003), (0.005, 0.002)] {
        let posed: Vec<Point3<f64>> = surface.iter().map(|p| t * p).collect();
        let tree = pcseg::kdtree::KdTree::new(&posed);
        let near: Vec<Point3<f64>> = scene
            .iter()
            .filter(|p| tree.nearest(p).is_some_and(|(_, d2)| d2 <= crop_m * crop_m))
            .copied()
            .collect();
        if near.len() < TRACK_MIN_POINTS {
            return None;
        }
        let icp = IcpAlign {
            config: icp_slam::icp::IcpConfig {
                max_iterations: 40,
                max_correspondence_distance: crop_m,
                min_correspondence_distance: min_m,
                ..Default::default()
            },
            normal_k: 10,
        };
        // t_model_scene maps the scan points onto the model
        let r = icp.refine(&near, surface, &t.inverse()).ok()?;
        let ok = matches!(
            r.status,
            icp_slam::icp::IcpStatus::Converged | icp_slam::icp::IcpStatus::Degenerate { .. }
        );
        if !ok || r.inlier_ratio < 0.5 {
            return None;
        }
        t = r.transform.inverse();
    }
    let e = pose_error(&t, prior);
    (e.0 <= TRACK_MAX_M && e.1 <= TRACK_MAX_DEG.to_radians()).then_some(t)
}

/// Points within `r` of `c`.
fn crop(c: &Point3<f64>, pts: &[Point3<f64>], r: f64) -> Vec<Point3<f64>> {
    pts.iter()
        .filter(|p| (*p - c).norm() < r)
        .copied()
        .collect()
}

/// Radius of the grasp planner's environment crops around a stone (m).
const CROP_M: f64 = 0.15;
/// Scan points closer than this to the detected model surface are the target's own (m):
/// 1 mm range noise (3σ), sub-mm detection error, the 2 mm sample grid of the model.
const SELF_CUT_M: f64 = 0.005;
/// Grasps whose pick and place TCP poses are checked by IK, best rank first.
const MAX_IK_GRASPS: usize = 60;

/// The pick and place sites of one candidate as JSON (for `--dump`).
fn dump_request(
    pick: &Isometry3<f64>,
    place: &Isometry3<f64>,
    objects: &[Point3<f64>],
    tower_scene: &[Point3<f64>],
) -> Value {
    let pts = |v: Vec<Point3<f64>>| json!(v.iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>());
    json!({
        "t_map_object_pick": iso_json(pick),
        "t_map_object_place": iso_json(place),
        "pick_crop": pts(crop(&Point3::from(pick.translation.vector), objects, CROP_M)),
        "place_crop": pts(crop(&Point3::from(place.translation.vector), tower_scene, CROP_M)),
    })
}

/// A chosen grasp: rank, the joint angles at the pick and at the place, and the pick and
/// place TCP poses (world).
type Executable = (
    usize,
    DVector<f64>,
    DVector<f64>,
    Isometry3<f64>,
    Isometry3<f64>,
);

/// grasp2jaw grasps of stone `k` (at `pick`, to `place`) whose TCP poses the arm reaches,
/// with a diagnosis record of what was tried.
#[allow(clippy::too_many_arguments)]
fn executable_grasp(
    w: &World,
    gripper: &Gripper,
    gp: &PlannerParams,
    table: Option<grasp2jaw::Plane>,
    k: usize,
    pick: &Isometry3<f64>,
    place: &Isometry3<f64>,
    objects: &[Point3<f64>],
    tower_scene: &[Point3<f64>],
) -> (Option<Executable>, Value) {
    let raw = crop(&Point3::from(pick.translation.vector), objects, CROP_M);
    // the target's own points, cut with the detected model (grasp2jaw's own self-removal
    // keeps points farther than its 3 mm voxel from its 4 mm surface samples)
    let pick_map = without_target(&raw, &w.known[k].surface, pick, SELF_CUT_M);
    let place_map = crop(&Point3::from(place.translation.vector), tower_scene, CROP_M);
    let site_in = |map, t| SiteInputs {
        map,
        models: &[],
        ground: table,
        t_map_object: t,
    };
    let req = PlanRequest {
        object: &w.known[k].object,
        pick: site_in(&pick_map, *pick),
        place: site_in(&place_map, *place),
    };
    // how far the stone turns over between the pick and the place: the angle between the
    // world's up axis seen in the stone's frame at the two poses (180° = upside down)
    let up_pick = pick.rotation.inverse() * Vector3::z();
    let up_place = place.rotation.inverse() * Vector3::z();
    let mut d = json!({
        "stone": w.inv[k].id,
        "turn_over_deg": up_pick.angle(&up_place).to_degrees(),
        "pick_crop_points": raw.len(),
        "target_points_cut": raw.len() - pick_map.len(),
        "place_crop_points": place_map.len(),
    });
    let gplan = match plan_grasps(gripper, gp, &req) {
        Ok(g) => g,
        Err(e) => {
            d["outcome"] = json!(format!("grasp error {e}"));
            return (None, d);
        }
    };
    let st = &gplan.stats;
    d["grasps"] = json!(gplan.grasps.len());
    d["no_grasp"] = json!(gplan.no_grasp.map(|r| format!("{r:?}")));
    d["stats"] = json!({
        "hypotheses": st.hypotheses, "blocked_at_place": st.blocked_at_place,
        "antipodal": st.antipodal, "force_closure": st.force_closure,
        "free_at_pick": st.free_at_pick, "pick_env_points": st.pick_env_points,
        "place_env_points": st.place_env_points,
    });
    let (mut tried, mut pick_fail, mut place_fail, mut path_fail) = (0, 0, 0, 0);
    let mut classes = serde_json::Map::new();
    let mut last_err = None;
    let mut found = None;
    for g in gplan.grasps.iter().take(MAX_IK_GRASPS) {
        tried += 1;
        match w
            .arm
            .reach_grasp(&g.t_map_tcp_pick, &g.t_map_tcp_place, w.jaw_swap)
        {
            Ok((a, b, tp, tq)) => {
                // `--execution mpc`: the whole carry path must be executable, not only its
                // ends (a lift out of reach drove MPC-v_m into the stretched elbow)
                if let Some(arm) = &w.mpc_arm
                    && let Err(e) = arm.path_check(&a, &tp, &tq)
                {
                    path_fail += 1;
                    last_err = Some(e);
                    continue;
                }
                found = Some((g.rank, a, b, tp, tq));
                break;
            }
            Err((class, e)) => {
                match class {
                    IkFail::PickNoConvergence | IkFail::PickJointLimits => pick_fail += 1,
                    IkFail::PlaceNoConvergence | IkFail::PlaceJointLimits => place_fail += 1,
                }
                let n = classes.entry(class.key()).or_insert(json!(0));
                *n = json!(n.as_u64().unwrap_or(0) + 1);
                last_err = Some(e);
            }
        }
    }
    d["ik"] = json!({"tried": tried, "pick_unreachable": pick_fail,
        "place_unreachable": place_fail, "path_unexecutable": path_fail, "classes": classes,
        "last_error": last_err});
    d["outcome"] = json!(match (&found, gplan.no_grasp) {
        (Some((r, ..)), _) => format!("grasp rank {r} reachable"),
        (None, Some(r)) => format!("no grasp ({r:?})"),
        (None, None) => format!(
            "{} grasps, none of the first {tried} reachable by the arm (pick {pick_fail}, place {place_fail}, carry path {path_fail})",
            gplan.grasps.len()
        ),
    });
    (found, d)
}

/// The largest motion (m, rad) of any stone between `placed` and its simulation `sim`.
fn max_drift(placed: &[PlacedStone], sim: &[Isometry3<f64>]) -> (f64, f64) {
    placed.iter().zip(sim).fold((0.0f64, 0.0f64), |a, (p, s)| {
        let e = pose_error(&p.pose, s);
        (a.0.max(e.0), a.1.max(e.1))
    })
}

/// `--state-fallback on`: when the planner's own physics moves some stone of the
/// re-measured state `placed` more than [`STATE_TOL_M`] / [`STATE_TOL_DEG`] in
/// [`STATE_SETTLE_S`], the state the next search would get does not rest there and every
/// candidate on it fails the settling test. Two other states are tried in turn: the stones
/// below the new one at their poses of the previous state `prev` (as the last search was
/// given them) with the new one at its re-measured pose, then the same with the new one at
/// its planned pose `planned`. The first whose every stone stays within the tolerance is
/// returned with its settled poses and the name of the variant; None when neither does.
fn fallback_state(
    inv: &[TowerStone],
    prev: &[PlacedStone],
    placed: &[PlacedStone],
    planned: &Isometry3<f64>,
    cfg: &TowerConfig,
) -> Option<(Vec<PlacedStone>, &'static str)> {
    let (new, _) = placed.split_last()?;
    let tol = (STATE_TOL_M, STATE_TOL_DEG.to_radians());
    for (name, new_pose) in [
        ("previous+measured", new.pose),
        ("previous+planned", *planned),
    ] {
        let mut alt: Vec<PlacedStone> = prev.to_vec();
        alt.push(PlacedStone {
            stone: new.stone,
            pose: new_pose,
        });
        let sim = simulate_tower(inv, 0.0, &alt, STATE_SETTLE_S, cfg);
        let d = max_drift(&alt, &sim);
        if d.0 <= tol.0 && d.1 <= tol.1 {
            for (p, s) in alt.iter_mut().zip(&sim) {
                p.pose = *s;
            }
            return Some((alt, name));
        }
    }
    None
}

/// `--look-ahead`: the tower search of the next level on top of `cand` (the planned pose
/// as its state, the other available stones): the number of stones with a candidate
/// pose there and the rejection counts.
#[allow(clippy::too_many_arguments)]
fn next_level(
    w: &World,
    state: &TowerState,
    avail: &[usize],
    current: &[UnitQuaternion<f64>],
    cand: &drystone_planner::tower::TowerCandidate,
    cfg: &TowerConfig,
    seed: u64,
) -> Result<(usize, String), String> {
    let mut hyp = state.clone();
    hyp.placed.push(PlacedStone {
        stone: cand.stone,
        pose: cand.pose,
    });
    hyp.last_support = top_support(&w.inv, 0.0, &hyp.placed, cfg);
    let rest: Vec<usize> = avail.iter().copied().filter(|&i| i != cand.stone).collect();
    let plan =
        search_tower_pose(&w.inv, &rest, current, &hyp, cfg, seed).map_err(|e| e.to_string())?;
    Ok((plan.per_stone.len(), format!("{:?}", plan.rejections)))
}

/// `--check vhacd`: releases `cand` (perturbed like the execution, from `seed`) onto the
/// as-built `placed` state in a fresh robot-side site whose stones have the second
/// model's colliders. The state is first simulated alone for [`CHECK_STATE_S`]; returns
/// the largest motion (m, rad) of any stone after the release, over [`CHECK_SETTLE_S`].
/// The table of the tower site: a flat 1.2 m × 1.2 m plate at 240 Hz, with the stones'
/// colliders built by `decomposition`.
fn table_site(seed: u64, decomposition: Decomposition) -> SiteParams {
    SiteParams {
        terrain: TerrainParams {
            size_x: 1.2,
            size_y: 1.2,
            cell: 0.1,
            amplitude: 0.0,
            roughness: 0.0,
            seed,
            ..Default::default()
        },
        dt: 1.0 / 240.0,
        decomposition,
        ..Default::default()
    }
}

/// `--check vhacd|planar`: [`w.check_copies`](World::check_copies) releases of `cand`,
/// each perturbed like the teleport execution with its own seed, onto the as-built
/// `placed` state in a fresh robot-side site with the second model's colliders (see
/// [`second_model_copy`]); the largest motion (m, rad) of any stone over the copies.
fn second_model_motion(
    w: &World,
    shapes: &[rapier3d_f64::prelude::SharedShape],
    placed: &[PlacedStone],
    cand: &drystone_planner::tower::TowerCandidate,
    seed: u64,
) -> Result<(f64, f64), String> {
    // `--check-copies`: every copy released with its own noise; the worst one counts
    let mut worst = (0.0f64, 0.0f64);
    for c in 0..w.check_copies.max(1) {
        let s = if c == 0 {
            seed
        } else {
            seed ^ ((c as u64) << 40)
        };
        let m = second_model_copy(w, shapes, placed, cand, s)?;
        worst = (worst.0.max(m.0), worst.1.max(m.1));
    }
    Ok(worst)
}

/// One release of [`second_model_motion`].
fn second_model_copy(
    w: &World,
    shapes: &[rapier3d_f64::prelude::SharedShape],
    placed: &[PlacedStone],
    cand: &drystone_planner::tower::TowerCandidate,
    seed: u64,
) -> Result<(f64, f64), String> {
    let params = table_site(seed, Decomposition::ConvexHull);
    let mut site = Site::new(params).map_err(|e| e.to_string())?;
    if w.check_planar {
        tower_physics(&mut site, &TowerConfig::default());
    }
    let add = |site: &mut Site, k: usize, t: &Isometry3<f64>| -> Result<StoneId, String> {
        let id = site
            .add_stone(&w.known[k].id, &w.known[k].stone, t)
            .map_err(|e| e.to_string())?;
        let h = site.stone_collider(id).map_err(|e| e.to_string())?;
        if let Some(co) = site.world_mut().colliders.get_mut(h) {
            co.set_shape(shapes[k].clone());
        }
        site.refresh_queries();
        Ok(id)
    };
    let mut ids = Vec::new();
    for p in placed {
        ids.push(add(&mut site, p.stone, &p.pose)?);
    }
    let dt = site.params().dt;
    let steps = |s: f64| (s / dt).round() as usize;
    if !ids.is_empty() {
        site.settle(&SettleParams {
            max_steps: steps(CHECK_STATE_S),
            ..Default::default()
        });
    }
    let mut before: Vec<Isometry3<f64>> = ids
        .iter()
        .map(|&i| site.stone_pose(i).map_err(|e| e.to_string()))
        .collect::<Result<_, _>>()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let release = perturb_pose(&cand.pose, NOISE_M, NOISE_DEG.to_radians(), 1e-3, &mut rng);
    ids.push(add(&mut site, cand.stone, &release)?);
    before.push(release);
    site.settle(&SettleParams {
        max_steps: steps(CHECK_SETTLE_S),
        ..Default::default()
    });
    let mut worst = (0.0f64, 0.0f64);
    for (&i, b) in ids.iter().zip(&before) {
        let e = pose_error(&site.stone_pose(i).map_err(|e| e.to_string())?, b);
        worst = (worst.0.max(e.0), worst.1.max(e.1));
    }
    Ok(worst)
}

/// A text map of where the arm reaches a top-down TCP (approach −z, two jaw yaws) over
/// the table, at three heights: `#` both yaws, `+` one, `.` none.
fn reach_map(arm: &Arm) -> String {
    let mut out = String::new();
    for z in [0.03, 0.12, 0.22] {
        out += &format!(
            "top-down TCP at z = {z:.2} m (x -0.40..0.40 across, y 0.35..-0.40 down, 5 cm; base at y = {:.2})\n",
            ARM_BASE[1]
        );
        for iy in (0..16).rev() {
            let y = -0.40 + 0.05 * iy as f64;
            for ix in 0..17 {
                let x = -0.40 + 0.05 * ix as f64;
                let n = [0.0, std::f64::consts::FRAC_PI_2]
                    .iter()
                    .filter(|&&yaw| {
                        // grasp2jaw's TCP frame: x back to the palm (up), hinges z
                        // horizontal at `yaw`, closing y = z × x
                        let back = Vector3::z();
                        let hinge = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
                        let m = nalgebra::Matrix3::from_columns(&[back, hinge.cross(&back), hinge]);
                        let r = UnitQuaternion::from_matrix(&m);
                        arm.reach(&Isometry3::from_parts(Translation3::new(x, y, z), r))
                            .is_ok()
                    })
                    .count();
                out.push(['.', '+', '#'][n]);
            }
            out += &format!("  y = {y:.2}\n");
        }
    }
    out
}

/// One model's pose after the second look (`Looked`): the detection, its per-view
/// scores, how many poses were compared, which was kept, whether it replaces the first
/// view's pose, the chosen pose's second-view turn score before the look (m), and whether
/// it was looked at (`--look-when`). Last: diagnostics only, the per-view scores at the
/// simulator's true pose and after refining from it.
struct Looked {
    detection: pcseg::detection::Detection,
    per_view: Vec<f64>,
    poses: usize,
    kept: usize,
    replace: bool,
    before_view2: f64,
    looked: bool,
    at_truth: [Vec<f64>; 2],
}

/// The second view of the table (`--second-look` or `--assign-views both`): the scan from
/// the second camera pose, its objects above the table as a verification scene, and its
/// regions. Robot-side only. Its own random stream, so that the rest of the run draws the
/// same numbers whether the second view is taken or not.
fn second_view(
    cam2: &Camera,
    site: &Site,
    seed: u64,
    dp: &DetectionParams,
) -> Result<(SceneDescription, SceneRegions), String> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EC0_4D10_0C00_0002);
    let scan = cam2.scan(site, rng.random());
    let (objects, _) = objects_above_table(&scan, rng.random())?;
    let sd2 = SceneDescription::for_verification(&objects, &cam2.origin, dp)
        .map_err(|e| e.to_string())?;
    let jp = JointParams::default();
    let r2 = SceneRegions::new(&sd2, jp.region_tolerance, jp.min_region_points)
        .map_err(|e| e.to_string())?;
    Ok((sd2, r2))
}

/// `--second-look on`: for every model the joint assignment chose, compares its turn
/// check's poses (and their π turns), refined against both views, by the sum of their
/// per-view turn scores (`pcseg::detection::resolve_in_views`), with the first pose also
/// turned upside down about `flips` horizontal axes (`--look-flips`) and about the table
/// normal (`--look-yaws`). With `--look-when above-MM` only the chosen poses whose
/// turn scores in the two views (the first view's turn check, the second unrefined) sum
/// to more than MM are compared. A model's pose is replaced only by
/// one accepted in the first view that claims the same region of the first view.
/// Robot-side only (the scans, the models, the measured table plane).
#[allow(clippy::too_many_arguments)]
fn second_look(
    (sd2, r2): (&SceneDescription, &SceneRegions),
    flips: usize,
    yaws: usize,
    keep_starts: bool,
    look_when: LookWhen,
    truth: &dyn Fn(usize) -> Option<Isometry3<f64>>,
    feats: &[ModelFeatures],
    sd: &SceneDescription,
    j: &pcseg::detection::JointDetections,
    icp: &IcpAlign,
    table: &SupportPlane,
) -> Result<Vec<Option<Looked>>, String> {
    let jp = JointParams::default();
    let r1 = SceneRegions::new(sd, jp.region_tolerance, jp.min_region_points)
        .map_err(|e| e.to_string())?;
    let mut out = Vec::with_capacity(feats.len());
    for (m, f) in feats.iter().enumerate() {
        let Some(c) = j
            .chosen
            .get(m)
            .copied()
            .flatten()
            .and_then(|k| j.candidates.get(k))
        else {
            out.push(None);
            continue;
        };
        let t = &c.detection.transform;
        let reg2: &[usize] = r2.claimed(f, sd2, t).map_or(&[], |r| &r2.regions[r][..]);
        let Some(reg1) = j.regions.get(c.region) else {
            out.push(None);
            continue;
        };
        let views = [
            ViewRegion { sd, region: reg1 },
            ViewRegion {
                sd: sd2,
                region: reg2,
            },
        ];
        let before_view2 = pcseg::detection::turn_score(
            f,
            sd2,
            &pcseg::detection::verify_in_scene(f, sd2, t, 0),
            reg2,
            Some(table),
        );
        // truth, diagnostics only (never in the decisions below)
        let mut at_truth = [Vec::new(), Vec::new()];
        if let Some(tr) = truth(m) {
            let refined = pcseg::detection::refine_in_views(f, &views, icp, &tr).unwrap_or(tr);
            for (k, t) in [tr, refined].iter().enumerate() {
                at_truth[k] = views
                    .iter()
                    .map(|v| {
                        let d = pcseg::detection::verify_in_scene(f, v.sd, t, 0);
                        pcseg::detection::turn_score(f, v.sd, &d, v.region, Some(table))
                    })
                    .collect();
            }
        }
        if let LookWhen::Ambiguous(tau) = look_when
            && c.turn_score + before_view2 <= tau
        {
            out.push(Some(Looked {
                detection: c.detection.clone(),
                per_view: Vec::new(),
                poses: 0,
                kept: 0,
                replace: false,
                before_view2,
                looked: false,
                at_truth,
            }));
            continue;
        }
        let starts: Vec<Isometry3<f64>> = c.considered.iter().map(|x| x.0).collect();
        let vc = resolve_in_views(
            f,
            &views,
            icp,
            &starts,
            &MoreStarts {
                axes: &[],
                flips,
                yaws,
                unrefined_starts: keep_starts,
            },
            Some(table),
        )
        .map_err(|e| e.to_string())?;
        let poses = vc.considered.len();
        let same_region = r1
            .claimed(f, sd, &vc.detection.transform)
            .and_then(|r| r1.regions.get(r))
            .is_some_and(|r| r == reg1);
        let per_view = vc
            .considered
            .get(vc.kept)
            .map(|x| x.1.clone())
            .unwrap_or_default();
        let replace = vc.detection.accepted && same_region;
        out.push(Some(Looked {
            detection: vc.detection,
            per_view,
            poses,
            kept: vc.kept,
            replace,
            before_view2,
            looked: true,
            at_truth,
        }));
    }
    Ok(out)
}

/// One run of the mission; `log` gets every record as it happens.
fn run_mission(w: &World, run: usize, seed: u64, mut log: impl FnMut(&Value)) -> Value {
    let t_run = Instant::now();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut stage = serde_json::Map::new();
    let mut clock = |name: &str, t: Instant| {
        let e = stage.entry(name).or_insert(json!([]));
        if let Some(a) = e.as_array_mut() {
            a.push(json!(t.elapsed().as_secs_f64()));
        }
    };
    let mut rec = json!({"run": run, "seed": seed});
    // `--execution mpc`: this run's arm (mismatch drawn from the run's seed, own stream)
    let arm_plant = w
        .mpc_arm
        .as_ref()
        .map(|a| a.sample_plant(seed.wrapping_mul(0x9E37_79B9).wrapping_add(17)));
    let fail = |mut rec: Value, why: String| {
        rec["failure"] = json!(why);
        rec
    };
    // the table scene: 6 of the fixture limestones dropped onto the table and settled
    let mut ids: Vec<usize> = w.pool.clone();
    ids.shuffle(&mut rng);
    ids.truncate(ON_TABLE);
    ids.sort_unstable();
    rec["stones"] = json!(ids.iter().map(|&i| &w.known[i].id).collect::<Vec<_>>());
    let params = table_site(
        seed,
        match w.collider {
            ColliderModel::HullFaceQuads | ColliderModel::PlanarFaceQuads => {
                Decomposition::ConvexHull
            }
            ColliderModel::Vhacd => Decomposition::default(),
        },
    );
    let mut site = match Site::new(params) {
        Ok(s) => s,
        Err(e) => return fail(rec, format!("site: {e}")),
    };
    if w.collider != ColliderModel::Vhacd {
        tower_physics(&mut site, &TowerConfig::default());
    }
    let mut sid: Vec<Option<StoneId>> = vec![None; w.known.len()];
    for (k, &i) in ids.iter().enumerate() {
        let (x, y) = TABLE_SLOTS[k];
        let q = UnitQuaternion::from_euler_angles(
            rng.random_range(-3.1..3.1),
            rng.random_range(-1.5..1.5),
            rng.random_range(-3.1..3.1),
        );
        let t = Isometry3::from_parts(Translation3::new(x, y, w.inv[i].reach + 0.005), q);
        match site.add_stone(&w.known[i].id, &w.known[i].stone, &t) {
            Ok(s) => sid[i] = Some(s),
            Err(e) => return fail(rec, format!("add stone {}: {e}", w.known[i].id)),
        }
        if w.collider == ColliderModel::PlanarFaceQuads
            && let Some(h) = sid[i].and_then(|s| site.stone_collider(s).ok())
        {
            // the planner's shape is in its own CoM frame; the site's stone frame is the
            // fixture's CoM frame (the same mesh, so they agree to rounding)
            if let Some(co) = site.world_mut().colliders.get_mut(h) {
                co.set_shape(w.inv[i].collision_shape().clone());
            }
            site.refresh_queries();
        }
    }
    let settle = SettleParams {
        max_steps: 2400,
        ..Default::default()
    };
    site.settle(&settle);

    // initial scan and detection of every known model on the table
    let t0 = Instant::now();
    let scan = w.cam.scan(&site, rng.random());
    let (objects, table_plane) = match objects_above_table(&scan, rng.random()) {
        Ok(o) => o,
        Err(e) => return fail(rec, format!("table removal: {e}")),
    };
    clock("scan", t0);
    let t0 = Instant::now();
    let dp = detection_params();
    let icp = icp();
    // every known model against one scene description (pcseg's `detect_all`)
    let feats: Vec<ModelFeatures> = ids.iter().map(|&i| w.known[i].features.clone()).collect();
    let mut joint_log = Vec::new();
    let found: Vec<Option<pcseg::detection::Detection>> = if w.joint_assignment {
        let jp = JointParams {
            turn_alternatives: w.turn_check,
            support: Some(table_plane),
            ..JointParams::default()
        };
        match SceneDescription::new(&objects, &w.cam.origin, &dp)
            .and_then(|sd| detect_all_joint(&feats, &sd, &icp, &jp).map(|j| (sd, j)))
        {
            Ok((sd, mut j)) => {
                // the second view (robot side): for the assignment and the second look
                let view2 = w
                    .cam2
                    .as_ref()
                    .map(|cam2| second_view(cam2, &site, seed, &dp));
                let first_chosen = j.chosen.clone();
                let mut view2_scores: Vec<f64> = Vec::new();
                if let Some(Err(e)) = &view2 {
                    rec["second_view_error"] = json!(e);
                }
                if w.assign_both_views
                    && let Some(Ok((sd2, r2))) = &view2
                {
                    match pcseg::detection::assign_in_views_above(
                        &feats,
                        &j,
                        &[(sd2, r2)],
                        Some(&table_plane),
                        w.min_view2,
                    ) {
                        Ok(va) => {
                            view2_scores = va.extra_scores;
                            j.chosen = va.chosen;
                            j.total_score = va.total_score;
                        }
                        Err(e) => rec["assign_views_error"] = json!(e.to_string()),
                    }
                }
                // `--min-view2`: models the first view found that the both-view
                // assignment left without a credible candidate (not detected)
                rec["view2_not_detected"] = json!(
                    first_chosen
                        .iter()
                        .zip(&j.chosen)
                        .enumerate()
                        .filter(|(_, (a, b))| a.is_some() && b.is_none())
                        .map(|(m, _)| w.known[ids[m]].id.clone())
                        .collect::<Vec<_>>()
                );
                rec["assignment_changed"] = json!(
                    first_chosen
                        .iter()
                        .zip(&j.chosen)
                        .enumerate()
                        .filter(|(_, (a, b))| a != b)
                        .map(|(m, _)| w.known[ids[m]].id.clone())
                        .collect::<Vec<_>>()
                );
                // truth, judging only: where every candidate lies against its stone
                for (k, c) in j.candidates.iter().enumerate() {
                    let i = ids[c.model];
                    let truth = sid[i].and_then(|s| site.stone_pose(s).ok());
                    let off = truth
                        .map(|tr| surface_offset(&w.known[i].surface, &tr, &c.detection.transform));
                    let err = truth.map(|tr| pose_error(&c.detection.transform, &tr));
                    let considered: Vec<Value> = c
                        .considered
                        .iter()
                        .map(|(t, sc, acc)| {
                            let off = truth.map(|tr| surface_offset(&w.known[i].surface, &tr, t));
                            let reg = &j.regions[c.region];
                            let f = &feats[c.model];
                            let t4 = pcseg::detection::turn_terms(f, &sd, t, reg, 0.004, 0.003);
                            let t10 = pcseg::detection::turn_terms(f, &sd, t, reg, 0.01, 0.003);
                            let gap = pcseg::detection::support_gap(f, t, &table_plane);
                            json!({"turn_score_mm": sc * 1e3, "accepted": acc, "t4": t4, "t10": t10,
                                "gap_mm": gap * 1e3,
                                "surface_offset_mm": off.map(|o| o * 1e3)})
                        })
                        .collect();
                    joint_log.push(json!({"stone": w.known[i].id, "region": c.region,
                        "score": c.score, "fit_ratio": c.detection.fit_ratio,
                        "view2_score": view2_scores.get(k),
                        "below_min_view2": w.min_view2.zip(view2_scores.get(k)).map(|(f, &v)| v < f),
                        "inlier_ratio": c.detection.inlier_ratio, "turned": c.turned,
                        "turn_score_mm": c.turn_score * 1e3,
                        "chosen": j.chosen[c.model] == Some(k),
                        "chosen_first_view": first_chosen[c.model] == Some(k),
                        "independent": j.independent[c.model] == Some(k),
                        "surface_offset_mm": off.map(|o| o * 1e3),
                        "error_mm": err.map(|e| e.0 * 1e3),
                        "error_deg": err.map(|e| e.1.to_degrees()), "considered": considered}));
                }
                let mut found: Vec<_> = (0..ids.len()).map(|m| j.detection(m).cloned()).collect();
                if w.second_look
                    && let Some(Ok((sd2, r2))) = &view2
                {
                    let t1 = Instant::now();
                    let look = second_look(
                        (sd2, r2),
                        w.look_flips,
                        w.look_yaws,
                        w.look_keep_starts,
                        w.look_when,
                        &|m| {
                            ids.get(m)
                                .and_then(|&i| sid[i])
                                .and_then(|s| site.stone_pose(s).ok())
                        },
                        &feats,
                        &sd,
                        &j,
                        &icp,
                        &table_plane,
                    );
                    match look {
                        Ok(better) => {
                            let mut log = Vec::new();
                            for (m, b) in better.into_iter().enumerate() {
                                let Some(lk) = b else {
                                    continue;
                                };
                                let d = &lk.detection;
                                let i = ids[m];
                                let truth = sid[i].and_then(|s| site.stone_pose(s).ok());
                                let before = found[m].as_ref().map(|f| f.transform);
                                let off = |t: &Isometry3<f64>| {
                                    truth
                                        .map(|tr| surface_offset(&w.known[i].surface, &tr, t) * 1e3)
                                };
                                let moved = before.map(|b| pose_error(&b, &d.transform));
                                log.push(json!({"stone": w.known[i].id, "poses": lk.poses, "kept": lk.kept,
                                    "replaced": lk.replace, "looked": lk.looked,
                                    "view2_before_mm": lk.before_view2 * 1e3,
                                    "truth_scores_mm": lk.at_truth[0].iter().map(|v| v * 1e3).collect::<Vec<_>>(),
                                    "truth_refined_scores_mm": lk.at_truth[1].iter().map(|v| v * 1e3).collect::<Vec<_>>(), "accepted": d.accepted,
                                    "scores_mm": lk.per_view.iter().map(|v| v * 1e3).collect::<Vec<_>>(),
                                    "changed_mm": moved.map(|e| e.0 * 1e3),
                                    "changed_deg": moved.map(|e| e.1.to_degrees()),
                                    "surface_offset_before_mm": before.and_then(|b| off(&b)),
                                    "surface_offset_after_mm": off(&d.transform)}));
                                if lk.replace {
                                    found[m] = Some(lk.detection);
                                }
                            }
                            rec["second_look"] = json!(log);
                        }
                        Err(e) => rec["second_look_error"] = json!(e),
                    }
                    clock("second_look", t1);
                }
                found
            }
            Err(_) => vec![None; ids.len()],
        }
    } else {
        detect_all(&feats, &objects, &w.cam.origin, &dp, &icp)
            .unwrap_or_else(|_| vec![None; ids.len()])
    };
    rec["joint_candidates"] = json!(joint_log);
    let scored: Vec<Scored> = ids
        .iter()
        .zip(found)
        .map(|(&i, d)| (i, d.map(|d| (d.transform, d.inlier_ratio, d.rmse))))
        .collect();
    let (det, dropped) = if w.exclusive_detections {
        exclusive(&scored)
    } else {
        (
            scored.iter().map(|(i, d)| (*i, d.map(|d| d.0))).collect(),
            Vec::new(),
        )
    };
    rec["detections_dropped_as_duplicates"] = json!(
        dropped
            .iter()
            .map(|&i| w.known[i].id.clone())
            .collect::<Vec<_>>()
    );
    clock("detection", t0);
    let mut detections = Vec::new();
    let mut current = vec![UnitQuaternion::identity(); w.known.len()];
    let mut pose_of = vec![None; w.known.len()];
    for &(i, d) in &det {
        let truth = sid[i].and_then(|s| site.stone_pose(s).ok());
        let err = d.zip(truth).map(|(a, b)| pose_error(&a, &b));
        detections.push(json!({"stone": w.known[i].id, "detected": d.is_some(),
            "error_m": err.map(|e| e.0), "error_deg": err.map(|e| e.1.to_degrees())}));
        if let Some(d) = d {
            current[i] = d.rotation;
            pose_of[i] = Some(d);
        }
    }
    rec["detections"] = json!(detections);
    if w.detect_only {
        rec["failure"] = json!("detect only");
        rec["stones_placed"] = json!(0);
        rec["all_four"] = json!(false);
        rec["stage_seconds"] = Value::Object(stage);
        rec["wall_clock_s"] = json!(t_run.elapsed().as_secs_f64());
        return rec;
    }
    let mut avail: Vec<usize> = det.iter().filter(|d| d.1.is_some()).map(|d| d.0).collect();
    eprintln!("  run {run}: detected {} of {ON_TABLE} stones", avail.len());

    // stone by stone
    let cfg = TowerConfig::default();
    let gripper = Gripper::small_arm();
    let gp = PlannerParams {
        num_samples: w.grasp_samples,
        seed,
        ..PlannerParams::small_arm()
    };
    let table = grasp2jaw::Plane::new(Vector3::z(), Point3::origin()).ok();
    let mut state = TowerState::new(0.0, TOWER_XY.0, TOWER_XY.1);
    let mut levels: Vec<Value> = Vec::new();
    let mut tower_scene = objects.clone();
    let mut failure = None;
    let mut candidates: Vec<Value> = Vec::new();
    // the support polygon of the last placed stone as its search planned it
    let mut planned_support: Option<drystone_planner::support::SupportPolygon> = None;
    while state.placed.len() < TOWER && !avail.is_empty() {
        let level = state.placed.len();
        state.last_support = top_support(&w.inv, 0.0, &state.placed, &cfg);
        // the cheapest stone/pose with a grasp the arm reaches at the pick and the place;
        // when no candidate of a search has one, search again (up to `search_retries`
        // times) with the dissertation's restarts only: orientations randomised around
        // each stone's detected one (θ_init), no face seeds or seats, so the candidates
        // keep the face that is up on the table and grasps from above stay possible
        let mut chosen = None;
        // `--look-ahead`: the first executable candidate, taken when no checked candidate
        // leaves the next level a pose
        let mut fallback = None;
        let mut ahead_log: Vec<Value> = Vec::new();
        let mut check_log: Vec<Value> = Vec::new();
        let check_ahead = w.look_ahead > 0 && level + 1 < TOWER && avail.len() > 1;
        let mut why = Vec::new();
        let mut n_candidates = Vec::new();
        let mut rejections = Vec::new();
        let mut search_error = None;
        let extra = usize::from(w.support_fallback);
        for attempt in 0..=w.search_retries + extra + w.more_retries {
            // `--more-retries`: the searches after the fallback run only while no
            // candidate of this level was executable
            let more = attempt > w.search_retries + extra;
            if more && fallback.is_some() {
                break;
            }
            let t0 = Instant::now();
            // `--support-fallback`: one more search, only when every search of this level
            // had no candidate at all, with S_j = the last stone's support polygon as planned
            // (the one its own search computed) instead of the one from the re-measured state
            // `--retry-support planned`: the more retries use that state too when every
            // search on the measured state (the first `search_retries + 1`) found no candidate
            let measured_empty = n_candidates
                .iter()
                .take(w.search_retries + 1)
                .all(|&n| n == 0);
            let fallback_state;
            let planned_sj = if more {
                planned_support
                    .as_ref()
                    .filter(|_| w.retry_support_planned && w.support_fallback && measured_empty)
            } else {
                None
            };
            let sstate = if let Some(sj) = planned_sj {
                fallback_state = TowerState {
                    last_support: Some(sj.clone()),
                    ..state.clone()
                };
                &fallback_state
            } else if attempt > w.search_retries && !more {
                let Some(sj) = planned_support
                    .as_ref()
                    .filter(|_| n_candidates.iter().all(|&n| n == 0))
                else {
                    continue;
                };
                fallback_state = TowerState {
                    last_support: Some(sj.clone()),
                    ..state.clone()
                };
                &fallback_state
            } else {
                &state
            };
            let acfg = if attempt == 0 || (attempt > w.search_retries && !more) {
                cfg
            } else {
                TowerConfig {
                    n_face_seeds: 0,
                    n_seat_seeds: 0,
                    n_local: 2 * cfg.n_local,
                    ..cfg
                }
            };
            let plan =
                match search_tower_pose(&w.inv, &avail, &current, sstate, &acfg, rng.random()) {
                    Ok(p) => p,
                    Err(e) => {
                        search_error = Some(format!("level {level}: tower search error: {e}"));
                        break;
                    }
                };
            clock("tower_search", t0);
            n_candidates.push(plan.per_stone.len());
            // the searches on the planned S_j (support fallback, `--retry-support planned`)
            // are marked in the log
            let planned_tag = if std::ptr::eq(sstate, &state) {
                ""
            } else {
                "planned S_j: "
            };
            rejections.push(format!("{planned_tag}{:?}", plan.rejections));
            let t0 = Instant::now();
            let mut ahead_left = w.look_ahead;
            for cand in &plan.per_stone {
                let Some(pick) = pose_of[cand.stone] else {
                    continue;
                };
                let (res, diag) = executable_grasp(
                    w,
                    &gripper,
                    &gp,
                    table,
                    cand.stone,
                    &pick,
                    &cand.pose,
                    &objects,
                    &tower_scene,
                );
                if res.is_none()
                    && let Some(dir) = &w.dump
                {
                    let path = dir.join(format!(
                        "request-run{run}-level{level}-search{attempt}-{}.json",
                        w.inv[cand.stone].id
                    ));
                    let mut d = diag.clone();
                    d["dump"] = dump_request(&pick, &cand.pose, &objects, &tower_scene);
                    if let Err(e) = std::fs::create_dir_all(dir)
                        .and_then(|_| std::fs::write(&path, d.to_string()))
                    {
                        eprintln!("tower_mission: cannot write {}: {e}", path.display());
                    }
                }
                let mut d = diag;
                d["level"] = json!(level);
                d["search"] = json!(attempt);
                let outcome = d["outcome"].as_str().unwrap_or("").to_string();
                candidates.push(d);
                match res {
                    Some(r) => {
                        if let Some(shapes) = &w.check_shapes {
                            // the robot's second model of the same stones: released with
                            // the execution noise onto the state, the candidate must stand
                            let t1 = Instant::now();
                            let c_seed = seed
                                ^ 0x3C3C_C3C3_0000_0000
                                ^ ((level as u64) << 24)
                                ^ ((attempt as u64) << 16)
                                ^ cand.stone as u64;
                            let m = second_model_motion(w, shapes, &state.placed, cand, c_seed);
                            clock("second_model", t1);
                            let ok = matches!(m, Ok((d, a))
                                if d <= CHECK_MAX_M && a <= CHECK_MAX_DEG.to_radians());
                            check_log.push(json!({
                                "stone": w.inv[cand.stone].id, "search": attempt,
                                "moved_m": m.as_ref().ok().map(|m| m.0),
                                "moved_deg": m.as_ref().ok().map(|m| m.1.to_degrees()),
                                "error": m.as_ref().err(), "stands": ok,
                            }));
                            if !ok {
                                why.push(format!(
                                    "search {attempt} {}: executable, but it does not stand in the second model",
                                    w.inv[cand.stone].id
                                ));
                                if fallback.is_none() {
                                    fallback = Some((cand.clone(), r, attempt));
                                }
                                continue;
                            }
                        }
                        if !check_ahead {
                            chosen = Some((cand.clone(), r, attempt));
                            break;
                        }
                        // look-ahead: does the next level still have a pose on top of
                        // this candidate (the planner's own search, planned pose as state)?
                        let t1 = Instant::now();
                        let la_seed = seed
                            ^ 0xA5A5_5A5A_0000_0000
                            ^ ((level as u64) << 24)
                            ^ ((attempt as u64) << 16)
                            ^ cand.stone as u64;
                        let ahead = next_level(w, &state, &avail, &current, cand, &cfg, la_seed);
                        clock("look_ahead", t1);
                        ahead_left -= 1;
                        let next = ahead.as_ref().map(|a| a.0).unwrap_or(0);
                        ahead_log.push(json!({
                            "stone": w.inv[cand.stone].id, "search": attempt,
                            "cost": cand.terms.cost, "next_candidates": next,
                            "next_rejections": match &ahead {
                                Ok(a) => a.1.clone(),
                                Err(e) => format!("error: {e}"),
                            },
                        }));
                        if next > 0 {
                            chosen = Some((cand.clone(), r, attempt));
                            break;
                        }
                        why.push(format!(
                            "search {attempt} {}: executable, but the next level has no pose on it",
                            w.inv[cand.stone].id
                        ));
                        if fallback.is_none() {
                            fallback = Some((cand.clone(), r, attempt));
                        }
                        if ahead_left == 0 {
                            break;
                        }
                    }
                    None => why.push(format!(
                        "search {attempt} {}: {outcome}",
                        w.inv[cand.stone].id
                    )),
                }
            }
            clock("grasp_and_ik", t0);
            if chosen.is_some() {
                break;
            }
        }
        let ahead_passed = chosen.is_some() && check_ahead;
        let used_fallback = chosen.is_none() && fallback.is_some();
        if chosen.is_none() {
            chosen = fallback;
        }
        if let Some(e) = search_error
            && chosen.is_none()
        {
            failure = Some(e);
            break;
        }
        let Some((cand, (grasp_rank, q_pick, _q_place, tcp_pick, tcp_place), search_attempt)) =
            chosen
        else {
            failure = Some(format!(
                "level {level}: no executable stone ({n_candidates:?} candidates in {} searches; rejections {}; {})",
                n_candidates.len(),
                rejections.join(" / "),
                why.join("; ")
            ));
            break;
        };
        // execution model: release at the planned pose with noise, let the site settle
        let t0 = Instant::now();
        let Some(s) = sid[cand.stone] else { break };
        let mut tracking = Value::Null;
        let release = match &w.mpc_arm {
            None => perturb_pose(&cand.pose, NOISE_M, NOISE_DEG.to_radians(), 1e-3, &mut rng),
            Some(arm) => {
                // the stone moves rigidly with the TCP from the pick; it is released where
                // the plant's TCP is at the end of the hold, 1 mm higher (as the teleport)
                let Some(pick) = pose_of[cand.stone] else {
                    break;
                };
                let Some(plant) = &arm_plant else { break };
                // the stone sits in the hand where it truly was at the pick (the
                // detection error carries over), not where the robot thinks it is
                let truth_pick = site.stone_pose(s).unwrap_or(pick);
                let in_hand = pose_error(&truth_pick, &pick);
                let off_surface = surface_offset(&w.known[cand.stone].surface, &truth_pick, &pick);
                if off_surface > GRASP_MISS_M {
                    failure = Some(format!(
                        "level {level}: grasp missed: {}'s true surface lies up to {:.1} mm from its detected one ({:.1} mm / {:.1} deg pose error)",
                        w.inv[cand.stone].id,
                        off_surface * 1e3,
                        in_hand.0 * 1e3,
                        in_hand.1.to_degrees()
                    ));
                    break;
                }
                let com_in_tcp =
                    tcp_pick.inverse_transform_point(&Point3::from(truth_pick.translation.vector));
                let t1 = Instant::now();
                match arm.carry(
                    plant,
                    seed.wrapping_mul(31).wrapping_add(level as u64),
                    &q_pick,
                    &tcp_pick,
                    &tcp_place,
                    w.known[cand.stone].stone.mass.mass,
                    &com_in_tcp.coords,
                ) {
                    Ok(tr) => {
                        clock("arm_mpc", t1);
                        tracking = json!({
                            "release_error_m": tr.release_error.0,
                            "release_error_deg": tr.release_error.1.to_degrees(),
                            "max_error_m": tr.max_error_m, "rms_error_m": tr.rms_error_m,
                            "max_error_deg": tr.max_error_rad.to_degrees(),
                            "sim_s": tr.sim_s, "wall_s": tr.wall_s,
                            "controller_s": tr.controller_s, "updates": tr.updates,
                            "median_update_us": tr.median_update_us,
                            "plant": {
                                "stiffness_factor": plant.stiffness_factor,
                                "mass_factor": plant.mass_factor,
                                "friction_factor": plant.friction_factor,
                            },
                            // truth in hand vs detection, and a check that the grasp's two
                            // TCP poses map the detected pick onto the planned pose (≈ 0)
                            "in_hand_error_m": in_hand.0,
                            "in_hand_error_deg": in_hand.1.to_degrees(),
                            "in_hand_surface_offset_m": off_surface,
                            "grasp_frame_check_m":
                                pose_error(&(tcp_place * tcp_pick.inverse() * pick), &cand.pose).0,
                        });
                        let mut r = tr.t_world_tcp_reached * tcp_pick.inverse() * truth_pick;
                        r.translation.vector.z += 1e-3;
                        r
                    }
                    Err(e) => {
                        failure = Some(format!("level {level}: arm: {e}"));
                        break;
                    }
                }
            }
        };
        let before: Vec<Isometry3<f64>> = state
            .placed
            .iter()
            .filter_map(|p| sid[p.stone].and_then(|s| site.stone_pose(s).ok()))
            .collect();
        if let Err(e) = site.set_stone_pose(s, &release) {
            failure = Some(format!("level {level}: release: {e}"));
            break;
        }
        let settled = site.settle(&settle);
        clock("place_settle", t0);
        let truth_new = site.stone_pose(s).unwrap_or(release);
        let mut moved = pose_error(&truth_new, &release);
        for (p, b) in state.placed.iter().zip(&before) {
            if let Some(now) = sid[p.stone].and_then(|s| site.stone_pose(s).ok()) {
                let e = pose_error(&now, b);
                moved = (moved.0.max(e.0), moved.1.max(e.1));
            }
        }
        let stands = moved.0 <= 0.01 && moved.1 <= 5f64.to_radians();
        // re-detection of the tower (as-built poses from the camera, not the truth)
        let t0 = Instant::now();
        let scan = w.cam.scan(&site, rng.random());
        let all = objects_above_table(&scan, rng.random())
            .map(|o| o.0)
            .unwrap_or_default();
        let base = Point3::new(TOWER_XY.0, TOWER_XY.1, 0.0);
        tower_scene = all
            .iter()
            .filter(|p| (p.xy() - base.xy()).norm() < 0.09)
            .copied()
            .collect();
        let mut placed = state.placed.clone();
        placed.push(PlacedStone {
            stone: cand.stone,
            pose: cand.pose,
        });
        let mut redetected = 0;
        for p in &mut placed {
            let d = match w.redetect {
                Redetect::Global => detect(
                    &w.known[p.stone].features,
                    &tower_scene,
                    &w.cam.origin,
                    &dp,
                    &icp,
                )
                .ok()
                .flatten()
                .map(|d| d.transform),
                Redetect::Track => track(&w.known[p.stone].surface, &tower_scene, &p.pose),
            };
            if let Some(d) = d {
                p.pose = d;
                redetected += 1;
            }
        }
        let est = placed[level].pose;
        // the as-built state for the next search: how far the planner's own physics moves
        // the detected stones (0 for a state it can rest), and what the search is given
        let detected: Vec<Isometry3<f64>> = placed.iter().map(|p| p.pose).collect();
        let sim = simulate_tower(&w.inv, 0.0, &placed, STATE_SETTLE_S, &cfg);
        let drift = max_drift(&placed, &sim);
        let mut state_kept = 0;
        let mut state_fallback_used = None;
        match w.state {
            StateModel::Detected => {}
            StateModel::Settled => {
                let alt = (w.state_fallback
                    && (drift.0 > STATE_TOL_M || drift.1 > STATE_TOL_DEG.to_radians()))
                .then(|| fallback_state(&w.inv, &state.placed, &placed, &cand.pose, &cfg))
                .flatten();
                if let Some((alt, name)) = alt {
                    state_kept = alt.len();
                    placed = alt;
                    state_fallback_used = Some(name);
                } else {
                    for (p, s) in placed.iter_mut().zip(&sim) {
                        let e = pose_error(&p.pose, s);
                        if e.0 <= STATE_TOL_M && e.1 <= STATE_TOL_DEG.to_radians() {
                            p.pose = *s;
                            state_kept += 1;
                        }
                    }
                }
            }
            StateModel::Truth => {
                for p in &mut placed {
                    if let Some(t) = sid[p.stone].and_then(|s| site.stone_pose(s).ok()) {
                        p.pose = t;
                    }
                }
            }
        }
        // truth, judging only: the error of every placed stone's detection
        let state_err = placed
            .iter()
            .zip(&detected)
            .filter_map(|(p, d)| {
                sid[p.stone]
                    .and_then(|s| site.stone_pose(s).ok())
                    .map(|t| (pose_error(d, &t), pose_error(&p.pose, &t)))
            })
            .fold([0.0f64; 4], |a, (d, g)| {
                [a[0].max(d.0), a[1].max(d.1), a[2].max(g.0), a[3].max(g.1)]
            });
        clock("redetection", t0);
        let dev = pose_error(&est, &cand.pose);
        let det_err = pose_error(&est, &truth_new);
        levels.push(json!({
            "level": level, "stone": w.inv[cand.stone].id, "cost": cand.terms.cost,
            "planned_pose": iso_json(&cand.pose), "refined_pose": iso_json(&est),
            "placement_deviation_m": dev.0, "redetection_error_m": det_err.0,
            "redetection_error_deg": det_err.1.to_degrees(), "redetected": redetected,
            "grasp_rank": grasp_rank, "search_attempt": search_attempt,
            "support_fallback": search_attempt > w.search_retries
                && search_attempt <= w.search_retries + usize::from(w.support_fallback),
            "more_retry": search_attempt > w.search_retries + usize::from(w.support_fallback),
            "look_ahead": ahead_log, "look_ahead_passed": ahead_passed,
            "second_model": check_log, "fallback": used_fallback, "tracking": tracking,
            "settle_displacement_m": moved.0,
            "settle_rotation_deg": moved.1.to_degrees(), "stands": stands,
            "site_settled": settled.settled,
            "state_drift_m": drift.0, "state_drift_deg": drift.1.to_degrees(),
            "state_settled_kept": state_kept,
            "state_fallback": state_fallback_used,
            "state_detection_error_max_m": state_err[0],
            "state_detection_error_max_deg": state_err[1].to_degrees(),
            "state_error_max_m": state_err[2], "state_error_max_deg": state_err[3].to_degrees(),
        }));
        eprintln!(
            "  run {run}: level {level} {} placed, stands {stands} (moved {:.1} mm), re-detected {redetected}/{} (max error {:.1} mm / {:.1} deg; planner-physics drift {:.1} mm), elapsed {:.0} s",
            w.inv[cand.stone].id,
            moved.0 * 1e3,
            placed.len(),
            state_err[0] * 1e3,
            state_err[1].to_degrees(),
            drift.0 * 1e3,
            t_run.elapsed().as_secs_f64()
        );
        avail.retain(|&i| i != cand.stone);
        planned_support = Some(cand.support.clone());
        state.placed = placed;
        rec["levels"] = json!(levels);
        log(&rec);
        if !stands {
            failure = Some(format!(
                "level {level}: the tower did not stand (moved {:.1} mm / {:.1} deg)",
                moved.0 * 1e3,
                moved.1.to_degrees()
            ));
            break;
        }
    }
    // final check (truth): 5 s more, no tower stone moves > 5 mm / 2°
    let mut all_four = failure.is_none() && state.placed.len() == TOWER;
    if all_four {
        let before: Vec<_> = state
            .placed
            .iter()
            .filter_map(|p| sid[p.stone].and_then(|s| site.stone_pose(s).ok()))
            .collect();
        for _ in 0..(5.0 / site.params().dt) as usize {
            site.step();
        }
        let worst = state
            .placed
            .iter()
            .zip(&before)
            .filter_map(|(p, b)| {
                sid[p.stone]
                    .and_then(|s| site.stone_pose(s).ok())
                    .map(|n| pose_error(&n, b))
            })
            .fold((0.0f64, 0.0f64), |a, e| (a.0.max(e.0), a.1.max(e.1)));
        rec["final_settle_displacement_m"] = json!(worst.0);
        if worst.0 > 5e-3 || worst.1 > 2f64.to_radians() {
            all_four = false;
            failure = Some(format!(
                "final 5 s settle: moved {:.1} mm / {:.1} deg",
                worst.0 * 1e3,
                worst.1.to_degrees()
            ));
        }
    }
    if state.placed.len() < TOWER && failure.is_none() {
        failure = Some(format!(
            "only {} stones detected and usable",
            state.placed.len()
        ));
    }
    rec["stones_placed"] = json!(levels.iter().filter(|l| l["stands"] == true).count());
    rec["all_four"] = json!(all_four);
    rec["failure"] = json!(failure);
    rec["levels"] = json!(levels);
    rec["grasp_candidates"] = json!(candidates);
    rec["stage_seconds"] = Value::Object(stage);
    rec["wall_clock_s"] = json!(t_run.elapsed().as_secs_f64());
    rec
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    mission_sim::report::median(&v)
}

fn summary(args: &Args, per_run: &[Value], t: &Instant, complete: bool) -> Value {
    let levels: Vec<&Value> = per_run
        .iter()
        .flat_map(|r| r["levels"].as_array().into_iter().flatten())
        .collect();
    let f = |k: &str| {
        levels
            .iter()
            .filter_map(|l| l[k].as_f64())
            .collect::<Vec<_>>()
    };
    let placed: usize = per_run
        .iter()
        .filter_map(|r| r["stones_placed"].as_u64())
        .sum::<u64>() as usize;
    let four = per_run.iter().filter(|r| r["all_four"] == true).count();
    let mut stages = serde_json::Map::new();
    for r in per_run {
        if let Some(o) = r["stage_seconds"].as_object() {
            for (k, v) in o {
                let e = stages.entry(k.clone()).or_insert(json!([]));
                if let (Some(a), Some(b)) = (e.as_array_mut(), v.as_array()) {
                    a.extend(b.iter().cloned());
                }
            }
        }
    }
    let stage_med: serde_json::Map<String, Value> = stages
        .into_iter()
        .map(|(k, v)| {
            (
                k,
                json!(median(
                    v.as_array()
                        .map(|a| a.iter().filter_map(Value::as_f64).collect())
                        .unwrap_or_default()
                )),
            )
        })
        .collect();
    let dev = f("placement_deviation_m");
    let look_when = match args.look_when {
        LookWhen::Always => "always".to_string(),
        LookWhen::Ambiguous(t) => format!("above-{}", t * 1e3),
    };
    let retry_support = if args.retry_support_planned {
        "planned"
    } else {
        "measured"
    };
    let mut v = json!({
        "mission": "tower",
        "seed": args.seed,
        "complete": complete,
        "set": args.set,
        "pool": if args.fits_gripper { "fits-gripper" } else { "all" },
        "collider": format!("{:?}", args.collider),
        "state": format!("{:?}", args.state),
        "redetect": format!("{:?}", args.redetect),
        "grasp_samples": args.grasp_samples,
        "look_ahead": args.look_ahead,
        "check": format!("{:?}", args.check),
        "execution": format!("{:?}", args.execution),
        "plant": if args.plant_errors { "errors" } else { "ideal" },
        "mpc_hz": args.mpc_hz,
        "exclusive_detections": args.exclusive_detections,
        "assignment": if args.joint_assignment { "joint" } else { "independent" },
        "turn_check": args.turn_check,
        "second_look": [args.second_look && args.joint_assignment, args.look_flips, args.look_yaws, args.look_keep_starts],
        "views": [if args.joint_assignment && args.assign_both_views { "both" } else { "first" }, look_when, args.detect_only],
        "search_retries": args.search_retries,
        "support_fallback": args.support_fallback,
        "first_run": args.first_run,
        "runs": per_run.len(),
        "runs_requested": args.runs,
        "stones_total": per_run.len() * ON_TABLE,
        "stones_placed": placed,
        "grasp_attempts": levels.len(),
        "grasp_successes": levels.len(),
        "slips": 0,
        "reorientations": 0,
        "attempts_per_placement": if placed > 0 { levels.len() as f64 / placed as f64 } else { 0.0 },
        "placement_deviation_mean_m": if dev.is_empty() { Value::Null } else { json!(mission_sim::report::mean(&dev)) },
        "redetection_error_mean_m": mission_sim::report::mean(&f("redetection_error_m")),
        "stable": four == per_run.len(),
        "max_settle_displacement_m": f("settle_displacement_m").into_iter().fold(0.0, f64::max),
        "stage_seconds": stage_med,
        "wall_clock_s": t.elapsed().as_secs_f64(),
        "all_four_fraction": four as f64 / per_run.len().max(1) as f64,
        "notes": [
            match args.execution {
                Execution::Teleport => "execution model (--execution teleport): no arm in the physics; a chosen stone is released at the planned pose with 2 mm / 1 deg noise, 1 mm high",
                Execution::Mpc => "execution model (--execution mpc): the arm carries the stone on sea-mpc's SEA plant under MPC-v_m (pick, lift, above the place, place; 1.5 s per segment, 0.5 s hold); with --plant errors the plant's stiffness / link masses / friction differ from the controller's model and its sensors are noisy (see per-level tracking.plant); the stone, at its true pose in the hand at the pick, is released where the plant's TCP is, 1 mm high; the arm is not in the site's physics",
            },
            "arm: sea-mpc IK checks the pick and place TCP poses of the grasp (joint limits)",
            "grasps are planned by grasp2jaw (small_arm preset) but not simulated: no slips possible, grasp_successes = attempts",
            "stands / all_four / stable / settle displacement / detection errors are judged with the simulator's truth",
        ],
        "per_run": per_run,
    });
    v["more_retries"] = json!(args.more_retries);
    v["check_copies"] = json!(args.check_copies);
    v["min_view2"] = json!(args.min_view2);
    v["retry_support"] = json!(retry_support);
    v["state_fallback"] = json!(args.state_fallback);
    v
}

fn write_report(dir: &Path, v: &Value) -> Result<(), String> {
    let tmp = dir.join("report.json.tmp");
    let text = serde_json::to_string_pretty(v).map_err(|e| e.to_string())?;
    std::fs::write(&tmp, text).map_err(|e| format!("cannot write {}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, dir.join("report.json"))
        .map_err(|e| format!("cannot write report.json: {e}"))
}

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let args = match parse_args(&argv) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("tower_mission: {e}");
            return ExitCode::from(2);
        }
    };
    if let Err(e) = std::fs::create_dir_all(&args.out)
        .map_err(|e| e.to_string())
        .and_then(|_| write_report(&args.out, &json!({"mission": "tower", "complete": false})))
    {
        eprintln!(
            "tower_mission: output folder {} is not writable: {e}",
            args.out.display()
        );
        return ExitCode::from(2);
    }
    if args.reach_map {
        return match Arm::new(args.mount) {
            Ok(arm) => {
                print!("{}", reach_map(&arm));
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("tower_mission: {e}");
                ExitCode::from(2)
            }
        };
    }
    let t = Instant::now();
    let world = match load_models(&args.set).and_then(|(known, inv)| {
        let max_aperture = Gripper::small_arm().max_aperture();
        let pool: Vec<usize> = (0..known.len())
            .filter(|&k| !args.fits_gripper || known[k].extents[1] <= FIT_FRACTION * max_aperture)
            .collect();
        if pool.len() < ON_TABLE {
            return Err(format!(
                "only {} stones of {} fit the gripper (middle extent <= {:.1} cm), need {ON_TABLE}; try --pool all",
                pool.len(),
                args.set,
                100.0 * FIT_FRACTION * max_aperture
            ));
        }
        eprintln!(
            "tower_mission: set {}, pool of {} stones ({}), collider {:?}, state {:?}, redetect {:?}",
            args.set,
            pool.len(),
            pool.iter().map(|&k| known[k].id.as_str()).collect::<Vec<_>>().join(" "),
            args.collider,
            args.state,
            args.redetect
        );
        let mpc_arm = match args.execution {
            Execution::Teleport => None,
            Execution::Mpc => {
                let arm = Arm::new(args.mount)?;
                let mut errors = if args.plant_errors {
                    arm_mpc::PlantErrors::default()
                } else {
                    arm_mpc::PlantErrors::ideal()
                };
                errors.control_period_s = 1.0 / f64::from(args.mpc_hz);
                Some(arm_mpc::MpcArm::new(
                    arm.model,
                    &fixtures_dir().join("../urdf/sea_arm.sea.toml"),
                    arm.t_world_base,
                    arm.t_flange_tcp,
                    errors,
                )?)
            }
        };
        let check_shapes = match args.check {
            CheckModel::Off => None,
            CheckModel::Vhacd => Some(
                known
                    .iter()
                    .enumerate()
                    .map(|(i, k)| {
                        // only the pool's stones are ever placed; the others keep a hull
                        let d = if pool.contains(&i) {
                            CHECK_DECOMPOSITION
                        } else {
                            Decomposition::ConvexHull
                        };
                        mission_sim::site::stone_shape(&k.stone.mesh, d)
                            .map(|s| s.0)
                            .map_err(|e| format!("{}: second model: {e}", k.id))
                    })
                    .collect::<Result<Vec<_>, String>>()?,
            ),
            CheckModel::Planar => Some(inv.iter().map(|t| t.collision_shape().clone()).collect()),
        };
        Ok(World {
            known,
            inv,
            arm: Arm::new(args.mount)?,
            cam: Camera {
                origin: Point3::new(CAMERA[0], CAMERA[1], CAMERA[2]),
                target: Point3::new(CAMERA_TARGET[0], CAMERA_TARGET[1], CAMERA_TARGET[2]),
            },
            pool,
            collider: args.collider,
            state: args.state,
            redetect: args.redetect,
            grasp_samples: args.grasp_samples,
            dump: args.dump.clone(),
            jaw_swap: args.jaw_swap,
            search_retries: args.search_retries,
            look_ahead: args.look_ahead,
            check_shapes,
            check_planar: args.check == CheckModel::Planar,
            check_copies: args.check_copies,
            min_view2: args.min_view2,
            mpc_arm,
            support_fallback: args.support_fallback,
            retry_support_planned: args.retry_support_planned,
            state_fallback: args.state_fallback,
            exclusive_detections: args.exclusive_detections,
            joint_assignment: args.joint_assignment,
            turn_check: args.turn_check,
            cam2: ((args.second_look || args.assign_both_views) && args.joint_assignment).then(|| Camera {
                origin: Point3::new(CAMERA2[0], CAMERA2[1], CAMERA2[2]),
                target: Point3::new(CAMERA2_TARGET[0], CAMERA2_TARGET[1], CAMERA2_TARGET[2]),
            }),
            look_flips: args.look_flips,
            look_yaws: args.look_yaws,
            look_keep_starts: args.look_keep_starts,
            second_look: args.second_look,
            assign_both_views: args.assign_both_views,
            look_when: args.look_when,
            detect_only: args.detect_only,
            more_retries: args.more_retries,
        })
    }) {
        Ok(w) => w,
        Err(e) => {
            eprintln!("tower_mission: {e}");
            return ExitCode::from(2);
        }
    };
    eprintln!(
        "tower_mission: {} runs, seed {}, models ready in {:.1} s",
        args.runs,
        args.seed,
        t.elapsed().as_secs_f64()
    );
    let mut per_run: Vec<Value> = Vec::new();
    for run in args.first_run..args.first_run + args.runs {
        let seed = args.seed.wrapping_mul(1000).wrapping_add(run as u64);
        let rec = run_mission(&world, run, seed, |partial| {
            let mut v = per_run.clone();
            v.push(partial.clone());
            if let Err(e) = write_report(&args.out, &summary(&args, &v, &t, false)) {
                eprintln!("tower_mission: {e}");
            }
        });
        eprintln!(
            "run {} of {}: all four {} ({} placed) {} — {:.0} s elapsed",
            run + 1 - args.first_run,
            args.runs,
            rec["all_four"],
            rec["stones_placed"],
            rec["failure"].as_str().unwrap_or(""),
            t.elapsed().as_secs_f64()
        );
        per_run.push(rec);
        if let Err(e) = write_report(
            &args.out,
            &summary(&args, &per_run, &t, run + 1 == args.first_run + args.runs),
        ) {
            eprintln!("tower_mission: {e}");
            return ExitCode::from(1);
        }
    }
    let s = summary(&args, &per_run, &t, true);
    eprintln!(
        "tower_mission: all_four_fraction {} over {} runs, {:.0} s; report in {}",
        s["all_four_fraction"],
        args.runs,
        t.elapsed().as_secs_f64(),
        args.out.display()
    );
    ExitCode::SUCCESS
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points on the surface of a 8 × 6 × 4 cm box centred at the origin, on a 2 mm grid.
    fn box_surface() -> Vec<Point3<f64>> {
        let h = [0.04, 0.03, 0.02];
        let mut pts = Vec::new();
        for axis in 0..3 {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let (nu, nv) = ((h[u] / 0.001) as i32, (h[v] / 0.001) as i32);
            for side in [-1.0, 1.0] {
                for i in (-nu..=nu).step_by(2) {
                    for j in (-nv..=nv).step_by(2) {
                        let mut p = [0.0; 3];
                        p[axis] = side * h[axis];
                        p[u] = f64::from(i) * 0.001;
                        p[v] = f64::from(j) * 0.001;
                        pts.push(Point3::new(p[0], p[1], p[2]));
                    }
                }
            }
        }
        pts
    }

    /// The box at `truth` as a camera above it sees it: its top and the two faces turned
    /// to −x and −y only.
    fn visible_scan(surface: &[Point3<f64>], truth: &Isometry3<f64>) -> Vec<Point3<f64>> {
        surface
            .iter()
            .filter(|p| p.z > 0.0199 || p.x < -0.0399 || p.y < -0.0299)
            .map(|p| truth * p)
            .collect()
    }

    #[test]
    fn tracking_recovers_a_small_pose_error_from_a_partial_scan() {
        let surface = box_surface();
        let truth = Isometry3::from_parts(
            Translation3::new(0.0, -0.1, 0.02),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3),
        );
        let scan = visible_scan(&surface, &truth);
        let prior = Isometry3::from_parts(
            Translation3::new(0.004, -0.103, 0.021),
            UnitQuaternion::from_euler_angles(0.03, -0.02, 0.34),
        );
        let (e0, r0) = pose_error(&prior, &truth);
        assert!(e0 > 4e-3 && r0 > 2f64.to_radians());
        let t = track(&surface, &scan, &prior).expect("tracked");
        let (e, r) = pose_error(&t, &truth);
        assert!(e < 5e-4 && r < 0.5f64.to_radians(), "{e} m, {r} rad");
    }

    #[test]
    fn two_detections_at_one_stone_keep_the_better_one() {
        let at = |x: f64| Isometry3::translation(x, 0.0, 0.0);
        let scored = vec![
            (0, Some((at(0.0), 0.9, 1e-3))),
            (1, Some((at(0.02), 0.7, 1e-3))),
            (2, Some((at(0.3), 0.5, 1e-3))),
            (3, None),
        ];
        let (det, dropped) = exclusive(&scored);
        assert_eq!(dropped, vec![1]);
        assert!(det[0].1.is_some() && det[1].1.is_none() && det[2].1.is_some());
        assert!(det[3].1.is_none());
    }

    #[test]
    fn surface_offset_sees_a_shift_and_ignores_a_symmetric_turn() {
        // a 4 × 2 × 1 cm box's surface samples: turned by π about z it covers itself
        let mut surface = Vec::new();
        for i in 0..=20 {
            for j in 0..=10 {
                for k in 0..=5 {
                    let (x, y, z) = (
                        i as f64 * 2e-3 - 0.02,
                        j as f64 * 2e-3 - 0.01,
                        k as f64 * 2e-3 - 0.005,
                    );
                    if i == 0 || i == 20 || j == 0 || j == 10 || k == 0 || k == 5 {
                        surface.push(Point3::new(x, y, z));
                    }
                }
            }
        }
        let at = Isometry3::translation(0.1, -0.2, 0.03);
        let turned = at * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
        assert!(surface_offset(&surface, &turned, &at) < 1e-9);
        let shifted = Isometry3::translation(0.0, 0.015, 0.0) * at;
        let d = surface_offset(&surface, &shifted, &at);
        assert!((d - 0.015).abs() < 2e-3, "{d}");
        let tilted = at * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.5);
        assert!(surface_offset(&surface, &tilted, &at) > 3e-3);
    }

    #[test]
    fn fallback_state_takes_the_previous_poses_or_the_planned_one() {
        let inv: Vec<TowerStone> = [
            Vector3::new(0.12, 0.10, 0.05),
            Vector3::new(0.10, 0.08, 0.06),
        ]
        .iter()
        .enumerate()
        .map(|(i, e)| TowerStone::new(format!("box{i}"), &StoneMesh::cuboid(*e), 2700.0).unwrap())
        .collect();
        let cfg = TowerConfig::default();
        let at = |i: usize, z: f64| PlacedStone {
            stone: i,
            pose: Isometry3::translation(0.0, 0.0, z),
        };
        let (low, top) = (at(0, 0.025), at(1, 0.08));
        let prev = vec![low.clone()];
        // the stack at rest: the planner's physics keeps it within the state tolerance
        let rest = vec![low.clone(), top.clone()];
        let d = max_drift(
            &rest,
            &simulate_tower(&inv, 0.0, &rest, STATE_SETTLE_S, &cfg),
        );
        assert!(
            d.0 <= STATE_TOL_M && d.1 <= STATE_TOL_DEG.to_radians(),
            "{d:?}"
        );
        // the lower stone re-measured 8° turned: that state drifts, the previous one rests
        let mut tilted = low.clone();
        tilted.pose.rotation = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.14);
        let measured = vec![tilted, top.clone()];
        let d = max_drift(
            &measured,
            &simulate_tower(&inv, 0.0, &measured, STATE_SETTLE_S, &cfg),
        );
        assert!(
            d.0 > STATE_TOL_M || d.1 > STATE_TOL_DEG.to_radians(),
            "{d:?}"
        );
        let (alt, name) = fallback_state(&inv, &prev, &measured, &top.pose, &cfg).expect("a state");
        assert_eq!(name, "previous+measured");
        assert!(pose_error(&alt[0].pose, &low.pose).0 < STATE_TOL_M);
        // the new stone re-measured 15 mm high: it falls, its planned pose rests
        let high = vec![low.clone(), at(1, 0.095)];
        let (alt, name) = fallback_state(&inv, &prev, &high, &top.pose, &cfg).expect("a state");
        assert_eq!(name, "previous+planned");
        assert!(pose_error(&alt[1].pose, &top.pose).0 < STATE_TOL_M);
        // planned high too: no state rests, None
        let planned_high = Isometry3::translation(0.0, 0.0, 0.095);
        assert!(fallback_state(&inv, &prev, &high, &planned_high, &cfg).is_none());
    }

    #[test]
    fn tracking_refuses_an_empty_neighbourhood() {
        let surface = box_surface();
        let truth = Isometry3::translation(0.0, 0.0, 0.02);
        let scan = visible_scan(&surface, &truth);
        // a prior 10 cm away: no scan point within the crop, so no estimate
        let prior = Isometry3::translation(0.1, 0.0, 0.02);
        assert!(track(&surface, &scan, &prior).is_none());
    }
}
