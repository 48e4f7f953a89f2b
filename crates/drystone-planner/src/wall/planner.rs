//! The wall planning pipeline (see the module docs of [`crate::wall`]).

use std::time::Instant;

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rapier3d_f64::prelude::{ColliderHandle, RigidBodyBuilder, RigidBodyType};
use rayon::prelude::*;

use super::contacts::{PolyBody, assembly_contacts};
use super::maps::{ElevationMap, raster_max, raster_triangle};
use super::ports::{AlignJob, WallPorts};
use super::target::WallTarget;
use super::world::{terrain_collider, wall_world};
use super::{
    AsBuilt, CandidateOutcome, CandidateReport, CandidateRoute, FitSupport, RimPoint, SupportProbe,
    WallConfig, WallCostTerms, WallMotion, WallPlan, WallPlanStats, WallPlanStatus, WallStone,
};
use crate::convert::{iso_from_glam, vec_from_glam};
use crate::equilibrium::{Block, Contact, ContactBody, EquilibriumConfig, check_equilibrium};
use crate::error::{PlannerError, Result};
use crate::physics::{add_stone, contacts_between};
use crate::support::SupportPolygon;

mod edge;
mod robust;
mod seat;
mod section;
mod valley;

use super::diagnose;

/// Terrain ⊕ placed stones as one elevation map, with the owner of every node
/// (−1 = terrain, i = placed stone i).
pub(crate) struct Ground {
    pub map: ElevationMap,
    pub owner: Vec<i32>,
}

impl Ground {
    fn owner_at(&self, x: f64, y: f64) -> Option<usize> {
        let (ix, iy) = self.map.nearest_node(x, y)?;
        let o = self.owner[ix + self.map.nx * iy];
        (o >= 0).then_some(o as usize)
    }
}

/// Plan (x, y) extent of the target: the corners of every goal face and the top's vertices,
/// as `(x0, y0, x1, y1)`.
fn plan_extent(target: &WallTarget) -> (f64, f64, f64, f64) {
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in target
        .faces
        .iter()
        .flat_map(|f| [f.lo, f.hi])
        .chain(target.top.vertices.iter().copied())
    {
        x0 = x0.min(p.x);
        y0 = y0.min(p.y);
        x1 = x1.max(p.x);
        y1 = y1.max(p.y);
    }
    (x0, y0, x1, y1)
}

/// Builds the current ground surface: the terrain resampled at `cfg.ground_cell` over
/// the target's plan extent (+ margin), raised to the upper envelope of the placed
/// stones' convex hulls.
pub(crate) fn build_ground(
    target: &WallTarget,
    as_built: &AsBuilt,
    cfg: &WallConfig,
) -> Result<Ground> {
    let (x0, y0, x1, y1) = plan_extent(target);
    let m = cfg.ground_margin;
    let mut map = ElevationMap::flat(x0 - m, y0 - m, x1 + m, y1 + m, cfg.ground_cell, 0.0)?;
    for iy in 0..map.ny {
        for ix in 0..map.nx {
            let x = map.x0 + ix as f64 * map.cell;
            let y = map.y0 + iy as f64 * map.cell;
            map.heights[ix + map.nx * iy] = as_built.terrain.height_at(x, y);
        }
    }
    let mut owner = vec![-1i32; map.nx * map.ny];
    for (k, p) in as_built.placed.iter().enumerate() {
        let t = p.stone.com_pose(&p.t_world_stone);
        let hull = p.stone.lite.transformed(&t);
        for ti in 0..hull.triangles.len() {
            if hull.area_normal(ti).z <= 0.0 {
                continue;
            }
            let (nx, ny) = (map.nx, map.ny);
            let (mx0, my0, cell) = (map.x0, map.y0, map.cell);
            raster_triangle(hull.corners(ti), mx0, my0, cell, nx, ny, |ix, iy, z| {
                let i = ix + nx * iy;
                if z > map.heights[i] {
                    map.heights[i] = z;
                    owner[i] = k as i32;
                }
            });
        }
    }
    Ok(Ground { map, owner })
}

/// Samples the rim path of every goal face and marks keypoints.
pub(crate) fn rim_points(target: &WallTarget, ground: &Ground, cfg: &WallConfig) -> Vec<RimPoint> {
    let mut out = Vec::new();
    for (fi, f) in target.faces.iter().enumerate() {
        let (u0, u1) = f.u_range;
        let n = ((u1 - u0) / cfg.rim_spacing).floor().max(0.0) as usize;
        let first = out.len();
        for k in 0..=n {
            let u = (u0 + (k as f64 + 0.5) * cfg.rim_spacing).min(u1);
            let mut z = f.z_range.0;
            let mut q = None;
            for _ in 0..6 {
                let Some(p) = f.point_at(u, z) else { break };
                let inner = p - f.normal * cfg.rim_inset;
                z = ground.map.height_at(inner.x, inner.y);
                q = Some(inner);
            }
            let (Some(inner), Some(p)) = (q, f.point_at(u, z)) else {
                continue;
            };
            out.push(RimPoint {
                face: fi,
                u,
                point: p,
                owner: ground.owner_at(inner.x, inner.y),
                keypoint: false,
            });
        }
        let last = out.len();
        if last > first {
            out[first].keypoint = true;
            out[last - 1].keypoint = true;
            for i in first + 1..last {
                if out[i].owner != out[i - 1].owner {
                    out[i].keypoint = true;
                    out[i - 1].keypoint = true;
                }
            }
        }
    }
    out
}

/// The course rule's view of the rim (session 7): for every rim point its *fillable*
/// height (the highest rim height within ± `course_window` / 2 along its face: a hole
/// narrower than that holds no stone and does not hold the course down), and the course
/// level = the lowest fillable height over every rim point below the top goal surface.
/// `None` level when no rim point is below the top.
pub(crate) fn course_profile(
    rim: &[RimPoint],
    target: &WallTarget,
    cfg: &WallConfig,
) -> (Vec<f64>, Option<f64>) {
    let half = 0.5 * cfg.course_window;
    let filled: Vec<f64> = rim
        .iter()
        .map(|r| {
            rim.iter()
                .filter(|o| o.face == r.face && (o.u - r.u).abs() <= half + 1e-9)
                .map(|o| o.point.z)
                .fold(r.point.z, f64::max)
        })
        .collect();
    let level = rim
        .iter()
        .zip(&filled)
        .filter(|(r, _)| {
            let p = r.point;
            target.top_at(p.x, p.y).is_none_or(|zt| p.z < zt - 0.05)
        })
        .map(|(_, &h)| h)
        .fold(f64::INFINITY, f64::min);
    (filled, level.is_finite().then_some(level))
}

/// The course rule's rim selection: per face, the rim points of `near` whose fillable
/// height is within `band` of the course level, lowest fillable height first (then the
/// rim height), at least two rim spacings apart, at most `max_rim_points_per_face`.
fn select_course(
    rim: &[RimPoint],
    near: &[usize],
    filled: &[f64],
    level: f64,
    band: f64,
    faces: usize,
    cfg: &WallConfig,
) -> Vec<usize> {
    let mut out = Vec::new();
    for fi in 0..faces {
        let mut f: Vec<usize> = near
            .iter()
            .copied()
            .filter(|&i| rim[i].face == fi && filled[i] <= level + band + 1e-9)
            .collect();
        f.sort_by(|&a, &b| {
            filled[a]
                .total_cmp(&filled[b])
                .then(rim[a].point.z.total_cmp(&rim[b].point.z))
                .then(a.cmp(&b))
        });
        let mut kept: Vec<usize> = Vec::new();
        for i in f {
            if kept.len() >= cfg.max_rim_points_per_face {
                break;
            }
            if kept
                .iter()
                .all(|&k| (rim[k].u - rim[i].u).abs() >= 2.0 * cfg.rim_spacing - 1e-9)
            {
                kept.push(i);
            }
        }
        kept.sort_unstable();
        out.extend(kept);
    }
    out
}

/// Rim points near keypoints, low enough, at most `max_rim_points_per_face` per face.
/// With the course rule (`course` = fillable heights and course level, see
/// [`course_profile`]) the course band decides what is low enough.
fn select_rim(
    rim: &[RimPoint],
    target: &WallTarget,
    cfg: &WallConfig,
    exclude: &[usize],
    course: Option<(&[f64], f64)>,
    holes: &[bool],
) -> Vec<usize> {
    // session 11: rim points in holes too narrow for a stone (`holes`) are not selected
    // (unless that would leave none)
    let eligible = |i: usize| !holes.get(i).copied().unwrap_or(false);
    let skip = (0..rim.len()).any(|i| {
        !exclude.contains(&i) && eligible(i) && {
            let p = rim[i].point;
            target.top_at(p.x, p.y).is_none_or(|zt| p.z < zt - 0.05)
        }
    });
    let near: Vec<usize> = (0..rim.len())
        .filter(|i| !exclude.contains(i))
        .filter(|&i| !skip || eligible(i))
        .filter(|&i| {
            rim.iter().any(|k| {
                k.keypoint && k.face == rim[i].face && (k.u - rim[i].u).abs() <= cfg.keypoint_radius
            })
        })
        .filter(|&i| {
            let p = rim[i].point;
            target.top_at(p.x, p.y).is_none_or(|zt| p.z < zt - 0.05)
        })
        .collect();
    if let Some((filled, level)) = course {
        return select_course(
            rim,
            &near,
            filled,
            level,
            cfg.course_band,
            target.faces.len(),
            cfg,
        );
    }
    let zmin = near
        .iter()
        .map(|&i| rim[i].point.z)
        .fold(f64::INFINITY, f64::min);
    let mut out = Vec::new();
    for fi in 0..target.faces.len() {
        let mut f: Vec<usize> = near
            .iter()
            .copied()
            .filter(|&i| rim[i].face == fi && rim[i].point.z <= zmin + cfg.rim_height_band)
            .collect();
        f.sort_by(|&a, &b| rim[a].point.z.total_cmp(&rim[b].point.z).then(a.cmp(&b)));
        f.truncate(cfg.max_rim_points_per_face);
        f.sort_unstable();
        out.extend(f);
    }
    out
}

/// The rim points that lie in a hole too narrow for a stone (session 11): along the
/// face, on both sides within `hole_skip_width`, the rim rises more than
/// `hole_skip_depth` above the point (or the face ends); or, when `map` is given,
/// across the wall the ground `map` rises that much within `hole_skip_across` inward of
/// the rim point's inset (`rim_inset`; the sliver between a stone and the battered
/// face). All `false` when `hole_skip_width` is 0.
pub(crate) fn narrow_holes(
    rim: &[RimPoint],
    target: &WallTarget,
    map: Option<&ElevationMap>,
    cfg: &WallConfig,
) -> Vec<bool> {
    let (width, depth) = (cfg.hole_skip_width, cfg.hole_skip_depth);
    if width <= 0.0 {
        return vec![false; rim.len()];
    }
    rim.iter()
        .map(|r| {
            let Some(f) = target.faces.get(r.face) else {
                return false;
            };
            if let Some(m) = map
                && cfg.hole_skip_across > 0.0
                && let Some(inward) =
                    Vector3::new(-f.normal.x, -f.normal.y, 0.0).try_normalize(1e-9)
            {
                let n = (cfg.hole_skip_across / m.cell).ceil().max(1.0) as usize;
                let covered = (0..=n).any(|k| {
                    let d = cfg.rim_inset + cfg.hole_skip_across * k as f64 / n as f64;
                    let q = r.point + inward * d;
                    m.height_at(q.x, q.y) > r.point.z + depth
                });
                if covered {
                    return true;
                }
            }
            let wall = |side: f64| {
                let end = if side < 0.0 { f.u_range.0 } else { f.u_range.1 };
                (end - r.u).abs() <= width
                    || rim.iter().any(|o| {
                        let du = (o.u - r.u) * side;
                        o.face == r.face
                            && du > 1e-9
                            && du <= width
                            && o.point.z > r.point.z + depth
                    })
            };
            wall(-1.0) && wall(1.0)
        })
        .collect()
}

/// The ideal fitting surface at a rim point: ground nodes inside the wall (normals
/// flipped: the stone's bottom faces down) and the goal face above the rim (outward).
fn rim_template(
    r: &RimPoint,
    target: &WallTarget,
    ground: &Ground,
    radius: f64,
) -> (Vec<Point3<f64>>, Vec<Vector3<f64>>) {
    let f = &target.faces[r.face];
    let m = &ground.map;
    let mut pts = Vec::new();
    let mut nrm = Vec::new();
    let c = r.point;
    let k = (radius / m.cell).ceil() as i64;
    if let Some((cx, cy)) = m.nearest_node(c.x, c.y) {
        for dy in -k..=k {
            for dx in -k..=k {
                let ix = cx as i64 + dx;
                let iy = cy as i64 + dy;
                if ix < 0 || iy < 0 || ix >= m.nx as i64 || iy >= m.ny as i64 {
                    continue;
                }
                let x = m.x0 + ix as f64 * m.cell;
                let y = m.y0 + iy as f64 * m.cell;
                let p = Point3::new(x, y, m.node(ix as usize, iy as usize));
                if (p - c).norm() > radius || f.signed_distance(&p).is_some_and(|s| s > 1e-6) {
                    continue;
                }
                pts.push(p);
                nrm.push(-m.normal_at(x, y));
            }
        }
    }
    let step = m.cell;
    let n = (radius / step).ceil() as i64;
    for iu in -n..=n {
        for iz in 1..=n {
            if let Some(p) = f.point_at(r.u + iu as f64 * step, c.z + iz as f64 * step)
                && (p - c).norm() <= radius
            {
                pts.push(p);
                nrm.push(f.normal);
            }
        }
    }
    (pts, nrm)
}

/// A usable stone edge: stone, edge index, its two faces' normals, direction, midpoint.
#[derive(Clone, Copy)]
struct EdgeRef {
    stone: usize,
    faces: (usize, usize),
    dir: Vector3<f64>,
    mid: Point3<f64>,
}

fn usable_edges(stones: &[WallStone], cfg: &WallConfig) -> Vec<EdgeRef> {
    let mut out = Vec::new();
    for (si, s) in stones.iter().enumerate() {
        for e in &s.faces.edges {
            let (a, b) = e.faces;
            if s.faces.faces[a].area >= cfg.min_face_area
                && s.faces.faces[b].area >= cfg.min_face_area
                && e.length > 1e-3
            {
                out.push(EdgeRef {
                    stone: si,
                    faces: (a, b),
                    dir: e.direction,
                    mid: e.midpoint,
                });
            }
        }
    }
    out
}

/// Rotation that turns stone face normal `nf` onto `n_out` and the edge `dir` onto
/// `sign · tangent`.
fn edge_rotation(
    nf: &Vector3<f64>,
    dir: &Vector3<f64>,
    n_out: &Vector3<f64>,
    tangent: &Vector3<f64>,
    sign: f64,
) -> Option<UnitQuaternion<f64>> {
    let e1 = (dir - nf * nf.dot(dir)).try_normalize(1e-6)?;
    let s = Matrix3::from_columns(&[e1, *nf, e1.cross(nf)]);
    let w1 = tangent * sign;
    let w = Matrix3::from_columns(&[w1, *n_out, w1.cross(n_out)]);
    let r = Rotation3::from_matrix_unchecked(w * s.transpose());
    Some(UnitQuaternion::from_rotation_matrix(&r))
}

/// Rotation that turns stone face normal `nb` straight down and the edge `dir` onto
/// `sign · tangent` (projected on the horizontal plane): the stone sits on its bottom
/// face; the outer face is then only approximately aligned with the goal face.
fn bottom_rotation(
    nb: &Vector3<f64>,
    dir: &Vector3<f64>,
    tangent: &Vector3<f64>,
    sign: f64,
) -> Option<UnitQuaternion<f64>> {
    let up_s = -nb;
    let e1 = (dir - up_s * up_s.dot(dir)).try_normalize(1e-6)?;
    let s = Matrix3::from_columns(&[e1, up_s, e1.cross(&up_s)]);
    let th = Vector3::new(tangent.x, tangent.y, 0.0).try_normalize(1e-9)? * sign;
    let w = Matrix3::from_columns(&[th, Vector3::z(), th.cross(&Vector3::z())]);
    let r = Rotation3::from_matrix_unchecked(w * s.transpose());
    Some(UnitQuaternion::from_rotation_matrix(&r))
}

/// Rotation that puts the stone on the stable hull facet closest to the bottom face
/// `nb` (within 35°) and turns the outer face `nf`'s horizontal part onto `n_out`.
fn rest_rotation(
    s: &WallStone,
    nb: &Vector3<f64>,
    nf: &Vector3<f64>,
    n_out: &Vector3<f64>,
) -> Option<UnitQuaternion<f64>> {
    let nr = s
        .rest_normals
        .iter()
        .max_by(|a, b| a.dot(nb).total_cmp(&b.dot(nb)))?;
    // (called with a rest normal itself, this picks it exactly)
    if nr.dot(nb) < 35f64.to_radians().cos() {
        return None;
    }
    let r1 = UnitQuaternion::rotation_between(nr, &-Vector3::z()).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    });
    let a = r1 * nf;
    let ah = Vector3::new(a.x, a.y, 0.0).try_normalize(1e-6)?;
    let yaw = ah.y.atan2(ah.x);
    let want = n_out.y.atan2(n_out.x);
    Some(UnitQuaternion::from_axis_angle(&Vector3::z_axis(), want - yaw) * r1)
}

/// A fitted candidate before physics.
#[derive(Clone)]
struct Fitted {
    route: CandidateRoute,
    /// Failed the ground-map support check; physics judges its support.
    physics_support: bool,
    stone: usize,
    face: usize,
    rim: usize,
    edge_mid: Point3<f64>,
    t_world_com: Isometry3<f64>,
    terms: WallCostTerms,
    outcome: Option<CandidateOutcome>,
    /// An on-edge orientation (session 10's `edge_candidates`).
    on_edge: bool,
}

