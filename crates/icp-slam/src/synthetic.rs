//! Seeded synthetic scenes for tests, benches and examples: points sampled on simple
//! surfaces (planes, boxes, stairs, spheres) with Gaussian noise.

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Standard-normal 3-vector.
pub(crate) fn gauss3(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    Vector3::new(
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
    )
}

/// A surface patch that can be sampled uniformly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Surface {
    /// Parallelogram `origin + s·u + t·v`, `s, t ∈ [0, 1]`.
    Rect {
        /// Corner.
        origin: Point3<f64>,
        /// First edge.
        u: Vector3<f64>,
        /// Second edge.
        v: Vector3<f64>,
    },
    /// Sphere surface.
    Sphere {
        /// Centre.
        center: Point3<f64>,
        /// Radius, m.
        radius: f64,
    },
}

impl Surface {
    /// Area, m².
    pub fn area(&self) -> f64 {
        match self {
            Surface::Rect { u, v, .. } => u.cross(v).norm(),
            Surface::Sphere { radius, .. } => 4.0 * std::f64::consts::PI * radius * radius,
        }
    }

    fn sample(&self, rng: &mut ChaCha8Rng) -> Point3<f64> {
        match self {
            Surface::Rect { origin, u, v } => {
                origin + u * rng.random::<f64>() + v * rng.random::<f64>()
            }
            Surface::Sphere { center, radius } => {
                let d = gauss3(rng);
                center + d.normalize() * *radius
            }
        }
    }

    /// Distance from `p` to the surface (exact for both kinds).
    pub fn distance(&self, p: &Point3<f64>) -> f64 {
        match self {
            Surface::Sphere { center, radius } => ((p - center).norm() - radius).abs(),
            Surface::Rect { origin, u, v } => {
                let d = p - origin;
                let (uu, vv, uv) = (u.dot(u), v.dot(v), u.dot(v));
                let (du, dv) = (d.dot(u), d.dot(v));
                let det = uu * vv - uv * uv;
                let s = ((vv * du - uv * dv) / det).clamp(0.0, 1.0);
                let t = ((uu * dv - uv * du) / det).clamp(0.0, 1.0);
                (p - (origin + u * s + v * t)).norm()
            }
        }
    }
}

/// Axis-aligned box surfaces (5 faces, no bottom) with min corner `lo` and size `size`.
pub fn open_box(lo: Point3<f64>, size: Vector3<f64>) -> Vec<Surface> {
    let (x, y, z) = (
        Vector3::x() * size.x,
        Vector3::y() * size.y,
        Vector3::z() * size.z,
    );
    vec![
        Surface::Rect {
            origin: lo + z,
            u: x,
            v: y,
        },
        Surface::Rect {
            origin: lo,
            u: x,
            v: z,
        },
        Surface::Rect {
            origin: lo + y,
            u: x,
            v: z,
        },
        Surface::Rect {
            origin: lo,
            u: y,
            v: z,
        },
        Surface::Rect {
            origin: lo + x,
            u: y,
            v: z,
        },
    ]
}

/// The structured test scene: a 6 m × 6 m ground, two walls, a 3-step stair, two boxes
/// and two spheres, around the origin.
pub fn structured_scene() -> Vec<Surface> {
    let mut s = vec![
        Surface::Rect {
            origin: Point3::new(-3.0, -3.0, 0.0),
            u: Vector3::x() * 6.0,
            v: Vector3::y() * 6.0,
        },
        Surface::Rect {
            origin: Point3::new(-3.0, 3.0, 0.0),
            u: Vector3::x() * 6.0,
            v: Vector3::z() * 2.0,
        },
        Surface::Rect {
            origin: Point3::new(3.0, -3.0, 0.0),
            u: Vector3::y() * 6.0,
            v: Vector3::z() * 1.5,
        },
        Surface::Sphere {
            center: Point3::new(1.0, 1.2, 0.5),
            radius: 0.5,
        },
        Surface::Sphere {
            center: Point3::new(-1.5, 0.8, 0.3),
            radius: 0.3,
        },
    ];
    for k in 0..3 {
        let h = 0.2 * (k + 1) as f64;
        s.extend(open_box(
            Point3::new(-2.5 + 0.4 * k as f64, -2.5, 0.0),
            Vector3::new(0.4, 1.2, h),
        ));
    }
    s.extend(open_box(
        Point3::new(0.5, -1.0, 0.0),
        Vector3::new(0.8, 0.6, 0.7),
    ));
    s.extend(open_box(
        Point3::new(-0.8, 1.5, 0.0),
        Vector3::new(0.5, 0.9, 0.4),
    ));
    s
}

/// Sample about `density` points per m² uniformly over `surfaces` (at least one per
/// surface), each perturbed by isotropic Gaussian noise of std `sigma`, seeded.
pub fn sample(surfaces: &[Surface], density: f64, sigma: f64, seed: u64) -> Vec<Point3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let sigma = sigma.max(0.0);
    let mut out = Vec::new();
    for s in surfaces {
        let n = ((s.area() * density).round() as usize).max(1);
        for _ in 0..n {
            let p = s.sample(&mut rng);
            out.push(p + gauss3(&mut rng) * sigma);
        }
    }
    out
}

/// Distance from `p` to the nearest of `surfaces`.
pub fn distance_to(surfaces: &[Surface], p: &Point3<f64>) -> f64 {
    surfaces
        .iter()
        .map(|s| s.distance(p))
        .fold(f64::INFINITY, f64::min)
}
