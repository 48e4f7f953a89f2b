//! Evaluation of an as-built wall: settling in rapier, outer-face deviation from the
//! target (Fig. 7.8), whole-wall equilibrium margin.

use nalgebra::{Isometry3, Point3};
use rapier3d_f64::prelude::{RigidBodyBuilder, RigidBodyHandle, RigidBodyType};

use super::contacts::{PolyBody, assembly_contacts};
use super::maps::raster_max;
use super::planner::{build_ground, rim_points};
use super::world::{terrain_collider, wall_world};
use super::{AsBuilt, WallConfig, WallTarget};
use crate::convert::iso_from_glam;
use crate::equilibrium::{
    AssemblyStone, Block, Contact, ContactBody, EquilibriumConfig, EquilibriumReport,
    check_equilibrium,
};
use crate::error::{PlannerError, Result};
use crate::physics::{add_stone, contacts_between};

/// Result of [`settle_wall`].
#[derive(Debug, Clone, PartialEq)]
pub struct WallSettle {
    /// Mesh-frame poses after settling, one per placed stone.
    pub poses: Vec<Isometry3<f64>>,
    /// Displacement of each stone's centre of mass (m).
    pub displacement: Vec<f64>,
    /// Largest displacement (m).
    pub max_displacement: f64,
}

/// Simulates all placed stones (dynamic, convex hulls; anchored ones fixed, see
/// [`WallStone::anchored`](crate::wall::WallStone::anchored)) on the terrain (fixed triangle
/// mesh) for `seconds` with `cfg.dt` and `cfg.friction`, and reports where they end up.
///
/// # Errors
/// A degenerate hull or terrain.
pub fn settle_wall(as_built: &AsBuilt, cfg: &WallConfig, seconds: f64) -> Result<WallSettle> {
    settle_wall_tilted(as_built, cfg, seconds, &nalgebra::Vector3::zeros())
}

/// [`settle_wall`] under gravity with a lateral part: g · (`lateral` − e_z), e.g.
/// `lateral` = α · the weakest direction of [`wall_equilibrium`] to test its margin α in
/// rapier (session 12).
///
/// # Errors
/// A degenerate hull or terrain.
pub fn settle_wall_tilted(
    as_built: &AsBuilt,
    cfg: &WallConfig,
    seconds: f64,
    lateral: &nalgebra::Vector3<f64>,
) -> Result<WallSettle> {
    cfg.validate()?;
    let mut world = wall_world(cfg);
    let g = 9.81;
    world.gravity =
        crate::convert::vec_to_glam(&nalgebra::Vector3::new(lateral.x * g, lateral.y * g, -g));
    world.insert(
        RigidBodyBuilder::fixed(),
        terrain_collider(&as_built.terrain, None, cfg.friction, false)?,
    );
    let mut bodies: Vec<RigidBodyHandle> = Vec::new();
    let mut start = Vec::new();
    for p in &as_built.placed {
        let t = p.stone.com_pose(&p.t_world_stone);
        // session 18: an anchored placed stone is a fixed body
        let ty = if p.stone.is_anchored() {
            RigidBodyType::Fixed
        } else {
            RigidBodyType::Dynamic
        };
        bodies.push(add_stone(&mut world, &p.stone.phys, &t, ty, cfg.friction).0);
        start.push(t);
    }
    let steps = (seconds.max(0.0) / cfg.dt).ceil() as usize;
    for _ in 0..steps {
        world.step();
    }
    let mut poses = Vec::new();
    let mut displacement = Vec::new();
    for ((b, t0), p) in bodies.iter().zip(&start).zip(&as_built.placed) {
        let t = world
            .bodies
            .get(*b)
            .map(|bb| iso_from_glam(bb.position()))
            .unwrap_or(*t0);
        displacement.push((t.translation.vector - t0.translation.vector).norm());
        poses.push(p.stone.mesh_pose(&t));
    }
    let max_displacement = displacement.iter().copied().fold(0.0, f64::max);
    Ok(WallSettle {
        poses,
        displacement,
        max_displacement,
    })
}

