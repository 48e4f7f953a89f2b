//! Reconstruction of a held stone from its spin scan: gripper hole fill, hull, and the unmeasured-
//! support check.

use drystone_planner::wall::AsBuilt;
use mission_sim::mesh::Mesh;
use nalgebra::{Isometry3, Point3, Vector3};

use mission_sim::field::DENSITY;
use mission_sim::field::sample_surface;

/// Closes the holes the gripper leaves in a spin scan (points in the TCP frame).
///
/// Where the jaws and the palm cover the stone no ray reaches it, and the self-filter
/// removes a margin around them too, so the scan is open there and the implicit surface
/// leaks out of the grid (session 6: all open edges of the reconstructions lay there).
/// What the stone looks like under a jaw pad is unknown; this closes each such hole with
/// the tightest convex guess the scan allows: the faces of the scan's convex hull that
/// span the hole (under a pad that touches the stone: the pad's plane, clipped to the hole
/// boundary). Returned are samples (`0.5 · cell` apart) of the hull surface that lie more
/// than `gap` from every scan point and within `near` of a gripper box (oriented, `mission_sim::sensors::inside_corners`; the
/// boxes as 8 corners, TCP frame); the scan's other gaps are left alone. The result is
/// an assumption, not a measurement: it can only overestimate the stone's volume there.
pub fn gripper_hole_fill(
    cloud: &[Point3<f64>],
    boxes_tcp: &[[Point3<f64>; 8]],
    cell: f64,
    gap: f64,
    near: f64,
) -> Vec<Point3<f64>> {
    if cloud.len() < 20 || boxes_tcp.is_empty() || cell.is_nan() || cell <= 0.0 {
        return Vec::new();
    }
    let Ok(hull) = Mesh::convex_hull(cloud) else {
        return Vec::new();
    };
    let Ok(tree) = icp_slam::PointTree::new(cloud) else {
        return Vec::new();
    };
    sample_surface(&hull, 0.5 * cell)
        .into_iter()
        .filter(|p| tree.nearest(p).1.sqrt() > gap)
        .filter(|p| {
            boxes_tcp
                .iter()
                .any(|c| mission_sim::sensors::inside_corners(p, c, near))
        })
        .collect()
}

/// How a spin scan becomes a reconstruction ([`reconstruct_with`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReconSettings {
    /// Grid cell of the marching tetrahedra, m.
    pub cell: f64,
    /// Voxel size of the thinning before the normals, as a fraction of `cell`.
    pub thin: f64,
    /// Nearest oriented points in the IMLS average.
    pub k: usize,
    /// Gaussian bandwidth of the IMLS weights, as a fraction of `cell`.
    pub bandwidth: f64,
    /// Close the holes under the gripper ([`gripper_hole_fill`]) first.
    pub fill_gripper_holes: bool,
    /// Keep the solid inside the convex hull of the cloud it is made from
    /// ([`pcseg::recon::reconstruct_clipped`] with the hull's faces): across a gap in the
    /// scan the implicit surface no longer bulges past what was scanned, and the hull the
    /// planner's physics uses is never larger than the scan's.
    pub clip_to_scan_hull: bool,
}

impl Default for ReconSettings {
    fn default() -> Self {
        ReconSettings::session9()
    }
}

impl ReconSettings {
    /// The pipeline of sessions 6–9: 0.04 m cell, 0.5-cell thinning, k 10, bandwidth one
    /// cell, hole fill on.
    pub fn session9() -> Self {
        ReconSettings {
            cell: 0.04,
            thin: 0.5,
            k: 10,
            bandwidth: 1.0,
            fill_gripper_holes: true,
            clip_to_scan_hull: false,
        }
    }
}

/// The mission's spin-scan reconstruction with the session-9 settings at `cell`
/// ([`reconstruct_with`]).
///
/// # Errors
/// As [`reconstruct_with`].
pub fn reconstruct(
    cloud: &[Point3<f64>],
    cell: f64,
) -> Result<(Mesh, pcseg::recon::MassProperties), String> {
    reconstruct_with(
        cloud,
        &ReconSettings {
            cell,
            ..ReconSettings::session9()
        },
    )
}

/// The mission's spin-scan reconstruction: voxel thinning, outward k-NN normals,
/// pcseg's IMLS + marching tetrahedra; an open result is an `Err`. The cloud is taken as
/// it is (the hole fill, if any, is the caller's).
///
/// # Errors
/// Too few points, a pcseg error, or a reconstruction that is not watertight.
pub fn reconstruct_with(
    cloud: &[Point3<f64>],
    s: &ReconSettings,
) -> Result<(Mesh, pcseg::recon::MassProperties), String> {
    if cloud.len() < 200 {
        return Err(format!("only {} points in the spin scan", cloud.len()));
    }
    let cell = s.cell;
    let (pts, _) =
        pcseg::filters::voxel_grid(cloud, cell * s.thin, 1).map_err(|e| e.to_string())?;
    let nrm = pcseg::normals::estimate_normals(
        &pts,
        &pcseg::normals::NormalParams {
            neighbourhood: pcseg::normals::Neighbourhood::Knn(16),
            orientation: pcseg::normals::Orientation::Outward,
        },
    )
    .map_err(|e| e.to_string())?;
    let halfspaces = if s.clip_to_scan_hull {
        hull_halfspaces(cloud)?
    } else {
        Vec::new()
    };
    let r = pcseg::recon::reconstruct_clipped(
        &pts,
        &nrm.normals,
        &pcseg::recon::ReconParams {
            cell,
            k: s.k,
            bandwidth: cell * s.bandwidth,
        },
        &halfspaces,
    )
    .map_err(|e| e.to_string())?;
    if !r.watertight {
        return Err(format!(
            "reconstruction of {} points is not watertight",
            pts.len()
        ));
    }
    let mp = pcseg::recon::mass_properties(&r.mesh, DENSITY).map_err(|e| e.to_string())?;
    let mesh = Mesh::new(r.mesh.vertices, r.mesh.triangles).map_err(|e| e.to_string())?;
    Ok((mesh, mp))
}

