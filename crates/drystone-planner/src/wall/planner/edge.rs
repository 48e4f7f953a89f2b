//! Stones on edge and gap bedding (session 10, beyond the dissertation); the on-edge
//! drop pass (session 28).
//!
//! *On edge* (`WallConfig::edge_candidates`): near the top a battered wall is narrower
//! than many boulders are wide lying flat. A waller then sets a long stone on edge: its
//! long axis along the wall, its thinnest extent across it, standing on its side. The
//! orientations here put a stable hull facet near the stone's middle principal axis
//! down and a large face near its smallest principal axis outward, for the stones whose
//! flat width (middle extent) is at least `edge_width_ratio` of the target's width at
//! the call's lowest rim point plus the stone's thickness. They join the resting jobs,
//! so the resting and valley routes fit them like any other orientation.
//!
//! *Gap bedding* (`WallConfig::gap_candidates`): where the rim passes from one placed
//! stone to another (with at most `gap_max_width` of lower ground between them) within
//! `valley_reach` along the face of a selected rim point, at any height, each
//! resting orientation long enough to bear on both sides by `gap_bearing` is set with
//! its centre of mass over the middle of the gap, pushed to the goal face and dropped
//! onto the ground map, so its base spans the two neighbours.
//!
//! *On-edge drop* (`WallConfig::edge_drop`, session 28): the on-edge orientations above
//! are snapped to stable hull facets and fitted at the rim, where eq. 7.1 rejects a stone
//! standing on edge at the face (d ≈ half its thickness, h ≈ half its height). When the
//! drop fallback found nothing, this pass drops the stones wider than the target at each
//! drop point in exact principal-axis orientations (smallest axis across the wall) and
//! judges them as the drop fallback judges its candidates (no eq. 7.1).

use nalgebra::{Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};
use rayon::prelude::*;

use super::{CandidateRoute, Ctx, Fitted, RimPoint, admit_job, rest_rotation};
use crate::mesh::principal_frame;
use crate::wall::target::WallTarget;

/// A resting job: (stone, goal face, rotation).
pub(super) type Job = (usize, usize, UnitQuaternion<f64>);

/// Width of the target at height `z` across goal face `fi` at `u` along it: the
/// smallest distance from that face point inward to any other goal face covering it.
/// `None` when no other face covers the point.
pub(super) fn target_width(target: &WallTarget, fi: usize, u: f64, z: f64) -> Option<f64> {
    let p = target.faces.get(fi)?.point_at(u, z)?;
    target
        .faces
        .iter()
        .enumerate()
        .filter(|&(k, _)| k != fi)
        .filter_map(|(_, g)| g.signed_distance(&p).map(|d| -d))
        .filter(|w| *w > 0.0)
        .min_by(f64::total_cmp)
}

/// Extents of the stone's light hull along its principal axes (longest, middle,
/// smallest) and those axes (columns of the principal frame, in the centred frame).
fn principal_extents(ctx: &Ctx<'_>, si: usize) -> ([f64; 3], [Vector3<f64>; 3]) {
    let s = &ctx.stones[si];
    let r = principal_frame(&s.mass).rotation;
    let axes = [r * Vector3::x(), r * Vector3::y(), r * Vector3::z()];
    let mut ext = [0.0; 3];
    for (k, a) in axes.iter().enumerate() {
        let (lo, hi) = s
            .lite
            .vertices
            .iter()
            .map(|v| v.coords.dot(a))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| {
                (l.min(x), h.max(x))
            });
        ext[k] = if hi > lo { hi - lo } else { 0.0 };
    }
    (ext, axes)
}

/// Extent of the rotated vertices `rv` along `dir`.
fn extent_along(rv: &[Vector3<f64>], dir: &Vector3<f64>) -> f64 {
    let (lo, hi) = rv
        .iter()
        .map(|v| v.dot(dir))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| {
            (l.min(x), h.max(x))
        });
    if hi > lo { hi - lo } else { 0.0 }
}

