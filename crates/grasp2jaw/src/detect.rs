//! Grasp detection (§4.4.2, §5.2.2): local frames from eq. (4.4), discrete
//! rotations, the gripper pushed along its approach direction until the palm
//! or a jaw meets the cloud, and the closing of the jaws onto the target.

use crate::force_closure::Contact;
use crate::grid::PointGrid;
use crate::gripper::{Gripper, Jaw, Prism};
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Settings of the sweep and the closing (a subset of
/// [`crate::PlannerParams`], copied out for the hot loop).
#[derive(Debug, Clone, Copy)]
pub(crate) struct SweepSettings {
    pub margin: f64,
    pub clearance: f64,
    pub min_depth: f64,
    pub patch_tolerance: f64,
    pub edge_tolerance: f64,
    /// Coupled closing (one actuator): the object is shifted along `y`
    /// until both jaws touch at the same angle ([`close_coupled`]).
    pub coupled: bool,
}

/// A grasp hypothesis at the site where it was detected.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hypothesis {
    /// Pose of the TCP in the map frame, jaws open at `opening_angle`.
    pub t_map_tcp: Isometry3<f64>,
    /// Opening angle of the jaws while approaching.
    pub opening_angle: f64,
    /// Distance travelled along the approach direction from the start pose
    /// (tips `margin` outside the sample point) to the final pose.
    pub travel: f64,
    /// Contacts of the left and right jaw after closing (map frame).
    pub contacts: [Contact; 2],
    /// Jaw angles at contact (left, right).
    pub contact_angles: [f64; 2],
    /// Index of the surface sample that generated it.
    pub sample: usize,
    /// Displacement of the object along the TCP `y` axis (towards the left
    /// jaw if positive) while the coupled jaws close, m: the jaw that
    /// touches first pushes the object until the other one touches. 0 for
    /// the static-object closing model (`PlannerParams::coupled_closing`
    /// off). The contacts are the points of the object (in its unshifted
    /// pose) that the jaws touch after this push.
    pub closing_shift: f64,
    /// Closing asymmetry, rad: the angle the second jaw still has to close
    /// when the first one touches the object in its unshifted pose, i.e.
    /// `|φ_L − φ_R|` of the two jaws' first-touch angles on the target
    /// points (a jaw that meets no target point counts as touching at the
    /// gripper's minimum opening angle). 0 for an object centred between
    /// the jaws. Diagnostic, not used in the ranking.
    #[serde(default)]
    pub closing_angle_gap: f64,
}

/// Reusable buffers of [`try_orientation`] (one per worker thread).
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    /// Gathered points in the start-pose TCP frame, with their ids.
    points: Vec<(Point3<f64>, u32)>,
    /// Points a closing jaw can reach.
    reach: Vec<Reach>,
    /// Coupled closing: target and environment points per jaw.
    coupled: [Vec<Lean>; 4],
}

/// The points (with ids, in the grid's cell order) that can lie in the
/// gather box of any orientation of a group sharing the hand's `z` axis:
/// see [`gather_slab`]. Points and cell centres are stored as offsets from
/// the sample point `p` (`w - p`, computed once per group instead of once
/// per orientation; the same values).
#[derive(Debug, Default)]
pub(crate) struct Slab {
    points: Vec<(Vector3<f64>, u32)>,
    /// Grid cells of `points` in order: centre offset from `p`,
    /// bounding-sphere radius and the range of their points in `points`.
    cells: Vec<(Vector3<f64>, f64, u32, u32)>,
}

/// Slack of the shared slab test, m: far above the rounding difference
/// between the `z` coordinates that two rotations of one group compute, so
/// the slab never drops a point one of them would keep.
const SLAB_SLACK: f64 = 1e-6;

/// Whether two hand rotations have the same `z` axis (up to rounding), i.e.
/// differ by a rotation about the hand's `z`: they can share one
/// [`gather_slab`] list.
pub(crate) fn same_z_axis(a: &Rotation3<f64>, b: &Rotation3<f64>) -> bool {
    let (za, zb) = (a.matrix().column(2), b.matrix().column(2));
    (za - zb).amax() <= 1e-12
}

/// Gathers, once for a group of orientations `rots` at sample `p` whose
/// hand `z` axes agree (see [`same_z_axis`]), every point of `grid` inside
/// the union of their gather boxes' world AABBs whose hand `z` coordinate
/// lies in the gather box's `z` range (with [`SLAB_SLACK`]). The gripper
/// bodies are prisms along the hand's `z` and the group differs only by
/// rotations about that axis, so the `z` range is the same for all of them;
/// [`try_orientation`] then applies its exact box test to this list, in the
/// grid's cell order, and sees the same points in the same order as a
/// gather of its own box.
pub(crate) fn gather_slab(
    grid: &PointGrid,
    p: &Point3<f64>,
    rots: &[Rotation3<f64>],
    model: &SweepModel,
    slab: &mut Slab,
) {
    slab.points.clear();
    slab.cells.clear();
    let Some(first) = rots.first() else {
        return;
    };
    let (lo, hi) = (&model.lo, &model.hi);
    let mut wlo = Point3::from(Vector3::repeat(f64::INFINITY));
    let mut whi = Point3::from(Vector3::repeat(f64::NEG_INFINITY));
    for rot in rots {
        let (a, b) = world_aabb(rot.matrix(), p, lo, hi);
        for k in 0..3 {
            wlo[k] = wlo[k].min(a[k]);
            whi[k] = whi[k].max(b[k]);
        }
    }
    let z: Vector3<f64> = first.matrix().column(2).into_owned();
    let (z0, z1) = (lo.z - SLAB_SLACK, hi.z + SLAB_SLACK);
    let out = &mut slab.points;
    let cells = &mut slab.cells;
    grid.for_each_cell_in_box_slab(&wlo, &whi, &z, p, z0, z1, |c, hd, pts, ids| {
        let dc = c - p;
        let cz = z.dot(&dc);
        if cz < z0 - hd || cz > z1 + hd {
            return true;
        }
        let start = out.len() as u32;
        for (w, &id) in pts.iter().zip(ids) {
            let d = w - p;
            let qz = z.dot(&d);
            if qz >= z0 && qz <= z1 {
                out.push((d, id));
            }
        }
        let end = out.len() as u32;
        if end > start {
            cells.push((dc, hd, start, end));
        }
        true
    });
}

/// Why a (sample, orientation) pair produced no hypothesis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Reject {
    /// The environment blocks the gripper before it encloses the target, or a
    /// jaw would first touch a non-target point.
    Environment,
    /// The jaws cannot enclose target points (too shallow / empty closing region).
    NoEnclosure,
}

