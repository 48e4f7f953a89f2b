//! The double-faced dry-stone wall mission with HEAP in a simulated site (chapter 7).
//!
//! [`run`] executes the whole loop of DESIGN.md ("Data flow of the wall mission"):
//! swing mapping with the cabin LiDARs, registration of a drone cloud, segmentation into
//! stones, per stone an initial grasp on its segment, pick, in-gripper spin scan,
//! reconstruction and set-down with ICP re-localisation; then stone by stone the wall
//! planner, grasp planning at pick and place, pick with slip detection and regrasp, in-hand
//! ICP refinement, transfer along IK-checked Hermite paths, release, settling in rapier,
//! rescan and ICP refinement of the placed pose. `report.json` is rewritten after every
//! stone.
//!
//! The robot's side of the loop ([`Robot`]) only ever sees sensor data and what it built
//! from them; the simulator's truth ([`mission_sim::site::Site`]) is read for physics,
//! sensing and, at the end, for scoring the report.

use std::path::{Path, PathBuf};
use std::time::Instant;

use drystone_planner::mesh::StoneMesh;
use drystone_planner::wall::{
    AsBuilt, ElevationMap, PlacedWallStone, SurfaceMesh, WallConfig, WallPlanStatus, WallPorts,
    WallStone, WallTarget, plan_next_stone,
};
use grasp2jaw::{ObjectModel, Plane};
use mission_sim::adapters::IcpAlign;
use mission_sim::mesh::Mesh;
use mission_sim::progress::{Progress, summary_table};
use mission_sim::report::{ElevationGrid, Report, StageTimer, StoneRecord, elevation_svg};
use mission_sim::sensors::{ExternalCloudParams, crop_sphere, external_cloud};
use mission_sim::site::{
    Decomposition, HitTarget, Site, SiteParams, StillParams, StoneId, TerrainParams,
};
use mission_sim::stones::{StoneParams, generate};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use mission_sim::field::{
    Ctx, PickEnd, convex_hull_mesh, ground_z_at, pose7, sample_surface, set_down, setup_heap,
};
pub use mission_sim::field::{DENSITY, Robot, World};

pub mod flip;
pub mod replay;

/// Everything that can stop a mission before it starts (bad input) or break it.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MissionError {
    /// Bad command-line / configuration input.
    #[error("invalid input: {0}")]
    Input(String),
    /// The output folder cannot be written.
    #[error("cannot write the output folder {path}: {reason}")]
    Output {
        /// The folder.
        path: String,
        /// Why.
        reason: String,
    },
    /// A library call failed in a way the mission cannot route around.
    #[error("{stage}: {reason}")]
    Stage {
        /// Where.
        stage: &'static str,
        /// What.
        reason: String,
    },
}

impl From<mission_sim::SimError> for MissionError {
    fn from(e: mission_sim::SimError) -> Self {
        match e {
            mission_sim::SimError::Stage { stage, reason } => MissionError::Stage { stage, reason },
            other => MissionError::Stage {
                stage: "simulation",
                reason: other.to_string(),
            },
        }
    }
}

fn stage_err(stage: &'static str) -> impl Fn(String) -> MissionError {
    move |reason| MissionError::Stage { stage, reason }
}

/// Mission configuration (one flat struct; `Default` = the §7.3 wall with 40 stones).
#[derive(Debug, Clone, PartialEq)]
pub struct WallMissionConfig {
    /// Number of stones in the stock field.
    pub stones: usize,
    /// Seed of every random choice (site, stones, sensors, slips).
    pub seed: u64,
    /// Output folder.
    pub out: PathBuf,
    /// Optional target: a closed PLY mesh of the wall volume (site frame).
    pub target: Option<PathBuf>,
    /// Stone mass range, kg.
    pub mass_range: [f64; 2],
    /// Default target: length, height, base width, top width (m).
    pub wall: [f64; 4],
    /// Grasp samples per plan (2000 in the dissertation).
    pub grasp_samples: usize,
    /// Reconstruction grid cell, m.
    pub recon_cell: f64,
    /// Physics colliders of the stones (default V-HACD, `--decomposition hull|vhacd`).
    pub decomposition: Decomposition,
    /// Wall planner candidates settled in physics per batch (drystone-planner's
    /// `max_physics_candidates`). 12 = the planner's default since session 9: with 4
    /// (sessions 5–8) a replayed failing request of the full run left one feasible
    /// candidate for the whole-wall check and failed, with 12 it planned
    /// (`examples/plan_replay.rs`, mission-sim README, Status).
    pub planner_physics_candidates: usize,
    /// Wall planner cost per radian of rotation from the stone's current orientation
    /// (drystone-planner's `w_rotation`; 0 = off, the dissertation's cost).
    pub planner_rotation_weight: f64,
    /// Grasp attempts per stone and stage before giving up.
    pub max_grasp_attempts: usize,
    /// Yaw step of the mapping swing, rad.
    pub swing_step: f64,
    /// Cell of the terrain elevation map the wall planner gets (median LiDAR height per
    /// cell), m. The planner settles its candidates on this map as a triangle mesh, so a
    /// fine cell makes every candidate simulation slow (session 6: 0.05 m → 0.7 s per
    /// candidate).
    pub terrain_cell: f64,
    /// Reorient a stone in the flipping zone when none of its placement grasps works at the
    /// pick (`AllCollideAtPick`), at most once per stone.
    pub reorient: bool,
    /// Rules of the pick loop on the planner's grasps (mission-sim's `PickRules`; README).
    pub pick_rules: mission_sim::field::PickRules,
    /// Park the arm by a joint-space move and plan once more from there when a transfer
    /// from the current pose fails (mission-sim's `ParkRecovery`; the park configuration is
    /// the one the mission starts in).
    pub park_recovery: bool,
    /// The flip's pick for the zone is planned with the zone as its place (flip.rs
    /// `FlipParams::zone_place`; falls back to the plain pick). Default off.
    pub flip_zone_place: bool,
    /// Flipping-zone centre (x, y), site frame, m: between the cabin and the first ring of
    /// the stock field, away from the wall.
    pub flip_zone: [f64; 2],
    /// Keep the as-built state the planner gets physically consistent: refine a placed
    /// stone's pose by ICP on its own rescan points only (ground within 5 cm of the terrain
    /// map and points within 4 cm of a neighbour's model cut), then settle the believed
    /// wall in the planner's physics (`settle_wall`, 2 s) and keep the settled poses of
    /// stones that moved less than 0.15 m. Off = session 6's behaviour (all rescan points,
    /// measured poses as they came).
    pub consistent_as_built: bool,
    /// Refine a placed stone's pose by ICP from the planned pose and from 23 more
    /// orientations about the model's centroid (the box rotations of its principal axes,
    /// `mission_sim::field::relocalize_multistart`), keeping the best fit whose model does
    /// not sink more than 5 cm into the terrain map. A stone that tipped over on release
    /// is otherwise believed at a wrong orientation (session 11: 130°–155° on seed 4).
    /// Default off: on seeds 4 and 5 (12 stones) it mended one of four placed poses
    /// (155° → 91°) and broke another (5° → 174°), as the lowest RMSE of a partial view
    /// often belongs to a symmetric flip. Off = ICP from the planned pose only.
    pub place_icp_multistart: bool,
    /// (session 11) The planner's whole-wall check after each candidate: `true` (the
    /// planner's default, `WallConfig::final_check_absolute`) requires every stone to stay
    /// put in absolute terms; `false` counts only motion beyond what the believed wall does
    /// alone (the check before session 11).
    pub planner_final_check_absolute: bool,
    /// Close the spin scan's holes under the jaws and the palm with the scan's convex
    /// hull before reconstructing ([`gripper_hole_fill`], gap 1 cell, 0.2 m around the
    /// gripper boxes). Off = session 6 (open scans, convex-hull fallback).
    pub fill_gripper_holes: bool,
    /// Keep the spin-scan reconstruction inside the convex hull of the scan (with the hole
    /// fill, if on): [`ReconSettings::clip_to_scan_hull`]. Default on (session 13); off =
    /// the implicit surface as it comes, which bulged up to 15 cm past the scan's hull
    /// where the scan has gaps (dev seeds 4–6).
    pub recon_clip_to_scan_hull: bool,
    /// (session 14) Largest share of a planned pose's support that may rest on surface the
    /// spin scan never measured ([`unmeasured_support`]: reconstruction-hull samples within
    /// 2 cm of the terrain map or a placed stone, farther than 6 cm from every scan point,
    /// i.e. the hole fill under the jaws or the hull clip across an unseen bottom). A plan
    /// above it is set aside and the planner asked again without that stone (at most
    /// [`WallMissionConfig::support_replans`] times; then the first plan is taken). `None`
    /// = no check (sessions 1–13).
    pub max_unmeasured_support: Option<f64>,
    /// Planner calls spent per build step on plans that fail
    /// [`WallMissionConfig::max_unmeasured_support`].
    pub support_replans: usize,
    /// Count only unmeasured support within this distance (m) of the gripper's boxes (the
    /// hole fill under the jaws) in [`WallMissionConfig::max_unmeasured_support`]; `None` =
    /// everywhere (the unseen bottom too).
    pub unmeasured_support_near_gripper: Option<f64>,
    /// Lay the stock field out on the fixed rings of sessions 1–7 (slots 1.6 m apart on
    /// rings 1.1 m apart, whatever the stones' sizes; neighbours touch and segment as one).
    /// Off (default) = [`stock_layout`] with [`WallMissionConfig::stock_gap`].
    pub stock_rings: bool,
    /// Clear gap between the footprints of two stock stones, m (footprint = the stone's
    /// largest horizontal distance from its centre of mass as laid). If the field is too
    /// small for this gap, the mission lowers it in 0.1 m steps down to 0.15 m and says so
    /// in `report.json`'s notes.
    pub stock_gap: f64,
    /// Supply reorient's grasp-generator port when flipping (grasp2jaw re-planned at the
    /// settled intermediate pose, [`mission_sim::adapters::ReplanGraspGenerator`]); off =
    /// session 8 (the desired placement grasps only).
    pub flip_grasp_port: bool,
    /// Taubin smoothing iterations applied to a reconstruction before the wall planner
    /// gets it (0 = the raw marching-tetrahedra mesh, as in session 8). The grasp planner
    /// and the ICP samples keep the raw reconstruction.
    pub planner_mesh_smoothing: usize,
    /// (session 12) Set a stone down on its support: the place stroke is sampled every
    /// 5 mm and stops where the carried stone touches anything (terrain included) by more
    /// than 5 mm, then the stone is lowered straight down (at most 0.3 m) until it touches,
    /// and only then the jaws open. Off = the session-11 stroke (4 samples per metre,
    /// stopped one sample, up to 25 cm, before a stone-stone contact deeper than 1 cm,
    /// terrain not sensed; released 2 cm above the planned pose).
    pub place_until_touch: bool,
    /// (session 12) Refine a placed stone's pose by ICP from the planned pose and from
    /// the poses its reconstruction comes to rest in when released at the believed
    /// release pose (and tilted ±6° about the two horizontal axes) on the believed wall in
    /// the planner's physics (`settle_wall`, 1.5 s, placed stones within 2.5 m); of the
    /// fits whose model sinks less than 15 cm into the terrain map, those with a
    /// free-space violation (surface points in space the rescan's rays saw free,
    /// [`mission_sim::field::free_space_violation`]) within 0.05 of the smallest are kept
    /// and the lowest RMSE of them wins.
    /// Off = ICP from the planned pose only (session 11).
    pub place_icp_rest_starts: bool,
    /// (session 12) Let the wall planner settle the believed as-built wall once before its
    /// checks (`WallConfig::settle_as_built`) and plan on the settled poses. Default off.
    pub planner_settle_as_built: bool,
    /// Suppress terminal output.
    pub quiet: bool,
}

impl Default for WallMissionConfig {
    fn default() -> Self {
        WallMissionConfig {
            stones: 40,
            seed: 1,
            out: PathBuf::from("target/missions/wall-1"),
            target: None,
            mass_range: [230.0, 1550.0],
            wall: [5.0, 3.0, 1.6, 0.9],
            grasp_samples: 600,
            recon_cell: 0.04,
            // V-HACD (session 11): 12-stone runs on seeds 4 and 5 took 3:57 and 3:36
            // against 5:24 and 2:32 with one hull, settle medians 1.7 / 0.8 s against
            // 4.1 / 2.6 s (mission-sim README, session 11)
            decomposition: Decomposition::default(),
            planner_physics_candidates: 12,
            planner_rotation_weight: 0.5,
            max_grasp_attempts: 3,
            swing_step: 2f64.to_radians(),
            terrain_cell: 0.2,
            reorient: true,
            pick_rules: mission_sim::field::PickRules::default(),
            park_recovery: true,
            // off: worse on 12-stone dev seeds 4 and 5 (placed 2 and 4, against 3 and 5)
            flip_zone_place: false,
            // 4.5 m from the cabin axis at 259° (sessions 6–9: 3.8 m). heap-model's IK
            // reaches a flip's grasp and pre-grasp with the tool tilted 60° from the
            // vertical and pointing back at the cabin only from 4.5 m on (at 3.8 m: lift
            // only; `cargo run --release -p wall_mission --example flip_zone_reach`)
            flip_zone: [-0.846, -4.420],
            consistent_as_built: true,
            place_icp_multistart: false,
            planner_final_check_absolute: true,
            fill_gripper_holes: true,
            recon_clip_to_scan_hull: true,
            max_unmeasured_support: None,
            support_replans: 2,
            unmeasured_support_near_gripper: Some(0.2),
            stock_rings: false,
            stock_gap: 0.5,
            flip_grasp_port: true,
            planner_mesh_smoothing: 0,
            place_until_touch: true,
            place_icp_rest_starts: true,
            planner_settle_as_built: false,
            quiet: false,
        }
    }
}

impl WallMissionConfig {
    /// Checks the configuration.
    ///
    /// # Errors
    /// Zero stones, an empty/inverted mass range, non-positive sizes.
    pub fn validate(&self) -> Result<(), MissionError> {
        if self.stones == 0 {
            return Err(MissionError::Input("--stones must be at least 1".into()));
        }
        if self.stock_rings && self.stones > stock_slots().len() {
            return Err(MissionError::Input(format!(
                "--stones {} exceeds the stock field (at most {} within HEAP's reach)",
                self.stones,
                stock_slots().len()
            )));
        }
        if self.stones > 80 {
            return Err(MissionError::Input(format!(
                "--stones {} exceeds the stock field (at most 80 within HEAP's reach)",
                self.stones
            )));
        }
        if !(self.stock_gap.is_finite() && self.stock_gap >= 0.0) {
            return Err(MissionError::Input(format!(
                "stock gap {} m must be a finite number >= 0",
                self.stock_gap
            )));
        }
        let [a, b] = self.mass_range;
        if !(a.is_finite() && b.is_finite() && a > 0.0 && b >= a) {
            return Err(MissionError::Input(format!("bad mass range {a}..{b} kg")));
        }
        if self.wall.iter().any(|v| !(v.is_finite() && *v > 0.0)) || self.wall[3] > self.wall[2] {
            return Err(MissionError::Input(format!(
                "bad wall dimensions {:?}",
                self.wall
            )));
        }
        if self.grasp_samples == 0
            || self.max_grasp_attempts == 0
            || self.recon_cell.is_nan()
            || self.recon_cell <= 0.005
            || !(self.terrain_cell.is_finite() && self.terrain_cell >= 0.01)
        {
            return Err(MissionError::Input(
                "grasp samples, attempts, recon cell and terrain cell (>= 0.01 m) must be > 0"
                    .into(),
            ));
        }
        Ok(())
    }
}

