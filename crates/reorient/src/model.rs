//! Immutable descriptions: object, ground, gripper geometry and grasps.

use std::collections::HashMap;

use nalgebra::{Isometry3, Point3, Unit, UnitQuaternion, Vector3};
use parry3d_f64::mass_properties::MassProperties;
use parry3d_f64::shape::{ConvexPolyhedron, SharedShape, TriMesh, TriMeshFlags};
use parry3d_f64::transformation::vhacd::VHACDParameters;

use crate::convert::{g2p, g2v, p2g};
use crate::error::ReorientError;

/// How the object's collision shape is approximated in the physics simulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CollisionApprox {
    /// One convex hull of all mesh vertices (fast; fills concavities).
    ConvexHull,
    /// V-HACD convex decomposition with the given voxel resolution (slower to build).
    ConvexDecomposition {
        /// Voxel resolution of the decomposition (parry default 64).
        resolution: u32,
    },
}

/// A rigid object: closed outward-oriented triangle mesh with uniform density.
///
/// The object frame is the mesh frame. Mass, centre of mass and inertia come from the
/// mesh itself (not from the physics approximation).
#[derive(Clone)]
pub struct ObjectModel {
    vertices: Vec<Point3<f64>>,
    triangles: Vec<[u32; 3]>,
    density: f64,
    mass_props: MassProperties,
    volume: f64,
    physics_shape: SharedShape,
    query_mesh: TriMesh,
    radius: f64,
    samples: Vec<Point3<f64>>,
    hull_points: Vec<Point3<f64>>,
    query_hull: Option<ConvexPolyhedron>,
}

impl std::fmt::Debug for ObjectModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ObjectModel")
            .field("vertices", &self.vertices.len())
            .field("triangles", &self.triangles.len())
            .field("mass", &self.mass())
            .field("volume", &self.volume)
            .finish()
    }
}

