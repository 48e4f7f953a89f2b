//! Diagnosis: plan-request dumps, start penetrations and outcome summaries (trace output, not
//! decisions).

use std::path::Path;

use drystone_planner::mesh::StoneMesh;
use drystone_planner::wall::{AsBuilt, ElevationMap, WallConfig, WallStone};
use mission_sim::mesh::Mesh;
use mission_sim::report::Report;
use mission_sim::site::Site;
use nalgebra::{Isometry3, Point3, Vector3};

use crate::{InventoryStone, find_stone, replay};
use mission_sim::field::pose7;

/// Writes a failing wall-planner request (with the simulator's truth beside it, for the
/// offline diagnosis only; see [`replay`]) to `dir/plan-NNN.json`; returns the path or
/// why it could not be written.
#[allow(clippy::too_many_arguments)]
pub(crate) fn dump_plan_request(
    dir: &Path,
    target_mesh: &Mesh,
    terrain: &ElevationMap,
    site: &Site,
    report: &Report,
    placed: &[InventoryStone],
    inventory: &[InventoryStone],
    wcfg: &WallConfig,
    physics_tolerance: f64,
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
            anchored: Some(s.wall_stone.is_anchored()),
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
        wall_check_budget: Some(wcfg.wall_check_budget),
        settle_as_built: Some(wcfg.settle_as_built),
        max_tilt: Some(wcfg.max_tilt),
        w_tilt: Some(wcfg.w_tilt),
        physics_tolerance: Some(physics_tolerance),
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

/// How one placed stone of the believed wall stands in the planner's physics (session 18,
/// [`wall_alone_diagnosis`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlacedStoneDiag {
    /// Index in the placed list.
    pub index: usize,
    /// Displacement of its centre of mass when the believed wall settles alone (m).
    pub moved: f64,
    /// Deepest penetration of its physics hull's surface points below the terrain map (m).
    pub terrain_penetration: f64,
    /// Height of its lowest hull surface point above the terrain map (m; negative = below).
    pub lowest_above_terrain: f64,
    /// Deepest penetration of its hull's surface points into another placed stone's hull,
    /// or of that hull's surface points into its own (m).
    pub neighbour_penetration: f64,
    /// The placed stone of that deepest penetration.
    pub deepest_neighbour: Option<usize>,
    /// Whether the stone is anchored in the planner's simulations.
    pub anchored: bool,
}

/// The believed wall settled alone for `seconds` in the planner's physics (anchored stones
/// fixed) and, for every placed stone, how far it moved and how deep its physics hull
/// starts inside the terrain map and its neighbours' hulls: which stones move, and whether
/// they start interpenetrating. `None` when the settle fails (degenerate terrain).
pub fn wall_alone_diagnosis(
    as_built: &AsBuilt,
    wcfg: &WallConfig,
    seconds: f64,
) -> Option<Vec<PlacedStoneDiag>> {
    let st = drystone_planner::wall::settle_wall(as_built, wcfg, seconds).ok()?;
    let hulls: Vec<(Vec<Point3<f64>>, Isometry3<f64>)> = as_built
        .placed
        .iter()
        .map(|p| {
            let t = p.stone.com_pose(&p.t_world_stone);
            (
                hull_surface_points(p.stone.hull(), 4)
                    .iter()
                    .map(|v| t * v)
                    .collect(),
                t,
            )
        })
        .collect();
    let out = as_built
        .placed
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let (pts, _) = &hulls[i];
            let lowest = pts
                .iter()
                .map(|q| q.z - as_built.terrain.height_at(q.x, q.y))
                .fold(f64::INFINITY, f64::min);
            let mut deepest = (0.0, None);
            for (j, o) in as_built.placed.iter().enumerate() {
                if j == i {
                    continue;
                }
                let (opts, ot) = &hulls[j];
                let d = hull_penetration(pts, o.stone.hull(), ot).max(hull_penetration(
                    opts,
                    p.stone.hull(),
                    &hulls[i].1,
                ));
                if d > deepest.0 {
                    deepest = (d, Some(j));
                }
            }
            PlacedStoneDiag {
                index: i,
                moved: st.displacement.get(i).copied().unwrap_or(f64::NAN),
                terrain_penetration: terrain_penetration(pts, &as_built.terrain),
                lowest_above_terrain: lowest,
                neighbour_penetration: deepest.0,
                deepest_neighbour: deepest.1,
                anchored: p.stone.is_anchored(),
            }
        })
        .collect();
    Some(out)
}

/// Points on the surface of `mesh`: on each triangle the barycentric grid of `n` steps per
/// edge (vertices, edge points and interior points), so that a face pressed into another
/// body shows its depth even where no vertex does.
pub fn hull_surface_points(mesh: &StoneMesh, n: usize) -> Vec<Point3<f64>> {
    let n = n.max(1);
    let mut out = Vec::new();
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(t);
        for i in 0..=n {
            for j in 0..=(n - i) {
                let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                let w = 1.0 - u - v;
                out.push(Point3::from(a.coords * w + b.coords * u + c.coords * v));
            }
        }
    }
    out
}