/// Makes the output folder and proves it is writable.
///
/// # Errors
/// [`MissionError::Output`].
pub fn prepare_out(dir: &Path) -> Result<(), MissionError> {
    let err = |r: String| MissionError::Output {
        path: dir.display().to_string(),
        reason: r,
    };
    std::fs::create_dir_all(dir).map_err(|e| err(e.to_string()))?;
    let probe = dir.join(".write-test");
    std::fs::write(&probe, b"ok").map_err(|e| err(e.to_string()))?;
    std::fs::remove_file(&probe).map_err(|e| err(e.to_string()))?;
    Ok(())
}

/// Where the wall stands: its frame origin (one end, ground level, on the centre line).
pub fn default_wall_frame(length: f64) -> Isometry3<f64> {
    Isometry3::translation(-0.5 * length, 4.6, 0.0)
}

/// The closed mesh of a straight battered double-faced wall (8 vertices), site frame.
pub fn wall_prism(dims: [f64; 4], t_world_wall: &Isometry3<f64>) -> Mesh {
    let [l, h, b, t] = dims;
    let (b, t) = (b / 2.0, t / 2.0);
    let v = [
        (0.0, -b, 0.0),
        (l, -b, 0.0),
        (l, b, 0.0),
        (0.0, b, 0.0),
        (0.0, -t, h),
        (l, -t, h),
        (l, t, h),
        (0.0, t, h),
    ]
    .map(|(x, y, z)| t_world_wall * Point3::new(x, y, z));
    Mesh::hexahedron(v)
}

/// Turns a closed target mesh into the planner's goal surfaces: the wall axis is the main
/// horizontal direction of the mesh; triangles facing mostly across it are the two outer
/// faces, those facing up the top.
///
/// # Errors
/// An open or non-manifold mesh, or one without two opposed faces and a top.
pub fn target_from_mesh(mesh: &Mesh) -> Result<WallTarget, MissionError> {
    let topo = mesh.topology();
    if !topo.is_closed_oriented_manifold() {
        return Err(MissionError::Input(format!(
            "target mesh is not a closed, oriented surface: {} boundary, {} non-manifold, {} flipped edges",
            topo.boundary_edges, topo.non_manifold_edges, topo.flipped_edges
        )));
    }
    if mesh.signed_volume() <= 0.0 {
        return Err(MissionError::Input(
            "target mesh encloses no volume (inward or flat)".into(),
        ));
    }
    // main horizontal axis of the vertices
    let n = mesh.vertices.len() as f64;
    let c = mesh
        .vertices
        .iter()
        .fold(Vector3::zeros(), |a, p| a + p.coords)
        / n;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in &mesh.vertices {
        let d = p.coords - c;
        sxx += d.x * d.x;
        sxy += d.x * d.y;
        syy += d.y * d.y;
    }
    let ang = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let u = Vector3::new(ang.cos(), ang.sin(), 0.0);
    let v = Vector3::z().cross(&u);
    let mut front = Vec::new();
    let mut back = Vec::new();
    let mut top = Vec::new();
    for t in &mesh.triangles {
        let [a, b, cc] = t.map(|i| mesh.vertices[i as usize]);
        let nrm = (b - a).cross(&(cc - a));
        let Some(nrm) = nrm.try_normalize(1e-12) else {
            continue;
        };
        if nrm.z > 0.7 {
            top.push(*t);
        } else if nrm.z.abs() < 0.7 {
            let h = nrm.dot(&v);
            if h < -0.5 {
                front.push(*t);
            } else if h > 0.5 {
                back.push(*t);
            }
        }
    }
    if front.is_empty() || back.is_empty() || top.is_empty() {
        return Err(MissionError::Input(format!(
            "target mesh needs two opposed outer faces and a top (found {} / {} / {} triangles)",
            front.len(),
            back.len(),
            top.len()
        )));
    }
    let surf = |tris: Vec<[u32; 3]>| {
        SurfaceMesh::new(mesh.vertices.clone(), tris)
            .map_err(|e| MissionError::Input(format!("target surface: {e}")))
    };
    let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), ang);
    let t_world_wall = Isometry3::from_parts(Translation3::from(c), rot);
    WallTarget::from_goal_surfaces(
        &[surf(front)?, surf(back)?],
        &surf(top)?,
        0.05,
        t_world_wall,
    )
    .map_err(|e| MissionError::Input(format!("target: {e}")))
}

// ---------------------------------------------------------------------------------------
// the simulated world (truth) and the robot (knowledge)

/// An inventory stone as the robot knows it.
#[derive(Clone)]
pub struct InventoryStone {
    /// Inventory id.
    pub id: u64,
    /// Reconstructed closed mesh in the model frame (origin at its CoM).
    pub mesh: Mesh,
    /// Estimated pose of the model frame in the map.
    pub t_map_model: Isometry3<f64>,
    /// Estimated mass, kg.
    pub mass: f64,
    /// Surface samples in the model frame (for ICP).
    pub samples: Vec<Point3<f64>>,
    /// The planner's view of it.
    pub wall_stone: WallStone,
    /// The grasp planner's view of it.
    pub object: ObjectModel,
    /// Index in the report's stone list.
    pub record: usize,
    /// Scoring and tracing only, never read by the robot's side: the model frame in the
    /// simulated stone's own frame, taken from the simulator's truth when the stone joined
    /// the inventory (`None` until then).
    pub truth_stone_model: Option<Isometry3<f64>>,
    /// The spin scan in the model frame, thinned to 3 cm (what of the surface was measured;
    /// [`unmeasured_support`]); empty for stones without one.
    pub measured: Vec<Point3<f64>>,
    /// The gripper's boxes during the spin scan (axis-aligned bounds, model frame): where
    /// the hole fill is ([`unmeasured_support`]'s region).
    pub gripper_boxes_model: Vec<AxisBox>,
}

/// Ports of the wall planner: pcseg's FPFH-style descriptors are not exposed as a
/// rotation-invariant per-point call on arbitrary query points, so the planner's built-in
/// SPFH is kept; ICP refinement is icp-slam's through [`IcpAlign`].
pub struct PlannerPorts {
    icp: IcpAlign,
    /// ICP calls made through the port so far.
    align_calls: usize,
    /// Wall-clock seconds spent in them.
    align_seconds: f64,
}

impl PlannerPorts {
    /// The mission's planner ports around an ICP adapter.
    pub fn new(icp: IcpAlign) -> Self {
        PlannerPorts {
            icp,
            align_calls: 0,
            align_seconds: 0.0,
        }
    }
}

impl WallPorts for PlannerPorts {
    fn align(
        &mut self,
        source: &[Point3<f64>],
        target: &[Point3<f64>],
        initial: &Isometry3<f64>,
    ) -> drystone_planner::Result<drystone_planner::wall::AlignResult> {
        // source in the stone frame, target in the world: refine t_world_stone
        let t0 = Instant::now();
        // the target is the planner's ground map around the candidate (a 5 cm grid, ≈ 1300
        // nodes): a 10 cm grid carries the same surface for a 0.5–1 m stone at a quarter of
        // the normal-estimation and nearest-neighbour cost
        let thinned = pcseg::filters::voxel_grid(target, 0.1, 1).map(|r| r.0);
        let target = thinned.as_deref().unwrap_or(target);
        let r = self.icp.refine(source, target, initial);
        self.align_calls += 1;
        self.align_seconds += t0.elapsed().as_secs_f64();
        match r {
            Ok(r) => Ok(drystone_planner::wall::AlignResult {
                pose: r.transform,
                rms: r.rmse,
                converged: r.converged(),
            }),
            Err(_) => Ok(drystone_planner::wall::AlignResult {
                pose: *initial,
                rms: f64::NAN,
                converged: false,
            }),
        }
    }
    fn aligns(&self) -> bool {
        true
    }
}

