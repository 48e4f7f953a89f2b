//! Grasp planning point cloud (§4.4.1, §5.2.1): crop, merge, ground fill,
//! voxel down-sampling, desired placement direction by ray casting, and the
//! constraint plane.

use crate::error::{GraspError, Result, positive};
use crate::object::ObjectModel;
use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// Where an environment point came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PointSource {
    /// The LiDAR map.
    Map,
    /// A localized object model (not the target).
    Model,
    /// Artificial ground filling a hole of the map.
    Ground,
}

/// A plane `{p : normal·p = offset}` with unit `normal` (pointing up / out).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Plane {
    /// Unit normal.
    pub normal: Vector3<f64>,
    /// Offset along the normal.
    pub offset: f64,
}

impl Plane {
    /// Plane through `p` with normal `n` (normalized here).
    ///
    /// # Errors
    /// Zero or non-finite normal, non-finite point.
    pub fn new(n: Vector3<f64>, p: Point3<f64>) -> Result<Self> {
        let len = n.norm();
        if !(len.is_finite() && len > 1e-12 && p.iter().all(|v| v.is_finite())) {
            return Err(GraspError::InvalidParameter {
                name: "plane",
                value: len,
                reason: "normal must be finite and non-zero, point finite",
            });
        }
        let normal = n / len;
        Ok(Self {
            normal,
            offset: normal.dot(&p.coords),
        })
    }

    /// Signed distance of `p` from the plane.
    pub fn distance(&self, p: &Point3<f64>) -> f64 {
        self.normal.dot(&p.coords) - self.offset
    }
}

/// Parameters of the planning cloud (one flat struct, validated by
/// [`CloudParams::validate`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CloudParams {
    /// Voxel edge of the down-sampling grid, m (the dissertation's map uses
    /// 3 cm; 5 cm here is this crate's choice for the 1.8 m HEAP gripper,
    /// whose 8 cm jaw plates cannot pass between points that far apart).
    pub voxel_size: f64,
    /// Voxel edge for the target object's own points (finer, so that 2000
    /// samples fit on a 1 m stone), m.
    pub target_voxel_size: f64,
    /// Crop box edge as a multiple of the gripper's maximum aperture (2).
    pub crop_factor: f64,
    /// Fill map holes with points on the ground plane, if one is given.
    pub ground_fill: bool,
    /// Number of rays (Fibonacci sphere) for the placement direction.
    pub placement_rays: usize,
    /// A ray is blocked by a point closer than this to it, m.
    pub ray_radius: f64,
    /// Drop points beyond the constraint plane.
    pub constraint_plane: bool,
    /// Environment points inside the object's closed mesh are the object's own
    /// ([`ObjectModel::contains`]) and are dropped, like those near its surface. For a site
    /// whose map sees the object (the pick): a model that is coarser or larger than the
    /// object (the convex hull of a partial scan, extended down to the ground) encloses the
    /// object's own map points deeper than `own_margin`, and with the coupled closing the
    /// first jaw sweeps into the object's volume as it pushes it. [`crate::plan_grasps`]
    /// applies it to the pick site only. Default off.
    #[serde(default)]
    pub own_inside: bool,
    /// Environment points within this distance (m) of the object's surface samples are the
    /// object's own and are dropped; `None` = `voxel_size` (one voxel).
    /// [`crate::plan_grasps`] applies it to the pick site only (the place site keeps one
    /// voxel).
    #[serde(default)]
    pub own_margin: Option<f64>,
}

impl Default for CloudParams {
    fn default() -> Self {
        Self {
            voxel_size: 0.05,
            target_voxel_size: 0.025,
            crop_factor: 2.0,
            ground_fill: true,
            placement_rays: 500,
            ray_radius: 0.05,
            constraint_plane: true,
            own_inside: false,
            own_margin: None,
        }
    }
}

