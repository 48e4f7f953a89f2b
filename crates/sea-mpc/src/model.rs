//! Kinematic tree built from a URDF (the immutable `Model` of the Model/Data split).

use crate::error::{Result, SeaMpcError};
use crate::spatial::{Inertia, Se3};
use nalgebra::{Matrix3, Vector3};
use std::collections::HashMap;

/// Kind of a moving joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about `axis` (URDF `revolute` or `continuous`).
    Revolute,
    /// Translation along `axis`.
    Prismatic,
}

/// One moving body: the joint that moves it and its (merged) inertia.
#[derive(Clone, Debug)]
pub struct Body {
    /// Joint name (URDF).
    pub joint_name: String,
    /// Name of the URDF link that this joint moves.
    pub link_name: String,
    /// Index of the parent body, `None` for the fixed base.
    pub parent: Option<usize>,
    /// Pose of the joint frame (= body frame at q = 0) in the parent body frame.
    pub placement: Se3,
    /// Unit joint axis in the body frame.
    pub axis: Vector3<f64>,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Inertia of the body and every link rigidly attached to it, in the body frame.
    pub inertia: Inertia,
    /// Lower position limit (−∞ for continuous joints).
    pub lower: f64,
    /// Upper position limit (+∞ for continuous joints).
    pub upper: f64,
    /// Effort (torque/force) limit from the URDF.
    pub effort: f64,
    /// Velocity limit from the URDF.
    pub velocity: f64,
}

/// A named frame rigidly attached to a body (one per URDF link).
#[derive(Clone, Debug)]
pub struct Frame {
    /// Link name.
    pub name: String,
    /// Body the frame moves with; `None` = fixed base.
    pub body: Option<usize>,
    /// Pose of the frame in the body frame.
    pub placement: Se3,
}

/// Immutable kinematic and inertial description of a fixed-base tree.
///
/// Bodies are stored in topological order (a parent's index is smaller than its children's),
/// one per moving joint, so `nq == nv == bodies.len()`.
#[derive(Clone, Debug)]
pub struct Model {
    /// Robot name from the URDF.
    pub name: String,
    /// Moving bodies in topological order.
    pub bodies: Vec<Body>,
    /// Link frames.
    pub frames: Vec<Frame>,
    /// Gravity vector in the world frame (default `(0, 0, -9.81)`).
    pub gravity: Vector3<f64>,
}

impl Model {
    /// Number of degrees of freedom.
    pub fn nv(&self) -> usize {
        self.bodies.len()
    }

