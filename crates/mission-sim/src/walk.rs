//! The walk check (docs/s54-preset.md, design item 2; session 27: not used by any mission
//! yet). A walk of HEAP between two stands is checked, not teleported: the chassis footprint,
//! swept along a straight or multi-segment path of base poses, must stay clear of the cells
//! of the robot's map that stand higher than `clearance` above the ground plane (stones, the
//! wall); otherwise the walk is refused with the first blocking cell, as an IK failure names
//! its sample.
//!
//! The footprint is the chassis rectangle of heap-model's URDF (`base_link`'s collision box,
//! 4.4 m × 3.0 m, "legs lumped in") grown by a margin: its underside is 0.1 m above the
//! ground, so anything standing higher than the clearance (0.15 m) under it, not only under
//! the leg contacts, is in the way.

use std::collections::HashMap;

use nalgebra::{Point2, Point3, Vector2, Vector3};

/// A base pose on the ground: position of the base origin (under the slewing ring) and the
/// chassis heading (its x axis), rad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stand {
    /// x of the base origin, m.
    pub x: f64,
    /// y of the base origin, m.
    pub y: f64,
    /// Heading of the chassis x axis from the map's x axis, rad.
    pub yaw: f64,
}

impl Stand {
    /// A stand at (`x`, `y`) heading `yaw`.
    pub fn new(x: f64, y: f64, yaw: f64) -> Self {
        Stand { x, y, yaw }
    }
}

/// The chassis footprint: a rectangle about the base origin, in the chassis frame, grown by
/// a margin on every side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    /// Half the chassis length (along its x axis), m.
    pub half_length: f64,
    /// Half the chassis width (along its y axis), m.
    pub half_width: f64,
    /// Margin around the rectangle, m.
    pub margin: f64,
}

impl Footprint {
    /// HEAP's chassis (heap.urdf `base_link` box 4.4 m × 3.0 m) with a 0.3 m margin.
    pub fn heap() -> Self {
        Footprint {
            half_length: 2.2,
            half_width: 1.5,
            margin: 0.3,
        }
    }
}

/// Limits of the walk check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WalkParams {
    /// Edge of the map's elevation cells, m (default 0.2).
    pub cell: f64,
    /// A cell blocks when its highest point stands more than this above the ground plane, m
    /// (default 0.15).
    pub clearance: f64,
    /// ... and it holds at least this many such points (default 3; a lone noisy return does
    /// not stop the machine).
    pub min_points: usize,
    /// Largest travel of any footprint corner between two checked poses along the path, m
    /// (default 0.1).
    pub step: f64,
}

impl Default for WalkParams {
    fn default() -> Self {
        WalkParams {
            cell: 0.2,
            clearance: 0.15,
            min_points: 3,
            step: 0.1,
        }
    }
}

/// Why a walk is refused.
#[derive(Debug, Clone, PartialEq)]
pub enum WalkError {
    /// A parameter or the path is unusable (non-finite, non-positive, fewer than 2 poses).
    Param(String),
    /// The footprint meets a blocking cell.
    Blocked(Box<WalkBlocked>),
}

/// The first place along a refused walk where the footprint meets a blocking cell.
#[derive(Debug, Clone, PartialEq)]
pub struct WalkBlocked {
    /// Index of the checked pose along the sampled path (0 = the start).
    pub sample: usize,
    /// Distance the base origin travelled to that pose, m.
    pub along: f64,
    /// The base pose there.
    pub at: Stand,
    /// Centre of the blocking cell (map x, y).
    pub cell: Point2<f64>,
    /// Height of the cell's highest point above the ground plane, m.
    pub height: f64,
    /// Points of the cell above the clearance.
    pub points: usize,
}

impl std::fmt::Display for WalkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            WalkError::Param(why) => write!(f, "walk: {why}"),
            WalkError::Blocked(b) => write!(
                f,
                "walk blocked at sample {} ({:.2} m along, base at ({:.2}, {:.2}), yaw {:.2}): \
                 cell ({:.2}, {:.2}) stands {:.2} m above the ground ({} points)",
                b.sample, b.along, b.at.x, b.at.y, b.at.yaw, b.cell.x, b.cell.y, b.height, b.points
            ),
        }
    }
}