/// Local frame of eq. (4.4) at `p` from the normals of the points in `ball`:
/// columns x (out of the surface), y, z (minimal curvature axis).
pub(crate) fn local_frame(normal_at_p: &Vector3<f64>, ball: &[Vector3<f64>]) -> Rotation3<f64> {
    let mut m = Matrix3::zeros();
    for n in ball {
        m += n * n.transpose();
    }
    let eig = m.symmetric_eigen();
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let mut x: Vector3<f64> = eig.eigenvectors.column(idx[0]).into();
    if x.dot(normal_at_p) < 0.0 {
        x = -x;
    }
    let z0: Vector3<f64> = eig.eigenvectors.column(idx[2]).into();
    let y = match z0.cross(&x).try_normalize(1e-9) {
        Some(y) => y,
        None => {
            let a = if x.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            x.cross(&a).normalize()
        }
    };
    let z = x.cross(&y);
    Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]))
}

/// World-frame AABB of a hand-frame box `[lo, hi]` placed at (`r`, `o`).
fn world_aabb(
    r: &Matrix3<f64>,
    o: &Point3<f64>,
    lo: &Vector3<f64>,
    hi: &Vector3<f64>,
) -> (Point3<f64>, Point3<f64>) {
    let c = (lo + hi) * 0.5;
    let h = (hi - lo) * 0.5;
    let wc = o + r * c;
    let wh = r.abs() * h;
    (wc - wh, wc + wh)
}

/// Local-frame bounds (relative to the TCP at travel 0) of the gripper swept
/// by `travel` along the approach direction.
fn swept_bounds(bodies: &[Prism; 3], travel: f64) -> (Vector3<f64>, Vector3<f64>) {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for b in bodies {
        let (l, h) = b.aabb();
        for k in 0..3 {
            lo[k] = lo[k].min(l[k]);
            hi[k] = hi[k].max(h[k]);
        }
    }
    lo.x -= travel;
    (lo, hi)
}

/// A jaw's contact patch after closing.
struct JawContact {
    /// Patch centroid, TCP frame of the final pose.
    point: Point3<f64>,
    /// Jaw angle at contact.
    phi: f64,
    /// All patch points belong to the target.
    clean: bool,
    /// The patch touches a boundary edge of the jaw plate (tip, sides or
    /// hinge end): an edge contact.
    at_tip: bool,
    /// Sum of the target's outward normals over the patch (map frame).
    normal_sum: Vector3<f64>,
}

/// A point that a closing jaw can reach: `(a, b)` in the jaw's closing
/// plane (see [`close_jaw`]), the point (start-pose TCP frame) and its id.
type Reach = (f64, f64, Point3<f64>, u32);

/// Coupled closing: `(a, b)` as in [`Reach`] and the point's index in the
/// gathered list (half the size of a [`Reach`]).
type Lean = (f64, f64, u32);

/// Closing of one jaw about its pivot from `theta` towards the closed angle:
/// the first hit point patch, in TCP coordinates of the final pose. `cand` is
/// scratch space (the points the jaw can reach at all, collected in one pass
/// so the patch pass does not rescan `pts`).
#[allow(clippy::too_many_arguments)]
fn close_jaw(
    g: &Gripper,
    jaw: Jaw,
    theta: f64,
    pts: &[(Point3<f64>, u32)],
    shift: f64,
    tol: f64,
    edge_tol: f64,
    normals: &[Vector3<f64>],
    cand: &mut Vec<Reach>,
) -> Option<JawContact> {
    let n_target = normals.len() as u32;
    let p = g.params();
    let pv = g.pivot(jaw);
    let s = jaw.sign();
    let hw = p.jaw_width / 2.0;
    // For points in front of the pivot (a = -dx > 0) the jaw angle that
    // reaches them is φ = atan(b / a) with b = ±dy: compare tan φ instead.
    let tan_hi = (theta + 1e-9).tan();
    let tan_lo = g.min_opening_angle().tan();
    let l2 = p.jaw_length * p.jaw_length;
    cand.clear();
    let mut best_tan = f64::NEG_INFINITY;
    for (q, id) in pts {
        if q.z.abs() > hw {
            continue;
        }
        let a = pv.x - (q.x - shift);
        let b = s * (q.y - pv.y);
        if !(a > 1e-12 && a * a + b * b <= l2) {
            continue;
        }
        let t = b / a;
        if t < tan_lo {
            continue;
        }
        if t <= tan_hi && t > best_tan {
            best_tan = t;
        }
        cand.push((a, b, *q, *id));
    }
    if !best_tan.is_finite() {
        return None;
    }
    let best = best_tan.atan();
    let (sb, cb) = best.sin_cos();
    let mut sum = Vector3::zeros();
    let mut n = 0usize;
    let mut clean = true;
    let mut at_tip = false;
    let mut normal_sum = Vector3::zeros();
    for &(a, b, q, id) in cand.iter() {
        // Distance behind the jaw face at its contact angle.
        let d = a * sb - b * cb;
        if d < -1e-12 || d > tol {
            continue;
        }
        let r = (a * a + b * b).sqrt();
        sum += Vector3::new(q.x - shift, q.y, q.z);
        n += 1;
        if id < n_target {
            normal_sum += normals[id as usize];
        } else {
            clean = false;
        }
        at_tip |= r > p.jaw_length - edge_tol || r < edge_tol || q.z.abs() > hw - edge_tol;
    }
    if n == 0 {
        return None;
    }
    Some(JawContact {
        point: Point3::from(sum / n as f64),
        phi: best,
        clean,
        at_tip,
        normal_sum,
    })
}

/// Largest `tan φ` at which the jaw with sign `s` meets a target point of
/// `cand` when the object is shifted by `delta` along `y` (the point's `b`
/// becomes `b + s δ`), and its rate `d tan φ / d δ = s / a`; points leaving
/// the jaw's reach or closer than `tan_lo` are skipped. `(-∞, 0)` if none.
fn shifted_max_tan(cand: &[Lean], s: f64, delta: f64, l2: f64, tan_lo: f64) -> (f64, f64) {
    let mut best = f64::NEG_INFINITY;
    let mut best_a = f64::INFINITY;
    let db = s * delta;
    for &(a, b, _) in cand {
        let b = b + db;
        let t = b / a;
        // The reach test only for points that would raise the maximum.
        if t > best && t >= tan_lo && a * a + b * b <= l2 {
            best = t;
            best_a = a;
        }
    }
    (best, s / best_a)
}

