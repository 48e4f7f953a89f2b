//! Diagnosis of the build phase: a wall-planner request of the mission written to a JSON
//! file and replayed offline (`cargo run --release -p wall_mission --example plan_replay
//! -- FILE`).
//!
//! The mission writes a request when `WALL_MISSION_DUMP_PLAN=DIR` is set and a call of
//! [`drystone_planner::wall::plan_next_stone`] finds no solution. Besides what the robot
//! gave the planner (the terrain map from its LiDAR map, the placed stones' reconstructed
//! meshes at their believed poses, the inventory's reconstructions), the file holds the
//! simulator's truth for the same things (true meshes in the same model frames, true
//! poses, the site's terrain at the same map nodes). The truth is only there to find out
//! which of the robot's inputs makes the planner fail; the mission never plans on it.

use drystone_planner::mesh::StoneMesh;
use drystone_planner::wall::{AsBuilt, ElevationMap, PlacedWallStone, WallConfig, WallStone};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::MissionError;

/// A triangle mesh in a dump.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DumpMesh {
    /// Vertices (m).
    pub vertices: Vec<[f64; 3]>,
    /// Triangles (vertex indices, outward).
    pub triangles: Vec<[u32; 3]>,
}

impl DumpMesh {
    /// From vertices and triangles.
    pub fn from_parts(vertices: &[Point3<f64>], triangles: &[[u32; 3]]) -> Self {
        DumpMesh {
            vertices: vertices.iter().map(|p| [p.x, p.y, p.z]).collect(),
            triangles: triangles.to_vec(),
        }
    }

    /// Vertices as points.
    pub fn points(&self) -> Vec<Point3<f64>> {
        self.vertices
            .iter()
            .map(|v| Point3::new(v[0], v[1], v[2]))
            .collect()
    }

    /// As a planner mesh.
    ///
    /// # Errors
    /// The planner's mesh check (empty, bad indices).
    pub fn stone_mesh(&self) -> Result<StoneMesh, MissionError> {
        StoneMesh::new(self.points(), self.triangles.clone())
            .map_err(|e| MissionError::Input(format!("dumped mesh: {e}")))
    }
}

/// One stone of a dump: placed (pose = believed pose in the wall) or in the inventory
/// (pose = believed pose in the stock field).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DumpStone {
    /// Inventory id (`inv<k>`).
    pub id: String,
    /// The reconstruction the robot built, in its model frame (origin at its CoM).
    pub believed: DumpMesh,
    /// Believed pose of the model frame, (x, y, z, qx, qy, qz, qw).
    pub t_world_believed: [f64; 7],
    /// The simulated stone's exact mesh in the same model frame (as far as the inventory
    /// ICP registered the model to the stone), if known.
    pub truth: Option<DumpMesh>,
    /// True pose of the model frame (simulator), if known.
    pub t_world_truth: Option<[f64; 7]>,
    /// Whether the stone was anchored (a fixed body in the planner's simulations) when
    /// the request was made; `None` in dumps written before session 22.
    #[serde(default)]
    pub anchored: Option<bool>,
}

/// The elevation map of a dump.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DumpMap {
    /// x of node column 0 (m).
    pub x0: f64,
    /// y of node row 0 (m).
    pub y0: f64,
    /// Node spacing (m).
    pub cell: f64,
    /// Node columns.
    pub nx: usize,
    /// Node rows.
    pub ny: usize,
    /// Heights, row-major (`ix + nx·iy`).
    pub heights: Vec<f64>,
}

impl DumpMap {
    /// From a planner map.
    pub fn of(m: &ElevationMap) -> Self {
        DumpMap {
            x0: m.x0,
            y0: m.y0,
            cell: m.cell,
            nx: m.nx,
            ny: m.ny,
            heights: m.heights.clone(),
        }
    }

    /// The planner map, with `heights` replaced when given.
    ///
    /// # Errors
    /// The planner's map check (sizes, non-finite heights).
    pub fn map(&self, heights: Option<&[f64]>) -> Result<ElevationMap, MissionError> {
        ElevationMap::new(
            self.x0,
            self.y0,
            self.cell,
            self.nx,
            self.ny,
            heights.map_or_else(|| self.heights.clone(), <[f64]>::to_vec),
        )
        .map_err(|e| MissionError::Input(format!("dumped terrain: {e}")))
    }
}

