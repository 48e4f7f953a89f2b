//! Spinning-LiDAR sensor model (feature `sim`): VLP-16 / HDL-32E beam patterns,
//! raycasting parry3d shapes at given poses, Gaussian range noise and random dropout,
//! seeded. Every ray of a sweep is cast from the same sensor pose (no intra-sweep motion).

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::query::{Ray, RayCast};
use parry3d_f64::shape::SharedShape;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::convert::{to_pose, to_vec};
use crate::error::{IcpError, Result, check_pose, check_positive};

/// A spinning multi-beam LiDAR.
#[derive(Debug, Clone, PartialEq)]
pub struct LidarModel {
    /// Beam elevation angles, rad.
    pub elevations: Vec<f64>,
    /// Azimuth step between firings, rad.
    pub azimuth_step: f64,
    /// Rotation rate, Hz (one sweep = one scan).
    pub rate_hz: f64,
    /// Minimum range, m.
    pub min_range: f64,
    /// Maximum range, m.
    pub max_range: f64,
    /// Range noise std, m.
    pub range_sigma: f64,
    /// Probability a return is lost.
    pub dropout: f64,
}

impl LidarModel {
    /// Velodyne VLP-16: 16 beams over ±15° (2° apart), 0.2° azimuth at 10 Hz, 100 m,
    /// σ = 1.5 cm range noise, 2 % dropout.
    pub fn vlp16() -> Self {
        Self {
            elevations: (0..16)
                .map(|k| (-15.0 + 2.0 * k as f64).to_radians())
                .collect(),
            azimuth_step: 0.2f64.to_radians(),
            rate_hz: 10.0,
            min_range: 0.5,
            max_range: 100.0,
            range_sigma: 0.015,
            dropout: 0.02,
        }
    }

    /// Velodyne HDL-32E: 32 beams from −30.67° to +10.67°, 0.16° azimuth at 10 Hz, 100 m,
    /// σ = 2 cm, 2 % dropout.
    pub fn hdl32e() -> Self {
        Self {
            elevations: (0..32)
                .map(|k| (-30.67 + k as f64 * (41.34 / 31.0)).to_radians())
                .collect(),
            azimuth_step: 0.16f64.to_radians(),
            rate_hz: 10.0,
            min_range: 1.0,
            max_range: 100.0,
            range_sigma: 0.02,
            dropout: 0.02,
        }
    }

    /// Rays per sweep.
    pub fn rays_per_scan(&self) -> usize {
        self.elevations.len() * (std::f64::consts::TAU / self.azimuth_step).round() as usize
    }

    /// Unit ray directions in the sensor frame (x forward, z up), azimuth-major.
    pub fn directions(&self) -> Vec<Vector3<f64>> {
        let n_az = (std::f64::consts::TAU / self.azimuth_step).round() as usize;
        let mut out = Vec::with_capacity(n_az * self.elevations.len());
        for a in 0..n_az {
            let az = a as f64 * self.azimuth_step;
            for el in &self.elevations {
                out.push(Vector3::new(
                    el.cos() * az.cos(),
                    el.cos() * az.sin(),
                    el.sin(),
                ));
            }
        }
        out
    }