/// Coupled closing of both jaws from `theta` (one actuator, both jaws at
/// the same angle): the jaw that touches first pushes the object along the
/// TCP `y` axis until the other one touches. Finds the shift `δ` (`|δ| ≤`
/// half the tip distance at `theta`) at which both jaws meet
/// target points at the same angle, with the environment points held fixed
/// (a patch is unclean if the jaw meets one before its contact, or one lies
/// between the jaw and the object before the push, where the object would
/// be pushed into it),
/// and returns the two contact patches on the object in its *unshifted*
/// pose (TCP coordinates of the final pose) and `δ`. `None` if a jaw finds
/// no target point within that push or meets an environment point first
/// (patch not clean is reported through [`JawContact::clean`]).
#[allow(clippy::too_many_arguments)]
fn close_coupled(
    g: &Gripper,
    theta: f64,
    pts: &[(Point3<f64>, u32)],
    shift: f64,
    tol: f64,
    edge_tol: f64,
    normals: &[Vector3<f64>],
    lists: &mut [Vec<Lean>; 4],
) -> Option<(JawContact, JawContact, f64, f64)> {
    let n_target = normals.len() as u32;
    let p = g.params();
    let hw = p.jaw_width / 2.0;
    let tan_hi = (theta + 1e-9).tan();
    let tan_lo = g.min_opening_angle().tan();
    let l2 = p.jaw_length * p.jaw_length;
    let pvx = p.tcp_to_palm;
    let pvy = p.pivot_offset;
    for l in lists.iter_mut() {
        l.clear();
    }
    let [tl, tr, el, er] = lists;
    // Points inside each open jaw (polar tangent ≤ tan θ at δ = 0), within
    // the jaw's width and in front of its pivot; the reach radius is
    // re-checked per shift.
    for (i, (q, id)) in pts.iter().enumerate() {
        if q.z.abs() > hw {
            continue;
        }
        let a = pvx - (q.x - shift);
        if !(a > 1e-12 && a <= p.jaw_length) {
            continue;
        }
        let is_t = *id < n_target;
        let i = i as u32;
        for (s, t_list, e_list) in [(1.0, &mut *tl, &mut *el), (-1.0, &mut *tr, &mut *er)] {
            let b = s * q.y - pvy;
            if b / a > tan_hi {
                continue;
            }
            if is_t {
                t_list.push((a, b, i));
            } else if a * a + b * b <= l2 {
                e_list.push((a, b, i));
            }
        }
    }
    if tl.is_empty() || tr.is_empty() {
        return None;
    }
    // g(δ) = T_L(δ) − T_R(δ) increases with δ (moving the object towards
    // the left jaw raises the left contact angle and lowers the right one);
    // both are upper envelopes of lines in δ, so g is piecewise linear. The
    // root is found by Newton steps on the active lines, safeguarded by
    // bisection of the bracket (exact on the first linear piece that holds
    // the root; 0.1 mm bracket otherwise). Returns g and its slope.
    // Both envelopes before the push (reused by the patches below).
    let env0 = [
        shifted_max_tan(tl, 1.0, 0.0, l2, tan_lo),
        shifted_max_tan(tr, -1.0, 0.0, l2, tan_lo),
    ];
    let gap = |d: f64| -> (f64, f64) {
        let ((a, sa), (b, sb)) = if d == 0.0 {
            (env0[0], env0[1])
        } else {
            (
                shifted_max_tan(tl, 1.0, d, l2, tan_lo),
                shifted_max_tan(tr, -1.0, d, l2, tan_lo),
            )
        };
        match (a.is_finite(), b.is_finite()) {
            (true, true) => (a - b, sa - sb),
            (false, true) => (-1.0, 0.0),
            (true, false) => (1.0, 0.0),
            (false, false) => (f64::NAN, 0.0),
        }
    };
    let (g0, s0) = gap(0.0);
    if g0.is_nan() {
        return None;
    }
    // First-touch angles before the push (a jaw that meets no target point
    // closes to the minimum opening angle).
    let touch = |t: f64| {
        if t.is_finite() {
            t.atan()
        } else {
            g.min_opening_angle()
        }
    };
    let angle_gap = (touch(env0[0].0) - touch(env0[1].0)).abs();
    let delta = if g0 == 0.0 {
        0.0
    } else {
        // Where neither jaw reaches a target point (NaN: the object was
        // pushed past the other jaw's tip) counts as beyond the root.
        let past = -g0.signum();
        let gap_or_past = |d: f64| match gap(d) {
            (g, _) if g.is_nan() => (past, 0.0),
            v => v,
        };
        let reach = 0.5 * g.aperture(theta).abs();
        let (mut lo, mut hi) = if g0 > 0.0 {
            (-reach, 0.0)
        } else {
            (0.0, reach)
        };
        let (g_end, _) = gap_or_past(if g0 > 0.0 { lo } else { hi });
        if (g0 > 0.0) == (g_end > 0.0) {
            return None;
        }
        let (mut x, mut gx, mut sx) = (0.0, g0, s0);
        let mut root = None;
        for _ in 0..60 {
            if hi - lo <= 1e-4 {
                break;
            }
            let newton = x - gx / sx;
            let m = if sx > 0.0 && newton > lo && newton < hi {
                newton
            } else {
                0.5 * (lo + hi)
            };
            let (gm, sm) = gap_or_past(m);
            if gm.abs() <= 1e-12 {
                root = Some(m);
                break;
            }
            if gm > 0.0 {
                hi = m;
            } else {
                lo = m;
            }
            (x, gx, sx) = (m, gm, sm);
        }
        root.unwrap_or(0.5 * (lo + hi))
    };
    let patch = |s: f64, t_list: &[Lean], e_list: &[Lean], t0: f64| -> Option<JawContact> {
        let (best_tan, _) = shifted_max_tan(t_list, s, delta, l2, tan_lo);
        if !best_tan.is_finite() {
            return None;
        }
        let best = best_tan.atan();
        let (sb, cb) = best.sin_cos();
        // Angle at which this jaw meets the object before the push: env
        // points between it and the object there would be hit by the moving
        // object (receiving jaw) or by the jaw itself (pushing jaw).
        let phi_env = if t0.is_finite() {
            best.min(t0.atan())
        } else {
            best
        };
        let (se, ce) = phi_env.sin_cos();
        let db = s * delta;
        let mut sum = Vector3::zeros();
        let mut n = 0usize;
        let mut at_tip = false;
        let mut normal_sum = Vector3::zeros();
        for &(a, b, i) in t_list {
            let (q, id) = pts[i as usize];
            let b = b + db;
            let d = a * sb - b * cb;
            if d < -1e-9 || d > tol {
                continue;
            }
            let r2 = a * a + b * b;
            if r2 > l2 {
                continue;
            }
            let r = r2.sqrt();
            sum += Vector3::new(q.x - shift, q.y, q.z);
            n += 1;
            normal_sum += normals[id as usize];
            at_tip |= r > p.jaw_length - edge_tol || r < edge_tol || q.z.abs() > hw - edge_tol;
        }
        if n == 0 {
            return None;
        }
        // The environment does not move: any of its points the jaw meets
        // at or before its contact angle, or that lie between the jaw and
        // the object before the push, makes the patch unclean.
        let clean = !e_list.iter().any(|&(a, b, _)| a * se - b * ce <= tol);
        Some(JawContact {
            point: Point3::from(sum / n as f64),
            phi: best,
            clean,
            at_tip,
            normal_sum,
        })
    };
    let left = patch(1.0, tl, el, env0[0].0)?;
    let right = patch(-1.0, tr, er, env0[1].0)?;
    // Both jaws must really meet at (nearly) one angle; otherwise the search
    // ended at the edge of a jaw's reach, not at a contact pair.
    ((left.phi - right.phi).abs() <= 2e-3).then_some((left, right, delta, angle_gap))
}

/// Most opening angles one sweep handles.
const MAXO: usize = 8;

