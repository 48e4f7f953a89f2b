//! The immutable model: links, joints, coordinates, limits and collision primitives, loaded
//! from URDF.

use std::collections::HashMap;
use std::f64::consts::PI;

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::error::{HeapError, Result};

/// How a joint moves its child link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum JointKind {
    /// Rotation about the axis by the coordinate (rad). URDF `revolute` and `continuous`
    /// (the latter gets limits ±π).
    Revolute,
    /// Translation along the axis by the coordinate (m).
    Prismatic,
    /// No motion.
    Fixed,
}

/// A URDF `<mimic>`: `q_this = multiplier * q[source] + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mimic {
    /// Index of the driving coordinate in the joint vector.
    pub source: usize,
    /// Multiplier.
    pub multiplier: f64,
    /// Offset (rad or m).
    pub offset: f64,
}

/// How a joint's position is obtained from the joint vector `q`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JointDrive {
    /// Fixed joint, no coordinate.
    None,
    /// Independent coordinate `q[index]`.
    Coordinate(usize),
    /// Mimics another coordinate.
    Mimic(Mimic),
}

/// One joint. Joint `k` of [`Model::joints`] connects `parent_link` to link `k + 1`.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// URDF name.
    pub name: String,
    /// Motion type.
    pub kind: JointKind,
    /// Index of the parent link in [`Model::links`].
    pub parent_link: usize,
    /// Index of the child link in [`Model::links`].
    pub child_link: usize,
    /// Pose of the joint frame (= child link frame at zero position) in the parent link frame.
    pub origin: Isometry3<f64>,
    /// Unit axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Lower position limit (rad or m).
    pub lower: f64,
    /// Upper position limit (rad or m).
    pub upper: f64,
    /// Where the position comes from.
    pub drive: JointDrive,
}

/// A collision primitive in a link frame, used by the self-filter and by the gripper geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// Box with these half extents (m) along the primitive's x, y, z.
    Box {
        /// Half extents.
        half_extents: Vector3<f64>,
    },
    /// Cylinder about the primitive's z axis.
    Cylinder {
        /// Radius (m).
        radius: f64,
        /// Half of the length (m).
        half_length: f64,
    },
    /// Sphere.
    Sphere {
        /// Radius (m).
        radius: f64,
    },
}

impl Shape {
    /// Radius of the smallest sphere about the primitive's origin that contains it.
    pub fn bounding_radius(&self) -> f64 {
        match *self {
            Shape::Box { half_extents } => half_extents.norm(),
            Shape::Cylinder {
                radius,
                half_length,
            } => radius.hypot(half_length),
            Shape::Sphere { radius } => radius,
        }
    }
}

/// A named collision primitive attached to a link.
#[derive(Debug, Clone, PartialEq)]
pub struct CollisionShape {
    /// URDF `<collision name>` (or `link/index` when unnamed).
    pub name: String,
    /// Pose of the primitive in the link frame.
    pub origin: Isometry3<f64>,
    /// Geometry.
    pub shape: Shape,
}

/// One rigid link (or fixed frame).
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    /// URDF name.
    pub name: String,
    /// Index into [`Model::joints`] of the joint whose child this link is (`None` for the root).
    pub parent_joint: Option<usize>,
    /// Mass (kg); 0 for pure frames.
    pub mass: f64,
    /// Centre of mass in the link frame.
    pub com: Point3<f64>,
    /// Inertia about the centre of mass, in link axes (kg m²).
    pub inertia: Matrix3<f64>,
    /// Collision primitives.
    pub shapes: Vec<CollisionShape>,
}

/// Immutable kinematic model of a fixed-base tree robot (Pinocchio's `Model`).
///
/// Links are stored in topological order (parent before child, depth first in URDF joint
/// order); link 0 is the root. Independent coordinates (`q`) follow the same order; mimic
/// joints are not coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// Robot name.
    pub name: String,
    /// Links, root first.
    pub links: Vec<Link>,
    /// Joints; `joints[k]` has child link `k + 1`.
    pub joints: Vec<Joint>,
    /// For each coordinate, the index of its joint in [`Model::joints`].
    pub coordinate_joints: Vec<usize>,
    /// For each link, the moving joints (indices into `joints`) between it and the root,
    /// root side first.
    pub(crate) support: Vec<Vec<usize>>,
    link_index: HashMap<String, usize>,
}

fn vec3(v: &urdf_rs::Vec3) -> Vector3<f64> {
    Vector3::new(v.0[0], v.0[1], v.0[2])
}

