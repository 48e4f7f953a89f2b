//! The one rapier set-up of the wall module: the terrain as a collider (a thin slab
//! where it is planar, a triangle mesh otherwise), used by the planner's candidate
//! settling and by the as-built evaluation.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rapier3d_f64::prelude::ColliderBuilder;

use super::WallConfig;
use super::maps::ElevationMap;
use crate::convert::{iso_to_glam, pt_to_glam};
use crate::error::{PlannerError, Result};
use crate::physics::new_world;

/// A rapier world with the wall's integration parameters: gravity −z, `cfg.dt`, and, when
/// `cfg.face_quads`, the tower's face-quad contact dispatcher
/// ([`crate::tower::contact::FaceQuadDispatcher`]) so that a stone resting on a
/// many-cornered planar face gets a manifold spanning that face instead of parry's
/// first-four-corners sliver.
pub(crate) fn wall_world(cfg: &WallConfig) -> rapier3d_f64::prelude::PhysicsWorld {
    let mut w = new_world(cfg.dt);
    if cfg.face_quads {
        w.narrow_phase = rapier3d_f64::prelude::NarrowPhase::with_query_dispatcher(
            crate::tower::contact::tower_dispatcher(),
        );
    }
    w
}

/// Terrain within this distance of a least-squares plane counts as planar (m).
const PLANAR_TOLERANCE: f64 = 1e-3;

/// A square region of the terrain: centre (x, y) and half side (m); `None` = all of it.
pub(crate) type Region = Option<(f64, f64, f64)>;

/// Collider of the terrain over `region` with `friction`: a slab whose top face is the
/// fitted plane when every node is within [`PLANAR_TOLERANCE`] of it (one convex
/// contact instead of one per triangle), else the node grid as a triangle mesh.
pub(crate) fn terrain_collider(
    t: &ElevationMap,
    region: Region,
    friction: f64,
) -> Result<ColliderBuilder> {
    let (x0, y0, nx, ny, cell) = match region {
        None => (t.x0, t.y0, t.nx, t.ny, t.cell),
        Some((cx, cy, reach)) => {
            let cell = t.cell.max(0.05);
            let n = (2.0 * reach / cell).ceil() as usize + 1;
            (cx - reach, cy - reach, n, n, cell)
        }
    };
    if nx < 2 || ny < 2 {
        return Err(PlannerError::InvalidInput {
            what: "terrain".into(),
            reason: format!("{nx} x {ny} nodes: too small for a collider"),
        });
    }
    let mut pts = Vec::with_capacity(nx * ny);
    for iy in 0..ny {
        for ix in 0..nx {
            let x = x0 + ix as f64 * cell;
            let y = y0 + iy as f64 * cell;
            let z = match region {
                None => t.node(ix, iy),
                Some(_) => t.height_at(x, y),
            };
            pts.push(Point3::new(x, y, z));
        }
    }
    if let Some((n, c)) = planar_fit(&pts) {
        let half = 0.5 * ((nx - 1) as f64 * cell).hypot((ny - 1) as f64 * cell) + 1.0;
        let q = UnitQuaternion::rotation_between(&Vector3::z(), &n)
            .unwrap_or_else(UnitQuaternion::identity);
        let pose = Isometry3::from_parts(Translation3::from((c - n * 0.5).coords), q);
        return Ok(ColliderBuilder::cuboid(half, half, 0.5)
            .position(iso_to_glam(&pose))
            .friction(friction));
    }
    let verts = pts.iter().map(pt_to_glam).collect();
    let mut idx = Vec::with_capacity(2 * nx * ny);
    for iy in 0..ny - 1 {
        for ix in 0..nx - 1 {
            let a = (ix + nx * iy) as u32;
            let b = a + 1;
            let d = a + nx as u32;
            idx.push([a, b, d + 1]);
            idx.push([a, d + 1, d]);
        }
    }
    Ok(ColliderBuilder::trimesh(verts, idx)
        .map_err(|e| PlannerError::InvalidInput {
            what: "terrain".into(),
            reason: format!("{e:?}"),
        })?
        .friction(friction))
}

/// Least-squares plane z = a x + b y + c through the points; its upward unit normal and
/// the centroid when every point is within [`PLANAR_TOLERANCE`] of it.
fn planar_fit(pts: &[Point3<f64>]) -> Option<(Vector3<f64>, Point3<f64>)> {
    let n = pts.len() as f64;
    let c = Point3::from(pts.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n);
    let (mut sxx, mut sxy, mut syy, mut sxz, mut syz) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for p in pts {
        let d = p - c;
        sxx += d.x * d.x;
        sxy += d.x * d.y;
        syy += d.y * d.y;
        sxz += d.x * d.z;
        syz += d.y * d.z;
    }
    let det = sxx * syy - sxy * sxy;
    if det.abs() < 1e-12 {
        return None;
    }
    let a = (sxz * syy - syz * sxy) / det;
    let b = (syz * sxx - sxz * sxy) / det;
    let ok = pts.iter().all(|p| {
        let d = p - c;
        (d.z - a * d.x - b * d.y).abs() <= PLANAR_TOLERANCE
    });
    ok.then(|| (Vector3::new(-a, -b, 1.0).normalize(), c))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planar_fit_finds_tilted_planes_and_rejects_bumps() {
        let mut pts = Vec::new();
        for i in 0..10 {
            for j in 0..10 {
                let (x, y) = (i as f64 * 0.1, j as f64 * 0.1);
                pts.push(Point3::new(x, y, 0.2 * x - 0.1 * y + 1.0));
            }
        }
        let (n, c) = planar_fit(&pts).unwrap();
        let want = Vector3::new(-0.2, 0.1, 1.0).normalize();
        assert!((n - want).norm() < 1e-9, "{n}");
        assert!((c.z - (0.2 * c.x - 0.1 * c.y + 1.0)).abs() < 1e-9);
        pts[55].z += 0.01;
        assert!(planar_fit(&pts).is_none());
    }
}
