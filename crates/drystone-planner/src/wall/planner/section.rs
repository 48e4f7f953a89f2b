//! The wall section on the ground map (session 8): the course level read over the whole
//! width of the wall (not on the rim), and the interior gaps that take hearting stones.
//!
//! A ground node belongs to the *section* when the ground surface there, (x, y, h(x, y)),
//! lies inside every goal face that covers it: between the two face feet at the height
//! the wall has reached there. Nodes are binned along the first goal face's axis u.
//!
//! - Course level: for windows `course_section_window` long (one stone) centred every
//!   `STEP` along the wall, the median ground height of the window's section nodes. A
//!   window is open while more than half of its width is low, so a stone standing against
//!   one face does not close it, while a course of stones side by side does. The course
//!   level is the lowest median over the windows that are not complete (median below the
//!   top goal surface minus 5 cm).
//! - Hearting points: in the same windows, the interior nodes (at least
//!   `hearting_clearance` inside every face) within 5 cm of the lowest interior node; their
//!   centroid at the lowest height is a hearting point if the ground in *both* face strips
//!   (section nodes less than `FACE_STRIP` inside their nearest face, over one window
//!   centred on the centroid) stands at least `hearting_min_depth` above it (median): the
//!   face positions there are taken and the gap between them is deep.

use nalgebra::Point3;

use super::Ground;
use crate::wall::target::WallTarget;

/// Spacing of the window centres along the wall (m).
pub(super) const STEP: f64 = 0.1;
/// Width of the strip along each face whose ground height says whether the face
/// position is taken (m).
pub(super) const FACE_STRIP: f64 = 0.3;

/// One section node: position along the wall, ground height, distance inside its
/// nearest goal face, that face, and whether it reaches the top goal surface.
#[derive(Clone, Copy, Debug)]
struct Node {
    x: f64,
    y: f64,
    u: f64,
    h: f64,
    inner: f64,
    face: usize,
    complete: bool,
}

fn section_nodes(target: &WallTarget, ground: &Ground) -> Vec<Node> {
    let m = &ground.map;
    let Some(f0) = target.faces.first() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for iy in 0..m.ny {
        for ix in 0..m.nx {
            let x = m.x0 + ix as f64 * m.cell;
            let y = m.y0 + iy as f64 * m.cell;
            let h = m.node(ix, iy);
            let p = Point3::new(x, y, h);
            let mut worst = f64::NEG_INFINITY;
            let mut face = 0usize;
            for (fi, f) in target.faces.iter().enumerate() {
                if let Some(d) = f.signed_distance(&p)
                    && d > worst
                {
                    worst = d;
                    face = fi;
                }
            }
            if !worst.is_finite() || worst > 0.0 {
                continue;
            }
            let complete = target.top_at(x, y).is_none_or(|zt| h >= zt - 0.05);
            out.push(Node {
                x,
                y,
                u: f0.u_of(&p),
                h,
                inner: -worst,
                face,
                complete,
            });
        }
    }
    out
}

pub(super) fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

/// The windows along the wall: their centres, from the first goal face's u range.
fn window_centres(target: &WallTarget, window: f64) -> Vec<f64> {
    let Some(f0) = target.faces.first() else {
        return Vec::new();
    };
    let (a, b) = f0.u_range;
    let (lo, hi) = (a + 0.5 * window, b - 0.5 * window);
    if hi <= lo {
        return vec![0.5 * (a + b)];
    }
    let n = ((hi - lo) / STEP).floor() as usize;
    let mut c: Vec<f64> = (0..=n).map(|k| lo + k as f64 * STEP).collect();
    if c.last().is_some_and(|&l| l < hi - 1e-9) {
        c.push(hi);
    }
    c
}

/// The course profile over the section (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct SectionProfile {
    /// Window centres along the first goal face's axis (m), ascending.
    pub u: Vec<f64>,
    /// Median ground height of each window's section nodes (`None`: no node).
    pub height: Vec<Option<f64>>,
    /// Whether the window is complete (median within 5 cm of the top goal surface).
    pub complete: Vec<bool>,
    /// The course level: the lowest median of the incomplete windows.
    pub level: Option<f64>,
}

impl SectionProfile {
    /// Height of the window whose centre is nearest to `u` (`None` without windows).
    pub fn height_near(&self, u: f64) -> Option<f64> {
        let i = (0..self.u.len()).min_by(|&a, &b| {
            (self.u[a] - u)
                .abs()
                .total_cmp(&(self.u[b] - u).abs())
                .then(a.cmp(&b))
        })?;
        self.height[i]
    }
}