/// Runs the wall mission; the report is also written to `cfg.out` after every stone.
///
/// # Errors
/// Bad input ([`MissionError::Input`], [`MissionError::Output`]) or a stage that cannot be
/// routed around (site construction, mapping).
pub fn run(cfg: &WallMissionConfig) -> Result<Report, MissionError> {
    let t_start = Instant::now();
    cfg.validate()?;
    prepare_out(&cfg.out)?;
    // ---- target (designer input)
    let target_mesh = match &cfg.target {
        Some(p) => Mesh::read_ply(p)
            .map_err(|e| MissionError::Input(format!("--target {}: {e}", p.display())))?,
        None => wall_prism(cfg.wall, &default_wall_frame(cfg.wall[0])),
    };
    let target = target_from_mesh(&target_mesh)?;
    target_mesh
        .write_ply(&cfg.out.join("target.ply"), "wall_mission target")
        .map_err(|e| MissionError::Output {
            path: cfg.out.display().to_string(),
            reason: e.to_string(),
        })?;
    let wall_centre = target.t_world_wall.translation.vector;

    let mut report = Report {
        mission: "wall".into(),
        seed: cfg.seed,
        stones_total: cfg.stones,
        mapping: "cabin swing scans (2 VLP-16 at heap-model mounts, self-filtered) fused with the known HEAP pose; drone cloud registered by pcseg segment registration (icp-slam ICP port), ICP from the survey prior if that is rejected".into(),
        planner: "drystone-planner wall::plan_next_stone (SPFH descriptors built in, icp-slam ICP port)".into(),
        ..Default::default()
    };
    let mut progress = Progress::new(cfg.stones, cfg.quiet);

    // ---- the simulated site (truth)
    let e_site = stage_err("site");
    let mut site = Site::new(SiteParams {
        terrain: TerrainParams {
            size_x: 22.0,
            size_y: 22.0,
            cell: 0.25,
            amplitude: 0.03,
            wavelength: 3.0,
            roughness: 0.005,
            seed: cfg.seed,
        },
        decomposition: cfg.decomposition,
        ..Default::default()
    })
    .map_err(|x| e_site(x.to_string()))?;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut stock_stones = Vec::with_capacity(cfg.stones);
    for k in 0..cfg.stones {
        let mass = rng.random_range(cfg.mass_range[0]..=cfg.mass_range[1]);
        let stone = generate(
            &StoneParams {
                mass_kg: mass,
                ..Default::default()
            },
            cfg.seed.wrapping_mul(7919).wrapping_add(k as u64),
        )
        .map_err(|x| e_site(x.to_string()))?;
        let yaw = rng.random_range(-3.1..3.1);
        stock_stones.push((stone, yaw));
    }
    let slots = if cfg.stock_rings {
        stock_slots()
    } else {
        let radii: Vec<f64> = stock_stones
            .iter()
            .map(|(s, _)| {
                s.mesh
                    .vertices
                    .iter()
                    .map(|v| v.coords.xy().norm())
                    .fold(0.0, f64::max)
            })
            .collect();
        let mut area = StockArea {
            radius: [3.7, 6.6],
            inner_edge: 2.95,
            keep_out_boxes: vec![[
                wall_centre.x - 0.5 * cfg.wall[0] - 1.0,
                wall_centre.y - 2.0,
                wall_centre.x + 0.5 * cfg.wall[0] + 1.0,
                wall_centre.y + 2.0,
            ]],
            keep_out_discs: vec![[cfg.flip_zone[0], cfg.flip_zone[1], 0.9]],
            step: 0.05,
        };
        let mut gap = cfg.stock_gap;
        loop {
            match stock_layout(&radii, gap, &area) {
                Ok(l) => {
                    report.notes.push(format!(
                        "stock field: {} stones laid out with footprints >= {gap:.2} m apart \
                         (footprint radii {:.2}..{:.2} m)",
                        l.len(),
                        radii.iter().copied().fold(f64::MAX, f64::min),
                        radii.iter().copied().fold(0.0, f64::max)
                    ));
                    break l;
                }
                Err(e) if gap - 0.1 >= 0.15 - 1e-9 => {
                    report.notes.push(format!("{e}; gap lowered by 0.1 m"));
                    gap -= 0.1;
                }
                // at the smallest gap, the field grows outwards (beyond 6.6 m the
                // stones are at the edge of HEAP's straight-down reach)
                Err(e) if area.radius[1] < 7.2 - 1e-9 => {
                    report
                        .notes
                        .push(format!("{e}; outer radius raised by 0.2 m"));
                    area.radius[1] += 0.2;
                }
                Err(e) => return Err(e),
            }
        }
    };
    for (k, ((stone, yaw), &(x, y))) in stock_stones.iter().zip(&slots).enumerate() {
        site.lay_stone(&format!("s{k:02}"), stone, x, y, *yaw)
            .map_err(|x| e_site(x.to_string()))?;
        report.stones.push(StoneRecord {
            name: format!("s{k:02}"),
            status: "skipped".into(),
            reason: Some("not seen by the mapping".into()),
            ..Default::default()
        });
    }
    site.settle_still(&StillParams {
        max_steps: 900,
        ..Default::default()
    });
    // park the arm: gripper up and in front of the cabin
    let (mut world, mut robot) = setup_heap(
        site,
        &Point3::new(4.5, 0.0, 3.0),
        cfg.grasp_samples,
        cfg.max_grasp_attempts,
        cfg.seed,
    )?;
    robot.pick_rules = cfg.pick_rules.clone();
    if cfg.park_recovery {
        robot.motion.recovery = Some(mission_sim::recover::ParkRecovery::to(robot.rig.q.clone()));
    }

    let mut inventory: Vec<InventoryStone> = Vec::new();
    let mut placed: Vec<InventoryStone> = Vec::new();

    // ---- map: swing scans fused with the known pose
    let mut timer = StageTimer::default();
    progress.show("map", 0, "swing scan");
    let (map, raw_len, n_yaws) =
        timer.time("mapping", || robot.swing_map(&mut world, cfg.swing_step))?;
    progress.note(&format!(
        "map: {} points ({} raw) from {} yaws",
        map.len(),
        raw_len,
        n_yaws
    ));
    robot.map = map;

    // ---- external (drone) cloud: register and merge
    progress.show("map", 0, "external cloud");
    let ext_p = ExternalCloudParams {
        spacing: 0.08,
        size: 20.0,
        ..Default::default()
    };
    let drone = external_cloud(&world.site, &ext_p, cfg.seed ^ 0xd0)
        .map_err(|x| stage_err("external")(x.to_string()))?;
    match timer.time("registration", || {
        robot.merge_external(&drone, &ext_p, cfg.seed)
    }) {
        Ok(note) => report.notes.push(note),
        Err(why) => report
            .notes
            .push(format!("external cloud not merged: {why}")),
    }

    // ---- segmentation of the stock field
    progress.show("map", 0, "segmentation");
    let stock: Vec<Point3<f64>> = robot
        .map
        .iter()
        .filter(|p| {
            let r = (p.x * p.x + p.y * p.y).sqrt();
            let in_wall = (p.x - wall_centre.x).abs() < 0.5 * cfg.wall[0] + 1.0
                && (p.y - wall_centre.y).abs() < 2.0;
            r > 2.8 && r < 10.0 && !in_wall
        })
        .copied()
        .collect();
    let seg = timer
        .time("segmentation", || {
            pcseg::segment::segment(
                &stock,
                &pcseg::segment::SegmentParams {
                    min_points: 60,
                    cluster_tolerance: 0.12,
                    seed: cfg.seed,
                    ..Default::default()
                },
            )
        })
        .map_err(|x| stage_err("segmentation")(x.to_string()))?;
    if !seg.ground.is_empty() {
        let gz = ground_z_at(&seg, &stock);
        if let Ok(pl) = Plane::new(Vector3::z(), Point3::new(0.0, 0.0, gz)) {
            robot.ground = pl;
        }
    }
    if mission_sim::field::trace_enabled() {
        // truth, trace only: which simulated stones each segment's points lie nearest to
        let centres: Vec<Point3<f64>> = (0..cfg.stones)
            .filter_map(|k| world.site.stone_pose(StoneId(k)).ok())
            .map(|t| Point3::from(t.translation.vector))
            .collect();
        let mut seen = vec![0usize; centres.len()];
        let mut merged = 0;
        for sg in &seg.segments {
            let mut hits = vec![0usize; centres.len()];
            for &i in &sg.indices {
                let p = stock[i];
                if let Some((k, _)) = centres
                    .iter()
                    .enumerate()
                    .map(|(k, c)| (k, (p - c).xy().norm()))
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                {
                    hits[k] += 1;
                }
            }
            let stones: Vec<usize> = (0..hits.len()).filter(|&k| hits[k] >= 20).collect();
            if stones.len() > 1 {
                merged += 1;
                eprintln!(
                    "[trace] segment of {} points spans stones {stones:?}",
                    sg.indices.len()
                );
            }
            for k in stones {
                seen[k] += 1;
            }
        }
        let unseen: Vec<usize> = (0..seen.len()).filter(|&k| seen[k] == 0).collect();
        eprintln!(
            "[trace] segmentation vs truth: {merged} segments span several stones; stones in no segment: {unseen:?}"
        );
    }
    progress.note(&format!(
        "segmentation: {} segments (stones in the field: {})",
        seg.segments.len(),
        cfg.stones
    ));
    report.notes.push(format!(
        "segments found: {} of {} stones",
        seg.segments.len(),
        cfg.stones
    ));

    // ---- inventory phase: grasp each segment, spin scan, reconstruct, set down
    let mut segments: Vec<Vec<Point3<f64>>> = seg
        .segments
        .iter()
        .map(|s| s.indices.iter().map(|&i| stock[i]).collect())
        .collect();
    // nearest to the machine first
    segments.sort_by(|a, b| {
        let ra = pcseg::centroid(a).coords.xy().norm();
        let rb = pcseg::centroid(b).coords.xy().norm();
        ra.total_cmp(&rb)
    });
    let mut unmatched_records: Vec<usize> = (0..cfg.stones).collect();
    for (k, segpts) in segments.iter().enumerate() {
        progress.show("inventory", k + 1, "initial grasp");
        let t0 = Instant::now();
        let mut rec = StoneRecord {
            status: "failed".into(),
            ..Default::default()
        };
        let mut stimer = StageTimer::default();
        let res = inventory_stone(
            &mut world,
            &mut robot,
            inventory.len(),
            &progress,
            segpts,
            cfg,
            &mut rec,
            &mut stimer,
        );
        // which true stone did we take? (report bookkeeping only: the record of the
        // simulated stone nearest to the segment centroid)
        let c = pcseg::centroid(segpts);
        let ri = nearest_record(&world.site, &unmatched_records, &c);
        if let Some(ri) = ri {
            unmatched_records.retain(|&x| x != ri);
            let name = report.stones[ri].name.clone();
            rec.name = name;
            rec.stage_seconds = stimer.seconds.clone();
            match res {
                Ok(Some(mut inv)) => {
                    rec.status = "inventory".into();
                    rec.reason = None;
                    rec.inventory_id = Some(inv.id);
                    inv.record = ri;
                    // truth for the trace and the report only (the model frame in the
                    // simulated stone's frame): from the carried stone's true pose in the
                    // gripper during the spin scan, else as far as the inventory ICP got
                    // it right
                    if inv.truth_stone_model.is_none() {
                        inv.truth_stone_model = find_stone(&world.site, &rec.name)
                            .and_then(|id| world.site.stone_pose(id).ok())
                            .map(|t| t.inverse() * inv.t_map_model);
                    }
                    inventory.push(inv);
                }
                Ok(None) => {}
                Err(e) => rec.reason = Some(e.to_string()),
            }
            report.stones[ri] = rec;
        }
        progress.note(&format!(
            "segment {}: {:.1} s",
            k + 1,
            t0.elapsed().as_secs_f64()
        ));
        report.wall_clock_s = t_start.elapsed().as_secs_f64();
        report.aggregate();
        let _ = report.write(&cfg.out);
    }
    // the build phase counts grasps from here on
    let inv_attempts: Vec<(usize, usize, usize)> = report
        .stones
        .iter()
        .map(|s| (s.grasp_attempts, s.grasp_successes, s.slips))
        .collect();
    for s in &mut report.stones {
        s.stage_seconds.retain(|_, _| true);
    }
    report.notes.push(format!(
        "inventory phase: {} of {} stones scanned and reconstructed; grasp attempts {} (successes {}, slips {})",
        inventory.len(),
        cfg.stones,
        inv_attempts.iter().map(|a| a.0).sum::<usize>(),
        inv_attempts.iter().map(|a| a.1).sum::<usize>(),
        inv_attempts.iter().map(|a| a.2).sum::<usize>()
    ));
    for s in &mut report.stones {
        s.grasp_attempts = 0;
        s.grasp_successes = 0;
        s.slips = 0;
    }

    // ---- build phase
    let (lo, hi) = target_extent(&target);
    let terrain = terrain_map(
        &robot.map,
        [lo.x - 1.0, lo.y - 1.0],
        [hi.x + 1.0, hi.y + 1.0],
        cfg.terrain_cell,
    )
    .map_err(|x| stage_err("terrain map")(x.to_string()))?;
    let wcfg = WallConfig {
        max_physics_candidates: cfg.planner_physics_candidates,
        // Prefer targets close to the stone's current orientation: the missions have no
        // reorientation step yet, and a target tilted 90–170° from the pick pose (what the
        // planner chose without this term) leaves no grasp that works at both pick and
        // place (every one collides with the ground at the pick: `AllCollideAtPick`).
        w_rotation: cfg.planner_rotation_weight,
        final_check_absolute: cfg.planner_final_check_absolute,
        settle_as_built: cfg.planner_settle_as_built,
        ..WallConfig::default()
    };
    let mut ports = PlannerPorts {
        icp: robot.icp.clone(),
        align_calls: 0,
        align_seconds: 0.0,
    };
    let flip_params = cfg.reorient.then_some(flip::FlipParams {
        zone: cfg.flip_zone,
        desired_grasps: 8,
        seed: cfg.seed,
        grasp_port: cfg.flip_grasp_port,
        generator_calls: 6,
        zone_place: cfg.flip_zone_place,
    });
    let mut k_build = 0;
    while !inventory.is_empty() {
        k_build += 1;
        progress.show("build", k_build, "planning");
        let as_built = as_built_of(&terrain, &placed);
        let stones: Vec<WallStone> = inventory
            .iter()
            .map(|s| {
                let mut w = s.wall_stone.clone();
                // the model frame's orientation as the robot believes it now
                w.current_orientation = Some(s.t_map_model.rotation);
                w
            })
            .collect();
        let t_plan = Instant::now();
        let plan = plan_next_stone(&target, &as_built, &stones, &wcfg, &mut ports);
        let plan_s = t_plan.elapsed().as_secs_f64();
        // diagnosis: failing requests with `WALL_MISSION_DUMP_PLAN`, every request when
        // `WALL_MISSION_DUMP_PLAN_ALL` is set as well (the first one holds the whole inventory)
        if let Ok(p) = &plan
            && (p.status != WallPlanStatus::Planned
                || std::env::var_os("WALL_MISSION_DUMP_PLAN_ALL").is_some())
            && let Some(dir) = std::env::var_os("WALL_MISSION_DUMP_PLAN")
        {
            let path = dump_plan_request(
                Path::new(&dir),
                &target_mesh,
                &terrain,
                &world.site,
                &report,
                &placed,
                &inventory,
                &wcfg,
                &p.reason,
            );
            progress.note(&format!("planner request written to {path}"));
        }
        if mission_sim::field::trace_enabled() {
            let tris: usize = stones.iter().map(|s| s.mesh().triangles.len()).sum();
            let hull_v: usize = stones.iter().map(|s| s.hull().vertices.len()).sum();
            if let Ok(p) = &plan {
                eprintln!(
                    "[trace] wall planning: {plan_s:.1} s; {} stones ({tris} triangles, {hull_v} hull vertices), {} placed; fitted {}, geometric ok {}, simulated {}, geometry {:.1} s, physics {:.1} s; ICP port {} calls {:.1} s",
                    stones.len(),
                    placed.len(),
                    p.stats.fitted,
                    p.stats.geometric_ok,
                    p.stats.simulated,
                    p.stats.seconds_geometry,
                    p.stats.seconds_physics,
                    ports.align_calls,
                    ports.align_seconds
                );
            }
            if let Ok(p) = &plan
                && p.status != WallPlanStatus::Planned
            {
                eprintln!(
                    "[trace] no-solution outcomes: {}",
                    outcome_summary(&p.candidates)
                );
                // do the candidates physics would settle start inside the placed stones'
                // hulls or the terrain? The same request once more with physics on one
                // candidate only, so that the rest come back with their fitted poses
                let probe_cfg = WallConfig {
                    max_physics_candidates: 1,
                    max_physics_rounds: 1,
                    prescreen_candidates: 0,
                    ..wcfg
                };
                if let Ok(q) = plan_next_stone(&target, &as_built, &stones, &probe_cfg, &mut ports)
                {
                    let pens = start_penetrations(&q.candidates, &stones, &as_built, 12);
                    eprintln!(
                        "[trace] fitted start poses of the {} cheapest unsimulated candidates: penetration (terrain m, placed hulls m): {:?}",
                        pens.len(),
                        pens.iter()
                            .map(|(t, h)| format!("({t:.3}, {h:.3})"))
                            .collect::<Vec<_>>()
                    );
                }
            }
            ports.align_calls = 0;
            ports.align_seconds = 0.0;
        }
        // session 14: a plan whose support is mostly unmeasured surface is set aside and
        // the planner asked again without that stone (`max_unmeasured_support`)
        let mut plan = plan;
        let mut plan_map: Vec<usize> = (0..inventory.len()).collect();
        let mut replan_s = 0.0;
        if let Some(max_f) = cfg.max_unmeasured_support {
            let mut first = None;
            let mut excluded: Vec<usize> = Vec::new();
            loop {
                let verdict = match &plan {
                    Ok(p) if p.status == WallPlanStatus::Planned => {
                        p.stone.and_then(|i| plan_map.get(i)).and_then(|&k| {
                            let s = &inventory[k];
                            unmeasured_support(
                                &s.wall_stone.mesh().vertices,
                                &s.measured,
                                &p.t_world_stone,
                                &as_built,
                                0.02,
                                0.06,
                                cfg.unmeasured_support_near_gripper
                                    .map(|near| (&s.gripper_boxes_model[..], near)),
                            )
                            .ok()
                            .map(|c| (k, c))
                        })
                    }
                    _ => None,
                };
                let Some((k, c)) = verdict.filter(|(_, c)| c.unmeasured_fraction() > max_f) else {
                    if !matches!(&plan, Ok(p) if p.status == WallPlanStatus::Planned)
                        && let Some((p0, m0)) = first.take()
                    {
                        // the replan found nothing: the first plan after all
                        plan = p0;
                        plan_map = m0;
                    }
                    break;
                };
                let note = format!(
                    "planner: inv{} planned on {} of {} contact samples unmeasured ({:.0} %); set aside",
                    inventory[k].id,
                    c.unmeasured,
                    c.contact,
                    100.0 * c.unmeasured_fraction()
                );
                progress.note(&note);
                // session 15: the decision goes into the report too (`--quiet` hides notes)
                let spent = excluded.len() >= cfg.support_replans;
                report.notes.push(if spent {
                    format!("{note}: replans spent, the first plan taken")
                } else {
                    note
                });
                if spent {
                    if let Some((p0, m0)) = first.take() {
                        plan = p0;
                        plan_map = m0;
                    }
                    break;
                }
                excluded.push(k);
                let map: Vec<usize> = (0..inventory.len())
                    .filter(|i| !excluded.contains(i))
                    .collect();
                if map.is_empty() {
                    if let Some((p0, m0)) = first.take() {
                        plan = p0;
                        plan_map = m0;
                    }
                    break;
                }
                let subset: Vec<WallStone> = map.iter().map(|&i| stones[i].clone()).collect();
                let t_re = Instant::now();
                let next = plan_next_stone(&target, &as_built, &subset, &wcfg, &mut ports);
                replan_s += t_re.elapsed().as_secs_f64();
                let prev = std::mem::replace(&mut plan, next);
                if first.is_none() {
                    first = Some((prev, std::mem::replace(&mut plan_map, map)));
                } else {
                    plan_map = map;
                }
            }
        }
        let plan_s = plan_s + replan_s;
        let plan = match plan {
            Ok(p) if p.status == WallPlanStatus::Planned && p.stone.is_some() => p,
            Ok(p) => {
                for s in &inventory {
                    let r = &mut report.stones[s.record];
                    r.status = "failed".into();
                    r.reason = Some(format!("planner: no solution: {}", p.reason));
                }
                progress.note(&format!(
                    "planner: no solution ({}); stopping the build",
                    p.reason
                ));
                break;
            }
            Err(e) => {
                for s in &inventory {
                    let r = &mut report.stones[s.record];
                    r.status = "failed".into();
                    r.reason = Some(format!("planner error: {e}"));
                }
                break;
            }
        };
        let idx = plan_map.get(plan.stone.unwrap_or(0)).copied().unwrap_or(0);
        let mut inv = inventory.remove(idx);
        let ri = inv.record;
        let mut rec = std::mem::take(&mut report.stones[ri]);
        rec.status = "failed".into();
        *rec.stage_seconds.entry("wall_planning".into()).or_default() += plan_s;
        rec.planned_pose = Some(pose7(&plan.t_world_stone));
        let mut stimer = StageTimer::default();
        let res = place_stone(
            &mut world,
            &mut robot,
            &placed,
            &progress,
            &mut inv,
            &plan.t_world_stone,
            flip_params.as_ref(),
            cfg.consistent_as_built.then_some(&terrain),
            cfg.place_icp_multistart.then_some(&terrain),
            cfg.place_until_touch,
            (cfg.place_icp_rest_starts && cfg.consistent_as_built).then_some((&terrain, &wcfg)),
            &mut rec,
            &mut stimer,
        );
        for (k, v) in stimer.seconds {
            *rec.stage_seconds.entry(k).or_default() += v;
        }
        match res {
            Ok(true) => {
                rec.status = "placed".into();
                placed.push(inv);
            }
            Ok(false) => {}
            Err(e) => rec.reason = Some(e.to_string()),
        }
        // truth, for the report only: where did the stone end up?
        if rec.status == "placed"
            && let Some(tid) = find_stone(&world.site, &rec.name)
            && let Ok(t) = world.site.stone_pose(tid)
        {
            let p = Point3::from(t.translation.vector);
            let (d, covered) = target.outside_distance(&p);
            rec.in_wall = Some(
                covered && d <= 0.1 && target.top_at(p.x, p.y).is_some_and(|z| p.z <= z + 0.1),
            );
        }
        if rec.status == "placed" {
            as_built_feedback(
                &world.site,
                &report,
                &rec,
                &mut placed,
                &terrain,
                &wcfg,
                cfg,
            );
        }
        progress.note(&format!(
            "stone {} -> {} {}",
            rec.name,
            rec.status,
            rec.reason.clone().unwrap_or_default()
        ));
        report.stones[ri] = rec;
        progress.finish_item();
        report.wall_clock_s = t_start.elapsed().as_secs_f64();
        report.aggregate();
        let _ = report.write(&cfg.out);
    }

    // ---- final checks (truth): stability, face accuracy, exports
    progress.show("report", cfg.stones, "stability check");
    let placed_ids: Vec<StoneId> = report
        .stones
        .iter()
        .filter(|s| s.status == "placed")
        .filter_map(|s| find_stone(&world.site, &s.name))
        .collect();
    let before: Vec<Isometry3<f64>> = placed_ids
        .iter()
        .filter_map(|&i| world.site.stone_pose(i).ok())
        .collect();
    for _ in 0..300 {
        world.site.step();
    }
    let mut max_disp: f64 = 0.0;
    for (i, id) in placed_ids.iter().enumerate() {
        if let (Ok(t), Some(b)) = (world.site.stone_pose(*id), before.get(i)) {
            max_disp = max_disp.max((t.translation.vector - b.translation.vector).norm());
        }
    }
    report.max_settle_displacement_m = max_disp;
    report.stable = !placed_ids.is_empty() && max_disp <= 0.02;
    let grids = face_grids(&world.site, &target, 0.1);
    let cells: usize = grids.iter().map(|g| g.values.len()).sum();
    let within: f64 = grids
        .iter()
        .map(|g| g.within_fraction(0.1) * g.values.len() as f64)
        .sum();
    report.face_within_10cm_fraction = if cells > 0 {
        within / cells as f64
    } else {
        0.0
    };
    let with_vals: Vec<f64> = grids
        .iter()
        .flat_map(|g| g.values.iter().flatten().map(|d| d.abs()))
        .collect();
    report.face_deviation_mean_m = mission_sim::report::mean(&with_vals);
    let svg = elevation_svg(&[("front face", &grids[0]), ("back face", &grids[1])]);
    let _ = std::fs::write(cfg.out.join("elevation.svg"), svg);
    let _ = world.site.export(&cfg.out.join("as_built.obj"));
    let _ = world.site.export(&cfg.out.join("as_built.ply"));
    if cfg.fill_gripper_holes {
        report.notes.push(format!(
            "assumption: the spin-scan holes under the jaws and the palm (no ray reaches the stone there; the self-filter cuts {:.0} cm around the gripper's boxes at the closed jaw angle) are closed with the scan's convex hull before reconstruction; the stone's true surface there is unknown",
            world.gripper_body.filter_margin * 100.0
        ));
    }
    report.notes.push(
        "simplified: the gripper body is a sensor (never pushes stones); the carried stone is kinematic; HEAP's linked jaws close at one common angle (one actuator, torque-limited squeeze; the first jaw to touch pushes the stone horizontally, ray-cast contacts, no jaw bodies); HEAP's base and legs are not bodies in the site; no in-sweep LiDAR motion".into(),
    );
    report.complete = true;
    report.wall_clock_s = t_start.elapsed().as_secs_f64();
    report.aggregate();
    report.write(&cfg.out).map_err(|e| MissionError::Output {
        path: cfg.out.display().to_string(),
        reason: e.to_string(),
    })?;
    if !cfg.quiet {
        eprintln!("{}", summary(&report));
    }
    Ok(report)
}