/// Equilibrium margin of the whole as-built wall, then [`check_equilibrium`]: contacts
/// from the faces of the stones' physics shapes and the terrain map when
/// `cfg.polygon_contacts` (default), else from rapier's narrow phase on the physics
/// shapes and the terrain collider.
///
/// # Errors
/// Degenerate hulls, an empty wall, a failing solver setup.
pub fn wall_equilibrium(as_built: &AsBuilt, cfg: &WallConfig) -> Result<EquilibriumReport> {
    cfg.validate()?;
    let mut world = wall_world(cfg);
    let (_, terrain) = world.insert(
        RigidBodyBuilder::fixed(),
        terrain_collider(&as_built.terrain, None, cfg.friction, false)?,
    );
    let mut colls = Vec::new();
    let mut blocks = Vec::new();
    for p in &as_built.placed {
        let t = p.stone.com_pose(&p.t_world_stone);
        colls.push(
            add_stone(
                &mut world,
                &p.stone.phys,
                &t,
                RigidBodyType::Dynamic,
                cfg.friction,
            )
            .1,
        );
        blocks.push(Block {
            mass: p.stone.mass().mass,
            com: Point3::from(t.translation.vector),
        });
    }
    let eq = EquilibriumConfig {
        friction: cfg.friction,
        ..EquilibriumConfig::default()
    };
    if cfg.polygon_contacts {
        let bodies: Option<Vec<PolyBody>> = as_built
            .placed
            .iter()
            .map(|p| PolyBody::new(&p.stone.phys, &p.stone.com_pose(&p.t_world_stone)))
            .collect();
        if let Some(bodies) = bodies {
            let contacts = assembly_contacts(&as_built.terrain, &bodies, &[], cfg.contact_gap);
            return check_equilibrium(&blocks, &contacts, &eq);
        }
    }
    world.detect_collisions(&(), &());
    let mut contacts = Vec::new();
    for (j, &cj) in colls.iter().enumerate() {
        for c in contacts_between(&world, terrain, cj, cfg.contact_gap) {
            contacts.push(Contact {
                point: c.point,
                normal: c.normal,
                a: ContactBody::Ground,
                b: ContactBody::Block(j),
            });
        }
        for (i, &ci) in colls.iter().enumerate().take(j) {
            for c in contacts_between(&world, ci, cj, cfg.contact_gap) {
                contacts.push(Contact {
                    point: c.point,
                    normal: c.normal,
                    a: ContactBody::Block(i),
                    b: ContactBody::Block(j),
                });
            }
        }
    }
    check_equilibrium(&blocks, &contacts, &eq)
}

/// The as-built stones as [`AssemblyStone`]s (hulls), e.g. for
/// [`crate::equilibrium::assembly_equilibrium`].
pub fn assembly_of(as_built: &AsBuilt) -> Vec<AssemblyStone<'_>> {
    as_built
        .placed
        .iter()
        .map(|p| AssemblyStone {
            mesh: &p.stone.hull,
            mass: p.stone.mass().mass,
            pose: p.stone.com_pose(&p.t_world_stone),
        })
        .collect()
}

/// Distance of the as-built outer surface from one goal face, on a (u, z) grid.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceDeviation {
    /// Goal face index.
    pub face: usize,
    /// Grid spacing (m).
    pub cell: f64,
    /// u of column 0 (m).
    pub u0: f64,
    /// z of row 0 (m).
    pub z0: f64,
    /// Columns.
    pub nu: usize,
    /// Rows.
    pub nz: usize,
    /// Whether the cell lies in the built region (between terrain and the as-built rim
    /// height of its column).
    pub built: Vec<bool>,
    /// Distance of the outermost stone surface behind the cell from the goal face, along
    /// the face normal (> 0 recessed, < 0 protruding); NaN where no stone surface.
    pub distance: Vec<f64>,
    /// Built cells.
    pub built_cells: usize,
    /// Share of built cells with a stone surface within `tolerance` of the goal face.
    pub within_fraction: f64,
    /// Mean |distance| over built cells that have a stone surface (m).
    pub mean_abs_distance: f64,
    /// The tolerance used (m).
    pub tolerance: f64,
}

