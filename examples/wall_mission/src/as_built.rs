//! The as-built state the planner sees: the terrain elevation map, the placed stones and their
//! measured feedback.

use crate::{
    InventoryStone, MissionError, WallMissionConfig, find_stone, hull_penetration,
    terrain_penetration, wall_alone_diagnosis,
};
use drystone_planner::wall::{AsBuilt, ElevationMap, PlacedWallStone, WallConfig};
use mission_sim::report::{Report, StoneRecord};
use mission_sim::site::Site;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};
use std::fmt;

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

/// The points of a rescan that belong to the stone just placed: near its model at the
/// guess (within `0.2` m, as [`Robot::relocalize`](crate::Robot::relocalize) keeps them), but not within `ground_clear`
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
pub(crate) fn as_built_of(terrain: &ElevationMap, placed: &[InventoryStone]) -> AsBuilt {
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

/// Diagnosis only: the name of placed stone `s` and its true model pose in the simulator
/// (`last` = the stone just placed, whose record is out of the report while it is placed).
fn placed_truth(
    site: &Site,
    report: &Report,
    rec: &StoneRecord,
    s: &InventoryStone,
    last: bool,
) -> (String, Option<Isometry3<f64>>) {
    let name = if last {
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
    (name, truth)
}

/// After a placement: trace how the believed as-built state compares with the truth
/// (`MISSION_SIM_TRACE`), and, with [`WallMissionConfig::consistent_as_built`], settle the
/// believed wall in the planner's physics so that no believed stone floats in or
/// penetrates the terrain or a neighbour.
pub(crate) fn as_built_feedback(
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
            let (_, truth) = placed_truth(site, report, rec, s, i + 1 == n);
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
    if trace {
        trace_wall_alone(site, report, rec, placed, terrain, wcfg, "after placement");
    }
    if !cfg.consistent_as_built {
        return;
    }
    if cfg.anchor_rule != AnchorRule::Off {
        anchor_or_adopt(placed, terrain, wcfg, cfg, trace);
        if trace {
            trace_wall_alone(
                site,
                report,
                rec,
                placed,
                terrain,
                wcfg,
                "after the anchor rule",
            );
        }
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

/// What a rescan shows of a stone at the pose the robot believes it has (session 17).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlacementEvidence {
    /// Fraction of the model's surface samples with a rescan point within the inlier
    /// distance (the model's fitness in the rescan; the bottom and the faces pressed
    /// against neighbours are never seen, so a stone that is there scores well below 1).
    pub support: f64,
    /// Rescan points within the inlier distance of the model.
    pub inliers: usize,
}

impl PlacementEvidence {
    /// Whether the rescan shows the stone: at least `min_support` of its samples seen and
    /// at least 30 rescan points on it.
    pub fn confirms(&self, min_support: f64) -> bool {
        self.support >= min_support && self.inliers >= 30
    }
}

/// The evidence of a rescan (`points`: the stone's own points, ground and neighbours cut,
/// see [`placed_stone_points`]) for a stone model whose surface samples, placed at the
/// believed pose, are `model_world`: how many of the samples have a point within `inlier`
/// (m), and how many points lie that close to the model.
pub fn placement_evidence(
    model_world: &[Point3<f64>],
    points: &[Point3<f64>],
    inlier: f64,
) -> PlacementEvidence {
    let none = PlacementEvidence {
        support: 0.0,
        inliers: 0,
    };
    if model_world.is_empty() || points.is_empty() {
        return none;
    }
    let (Ok(scan_tree), Ok(model_tree)) = (
        icp_slam::PointTree::new(points),
        icp_slam::PointTree::new(model_world),
    ) else {
        return none;
    };
    let r2 = inlier * inlier;
    let seen = model_world
        .iter()
        .filter(|p| scan_tree.nearest(p).1 <= r2)
        .count();
    let inliers = points
        .iter()
        .filter(|p| model_tree.nearest(p).1 <= r2)
        .count();
    PlacementEvidence {
        support: seen as f64 / model_world.len() as f64,
        inliers,
    }
}

/// Euclidean clusters of `points`: voxels of `cell` (m) joined when they touch (26
/// neighbours); clusters with fewer than `min_points` points dropped; largest first.
/// Deterministic: the same points give the same clusters with their points in the same
/// order.
pub fn point_clusters(
    points: &[Point3<f64>],
    cell: f64,
    min_points: usize,
) -> Vec<Vec<Point3<f64>>> {
    use std::collections::HashMap;
    if !(cell.is_finite() && cell > 0.0) {
        return Vec::new();
    }
    let key = |p: &Point3<f64>| {
        (
            (p.x / cell).floor() as i64,
            (p.y / cell).floor() as i64,
            (p.z / cell).floor() as i64,
        )
    };
    let mut voxels: HashMap<(i64, i64, i64), Vec<usize>> = HashMap::new();
    for (i, p) in points.iter().enumerate() {
        if p.x.is_finite() && p.y.is_finite() && p.z.is_finite() {
            voxels.entry(key(p)).or_default().push(i);
        }
    }
    let mut label: HashMap<(i64, i64, i64), usize> = HashMap::new();
    let mut clusters: Vec<Vec<Point3<f64>>> = Vec::new();
    // in key order: the map's own order is random per process, and with it the order of
    // each cluster's points and of equal-sized clusters (session 33: a re-find's ICP on the
    // same points in another order differed in the last digits from run to run)
    let mut keys: Vec<(i64, i64, i64)> = voxels.keys().copied().collect();
    keys.sort_unstable();
    for k0 in keys {
        if label.contains_key(&k0) {
            continue;
        }
        let id = clusters.len();
        let mut members = Vec::new();
        let mut stack = vec![k0];
        label.insert(k0, id);
        while let Some(k) = stack.pop() {
            if let Some(idx) = voxels.get(&k) {
                members.extend(idx.iter().map(|&i| points[i]));
            }
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let n = (k.0 + dx, k.1 + dy, k.2 + dz);
                        if voxels.contains_key(&n) && !label.contains_key(&n) {
                            label.insert(n, id);
                            stack.push(n);
                        }
                    }
                }
            }
        }
        clusters.push(members);
    }
    clusters.retain(|c| c.len() >= min_points);
    clusters.sort_by_key(|c| std::cmp::Reverse(c.len()));
    clusters
}