/// The on-edge orientations (see the module doc) of every stone too wide to lie flat at
/// the top of the target (flat width ≥ `edge_width_ratio` × the width at the top of the
/// face), for every goal face ([`upper_only`] then keeps the fits high enough); orientations within
/// `rest_dedupe_angle` of an existing job of the same stone and face (or of each other)
/// are dropped. The top normal must pass eq. 7.2 as for the resting jobs.
pub(super) fn edge_jobs(ctx: &Ctx<'_>, existing: &[Job]) -> Vec<Job> {
    let cfg = ctx.cfg;
    let mut out: Vec<Job> = Vec::new();
    if !cfg.edge_candidates {
        return out;
    }
    for si in 0..ctx.stones.len() {
        let s = &ctx.stones[si];
        let (ext, axes) = principal_extents(ctx, si);
        for (fi, f) in ctx.target.faces.iter().enumerate() {
            let u_mid = 0.5 * (f.u_range.0 + f.u_range.1);
            let Some(w) = target_width(ctx.target, fi, u_mid, f.z_range.1) else {
                continue;
            };
            if ext[1] < cfg.edge_width_ratio * w {
                continue;
            }
            let across = Vector3::new(f.normal.x, f.normal.y, 0.0)
                .try_normalize(1e-9)
                .unwrap_or(f.normal);
            let mut seen: Vec<UnitQuaternion<f64>> = existing
                .iter()
                .filter(|j| j.0 == si && j.1 == fi)
                .map(|j| j.2)
                .collect();
            for sy in [1.0, -1.0] {
                for sz in [1.0, -1.0] {
                    let nb = axes[1] * sy;
                    let nf = axes[2] * sz;
                    let Some(q) = rest_rotation(s, &nb, &nf, &f.normal) else {
                        continue;
                    };
                    // on edge indeed: across the wall nearer the thickness than the width
                    let rv = ctx.rotated_hull(si, &q);
                    if extent_along(&rv, &across) > 0.5 * (ext[1] + ext[2]) {
                        continue;
                    }
                    if admit_job(s, &f.normal, q, &mut seen, cfg) {
                        out.push((si, fi, q));
                    }
                }
            }
        }
    }
    out
}

/// The fits of on-edge orientations that lie in the upper courses: where the stone,
/// lying flat on its lowest point, would be too wide for the target (flat width ≥
/// `edge_width_ratio` × the target width at its lowest point plus its thickness, at its
/// CoM's position along the face).
pub(super) fn upper_only(ctx: &Ctx<'_>, fits: Vec<Fitted>) -> Vec<Fitted> {
    let cfg = ctx.cfg;
    let ext: Vec<[f64; 3]> = (0..ctx.stones.len())
        .map(|si| principal_extents(ctx, si).0)
        .collect();
    fits.into_iter()
        .filter(|c| {
            let q = c.t_world_com.rotation;
            let p = Point3::from(c.t_world_com.translation.vector);
            let e = ext[c.stone];
            let z_lo = p.z
                + ctx
                    .rotated_hull(c.stone, &q)
                    .iter()
                    .map(|v| v.z)
                    .fold(f64::INFINITY, f64::min);
            let u = ctx.target.faces[c.face].u_of(&p);
            target_width(ctx.target, c.face, u, z_lo + e[2])
                .is_some_and(|w| e[1] >= cfg.edge_width_ratio * w)
        })
        .collect()
}

/// The on-edge drop orientations of stone `si` (session 28, `WallConfig::edge_drop`):
/// its smallest principal axis across the wall (along ± the horizontal normal of goal
/// face 0), and its longest principal axis either along the wall (± face 0's axis, the
/// middle axis then upright) or upright (± z, the middle axis then along the wall):
/// 8 rotations of the centred frame, exact (not snapped to a hull facet; the drop's
/// resting on the ground map finds the stable pose nearby). Empty when face 0 is
/// vertical-normal or missing.
pub(super) fn on_edge_rotations(ctx: &Ctx<'_>, si: usize) -> Vec<UnitQuaternion<f64>> {
    let Some(f) = ctx.target.faces.first() else {
        return Vec::new();
    };
    let Some(across) = Vector3::new(f.normal.x, f.normal.y, 0.0).try_normalize(1e-9) else {
        return Vec::new();
    };
    let up = Vector3::z();
    let along = up.cross(&across);
    let (_, axes) = principal_extents(ctx, si);
    // the stone's principal axes (columns: longest, middle, smallest; right-handed)
    let r = Matrix3::from_columns(&axes);
    let mut out = Vec::with_capacity(8);
    for long in [along, up] {
        for s0 in [1.0, -1.0] {
            for s2 in [1.0, -1.0] {
                let w0 = long * s0;
                let w2 = across * s2;
                // a1 = a2 × a0 in a right-handed frame
                let w1 = w2.cross(&w0);
                let w = Matrix3::from_columns(&[w0, w1, w2]);
                let rot = Rotation3::from_matrix_unchecked(w * r.transpose());
                out.push(UnitQuaternion::from_rotation_matrix(&rot));
            }
        }
    }
    out
}