impl ObjectModel {
    /// Builds an object model and checks the mesh: finite, indices in range, no degenerate
    /// index triples, every edge shared by exactly two triangles with opposite orientation
    /// (closed, consistently oriented), positive enclosed volume (outward orientation).
    pub fn new(
        vertices: Vec<Point3<f64>>,
        triangles: Vec<[u32; 3]>,
        density: f64,
        approx: CollisionApprox,
    ) -> Result<Self, ReorientError> {
        crate::error::check_positive("density", density)?;
        if vertices.len() < 4 || triangles.len() < 4 {
            return Err(ReorientError::BadMesh(format!(
                "needs at least 4 vertices and 4 triangles, got {} and {}",
                vertices.len(),
                triangles.len()
            )));
        }
        if let Some(i) = vertices
            .iter()
            .position(|p| !p.coords.iter().all(|c| c.is_finite()))
        {
            return Err(ReorientError::BadMesh(format!("vertex {i} is not finite")));
        }
        let n = vertices.len() as u32;
        let mut edges: HashMap<(u32, u32), u32> = HashMap::with_capacity(triangles.len() * 3);
        for (ti, t) in triangles.iter().enumerate() {
            if t.iter().any(|&i| i >= n) {
                return Err(ReorientError::BadMesh(format!(
                    "triangle {ti} has a vertex index >= {n}"
                )));
            }
            if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                return Err(ReorientError::BadMesh(format!(
                    "triangle {ti} repeats a vertex"
                )));
            }
            for k in 0..3 {
                *edges.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
            }
        }
        for (&(a, b), &c) in &edges {
            if c != 1 || edges.get(&(b, a)) != Some(&1) {
                return Err(ReorientError::BadMesh(format!(
                    "edge ({a}, {b}) is not shared by exactly two oppositely oriented triangles (mesh not watertight or not consistently oriented)"
                )));
            }
        }
        let gv: Vec<_> = vertices.iter().map(p2g).collect();
        let mass_props = MassProperties::from_trimesh(density, &gv, &triangles);
        let volume = signed_volume(&vertices, &triangles);
        let scale = bounding_radius(&vertices, &vertices[0]).max(1e-9);
        if volume.is_nan() || volume <= 1e-9 * scale.powi(3) {
            return Err(ReorientError::ZeroVolume { volume });
        }
        let physics_shape = match approx {
            CollisionApprox::ConvexHull => SharedShape::convex_hull(&gv)
                .ok_or_else(|| ReorientError::BadMesh("convex hull failed (flat mesh?)".into()))?,
            CollisionApprox::ConvexDecomposition { resolution } => {
                let params = VHACDParameters {
                    resolution: resolution.max(8),
                    ..Default::default()
                };
                SharedShape::convex_decomposition_with_params(&gv, &triangles, &params)
            }
        };
        let query_mesh = TriMesh::with_flags(gv, triangles.clone(), TriMeshFlags::ORIENTED)
            .map_err(|e| ReorientError::BadMesh(format!("parry TriMesh: {e:?}")))?;
        let com = g2p(mass_props.local_com);
        let radius = bounding_radius(&vertices, &com);
        let samples = surface_samples(&vertices, &triangles, 2500);
        let hull_points = {
            let (hv, _) = parry3d_f64::transformation::convex_hull(&gv_hull(&vertices));
            hv.into_iter().map(g2p).collect::<Vec<Point3<f64>>>()
        };
        let query_hull =
            ConvexPolyhedron::from_convex_hull(&hull_points.iter().map(p2g).collect::<Vec<_>>());
        Ok(Self {
            vertices,
            triangles,
            density,
            mass_props,
            volume,
            physics_shape,
            query_mesh,
            radius,
            samples,
            hull_points,
            query_hull,
        })
    }

    /// Mesh vertices in the object frame.
    pub fn vertices(&self) -> &[Point3<f64>] {
        &self.vertices
    }
    /// Mesh triangles (outward counter-clockwise).
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }
    /// Density in kg/m³.
    pub fn density(&self) -> f64 {
        self.density
    }
    /// Enclosed volume in m³.
    pub fn volume(&self) -> f64 {
        self.volume
    }
    /// Mass in kg (volume × density).
    pub fn mass(&self) -> f64 {
        self.volume * self.density
    }
    /// Centre of mass in the object frame.
    pub fn com(&self) -> Point3<f64> {
        g2p(self.mass_props.local_com)
    }
    /// Largest distance of a vertex from the centre of mass.
    pub fn radius(&self) -> f64 {
        self.radius
    }
    /// Principal moments of inertia about the centre of mass (kg m²).
    pub fn principal_inertia(&self) -> Vector3<f64> {
        g2v(self.mass_props.principal_inertia())
    }
    pub(crate) fn mass_properties(&self) -> MassProperties {
        self.mass_props
    }
    pub(crate) fn physics_shape(&self) -> &SharedShape {
        &self.physics_shape
    }
    /// Deterministic area-weighted points on the surface (object frame).
    pub fn surface_samples(&self) -> &[Point3<f64>] {
        &self.samples
    }
    /// Vertices of the mesh's convex hull (object frame): the only points that can touch
    /// a convex ground piece first.
    pub(crate) fn hull_points(&self) -> &[Point3<f64>] {
        &self.hull_points
    }
    pub(crate) fn query_mesh(&self) -> &TriMesh {
        &self.query_mesh
    }
    /// The mesh's convex hull as a parry shape (a cheap lower bound for mesh distances).
    pub(crate) fn query_hull(&self) -> Option<&ConvexPolyhedron> {
        self.query_hull.as_ref()
    }
    /// Lowest world height of the mesh at pose `t_world_object`.
    pub fn lowest_height(&self, t_world_object: &Isometry3<f64>) -> f64 {
        self.vertices
            .iter()
            .map(|p| (t_world_object * p).z)
            .fold(f64::INFINITY, f64::min)
    }
}

/// About `n` points on the surface: each triangle gets a share proportional to its area,
/// placed on a fixed low-discrepancy pattern (deterministic, no RNG).
fn surface_samples(v: &[Point3<f64>], t: &[[u32; 3]], n: usize) -> Vec<Point3<f64>> {
    let area = |t: &[u32; 3]| {
        let (a, b, c) = (v[t[0] as usize], v[t[1] as usize], v[t[2] as usize]);
        0.5 * (b - a).cross(&(c - a)).norm()
    };
    let total: f64 = t.iter().map(area).sum();
    let mut out = Vec::with_capacity(n + t.len());
    let mut carry = 0.0;
    let mut k = 0u64;
    for tri in t {
        carry += area(tri) / total.max(1e-300) * n as f64;
        let (a, b, c) = (v[tri[0] as usize], v[tri[1] as usize], v[tri[2] as usize]);
        while carry >= 1.0 {
            carry -= 1.0;
            k += 1;
            // R2 sequence folded into the triangle
            let mut r1 = (0.5 + 0.754_877_666_246_693 * k as f64).fract();
            let mut r2 = (0.5 + 0.569_840_290_998_053 * k as f64).fract();
            if r1 + r2 > 1.0 {
                r1 = 1.0 - r1;
                r2 = 1.0 - r2;
            }
            out.push(a + (b - a) * r1 + (c - a) * r2);
        }
    }
    out
}