/// An axis-aligned box as its (lowest, highest) corners.
pub type AxisBox = (Point3<f64>, Point3<f64>);

/// How much of a planned pose's support rests on unmeasured surface (session 14).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupportCheck {
    /// Samples (2 cm apart) of the stone's convex hull, the solid the planner simulates.
    pub samples: usize,
    /// Of them, the ones within `touch` of the terrain map or a placed stone's hull.
    pub contact: usize,
    /// Of the contact samples, the ones farther than `measured_radius` from every
    /// measured point.
    pub unmeasured: usize,
}

impl SupportCheck {
    /// `unmeasured / contact` (0 without contact).
    pub fn unmeasured_fraction(&self) -> f64 {
        if self.contact == 0 {
            0.0
        } else {
            self.unmeasured as f64 / self.contact as f64
        }
    }
}

/// Where a stone planned at `t_world_stone` touches its support (the terrain map and the
/// placed stones of `as_built`), is that surface measured? `mesh` is the planner's mesh of
/// the stone and `measured` the spin-scan points, both in the model frame. A contact
/// sample farther than `measured_radius` from every measured point lies on what the
/// reconstruction assumed: the hole fill under the jaws or the clip across an unseen
/// bottom, where the true stone can reach farther (session 14, dev dumps of seeds 4–6: at
/// the plans whose true stone sank into the map, it reached 6–19 cm past the
/// reconstruction under the jaws but at most 2.5 cm past it across the unseen bottom).
/// With `region = Some((boxes, near))` (axis-aligned boxes in the model frame, e.g. the
/// gripper's) only unmeasured samples within `near` of a box are counted as unmeasured.
/// Only the robot's own data is read.
///
/// # Errors
/// No convex hull of `mesh`, or no measured points.
pub fn unmeasured_support(
    mesh: &[Point3<f64>],
    measured: &[Point3<f64>],
    t_world_stone: &Isometry3<f64>,
    as_built: &AsBuilt,
    touch: f64,
    measured_radius: f64,
    region: Option<(&[AxisBox], f64)>,
) -> Result<SupportCheck, String> {
    let hull = Mesh::convex_hull(mesh).map_err(|e| format!("stone hull: {e}"))?;
    let tree = icp_slam::PointTree::new(measured).map_err(|e| format!("measured points: {e}"))?;
    let placed = placed_hull_halfspaces(as_built);
    let outside = |planes: &[(Vector3<f64>, f64)], p: &Point3<f64>| {
        planes
            .iter()
            .map(|(n, d)| n.dot(&p.coords) - d)
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let samples = sample_surface(&hull, 0.02);
    let mut check = SupportCheck {
        samples: samples.len(),
        contact: 0,
        unmeasured: 0,
    };
    for p in &samples {
        let w = t_world_stone * p;
        let on_ground = w.z - as_built.terrain.height_at(w.x, w.y) < touch;
        if !(on_ground || placed.iter().any(|pl| outside(pl, &w) < touch)) {
            continue;
        }
        check.contact += 1;
        let in_region = region.is_none_or(|(boxes, near)| {
            boxes
                .iter()
                .any(|(lo, hi)| (0..3).all(|k| p[k] >= lo[k] - near && p[k] <= hi[k] + near))
        });
        if in_region && tree.nearest(p).1.sqrt() > measured_radius {
            check.unmeasured += 1;
        }
    }
    Ok(check)
}

/// The half-spaces of each placed stone's convex hull in the world frame (stones whose
/// hull fails are left out): the solids the planner's physics simulates for the as-built
/// wall.
pub fn placed_hull_halfspaces(as_built: &AsBuilt) -> Vec<Vec<(Vector3<f64>, f64)>> {
    as_built
        .placed
        .iter()
        .filter_map(|p| {
            let w: Vec<Point3<f64>> = p
                .stone
                .mesh()
                .vertices
                .iter()
                .map(|v| p.t_world_stone * v)
                .collect();
            hull_halfspaces(&w).ok()
        })
        .collect()
}

/// The faces of the convex hull of `cloud` as half-spaces `(n, d)` (`n · x ≤ d` inside,
/// `n` unit and outward); degenerate faces are skipped.
///
/// # Errors
/// A cloud without a hull (fewer than 4 points, flat, or non-finite).
pub fn hull_halfspaces(cloud: &[Point3<f64>]) -> Result<Vec<(Vector3<f64>, f64)>, String> {
    let hull = Mesh::convex_hull(cloud).map_err(|e| format!("scan hull: {e}"))?;
    Ok(hull
        .triangles
        .iter()
        .filter_map(|t| {
            let [a, b, c] = t.map(|i| hull.vertices[i as usize]);
            let n = (b - a).cross(&(c - a)).try_normalize(1e-15)?;
            Some((n, n.dot(&a.coords)))
        })
        .collect())
}
