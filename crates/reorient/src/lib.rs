//! Object reorientation (dissertation §5.3).
#![warn(missing_docs)]

mod convert;
pub mod error;
pub mod geometry;
pub mod model;
pub mod ports;
pub mod settle;
pub mod synthetic;

pub use error::ReorientError;
pub use geometry::{FirstContact, gripper_clearance};
pub use model::{CollisionApprox, Grasp, GripperGeometry, Ground, Jaw, ObjectModel, Plane};
pub use ports::{GraspCheck, Reach, Verdict};
pub use settle::{SettleConfig, Settled, Support, settle, support_on_flat};
pub mod intermediate;
pub mod regrasp;

pub use intermediate::{
    Attempt, IntermediateConfig, IntermediateFailure, IntermediateOutcome, find_intermediate_pose,
};
pub use regrasp::{
    ApproachGrasp, MiddlePlane, RegraspConfig, RegraspFailure, RegraspOutcome, ReorientationGrasp,
    grasp_along, middle_plane, reorientation_grasp,
};
pub mod execute;
pub mod flip;
pub mod plan;

pub use execute::{ExecuteConfig, Execution, simulate_flip};
pub use flip::{FlipSequence, FlipStep, FlipZoneConfig, StepKind, plan_flip_sequence};
pub use plan::{PlanFailure, ReorientConfig, ReorientPlan, plan_reorientation};
