//! Valley candidates (beyond the dissertation): a dry-stone waller sets a stone in the
//! hollow between the stones below it ("one over two") rather than on top of one. For
//! each resting orientation of a stone, the stone is slid along the rim of a goal face
//! (and, optionally, a little into the wall, across the rim): at every step it is pushed
//! to the goal face and dropped onto the ground map, and the positions where its centre
//! of mass comes to lie lowest along the slide (local minima) become candidates. A stone
//! dropped into a hollow touches the ground map on both sides, so its support polygon
//! spans the centre of mass far more often than a drop at a rim point onto a rounded
//! top, where it touches at one point.

use nalgebra::{Point3, UnitQuaternion, Vector3};
use rayon::prelude::*;

use super::{CandidateRoute, Ctx, Fitted, RimPoint};
use crate::wall::WallConfig;

/// One slide sample: position along the face (m), the selected rim point nearest to
/// it, and the index of the sample on the face's `valley_step` grid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Sample {
    pub u: f64,
    pub rim: usize,
    pub grid: i64,
}

/// The slide positions of face `fi`: the `valley_step` grid points within
/// `valley_reach` of any selected rim point of that face and inside the face's u range,
/// ascending, each with the nearest selected rim point.
pub(super) fn slide_samples(
    rim: &[RimPoint],
    sel: &[usize],
    fi: usize,
    u_range: (f64, f64),
    cfg: &WallConfig,
) -> Vec<Sample> {
    let on_face: Vec<usize> = sel.iter().copied().filter(|&i| rim[i].face == fi).collect();
    if on_face.is_empty() {
        return Vec::new();
    }
    let step = cfg.valley_step;
    let g_lo = (u_range.0 / step).ceil() as i64;
    let g_hi = (u_range.1 / step).floor() as i64;
    let mut grid: Vec<i64> = Vec::new();
    for &i in &on_face {
        let u = rim[i].u;
        let a = (((u - cfg.valley_reach) / step).ceil() as i64).max(g_lo);
        let b = (((u + cfg.valley_reach) / step).floor() as i64).min(g_hi);
        grid.extend(a..=b);
    }
    grid.sort_unstable();
    grid.dedup();
    grid.into_iter()
        .map(|g| {
            let u = g as f64 * step;
            let rim_i = on_face
                .iter()
                .copied()
                .min_by(|&a, &b| {
                    (rim[a].u - u)
                        .abs()
                        .total_cmp(&(rim[b].u - u).abs())
                        .then(a.cmp(&b))
                })
                .unwrap_or(on_face[0]);
            Sample {
                u,
                rim: rim_i,
                grid: g,
            }
        })
        .collect()
}

/// Indices of the local minima of `z` over the samples (neighbours = grid points up to
/// 2 steps away that are present): lower than or equal to every present neighbour,
/// strictly lower than those on the left (the first of a plateau wins), and with a
/// present neighbour on each side unless that side is the face end (`g_lo`, `g_hi`)
/// — the end of a slide range inside the face is not a valley. Lowest first.
pub(super) fn local_minima(samples: &[Sample], z: &[f64], g_lo: i64, g_hi: i64) -> Vec<usize> {
    let mut out: Vec<usize> = Vec::new();
    for k in 0..samples.len() {
        let g = samples[k].grid;
        let (mut left, mut right) = (g <= g_lo, g >= g_hi);
        let mut ok = true;
        for j in k.saturating_sub(2)..(k + 3).min(samples.len()) {
            let d = samples[j].grid - g;
            if j == k || d.abs() > 2 {
                continue;
            }
            if d < 0 {
                left = true;
                ok &= z[k] < z[j] - 1e-9;
            } else {
                right = true;
                ok &= z[k] <= z[j] + 1e-9;
            }
        }
        if ok && left && right {
            out.push(k);
        }
    }
    out.sort_by(|&a, &b| z[a].total_cmp(&z[b]).then(a.cmp(&b)));
    out
}

/// A cheap version of the geometric fit for the slide: the rotated light-hull vertices
/// split into the ones that can touch the goal face (within 0.15 m of the outermost)
/// and the ones that can touch the ground (the lower 60 % of the stone's height), and
/// the stone's extent along the face axis.
struct Slider<'a> {
    ctx: &'a Ctx<'a>,
    face: usize,
    outer: Vec<Vector3<f64>>,
    lower: Vec<Vector3<f64>>,
    du: (f64, f64),
    offset: f64,
}

impl<'a> Slider<'a> {
    fn new(ctx: &'a Ctx<'a>, face: usize, rv: &[Vector3<f64>], offset: f64) -> Self {
        let f = &ctx.target.faces[face];
        let dn = rv
            .iter()
            .map(|v| v.dot(&f.normal))
            .fold(f64::NEG_INFINITY, f64::max);
        let (zlo, zhi) = rv
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v.z), b.max(v.z))
            });
        let zcut = zlo + 0.6 * (zhi - zlo);
        let du = rv
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                let u = v.dot(&f.axis_u);
                (a.min(u), b.max(u))
            });
        Self {
            ctx,
            face,
            outer: rv
                .iter()
                .copied()
                .filter(|v| v.dot(&f.normal) >= dn - 0.15)
                .collect(),
            lower: rv.iter().copied().filter(|v| v.z <= zcut).collect(),
            du,
            offset,
        }
    }

    /// Centre of mass after pushing to the face, clamping to the ends and dropping.
    fn fit(&self, mut p: Point3<f64>) -> Point3<f64> {
        let f = &self.ctx.target.faces[self.face];
        let m = &self.ctx.ground.map;
        for _ in 0..2 {
            let smax = self
                .outer
                .iter()
                .filter_map(|v| f.signed_distance(&(p + v)))
                .fold(f64::NEG_INFINITY, f64::max);
            if smax.is_finite() {
                p -= f.normal * (smax - self.offset);
            }
            let u = f.u_of(&p);
            if u + self.du.0 < f.u_range.0 {
                p += f.axis_u * (f.u_range.0 - u - self.du.0);
            } else if u + self.du.1 > f.u_range.1 {
                p -= f.axis_u * (u + self.du.1 - f.u_range.1);
            }
            p.z -= m.min_clearance(&p, &self.lower);
        }
        p
    }
}