/// Rasterises the true stone meshes onto goal face `face` (outermost surface per cell)
/// and compares with the goal face over the built region: cells whose column's rim
/// (ground meets face) is above them and whose terrain is below them.
///
/// # Errors
/// A bad face index or config.
pub fn face_deviation(
    target: &WallTarget,
    as_built: &AsBuilt,
    face: usize,
    cell: f64,
    tolerance: f64,
    cfg: &WallConfig,
) -> Result<FaceDeviation> {
    cfg.validate()?;
    let f = target
        .faces
        .get(face)
        .ok_or_else(|| PlannerError::InvalidInput {
            what: "face_deviation".into(),
            reason: format!("face {face} of {}", target.faces.len()),
        })?;
    if !(cell.is_finite() && cell > 0.0 && tolerance.is_finite() && tolerance >= 0.0) {
        return Err(PlannerError::InvalidInput {
            what: "face_deviation".into(),
            reason: format!("cell {cell} / tolerance {tolerance}"),
        });
    }
    let ground = build_ground(target, as_built, cfg)?;
    let rim_cfg = WallConfig {
        rim_spacing: cell,
        ..*cfg
    };
    let rim: Vec<_> = rim_points(target, &ground, &rim_cfg)
        .into_iter()
        .filter(|r| r.face == face)
        .collect();
    let (u0, z0) = (f.u_range.0, f.z_range.0);
    let nu = ((f.u_range.1 - u0) / cell).ceil() as usize + 1;
    let nz = ((f.z_range.1 - z0) / cell).ceil() as usize + 1;
    let mut smax = vec![f64::NEG_INFINITY; nu * nz];
    for p in &as_built.placed {
        let m = p.stone.mesh.transformed(&p.t_world_stone);
        let fc: Vec<Point3<f64>> = m
            .vertices
            .iter()
            .map(|v| {
                Point3::new(
                    f.u_of(v),
                    v.z,
                    f.signed_distance(v).unwrap_or(f64::NEG_INFINITY),
                )
            })
            .collect();
        raster_max(&fc, &m.triangles, u0, z0, cell, nu, nz, &mut smax);
    }
    let mut built = vec![false; nu * nz];
    let mut distance = vec![f64::NAN; nu * nz];
    let (mut n_built, mut n_ok, mut n_hit, mut sum) = (0usize, 0usize, 0usize, 0.0);
    for iu in 0..nu {
        let u = u0 + iu as f64 * cell;
        let Some(r) = rim
            .iter()
            .min_by(|a, b| (a.u - u).abs().total_cmp(&(b.u - u).abs()))
        else {
            continue;
        };
        let Some(p0) = f.point_at(u, f.z_range.0) else {
            continue;
        };
        let zt = as_built.terrain.height_at(p0.x, p0.y);
        for iz in 0..nz {
            let z = z0 + iz as f64 * cell;
            let i = iu + nu * iz;
            if smax[i].is_finite() {
                distance[i] = -smax[i];
            }
            if z > zt + cell && z < r.point.z && r.owner.is_some() {
                built[i] = true;
                n_built += 1;
                if smax[i].is_finite() {
                    n_hit += 1;
                    sum += smax[i].abs();
                    if smax[i].abs() <= tolerance {
                        n_ok += 1;
                    }
                }
            }
        }
    }
    Ok(FaceDeviation {
        face,
        cell,
        u0,
        z0,
        nu,
        nz,
        built,
        distance,
        built_cells: n_built,
        within_fraction: if n_built > 0 {
            n_ok as f64 / n_built as f64
        } else {
            0.0
        },
        mean_abs_distance: if n_hit > 0 { sum / n_hit as f64 } else { 0.0 },
        tolerance,
    })
}