fn signed_volume(v: &[Point3<f64>], t: &[[u32; 3]]) -> f64 {
    t.iter()
        .map(|t| {
            let (a, b, c) = (
                v[t[0] as usize].coords,
                v[t[1] as usize].coords,
                v[t[2] as usize].coords,
            );
            a.dot(&b.cross(&c)) / 6.0
        })
        .sum()
}

fn gv_hull(v: &[Point3<f64>]) -> Vec<parry3d_f64::math::Vector> {
    v.iter().map(p2g).collect()
}

fn bounding_radius(v: &[Point3<f64>], c: &Point3<f64>) -> f64 {
    v.iter().map(|p| (p - c).norm()).fold(0.0, f64::max)
}

/// The ground the object rests on.
#[derive(Debug, Clone)]
pub enum Ground {
    /// Horizontal plane `z = height`.
    Flat {
        /// Height of the plane (m).
        height: f64,
    },
    /// Arbitrary mapped terrain as a triangle mesh in the world frame (used for settling).
    Mesh {
        /// Vertices (world frame).
        vertices: Vec<Point3<f64>>,
        /// Triangles.
        triangles: Vec<[u32; 3]>,
    },
    /// Solid ground made of half-spaces and convex blocks (world frame), e.g. a flipping
    /// bed ([`crate::FlipBed::solid_world`]); the same pieces serve settling and the
    /// gripper-vs-ground checks.
    Solid(crate::bed::SolidGround),
}

impl Default for Ground {
    fn default() -> Self {
        Ground::Flat { height: 0.0 }
    }
}

impl Ground {
    pub(crate) fn validate(&self) -> Result<(), ReorientError> {
        match self {
            Ground::Flat { height } if !height.is_finite() => Err(ReorientError::BadGround(
                "flat ground height is not finite".into(),
            )),
            Ground::Mesh {
                vertices,
                triangles,
            } => {
                if vertices.len() < 3 || triangles.is_empty() {
                    return Err(ReorientError::BadGround("mesh ground is empty".into()));
                }
                if vertices
                    .iter()
                    .any(|p| !p.coords.iter().all(|c| c.is_finite()))
                {
                    return Err(ReorientError::BadGround(
                        "mesh ground has a non-finite vertex".into(),
                    ));
                }
                if triangles
                    .iter()
                    .flatten()
                    .any(|&i| i as usize >= vertices.len())
                {
                    return Err(ReorientError::BadGround(
                        "mesh ground index out of range".into(),
                    ));
                }
                Ok(())
            }
            Ground::Solid(g) => g.validate(),
            _ => Ok(()),
        }
    }
}

/// An oriented plane `{x : normal · x = offset}`; the free side is `normal · x ≥ offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Unit normal pointing to the free side.
    pub normal: Unit<Vector3<f64>>,
    /// Offset along the normal.
    pub offset: f64,
}

impl Plane {
    /// Signed distance of `p` to the plane (positive on the free side).
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        self.normal.dot(&p.coords) - self.offset
    }
    /// The same plane expressed in another frame: `t_b_a` maps frame a (this plane) to b.
    pub fn transformed(&self, t_b_a: &Isometry3<f64>) -> Plane {
        let n = Unit::new_unchecked(t_b_a.rotation * self.normal.into_inner());
        let p = t_b_a * Point3::from(self.normal.into_inner() * self.offset);
        Plane {
            normal: n,
            offset: n.dot(&p.coords),
        }
    }
    /// The horizontal world plane `z = height`.
    pub fn horizontal(height: f64) -> Plane {
        Plane {
            normal: Vector3::z_axis(),
            offset: height,
        }
    }
}