/// A failing planner request of the mission.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PlanDump {
    /// The planner's reason for finding no solution in the mission.
    pub reason: String,
    /// Inventory size at the call.
    pub inventory: usize,
    /// The target mesh (closed, site frame).
    pub target: DumpMesh,
    /// The terrain map the mission built from its LiDAR map.
    pub terrain: DumpMap,
    /// The site's true terrain at the same nodes (`None` where off the site).
    pub terrain_truth: Vec<Option<f64>>,
    /// The mission's `max_physics_candidates`.
    pub max_physics_candidates: usize,
    /// The mission's `w_rotation`.
    pub w_rotation: f64,
    /// The mission's `wall_check_budget` (`None` in dumps written before session 22).
    #[serde(default)]
    pub wall_check_budget: Option<usize>,
    /// The mission's `settle_as_built` (`None` in dumps written before session 22).
    #[serde(default)]
    pub settle_as_built: Option<bool>,
    /// The mission's `max_tilt` (rad; `None` in dumps written before session 22).
    #[serde(default)]
    pub max_tilt: Option<f64>,
    /// The mission's `w_tilt` (`None` in dumps written before session 22).
    #[serde(default)]
    pub w_tilt: Option<f64>,
    /// The mission's `planner_physics_tolerance` (m; `None` in dumps written before
    /// session 34, which used the full hull).
    #[serde(default)]
    pub physics_tolerance: Option<f64>,
    /// The placed stones.
    pub placed: Vec<DumpStone>,
    /// The inventory passed to the planner.
    pub stones: Vec<DumpStone>,
}

/// Which inputs of a dumped request a replay takes from the truth.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReplayInputs {
    /// True meshes of the placed stones, at their true poses, instead of the
    /// reconstructions at the believed poses.
    pub truth_placed: bool,
    /// True meshes of the inventory stones instead of the reconstructions.
    pub truth_inventory: bool,
    /// Taubin smoothing iterations applied to the reconstructions (0 = none; see
    /// [`mission_sim::mesh::Mesh::taubin_smoothed`], λ 0.5, μ −0.53).
    pub smooth: usize,
    /// The site's terrain instead of the LiDAR terrain map.
    pub truth_ground: bool,
    /// The convex hulls of the reconstructions instead of the reconstructions.
    pub hulls: bool,
    /// The placed stones' reconstructions (as the robot built them) at their true poses
    /// instead of their believed ones: separates the pose error of the as-built state
    /// from its mesh error.
    pub truth_placed_poses: bool,
    /// Anchoring of the placed stones: `None` = as the dump says (not anchored in dumps
    /// written before session 22), `Some(true)` = every placed stone anchored (the
    /// mission's default `--anchor all`), `Some(false)` = none.
    pub anchor: Option<bool>,
    /// Leave out the placed stones whose believed pose is farther than this (m) from
    /// their true pose (stones that fell or were pushed away while the mission still
    /// believes them in place; diagnosis only, it needs the truth).
    pub drop_moved: Option<f64>,
    /// Leave out the placed stone with this index in the dump (a control for
    /// `drop_moved`: any one stone less).
    pub drop_index: Option<usize>,
    /// The physics shapes' tolerance (m; 0 = the full hull) instead of the dump's
    /// (session 34; see `WallMissionConfig::planner_physics_tolerance`).
    pub physics_tolerance: Option<f64>,
}

/// A pose from (x, y, z, qx, qy, qz, qw).
pub fn iso7(p: &[f64; 7]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(p[6], p[3], p[4], p[5])),
    )
}

impl PlanDump {
    /// The mission's planner configuration at the call (the planner's defaults with the
    /// mission's overrides that the dump holds).
    pub fn mission_config(&self) -> WallConfig {
        let d = WallConfig::default();
        WallConfig {
            max_physics_candidates: self.max_physics_candidates,
            w_rotation: self.w_rotation,
            wall_check_budget: self.wall_check_budget.unwrap_or(d.wall_check_budget),
            settle_as_built: self.settle_as_built.unwrap_or(d.settle_as_built),
            max_tilt: self.max_tilt.unwrap_or(d.max_tilt),
            w_tilt: self.w_tilt.unwrap_or(d.w_tilt),
            // session 25: the mission pins the planner's drop fallback off (its default)
            drop_fallback: 0,
            ..d
        }
    }