/// Is stone `si` (middle principal extent `e[1]`, smallest `e[2]`) wider than the target
/// at a drop point of height `z`: its flat width at least the target's depth at the
/// height of its top lying flat there (`z + e[2]`)? `false` where the depth cannot be read.
/// With `WallConfig::edge_drop_top`: wider than the target's depth at the top of the
/// goal faces, whatever `z`.
pub(super) fn wider_than_target(ctx: &Ctx<'_>, e: &[f64; 3], z: f64) -> bool {
    let at = if ctx.cfg.edge_drop_top {
        let (z0, h) = super::face_span(ctx.target);
        z0 + h - 1e-6
    } else {
        z + e[2]
    };
    super::target_depth_at(ctx.target, at).is_some_and(|d| e[1] >= d)
}

/// The on-edge drop candidates (session 28, `WallConfig::edge_drop`): over each drop
/// point `pts`, every stone wider than the target there ([`wider_than_target`]) in each
/// of its [`on_edge_rotations`], dropped, kept inside the goal faces and rested on the
/// ground map as the drop fallback's candidates are (the hearting route), marked
/// `on_edge`.
pub(super) fn on_edge_drop_candidates(
    ctx: &Ctx<'_>,
    rim: &[RimPoint],
    sel: &[usize],
    pts: &[super::section::HeartPoint],
) -> (usize, Vec<Fitted>) {
    let ext: Vec<[f64; 3]> = (0..ctx.stones.len())
        .map(|si| principal_extents(ctx, si).0)
        .collect();
    let rots: Vec<Vec<UnitQuaternion<f64>>> = (0..ctx.stones.len())
        .map(|si| on_edge_rotations(ctx, si))
        .collect();
    let mut n_jobs = 0usize;
    let mut out = Vec::new();
    for hp in pts {
        let jobs: Vec<Job> = (0..ctx.stones.len())
            .filter(|&si| wider_than_target(ctx, &ext[si], hp.point.z))
            .flat_map(|si| rots[si].iter().map(move |q| (si, 0, *q)))
            .collect();
        n_jobs += jobs.len();
        let mut fits = super::hearting_candidates(ctx, rim, sel, &jobs, std::slice::from_ref(hp));
        for c in &mut fits {
            c.on_edge = true;
        }
        out.extend(fits);
    }
    (n_jobs, out)
}

/// A gap between two placed stones on the rim of one goal face.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Gap {
    pub face: usize,
    /// Middle of the gap along the face (m).
    pub u: f64,
    /// Width of the lower ground between the two stones along the face (m; 0 when the
    /// two stones meet).
    pub width: f64,
    /// The rim point the candidates are attributed to (the lower of the two bordering).
    pub rim: usize,
}

/// The gaps of the rim (`rim` is ordered by face, then u): consecutive rim points owned
/// by two different placed stones, or two placed stones with at most `max_width` of
/// rim points owned by the terrain between them; a gap is kept when it lies within
/// `reach` along its face of a selected rim point (`sel`), at any height (as the valley
/// slide reaches `valley_reach` from the selected rim points).
pub(super) fn gaps(
    rim: &[RimPoint],
    sel: &[usize],
    reach: f64,
    max_width: f64,
    spacing: f64,
) -> Vec<Gap> {
    let mut out = Vec::new();
    let mut last: Option<usize> = None; // last rim point owned by a stone, this face
    for j in 0..rim.len() {
        if j > 0 && rim[j].face != rim[j - 1].face {
            last = None;
        }
        let Some(b) = rim[j].owner else {
            continue;
        };
        if let Some(i) = last {
            let a = rim[i].owner;
            let width = (rim[j].u - rim[i].u - spacing).max(0.0);
            let lower = if rim[i].point.z <= rim[j].point.z {
                i
            } else {
                j
            };
            let u = 0.5 * (rim[i].u + rim[j].u);
            let near = sel
                .iter()
                .any(|&k| rim[k].face == rim[j].face && (rim[k].u - u).abs() <= reach + 1e-9);
            if a.is_some_and(|a| a != b) && width <= max_width + 1e-9 && near {
                out.push(Gap {
                    face: rim[j].face,
                    u,
                    width,
                    rim: lower,
                });
            }
        }
        last = Some(j);
    }
    out
}