impl CloudParams {
    /// Checks all values.
    ///
    /// # Errors
    /// A non-positive size, fewer than 8 rays.
    pub fn validate(&self) -> Result<()> {
        positive("voxel_size", self.voxel_size)?;
        positive("target_voxel_size", self.target_voxel_size)?;
        positive("crop_factor", self.crop_factor)?;
        positive("ray_radius", self.ray_radius)?;
        if let Some(m) = self.own_margin {
            positive("own_margin", m)?;
        }
        if self.placement_rays < 8 {
            return Err(GraspError::InvalidParameter {
                name: "placement_rays",
                value: self.placement_rays as f64,
                reason: "need at least 8 rays",
            });
        }
        Ok(())
    }
}

/// The grasp planning cloud at one site, in the map frame.
#[derive(Debug, Clone)]
pub struct PlanningCloud {
    /// Environment points (everything except the target), down-sampled.
    pub env_points: Vec<Point3<f64>>,
    /// Source of each environment point.
    pub env_sources: Vec<PointSource>,
    /// Target object points at the site, down-sampled.
    pub target_points: Vec<Point3<f64>>,
    /// Outward unit normals of the target points.
    pub target_normals: Vec<Vector3<f64>>,
    /// Object centroid at the site.
    pub centroid: Point3<f64>,
    /// Crop box centre and half edge.
    pub crop_center: Point3<f64>,
    /// Half edge of the crop box.
    pub crop_half: f64,
    /// Desired placement direction `n_place,des` (unit; the object moves
    /// along it into its place, so the gripper should approach along it).
    pub placement_direction: Vector3<f64>,
    /// How many rays were free (0 = fallback direction used).
    pub free_rays: usize,
    /// Number of environment points removed by the constraint plane.
    pub dropped_by_constraint: usize,
}

fn check_pose(name: &'static str, t: &Isometry3<f64>) -> Result<()> {
    if !t.translation.vector.iter().all(|v| v.is_finite()) {
        return Err(GraspError::InvalidPose {
            name,
            reason: "translation is not finite".into(),
        });
    }
    let n = t.rotation.quaternion().norm();
    if (n - 1.0).abs().is_nan() || (n - 1.0).abs() >= 1e-6 {
        return Err(GraspError::InvalidPose {
            name,
            reason: format!("rotation quaternion has norm {n}, expected 1"),
        });
    }
    Ok(())
}

fn check_cloud(name: &'static str, pts: &[Point3<f64>]) -> Result<()> {
    if let Some(i) = pts.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(GraspError::InvalidCloud {
            name,
            reason: format!("point {i} is not finite"),
        });
    }
    Ok(())
}

fn voxel_key(p: &Point3<f64>, v: f64) -> (i64, i64, i64) {
    (
        (p.x / v).floor() as i64,
        (p.y / v).floor() as i64,
        (p.z / v).floor() as i64,
    )
}

/// Voxel down-sampling keeping the centroid per voxel; deterministic order.
fn voxelize<T: Copy>(
    pts: &[Point3<f64>],
    tags: &[T],
    v: f64,
    merge: impl Fn(T, T) -> T,
) -> (Vec<Point3<f64>>, Vec<T>) {
    let mut map: HashMap<(i64, i64, i64), usize> = HashMap::new();
    let mut sums: Vec<(Vector3<f64>, usize, T)> = Vec::new();
    for (p, &t) in pts.iter().zip(tags) {
        let k = voxel_key(p, v);
        match map.get(&k) {
            Some(&i) => {
                let s = &mut sums[i];
                s.0 += p.coords;
                s.1 += 1;
                s.2 = merge(s.2, t);
            }
            None => {
                map.insert(k, sums.len());
                sums.push((p.coords, 1, t));
            }
        }
    }
    sums.into_iter()
        .map(|(s, n, t)| (Point3::from(s / n as f64), t))
        .unzip()
}