    /// Builds the planner inputs (as-built state and inventory) of the request, with the
    /// ingredients `inputs` names taken from the truth. Stones the planner rejects are
    /// left out and listed in the returned notes.
    ///
    /// # Errors
    /// A malformed dump, or truth asked for but missing.
    pub fn request(
        &self,
        inputs: ReplayInputs,
    ) -> Result<(AsBuilt, Vec<WallStone>, Vec<String>), MissionError> {
        let mut notes = Vec::new();
        let heights: Option<Vec<f64>> = if inputs.truth_ground {
            Some(
                self.terrain_truth
                    .iter()
                    .zip(&self.terrain.heights)
                    .map(|(t, m)| t.unwrap_or(*m))
                    .collect(),
            )
        } else {
            None
        };
        let terrain = self.terrain.map(heights.as_deref())?;
        let stone = |d: &DumpStone,
                     truth: bool,
                     truth_pose: bool,
                     anchored: bool|
         -> Result<(WallStone, Isometry3<f64>), String> {
            let (mesh, pose) = if truth {
                match (&d.truth, &d.t_world_truth) {
                    (Some(m), Some(p)) => (m, *p),
                    _ => return Err(format!("{}: no truth in the dump", d.id)),
                }
            } else if truth_pose {
                match &d.t_world_truth {
                    Some(p) => (&d.believed, *p),
                    None => return Err(format!("{}: no true pose in the dump", d.id)),
                }
            } else {
                (&d.believed, d.t_world_believed)
            };
            let mut m = mesh.stone_mesh().map_err(|e| e.to_string())?;
            if inputs.smooth > 0 && !truth {
                let s = mission_sim::mesh::Mesh {
                    vertices: m.vertices.clone(),
                    triangles: m.triangles.clone(),
                }
                .taubin_smoothed(inputs.smooth, 0.5, -0.53);
                m = StoneMesh::new(s.vertices, s.triangles).map_err(|e| e.to_string())?;
            }
            if inputs.hulls {
                let hull = mission_sim::mesh::Mesh::convex_hull(&m.vertices)
                    .map_err(|e| format!("{}: hull: {e}", d.id))?;
                m = StoneMesh::new(hull.vertices, hull.triangles).map_err(|e| e.to_string())?;
            }
            let mut w = WallStone::new(d.id.clone(), &m, crate::DENSITY)
                .map_err(|e| format!("{}: {e}", d.id))?
                .anchored(anchored);
            let tol = inputs
                .physics_tolerance
                .or(self.physics_tolerance)
                .unwrap_or(0.0);
            if tol > 0.0 {
                w = w
                    .with_physics_tolerance(tol)
                    .map_err(|e| format!("{}: {e}", d.id))?;
            }
            let t = iso7(&pose);
            w.current_orientation = Some(t.rotation);
            Ok((w, t))
        };
        let mut placed = Vec::new();
        for (k, d) in self.placed.iter().enumerate() {
            if inputs.drop_index == Some(k) {
                notes.push(format!("placed stone left out: {} (by index)", d.id));
                continue;
            }
            if let (Some(max), Some(t)) = (inputs.drop_moved, &d.t_world_truth) {
                let b = &d.t_world_believed;
                let off =
                    ((b[0] - t[0]).powi(2) + (b[1] - t[1]).powi(2) + (b[2] - t[2]).powi(2)).sqrt();
                if off > max {
                    notes.push(format!(
                        "placed stone left out: {} is {off:.2} m from its believed pose",
                        d.id
                    ));
                    continue;
                }
            }
            let anchored = inputs.anchor.unwrap_or(d.anchored.unwrap_or(false));
            match stone(d, inputs.truth_placed, inputs.truth_placed_poses, anchored) {
                Ok((w, t)) => placed.push(PlacedWallStone {
                    stone: w,
                    t_world_stone: t,
                }),
                Err(e) => notes.push(format!("placed stone left out: {e}")),
            }
        }
        let mut stones = Vec::new();
        for d in &self.stones {
            match stone(d, inputs.truth_inventory, false, false) {
                Ok((w, _)) => stones.push(w),
                Err(e) => notes.push(format!("inventory stone left out: {e}")),
            }
        }
        Ok((AsBuilt { terrain, placed }, stones, notes))
    }
}
