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

    /// The same stone with its collision shape simplified (session 34): the convex hull of
    /// the fewest vertices [`tolerance_hull`] keeps, so that no vertex of the current shape
    /// lies more than `tol` (m) outside any face plane of the new one. The new shape lies
    /// inside the old one; the mass properties are unchanged. GJK and the contact manifold
    /// scan every vertex and face of a convex polyhedron, so the step time falls with them.
    pub fn simplified(&self, tol: f64) -> Result<Self> {
        let bad = |reason: &str| PlannerError::InvalidMesh {
            what: "stone physics shape".into(),
            reason: reason.into(),
        };
        if !(tol.is_finite() && tol >= 0.0) {
            return Err(PlannerError::InvalidConfig {
                field: "physics_hull_tolerance",
                value: tol.to_string(),
                reason: "must be finite and >= 0",
            });
        }
        let poly = self
            .shape
            .as_convex_polyhedron()
            .ok_or_else(|| bad("not a convex polyhedron"))?;
        let pts: Vec<Point3<f64>> = poly.points().iter().copied().map(pt_from_glam).collect();
        let kept = tolerance_hull(&pts, tol).ok_or_else(|| bad("degenerate hull"))?;
        let glam: Vec<Vector> = kept.iter().map(pt_to_glam).collect();
        let shape = SharedShape::convex_hull(&glam).ok_or_else(|| bad("degenerate hull"))?;
        Ok(Self {
            shape,
            mass: self.mass,
        })
    }
}

/// A subset of `pts` whose convex hull leaves no point of `pts` more than `tol` outside
/// any of its face planes (greedy, in the manner of quickhull with a tolerance): it starts
/// from the extreme points of 26 directions and adds, per face of the current hull, the
/// point farthest outside it, until none is farther than `tol`. Deterministic (ties go to
/// the lower index). `None` if `pts` span no volume.
pub(crate) fn tolerance_hull(pts: &[Point3<f64>], tol: f64) -> Option<Vec<Point3<f64>>> {
    if pts.len() < 4 {
        return None;
    }
    let mut keep = vec![false; pts.len()];
    for dx in -1i32..=1 {
        for dy in -1i32..=1 {
            for dz in -1i32..=1 {
                if (dx, dy, dz) == (0, 0, 0) {
                    continue;
                }
                let d = Vector3::new(dx as f64, dy as f64, dz as f64);
                let mut best = 0;
                for (i, p) in pts.iter().enumerate() {
                    if p.coords.dot(&d) > pts[best].coords.dot(&d) {
                        best = i;
                    }
                }
                keep[best] = true;
            }
        }
    }
    loop {
        let kept: Vec<Point3<f64>> = (0..pts.len())
            .filter(|&i| keep[i])
            .map(|i| pts[i])
            .collect();
        if kept.len() == pts.len() {
            break;
        }
        let mut added = false;
        for (n, a) in hull_planes(&kept)? {
            let mut best = None;
            let mut best_d = tol;
            for (i, p) in pts.iter().enumerate() {
                let d = n.dot(&(p - a));
                if d > best_d && !keep[i] {
                    best_d = d;
                    best = Some(i);
                }
            }
            if let Some(i) = best {
                keep[i] = true;
                added = true;
            }
        }
        if !added {
            break;
        }
    }
    Some(
        pts.iter()
            .zip(&keep)
            .filter(|(_, k)| **k)
            .map(|(p, _)| *p)
            .collect(),
    )
}

