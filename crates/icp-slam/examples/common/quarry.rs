//! The simulated quarry-pit site shared by the swing examples: terrain, obstacles, the
//! excavator's true base/cabin motion and the cabin-to-horizontal-LiDAR mount.

use icp_slam::sim::Scene;
use nalgebra::{Isometry3, Vector3};
use parry3d_f64::math::Vector;
use parry3d_f64::shape::SharedShape;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Quarry-pit terrain: gentle undulations on the floor, banks rising beyond 14 m from
/// the pit centre (10, 0) so that the LiDARs' upward beams hit something, as on an
/// enclosed construction site.
pub fn terrain_height(x: f64, y: f64) -> f64 {
    let r = ((x - 10.0).powi(2) + (y / 0.8).powi(2)).sqrt();
    let bank = (r - 14.0).max(0.0);
    0.25 * (x / 5.0).sin() * (y / 7.0).cos()
        + 0.1 * (x / 2.3 + y / 3.1).sin()
        + 0.2 * bank * bank
        + 0.3 * bank * (0.7 * x).sin() * (0.5 * y).cos()
}

pub fn build_scene(seed: u64) -> Scene {
    let mut scene = Scene::new();
    let (x0, y0, step, nx, ny) = (-15.0, -22.0, 0.5, 100usize, 88usize);
    let mut verts = Vec::new();
    for j in 0..=ny {
        for i in 0..=nx {
            let (x, y) = (x0 + i as f64 * step, y0 + j as f64 * step);
            verts.push(Vector::new(x, y, terrain_height(x, y)));
        }
    }
    let mut idx = Vec::new();
    for j in 0..ny as u32 {
        for i in 0..nx as u32 {
            let a = j * (nx as u32 + 1) + i;
            let (b, c, d) = (a + 1, a + nx as u32 + 1, a + nx as u32 + 2);
            idx.push([a, b, d]);
            idx.push([a, d, c]);
        }
    }
    let terrain =
        SharedShape::trimesh(verts, idx).unwrap_or_else(|e| panic!("terrain mesh: {e:?}"));
    scene.add(&Isometry3::identity(), terrain).unwrap();
    // a wall behind the work area
    scene
        .add(
            &Isometry3::translation(2.0, 9.0, 1.0),
            SharedShape::cuboid(6.0, 0.3, 1.2),
        )
        .unwrap();
    // a site container
    scene
        .add(
            &Isometry3::new(Vector3::new(18.0, 8.0, 1.4), Vector3::z() * 0.3),
            SharedShape::cuboid(3.0, 1.2, 1.3),
        )
        .unwrap();
    // stones: balls and tilted boxes scattered around
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for k in 0..160 {
        let (x, y): (f64, f64) = (rng.random_range(-8.0..28.0), rng.random_range(-12.0..12.0));
        if (y.abs() < 2.0 && x > -2.0) || (x.abs() < 2.0 && y.abs() < 2.0) {
            continue; // keep the driving lane and the cabin area free
        }
        let z = terrain_height(x, y);
        if k % 2 == 0 {
            let r = rng.random_range(0.25..0.6);
            scene
                .add(
                    &Isometry3::translation(x, y, z + 0.6 * r),
                    SharedShape::ball(r),
                )
                .unwrap();
        } else {
            let h = Vector3::new(
                rng.random_range(0.2..0.5),
                rng.random_range(0.2..0.5),
                rng.random_range(0.15..0.4),
            );
            let rot = Vector3::new(
                rng.random_range(-0.4..0.4),
                rng.random_range(-0.4..0.4),
                rng.random_range(-3.0..3.0),
            );
            scene
                .add(
                    &Isometry3::new(Vector3::new(x, y, z + 0.5 * h.z), rot),
                    SharedShape::cuboid(h.x, h.y, h.z),
                )
                .unwrap();
        }
    }
    scene
}

/// True base pose and cabin yaw at time t: swing for 60 s, then drive 20 m in 20 s.
pub fn truth_base(t: f64) -> (Isometry3<f64>, f64) {
    let swing = if t < 60.0 {
        1.2 * (std::f64::consts::TAU * t / 15.0).sin()
    } else {
        0.0
    };
    let x = if t < 60.0 { 0.0 } else { (t - 60.0).min(20.0) };
    (
        Isometry3::translation(x, 0.0, terrain_height(x, 0.0) + 0.0),
        swing,
    )
}

pub fn t_base_h(yaw: f64) -> Isometry3<f64> {
    Isometry3::rotation(Vector3::z() * yaw) * Isometry3::translation(0.8, 0.0, 3.0)
}