/// Per-call context.
struct Ctx<'a> {
    target: &'a WallTarget,
    ground: &'a Ground,
    stones: &'a [WallStone],
    cfg: &'a WallConfig,
    zmin_rim: f64,
    /// Volume of the largest inventory stone (m³; the size term's scale).
    v_max: f64,
    /// Median volume of the stones passed to the call (m³; `WallConfig::face_miss_scaled`).
    v_median: f64,
    /// Course rule: the course level (m) and band (m) of this pass.
    course: Option<(f64, f64)>,
    /// Course size term of every inventory stone (0 = one of the course's stones).
    course_size: &'a [f64],
    /// Mass rank μ of every inventory stone in [0, 1] (1 = heaviest) and the bottom and
    /// height of the goal faces (m), for `WallConfig::w_course_mass`.
    course_mass: (&'a [f64], f64, f64),
    /// Reserve deadline of every inventory stone (world z, m; `f64::INFINITY` = not a
    /// reserve stone) and the top of the goal faces, for `WallConfig::w_reserve`
    /// (session 27; empty when the weight is 0).
    reserve: (&'a [f64], f64),
    /// Displacement of each placed stone when the as-built wall alone settles for
    /// `cfg.settle_time` (the baseline for the neighbour-movement check).
    base_move: &'a [f64],
}

impl Ctx<'_> {
    /// Pushes the stone (hull vertices `rv` already rotated, relative to the CoM) out
    /// to the goal face, inside the face's u range and down onto the ground.
    fn geometric_fit(&self, rv: &[Vector3<f64>], face: usize, p: Point3<f64>) -> Point3<f64> {
        self.fit_with_offset(rv, face, p, self.cfg.face_offset)
    }

    /// [`Ctx::geometric_fit`] with the outermost point placed `offset` outside the goal
    /// face (negative: inside the wall).
    fn fit_with_offset(
        &self,
        rv: &[Vector3<f64>],
        face: usize,
        mut p: Point3<f64>,
        offset: f64,
    ) -> Point3<f64> {
        let f = &self.target.faces[face];
        for _ in 0..3 {
            let smax = rv
                .iter()
                .filter_map(|v| f.signed_distance(&(p + v)))
                .fold(f64::NEG_INFINITY, f64::max);
            if smax.is_finite() {
                p -= f.normal * (smax - offset);
            }
            let (mut umin, mut umax) = (f64::INFINITY, f64::NEG_INFINITY);
            for v in rv {
                let u = f.u_of(&(p + v));
                umin = umin.min(u);
                umax = umax.max(u);
            }
            if umin < f.u_range.0 {
                p += f.axis_u * (f.u_range.0 - umin);
            } else if umax > f.u_range.1 {
                p -= f.axis_u * (umax - f.u_range.1);
            }
            p.z -= self.ground.map.min_clearance(&p, rv);
        }
        p
    }

    /// Quasi-static resting on the ground map (beyond the dissertation, which only
    /// rejects unsupported fits): starting from a pose touching the ground, the stone is
    /// tipped in small steps about its support (one point: about the horizontal axis
    /// normal to the CoM offset; two or more: about the support-polygon edge nearest the
    /// CoM), each step halved until no sample penetrates more than `REST_TOL`, and
    /// dropped again, until the CoM projects into the support polygon. `None` if that
    /// needs more than `cfg.max_rest_angle` of rotation.
    fn rest(
        &self,
        stone: usize,
        mut q: UnitQuaternion<f64>,
        mut p: Point3<f64>,
    ) -> Option<(UnitQuaternion<f64>, Point3<f64>)> {
        const REST_TOL: f64 = 0.002;
        let s = &self.stones[stone];
        // tipping on the light hull's vertices; the last drop also on its face centroids
        let pts = &s.lite_samples[..s.lite.vertices.len()];
        let m = &self.ground.map;
        // per vertex: world position, clearance above the map, the map's height under it
        type Sample = (Point3<f64>, f64, f64);
        let clearance = |q: &UnitQuaternion<f64>, p: &Point3<f64>, out: &mut Vec<Sample>| {
            out.clear();
            let mut lo = f64::INFINITY;
            for v in pts {
                let w = p + q * v;
                let h = m.height_at(w.x, w.y);
                let c = w.z - h;
                lo = lo.min(c);
                out.push((w, c, h));
            }
            lo
        };
        // the same after a vertical shift of `p` (same `q`, same x and y): the heights under
        // the vertices are those of `out` and are not looked up again
        let clearance_dropped =
            |q: &UnitQuaternion<f64>, p: &Point3<f64>, out: &mut Vec<Sample>| {
                let mut lo = f64::INFINITY;
                for (v, s) in pts.iter().zip(out.iter_mut()) {
                    let w = p + q * v;
                    let c = w.z - s.2;
                    lo = lo.min(c);
                    *s = (w, c, s.2);
                }
                lo
            };
        let mut buf = Vec::with_capacity(pts.len());
        let lo = clearance(&q, &p, &mut buf);
        p.z -= lo;
        let mut turned = 0.0;
        let mut step = 2f64.to_radians();
        for _ in 0..200 {
            // `buf` holds the samples of (q, p) before its last drop
            let lo = clearance_dropped(&q, &p, &mut buf);
            let support: Vec<Point3<f64>> = buf
                .iter()
                .filter(|(_, c, _)| *c - lo <= 2.0 * REST_TOL)
                .map(|(w, _, _)| *w)
                .collect();
            let c2 = [p.x, p.y];
            let (pivot, axis) = match tip_axis(&support, c2) {
                None => {
                    let lo = s
                        .lite_samples
                        .iter()
                        .map(|v| {
                            let w = p + q * v;
                            w.z - m.height_at(w.x, w.y)
                        })
                        .fold(0.0, f64::min);
                    p.z -= lo;
                    return Some((q, p));
                }
                Some(x) => x,
            };
            // the CoM must go down
            let axis = if axis.cross(&(p - pivot)).z > 0.0 {
                -axis
            } else {
                axis
            };
            let Some(axis) = nalgebra::Unit::try_new(axis, 1e-12) else {
                return Some((q, p));
            };
            loop {
                let r = UnitQuaternion::from_axis_angle(&axis, step);
                let q2 = r * q;
                let p2 = pivot + r * (p - pivot);
                let lo2 = clearance(&q2, &p2, &mut buf);
                if lo2 - lo >= -REST_TOL || step < 0.02f64.to_radians() {
                    q = q2;
                    p = p2;
                    p.z -= lo2;
                    turned += step;
                    break;
                }
                step *= 0.5;
            }
            step = (step * 2.0).min(2f64.to_radians());
            if turned > self.cfg.max_rest_angle {
                return None;
            }
        }
        None
    }

    /// `c` itself unless it failed only the support check and resting is on: then the
    /// rested pose, evaluated again.
    fn rest_if_unsupported(&self, c: Fitted, rim_pt: &Point3<f64>) -> Fitted {
        if !(self.cfg.rest_unsupported && matches!(c.outcome, Some(CandidateOutcome::NoSupport(_))))
        {
            return c;
        }
        let p0 = Point3::from(c.t_world_com.translation.vector);
        let Some((q, p)) = self.rest_fit(c.stone, c.face, c.t_world_com.rotation, p0) else {
            return c;
        };
        let (terms, outcome) = self.evaluate(c.stone, c.face, rim_pt, &c.edge_mid, &q, &p);
        Fitted {
            t_world_com: Isometry3::from_parts(Translation3::from(p.coords), q),
            terms,
            outcome,
            ..c
        }
    }

    /// A fitted pose that is not supported, rested on the ground (see [`Ctx::rest`]),
    /// pushed back to the goal face and rested again.
    fn rest_fit(
        &self,
        stone: usize,
        face: usize,
        q: UnitQuaternion<f64>,
        p: Point3<f64>,
    ) -> Option<(UnitQuaternion<f64>, Point3<f64>)> {
        let (q, p) = self.rest(stone, q, p)?;
        let rv = self.rotated_hull(stone, &q);
        let p = self.geometric_fit(&rv, face, p);
        self.rest(stone, q, p)
    }

    /// [`Ctx::rotated_hull`] of `stone` and its anchor: the (unrotated) light-hull
    /// vertex that goes onto the rim point of goal face `face` (see [`anchor_vertex`]).
    fn rotated_anchor(
        &self,
        stone: usize,
        face: usize,
        q: &UnitQuaternion<f64>,
    ) -> (Vec<Vector3<f64>>, Point3<f64>) {
        let rv = self.rotated_hull(stone, q);
        let mid =
            self.stones[stone].lite.vertices[anchor_vertex(&rv, &self.target.faces[face].normal)];
        (rv, mid)
    }

    /// The light-hull vertices of `stone` rotated by `q`, relative to its CoM.
    fn rotated_hull(&self, stone: usize, q: &UnitQuaternion<f64>) -> Vec<Vector3<f64>> {
        self.stones[stone]
            .lite
            .vertices
            .iter()
            .map(|v| q * v.coords)
            .collect()
    }

    /// The candidate of `route` for `stone` fitted at (`q`, `p`) to goal face `face`
    /// from rim point `rim` (at `rim_pt`), evaluated by [`Ctx::evaluate`].
    #[allow(clippy::too_many_arguments)]
    fn fitted(
        &self,
        route: CandidateRoute,
        stone: usize,
        face: usize,
        (rim, rim_pt): (usize, &Point3<f64>),
        edge_mid: Point3<f64>,
        q: UnitQuaternion<f64>,
        p: Point3<f64>,
    ) -> Fitted {
        let (terms, outcome) = self.evaluate(stone, face, rim_pt, &edge_mid, &q, &p);
        Fitted {
            route,
            physics_support: false,
            stone,
            face,
            rim,
            edge_mid,
            t_world_com: Isometry3::from_parts(Translation3::from(p.coords), q),
            terms,
            outcome,
            on_edge: false,
        }
    }

    /// Heuristics and cost terms of a fitted pose; `None` outcome = geometric survivor.
    fn evaluate(
        &self,
        stone: usize,
        face: usize,
        rim_pt: &Point3<f64>,
        edge_mid: &Point3<f64>,
        q: &UnitQuaternion<f64>,
        p: &Point3<f64>,
    ) -> (WallCostTerms, Option<CandidateOutcome>) {
        self.evaluate_with(stone, face, rim_pt, edge_mid, q, p, true, false)
    }

    /// The geometric tests and cost terms of the fitted candidate `c` (its stone, face,
    /// edge midpoint and route) at the pose `t_world_com`, without the ground-map
    /// support test: used where physics judges the support.
    fn evaluate_fitted_at(
        &self,
        c: &Fitted,
        rim_pt: &Point3<f64>,
        t_world_com: &Isometry3<f64>,
    ) -> (WallCostTerms, Option<CandidateOutcome>) {
        let p = Point3::from(t_world_com.translation.vector);
        self.evaluate_with(
            c.stone,
            c.face,
            rim_pt,
            &c.edge_mid,
            &t_world_com.rotation,
            &p,
            false,
            c.route == CandidateRoute::Hearting,
        )
    }

    /// The vertices of `hull` (world frame) within `support_tolerance` of the ground map:
    /// the points the static support tests build their polygon from.
    fn touching_vertices(&self, hull: &crate::mesh::StoneMesh) -> Vec<Point3<f64>> {
        let m = &self.ground.map;
        hull.vertices
            .iter()
            .filter(|v| v.z - m.height_at(v.x, v.y) <= self.cfg.support_tolerance)
            .copied()
            .collect()
    }

    /// What the ground-map support test sees of `stone` at `t_world_com` (session 18,
    /// reporting only; see [`FitSupport`]).
    fn fit_support(&self, stone: usize, t_world_com: &Isometry3<f64>) -> FitSupport {
        let cfg = self.cfg;
        let m = &self.ground.map;
        let hull = self.stones[stone].lite.transformed(t_world_com);
        let touching = self.touching_vertices(&hull);
        let p = Point3::from(t_world_com.translation.vector);
        let com_inside_m = SupportPolygon::from_points(&touching, 0.01, &Vector3::z())
            .filter(|sp| sp.hull.len() >= 3 && sp.area > 0.0)
            .map(|sp| {
                let k = sp.hull.len();
                (0..k)
                    .map(|i| {
                        let (a, b) = (sp.hull[i], sp.hull[(i + 1) % k]);
                        let e = b - a;
                        let inward = Vector3::new(-e.y, e.x, 0.0);
                        let n = inward.norm().max(1e-12);
                        // the hull runs counter-clockwise about an upward normal
                        ((p.x - a.x) * inward.x + (p.y - a.y) * inward.y) / n
                    })
                    .fold(f64::INFINITY, f64::min)
            });
        let friction_angle = cfg.friction.atan();
        let mut max_slope: f64 = 0.0;
        let mut steep = 0usize;
        let mut owners: Vec<i64> = Vec::new();
        for v in &touching {
            let slope = m.normal_at(v.x, v.y).z.clamp(-1.0, 1.0).acos();
            max_slope = max_slope.max(slope);
            steep += usize::from(slope > friction_angle);
            let o = self.ground.owner_at(v.x, v.y).map_or(-1, |k| k as i64);
            if !owners.contains(&o) {
                owners.push(o);
            }
        }
        FitSupport {
            touching: touching.len(),
            com_inside_m,
            max_slope_deg: max_slope.to_degrees(),
            steep_fraction: if touching.is_empty() {
                0.0
            } else {
                steep as f64 / touching.len() as f64
            },
            supporters: owners.len(),
        }
    }

    /// The inward slide of `WallConfig::slide_com` (session 20): `None` when the fit's
    /// CoM already lies `slide_com` inside its ground-map touching polygon or no slide up
    /// to `slide_max` reaches that with a pose passing the geometric tests; else the
    /// slid pose and its cost terms.
    fn slide_inward(
        &self,
        c: &Fitted,
        rim_pt: &Point3<f64>,
    ) -> Option<(Isometry3<f64>, WallCostTerms)> {
        const SLIDE_STEP: f64 = 0.02;
        let cfg = self.cfg;
        let enough = |t: &Isometry3<f64>| {
            self.fit_support(c.stone, t)
                .com_inside_m
                .is_some_and(|d| d >= cfg.slide_com)
        };
        if enough(&c.t_world_com) {
            return None;
        }
        let f = &self.target.faces[c.face];
        let inward = Vector3::new(-f.normal.x, -f.normal.y, 0.0).try_normalize(1e-9)?;
        let along = Vector3::new(f.axis_u.x, f.axis_u.y, 0.0).try_normalize(1e-9)?;
        let dirs = [
            inward,
            (inward + along).normalize(),
            (inward - along).normalize(),
            along,
            -along,
        ];
        let q = c.t_world_com.rotation;
        let rv = self.rotated_hull(c.stone, &q);
        let p0 = Point3::from(c.t_world_com.translation.vector);
        let steps = (cfg.slide_max / SLIDE_STEP).round() as usize;
        for k in 1..=steps {
            let s = k as f64 * SLIDE_STEP;
            for d in &dirs {
                let mut p = p0 + d * s;
                p.z -= self.ground.map.min_clearance(&p, &rv);
                if p.z > p0.z + SLIDE_STEP {
                    continue;
                }
                let t = Isometry3::from_parts(Translation3::from(p.coords), q);
                if enough(&t) {
                    let (terms, outcome) = self.evaluate_fitted_at(c, rim_pt, &t);
                    if outcome.is_none() {
                        return Some((t, terms));
                    }
                }
            }
        }
        None
    }

    /// [`Ctx::evaluate`], optionally without the ground-map support check (for fits
    /// whose support physics judges with the real contact set), and for a hearting
    /// stone (`hearting`: no eq. 7.1, no inward top test, the face terms replaced by
    /// `cfg.hearting_cost`).
    #[allow(clippy::too_many_arguments)]
    fn evaluate_with(
        &self,
        stone: usize,
        face: usize,
        rim_pt: &Point3<f64>,
        edge_mid: &Point3<f64>,
        q: &UnitQuaternion<f64>,
        p: &Point3<f64>,
        check_support: bool,
        hearting: bool,
    ) -> (WallCostTerms, Option<CandidateOutcome>) {
        let s = &self.stones[stone];
        let cfg = self.cfg;
        let f = &self.target.faces[face];
        let t = Isometry3::from_parts(Translation3::from(p.coords), *q);
        let mut terms = WallCostTerms::default();
        // tilt cap (session 21): cheapest test, before any geometry
        if let Some(c) = s.current_orientation {
            terms.tilt_rad = super::vertical_tilt(&c, q);
            if terms.tilt_rad > cfg.max_tilt {
                return (terms, Some(CandidateOutcome::Tilted(terms.tilt_rad)));
            }
        }
        let hull = s.lite.transformed(&t);
        // inside the target
        let mut worst: f64 = f64::NEG_INFINITY;
        for v in &hull.vertices {
            let (d, covered) = self.target.outside_distance(v);
            if !covered {
                return (terms, Some(CandidateOutcome::BeyondEnds));
            }
            worst = worst.max(d);
            if let Some(zt) = self.target.top_at(v.x, v.y) {
                worst = worst.max(v.z - zt);
            }
        }
        if worst > cfg.face_tolerance {
            return (terms, Some(CandidateOutcome::OutsideTarget(worst)));
        }
        // course rule: the stone's lowest point within the band above the course level
        if let Some((level, band)) = self.course.filter(|_| !cfg.course_section) {
            let zb = hull
                .vertices
                .iter()
                .map(|v| v.z)
                .fold(f64::INFINITY, f64::min);
            if zb > level + band + 1e-9 {
                return (terms, Some(CandidateOutcome::AboveCourse(zb - level)));
            }
            terms.course_height_m = (zb - level).max(0.0);
        }
        // eq. 7.1
        let e = t * edge_mid;
        let d = ((p.x - e.x).powi(2) + (p.y - e.y).powi(2)).sqrt();
        let h = p.z - e.z;
        if !hearting && h > 1e-6 && d / h <= cfg.min_d_over_h {
            return (terms, Some(CandidateOutcome::DepthRatio(d / h)));
        }
        // static support on the ground map: CoM over the polygon of touching vertices
        let m = &self.ground.map;
        let touching = self.touching_vertices(&hull);
        let supported = SupportPolygon::from_points(&touching, 0.01, &Vector3::z())
            .is_some_and(|sp| sp.contains_projection(p, &-Vector3::z(), cfg.support_margin))
            || (cfg.bottom_support && check_support && self.bottom_supported(&hull, p));
        if check_support && !supported {
            return (terms, Some(CandidateOutcome::NoSupport(touching.len())));
        }
        // rasterise the hull over its footprint: top (with normal) and bottom
        let (lo, hi) = hull.aabb();
        let cell = cfg.score_cell;
        let gx0 = m.x0 + ((lo.x - m.x0) / cell).floor() * cell;
        let gy0 = m.y0 + ((lo.y - m.y0) / cell).floor() * cell;
        let nx = ((hi.x - gx0) / cell).ceil() as usize + 1;
        let ny = ((hi.y - gy0) / cell).ceil() as usize + 1;
        let mut top = vec![(f64::NEG_INFINITY, Vector3::zeros()); nx * ny];
        let mut bot = vec![f64::INFINITY; nx * ny];
        for ti in 0..hull.triangles.len() {
            let an = hull.area_normal(ti);
            let Some(n) = an.try_normalize(1e-15) else {
                continue;
            };
            raster_triangle(hull.corners(ti), gx0, gy0, cell, nx, ny, |ix, iy, z| {
                let i = ix + nx * iy;
                if z > top[i].0 {
                    top[i] = (z, n);
                }
                if z < bot[i] {
                    bot[i] = z;
                }
            });
        }
        let mut n_top = Vector3::zeros();
        let mut gap_under = 0.0;
        let mut under: Vec<f64> = Vec::new();
        for iy in 0..ny {
            for ix in 0..nx {
                let i = ix + nx * iy;
                if bot[i].is_finite() {
                    let x = gx0 + ix as f64 * cell;
                    let y = gy0 + iy as f64 * cell;
                    let g = m.height_at(x, y);
                    gap_under += (bot[i] - g).max(0.0) * cell * cell;
                    n_top += top[i].1;
                    under.push(g);
                }
            }
        }
        // course rule on the section (session 8): the ground under the footprint
        if let Some((level, band)) = self.course.filter(|_| cfg.course_section) {
            let g = section::median(&mut under).unwrap_or(p.z);
            if g > level + band + 1e-9 {
                return (terms, Some(CandidateOutcome::AboveCourse(g - level)));
            }
            terms.course_height_m = (g - level).max(0.0);
        }
        let n_top = n_top.try_normalize(1e-12).unwrap_or_else(Vector3::z);
        let e_y = -f.normal;
        let (ey, ez) = (e_y.dot(&n_top), n_top.z);
        if (!hearting && ey < cfg.min_top_inward) || ez <= cfg.min_top_up {
            return (terms, Some(CandidateOutcome::TopNormal(ey, ez)));
        }
        let vol = s.mass.volume;
        if hearting {
            terms.gap_under_m3 = gap_under;
            terms.hearting = cfg.hearting_cost;
            return (self.totals(stone, terms, rim_pt, q, vol, p.z), None);
        }
        // outer face: distance to the goal face over the stone's projection on it
        let fc: Vec<Point3<f64>> = hull
            .vertices
            .iter()
            .map(|v| {
                Point3::new(
                    f.u_of(v),
                    v.z,
                    f.signed_distance(v).unwrap_or(f64::NEG_INFINITY),
                )
            })
            .collect();
        let (mut ulo, mut uhi, mut zlo, mut zhi) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for c in &fc {
            ulo = ulo.min(c.x);
            uhi = uhi.max(c.x);
            zlo = zlo.min(c.y);
            zhi = zhi.max(c.y);
        }
        let fnu = ((uhi - ulo) / cell).ceil() as usize + 1;
        let fnz = ((zhi - zlo) / cell).ceil() as usize + 1;
        let mut smax = vec![f64::NEG_INFINITY; fnu * fnz];
        raster_max(&fc, &hull.triangles, ulo, zlo, cell, fnu, fnz, &mut smax);
        let tol =
            cfg.face_accuracy * face_tolerance_scale(vol, self.v_median, cfg.face_miss_scaled);
        let fs = face_stats(&smax, fnu, cell, tol);
        terms.gap_under_m3 = gap_under;
        terms.gap_face_m3 = fs.gap_face_m3;
        terms.face_miss_fraction = fs.miss_fraction;
        terms.face_setback_fraction = fs.setback_fraction;
        terms.face_open_top_fraction = fs.open_top_fraction;
        terms.face_mean_distance_m = fs.mean_distance_m;
        (self.totals(stone, terms, rim_pt, q, vol, p.z), None)
    }

    /// Support judged on the stone's whole bottom surface (session 12): the hull's
    /// lowest surface rasterised on the ground map's grid, and its vertices; the points
    /// within `support_tolerance` of the ground (or below it) form the support polygon,
    /// which must hold the CoM projection `support_margin` inside (the vertex-only test
    /// misses a stone whose flat bottom rests on a neighbour's ridge).
    fn bottom_supported(&self, hull: &crate::mesh::StoneMesh, p: &Point3<f64>) -> bool {
        let cfg = self.cfg;
        let m = &self.ground.map;
        let mut touching = self.touching_vertices(hull);
        let (lo, hi) = hull.aabb();
        let cell = m.cell;
        let gx0 = m.x0 + ((lo.x - m.x0) / cell).floor() * cell;
        let gy0 = m.y0 + ((lo.y - m.y0) / cell).floor() * cell;
        let nx = ((hi.x - gx0) / cell).ceil() as usize + 1;
        let ny = ((hi.y - gy0) / cell).ceil() as usize + 1;
        let mut bot = vec![f64::INFINITY; nx * ny];
        for ti in 0..hull.triangles.len() {
            raster_triangle(hull.corners(ti), gx0, gy0, cell, nx, ny, |ix, iy, z| {
                let i = ix + nx * iy;
                if z < bot[i] {
                    bot[i] = z;
                }
            });
        }
        for iy in 0..ny {
            for ix in 0..nx {
                let z = bot[ix + nx * iy];
                if z.is_finite() {
                    let x = gx0 + ix as f64 * cell;
                    let y = gy0 + iy as f64 * cell;
                    if z - m.height_at(x, y) <= cfg.support_tolerance {
                        touching.push(Point3::new(x, y, z));
                    }
                }
            }
        }
        SupportPolygon::from_points(&touching, 0.01, &Vector3::z())
            .is_some_and(|sp| sp.contains_projection(p, &-Vector3::z(), cfg.support_margin))
    }

    /// The height, rotation and size terms of `terms` and the weighted total (the tilt term
    /// is set by [`Ctx::evaluate_with`], before its cap).
    fn totals(
        &self,
        stone: usize,
        mut terms: WallCostTerms,
        rim_pt: &Point3<f64>,
        q: &UnitQuaternion<f64>,
        vol: f64,
        com_z: f64,
    ) -> WallCostTerms {
        let cfg = self.cfg;
        let s = &self.stones[stone];
        terms.height_m = (rim_pt.z - self.zmin_rim).max(0.0);
        terms.rotation_rad = s.current_orientation.map(|c| c.angle_to(q)).unwrap_or(0.0);
        terms.size_shortfall = if self.v_max > 0.0 {
            (1.0 - vol / self.v_max).clamp(0.0, 1.0)
        } else {
            0.0
        };
        terms.course_size_shortfall = self.course_size.get(stone).copied().unwrap_or(0.0);
        if cfg.w_course_mass > 0.0 {
            let (ranks, z0, h) = self.course_mass;
            let mu = ranks.get(stone).copied().unwrap_or(1.0);
            terms.course_mass = course_mass_term(mu, rim_pt.z, z0, h);
        }
        let height = if self.course.is_some() {
            terms.course_height_m
        } else {
            terms.height_m
        };
        terms.total = cfg.w_size * terms.size_shortfall
            + cfg.w_course_size * terms.course_size_shortfall
            + cfg.w_course_mass * terms.course_mass
            + cfg.w_gap_under * terms.gap_under_m3 / vol
            + cfg.w_gap_face * terms.gap_face_m3 / vol
            + cfg.w_face_miss * charged_face_miss(&terms, cfg.face_miss_open_top)
            + terms.hearting
            + cfg.w_height * height
            + cfg.w_rotation * terms.rotation_rad
            + cfg.w_tilt * terms.tilt_rad;
        if cfg.w_reserve > 0.0 {
            let (deadlines, z_top) = self.reserve;
            if let Some(&zd) = deadlines.get(stone) {
                terms.reserve = cfg.w_reserve * (1.0 - reserve_room(zd, com_z, z_top));
                terms.total *= 1.0 - terms.reserve;
            }
        }
        terms
    }
}

/// Where a body supported at `support` (world points) with its CoM over `c` (x, y)
/// tips: `None` when `c` lies inside the support polygon; else the pivot point and the
/// rotation axis (unsigned): the polygon edge nearest to `c`, or the horizontal axis
/// normal to the offset from the nearest support point.
fn tip_axis(support: &[Point3<f64>], c: [f64; 2]) -> Option<(Point3<f64>, Vector3<f64>)> {
    let hull = hull_2d(support);
    let n = hull.len();
    if n >= 3 {
        let inside = (0..n).all(|i| {
            let (a, b) = (support[hull[i]], support[hull[(i + 1) % n]]);
            (b.x - a.x) * (c[1] - a.y) - (b.y - a.y) * (c[0] - a.x) >= 0.0
        });
        if inside {
            return None;
        }
    }
    let mut best: Option<(f64, Point3<f64>, Vector3<f64>)> = None;
    let mut consider = |d: f64, pivot: Point3<f64>, axis: Vector3<f64>| {
        if best.as_ref().is_none_or(|b| d < b.0) {
            best = Some((d, pivot, axis));
        }
    };
    for i in 0..n {
        let a = support[hull[i]];
        let off = Vector3::new(c[0] - a.x, c[1] - a.y, 0.0);
        consider(off.norm(), a, Vector3::z().cross(&off));
        if n >= 2 {
            let b = support[hull[(i + 1) % n]];
            let e = Vector3::new(b.x - a.x, b.y - a.y, 0.0);
            let l2 = e.norm_squared();
            if l2 > 1e-12 {
                let t = off.dot(&e) / l2;
                if t > 1e-6 && t < 1.0 - 1e-6 {
                    consider((off - e * t).norm(), a, b - a);
                }
            }
        }
    }
    best.map(|(_, p, a)| (p, a))
}

/// Indices of the 2-D (x, y) convex hull of `pts`, counter-clockwise (monotone chain);
/// fewer than 3 indices for degenerate sets.
fn hull_2d(pts: &[Point3<f64>]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..pts.len()).collect();
    idx.sort_by(|&a, &b| {
        pts[a]
            .x
            .total_cmp(&pts[b].x)
            .then(pts[a].y.total_cmp(&pts[b].y))
    });
    idx.dedup_by(|a, b| {
        (pts[*a].x - pts[*b].x).abs() < 1e-9 && (pts[*a].y - pts[*b].y).abs() < 1e-9
    });
    if idx.len() < 3 {
        return idx;
    }
    let cross = |o: usize, a: usize, b: usize| {
        (pts[a].x - pts[o].x) * (pts[b].y - pts[o].y)
            - (pts[a].y - pts[o].y) * (pts[b].x - pts[o].x)
    };
    let mut h: Vec<usize> = Vec::with_capacity(2 * idx.len());
    for &i in &idx {
        while h.len() >= 2 && cross(h[h.len() - 2], h[h.len() - 1], i) <= 1e-12 {
            h.pop();
        }
        h.push(i);
    }
    let lower = h.len() + 1;
    for &i in idx.iter().rev().skip(1) {
        while h.len() >= lower && cross(h[h.len() - 2], h[h.len() - 1], i) <= 1e-12 {
            h.pop();
        }
        h.push(i);
    }
    h.pop();
    h
}

