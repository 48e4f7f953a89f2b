//! Object reorientation for a 2-jaw gripper (dissertation §5.3): when no grasp works at
//! both the pick and the place pose, put the object down once in a physically stable
//! intermediate pose from which the desired placement grasp is feasible.
//!
//! Pipeline ([`plan_reorientation`]):
//! 1. [`find_intermediate_pose`] (§5.3.1): drop the object in rapier with the desired
//!    grasp's approach pointing straight down, step until settled (speed and kinetic
//!    energy thresholds held for a while, bounded time), ask the [`GraspCheck`] port, and
//!    retry with seeded perturbations of growing size. First, though, the object's
//!    quasi-static rest poses ([`restpose`]: hull faces on flat ground, local minima of the
//!    centre-of-mass height in a bed's groove) are tried in order of the desired approach's
//!    tilt, each released already resting and confirmed by the settle.
//! 2. [`reorientation_grasp`] (§5.3.2): express the initial and the intermediate ground
//!    planes in the object frame, take their bisecting [`middle_plane`], put the jaw plane
//!    of the gripper on it, approach along it until the open polyhedral gripper touches the
//!    object or a ground plane, close until the jaws touch; offset the intermediate plane
//!    (drop from a small height) when the ground is hit first.
//! 3. [`plan_flip_sequence`] (§5.3.3): turn the object about world z in a flipping zone
//!    beside the chassis so the gripper faces it from the chassis side, grasp, lift,
//!    rotate to the intermediate orientation, place, release; every gripper pose goes
//!    through the [`Reach`] port.
//!
//! [`plan_reorientation_ranked`] takes a ranked list of desired grasps (e.g. every top
//! grasp the placement planner accepts) and uses the first one feasible at a settled pose;
//! when the intermediate pose exists but no single flip reaches it, a two-flip fallback
//! chains two flips through a settled via pose ([`ReorientPlan::flips`]).
//!
//! [`plan_reorientation_generating`] adds the optional [`GraspGenerator`] port: the
//! settled object is handed back to the placement grasp planner (§5.3.3), which is asked
//! for grasps feasible at both the settled pose and the placement pose whenever the
//! desired grasps fail there; [`ReorientPlan::after_flip`] records which grasp (desired or
//! regenerated) is to be used after the flip.
//!
//! Optionally the flip ends in a flipping bed ([`FlipBed`], `FlipZoneConfig::bed`): a
//! V-groove dug beside the pad, modelled as a [`SolidGround`] that is used both for
//! settling and for every gripper-vs-ground check, so stones rest cradled on two flanks and
//! jaws closing along the trench axis can reach below the stone's contacts.
//! With [`FlipBed::posts`] set, the bed is instead a cradle of rounded posts
//! ([`PostCradle`]) on which the stone is lowered in the orientation that points the desired
//! approach down (tilted just enough to touch three tips) and held there by friction.
//!
//! [`simulate_flip`] executes a planned flip in rapier (kinematic gripper body, object
//! held by a fixed joint, released at the place pose) to check where the object lands.
//!
//! The crate does not depend on the grasp planner or the robot model: collision checks of
//! the desired grasp and reachability are ports (traits, closures work), and the gripper is
//! plain data ([`GripperGeometry`]: palm and jaw parts as convex vertex lists in the TCP
//! frame, jaws rotating about hinges). Public types use nalgebra; rapier/parry (glam) stay
//! inside.
//!
//! # Example
//! ```
//! use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
//! use reorient::*;
//!
//! // a 1.0 x 0.7 x 0.6 m block lying on its -z face
//! let (v, t) = synthetic::cuboid(Vector3::new(0.5, 0.35, 0.3));
//! let block = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull)?;
//! let t_world_block = Isometry3::translation(5.0, 0.0, 0.3);
//! // the placement grasp approaches along the block's -x axis: it needs a 90° flip
//! let rot = UnitQuaternion::rotation_between(&Vector3::z(), &-Vector3::x()).unwrap();
//! let desired = Grasp {
//!     t_object_tcp: Isometry3::from_parts(Translation3::new(0.9, 0.0, 0.0), rot),
//!     opening: 0.3,
//! };
//! let gripper = GripperGeometry::heap_like();
//! // ports: here the crate's own polyhedral ground check and an unlimited reach
//! let check = |o: &ObjectModel, t: &Isometry3<f64>, g: &Grasp| {
//!     let ground = Plane::horizontal(0.0).transformed(&t.inverse());
//!     let (clear, obj) = gripper_clearance(&gripper, g.opening, &g.t_object_tcp, o, &[ground]);
//!     if clear > 0.01 && obj.is_some() { Verdict::Feasible } else { Verdict::Collides }
//! };
//! let reach = |_: &Isometry3<f64>, _: f64| true;
//! let plan = plan_reorientation(&block, &t_world_block, 0.0, &desired, &gripper,
//!     &check, &reach, &ReorientConfig::default())?;
//! assert!(plan.is_feasible());
//! let seq = plan.sequence.unwrap();
//! let grasp = plan.regrasp.unwrap().grasp;
//! let done = simulate_flip(&block, &seq, &grasp.t_object_tcp, grasp.opening, &gripper, 0.0,
//!     &ExecuteConfig::default())?;
//! assert!(done.orientation_error < 10f64.to_radians());
//! # Ok::<(), ReorientError>(())
//! ```
#![warn(missing_docs)]

pub mod bed;
mod convert;
pub mod error;
pub mod geometry;
pub mod model;
pub mod ports;
pub mod restpose;
pub mod settle;
pub mod synthetic;

pub use bed::{FlipBed, PostCradle, SolidGround};
pub use error::ReorientError;
pub use geometry::{
    FirstContact, gripper_clearance, gripper_ground_clearance, gripper_plane_clearance,
};
pub use model::{CollisionApprox, Grasp, GripperGeometry, Ground, Jaw, ObjectModel, Plane};
pub use ports::{GraspCheck, GraspGenerator, Reach, Verdict};
pub use restpose::{Groove, GrooveRest, RestPose, groove_rest_poses, hull_rest_poses, rest_poses};
pub use settle::{
    SettleConfig, Settled, Support, is_resting_on_ground, settle, support_on_flat,
    support_on_ground,
};
pub mod intermediate;
pub mod regrasp;

pub use intermediate::{
    Attempt, IntermediateConfig, IntermediateFailure, IntermediateOutcome, find_intermediate_pose,
    find_intermediate_pose_generating, find_intermediate_pose_ranked,
};
pub use regrasp::{
    ApproachGrasp, FrictionCone, MiddlePlane, RegraspConfig, RegraspFailure, RegraspOutcome,
    ReorientationGrasp, grasp_along, grasp_along_ground, middle_plane, reorientation_grasp,
    reorientation_grasp_onto, squeeze_angles,
};
pub mod execute;
pub mod flip;
pub mod plan;

pub use execute::{ExecuteConfig, Execution, simulate_flip, simulate_flip_on};
pub use flip::{FlipSequence, FlipStep, FlipZoneConfig, StepKind, plan_flip_sequence};
pub use plan::{
    GraspAfterFlip, GraspSource, PlanFailure, PlannedFlip, ReorientConfig, ReorientPlan,
    plan_reorientation, plan_reorientation_generating, plan_reorientation_ranked,
};