/// The face planes of the convex hull of `pts`, each as its outward unit normal and a
/// point on it (faces of zero area left out); `None` if the hull spans no volume.
fn hull_planes(pts: &[Point3<f64>]) -> Option<Vec<(Vector3<f64>, Point3<f64>)>> {
    let glam: Vec<Vector> = pts.iter().map(pt_to_glam).collect();
    let (v, t) = rapier3d_f64::parry::transformation::convex_hull(&glam);
    if t.len() < 4 {
        return None;
    }
    let v: Vec<Point3<f64>> = v.iter().copied().map(pt_from_glam).collect();
    let centre = v.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / v.len() as f64;
    Some(
        t.iter()
            .filter_map(|tri| {
                let [a, b, c] = tri.map(|i| v[i as usize]);
                let n = (b - a).cross(&(c - a));
                let len = n.norm();
                (len >= 1e-15).then(|| {
                    let n = n / len;
                    (
                        if n.dot(&(a.coords - centre)) < 0.0 {
                            -n
                        } else {
                            n
                        },
                        a,
                    )
                })
            })
            .collect(),
    )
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Largest distance of any of `pts` outside a face plane of the hull of `kept`.
    fn worst_outside(pts: &[Point3<f64>], kept: &[Point3<f64>]) -> f64 {
        let mut worst = f64::NEG_INFINITY;
        for (n, a) in hull_planes(kept).unwrap() {
            for p in pts {
                worst = worst.max(n.dot(&(p - a)));
            }
        }
        worst
    }

    /// Points on an ellipsoid (semi-axes 0.5, 0.35, 0.25 m), a Fibonacci lattice.
    fn ellipsoid(n: usize) -> Vec<Point3<f64>> {
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        (0..n)
            .map(|k| {
                let z = 1.0 - 2.0 * (k as f64 + 0.5) / n as f64;
                let r = (1.0 - z * z).sqrt();
                let a = golden * k as f64;
                Point3::new(0.5 * r * a.cos(), 0.35 * r * a.sin(), 0.25 * z)
            })
            .collect()
    }

    #[test]
    fn tolerance_hull_keeps_every_point_within_tolerance() {
        let pts = ellipsoid(2000);
        for tol in [0.001, 0.003, 0.01] {
            let kept = tolerance_hull(&pts, tol).unwrap();
            let worst = worst_outside(&pts, &kept);
            assert!(worst <= tol + 1e-12, "tol {tol}: worst {worst}");
            eprintln!("tol {tol}: {} of {}", kept.len(), pts.len());
        }
        // a smooth surface needs about 1 / tol vertices (the sagitta of an edge a on a
        // radius R is a² / 8R): a larger tolerance keeps far fewer
        let n1 = tolerance_hull(&pts, 0.001).unwrap().len();
        let n10 = tolerance_hull(&pts, 0.01).unwrap().len();
        assert!(n1 < pts.len() && n1 > 4 * n10, "{n1} vs {n10}");
    }

    #[test]
    fn tolerance_hull_of_a_box_keeps_its_corners() {
        // corners plus points on its faces: the faces' points are on the corners' hull
        let mut pts = Vec::new();
        for &x in &[-0.2, 0.2] {
            for &y in &[-0.1, 0.1] {
                for &z in &[-0.05, 0.05] {
                    pts.push(Point3::new(x, y, z));
                }
            }
        }
        for k in 0..50 {
            let u = k as f64 / 50.0;
            pts.push(Point3::new(-0.2 + 0.4 * u, 0.1, 0.05 - 0.1 * u));
            pts.push(Point3::new(0.2, -0.1 + 0.2 * u, 0.03));
        }
        let kept = tolerance_hull(&pts, 0.0).unwrap();
        assert_eq!(kept.len(), 8, "{kept:?}");
        assert!(tolerance_hull(&pts[..3], 0.0).is_none());
    }

    #[test]
    fn simplified_stone_is_inside_and_keeps_its_mass() {
        let pts: Vec<Vector> = ellipsoid(1500).iter().map(pt_to_glam).collect();
        let shape = SharedShape::convex_hull(&pts).unwrap();
        let mass = MassProperties {
            mass: 300.0,
            volume: 0.11,
            com: Point3::origin(),
            inertia_com: nalgebra::Matrix3::identity() * 10.0,
        };
        let s = PhysStone { shape, mass };
        let t = s.simplified(0.003).unwrap();
        let n0 = s.shape.as_convex_polyhedron().unwrap().points().len();
        let n1 = t.shape.as_convex_polyhedron().unwrap().points().len();
        assert!(n1 * 2 < n0, "{n1} of {n0}");
        assert_eq!(t.mass, s.mass);
        // support distances: never larger; smaller by about the tolerance at most (a face
        // plane moved out by `tol` can reach farther near a vertex: 2 tol as the bound)
        let a = s.shape.as_convex_polyhedron().unwrap();
        let b = t.shape.as_convex_polyhedron().unwrap();
        let sup = |p: &rapier3d_f64::parry::shape::ConvexPolyhedron, d: Vector| {
            p.points().iter().map(|q| q.dot(d)).fold(f64::MIN, f64::max)
        };
        for q in ellipsoid(300) {
            let d = pt_to_glam(&q).normalize();
            let (ha, hb) = (sup(a, d), sup(b, d));
            assert!(hb <= ha + 1e-12 && ha - hb <= 2.0 * 0.003, "{ha} {hb}");
        }
        assert!(s.simplified(-1.0).is_err());
        assert!(s.simplified(f64::NAN).is_err());
    }
}
