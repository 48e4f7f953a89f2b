//! (session 26) Truth probes that separate why a plan that is stable for the reconstruction
//! is not stable for the true stone (trace only; the robot side never reads them).
//!
//! The planner simulates the reconstruction's convex hull on the believed wall (the placed
//! stones' reconstructions at their believed poses and the terrain map); the site simulates
//! the true stone's V-HACD decomposition among the true stones on the true terrain. The
//! probes here swap one of those at a time: the true mesh's hull in the planner's physics
//! (the shape, with the planner's physics and wall), the true mesh's hull in the site
//! (hull vs decomposition, with the true wall), the reconstruction in the site (its
//! V-HACD and its hull, among the true stones). [`shape_error`] measures the
//! reconstruction against the true mesh and says where on the stone the error is.

use mission_sim::field::sample_surface;
use mission_sim::mesh::Mesh;
use mission_sim::site::{Site, SiteParams, StillParams, StoneId};
use mission_sim::stones::Stone;
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

use crate::recon::AxisBox;

/// Distances (m) of one region's surface samples to the other surface.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RegionStats {
    /// Samples in the region.
    pub n: usize,
    /// Mean distance.
    pub mean: f64,
    /// 90th percentile.
    pub p90: f64,
    /// Largest distance.
    pub max: f64,
}

impl RegionStats {
    /// The statistics of `d` (all zero when empty).
    pub fn of(mut d: Vec<f64>) -> Self {
        if d.is_empty() {
            return RegionStats::default();
        }
        d.sort_by(f64::total_cmp);
        let n = d.len();
        let k = ((0.9 * n as f64).ceil() as usize).clamp(1, n) - 1;
        RegionStats {
            n,
            mean: d.iter().sum::<f64>() / n as f64,
            p90: d[k],
            max: d[n - 1],
        }
    }

    fn text(&self) -> String {
        if self.n == 0 {
            "-".into()
        } else {
            format!(
                "n {} mean {:.3} p90 {:.3} max {:.3}",
                self.n, self.mean, self.p90, self.max
            )
        }
    }
}

/// Where on the stone a surface sample lies ([`shape_error`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Region {
    /// Within `near` of a gripper box of the spin scan (where the hole fill is).
    Jaws,
    /// Not under the jaws, and within `bottom_band` of the lowest point at the planned
    /// orientation (what the stone stands on).
    Bottom,
    /// Everything else.
    Elsewhere,
}

/// The reconstruction's shape error against the true mesh, both in the model frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapeError {
    /// Volume of the true mesh, m³.
    pub volume_true: f64,
    /// Volume of the reconstruction, m³.
    pub volume_recon: f64,
    /// Distance between the two centroids (centres of mass at one density), m.
    pub centroid_offset: f64,
    /// How far (m) the true mesh's lowest point at the planned orientation lies below the
    /// reconstruction's (> 0: the true stone reaches lower than the model).
    pub true_below: f64,
    /// Distances from the true surface to the reconstruction's, per region (bottom, jaws,
    /// elsewhere): where the true stone has surface the model does not.
    pub true_to_recon: [RegionStats; 3],
    /// Distances from the reconstruction's surface to the true one, per region.
    pub recon_to_true: [RegionStats; 3],
}

impl ShapeError {
    /// One line for the trace.
    pub fn line(&self) -> String {
        let r = |s: &[RegionStats; 3]| {
            format!(
                "bottom [{}] jaws [{}] elsewhere [{}]",
                s[0].text(),
                s[1].text(),
                s[2].text()
            )
        };
        format!(
            "volume true {:.4} recon {:.4} m3 ({:+.1} %), centroid offset {:.3} m, true lowest point {:+.3} m below recon's; true->recon {}; recon->true {}",
            self.volume_true,
            self.volume_recon,
            100.0 * (self.volume_recon / self.volume_true - 1.0),
            self.centroid_offset,
            self.true_below,
            r(&self.true_to_recon),
            r(&self.recon_to_true)
        )
    }
}