/// Result of settling one candidate.
struct Settled {
    t_world_com: Isometry3<f64>,
    moved: f64,
    rotated: f64,
    speed: f64,
    neighbour_moved: f64,
    margin: Option<f64>,
    /// Vertical shift applied to start at contact (`WallConfig::contact_start`; m).
    start_dz: f64,
    /// End poses of the dynamic neighbours (index into `as_built.placed`, CoM pose).
    neighbours_end: Vec<(usize, Isometry3<f64>)>,
}

impl Settled {
    fn outcome(&self, cfg: &WallConfig) -> CandidateOutcome {
        if self.moved > cfg.max_settle_move
            || self.rotated > cfg.max_settle_rotation
            || self.speed > cfg.rest_speed
        {
            CandidateOutcome::Unsettled(self.moved, self.rotated, self.speed)
        } else if self.neighbour_moved > cfg.max_neighbour_move {
            CandidateOutcome::NeighbourMoved(self.neighbour_moved)
        } else if let Some(m) = self.margin.filter(|&m| m < cfg.min_margin) {
            CandidateOutcome::Unstable(m)
        } else {
            CandidateOutcome::Feasible
        }
    }
}

fn radius_of(s: &WallStone) -> f64 {
    s.lite
        .vertices
        .iter()
        .map(|v| v.coords.norm())
        .fold(0.0, f64::max)
}

fn settle(
    ctx: &Ctx<'_>,
    as_built: &AsBuilt,
    stone: usize,
    t_world_com: &Isometry3<f64>,
) -> Result<Settled> {
    settle_damped(ctx, as_built, stone, t_world_com, 0.0)
}

/// [`settle`] with the candidate body's linear and angular velocity damped by `damping`
/// (1/s; 0 = undamped, the physical settle). Used only to find a rest pose near the fit
/// (`WallConfig::roll_damping`); every rest pose found that way is judged again undamped.
fn settle_damped(
    ctx: &Ctx<'_>,
    as_built: &AsBuilt,
    stone: usize,
    t_world_com: &Isometry3<f64>,
    damping: f64,
) -> Result<Settled> {
    let cfg = ctx.cfg;
    let s = &ctx.stones[stone];
    let c = Point3::from(t_world_com.translation.vector);
    let rc = radius_of(s);
    let mut world = wall_world(cfg);
    let terrain_coll = terrain_collider(
        &as_built.terrain,
        Some((c.x, c.y, rc + 2.0)),
        cfg.friction,
        cfg.resampled_region_collider,
    )?;
    let (_, terrain_handle) = world.insert(RigidBodyBuilder::fixed(), terrain_coll);
    // neighbours
    let mut blocks_dyn: Vec<(
        usize,
        rapier3d_f64::prelude::RigidBodyHandle,
        ColliderHandle,
    )> = Vec::new();
    let mut fixed_colls: Vec<ColliderHandle> = vec![terrain_handle];
    // fixed neighbours (placed index, centre-of-mass pose) for the polygon contacts
    let mut fixed_stones: Vec<(usize, Isometry3<f64>)> = Vec::new();
    let mut start = Vec::new();
    for (k, p) in as_built.placed.iter().enumerate() {
        let tp = p.stone.com_pose(&p.t_world_stone);
        let d = (Point3::from(tp.translation.vector) - c).norm();
        let rp = radius_of(&p.stone);
        if d > rc + rp + 1.5 {
            continue;
        }
        let dynamic = d <= rc + rp + 0.3 && !p.stone.anchored;
        let ty = if dynamic {
            RigidBodyType::Dynamic
        } else {
            RigidBodyType::Fixed
        };
        let (b, h) = add_stone(&mut world, &p.stone.phys, &tp, ty, cfg.friction);
        if dynamic {
            blocks_dyn.push((k, b, h));
            start.push(tp);
        } else {
            fixed_colls.push(h);
            fixed_stones.push((k, tp));
        }
    }
    // session 13: start at contact (lowered or raised onto the first collider below)
    let start_dz = if cfg.contact_start {
        contact_drop(&world, s, t_world_com)
    } else {
        None
    };
    let mut fitted_pose = *t_world_com;
    if let Some(dz) = start_dz {
        fitted_pose.translation.vector.z += dz;
    }
    let t_world_com = &fitted_pose;
    let (cb, ch) = add_stone(
        &mut world,
        &s.phys,
        t_world_com,
        RigidBodyType::Dynamic,
        cfg.friction,
    );
    if damping > 0.0
        && let Some(b) = world.bodies.get_mut(cb)
    {
        b.set_linear_damping(damping);
        b.set_angular_damping(damping);
    }
    let steps = (cfg.settle_time / cfg.dt).ceil() as usize;
    // speed = mean over the last quarter of the settling time (robust to contact jitter)
    let window = (steps / 4).max(1);
    let mut mark = *t_world_com;
    for k in 0..steps {
        if k + window == steps
            && let Some(b) = world.bodies.get(cb)
        {
            mark = iso_from_glam(b.position());
        }
        world.step();
    }
    let gone = || PlannerError::Solver("candidate body vanished from the physics world".into());
    let mut end = iso_from_glam(world.bodies.get(cb).ok_or_else(gone)?.position());
    let mut span = window as f64 * cfg.dt;
    let speed_of = |end: &Isometry3<f64>, mark: &Isometry3<f64>, span: f64| {
        ((end.translation.vector - mark.translation.vector).norm()
            + end.rotation.angle_to(&mark.rotation) * rc)
            / span
    };
    // session 16: a candidate still moving within the limits settles on
    if cfg.settle_extend > 0.0
        && speed_of(&end, &mark, span) > cfg.max_wall_creep
        && (end.translation.vector - t_world_com.translation.vector).norm() <= cfg.max_settle_move
        && end.rotation.angle_to(&t_world_com.rotation) <= cfg.max_settle_rotation
    {
        let more = (cfg.settle_extend / cfg.dt).ceil() as usize;
        let w2 = (more / 4).max(1);
        for k in 0..more {
            if k + w2 == more
                && let Some(b) = world.bodies.get(cb)
            {
                mark = iso_from_glam(b.position());
            }
            world.step();
        }
        end = iso_from_glam(world.bodies.get(cb).ok_or_else(gone)?.position());
        span = w2 as f64 * cfg.dt;
    }
    let moved = (end.translation.vector - t_world_com.translation.vector).norm();
    let rotated = end.rotation.angle_to(&t_world_com.rotation);
    let speed = speed_of(&end, &mark, span);
    let mut neighbour_moved: f64 = 0.0;
    let mut neighbours_end: Vec<(usize, Isometry3<f64>)> = Vec::new();
    for ((k, b, _), t0) in blocks_dyn.iter().zip(&start) {
        if let Some(bb) = world.bodies.get(*b) {
            let p = iso_from_glam(bb.position());
            neighbours_end.push((*k, p));
            let d = (p.translation.vector - t0.translation.vector).norm();
            let base = ctx.base_move.get(*k).copied().unwrap_or(0.0);
            neighbour_moved = neighbour_moved.max(d - base);
        }
    }
    let mut margin = None;
    if cfg.use_equilibrium
        && moved <= cfg.max_settle_move
        && neighbour_moved <= cfg.max_neighbour_move
    {
        // blocks: candidate (0) and dynamic neighbours (1..)
        let mut colls: Vec<(ColliderHandle, ContactBody)> = vec![(ch, ContactBody::Block(0))];
        let mut blocks = vec![Block {
            mass: s.mass().mass,
            com: Point3::from(end.translation.vector),
        }];
        for (j, (k, b, h)) in blocks_dyn.iter().enumerate() {
            colls.push((*h, ContactBody::Block(j + 1)));
            let com = world
                .bodies
                .get(*b)
                .map(|bb| Point3::from(vec_from_glam(bb.translation())))
                .unwrap_or_else(Point3::origin);
            blocks.push(Block {
                mass: as_built.placed[*k].stone.mass().mass,
                com,
            });
        }
        let eq = EquilibriumConfig {
            friction: cfg.friction,
            ..EquilibriumConfig::default()
        };
        if cfg.polygon_contacts
            && let Some(m) = polygon_margin(
                &world,
                as_built,
                s,
                &end,
                &blocks_dyn,
                &fixed_stones,
                &blocks,
                cfg,
                &eq,
            )?
        {
            margin = Some(m);
        } else {
            world.detect_collisions(&(), &());
            let mut contacts = Vec::new();
            for (i, &(ci, bi)) in colls.iter().enumerate() {
                for &(cj, bj) in colls.iter().take(i) {
                    for wc in contacts_between(&world, cj, ci, cfg.contact_gap) {
                        contacts.push(Contact {
                            point: wc.point,
                            normal: wc.normal,
                            a: bj,
                            b: bi,
                        });
                    }
                }
                for &g in &fixed_colls {
                    for wc in contacts_between(&world, g, ci, cfg.contact_gap) {
                        contacts.push(Contact {
                            point: wc.point,
                            normal: wc.normal,
                            a: ContactBody::Ground,
                            b: bi,
                        });
                    }
                }
            }
            margin = Some(check_equilibrium(&blocks, &contacts, &eq)?.margin);
        }
    }
    Ok(Settled {
        t_world_com: end,
        moved,
        rotated,
        speed,
        neighbour_moved,
        margin,
        start_dz: start_dz.unwrap_or(0.0),
        neighbours_end,
    })
}

/// Deepest overlap (m) of the candidate `stone` at `t_world_com` with a placed stone at
/// the start of a whole-wall check (placed stones at their as-built poses, or at
/// `from_poses` where given): diagnosis of how far the check starts out of contact
/// equilibrium (session 13).
fn start_overlap(
    as_built: &AsBuilt,
    from_poses: &[(usize, Isometry3<f64>)],
    stone: &WallStone,
    t_world_com: &Isometry3<f64>,
) -> f64 {
    use rapier3d_f64::parry::query::contact;
    let pc = crate::convert::iso_to_glam(t_world_com);
    let rc = radius_of(stone);
    let mut deepest: f64 = 0.0;
    for (k, p) in as_built.placed.iter().enumerate() {
        let t = from_poses
            .iter()
            .find(|(j, _)| *j == k)
            .map_or_else(|| p.stone.com_pose(&p.t_world_stone), |(_, t)| *t);
        if (t.translation.vector - t_world_com.translation.vector).norm()
            > rc + radius_of(&p.stone) + 0.05
        {
            continue;
        }
        let pk = crate::convert::iso_to_glam(&t);
        if let Ok(Some(c)) = contact(
            &pc,
            stone.phys.shape.as_ref(),
            &pk,
            p.stone.phys.shape.as_ref(),
            0.0,
        ) {
            deepest = deepest.max(-c.dist);
        }
    }
    deepest
}

/// Counts a settle's start shift (`WallConfig::contact_start`) in `stats`.
fn note_start(stats: &mut WallPlanStats, st: &Settled) {
    if st.start_dz > 1e-3 {
        stats.start_raised += 1;
        stats.start_raised_max = stats.start_raised_max.max(st.start_dz);
    } else if st.start_dz < -1e-3 {
        stats.start_lowered += 1;
        stats.start_lowered_max = stats.start_lowered_max.max(-st.start_dz);
    }
}

/// Lift above the fitted pose from which a candidate is lowered onto its support
/// (`WallConfig::contact_start`; m).
const CONTACT_LIFT: f64 = 0.1;
/// Furthest a candidate is lowered below its fitted pose to reach contact (m).
const CONTACT_REACH: f64 = 0.05;

/// Vertical shift that puts the stone `s` at `t_world_com` in contact with the
/// colliders of `world` (session 13): lifted by [`CONTACT_LIFT`] and cast straight
/// down onto the first collider below. `None` when it still overlaps something when
/// lifted (wedged sideways), when nothing is hit within [`CONTACT_REACH`] below the
/// fitted pose, or when a shape pair is not supported by the cast.
fn contact_drop(
    world: &rapier3d_f64::prelude::PhysicsWorld,
    s: &WallStone,
    t_world_com: &Isometry3<f64>,
) -> Option<f64> {
    use rapier3d_f64::parry::query::{ShapeCastOptions, cast_shapes, intersection_test};
    let mut lifted = *t_world_com;
    lifted.translation.vector.z += CONTACT_LIFT;
    let pose = crate::convert::iso_to_glam(&lifted);
    let down = rapier3d_f64::math::Vector::new(0.0, 0.0, -1.0);
    let zero = rapier3d_f64::math::Vector::ZERO;
    let opts = ShapeCastOptions {
        max_time_of_impact: CONTACT_LIFT + CONTACT_REACH,
        target_distance: 0.0,
        stop_at_penetration: true,
        compute_impact_geometry_on_penetration: false,
    };
    let shape = s.phys.shape.as_ref();
    let mut toi: Option<f64> = None;
    for (_, c) in world.colliders.iter() {
        if intersection_test(&pose, shape, c.position(), c.shape())
            .ok()?
            .intersecting
        {
            return None;
        }
        if let Some(hit) =
            cast_shapes(&pose, down, shape, c.position(), zero, c.shape(), opts).ok()?
        {
            toi = Some(toi.map_or(hit.time_of_impact, |t: f64| t.min(hit.time_of_impact)));
        }
    }
    toi.map(|t| CONTACT_LIFT - t)
}

/// Margin of the settled candidate (block 0) and its dynamic neighbours from the
/// polygon contacts of `wall::contacts`; `None` when a shape is not a polyhedron.
#[allow(clippy::too_many_arguments)]
fn polygon_margin(
    world: &rapier3d_f64::prelude::PhysicsWorld,
    as_built: &AsBuilt,
    s: &WallStone,
    end: &Isometry3<f64>,
    blocks_dyn: &[(
        usize,
        rapier3d_f64::prelude::RigidBodyHandle,
        ColliderHandle,
    )],
    fixed_stones: &[(usize, Isometry3<f64>)],
    blocks: &[Block],
    cfg: &WallConfig,
    eq: &EquilibriumConfig,
) -> Result<Option<f64>> {
    let mut bodies = Vec::with_capacity(blocks_dyn.len() + 1);
    let Some(b0) = PolyBody::new(&s.phys, end) else {
        return Ok(None);
    };
    bodies.push(b0);
    for (k, b, _) in blocks_dyn {
        let stone = &as_built.placed[*k].stone;
        let pose = world.bodies.get(*b).map_or_else(
            || stone.com_pose(&as_built.placed[*k].t_world_stone),
            |bb| iso_from_glam(bb.position()),
        );
        let Some(pb) = PolyBody::new(&stone.phys, &pose) else {
            return Ok(None);
        };
        bodies.push(pb);
    }
    let mut fixed = Vec::with_capacity(fixed_stones.len());
    for (k, pose) in fixed_stones {
        let Some(pb) = PolyBody::new(&as_built.placed[*k].stone.phys, pose) else {
            return Ok(None);
        };
        fixed.push(pb);
    }
    let contacts = assembly_contacts(&as_built.terrain, &bodies, &fixed, cfg.contact_gap);
    Ok(Some(check_equilibrium(blocks, &contacts, eq)?.margin))
}

/// The least occluded approach: among a fan of retreat directions (vertical, tilted
/// 20° and 40° in 8 azimuths) the one along which the stone's hull vertices travel
/// farthest (up to 1.5 m) above the ground map; ties go to the steeper direction.
fn placement_direction(
    ground: &Ground,
    stone: &WallStone,
    t_world_com: &Isometry3<f64>,
) -> Vector3<f64> {
    let verts: Vec<Point3<f64>> = stone
        .lite
        .vertices
        .iter()
        .map(|v| t_world_com * v)
        .collect();
    let mut dirs = vec![Vector3::z()];
    for tilt in [20f64, 40.0] {
        let (st, ct) = tilt.to_radians().sin_cos();
        for k in 0..8 {
            let a = k as f64 * std::f64::consts::FRAC_PI_4;
            dirs.push(Vector3::new(st * a.cos(), st * a.sin(), ct));
        }
    }
    let step = ground.map.cell;
    let max_s = 1.5;
    let mut best = (f64::NEG_INFINITY, Vector3::z());
    for d in dirs {
        let mut clear = max_s;
        'walk: for k in 1..=((max_s / step) as usize) {
            let s = k as f64 * step;
            for v in &verts {
                let q = v + d * s;
                if q.z < ground.map.height_at(q.x, q.y) - 0.02 {
                    clear = s;
                    break 'walk;
                }
            }
        }
        if clear > best.0 + 1e-9 {
            best = (clear, d);
        }
    }
    -best.1
}

/// Plans the next stone of a double-faced wall: which stone of `stones`, where, and
/// from which direction (see the [module docs](crate::wall)).
///
/// # Errors
/// An invalid config, an empty inventory, a terrain that does not meet the target
/// (no rim point on any face), a failing port. "No candidate survived" is not an
/// error: it is [`WallPlanStatus::NoSolution`] with the reason.
pub fn plan_next_stone<P: WallPorts + ?Sized>(
    target: &WallTarget,
    as_built: &AsBuilt,
    stones: &[WallStone],
    cfg: &WallConfig,
    ports: &mut P,
) -> Result<WallPlan> {
    let t0 = Instant::now();
    cfg.validate()?;
    if stones.is_empty() {
        return Err(PlannerError::EmptyInventory);
    }
    // session 19: contact recycling in the whole-wall checks on rough terrain only
    let rough_cfg;
    let rough = cfg.wall_check_recycling == 0.0
        && cfg.rough_check_recycling > 0.0
        && terrain_roughness(target, &as_built.terrain).is_some_and(|r| r > cfg.rough_terrain_rms);
    let cfg = if rough {
        rough_cfg = WallConfig {
            wall_check_recycling: cfg.rough_check_recycling,
            ..*cfg
        };
        &rough_cfg
    } else {
        cfg
    };
    let mut tried: Vec<usize> = Vec::new();
    let mut band = cfg.rim_height_band;
    // session 12: plan on the as-built wall settled once
    let settled;
    let mut as_built_settle = None;
    let as_built = if cfg.settle_as_built && !as_built.placed.is_empty() {
        let (s, m) = settled_as_built(as_built, cfg)?;
        settled = s;
        as_built_settle = Some(m);
        &settled
    } else {
        as_built
    };
    let base = baseline_moves(as_built, cfg)?;
    let mut all_reports: Vec<CandidateReport> = Vec::new();
    // big stones first (session 9): one pass with the largest stones only, low down
    let mut big_reason: Option<String> = None;
    let mut big_worst: Option<WallMotion> = None;
    let mut big_stats: Option<WallPlanStats> = None;
    if let Some(big) = big_first_stones(target, as_built, stones, cfg)? {
        let subset: Vec<WallStone> = big.iter().map(|&i| stones[i].clone()).collect();
        let mut tried_big: Vec<usize> = Vec::new();
        let mut p = plan_band(
            target,
            as_built,
            &subset,
            cfg,
            ports,
            t0,
            &mut tried_big,
            &base,
            0,
            false,
        )?;
        p.stone = p.stone.and_then(|i| big.get(i).copied());
        for c in &mut p.candidates {
            c.stone = big.get(c.stone).copied().unwrap_or(c.stone);
        }
        if p.status == WallPlanStatus::Planned {
            p.reason = format!(
                "{} (big stones first: {} of {})",
                p.reason,
                big.len(),
                stones.len()
            );
            p.stone_stages = diagnose::stone_stages(stones.len(), &p.candidates);
            p.stats.as_built_settle = as_built_settle;
            return Ok(p);
        }
        big_worst = p.stats.wall_moved_worst;
        big_stats = Some(p.stats);
        big_reason = Some(format!(
            "big stones first ({} of {}) found nothing: {}",
            big.len(),
            stones.len(),
            p.reason
        ));
        all_reports.append(&mut p.candidates);
    }
    let mut plan = plan_band(
        target, as_built, stones, cfg, ports, t0, &mut tried, &base, 0, false,
    )?;
    plan.stats.wall_moved_worst = merge_motion(big_worst, plan.stats.wall_moved_worst);
    if let Some(b) = &big_stats {
        plan.stats.merge_blame(b);
    }
    if let Some(r) = big_reason {
        plan.reason = format!("{} (after: {r})", plan.reason);
    }
    // one more pass with `pass_cfg`; its reason says why it ran (`why`) and what the
    // pass before it found
    let mut replan = |plan: &mut WallPlan,
                      pass_cfg: &WallConfig,
                      tried: &mut Vec<usize>,
                      why: String,
                      drop: usize,
                      on_edge: bool|
     -> Result<()> {
        let first = plan.reason.clone();
        let worst = plan.stats.wall_moved_worst;
        let probe = plan.stats.support_probe;
        let prev = plan.stats;
        all_reports.append(&mut plan.candidates);
        *plan = plan_band(
            target, as_built, stones, pass_cfg, ports, t0, tried, &base, drop, on_edge,
        )?;
        plan.stats.start_raised += prev.start_raised;
        plan.stats.start_lowered += prev.start_lowered;
        plan.stats.start_raised_max = plan.stats.start_raised_max.max(prev.start_raised_max);
        plan.stats.start_lowered_max = plan.stats.start_lowered_max.max(prev.start_lowered_max);
        plan.stats.wall_moved_worst = merge_motion(worst, plan.stats.wall_moved_worst);
        plan.stats.support_probe = probe.plus(plan.stats.support_probe);
        plan.stats.merge_blame(&prev);
        plan.reason = format!("{} ({why} after: {first})", plan.reason);
        Ok(())
    };
    for _ in 0..cfg.band_widenings {
        if plan.status == WallPlanStatus::Planned || plan.stats.candidate_rim_points == 0 {
            break;
        }
        band *= 2.0;
        let wider = WallConfig {
            rim_height_band: band,
            course_band: cfg.course_band * band / cfg.rim_height_band,
            ..*cfg
        };
        let why = format!("rim band widened to {band:.2} m");
        replan(&mut plan, &wider, &mut tried, why, 0, false)?;
    }
    // hearting as the last resort (session 8): one more pass over every rim point at the
    // widest band, hearting candidates added
    if cfg.hearting_fallback && plan.status != WallPlanStatus::Planned {
        let last = WallConfig {
            rim_height_band: band,
            course_band: cfg.course_band * band / cfg.rim_height_band,
            hearting_candidates: true,
            ..*cfg
        };
        tried.clear();
        let why = format!("hearting fallback at the {band:.2} m band");
        replan(&mut plan, &last, &mut tried, why, 0, false)?;
    }
    // the rescue pass (session 13): every rim point again at the widest band, with the
    // search budgets (not the physics thresholds) multiplied
    if cfg.rescue_budget > 0
        && plan.status != WallPlanStatus::Planned
        && plan.stats.candidate_rim_points > 0
    {
        let f = cfg.rescue_budget;
        let rounds = f + 1;
        let rescue = WallConfig {
            rim_height_band: band,
            course_band: cfg.course_band * band / cfg.rim_height_band,
            max_rim_points_per_face: cfg.max_rim_points_per_face * f,
            rest_rim_points: cfg.rest_rim_points * f,
            prescreen_candidates: cfg.prescreen_candidates * f,
            max_physics_rounds: cfg.max_physics_rounds * f,
            roll_candidates: cfg.roll_candidates * f,
            final_check_candidates: cfg.final_check_candidates * f,
            wall_check_rounds: rounds,
            min_feasible: cfg.verify_candidates.max(1) * rounds,
            ..*cfg
        };
        tried.clear();
        let why = format!("rescue pass (budget x{f}) at the {band:.2} m band");
        replan(&mut plan, &rescue, &mut tried, why, 0, false)?;
    }
    // the drop fallback (session 25): the stones dropped over the lowest ground nodes
    // inside the target, as the only candidates of one more pass at the widest band
    if cfg.drop_fallback > 0 && plan.status != WallPlanStatus::Planned {
        let drop = WallConfig {
            rim_height_band: band,
            course_band: cfg.course_band * band / cfg.rim_height_band,
            rest_candidates: false,
            valley_candidates: false,
            seat_candidates: false,
            gap_candidates: false,
            edge_candidates: false,
            hearting_candidates: false,
            max_physics_rounds: 2 * cfg.max_physics_rounds,
            min_feasible: cfg.drop_checks.max(1),
            wall_check_budget: cfg.drop_checks.max(1),
            ..*cfg
        };
        tried.clear();
        let why = format!(
            "drop fallback over the {} lowest ground nodes",
            cfg.drop_fallback
        );
        replan(&mut plan, &drop, &mut tried, why, cfg.drop_fallback, false)?;
        // stones on edge over the same drop points (session 28, `WallConfig::edge_drop`):
        // the stones wider than the target there, their smallest principal axis across
        // the wall, as the only candidates of one more pass
        if cfg.edge_drop && plan.status != WallPlanStatus::Planned {
            tried.clear();
            let why = format!(
                "on-edge drop over the {} lowest ground nodes",
                cfg.drop_fallback
            );
            replan(&mut plan, &drop, &mut tried, why, cfg.drop_fallback, true)?;
        }
    }
    all_reports.extend(plan.candidates.iter().cloned());
    plan.stone_stages = diagnose::stone_stages(stones.len(), &all_reports);
    plan.stats.as_built_settle = as_built_settle;
    plan.stats.rough_recycling = rough;
    // session 17: say when every failed whole-wall check blamed one placed stone
    if let Some(k) = plan
        .stats
        .blocking_stone()
        .filter(|_| plan.status != WallPlanStatus::Planned)
    {
        let id = as_built
            .placed
            .get(k)
            .map(|p| p.stone.id.as_str())
            .unwrap_or("?");
        plan.reason = format!(
            "every failed whole-wall check ({}) blamed placed #{k} ({id}); {}",
            plan.stats.wall_blamed_checks, plan.reason
        );
    }
    if let Some(m) = as_built_settle.filter(|_| plan.status != WallPlanStatus::Planned) {
        let ids: Vec<&str> = as_built
            .placed
            .iter()
            .map(|p| p.stone.id.as_str())
            .collect();
        plan.reason = format!(
            "{} (as-built wall settled first: {})",
            plan.reason,
            m.describe(&ids)
        );
    }
    Ok(plan)
}

