//! Forward kinematics, frame poses and geometric Jacobians over a [`Model`] and a [`Data`].
//!
//! Jacobian convention: Pinocchio's `LOCAL_WORLD_ALIGNED` — row 0..3 the linear velocity of
//! the frame origin, rows 3..6 the angular velocity, both in world (root link) axes;
//! one column per coordinate of `q` (a mimic joint adds `multiplier ×` its column to the
//! driving coordinate's column).

use nalgebra::{Isometry3, Matrix6xX, Point3, Translation3, UnitQuaternion, Vector3};

use crate::error::{HeapError, Result};
use crate::model::{JointKind, Model};

/// Mutable workspace for one model: link poses in the world (root) frame, world joint axes
/// and a 6×nq Jacobian buffer.
#[derive(Debug, Clone)]
pub struct Data {
    /// `t_world_link` for every link, valid after [`forward_kinematics`].
    pub link_poses: Vec<Isometry3<f64>>,
    /// World axis of every joint (valid after FK; unused for fixed joints).
    pub joint_axes: Vec<Vector3<f64>>,
    /// Joint positions of every joint (including mimic joints).
    pub joint_positions: Vec<f64>,
    /// Jacobian buffer written by [`frame_jacobian`].
    pub jacobian: Matrix6xX<f64>,
    /// The joint vector FK was last evaluated at.
    pub q: Vec<f64>,
}

impl Data {
    /// Workspace for `model`.
    pub fn new(model: &Model) -> Data {
        Data {
            link_poses: vec![Isometry3::identity(); model.links.len()],
            joint_axes: vec![Vector3::zeros(); model.joints.len()],
            joint_positions: vec![0.0; model.joints.len()],
            jacobian: Matrix6xX::zeros(model.nq()),
            q: vec![0.0; model.nq()],
        }
    }

    fn check(&self, model: &Model) -> Result<()> {
        if self.link_poses.len() != model.links.len() || self.jacobian.ncols() != model.nq() {
            return Err(HeapError::DataMismatch {
                model_links: model.links.len(),
                data_links: self.link_poses.len(),
            });
        }
        Ok(())
    }
}

/// Evaluate the pose of every link for the joint vector `q` (limits are not enforced).
///
/// # Errors
/// Wrong length or non-finite `q`; `data` made for another model.
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &[f64]) -> Result<()> {
    model.check_q(q)?;
    data.check(model)?;
    data.q.copy_from_slice(q);
    data.link_poses[0] = Isometry3::identity();
    for (k, j) in model.joints.iter().enumerate() {
        let parent = data.link_poses[j.parent_link];
        let mut t = parent * j.origin;
        let v = model.joint_position(k, q);
        data.joint_positions[k] = v;
        match j.kind {
            JointKind::Fixed => {}
            JointKind::Revolute => {
                t.rotation *= UnitQuaternion::from_axis_angle(&j.axis, v);
                data.joint_axes[k] = t.rotation * j.axis.into_inner();
            }
            JointKind::Prismatic => {
                let a = t.rotation * j.axis.into_inner();
                t.translation = Translation3::from(t.translation.vector + a * v);
                data.joint_axes[k] = a;
            }
        }
        data.link_poses[j.child_link] = t;
    }
    Ok(())
}

/// Pose of link/frame `frame` in the world, as of the last [`forward_kinematics`].
///
/// # Errors
/// [`HeapError::UnknownFrame`] for an index out of range.
pub fn frame_pose(model: &Model, data: &Data, frame: usize) -> Result<Isometry3<f64>> {
    if frame >= model.links.len() || frame >= data.link_poses.len() {
        return Err(HeapError::UnknownFrame(format!("#{frame}")));
    }
    Ok(data.link_poses[frame])
}

/// Geometric Jacobian (`LOCAL_WORLD_ALIGNED`, 6×nq) of the origin of `frame`, written to
/// `data.jacobian` and returned. Uses the poses of the last [`forward_kinematics`].
///
/// # Errors
/// [`HeapError::UnknownFrame`] for an index out of range; `data` made for another model.
pub fn frame_jacobian<'a>(
    model: &Model,
    data: &'a mut Data,
    frame: usize,
) -> Result<&'a Matrix6xX<f64>> {
    data.check(model)?;
    if frame >= model.links.len() {
        return Err(HeapError::UnknownFrame(format!("#{frame}")));
    }
    data.jacobian.fill(0.0);
    let p: Point3<f64> = Point3::from(data.link_poses[frame].translation.vector);
    for &j in &model.support[frame] {
        let joint = &model.joints[j];
        let (col, factor) = match joint.drive {
            crate::model::JointDrive::Coordinate(c) => (c, 1.0),
            crate::model::JointDrive::Mimic(m) => (m.source, m.multiplier),
            crate::model::JointDrive::None => continue,
        };
        let a = data.joint_axes[j];
        let (lin, ang) = match joint.kind {
            JointKind::Revolute => {
                let o = data.link_poses[joint.child_link].translation.vector;
                (a.cross(&(p.coords - o)), a)
            }
            JointKind::Prismatic => (a, Vector3::zeros()),
            JointKind::Fixed => continue,
        };
        for r in 0..3 {
            data.jacobian[(r, col)] += factor * lin[r];
            data.jacobian[(r + 3, col)] += factor * ang[r];
        }
    }
    Ok(&data.jacobian)
}