/// The region of a model-frame point `p` ([`Region`]): `boxes` are the gripper's boxes of
/// the spin scan (model frame), `rot` the planned orientation, `z_low` the lowest world-z
/// (relative to the model origin) at it.
pub fn region_of(
    p: &Point3<f64>,
    boxes: &[AxisBox],
    near: f64,
    rot: &UnitQuaternion<f64>,
    z_low: f64,
    bottom_band: f64,
) -> Region {
    let in_box = boxes
        .iter()
        .any(|(lo, hi)| (0..3).all(|k| p[k] >= lo[k] - near && p[k] <= hi[k] + near));
    if in_box {
        Region::Jaws
    } else if (rot * p).z - z_low < bottom_band {
        Region::Bottom
    } else {
        Region::Elsewhere
    }
}

/// The reconstruction `recon` against the true mesh `truth` (both in the model frame):
/// volumes, centroids, and the one-sided surface distances of samples `spacing` apart (to
/// the nearest sample of the other surface at the same spacing; a sampled distance, so it
/// reads up to about `spacing / 2` high) split by [`Region`] at the planned orientation
/// `rot` (`boxes` / `near`: the gripper's boxes; `bottom_band`: the bottom's height).
///
/// # Errors
/// A mesh without a volume or without samples.
pub fn shape_error(
    truth: &Mesh,
    recon: &Mesh,
    boxes: &[AxisBox],
    near: f64,
    rot: &UnitQuaternion<f64>,
    bottom_band: f64,
    spacing: f64,
) -> Result<ShapeError, String> {
    let mt = truth
        .mass_properties(1.0)
        .map_err(|e| format!("true mesh: {e}"))?;
    let mr = recon
        .mass_properties(1.0)
        .map_err(|e| format!("reconstruction: {e}"))?;
    let low = |m: &Mesh| {
        m.vertices
            .iter()
            .map(|v| (rot * v).z)
            .fold(f64::INFINITY, f64::min)
    };
    let (lt, lr) = (low(truth), low(recon));
    let z_low = lt.min(lr);
    let st = sample_surface(truth, spacing);
    let sr = sample_surface(recon, spacing);
    let tree_t = icp_slam::PointTree::new(&st).map_err(|e| format!("true samples: {e}"))?;
    let tree_r = icp_slam::PointTree::new(&sr).map_err(|e| format!("recon samples: {e}"))?;
    let split = |from: &[Point3<f64>], to: &icp_slam::PointTree| -> [RegionStats; 3] {
        let mut d: [Vec<f64>; 3] = [Vec::new(), Vec::new(), Vec::new()];
        for p in from {
            let k = match region_of(p, boxes, near, rot, z_low, bottom_band) {
                Region::Bottom => 0,
                Region::Jaws => 1,
                Region::Elsewhere => 2,
            };
            d[k].push(to.nearest(p).1.sqrt());
        }
        d.map(RegionStats::of)
    };
    Ok(ShapeError {
        volume_true: mt.volume,
        volume_recon: mr.volume,
        centroid_offset: (mt.com - mr.com).norm(),
        true_below: lr - lt,
        true_to_recon: split(&st, &tree_r),
        recon_to_true: split(&sr, &tree_t),
    })
}

/// A fresh site with the physics `params` (the true terrain), the true stones of `site`
/// within 2.5 m of `t_world_stone` at their current poses except stone `skip`, and `stone`
/// added at `t_world_stone` (its frame = its CoM frame); with the id it has there.
pub fn probe_site_with(
    site: &Site,
    skip: StoneId,
    name: &str,
    stone: &Stone,
    t_world_stone: &Isometry3<f64>,
    params: SiteParams,
) -> Option<(Site, StoneId)> {
    let mut probe = Site::new(params).ok()?;
    let c = t_world_stone.translation.vector;
    for (k, s) in site.stones().iter().enumerate() {
        if k == skip.0 {
            continue;
        }
        let Ok(t) = site.stone_pose(StoneId(k)) else {
            continue;
        };
        if (t.translation.vector - c).norm() < 2.5 {
            let st = Stone {
                mesh: s.mesh.clone(),
                mass: s.mass,
                principal_extents: Vector3::zeros(),
            };
            probe.add_stone(&s.name, &st, &t).ok()?;
        }
    }
    let k = probe.add_stone(name, stone, t_world_stone).ok()?;
    Some((probe, k))
}

/// [`probe_site_with`] settled with the missions' still window: how far `stone` moved
/// (m, deg).
pub fn settle_probe(
    site: &Site,
    skip: StoneId,
    stone: &Stone,
    t_world_stone: &Isometry3<f64>,
) -> Option<(f64, f64)> {
    let (mut probe, k) = probe_site_with(
        site,
        skip,
        "probe",
        stone,
        t_world_stone,
        site.params().clone(),
    )?;
    probe.settle_still(&StillParams::default());
    probe
        .stone_pose(k)
        .ok()
        .map(|a| crate::place::pose_err(&a, t_world_stone))
}