/// The course profile of the current ground (see the module docs), level at the lowest
/// incomplete window.
#[cfg(test)]
pub(crate) fn section_profile(target: &WallTarget, ground: &Ground, window: f64) -> SectionProfile {
    section_profile_at(target, ground, window, 0.0)
}

/// The course profile with the level taken as the `percentile` (in [0, 1)) of the
/// incomplete windows' heights (0 = the lowest; nearest-rank, rounding down).
pub(crate) fn section_profile_at(
    target: &WallTarget,
    ground: &Ground,
    window: f64,
    percentile: f64,
) -> SectionProfile {
    let nodes = section_nodes(target, ground);
    let u = window_centres(target, window);
    let mut height = Vec::with_capacity(u.len());
    let mut complete = Vec::with_capacity(u.len());
    let half = 0.5 * window + 1e-9;
    for &c in &u {
        let mut hs: Vec<f64> = Vec::new();
        let mut done = 0usize;
        for n in nodes.iter().filter(|n| (n.u - c).abs() <= half) {
            hs.push(n.h);
            done += usize::from(n.complete);
        }
        let total = hs.len();
        height.push(median(&mut hs));
        complete.push(total > 0 && 2 * done > total);
    }
    let mut open: Vec<f64> = height
        .iter()
        .zip(&complete)
        .filter(|(_, c)| !**c)
        .filter_map(|(h, _)| *h)
        .collect();
    open.sort_by(f64::total_cmp);
    let k = ((percentile.clamp(0.0, 1.0) * open.len() as f64).floor() as usize)
        .min(open.len().saturating_sub(1));
    let level = open.get(k).copied();
    SectionProfile {
        u,
        height,
        complete,
        level,
    }
}

/// An interior gap that takes a hearting stone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct HeartPoint {
    /// Centroid of the gap's lowest interior nodes, at the lowest height (world).
    pub point: Point3<f64>,
    /// Median height of the lower face strip above the gap (m).
    pub depth: f64,
}

/// The hearting points of the current ground (see the module docs), lowest first, at
/// least `spacing` apart in plan, at most `max`; with `below = Some(z)` only those at
/// most at z.
#[allow(clippy::too_many_arguments)]
pub(crate) fn hearting_points(
    target: &WallTarget,
    ground: &Ground,
    window: f64,
    clearance: f64,
    min_depth: f64,
    below: Option<f64>,
    spacing: f64,
    max: usize,
) -> Vec<HeartPoint> {
    let nodes = section_nodes(target, ground);
    let nf = target.faces.len();
    let half = 0.5 * window + 1e-9;
    let mut found: Vec<HeartPoint> = Vec::new();
    for c in window_centres(target, window) {
        let win: Vec<&Node> = nodes
            .iter()
            .filter(|n| (n.u - c).abs() <= half && !n.complete)
            .collect();
        let interior: Vec<&&Node> = win.iter().filter(|n| n.inner >= clearance).collect();
        let Some(hmin) = interior.iter().map(|n| n.h).reduce(f64::min) else {
            continue;
        };
        if below.is_some_and(|z| hmin > z + 1e-9) {
            continue;
        }
        let low: Vec<&&&Node> = interior.iter().filter(|n| n.h <= hmin + 0.05).collect();
        let k = low.len() as f64;
        let (sx, sy, su) = low
            .iter()
            .fold((0.0, 0.0, 0.0), |(a, b, c), n| (a + n.x, b + n.y, c + n.u));
        // the face strips over one window centred on the gap itself
        let uc = su / k;
        let mut strip_min = f64::INFINITY;
        for fi in 0..nf {
            let mut hs: Vec<f64> = nodes
                .iter()
                .filter(|n| (n.u - uc).abs() <= half && !n.complete)
                .filter(|n| n.face == fi && n.inner < FACE_STRIP)
                .map(|n| n.h)
                .collect();
            strip_min = strip_min.min(median(&mut hs).unwrap_or(f64::NEG_INFINITY));
        }
        let depth = strip_min - hmin;
        if depth >= min_depth {
            found.push(HeartPoint {
                point: Point3::new(sx / k, sy / k, hmin),
                depth,
            });
        }
    }
    found.sort_by(|a, b| {
        a.point
            .z
            .total_cmp(&b.point.z)
            .then(b.depth.total_cmp(&a.depth))
    });
    let mut kept: Vec<HeartPoint> = Vec::new();
    for h in found {
        if kept.len() >= max {
            break;
        }
        if kept.iter().all(|k| {
            let d = k.point - h.point;
            (d.x * d.x + d.y * d.y).sqrt() >= spacing
        }) {
            kept.push(h);
        }
    }
    kept
}

