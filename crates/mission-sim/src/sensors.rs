//! Simulated range sensors: spinning LiDARs (icp-slam's `sim` beam patterns) raycast against
//! the [`Site`], the in-gripper spin scan and a drone-like external cloud.
//!
//! Rays are cast with [`Site::raycast`] against every collider of the site (terrain, stones,
//! the kinematic gripper), so a scan sees whatever a real sensor would — including the
//! gripper, which the consumer has to filter out. Range noise is Gaussian, returns drop out at
//! random, both seeded. What a scan returns carries no ground-truth labels: points and the
//! sensor pose the robot believes it had.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

pub use icp_slam::sim::LidarModel;

use crate::error::{Result, SimError};
use crate::site::Site;

/// One sweep of one sensor.
#[derive(Debug, Clone)]
pub struct Scan {
    /// Pose of the sensor in the world when the sweep was taken (as the robot knows it from
    /// its kinematics).
    pub t_world_sensor: Isometry3<f64>,
    /// Returns in the world frame.
    pub points: Vec<Point3<f64>>,
}

impl Scan {
    /// Sensor origin in the world frame (viewpoint for normal orientation).
    pub fn origin(&self) -> Point3<f64> {
        Point3::from(self.t_world_sensor.translation.vector)
    }
}

/// Which part of a sweep to keep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepLimits {
    /// Maximum range used, m (returns beyond are dropped).
    pub max_range: f64,
    /// Keep every `decimate`-th azimuth (1 = all); coarser sweeps are cheaper.
    pub decimate: usize,
}

impl Default for SweepLimits {
    fn default() -> Self {
        SweepLimits {
            max_range: 20.0,
            decimate: 1,
        }
    }
}

/// Casts one sweep of `model` from `t_world_sensor` into the site; returns world-frame points
/// with range noise and dropout (seeded).
///
/// # Errors
/// Non-finite pose, a model with a non-positive azimuth step, dropout outside `[0, 1)` or a
/// negative noise.
pub fn sweep(
    site: &Site,
    model: &LidarModel,
    t_world_sensor: &Isometry3<f64>,
    limits: &SweepLimits,
    seed: u64,
) -> Result<Scan> {
    let ok = model.azimuth_step.is_finite()
        && model.azimuth_step > 0.0
        && (0.0..1.0).contains(&model.dropout)
        && model.range_sigma.is_finite()
        && model.range_sigma >= 0.0
        && limits.decimate > 0
        && limits.max_range.is_finite()
        && limits.max_range > 0.0;
    if !ok {
        return Err(SimError::param(
            "lidar model",
            format!(
                "azimuth step > 0, dropout in [0,1), sigma >= 0, decimate >= 1 required: {model:?} {limits:?}"
            ),
        ));
    }
    sweep_inner(site, model, t_world_sensor, limits, None, seed)
}

/// Like [`sweep`] but casts only the rays that point into the sphere (`centre`, `radius`),
/// the returns a scan of one object would keep anyway — much cheaper for close-ups.
///
/// # Errors
/// As [`sweep`]; a non-positive or non-finite radius.
pub fn sweep_towards(
    site: &Site,
    model: &LidarModel,
    t_world_sensor: &Isometry3<f64>,
    limits: &SweepLimits,
    centre: &Point3<f64>,
    radius: f64,
    seed: u64,
) -> Result<Scan> {
    if !(radius.is_finite() && radius > 0.0 && centre.coords.iter().all(|c| c.is_finite())) {
        return Err(SimError::param(
            "sweep_towards",
            format!("bad sphere {centre:?} r {radius}"),
        ));
    }
    sweep_inner(
        site,
        model,
        t_world_sensor,
        limits,
        Some((*centre, radius)),
        seed,
    )
}