/// Roughness of `terrain` under `target` (session 19; m): the RMS of the heights of the
/// map nodes whose ground point lies inside the wall's goal faces, about the
/// least-squares plane through them (a flat or uniformly tilted map gives 0). `None`
/// when fewer than three nodes lie under the target or their plane is degenerate.
/// `WallConfig::rough_check_recycling` acts when this exceeds
/// `WallConfig::rough_terrain_rms`.
#[must_use]
pub fn terrain_roughness(target: &WallTarget, terrain: &ElevationMap) -> Option<f64> {
    let mut pts: Vec<Point3<f64>> = Vec::new();
    for iy in 0..terrain.ny {
        for ix in 0..terrain.nx {
            let p = Point3::new(
                terrain.x0 + ix as f64 * terrain.cell,
                terrain.y0 + iy as f64 * terrain.cell,
                terrain.node(ix, iy),
            );
            let (d, covered) = target.outside_distance(&p);
            if covered && d <= 0.0 {
                pts.push(p);
            }
        }
    }
    if pts.len() < 3 {
        return None;
    }
    // z = a x + b y + c by the normal equations, about the centroid
    let n = pts.len() as f64;
    let c = pts.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let (mut sxx, mut sxy, mut syy, mut sxz, mut syz) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for p in &pts {
        let (x, y, z) = (p.x - c.x, p.y - c.y, p.z - c.z);
        sxx += x * x;
        sxy += x * y;
        syy += y * y;
        sxz += x * z;
        syz += y * z;
    }
    let det = sxx * syy - sxy * sxy;
    if det.abs() <= 1e-12 * (sxx * syy).max(1e-300) {
        return None;
    }
    let a = (sxz * syy - syz * sxy) / det;
    let b = (syz * sxx - sxz * sxy) / det;
    let ss: f64 = pts
        .iter()
        .map(|p| (p.z - c.z - a * (p.x - c.x) - b * (p.y - c.y)).powi(2))
        .sum();
    Some((ss / n).sqrt())
}

/// The stones of the "big stones first" pass (`WallConfig::big_first_quantile`), or
/// `None` when the rule is off, the call's lowest rim point is not low enough, or every
/// stone would be eligible.
fn big_first_stones(
    target: &WallTarget,
    as_built: &AsBuilt,
    stones: &[WallStone],
    cfg: &WallConfig,
) -> Result<Option<Vec<usize>>> {
    if cfg.big_first_quantile <= 0.0 {
        return Ok(None);
    }
    let ground = build_ground(target, as_built, cfg)?;
    let rim = rim_points(target, &ground, cfg);
    let zlow = rim.iter().map(|r| r.point.z).fold(f64::INFINITY, f64::min);
    let z0 = target
        .faces
        .iter()
        .map(|f| f.z_range.0)
        .fold(f64::INFINITY, f64::min);
    if !(zlow.is_finite() && z0.is_finite()) || zlow >= z0 + cfg.big_first_height {
        return Ok(None);
    }
    let mut vols: Vec<f64> = stones.iter().map(|s| s.mass.volume).collect();
    vols.sort_by(f64::total_cmp);
    let k = ((cfg.big_first_quantile * vols.len() as f64).floor() as usize)
        .min(vols.len().saturating_sub(1));
    let Some(&v_q) = vols.get(k) else {
        return Ok(None);
    };
    let big: Vec<usize> = (0..stones.len())
        .filter(|&i| stones[i].mass.volume >= v_q)
        .collect();
    Ok((big.len() < stones.len() && !big.is_empty()).then_some(big))
}

/// How the as-built wall moves when it is simulated alone for `settle_time` (full
/// hulls, as in the candidate settling): the baseline of the neighbour and whole-wall
/// checks.
pub(crate) struct Baseline {
    /// Displacement of each placed stone (m).
    moves: Vec<f64>,
    /// Mean speed of each placed stone over the last quarter (m/s).
    speeds: Vec<f64>,
}

/// Simulates the placed stones (all dynamic) and, if given, one more stone at its pose
/// for `cfg.settle_time`: per body (placed stones first, the extra stone last) its
/// displacement and its mean speed over the last quarter of the time. With `restart`
/// = `Some(t)` the stones are first settled for `t` seconds (sleeping allowed), then put
/// at rest where they are in a fresh world for the `cfg.settle_time` run (session 11's
/// absolute long check); the displacement is then from the first start.
fn whole_wall(
    as_built: &AsBuilt,
    extra: Option<(&WallStone, &Isometry3<f64>)>,
    cfg: &WallConfig,
    no_sleep: bool,
    restart: Option<f64>,
    from_poses: &[(usize, Isometry3<f64>)],
) -> Result<(Vec<f64>, Vec<f64>)> {
    whole_wall_ends(as_built, extra, cfg, no_sleep, restart, from_poses).map(|(m, s, _)| (m, s))
}

/// [`whole_wall`] with the end poses of the bodies (same order).
fn whole_wall_ends(
    as_built: &AsBuilt,
    extra: Option<(&WallStone, &Isometry3<f64>)>,
    cfg: &WallConfig,
    no_sleep: bool,
    restart: Option<f64>,
    from_poses: &[(usize, Isometry3<f64>)],
) -> Result<(Vec<f64>, Vec<f64>, Poses)> {
    let mut stones: Vec<(&WallStone, Isometry3<f64>)> = as_built
        .placed
        .iter()
        .map(|p| (&p.stone, p.stone.com_pose(&p.t_world_stone)))
        .chain(extra.map(|(s, t)| (s, *t)))
        .collect();
    // session 13: placed stones started where the candidate's settle left them
    for (k, t) in from_poses {
        if let Some(e) = stones.get_mut(*k).filter(|_| *k < as_built.placed.len()) {
            e.1 = *t;
        }
    }
    let start: Vec<Isometry3<f64>> = stones.iter().map(|(_, t)| *t).collect();
    let mut from = start.clone();
    if let Some(t1) = restart {
        from = run_wall(as_built, &stones, &from, t1, cfg, false)?.0;
    }
    let (end, mark) = run_wall(as_built, &stones, &from, cfg.settle_time, cfg, no_sleep)?;
    let steps = (cfg.settle_time / cfg.dt).ceil() as usize;
    let span = (steps / 4).max(1) as f64 * cfg.dt;
    let moves = start
        .iter()
        .zip(&end)
        .map(|(t, e)| (e.translation.vector - t.translation.vector).norm())
        .collect();
    let speeds = end
        .iter()
        .zip(&mark)
        .map(|(e, m)| (e.translation.vector - m.translation.vector).norm() / span)
        .collect();
    Ok((moves, speeds, end))
}

/// Poses of the stones of a wall run, in order.
type Poses = Vec<Isometry3<f64>>;

/// One rapier run of `stones` (all dynamic) from the poses `from` for `seconds`: the
/// end poses and the poses at the start of the last quarter.
fn run_wall(
    as_built: &AsBuilt,
    stones: &[(&WallStone, Isometry3<f64>)],
    from: &[Isometry3<f64>],
    seconds: f64,
    cfg: &WallConfig,
    no_sleep: bool,
) -> Result<(Poses, Poses)> {
    let mut world = wall_world(cfg);
    // session 16: poses only are read back here
    if cfg.wall_check_recycling > 0.0 {
        let ip = &mut world.integration_parameters;
        ip.contact_recycling = true;
        ip.normalized_contact_recycle_distance = cfg.wall_check_recycling / ip.length_unit;
    }
    world.insert(
        RigidBodyBuilder::fixed(),
        terrain_collider(&as_built.terrain, None, cfg.friction, false)?,
    );
    let mut bodies = Vec::with_capacity(stones.len());
    for ((s, _), t) in stones.iter().zip(from) {
        // session 18: an anchored placed stone is a fixed body
        let ty = if s.anchored {
            RigidBodyType::Fixed
        } else {
            RigidBodyType::Dynamic
        };
        let (b, _) = add_stone(&mut world, &s.phys, t, ty, cfg.friction);
        // a creeping stone that falls asleep stops creeping; the long check must see it
        if no_sleep && let Some(rb) = world.bodies.get_mut(b) {
            *rb.activation_mut() = rapier3d_f64::prelude::RigidBodyActivation::cannot_sleep();
        }
        bodies.push((b, *t));
    }
    let steps = (seconds / cfg.dt).ceil() as usize;
    let window = (steps / 4).max(1);
    let pos = |w: &rapier3d_f64::prelude::PhysicsWorld| -> Vec<Isometry3<f64>> {
        bodies
            .iter()
            .map(|(b, t)| {
                w.bodies
                    .get(*b)
                    .map_or(*t, |bb| iso_from_glam(bb.position()))
            })
            .collect()
    };
    let mut mark = pos(&world);
    for k in 0..steps {
        if k + window == steps {
            mark = pos(&world);
        }
        world.step();
    }
    Ok((pos(&world), mark))
}

/// The credit of `WallConfig::final_check_credit` from the wall alone's absolute long
/// check (`moves`, `speeds` per placed stone), as a [`Baseline`] to subtract: a stone
/// within the absolute limits alone gets none; one beyond them may move
/// `max_neighbour_move` more and creep `max_final_creep` faster than alone.
fn credit_baseline(moves: &[f64], speeds: &[f64], cfg: &WallConfig) -> Baseline {
    Baseline {
        moves: moves
            .iter()
            .map(|&m| {
                if m > cfg.max_final_move {
                    m + cfg.max_neighbour_move - cfg.max_final_move
                } else {
                    0.0
                }
            })
            .collect(),
        speeds: speeds
            .iter()
            .map(|&v| if v > cfg.max_final_creep { v } else { 0.0 })
            .collect(),
    }
}

fn baseline_moves(as_built: &AsBuilt, cfg: &WallConfig) -> Result<Baseline> {
    if as_built.placed.is_empty() {
        return Ok(Baseline {
            moves: Vec::new(),
            speeds: Vec::new(),
        });
    }
    let (moves, speeds) = whole_wall(as_built, None, cfg, false, None, &[])?;
    Ok(Baseline { moves, speeds })
}

/// The whole-wall check of a settled candidate: (largest extra displacement of any
/// stone over the baseline — the candidate's baseline is 0, it starts from its settled
/// pose —, largest extra late speed of any stone). `restart`: see [`whole_wall`]; the
/// restarted run has sleeping disabled.
#[cfg(test)]
fn verify_whole_wall(
    as_built: &AsBuilt,
    base: &Baseline,
    stone: &WallStone,
    t_world_com: &Isometry3<f64>,
    cfg: &WallConfig,
    restart: Option<f64>,
) -> Result<(f64, f64)> {
    let m = whole_wall_motion(as_built, base, stone, t_world_com, cfg, restart)?;
    Ok((m.moved_m, m.speed_m_s))
}

/// [`verify_whole_wall`] with the stones that moved farthest and fastest (session 12).
fn whole_wall_motion(
    as_built: &AsBuilt,
    base: &Baseline,
    stone: &WallStone,
    t_world_com: &Isometry3<f64>,
    cfg: &WallConfig,
    restart: Option<f64>,
) -> Result<WallMotion> {
    whole_wall_motion_from(as_built, base, stone, t_world_com, cfg, restart, &[])
}

/// [`whole_wall_motion`] with some placed stones (index into `as_built.placed`, centre-
/// of-mass pose) started from other poses than the as-built ones (session 13,
/// `WallConfig::wall_check_from_settled`); their moves are measured from those poses.
fn whole_wall_motion_from(
    as_built: &AsBuilt,
    base: &Baseline,
    stone: &WallStone,
    t_world_com: &Isometry3<f64>,
    cfg: &WallConfig,
    restart: Option<f64>,
    from_poses: &[(usize, Isometry3<f64>)],
) -> Result<WallMotion> {
    let no_sleep = restart.is_some();
    let (moves, speeds) = whole_wall(
        as_built,
        Some((stone, t_world_com)),
        cfg,
        no_sleep,
        restart,
        from_poses,
    )?;
    let n = as_built.placed.len();
    let mut m: Option<WallMotion> = None;
    for k in 0..moves.len() {
        let (bm, bs) = if k < n {
            (
                base.moves.get(k).copied().unwrap_or(0.0),
                base.speeds.get(k).copied().unwrap_or(0.0),
            )
        } else {
            (0.0, 0.0)
        };
        // the candidate starts from its settled pose: it, too, must stay put
        let who = (k < n).then_some(k);
        let here = WallMotion {
            moved_m: moves[k] - bm,
            moved_stone: who,
            speed_m_s: speeds[k] - bs,
            speed_stone: who,
        };
        m = merge_motion(m, Some(here));
    }
    Ok(m.unwrap_or_default())
}

/// One fit that failed the ground-map support test, judged by the later stages (see
/// `WallConfig::support_probe`): a one-count [`SupportProbe`].
fn probe_support(
    ctx: &Ctx<'_>,
    as_built: &AsBuilt,
    base: &Baseline,
    c: &Fitted,
    rim_pt: &Point3<f64>,
) -> Result<SupportProbe> {
    let cfg = ctx.cfg;
    let mut out = SupportProbe {
        sampled: 1,
        ..SupportProbe::default()
    };
    let p = Point3::from(c.t_world_com.translation.vector);
    let hull = ctx.stones[c.stone].lite.transformed(&c.t_world_com);
    let bottom = ctx.bottom_supported(&hull, &p);
    out.bottom_supported = usize::from(bottom);
    let (_, outcome) = ctx.evaluate_fitted_at(c, rim_pt, &c.t_world_com);
    if outcome.is_some() {
        out.later_geometric = 1;
        return Ok(out);
    }
    let st = settle(ctx, as_built, c.stone, &c.t_world_com)?;
    match st.outcome(cfg) {
        CandidateOutcome::Feasible => {}
        CandidateOutcome::Unsettled(..) => {
            out.unsettled = 1;
            return Ok(out);
        }
        _ => {
            out.neighbour_or_margin = 1;
            return Ok(out);
        }
    }
    let s = &ctx.stones[c.stone];
    if !as_built.placed.is_empty() {
        let m = whole_wall_motion(as_built, base, s, &st.t_world_com, cfg, None)?;
        if m.moved_m > cfg.max_neighbour_move || m.speed_m_s > cfg.max_wall_creep {
            out.wall_moved = 1;
            return Ok(out);
        }
        if cfg.final_check_time > 0.0 && cfg.final_check_absolute {
            let long = WallConfig {
                settle_time: cfg.final_check_time.max(cfg.dt),
                ..*cfg
            };
            let none = Baseline {
                moves: Vec::new(),
                speeds: Vec::new(),
            };
            let m = whole_wall_motion(
                as_built,
                &none,
                s,
                &st.t_world_com,
                &long,
                Some(cfg.settle_time),
            )?;
            if m.moved_m > cfg.max_final_move || m.speed_m_s > cfg.max_final_creep {
                out.wall_moved = 1;
                return Ok(out);
            }
        }
    }
    out.feasible = 1;
    out.bottom_supported_feasible = usize::from(bottom);
    Ok(out)
}

/// The larger of two optional motions (see [`WallMotion::max`]).
fn merge_motion(a: Option<WallMotion>, b: Option<WallMotion>) -> Option<WallMotion> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.max(b)),
        (a, b) => a.or(b),
    }
}

/// The as-built wall settled once (`WallConfig::settle_as_built`): every placed stone
/// dynamic for `cfg.settle_time` from its given pose (sleeping allowed), and how far the
/// stones moved (absolute, from the given poses).
fn settled_as_built(as_built: &AsBuilt, cfg: &WallConfig) -> Result<(AsBuilt, WallMotion)> {
    let stones: Vec<(&WallStone, Isometry3<f64>)> = as_built
        .placed
        .iter()
        .map(|p| (&p.stone, p.stone.com_pose(&p.t_world_stone)))
        .collect();
    let start: Vec<Isometry3<f64>> = stones.iter().map(|(_, t)| *t).collect();
    let (end, mark) = run_wall(as_built, &stones, &start, cfg.settle_time, cfg, false)?;
    let steps = (cfg.settle_time / cfg.dt).ceil() as usize;
    let span = (steps / 4).max(1) as f64 * cfg.dt;
    let mut m: Option<WallMotion> = None;
    let mut out = as_built.clone();
    for (k, p) in out.placed.iter_mut().enumerate() {
        let (t, e, q) = (&start[k], &end[k], &mark[k]);
        let here = WallMotion {
            moved_m: (e.translation.vector - t.translation.vector).norm(),
            moved_stone: Some(k),
            speed_m_s: (e.translation.vector - q.translation.vector).norm() / span,
            speed_stone: Some(k),
        };
        m = merge_motion(m, Some(here));
        p.t_world_stone = p.stone.mesh_pose(e);
    }
    Ok((out, m.unwrap_or_default()))
}