/// Writes a failing wall-planner request (with the simulator's truth beside it, for the
/// offline diagnosis only; see [`replay`]) to `dir/plan-NNN.json`; returns the path or
/// why it could not be written.
#[allow(clippy::too_many_arguments)]
fn dump_plan_request(
    dir: &Path,
    target_mesh: &Mesh,
    terrain: &ElevationMap,
    site: &Site,
    report: &Report,
    placed: &[InventoryStone],
    inventory: &[InventoryStone],
    wcfg: &WallConfig,
    reason: &str,
) -> String {
    use replay::{DumpMap, DumpMesh, DumpStone, PlanDump};
    let stone = |s: &InventoryStone| {
        let name = report
            .stones
            .get(s.record)
            .map(|r| r.name.clone())
            .unwrap_or_default();
        let truth = find_stone(site, &name).zip(s.truth_stone_model);
        let (mesh, pose) = match truth {
            Some((id, t_stone_model)) => {
                let inv = t_stone_model.inverse();
                let m = &site.stones()[id.0].mesh;
                let v: Vec<Point3<f64>> = m.vertices.iter().map(|p| inv * p).collect();
                (
                    Some(DumpMesh::from_parts(&v, &m.triangles)),
                    site.stone_pose(id)
                        .ok()
                        .map(|t| pose7(&(t * t_stone_model))),
                )
            }
            None => (None, None),
        };
        DumpStone {
            id: s.wall_stone.id.clone(),
            believed: DumpMesh::from_parts(&s.mesh.vertices, &s.mesh.triangles),
            t_world_believed: pose7(&s.t_map_model),
            truth: mesh,
            t_world_truth: pose,
        }
    };
    let terrain_truth = (0..terrain.nx * terrain.ny)
        .map(|i| {
            let (ix, iy) = (i % terrain.nx, i / terrain.nx);
            site.terrain().height_at(
                terrain.x0 + ix as f64 * terrain.cell,
                terrain.y0 + iy as f64 * terrain.cell,
            )
        })
        .collect();
    let d = PlanDump {
        reason: reason.to_string(),
        inventory: inventory.len(),
        target: DumpMesh::from_parts(&target_mesh.vertices, &target_mesh.triangles),
        terrain: DumpMap::of(terrain),
        terrain_truth,
        max_physics_candidates: wcfg.max_physics_candidates,
        w_rotation: wcfg.w_rotation,
        placed: placed.iter().map(stone).collect(),
        stones: inventory.iter().map(stone).collect(),
    };
    let _ = std::fs::create_dir_all(dir);
    let n = std::fs::read_dir(dir).map(|d| d.count()).unwrap_or(0);
    let path = dir.join(format!("plan-{n:03}.json"));
    match serde_json::to_string(&d)
        .map_err(|e| e.to_string())
        .and_then(|j| std::fs::write(&path, j).map_err(|e| e.to_string()))
    {
        Ok(()) => path.display().to_string(),
        Err(e) => format!("(not written: {e})"),
    }
}

/// The end-of-mission summary table.
/// Reads a JSON array of `[x, y, z]` triples, as written by the spin-scan dump
/// (`WALL_MISSION_DUMP_SCAN`); entries that are not three numbers are skipped, and anything
/// that is not an array gives no points.
///
/// ```
/// let v = serde_json::json!([[1.0, 2.0, 3.0], [4.0, 5.0], "x", [0.0, 0.0, -1.5]]);
/// let p = wall_mission::points_from_json(&v);
/// assert_eq!(p.len(), 2);
/// assert_eq!(p[1].z, -1.5);
/// assert!(wall_mission::points_from_json(&serde_json::json!({"a": 1})).is_empty());
/// ```
pub fn points_from_json(v: &serde_json::Value) -> Vec<Point3<f64>> {
    v.as_array()
        .map(|a| {
            a.iter()
                .filter_map(|p| {
                    let c: Vec<f64> = p.as_array()?.iter().filter_map(|x| x.as_f64()).collect();
                    (c.len() == 3).then(|| Point3::new(c[0], c[1], c[2]))
                })
                .collect()
        })
        .unwrap_or_default()
}

pub fn summary(r: &Report) -> String {
    let rows = vec![
        (
            "stones placed".to_string(),
            format!("{} / {}", r.stones_placed, r.stones_total),
        ),
        ("out of wall".into(), r.placements_out_of_wall.to_string()),
        (
            "first-attempt grasp success".into(),
            format!("{:.1} %", 100.0 * r.first_attempt_success),
        ),
        (
            "grasp attempts / successes".into(),
            format!("{} / {}", r.grasp_attempts, r.grasp_successes),
        ),
        (
            "attempts per placement".into(),
            format!("{:.2}", r.attempts_per_placement),
        ),
        ("slips".into(), r.slips.to_string()),
        (
            "placement deviation (mean)".into(),
            format!("{:.3} m", r.placement_deviation_mean_m),
        ),
        (
            "face deviation (mean)".into(),
            format!("{:.3} m", r.face_deviation_mean_m),
        ),
        (
            "face within 10 cm".into(),
            format!("{:.1} %", 100.0 * r.face_within_10cm_fraction),
        ),
        (
            "stable".into(),
            format!("{} (max {:.3} m)", r.stable, r.max_settle_displacement_m),
        ),
        (
            "wall clock".into(),
            mission_sim::progress::clock(r.wall_clock_s),
        ),
    ];
    summary_table(&rows)
}

/// The planner's terrain from LiDAR points: the median height of the points nearest to
/// each node of a `cell` grid over the rectangle `lo`–`hi` (x, y), holes filled by
/// drystone-planner. The median (not the highest point per cell, as
/// `ElevationMap::from_points` takes) keeps the range noise out of the ground height.
///
/// # Errors
/// No point inside the rectangle, or a bad rectangle / cell.
pub fn terrain_map(
    points: &[Point3<f64>],
    lo: [f64; 2],
    hi: [f64; 2],
    cell: f64,
) -> Result<ElevationMap, MissionError> {
    let err = |e: String| MissionError::Stage {
        stage: "terrain map",
        reason: e,
    };
    if !(cell.is_finite() && cell > 0.0 && hi[0] > lo[0] && hi[1] > lo[1]) {
        return Err(err(format!(
            "bad terrain grid: cell {cell} over {lo:?}..{hi:?}"
        )));
    }
    let nx = ((hi[0] - lo[0]) / cell).ceil() as usize + 1;
    let ny = ((hi[1] - lo[1]) / cell).ceil() as usize + 1;
    let mut bins: Vec<Vec<f64>> = vec![Vec::new(); nx * ny];
    for p in points {
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            continue;
        }
        let ix = ((p.x - lo[0]) / cell).round();
        let iy = ((p.y - lo[1]) / cell).round();
        if ix < 0.0 || iy < 0.0 || ix >= nx as f64 || iy >= ny as f64 {
            continue;
        }
        bins[ix as usize + nx * iy as usize].push(p.z);
    }
    let nodes: Vec<Point3<f64>> = bins
        .iter()
        .enumerate()
        .filter(|(_, b)| !b.is_empty())
        .map(|(i, b)| {
            let (ix, iy) = (i % nx, i / nx);
            Point3::new(
                lo[0] + ix as f64 * cell,
                lo[1] + iy as f64 * cell,
                mission_sim::report::median(b),
            )
        })
        .collect();
    ElevationMap::from_points(&nodes, lo[0], lo[1], hi[0], hi[1], cell)
        .map_err(|e| err(e.to_string()))
}

/// Deepest penetration (m) of `points` into the convex hull `hull` (hull in its own frame,
/// posed by `t_world_hull`): for each point inside every face plane, its distance to the
/// nearest face; 0 when no point is inside.
pub fn hull_penetration(
    points: &[Point3<f64>],
    hull: &StoneMesh,
    t_world_hull: &Isometry3<f64>,
) -> f64 {
    let planes: Vec<(Vector3<f64>, f64)> = (0..hull.triangles.len())
        .filter_map(|t| {
            let [a, _, _] = hull.corners(t);
            let n = hull.area_normal(t).try_normalize(1e-12)?;
            Some((n, n.dot(&a.coords)))
        })
        .collect();
    if planes.is_empty() {
        return 0.0;
    }
    let inv = t_world_hull.inverse();
    points
        .iter()
        .map(|p| {
            let q = inv * p;
            planes
                .iter()
                .map(|(n, d)| d - n.dot(&q.coords))
                .fold(f64::INFINITY, f64::min)
                .max(0.0)
        })
        .fold(0.0, f64::max)
}

/// Deepest penetration (m) of the posed points below the terrain map.
pub fn terrain_penetration(points: &[Point3<f64>], terrain: &ElevationMap) -> f64 {
    points
        .iter()
        .map(|p| terrain.height_at(p.x, p.y) - p.z)
        .fold(0.0, f64::max)
}

/// For the first `n` candidates of `candidates` that were not simulated (so their pose is
/// the fitted start pose, in cost order): the deepest penetration of the stone's hull
/// vertices into the terrain map and into any placed stone's hull, m. Tells whether
/// candidates that blow apart in the planner's physics started inside something.
pub fn start_penetrations(
    candidates: &[drystone_planner::wall::CandidateReport],
    stones: &[WallStone],
    as_built: &AsBuilt,
    n: usize,
) -> Vec<(f64, f64)> {
    candidates
        .iter()
        .filter(|c| c.outcome == drystone_planner::wall::CandidateOutcome::NotSimulated)
        .take(n)
        .filter_map(|c| {
            let s = stones.get(c.stone)?;
            let t = s.com_pose(&c.t_world_stone);
            let pts: Vec<Point3<f64>> = s.hull().vertices.iter().map(|v| t * v).collect();
            let hull = as_built
                .placed
                .iter()
                .map(|p| {
                    hull_penetration(&pts, p.stone.hull(), &p.stone.com_pose(&p.t_world_stone))
                })
                .fold(0.0, f64::max);
            Some((terrain_penetration(&pts, &as_built.terrain), hull))
        })
        .collect()
}

