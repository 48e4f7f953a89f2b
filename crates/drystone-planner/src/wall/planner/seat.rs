//! Seat candidates (session 6, beyond the dissertation): analytic seats on the top facets
//! of the placed stones, after the tower's `seat_on_face`. A near-horizontal, exposed
//! facet of a placed stone's physics shape (or the midpoint of two such facets of
//! different stones, "one over two") is a seat plane; every inventory stone is set on it
//! with each of its largest stable hull facets turned onto the plane (bottom normal =
//! −seat normal) at `seat_yaws` yaw angles, lowered along the seat normal until it
//! touches, dropped onto the ground map (which lifts it out of any neighbour), kept
//! inside the goal faces, and evaluated like every other fit; physics judges it.

use nalgebra::{Point3, Unit, UnitQuaternion, Vector3};
use rayon::prelude::*;

use super::{CandidateRoute, Ctx, Fitted, RimPoint, anchor_vertex};
use crate::wall::AsBuilt;
use crate::wall::contacts::PolyBody;

/// A seat: point on the facet (area centroid), unit normal, and the placed stones whose
/// facets it uses.
#[derive(Clone, Copy, Debug)]
struct Seat {
    at: Point3<f64>,
    n: Vector3<f64>,
}

/// The seats of the as-built wall: exposed top facets (normal within `seat_tilt` of
/// vertical, area ≥ `seat_min_area`) whose centroid is not more than the rim height band
/// above the lowest selected rim point, and the midpoints of pairs of them on different
/// stones less than `seat_pair_distance` apart; lowest first, at most `seat_max`.
fn seats(ctx: &Ctx<'_>, as_built: &AsBuilt) -> Vec<Seat> {
    let cfg = ctx.cfg;
    let m = &ctx.ground.map;
    let zmax = ctx.zmin_rim + cfg.rim_height_band;
    let mut single: Vec<(usize, Seat)> = Vec::new();
    for (k, p) in as_built.placed.iter().enumerate() {
        let Some(body) = PolyBody::new(&p.stone.phys, &p.stone.com_pose(&p.t_world_stone)) else {
            continue;
        };
        for (c, n, _) in body.up_faces(cfg.seat_tilt.cos(), cfg.seat_min_area) {
            // exposed: nothing of the ground map (other stones) above the facet
            if c.z > zmax || m.height_at(c.x, c.y) > c.z + 0.02 {
                continue;
            }
            // inside the target's plan
            let (d, covered) = ctx.target.outside_distance(&c);
            if !covered || d > 0.0 {
                continue;
            }
            single.push((k, Seat { at: c, n }));
        }
    }
    let mut out: Vec<Seat> = single.iter().map(|s| s.1).collect();
    for (i, (ka, a)) in single.iter().enumerate() {
        for (kb, b) in single.iter().skip(i + 1) {
            if ka == kb || (a.at - b.at).norm() > cfg.seat_pair_distance {
                continue;
            }
            let Some(n) = (a.n + b.n).try_normalize(1e-9) else {
                continue;
            };
            out.push(Seat {
                at: nalgebra::center(&a.at, &b.at),
                n,
            });
        }
    }
    out.sort_by(|a, b| a.at.z.total_cmp(&b.at.z));
    out.truncate(cfg.seat_max);
    out
}

/// The nearest goal face to `p` and the selected rim point of that face nearest along it.
fn face_and_rim(
    ctx: &Ctx<'_>,
    rim: &[RimPoint],
    sel: &[usize],
    p: &Point3<f64>,
) -> Option<(usize, usize)> {
    let faces = &ctx.target.faces;
    let fi = (0..faces.len()).min_by(|&a, &b| {
        let da = faces[a].signed_distance(p).map_or(f64::INFINITY, f64::abs);
        let db = faces[b].signed_distance(p).map_or(f64::INFINITY, f64::abs);
        da.total_cmp(&db).then(a.cmp(&b))
    })?;
    let u = faces[fi].u_of(p);
    let ri = sel
        .iter()
        .copied()
        .filter(|&i| rim[i].face == fi)
        .min_by(|&a, &b| {
            (rim[a].u - u)
                .abs()
                .total_cmp(&(rim[b].u - u).abs())
                .then(a.cmp(&b))
        })?;
    Some((fi, ri))
}

/// Seat candidates for every stone (see the module docs).
pub(super) fn seat_candidates(
    ctx: &Ctx<'_>,
    as_built: &AsBuilt,
    rim: &[RimPoint],
    sel: &[usize],
) -> Vec<Fitted> {
    let cfg = ctx.cfg;
    if as_built.placed.is_empty() || cfg.seat_yaws == 0 {
        return Vec::new();
    }
    let seats = seats(ctx, as_built);
    let jobs: Vec<(usize, Seat)> = (0..ctx.stones.len())
        .flat_map(|si| seats.iter().map(move |s| (si, *s)))
        .collect();
    let m = &ctx.ground.map;
    jobs.par_iter()
        .flat_map_iter(|&(si, seat)| {
            let s = &ctx.stones[si];
            let mut out = Vec::new();
            let Some((fi, ri)) = face_and_rim(ctx, rim, sel, &seat.at) else {
                return out;
            };
            let f = &ctx.target.faces[fi];
            let axis = Unit::new_normalize(seat.n);
            for nb in s.rest_normals.iter().take(cfg.max_rest_faces) {
                let Some(q0) = UnitQuaternion::rotation_between(nb, &-seat.n) else {
                    continue;
                };
                for k in 0..cfg.seat_yaws {
                    let yaw = std::f64::consts::TAU * k as f64 / cfg.seat_yaws as f64;
                    let q = UnitQuaternion::from_axis_angle(&axis, yaw) * q0;
                    let rv = ctx.rotated_hull(si, &q);
                    // lowest point along the seat normal onto the seat point
                    let h = rv
                        .iter()
                        .map(|v| -v.dot(&seat.n))
                        .fold(f64::NEG_INFINITY, f64::max);
                    let mut p = seat.at + seat.n * h;
                    for _ in 0..2 {
                        // inside the goal faces
                        let out_d = rv
                            .iter()
                            .filter_map(|v| f.signed_distance(&(p + v)))
                            .fold(f64::NEG_INFINITY, f64::max);
                        if out_d.is_finite() && out_d > cfg.face_offset {
                            p -= f.normal * (out_d - cfg.face_offset);
                        }
                        // onto (out of) the ground map
                        let dz = rv
                            .iter()
                            .map(|v| {
                                let w = p + v;
                                w.z - m.height_at(w.x, w.y)
                            })
                            .fold(f64::INFINITY, f64::min);
                        p.z -= dz;
                    }
                    let mid = s.lite.vertices[anchor_vertex(&rv, &f.normal)];
                    let c = ctx.fitted(
                        CandidateRoute::Seat,
                        si,
                        fi,
                        (ri, &rim[ri].point),
                        mid,
                        q,
                        p,
                    );
                    out.push(c);
                }
            }
            out
        })
        .collect()
}
