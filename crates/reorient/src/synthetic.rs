//! Small analytic and seeded test objects (for tests, docs, benches and examples when the
//! stone fixtures are absent). Not a stone generator: `stone` is a convex hull.

use nalgebra::{Point3, Vector3};
use parry3d_f64::transformation::convex_hull;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::convert::{g2p, p2g};

/// Axis-aligned box centred at the origin with the given half extents (outward triangles).
pub fn cuboid(half: Vector3<f64>) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
    let mut v = Vec::with_capacity(8);
    for i in 0..8u32 {
        let s = |b: u32| if i & b != 0 { 1.0 } else { -1.0 };
        v.push(Point3::new(s(1) * half.x, s(2) * half.y, s(4) * half.z));
    }
    // faces as quads (counter-clockwise seen from outside)
    let quads = [
        [0, 2, 3, 1], // z-
        [4, 5, 7, 6], // z+
        [0, 1, 5, 4], // y-
        [2, 6, 7, 3], // y+
        [0, 4, 6, 2], // x-
        [1, 3, 7, 5], // x+
    ];
    let mut t = Vec::with_capacity(12);
    for q in quads {
        t.push([q[0], q[1], q[2]]);
        t.push([q[0], q[2], q[3]]);
    }
    (v, t)
}

/// Seeded irregular convex "stone": convex hull of `n` points on an ellipsoid with the given
/// semi-axes, radially perturbed by up to ±`roughness` (relative). Centred near the origin.
pub fn stone(
    seed: u64,
    semi_axes: Vector3<f64>,
    roughness: f64,
    n: usize,
) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut pts = Vec::with_capacity(n.max(8));
    for _ in 0..n.max(8) {
        let z: f64 = rng.random_range(-1.0..1.0);
        let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let r = (1.0 - z * z).sqrt();
        let k = 1.0 + roughness * rng.random_range(-1.0..1.0);
        let d = Vector3::new(r * phi.cos(), r * phi.sin(), z);
        pts.push(p2g(&Point3::from(d.component_mul(&semi_axes) * k)));
    }
    let (v, t) = convex_hull(&pts);
    (v.into_iter().map(g2p).collect(), t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{CollisionApprox, ObjectModel};

    #[test]
    fn synthetic_meshes_are_valid_objects() {
        let (v, t) = cuboid(Vector3::new(1.0, 0.5, 0.25));
        let m = ObjectModel::new(v, t, 1000.0, CollisionApprox::ConvexHull).unwrap();
        assert!((m.volume() - 1.0).abs() < 1e-9);
        for seed in 0..5 {
            let (v, t) = stone(seed, Vector3::new(0.6, 0.45, 0.3), 0.15, 120);
            let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
            assert!(m.volume() > 0.1 && m.volume() < 0.6, "{}", m.volume());
        }
    }
}
