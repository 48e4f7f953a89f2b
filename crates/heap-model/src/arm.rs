//! The HEAP arm structure the analytic IK exploits: cabin yaw, a planar boom / stick /
//! telescope chain, and a pitch-tilt-rotate tool with intersecting pitch and tilt axes.
//!
//! [`HeapArm::new`] finds the joints by name ([`ArmNames`]) and extracts the planar
//! geometry from the model at the zero configuration, checking every assumption it makes
//! (so a URDF with another structure gives [`HeapError::UnsupportedStructure`] instead of
//! a wrong answer).

use nalgebra::{Isometry3, Rotation3, UnitQuaternion, Vector2, Vector3};

use crate::error::{HeapError, Result};
use crate::kinematics::{Data, forward_kinematics};
use crate::model::{JointKind, Model};

/// Names of the HEAP joints and frames in the URDF. `Default` matches `fixtures/urdf/heap.urdf`.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmNames {
    /// Cabin slew joint (revolute about world z).
    pub cabin_yaw: String,
    /// Boom joint (revolute about the cabin's ±y).
    pub boom: String,
    /// Stick (dipper) joint (revolute, parallel to the boom axis).
    pub stick: String,
    /// Telescopic stick extension (prismatic, in the arm plane).
    pub telescope: String,
    /// Tool pitch (revolute, parallel to the boom axis).
    pub tool_pitch: String,
    /// Rotator tilt (revolute about the pitch frame's ±z, through the pitch axis).
    pub tool_tilt: String,
    /// Rotator rotation (revolute about the tilt frame's ±x).
    pub tool_rotate: String,
    /// Driving jaw joint of the gripper.
    pub jaw: String,
    /// Gripper TCP frame.
    pub tcp: String,
}

impl Default for ArmNames {
    fn default() -> Self {
        ArmNames {
            cabin_yaw: "cabin_yaw".into(),
            boom: "boom".into(),
            stick: "stick".into(),
            telescope: "telescope".into(),
            tool_pitch: "tool_pitch".into(),
            tool_tilt: "tool_tilt".into(),
            tool_rotate: "tool_rotate".into(),
            jaw: "jaw_left".into(),
            tcp: "gripper_tcp".into(),
        }
    }
}

/// Analytic description of the HEAP arm, derived from a [`Model`].
#[derive(Debug, Clone, PartialEq)]
pub struct HeapArm {
    /// Coordinates of the 7 arm joints in `q`: yaw, boom, stick, telescope, pitch, tilt, rotate.
    pub arm_coords: [usize; 7],
    /// Coordinate of the jaw.
    pub jaw_coord: usize,
    /// TCP frame (link index).
    pub tcp_frame: usize,
    /// Link index of the frame whose origin is the wrist point (pitch/tilt intersection).
    pub wrist_frame: usize,
    pub(crate) yaw_origin: Vector3<f64>,
    pub(crate) s_yaw: f64,
    pub(crate) s_boom: f64,
    pub(crate) s_stick: f64,
    pub(crate) s_pitch: f64,
    pub(crate) s_tilt: f64,
    pub(crate) s_rot: f64,
    /// Boom pivot in the cabin frame, (x, z).
    pub(crate) boom_pivot: Vector2<f64>,
    /// Lateral (cabin y) offset of the arm plane.
    pub(crate) lateral: f64,
    /// Boom pivot → stick pivot, boom frame (x, z).
    pub(crate) l1: Vector2<f64>,
    /// Stick pivot → wrist at telescope 0, stick frame (x, z).
    pub(crate) c0: Vector2<f64>,
    /// Telescope direction, stick frame (x, z), unit.
    pub(crate) tele_dir: Vector2<f64>,
    /// Wrist → TCP distance along the tool axis.
    pub(crate) tool_length: f64,
    /// Tool axis (tilt-frame x) expressed in the TCP frame.
    pub(crate) tool_axis_in_tcp: Vector3<f64>,
    /// Rotation of the TCP in the rotate-joint frame.
    pub(crate) r_rot_tcp: Rotation3<f64>,
    pub(crate) lower: [f64; 7],
    pub(crate) upper: [f64; 7],
    /// Joint names of the arm coordinates (for error messages).
    pub names: [String; 7],
}

fn unsupported(msg: String) -> HeapError {
    HeapError::UnsupportedStructure(msg)
}