/// The gap-bedding candidates: every job of the gap's face whose extent along the face
/// is at least the gap's width plus twice `gap_bearing`, set with its centre of mass
/// over the middle of the gap (at the face and `valley_inset` behind it), pushed to the
/// face, dropped onto the ground map, evaluated and rested if unsupported.
pub(super) fn gap_candidates(
    ctx: &Ctx<'_>,
    rim: &[RimPoint],
    gaps: &[Gap],
    jobs: &[Job],
) -> Vec<Fitted> {
    let cfg = ctx.cfg;
    let mut offsets = vec![cfg.face_offset];
    if cfg.valley_inset > 0.0 {
        offsets.push(cfg.face_offset - cfg.valley_inset);
    }
    jobs.par_iter()
        .flat_map_iter(|&(si, fi, q)| {
            let f = &ctx.target.faces[fi];
            let (rv, mid) = ctx.rotated_anchor(si, fi, &q);
            let len = extent_along(&rv, &f.axis_u);
            let mut out: Vec<Fitted> = Vec::new();
            for g in gaps.iter().filter(|g| g.face == fi) {
                if len < g.width + 2.0 * cfg.gap_bearing {
                    continue;
                }
                let r = &rim[g.rim];
                let Some(at) = f.point_at(g.u, r.point.z) else {
                    continue;
                };
                // CoM over the gap's middle, a stone's height above the rim
                let start = Point3::new(at.x, at.y, at.z + len);
                let mut kept: Vec<Point3<f64>> = Vec::new();
                for &off in &offsets {
                    let p = ctx.fit_with_offset(&rv, fi, start, off);
                    if kept.iter().any(|o| (o - p).norm() < 0.01) {
                        continue;
                    }
                    kept.push(p);
                    let c = ctx.fitted(CandidateRoute::Gap, si, fi, (g.rim, &r.point), mid, q, p);
                    out.push(ctx.rest_if_unsupported(c, &r.point));
                }
            }
            out
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rp(face: usize, u: f64, z: f64, owner: Option<usize>) -> RimPoint {
        RimPoint {
            face,
            u,
            point: Point3::new(u, 0.0, z),
            owner,
            keypoint: false,
        }
    }

    #[test]
    fn gaps_between_two_stones_only_within_the_width_and_the_selection() {
        // face 0: stone 0 | stone 1 (touching) | terrain 0.2 m | stone 2 | terrain 0.6 m | stone 3
        let mut rim = Vec::new();
        let owners = [
            Some(0),
            Some(0),
            Some(1),
            Some(1),
            None,
            None,
            Some(2),
            None,
            None,
            None,
            None,
            None,
            None,
            Some(3),
        ];
        for (k, o) in owners.iter().enumerate() {
            rim.push(rp(
                0,
                0.1 * k as f64,
                if o.is_some() { 0.5 } else { 0.1 },
                *o,
            ));
        }
        // face 1 starts with stone 1: no gap across faces
        rim.push(rp(1, 0.0, 0.5, Some(1)));
        let all: Vec<usize> = (0..rim.len()).collect();
        let g = gaps(&rim, &all, 0.5, 0.3, 0.1);
        assert_eq!(g.len(), 2, "{g:?}");
        assert!((g[0].u - 0.15).abs() < 1e-9 && g[0].width.abs() < 1e-9);
        assert!((g[1].u - 0.45).abs() < 1e-9 && (g[1].width - 0.2).abs() < 1e-9);
        // the wide one appears with a larger limit
        assert_eq!(gaps(&rim, &all, 0.5, 0.6, 0.1).len(), 3);
        // only a selected rim point far along the face: no gap; within reach: the near one
        assert!(gaps(&rim, &[12], 0.5, 0.3, 0.1).is_empty());
        let g = gaps(&rim, &[9], 0.5, 0.3, 0.1);
        assert_eq!(g.len(), 1, "{g:?}");
        // a selected point on the other face does not count
        assert!(gaps(&rim, &[14], 5.0, 0.3, 0.1).is_empty());
        // the lower border point carries the gap
        rim[2].point.z = 0.3;
        assert_eq!(gaps(&rim, &all, 0.5, 0.3, 0.1)[0].rim, 2);
    }

    #[test]
    fn target_width_of_the_double_faced_wall_narrows_with_height() {
        let t = WallTarget::double_faced(5.0, 3.0, 1.6, 0.9, nalgebra::Isometry3::identity())
            .expect("target");
        let f = &t.faces[0];
        let u = 0.5 * (f.u_range.0 + f.u_range.1);
        let w0 = target_width(&t, 0, u, 0.05).expect("width low");
        let w1 = target_width(&t, 0, u, 2.9).expect("width high");
        assert!(w0 > 1.5 && w0 < 1.65, "{w0}");
        assert!(w1 > 0.88 && w1 < 1.0, "{w1}");
    }
}