/// Unit directions on a Fibonacci sphere.
pub fn fibonacci_sphere(n: usize) -> Vec<Vector3<f64>> {
    let ga = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let a = ga * i as f64;
            Vector3::new(r * a.cos(), r * a.sin(), z)
        })
        .collect()
}

/// Inputs describing one site (pick or place) in the map frame.
#[derive(Debug, Clone, Copy)]
pub struct SiteInputs<'a> {
    /// LiDAR map points (may contain the target itself at the pick site).
    pub map: &'a [Point3<f64>],
    /// Point clouds of the other localized objects.
    pub models: &'a [Vec<Point3<f64>>],
    /// Ground plane used to fill holes, if known.
    pub ground: Option<Plane>,
    /// Pose of the target object at this site.
    pub t_map_object: Isometry3<f64>,
}

/// Builds the grasp planning cloud around the object at `site.t_map_object`.
///
/// Environment points within `voxel_size` (or [`CloudParams::own_margin`]) of the
/// target's own surface, and with [`CloudParams::own_inside`] those inside it, are
/// treated as belonging to the target and removed (at the pick site the map
/// sees the object itself).
///
/// # Errors
/// Invalid parameters, non-finite points, a non-rigid pose.
pub fn build_planning_cloud(
    object: &ObjectModel,
    site: &SiteInputs<'_>,
    max_aperture: f64,
    params: &CloudParams,
) -> Result<PlanningCloud> {
    build_cloud_inner(object, site, max_aperture, params, true)
}