/// Planar angle of a rotation about −y by `phi`: maps x to (cos φ, 0, sin φ).
#[inline]
pub(crate) fn rot_neg_y(phi: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::y_axis(), -phi)
}

impl HeapArm {
    /// Extract the arm structure from `model`.
    ///
    /// # Errors
    /// [`HeapError::UnknownJoint`]/[`HeapError::UnknownFrame`] for missing names,
    /// [`HeapError::UnsupportedStructure`] when an assumption of the analytic IK fails.
    pub fn new(model: &Model, names: &ArmNames) -> Result<HeapArm> {
        let list = [
            &names.cabin_yaw,
            &names.boom,
            &names.stick,
            &names.telescope,
            &names.tool_pitch,
            &names.tool_tilt,
            &names.tool_rotate,
        ];
        let mut arm_coords = [0usize; 7];
        for (k, n) in list.iter().enumerate() {
            arm_coords[k] = model.coordinate(n)?;
        }
        let jaw_coord = model.coordinate(&names.jaw)?;
        let tcp_frame = model.frame_id(&names.tcp)?;
        let joint = |k: usize| &model.joints[model.coordinate_joints[arm_coords[k]]];
        let kinds = [
            JointKind::Revolute,
            JointKind::Revolute,
            JointKind::Revolute,
            JointKind::Prismatic,
            JointKind::Revolute,
            JointKind::Revolute,
            JointKind::Revolute,
        ];
        for (k, kind) in kinds.iter().enumerate() {
            if joint(k).kind != *kind {
                return Err(unsupported(format!(
                    "joint `{}` must be {kind:?}",
                    joint(k).name
                )));
            }
        }
        // chain order: each joint's parent link is the previous joint's child link
        for k in 1..7 {
            if joint(k).parent_link != joint(k - 1).child_link {
                return Err(unsupported(format!(
                    "joint `{}` must be the child of `{}`",
                    joint(k).name,
                    joint(k - 1).name
                )));
            }
        }
        let tcp_chain_ok = model.support[tcp_frame].last().copied()
            == Some(model.coordinate_joints[arm_coords[6]]);
        if !tcp_chain_ok {
            return Err(unsupported(
                "TCP must be rigidly attached after the rotate joint".into(),
            ));
        }
        let ident = |k: usize| joint(k).origin.rotation.angle() < 1e-12;
        for k in 0..7 {
            if !ident(k) {
                return Err(unsupported(format!(
                    "joint `{}` origin must have zero rotation",
                    joint(k).name
                )));
            }
        }
        let axis_sign = |k: usize, dir: Vector3<f64>| -> Result<f64> {
            let a = joint(k).axis.into_inner();
            let d = a.dot(&dir);
            if (d.abs() - 1.0).abs() > 1e-12 {
                return Err(unsupported(format!(
                    "joint `{}` axis {a:?} must be ±{dir:?}",
                    joint(k).name
                )));
            }
            Ok(d.signum())
        };
        let neg_y = -Vector3::y();
        let s_yaw = axis_sign(0, Vector3::z())?;
        let s_boom = axis_sign(1, neg_y)?;
        let s_stick = axis_sign(2, neg_y)?;
        let s_pitch = axis_sign(4, neg_y)?;
        let s_tilt = axis_sign(5, Vector3::z())?;
        let s_rot = axis_sign(6, Vector3::x())?;
        // the yaw joint must hang off the root through fixed joints with no rotation
        let mut data = Data::new(model);
        let q0 = vec![0.0; model.nq()];
        forward_kinematics(model, &mut data, &q0)?;
        let cabin0 = data.link_poses[joint(0).child_link];
        if cabin0.rotation.angle() > 1e-12 {
            return Err(unsupported(
                "cabin frame must be aligned with the root at yaw 0".into(),
            ));
        }
        let yaw_origin = cabin0.translation.vector;
        let b = joint(1).origin.translation.vector;
        let l1 = joint(2).origin.translation.vector;
        let tele = joint(3);
        let td = tele.axis.into_inner();
        if td.y.abs() > 1e-12 {
            return Err(unsupported(
                "telescope axis must lie in the arm plane".into(),
            ));
        }
        let c0 = tele.origin.translation.vector + joint(4).origin.translation.vector;
        if joint(5).origin.translation.vector.norm() > 1e-12 {
            return Err(unsupported(
                "tilt axis must pass through the pitch joint origin".into(),
            ));
        }
        let lateral = b.y + l1.y + c0.y;
        let wrist_frame = joint(4).child_link;
        let w0 = data.link_poses[wrist_frame].translation.vector;
        let tcp0 = data.link_poses[tcp_frame];
        let rot_frame0 = data.link_poses[joint(6).child_link];
        let tool_axis_world = rot_frame0.rotation * Vector3::x();
        let tool_length = (tcp0.translation.vector - w0).dot(&tool_axis_world);
        let off = (tcp0.translation.vector - w0) - tool_axis_world * tool_length;
        if off.norm() > 1e-9 {
            return Err(unsupported(format!(
                "TCP must lie on the rotate axis (off by {:.3e} m)",
                off.norm()
            )));
        }
        let tool_axis_in_tcp = tcp0.rotation.inverse() * tool_axis_world;
        let r_rot_tcp = (rot_frame0.rotation.inverse() * tcp0.rotation).to_rotation_matrix();
        let mut lower = [0.0; 7];
        let mut upper = [0.0; 7];
        let mut jnames: [String; 7] = Default::default();
        for k in 0..7 {
            lower[k] = joint(k).lower;
            upper[k] = joint(k).upper;
            jnames[k] = joint(k).name.clone();
        }
        let tele_dir = Vector2::new(td.x, td.z).normalize();
        Ok(HeapArm {
            arm_coords,
            jaw_coord,
            tcp_frame,
            wrist_frame,
            yaw_origin,
            s_yaw,
            s_boom,
            s_stick,
            s_pitch,
            s_tilt,
            s_rot,
            boom_pivot: Vector2::new(b.x, b.z),
            lateral,
            l1: Vector2::new(l1.x, l1.z),
            c0: Vector2::new(c0.x, c0.z),
            tele_dir,
            tool_length,
            tool_axis_in_tcp,
            r_rot_tcp,
            lower,
            upper,
            names: jnames,
        })
    }