impl std::error::Error for WalkError {}

/// An accepted walk.
#[derive(Debug, Clone, PartialEq)]
pub struct WalkCheck {
    /// The checked base poses, start and end included.
    pub poses: Vec<Stand>,
    /// Distance the base origin travels, m.
    pub length: f64,
}

/// The map's cells that stand above the ground: per cell the highest point's height above
/// the ground plane and how many points stand higher than the clearance.
#[derive(Debug, Clone)]
pub struct ObstacleCells {
    cell: f64,
    clearance: f64,
    min_points: usize,
    cells: HashMap<(i64, i64), (f64, usize)>,
}

impl ObstacleCells {
    /// Bins the map points (`points`) standing more than `params.clearance` above the ground
    /// plane `ground` (unit normal `n` and offset `d`, `n·p = d` on the plane, as
    /// [`crate::recover::ParkScene::ground`]) into cells of `params.cell`.
    ///
    /// # Errors
    /// [`WalkError::Param`] for a non-positive or non-finite cell or clearance, or a ground
    /// normal that is not a finite non-zero vector.
    pub fn from_points(
        points: &[Point3<f64>],
        ground: (Vector3<f64>, f64),
        params: &WalkParams,
    ) -> Result<Self, WalkError> {
        check_params(params)?;
        let (n, d) = ground;
        let len = n.norm();
        if !(len.is_finite() && len > 1e-9 && d.is_finite()) {
            return Err(WalkError::Param(format!("ground plane ({n:?}, {d})")));
        }
        let (n, d) = (n / len, d / len);
        let mut cells: HashMap<(i64, i64), (f64, usize)> = HashMap::new();
        for p in points {
            let h = n.dot(&p.coords) - d;
            if !(h.is_finite() && p.x.is_finite() && p.y.is_finite()) || h <= params.clearance {
                continue;
            }
            let key = (
                (p.x / params.cell).floor() as i64,
                (p.y / params.cell).floor() as i64,
            );
            let e = cells.entry(key).or_insert((f64::NEG_INFINITY, 0));
            e.0 = e.0.max(h);
            e.1 += 1;
        }
        Ok(ObstacleCells {
            cell: params.cell,
            clearance: params.clearance,
            min_points: params.min_points.max(1),
            cells,
        })
    }

    /// Number of blocking cells (at least `min_points` points above the clearance).
    pub fn blocking_count(&self) -> usize {
        self.cells
            .values()
            .filter(|c| c.1 >= self.min_points)
            .count()
    }

    /// The first blocking cell the footprint at `at` overlaps (cells whose centre lies
    /// within the grown rectangle plus half a cell diagonal), nearest the base origin first:
    /// (centre, height, points).
    pub fn blocking_under(&self, fp: &Footprint, at: &Stand) -> Option<(Point2<f64>, f64, usize)> {
        let hl = fp.half_length + fp.margin;
        let hw = fp.half_width + fp.margin;
        let slack = self.cell * std::f64::consts::FRAC_1_SQRT_2;
        let reach = (hl * hl + hw * hw).sqrt() + slack;
        let (c, s) = (at.yaw.cos(), at.yaw.sin());
        let lo_x = ((at.x - reach) / self.cell).floor() as i64;
        let hi_x = ((at.x + reach) / self.cell).floor() as i64;
        let lo_y = ((at.y - reach) / self.cell).floor() as i64;
        let hi_y = ((at.y + reach) / self.cell).floor() as i64;
        let mut best: Option<(f64, Point2<f64>, f64, usize)> = None;
        for ix in lo_x..=hi_x {
            for iy in lo_y..=hi_y {
                let Some(&(h, k)) = self.cells.get(&(ix, iy)) else {
                    continue;
                };
                if k < self.min_points || h <= self.clearance {
                    continue;
                }
                let centre =
                    Point2::new((ix as f64 + 0.5) * self.cell, (iy as f64 + 0.5) * self.cell);
                let d = Vector2::new(centre.x - at.x, centre.y - at.y);
                // into the chassis frame
                let (lx, ly) = (c * d.x + s * d.y, -s * d.x + c * d.y);
                if lx.abs() <= hl + slack && ly.abs() <= hw + slack {
                    let r = d.norm();
                    if best.as_ref().is_none_or(|b| r < b.0) {
                        best = Some((r, centre, h, k));
                    }
                }
            }
        }
        best.map(|(_, c, h, k)| (c, h, k))
    }
}