/// One planning pass over the rim points not in `tried` within `cfg.rim_height_band`
/// of the lowest of them; the selected ones are appended to `tried`. `drop` > 0: the
/// drop fallback's pass (`WallConfig::drop_fallback`): its candidates are the stones
/// dropped over the `drop` lowest section nodes (no descriptor fits), and a candidate
/// that fails the short whole-wall check on its own displacement only is checked again
/// from where it came to rest. `edge_pass` (with `drop` > 0; session 28,
/// `WallConfig::edge_drop`): the dropped stones are only the ones wider than the target
/// at each drop point, in their on-edge orientations.
#[allow(clippy::too_many_arguments)]
fn plan_band<P: WallPorts + ?Sized>(
    target: &WallTarget,
    as_built: &AsBuilt,
    stones: &[WallStone],
    cfg: &WallConfig,
    ports: &mut P,
    t0: Instant,
    tried: &mut Vec<usize>,
    base: &Baseline,
    drop: usize,
    edge_pass: bool,
) -> Result<WallPlan> {
    let ground = build_ground(target, as_built, cfg)?;
    let rim = rim_points(target, &ground, cfg);
    if rim.is_empty() {
        return Err(PlannerError::InvalidInput {
            what: "wall target / terrain".into(),
            reason: "the terrain does not meet any goal face (no rim point)".into(),
        });
    }
    let mut stats = WallPlanStats {
        rim_points: rim.len(),
        keypoints: rim.iter().filter(|r| r.keypoint).count(),
        ..WallPlanStats::default()
    };
    let (filled, level) = if cfg.course_rule && cfg.course_section {
        let prof = section::section_profile_at(
            target,
            &ground,
            cfg.course_section_window,
            cfg.course_section_percentile,
        );
        let f0 = &target.faces[0];
        let filled = rim
            .iter()
            .map(|r| prof.height_near(f0.u_of(&r.point)).unwrap_or(r.point.z))
            .collect();
        (filled, prof.level)
    } else if cfg.course_rule {
        course_profile(&rim, target, cfg)
    } else {
        (Vec::new(), None)
    };
    let course = level.map(|l| (filled.as_slice(), l));
    let holes = narrow_holes(&rim, target, Some(&ground.map), cfg);
    stats.hole_rim_points = holes.iter().filter(|h| **h).count();
    let sel = select_rim(&rim, target, cfg, tried, course, &holes);
    stats.course_level_m = level;
    stats.course_band_m = level.map(|_| cfg.course_band);
    let first_pass = tried.is_empty();
    tried.extend(&sel);
    stats.candidate_rim_points = sel.len();
    let no_solution =
        |stats: WallPlanStats, reason: String, cands: Vec<CandidateReport>| WallPlan {
            status: WallPlanStatus::NoSolution,
            stone: None,
            t_world_stone: Isometry3::identity(),
            placement_direction: -Vector3::z(),
            terms: WallCostTerms::default(),
            stability_margin: None,
            candidates: cands,
            stats,
            reason,
            seconds: t0.elapsed().as_secs_f64(),
            stone_stages: Vec::new(),
        };
    if sel.is_empty() {
        return Ok(no_solution(
            stats,
            if first_pass {
                "no rim point below the top goal surface: the wall is complete".into()
            } else {
                "no untried rim point near a keypoint is left".into()
            },
            Vec::new(),
        ));
    }
    let zmin_rim = sel
        .iter()
        .map(|&i| rim[i].point.z)
        .fold(f64::INFINITY, f64::min);
    // descriptors
    let edges = usable_edges(stones, cfg);
    stats.stone_edges = edges.len();
    if edges.is_empty() {
        return Ok(no_solution(
            stats,
            format!(
                "no stone has an edge between two faces of at least {} m²",
                cfg.min_face_area
            ),
            Vec::new(),
        ));
    }
    // (rim index, edge index); session 26: the drop fallback's pass fits no descriptor
    // matches, so it computes none (it used to compute them and then clear them: the same
    // candidates, slower)
    let matches = if drop == 0 {
        descriptor_matches(stones, &edges, &rim, &sel, target, &ground, cfg, ports)?
    } else {
        Vec::new()
    };
    stats.matches = matches.len();
    let course_size = match level {
        Some(l) if cfg.w_course_size > 0.0 => course_size_terms(target, stones, l),
        _ => vec![0.0; stones.len()],
    };
    let mass_rank = mass_ranks(stones);
    let (face_z0, face_h) = face_span(target);
    let deadlines = if cfg.w_reserve > 0.0 {
        reserve_deadlines(target, stones)
    } else {
        Vec::new()
    };
    let ctx = Ctx {
        target,
        ground: &ground,
        stones,
        cfg,
        zmin_rim,
        v_max: stones.iter().map(|s| s.mass.volume).fold(0.0, f64::max),
        v_median: section::median(&mut stones.iter().map(|s| s.mass.volume).collect::<Vec<_>>())
            .unwrap_or(0.0),
        course: level.map(|l| (l, cfg.course_band)),
        course_size: &course_size,
        course_mass: (&mass_rank, face_z0, face_h),
        reserve: (&deadlines, face_z0 + face_h),
        base_move: &base.moves,
    };
    // fit every match in both edge orientations with either face outward
    let fitted: Vec<Fitted> = matches
        .par_iter()
        .flat_map_iter(|&(ri, ei)| {
            let e = edges[ei];
            let r = &rim[ri];
            let f = &target.faces[r.face];
            let s = &stones[e.stone];
            let mut out = Vec::new();
            for (fo, fb) in [(e.faces.0, e.faces.1), (e.faces.1, e.faces.0)] {
                let nf = s.faces.faces[fo].normal;
                let nb = s.faces.faces[fb].normal;
                for (mode, sign) in [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0), (2, 1.0)] {
                    let q = match mode {
                        0 => edge_rotation(&nf, &e.dir, &f.normal, &f.axis_u, sign),
                        1 => bottom_rotation(&nb, &e.dir, &f.axis_u, sign),
                        _ => rest_rotation(s, &nb, &nf, &f.normal),
                    };
                    let Some(q) = q else {
                        continue;
                    };
                    if -(q * nb).z < cfg.min_bottom_down || (q * nf).dot(&f.normal) < 0.5 {
                        continue;
                    }
                    let rv = ctx.rotated_hull(e.stone, &q);
                    let base = r.point - q * e.mid.coords;
                    let mut best: Option<Fitted> = None;
                    let steps = cfg.fit_shift_steps as i64;
                    // central shift first: the fallback for resting when none is supported
                    for k in (0..=2 * steps).map(|j| if j % 2 == 1 { (j + 1) / 2 } else { -j / 2 })
                    {
                        let shift = if steps > 0 {
                            cfg.fit_shift * k as f64 / steps as f64
                        } else {
                            0.0
                        };
                        let p = ctx.geometric_fit(&rv, r.face, base + f.axis_u * shift);
                        let cand = ctx.fitted(
                            CandidateRoute::Descriptor,
                            e.stone,
                            r.face,
                            (ri, &r.point),
                            e.mid,
                            q,
                            p,
                        );
                        let better = match &best {
                            None => true,
                            Some(b) => match (b.outcome.is_none(), cand.outcome.is_none()) {
                                (false, true) => true,
                                (true, true) => cand.terms.total < b.terms.total,
                                _ => false,
                            },
                        };
                        if better {
                            best = Some(cand);
                        }
                    }
                    out.extend(best.map(|b| ctx.rest_if_unsupported(b, &r.point)));
                }
            }
            out
        })
        .collect();
    let mut fitted = fitted;
    let jobs = if cfg.rest_candidates
        || cfg.valley_candidates
        || cfg.hearting_candidates
        || cfg.gap_candidates
        || (drop > 0 && !edge_pass)
    {
        rest_jobs(&ctx)
    } else {
        Vec::new()
    };
    if cfg.rest_candidates {
        fitted.extend(rest_candidates(&ctx, &rim, &sel, &jobs));
    }
    if cfg.valley_candidates {
        fitted.extend(valley::valley_candidates(&ctx, &rim, &sel, &jobs));
    }
    if cfg.hearting_candidates {
        let pts = section::hearting_points(
            target,
            &ground,
            cfg.course_section_window,
            cfg.hearting_clearance,
            cfg.hearting_min_depth,
            ctx.course.map(|(l, b)| l + b),
            2.0 * cfg.hearting_clearance,
            cfg.hearting_points,
        );
        stats.hearting_points = pts.len();
        let h = hearting_candidates(&ctx, &rim, &sel, &jobs, &pts);
        stats.hearting = h.len();
        fitted.extend(h);
    }
    if drop > 0 {
        let pts = section::drop_points(target, &ground, cfg.drop_spacing, drop);
        stats.hearting_points += pts.len();
        let h = if edge_pass {
            let (n_jobs, h) = edge::on_edge_drop_candidates(&ctx, &rim, &sel, &pts);
            stats.edge_jobs = n_jobs;
            stats.edge = h.len();
            h
        } else {
            hearting_candidates(&ctx, &rim, &sel, &jobs, &pts)
        };
        stats.hearting += h.len();
        fitted.extend(h);
    }
    let gaps = if cfg.gap_candidates {
        edge::gaps(
            &rim,
            &sel,
            cfg.valley_reach,
            cfg.gap_max_width,
            cfg.rim_spacing,
        )
    } else {
        Vec::new()
    };
    stats.gaps = gaps.len();
    if cfg.gap_candidates {
        let g = edge::gap_candidates(&ctx, &rim, &gaps, &jobs);
        stats.gap = g.len();
        fitted.extend(g);
    }
    // stones on edge (session 10): the resting, valley and gap routes fit these
    // orientations too; only the fits in the upper courses are kept
    let on_edge = edge::edge_jobs(&ctx, &jobs);
    stats.edge_jobs += on_edge.len();
    if !on_edge.is_empty() {
        let mut e: Vec<Fitted> = Vec::new();
        if cfg.rest_candidates {
            e.extend(rest_candidates(&ctx, &rim, &sel, &on_edge));
        }
        if cfg.valley_candidates {
            e.extend(valley::valley_candidates(&ctx, &rim, &sel, &on_edge));
        }
        if cfg.gap_candidates {
            e.extend(edge::gap_candidates(&ctx, &rim, &gaps, &on_edge));
        }
        for c in &mut e {
            c.on_edge = true;
        }
        let n_fits = e.len();
        let e = edge::upper_only(&ctx, e);
        stats.edge = e.len();
        stats.edge_low = n_fits - e.len();
        fitted.extend(e);
    }
    if cfg.seat_candidates {
        let seats = seat::seat_candidates(&ctx, as_built, &rim, &sel);
        stats.seats = seats.len();
        fitted.extend(seats);
    }
    stats.fitted = fitted.len();
    stats.above_course = fitted
        .iter()
        .filter(|c| matches!(c.outcome, Some(CandidateOutcome::AboveCourse(_))))
        .count();
    stats.tilted = fitted
        .iter()
        .filter(|c| matches!(c.outcome, Some(CandidateOutcome::Tilted(_))))
        .count();
    // optional ICP refinement through the port, every geometric survivor in one batch
    if ports.aligns() {
        let mut survivors: Vec<usize> = (0..fitted.len())
            .filter(|&i| fitted[i].outcome.is_none())
            .collect();
        if cfg.align_candidates > 0 && survivors.len() > cfg.align_candidates {
            sort_by_cost(&mut survivors, |i| fitted[i].terms.total);
            survivors.truncate(cfg.align_candidates);
            survivors.sort_unstable();
        }
        let jobs: Vec<AlignJob<'_>> = survivors
            .par_iter()
            .map(|&i| {
                let c = &fitted[i];
                let s = &stones[c.stone];
                AlignJob {
                    source: &s.lite.vertices,
                    target: neighbour_points(&ground, &c.t_world_com, radius_of(s) + 0.2),
                    initial: c.t_world_com,
                }
            })
            .collect();
        let aligned = ports.align_batch(&jobs)?;
        // the refined pose replaces the fit where it passes the checks at no higher cost
        let refined: Vec<Option<(Isometry3<f64>, WallCostTerms)>> = survivors
            .par_iter()
            .zip(&aligned)
            .map(|(&i, r)| {
                let c = &fitted[i];
                if !r.converged {
                    return None;
                }
                let (terms, outcome) = ctx.evaluate(
                    c.stone,
                    c.face,
                    &rim[c.rim].point,
                    &c.edge_mid,
                    &r.pose.rotation,
                    &Point3::from(r.pose.translation.vector),
                );
                (outcome.is_none() && terms.total <= c.terms.total).then_some((r.pose, terms))
            })
            .collect();
        for (&i, r) in survivors.iter().zip(refined) {
            if let Some((pose, terms)) = r {
                fitted[i].t_world_com = pose;
                fitted[i].terms = terms;
            }
        }
    }
    let mut order: Vec<usize> = (0..fitted.len())
        .filter(|&i| fitted[i].outcome.is_none())
        .collect();
    stats.geometric_ok = order.len();
    sort_by_cost(&mut order, |i| fitted[i].terms.total);
    // session 12 diagnosis: fits the support test rejected, judged by the later stages
    if cfg.support_probe > 0 {
        let rejected: Vec<usize> = (0..fitted.len())
            .filter(|&i| matches!(fitted[i].outcome, Some(CandidateOutcome::NoSupport(_))))
            .collect();
        let n = cfg.support_probe.min(rejected.len());
        let sample: Vec<usize> = (0..n).map(|k| rejected[k * rejected.len() / n]).collect();
        let judged: Vec<Result<SupportProbe>> = sample
            .par_iter()
            .map(|&i| probe_support(&ctx, as_built, base, &fitted[i], &rim[fitted[i].rim].point))
            .collect();
        for r in judged {
            stats.support_probe = stats.support_probe.plus(r?);
        }
    }
    // physics judges the support of the lowest unsupported fits when the geometric
    // survivors leave room in the pre-screen: the ground map is an upper envelope and
    // cannot see a stone leaning into its neighbours' sides; rapier's contacts can
    if cfg.physics_support && order.len() < cfg.prescreen_candidates {
        let mut low: Vec<usize> = (0..fitted.len())
            .filter(|&i| matches!(fitted[i].outcome, Some(CandidateOutcome::NoSupport(_))))
            .collect();
        low.sort_by(|&a, &b| {
            fitted[a]
                .t_world_com
                .translation
                .z
                .total_cmp(&fitted[b].t_world_com.translation.z)
                .then(a.cmp(&b))
        });
        let room = cfg.prescreen_candidates - order.len();
        let mut added = 0usize;
        for i in low {
            if added >= room {
                break;
            }
            let c = &fitted[i];
            let (terms, outcome) = ctx.evaluate_fitted_at(c, &rim[c.rim].point, &c.t_world_com);
            if outcome.is_none() {
                fitted[i].terms = terms;
                fitted[i].outcome = None;
                fitted[i].physics_support = true;
                order.push(i);
                added += 1;
            }
        }
        stats.physics_support = added;
    }
    // hearting's bounded share of the ranked list (session 9)
    if cfg.hearting_share < 1.0 {
        order = bound_share(&order, cfg.hearting_share, |i| {
            fitted[i].route == CandidateRoute::Hearting
        });
    }
    // session 20: slide poorly supported fits inward until the CoM is well inside
    if cfg.slide_com > 0.0 {
        let slid: Vec<Option<(Isometry3<f64>, WallCostTerms)>> = order
            .par_iter()
            .map(|&i| ctx.slide_inward(&fitted[i], &rim[fitted[i].rim].point))
            .collect();
        for (&i, s) in order.iter().zip(slid) {
            if let Some((t, terms)) = s {
                fitted[i].t_world_com = t;
                fitted[i].terms = terms;
                stats.slid += 1;
            }
        }
    }
    // session 19: the fits whose CoM lies well inside their ground-map support first
    if cfg.support_first_com > 0.0 {
        let (mut first, mut rest): (Vec<usize>, Vec<usize>) = (Vec::new(), Vec::new());
        for &i in &order {
            let fs = ctx.fit_support(fitted[i].stone, &fitted[i].t_world_com);
            if fs.com_inside_m.is_some_and(|d| d >= cfg.support_first_com) {
                first.push(i);
            } else {
                rest.push(i);
            }
        }
        stats.support_deferred = rest.len();
        first.extend(rest);
        order = first;
    }
    // short physics pre-screen of many cheap candidates: drop those that slide or roll
    let all_order = order.clone();
    stats.seconds_geometry = t0.elapsed().as_secs_f64();
    let mut prescreen_dropped: Vec<(usize, Settled)> = Vec::new();
    if cfg.prescreen_candidates > 0 {
        let mut nx = 0usize;
        let batch = pick_batch(&fitted, &order, &mut nx, &[], cfg.prescreen_candidates);
        let res = settle_for(&ctx, as_built, &fitted, &batch, cfg.prescreen_time);
        let mut keep = Vec::new();
        for (&i, r) in batch.iter().zip(res) {
            let st = r?;
            note_start(&mut stats, &st);
            if st.moved <= cfg.max_settle_move && st.rotated <= cfg.max_settle_rotation {
                keep.push(i);
            } else {
                prescreen_dropped.push((i, st));
            }
        }
        order = keep;
    }
    // simulate distinct candidates, cheapest first, in rounds until one is feasible
    let mut to_sim: Vec<usize> = Vec::new();
    let mut settled: Vec<Result<Settled>> = Vec::new();
    let mut next = 0usize;
    for _round in 0..cfg.max_physics_rounds {
        let batch = pick_batch(
            &fitted,
            &order,
            &mut next,
            &to_sim,
            cfg.max_physics_candidates,
        );
        if batch.is_empty() {
            break;
        }
        let res: Vec<Result<Settled>> = batch
            .par_iter()
            .map(|&i| settle(&ctx, as_built, fitted[i].stone, &fitted[i].t_world_com))
            .collect();
        to_sim.extend(batch);
        settled.extend(res);
        let n_ok = settled
            .iter()
            .filter(|r| {
                r.as_ref()
                    .is_ok_and(|st| st.outcome(cfg) == CandidateOutcome::Feasible)
            })
            .count();
        if n_ok >= cfg.min_feasible.max(1) {
            break;
        }
    }
    // rolled candidates (session 6): when nothing came to rest where it was fitted, let
    // the cheapest candidates that slid or rolled run on for `roll_time` and take the pose
    // they come to rest in, if it passes the geometric checks (inside the target, d/h,
    // top normal; physics is the support judge); those are settled again from that pose
    // with the full checks below (the end pose must pass every check)
    let any_feasible = settled.iter().any(|r| {
        r.as_ref()
            .is_ok_and(|st| st.outcome(cfg) == CandidateOutcome::Feasible)
    });
    if cfg.roll_candidates > 0 && !any_feasible {
        let mut pool: Vec<usize> = prescreen_dropped.iter().map(|d| d.0).collect();
        for (&i, r) in to_sim.iter().zip(&settled) {
            if r.as_ref()
                .is_ok_and(|st| matches!(st.outcome(cfg), CandidateOutcome::Unsettled(..)))
            {
                pool.push(i);
            }
        }
        sort_by_cost(&mut pool, |i| fitted[i].terms.total);
        let mut nx = 0usize;
        let pool = pick_batch(&fitted, &pool, &mut nx, &[], cfg.roll_candidates);
        let res = settle_for_damped(
            &ctx,
            as_built,
            &fitted,
            &pool,
            cfg.roll_time,
            cfg.roll_damping,
        );
        let mut rolled: Vec<usize> = Vec::new();
        for (&i, r) in pool.iter().zip(res) {
            let st = r?;
            note_start(&mut stats, &st);
            if st.speed > cfg.rest_speed || st.neighbour_moved > cfg.max_neighbour_move {
                continue;
            }
            let c = fitted[i].clone();
            let (terms, outcome) = ctx.evaluate_fitted_at(&c, &rim[c.rim].point, &st.t_world_com);
            if outcome.is_none() {
                fitted.push(Fitted {
                    route: CandidateRoute::Rolled,
                    physics_support: true,
                    t_world_com: st.t_world_com,
                    terms,
                    outcome: None,
                    ..c
                });
                rolled.push(fitted.len() - 1);
            }
        }
        stats.rolled = rolled.len();
        sort_by_cost(&mut rolled, |i| fitted[i].terms.total);
        let mut nx = 0usize;
        let batch = pick_batch(&fitted, &rolled, &mut nx, &[], cfg.max_physics_candidates);
        let res: Vec<Result<Settled>> = batch
            .par_iter()
            .map(|&i| settle(&ctx, as_built, fitted[i].stone, &fitted[i].t_world_com))
            .collect();
        to_sim.extend(batch);
        settled.extend(res);
    }
    stats.simulated = to_sim.len();
    stats.seconds_physics = t0.elapsed().as_secs_f64() - stats.seconds_geometry;
    let mut reports: Vec<CandidateReport> = Vec::with_capacity(fitted.len());
    // the dynamic neighbours' end poses of each simulated report (same index)
    let mut report_neighbours: Vec<Vec<(usize, Isometry3<f64>)>> = Vec::new();
    for (&i, st) in to_sim.iter().zip(settled) {
        let st = st?;
        note_start(&mut stats, &st);
        report_neighbours.push(st.neighbours_end.clone());
        let fit_support = ctx.fit_support(fitted[i].stone, &fitted[i].t_world_com);
        let c = &mut fitted[i];
        let outcome = st.outcome(cfg);
        if outcome == CandidateOutcome::Feasible {
            let short = st
                .margin
                .map(|m| (cfg.margin_target - m).max(0.0))
                .unwrap_or(0.0);
            c.terms.margin_shortfall = short;
            c.terms.total += cfg.w_margin * short;
            if cfg.return_settled_pose {
                c.t_world_com = st.t_world_com;
            }
        }
        reports.push(CandidateReport {
            route: c.route,
            on_edge: c.on_edge,
            physics_support: c.physics_support,
            stone: c.stone,
            face: c.face,
            rim_point: rim[c.rim].point.coords.into(),
            t_world_stone: stones[c.stone].mesh_pose(&c.t_world_com),
            terms: c.terms,
            margin: st.margin,
            outcome,
            fit_support: Some(fit_support),
        });
    }
    stats.feasible = reports
        .iter()
        .filter(|r| r.outcome == CandidateOutcome::Feasible)
        .count();
    for (i, st) in &prescreen_dropped {
        let c = &fitted[*i];
        reports.push(CandidateReport {
            route: c.route,
            on_edge: c.on_edge,
            physics_support: c.physics_support,
            stone: c.stone,
            face: c.face,
            rim_point: rim[c.rim].point.coords.into(),
            t_world_stone: stones[c.stone].mesh_pose(&st.t_world_com),
            terms: c.terms,
            margin: None,
            outcome: CandidateOutcome::Unsettled(st.moved, st.rotated, st.speed),
            fit_support: Some(ctx.fit_support(c.stone, &c.t_world_com)),
        });
    }
    stats.simulated += prescreen_dropped.len();
    let simulated: std::collections::BTreeSet<usize> = to_sim
        .iter()
        .copied()
        .chain(prescreen_dropped.iter().map(|d| d.0))
        .collect();
    for &i in &all_order {
        if !simulated.contains(&i) {
            let c = &fitted[i];
            reports.push(CandidateReport {
                route: c.route,
                on_edge: c.on_edge,
                physics_support: c.physics_support,
                stone: c.stone,
                face: c.face,
                rim_point: rim[c.rim].point.coords.into(),
                t_world_stone: stones[c.stone].mesh_pose(&c.t_world_com),
                terms: c.terms,
                margin: None,
                outcome: CandidateOutcome::NotSimulated,
                fit_support: None,
            });
        }
    }
    for c in fitted.iter().filter(|c| c.outcome.is_some()) {
        reports.push(CandidateReport {
            route: c.route,
            on_edge: c.on_edge,
            physics_support: c.physics_support,
            stone: c.stone,
            face: c.face,
            rim_point: rim[c.rim].point.coords.into(),
            t_world_stone: stones[c.stone].mesh_pose(&c.t_world_com),
            terms: c.terms,
            margin: None,
            outcome: c.outcome.unwrap_or(CandidateOutcome::NotSimulated),
            fit_support: None,
        });
    }
    let mut feas: Vec<usize> = (0..reports.len())
        .filter(|&i| reports[i].outcome == CandidateOutcome::Feasible)
        .collect();
    sort_by_cost(&mut feas, |i| reports[i].terms.total);
    let mut pick = None;
    if cfg.verify_candidates == 0 || (as_built.placed.is_empty() && !cfg.wall_check_first) {
        pick = feas.first().copied();
    } else {
        // session 12: `wall_check_rounds` rounds, each over the next `verify_candidates`
        // feasible candidates not checked yet (cost order), until one passes both checks
        // session 17: with `wall_check_budget`, rounds until that many were checked
        let mut checked: Vec<usize> = Vec::new();
        let mut refused: Vec<usize> = Vec::new();
        for round in 0.. {
            let take = if cfg.wall_check_budget > 0 {
                if checked.len() >= cfg.wall_check_budget {
                    break;
                }
                cfg.verify_candidates
                    .min(cfg.wall_check_budget - checked.len())
            } else {
                if round >= cfg.wall_check_rounds.max(1) {
                    break;
                }
                cfg.verify_candidates
            };
            // session 22: with `robust_variants`, the next ones that pass the robustness
            // check (those it refuses are not counted against the budget)
            let mut top: Vec<usize> = Vec::new();
            loop {
                let next: Vec<usize> = feas
                    .iter()
                    .copied()
                    .filter(|i| !checked.contains(i) && !refused.contains(i) && !top.contains(i))
                    .take(take - top.len())
                    .collect();
                if next.is_empty() || cfg.robust_variants == 0 {
                    top.extend(next);
                    break;
                }
                let res: Vec<Result<(f64, f64)>> = next
                    .par_iter()
                    .map(|&i| {
                        let r = &reports[i];
                        let s = &stones[r.stone];
                        robust::robust_worst(&ctx, as_built, r.stone, &s.com_pose(&r.t_world_stone))
                    })
                    .collect();
                for (&i, r) in next.iter().zip(res) {
                    let (d, v) = r?;
                    stats.robust_checks += 1;
                    if d > cfg.robust_max_move || v > cfg.rest_speed {
                        reports[i].outcome = CandidateOutcome::NotRobust(d, v);
                        stats.robust_refused += 1;
                        refused.push(i);
                    } else {
                        top.push(i);
                    }
                }
                if top.len() >= take {
                    break;
                }
            }
            if top.is_empty() {
                break;
            }
            let from_of = |i: usize| -> &[(usize, Isometry3<f64>)] {
                match report_neighbours.get(i) {
                    Some(v) if cfg.wall_check_from_settled && cfg.return_settled_pose => v,
                    _ => &[],
                }
            };
            let check = |i: usize| {
                let r = &reports[i];
                let s = &stones[r.stone];
                let t = s.com_pose(&r.t_world_stone);
                let from = from_of(i);
                let overlap = start_overlap(as_built, from, s, &t);
                whole_wall_motion_from(as_built, base, s, &t, cfg, None, from).map(|m| (m, overlap))
            };
            let passes = |r: &WallMotion| {
                r.moved_m <= cfg.max_neighbour_move && r.speed_m_s <= cfg.max_wall_creep
            };
            // the cheapest alone first; only if it fails, the next ones in parallel
            let mut results: Vec<(usize, WallMotion)> = Vec::new();
            let mut overlaps: Vec<f64> = Vec::new();
            if let Some(&first) = top.first() {
                let (m, o) = check(first)?;
                results.push((first, m));
                overlaps.push(o);
                if !passes(&results[0].1) {
                    let more: Vec<Result<(WallMotion, f64)>> =
                        top[1..].par_iter().map(|&i| check(i)).collect();
                    for (&i, r) in top[1..].iter().zip(more) {
                        let (m, o) = r?;
                        results.push((i, m));
                        overlaps.push(o);
                    }
                }
            }
            for o in overlaps {
                stats.wall_check_overlap = stats.wall_check_overlap.max(o);
            }
            stats.wall_checks += results.len();
            checked.extend(results.iter().map(|r| r.0));
            // session 25, the drop fallback's pass only: a candidate that failed the short
            // check on its own displacement alone (within `max_settle_move`, the wall and
            // its end speed within the limits) is checked again from where it came to rest
            if drop > 0 {
                for (i, r) in results.iter_mut() {
                    if passes(r)
                        || r.moved_stone.is_some()
                        || r.moved_m > cfg.max_settle_move
                        || r.speed_m_s > cfg.max_wall_creep
                    {
                        continue;
                    }
                    let rep = &reports[*i];
                    let s = &stones[rep.stone];
                    let t = s.com_pose(&rep.t_world_stone);
                    let from = from_of(*i);
                    let (_, _, end) =
                        whole_wall_ends(as_built, Some((s, &t)), cfg, false, None, from)?;
                    let Some(t2) = end.last().copied() else {
                        continue;
                    };
                    let m2 = whole_wall_motion_from(as_built, base, s, &t2, cfg, None, from)?;
                    stats.drop_rechecked.0 += 1;
                    if passes(&m2) {
                        stats.drop_rechecked.1 += 1;
                        reports[*i].t_world_stone = s.mesh_pose(&t2);
                        *r = m2;
                    }
                }
            }
            let mut passed: Vec<usize> = Vec::new();
            for (i, r) in results {
                if passes(&r) {
                    passed.push(i);
                } else {
                    reports[i].outcome = CandidateOutcome::WallMoved(r.moved_m, r.speed_m_s);
                    stats.wall_moved_worst = Some(stats.wall_moved_worst.map_or(r, |w| w.max(r)));
                    stats.blame(if r.moved_m > cfg.max_neighbour_move {
                        r.moved_stone
                    } else {
                        r.speed_stone
                    });
                }
            }
            // the long check: slow collapses start after `settle_time`
            if cfg.final_check_time > 0.0 && !passed.is_empty() {
                let long = WallConfig {
                    settle_time: cfg.final_check_time.max(cfg.dt),
                    ..*cfg
                };
                // the absolute check (session 11) gives the wall alone no credit
                let long_base = if cfg.final_check_absolute {
                    Baseline {
                        moves: Vec::new(),
                        speeds: Vec::new(),
                    }
                } else {
                    baseline_moves(as_built, &long)?
                };
                let creep = if cfg.final_check_absolute {
                    cfg.max_final_creep
                } else {
                    cfg.max_wall_creep
                };
                let at_rest =
                    |m: &WallMotion| m.moved_m <= cfg.max_final_move && m.speed_m_s <= creep;
                // session 16: the wall alone in the absolute check, for the credit
                let mut credit: Option<Baseline> = None;
                for &i in passed.iter().take(cfg.final_check_candidates.max(1)) {
                    let r = &reports[i];
                    let s = &stones[r.stone];
                    // the long whole-wall check, its neighbours starting from `from`
                    let check = |from: &[(usize, Isometry3<f64>)]| {
                        whole_wall_motion_from(
                            as_built,
                            &long_base,
                            s,
                            &s.com_pose(&r.t_world_stone),
                            &long,
                            cfg.final_check_absolute.then_some(cfg.settle_time),
                            from,
                        )
                    };
                    let m = check(from_of(i))?;
                    stats.final_checks += 1;
                    let blamed_on_wall = m.moved_stone.is_some() && m.moved_m > cfg.max_final_move
                        || m.speed_stone.is_some() && m.speed_m_s > creep;
                    let m = if cfg.final_check_credit
                        && cfg.final_check_absolute
                        && !at_rest(&m)
                        && blamed_on_wall
                    {
                        if credit.is_none() {
                            let (am, asp) = whole_wall(
                                as_built,
                                None,
                                &long,
                                true,
                                Some(cfg.settle_time),
                                &[],
                            )?;
                            let worst = (
                                am.iter().copied().fold(0.0, f64::max),
                                asp.iter().copied().fold(0.0, f64::max),
                            );
                            stats.credit_alone_worst = Some(worst);
                            credit = Some(credit_baseline(&am, &asp, cfg));
                        }
                        let c = credit.as_ref().unwrap_or(&long_base);
                        let r = &reports[i];
                        let s = &stones[r.stone];
                        let mc = whole_wall_motion_from(
                            as_built,
                            c,
                            s,
                            &s.com_pose(&r.t_world_stone),
                            &long,
                            Some(cfg.settle_time),
                            from_of(i),
                        )?;
                        stats.credit_checks += 1;
                        if at_rest(&mc) {
                            stats.credit_passed += 1;
                        }
                        mc
                    } else {
                        m
                    };
                    // session 14: the placement check, neighbours at their as-built poses
                    let m = if cfg.placement_check && !from_of(i).is_empty() && at_rest(&m) {
                        let p = check(&[])?;
                        stats.placement_checks += 1;
                        if !at_rest(&p) {
                            stats.placement_refused += 1;
                        }
                        p.max(m)
                    } else {
                        m
                    };
                    if at_rest(&m) {
                        stats.final_check_worst = Some((m.moved_m, m.speed_m_s));
                        pick = Some(i);
                        break;
                    }
                    reports[i].outcome = CandidateOutcome::WallMoved(m.moved_m, m.speed_m_s);
                    stats.wall_moved_worst = Some(stats.wall_moved_worst.map_or(m, |w| w.max(m)));
                    stats.blame(if m.moved_m > cfg.max_final_move {
                        m.moved_stone
                    } else {
                        m.speed_stone
                    });
                }
            } else {
                pick = passed.first().copied();
            }
            if pick.is_some() {
                break;
            }
        }
    }
    let Some(bi) = pick else {
        let reason = if stats.geometric_ok == 0 {
            format!(
                "none of {} fitted poses passed the geometric checks (target, d/h, top normal)",
                stats.fitted
            )
        } else if stats.feasible > 0 && stats.wall_checks == 0 && stats.robust_refused > 0 {
            format!(
                "all {} robustness-checked of {} feasible candidates failed the robustness check",
                stats.robust_checks, stats.feasible
            )
        } else if stats.feasible > 0 {
            let ids: Vec<&str> = as_built
                .placed
                .iter()
                .map(|p| p.stone.id.as_str())
                .collect();
            format!(
                "all {} checked of {} feasible candidates moved the wall in the whole-wall check{}",
                stats.wall_checks,
                stats.feasible,
                stats
                    .wall_moved_worst
                    .map(|w| format!(" ({})", w.describe(&ids)))
                    .unwrap_or_default()
            )
        } else {
            format!(
                "none of the {} simulated candidates came to rest stably",
                stats.simulated
            )
        };
        return Ok(no_solution(stats, reason, reports));
    };
    reports[bi].outcome = CandidateOutcome::Chosen;
    let chosen = reports[bi].clone();
    let t_world_com = stones[chosen.stone].com_pose(&chosen.t_world_stone);
    let dir = placement_direction(&ground, &stones[chosen.stone], &t_world_com);
    Ok(WallPlan {
        status: WallPlanStatus::Planned,
        stone: Some(chosen.stone),
        t_world_stone: chosen.t_world_stone,
        placement_direction: dir,
        terms: chosen.terms,
        stability_margin: chosen.margin,
        candidates: reports,
        reason: format!(
            "stone {} on face {} at rim z = {:.3} m; {} feasible of {} simulated",
            stones[chosen.stone].id,
            chosen.face,
            chosen.rim_point[2],
            stats.feasible,
            stats.simulated
        ),
        stats,
        seconds: t0.elapsed().as_secs_f64(),
        stone_stages: Vec::new(),
    })
}