    /// Cast one sweep from `t_world_sensor` into `scene`; returns hit points in the
    /// sensor frame (noisy range, dropouts removed).
    pub fn scan(
        &self,
        scene: &Scene,
        t_world_sensor: &Isometry3<f64>,
        seed: u64,
    ) -> Result<Vec<Point3<f64>>> {
        check_pose("t_world_sensor", t_world_sensor)?;
        check_positive("azimuth_step", self.azimuth_step)?;
        check_positive("max_range", self.max_range)?;
        if !(0.0..1.0).contains(&self.dropout)
            || self.range_sigma.is_nan()
            || self.range_sigma < 0.0
        {
            return Err(IcpError::InvalidConfig {
                field: "dropout/range_sigma",
                value: self.dropout,
                reason: "dropout in [0,1), sigma >= 0",
            });
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let origin = to_vec(&t_world_sensor.translation.vector);
        let mut out = Vec::new();
        for d in self.directions() {
            let dw = t_world_sensor.rotation * d;
            let ray = Ray::new(origin, to_vec(&dw));
            let hit = scene.cast(&ray, self.max_range);
            let noise: f64 = rng.sample(StandardNormal);
            let lost = rng.random::<f64>() < self.dropout;
            if let Some(r) = hit
                && !lost
                && r >= self.min_range
            {
                out.push(Point3::from(d * (r + noise * self.range_sigma)));
            }
        }
        Ok(out)
    }
}

/// Shapes at fixed world poses, with cached world AABBs.
#[derive(Clone, Default)]
pub struct Scene {
    shapes: Vec<(parry3d_f64::math::Pose, SharedShape, Aabb)>,
}

impl std::fmt::Debug for Scene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scene")
            .field("shapes", &self.shapes.len())
            .finish()
    }
}

impl Scene {
    /// Empty scene.
    pub fn new() -> Self {
        Self::default()
    }

    /// Add a parry shape (ball, cuboid, trimesh, heightfield, compound, …) at `t_world_shape`.
    pub fn add(&mut self, t_world_shape: &Isometry3<f64>, shape: SharedShape) -> Result<()> {
        check_pose("t_world_shape", t_world_shape)?;
        let pose = to_pose(t_world_shape);
        let aabb = shape.compute_aabb(&pose);
        self.shapes.push((pose, shape, aabb));
        Ok(())
    }

    /// Number of shapes.
    pub fn len(&self) -> usize {
        self.shapes.len()
    }

    /// True if there are no shapes.
    pub fn is_empty(&self) -> bool {
        self.shapes.is_empty()
    }

    /// First hit distance along a world ray (unit direction), up to `max`.
    pub fn cast(&self, ray: &Ray, max: f64) -> Option<f64> {
        let mut best = max;
        let mut hit = false;
        for (pose, shape, aabb) in &self.shapes {
            if !aabb.intersects_local_ray(ray, best) {
                continue;
            }
            if let Some(t) = shape.cast_ray(pose, ray, best, true) {
                best = t;
                hit = true;
            }
        }
        hit.then_some(best)
    }

    /// Distance from a world point to the nearest shape surface.
    pub fn distance(&self, p: &Point3<f64>) -> f64 {
        let q = crate::convert::to_glam_point(p);
        self.shapes
            .iter()
            .map(|(pose, shape, _)| {
                let proj = shape.project_point(pose, q, false);
                (proj.point - q).length()
            })
            .fold(f64::INFINITY, f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vlp16_sees_a_box_room() {
        let mut scene = Scene::new();
        // floor at z = 0 and a wall at x = 5
        scene
            .add(
                &Isometry3::translation(0.0, 0.0, -0.05),
                SharedShape::cuboid(20.0, 20.0, 0.05),
            )
            .unwrap();
        scene
            .add(
                &Isometry3::translation(5.05, 0.0, 2.0),
                SharedShape::cuboid(0.05, 20.0, 2.0),
            )
            .unwrap();
        let lidar = LidarModel::vlp16();
        assert_eq!(lidar.rays_per_scan(), 16 * 1800);
        let pose = Isometry3::translation(0.0, 0.0, 1.5);
        let pts = lidar.scan(&scene, &pose, 3).unwrap();
        assert!(pts.len() > 5000, "{}", pts.len());
        let world: Vec<_> = pts.iter().map(|p| pose * p).collect();
        let max_err = world.iter().map(|p| scene.distance(p)).fold(0.0, f64::max);
        assert!(max_err < 0.1, "{max_err}");
        assert_eq!(pts, lidar.scan(&scene, &pose, 3).unwrap());
        assert!(pts.iter().all(|p| p.z < 1e-9 || p.x > 0.0)); // upper beams only hit the wall
    }
}