/// Re-measures the planner's ground from a rescan (session 17): every node of `terrain`
/// within `radius` (m, horizontally) of `centre` that has at least 3 rescan points nearest
/// to it, none of them within `clear` (m) of a placed stone's model (`placed_models`,
/// world frame), gets the median height of those points. Returns how many nodes changed
/// by more than 2 cm. Used when a placed stone is not where the robot believed it: what
/// lies there now (the stone fallen off the wall, a pushed neighbour) is ground to the
/// planner.
pub fn remeasure_terrain(
    terrain: &mut ElevationMap,
    scan: &[Point3<f64>],
    placed_models: &[Vec<Point3<f64>>],
    centre: &Point3<f64>,
    radius: f64,
    clear: f64,
) -> usize {
    remeasure_terrain_keeping(terrain, scan, placed_models, centre, radius, clear, false)
}

/// [`remeasure_terrain`], and with `keep_footprints` (session 18) no node under a placed
/// stone changes: a node that a placed model's point projects onto (rounded to the grid)
/// keeps its height, as the ground under a stone cannot be seen and the points above it
/// are the stone's own (a believed pose a few cm off the truth leaves some of them farther
/// than `clear` from the model, and the planner's ground then rose into the stone:
/// 12-stone dev seed 5, two nodes +0.15 m under two placed stones that were then launched
/// in the planner's physics).
pub fn remeasure_terrain_keeping(
    terrain: &mut ElevationMap,
    scan: &[Point3<f64>],
    placed_models: &[Vec<Point3<f64>>],
    centre: &Point3<f64>,
    radius: f64,
    clear: f64,
    keep_footprints: bool,
) -> usize {
    let all: Vec<Point3<f64>> = placed_models.iter().flatten().copied().collect();
    let tree = icp_slam::PointTree::new(&all).ok();
    let (nx, ny, cell) = (terrain.nx, terrain.ny, terrain.cell);
    let mut bins: Vec<Vec<f64>> = vec![Vec::new(); nx * ny];
    for p in scan {
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite())
            || (p.xy() - centre.xy()).norm() > radius + cell
        {
            continue;
        }
        if tree
            .as_ref()
            .is_some_and(|t| t.nearest(p).1.sqrt() <= clear)
        {
            continue;
        }
        let ix = ((p.x - terrain.x0) / cell).round();
        let iy = ((p.y - terrain.y0) / cell).round();
        if ix < 0.0 || iy < 0.0 || ix >= nx as f64 || iy >= ny as f64 {
            continue;
        }
        bins[ix as usize + nx * iy as usize].push(p.z);
    }
    let mut covered = vec![false; nx * ny];
    if keep_footprints {
        for p in placed_models.iter().flatten() {
            let ix = ((p.x - terrain.x0) / cell).round();
            let iy = ((p.y - terrain.y0) / cell).round();
            if ix >= 0.0 && iy >= 0.0 && ix < nx as f64 && iy < ny as f64 {
                covered[ix as usize + nx * iy as usize] = true;
            }
        }
    }
    let mut changed = 0;
    for (i, b) in bins.iter().enumerate() {
        if covered[i] {
            continue;
        }
        let (ix, iy) = (i % nx, i / nx);
        let node = Point3::new(
            terrain.x0 + ix as f64 * cell,
            terrain.y0 + iy as f64 * cell,
            0.0,
        );
        if b.len() < 3 || (node.xy() - centre.xy()).norm() > radius {
            continue;
        }
        let h = mission_sim::report::median(b);
        if (h - terrain.heights[i]).abs() > 0.02 {
            changed += 1;
        }
        terrain.heights[i] = h;
    }
    changed
}