/// The (rim index, edge index) matches of a pass: every usable stone edge's descriptor
/// against each selected rim point's, the `knn_k` nearest per rim point.
#[allow(clippy::too_many_arguments)]
fn descriptor_matches<P: WallPorts + ?Sized>(
    stones: &[WallStone],
    edges: &[EdgeRef],
    rim: &[RimPoint],
    sel: &[usize],
    target: &WallTarget,
    ground: &Ground,
    cfg: &WallConfig,
    ports: &mut P,
) -> Result<Vec<(usize, usize)>> {
    let mut matches: Vec<(usize, usize)> = Vec::new();
    let mut edge_desc: Vec<Vec<f64>> = Vec::with_capacity(edges.len());
    for (si, s) in stones.iter().enumerate() {
        let at: Vec<Point3<f64>> = edges
            .iter()
            .filter(|e| e.stone == si)
            .map(|e| e.mid)
            .collect();
        if at.is_empty() {
            continue;
        }
        let d = ports.describe(&s.centred.vertices, &s.normals, &at, cfg.descriptor_radius)?;
        edge_desc.extend(d);
    }
    for &ri in sel {
        let (pts, nrm) = rim_template(&rim[ri], target, ground, cfg.descriptor_radius);
        let d = ports
            .describe(&pts, &nrm, &[rim[ri].point], cfg.descriptor_radius)?
            .pop()
            .unwrap_or_default();
        let mut ranked: Vec<(f64, usize)> = edge_desc
            .iter()
            .enumerate()
            .map(|(ei, ed)| {
                let dist: f64 = ed
                    .iter()
                    .zip(&d)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>()
                    + (ed.len() as f64 - d.len() as f64).abs();
                (dist, ei)
            })
            .collect();
        ranked.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let k = if cfg.knn_k == 0 {
            ranked.len()
        } else {
            cfg.knn_k.min(ranked.len())
        };
        matches.extend(ranked[..k].iter().map(|&(_, ei)| (ri, ei)));
    }
    Ok(matches)
}

/// Height of a stone resting on its largest stable hull facet (its extent along that
/// facet's normal; the vertical extent of the hull if it has no stable facet).
fn rest_height(s: &WallStone) -> f64 {
    let n = s.rest_normals.first().copied().unwrap_or_else(Vector3::z);
    let (lo, hi) = s
        .hull
        .vertices
        .iter()
        .map(|v| v.coords.dot(&n))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
    if hi > lo { hi - lo } else { 0.0 }
}

/// Share φ of the target volume above `level` that lies below `level + h`: sampled on a
/// 0.1 m plan grid over the target's extent in 0.05 m layers (inside every goal face
/// that covers the point and below the top surface, or below the highest face point
/// beyond the top's plan extent).
fn course_share(target: &WallTarget, level: f64, h: f64) -> f64 {
    let (x0, y0, x1, y1) = plan_extent(target);
    let z_max = target
        .faces
        .iter()
        .map(|f| f.z_range.1)
        .chain(target.top.vertices.iter().map(|p| p.z))
        .fold(f64::NEG_INFINITY, f64::max);
    let (cell, dz) = (0.1, 0.05);
    let (nx, ny) = (
        ((x1 - x0) / cell).ceil() as usize,
        ((y1 - y0) / cell).ceil() as usize,
    );
    let (mut slab, mut above) = (0usize, 0usize);
    for iy in 0..ny {
        for ix in 0..nx {
            let x = x0 + (ix as f64 + 0.5) * cell;
            let y = y0 + (iy as f64 + 0.5) * cell;
            // beyond the top's plan (under a battered face) the faces bound the column
            let zt = target.top_at(x, y).unwrap_or(z_max);
            let mut z = level + 0.5 * dz;
            while z < zt {
                let (d, covered) = target.outside_distance(&Point3::new(x, y, z));
                if covered && d <= 0.0 {
                    above += 1;
                    if z < level + h {
                        slab += 1;
                    }
                }
                z += dz;
            }
        }
    }
    if above == 0 {
        1.0
    } else {
        slab as f64 / above as f64
    }
}

/// The course size term of every stone (see `WallConfig::w_course_size`): stones ranked
/// by volume, largest first; r = volume of the larger stones ÷ inventory volume; the
/// term is 0 for r < φ (the course's share of the target volume above `level`, one
/// median resting height thick), else (r − φ) / (1 − φ).
fn course_size_terms(target: &WallTarget, stones: &[WallStone], level: f64) -> Vec<f64> {
    let mut heights: Vec<f64> = stones.iter().map(rest_height).collect();
    heights.sort_by(f64::total_cmp);
    let h = heights.get(heights.len() / 2).copied().unwrap_or(0.0);
    let phi = course_share(target, level, h).clamp(0.0, 1.0);
    let total: f64 = stones.iter().map(|s| s.mass.volume).sum();
    let mut order: Vec<usize> = (0..stones.len()).collect();
    order.sort_by(|&a, &b| {
        stones[b]
            .mass
            .volume
            .total_cmp(&stones[a].mass.volume)
            .then(a.cmp(&b))
    });
    let mut out = vec![0.0; stones.len()];
    let mut larger = 0.0;
    for i in order {
        let r = if total > 0.0 { larger / total } else { 0.0 };
        out[i] = if r < phi || phi >= 1.0 {
            0.0
        } else {
            ((r - phi) / (1.0 - phi)).clamp(0.0, 1.0)
        };
        larger += stones[i].mass.volume;
    }
    out
}

/// Mass rank of every stone in [0, 1]: 0 for the lightest, 1 for the heaviest (ties by
/// index; 1 when there is only one stone).
fn mass_ranks(stones: &[WallStone]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..stones.len()).collect();
    order.sort_by(|&a, &b| {
        stones[a]
            .mass
            .mass
            .total_cmp(&stones[b].mass.mass)
            .then(a.cmp(&b))
    });
    let mut out = vec![1.0; stones.len()];
    let d = stones.len().saturating_sub(1).max(1) as f64;
    if stones.len() > 1 {
        for (r, i) in order.into_iter().enumerate() {
            out[i] = r as f64 / d;
        }
    }
    out
}

/// Bottom of the goal faces and their height (m; height 0 for a degenerate target).
fn face_span(target: &WallTarget) -> (f64, f64) {
    let z0 = target
        .faces
        .iter()
        .map(|f| f.z_range.0)
        .fold(f64::INFINITY, f64::min);
    let z1 = target
        .faces
        .iter()
        .map(|f| f.z_range.1)
        .fold(f64::NEG_INFINITY, f64::max);
    if z0.is_finite() && z1 > z0 {
        (z0, z1 - z0)
    } else {
        (0.0, 0.0)
    }
}

/// Depth of the target (m) at height `z`: how far apart the first two goal faces are at
/// the middle of the first face's u range (`None` with fewer than two faces or where a
/// face does not cover the point).
fn target_depth_at(target: &WallTarget, z: f64) -> Option<f64> {
    let (f0, f1) = (target.faces.first()?, target.faces.get(1)?);
    let u = 0.5 * (f0.u_range.0 + f0.u_range.1);
    let p = f0.point_at(u, z)?;
    Some(-f1.signed_distance(&p)?)
}

/// The reserve deadline of every stone (session 27, `WallConfig::w_reserve`): the lowest
/// height (world z, 5 cm steps from the bottom of the goal faces) at which the target is
/// shallower than the stone's flat width (its middle principal extent), or
/// `f64::INFINITY` when the stone fits flat up to the top of the faces (not a reserve
/// stone, also for targets whose depth cannot be read).
fn reserve_deadlines(target: &WallTarget, stones: &[WallStone]) -> Vec<f64> {
    let (z0, h) = face_span(target);
    let steps = (h / 0.05).ceil().max(0.0) as usize;
    let depths: Vec<(f64, Option<f64>)> = (0..=steps)
        .map(|k| {
            let z = (z0 + k as f64 * 0.05).min(z0 + h);
            (z, target_depth_at(target, z))
        })
        .collect();
    stones
        .iter()
        .map(|s| {
            let fr = crate::mesh::principal_frame(&s.mass);
            let e = crate::mesh::extents_in_frame(&s.mesh, &fr);
            let mut ext = [e.x, e.y, e.z];
            ext.sort_by(f64::total_cmp);
            let width = ext[1];
            depths
                .iter()
                .find(|(_, d)| d.is_some_and(|d| d < width))
                .map_or(f64::INFINITY, |&(z, _)| z)
        })
        .collect()
}

/// The share of the height left above a candidate at `z` in which a stone of reserve
/// deadline `deadline` can still lie flat, in [0, 1]: (deadline − z) / (z_top − z),
/// 1 for a stone that is not a reserve stone (infinite deadline), 0 at or above the
/// deadline or the top.
fn reserve_room(deadline: f64, z: f64, z_top: f64) -> f64 {
    if !deadline.is_finite() {
        return 1.0;
    }
    if z >= z_top || z >= deadline {
        return 0.0;
    }
    ((deadline - z) / (z_top - z)).clamp(0.0, 1.0)
}

/// Face-projection statistics of one candidate (see [`face_stats`]).
#[derive(Debug, Clone, Copy, PartialEq)]
struct FaceStats {
    /// Share of the projection's nodes farther than the tolerance from the goal face.
    miss_fraction: f64,
    /// Share of the nodes set back (behind the goal face) by more than the tolerance.
    setback_fraction: f64,
    /// Share of the nodes set back by more than the tolerance above the highest node of
    /// their column that is within the tolerance or protrudes (the open top edge).
    open_top_fraction: f64,
    /// Mean |distance| over the nodes (m).
    mean_distance_m: f64,
    /// Set-back volume between the stone and the goal face (m³).
    gap_face_m3: f64,
}

/// Statistics of a stone's projection on a goal face: `smax` holds, per node of a grid
/// `nu` wide (index `iu + nu · iz`, `iz` up the face) with spacing `cell`, the stone's
/// outermost signed distance from the face (> 0 protruding, < 0 set back; −∞ where the
/// stone does not project). With no node, the miss share is 1 and the rest 0.
fn face_stats(smax: &[f64], nu: usize, cell: f64, tol: f64) -> FaceStats {
    let (mut nodes, mut miss, mut setback, mut open_top) = (0usize, 0usize, 0usize, 0usize);
    let (mut sum_abs, mut gap_face) = (0.0, 0.0);
    for s in smax.iter().filter(|s| s.is_finite()) {
        nodes += 1;
        sum_abs += s.abs();
        gap_face += (-s).max(0.0) * cell * cell;
        if s.abs() > tol {
            miss += 1;
        }
        if *s < -tol {
            setback += 1;
        }
    }
    if let Some(nz) = smax.len().checked_div(nu) {
        for iu in 0..nu {
            let col = |iz: usize| smax[iu + nu * iz];
            let Some(top) = (0..nz)
                .rev()
                .find(|&iz| col(iz).is_finite() && col(iz) >= -tol)
            else {
                continue;
            };
            open_top += (top + 1..nz)
                .filter(|&iz| col(iz).is_finite() && col(iz) < -tol)
                .count();
        }
    }
    let share = |k: usize| {
        if nodes > 0 {
            k as f64 / nodes as f64
        } else {
            0.0
        }
    };
    FaceStats {
        miss_fraction: if nodes > 0 { share(miss) } else { 1.0 },
        setback_fraction: share(setback),
        open_top_fraction: share(open_top),
        mean_distance_m: if nodes > 0 {
            sum_abs / nodes as f64
        } else {
            0.0
        },
        gap_face_m3: gap_face,
    }
}

/// The factor on `face_accuracy` for the face-miss share of a stone of volume `vol`
/// (see `WallConfig::face_miss_scaled`): with `scaled`, max(1, (vol ÷ v_median)^⅓);
/// else (or without a median) 1.
fn face_tolerance_scale(vol: f64, v_median: f64, scaled: bool) -> f64 {
    if scaled && v_median > 0.0 && vol > v_median {
        (vol / v_median).cbrt()
    } else {
        1.0
    }
}

/// The face-miss share a candidate is charged (see `WallConfig::face_miss_open_top`):
/// `face_miss_fraction`, less `face_open_top_fraction` when `open_top`.
fn charged_face_miss(terms: &WallCostTerms, open_top: bool) -> f64 {
    if open_top {
        (terms.face_miss_fraction - terms.face_open_top_fraction).max(0.0)
    } else {
        terms.face_miss_fraction
    }
}