/// As [`build_planning_cloud`]; `with_placement = false` skips the ray casting
/// (the placement direction is then the fallback and `free_rays` is 0).
pub(crate) fn build_cloud_inner(
    object: &ObjectModel,
    site: &SiteInputs<'_>,
    max_aperture: f64,
    params: &CloudParams,
    with_placement: bool,
) -> Result<PlanningCloud> {
    params.validate()?;
    positive("max_aperture", max_aperture)?;
    check_pose("t_map_object", &site.t_map_object)?;
    check_cloud("map", site.map)?;
    for m in site.models {
        check_cloud("models", m)?;
    }
    let t = site.t_map_object;
    let v = params.voxel_size;
    let centroid = t * object.centroid();
    let half = 0.5 * params.crop_factor * max_aperture;
    let inside = |p: &Point3<f64>| (p - centroid).amax() <= half;

    // Target at the site.
    let tp: Vec<Point3<f64>> = object.points().iter().map(|p| t * p).collect();
    let tn: Vec<Vector3<f64>> = object.normals().iter().map(|n| t.rotation * n).collect();
    let (target_points, target_normals) = {
        let (p, n) = voxelize(&tp, &tn, params.target_voxel_size, |a, b| a + b);
        let n: Vec<_> = n
            .into_iter()
            .map(|x| x.try_normalize(1e-12).unwrap_or(Vector3::z()))
            .collect();
        (p, n)
    };
    let own = params.own_margin.unwrap_or(v);
    let target_grid = crate::grid::PointGrid::new(&target_points, (4.0 * own).max(1e-3));
    let t_inv = t.inverse();
    let verts: Vec<Point3<f64>> = object.vertices().iter().map(|p| t * p).collect();
    let (obj_lo, obj_hi) = bounds(&verts);
    let in_object = |p: &Point3<f64>| {
        params.own_inside
            && (0..3).all(|k| p[k] >= obj_lo[k] && p[k] <= obj_hi[k])
            && object.contains(&(t_inv * p))
    };

    // Merge map and models inside the crop box.
    let mut env: Vec<Point3<f64>> = Vec::new();
    let mut src: Vec<PointSource> = Vec::new();
    let accept = |p: &Point3<f64>| inside(p) && !target_grid.any_within(p, own) && !in_object(p);
    for p in site.map {
        if accept(p) {
            env.push(*p);
            src.push(PointSource::Map);
        }
    }
    for m in site.models {
        for p in m {
            if accept(p) {
                env.push(*p);
                src.push(PointSource::Model);
            }
        }
    }
    // Ground fill where no environment point lies near the plane.
    if params.ground_fill
        && let Some(g) = site.ground
    {
        let (u, w) = {
            let a = if g.normal.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            let u = g.normal.cross(&a).normalize();
            (u, g.normal.cross(&u))
        };
        let c0 = centroid - g.normal * g.distance(&centroid);
        let n = (2.0 * half / v).ceil() as i64;
        let mut occupied = std::collections::HashSet::new();
        for p in &env {
            if g.distance(p).abs() < 2.0 * v {
                let d = p - c0;
                occupied.insert((
                    (d.dot(&u) / v).floor() as i64,
                    (d.dot(&w) / v).floor() as i64,
                ));
            }
        }
        for i in -n / 2..=n / 2 {
            for j in -n / 2..=n / 2 {
                if !occupied.contains(&(i, j)) {
                    let p = c0 + u * ((i as f64 + 0.5) * v) + w * ((j as f64 + 0.5) * v);
                    if accept(&p) {
                        env.push(p);
                        src.push(PointSource::Ground);
                    }
                }
            }
        }
    }
    let rank = |s: PointSource| match s {
        PointSource::Model => 2,
        PointSource::Map => 1,
        PointSource::Ground => 0,
    };
    let (mut env_points, mut env_sources) =
        voxelize(&env, &src, v, |a, b| if rank(b) > rank(a) { b } else { a });

    // Placement direction: average of the rays hitting no environment point.
    let dirs = fibonacci_sphere(params.placement_rays);
    let r2 = params.ray_radius * params.ray_radius;
    let rel: Vec<Vector3<f64>> = env_points.iter().map(|p| p - centroid).collect();
    let dirs = if with_placement { dirs } else { Vec::new() };
    let free: Vec<bool> = dirs
        .par_iter()
        .map(|d| {
            !rel.iter().any(|q| {
                let s = d.dot(q);
                s > 0.0 && q.norm_squared() - s * s < r2
            })
        })
        .collect();
    let free_rays = free.iter().filter(|&&f| f).count();
    let sum: Vector3<f64> = dirs
        .iter()
        .zip(&free)
        .filter(|(_, f)| **f)
        .map(|(d, _)| *d)
        .sum();
    let placement_direction = match (free_rays, sum.try_normalize(1e-9)) {
        (k, Some(s)) if k > 0 => -s,
        _ => site.ground.map(|g| -g.normal).unwrap_or(-Vector3::z()),
    };

    // Constraint plane at the object's lowest point along the placement direction.
    let mut dropped = 0;
    if params.constraint_plane && with_placement {
        let s_max = target_points
            .iter()
            .map(|p| placement_direction.dot(&p.coords))
            .fold(f64::NEG_INFINITY, f64::max);
        let keep: Vec<bool> = env_points
            .iter()
            .map(|p| placement_direction.dot(&p.coords) <= s_max + v)
            .collect();
        dropped = keep.iter().filter(|k| !**k).count();
        let mut i = 0;
        env_points.retain(|_| {
            i += 1;
            keep[i - 1]
        });
        let mut i = 0;
        env_sources.retain(|_| {
            i += 1;
            keep[i - 1]
        });
    }

    Ok(PlanningCloud {
        env_points,
        env_sources,
        target_points,
        target_normals,
        centroid,
        crop_center: centroid,
        crop_half: half,
        placement_direction,
        free_rays,
        dropped_by_constraint: dropped,
    })
}

/// Axis-aligned bounds of `pts` (the origin for none).
fn bounds(pts: &[Point3<f64>]) -> (Point3<f64>, Point3<f64>) {
    let mut it = pts.iter();
    let Some(first) = it.next() else {
        return (Point3::origin(), Point3::origin());
    };
    it.fold((*first, *first), |(lo, hi), p| (lo.inf(p), hi.sup(p)))
}