/// The points of a rescan that belong to the stone just placed: near its model at the
/// guess (within `0.2` m, as [`Robot::relocalize`] keeps them), but not within `ground_clear`
/// above the terrain map and not within `neighbour_clear` of a neighbour's model surface.
/// Without this cut the placed stone's bottom samples pair with ground and neighbour points
/// and ICP pulls the model into the terrain and the wall (session 7).
pub fn placed_stone_points(
    scan: &[Point3<f64>],
    terrain: &ElevationMap,
    neighbours: &[Vec<Point3<f64>>],
    ground_clear: f64,
    neighbour_clear: f64,
) -> Vec<Point3<f64>> {
    let all: Vec<Point3<f64>> = neighbours.iter().flatten().copied().collect();
    let tree = icp_slam::PointTree::new(&all).ok();
    scan.iter()
        .filter(|p| p.z > terrain.height_at(p.x, p.y) + ground_clear)
        .filter(|p| {
            tree.as_ref()
                .is_none_or(|t| t.nearest(p).1.sqrt() > neighbour_clear)
        })
        .copied()
        .collect()
}

/// The as-built state the wall planner sees: the terrain map and every placed stone at its
/// believed (measured) pose.
fn as_built_of(terrain: &ElevationMap, placed: &[InventoryStone]) -> AsBuilt {
    AsBuilt {
        terrain: terrain.clone(),
        placed: placed
            .iter()
            .map(|s| PlacedWallStone {
                stone: s.wall_stone.clone(),
                t_world_stone: s.t_map_model,
            })
            .collect(),
    }
}

/// After a placement: trace how the believed as-built state compares with the truth
/// (`MISSION_SIM_TRACE`), and, with [`WallMissionConfig::consistent_as_built`], settle the
/// believed wall in the planner's physics so that no believed stone floats in or
/// penetrates the terrain or a neighbour.
fn as_built_feedback(
    site: &Site,
    report: &Report,
    rec: &StoneRecord,
    placed: &mut [InventoryStone],
    terrain: &ElevationMap,
    wcfg: &WallConfig,
    cfg: &WallMissionConfig,
) {
    let trace = mission_sim::field::trace_enabled();
    let describe = |placed: &[InventoryStone], label: &str| {
        let n = placed.len();
        for (i, s) in placed.iter().enumerate() {
            if label == "measured" && i + 1 != n {
                continue;
            }
            let pts: Vec<Point3<f64>> = s.samples.iter().map(|p| s.t_map_model * p).collect();
            let pen_terrain = terrain_penetration(&pts, terrain);
            let pen_nb = placed
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, o)| hull_penetration(&pts, o.wall_stone.hull(), &o.t_map_model))
                .fold(0.0, f64::max);
            let name = if i + 1 == n {
                rec.name.clone()
            } else {
                report
                    .stones
                    .get(s.record)
                    .map(|r| r.name.clone())
                    .unwrap_or_default()
            };
            let truth = find_stone(site, &name)
                .and_then(|id| site.stone_pose(id).ok())
                .zip(s.truth_stone_model)
                .map(|(t, m)| t * m);
            let (dt, dr) = truth.map_or((f64::NAN, f64::NAN), |t| {
                (
                    (t.translation.vector - s.t_map_model.translation.vector).norm(),
                    t.rotation.angle_to(&s.t_map_model.rotation).to_degrees(),
                )
            });
            eprintln!(
                "[trace] as-built {label} inv{}: vs truth {dt:.3} m {dr:.1} deg; penetration terrain {pen_terrain:.3} m, neighbours {pen_nb:.3} m",
                s.id
            );
        }
    };
    if trace {
        if let Some(pp) = rec.planned_pose {
            let t = Isometry3::from_parts(
                Translation3::new(pp[0], pp[1], pp[2]),
                UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    pp[6], pp[3], pp[4], pp[5],
                )),
            );
            if let Some(s) = placed.last()
                && let Some(tt) = find_stone(site, &rec.name)
                    .and_then(|id| site.stone_pose(id).ok())
                    .zip(s.truth_stone_model)
                    .map(|(a, m)| a * m)
            {
                eprintln!(
                    "[trace] placed inv{}: planned vs truth {:.3} m {:.1} deg",
                    s.id,
                    (tt.translation.vector - t.translation.vector).norm(),
                    tt.rotation.angle_to(&t.rotation).to_degrees()
                );
            }
        }
        describe(placed, "measured");
    }
    if !cfg.consistent_as_built {
        return;
    }
    let ab = as_built_of(terrain, placed);
    match drystone_planner::wall::settle_wall(&ab, wcfg, 2.0) {
        Ok(st) => {
            for ((s, t), d) in placed.iter_mut().zip(&st.poses).zip(&st.displacement) {
                if *d < 0.15 {
                    s.t_map_model = *t;
                }
            }
            if trace {
                eprintln!(
                    "[trace] as-built settle: displacements {:?}",
                    st.displacement
                        .iter()
                        .map(|d| (d * 1000.0).round() / 1000.0)
                        .collect::<Vec<_>>()
                );
                describe(placed, "settled");
            }
        }
        Err(e) => {
            if trace {
                eprintln!("[trace] as-built settle failed: {e}");
            }
        }
    }
}

/// A one-line histogram of a planning call's candidate outcomes, with the medians of the
/// numbers the physics verdicts carry (traces and the offline replay).
pub fn outcome_summary(cands: &[drystone_planner::wall::CandidateReport]) -> String {
    use drystone_planner::wall::CandidateOutcome as O;
    let mut counts: std::collections::BTreeMap<String, usize> = Default::default();
    let (mut um, mut ur, mut us, mut wm, mut ws) = (vec![], vec![], vec![], vec![], vec![]);
    for c in cands {
        let name = format!("{:?}", c.outcome);
        let key = name.split('(').next().unwrap_or("").to_string();
        *counts.entry(key).or_default() += 1;
        match c.outcome {
            O::Unsettled(d, r, v) => {
                um.push(d);
                ur.push(r.to_degrees());
                us.push(v);
            }
            O::WallMoved(d, v) => {
                wm.push(d);
                ws.push(v);
            }
            _ => {}
        }
    }
    let med = |v: &[f64]| {
        if v.is_empty() {
            f64::NAN
        } else {
            mission_sim::report::median(v)
        }
    };
    format!(
        "{counts:?}; unsettled median move {:.3} m, rotation {:.1} deg, speed {:.3} m/s; wall-moved median {:.3} m, {:.4} m/s",
        med(&um),
        med(&ur),
        med(&us),
        med(&wm),
        med(&ws)
    )
}

fn stock_slots() -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    // three rings inside HEAP's reach (see `cargo run -p mission-sim --example reach_map`),
    // on the 280° that the wall (around +y) leaves free; nearest ring first
    for (ri, r) in [4.4f64, 5.5, 6.6].iter().enumerate() {
        let arc = (280f64).to_radians();
        let n = ((r * arc) / 1.6).floor() as usize;
        for k in 0..n {
            let a =
                (130f64).to_radians() + (k as f64 + 0.5 + 0.25 * (ri % 2) as f64) * arc / n as f64;
            out.push((r * a.cos(), r * a.sin()));
        }
    }
    out
}

/// Where the stock field may put stones (site frame, m), for [`stock_layout`].
#[derive(Debug, Clone, PartialEq)]
pub struct StockArea {
    /// Smallest and largest distance of a stone's centre from the cabin axis, m.
    pub radius: [f64; 2],
    /// Smallest distance of a stone's footprint from the cabin axis, m (the segmentation
    /// keeps points farther than 2.8 m).
    pub inner_edge: f64,
    /// Axis-aligned boxes `[x_lo, y_lo, x_hi, y_hi]` no footprint may come closer to than
    /// the gap (the wall's segmentation cut-out).
    pub keep_out_boxes: Vec<[f64; 4]>,
    /// Discs `[x, y, radius]` no footprint may come closer to than the gap (the flipping
    /// zone).
    pub keep_out_discs: Vec<[f64; 3]>,
    /// Spacing of the candidate centres along the radius and along the arc, m.
    pub step: f64,
}

/// Lays out stones of footprint radii `radii` (m, in the order given) in `area` so that
/// the footprints of any two are at least `gap` apart and clear of the keep-out regions:
/// greedy, each stone at the free candidate nearest to the cabin (ties: smallest angle
/// from 130°, so the field fills ring-like away from the wall). Deterministic.
///
/// # Errors
/// A non-finite or negative radius or gap, a bad area, or a stone that finds no free
/// candidate (the message says which and how many fitted).
pub fn stock_layout(
    radii: &[f64],
    gap: f64,
    area: &StockArea,
) -> Result<Vec<(f64, f64)>, MissionError> {
    let [r_lo, r_hi] = area.radius;
    if !(gap.is_finite() && gap >= 0.0) {
        return Err(MissionError::Input(format!(
            "stock gap {gap} m must be >= 0"
        )));
    }
    let area_ok = r_lo.is_finite() && r_hi.is_finite() && r_lo > 0.0 && r_hi >= r_lo;
    if !(area_ok && area.step.is_finite() && area.step > 1e-3) {
        return Err(MissionError::Input(format!(
            "bad stock area: radius {:?}, step {}",
            area.radius, area.step
        )));
    }
    if let Some((k, r)) = radii
        .iter()
        .enumerate()
        .find(|(_, r)| !(r.is_finite() && **r >= 0.0))
    {
        return Err(MissionError::Input(format!(
            "stone {k}: footprint radius {r} m is not a finite non-negative number"
        )));
    }
    let a0 = 130f64.to_radians();
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(radii.len());
    for (k, &rho) in radii.iter().enumerate() {
        let mut found = None;
        let mut r = r_lo;
        'radius: while r <= r_hi + 1e-9 {
            if r - rho >= area.inner_edge {
                let n = ((std::f64::consts::TAU * r) / area.step).ceil().max(8.0) as usize;
                for j in 0..n {
                    let a = a0 + std::f64::consts::TAU * j as f64 / n as f64;
                    let (x, y) = (r * a.cos(), r * a.sin());
                    let clear_boxes = area.keep_out_boxes.iter().all(|b| {
                        let dx = (b[0] - x).max(x - b[2]).max(0.0);
                        let dy = (b[1] - y).max(y - b[3]).max(0.0);
                        (dx * dx + dy * dy).sqrt() >= rho + gap
                    });
                    let clear_discs = area.keep_out_discs.iter().all(|d| {
                        ((x - d[0]).powi(2) + (y - d[1]).powi(2)).sqrt() >= d[2] + rho + gap
                    });
                    let clear_stones = out.iter().zip(radii).all(|(p, rq)| {
                        ((x - p.0).powi(2) + (y - p.1).powi(2)).sqrt() >= rho + rq + gap
                    });
                    if clear_boxes && clear_discs && clear_stones {
                        found = Some((x, y));
                        break 'radius;
                    }
                }
            }
            r += area.step;
        }
        match found {
            Some(p) => out.push(p),
            None => {
                return Err(MissionError::Input(format!(
                    "stock field full: stone {k} (footprint radius {rho:.2} m) finds no place \
                     {gap:.2} m clear of the others; {} of {} fitted in radius {r_lo}..{r_hi} m",
                    out.len(),
                    radii.len()
                )));
            }
        }
    }
    Ok(out)
}