/// A jaw prism's edges sorted for the entry test along `+x`
/// ([`Prism::entry_along_x`] without the per-edge sign branches): lower
/// edges (outward normal `n_x < 0`) bound the entry from below, upper ones
/// (`n_x > 0`) the exit from above, edges parallel to `x` bound `y`.
/// Each edge is `(n_x, n_y, d)`: inside iff `n_x x + n_y y <= d`.
#[derive(Debug, Clone, Copy, Default)]
struct EdgeSet {
    half_height: f64,
    lower: [(f64, f64, f64); 4],
    n_lower: usize,
    upper: [(f64, f64, f64); 4],
    n_upper: usize,
    side: [(f64, f64, f64); 4],
    n_side: usize,
}

impl EdgeSet {
    fn new(b: &Prism) -> Self {
        let mut e = Self {
            half_height: b.half_height,
            ..Self::default()
        };
        for (n, d) in b.edges() {
            let v = (n.x, n.y, d);
            if n.x.abs() < 1e-15 {
                e.side[e.n_side] = v;
                e.n_side += 1;
            } else if n.x > 0.0 {
                e.upper[e.n_upper] = v;
                e.n_upper += 1;
            } else {
                e.lower[e.n_lower] = v;
                e.n_lower += 1;
            }
        }
        e
    }

    /// Same result as [`Prism::entry_along_x`] for `(x, y, z)`.
    #[cfg(test)]
    fn entry(&self, x: f64, y: f64, z: f64) -> Option<f64> {
        self.entry_below(x, y, z, f64::INFINITY)
    }

    /// [`Self::entry`] if it is below `limit`, else `None` (a stroke of
    /// `limit` or longer cannot shorten the sweep's current one).
    #[inline]
    fn entry_below(&self, x: f64, y: f64, z: f64, limit: f64) -> Option<f64> {
        if z.abs() > self.half_height {
            return None;
        }
        for &(nx, ny, d) in &self.side[..self.n_side] {
            if d - (nx * x + ny * y) < 0.0 {
                return None;
            }
        }
        let mut lo = 0.0_f64;
        for &(nx, ny, d) in &self.lower[..self.n_lower] {
            lo = lo.max((d - (nx * x + ny * y)) / nx);
        }
        if lo >= limit {
            return None;
        }
        for &(nx, ny, d) in &self.upper[..self.n_upper] {
            if (d - (nx * x + ny * y)) / nx < lo {
                return None;
            }
        }
        Some(lo)
    }
}

/// Everything about the gripper that the sweep needs and that does not
/// depend on the sample or the orientation, built once per plan: per
/// opening angle the start offset, stroke, bodies, jaw edge sets and bounds.
#[derive(Debug, Clone)]
pub(crate) struct SweepModel {
    set: SweepSettings,
    no: usize,
    openings: [f64; MAXO],
    /// Start-pose TCP offset along `x` from the sample (tips `margin` out).
    s0: [f64; MAXO],
    /// Longest useful stroke.
    tmax: [f64; MAXO],
    /// Jaw edge sets (left, right) per opening.
    jaws: [[EdgeSet; 2]; MAXO],
    /// Initial `(x0, x1, y0, y1)` bounds of each body's swept region
    /// (palm, left, right) in the start-pose TCP frame.
    sb: [[(f64, f64, f64, f64); 3]; MAXO],
    /// Lowest `x` of each body.
    body_x_min: [[f64; 3]; MAXO],
    /// Gather box (start-pose TCP frame relative to the sample point).
    lo: Vector3<f64>,
    hi: Vector3<f64>,
    palm_lo: Point3<f64>,
    palm_hi: Point3<f64>,
    hw_jaw: f64,
    need: f64,
}

impl SweepModel {
    /// Precomputes the sweep for `openings` (at most 8 are used).
    pub(crate) fn new(g: &Gripper, openings: &[f64], set: SweepSettings) -> Self {
        let gp = g.params();
        let no = openings.len().clamp(1, MAXO);
        let mut m = Self {
            set,
            no,
            openings: [0.0; MAXO],
            s0: [0.0; MAXO],
            tmax: [0.0; MAXO],
            jaws: [[EdgeSet::default(); 2]; MAXO],
            sb: [[(0.0, 0.0, 0.0, 0.0); 3]; MAXO],
            body_x_min: [[0.0; 3]; MAXO],
            lo: Vector3::repeat(f64::INFINITY),
            hi: Vector3::repeat(f64::NEG_INFINITY),
            palm_lo: Point3::origin(),
            palm_hi: Point3::origin(),
            hw_jaw: gp.jaw_width / 2.0,
            need: set.margin + set.min_depth + set.clearance,
        };
        // Gather once for the widest opening and the longest stroke.
        for (k, &th) in openings.iter().take(no).enumerate() {
            let s0 = set.margin - g.tip_x(th);
            let tmax = set.margin + gp.jaw_length * th.cos();
            let bodies = g.bodies(th);
            let (l, h) = swept_bounds(&bodies, tmax);
            for i in 0..3 {
                let off = if i == 0 { s0 } else { 0.0 };
                m.lo[i] = m.lo[i].min(l[i] + off);
                m.hi[i] = m.hi[i].max(h[i] + off);
            }
            m.openings[k] = th;
            m.s0[k] = s0;
            m.tmax[k] = tmax;
            for (j, b) in bodies.iter().enumerate() {
                let (l, h) = b.aabb();
                // Loose by the clearance so points hit just beyond `tmax` still
                // shorten the stroke (the sample point itself meets the palm there).
                m.sb[k][j] = (l.x - tmax - set.clearance - 1e-6, h.x, l.y, h.y);
                m.body_x_min[k][j] = l.x;
            }
            m.jaws[k] = [EdgeSet::new(&bodies[1]), EdgeSet::new(&bodies[2])];
        }
        // The palm is an axis-aligned box: its entry distance is closed-form.
        (m.palm_lo, m.palm_hi) = g.palm().aabb();
        m
    }
}

/// Per-orientation state of the stroke search in [`try_orientation`].
struct SweepState {
    /// Shortest stroke at which some point meets the gripper, per opening.
    entry: [f64; MAXO],
    /// Whether that point is a target point.
    entry_target: [bool; MAXO],
    alive: [bool; MAXO],
    sb: [[(f64, f64, f64, f64); 3]; MAXO],
    n_alive: usize,
    env_blocked: bool,
}

/// Slack of the cell tests in [`try_orientation`], m: far above the
/// rounding of the transformed cell centres.
const CELL_SLACK: f64 = 1e-6;