fn pose_of(p: &urdf_rs::Pose) -> Option<Isometry3<f64>> {
    let t = vec3(&p.xyz);
    let r = vec3(&p.rpy);
    if !(t.iter().all(|x| x.is_finite()) && r.iter().all(|x| x.is_finite())) {
        return None;
    }
    Some(Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_euler_angles(r.x, r.y, r.z),
    ))
}

fn check_inertia(
    link: &urdf_rs::Link,
    must_have_mass: bool,
) -> Result<(f64, Point3<f64>, Matrix3<f64>)> {
    let bad = |reason: String| HeapError::InvalidInertia {
        link: link.name.clone(),
        reason,
    };
    let m = link.inertial.mass.value;
    let i = &link.inertial.inertia;
    let mat = Matrix3::new(
        i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
    );
    if !m.is_finite() || m < 0.0 {
        return Err(bad(format!("mass {m} is not a finite non-negative number")));
    }
    if !mat.iter().all(|x| x.is_finite()) {
        return Err(bad("inertia tensor has non-finite entries".into()));
    }
    let origin = pose_of(&link.inertial.origin)
        .ok_or_else(|| bad("inertial origin is not finite".into()))?;
    if m == 0.0 {
        if must_have_mass {
            return Err(bad(
                "missing <inertial> or zero mass on a link moved by a joint".into(),
            ));
        }
        return Ok((0.0, Point3::origin(), Matrix3::zeros()));
    }
    // positive definite: leading principal minors
    let d1 = mat[(0, 0)];
    let d2 = mat[(0, 0)] * mat[(1, 1)] - mat[(0, 1)] * mat[(1, 0)];
    let d3 = mat.determinant();
    if !(d1 > 0.0 && d2 > 0.0 && d3 > 0.0) {
        return Err(bad("inertia tensor is not positive definite".into()));
    }
    let r = origin.rotation.to_rotation_matrix();
    let inertia = r.matrix() * mat * r.matrix().transpose();
    Ok((m, Point3::from(origin.translation.vector), inertia))
}

fn shapes_of(link: &urdf_rs::Link) -> Result<Vec<CollisionShape>> {
    let mut out = Vec::with_capacity(link.collision.len());
    for (k, c) in link.collision.iter().enumerate() {
        let bad = |reason: String| HeapError::InvalidGeometry {
            link: link.name.clone(),
            reason,
        };
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let shape = match &c.geometry {
            urdf_rs::Geometry::Box { size } => {
                let s = vec3(size);
                if !s.iter().all(|&x| positive(x)) {
                    return Err(bad(format!("box size {s:?} must be positive")));
                }
                Shape::Box {
                    half_extents: s * 0.5,
                }
            }
            urdf_rs::Geometry::Cylinder { radius, length } => {
                if !(positive(*radius) && positive(*length)) {
                    return Err(bad(format!(
                        "cylinder r={radius} l={length} must be positive"
                    )));
                }
                Shape::Cylinder {
                    radius: *radius,
                    half_length: 0.5 * length,
                }
            }
            urdf_rs::Geometry::Sphere { radius } => {
                if !positive(*radius) {
                    return Err(bad(format!("sphere radius {radius} must be positive")));
                }
                Shape::Sphere { radius: *radius }
            }
            urdf_rs::Geometry::Capsule { .. } => {
                return Err(HeapError::UnsupportedGeometry {
                    link: link.name.clone(),
                    kind: "capsule".into(),
                });
            }
            urdf_rs::Geometry::Mesh { .. } => {
                return Err(HeapError::UnsupportedGeometry {
                    link: link.name.clone(),
                    kind: "mesh".into(),
                });
            }
        };
        let origin = pose_of(&c.origin).ok_or_else(|| bad("origin is not finite".into()))?;
        out.push(CollisionShape {
            name: c
                .name
                .clone()
                .unwrap_or_else(|| format!("{}/{k}", link.name)),
            origin,
            shape,
        });
    }
    Ok(out)
}

impl Model {
    /// Parse a model from URDF text.
    ///
    /// # Errors
    /// Malformed XML, duplicate names, unknown links, loops / several roots, floating,
    /// planar or spherical joints, bad axes or limits, bad mimic tags, moving links without
    /// positive mass and positive-definite inertia, mesh/capsule collision geometry.
    pub fn from_urdf_str(urdf: &str) -> Result<Model> {
        let robot =
            urdf_rs::read_from_string(urdf).map_err(|e| HeapError::UrdfParse(e.to_string()))?;
        Self::from_urdf_robot(&robot)
    }