fn nearest_record(site: &Site, candidates: &[usize], c: &Point3<f64>) -> Option<usize> {
    candidates
        .iter()
        .filter_map(|&k| {
            site.stone_pose(StoneId(k))
                .ok()
                .map(|t| (k, (t.translation.vector - c.coords).xy().norm()))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .filter(|x| x.1 < 1.0)
        .map(|x| x.0)
}

fn find_stone(site: &Site, name: &str) -> Option<StoneId> {
    site.stones()
        .iter()
        .position(|s| s.name == name)
        .map(StoneId)
}

fn target_extent(t: &WallTarget) -> (Point3<f64>, Point3<f64>) {
    let mut lo = Point3::from(Vector3::repeat(f64::MAX));
    let mut hi = Point3::from(Vector3::repeat(f64::MIN));
    for f in &t.faces {
        lo = Point3::from(lo.coords.inf(&f.lo.coords));
        hi = Point3::from(hi.coords.sup(&f.hi.coords));
    }
    (lo, hi)
}

/// Inventory of one segment: initial grasp on the segment's hull, pick, spin scan,
/// reconstruction, set down, ICP re-localisation.
#[allow(clippy::too_many_arguments)]
fn inventory_stone(
    world: &mut World,
    robot: &mut Robot,
    next_id: usize,
    progress: &Progress,
    segpts: &[Point3<f64>],
    cfg: &WallMissionConfig,
    rec: &mut StoneRecord,
    timer: &mut StageTimer,
) -> Result<Option<InventoryStone>, MissionError> {
    // object model from the segment: hull of the points and their ground projection
    let gz = robot.ground.offset / robot.ground.normal.z.max(0.1);
    let mut hull_pts = segpts.to_vec();
    hull_pts.extend(segpts.iter().map(|p| Point3::new(p.x, p.y, gz)));
    let Some(hull) = convex_hull_mesh(&hull_pts) else {
        rec.reason = Some("segment hull degenerate".into());
        return Ok(None);
    };
    let mp = hull.mass_properties(DENSITY).ok();
    // the hull down to the ground overestimates the volume: expect at least half of it
    let expected_mass = mp.map(|m| m.mass).unwrap_or(0.0) * 0.5;
    let mut object = match ObjectModel::new(
        hull.vertices.clone(),
        hull.triangles.clone(),
        0.04,
        cfg.seed,
    ) {
        Ok(o) => o,
        Err(e) => {
            rec.reason = Some(format!("segment object model: {e}"));
            return Ok(None);
        }
    };
    let mut t_pick = Isometry3::identity();
    let samples = sample_surface(&hull, 0.05);
    // the pick rules tell the stone's own points from its neighbours' by its segment
    robot.pick_own_points = segpts.to_vec();
    let mut ctx = Ctx {
        world,
        robot,
        progress,
    };
    let (end, grasp) = ctx.pick(
        &mut object,
        &mut t_pick,
        &samples,
        None,
        expected_mass,
        rec,
        timer,
    )?;
    let Some(g) = grasp else {
        if let PickEnd::Failed(r) = end {
            rec.reason = Some(format!("initial grasp: {r}"));
        }
        return Ok(None);
    };
    // ---- spin scan in front of the cabin
    progress.show("inventory", 0, "spin scan");
    let (cloud, t_world_tcp_home) = match timer.time("spin_scan", || spin_scan(&mut ctx)) {
        Ok(x) => x,
        Err(e) => {
            rec.reason = Some(format!("spin scan: {e}"));
            set_down(&mut ctx, &g.t_map_tcp_pick).ok();
            return Ok(None);
        }
    };
    // diagnostic: the spin scan (TCP frame) as JSON for `examples/recon_probe.rs`
    if let Ok(dir) = std::env::var("WALL_MISSION_DUMP_SCAN") {
        let pts: Vec<[f64; 3]> = cloud.iter().map(|p| [p.x, p.y, p.z]).collect();
        let boxes: Vec<Vec<[f64; 3]>> = ctx
            .world
            .gripper_body
            .boxes
            .iter()
            .map(|b| b.iter().map(|p| [p.x, p.y, p.z]).collect())
            .collect();
        // the simulator's truth, for diagnosis only: the carried stone's exact mesh in
        // the TCP frame (the robot side never reads it)
        let truth = ctx.world.carried.and_then(|(id, t_tcp_stone)| {
            let s = ctx.world.site.stones().get(id.0)?;
            let v: Vec<[f64; 3]> = s
                .mesh
                .vertices
                .iter()
                .map(|p| {
                    let q = t_tcp_stone * p;
                    [q.x, q.y, q.z]
                })
                .collect();
            Some(serde_json::json!({"name": s.name, "vertices": v, "triangles": s.mesh.triangles}))
        });
        let _ = std::fs::create_dir_all(&dir);
        let _ = std::fs::write(
            Path::new(&dir).join(format!("scan-{next_id:03}.json")),
            serde_json::json!({"points": pts, "gripper_boxes_tcp": boxes, "truth_tcp": truth})
                .to_string(),
        );
    }
    // ---- reconstruct (TCP frame)
    progress.show("inventory", 0, "reconstruction");
    let boxes = ctx.world.gripper_body.boxes.clone();
    // the scan plus the closure of the holes under the jaws and the palm
    // (`gripper_hole_fill`; an assumption, stated in the report notes)
    let filled = |cell: f64| {
        let mut c = cloud.clone();
        if cfg.fill_gripper_holes {
            c.extend(gripper_hole_fill(&cloud, &boxes, cell, cell, 0.2));
        }
        c
    };
    let recon = timer.time("reconstruction", || {
        let settings = |cell: f64| ReconSettings {
            cell,
            clip_to_scan_hull: cfg.recon_clip_to_scan_hull,
            ..ReconSettings::session9()
        };
        let (c1, c2) = (cfg.recon_cell, cfg.recon_cell * 1.5);
        reconstruct_with(&filled(c1), &settings(c1)).or_else(|e1| {
            reconstruct_with(&filled(c2), &settings(c2)).or_else(|e2| {
                // last resort: the convex hull of the scan (closed by construction)
                let hull =
                    Mesh::convex_hull(&cloud).map_err(|e| format!("{e1}; {e2}; hull: {e}"))?;
                let mp = pcseg::recon::mass_properties(
                    &mission_sim::adapters::to_pcseg_mesh(&hull),
                    DENSITY,
                )
                .map_err(|e| e.to_string())?;
                progress.note(&format!(
                    "reconstruction failed ({e1}); convex hull of the scan used"
                ));
                Ok::<_, String>((hull, mp))
            })
        })
    });
    // the simulator's truth, for scoring and tracing only: the carried stone's pose in the
    // TCP frame while the spin scan (and so the reconstruction's frame) was taken
    let truth_tcp_stone = ctx.world.carried.map(|c| c.1);
    // ---- set down where it was
    progress.show("inventory", 0, "set down");
    let t_release = Isometry3::from_parts(
        Translation3::from(g.t_map_tcp_pick.translation.vector + Vector3::z() * 0.05),
        g.t_map_tcp_pick.rotation,
    );
    timer
        .time("set_down", || set_down(&mut ctx, &t_release))
        .map_err(|e| MissionError::Stage {
            stage: "set down",
            reason: e,
        })?;
    let (mesh, mass) = match recon {
        Ok(x) => x,
        Err(e) => {
            rec.reason = Some(format!("reconstruction: {e}"));
            return Ok(None);
        }
    };
    let _ = t_world_tcp_home;
    // believed pose after release, refined by ICP on a rescan
    let mut t_map_model = t_release * Translation3::from(mass.com.coords);
    let model_mesh = {
        let mut m = mesh.clone();
        let c = mass.com.coords;
        m.map_vertices(|p| p - c);
        m
    };
    let samples = sample_surface(&model_mesh, 0.04);
    let c = Point3::from(t_map_model.translation.vector);
    let scan = timer.time("rescan", || ctx.robot.local_scan(ctx.world, &c, 1.5))?;
    if let Some((t, _)) = ctx.robot.relocalize(&samples, &scan, &t_map_model) {
        t_map_model = t;
    }
    // update the map around the stone with the rescan
    ctx.robot.map.retain(|p| (p - c).norm() > 1.2);
    ctx.robot.map.extend(scan);
    // the planner's mesh: the reconstruction, Taubin-smoothed if configured (the stair
    // steps of the marching tetrahedra otherwise become many tiny facets of its hull)
    let planner_mesh = if cfg.planner_mesh_smoothing > 0 {
        model_mesh.taubin_smoothed(cfg.planner_mesh_smoothing, 0.5, -0.53)
    } else {
        model_mesh.clone()
    };
    let wall_stone = WallStone::new(
        format!("inv{next_id}"),
        &StoneMesh::new(planner_mesh.vertices, planner_mesh.triangles).map_err(|e| {
            MissionError::Stage {
                stage: "wall stone",
                reason: e.to_string(),
            }
        })?,
        DENSITY,
    );
    let wall_stone = match wall_stone {
        Ok(w) => w,
        Err(e) => {
            rec.reason = Some(format!("planner rejected the reconstruction: {e}"));
            return Ok(None);
        }
    };
    let object = match ObjectModel::new(
        model_mesh.vertices.clone(),
        model_mesh.triangles.clone(),
        0.04,
        cfg.seed,
    ) {
        Ok(o) => o,
        Err(e) => {
            rec.reason = Some(format!("grasp model of the reconstruction: {e}"));
            return Ok(None);
        }
    };
    Ok(Some(InventoryStone {
        id: next_id as u64,
        mesh: model_mesh,
        t_map_model,
        mass: mass.mass,
        samples,
        wall_stone,
        object,
        record: 0,
        // the model frame is the reconstruction's CoM in the TCP frame of the spin scan
        truth_stone_model: truth_tcp_stone
            .map(|t| t.inverse() * Isometry3::from(Translation3::from(mass.com.coords))),
        measured: pcseg::filters::voxel_grid(&cloud, 0.03, 1)
            .map(|(p, _)| p.iter().map(|q| q - mass.com.coords).collect())
            .unwrap_or_default(),
        gripper_boxes_model: boxes
            .iter()
            .map(|b| {
                let (lo, hi) = mission_sim::sensors::corner_bounds(b);
                (lo - mass.com.coords, hi - mass.com.coords)
            })
            .collect(),
    }))
}

/// Moves the held stone in front of the cabin LiDARs and turns it about the vertical in
/// 15° steps, scanning at each; returns the gripper-filtered cloud in the TCP frame.
fn spin_scan(ctx: &mut Ctx<'_>) -> Result<(Vec<Point3<f64>>, Isometry3<f64>), String> {
    let yaw = ctx.robot.rig.q[ctx.robot.rig.arm.arm_coords[0]];
    let cab = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
    let o = ctx.robot.rig.arm.yaw_origin();
    // keep the grasp's orientation
    let cur = ctx.robot.rig.tcp_pose().map_err(|e| e.to_string())?;
    let r0 = cur.rotation;
    let mut found = None;
    'search: for r in [4.6, 4.0, 5.2] {
        for z in [3.4, 3.0, 2.6, 2.2] {
            let c = o + cab * Vector3::new(r, -0.55, 0.0);
            let home = Isometry3::from_parts(Translation3::new(c.x, c.y, z), r0);
            if ctx.robot.rig.reachable(&home) && ctx.transfer(&home).is_ok() {
                found = Some((c, z));
                break 'search;
            }
        }
    }
    let (centre, z_scan) = found.ok_or_else(|| "no reachable spin-scan pose".to_string())?;
    // the rotator turns the stone about the tool axis (TCP x)
    let pose = |a: f64| {
        Isometry3::from_parts(Translation3::new(centre.x, centre.y, z_scan), r0)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), a)
    };
    let home = pose(0.0);
    let step = 15f64.to_radians();
    let down: Vec<Isometry3<f64>> = (0..=11).map(|k| pose(-(k as f64) * step)).collect();
    ctx.plan_and_move(&down, true)?;
    let mut cloud = Vec::new();
    for k in -11..=11 {
        let t = pose(k as f64 * step);
        if k > -11 {
            let cur = ctx.robot.rig.tcp_pose().map_err(|e| e.to_string())?;
            ctx.plan_and_move(&[cur, t], true)?;
        }
        ctx.world.site.step();
        let pts = ctx
            .robot
            .cabin_scan(
                ctx.world,
                Some((Point3::new(centre.x, centre.y, z_scan - 0.6), 1.6)),
            )
            .map_err(|e| e.to_string())?;
        let inv = t.inverse();
        for p in pts {
            let q = inv * p;
            if q.coords.norm() < 1.8 && p.z > 1.0 {
                cloud.push(q);
            }
        }
    }
    let cur = ctx.robot.rig.tcp_pose().map_err(|e| e.to_string())?;
    let back: Vec<Isometry3<f64>> = (0..=11).rev().map(|k| pose(k as f64 * step)).collect();
    let mut wp = vec![cur];
    wp.extend(back);
    ctx.plan_and_move(&wp, true)?;
    Ok((cloud, home))
}

/// Closes the holes the gripper leaves in a spin scan (points in the TCP frame).
///
/// Where the jaws and the palm cover the stone no ray reaches it, and the self-filter
/// removes a margin around them too, so the scan is open there and the implicit surface
/// leaks out of the grid (session 6: all open edges of the reconstructions lay there).
/// What the stone looks like under a jaw pad is unknown; this closes each such hole with
/// the tightest convex guess the scan allows: the faces of the scan's convex hull that
/// span the hole (under a pad that touches the stone: the pad's plane, clipped to the hole
/// boundary). Returned are samples (`0.5 · cell` apart) of the hull surface that lie more
/// than `gap` from every scan point and within `near` of a gripper box (oriented, `mission_sim::sensors::inside_corners`; the
/// boxes as 8 corners, TCP frame); the scan's other gaps are left alone. The result is
/// an assumption, not a measurement: it can only overestimate the stone's volume there.
pub fn gripper_hole_fill(
    cloud: &[Point3<f64>],
    boxes_tcp: &[[Point3<f64>; 8]],
    cell: f64,
    gap: f64,
    near: f64,
) -> Vec<Point3<f64>> {
    if cloud.len() < 20 || boxes_tcp.is_empty() || cell.is_nan() || cell <= 0.0 {
        return Vec::new();
    }
    let Ok(hull) = Mesh::convex_hull(cloud) else {
        return Vec::new();
    };
    let Ok(tree) = icp_slam::PointTree::new(cloud) else {
        return Vec::new();
    };
    sample_surface(&hull, 0.5 * cell)
        .into_iter()
        .filter(|p| tree.nearest(p).1.sqrt() > gap)
        .filter(|p| {
            boxes_tcp
                .iter()
                .any(|c| mission_sim::sensors::inside_corners(p, c, near))
        })
        .collect()
}

/// How a spin scan becomes a reconstruction ([`reconstruct_with`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReconSettings {
    /// Grid cell of the marching tetrahedra, m.
    pub cell: f64,
    /// Voxel size of the thinning before the normals, as a fraction of `cell`.
    pub thin: f64,
    /// Nearest oriented points in the IMLS average.
    pub k: usize,
    /// Gaussian bandwidth of the IMLS weights, as a fraction of `cell`.
    pub bandwidth: f64,
    /// Close the holes under the gripper ([`gripper_hole_fill`]) first.
    pub fill_gripper_holes: bool,
    /// Keep the solid inside the convex hull of the cloud it is made from
    /// ([`pcseg::recon::reconstruct_clipped`] with the hull's faces): across a gap in the
    /// scan the implicit surface no longer bulges past what was scanned, and the hull the
    /// planner's physics uses is never larger than the scan's.
    pub clip_to_scan_hull: bool,
}

impl Default for ReconSettings {
    fn default() -> Self {
        ReconSettings::session9()
    }
}

impl ReconSettings {
    /// The pipeline of sessions 6–9: 0.04 m cell, 0.5-cell thinning, k 10, bandwidth one
    /// cell, hole fill on.
    pub fn session9() -> Self {
        ReconSettings {
            cell: 0.04,
            thin: 0.5,
            k: 10,
            bandwidth: 1.0,
            fill_gripper_holes: true,
            clip_to_scan_hull: false,
        }
    }
}

/// The mission's spin-scan reconstruction with the session-9 settings at `cell`
/// ([`reconstruct_with`]).
///
/// # Errors
/// As [`reconstruct_with`].
pub fn reconstruct(
    cloud: &[Point3<f64>],
    cell: f64,
) -> Result<(Mesh, pcseg::recon::MassProperties), String> {
    reconstruct_with(
        cloud,
        &ReconSettings {
            cell,
            ..ReconSettings::session9()
        },
    )
}

/// The mission's spin-scan reconstruction: voxel thinning, outward k-NN normals,
/// pcseg's IMLS + marching tetrahedra; an open result is an `Err`. The cloud is taken as
/// it is (the hole fill, if any, is the caller's).
///
/// # Errors
/// Too few points, a pcseg error, or a reconstruction that is not watertight.
pub fn reconstruct_with(
    cloud: &[Point3<f64>],
    s: &ReconSettings,
) -> Result<(Mesh, pcseg::recon::MassProperties), String> {
    if cloud.len() < 200 {
        return Err(format!("only {} points in the spin scan", cloud.len()));
    }
    let cell = s.cell;
    let (pts, _) =
        pcseg::filters::voxel_grid(cloud, cell * s.thin, 1).map_err(|e| e.to_string())?;
    let nrm = pcseg::normals::estimate_normals(
        &pts,
        &pcseg::normals::NormalParams {
            neighbourhood: pcseg::normals::Neighbourhood::Knn(16),
            orientation: pcseg::normals::Orientation::Outward,
        },
    )
    .map_err(|e| e.to_string())?;
    let halfspaces = if s.clip_to_scan_hull {
        hull_halfspaces(cloud)?
    } else {
        Vec::new()
    };
    let r = pcseg::recon::reconstruct_clipped(
        &pts,
        &nrm.normals,
        &pcseg::recon::ReconParams {
            cell,
            k: s.k,
            bandwidth: cell * s.bandwidth,
        },
        &halfspaces,
    )
    .map_err(|e| e.to_string())?;
    if !r.watertight {
        return Err(format!(
            "reconstruction of {} points is not watertight",
            pts.len()
        ));
    }
    let mp = pcseg::recon::mass_properties(&r.mesh, DENSITY).map_err(|e| e.to_string())?;
    let mesh = Mesh::new(r.mesh.vertices, r.mesh.triangles).map_err(|e| e.to_string())?;
    Ok((mesh, mp))
}

/// An axis-aligned box as its (lowest, highest) corners.
pub type AxisBox = (Point3<f64>, Point3<f64>);

/// How much of a planned pose's support rests on unmeasured surface (session 14).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupportCheck {
    /// Samples (2 cm apart) of the stone's convex hull, the solid the planner simulates.
    pub samples: usize,
    /// Of them, the ones within `touch` of the terrain map or a placed stone's hull.
    pub contact: usize,
    /// Of the contact samples, the ones farther than `measured_radius` from every
    /// measured point.
    pub unmeasured: usize,
}