/// `mesh` (any frame) as a site stone at `density` with its frame moved to its centre of
/// mass, and the pose of the mesh frame in the new frame (so a mesh-frame pose `t` becomes
/// the stone pose `t * shift.inverse()`); `hull`: the mesh's convex hull instead.
pub fn com_stone(mesh: &Mesh, density: f64, hull: bool) -> Option<(Stone, Isometry3<f64>)> {
    let mut m = if hull {
        Mesh::convex_hull(&mesh.vertices).ok()?
    } else {
        mesh.clone()
    };
    let c = m.mass_properties(density).ok()?.com.coords;
    m.map_vertices(|p| p - c);
    m.round_to_f32();
    let s = Stone::from_mesh(m, density).ok()?;
    Some((s, Isometry3::translation(-c.x, -c.y, -c.z)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn region_stats_of_known_values() {
        let s = RegionStats::of((1..=10).map(f64::from).collect());
        assert_eq!(s.n, 10);
        assert!((s.mean - 5.5).abs() < 1e-12);
        assert_eq!(s.p90, 9.0);
        assert_eq!(s.max, 10.0);
        assert_eq!(RegionStats::of(Vec::new()).n, 0);
    }

    #[test]
    fn a_missing_bottom_slab_shows_at_the_bottom_only() {
        // truth: 1 x 1 x 1 cube; recon: the same cube without its lowest 0.1 m
        let truth = Mesh::cuboid(Vector3::new(0.5, 0.5, 0.5));
        let mut recon = Mesh::cuboid(Vector3::new(0.5, 0.5, 0.45));
        recon.map_vertices(|p| p + Vector3::z() * 0.05);
        let e = shape_error(
            &truth,
            &recon,
            &[],
            0.0,
            &UnitQuaternion::identity(),
            0.15,
            0.02,
        )
        .expect("shape error");
        assert!((e.volume_true - 1.0).abs() < 1e-9);
        assert!((e.volume_recon - 0.9).abs() < 1e-9);
        assert!((e.centroid_offset - 0.05).abs() < 1e-9);
        assert!((e.true_below - 0.1).abs() < 1e-9);
        // the true bottom face lies 0.1 m below the recon's: the bottom region's max is
        // 0.1 (sampled: within a sample spacing), the top is exact
        let b = e.true_to_recon[0];
        assert!(b.n > 0 && (b.max - 0.1).abs() < 0.02, "{b:?}");
        let top = e.true_to_recon[2];
        assert!(top.n > 0 && top.p90 < 0.02, "{top:?}");
        assert_eq!(e.true_to_recon[1].n, 0);
    }

    #[test]
    fn samples_near_a_gripper_box_count_as_jaws() {
        let rot = UnitQuaternion::identity();
        let boxes = [(Point3::new(0.4, -0.1, -0.1), Point3::new(0.6, 0.1, 0.1))];
        let p = Point3::new(0.5, 0.0, 0.0);
        assert_eq!(region_of(&p, &boxes, 0.02, &rot, -0.5, 0.1), Region::Jaws);
        let q = Point3::new(0.0, 0.0, -0.45);
        assert_eq!(region_of(&q, &boxes, 0.02, &rot, -0.5, 0.1), Region::Bottom);
        let r = Point3::new(0.0, 0.0, 0.3);
        assert_eq!(
            region_of(&r, &boxes, 0.02, &rot, -0.5, 0.1),
            Region::Elsewhere
        );
    }

    #[test]
    fn com_stone_moves_the_frame_to_the_centre_of_mass() {
        let mut m = Mesh::cuboid(Vector3::new(0.5, 0.25, 0.25));
        m.map_vertices(|p| p + Vector3::new(1.0, 0.0, 0.0));
        let (s, shift) = com_stone(&m, 2700.0, false).expect("stone");
        assert!(s.mass.com.coords.norm() < 1e-9);
        assert!((shift.translation.vector.x + 1.0).abs() < 1e-9);
        assert!((s.mass.mass - 2700.0 * 0.25).abs() < 1e-6);
    }
}
