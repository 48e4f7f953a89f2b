//! The wall target: the default §7.3 prism, a target from a user mesh, and the face grids the
//! report scores.

use crate::MissionError;
use drystone_planner::wall::{SurfaceMesh, WallTarget};
use mission_sim::mesh::Mesh;
use mission_sim::report::ElevationGrid;
use mission_sim::site::{HitTarget, Site};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// Where the wall stands: its frame origin (one end, ground level, on the centre line).
pub fn default_wall_frame(length: f64) -> Isometry3<f64> {
    Isometry3::translation(-0.5 * length, 4.6, 0.0)
}

/// The closed mesh of a straight battered double-faced wall (8 vertices), site frame.
pub fn wall_prism(dims: [f64; 4], t_world_wall: &Isometry3<f64>) -> Mesh {
    let [l, h, b, t] = dims;
    let (b, t) = (b / 2.0, t / 2.0);
    let v = [
        (0.0, -b, 0.0),
        (l, -b, 0.0),
        (l, b, 0.0),
        (0.0, b, 0.0),
        (0.0, -t, h),
        (l, -t, h),
        (l, t, h),
        (0.0, t, h),
    ]
    .map(|(x, y, z)| t_world_wall * Point3::new(x, y, z));
    Mesh::hexahedron(v)
}

/// Turns a closed target mesh into the planner's goal surfaces: the wall axis is the main
/// horizontal direction of the mesh; triangles facing mostly across it are the two outer
/// faces, those facing up the top.
///
/// # Errors
/// An open or non-manifold mesh, or one without two opposed faces and a top.
pub fn target_from_mesh(mesh: &Mesh) -> Result<WallTarget, MissionError> {
    let topo = mesh.topology();
    if !topo.is_closed_oriented_manifold() {
        return Err(MissionError::Input(format!(
            "target mesh is not a closed, oriented surface: {} boundary, {} non-manifold, {} flipped edges",
            topo.boundary_edges, topo.non_manifold_edges, topo.flipped_edges
        )));
    }
    if mesh.signed_volume() <= 0.0 {
        return Err(MissionError::Input(
            "target mesh encloses no volume (inward or flat)".into(),
        ));
    }
    // main horizontal axis of the vertices
    let n = mesh.vertices.len() as f64;
    let c = mesh
        .vertices
        .iter()
        .fold(Vector3::zeros(), |a, p| a + p.coords)
        / n;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in &mesh.vertices {
        let d = p.coords - c;
        sxx += d.x * d.x;
        sxy += d.x * d.y;
        syy += d.y * d.y;
    }
    let ang = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let u = Vector3::new(ang.cos(), ang.sin(), 0.0);
    let v = Vector3::z().cross(&u);
    let mut front = Vec::new();
    let mut back = Vec::new();
    let mut top = Vec::new();
    for t in &mesh.triangles {
        let [a, b, cc] = t.map(|i| mesh.vertices[i as usize]);
        let nrm = (b - a).cross(&(cc - a));
        let Some(nrm) = nrm.try_normalize(1e-12) else {
            continue;
        };
        if nrm.z > 0.7 {
            top.push(*t);
        } else if nrm.z.abs() < 0.7 {
            let h = nrm.dot(&v);
            if h < -0.5 {
                front.push(*t);
            } else if h > 0.5 {
                back.push(*t);
            }
        }
    }
    if front.is_empty() || back.is_empty() || top.is_empty() {
        return Err(MissionError::Input(format!(
            "target mesh needs two opposed outer faces and a top (found {} / {} / {} triangles)",
            front.len(),
            back.len(),
            top.len()
        )));
    }
    let surf = |tris: Vec<[u32; 3]>| {
        SurfaceMesh::new(mesh.vertices.clone(), tris)
            .map_err(|e| MissionError::Input(format!("target surface: {e}")))
    };
    let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), ang);
    let t_world_wall = Isometry3::from_parts(Translation3::from(c), rot);
    WallTarget::from_goal_surfaces(
        &[surf(front)?, surf(back)?],
        &surf(top)?,
        0.05,
        t_world_wall,
    )
    .map_err(|e| MissionError::Input(format!("target: {e}")))
}

// ---------------------------------------------------------------------------------------
// the simulated world (truth) and the robot (knowledge)

pub(crate) fn target_extent(t: &WallTarget) -> (Point3<f64>, Point3<f64>) {
    let mut lo = Point3::from(Vector3::repeat(f64::MAX));
    let mut hi = Point3::from(Vector3::repeat(f64::MIN));
    for f in &t.faces {
        lo = Point3::from(lo.coords.inf(&f.lo.coords));
        hi = Point3::from(hi.coords.sup(&f.hi.coords));
    }
    (lo, hi)
}

/// Samples both goal faces on a (u, z) grid and measures, by ray casts against the site's
/// stones (truth), how far the as-built surface is from the target face.
pub fn face_grids(site: &Site, target: &WallTarget, cell: f64) -> Vec<ElevationGrid> {
    let mut out = Vec::new();
    for f in &target.faces {
        let nx = (((f.u_range.1 - f.u_range.0) / cell).floor() as usize).max(1);
        let nz = (((f.z_range.1 - f.z_range.0) / cell).floor() as usize).max(1);
        let mut values = vec![None; nx * nz];
        for j in 0..nz {
            for i in 0..nx {
                let u = f.u_range.0 + (i as f64 + 0.5) * cell;
                let z = f.z_range.0 + (j as f64 + 0.5) * cell;
                let Some(p) = f.point_at(u, z) else { continue };
                let o = p + f.normal * 1.0;
                if let Ok(Some(h)) = site.raycast_solids(&o, &-f.normal, 1.6)
                    && matches!(h.target, HitTarget::Stone(_))
                {
                    values[j * nx + i] = Some(1.0 - h.distance);
                }
            }
        }
        out.push(ElevationGrid {
            nx,
            nz,
            cell,
            values,
        });
    }
    while out.len() < 2 {
        out.push(ElevationGrid {
            nx: 1,
            nz: 1,
            cell,
            values: vec![None],
        });
    }
    out
}