    /// Convenience: the HEAP fixture model and its arm.
    ///
    /// # Errors
    /// None in practice (tested).
    pub fn heap() -> Result<(Model, HeapArm)> {
        let model = Model::heap()?;
        let arm = HeapArm::new(&model, &ArmNames::default())?;
        Ok((model, arm))
    }

    /// Lower limits of the 7 arm joints (yaw, boom, stick, telescope, pitch, tilt, rotate).
    pub fn lower(&self) -> [f64; 7] {
        self.lower
    }

    /// Upper limits of the 7 arm joints.
    pub fn upper(&self) -> [f64; 7] {
        self.upper
    }

    /// Wrist → TCP distance along the tool axis (m).
    pub fn tool_length(&self) -> f64 {
        self.tool_length
    }

    /// Position of the yaw axis origin (cabin frame origin) in the root frame.
    pub fn yaw_origin(&self) -> Vector3<f64> {
        self.yaw_origin
    }

    /// The wrist point (pitch/tilt intersection) required for a TCP pose.
    pub fn wrist_point(&self, t_world_tcp: &Isometry3<f64>) -> Vector3<f64> {
        t_world_tcp.translation.vector
            - (t_world_tcp.rotation * self.tool_axis_in_tcp) * self.tool_length
    }

    /// Length of the stick-side link (stick pivot → wrist) for telescope extension `t`.
    pub(crate) fn v_of(&self, t: f64) -> Vector2<f64> {
        self.c0 + self.tele_dir * t
    }

    /// Shortest and longest reachable distance from the boom pivot to the wrist point,
    /// over the telescope range and ignoring the boom/stick limits.
    pub fn reach_bounds(&self) -> (f64, f64) {
        let l1 = self.l1.norm();
        let a = self.v_of(self.lower[3]).norm();
        let b = self.v_of(self.upper[3]).norm();
        let max = l1 + a.max(b);
        let min = if (a.min(b)..=a.max(b)).contains(&l1) {
            0.0
        } else {
            (l1 - a).abs().min((l1 - b).abs())
        };
        (min, max)
    }

    /// Boom pivot position in the world for cabin yaw `yaw` (coordinate value); its lateral
    /// coordinate is the arm plane offset (0 for HEAP).
    pub fn boom_pivot_world(&self, yaw: f64) -> Vector3<f64> {
        let psi = self.s_yaw * yaw;
        let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), psi);
        self.yaw_origin + r * Vector3::new(self.boom_pivot.x, self.lateral, self.boom_pivot.y)
    }
}
