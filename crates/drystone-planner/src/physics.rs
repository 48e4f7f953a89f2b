//! Small helpers around rapier: worlds with z-up gravity, stone bodies from meshes, and
//! contact extraction in nalgebra types.

use nalgebra::{Isometry3, Point3, Vector3};
use rapier3d_f64::math::Vector;
use rapier3d_f64::parry::mass_properties::MassProperties as RapierMass;
use rapier3d_f64::prelude::{
    ColliderBuilder, ColliderHandle, PhysicsWorld, RigidBodyBuilder, RigidBodyHandle,
    RigidBodyType, SharedShape,
};

use crate::convert::{iso_to_glam, pt_from_glam, pt_to_glam, vec_from_glam};
use crate::error::{PlannerError, Result};
use crate::mesh::{MassProperties, StoneMesh};

/// A stone ready for simulation: convex collision shape and mass properties, both in
/// the stone's centre-of-mass frame.
#[derive(Clone)]
pub(crate) struct PhysStone {
    pub shape: SharedShape,
    pub mass: MassProperties,
}

impl PhysStone {
    /// Convex hull of a mesh whose origin is at its centre of mass.
    pub fn new(mesh: &StoneMesh, mass: MassProperties) -> Result<Self> {
        let pts: Vec<Vector> = mesh.vertices.iter().map(pt_to_glam).collect();
        let shape = SharedShape::convex_hull(&pts).ok_or_else(|| PlannerError::InvalidMesh {
            what: "stone mesh".into(),
            reason: "convex hull is degenerate (flat or too few points)".into(),
        })?;
        Ok(Self { shape, mass })
    }
}

/// A world with gravity −z and the given time step.
pub(crate) fn new_world(dt: f64) -> PhysicsWorld {
    let mut w = PhysicsWorld::new();
    w.gravity = Vector::new(0.0, 0.0, -9.81);
    w.integration_parameters.dt = dt;
    // Manifold points (and their gaps) must be fresh every step: contacts are read back.
    w.integration_parameters.contact_recycling = false;
    w
}

/// Fixed ground slab whose top face is the plane z = `z_top`.
pub(crate) fn add_ground(w: &mut PhysicsWorld, z_top: f64, friction: f64) -> ColliderHandle {
    let (_, c) = w.insert(
        RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, z_top - 0.5)),
        ColliderBuilder::cuboid(50.0, 50.0, 0.5).friction(friction),
    );
    c
}

/// Adds a stone at `pose` (pose of its centre-of-mass frame in the world).
pub(crate) fn add_stone(
    w: &mut PhysicsWorld,
    s: &PhysStone,
    pose: &Isometry3<f64>,
    body_type: RigidBodyType,
    friction: f64,
) -> (RigidBodyHandle, ColliderHandle) {
    let mp = RapierMass::with_inertia_matrix(
        Vector::ZERO,
        s.mass.mass,
        rapier3d_f64::math::Matrix::from_cols_array(&[
            s.mass.inertia_com[(0, 0)],
            s.mass.inertia_com[(1, 0)],
            s.mass.inertia_com[(2, 0)],
            s.mass.inertia_com[(0, 1)],
            s.mass.inertia_com[(1, 1)],
            s.mass.inertia_com[(2, 1)],
            s.mass.inertia_com[(0, 2)],
            s.mass.inertia_com[(1, 2)],
            s.mass.inertia_com[(2, 2)],
        ]),
    );
    let body = RigidBodyBuilder::new(body_type).pose(iso_to_glam(pose));
    let coll = ColliderBuilder::new(s.shape.clone())
        .friction(friction)
        .mass_properties(mp);
    w.insert(body, coll)
}

/// A contact point in world coordinates with its normal pointing from the first collider
/// into the second, and the signed gap (negative = penetration).
#[derive(Debug, Clone, Copy)]
pub(crate) struct WorldContact {
    pub point: Point3<f64>,
    pub normal: Vector3<f64>,
    #[allow(dead_code)]
    pub dist: f64,
}

/// Contact points between `c1` and `c2` with gap ≤ `max_gap` (normal from `c1` into `c2`).
pub(crate) fn contacts_between(
    w: &PhysicsWorld,
    c1: ColliderHandle,
    c2: ColliderHandle,
    max_gap: f64,
) -> Vec<WorldContact> {
    let mut out = Vec::new();
    let Some(pair) = w.contact_pair(c1, c2) else {
        return out;
    };
    let (Some(col1), Some(col2)) = (
        w.colliders.get(pair.collider1),
        w.colliders.get(pair.collider2),
    ) else {
        return out;
    };
    let flip = pair.collider1 != c1;
    for m in pair.manifolds() {
        let n = vec_from_glam(col1.position().rotation * m.local_n1);
        for p in &m.points {
            if p.dist > max_gap {
                continue;
            }
            let a = pt_from_glam(col1.position().transform_point(p.local_p1));
            let b = pt_from_glam(col2.position().transform_point(p.local_p2));
            out.push(WorldContact {
                point: nalgebra::center(&a, &b),
                normal: if flip { -n } else { n },
                dist: p.dist,
            });
        }
    }
    out
}