/// (session 18) How a placed stone the rescan confirmed is made to stand in the planner's
/// physics ([`WallMissionConfig::anchor_rule`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AnchorRule {
    /// No anchors: the believed wall settles with every stone dynamic and a stone that
    /// moves less than 0.15 m takes its settled pose (session 17).
    Off,
    /// After each placement the believed wall settles with the older placed stones fixed;
    /// the new stone takes its settled pose when it moves at most
    /// [`WallMissionConfig::anchor_adopt_move`] and
    /// [`WallMissionConfig::anchor_adopt_rotation`], else it is anchored (a fixed body in
    /// the planner's simulations) at its measured pose. A re-measured stone the rescan shows
    /// where believed but that moves in the believed wall alone is anchored too.
    Moving,
    /// Every placed stone is anchored at its measured pose.
    All,
}

impl fmt::Display for AnchorRule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            AnchorRule::Off => "off",
            AnchorRule::Moving => "moving",
            AnchorRule::All => "all",
        })
    }
}

/// Marks a placed stone anchored in the planner's simulations (see [`AnchorRule`]).
pub(crate) fn anchor(s: &mut InventoryStone) {
    if !s.wall_stone.is_anchored() {
        s.wall_stone = s.wall_stone.clone().anchored(true);
    }
}

/// What [`AnchorRule::Moving`] does with the last placed stone of `as_built` (session 18).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AnchorVerdict {
    /// It settles on the fixed older wall within the limits: it takes the settled pose
    /// (mesh frame, world).
    Adopt(Isometry3<f64>),
    /// It moves more (or the settle failed): anchored at its measured pose.
    Anchor,
}

/// The believed wall `as_built` settled for 2 s in the planner's physics with every placed
/// stone but the last fixed (anchored): the last one's settled pose when it moved at most
/// `max_move` (m) and `max_rotation` (rad) from its given pose, else
/// [`AnchorVerdict::Anchor`]; also how far it moved (m, rad; `None` if the settle failed).
pub fn anchor_verdict(
    as_built: &AsBuilt,
    wcfg: &WallConfig,
    max_move: f64,
    max_rotation: f64,
) -> (AnchorVerdict, Option<(f64, f64)>) {
    let Some(n) = as_built.placed.len().checked_sub(1) else {
        return (AnchorVerdict::Anchor, None);
    };
    let mut ab = as_built.clone();
    for p in ab.placed.iter_mut().take(n) {
        if !p.stone.is_anchored() {
            p.stone = p.stone.clone().anchored(true);
        }
    }
    let given = as_built.placed[n].t_world_stone;
    let Some(t) = drystone_planner::wall::settle_wall(&ab, wcfg, 2.0)
        .ok()
        .and_then(|st| st.poses.get(n).copied())
    else {
        return (AnchorVerdict::Anchor, None);
    };
    let d = (t.translation.vector - given.translation.vector).norm();
    let r = t.rotation.angle_to(&given.rotation);
    let v = if d <= max_move && r <= max_rotation {
        AnchorVerdict::Adopt(t)
    } else {
        AnchorVerdict::Anchor
    };
    (v, Some((d, r)))
}