impl SupportCheck {
    /// `unmeasured / contact` (0 without contact).
    pub fn unmeasured_fraction(&self) -> f64 {
        if self.contact == 0 {
            0.0
        } else {
            self.unmeasured as f64 / self.contact as f64
        }
    }
}

/// Where a stone planned at `t_world_stone` touches its support (the terrain map and the
/// placed stones of `as_built`), is that surface measured? `mesh` is the planner's mesh of
/// the stone and `measured` the spin-scan points, both in the model frame. A contact
/// sample farther than `measured_radius` from every measured point lies on what the
/// reconstruction assumed: the hole fill under the jaws or the clip across an unseen
/// bottom, where the true stone can reach farther (session 14, dev dumps of seeds 4–6: at
/// the plans whose true stone sank into the map, it reached 6–19 cm past the
/// reconstruction under the jaws but at most 2.5 cm past it across the unseen bottom).
/// With `region = Some((boxes, near))` (axis-aligned boxes in the model frame, e.g. the
/// gripper's) only unmeasured samples within `near` of a box are counted as unmeasured.
/// Only the robot's own data is read.
///
/// # Errors
/// No convex hull of `mesh`, or no measured points.
pub fn unmeasured_support(
    mesh: &[Point3<f64>],
    measured: &[Point3<f64>],
    t_world_stone: &Isometry3<f64>,
    as_built: &AsBuilt,
    touch: f64,
    measured_radius: f64,
    region: Option<(&[AxisBox], f64)>,
) -> Result<SupportCheck, String> {
    let hull = Mesh::convex_hull(mesh).map_err(|e| format!("stone hull: {e}"))?;
    let tree = icp_slam::PointTree::new(measured).map_err(|e| format!("measured points: {e}"))?;
    let placed = placed_hull_halfspaces(as_built);
    let outside = |planes: &[(Vector3<f64>, f64)], p: &Point3<f64>| {
        planes
            .iter()
            .map(|(n, d)| n.dot(&p.coords) - d)
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let samples = sample_surface(&hull, 0.02);
    let mut check = SupportCheck {
        samples: samples.len(),
        contact: 0,
        unmeasured: 0,
    };
    for p in &samples {
        let w = t_world_stone * p;
        let on_ground = w.z - as_built.terrain.height_at(w.x, w.y) < touch;
        if !(on_ground || placed.iter().any(|pl| outside(pl, &w) < touch)) {
            continue;
        }
        check.contact += 1;
        let in_region = region.is_none_or(|(boxes, near)| {
            boxes
                .iter()
                .any(|(lo, hi)| (0..3).all(|k| p[k] >= lo[k] - near && p[k] <= hi[k] + near))
        });
        if in_region && tree.nearest(p).1.sqrt() > measured_radius {
            check.unmeasured += 1;
        }
    }
    Ok(check)
}

/// The half-spaces of each placed stone's convex hull in the world frame (stones whose
/// hull fails are left out): the solids the planner's physics simulates for the as-built
/// wall.
pub fn placed_hull_halfspaces(as_built: &AsBuilt) -> Vec<Vec<(Vector3<f64>, f64)>> {
    as_built
        .placed
        .iter()
        .filter_map(|p| {
            let w: Vec<Point3<f64>> = p
                .stone
                .mesh()
                .vertices
                .iter()
                .map(|v| p.t_world_stone * v)
                .collect();
            hull_halfspaces(&w).ok()
        })
        .collect()
}

/// The faces of the convex hull of `cloud` as half-spaces `(n, d)` (`n · x ≤ d` inside,
/// `n` unit and outward); degenerate faces are skipped.
///
/// # Errors
/// A cloud without a hull (fewer than 4 points, flat, or non-finite).
pub fn hull_halfspaces(cloud: &[Point3<f64>]) -> Result<Vec<(Vector3<f64>, f64)>, String> {
    let hull = Mesh::convex_hull(cloud).map_err(|e| format!("scan hull: {e}"))?;
    Ok(hull
        .triangles
        .iter()
        .filter_map(|t| {
            let [a, b, c] = t.map(|i| hull.vertices[i as usize]);
            let n = (b - a).cross(&(c - a)).try_normalize(1e-15)?;
            Some((n, n.dot(&a.coords)))
        })
        .collect())
}

/// Build phase for one stone: grasp planning at pick and place, pick (regrasp on slip),
/// in-hand ICP refinement, transfer, release, settle, rescan, ICP refinement.
#[allow(clippy::too_many_arguments)]
fn place_stone(
    world: &mut World,
    robot: &mut Robot,
    placed: &[InventoryStone],
    progress: &Progress,
    inv: &mut InventoryStone,
    t_target: &Isometry3<f64>,
    flip: Option<&flip::FlipParams>,
    own_points: Option<&ElevationMap>,
    multistart: Option<&ElevationMap>,
    until_touch: bool,
    rest_starts: Option<(&ElevationMap, &WallConfig)>,
    rec: &mut StoneRecord,
    timer: &mut StageTimer,
) -> Result<bool, MissionError> {
    let tc = Point3::from(t_target.translation.vector);
    let place_map: Vec<Point3<f64>> = crop_sphere(&robot.map, &tc, 3.0);
    let models: Vec<Vec<Point3<f64>>> = placed
        .iter()
        .filter(|s| (s.t_map_model.translation.vector - tc.coords).norm() < 3.5)
        .map(|s| s.samples.iter().map(|p| s.t_map_model * p).collect())
        .collect();
    let wall_ground =
        Plane::new(Vector3::z(), Point3::new(0.0, 0.0, 0.0)).map_err(|e| MissionError::Stage {
            stage: "place",
            reason: e.to_string(),
        })?;
    let mut object = inv.object.clone();
    let mut t_pick = inv.t_map_model;
    let samples = inv.samples.clone();
    let mut ctx = Ctx {
        world,
        robot,
        progress,
    };
    progress.show("build", 0, "grasp + pick");
    let (mut end, mut grasp) = ctx.pick(
        &mut object,
        &mut t_pick,
        &samples,
        Some((t_target, &place_map, &models, wall_ground)),
        inv.mass,
        rec,
        timer,
    )?;
    inv.t_map_model = t_pick;
    if let (PickEnd::Failed(why), Some(fp)) = (&end, flip)
        && why.contains("AllCollideAtPick")
    {
        // no placement grasp works where the stone lies: flip it in the zone (§5.3)
        progress.show("build", 0, "reorientation");
        let r = flip::flip_stone(
            &mut ctx,
            inv,
            t_target,
            &place_map,
            &models,
            wall_ground,
            fp,
            rec,
            timer,
        );
        progress.note(&format!("reorientation: {}", r.note));
        if r.flipped {
            rec.reorientations += 1;
            let mut t_pick = inv.t_map_model;
            (end, grasp) = ctx.pick(
                &mut object,
                &mut t_pick,
                &samples,
                Some((t_target, &place_map, &models, wall_ground)),
                inv.mass,
                rec,
                timer,
            )?;
            inv.t_map_model = t_pick;
        } else {
            end = PickEnd::Failed(format!("{why}; reorientation: {}", r.note));
        }
    }
    let t_pick = inv.t_map_model;
    let Some(g) = grasp else {
        if let PickEnd::Failed(r) = end {
            rec.reason = Some(format!("pick: {r}"));
        }
        return Ok(false);
    };
    // believed model pose in the TCP frame; refine in hand by ICP on a scan at the lift pose
    let t_lift = ctx.robot.rig.tcp_pose().map_err(|e| MissionError::Stage {
        stage: "pick",
        reason: e.to_string(),
    })?;
    let mut t_tcp_model = g.t_map_tcp_pick.inverse() * t_pick;
    // truth diagnostics (trace only): the held stone's true model pose in the TCP frame
    let trace = mission_sim::field::trace_enabled();
    let truth_tcp_model = ctx
        .world
        .carried
        .zip(inv.truth_stone_model)
        .map(|((_, t), m)| t * m);
    let mut diag = PlaceDiag::default();
    if let Some(tt) = truth_tcp_model {
        diag.in_hand_before = Some(pose_err(&t_tcp_model, &tt));
    }
    let guess = t_lift * t_tcp_model;
    let c = Point3::from(guess.translation.vector);
    let scan = timer.time("in_hand_refine", || {
        ctx.robot.cabin_scan(ctx.world, Some((c, 1.4)))
    })?;
    let scan = crop_sphere(&scan, &c, 1.4);
    // gripper points are already filtered; keep what is above the ground
    let scan: Vec<Point3<f64>> = scan.into_iter().filter(|p| p.z > 0.2).collect();
    if let Some((t, _)) = ctx.robot.relocalize(&inv.samples, &scan, &guess) {
        t_tcp_model = t_lift.inverse() * t;
    }
    if let Some(tt) = truth_tcp_model {
        diag.in_hand_after = Some(pose_err(&t_tcp_model, &tt));
    }
    // place: TCP for the target model pose, approach along the planned direction
    progress.show("build", 0, "transfer + place");
    let t_place = t_target * t_tcp_model.inverse();
    let approach = t_place.rotation * -Vector3::x();
    let pre = Isometry3::from_parts(
        Translation3::from(t_place.translation.vector - approach * 0.5 + Vector3::z() * 0.3),
        t_place.rotation,
    );
    let release = Isometry3::from_parts(
        Translation3::from(t_place.translation.vector + Vector3::z() * 0.02),
        t_place.rotation,
    );
    let moved = timer.time("transfer", || ctx.transfer(&pre)).and_then(|_| {
        timer.time("place", || {
            // stop the stroke where the carried stone first presses into a placed
            // one (load change), instead of shoving the wall aside
            if until_touch {
                // set it on its support: stop the stroke at the first touch (5 mm
                // samples), then lower it until it touches, at most 0.3 m
                ctx.move_until_touch(&[pre, release], 0.005, 0.005)
                    .and_then(|(_, early)| {
                        diag.stroke_early = early;
                        ctx.lower_until_touch(0.3, 0.005, 0.005)
                    })
                    .map(|dz| diag.lowered = Some(dz))
            } else {
                ctx.move_until_contact(&[pre, release], 0.01)
                    .map(|(k, early)| {
                        if early && mission_sim::field::trace_enabled() {
                            eprintln!("[trace] place stroke stopped at contact (sample {k})");
                        }
                        diag.stroke_early = early;
                    })
            }
        })
    });
    if let Err(e) = moved {
        // put it back in the stock field where it came from
        rec.reason = Some(format!("transfer/place: {e}"));
        let back = g.t_map_tcp_pick * Translation3::new(0.0, 0.0, 0.0);
        let back = Isometry3::from_parts(
            Translation3::from(back.translation.vector + Vector3::z() * 0.05),
            back.rotation,
        );
        if set_down(&mut ctx, &back).is_err() {
            rec.reason = Some(format!("transfer/place: {e}; dropped on the way back"));
        }
        let cc = Point3::from((back * t_tcp_model).translation.vector);
        let scan = ctx.robot.local_scan(ctx.world, &cc, 1.5)?;
        if let Some((t, _)) = ctx
            .robot
            .relocalize(&inv.samples, &scan, &(back * t_tcp_model))
        {
            inv.t_map_model = t;
        }
        return Ok(false);
    }
    let true_id = ctx.world.carried.map(|c| c.0);
    let before = true_id.and_then(|id| ctx.world.site.stone_pose(id).ok());
    // the believed model pose at the moment the jaws open
    let t_release_model = ctx
        .robot
        .rig
        .tcp_pose()
        .map_or(*t_target, |h| h * t_tcp_model);
    if trace && let (Some(id), Some(b), Some(m)) = (true_id, before, inv.truth_stone_model) {
        let here = ctx.robot.rig.tcp_pose().unwrap_or(release);
        // where the robot believes the stone is at release vs where it is
        diag.release_vs_plan = Some(pose_err(&(b * m), t_target));
        diag.believed_release_vs_plan = Some(pose_err(&(here * t_tcp_model), t_target));
        diag.drop = release_gap(&ctx.world.site, id).ok();
        // would the true stone rest at the plan? (a fresh site with the true terrain and
        // the true stones within 2.5 m; truth, diagnosis only)
        diag.truth_at_plan = truth_rest_probe(&ctx.world.site, id, &(t_target * m.inverse()));
        diag.truth_at_release = truth_rest_probe(&ctx.world.site, id, &b);
        // and the reconstruction at the plan in the planner's physics on the believed wall
        if let Some((terrain, wcfg)) = rest_starts {
            let r = rest_start_poses(terrain, placed, inv, t_target, wcfg);
            diag.recon_at_plan = r.first().map(|p| pose_err(p, t_target));
        }
        // the lowest point of the reconstruction and of the true mesh at the planned pose
        if let Some(st) = ctx.world.site.stones().get(id.0) {
            let t_stone = t_target * m.inverse();
            let low_true = st.mesh.vertices.iter().map(|p| (t_stone * p).z);
            let low_rec = inv.mesh.vertices.iter().map(|p| (t_target * p).z);
            diag.bottom_bulge = Some(
                low_true.fold(f64::INFINITY, f64::min) - low_rec.fold(f64::INFINITY, f64::min),
            );
        }
    }
    ctx.world.release().map_err(|e| MissionError::Stage {
        stage: "release",
        reason: e.to_string(),
    })?;
    // back out along the approach from wherever the stroke stopped
    let here = ctx.robot.rig.tcp_pose().unwrap_or(release);
    let back = here * Translation3::new(0.8, 0.0, 0.0);
    let _ = ctx.plan_and_move(&[here, back], true);
    timer.time("settle", || {
        mission_sim::field::settle_traced(&mut ctx.world.site, "placed")
    });
    if let (Some(id), Some(b)) = (true_id, before)
        && let Ok(a) = ctx.world.site.stone_pose(id)
    {
        rec.settle_displacement_m = Some((a.translation.vector - b.translation.vector).norm());
        if let Some(m) = inv.truth_stone_model {
            diag.settled_vs_plan = Some(pose_err(&(a * m), t_target));
            diag.settled_vs_release = Some(pose_err(&(a * m), &(b * m)));
        }
    }
    // rescan and refine
    progress.show("build", 0, "rescan + ICP");
    let rays = timer.time("rescan", || ctx.robot.local_scan_rays(ctx.world, &tc, 1.6))?;
    let scan: Vec<Point3<f64>> = rays.iter().flat_map(|(_, p)| p.iter().copied()).collect();
    let mut refined = *t_target;
    let mut refined_ok = false;
    // the stone's own points: ground and neighbours cut (else ICP pairs the model's bottom
    // and sides with them and pulls it into the terrain and the wall)
    let own = match own_points {
        Some(terrain) => placed_stone_points(&scan, terrain, &models, 0.05, 0.04),
        None => scan.clone(),
    };
    let fit = match (rest_starts, multistart) {
        (Some((terrain, wcfg)), _) => {
            let starts = timer.time("rest_starts", || {
                rest_start_poses(terrain, placed, inv, &t_release_model, wcfg)
            });
            let truth_now = true_id
                .zip(inv.truth_stone_model)
                .and_then(|(id, m)| ctx.world.site.stone_pose(id).ok().map(|a| a * m));
            let mut all = vec![*t_target];
            all.extend(starts);
            select_fit(
                &ctx.robot.icp,
                &inv.samples,
                &own,
                &rays,
                terrain,
                &all,
                truth_now.as_ref().filter(|_| trace),
            )
        }
        (None, Some(terrain)) => {
            ctx.robot
                .relocalize_multistart(&inv.samples, &own, t_target, |t| {
                    let pts: Vec<Point3<f64>> = inv.samples.iter().map(|p| t * p).collect();
                    terrain_penetration(&pts, terrain) < 0.05
                })
        }
        (None, None) => ctx.robot.relocalize(&inv.samples, &own, t_target),
    };
    if let Some((t, _)) = fit {
        refined = t;
        refined_ok = true;
    } else {
        rec.reason = Some("ICP refinement of the placed pose failed; planned pose kept".into());
    }
    if trace {
        if let (Some(id), Some(m)) = (true_id, inv.truth_stone_model)
            && let Ok(a) = ctx.world.site.stone_pose(id)
        {
            diag.icp_vs_truth = Some(pose_err(&refined, &(a * m)));
            if let (Some((terrain, _)), Some(st)) = (rest_starts, ctx.world.site.stones().get(id.0))
            {
                let v: Vec<Point3<f64>> = st.mesh.vertices.iter().map(|p| a * p).collect();
                diag.truth_in_terrain_map = Some(terrain_penetration(&v, terrain));
            }
        }
        eprintln!("[trace] place-diag inv{}: {}", inv.id, diag.line());
    }
    ctx.robot.map.retain(|p| (p - tc).norm() > 1.2);
    ctx.robot.map.extend(scan);
    inv.t_map_model = refined;
    // no refinement, no measurement: the deviation stays unknown (not 0)
    if refined_ok {
        rec.refined_pose = Some(pose7(&refined));
        rec.placement_deviation_m =
            Some((refined.translation.vector - t_target.translation.vector).norm());
    }
    Ok(true)
}

/// Truth diagnostics of one placement, printed with `MISSION_SIM_TRACE` (the robot side
/// never reads them): pose errors as (translation m, rotation deg) of the model frame.
#[derive(Default)]
struct PlaceDiag {
    /// Believed vs true model pose in the TCP frame after the pick (pick-time estimate and
    /// grasp push), before the in-hand refinement.
    in_hand_before: Option<(f64, f64)>,
    /// The same after the in-hand ICP refinement.
    in_hand_after: Option<(f64, f64)>,
    /// True model pose at the moment the jaws open vs the plan.
    release_vs_plan: Option<(f64, f64)>,
    /// Believed model pose at the moment the jaws open vs the plan (stroke stop only).
    believed_release_vs_plan: Option<(f64, f64)>,
    /// Whether the place stroke stopped at contact.
    stroke_early: bool,
    /// How far the stone was lowered after the stroke until it touched (m).
    lowered: Option<f64>,
    /// The true stone released exactly at the planned pose in a fresh truth site: how far
    /// it moves while settling.
    truth_at_plan: Option<(f64, f64)>,
    /// The same from its true pose at release.
    truth_at_release: Option<(f64, f64)>,
    /// How far the reconstruction reaches below the true mesh at the planned pose (m; > 0:
    /// the model the planner set down has a bottom the stone does not).
    bottom_bulge: Option<f64>,
    /// The true mesh at its settled true pose: how deep it sinks into the terrain map (m).
    truth_in_terrain_map: Option<f64>,
    /// The reconstruction released at the planned pose on the believed wall in the
    /// planner's physics (1.5 s): how far it moves.
    recon_at_plan: Option<(f64, f64)>,
    /// The gap under the true stone at release: (to the terrain, to another stone), m.
    drop: Option<(f64, f64)>,
    /// True settled model pose vs the plan.
    settled_vs_plan: Option<(f64, f64)>,
    /// True settled model pose vs the true pose at release (the tip).
    settled_vs_release: Option<(f64, f64)>,
    /// ICP-refined vs true settled model pose.
    icp_vs_truth: Option<(f64, f64)>,
}

impl PlaceDiag {
    fn line(&self) -> String {
        let f = |x: Option<(f64, f64)>| {
            x.map_or("-".to_string(), |(t, r)| format!("{t:.3} m {r:.1} deg"))
        };
        let d = self
            .drop
            .map_or("-".to_string(), |(a, b)| format!("{a:.3}/{b:.3} m"));
        format!(
            "in-hand before {} after {}; release vs plan {} (believed {}, stroke early {}, lowered {}); gap terrain/stone {d}; settled vs plan {} vs release {}; ICP vs truth {}; probes: truth at plan moves {}, truth at release {}, recon at plan (planner physics) {}; recon below truth at plan {}; true mesh in terrain map {}",
            f(self.in_hand_before),
            f(self.in_hand_after),
            f(self.release_vs_plan),
            f(self.believed_release_vs_plan),
            self.stroke_early,
            self.lowered
                .map_or("-".to_string(), |z| format!("{z:.3} m")),
            f(self.settled_vs_plan),
            f(self.settled_vs_release),
            f(self.icp_vs_truth),
            f(self.truth_at_plan),
            f(self.truth_at_release),
            f(self.recon_at_plan),
            self.bottom_bulge
                .map_or("-".to_string(), |z| format!("{z:.3} m")),
            self.truth_in_terrain_map
                .map_or("-".to_string(), |z| format!("{z:.3} m")),
        )
    }
}

/// The poses a placed stone's reconstruction comes to rest in when released at
/// `t_release` (and tilted ±6° about the world x and y axes, 1 cm higher) on the believed
/// wall (placed stones within 2.5 m and the terrain map) in the planner's physics
/// (`settle_wall`, 1.5 s); near-duplicates (within 3 cm and 5°) dropped. A settle that
/// fails is skipped.
fn rest_start_poses(
    terrain: &ElevationMap,
    placed: &[InventoryStone],
    inv: &InventoryStone,
    t_release: &Isometry3<f64>,
    wcfg: &WallConfig,
) -> Vec<Isometry3<f64>> {
    let c = t_release.translation.vector;
    let near: Vec<PlacedWallStone> = placed
        .iter()
        .filter(|s| (s.t_map_model.translation.vector - c).norm() < 2.5)
        .map(|s| PlacedWallStone {
            stone: s.wall_stone.clone(),
            t_world_stone: s.t_map_model,
        })
        .collect();
    rest_poses(terrain, &near, &inv.wall_stone, t_release, wcfg)
}

/// The poses `stone` comes to rest in when released at `t_release` (model frame = the
/// stone's mesh frame), and tilted ±6° about the world x and y axes, 1 cm higher, on
/// `placed` and `terrain` in the planner's physics (`settle_wall`, 1.5 s; every stone
/// dynamic); near-duplicates (within 3 cm and 5°) dropped, failed settles skipped. The
/// starts for [`select_fit`] after a release.
pub fn rest_poses(
    terrain: &ElevationMap,
    near: &[PlacedWallStone],
    stone: &WallStone,
    t_release: &Isometry3<f64>,
    wcfg: &WallConfig,
) -> Vec<Isometry3<f64>> {
    let c = t_release.translation.vector;
    let tilt = 6f64.to_radians();
    let tilts = [
        (Vector3::x_axis(), 0.0),
        (Vector3::x_axis(), tilt),
        (Vector3::x_axis(), -tilt),
        (Vector3::y_axis(), tilt),
        (Vector3::y_axis(), -tilt),
    ];
    let mut out: Vec<Isometry3<f64>> = Vec::new();
    for (axis, a) in tilts {
        let t = Isometry3::from_parts(
            Translation3::from(c + Vector3::z() * 0.01),
            UnitQuaternion::from_axis_angle(&axis, a) * t_release.rotation,
        );
        let mut ab = AsBuilt {
            terrain: terrain.clone(),
            placed: near.to_vec(),
        };
        ab.placed.push(PlacedWallStone {
            stone: stone.clone(),
            t_world_stone: t,
        });
        let Ok(st) = drystone_planner::wall::settle_wall(&ab, wcfg, 1.5) else {
            continue;
        };
        let Some(rest) = st.poses.last() else {
            continue;
        };
        let dup = out.iter().any(|o| {
            let (dt, dr) = pose_err(o, rest);
            dt < 0.03 && dr < 5.0
        });
        if !dup {
            out.push(*rest);
        }
    }
    out
}

/// ICP from each of `starts` (the first is the planned pose). Of the fits whose model
/// sinks < 15 cm into the terrain map (a sanity bound only: on dev seed 5 the fit 1.5 cm /
/// 0.9° from the truth sank 10.7 cm, as the reconstruction reaches below the stone), those
/// whose free-space violation (the fraction of its surface points in space the rays saw
/// free, [`mission_sim::field::free_space_violation`]) is within 0.05 of the smallest are
/// kept, and of them the lowest RMSE wins. (A relative bound: on the dev seeds the fits
/// near the truth violated 0.07–0.13, those tipped 70°–130° off 0.24–0.28.) With `truth`
/// (trace only) every start's fit is printed against the truth. `None` when no start
/// gives a fit.
pub fn select_fit(
    icp: &mission_sim::adapters::IcpAlign,
    samples: &[Point3<f64>],
    own: &[Point3<f64>],
    rays: &[mission_sim::field::ScanRays],
    terrain: &ElevationMap,
    starts: &[Isometry3<f64>],
    truth: Option<&Isometry3<f64>>,
) -> Option<(Isometry3<f64>, f64)> {
    // (pose, rmse, free-space violation)
    let mut fits: Vec<(Isometry3<f64>, f64, f64)> = Vec::new();
    for (k, start) in starts.iter().enumerate() {
        let Some((t, rmse)) = mission_sim::field::relocalize_with(icp, samples, own, start) else {
            if let Some(tt) = truth {
                let (a, b) = pose_err(start, tt);
                eprintln!("[trace] rest-start {k}: start vs truth {a:.3} m {b:.1} deg; no fit");
            }
            continue;
        };
        let pts: Vec<Point3<f64>> = samples.iter().map(|p| t * p).collect();
        let pen = terrain_penetration(&pts, terrain);
        let (free, n) =
            mission_sim::field::free_space_violation(rays, &pts, 0.5f64.to_radians(), 0.05);
        // too few points tested: no evidence against it
        let free = if n < 20 { 0.0 } else { free };
        if let Some(tt) = truth {
            let (a, b) = pose_err(start, tt);
            let (c, d) = pose_err(&t, tt);
            eprintln!(
                "[trace] rest-start {k}: start vs truth {a:.3} m {b:.1} deg; fit vs truth {c:.3} m {d:.1} deg, rmse {rmse:.4}, terrain {pen:.3} m, free-space {free:.3} of {n}"
            );
        }
        if pen < 0.15 {
            fits.push((t, rmse, free));
        }
    }
    let least = fits.iter().map(|f| f.2).fold(f64::INFINITY, f64::min);
    fits.into_iter()
        .filter(|f| f.2 <= least + 0.05)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(t, rmse, _)| (t, rmse))
}