/// One gripper jaw: a few convex polyhedra (e.g. a straight root and an inward-bent tip)
/// rotating together about a hinge.
#[derive(Debug, Clone, PartialEq)]
pub struct Jaw {
    /// Each part's convex-hull vertices in the TCP frame, with the gripper fully closed.
    pub parts: Vec<Vec<Point3<f64>>>,
    /// A point on the hinge axis (TCP frame).
    pub hinge: Point3<f64>,
    /// Hinge axis (TCP frame); a positive rotation about it opens the jaw.
    pub axis: Unit<Vector3<f64>>,
}

/// Polyhedral gripper model as plain data (the mission adapts its own description).
///
/// TCP frame convention: `z` is the approach direction (from the palm towards the object),
/// the jaws close along `x`, the hinge axes are parallel to `y`; the jaws move in the
/// TCP `x`–`z` plane. The *opening* is the angle (rad) each jaw is rotated away from the
/// closed configuration about its hinge.
#[derive(Debug, Clone, PartialEq)]
pub struct GripperGeometry {
    /// Palm convex hull vertices in the TCP frame.
    pub palm: Vec<Point3<f64>>,
    /// The two jaws.
    pub jaws: [Jaw; 2],
    /// Largest opening angle per jaw (rad).
    pub max_opening: f64,
}

impl GripperGeometry {
    /// An approximation of a large excavator stone gripper (HEAP-sized): 0.8 × 0.5 × 0.4 m
    /// palm, two 1.3 m jaws 0.45 m wide (straight root, inward-bent tip), up to 0.8 rad per
    /// jaw (≈ 2.4 m tip span).
    /// Dimensions are illustrative, not measured from the real tool.
    pub fn heap_like() -> Self {
        let bx = |x0: f64, x1: f64, y: f64, z0: f64, z1: f64| -> Vec<Point3<f64>> {
            let mut v = Vec::with_capacity(8);
            for &x in &[x0, x1] {
                for &yy in &[-y, y] {
                    for &z in &[z0, z1] {
                        v.push(Point3::new(x, yy, z));
                    }
                }
            }
            v
        };
        let jaw = |s: f64| -> Jaw {
            // closed jaw: a straight 0.85 m root from the hinge at x = ±0.4, then a tip bent
            // inwards to x = ±0.03 at 1.3 m ahead (like the tines of a stone grab)
            let w = 0.225;
            let quad = |x0: f64, x1: f64, z0: f64, x2: f64, x3: f64, z1: f64| {
                vec![
                    Point3::new(s * x0, -w, z0),
                    Point3::new(s * x0, w, z0),
                    Point3::new(s * x1, -w, z0),
                    Point3::new(s * x1, w, z0),
                    Point3::new(s * x2, -w, z1),
                    Point3::new(s * x2, w, z1),
                    Point3::new(s * x3, -w, z1),
                    Point3::new(s * x3, w, z1),
                ]
            };
            Jaw {
                parts: vec![
                    quad(0.35, 0.45, 0.0, 0.33, 0.43, 0.85),
                    quad(0.33, 0.43, 0.85, 0.03, 0.11, 1.3),
                ],
                hinge: Point3::new(s * 0.4, 0.0, 0.0),
                axis: Unit::new_normalize(Vector3::new(0.0, s, 0.0)),
            }
        };
        GripperGeometry {
            palm: bx(-0.4, 0.4, 0.25, -0.4, 0.0),
            jaws: [jaw(1.0), jaw(-1.0)],
            max_opening: 0.8,
        }
    }

    /// Checks that every polyhedron has ≥ 4 finite vertices and the opening range is valid.
    pub fn validate(&self) -> Result<(), ReorientError> {
        if !(self.max_opening.is_finite() && self.max_opening > 0.0 && self.max_opening < 3.0) {
            return Err(ReorientError::BadGripper(format!(
                "max_opening {} must be in (0, 3) rad",
                self.max_opening
            )));
        }
        if self.jaws.iter().any(|j| j.parts.is_empty()) {
            return Err(ReorientError::BadGripper("a jaw has no parts".into()));
        }
        let mut all: Vec<(String, &Vec<Point3<f64>>)> = vec![("palm".into(), &self.palm)];
        for (i, j) in self.jaws.iter().enumerate() {
            for (k, p) in j.parts.iter().enumerate() {
                all.push((format!("jaw {i} part {k}"), p));
            }
        }
        for (name, v) in all {
            if v.len() < 4 || v.iter().any(|p| !p.coords.iter().all(|c| c.is_finite())) {
                return Err(ReorientError::BadGripper(format!(
                    "{name} needs >= 4 finite vertices"
                )));
            }
            if ConvexPolyhedron::from_convex_hull(&v.iter().map(p2g).collect::<Vec<_>>()).is_none()
            {
                return Err(ReorientError::BadGripper(format!("{name} is flat")));
            }
        }
        Ok(())
    }