    /// Read and parse a URDF file.
    ///
    /// # Errors
    /// As [`Model::from_urdf_str`], plus I/O errors (reported as [`HeapError::UrdfParse`]).
    pub fn from_urdf_file(path: impl AsRef<std::path::Path>) -> Result<Model> {
        let p = path.as_ref();
        let text = std::fs::read_to_string(p)
            .map_err(|e| HeapError::UrdfParse(format!("{}: {e}", p.display())))?;
        Self::from_urdf_str(&text)
    }

    /// The HEAP model committed at `fixtures/urdf/heap.urdf` (embedded at compile time).
    ///
    /// # Errors
    /// None in practice (the fixture is tested); the signature keeps the loader honest.
    pub fn heap() -> Result<Model> {
        Self::from_urdf_str(HEAP_URDF)
    }

    /// Build from an already parsed `urdf_rs::Robot`.
    ///
    /// # Errors
    /// As [`Model::from_urdf_str`].
    pub fn from_urdf_robot(robot: &urdf_rs::Robot) -> Result<Model> {
        if robot.links.is_empty() {
            return Err(HeapError::EmptyModel);
        }
        let mut by_name: HashMap<&str, usize> = HashMap::new();
        for (i, l) in robot.links.iter().enumerate() {
            if by_name.insert(l.name.as_str(), i).is_some() {
                return Err(HeapError::DuplicateName {
                    kind: "link",
                    name: l.name.clone(),
                });
            }
        }
        let mut joint_names: HashMap<&str, usize> = HashMap::new();
        let mut parent_of: Vec<Option<usize>> = vec![None; robot.links.len()]; // urdf joint idx
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); robot.links.len()];
        for (ji, j) in robot.joints.iter().enumerate() {
            if joint_names.insert(j.name.as_str(), ji).is_some() {
                return Err(HeapError::DuplicateName {
                    kind: "joint",
                    name: j.name.clone(),
                });
            }
            let find = |n: &str| {
                by_name
                    .get(n)
                    .copied()
                    .ok_or_else(|| HeapError::UnknownLink {
                        joint: j.name.clone(),
                        link: n.to_string(),
                    })
            };
            let p = find(&j.parent.link)?;
            let c = find(&j.child.link)?;
            if p == c {
                return Err(HeapError::NotATree(format!(
                    "joint `{}` connects link `{}` to itself",
                    j.name, j.child.link
                )));
            }
            if let Some(prev) = parent_of[c] {
                return Err(HeapError::NotATree(format!(
                    "link `{}` has two parent joints (`{}` and `{}`)",
                    j.child.link, robot.joints[prev].name, j.name
                )));
            }
            parent_of[c] = Some(ji);
            children[p].push(ji);
        }
        let roots: Vec<usize> = (0..robot.links.len())
            .filter(|&i| parent_of[i].is_none())
            .collect();
        if roots.len() != 1 {
            let names: Vec<&str> = roots
                .iter()
                .map(|&i| robot.links[i].name.as_str())
                .collect();
            return Err(HeapError::NotATree(format!(
                "expected exactly one root link, found {} ({})",
                roots.len(),
                if names.is_empty() {
                    "every link has a parent: the joints form a loop".to_string()
                } else {
                    names.join(", ")
                }
            )));
        }
        // depth-first order, children in URDF joint order
        let mut order_links: Vec<usize> = Vec::with_capacity(robot.links.len());
        let mut order_joints: Vec<usize> = Vec::with_capacity(robot.joints.len());
        let mut stack: Vec<(usize, Option<usize>)> = vec![(roots[0], None)];
        while let Some((l, via)) = stack.pop() {
            order_links.push(l);
            if let Some(j) = via {
                order_joints.push(j);
            }
            for &cj in children[l].iter().rev() {
                let c = by_name[robot.joints[cj].child.link.as_str()];
                stack.push((c, Some(cj)));
            }
        }
        if order_links.len() != robot.links.len() {
            let unreached: Vec<&str> = (0..robot.links.len())
                .filter(|i| !order_links.contains(i))
                .map(|i| robot.links[i].name.as_str())
                .collect();
            return Err(HeapError::NotATree(format!(
                "links not connected to the root (a loop): {}",
                unreached.join(", ")
            )));
        }
        let mut new_link_idx = vec![0usize; robot.links.len()];
        for (new, &old) in order_links.iter().enumerate() {
            new_link_idx[old] = new;
        }
        // coordinates first (independent moving joints in order), then mimics
        let mut joints: Vec<Joint> = Vec::with_capacity(order_joints.len());
        let mut coordinate_joints = Vec::new();
        let mut coord_of_urdf_joint: HashMap<usize, usize> = HashMap::new();
        for (k, &uj) in order_joints.iter().enumerate() {
            let j = &robot.joints[uj];
            let bad = |reason: String| HeapError::InvalidJoint {
                joint: j.name.clone(),
                reason,
            };
            let kind = match j.joint_type {
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    JointKind::Revolute
                }
                urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                urdf_rs::JointType::Fixed => JointKind::Fixed,
                ref other => {
                    return Err(HeapError::UnsupportedJoint {
                        joint: j.name.clone(),
                        kind: format!("{other:?}").to_lowercase(),
                    });
                }
            };
            let origin = pose_of(&j.origin).ok_or_else(|| bad("origin is not finite".into()))?;
            let a = vec3(&j.axis.xyz);
            let norm = a.norm();
            let axis = if kind == JointKind::Fixed {
                Vector3::x_axis()
            } else {
                if !(norm.is_finite() && norm > 1e-9) {
                    return Err(bad(format!("axis {a:?} is zero or not finite")));
                }
                Unit::new_normalize(a)
            };
            let (lower, upper) = match j.joint_type {
                urdf_rs::JointType::Continuous => (-PI, PI),
                urdf_rs::JointType::Fixed => (0.0, 0.0),
                _ => {
                    let (lo, up) = (j.limit.lower, j.limit.upper);
                    if !(lo.is_finite() && up.is_finite()) {
                        return Err(bad(format!("limits [{lo}, {up}] are not finite")));
                    }
                    if lo >= up {
                        return Err(bad(format!(
                            "limits [{lo}, {up}] are empty (missing <limit>?)"
                        )));
                    }
                    (lo, up)
                }
            };
            let drive = if kind == JointKind::Fixed {
                if j.mimic.is_some() {
                    return Err(HeapError::BadMimic {
                        joint: j.name.clone(),
                        reason: "a fixed joint cannot mimic".into(),
                    });
                }
                JointDrive::None
            } else if j.mimic.is_some() {
                JointDrive::None // resolved below
            } else {
                let c = coordinate_joints.len();
                coordinate_joints.push(k);
                coord_of_urdf_joint.insert(uj, c);
                JointDrive::Coordinate(c)
            };
            joints.push(Joint {
                name: j.name.clone(),
                kind,
                parent_link: new_link_idx[by_name[j.parent.link.as_str()]],
                child_link: new_link_idx[by_name[j.child.link.as_str()]],
                origin,
                axis,
                lower,
                upper,
                drive,
            });
        }
        for (k, &uj) in order_joints.iter().enumerate() {
            let j = &robot.joints[uj];
            let Some(m) = &j.mimic else { continue };
            let bad = |reason: String| HeapError::BadMimic {
                joint: j.name.clone(),
                reason,
            };
            let Some(&src) = joint_names.get(m.joint.as_str()) else {
                return Err(bad(format!("mimicked joint `{}` does not exist", m.joint)));
            };
            let Some(&c) = coord_of_urdf_joint.get(&src) else {
                return Err(bad(format!(
                    "mimicked joint `{}` is fixed or itself a mimic",
                    m.joint
                )));
            };
            let multiplier = m.multiplier.unwrap_or(1.0);
            let offset = m.offset.unwrap_or(0.0);
            if !(multiplier.is_finite() && offset.is_finite()) {
                return Err(bad(format!(
                    "multiplier {multiplier} / offset {offset} not finite"
                )));
            }
            let src_kind = joints[coordinate_joints[c]].kind;
            if src_kind != joints[k].kind {
                return Err(bad(format!(
                    "joint type differs from mimicked joint `{}`",
                    m.joint
                )));
            }
            joints[k].drive = JointDrive::Mimic(Mimic {
                source: c,
                multiplier,
                offset,
            });
        }
        let mut links = Vec::with_capacity(order_links.len());
        for (new, &old) in order_links.iter().enumerate() {
            let l = &robot.links[old];
            let parent_joint = if new == 0 { None } else { Some(new - 1) };
            let moved = parent_joint.is_some_and(|j| joints[j].kind != JointKind::Fixed);
            let (mass, com, inertia) = check_inertia(l, moved)?;
            links.push(Link {
                name: l.name.clone(),
                parent_joint,
                mass,
                com,
                inertia,
                shapes: shapes_of(l)?,
            });
        }
        let mut support: Vec<Vec<usize>> = vec![Vec::new(); links.len()];
        for k in 1..links.len() {
            let j = k - 1;
            let mut s = support[joints[j].parent_link].clone();
            if joints[j].kind != JointKind::Fixed {
                s.push(j);
            }
            support[k] = s;
        }
        let link_index = links
            .iter()
            .enumerate()
            .map(|(i, l)| (l.name.clone(), i))
            .collect();
        Ok(Model {
            name: robot.name.clone(),
            links,
            joints,
            coordinate_joints,
            support,
            link_index,
        })
    }

    /// Number of independent coordinates (length of `q`).
    pub fn nq(&self) -> usize {
        self.coordinate_joints.len()
    }

    /// Index of a link/frame by name.
    ///
    /// # Errors
    /// [`HeapError::UnknownFrame`].
    pub fn frame_id(&self, name: &str) -> Result<usize> {
        self.link_index
            .get(name)
            .copied()
            .ok_or_else(|| HeapError::UnknownFrame(name.to_string()))
    }

    /// Index in `q` of the coordinate driven by the joint named `name`.
    ///
    /// # Errors
    /// [`HeapError::UnknownJoint`] if no such joint or it is fixed/mimic.
    pub fn coordinate(&self, name: &str) -> Result<usize> {
        self.coordinate_joints
            .iter()
            .position(|&j| self.joints[j].name == name)
            .ok_or_else(|| HeapError::UnknownJoint(name.to_string()))
    }

    /// Names of the coordinates, in `q` order.
    pub fn coordinate_names(&self) -> Vec<&str> {
        self.coordinate_joints
            .iter()
            .map(|&j| self.joints[j].name.as_str())
            .collect()
    }

    /// Lower limits of the coordinates.
    pub fn lower_limits(&self) -> Vec<f64> {
        self.coordinate_joints
            .iter()
            .map(|&j| self.joints[j].lower)
            .collect()
    }

    /// Upper limits of the coordinates.
    pub fn upper_limits(&self) -> Vec<f64> {
        self.coordinate_joints
            .iter()
            .map(|&j| self.joints[j].upper)
            .collect()
    }

    /// Mid-range configuration.
    pub fn neutral(&self) -> Vec<f64> {
        self.coordinate_joints
            .iter()
            .map(|&j| 0.5 * (self.joints[j].lower + self.joints[j].upper))
            .collect()
    }

    /// Position of joint `j` for the joint vector `q` (0 for fixed joints).
    #[inline]
    pub fn joint_position(&self, j: usize, q: &[f64]) -> f64 {
        match self.joints[j].drive {
            JointDrive::None => 0.0,
            JointDrive::Coordinate(c) => q[c],
            JointDrive::Mimic(m) => m.multiplier * q[m.source] + m.offset,
        }
    }

    /// Total mass (kg).
    pub fn total_mass(&self) -> f64 {
        self.links.iter().map(|l| l.mass).sum()
    }

    /// Check a joint vector: right length and finite.
    ///
    /// # Errors
    /// [`HeapError::DimensionMismatch`], [`HeapError::NonFiniteJoint`].
    pub fn check_q(&self, q: &[f64]) -> Result<()> {
        if q.len() != self.nq() {
            return Err(HeapError::DimensionMismatch {
                expected: self.nq(),
                got: q.len(),
            });
        }
        for (i, &v) in q.iter().enumerate() {
            if !v.is_finite() {
                return Err(HeapError::NonFiniteJoint {
                    index: i,
                    joint: self.joints[self.coordinate_joints[i]].name.clone(),
                    value: v,
                });
            }
        }
        Ok(())
    }

    /// True if every coordinate lies within its limits (inclusive, with tolerance `tol`).
    pub fn within_limits(&self, q: &[f64], tol: f64) -> bool {
        q.len() == self.nq()
            && self
                .coordinate_joints
                .iter()
                .zip(q)
                .all(|(&j, &v)| v >= self.joints[j].lower - tol && v <= self.joints[j].upper + tol)
    }
}

/// The text of `fixtures/urdf/heap.urdf`.
pub const HEAP_URDF: &str = include_str!("../../../fixtures/urdf/heap.urdf");
