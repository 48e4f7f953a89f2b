//! Cost of the site's sensing ray casts (exact stone meshes) against casting the same rays
//! at the stones' convex-hull colliders, as the site did until session 10.
//!
//! `cargo run --release -p mission-sim --example raycast_cost [-- REPEATS]`
//!
//! Scene: 12 boulders of the committed set laid on a 12 m × 12 m rough terrain; one full
//! VLP-16 sweep (16 × 1800 rays) from 1.2 m above the middle of the row, repeated. Both
//! variants cast on one thread, so the numbers compare the shapes, not the thread pool.

use std::time::Instant;

use mission_sim::sensors::LidarModel;
use mission_sim::site::{Decomposition, Site, SiteParams, StoneId, stone_shape};
use mission_sim::stones::{fixtures_dir, load_set};
use nalgebra::Point3;
use rapier3d_f64::parry::bounding_volume::Aabb;
use rapier3d_f64::parry::math::{Pose, Vector};
use rapier3d_f64::parry::query::RayCast;
use rapier3d_f64::parry::shape::SharedShape;
use rapier3d_f64::prelude::Ray;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let repeats: usize = std::env::args()
        .nth(1)
        .map(|a| a.parse())
        .transpose()?
        .unwrap_or(5);
    let set = load_set(&fixtures_dir().join("boulders"))?;
    let mut site = Site::new(SiteParams {
        decomposition: Decomposition::ConvexHull,
        ..Default::default()
    })?;
    for (k, (e, s)) in set.iter().take(12).enumerate() {
        let x = -4.4 + 0.8 * k as f64;
        let y = if k % 2 == 0 { 1.2 } else { -1.2 };
        site.lay_stone(&e.id, s, x, y, 0.3 * k as f64)?;
    }
    let origin = Point3::new(0.0, 0.0, 1.2);
    let dirs = LidarModel::vlp16().directions();
    let tris: usize = site.stones().iter().map(|s| s.mesh.triangles.len()).sum();
    println!(
        "{} stones ({} exact triangles), {} rays per sweep, {} sweeps",
        site.stones().len(),
        tris,
        dirs.len(),
        repeats
    );

    // the site: terrain + exact meshes
    let t0 = Instant::now();
    let mut hits_exact = 0usize;
    for _ in 0..repeats {
        for d in &dirs {
            if site.raycast(&origin, d, 20.0)?.is_some() {
                hits_exact += 1;
            }
        }
    }
    let exact_s = t0.elapsed().as_secs_f64() / repeats as f64;

    // the same rays at the hull colliders (what the site cast before) and the terrain
    let hulls: Vec<(Pose, SharedShape, Aabb)> = (0..site.stones().len())
        .map(|k| {
            let t = mission_sim::convert::iso2g(&site.stone_pose(StoneId(k))?);
            let (shape, _) = stone_shape(&site.stones()[k].mesh, Decomposition::ConvexHull)?;
            let aabb = shape.compute_aabb(&t);
            Ok((t, shape, aabb))
        })
        .collect::<mission_sim::Result<_>>()?;
    let terrain = site.terrain().mesh();
    let terrain_shape = SharedShape::trimesh(
        terrain
            .vertices
            .iter()
            .map(|p| Vector::new(p.x, p.y, p.z))
            .collect(),
        terrain.triangles.clone(),
    )?;
    let t1 = Instant::now();
    let mut hits_hull = 0usize;
    for _ in 0..repeats {
        for d in &dirs {
            let ray = Ray::new(
                Vector::new(origin.x, origin.y, origin.z),
                Vector::new(d.x, d.y, d.z),
            );
            let mut best = terrain_shape.cast_ray(&Pose::IDENTITY, &ray, 20.0, true);
            for (pose, s, aabb) in &hulls {
                let lim = best.unwrap_or(20.0);
                if aabb.cast_local_ray(&ray, lim, true).is_none() {
                    continue;
                }
                if let Some(t) = s.cast_ray(pose, &ray, lim, true) {
                    best = Some(t);
                }
            }
            if best.is_some() {
                hits_hull += 1;
            }
        }
    }
    let hull_s = t1.elapsed().as_secs_f64() / repeats as f64;
    let per = |s: f64| s / dirs.len() as f64 * 1e6;
    println!(
        "exact meshes (Site::raycast): {:.1} ms per sweep, {:.2} us per ray, {} hits",
        exact_s * 1e3,
        per(exact_s),
        hits_exact / repeats
    );
    println!(
        "hull colliders (parry, same rays): {:.1} ms per sweep, {:.2} us per ray, {} hits",
        hull_s * 1e3,
        per(hull_s),
        hits_hull / repeats
    );
    Ok(())
}