fn check_params(p: &WalkParams) -> Result<(), WalkError> {
    for (name, v) in [
        ("cell", p.cell),
        ("clearance", p.clearance),
        ("step", p.step),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(WalkError::Param(format!("{name} {v} must be > 0")));
        }
    }
    Ok(())
}

/// Checks a walk through `path` (base poses; two for a straight walk, three for a
/// two-segment one): every segment is sampled so that no footprint corner moves more than
/// `params.step` between checked poses (position and heading interpolated linearly, the
/// heading the short way round), and the footprint at every checked pose, start and end
/// included, must overlap no blocking cell of `cells`.
///
/// # Errors
/// [`WalkError::Param`] for fewer than two poses, a non-finite pose, a bad footprint or
/// step; [`WalkError::Blocked`] with the first blocking pose and cell.
pub fn check_walk(
    cells: &ObstacleCells,
    path: &[Stand],
    fp: &Footprint,
    params: &WalkParams,
) -> Result<WalkCheck, WalkError> {
    check_params(params)?;
    if path.len() < 2 {
        return Err(WalkError::Param(format!(
            "a walk needs at least 2 poses, got {}",
            path.len()
        )));
    }
    if path
        .iter()
        .any(|s| !(s.x.is_finite() && s.y.is_finite() && s.yaw.is_finite()))
    {
        return Err(WalkError::Param("a non-finite pose".into()));
    }
    if ![fp.half_length, fp.half_width, fp.margin]
        .iter()
        .all(|v| v.is_finite() && *v >= 0.0)
    {
        return Err(WalkError::Param(format!("footprint {fp:?}")));
    }
    let corner = (fp.half_length + fp.margin).hypot(fp.half_width + fp.margin);
    let mut poses = vec![path[0]];
    for w in path.windows(2) {
        let (a, b) = (w[0], w[1]);
        let dyaw = wrap(b.yaw - a.yaw);
        let travel = (b.x - a.x).hypot(b.y - a.y) + dyaw.abs() * corner;
        let n = ((travel / params.step).ceil() as usize).max(1);
        poses.extend((1..=n).map(|k| {
            let f = k as f64 / n as f64;
            Stand::new(
                a.x + f * (b.x - a.x),
                a.y + f * (b.y - a.y),
                a.yaw + f * dyaw,
            )
        }));
    }
    let mut along = 0.0;
    for (k, at) in poses.iter().enumerate() {
        if k > 0 {
            along += (at.x - poses[k - 1].x).hypot(at.y - poses[k - 1].y);
        }
        if let Some((cell, height, points)) = cells.blocking_under(fp, at) {
            return Err(WalkError::Blocked(Box::new(WalkBlocked {
                sample: k,
                along,
                at: *at,
                cell,
                height,
                points,
            })));
        }
    }
    Ok(WalkCheck {
        poses,
        length: along,
    })
}

fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    (a + std::f64::consts::PI).rem_euclid(t) - std::f64::consts::PI
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Flat ground (z within ±2 cm) over 20 m × 12 m every 5 cm, plus a boulder of radius
    /// `r` (a hemisphere of points) at each of `stones`.
    fn map(stones: &[(f64, f64, f64)]) -> Vec<Point3<f64>> {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut pts = Vec::new();
        for i in 0..400 {
            for j in 0..240 {
                let (x, y) = (-6.0 + 0.05 * i as f64, -6.0 + 0.05 * j as f64);
                pts.push(Point3::new(x, y, rng.random_range(-0.02..0.02)));
            }
        }
        for &(cx, cy, r) in stones {
            for i in 0..40 {
                for j in 0..20 {
                    let a = i as f64 / 40.0 * std::f64::consts::TAU;
                    let e = j as f64 / 20.0 * std::f64::consts::FRAC_PI_2;
                    pts.push(Point3::new(
                        cx + r * e.cos() * a.cos(),
                        cy + r * e.cos() * a.sin(),
                        r * e.sin(),
                    ));
                }
            }
        }
        pts
    }

    fn cells(pts: &[Point3<f64>]) -> ObstacleCells {
        ObstacleCells::from_points(pts, (Vector3::z(), 0.0), &WalkParams::default()).unwrap()
    }

    #[test]
    fn a_walk_on_free_ground_is_accepted() {
        // a boulder 3 m beside the path (the grown footprint reaches 1.8 m to the side)
        let c = cells(&map(&[(3.0, 3.5, 0.4)]));
        assert!(c.blocking_count() > 0);
        let fp = Footprint::heap();
        let path = [Stand::new(0.0, 0.0, 0.0), Stand::new(6.0, 0.0, 0.0)];
        let ok = check_walk(&c, &path, &fp, &WalkParams::default()).expect("free walk");
        assert!((ok.length - 6.0).abs() < 1e-9);
        assert!(ok.poses.len() >= 61, "{} poses", ok.poses.len());
        assert_eq!(*ok.poses.last().unwrap(), path[1]);
        // pebbles (0.1 m high) do not block
        let c = cells(&map(&[(3.0, 0.0, 0.1)]));
        check_walk(&c, &path, &fp, &WalkParams::default()).expect("pebble only");
    }

    #[test]
    fn a_walk_through_a_stone_is_refused_where_the_chassis_meets_it() {
        let c = cells(&map(&[(5.0, 0.3, 0.4)]));
        let fp = Footprint::heap();
        let path = [Stand::new(0.0, 0.0, 0.0), Stand::new(8.0, 0.0, 0.0)];
        let err = check_walk(&c, &path, &fp, &WalkParams::default()).unwrap_err();
        let WalkError::Blocked(b) = &err else {
            panic!("{err}");
        };
        // the grown front edge (2.5 m ahead) meets the boulder's near side (4.6 m) at
        // about 2.1 m along (within a cell and a step)
        assert!((b.along - 2.1).abs() < 0.3, "{err}");
        assert!(
            (b.cell.x - 4.6).abs() < 0.3 && (b.cell.y - 0.3).abs() < 0.5,
            "{err}"
        );
        assert!(b.height > 0.15 && b.height <= 0.4 + 1e-9, "{err}");
        assert!(err.to_string().contains("walk blocked"), "{err}");
        // a two-segment detour around it (the boulder 3.3 m beside the second leg)
        let detour = [
            Stand::new(0.0, 0.0, 0.0),
            Stand::new(0.0, -3.0, 0.0),
            Stand::new(8.0, -3.0, 0.0),
        ];
        check_walk(&c, &detour, &fp, &WalkParams::default()).expect("detour");
        // turning on the spot sweeps the corners: a stone 2.4 m ahead of a corner's turn
        let c = cells(&map(&[(0.3, 2.4, 0.3)]));
        let here = Stand::new(0.0, 0.0, 0.0);
        check_walk(&c, &[here, here], &fp, &WalkParams::default()).expect("clear standing");
        let turn = [here, Stand::new(0.0, 0.0, 1.2)];
        assert!(matches!(
            check_walk(&c, &turn, &fp, &WalkParams::default()),
            Err(WalkError::Blocked(_))
        ));
    }

    #[test]
    fn bad_walks_are_parameter_errors() {
        let c = cells(&map(&[]));
        assert_eq!(c.blocking_count(), 0);
        let fp = Footprint::heap();
        let p = WalkParams::default();
        let one = [Stand::new(0.0, 0.0, 0.0)];
        assert!(matches!(
            check_walk(&c, &one, &fp, &p),
            Err(WalkError::Param(_))
        ));
        let nan = [Stand::new(0.0, 0.0, 0.0), Stand::new(f64::NAN, 0.0, 0.0)];
        assert!(matches!(
            check_walk(&c, &nan, &fp, &p),
            Err(WalkError::Param(_))
        ));
        let bad = WalkParams { step: 0.0, ..p };
        let two = [Stand::new(0.0, 0.0, 0.0), Stand::new(1.0, 0.0, 0.0)];
        assert!(matches!(
            check_walk(&c, &two, &fp, &bad),
            Err(WalkError::Param(_))
        ));
        assert!(ObstacleCells::from_points(&[], (Vector3::zeros(), 0.0), &p).is_err());
    }
}
