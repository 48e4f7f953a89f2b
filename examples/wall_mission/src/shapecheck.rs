//! (session 26) The plan's shape check (`--plan-shape-check B`): is the planned pose still
//! at rest for a plausible stone that differs from the reconstruction where the spin scan
//! measured nothing?
//!
//! Session 26's trace probes ([`crate::planprobe`]) found that the planner's physics with the
//! TRUE mesh on the believed wall reproduces how the true stone moves at the plan, while
//! the reconstruction there stands: the difference is the reconstruction's shape, largest
//! at the bottom the spin scan did not see (the hull clip cuts across it; the true stone
//! reached up to 0.145 m lower). This check builds a pessimistic variant of the
//! reconstruction: every vertex farther than `measured_radius` from the measured points is
//! pushed outward along its normal by `min(bulge, slope · (distance − measured_radius))`, a
//! dome over each unmeasured patch that continues the stone past what was seen, and settles
//! the variant released at the plan on the believed wall in the planner's physics. A plan
//! whose variant moves more than `max_move` or turns more than `max_turn_deg` is set aside
//! (the mission's set-aside of `--max-unmeasured-support`). Only the robot's data is read.

use drystone_planner::mesh::StoneMesh;
use drystone_planner::wall::{AsBuilt, PlacedWallStone, WallConfig, WallStone};
use nalgebra::{Isometry3, Point3, Vector3};

/// Parameters of the shape check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapeCheckParams {
    /// Largest outward push of unmeasured surface, m.
    pub bulge: f64,
    /// Push per metre of distance beyond `measured_radius` (the dome's slope).
    pub slope: f64,
    /// Surface within this distance (m) of a measured point counts as measured.
    pub measured_radius: f64,
    /// A variant that moves farther than this (m) fails the check.
    pub max_move: f64,
    /// A variant that turns more than this (deg) fails the check.
    pub max_turn_deg: f64,
    /// Simulated time of the settle, s.
    pub seconds: f64,
}

impl Default for ShapeCheckParams {
    /// bulge 0.05 m, slope 0.5, measured radius 0.06 m (the unmeasured-support check's), move
    /// 0.10 m, turn 15°, 1.5 s (the rest-start settle's).
    fn default() -> Self {
        ShapeCheckParams {
            bulge: 0.05,
            slope: 0.5,
            measured_radius: 0.06,
            max_move: 0.10,
            max_turn_deg: 15.0,
            seconds: 1.5,
        }
    }
}

/// The pessimistic variant of a model-frame mesh: vertices farther than
/// `p.measured_radius` from every point of `measured` pushed outward along their
/// area-weighted normals ([`StoneMesh::vertex_normals`]; a vertex without one stays) by
/// `min(p.bulge, p.slope · (distance − p.measured_radius))`; triangles unchanged.
///
/// # Errors
/// No measured points (nothing to tell measured surface from unmeasured).
pub fn bulge_unmeasured(
    mesh: &StoneMesh,
    measured: &[Point3<f64>],
    p: &ShapeCheckParams,
) -> Result<Vec<Point3<f64>>, String> {
    let tree = icp_slam::PointTree::new(measured).map_err(|e| format!("measured points: {e}"))?;
    let normals = mesh.vertex_normals(Vector3::zeros());
    Ok(mesh
        .vertices
        .iter()
        .zip(&normals)
        .map(|(v, n)| {
            let d = tree.nearest(v).1.sqrt();
            let push = (p.slope * (d - p.measured_radius)).clamp(0.0, p.bulge);
            v + n * push
        })
        .collect())
}

/// What the shape check found for one plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapeVerdict {
    /// How far the variant moved (m) and turned (deg) from the plan.
    pub moved: (f64, f64),
    /// Vertices of the reconstruction that were pushed (unmeasured).
    pub pushed: usize,
    /// Whether it moved or turned more than the limits.
    pub fails: bool,
}

/// The shape check of a plan: `stone` (the planner's stone, mesh frame = model frame) planned
/// at `t_world_stone` (mesh-frame pose) on `as_built`; `measured` are the spin-scan points in
/// the model frame. The variant ([`bulge_unmeasured`]) is released at the plan raised by
/// `p.bulge` + 5 mm (its bulge would otherwise start inside the support) among the placed
/// stones within 2.5 m on the terrain map and settled for `p.seconds` in the planner's
/// physics ([`drystone_planner::wall::settle_wall`]); moved and turned are measured from the
/// plan.
///
/// # Errors
/// No measured points, a variant the planner rejects, or a failed settle.
pub fn plan_shape_check(
    stone: &WallStone,
    measured: &[Point3<f64>],
    t_world_stone: &Isometry3<f64>,
    as_built: &AsBuilt,
    wcfg: &WallConfig,
    p: &ShapeCheckParams,
) -> Result<ShapeVerdict, String> {
    let m = stone.mesh();
    let moved_v = bulge_unmeasured(m, measured, p)?;
    let pushed = moved_v
        .iter()
        .zip(&m.vertices)
        .filter(|(a, b)| (*a - *b).norm() > 1e-9)
        .count();
    let sm = StoneMesh::new(moved_v, m.triangles.clone())
        .map_err(|e| format!("shape-check variant: {e}"))?;
    let ws = WallStone::new("shape-check", &sm, crate::DENSITY)
        .map_err(|e| format!("shape-check variant: {e}"))?;
    let c = t_world_stone.translation.vector;
    let mut ab = AsBuilt {
        terrain: as_built.terrain.clone(),
        placed: as_built
            .placed
            .iter()
            .filter(|s| (s.t_world_stone.translation.vector - c).norm() < 2.5)
            .cloned()
            .collect(),
    };
    let lift = Isometry3::translation(0.0, 0.0, p.bulge + 0.005);
    ab.placed.push(PlacedWallStone {
        stone: ws,
        t_world_stone: lift * t_world_stone,
    });
    let st = drystone_planner::wall::settle_wall(&ab, wcfg, p.seconds)
        .map_err(|e| format!("shape-check settle: {e}"))?;
    let rest = st
        .poses
        .last()
        .ok_or_else(|| "shape-check settle: no pose".to_string())?;
    let moved = crate::place::pose_err(rest, t_world_stone);
    Ok(ShapeVerdict {
        moved,
        pushed,
        fails: moved.0 > p.max_move || moved.1 > p.max_turn_deg,
    })
}