impl SweepState {
    /// Whether a point within `rad` of `cq` (start-pose TCP frame) can pass
    /// the per-point bound tests of some alive opening's palm or jaw.
    #[inline]
    fn cell_may_hit(&self, cq: &Vector3<f64>, rad: f64, model: &SweepModel) -> bool {
        let (palm_lo, palm_hi) = (&model.palm_lo, &model.palm_hi);
        let z = cq.z.abs() - rad;
        let palm_yz = z <= palm_hi.z && cq.y + rad >= palm_lo.y && cq.y - rad <= palm_hi.y;
        let jaw_z = z <= model.hw_jaw;
        for k in 0..model.no {
            if !self.alive[k] {
                continue;
            }
            let cx = cq.x - model.s0[k];
            if palm_yz {
                let (x0, x1, _, _) = self.sb[k][0];
                if cx + rad >= x0 && cx - rad <= x1.min(palm_hi.x) {
                    return true;
                }
            }
            if jaw_z {
                for j in 1..3 {
                    let (x0, x1, y0, y1) = self.sb[k][j];
                    if cx + rad >= x0 && cx - rad <= x1 && cq.y + rad >= y0 && cq.y - rad <= y1 {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// A point meets the gripper of opening `k` after a stroke `t`: keeps
    /// the shortest; returns true if that kills the opening (`t < need`).
    #[inline]
    fn hit(&mut self, k: usize, t: f64, is_target: bool, model: &SweepModel) -> bool {
        if t >= self.entry[k] {
            return false;
        }
        self.entry[k] = t;
        self.entry_target[k] = is_target;
        if t < model.need {
            self.alive[k] = false;
            self.n_alive -= 1;
            self.env_blocked |= !is_target;
            return true;
        }
        // Points needing a longer stroke than `t` cannot shorten it any
        // more (exact pruning, 1e-9 slack).
        for jj in 0..3 {
            self.sb[k][jj].0 = self.sb[k][jj].0.max(model.body_x_min[k][jj] - t - 1e-9);
        }
        false
    }
}

/// Tries one hand orientation `rot` at sample point `p` with every opening
/// angle of `model`; returns the deepest valid hypothesis.
#[allow(clippy::too_many_arguments)]
pub(crate) fn try_orientation(
    g: &Gripper,
    slab: &Slab,
    normals: &[Vector3<f64>],
    p: &Point3<f64>,
    rot: &Rotation3<f64>,
    model: &SweepModel,
    scratch: &mut Scratch,
    sample: usize,
) -> Result<Hypothesis, Reject> {
    let Scratch {
        points: buf,
        reach,
        coupled,
    } = scratch;
    let set = &model.set;
    let n_target = normals.len() as u32;
    let r = rot.matrix();
    let (lo, hi) = (&model.lo, &model.hi);
    buf.clear();
    let rt = r.transpose();

    // Gather and sweep in one pass over the points for all openings; an
    // opening dies as soon as some point stops the stroke before the
    // required depth, and the pass stops when all are dead.
    let no = model.no;
    let openings = &model.openings;
    let s0 = &model.s0;
    let tmax = &model.tmax;
    let mut st = SweepState {
        entry: [f64::INFINITY; MAXO],
        entry_target: [false; MAXO],
        alive: [false; MAXO],
        // Swept bounds of each body (start-pose TCP frame) for a cheap
        // pre-test, tightened as strokes shorten.
        sb: model.sb,
        n_alive: no,
        env_blocked: false,
    };
    st.alive[..no].fill(true);
    let (palm_lo, palm_hi) = (model.palm_lo, model.palm_hi);
    let hw_jaw = model.hw_jaw;
    // Cells whose bounding sphere (grown by CELL_SLACK for rounding) misses
    // the gather box or the current swept bounds of every alive body hold
    // no point the per-point code below would act on: skipping them is
    // exact, and the points of the other cells are visited in the same
    // order as before. The closing's point list is built afterwards.
    'cells: for &(c, hd, a, b) in &slab.cells {
        let cq = rt * c;
        let rad = hd + CELL_SLACK;
        if !sphere_meets_box(&cq, rad, lo, hi) || !st.cell_may_hit(&cq, rad, model) {
            continue;
        }
        for (w, id) in &slab.points[a as usize..b as usize] {
            let id = *id;
            let q = rt * w;
            if !(0..3).all(|k| q[k] >= lo[k] && q[k] <= hi[k]) {
                continue;
            }
            let in_jaw_slab = q.z.abs() <= hw_jaw;
            // Per point, not per opening: the palm's y–z test and the one
            // jaw that can meet it. The left jaw lies in y >= 0, the right
            // one in y <= 0 (θ >= asin(-pivot_offset / jaw_length)).
            let in_palm = q.z.abs() <= palm_hi.z && q.y >= palm_lo.y && q.y <= palm_hi.y;
            let (jaw_lo, jaw_hi) = if q.y > 0.0 {
                (1, 1)
            } else if q.y < 0.0 {
                (2, 2)
            } else {
                (1, 2)
            };
            let is_target = id < n_target;
            #[allow(clippy::needless_range_loop)] // `k` indexes five arrays
            for k in 0..no {
                if !st.alive[k] {
                    continue;
                }
                let qsx = q.x - s0[k];
                if in_palm {
                    let (x0, x1, _, _) = st.sb[k][0];
                    if qsx >= x0
                        && qsx <= x1
                        && qsx <= palm_hi.x
                        && st.hit(k, (palm_lo.x - qsx).max(0.0), is_target, model)
                    {
                        continue;
                    }
                }
                if !in_jaw_slab {
                    continue;
                }
                for j in jaw_lo..=jaw_hi {
                    let (x0, x1, y0, y1) = st.sb[k][j];
                    if qsx < x0 || qsx > x1 || q.y < y0 || q.y > y1 {
                        continue;
                    }
                    if let Some(t) = model.jaws[k][j - 1].entry_below(qsx, q.y, q.z, st.entry[k])
                        && st.hit(k, t, is_target, model)
                    {
                        break;
                    }
                }
            }
            if st.n_alive == 0 {
                break 'cells;
            }
        }
    }
    let SweepState {
        entry,
        entry_target,
        alive,
        n_alive,
        mut env_blocked,
        ..
    } = st;
    if n_alive == 0 {
        return Err(if env_blocked {
            Reject::Environment
        } else {
            Reject::NoEnclosure
        });
    }

    // The deepest opening that closes cleanly wins (the first one in `k`
    // order among equal strokes): try them deepest first and stop at the
    // first success, so the closing runs as rarely as possible.
    let mut order = [(0usize, 0.0f64); MAXO];
    let mut n_order = 0;
    for k in 0..no {
        if !alive[k] {
            continue;
        }
        let travel = (entry[k] - set.clearance).min(tmax[k]);
        if travel < set.margin + set.min_depth {
            if entry[k].is_finite() && !entry_target[k] {
                env_blocked = true;
            }
            continue;
        }
        order[n_order] = (k, travel);
        n_order += 1;
    }
    // Stable: ties keep the `k` order.
    order[..n_order].sort_by(|a, b| b.1.total_cmp(&a.1));
    if n_order > 0 {
        // The points the closing jaws can touch: inside the gather box,
        // within the jaw slab, in the slab's order (as one pass would have
        // collected them), and within the jaws' reach along `x` at one of
        // the final poses (a superset of what `close_jaw` and
        // `close_coupled` keep; they drop the rest first).
        let gp = g.params();
        let (mut sh_lo, mut sh_hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for &(k, travel) in &order[..n_order] {
            sh_lo = sh_lo.min(s0[k] - travel);
            sh_hi = sh_hi.max(s0[k] - travel);
        }
        let x_lo = sh_lo + gp.tcp_to_palm - gp.jaw_length - 1e-9;
        let x_hi = sh_hi + gp.tcp_to_palm + 1e-9;
        for &(c, hd, a, b) in &slab.cells {
            let cq = rt * c;
            let rad = hd + CELL_SLACK;
            if !sphere_meets_box(&cq, rad, lo, hi)
                || cq.z.abs() - rad > hw_jaw
                || cq.x + rad < x_lo
                || cq.x - rad > x_hi
            {
                continue;
            }
            for (w, id) in &slab.points[a as usize..b as usize] {
                let q = rt * w;
                if (0..3).all(|k| q[k] >= lo[k] && q[k] <= hi[k])
                    && q.z.abs() <= hw_jaw
                    && q.x >= x_lo
                    && q.x <= x_hi
                {
                    buf.push((Point3::from(q), *id));
                }
            }
        }
    }
    let mut best: Option<Hypothesis> = None;
    for &(k, travel) in &order[..n_order] {
        if best.is_some() {
            break;
        }
        let th = openings[k];
        let s0 = s0[k];
        let shifted = &*buf;
        let shift_total = s0 - travel;
        // Close both jaws at the final pose (TCP moved by -travel along x,
        // i.e. points shifted by +travel).
        let (l, rr, closing_shift, closing_angle_gap) = if set.coupled {
            match close_coupled(
                g,
                th,
                shifted,
                shift_total,
                set.patch_tolerance,
                set.edge_tolerance,
                normals,
                coupled,
            ) {
                Some(c) => c,
                None => continue,
            }
        } else {
            let left = close_jaw(
                g,
                Jaw::Left,
                th,
                shifted,
                shift_total,
                set.patch_tolerance,
                set.edge_tolerance,
                normals,
                reach,
            );
            let right = close_jaw(
                g,
                Jaw::Right,
                th,
                shifted,
                shift_total,
                set.patch_tolerance,
                set.edge_tolerance,
                normals,
                reach,
            );
            let (Some(l), Some(rr)) = (left, right) else {
                continue;
            };
            let gap = (l.phi - rr.phi).abs();
            (l, rr, 0.0, gap)
        };
        if !(l.clean && rr.clean) {
            env_blocked = true;
            continue;
        }
        let tcp_local = Vector3::new(s0 - travel, 0.0, 0.0);
        let tcp_world = p + r * tcp_local;
        let iso = Isometry3::from_parts(
            Translation3::from(tcp_world.coords),
            UnitQuaternion::from_rotation_matrix(rot),
        );
        // Face contact: the force acts along the jaw's face normal. Edge
        // contact (tip, side or hinge edge of the plate): along the object's
        // inward surface normal.
        let mk = |c: &JawContact, jaw: Jaw| Contact {
            point: iso * c.point,
            normal: match (c.at_tip, (-c.normal_sum).try_normalize(1e-9)) {
                (true, Some(n)) => n,
                _ => iso.rotation * g.jaw_push_direction(jaw, c.phi),
            },
        };
        best = Some(Hypothesis {
            t_map_tcp: iso,
            opening_angle: th,
            travel,
            contacts: [mk(&l, Jaw::Left), mk(&rr, Jaw::Right)],
            contact_angles: [l.phi, rr.phi],
            sample,
            closing_shift,
            closing_angle_gap,
        });
    }
    match best {
        Some(h) => Ok(h),
        None if env_blocked => Err(Reject::Environment),
        None => Err(Reject::NoEnclosure),
    }
}

/// Whether the gripper, open at `theta`, can move from `travel` behind
/// `t_map_tcp` (along `+x` of the TCP) to `t_map_tcp` without any point of
/// `grid` entering palm or jaws. The stroke is `travel` long.
pub fn stroke_is_free(
    g: &Gripper,
    grid: &PointGrid,
    t_map_tcp: &Isometry3<f64>,
    theta: f64,
    travel: f64,
) -> bool {
    let bodies = g.bodies(theta);
    let (lo, hi) = swept_bounds(&bodies, travel);
    // Start pose: TCP at +travel along x of the final pose.
    let lo_s = Vector3::new(lo.x + travel, lo.y, lo.z);
    let hi_s = Vector3::new(hi.x + travel, hi.y, hi.z);
    let r = t_map_tcp.rotation.to_rotation_matrix();
    let o = Point3::from(t_map_tcp.translation.vector);
    let (wlo, whi) = world_aabb(r.matrix(), &o, &lo_s, &hi_s);
    let rt = r.matrix().transpose();
    let mut free = true;
    // Cells whose bounding sphere misses the swept box (start-pose TCP
    // frame) hold no point that can meet the gripper; the first colliding
    // point ends the search.
    grid.for_each_cell_in_box(&wlo, &whi, |c, hd, pts, _| {
        if !sphere_meets_box(&(rt * (c - o)), hd, &lo_s, &hi_s) {
            return true;
        }
        for w in pts {
            let q = rt * (w - o);
            let qs = Point3::new(q.x - travel, q.y, q.z);
            for b in &bodies {
                if let Some(t) = b.entry_along_x(&qs)
                    && t <= travel
                {
                    free = false;
                    return false;
                }
            }
        }
        true
    });
    free
}

/// Whether a sphere (centre `c`, radius `rad`) can overlap the box
/// `[lo, hi]` (a conservative test: the box grown by `rad`).
#[inline]
fn sphere_meets_box(c: &Vector3<f64>, rad: f64, lo: &Vector3<f64>, hi: &Vector3<f64>) -> bool {
    (0..3).all(|k| c[k] >= lo[k] - rad && c[k] <= hi[k] + rad)
}

/// Whether the jaws can close from the opening angle `theta` to their contact
/// angles `phi` (left, right) at `t_map_tcp` without any point of `grid`
/// entering the region their inner faces sweep: for each jaw, the points
/// within its width (`|z| ≤ jaw_width / 2`), in front of its pivot and
/// within `jaw_length` of it, whose polar angle about the pivot lies in
/// `[phi, theta]`. (The plate behind the inner face only re-covers what the
/// open jaw already occupies, which [`pose_collides`] / [`stroke_is_free`]
/// check.) With `theta > 0` the tips move deeper while closing, so a stroke
/// that stops just above the ground can still drive them into it.
pub fn closing_is_free(
    g: &Gripper,
    grid: &PointGrid,
    t_map_tcp: &Isometry3<f64>,
    theta: f64,
    phi: [f64; 2],
) -> bool {
    let p = g.params();
    let hw = p.jaw_width / 2.0;
    let l2 = p.jaw_length * p.jaw_length;
    let r = t_map_tcp.rotation.to_rotation_matrix();
    let o = Point3::from(t_map_tcp.translation.vector);
    let rt = r.matrix().transpose();
    let mut free = true;
    for (jaw, phi) in [(Jaw::Left, phi[0]), (Jaw::Right, phi[1])] {
        if phi >= theta {
            continue;
        }
        let pv = g.pivot(jaw);
        let s = jaw.sign();
        // TCP-frame box holding the swept sector: x from pivot - L to pivot,
        // y from the pivot towards (and past) the mid-plane.
        let lo = Vector3::new(pv.x - p.jaw_length, pv.y.min(0.0) - p.jaw_length, -hw);
        let hi = Vector3::new(pv.x, pv.y.max(0.0) + p.jaw_length, hw);
        let (wlo, whi) = world_aabb(r.matrix(), &o, &lo, &hi);
        let (t_lo, t_hi) = ((phi + 1e-9).tan(), theta.tan());
        grid.for_each_cell_in_box(&wlo, &whi, |c, hd, pts, _| {
            if !sphere_meets_box(&(rt * (c - o)), hd, &lo, &hi) {
                return true;
            }
            for w in pts {
                let q = rt * (w - o);
                if q.z.abs() > hw {
                    continue;
                }
                let a = pv.x - q.x;
                let b = s * (q.y - pv.y);
                if a <= 1e-12 || a * a + b * b > l2 {
                    continue;
                }
                let t = b / a;
                if t > t_lo && t <= t_hi {
                    free = false;
                    return false;
                }
            }
            true
        });
        if !free {
            return false;
        }
    }
    free
}

/// Whether both jaws stay on the positive side of `plane` (e.g. the
/// ground) while closing from `theta` to their contact angles `phi` at
/// `t_map_tcp`: every vertex of each jaw prism, at 17 evenly spaced angles in
/// `[phi, theta]`, lies at a signed distance `>= 0`. This complements
/// [`closing_is_free`] where the map has no points: near the object the
/// planning cloud drops environment points (they are taken to be the
/// object's own), which removes exactly the ground the jaw tips dig into.
pub fn closing_clears_plane(
    g: &Gripper,
    t_map_tcp: &Isometry3<f64>,
    theta: f64,
    phi: [f64; 2],
    plane: &crate::cloud::Plane,
) -> bool {
    const STEPS: usize = 16;
    for (jaw, phi) in [(Jaw::Left, phi[0]), (Jaw::Right, phi[1])] {
        let lo = phi.min(theta);
        for k in 0..=STEPS {
            let a = lo + (theta - lo) * k as f64 / STEPS as f64;
            if g.jaw(jaw, a)
                .vertices()
                .iter()
                .any(|v| plane.distance(&(t_map_tcp * v)) < 0.0)
            {
                return false;
            }
        }
    }
    true
}

/// Whether any point of `pts` lies inside palm or jaws at `t_map_tcp`.
pub fn pose_collides(
    g: &Gripper,
    pts: &[Point3<f64>],
    t_map_tcp: &Isometry3<f64>,
    theta: f64,
) -> bool {
    let inv = t_map_tcp.inverse();
    let bodies = g.bodies(theta);
    pts.iter().any(|w| {
        let q = inv * w;
        bodies.iter().any(|b| b.contains(&q))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    type Cloud = (Vec<(Point3<f64>, u32)>, Vec<Vector3<f64>>);

    /// Fibonacci sphere of `n` points (radius `r`, centre `c`) with normals.
    fn sphere(n: usize, r: f64, c: Point3<f64>) -> Cloud {
        let ga = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let mut pts = Vec::new();
        let mut normals = Vec::new();
        for i in 0..n {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let rr = (1.0 - z * z).sqrt();
            let a = ga * i as f64;
            let nv = Vector3::new(rr * a.cos(), rr * a.sin(), z);
            pts.push((c + nv * r, i as u32));
            normals.push(nv);
        }
        (pts, normals)
    }

    /// Points on the six faces of an axis-aligned box (grid with the edges
    /// included), outward normals.
    fn box_cloud(lo: Point3<f64>, hi: Point3<f64>, n: usize) -> Cloud {
        let mut pts = Vec::new();
        let mut normals = Vec::new();
        let t = |k: usize| k as f64 / (n - 1) as f64;
        for axis in 0..3 {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            for side in [0usize, 1] {
                for i in 0..n {
                    for j in 0..n {
                        let mut q = Point3::origin();
                        q[axis] = if side == 0 { lo[axis] } else { hi[axis] };
                        q[u] = lo[u] + t(i) * (hi[u] - lo[u]);
                        q[v] = lo[v] + t(j) * (hi[v] - lo[v]);
                        let mut nv = Vector3::zeros();
                        nv[axis] = if side == 0 { -1.0 } else { 1.0 };
                        pts.push((q, pts.len() as u32));
                        normals.push(nv);
                    }
                }
            }
        }
        (pts, normals)
    }

    /// Closing asymmetry of a box between the HEAP jaws (pivots at
    /// `x = tcp_to_palm = 0.5`, `y = ±pivot_offset = ±0.35`): a box of
    /// half-width `h = 0.2` along `y`, `x` in `[-0.3, 0.3]` (the far edge is
    /// `A = 0.8` in front of the pivots), shifted by `d` along `y`. Each jaw
    /// first touches the far edge of its face, so
    /// `gap = atan((d + h − 0.35) / A) − atan((−d + h − 0.35) / A)`: 0 for
    /// `d = 0`, atan(−0.125) − atan(−0.25) = 0.120624 rad for `d = 0.05`.
    #[test]
    fn closing_angle_gap_of_a_shifted_box() {
        let g = Gripper::heap();
        let th = g.params().max_opening_angle;
        let (h, a) = (0.2, 0.8);
        let expected = |d: f64| {
            let pv = g.params().pivot_offset;
            ((d + h - pv) / a).atan() - ((-d + h - pv) / a).atan()
        };
        assert!((expected(0.05) - 0.120624).abs() < 1e-6);
        let mut lists: [Vec<Lean>; 4] = Default::default();
        for d in [0.0, 0.05, -0.05, 0.1] {
            let (pts, normals) = box_cloud(
                Point3::new(-0.3, -h + d, -0.1),
                Point3::new(0.3, h + d, 0.1),
                21,
            );
            let (l, r, delta, gap) =
                close_coupled(&g, th, &pts, 0.0, 0.02, 0.03, &normals, &mut lists).unwrap();
            assert!(
                (gap - expected(d).abs()).abs() < 1e-9,
                "d {d}: gap {gap} expected {}",
                expected(d).abs()
            );
            // The first jaw pushes the box back to the centre.
            assert!((delta + d).abs() < 1e-3, "d {d}: delta {delta}");
            assert!((l.phi - r.phi).abs() < 1e-3);
        }
    }

    /// The shared slab, filtered by each orientation's exact box test, gives
    /// the same points in the same order as a gather of that orientation's
    /// own box (the list `try_orientation` used before the slab).
    #[test]
    fn shared_slab_matches_the_own_box_gather() {
        let g = Gripper::heap();
        let openings = [g.params().max_opening_angle, 0.5];
        let set = SweepSettings {
            margin: 0.05,
            clearance: 0.01,
            min_depth: 0.1,
            patch_tolerance: 0.02,
            edge_tolerance: 0.03,
            coupled: true,
        };
        let model = SweepModel::new(&g, &openings, set);
        // A jittered lattice 3 m wide around the sample point.
        let mut pts = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                for k in 0..40 {
                    let h = ((i * 7919 + j * 104_729 + k * 1_299_709) % 1000) as f64 * 1e-5;
                    pts.push(Point3::new(
                        -1.5 + 0.075 * i as f64 + h,
                        -1.5 + 0.075 * j as f64 - h,
                        -1.5 + 0.075 * k as f64 + 0.5 * h,
                    ));
                }
            }
        }
        let grid = PointGrid::new(&pts, 0.15);
        let p = Point3::new(0.013, -0.021, 0.007);
        let frame = local_frame(&Vector3::new(0.3, -0.5, 0.8).normalize(), &[]);
        let (lo, hi) = (model.lo, model.hi);
        let inside = |rt: &Matrix3<f64>, w: &Point3<f64>| {
            let q = rt * (w - p);
            (0..3).all(|k| q[k] >= lo[k] && q[k] <= hi[k])
        };
        let mut slab = Slab::default();
        let mut total = 0;
        for ay in [0.0, std::f64::consts::FRAC_PI_4] {
            let group: Vec<Rotation3<f64>> = [-1.0, -0.5, 0.0, 0.5, 1.0]
                .iter()
                .map(|&az| {
                    frame
                        * (Rotation3::from_axis_angle(&Vector3::y_axis(), ay)
                            * Rotation3::from_axis_angle(&Vector3::z_axis(), az))
                })
                .collect();
            assert!(group.iter().all(|r| same_z_axis(&group[0], r)));
            gather_slab(&grid, &p, &group, &model, &mut slab);
            for rot in &group {
                let rt = rot.matrix().transpose();
                let (wlo, whi) = world_aabb(rot.matrix(), &p, &lo, &hi);
                let mut own = Vec::new();
                grid.for_each_in_box(&wlo, &whi, |id, w| {
                    if inside(&rt, w) {
                        own.push(id);
                    }
                });
                let from_slab: Vec<u32> = slab
                    .points
                    .iter()
                    .filter(|(d, _)| {
                        let q = rt * d;
                        (0..3).all(|k| q[k] >= lo[k] && q[k] <= hi[k])
                    })
                    .map(|&(_, id)| id)
                    .collect();
                assert!(!own.is_empty());
                assert_eq!(own, from_slab);
                total += own.len();
            }
            // The slab is thinner than the union of the boxes' AABBs.
            assert!(slab.points.len() < grid.len());
        }
        assert!(total > 1000, "{total}");
        // Different hand z axes are not grouped.
        let ry = Rotation3::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_4);
        assert!(!same_z_axis(&frame, &(frame * ry)));
    }

    #[test]
    fn coupled_closing_centres_an_off_axis_sphere() {
        let g = Gripper::heap();
        let th = g.params().max_opening_angle;
        let y0 = 0.15;
        let (pts, normals) = sphere(6000, 0.3, Point3::new(-0.1, y0, 0.0));
        let mut lists: [Vec<Lean>; 4] = Default::default();
        let (l, r, delta, gap) =
            close_coupled(&g, th, &pts, 0.0, 0.02, 0.03, &normals, &mut lists).unwrap();
        // The left jaw touches first and pushes the sphere until it is centred.
        assert!((delta + y0).abs() < 0.01, "delta {delta}");
        assert!((l.phi - r.phi).abs() < 1e-3, "{} {}", l.phi, r.phi);
        assert!(l.clean && r.clean);
        // Contacts lie on the sphere in its unshifted pose, mirror images
        // about its centre plane y = y0.
        assert!(((l.point.y - y0) + (r.point.y - y0)).abs() < 0.02);
        assert!(l.point.y > y0 && r.point.y < y0);
        // The static model closes each jaw separately: unequal angles.
        let mut cand = Vec::new();
        let ls = close_jaw(
            &g,
            Jaw::Left,
            th,
            &pts,
            0.0,
            0.02,
            0.03,
            &normals,
            &mut cand,
        )
        .unwrap();
        let rs = close_jaw(
            &g,
            Jaw::Right,
            th,
            &pts,
            0.0,
            0.02,
            0.03,
            &normals,
            &mut cand,
        )
        .unwrap();
        assert!(ls.phi - rs.phi > 0.1, "{} {}", ls.phi, rs.phi);
        // The coupled model's closing asymmetry is the static angle gap.
        assert!((gap - (ls.phi - rs.phi)).abs() < 1e-9, "{gap}");
        // A centred sphere is not pushed.
        let (pts0, n0) = sphere(6000, 0.3, Point3::new(-0.1, 0.0, 0.0));
        let (_, _, d0, _) = close_coupled(&g, th, &pts0, 0.0, 0.02, 0.03, &n0, &mut lists).unwrap();
        assert!(d0.abs() < 0.005, "{d0}");
    }

    #[test]
    fn coupled_closing_keeps_the_environment_fixed() {
        let g = Gripper::heap();
        let th = g.params().max_opening_angle;
        let (mut pts, normals) = sphere(6000, 0.3, Point3::new(-0.1, 0.15, 0.0));
        // A fixed obstacle where the pushed sphere's right side will be: free
        // at the start, but the right jaw meets it before the sphere.
        pts.push((Point3::new(-0.1, -0.33, 0.0), normals.len() as u32));
        let mut lists: [Vec<Lean>; 4] = Default::default();
        let (l, r, _, _) =
            close_coupled(&g, th, &pts, 0.0, 0.02, 0.03, &normals, &mut lists).unwrap();
        assert!(l.clean);
        assert!(!r.clean);
    }

    #[test]
    fn edge_sets_give_the_prism_entry_exactly() {
        // Every body of both presets at several openings, on a lattice of
        // points around it (inside, outside, on both sides, above, below).
        for g in [Gripper::heap(), Gripper::small_arm()] {
            let scale = g.params().jaw_length;
            let lo = g.min_opening_angle();
            let hi = g.params().max_opening_angle;
            let mut hits = 0usize;
            for th in [lo, 0.5 * lo, 0.0, 0.3 * hi, 0.7 * hi, hi] {
                for b in g.bodies(th) {
                    let e = EdgeSet::new(&b);
                    for i in -30..=30 {
                        for j in -30..=30 {
                            for z in [-0.3, -0.19, 0.0, 0.21, 0.4] {
                                let q = Point3::new(
                                    0.05 * scale * i as f64,
                                    0.05 * scale * j as f64,
                                    z * scale,
                                );
                                let want = b.entry_along_x(&q);
                                assert_eq!(e.entry(q.x, q.y, q.z), want, "{q} at {th}");
                                hits += usize::from(want.is_some());
                            }
                        }
                    }
                }
            }
            assert!(hits > 1000, "{hits}");
        }
    }
}