fn sweep_inner(
    site: &Site,
    model: &LidarModel,
    t_world_sensor: &Isometry3<f64>,
    limits: &SweepLimits,
    sphere: Option<(Point3<f64>, f64)>,
    seed: u64,
) -> Result<Scan> {
    use rayon::prelude::*;
    if !t_world_sensor
        .translation
        .vector
        .iter()
        .chain(t_world_sensor.rotation.coords.iter())
        .all(|c| c.is_finite())
    {
        return Err(SimError::InvalidPose {
            context: "sweep".into(),
            reason: format!("non-finite sensor pose {t_world_sensor:?}"),
        });
    }
    let origin = Point3::from(t_world_sensor.translation.vector);
    let n_el = model.elevations.len().max(1);
    let max_range = limits.max_range.min(model.max_range);
    let dirs = model.directions();
    let n_az = dirs.len() / n_el;
    // the cone of the sphere as seen from the sensor
    let cone = sphere.map(|(c, r)| {
        let v = c - origin;
        let d = v.norm();
        let cos = if d <= r {
            -1.0
        } else {
            (1.0 - (r / d).powi(2)).sqrt()
        };
        (v / d.max(1e-12), cos)
    });
    // one generator per azimuth column: deterministic for any thread count
    let cols: Vec<Vec<Point3<f64>>> = (0..n_az)
        .into_par_iter()
        .filter(|a| a % limits.decimate == 0)
        .map(|a| {
            let mut rng =
                ChaCha8Rng::seed_from_u64(seed ^ (a as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
            let mut out = Vec::new();
            for d in &dirs[a * n_el..(a + 1) * n_el] {
                let dw = t_world_sensor.rotation * d;
                let noise: f64 = StandardNormal.sample(&mut rng);
                let lost = rng.random::<f64>() < model.dropout;
                if let Some((axis, cos)) = cone
                    && dw.dot(&axis) < cos
                {
                    continue;
                }
                // the pose was checked, so the ray cast cannot fail
                if let Ok(Some(h)) = site.raycast(&origin, &dw, max_range)
                    && !lost
                    && h.distance >= model.min_range
                {
                    out.push(origin + dw * (h.distance + noise * model.range_sigma));
                }
            }
            out
        })
        .collect();
    Ok(Scan {
        t_world_sensor: *t_world_sensor,
        points: cols.into_iter().flatten().collect(),
    })
}

/// A drone-like survey of the site: a downward-looking scanner flown on a lawn-mower pattern,
/// with its own density and noise, delivered in the drone's own map frame (an unknown rigid
/// offset from the site frame, which registration has to find).
#[derive(Debug, Clone, PartialEq)]
pub struct ExternalCloudParams {
    /// Flight altitude above z = 0, m.
    pub altitude: f64,
    /// Centre of the surveyed square (x, y), m.
    pub centre: [f64; 2],
    /// Side of the surveyed square, m.
    pub size: f64,
    /// Ground sample spacing, m.
    pub spacing: f64,
    /// Maximum off-nadir angle of the rays, rad (gives side views of the stones).
    pub max_off_nadir: f64,
    /// Range noise std, m.
    pub range_sigma: f64,
    /// Rigid offset of the drone map frame from the site frame: translation (m) and yaw (rad).
    pub frame_offset: ([f64; 3], f64),
}

impl Default for ExternalCloudParams {
    fn default() -> Self {
        ExternalCloudParams {
            altitude: 25.0,
            centre: [0.0, 0.0],
            size: 16.0,
            spacing: 0.05,
            max_off_nadir: 0.5,
            range_sigma: 0.01,
            frame_offset: ([1.5, -0.8, 0.3], 0.2),
        }
    }
}

impl ExternalCloudParams {
    /// The offset as an isometry `t_site_drone` (the site pose of the drone map frame).
    pub fn t_site_drone(&self) -> Isometry3<f64> {
        let (t, yaw) = self.frame_offset;
        Isometry3::from_parts(
            Translation3::new(t[0], t[1], t[2]),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        )
    }
}

/// Surveys the site from above; points are returned in the drone's map frame.
///
/// # Errors
/// Non-positive spacing/size/altitude or negative noise.
pub fn external_cloud(site: &Site, p: &ExternalCloudParams, seed: u64) -> Result<Vec<Point3<f64>>> {
    if !(p.spacing > 0.0
        && p.size > 0.0
        && p.altitude > 0.0
        && p.range_sigma >= 0.0
        && (0.0..1.5).contains(&p.max_off_nadir))
    {
        return Err(SimError::param(
            "external cloud",
            format!("spacing, size, altitude > 0, sigma >= 0, off-nadir in [0, 1.5): {p:?}"),
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = (p.size / p.spacing).ceil() as usize;
    let t_drone_site = p.t_site_drone().inverse();
    let mut out = Vec::with_capacity(n * n);
    for i in 0..n {
        for j in 0..n {
            let gx = p.centre[0] - 0.5 * p.size + (i as f64 + rng.random::<f64>()) * p.spacing;
            let gy = p.centre[1] - 0.5 * p.size + (j as f64 + rng.random::<f64>()) * p.spacing;
            // the drone flies in strips along x; the ray leans sideways with the strip phase
            let lean = p.max_off_nadir * (2.0 * rng.random::<f64>() - 1.0);
            let az = if j % 2 == 0 {
                0.0
            } else {
                std::f64::consts::PI
            } + 0.5 * lean;
            let dir = Vector3::new(lean.sin() * az.cos(), lean.sin() * az.sin(), -lean.cos());
            let origin = Point3::new(gx, gy, 0.0) - dir * (p.altitude / lean.cos().max(0.1));
            if let Some(h) = site.raycast(&origin, &dir, 3.0 * p.altitude)? {
                let noise: f64 = StandardNormal.sample(&mut rng);
                let q = origin + dir * (h.distance + noise * p.range_sigma);
                out.push(t_drone_site * q);
            }
        }
    }
    Ok(out)
}

/// Axis-aligned bounds `(min, max)` of a set of corner points (e.g. a gripper part's 8 box
/// corners in its own frame); `(+MAX, −MAX)` when empty.
pub fn corner_bounds(corners: &[Point3<f64>]) -> (Point3<f64>, Point3<f64>) {
    let lo = corners
        .iter()
        .fold(Point3::from(Vector3::repeat(f64::MAX)), |a, p| {
            Point3::from(a.coords.inf(&p.coords))
        });
    let hi = corners
        .iter()
        .fold(Point3::from(Vector3::repeat(f64::MIN)), |a, p| {
            Point3::from(a.coords.sup(&p.coords))
        });
    (lo, hi)
}

/// An oriented box from 8 corners in grasp2jaw's `Prism::vertices` order (a quadrilateral
/// `0..4` and the same one shifted, `4..8`): corner 0 and its edges to corners 1, 3 and 4.
/// Tests points against the box grown by a margin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedBox {
    origin: Point3<f64>,
    /// Inverse of the edge matrix: box coordinates in `[0, 1]³` inside.
    inv: nalgebra::Matrix3<f64>,
    /// Edge lengths, m.
    len: [f64; 3],
}

impl OrientedBox {
    /// The box of `c`; `None` when the corners are not a parallelepiped in that order
    /// (degenerate edges, or a corner more than 1 mm off `c0 + combination of the edges`).
    pub fn new(c: &[Point3<f64>; 8]) -> Option<Self> {
        let e = [c[1] - c[0], c[3] - c[0], c[4] - c[0]];
        let m = nalgebra::Matrix3::from_columns(&e);
        let inv = m.try_inverse()?;
        let len = [e[0].norm(), e[1].norm(), e[2].norm()];
        if len.iter().any(|l| l.is_nan() || *l <= 1e-9) {
            return None;
        }
        let ob = OrientedBox {
            origin: c[0],
            inv,
            len,
        };
        // every corner must sit at a vertex of the unit cube in box coordinates
        let ok = c.iter().all(|p| {
            let u = ob.coords(p);
            (0..3).all(|k| (u[k].min((u[k] - 1.0).abs()) * ob.len[k]).abs() < 1e-3)
        });
        ok.then_some(ob)
    }

    fn coords(&self, p: &Point3<f64>) -> Vector3<f64> {
        self.inv * (p - self.origin)
    }

    /// Whether `p` lies inside the box grown by `margin` (m) along each edge direction.
    pub fn contains(&self, p: &Point3<f64>, margin: f64) -> bool {
        let u = self.coords(p);
        (0..3).all(|k| {
            let m = margin / self.len[k];
            u[k] >= -m && u[k] <= 1.0 + m
        })
    }
}

/// Whether `p` (the corners' frame) lies inside the box of 8 `corners` grown by `margin`:
/// the oriented box ([`OrientedBox`]) when the corners form one, their axis-aligned bounds
/// otherwise.
pub fn inside_corners(p: &Point3<f64>, corners: &[Point3<f64>; 8], margin: f64) -> bool {
    match OrientedBox::new(corners) {
        Some(b) => b.contains(p, margin),
        None => {
            let (lo, hi) = corner_bounds(corners);
            (0..3).all(|k| p[k] >= lo[k] - margin && p[k] <= hi[k] + margin)
        }
    }
}

/// Removes points that fall inside any of the given convex boxes (8 corners of a box in
/// the frame `t_world_box`, as in [`OrientedBox`]), grown by `margin`: the geometric
/// self-filter for the gripper in a spin scan. Only the robot's own known geometry is used.
/// Each box is tested as the oriented box its corners span (session 14 and before: their
/// axis-aligned bounds, which for a turned jaw reach far into the space between the jaws);
/// corners that form no parallelepiped fall back to the axis-aligned bounds.
pub fn remove_inside_boxes(
    points: &[Point3<f64>],
    boxes: &[(Isometry3<f64>, [Point3<f64>; 8])],
    margin: f64,
) -> Vec<Point3<f64>> {
    let set = BoxSet::new(boxes);
    points
        .iter()
        .filter(|p| !set.contains(p, margin))
        .copied()
        .collect()
}

/// Boxes prepared once for many point tests (see [`remove_inside_boxes`], which uses it):
/// each the oriented box its 8 corners span, or their axis-aligned bounds where the corners
/// form no parallelepiped.
pub struct BoxSet {
    frames: Vec<(Isometry3<f64>, BoxTest)>,
}

enum BoxTest {
    Oriented(OrientedBox),
    Bounds(Point3<f64>, Point3<f64>),
}

impl BoxSet {
    /// Boxes given as 8 corners in the frame `t_world_box`.
    pub fn new(boxes: &[(Isometry3<f64>, [Point3<f64>; 8])]) -> Self {
        let frames = boxes
            .iter()
            .map(|(t, c)| {
                let test = match OrientedBox::new(c) {
                    Some(b) => BoxTest::Oriented(b),
                    None => {
                        let (lo, hi) = corner_bounds(c);
                        BoxTest::Bounds(lo, hi)
                    }
                };
                (t.inverse(), test)
            })
            .collect();
        BoxSet { frames }
    }

    /// Whether `p` (world frame) is inside any box grown by `margin`.
    pub fn contains(&self, p: &Point3<f64>, margin: f64) -> bool {
        self.frames.iter().any(|(inv, test)| {
            let q = inv * p;
            match test {
                BoxTest::Oriented(b) => b.contains(&q, margin),
                BoxTest::Bounds(lo, hi) => {
                    (0..3).all(|k| q[k] >= lo[k] - margin && q[k] <= hi[k] + margin)
                }
            }
        })
    }
}

/// Keeps points within `radius` of `centre`.
pub fn crop_sphere(points: &[Point3<f64>], centre: &Point3<f64>, radius: f64) -> Vec<Point3<f64>> {
    let r2 = radius * radius;
    points
        .iter()
        .filter(|p| (*p - centre).norm_squared() <= r2)
        .copied()
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corner_bounds_are_the_componentwise_extremes() {
        let c = [
            Point3::new(1.0, -2.0, 0.5),
            Point3::new(-1.0, 3.0, 0.0),
            Point3::new(0.0, 0.0, 2.0),
        ];
        let (lo, hi) = corner_bounds(&c);
        assert_eq!(lo, Point3::new(-1.0, -2.0, 0.0));
        assert_eq!(hi, Point3::new(1.0, 3.0, 2.0));
    }
    use crate::site::{Decomposition, SiteParams, TerrainParams};
    use crate::stones::{StoneParams, generate};

    fn small_site() -> Site {
        Site::new(SiteParams {
            terrain: TerrainParams {
                size_x: 20.0,
                size_y: 20.0,
                amplitude: 0.0,
                roughness: 0.0,
                ..Default::default()
            },
            decomposition: Decomposition::ConvexHull,
            ..Default::default()
        })
        .unwrap()
    }

    #[test]
    fn sweep_sees_flat_ground_at_its_height() {
        let site = small_site();
        let model = LidarModel::vlp16();
        let pose =
            Isometry3::from_parts(Translation3::new(0.0, 0.0, 2.0), UnitQuaternion::identity());
        let scan = sweep(
            &site,
            &model,
            &pose,
            &SweepLimits {
                max_range: 20.0,
                decimate: 4,
            },
            1,
        )
        .unwrap();
        assert!(scan.points.len() > 1000, "{} points", scan.points.len());
        // downward beams only hit the flat ground at z = 0 (noise 1.5 cm)
        let max_abs = scan.points.iter().map(|p| p.z.abs()).fold(0.0, f64::max);
        assert!(max_abs < 0.1, "max |z| {max_abs}");
    }

    #[test]
    fn external_cloud_is_offset_by_the_frame() {
        let mut site = small_site();
        let stone = generate(
            &StoneParams {
                mass_kg: 600.0,
                ..Default::default()
            },
            3,
        )
        .unwrap();
        site.add_stone("s", &stone, &Isometry3::translation(0.0, 0.0, 0.5))
            .unwrap();
        let p = ExternalCloudParams {
            size: 3.0,
            spacing: 0.05,
            ..Default::default()
        };
        let cloud = external_cloud(&site, &p, 2).unwrap();
        assert!(cloud.len() > 3000);
        // back in the site frame the highest point is the stone top, not the ground
        let t = p.t_site_drone();
        let top = cloud.iter().map(|q| (t * q).z).fold(f64::MIN, f64::max);
        assert!(top > 0.6, "top {top}");
        // bad input
        assert!(
            external_cloud(
                &site,
                &ExternalCloudParams {
                    spacing: 0.0,
                    ..p.clone()
                },
                0
            )
            .is_err()
        );
    }

    #[test]
    fn box_filter_removes_only_inside_points() {
        let c = [
            Point3::new(-1.0, -1.0, -1.0),
            Point3::new(1.0, -1.0, -1.0),
            Point3::new(1.0, 1.0, -1.0),
            Point3::new(-1.0, 1.0, -1.0),
            Point3::new(-1.0, -1.0, 1.0),
            Point3::new(1.0, -1.0, 1.0),
            Point3::new(1.0, 1.0, 1.0),
            Point3::new(-1.0, 1.0, 1.0),
        ];
        let t = Isometry3::translation(5.0, 0.0, 0.0);
        let pts = vec![Point3::new(5.5, 0.0, 0.0), Point3::new(0.0, 0.0, 0.0)];
        let kept = remove_inside_boxes(&pts, &[(t, c)], 0.05);
        assert_eq!(kept, vec![Point3::new(0.0, 0.0, 0.0)]);
    }

    #[test]
    fn a_turned_jaw_filters_its_own_volume_not_its_bounds() {
        // HEAP's left jaw at 20°: its axis-aligned bounds cover 0.34 m of the space between
        // the jaws; the oriented box only the plate
        let g = grasp2jaw::Gripper::heap();
        let theta = 20f64.to_radians();
        let c = g.jaw(grasp2jaw::Jaw::Left, theta).vertices();
        let b = OrientedBox::new(&c).expect("a jaw plate is a box");
        let pivot = g.pivot(grasp2jaw::Jaw::Left);
        let d = Vector3::new(-theta.cos(), theta.sin(), 0.0);
        let out = Vector3::new(theta.sin(), theta.cos(), 0.0);
        let on_plate = pivot + d * 0.5 + out * 0.04;
        let inner = pivot + d * 0.5 - out * 0.06;
        let below_pivot_inside = pivot + d * 0.9 - out * 0.2;
        let (lo, hi) = corner_bounds(&c);
        let in_bounds = |p: &Point3<f64>| (0..3).all(|k| p[k] >= lo[k] && p[k] <= hi[k]);
        assert!(in_bounds(&below_pivot_inside), "the bounds cover it");
        assert!(b.contains(&on_plate, 0.0));
        assert!(!b.contains(&inner, 0.05) && b.contains(&inner, 0.07));
        assert!(!b.contains(&below_pivot_inside, 0.05));
        let t = Isometry3::translation(1.0, 2.0, 3.0);
        let pts: Vec<_> = [on_plate, inner, below_pivot_inside]
            .iter()
            .map(|p| t * p)
            .collect();
        assert_eq!(
            remove_inside_boxes(&pts, &[(t, c)], 0.05),
            pts[1..].to_vec()
        );
        // corners out of order are no box: the bounds are used
        let mut shuffled = c;
        shuffled.swap(1, 2);
        assert!(OrientedBox::new(&shuffled).is_none());
        assert!(inside_corners(&below_pivot_inside, &shuffled, 0.0));
        assert!(!inside_corners(&below_pivot_inside, &c, 0.0));
    }
}