/// The drop points of the drop fallback (session 25, `WallConfig::drop_fallback`): the
/// section nodes below the top goal surface, lowest first, at least `spacing` apart in
/// plan, at most `max` (each as a [`HeartPoint`] of depth 0). The low cells first: a stone
/// dropped there fills the wall where it is lowest, wherever that is across the section.
pub(crate) fn drop_points(
    target: &WallTarget,
    ground: &Ground,
    spacing: f64,
    max: usize,
) -> Vec<HeartPoint> {
    let mut nodes: Vec<Node> = section_nodes(target, ground)
        .into_iter()
        .filter(|n| !n.complete)
        .collect();
    nodes.sort_by(|a, b| {
        a.h.total_cmp(&b.h)
            .then(a.x.total_cmp(&b.x))
            .then(a.y.total_cmp(&b.y))
    });
    let mut kept: Vec<HeartPoint> = Vec::new();
    for n in nodes {
        if kept.len() >= max {
            break;
        }
        if kept
            .iter()
            .all(|k| ((k.point.x - n.x).powi(2) + (k.point.y - n.y).powi(2)).sqrt() >= spacing)
        {
            kept.push(HeartPoint {
                point: Point3::new(n.x, n.y, n.h),
                depth: 0.0,
            });
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wall::ElevationMap;
    use nalgebra::Isometry3;

    /// A 4 m × 1 m (base) × 1.2 m wall along x, y in [−0.5, 0.5], and a ground map whose
    /// height is `h(x, y)`.
    fn setup(h: impl Fn(f64, f64) -> f64) -> (WallTarget, Ground) {
        let target = WallTarget::double_faced(4.0, 1.2, 1.0, 0.8, Isometry3::identity()).unwrap();
        let mut map = ElevationMap::flat(-1.0, -1.5, 5.0, 1.5, 0.05, 0.0).unwrap();
        for iy in 0..map.ny {
            for ix in 0..map.nx {
                let x = map.x0 + ix as f64 * map.cell;
                let y = map.y0 + iy as f64 * map.cell;
                map.heights[ix + map.nx * iy] = h(x, y);
            }
        }
        let owner = vec![-1; map.nx * map.ny];
        (target, Ground { map, owner })
    }

    #[test]
    fn section_level_stays_open_behind_a_stone_on_one_face_and_rises_with_a_full_course() {
        // x < 2: a full course 0.5 m high over the whole width; x >= 2: only a 0.35 m
        // wide stone row along the front face (y < −0.15), the rest bare
        let (target, ground) = setup(|x, y| if x < 2.0 || y < -0.15 { 0.5 } else { 0.0 });
        let prof = section_profile(&target, &ground, 0.6);
        assert_eq!(prof.level, Some(0.0), "{:?}", prof.level);
        let f0 = &target.faces[0];
        let at = |x: f64| {
            prof.height_near(f0.u_of(&Point3::new(x, 0.0, 0.0)))
                .unwrap()
        };
        assert!((at(0.8) - 0.5).abs() < 1e-9, "{}", at(0.8));
        assert!(at(3.2).abs() < 1e-9, "{}", at(3.2));
        // the whole length at 0.5: the level is the course top
        let (target, ground) = setup(|_, _| 0.5);
        let prof = section_profile(&target, &ground, 0.6);
        assert_eq!(prof.level, Some(0.5));
        // complete at the top: no level
        let (target, ground) = setup(|_, _| 1.2);
        let prof = section_profile(&target, &ground, 0.6);
        assert!(prof.complete.iter().all(|c| *c));
        assert_eq!(prof.level, None);
    }

    #[test]
    fn section_level_percentile_skips_one_narrow_hole_but_not_a_low_half() {
        // a full course at 0.5 m except one bare hole 0.4 m long at the end x in [0, 0.4]
        let (target, ground) = setup(|x, _| if x < 0.4 { 0.0 } else { 0.5 });
        let lowest = section_profile(&target, &ground, 0.6);
        assert_eq!(lowest.level, Some(0.0));
        let open = lowest
            .height
            .iter()
            .flatten()
            .filter(|h| **h < 0.25)
            .count();
        let n = lowest.height.iter().flatten().count();
        assert!(open > 0 && 5 * open < n, "{open} of {n} windows low");
        let p20 = section_profile_at(&target, &ground, 0.6, 0.2);
        assert_eq!(p20.level, Some(0.5), "{:?}", p20.level);
        // half the length bare: the 20 % level stays at the bare ground
        let (target, ground) = setup(|x, _| if x < 2.0 { 0.0 } else { 0.5 });
        let p20 = section_profile_at(&target, &ground, 0.6, 0.2);
        assert_eq!(p20.level, Some(0.0), "{:?}", p20.level);
    }

    #[test]
    fn hearting_points_need_both_faces_taken_and_a_deep_gap() {
        // both face strips at 0.5 m, the interior |y| < 0.2 bare over 1 < x < 3
        let (target, ground) = setup(|x, y| {
            if y.abs() < 0.2 && x > 1.0 && x < 3.0 {
                0.0
            } else {
                0.5
            }
        });
        let pts = hearting_points(&target, &ground, 0.6, 0.15, 0.2, None, 0.3, 8);
        assert!(!pts.is_empty());
        for h in &pts {
            assert!(h.point.z.abs() < 1e-9 && h.point.y.abs() < 0.2, "{h:?}");
            assert!(h.point.x > 1.0 && h.point.x < 3.0, "{h:?}");
            assert!((h.depth - 0.5).abs() < 1e-9, "{h:?}");
        }
        // spread along the gap, at least 0.3 m apart
        for (i, a) in pts.iter().enumerate() {
            for b in &pts[i + 1..] {
                assert!((a.point - b.point).xy().norm() >= 0.3 - 1e-9);
            }
        }
        // below a level under the gap: none
        assert!(hearting_points(&target, &ground, 0.6, 0.15, 0.2, Some(-0.1), 0.3, 8).is_empty());
        // the back face strip open too: the gap is not between taken faces
        let (target, ground) = setup(|x, y| {
            if y > -0.2 && x > 1.0 && x < 3.0 {
                0.0
            } else {
                0.5
            }
        });
        assert!(hearting_points(&target, &ground, 0.6, 0.15, 0.2, None, 0.3, 8).is_empty());
        // a shallow gap (0.1 m < 0.2 m): none
        let (target, ground) = setup(|x, y| {
            if y.abs() < 0.2 && x > 1.0 && x < 3.0 {
                0.4
            } else {
                0.5
            }
        });
        assert!(hearting_points(&target, &ground, 0.6, 0.15, 0.2, None, 0.3, 8).is_empty());
    }

    #[test]
    fn drop_points_take_the_lowest_open_nodes_first_apart_and_inside_the_target() {
        // a 0.1 m deep-lying pit at 2.5 < x < 3.1, 0.1 < y < 0.4 (by the y > 0 face) in
        // ground at 0.5; x < 1 built up to the top (1.2 m): complete, never a drop point
        let (target, ground) = setup(|x, y| {
            if x < 1.0 {
                1.2
            } else if x > 2.5 && x < 3.1 && y > 0.1 && y < 0.4 {
                0.1
            } else {
                0.5
            }
        });
        let pts = drop_points(&target, &ground, 0.3, 6);
        assert_eq!(pts.len(), 6);
        // lowest first
        for w in pts.windows(2) {
            assert!(w[0].point.z <= w[1].point.z + 1e-12, "{pts:?}");
        }
        // the pit (0.6 m x 0.3 m at 0.3 m spacing: two or three nodes) before the rest
        let in_pit = pts
            .iter()
            .take_while(|h| (h.point.z - 0.1).abs() < 1e-9)
            .count();
        assert!((2..=3).contains(&in_pit), "{pts:?}");
        for h in &pts[..in_pit] {
            assert!(
                h.point.x > 2.5 && h.point.x < 3.1 && h.point.y > 0.1,
                "{h:?}"
            );
        }
        for (i, a) in pts.iter().enumerate() {
            // on the ground, inside every goal face, not in the complete stretch
            assert!(a.point.x >= 1.0, "{a:?}");
            for f in &target.faces {
                assert!(
                    f.signed_distance(&a.point).is_none_or(|d| d <= 1e-9),
                    "{a:?}"
                );
            }
            for b in &pts[i + 1..] {
                assert!((a.point - b.point).xy().norm() >= 0.3 - 1e-9);
            }
        }
        // a wall built to the top everywhere has none
        let (target, ground) = setup(|_, _| 1.2);
        assert!(drop_points(&target, &ground, 0.3, 6).is_empty());
    }
}