    /// Parse a URDF file.
    pub fn from_urdf_file(path: impl AsRef<std::path::Path>) -> Result<Model> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|e| SeaMpcError::UrdfParse(format!("{}: {e}", path.display())))?;
        Self::from_urdf_str(&text)
    }

    /// Parse URDF text. Fixed joints are merged into their parent body; revolute,
    /// continuous and prismatic joints become bodies; other joint types are rejected.
    pub fn from_urdf_str(text: &str) -> Result<Model> {
        let robot =
            urdf_rs::read_from_string(text).map_err(|e| SeaMpcError::UrdfParse(e.to_string()))?;
        if robot.links.is_empty() {
            return Err(SeaMpcError::UrdfStructure("no links".into()));
        }
        let mut link_idx = HashMap::new();
        for (i, l) in robot.links.iter().enumerate() {
            if link_idx.insert(l.name.clone(), i).is_some() {
                return Err(SeaMpcError::UrdfStructure(format!(
                    "duplicate link `{}`",
                    l.name
                )));
            }
        }
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); robot.links.len()];
        let mut has_parent = vec![false; robot.links.len()];
        for (ji, j) in robot.joints.iter().enumerate() {
            let p = *link_idx.get(&j.parent.link).ok_or_else(|| {
                SeaMpcError::UrdfStructure(format!(
                    "joint `{}`: unknown parent link `{}`",
                    j.name, j.parent.link
                ))
            })?;
            let c = *link_idx.get(&j.child.link).ok_or_else(|| {
                SeaMpcError::UrdfStructure(format!(
                    "joint `{}`: unknown child link `{}`",
                    j.name, j.child.link
                ))
            })?;
            if has_parent[c] {
                return Err(SeaMpcError::UrdfStructure(format!(
                    "link `{}` has two parent joints (kinematic loop)",
                    j.child.link
                )));
            }
            has_parent[c] = true;
            children[p].push(ji);
        }
        let roots: Vec<usize> = (0..robot.links.len()).filter(|&i| !has_parent[i]).collect();
        if roots.len() != 1 {
            return Err(SeaMpcError::UrdfStructure(format!(
                "expected exactly one root link, found {} (loop or disconnected links)",
                roots.len()
            )));
        }
        let mut model = Model {
            name: robot.name.clone(),
            bodies: Vec::new(),
            frames: Vec::new(),
            gravity: Vector3::new(0.0, 0.0, -9.81),
        };
        // depth-first traversal: (link, body, placement of link in body)
        let mut stack = vec![(roots[0], None::<usize>, Se3::identity())];
        let mut visited = 0usize;
        while let Some((li, body, pl)) = stack.pop() {
            visited += 1;
            let link = &robot.links[li];
            model.frames.push(Frame {
                name: link.name.clone(),
                body,
                placement: pl,
            });
            let inertia = link_inertia(link)?;
            if let Some(b) = body {
                let add = inertia.transformed(&pl);
                model.bodies[b].inertia = model.bodies[b].inertia + add;
            }
            // push in reverse so the first child is visited first
            for &ji in children[li].iter().rev() {
                let j = &robot.joints[ji];
                let c = link_idx[&j.child.link];
                let origin = Se3::from_xyz_rpy(j.origin.xyz.0, j.origin.rpy.0);
                let kind = match j.joint_type {
                    urdf_rs::JointType::Fixed => {
                        stack.push((c, body, pl.mul(&origin)));
                        continue;
                    }
                    urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                        JointKind::Revolute
                    }
                    urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                    ref other => {
                        return Err(SeaMpcError::UnsupportedJoint {
                            joint: j.name.clone(),
                            kind: format!("{other:?}"),
                        });
                    }
                };
                let a = Vector3::from(j.axis.xyz.0);
                let n = a.norm();
                if !(n.is_finite() && n > 1e-12) {
                    return Err(SeaMpcError::UrdfStructure(format!(
                        "joint `{}` has a zero axis",
                        j.name
                    )));
                }
                let continuous = matches!(j.joint_type, urdf_rs::JointType::Continuous);
                let (lower, upper) = if continuous || j.limit.lower >= j.limit.upper {
                    (f64::NEG_INFINITY, f64::INFINITY)
                } else {
                    (j.limit.lower, j.limit.upper)
                };
                model.bodies.push(Body {
                    joint_name: j.name.clone(),
                    link_name: j.child.link.clone(),
                    parent: body,
                    placement: pl.mul(&origin),
                    axis: a / n,
                    kind,
                    inertia: Inertia::default(),
                    lower,
                    upper,
                    effort: j.limit.effort,
                    velocity: j.limit.velocity,
                });
                stack.push((c, Some(model.bodies.len() - 1), Se3::identity()));
            }
        }
        if visited != robot.links.len() {
            return Err(SeaMpcError::UrdfStructure(
                "links not reachable from the root".into(),
            ));
        }
        // topological order holds because bodies are pushed when their joint is expanded,
        // after the parent body; still verify.
        for (i, b) in model.bodies.iter().enumerate() {
            if let Some(p) = b.parent
                && p >= i
            {
                return Err(SeaMpcError::UrdfStructure(
                    "internal: bodies not topologically ordered".into(),
                ));
            }
            if b.inertia.mass <= 0.0 {
                return Err(SeaMpcError::MissingInertia {
                    joint: b.joint_name.clone(),
                    link: b.link_name.clone(),
                });
            }
        }
        Ok(model)
    }

    /// Index of a frame by name.
    pub fn frame_id(&self, name: &str) -> Result<usize> {
        self.frames
            .iter()
            .position(|f| f.name == name)
            .ok_or_else(|| SeaMpcError::UnknownName {
                kind: "frame",
                name: name.to_string(),
            })
    }

    /// Joint names in body order.
    pub fn joint_names(&self) -> Vec<&str> {
        self.bodies.iter().map(|b| b.joint_name.as_str()).collect()
    }

    /// A copy of the model with a point-like extra mass (with optional rotational inertia
    /// about its own centre) rigidly attached at `offset` in frame `frame` — used to build
    /// the plant with an unmodelled payload.
    pub fn with_extra_mass(
        &self,
        frame: &str,
        mass: f64,
        offset: Vector3<f64>,
        i_com: Matrix3<f64>,
    ) -> Result<Model> {
        if !(mass.is_finite() && mass >= 0.0) {
            return Err(SeaMpcError::InvalidParameter {
                name: "mass".into(),
                reason: format!("{mass} is not >= 0"),
            });
        }
        let fid = self.frame_id(frame)?;
        let f = &self.frames[fid];
        let Some(b) = f.body else {
            return Err(SeaMpcError::InvalidParameter {
                name: "frame".into(),
                reason: format!("`{frame}` is fixed to the base"),
            });
        };
        let mut m = self.clone();
        let extra = Inertia::from_com(mass, offset, i_com).transformed(&f.placement);
        m.bodies[b].inertia = m.bodies[b].inertia + extra;
        Ok(m)
    }
}

fn link_inertia(link: &urdf_rs::Link) -> Result<Inertia> {
    let i = &link.inertial;
    let m = i.mass.value;
    let t = &i.inertia;
    let ic = Matrix3::new(
        t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz,
    );
    let bad = |reason: String| SeaMpcError::InvalidInertia {
        link: link.name.clone(),
        reason,
    };
    if !m.is_finite() || m < 0.0 {
        return Err(bad(format!("mass {m} is negative or non-finite")));
    }
    if ic.iter().any(|x| !x.is_finite()) {
        return Err(bad("non-finite inertia tensor".into()));
    }
    let eig = ic.symmetric_eigenvalues();
    if eig.iter().any(|&e| e < -1e-12 * (1.0 + ic.norm())) {
        return Err(bad(format!(
            "inertia tensor not positive semi-definite (eigenvalues {eig:?})"
        )));
    }
    let origin = Se3::from_xyz_rpy(i.origin.xyz.0, i.origin.rpy.0);
    let i_link = origin.rot * ic * origin.rot.transpose();
    Ok(Inertia::from_com(m, origin.trans, i_link))
}
