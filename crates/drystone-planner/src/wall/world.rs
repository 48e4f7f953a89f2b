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

/// A rapier world with the wall's integration parameters: gravity −z, `cfg.dt`,
/// rapier's contact clustering only with `cfg.terrain_contact_clustering`, and, when
/// `cfg.face_quads`, the tower's face-quad contact dispatcher
/// ([`crate::tower::contact::FaceQuadDispatcher`]) so that a stone resting on a
/// many-cornered planar face gets a manifold spanning that face instead of parry's
/// first-four-corners sliver.
pub(crate) fn wall_world(cfg: &WallConfig) -> rapier3d_f64::prelude::PhysicsWorld {
    let mut w = new_world(cfg.dt);
    // session 14: the terrain's triangle manifolds solved as they are (see the field)
    w.integration_parameters.contact_clustering = cfg.terrain_contact_clustering;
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

/// Coarsest node spacing of a regional terrain collider (m): on a finer map the region
/// takes every k-th node (k = ⌈this / cell⌉) to bound the triangle count.
const REGION_MIN_CELL: f64 = 0.05;

/// Collider of the terrain over `region` with `friction`: a slab whose top face is the
/// fitted plane when every node is within [`PLANAR_TOLERANCE`] of it (one convex
/// contact instead of one per triangle), else the node grid as a triangle mesh.
///
/// A region is the block of the map's own nodes covering it (session 14): on a map with
/// cells of at least [`REGION_MIN_CELL`] its triangles are exactly those of the whole
/// map's collider there, so a stone settled on the regional collider (a candidate
/// settle) is at rest on the whole-map one (the whole-wall check, the baseline, the
/// as-built evaluation) too. Until session 13 the region was resampled on a grid
/// aligned to the region's corner by bilinear interpolation: a surface up to a few mm
/// off the whole map's triangles on a rough map, on which the planner's own settled
/// stones moved in the next call's check.
///
/// `resampled` (session 16, [`WallConfig::resampled_region_collider`]): a region that
/// is planar is built as in session 13, from nodes every `max(cell, 5 cm)` from the
/// region's corner with bilinearly interpolated heights (a slab centred on the region);
/// a region that is not planar takes the map's own nodes either way. `None` is the
/// whole map either way.
pub(crate) fn terrain_collider(
    t: &ElevationMap,
    region: Region,
    friction: f64,
    resampled: bool,
) -> Result<ColliderBuilder> {
    if let (true, Some((cx, cy, reach))) = (resampled, region) {
        let cell = t.cell.max(REGION_MIN_CELL);
        let n = (2.0 * reach / cell).ceil() as usize + 1;
        let (x0, y0) = (cx - reach, cy - reach);
        let mut pts = Vec::with_capacity(n * n);
        for iy in 0..n {
            for ix in 0..n {
                let (x, y) = (x0 + ix as f64 * cell, y0 + iy as f64 * cell);
                pts.push(Point3::new(x, y, t.height_at(x, y)));
            }
        }
        // only a planar region: on a rough one the resample is off the whole map's
        // triangles (the session-14 defect), so it takes the map's own nodes below
        if planar_fit(&pts).is_some() {
            return grid_collider(&pts, n, n, cell, friction);
        }
    }
    // node columns / rows ix0, ix0 + step, ..., (nx of them), likewise rows
    let (ix0, iy0, nx, ny, step) = match region {
        None => (0, 0, t.nx, t.ny, 1),
        Some((cx, cy, reach)) => {
            let step = ((REGION_MIN_CELL / t.cell).ceil() as usize).max(1);
            let span = |c: f64, o: f64, n: usize| -> (usize, usize) {
                let last = n.saturating_sub(1);
                let lo = ((c - reach - o) / t.cell).floor().clamp(0.0, last as f64) as usize;
                let hi = ((c + reach - o) / t.cell).ceil().clamp(0.0, last as f64) as usize;
                // lo aligned to the stride so that the regions of a fine map share nodes
                let lo = lo - lo % step;
                // no node past the map's last one (no repeated, degenerate rows)
                (lo, (hi - lo).div_ceil(step).min((last - lo) / step) + 1)
            };
            let (ix0, nx) = span(cx, t.x0, t.nx);
            let (iy0, ny) = span(cy, t.y0, t.ny);
            (ix0, iy0, nx, ny, step)
        }
    };
    let cell = t.cell * step as f64;
    let mut pts = Vec::with_capacity(nx * ny);
    for iy in 0..ny {
        for ix in 0..nx {
            let (jx, jy) = (ix0 + ix * step, iy0 + iy * step);
            let x = t.x0 + jx as f64 * t.cell;
            let y = t.y0 + jy as f64 * t.cell;
            pts.push(Point3::new(x, y, t.node(jx, jy)));
        }
    }
    grid_collider(&pts, nx, ny, cell, friction)
}

/// The collider of a row-major `nx` × `ny` node grid with spacing `cell`: a slab on
/// its fitted plane when planar (see [`planar_fit`]), else the grid's triangle mesh.
fn grid_collider(
    pts: &[Point3<f64>],
    nx: usize,
    ny: usize,
    cell: f64,
    friction: f64,
) -> Result<ColliderBuilder> {
    if nx < 2 || ny < 2 {
        return Err(PlannerError::InvalidInput {
            what: "terrain".into(),
            reason: format!("{nx} x {ny} nodes: too small for a collider"),
        });
    }
    if let Some((n, c)) = planar_fit(pts) {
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
    fn a_resampled_planar_region_is_a_slab_centred_on_the_region() {
        let map = ElevationMap::flat(-3.0, -2.0, 3.0, 2.0, 0.1, 0.25).unwrap();
        let (cx, cy) = (0.537, -0.213);
        let at = |resampled: bool| {
            let c = terrain_collider(&map, Some((cx, cy, 1.3)), 0.6, resampled).unwrap();
            let p = c.position.translation;
            (p.x, p.y, p.z)
        };
        let (x, y, z) = at(true);
        // a slab 1 m thick under the plane z = 0.25, centred within a node of the region
        assert!((x - cx).abs() < 0.05 && (y - cy).abs() < 0.05, "({x}, {y})");
        assert!((z - (0.25 - 0.5)).abs() < 1e-9, "{z}");
        // the map's own nodes: the block of nodes covering it, clamped to the map
        let (xn, yn, zn) = at(false);
        assert!((zn - z).abs() < 1e-9);
        assert!(
            (xn - x).abs() + (yn - y).abs() > 1e-3,
            "({xn}, {yn}) vs ({x}, {y})"
        );
    }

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