/// The anchor rule for the stone just placed (the last of `placed`), see [`AnchorRule`].
fn anchor_or_adopt(
    placed: &mut [InventoryStone],
    terrain: &ElevationMap,
    wcfg: &WallConfig,
    cfg: &WallMissionConfig,
    trace: bool,
) {
    let Some(n) = placed.len().checked_sub(1) else {
        return;
    };
    if cfg.anchor_rule == AnchorRule::All {
        anchor(&mut placed[n]);
        return;
    }
    let (verdict, moved) = anchor_verdict(
        &as_built_of(terrain, placed),
        wcfg,
        cfg.anchor_adopt_move,
        cfg.anchor_adopt_rotation,
    );
    if trace {
        eprintln!(
            "[trace] anchor rule inv{}: settles on the fixed older wall {}; {}",
            placed[n].id,
            moved.map_or("(settle failed)".into(), |(d, r)| format!(
                "{d:.3} m {:.1} deg",
                r.to_degrees()
            )),
            match verdict {
                AnchorVerdict::Adopt(_) => "settled pose adopted",
                AnchorVerdict::Anchor => "anchored at its measured pose",
            }
        );
    }
    match verdict {
        AnchorVerdict::Adopt(t) => placed[n].t_map_model = t,
        AnchorVerdict::Anchor => anchor(&mut placed[n]),
    }
}

/// Trace (`MISSION_SIM_TRACE`): every placed stone of the believed wall settled alone for
/// 2 s in the planner's physics — its motion, its physics hull's start penetration into the
/// terrain map and the neighbours' hulls, its lowest hull point above the map, and (truth,
/// for the diagnosis only) the terrain map's largest error under its footprint and its
/// belief's distance from its true pose.
pub(crate) fn trace_wall_alone(
    site: &Site,
    report: &Report,
    rec: &StoneRecord,
    placed: &[InventoryStone],
    terrain: &ElevationMap,
    wcfg: &WallConfig,
    label: &str,
) {
    let ab = as_built_of(terrain, placed);
    let Some(diag) = wall_alone_diagnosis(&ab, wcfg, 2.0) else {
        eprintln!("[trace] wall alone ({label}): settle failed");
        return;
    };
    let n = placed.len();
    for (d, s) in diag.iter().zip(placed) {
        let (name, truth) = placed_truth(site, report, rec, s, d.index + 1 == n);
        let dt = truth.map_or(f64::NAN, |t| {
            (t.translation.vector - s.t_map_model.translation.vector).norm()
        });
        // the terrain map against the true terrain under the stone's footprint
        let t = s.wall_stone.com_pose(&s.t_map_model);
        let pts: Vec<Point3<f64>> = s.wall_stone.hull().vertices.iter().map(|v| t * v).collect();
        let (lo, hi) = pts.iter().fold(
            ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
            |(lo, hi), p| {
                (
                    [lo[0].min(p.x), lo[1].min(p.y)],
                    [hi[0].max(p.x), hi[1].max(p.y)],
                )
            },
        );
        let mut map_err: f64 = 0.0;
        let c = terrain.cell;
        let mut x = lo[0];
        while x <= hi[0] {
            let mut y = lo[1];
            while y <= hi[1] {
                let e = site
                    .terrain()
                    .height_at(x, y)
                    .map_or(0.0, |h| terrain.height_at(x, y) - h);
                if e.abs() > map_err.abs() {
                    map_err = e;
                }
                y += c;
            }
            x += c;
        }
        eprintln!(
            "[trace] wall alone ({label}) #{} inv{} {name}: moves {:.3} m; start penetration terrain {:.3} m, neighbours {:.3} m (#{}), lowest hull point {:+.3} m above the map; map - truth under it {:+.3} m; belief vs truth {dt:.3} m{}",
            d.index,
            s.id,
            d.moved,
            d.terrain_penetration,
            d.neighbour_penetration,
            d.deepest_neighbour.map_or("-".into(), |j| j.to_string()),
            d.lowest_above_terrain,
            map_err,
            if d.anchored { "; anchored" } else { "" }
        );
    }
}