/// The valley candidates of every (stone, face, rotation) job: the slide (every
/// `valley_step`) finds the local minima of the resting CoM height, each is refined by
/// two halvings of the step, fitted exactly, and at most `cfg.valley_minima` per job
/// and inset are evaluated (and rested if unsupported) like any other fit.
pub(super) fn valley_candidates(
    ctx: &Ctx<'_>,
    rim: &[RimPoint],
    sel: &[usize],
    jobs: &[(usize, usize, UnitQuaternion<f64>)],
) -> Vec<Fitted> {
    let cfg = ctx.cfg;
    let faces = &ctx.target.faces;
    let samples: Vec<Vec<Sample>> = faces
        .iter()
        .enumerate()
        .map(|(fi, f)| slide_samples(rim, sel, fi, f.u_range, cfg))
        .collect();
    let mut insets = vec![0.0];
    if cfg.valley_inset > 0.0 {
        insets.extend((1..=cfg.valley_inset_steps).map(|k| k as f64 * cfg.valley_inset));
    }
    jobs.par_iter()
        .flat_map_iter(|&(si, fi, q)| {
            let f = &faces[fi];
            let smp = &samples[fi];
            let (rv, mid) = ctx.rotated_anchor(si, fi, &q);
            let step = cfg.valley_step;
            let (g_lo, g_hi) = (
                (f.u_range.0 / step).ceil() as i64,
                (f.u_range.1 / step).floor() as i64,
            );
            let start = |u: f64, ri: usize| {
                let r = &rim[ri];
                f.point_at(u, r.point.z).unwrap_or(r.point) - q * mid.coords
            };
            let mut out: Vec<Fitted> = Vec::new();
            for &inset in &insets {
                let offset = cfg.face_offset - inset;
                let slider = Slider::new(ctx, fi, &rv, offset);
                let z: Vec<f64> = smp
                    .iter()
                    .map(|sm| slider.fit(start(sm.u, sm.rim)).z)
                    .collect();
                let mut kept: Vec<Point3<f64>> = Vec::new();
                for k in local_minima(smp, &z, g_lo, g_hi) {
                    if kept.len() >= cfg.valley_minima {
                        break;
                    }
                    // refine: two halvings of the step around the minimum
                    let ri = smp[k].rim;
                    let (mut u, mut zu) = (smp[k].u, z[k]);
                    for h in [0.5 * step, 0.25 * step] {
                        for cand in [u - h, u + h] {
                            let zc = slider.fit(start(cand, ri)).z;
                            if zc < zu - 1e-9 {
                                (u, zu) = (cand, zc);
                            }
                        }
                    }
                    let p = ctx.fit_with_offset(&rv, fi, start(u, ri), offset);
                    // fits clamped at a wall end coincide: keep one
                    if kept.iter().any(|o| (o - p).norm() < 0.01) {
                        continue;
                    }
                    kept.push(p);
                    let r = &rim[ri];
                    let c = ctx.fitted(CandidateRoute::Valley, si, fi, (ri, &r.point), mid, q, p);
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

    fn samples(grid: &[i64]) -> Vec<Sample> {
        grid.iter()
            .map(|&g| Sample {
                u: g as f64 * 0.05,
                rim: 0,
                grid: g,
            })
            .collect()
    }

    #[test]
    fn local_minima_finds_hollows_lowest_first() {
        let s = samples(&[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10]);
        // two hollows (at 2 and 6) and a descending end at the face end (10)
        let z = [1.0, 0.8, 0.5, 0.9, 1.0, 0.7, 0.4, 0.6, 0.8, 0.7, 0.3];
        assert_eq!(local_minima(&s, &z, 0, 10), vec![10, 6, 2]);
        // the same end inside the face (face end further on) is not a valley
        assert_eq!(local_minima(&s, &z, 0, 20), vec![6, 2]);
        // a lower point two steps away hides a shallow dip
        let z = [1.0, 0.8, 0.5, 0.9, 1.0, 0.7, 0.4, 0.6, 0.3, 0.7, 0.9];
        assert_eq!(local_minima(&s, &z, 0, 10), vec![8, 2]);
    }

    #[test]
    fn local_minima_plateau_and_gaps() {
        // a plateau gives its first point only
        let s = samples(&[0, 1, 2, 3, 4]);
        assert_eq!(local_minima(&s, &[1.0, 0.5, 0.5, 0.5, 1.0], 0, 4), vec![1]);
        // two separate runs: the minimum at the inner end of a run is not a valley
        let s = samples(&[0, 1, 2, 10, 11, 12]);
        let z = [1.0, 0.5, 0.2, 0.9, 0.4, 0.8];
        assert_eq!(local_minima(&s, &z, -5, 20), vec![4]);
    }
}