    /// Parts of jaw `i` at `opening` (TCP frame vertex lists).
    pub fn jaw_parts(&self, i: usize, opening: f64) -> Vec<Vec<Point3<f64>>> {
        let j = &self.jaws[i];
        let r = UnitQuaternion::from_axis_angle(&j.axis, opening);
        j.parts
            .iter()
            .map(|part| part.iter().map(|p| j.hinge + r * (p - j.hinge)).collect())
            .collect()
    }

    /// All polyhedra at `opening` with their owner (`None` = palm, `Some(i)` = jaw i), as
    /// vertex lists in the TCP frame.
    pub fn polyhedra(&self, opening: f64) -> Vec<(Option<usize>, Vec<Point3<f64>>)> {
        let mut v = vec![(None, self.palm.clone())];
        for i in 0..2 {
            v.extend(self.jaw_parts(i, opening).into_iter().map(|p| (Some(i), p)));
        }
        v
    }

    /// Largest |y| (half thickness across the jaw plane) of any jaw vertex.
    pub fn jaw_half_width(&self) -> f64 {
        self.jaws
            .iter()
            .flat_map(|j| j.parts.iter().flatten())
            .map(|p| p.y.abs())
            .fold(0.0, f64::max)
    }
}

/// A grasp: TCP pose in the object frame and the jaw opening at contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grasp {
    /// Pose of the TCP in the object frame (`z` = approach direction).
    pub t_object_tcp: Isometry3<f64>,
    /// Opening angle per jaw at contact (rad).
    pub opening: f64,
}

impl Grasp {
    /// Approach direction in the object frame.
    pub fn approach(&self) -> Unit<Vector3<f64>> {
        Unit::new_unchecked(self.t_object_tcp.rotation * Vector3::z())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::cuboid as box_mesh;

    #[test]
    fn box_mass_properties() {
        let (mut v, t) = box_mesh(Vector3::new(1.0, 0.5, 0.25));
        for p in &mut v {
            p.x += 0.3;
        }
        let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
        assert!((m.volume() - 1.0).abs() < 1e-9);
        assert!((m.mass() - 2700.0).abs() < 1e-6);
        assert!((m.com() - Point3::new(0.3, 0.0, 0.0)).norm() < 1e-9);
    }

    #[test]
    fn open_and_inverted_meshes_rejected() {
        let (v, mut t) = box_mesh(Vector3::new(1.0, 1.0, 1.0));
        t.pop();
        assert!(matches!(
            ObjectModel::new(v.clone(), t, 1.0, CollisionApprox::ConvexHull),
            Err(ReorientError::BadMesh(_))
        ));
        let (_, t2) = box_mesh(Vector3::new(1.0, 1.0, 1.0));
        let inv: Vec<_> = t2.iter().map(|t| [t[0], t[2], t[1]]).collect();
        assert!(matches!(
            ObjectModel::new(v.clone(), inv, 1.0, CollisionApprox::ConvexHull),
            Err(ReorientError::ZeroVolume { .. })
        ));
        let mut vn = v;
        vn[0].x = f64::NAN;
        assert!(ObjectModel::new(vn, t2, 1.0, CollisionApprox::ConvexHull).is_err());
    }

    #[test]
    fn jaws_open_outwards() {
        let g = GripperGeometry::heap_like();
        g.validate().unwrap();
        let tip0 = |q: f64| g.jaw_parts(0, q)[1][4].x;
        let tip1 = |q: f64| g.jaw_parts(1, q)[1][4].x;
        assert!(tip0(0.5) > tip0(0.0) + 0.3);
        assert!(tip1(0.5) < tip1(0.0) - 0.3);
    }

    #[test]
    fn plane_transform() {
        let p = Plane::horizontal(1.0);
        let t = Isometry3::new(Vector3::new(0.0, 0.0, 2.0), Vector3::new(0.0, 0.0, 0.0));
        let q = p.transformed(&t);
        assert!((q.offset - 3.0).abs() < 1e-12);
        assert!(q.signed_distance(&Point3::new(5.0, 1.0, 3.5)) > 0.0);
    }
}