/// The course mass term `(1 − μ)(1 − ζ) + μ ζ` (see `WallConfig::w_course_mass`) of a
/// stone of mass rank `mu` at rim height `z` over goal faces from `z0`, `h` high.
fn course_mass_term(mu: f64, z: f64, z0: f64, h: f64) -> f64 {
    let zeta = if h > 0.0 {
        ((z - z0) / h).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mu = mu.clamp(0.0, 1.0);
    (1.0 - mu) * (1.0 - zeta) + mu * zeta
}

/// Area-weighted mean normal of the upward-facing hull triangles after rotation `q`:
/// the mean surface normal seen by an even top-down sampling of the stone.
fn top_normal(s: &WallStone, q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let mut sum = Vector3::zeros();
    for t in 0..s.lite.triangles.len() {
        let an = q * s.lite.area_normal(t);
        if an.z > 0.0 {
            let a = an.norm();
            if a > 0.0 {
                sum += an * (an.z / a);
            }
        }
    }
    sum.try_normalize(1e-15).unwrap_or_else(Vector3::z)
}

/// Resting candidates (beyond the descriptor matches): every stone on each of its
/// `max_rest_faces` largest stable hull facets, turned so each large VSA face looks out
/// of the wall, anchored with its lowest outer point at each selected rim point.
fn rest_candidates(
    ctx: &Ctx<'_>,
    rim: &[RimPoint],
    sel: &[usize],
    jobs: &[(usize, usize, UnitQuaternion<f64>)],
) -> Vec<Fitted> {
    let cfg = ctx.cfg;
    // the lowest `rest_rim_points` selected rim points of each face
    let mut low: Vec<usize> = Vec::new();
    for fi in 0..ctx.target.faces.len() {
        let mut f: Vec<usize> = sel.iter().copied().filter(|&i| rim[i].face == fi).collect();
        f.sort_by(|&a, &b| rim[a].point.z.total_cmp(&rim[b].point.z).then(a.cmp(&b)));
        f.truncate(cfg.rest_rim_points);
        low.extend(f);
    }
    let sel = &low;
    let rest_these = cfg.rest_resting_route || !cfg.valley_candidates;
    jobs.par_iter()
        .flat_map_iter(|&(si, fi, q)| {
            let (rv, mid) = ctx.rotated_anchor(si, fi, &q);
            sel.iter()
                .filter(move |&&ri| rim[ri].face == fi)
                .map(move |&ri| {
                    let r = &rim[ri];
                    let base = r.point - q * mid.coords;
                    let p = ctx.geometric_fit(&rv, fi, base);
                    let c = ctx.fitted(CandidateRoute::Resting, si, fi, (ri, &r.point), mid, q, p);
                    if rest_these {
                        ctx.rest_if_unsupported(c, &r.point)
                    } else {
                        c
                    }
                })
                .collect::<Vec<_>>()
        })
        .collect()
}

/// Hearting candidates (session 8): every resting orientation turned to the first goal
/// face (`jobs` with face 0: the stone's broad side along the wall) dropped onto the
/// ground map with its CoM over each hearting point and over the 4 points
/// `HEART_SHIFT` away along and across the wall, kept inside every goal face; the lowest
/// drop is evaluated as a hearting stone (and rested on the ground map if unsupported,
/// without a push to a face). Each candidate is attributed to the nearest selected rim
/// point (its height term and face).
fn hearting_candidates(
    ctx: &Ctx<'_>,
    rim: &[RimPoint],
    sel: &[usize],
    jobs: &[(usize, usize, UnitQuaternion<f64>)],
    pts: &[section::HeartPoint],
) -> Vec<Fitted> {
    const HEART_SHIFT: f64 = 0.1;
    if pts.is_empty() || sel.is_empty() {
        return Vec::new();
    }
    let target = ctx.target;
    let m = &ctx.ground.map;
    let f0 = &target.faces[0];
    let (au, an) = (f0.axis_u, f0.normal);
    let nearest = |p: &Point3<f64>| {
        sel.iter()
            .copied()
            .min_by(|&a, &b| {
                let da = (rim[a].point - p).xy().norm();
                let db = (rim[b].point - p).xy().norm();
                da.total_cmp(&db).then(a.cmp(&b))
            })
            .unwrap_or(sel[0])
    };
    let drop = |rv: &[Vector3<f64>], mut p: Point3<f64>| {
        for _ in 0..3 {
            for f in &target.faces {
                let smax = rv
                    .iter()
                    .filter_map(|v| f.signed_distance(&(p + v)))
                    .fold(f64::NEG_INFINITY, f64::max);
                if smax.is_finite() && smax > 0.0 {
                    p -= f.normal * smax;
                }
            }
            p.z -= m.min_clearance(&p, rv);
        }
        p
    };
    jobs.par_iter()
        .filter(|j| j.1 == 0)
        .flat_map_iter(|&(si, _, q)| {
            let rv = ctx.rotated_hull(si, &q);
            let mut out = Vec::new();
            for hp in pts {
                let c = hp.point;
                let mut best: Option<Point3<f64>> = None;
                for (du, dn) in [(0.0, 0.0), (1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
                    let s = c + (au * du + an * dn) * HEART_SHIFT;
                    let p = drop(&rv, Point3::new(s.x, s.y, c.z + 5.0));
                    if best.is_none_or(|b| p.z < b.z) {
                        best = Some(p);
                    }
                }
                let Some(p) = best else { continue };
                let ri = nearest(&c);
                let face = rim[ri].face;
                let rim_pt = rim[ri].point;
                let mid = p;
                let eval = |q: &UnitQuaternion<f64>, p: &Point3<f64>| {
                    ctx.evaluate_with(si, face, &rim_pt, &mid, q, p, true, true)
                };
                let (mut terms, mut outcome) = eval(&q, &p);
                let (mut qq, mut pp) = (q, p);
                if ctx.cfg.rest_unsupported
                    && matches!(outcome, Some(CandidateOutcome::NoSupport(_)))
                    && let Some((q2, p2)) = ctx.rest(si, q, p)
                {
                    (terms, outcome) = eval(&q2, &p2);
                    (qq, pp) = (q2, p2);
                }
                out.push(Fitted {
                    route: CandidateRoute::Hearting,
                    physics_support: false,
                    stone: si,
                    face,
                    rim: ri,
                    edge_mid: mid,
                    t_world_com: Isometry3::from_parts(Translation3::from(pp.coords), qq),
                    terms,
                    outcome,
                    on_edge: false,
                });
            }
            out
        })
        .collect()
}

/// Index of the stone's lowest outer point (rotated light-hull vertices `rv`, goal-face
/// normal `n_out`): the vertex that goes onto the rim point.
fn anchor_vertex(rv: &[Vector3<f64>], n_out: &Vector3<f64>) -> usize {
    let dir = n_out - Vector3::z();
    (0..rv.len())
        .max_by(|&a, &b| rv[a].dot(&dir).total_cmp(&rv[b].dot(&dir)))
        .unwrap_or(0)
}

/// The resting orientations: every stone on each of its `max_rest_faces` largest stable
/// hull facets, turned so each large VSA face looks out of goal face `fi`, with an
/// acceptable top normal (eq. 7.2); (stone, face, rotation), near-duplicates merged.
fn rest_jobs(ctx: &Ctx<'_>) -> Vec<(usize, usize, UnitQuaternion<f64>)> {
    let cfg = ctx.cfg;
    let mut jobs: Vec<(usize, usize, UnitQuaternion<f64>)> = Vec::new();
    for (si, s) in ctx.stones.iter().enumerate() {
        for (fi, f) in ctx.target.faces.iter().enumerate() {
            let mut seen: Vec<UnitQuaternion<f64>> = Vec::new();
            for nr in s.rest_normals.iter().take(cfg.max_rest_faces) {
                for face in s.faces.faces.iter().filter(|x| x.area >= cfg.min_face_area) {
                    let Some(q) = rest_rotation(s, nr, &face.normal, &f.normal) else {
                        continue;
                    };
                    if (q * face.normal).dot(&f.normal) >= 0.7
                        && admit_job(s, &f.normal, q, &mut seen, cfg)
                    {
                        jobs.push((si, fi, q));
                    }
                }
            }
        }
    }
    jobs
}

/// The shared tail of the resting and on-edge job loops: `q` is admitted (and added to
/// `seen`) unless it lies within `rest_dedupe_angle` of an orientation in `seen` or its
/// top normal fails eq. 7.2 for the goal face of outward normal `n_face`.
pub(super) fn admit_job(
    s: &WallStone,
    n_face: &Vector3<f64>,
    q: UnitQuaternion<f64>,
    seen: &mut Vec<UnitQuaternion<f64>>,
    cfg: &WallConfig,
) -> bool {
    if seen.iter().any(|o| o.angle_to(&q) < cfg.rest_dedupe_angle) {
        return false;
    }
    let nt = top_normal(s, &q);
    if (-n_face).dot(&nt) < cfg.min_top_inward || nt.z <= cfg.min_top_up {
        return false;
    }
    seen.push(q);
    true
}

/// Settles the candidates `batch` of `fitted` in parallel for `time` seconds (at least one
/// step) without the equilibrium check: the pre-screen and the rolled-candidate pass.
fn settle_for(
    ctx: &Ctx<'_>,
    as_built: &AsBuilt,
    fitted: &[Fitted],
    batch: &[usize],
    time: f64,
) -> Vec<Result<Settled>> {
    settle_for_damped(ctx, as_built, fitted, batch, time, 0.0)
}

/// [`settle_for`] with the candidate damped (see [`settle_damped`]).
fn settle_for_damped(
    ctx: &Ctx<'_>,
    as_built: &AsBuilt,
    fitted: &[Fitted],
    batch: &[usize],
    time: f64,
    damping: f64,
) -> Vec<Result<Settled>> {
    let short = WallConfig {
        settle_time: time.max(ctx.cfg.dt),
        use_equilibrium: false,
        settle_extend: 0.0,
        ..*ctx.cfg
    };
    let sctx = Ctx {
        cfg: &short,
        ..*ctx
    };
    batch
        .par_iter()
        .map(|&i| {
            settle_damped(
                &sctx,
                as_built,
                fitted[i].stone,
                &fitted[i].t_world_com,
                damping,
            )
        })
        .collect()
}

/// Sorts the candidate indices `idx` by their total cost (`total(i)`), cheapest first,
/// ties by index.
fn sort_by_cost(idx: &mut [usize], total: impl Fn(usize) -> f64) {
    idx.sort_by(|&a, &b| total(a).total_cmp(&total(b)).then(a.cmp(&b)));
}

/// Reorders the ranked list `order` so that in every prefix the share of the items
/// `special` selects stays at most `share` (rounded up), while other items are left;
/// both kinds keep their own order.
fn bound_share(order: &[usize], share: f64, special: impl Fn(usize) -> bool) -> Vec<usize> {
    // (rank in `order`, item) of each kind
    type Ranked = Vec<(usize, usize)>;
    let (sp, other): (Ranked, Ranked) = order
        .iter()
        .copied()
        .enumerate()
        .partition(|&(_, i)| special(i));
    let (mut a, mut b) = (0usize, 0usize);
    let mut out = Vec::with_capacity(order.len());
    while a < sp.len() || b < other.len() {
        let take_special = match (sp.get(a), other.get(b)) {
            (None, _) => false,
            (Some(_), None) => true,
            (Some(s), Some(o)) => {
                s.0 < o.0 && ((a + 1) as f64) <= (share * (out.len() + 1) as f64).ceil()
            }
        };
        if take_special {
            out.push(sp[a].1);
            a += 1;
        } else {
            out.push(other[b].1);
            b += 1;
        }
    }
    out
}

/// The next up to `n` candidates of `order` (from position `*next`) that are not
/// near-duplicates (same stone, < 0.1 m, < 10°) of each other or of `done`.
fn pick_batch(
    fitted: &[Fitted],
    order: &[usize],
    next: &mut usize,
    done: &[usize],
    n: usize,
) -> Vec<usize> {
    let mut batch: Vec<usize> = Vec::new();
    while *next < order.len() && batch.len() < n {
        let i = order[*next];
        *next += 1;
        let c = &fitted[i];
        let dup = done.iter().chain(batch.iter()).any(|&j| {
            let o = &fitted[j];
            o.stone == c.stone
                && (o.t_world_com.translation.vector - c.t_world_com.translation.vector).norm()
                    < 0.1
                && o.t_world_com.rotation.angle_to(&c.t_world_com.rotation) < 10f64.to_radians()
        });
        if !dup {
            batch.push(i);
        }
    }
    batch
}

/// Ground-map nodes around a pose (ICP target for the align port).
fn neighbour_points(ground: &Ground, t: &Isometry3<f64>, radius: f64) -> Vec<Point3<f64>> {
    let m = &ground.map;
    let c = t.translation.vector;
    let mut out = Vec::new();
    let k = (radius / m.cell).ceil() as i64;
    if let Some((cx, cy)) = m.nearest_node(c.x, c.y) {
        for dy in -k..=k {
            for dx in -k..=k {
                let ix = cx as i64 + dx;
                let iy = cy as i64 + dy;
                if ix >= 0 && iy >= 0 && (ix as usize) < m.nx && (iy as usize) < m.ny {
                    out.push(Point3::new(
                        m.x0 + ix as f64 * m.cell,
                        m.y0 + iy as f64 * m.cell,
                        m.node(ix as usize, iy as usize),
                    ));
                }
            }
        }
    }
    out
}

/// The rim samples of a state (for figures and diagnostics).
///
/// # Errors
/// An invalid config or terrain.
pub fn rim_path(
    target: &WallTarget,
    as_built: &AsBuilt,
    cfg: &WallConfig,
) -> Result<Vec<RimPoint>> {
    cfg.validate()?;
    let g = build_ground(target, as_built, cfg)?;
    Ok(rim_points(target, &g, cfg))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, y: f64) -> Point3<f64> {
        Point3::new(x, y, 0.0)
    }

    fn rim_row(face: usize, zs: &[f64]) -> Vec<RimPoint> {
        zs.iter()
            .enumerate()
            .map(|(k, &z)| RimPoint {
                face,
                u: 0.05 + 0.1 * k as f64,
                point: Point3::new(0.05 + 0.1 * k as f64, face as f64, z),
                owner: None,
                keypoint: true,
            })
            .collect()
    }

    #[test]
    fn the_absolute_long_check_sees_a_sliding_stone_the_relative_one_subtracts() {
        use crate::mesh::StoneMesh;
        use crate::wall::PlacedWallStone;
        let slope = 35f64.to_radians(); // tan 35° = 0.70 > friction 0.6: it slides
        let mut terrain = ElevationMap::flat(-3.0, -1.0, 3.0, 1.0, 0.1, 0.0).unwrap();
        for iy in 0..terrain.ny {
            for ix in 0..terrain.nx {
                let x = terrain.x0 + ix as f64 * terrain.cell;
                terrain.heights[ix + terrain.nx * iy] = (-x).max(0.0) * slope.tan();
            }
        }
        let cube = StoneMesh::cuboid(Vector3::new(0.6, 0.5, 0.4));
        let slider = WallStone::new("slider", &cube, 2700.0).unwrap();
        let n = Vector3::new(slope.sin(), 0.0, slope.cos());
        let on_slope = Point3::new(-1.5, 0.0, 1.5 * slope.tan()) + n * 0.203;
        let t_slide = Isometry3::from_parts(
            Translation3::from(on_slope.coords),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), slope),
        );
        let as_built = AsBuilt {
            terrain,
            placed: vec![PlacedWallStone {
                t_world_stone: slider.mesh_pose(&t_slide),
                stone: slider,
            }],
        };
        // the candidate rests on the flat part, far from the slide
        let cand = WallStone::new("cand", &cube, 2700.0).unwrap();
        let t_cand = Isometry3::translation(2.3, 0.0, 0.202);
        let long = WallConfig {
            settle_time: 3.0,
            ..WallConfig::default()
        };
        let base = baseline_moves(&as_built, &long).unwrap();
        assert!(base.moves[0] > 0.03, "the slider slides: {:?}", base.moves);
        let rel = verify_whole_wall(&as_built, &base, &cand, &t_cand, &long, None).unwrap();
        assert!(
            rel.0 < 0.01,
            "relative: the slide is subtracted away: {rel:?}"
        );
        let none = Baseline {
            moves: Vec::new(),
            speeds: Vec::new(),
        };
        let abs = verify_whole_wall(&as_built, &none, &cand, &t_cand, &long, Some(1.5)).unwrap();
        assert!(abs.0 > 0.03, "absolute: the slide counts: {abs:?}");
        // session 16, the credit: the wall alone in the same absolute check slides as
        // far, so the slider may move up to `max_neighbour_move` more than alone
        let cfg = WallConfig::default();
        let (am, asp) = whole_wall(&as_built, None, &long, true, Some(1.5), &[]).unwrap();
        assert!(am[0] > 0.03, "alone, the slider slides: {am:?}");
        let credit = credit_baseline(&am, &asp, &cfg);
        let cred = verify_whole_wall(&as_built, &credit, &cand, &t_cand, &long, Some(1.5)).unwrap();
        assert!(
            cred.0 <= cfg.max_final_move && cred.0 < abs.0 - 0.02,
            "credited: {cred:?}, absolute {abs:?}"
        );
        // the candidate itself gets no credit: put it on the slope too, beside the slider
        let t_on = Isometry3::from_parts(
            Translation3::from((on_slope + Vector3::y() * 0.6).coords),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), slope),
        );
        let own = verify_whole_wall(&as_built, &credit, &cand, &t_on, &long, Some(1.5)).unwrap();
        assert!(
            own.0 > 0.03,
            "the candidate's own slide counts in full: {own:?}"
        );
        // the candidate alone on flat ground passes the absolute check
        let flat = AsBuilt {
            terrain: ElevationMap::flat(-3.0, -1.0, 3.0, 1.0, 0.1, 0.0).unwrap(),
            placed: Vec::new(),
        };
        let alone = verify_whole_wall(&flat, &none, &cand, &t_cand, &long, Some(1.5)).unwrap();
        assert!(alone.0 < 0.005 && alone.1 < 5e-4, "{alone:?}");
    }

    /// Session 24, `WallConfig::roll_damping`: on a 15° slope (tan 15° = 0.27 < friction
    /// 0.6) a box started tipped 8° onto its lower edge falls back onto its face and the
    /// damped run-on comes to rest; settled again undamped from that rest it stays (the
    /// rest is a static one, not an artefact of the damping). On a 35° slope (tan 35° =
    /// 0.70 > 0.6) the damped run-on still sees the box sliding (damping never stops a
    /// slide).
    #[test]
    fn damped_run_on_finds_a_static_rest_and_never_stops_a_slide() {
        use crate::mesh::StoneMesh;
        let cube = StoneMesh::cuboid(Vector3::new(0.6, 0.5, 0.4));
        let stones = vec![WallStone::new("box", &cube, 2700.0).unwrap()];
        let target = WallTarget::double_faced(4.0, 1.0, 1.0, 0.6, Isometry3::identity()).unwrap();
        let cfg = WallConfig::default();
        let tip = 8f64.to_radians();
        let run = |deg: f64, damping: f64, start: Option<Isometry3<f64>>| {
            let slope = f64::to_radians(deg);
            let mut terrain = ElevationMap::flat(-3.0, -1.0, 3.0, 1.0, 0.1, 0.0).unwrap();
            for iy in 0..terrain.ny {
                for ix in 0..terrain.nx {
                    let x = terrain.x0 + ix as f64 * terrain.cell;
                    terrain.heights[ix + terrain.nx * iy] = (-x).max(0.0) * slope.tan();
                }
            }
            let ground = Ground {
                map: terrain.clone(),
                owner: vec![-1; terrain.nx * terrain.ny],
            };
            let as_built = AsBuilt {
                terrain,
                placed: Vec::new(),
            };
            let n = Vector3::new(slope.sin(), 0.0, slope.cos());
            // on its lower (downhill) edge, the lowest corner about 1 cm above the slope
            let lift = 0.2 * tip.cos() + 0.3 * tip.sin() + 0.01;
            let c = Point3::new(-1.5, 0.0, 1.5 * slope.tan()) + n * lift;
            let t = Isometry3::from_parts(
                Translation3::from(c.coords),
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), slope - tip),
            );
            let base = vec![0.0; 0];
            let ctx = Ctx {
                target: &target,
                ground: &ground,
                stones: &stones,
                cfg: &cfg,
                zmin_rim: 0.0,
                v_max: stones[0].mass.volume,
                v_median: 0.0,
                course: None,
                course_size: &[0.0],
                course_mass: (&[0.0], 0.0, 1.0),
                reserve: (&[], 1.0),
                base_move: &base,
            };
            settle_damped(&ctx, &as_built, 0, &start.unwrap_or(t), damping).unwrap()
        };
        let damped = run(15.0, 5.0, None);
        assert!(
            damped.speed <= cfg.rest_speed,
            "damped, it rests: {} m/s",
            damped.speed
        );
        // it fell back onto its face: turned by about the tip angle
        assert!(
            (damped.rotated - tip).abs() < 2f64.to_radians(),
            "turned {:.2} deg",
            damped.rotated.to_degrees()
        );
        let again = run(15.0, 0.0, Some(damped.t_world_com));
        assert!(
            again.moved < 0.01
                && again.rotated < 1f64.to_radians()
                && again.speed <= cfg.rest_speed,
            "undamped from the damped rest it stays: {} m, {:.2} deg, {} m/s",
            again.moved,
            again.rotated.to_degrees(),
            again.speed
        );
        let slide = run(35.0, 5.0, None);
        assert!(
            slide.speed > cfg.rest_speed && slide.moved > 0.05,
            "damped, the slide goes on: {} m/s, {} m",
            slide.speed,
            slide.moved
        );
    }

    /// A 0.6 × 0.5 × 0.4 m box resting on flat ground at x = 0 (AsBuilt) and a second
    /// box of the same size.
    fn box_on_ground() -> (AsBuilt, WallStone) {
        use crate::mesh::StoneMesh;
        use crate::wall::PlacedWallStone;
        let cube = StoneMesh::cuboid(Vector3::new(0.6, 0.5, 0.4));
        let low = WallStone::new("low", &cube, 2700.0).unwrap();
        let t_low = Isometry3::translation(0.0, 0.0, 0.2);
        let as_built = AsBuilt {
            terrain: ElevationMap::flat(-2.0, -2.0, 2.0, 2.0, 0.1, 0.0).unwrap(),
            placed: vec![PlacedWallStone {
                t_world_stone: low.mesh_pose(&t_low),
                stone: low,
            }],
        };
        (as_built, WallStone::new("top", &cube, 2700.0).unwrap())
    }

    /// A rough 0.2 m map (deterministic bumps of ±1 cm) and the contact height of a
    /// 0.3 × 0.3 × 0.2 m box over it at a few places, once on the collider of the
    /// region a candidate settle builds and once on the whole map's (whole-wall check).
    #[test]
    fn regional_terrain_collider_is_the_whole_maps_surface() {
        use crate::mesh::StoneMesh;
        let (nx, ny) = (30, 20);
        let heights: Vec<f64> = (0..nx * ny)
            .map(|k| {
                let (i, j) = ((k % nx) as f64, (k / nx) as f64);
                0.01 * (1.7 * i + 0.3 * j).sin() * (0.9 * j - 0.4 * i).cos() + 0.002 * i
            })
            .collect();
        let map = ElevationMap::new(-3.0, -2.0, 0.2, nx, ny, heights).unwrap();
        let cube = StoneMesh::cuboid(Vector3::new(0.3, 0.3, 0.2));
        let stone = WallStone::new("box", &cube, 2700.0).unwrap();
        let cfg = WallConfig::default();
        let drop_on = |region: super::super::world::Region, x: f64, y: f64| {
            let mut world = wall_world(&cfg);
            world.insert(
                RigidBodyBuilder::fixed(),
                // with the session-16 option on: a rough region keeps the map's nodes
                terrain_collider(&map, region, cfg.friction, cfg.resampled_region_collider)
                    .unwrap(),
            );
            let z = map.height_at(x, y) + 0.1 + 0.03;
            contact_drop(&world, &stone, &Isometry3::translation(x, y, z)).unwrap()
        };
        let mut n = 0;
        for (x, y) in [(-1.93, -0.71), (-0.37, 0.55), (1.11, -1.29), (0.26, 0.0)] {
            let whole = drop_on(None, x, y);
            // a region centred off the node grid, as a candidate's is
            let part = drop_on(Some((x + 0.013, y - 0.071, 1.3)), x, y);
            assert!(
                (whole - part).abs() < 1e-6,
                "at ({x}, {y}): contact {whole} m on the whole map, {part} m on the region"
            );
            n += 1;
        }
        assert_eq!(n, 4);
    }

    #[test]
    fn contact_start_lowers_a_hovering_and_raises_a_penetrating_candidate() {
        let (as_built, top) = box_on_ground();
        let cfg = WallConfig::default();
        let mut world = wall_world(&cfg);
        world.insert(
            RigidBodyBuilder::fixed(),
            terrain_collider(&as_built.terrain, None, cfg.friction, false).unwrap(),
        );
        let p = &as_built.placed[0];
        add_stone(
            &mut world,
            &p.stone.phys,
            &p.stone.com_pose(&p.t_world_stone),
            RigidBodyType::Fixed,
            cfg.friction,
        );
        // on top of the lower box the contact height of the CoM is 0.4 + 0.2 = 0.6 m
        let hover = contact_drop(&world, &top, &Isometry3::translation(0.0, 0.0, 0.62)).unwrap();
        assert!((hover + 0.02).abs() < 2e-3, "lowered by 2 cm: {hover}");
        let deep = contact_drop(&world, &top, &Isometry3::translation(0.0, 0.0, 0.59)).unwrap();
        assert!((deep - 0.01).abs() < 2e-3, "raised by 1 cm: {deep}");
        // 10 cm above: beyond the 5 cm reach, kept where it is
        assert!(contact_drop(&world, &top, &Isometry3::translation(0.0, 0.0, 0.7)).is_none());
        // overlapping the lower box sideways by 0.3 m at its own height: wedged, kept
        assert!(contact_drop(&world, &top, &Isometry3::translation(0.3, 0.0, 0.2)).is_none());
    }

    #[test]
    fn whole_wall_checks_start_from_given_poses_and_report_the_overlap() {
        let (as_built, top) = box_on_ground();
        let t_top = Isometry3::translation(0.0, 0.0, 0.6);
        assert!(start_overlap(&as_built, &[], &top, &t_top) < 1e-3);
        // the lower box pushed 1 cm up (as if it had been lifted in the candidate's
        // settle): the candidate overlaps it by 1 cm unless the check starts it there
        let lifted = vec![(0usize, Isometry3::translation(0.0, 0.0, 0.21))];
        let t_in = Isometry3::translation(0.0, 0.0, 0.61);
        let o = start_overlap(&as_built, &[], &top, &t_in);
        assert!((o - 0.0).abs() < 1e-3, "no overlap from above: {o}");
        let o = start_overlap(
            &as_built,
            &[],
            &top,
            &Isometry3::translation(0.0, 0.0, 0.59),
        );
        assert!((o - 0.01).abs() < 2e-3, "1 cm overlap: {o}");
        let o = start_overlap(
            &as_built,
            &lifted,
            &top,
            &Isometry3::translation(0.0, 0.0, 0.6),
        );
        assert!(
            (o - 0.01).abs() < 2e-3,
            "1 cm overlap with the lifted pose: {o}"
        );
        // the lower box started 1 cm up falls back by about 1 cm: measured from there
        let cfg = WallConfig::default();
        let none = Baseline {
            moves: Vec::new(),
            speeds: Vec::new(),
        };
        let m = whole_wall_motion_from(&as_built, &none, &top, &t_in, &cfg, None, &lifted).unwrap();
        assert!(m.moved_m > 0.005 && m.moved_m < 0.03, "{m:?}");
        let m0 = whole_wall_motion(&as_built, &none, &top, &t_top, &cfg, None).unwrap();
        assert!(m0.moved_m < 0.003, "{m0:?}");
    }

    #[test]
    fn narrow_holes_are_skipped_and_open_stretches_and_stones_are_not() {
        let target = WallTarget::double_faced(5.0, 3.0, 1.6, 0.9, Isometry3::identity()).unwrap();
        let f = &target.faces[0];
        let n = ((f.u_range.1 - f.u_range.0) / 0.1).round() as usize;
        // stones at 0.6 m; a 0.2 m corner at the start, a 0.3 m hole at 1.5-1.8 m and a
        // 1.5 m open stretch at 3.0-4.5 m, all at 0
        let z = |k: usize| match k {
            0..=1 | 15..=17 | 30..=44 => 0.0,
            _ => 0.6,
        };
        let rim: Vec<RimPoint> = (0..n)
            .map(|k| {
                let u = f.u_range.0 + 0.05 + 0.1 * k as f64;
                let mut point = f.point_at(u, 0.0).unwrap();
                point.z = z(k);
                RimPoint {
                    face: 0,
                    u,
                    point,
                    owner: (z(k) > 0.0).then_some(0),
                    keypoint: true,
                }
            })
            .collect();
        let on = |w: f64, d: f64| WallConfig {
            hole_skip_width: w,
            hole_skip_depth: d,
            ..WallConfig::default()
        };
        let holes = narrow_holes(&rim, &target, None, &on(0.6, 0.15));
        for (k, &h) in holes.iter().enumerate() {
            let want = matches!(k, 0..=1 | 15..=17);
            assert_eq!(h, want, "rim point {k}");
        }
        // off: nothing skipped; a rise below the depth is no hole
        assert!(
            narrow_holes(&rim, &target, None, &on(0.0, 0.15))
                .iter()
                .all(|h| !h)
        );
        assert!(
            narrow_holes(&rim, &target, None, &on(0.6, 0.7))
                .iter()
                .all(|h| !h)
        );
        // the selection takes the open stretch, not the hole or the corner
        let cfg = WallConfig {
            hole_skip_width: 0.6,
            ..WallConfig::default()
        };
        let sel = select_rim(&rim, &target, &cfg, &[], None, &holes);
        assert!(!sel.is_empty());
        assert!(sel.iter().all(|&i| (30..=44).contains(&i)), "{sel:?}");
        let sel0 = select_rim(&rim, &target, &WallConfig::default(), &[], None, &[]);
        assert!(
            sel0.iter().any(|&i| i <= 1 || (15..=17).contains(&i)),
            "{sel0:?}"
        );
        // when only holes are left, they are selected after all
        let tried: Vec<usize> = (0..n).filter(|k| !holes[*k]).collect();
        let sel = select_rim(&rim, &target, &cfg, &tried, None, &holes);
        assert!(!sel.is_empty() && sel.iter().all(|&i| holes[i]), "{sel:?}");
        // across the wall: a stone 0.2 m behind the open stretch's middle makes those
        // rim points a sliver; one 0.5 m behind does not
        let mut map = ElevationMap::flat(-3.0, -1.0, 3.0, 1.0, 0.05, 0.0).unwrap();
        let inward = -Vector3::new(f.normal.x, f.normal.y, 0.0).normalize();
        let behind = |map: &mut ElevationMap, d: f64| {
            for r in &rim[36..=38] {
                let q = r.point + inward * d;
                let (ix, iy) = map.nearest_node(q.x, q.y).unwrap();
                let nx = map.nx;
                for jy in iy - 1..=iy + 1 {
                    for jx in ix - 1..=ix + 1 {
                        map.heights[jx + nx * jy] = 0.5;
                    }
                }
            }
        };
        behind(&mut map, 0.2);
        let h = narrow_holes(&rim, &target, Some(&map), &cfg);
        assert!((36..=38).all(|k| h[k]) && !h[33] && !h[41], "{h:?}");
        let mut far = ElevationMap::flat(-3.0, -1.0, 3.0, 1.0, 0.05, 0.0).unwrap();
        behind(&mut far, 0.5);
        let h = narrow_holes(&rim, &target, Some(&far), &cfg);
        assert!((30..=44).all(|k| !h[k]), "{h:?}");
    }

    #[test]
    fn course_profile_ignores_narrow_holes_and_finds_the_lowest_course() {
        let target = WallTarget::double_faced(1.0, 3.0, 1.6, 0.9, Isometry3::identity()).unwrap();
        let cfg = WallConfig::default(); // window 0.4 m: ±0.2 m = ±2 rim points
        // face 0: course at 0.6 with a 0.2 m wide hole down to 0 (narrower than a stone)
        let mut rim = rim_row(0, &[0.6, 0.6, 0.6, 0.6, 0.0, 0.0, 0.6, 0.6, 0.6, 0.6]);
        // face 1: a 0.5 m wide open stretch at 0.1, stones at 0.7 elsewhere
        rim.extend(rim_row(
            1,
            &[0.7, 0.7, 0.1, 0.1, 0.1, 0.1, 0.1, 0.7, 0.7, 0.7],
        ));
        let (filled, level) = course_profile(&rim, &target, &cfg);
        // the narrow hole is filled to its rims, the open stretch keeps its middle
        assert!((filled[4] - 0.6).abs() < 1e-12 && (filled[5] - 0.6).abs() < 1e-12);
        assert!((filled[10 + 4] - 0.1).abs() < 1e-12, "{}", filled[14]);
        assert!((filled[10 + 2] - 0.7).abs() < 1e-12);
        let level = level.unwrap();
        assert!((level - 0.1).abs() < 1e-12, "{level}");
        // selection: only the open stretch of face 1 is within 0.3 m of the course
        let near: Vec<usize> = (0..rim.len()).collect();
        let sel = select_course(&rim, &near, &filled, level, 0.3, 2, &cfg);
        assert!(!sel.is_empty());
        assert!(
            sel.iter()
                .all(|&i| rim[i].face == 1 && filled[i] <= 0.4 + 1e-9)
        );
        // spread at least two rim spacings apart
        for a in &sel {
            for b in &sel {
                assert!(a == b || (rim[*a].u - rim[*b].u).abs() >= 0.2 - 1e-9);
            }
        }
        // a wider band reaches face 0 as well
        let sel = select_course(&rim, &near, &filled, level, 0.6, 2, &cfg);
        assert!(sel.iter().any(|&i| rim[i].face == 0));
    }

    /// A face projection of `n` × `n` nodes at spacing `cell` centred on the origin, with
    /// signed distance `d(u, z)` (`None` where the stone does not project).
    fn face_grid(n: usize, cell: f64, d: impl Fn(f64, f64) -> Option<f64>) -> Vec<f64> {
        let h = (n as f64 - 1.0) / 2.0;
        let mut g = vec![f64::NEG_INFINITY; n * n];
        for iz in 0..n {
            for iu in 0..n {
                let (u, z) = ((iu as f64 - h) * cell, (iz as f64 - h) * cell);
                if let Some(v) = d(u, z) {
                    g[iu + n * iz] = v;
                }
            }
        }
        g
    }

    #[test]
    fn face_miss_of_a_sphere_open_top_and_scaled_tolerance_and_a_flush_box_has_none() {
        use std::f64::consts::PI;
        let (r, tol, cell, n) = (0.5, 0.1, 0.005, 201);
        // a box face flush with the goal face, and one protruding 0.2 m
        for (off, miss) in [(0.0, 0.0), (0.2, 1.0)] {
            let g = face_grid(n, cell, |_, _| Some(off));
            let fs = face_stats(&g, n, cell, tol);
            assert_eq!(fs.miss_fraction, miss);
            assert_eq!((fs.setback_fraction, fs.open_top_fraction), (0.0, 0.0));
        }
        // a sphere of radius R touching the goal face: set back by R − √(R² − ρ²)
        let g = face_grid(n, cell, |u, z| {
            let rho2 = u * u + z * z;
            (rho2 <= r * r).then(|| -(r - (r * r - rho2).sqrt()))
        });
        let fs = face_stats(&g, n, cell, tol);
        // within tolerance on the disc ρ ≤ c, c² = 2 R tol − tol² (0.3 m for R 0.5, tol 0.1)
        let c2: f64 = 2.0 * r * tol - tol * tol;
        let c = c2.sqrt();
        let disc = PI * r * r;
        let miss = 1.0 - c2 / (r * r); // 0.64
        // open top: over |u| < c, from √(c² − u²) up to √(R² − u²)
        let upper = c * (r * r - c2).sqrt() + r * r * (c / r).asin() - PI * c2 / 2.0;
        let open_top = upper / disc; // 0.178
        assert!((fs.miss_fraction - miss).abs() < 0.01, "{fs:?} vs {miss}");
        assert_eq!(fs.setback_fraction, fs.miss_fraction);
        assert!(
            (fs.open_top_fraction - open_top).abs() < 0.01,
            "{fs:?} vs {open_top}"
        );
        assert!((open_top - 0.1777).abs() < 1e-3);
        // the share charged with the option: 0.64 − 0.18 = 0.46; without: 0.64
        let terms = WallCostTerms {
            face_miss_fraction: fs.miss_fraction,
            face_open_top_fraction: fs.open_top_fraction,
            ..WallCostTerms::default()
        };
        assert_eq!(charged_face_miss(&terms, false), fs.miss_fraction);
        let on = charged_face_miss(&terms, true);
        assert!((on - (miss - open_top)).abs() < 0.02, "{on}");
        // the set-back volume: ∫ (R − √(R² − ρ²)) over the disc = π R³ / 3
        assert!(
            (fs.gap_face_m3 - PI * r.powi(3) / 3.0).abs() < 0.002,
            "{fs:?}"
        );
        // scaled tolerance: a stone 8 × the median volume is judged at 2 × 0.1 m, and the
        // sphere is then within 0.2 m over ρ ≤ √(2 · 0.5 · 0.2 − 0.04) = 0.4 m: miss 0.36
        assert_eq!(face_tolerance_scale(0.8, 0.1, false), 1.0);
        assert_eq!(face_tolerance_scale(0.05, 0.1, true), 1.0);
        let k = face_tolerance_scale(0.8, 0.1, true);
        assert!((k - 2.0).abs() < 1e-12);
        let scaled = face_stats(&g, n, cell, tol * k);
        assert!((scaled.miss_fraction - 0.36).abs() < 0.01, "{scaled:?}");
        // no node: all miss
        let none = face_stats(&[f64::NEG_INFINITY; 4], 2, cell, tol);
        assert_eq!((none.miss_fraction, none.open_top_fraction), (1.0, 0.0));
    }

    #[test]
    fn reserve_deadline_is_where_the_battered_target_gets_narrower_than_the_flat_width() {
        use crate::mesh::StoneMesh;
        // base 1.6 m, top 0.9 m, 3 m high: depth 1.6 - 0.7 z / 3
        let target = WallTarget::double_faced(5.0, 3.0, 1.6, 0.9, Isometry3::identity()).unwrap();
        for z in [0.0, 1.0, 2.0, 3.0] {
            let d = target_depth_at(&target, z).unwrap();
            assert!(
                (d - (1.6 - 0.7 * z / 3.0)).abs() < 0.02,
                "depth at {z}: {d}"
            );
        }
        let stone = |x: f64, y: f64, z: f64| {
            WallStone::new("box", &StoneMesh::cuboid(Vector3::new(x, y, z)), 2700.0).unwrap()
        };
        // middle extents 1.0 (any axis order), 1.2, 0.8 (narrower than the top), 1.7 (wider
        // than the base)
        let stones = [
            stone(1.2, 1.0, 0.5),
            stone(0.5, 1.2, 1.4),
            stone(1.0, 0.5, 0.8),
            stone(1.7, 1.8, 0.4),
        ];
        let dl = reserve_deadlines(&target, &stones);
        // 1.6 - 0.7 z / 3 < 1.0 from z = 2.571: the first 5 cm step is 2.60
        assert!((dl[0] - 2.60).abs() < 0.051, "{dl:?}");
        // < 1.2 from z = 1.714: 1.75
        assert!((dl[1] - 1.75).abs() < 0.051, "{dl:?}");
        assert!(dl[2].is_infinite(), "{dl:?}");
        assert!(dl[3].abs() < 1e-9, "{dl:?}");
        // the room left: all of it for a stone that fits under the top; the share of the
        // height left above the candidate below the deadline; none at or above it
        assert_eq!(reserve_room(f64::INFINITY, 2.9, 3.0), 1.0);
        assert!((reserve_room(1.75, 0.0, 3.0) - 1.75 / 3.0).abs() < 1e-12);
        assert!((reserve_room(1.75, 1.0, 3.0) - 0.75 / 2.0).abs() < 1e-12);
        assert_eq!(reserve_room(1.75, 1.75, 3.0), 0.0);
        assert_eq!(reserve_room(1.75, 2.5, 3.0), 0.0);
        assert_eq!(reserve_room(0.0, 0.0, 3.0), 0.0);
        // the discount grows as the build nears the deadline
        assert!(reserve_room(2.6, 1.5, 3.0) < reserve_room(2.6, 0.5, 3.0));
        // the total: times 1 - w (1 - r) for the reserve stone, unchanged for the other
        let terrain = ElevationMap::flat(-1.0, -2.0, 6.0, 2.0, 0.1, 0.0).unwrap();
        let ground = Ground {
            owner: vec![-1; terrain.nx * terrain.ny],
            map: terrain,
        };
        let base = vec![0.0; 0];
        let two = [stones[1].clone(), stones[2].clone()];
        let deadlines = reserve_deadlines(&target, &two);
        let total = |w: f64, stone: usize, z: f64| {
            let cfg = WallConfig {
                w_reserve: w,
                ..WallConfig::default()
            };
            let ctx = Ctx {
                target: &target,
                ground: &ground,
                stones: &two,
                cfg: &cfg,
                zmin_rim: 0.0,
                v_max: two[0].mass.volume,
                v_median: 0.0,
                course: None,
                course_size: &[0.0, 0.0],
                course_mass: (&[0.0, 0.0], 0.0, 3.0),
                reserve: (&deadlines, 3.0),
                base_move: &base,
            };
            let terms = WallCostTerms {
                gap_under_m3: 0.1,
                face_miss_fraction: 0.4,
                ..WallCostTerms::default()
            };
            let vol = two[stone].mass.volume;
            let q = UnitQuaternion::identity();
            ctx.totals(stone, terms, &Point3::origin(), &q, vol, z)
        };
        let (off, on) = (total(0.0, 0, 1.0), total(0.5, 0, 1.0));
        assert_eq!(off.reserve, 0.0);
        let r = (deadlines[0] - 1.0) / 2.0;
        assert!((on.reserve - 0.5 * (1.0 - r)).abs() < 1e-12, "{on:?}");
        assert!((on.total - off.total * (1.0 - 0.5 * (1.0 - r))).abs() < 1e-12);
        // higher up, nearer the deadline: cheaper still
        assert!(total(0.5, 0, 1.5).total < on.total);
        // the stone that fits flat under the top keeps its total
        assert_eq!(total(0.5, 1, 1.0).total, total(0.0, 1, 1.0).total);
        assert_eq!(total(0.5, 1, 1.0).reserve, 0.0);
    }

    #[test]
    fn course_mass_term_prefers_heavy_stones_low_and_light_ones_high() {
        // heaviest at the bottom and lightest at the top cost nothing; the reverse costs 1
        assert_eq!(course_mass_term(1.0, 0.0, 0.0, 3.0), 0.0);
        assert_eq!(course_mass_term(0.0, 3.0, 0.0, 3.0), 0.0);
        assert_eq!(course_mass_term(0.0, 0.0, 0.0, 3.0), 1.0);
        assert_eq!(course_mass_term(1.0, 3.0, 0.0, 3.0), 1.0);
        // mid height is neutral; heights outside the faces clamp
        for mu in [0.0, 0.3, 1.0] {
            assert!((course_mass_term(mu, 1.5, 0.0, 3.0) - 0.5).abs() < 1e-12);
        }
        assert_eq!(course_mass_term(1.0, -0.2, 0.0, 3.0), 0.0);
        assert_eq!(course_mass_term(0.0, 4.0, 0.0, 3.0), 0.0);
        // low down the heavier stone is cheaper
        assert!(course_mass_term(0.8, 0.3, 0.0, 3.0) < course_mass_term(0.2, 0.3, 0.0, 3.0));
    }

    #[test]
    fn mass_ranks_run_from_the_lightest_to_the_heaviest() {
        use crate::mesh::StoneMesh;
        let stones: Vec<WallStone> = [0.5, 0.3, 0.7]
            .iter()
            .enumerate()
            .map(|(k, &a)| {
                WallStone::new(
                    format!("s{k}"),
                    &StoneMesh::cuboid(Vector3::new(a, 0.4, 0.3)),
                    2700.0,
                )
                .unwrap()
            })
            .collect();
        assert_eq!(mass_ranks(&stones), vec![0.5, 0.0, 1.0]);
        assert_eq!(mass_ranks(&stones[..1]), vec![1.0]);
    }

    #[test]
    fn course_size_term_is_zero_for_the_largest_stones_and_grows_with_rank() {
        let target = WallTarget::double_faced(5.0, 3.0, 1.6, 0.9, Isometry3::identity()).unwrap();
        let stones: Vec<WallStone> = [0.3, 0.5, 0.4, 0.6, 0.35, 0.45]
            .iter()
            .enumerate()
            .map(|(i, &a)| {
                WallStone::new(
                    format!("c{i}"),
                    &crate::mesh::StoneMesh::cuboid(Vector3::new(a, a, a)),
                    2700.0,
                )
                .unwrap()
            })
            .collect();
        // at the bottom: φ = share of the lowest 0.4 m (median cube side) of a battered
        // section, between 0.4/3 and its trapezoid share
        let phi = course_share(&target, 0.0, 0.4);
        let (b, t) = (1.6, 0.9);
        let w = |z: f64| b - (b - t) * z / 3.0;
        let exact = (w(0.0) + w(0.4)) / 2.0 * 0.4 / ((b + t) / 2.0 * 3.0);
        assert!((phi - exact).abs() < 0.02, "{phi} vs {exact}");
        let terms = course_size_terms(&target, &stones, 0.0);
        // the largest stone (0.6) costs nothing, the smallest (0.3) the most
        assert_eq!(terms[3], 0.0);
        let max = terms.iter().copied().fold(0.0, f64::max);
        assert_eq!(terms[0], max);
        assert!(max > 0.5 && max <= 1.0, "{terms:?}");
        // monotone in size
        let mut by_size: Vec<usize> = (0..stones.len()).collect();
        by_size.sort_by(|&a, &b| stones[b].mass.volume.total_cmp(&stones[a].mass.volume));
        for w in by_size.windows(2) {
            assert!(terms[w[0]] <= terms[w[1]], "{terms:?}");
        }
        // near the top the course holds everything that is left: no term
        let top = course_size_terms(&target, &stones, 2.9);
        assert!(top.iter().all(|&x| x == 0.0), "{top:?}");
    }

    #[test]
    fn bound_share_caps_the_special_share_in_every_prefix_and_keeps_both_orders() {
        // items 0..8 are special (cheapest), 8..12 are not
        let order: Vec<usize> = (0..12).collect();
        let out = bound_share(&order, 0.25, |i| i < 8);
        assert_eq!(out.len(), 12);
        for n in 1..=out.len() {
            let k = out[..n].iter().filter(|&&i| i < 8).count();
            let others_left = out[n..].iter().any(|&i| i >= 8);
            if others_left {
                assert!(k as f64 <= (0.25 * n as f64).ceil(), "prefix {n}: {out:?}");
            }
        }
        let sp: Vec<usize> = out.iter().copied().filter(|&i| i < 8).collect();
        let ot: Vec<usize> = out.iter().copied().filter(|&i| i >= 8).collect();
        assert_eq!(sp, (0..8).collect::<Vec<_>>());
        assert_eq!(ot, (8..12).collect::<Vec<_>>());
        // share 1: unchanged
        assert_eq!(bound_share(&order, 1.0, |i| i < 8), order);
        // a cheaper face item always goes first
        let out = bound_share(&[5, 1, 6], 0.25, |i| i == 1);
        assert_eq!(out, vec![5, 1, 6]);
    }

    #[test]
    fn hull_2d_drops_inner_and_collinear_points() {
        let pts = [
            p(0.0, 0.0),
            p(1.0, 0.0),
            p(0.5, 0.0),
            p(1.0, 1.0),
            p(0.0, 1.0),
            p(0.4, 0.6),
        ];
        let mut h = hull_2d(&pts);
        h.sort_unstable();
        assert_eq!(h, vec![0, 1, 3, 4]);
        let line = [p(0.0, 0.0), p(0.5, 0.5), p(1.0, 1.0)];
        assert_eq!(hull_2d(&line).len(), 2);
    }

    #[test]
    fn tip_axis_is_none_inside_and_picks_the_nearest_edge_or_point() {
        let sq = [p(0.0, 0.0), p(1.0, 0.0), p(1.0, 1.0), p(0.0, 1.0)];
        assert!(tip_axis(&sq, [0.5, 0.5]).is_none());
        // beyond the edge x = 1: tips about that edge (axis along y)
        let (pivot, axis) = tip_axis(&sq, [1.3, 0.5]).unwrap();
        assert!((pivot.x - 1.0).abs() < 1e-12, "{pivot}");
        assert!(axis.x.abs() < 1e-12 && axis.y.abs() > 0.5, "{axis}");
        // beyond a corner: tips about the corner, axis normal to the offset
        let (pivot, axis) = tip_axis(&sq, [1.5, 1.5]).unwrap();
        assert!((pivot - p(1.0, 1.0)).norm() < 1e-12);
        assert!(axis.dot(&Vector3::new(1.0, 1.0, 0.0)).abs() < 1e-12);
        // a single support point
        let (pivot, axis) = tip_axis(&[p(0.0, 0.0)], [0.2, 0.0]).unwrap();
        assert_eq!(pivot, p(0.0, 0.0));
        assert!(axis.x.abs() < 1e-12 && axis.y.abs() > 0.1);
    }
}