/// Truth diagnostic: a fresh site with the same parameters (the true terrain) and the true
/// stones within 2.5 m of `t_world_stone` at their current poses, stone `id` added at
/// `t_world_stone` and settled (the missions' still window); how far it moved.
fn truth_rest_probe(
    site: &Site,
    id: StoneId,
    t_world_stone: &Isometry3<f64>,
) -> Option<(f64, f64)> {
    let mut probe = Site::new(site.params().clone()).ok()?;
    let c = t_world_stone.translation.vector;
    let as_stone = |s: &mission_sim::site::SiteStone| mission_sim::stones::Stone {
        mesh: s.mesh.clone(),
        mass: s.mass,
        principal_extents: Vector3::zeros(),
    };
    for (k, s) in site.stones().iter().enumerate() {
        if k == id.0 {
            continue;
        }
        let Ok(t) = site.stone_pose(StoneId(k)) else {
            continue;
        };
        if (t.translation.vector - c).norm() < 2.5 {
            probe.add_stone(&s.name, &as_stone(s), &t).ok()?;
        }
    }
    let me = site.stones().get(id.0)?;
    let k = probe
        .add_stone(&me.name, &as_stone(me), t_world_stone)
        .ok()?;
    probe.settle_still(&StillParams::default());
    probe
        .stone_pose(k)
        .ok()
        .map(|a| pose_err(&a, t_world_stone))
}

/// Translation (m) and rotation (deg) between two poses.
fn pose_err(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation).to_degrees(),
    )
}

/// Truth diagnostic: the vertical gap under a stone at its current pose, to the terrain
/// (its exact mesh's vertices over the terrain's heights; negative when it is in the
/// ground) and to the other stones (the smallest downward shift, 5 mm steps up to 0.6 m,
/// at which its collider touches one; 0 when it already does, 0.6 when none is below).
fn release_gap(site: &Site, id: StoneId) -> Result<(f64, f64), mission_sim::SimError> {
    let t = site.stone_pose(id)?;
    let terrain = site.stones().get(id.0).map_or(f64::INFINITY, |s| {
        s.mesh
            .vertices
            .iter()
            .map(|p| t * p)
            .filter_map(|q| site.terrain().height_at(q.x, q.y).map(|h| q.z - h))
            .fold(f64::INFINITY, f64::min)
    });
    let mut stone = 0.6;
    for k in 0..=120 {
        let dz = k as f64 * 0.005;
        if site.stone_penetration_shifted(id, &(-Vector3::z() * dz))? > 0.0 {
            stone = dz;
            break;
        }
    }
    Ok((terrain, stone))
}

/// Samples both goal faces on a (u, z) grid and measures, by ray casts against the site's
/// stones (truth), how far the as-built surface is from the target face.
pub fn face_grids(site: &Site, target: &WallTarget, cell: f64) -> Vec<ElevationGrid> {
    let mut out = Vec::new();
    for f in &target.faces {
        let nx = (((f.u_range.1 - f.u_range.0) / cell).floor() as usize).max(1);
        let nz = (((f.z_range.1 - f.z_range.0) / cell).floor() as usize).max(1);
        let mut values = vec![None; nx * nz];
        for j in 0..nz {
            for i in 0..nx {
                let u = f.u_range.0 + (i as f64 + 0.5) * cell;
                let z = f.z_range.0 + (j as f64 + 0.5) * cell;
                let Some(p) = f.point_at(u, z) else { continue };
                let o = p + f.normal * 1.0;
                if let Ok(Some(h)) = site.raycast_solids(&o, &-f.normal, 1.6)
                    && matches!(h.target, HitTarget::Stone(_))
                {
                    values[j * nx + i] = Some(1.0 - h.distance);
                }
            }
        }
        out.push(ElevationGrid {
            nx,
            nz,
            cell,
            values,
        });
    }
    while out.len() < 2 {
        out.push(ElevationGrid {
            nx: 1,
            nz: 1,
            cell,
            values: vec![None],
        });
    }
    out
}
