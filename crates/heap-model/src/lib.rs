//! Model of the HEAP walking excavator (a Menzi Muck M545 12 t customised for autonomy,
//! dissertation §4.2, §5.4, §7.2.1): URDF loading, forward kinematics and Jacobians,
//! structure-exploiting inverse kinematics with SVD-thresholded refinement (eqs. 2.7–2.13),
//! reachability queries (§5.3.3), hydraulic cylinder geometry, LiDAR mounts, self-filter
//! (§4.3.2) and the 2-jaw gripper as convex polyhedra.
//!
//! Model/Data split as in Pinocchio: [`Model`] is immutable, [`Data`] is the workspace,
//! algorithms are free functions.
//!
//! ```
//! use heap_model::{HeapArm, Data, IkConfig, forward_kinematics, frame_jacobian, solve_ik};
//!
//! let (model, arm) = HeapArm::heap()?;
//! let mut data = Data::new(&model);
//! let q = model.neutral();
//! forward_kinematics(&model, &mut data, &q)?;
//! let target = data.link_poses[arm.tcp_frame];
//! let jac = frame_jacobian(&model, &mut data, arm.tcp_frame)?;
//! assert_eq!(jac.nrows(), 6);
//! let sol = solve_ik(&model, &arm, &mut data, &target, None, &IkConfig::default())?;
//! assert!(sol.pos_err <= 1e-9 && sol.rot_err <= 1e-9);
//! # Ok::<(), heap_model::HeapError>(())
//! ```
#![warn(missing_docs)]
// The 7 arm joints are indexed in parallel arrays (limits, signs, coordinates, names).
#![allow(clippy::needless_range_loop)]

pub mod arm;
pub mod cylinder;
pub mod error;
pub mod gripper;
pub mod ik;
pub mod kinematics;
pub mod model;
pub mod reach;
pub mod self_filter;
pub mod sensors;

pub use arm::{ArmNames, HeapArm};
pub use cylinder::{Cylinder, heap_cylinders};
pub use error::{HeapError, Result};
pub use gripper::{Gripper, GripperGeometry, GripperNames};
pub use ik::{
    IkConfig, IkSolution, can_reach, pose_error, pose_from_approach, solve_ik, validate_pose,
};
pub use kinematics::{Data, forward_kinematics, frame_jacobian, frame_pose};
pub use model::{
    CollisionShape, HEAP_URDF, Joint, JointDrive, JointKind, Link, Mimic, Model, Shape,
};
pub use reach::{TiltQuery, approach_tilt_range};
pub use self_filter::SelfFilter;
pub use sensors::LidarMounts;
