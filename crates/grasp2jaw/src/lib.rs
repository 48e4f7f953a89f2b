//! Grasp pose planning for a 2-jaw angular gripper on point clouds, feasible
//! at the pick **and** at the place (dissertation §4.4, §5.2).
//!
//! Pipeline ([`plan_grasps`]):
//! 1. planning cloud at the desired pose ([`cloud`]): crop, merge map and
//!    localized models with the object, fill ground holes, voxel-filter,
//!    placement direction by ray casting, constraint plane;
//! 2. detection ([`detect_hypotheses`]): samples on the target only, local
//!    frames (eq. 4.4), discrete rotations, the gripper ([`gripper`]) pushed
//!    along its approach direction until it touches the cloud, jaws closed
//!    onto the target;
//! 3. analytic force closure ([`force_closure`]) instead of the CNN: antipodal
//!    pre-filter, soft-finger friction pyramids, LP with Clarabel, ε quality;
//! 4. collision at the pick site: the approach stroke, and the closing sweep
//!    of the jaws against the pick cloud and the ground plane;
//! 5. ranking cascade: alignment (eq. 5.1), enclosing (eq. 4.6), distance to
//!    the approach line (eq. 4.7), then (optional, not in the dissertation)
//!    the best `load_rank_top` re-ranked by their load capacity against the
//!    object's weight ([`force_closure::load_capacity`]);
//! 6. re-ranking checks not in the dissertation: the holding check (on by
//!    default) and, off by default, the push check ([`push`]), the
//!    quasi-static turn risk ([`turn_risk`]) and the simulated closing
//!    ([`closing_sim`]).
//!
//! ```
//! use grasp2jaw::{Gripper, PlannerParams, PlanRequest, SiteInputs, Plane, ObjectModel, plan_grasps};
//! use grasp2jaw::object::box_mesh;
//! use nalgebra::{Isometry3, Point3, Vector3};
//!
//! // A 10 cm × 6 cm × 4 cm block on the table, small-arm gripper.
//! let (v, f) = box_mesh(Vector3::new(0.03, 0.02, 0.015));
//! let object = ObjectModel::new(v, f, 0.004, 1)?;
//! let ground = Plane::new(Vector3::z(), Point3::origin())?;
//! let site = |x: f64| SiteInputs {
//!     map: &[],
//!     models: &[],
//!     ground: Some(ground),
//!     t_map_object: Isometry3::translation(x, 0.0, 0.015),
//! };
//! let mut params = PlannerParams::small_arm();
//! params.num_samples = 100;
//! let plan = plan_grasps(
//!     &Gripper::small_arm(),
//!     &params,
//!     &PlanRequest { object: &object, pick: site(0.0), place: site(0.3) },
//! )?;
//! assert!(plan.no_grasp.is_none());
//! let best = &plan.grasps[0];
//! println!("aperture {:.3} m, eps {:.3}", best.aperture, best.epsilon);
//! # Ok::<(), grasp2jaw::GraspError>(())
//! ```
#![warn(missing_docs)]

pub mod closing_sim;
pub mod cloud;
mod convert;
pub mod detect;
pub mod error;
pub mod force_closure;
pub mod grid;
pub mod gripper;
pub mod hold;
pub mod object;
pub mod plan;
pub mod push;
pub mod synthetic;
pub mod turn_risk;

pub use closing_sim::{ClosingSimParams, ClosingSimResult, simulate_closing};
pub use cloud::{CloudParams, Plane, PlanningCloud, PointSource, SiteInputs, build_planning_cloud};
pub use detect::{
    Hypothesis, closing_clears_plane, closing_is_free, pose_collides, stroke_is_free,
};
pub use error::{GraspError, Result};
pub use force_closure::{Contact, FrictionModel};
pub use grid::PointGrid;
pub use gripper::{Gripper, GripperParams, Jaw, Prism};
pub use object::ObjectModel;
pub use plan::{
    Detection, GraspCosts, GraspPlan, NoGraspReason, PlanRequest, PlanStats, PlannerParams,
    RankedGrasp, StageTimings, detect_hypotheses, plan_grasps,
};
pub use push::PushPrediction;
pub use turn_risk::{TurnIndicators, turn_indicators};
