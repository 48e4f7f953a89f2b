//! The full planner: planning cloud at the place, detection, force closure,
//! collision at the pick, and the ranking cascade (§4.4.3, §5.2.3).

use crate::closing_sim::{ClosingSimParams, ClosingSimResult, simulate_closing};
use crate::cloud::{CloudParams, PlanningCloud, SiteInputs, build_cloud_inner};
use crate::detect::{
    Hypothesis, Reject, Scratch, Slab, SweepModel, SweepSettings, closing_clears_plane,
    closing_is_free, gather_slab, local_frame, same_z_axis, stroke_is_free, try_orientation,
};
use crate::error::{GraspError, Result, non_negative, positive};
use crate::force_closure::{
    Contact, FrictionModel, epsilon_quality, force_closure_lp, is_antipodal, load_capacity,
    primitive_wrenches, two_soft_contacts_force_closure, weight_wrench,
};
use crate::grid::PointGrid;
use crate::gripper::Gripper;
use crate::hold::{drive_hold_capacity, jaw_face_contacts, stall_angles};
use crate::object::ObjectModel;
use crate::push::{PushPrediction, RestingObject};
use crate::turn_risk::{TurnIndicators, turn_indicators};
use nalgebra::{Isometry3, Point3, Rotation3, Vector3};
use rand::SeedableRng;
use rand::seq::index::sample as sample_indices;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Planner parameters (one flat struct; `Default` = dissertation values where
/// it gives them, HEAP-scale choices otherwise — see the field docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannerParams {
    /// Surface samples on the target (dissertation: 2000).
    pub num_samples: usize,
    /// Rotations about the local `y` axis, rad (with `rot_z_angles`:
    /// 2 × 5 = 10 orientations per sample, as in the dissertation).
    pub rot_y_angles: Vec<f64>,
    /// Rotations about the local `z` axis, rad.
    pub rot_z_angles: Vec<f64>,
    /// Opening angles tried, as fractions of the maximum aperture.
    pub opening_fractions: Vec<f64>,
    /// Radius of the r-ball of eq. (4.4), m.
    pub normal_radius: f64,
    /// The stroke starts with the jaw tips this far outside the sample, m.
    pub approach_margin: f64,
    /// The gripper stops this far before the first contact, m.
    pub clearance: f64,
    /// Jaw tips must pass the sample point by at least this much, m.
    pub min_depth: f64,
    /// Points within this arc distance of the first contact form the patch, m.
    pub patch_tolerance: f64,
    /// Friction pyramid edges.
    pub cone_edges: usize,
    /// Alignment stage keeps this fraction ... (0.5)
    pub align_keep_fraction: f64,
    /// ... but at least this many (40).
    pub align_keep_min: usize,
    /// Enclosing stage keeps this fraction ... (0.5)
    pub enc_keep_fraction: f64,
    /// ... but at least this many (20).
    pub enc_keep_min: usize,
    /// Load stage (not in the dissertation): the best this many grasps of
    /// the cascade (by `c_dist`) are re-ranked by their load capacity
    /// against the object's weight (see [`RankedGrasp::load_capacity`]),
    /// highest first; 0 (the default) keeps the dissertation's order. Off
    /// by default because in the rapier lift trials it did not raise the
    /// success rate (README, Status); 40 is the value tried there.
    pub load_rank_top: usize,
    /// Load stage: grasps whose estimated closing push
    /// ([`RankedGrasp::closing_push`]) exceeds this are ranked after the
    /// others, m. The contacts are computed for a static object; the HEAP
    /// jaws are coupled (one actuator), so the jaw that touches first pushes
    /// the object until the other one touches, and the planned contacts are
    /// only trustworthy when that push is short. Default 0.05 m (a choice
    /// of this crate).
    pub max_closing_push: f64,
    /// Coupled closing model (not in the dissertation; **on by default**):
    /// the HEAP jaws share one actuator (§4.4), so the jaw that touches
    /// first pushes the object along the closing axis until the other
    /// touches. Detection shifts the object until both jaws meet it at the
    /// same angle and uses *those* contacts (and angles) for force closure,
    /// the closing checks and the ranking ([`Hypothesis::closing_shift`]);
    /// off, each jaw closes onto the static object independently. In the
    /// rapier lift trials with one closing DoF (README, Status) the coupled
    /// model lifted 82 of 100 stones, the static one 75.
    pub coupled_closing: bool,
    /// Friction-cone safety margin of the force-closure test, rad (not in
    /// the dissertation): the planner tests the contacts against cones of
    /// half-angle `atan μ − friction_margin` instead of `atan μ`, so a grasp
    /// is kept only if it stays force closure when the real contact normals
    /// differ from the planned ones by up to this angle (the normals come
    /// from a scanned, hull-closed model). 0 = the plain test. Must be below
    /// `atan μ` of the gripper.
    pub friction_margin: f64,
    /// Holding check (not in the dissertation; on by default): up to the
    /// best this many ranks of the cascade (in blocks of 20, stopping after
    /// the block in which 10 have passed) are checked for whether the closing
    /// drive can hold the object's weight with the planned contacts
    /// ([`RankedGrasp::hold_capacity`]: the gripper's
    /// `GripperParams::max_closing_torque`, μ, the soft-finger contacts and
    /// the gravity wrench at the centroid, including its moment about the
    /// contact line, with gravity at the pick and at the place
    /// orientation); the checked ones that cannot (capacity below
    /// `hold_safety` × the weight) are ranked after the checked ones that
    /// can (which keep their order), the most capable first, and before the
    /// unchecked rest.
    /// 0 switches the check off (the dissertation's order). It is skipped
    /// too when the gripper's torque limit is 0 (unknown).
    #[serde(default = "default_hold_check_top")]
    pub hold_check_top: usize,
    /// Safety factor of the holding check (default 1.5, a choice of this
    /// crate): the predicted capacity must reach this multiple of the
    /// weight, to cover the difference between the planned contacts on a
    /// scanned model and the real ones.
    #[serde(default = "default_hold_safety")]
    pub hold_safety: f64,
    /// Jaw-face holding model (not in the dissertation): the holding check
    /// takes each contact's normal from the jaw's own inner face at its
    /// contact angle plus `hold_angle_margin`, instead of the planned
    /// contact normal (which is the object's model normal for contacts on a
    /// jaw edge); see [`crate::hold`]. Missing in serialized data = off.
    #[serde(default)]
    pub hold_jaw_faces: bool,
    /// Jaw-face holding model: the jaws are assumed to stall this much
    /// wider than planned, but not wider than the opening angle, rad
    /// (default 5°, a choice of this crate: the real object is at least as
    /// large as the hull of its scan points).
    #[serde(default = "default_hold_angle_margin")]
    pub hold_angle_margin: f64,
    /// Jaw-face holding model, worst case: take each jaw's face normal at
    /// the planned *opening* angle instead (the widest angle at which a jaw
    /// can stall, if the real object is so much larger than its model that
    /// the jaws stop as soon as they move; an angular jaw's holding force
    /// only drops as it opens, so this bounds every stall angle in
    /// between); `hold_angle_margin` is then not used. Missing in serialized
    /// data = off.
    #[serde(default)]
    pub hold_at_opening: bool,
    /// Per-object switch of the holding model by estimated mass (session
    /// 11, not in the dissertation): for an object whose mass (its own, or
    /// `object_density` × model volume) is at least this many kg, the
    /// holding check uses the jaw-face model at the opening angle (as with
    /// `hold_jaw_faces` and `hold_at_opening` on); lighter objects keep the
    /// other settings. `None` (the default; missing in serialized data) =
    /// no per-object switch; the README gives the lift-trial results with
    /// 600 kg.
    #[serde(default)]
    pub hold_faces_min_mass: Option<f64>,
    /// With the holding check on: when no checked rank is predicted to hold,
    /// return no grasp with [`NoGraspReason::NoneHolds`] instead of the
    /// list ordered by capacity. Missing in serialized data = off.
    #[serde(default)]
    pub hold_required: bool,
    /// Wedge check (session 13, not in the dissertation): ranks whose jaw
    /// contact angle `max(φ_L, φ_R)` exceeds this fraction of the friction
    /// angle `atan μ` are moved behind the others (stable, before the
    /// holding check). At `φ > 0` the jaw tips stand further apart than the
    /// hinges, so the squeeze pushes the object out of the jaws' mouth with
    /// `sin φ` of its magnitude and friction must carry that push as well as
    /// the weight. Default (also for missing serialized data) `Some(0.5)`
    /// (13.3° for μ = 0.5), on since session 13 (README: its lift trials);
    /// `None` = off.
    #[serde(default = "default_wedge_max_fraction")]
    pub wedge_max_fraction: Option<f64>,
    /// Density used to estimate the object's mass from the model volume
    /// when the model carries no mass ([`ObjectModel::with_mass`]), kg/m³
    /// (default 2700, gneiss).
    #[serde(default = "default_density")]
    pub object_density: f64,
    /// Push check (not in the dissertation; **off by default**: in the
    /// rapier lift trials it lifted fewer stones than the plain cascade, see
    /// the README's Status; needs the pick site's ground plane for the tip
    /// test): with coupled jaws the
    /// first jaw to touch pushes the object until the other touches
    /// ([`RankedGrasp::push`], [`crate::push`]). Grasps predicted to tip
    /// the object while pushing it farther than `push_tip_free`, or to push
    /// it farther than `push_max_distance`, are ranked after the others;
    /// among the cascade's stage-3 survivors that pass, the shortest push
    /// (the most centred grasp) comes first. Off = the cascade order. The
    /// holding check acts after it on the resulting order.
    #[serde(default)]
    pub push_check: bool,
    /// Longest accepted push, m (default 0.10, a choice of this crate).
    #[serde(default = "default_push_max")]
    pub push_max_distance: f64,
    /// Pushes up to this distance are accepted even if predicted to tip
    /// the object, m (default 0.01, a choice of this crate).
    #[serde(default = "default_push_tip_free")]
    pub push_tip_free: f64,
    /// Friction coefficient between the object and the ground at the pick
    /// (default 0.6, rock on rock), used by the push check.
    #[serde(default = "default_ground_friction")]
    pub ground_friction: f64,
    /// Model vertices within this height of the lowest one (above the pick
    /// ground plane) are the support points of the push check, m (default
    /// 0.03).
    #[serde(default = "default_support_tolerance")]
    pub support_tolerance: f64,
    /// Turn check (not in the dissertation; a choice of this crate, see the
    /// README's Status for whether it is on by default): the best ranks (after
    /// the holding check), in blocks of 2 until one passes or this many are
    /// checked, get a rapier simulation of the coupled jaws closing on the
    /// object where it rests on the pick ground plane
    /// ([`crate::closing_sim`], [`RankedGrasp::closing_sim`]). Ranks whose
    /// object turns more than `turn_max` or escapes go after the checked
    /// ones that pass (least turn first), before the unchecked rest.
    /// 0 switches it off; it is skipped without a pick ground plane or with
    /// an unknown torque limit (`GripperParams::max_closing_torque` = 0).
    /// Missing in serialized data = 0.
    #[serde(default)]
    pub turn_check_top: usize,
    /// Largest accepted turn of the object while the jaws close, rad
    /// (default 10°, a choice of this crate).
    #[serde(default = "default_turn_max")]
    pub turn_max: f64,
    /// Parameters of the closing simulation of the turn check.
    #[serde(default)]
    pub closing_sim: ClosingSimParams,
    /// Turn-risk check (not in the dissertation; a choice of this crate, see
    /// the README's Status for whether it is on by default): among the best
    /// this many ranks after the holding check (stopping at the first rank
    /// predicted not to hold), grasps whose [`TurnIndicators::roll_risk`]
    /// (closing shift × roll lever of the first jaw's push, m²) exceeds
    /// `turn_risk_max` go after the ones that pass (which keep their order),
    /// least risk first, before the rest. Quasi-static, no simulation.
    /// 0 switches it off. Missing in serialized data = 0.
    #[serde(default)]
    pub turn_risk_top: usize,
    /// Largest accepted roll risk of the turn-risk check, m² (default
    /// 0.008, a choice of this crate; see the README).
    #[serde(default = "default_turn_risk_max")]
    pub turn_risk_max: f64,
    /// Cell edge of the point index used for collision queries, m.
    pub grid_cell: f64,
    /// Evaluate hypotheses in parallel with rayon.
    pub parallel: bool,
    /// Compute the Ferrari–Canny ε (on the `epsilon_top` best ranks).
    pub compute_epsilon: bool,
    /// The Clarabel LP and ε run on the best this many ranks (the LP costs
    /// ~0.2 ms, ε ~1 ms per grasp); the others carry the analytic test only
    /// (`lp_margin` NaN, `epsilon` 0).
    pub epsilon_top: usize,
    /// Seed of the sample selection.
    pub seed: u64,
    /// Planning-cloud parameters.
    pub cloud: CloudParams,
}

/// Holding check: ranks per parallel block.
const HOLD_BLOCK: usize = 20;
/// Holding check: stop after the block in which this many ranks passed.
const HOLD_ENOUGH: usize = 10;

fn default_hold_check_top() -> usize {
    100
}
fn default_hold_safety() -> f64 {
    1.5
}
fn default_hold_angle_margin() -> f64 {
    5f64.to_radians()
}
fn default_wedge_max_fraction() -> Option<f64> {
    Some(0.5)
}
fn default_density() -> f64 {
    2700.0
}
fn nan() -> f64 {
    f64::NAN
}
fn default_push_max() -> f64 {
    0.10
}
fn default_push_tip_free() -> f64 {
    0.01
}
fn default_ground_friction() -> f64 {
    0.6
}
fn default_support_tolerance() -> f64 {
    0.03
}
fn default_turn_risk_max() -> f64 {
    0.008
}
fn default_turn_max() -> f64 {
    10f64.to_radians()
}
/// Turn check: ranks per (parallel) block.
const TURN_BLOCK: usize = 2;

impl Default for PlannerParams {
    fn default() -> Self {
        let d = std::f64::consts::PI / 180.0;
        Self {
            num_samples: 2000,
            rot_y_angles: vec![0.0, 45.0 * d],
            rot_z_angles: vec![-60.0 * d, -30.0 * d, 0.0, 30.0 * d, 60.0 * d],
            opening_fractions: vec![1.0, 0.8, 0.6],
            normal_radius: 0.1,
            approach_margin: 0.05,
            clearance: 0.01,
            min_depth: 0.05,
            patch_tolerance: 0.02,
            cone_edges: 4,
            align_keep_fraction: 0.5,
            align_keep_min: 40,
            enc_keep_fraction: 0.5,
            enc_keep_min: 20,
            load_rank_top: 0,
            max_closing_push: 0.05,
            coupled_closing: true,
            friction_margin: 0.0,
            hold_check_top: default_hold_check_top(),
            hold_safety: default_hold_safety(),
            hold_jaw_faces: false,
            hold_angle_margin: default_hold_angle_margin(),
            hold_at_opening: false,
            hold_faces_min_mass: None,
            hold_required: false,
            wedge_max_fraction: default_wedge_max_fraction(),
            object_density: default_density(),
            push_check: false,
            push_max_distance: default_push_max(),
            push_tip_free: default_push_tip_free(),
            ground_friction: default_ground_friction(),
            support_tolerance: default_support_tolerance(),
            turn_check_top: 0,
            turn_max: default_turn_max(),
            closing_sim: ClosingSimParams::default(),
            turn_risk_top: 0,
            turn_risk_max: default_turn_risk_max(),
            grid_cell: 0.15,
            parallel: true,
            compute_epsilon: true,
            epsilon_top: 20,
            seed: 0,
            cloud: CloudParams::default(),
        }
    }
}

impl PlannerParams {
    /// Defaults scaled for the 10 cm small-arm gripper (hand-sized stones).
    pub fn small_arm() -> Self {
        Self {
            normal_radius: 0.01,
            approach_margin: 0.005,
            clearance: 0.001,
            min_depth: 0.005,
            patch_tolerance: 0.002,
            grid_cell: 0.015,
            cloud: CloudParams {
                voxel_size: 0.003,
                target_voxel_size: 0.002,
                ray_radius: 0.005,
                ..CloudParams::default()
            },
            ..Self::default()
        }
    }

    /// Checks every field.
    ///
    /// # Errors
    /// Zero samples, empty angle lists, non-finite angles, fractions outside
    /// `(0, 1]`, non-positive lengths, keep fractions outside `(0, 1]`.
    pub fn validate(&self) -> Result<()> {
        if self.num_samples == 0 {
            return Err(GraspError::InvalidParameter {
                name: "num_samples",
                value: 0.0,
                reason: "must be > 0",
            });
        }
        for (name, v) in [
            ("rot_y_angles", &self.rot_y_angles),
            ("rot_z_angles", &self.rot_z_angles),
        ] {
            if v.is_empty() || v.iter().any(|a| !a.is_finite()) {
                return Err(GraspError::InvalidParameter {
                    name,
                    value: v.len() as f64,
                    reason: "must be a non-empty list of finite angles",
                });
            }
        }
        if self.opening_fractions.is_empty()
            || self
                .opening_fractions
                .iter()
                .any(|f| !(f.is_finite() && *f > 0.0 && *f <= 1.0))
        {
            return Err(GraspError::InvalidParameter {
                name: "opening_fractions",
                value: self.opening_fractions.len() as f64,
                reason: "must be a non-empty list of values in (0, 1]",
            });
        }
        positive("normal_radius", self.normal_radius)?;
        non_negative("approach_margin", self.approach_margin)?;
        non_negative("clearance", self.clearance)?;
        non_negative("min_depth", self.min_depth)?;
        non_negative("patch_tolerance", self.patch_tolerance)?;
        non_negative("max_closing_push", self.max_closing_push)?;
        non_negative("friction_margin", self.friction_margin)?;
        if !(self.hold_angle_margin.is_finite() && self.hold_angle_margin.abs() < 0.5) {
            return Err(GraspError::InvalidParameter {
                name: "hold_angle_margin",
                value: self.hold_angle_margin,
                reason: "must be finite and below 0.5 rad in magnitude",
            });
        }
        positive("object_density", self.object_density)?;
        if let Some(f) = self.wedge_max_fraction
            && !(f.is_finite() && (0.0..=1.0).contains(&f))
        {
            return Err(GraspError::InvalidParameter {
                name: "wedge_max_fraction",
                value: f,
                reason: "must be in [0, 1]",
            });
        }
        if let Some(m) = self.hold_faces_min_mass {
            positive("hold_faces_min_mass", m)?;
        }
        non_negative("push_max_distance", self.push_max_distance)?;
        non_negative("push_tip_free", self.push_tip_free)?;
        non_negative("ground_friction", self.ground_friction)?;
        non_negative("support_tolerance", self.support_tolerance)?;
        non_negative("turn_max", self.turn_max)?;
        non_negative("turn_risk_max", self.turn_risk_max)?;
        self.closing_sim.validate()?;
        if !(self.hold_safety.is_finite() && self.hold_safety >= 1.0) {
            return Err(GraspError::InvalidParameter {
                name: "hold_safety",
                value: self.hold_safety,
                reason: "must be finite and >= 1",
            });
        }
        positive("grid_cell", self.grid_cell)?;
        for (name, f) in [
            ("align_keep_fraction", self.align_keep_fraction),
            ("enc_keep_fraction", self.enc_keep_fraction),
        ] {
            if !(f.is_finite() && f > 0.0 && f <= 1.0) {
                return Err(GraspError::InvalidParameter {
                    name,
                    value: f,
                    reason: "must be in (0, 1]",
                });
            }
        }
        if self.cone_edges < 3 {
            return Err(GraspError::InvalidParameter {
                name: "cone_edges",
                value: self.cone_edges as f64,
                reason: "need at least 3",
            });
        }
        self.cloud.validate()
    }
}

/// Why no feasible grasp was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum NoGraspReason {
    /// No sample produced a gripper pose whose jaws enclose the target (e.g.
    /// the object is larger than the aperture everywhere).
    NoHypotheses,
    /// Poses enclosing the target exist, but every one collides with the
    /// environment at the place (or would touch a non-target point).
    AllCollideAtPlace,
    /// Hypotheses exist but none is force closure.
    NoneForceClosure,
    /// Force-closure grasps exist but all collide at the pick site: the
    /// caller should reorient the object (§5.3).
    AllCollideAtPick,
    /// Collision-free force-closure grasps exist, but none of the ranks the
    /// holding check examined is predicted to hold the object's weight
    /// (only with `PlannerParams::hold_required`): the caller should
    /// reorient the object or use a stronger gripper.
    NoneHolds,
}

/// The three costs of the ranking cascade.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GraspCosts {
    /// Eq. (5.1): angle between `n_place,des` and the approach direction, rad.
    pub align: f64,
    /// Eq. (4.6): `r_CoMᵀ n_app`, m.
    pub enclosing: f64,
    /// Eq. (4.7): distance of the centroid from the approach line, m.
    pub distance: f64,
}

/// One feasible grasp with its rank data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RankedGrasp {
    /// 0 = best.
    pub rank: usize,
    /// Last cascade stage the grasp survived (1 = alignment only, 3 = all).
    pub stage: u8,
    /// TCP pose at the place, jaws open.
    pub t_map_tcp_place: Isometry3<f64>,
    /// TCP pose at the pick, jaws open.
    pub t_map_tcp_pick: Isometry3<f64>,
    /// Opening angle while approaching, rad.
    pub opening_angle: f64,
    /// Aperture while approaching, m.
    pub aperture: f64,
    /// Length of the approach stroke, m.
    pub travel: f64,
    /// Contacts at the place (map frame).
    pub contacts_place: [Contact; 2],
    /// Jaw angles at contact (left, right), rad: the jaws close from
    /// `opening_angle` to these.
    pub contact_angles: [f64; 2],
    /// Approach direction at the place (unit).
    pub approach_place: Vector3<f64>,
    /// Ranking costs.
    pub costs: GraspCosts,
    /// Ferrari–Canny ε (0 if not computed).
    pub epsilon: f64,
    /// Force-closure LP margin (NaN if the LP was not run on this rank).
    pub lp_margin: f64,
    /// Load capacity (NaN if not computed, i.e. outside the best
    /// `load_rank_top`): the largest weight the two contacts hold per unit
    /// of total jaw normal force ([`crate::force_closure::load_capacity`]),
    /// the smaller of the values with gravity at the pick and at the place
    /// orientation, acting at the centroid. Holding an object of weight `W`
    /// needs a squeeze of at least `W / load_capacity`.
    pub load_capacity: f64,
    /// Distance the object is pushed while the coupled jaws close (m). With
    /// `PlannerParams::coupled_closing` on it is the modelled shift
    /// `|Hypothesis::closing_shift|`; without, a rough estimate: half the
    /// difference of the two static contact angles times the mean distance
    /// of the contacts from their hinges.
    pub closing_push: f64,
    /// Signed shift of the object along the TCP `y` axis while the coupled
    /// jaws close, m ([`Hypothesis::closing_shift`]; 0 for the static
    /// closing model).
    #[serde(default)]
    pub closing_shift: f64,
    /// Closing asymmetry, rad ([`Hypothesis::closing_angle_gap`]): the angle
    /// the second jaw still has to close when the first one touches.
    /// Diagnostic, not used in the ranking.
    #[serde(default)]
    pub closing_angle_gap: f64,
    /// Holding capacity, N (NaN if not computed, i.e. outside the best
    /// `PlannerParams::hold_check_top` ranks or with an unknown torque
    /// limit): the largest weight the closing drive holds with these
    /// contacts ([`crate::force_closure::weighted_load_capacity`], the
    /// smaller of pick and place orientation). The grasp is predicted to
    /// hold if it is at least `hold_safety` × the object's weight.
    #[serde(default = "nan")]
    pub hold_capacity: f64,
    /// Push check of the coupled closing at the pick
    /// ([`PlannerParams::push_check`]; the default value, NaN forces and
    /// accepted, if the check is off).
    #[serde(default)]
    pub push: PushPrediction,
    /// Turn check: the simulated closing at the pick
    /// ([`PlannerParams::turn_check_top`]; the default value, unchecked and
    /// accepted, outside the checked ranks).
    #[serde(default)]
    pub closing_sim: ClosingSimResult,
    /// Quasi-static turn indicators at the pick ([`crate::turn_risk`]),
    /// computed for every grasp (NaN if the contacts coincide).
    #[serde(default)]
    pub turn: TurnIndicators,
}

/// Counts per stage.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PlanStats {
    /// Surface samples used.
    pub samples: usize,
    /// (sample, orientation) pairs evaluated.
    pub orientations: usize,
    /// Hypotheses detected.
    pub hypotheses: usize,
    /// Pairs rejected by the environment at the place.
    pub blocked_at_place: usize,
    /// Hypotheses passing the antipodal pre-filter.
    pub antipodal: usize,
    /// Hypotheses passing the force-closure test.
    pub force_closure: usize,
    /// Force-closure hypotheses collision-free at the pick.
    pub free_at_pick: usize,
    /// Planning-cloud environment points at the place.
    pub place_env_points: usize,
    /// Target points at the place.
    pub target_points: usize,
    /// Environment points at the pick.
    pub pick_env_points: usize,
    /// Ranks checked by the holding check.
    #[serde(default)]
    pub hold_checked: usize,
    /// Of those, the ones predicted not to hold (ranked last).
    #[serde(default)]
    pub hold_failed: usize,
    /// Object weight used by the holding check, N.
    #[serde(default)]
    pub weight: f64,
    /// Grasps rejected by the push check (ranked after the accepted ones).
    #[serde(default)]
    pub push_rejected: usize,
    /// Ranks simulated by the turn check.
    #[serde(default)]
    pub turn_checked: usize,
    /// Of those, the ones rejected (turned more than `turn_max` or escaped).
    #[serde(default)]
    pub turn_rejected: usize,
    /// Ranks looked at by the turn-risk check
    /// ([`PlannerParams::turn_risk_top`]).
    #[serde(default)]
    pub turn_risk_checked: usize,
    /// Of those, the ones moved back (roll risk above `turn_risk_max`).
    #[serde(default)]
    pub turn_risk_rejected: usize,
    /// Grasps moved back by the wedge check
    /// ([`PlannerParams::wedge_max_fraction`]).
    #[serde(default)]
    pub wedge_rejected: usize,
}

/// Wall-clock time per stage, s.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimings {
    /// Planning clouds (place and pick).
    pub cloud: f64,
    /// Sampling and detection of hypotheses.
    pub sampling: f64,
    /// Antipodal pre-filter and the exact two-contact test.
    pub force_closure: f64,
    /// Collision at the pick.
    pub collision: f64,
    /// Costs, cascade, LP and ε on the top ranks (including the turn check).
    pub ranking: f64,
    /// Of `ranking`: the turn check's closing simulations.
    #[serde(default)]
    pub turn_check: f64,
    /// Everything.
    pub total: f64,
}

/// Result of [`plan_grasps`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspPlan {
    /// Feasible grasps, best first (full list for fall-back after a slip).
    pub grasps: Vec<RankedGrasp>,
    /// Set iff `grasps` is empty.
    pub no_grasp: Option<NoGraspReason>,
    /// Desired placement direction used for the alignment cost.
    pub placement_direction: Vector3<f64>,
    /// Counts.
    pub stats: PlanStats,
    /// Timing breakdown.
    pub timings: StageTimings,
}

/// What to plan for: the object, and the pick and place sites.
#[derive(Debug, Clone, Copy)]
pub struct PlanRequest<'a> {
    /// The object model (mesh, closed).
    pub object: &'a ObjectModel,
    /// Pick site (object at its current pose).
    pub pick: SiteInputs<'a>,
    /// Place site (object at its desired pose).
    pub place: SiteInputs<'a>,
}

/// Hypotheses detected on a planning cloud, with reject counts.
#[derive(Debug, Clone)]
pub struct Detection {
    /// Detected hypotheses.
    pub hypotheses: Vec<Hypothesis>,
    /// (sample, orientation) pairs tried.
    pub tried: usize,
    /// Pairs rejected because of the environment.
    pub blocked: usize,
    /// Samples used.
    pub samples: usize,
}

/// Runs grasp detection on a planning cloud (§4.4.2): samples only on the
/// target, frames from eq. (4.4), all rotations and opening angles.
///
/// # Errors
/// Invalid parameters; a cloud with fewer than 3 target points.
pub fn detect_hypotheses(
    gripper: &Gripper,
    params: &PlannerParams,
    cloud: &PlanningCloud,
) -> Result<Detection> {
    params.validate()?;
    let nt = cloud.target_points.len();
    if nt < 3 {
        return Err(GraspError::InvalidCloud {
            name: "target_points",
            reason: format!("need at least 3 target points, got {nt}"),
        });
    }
    let mut all = cloud.target_points.clone();
    all.extend_from_slice(&cloud.env_points);
    let grid = PointGrid::new(&all, params.grid_cell);
    let tgrid = PointGrid::new(&cloud.target_points, params.normal_radius.max(1e-6));
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let mut samples: Vec<usize> = if params.num_samples >= nt {
        (0..nt).collect()
    } else {
        sample_indices(&mut rng, nt, params.num_samples).into_vec()
    };
    samples.sort_unstable();
    let openings: Vec<f64> = params
        .opening_fractions
        .iter()
        .map(|f| gripper.opening_angle_for_aperture(f * gripper.max_aperture()))
        .collect();
    let rots: Vec<Rotation3<f64>> = params
        .rot_y_angles
        .iter()
        .flat_map(|&ay| {
            params.rot_z_angles.iter().map(move |&az| {
                Rotation3::from_axis_angle(&Vector3::y_axis(), ay)
                    * Rotation3::from_axis_angle(&Vector3::z_axis(), az)
            })
        })
        .collect();
    let set = SweepSettings {
        margin: params.approach_margin,
        clearance: params.clearance,
        min_depth: params.min_depth,
        patch_tolerance: params.patch_tolerance,
        edge_tolerance: params.patch_tolerance.max(params.cloud.voxel_size),
        coupled: params.coupled_closing,
    };
    let sweep = SweepModel::new(gripper, &openings, set);
    let r2 = params.normal_radius * params.normal_radius;
    let per_sample = |buf: &mut (Scratch, Slab), &si: &usize| {
        let p = cloud.target_points[si];
        let mut ball = Vec::new();
        let d = Vector3::repeat(params.normal_radius);
        tgrid.for_each_in_box(&(p - d), &(p + d), |id, q| {
            if (q - p).norm_squared() <= r2 {
                ball.push(cloud.target_normals[id as usize]);
            }
        });
        let frame = local_frame(&cloud.target_normals[si], &ball);
        let mut out = Vec::new();
        let mut blocked = 0usize;
        let hand: Vec<Rotation3<f64>> = rots.iter().map(|r| frame * r).collect();
        let (buf, slab) = buf;
        // Consecutive orientations with the same hand `z` axis (the `z`
        // rotations of one `y` rotation) share one gathered slab.
        let mut start = 0;
        while start < hand.len() {
            let mut end = start + 1;
            while end < hand.len() && same_z_axis(&hand[start], &hand[end]) {
                end += 1;
            }
            gather_slab(&grid, &p, &hand[start..end], &sweep, slab);
            for rot in &hand[start..end] {
                match try_orientation(
                    gripper,
                    slab,
                    &cloud.target_normals,
                    &p,
                    rot,
                    &sweep,
                    buf,
                    si,
                ) {
                    Ok(h) => out.push(h),
                    Err(Reject::Environment) => blocked += 1,
                    Err(Reject::NoEnclosure) => {}
                }
            }
            start = end;
        }
        (out, blocked)
    };
    let results: Vec<(Vec<Hypothesis>, usize)> = if params.parallel {
        samples
            .par_iter()
            .map_init(<(Scratch, Slab)>::default, per_sample)
            .collect()
    } else {
        let mut buf = <(Scratch, Slab)>::default();
        samples.iter().map(|s| per_sample(&mut buf, s)).collect()
    };
    let blocked = results.iter().map(|r| r.1).sum();
    let hypotheses = results.into_iter().flat_map(|r| r.0).collect();
    Ok(Detection {
        hypotheses,
        tried: samples.len() * rots.len(),
        blocked,
        samples: samples.len(),
    })
}

fn keep_best<T>(v: &mut Vec<T>, fraction: f64, min: usize, key: impl Fn(&T) -> f64) -> Vec<T> {
    v.sort_by(|a, b| key(a).total_cmp(&key(b)));
    let keep = ((v.len() as f64 * fraction).ceil() as usize)
        .max(min)
        .min(v.len());
    v.split_off(keep)
}

fn map_par<T: Sync, U: Send>(parallel: bool, v: &[T], f: impl Fn(&T) -> U + Sync + Send) -> Vec<U> {
    if parallel {
        v.par_iter().map(f).collect()
    } else {
        v.iter().map(f).collect()
    }
}

/// Plans grasps that are collision-free at the place and at the pick and force
/// closure, ranked by the cost cascade.
///
/// # Errors
/// Invalid parameters, clouds or poses (see [`GraspError`]).
pub fn plan_grasps(
    gripper: &Gripper,
    params: &PlannerParams,
    req: &PlanRequest<'_>,
) -> Result<GraspPlan> {
    params.validate()?;
    let t0 = Instant::now();
    let mut timings = StageTimings::default();
    let mut stats = PlanStats::default();
    let obj = req.object;

    let pick_params = CloudParams {
        constraint_plane: false,
        ..params.cloud.clone()
    };
    // the own-point options are for a site whose map sees the object: the pick
    let place_params = CloudParams {
        own_inside: false,
        own_margin: None,
        ..params.cloud.clone()
    };
    let place_cloud =
        || build_cloud_inner(obj, &req.place, gripper.max_aperture(), &place_params, true);
    let pick_cloud =
        || build_cloud_inner(obj, &req.pick, gripper.max_aperture(), &pick_params, false);
    // The two clouds are independent: build them at the same time.
    let (place, pick) = if params.parallel {
        rayon::join(place_cloud, pick_cloud)
    } else {
        (place_cloud(), pick_cloud())
    };
    let (place, pick) = (place?, pick?);
    stats.place_env_points = place.env_points.len();
    stats.target_points = place.target_points.len();
    stats.pick_env_points = pick.env_points.len();
    timings.cloud = t0.elapsed().as_secs_f64();

    let t1 = Instant::now();
    let det = detect_hypotheses(gripper, params, &place)?;
    stats.samples = det.samples;
    stats.orientations = det.tried;
    stats.hypotheses = det.hypotheses.len();
    stats.blocked_at_place = det.blocked;
    timings.sampling = t1.elapsed().as_secs_f64();

    let finish = |grasps: Vec<RankedGrasp>,
                  reason: Option<NoGraspReason>,
                  stats: PlanStats,
                  mut timings: StageTimings| {
        timings.total = t0.elapsed().as_secs_f64();
        GraspPlan {
            grasps,
            no_grasp: reason,
            placement_direction: place.placement_direction,
            stats,
            timings,
        }
    };
    if det.hypotheses.is_empty() {
        let reason = if det.blocked > 0 {
            NoGraspReason::AllCollideAtPlace
        } else {
            NoGraspReason::NoHypotheses
        };
        return Ok(finish(Vec::new(), Some(reason), stats, timings));
    }

    // Force closure: antipodal pre-filter, then the LP.
    let t2 = Instant::now();
    let gp = gripper.params();
    let cone = gp.friction.atan() - params.friction_margin;
    if cone <= 0.0 {
        return Err(GraspError::InvalidParameter {
            name: "friction_margin",
            value: params.friction_margin,
            reason: "must be below the friction angle atan(mu) of the gripper",
        });
    }
    let mu_plan = if params.friction_margin > 0.0 {
        cone.tan()
    } else {
        gp.friction
    };
    let model = FrictionModel {
        mu: mu_plan,
        torsional_length: gp.torsional_friction_length,
        cone_edges: params.cone_edges,
    };
    let centroid = place.centroid;
    let lc = obj.char_length();
    let anti: Vec<&Hypothesis> = det
        .hypotheses
        .iter()
        .filter(|h| is_antipodal(&h.contacts[0], &h.contacts[1], mu_plan))
        .collect();
    stats.antipodal = anti.len();
    let fc_ok: Vec<(&Hypothesis, f64)> = anti
        .iter()
        .filter(|h| two_soft_contacts_force_closure(&h.contacts, &model))
        .map(|h| (*h, f64::NAN))
        .collect();
    stats.force_closure = fc_ok.len();
    timings.force_closure = t2.elapsed().as_secs_f64();
    if fc_ok.is_empty() {
        return Ok(finish(
            Vec::new(),
            Some(NoGraspReason::NoneForceClosure),
            stats,
            timings,
        ));
    }

    // Collision at the pick site.
    let t3 = Instant::now();
    let t_pick_place: Isometry3<f64> = req.pick.t_map_object * req.place.t_map_object.inverse();
    let pick_grid = PointGrid::new(&pick.env_points, params.grid_cell);
    let free: Vec<Option<(&Hypothesis, f64, Isometry3<f64>)>> =
        map_par(params.parallel, &fc_ok, |(h, m)| {
            let pose = t_pick_place * h.t_map_tcp;
            (stroke_is_free(gripper, &pick_grid, &pose, h.opening_angle, h.travel)
                && closing_is_free(
                    gripper,
                    &pick_grid,
                    &pose,
                    h.opening_angle,
                    h.contact_angles,
                )
                && req.pick.ground.is_none_or(|pl| {
                    closing_clears_plane(gripper, &pose, h.opening_angle, h.contact_angles, &pl)
                }))
            .then_some((*h, *m, pose))
        });
    let free: Vec<_> = free.into_iter().flatten().collect();
    stats.free_at_pick = free.len();
    timings.collision = t3.elapsed().as_secs_f64();
    if free.is_empty() {
        return Ok(finish(
            Vec::new(),
            Some(NoGraspReason::AllCollideAtPick),
            stats,
            timings,
        ));
    }

    // Ranking cascade.
    let t4 = Instant::now();
    let n_place = place.placement_direction;
    let palm = gripper.palm_center();
    let mass = obj.mass().unwrap_or(params.object_density * obj.volume());
    stats.weight = mass * 9.81;
    // Push check: the object resting at the pick.
    let t_pick_obj = req.pick.t_map_object;
    let resting = req.pick.ground.filter(|_| params.push_check).map(|pl| {
        let verts: Vec<Point3<f64>> = obj.vertices().iter().map(|v| t_pick_obj * v).collect();
        RestingObject::new(
            pl.normal,
            pl.offset,
            &verts,
            t_pick_obj * obj.centroid(),
            stats.weight,
            params.ground_friction,
            params.support_tolerance,
        )
    });
    let predict_push = |h: &Hypothesis, distance: f64| -> PushPrediction {
        if !params.push_check {
            return PushPrediction::default();
        }
        // The jaw that touches first pushes: with the coupled model the
        // object moves towards the left jaw (δ > 0) when the right one
        // pushes; statically, the jaw with the larger contact angle
        // touches first.
        let k = if params.coupled_closing {
            usize::from(h.closing_shift > 0.0)
        } else {
            usize::from(h.contact_angles[1] > h.contact_angles[0])
        };
        let c = t_pick_place * h.contacts[k].point;
        let f = t_pick_place.rotation * h.contacts[k].normal;
        let (slide_force, tip_force, slides) = match &resting {
            Some(r) => {
                let (s, t) = r.push_forces(&c, &f);
                (s, t, s.is_finite() && s < t)
            }
            None => (f64::NAN, f64::NAN, true),
        };
        PushPrediction {
            distance,
            slide_force,
            tip_force,
            slides,
            accepted: distance <= params.push_max_distance
                && (slides || distance <= params.push_tip_free),
        }
    };
    let centroid_at_pick = t_pick_place * centroid;
    // `t_pick_tcp`: the pick pose the collision stage computed for `h`
    let turn_at_pick = |h: &Hypothesis, t_pick_tcp: &Isometry3<f64>| -> TurnIndicators {
        let c = h.contacts.map(|c| Contact {
            point: t_pick_place * c.point,
            normal: t_pick_place.rotation * c.normal,
        });
        turn_indicators(
            &c,
            t_pick_tcp,
            h.closing_shift,
            &centroid_at_pick,
            req.pick.ground.as_ref(),
        )
        .unwrap_or_default()
    };
    let mut cands: Vec<RankedGrasp> = free
        .into_iter()
        .map(|(h, m, pick_pose)| {
            let n_app: Vector3<f64> = -(h.t_map_tcp.rotation * Vector3::x());
            let r = centroid - h.t_map_tcp * palm;
            let closing_push = if params.coupled_closing {
                h.closing_shift.abs()
            } else {
                let inv = h.t_map_tcp.inverse();
                let r = |k: usize, jaw: crate::gripper::Jaw| {
                    (inv * h.contacts[k].point - gripper.pivot(jaw)).xy().norm()
                };
                let rm = 0.5 * (r(0, crate::gripper::Jaw::Left) + r(1, crate::gripper::Jaw::Right));
                0.5 * (h.contact_angles[0] - h.contact_angles[1]).abs() * rm
            };
            RankedGrasp {
                rank: 0,
                stage: 1,
                t_map_tcp_place: h.t_map_tcp,
                t_map_tcp_pick: pick_pose,
                opening_angle: h.opening_angle,
                aperture: gripper.aperture(h.opening_angle),
                travel: h.travel,
                contacts_place: h.contacts,
                contact_angles: h.contact_angles,
                approach_place: n_app,
                costs: GraspCosts {
                    align: n_place.dot(&n_app).clamp(-1.0, 1.0).acos(),
                    enclosing: r.dot(&n_app),
                    distance: r.cross(&n_app).norm(),
                },
                epsilon: 0.0,
                lp_margin: m,
                load_capacity: f64::NAN,
                hold_capacity: f64::NAN,
                closing_push,
                closing_shift: h.closing_shift,
                closing_angle_gap: h.closing_angle_gap,
                push: predict_push(h, closing_push),
                closing_sim: ClosingSimResult::default(),
                turn: turn_at_pick(h, &pick_pose),
            }
        })
        .collect();
    let out1 = keep_best(
        &mut cands,
        params.align_keep_fraction,
        params.align_keep_min,
        |g| g.costs.align,
    );
    let out2 = keep_best(
        &mut cands,
        params.enc_keep_fraction,
        params.enc_keep_min,
        |g| g.costs.enclosing,
    );
    cands.sort_by(|a, b| a.costs.distance.total_cmp(&b.costs.distance));
    for g in cands.iter_mut() {
        g.stage = 3;
    }
    // Load stage: gravity (-z of the map) as seen by the object at the pick
    // and at the place, expressed in the place frame of the contacts.
    let g_place = -Vector3::z();
    let g_pick = req.place.t_map_object.rotation
        * (req.pick.t_map_object.rotation.inverse() * -Vector3::z());
    let n_load = params.load_rank_top.min(cands.len());
    let caps: Vec<Result<f64>> = map_par(params.parallel, &cands[..n_load], |g| {
        let w = primitive_wrenches(&g.contacts_place, &centroid, lc, &model)?;
        let mut k = f64::INFINITY;
        for gd in [g_pick, g_place] {
            let we = weight_wrench(&gd, &centroid, &centroid, lc)?;
            k = k.min(load_capacity(&w, &we)?);
        }
        Ok(k)
    });
    for (g, k) in cands.iter_mut().zip(caps) {
        g.load_capacity = k?;
    }
    let max_push = params.max_closing_push;
    cands[..n_load].sort_by(|a, b| {
        let (fa, fb) = (a.closing_push <= max_push, b.closing_push <= max_push);
        fb.cmp(&fa).then(if fa && fb {
            b.load_capacity.total_cmp(&a.load_capacity)
        } else {
            a.costs.distance.total_cmp(&b.costs.distance)
        })
    });
    let mut ranked = cands;
    ranked.extend(out2.into_iter().map(|mut g| {
        g.stage = 2;
        g
    }));
    ranked.extend(out1);
    if params.push_check {
        // Accepted pushes first (stage-3 survivors by push distance, the
        // rest in cascade order), then the rejected ones in cascade order.
        let (mut ok, bad): (Vec<_>, Vec<_>) = ranked.into_iter().partition(|g| g.push.accepted);
        stats.push_rejected = bad.len();
        let n3 = ok.iter().take_while(|g| g.stage == 3).count();
        ok[..n3].sort_by(|a, b| a.push.distance.total_cmp(&b.push.distance));
        ok.extend(bad);
        ranked = ok;
    }
    // Wedge check: jaws tilted open by more than the limit at their
    // contacts push the object out of the mouth; those go last. Applied
    // before the holding check (so it checks the others first) and again
    // after it (its reordering must not bring them forward again).
    let wedge_limit = params.wedge_max_fraction.map(|f| f * gp.friction.atan());
    let wedge_last = |ranked: Vec<RankedGrasp>| -> (Vec<RankedGrasp>, usize) {
        match wedge_limit {
            Some(limit) => {
                let (mut ok, bad): (Vec<_>, Vec<_>) = ranked
                    .into_iter()
                    .partition(|g| g.contact_angles[0].max(g.contact_angles[1]) <= limit);
                let n = bad.len();
                ok.extend(bad);
                (ok, n)
            }
            None => (ranked, 0),
        }
    };
    (ranked, stats.wedge_rejected) = wedge_last(ranked);
    // Holding check: can the closing drive hold the weight (and its moment
    // about the contact line) with these contacts?
    let t_max = gp.max_closing_torque;
    let n_hold = if t_max > 0.0 {
        params.hold_check_top.min(ranked.len())
    } else {
        0
    };
    let same_gravity = (g_pick - g_place).norm() <= 1e-12;
    let dirs: &[Vector3<f64>] = if same_gravity {
        &[g_place]
    } else {
        &[g_pick, g_place]
    };
    // Per-object switch by estimated mass (`hold_faces_min_mass`).
    let heavy = params.hold_faces_min_mass.is_some_and(|m| mass >= m);
    let hold_faces = params.hold_jaw_faces || heavy;
    let hold_at_opening = params.hold_at_opening || heavy;
    let hold = |g: &RankedGrasp| -> Result<f64> {
        let contacts = if hold_faces {
            let angles = stall_angles(
                g.contact_angles,
                g.opening_angle,
                params.hold_angle_margin,
                hold_at_opening,
            );
            jaw_face_contacts(gripper, &g.t_map_tcp_place, &g.contacts_place, angles)?
        } else {
            g.contacts_place
        };
        drive_hold_capacity(
            gripper,
            &g.t_map_tcp_place,
            &contacts,
            &centroid,
            lc,
            &model,
            dirs,
        )
    };
    let need = params.hold_safety * stats.weight;
    let mut fails = vec![false; ranked.len()];
    // In blocks of HOLD_BLOCK ranks, until HOLD_ENOUGH have passed (the
    // LP costs ~0.1 ms; the order of the passing ones does not depend on
    // the block size, only how far down failing ones are searched).
    let mut checked = 0;
    let mut passed = 0;
    while checked < n_hold && passed < HOLD_ENOUGH {
        let end = (checked + HOLD_BLOCK).min(n_hold);
        let caps = map_par(params.parallel, &ranked[checked..end], hold);
        for (i, c) in (checked..end).zip(caps) {
            let k = c?;
            ranked[i].hold_capacity = k;
            fails[i] = k < need;
            passed += usize::from(!fails[i]);
        }
        checked = end;
    }
    let n_hold = checked;
    stats.hold_checked = n_hold;
    stats.hold_failed = fails.iter().filter(|f| **f).count();
    if stats.hold_failed > 0 {
        // The checked ranks: the ones predicted to hold first (cascade
        // order), then the predicted failures, the most capable first (so
        // the top rank of an object too heavy for every grasp is the one
        // that comes closest); the unchecked rest keeps its order behind.
        let rest = ranked.split_off(n_hold);
        let (mut ok, mut bad): (Vec<_>, Vec<_>) =
            ranked.into_iter().zip(fails).partition(|(_, f)| !*f);
        bad.sort_by(|a, b| b.0.hold_capacity.total_cmp(&a.0.hold_capacity));
        ok.append(&mut bad);
        ranked = ok.into_iter().map(|(g, _)| g).collect();
        ranked.extend(rest);
        (ranked, _) = wedge_last(ranked);
    }
    if params.hold_required && n_hold > 0 && stats.hold_failed == n_hold {
        timings.ranking = t4.elapsed().as_secs_f64();
        return Ok(finish(
            Vec::new(),
            Some(NoGraspReason::NoneHolds),
            stats,
            timings,
        ));
    }
    // Turn-risk check (quasi-static) on the leading ranks that hold.
    if params.turn_risk_top > 0 {
        let n = ranked
            .iter()
            .take(params.turn_risk_top)
            .take_while(|g| g.hold_capacity.is_nan() || g.hold_capacity >= need)
            .count();
        let rest = ranked.split_off(n);
        let risk = |g: &RankedGrasp| {
            let r = g.turn.roll_risk();
            if r.is_nan() { f64::INFINITY } else { r }
        };
        let (mut ok, mut bad): (Vec<_>, Vec<_>) = ranked
            .into_iter()
            .partition(|g| risk(g) <= params.turn_risk_max);
        stats.turn_risk_checked = n;
        stats.turn_risk_rejected = bad.len();
        bad.sort_by(|a, b| risk(a).total_cmp(&risk(b)));
        ok.append(&mut bad);
        ok.extend(rest);
        ranked = ok;
    }
    // Turn check: simulate the closing at the pick for the best ranks.
    let t_turn = Instant::now();
    let n_turn = match req.pick.ground {
        Some(_) if t_max > 0.0 => params.turn_check_top.min(ranked.len()),
        _ => 0,
    };
    if n_turn > 0 {
        let ground = req.pick.ground;
        let verts: Vec<Point3<f64>> = obj.vertices().iter().map(|v| t_pick_obj * v).collect();
        let centroid_pick = t_pick_obj * obj.centroid();
        let sim = |g: &RankedGrasp| -> Result<ClosingSimResult> {
            match &ground {
                Some(pl) => simulate_closing(
                    gripper,
                    &params.closing_sim,
                    &verts,
                    &centroid_pick,
                    mass,
                    params.ground_friction,
                    pl,
                    &g.t_map_tcp_pick,
                    g.opening_angle,
                ),
                None => Ok(ClosingSimResult::default()),
            }
        };
        let mut checked = 0;
        let mut passed = 0;
        while checked < n_turn && passed == 0 {
            let end = (checked + TURN_BLOCK).min(n_turn);
            let res = map_par(params.parallel, &ranked[checked..end], sim);
            for (i, r) in (checked..end).zip(res) {
                let mut r = r?;
                r.accepted = r.checked && !r.closed_through && r.turn <= params.turn_max;
                passed += usize::from(r.accepted);
                ranked[i].closing_sim = r;
            }
            checked = end;
        }
        stats.turn_checked = checked;
        let rest = ranked.split_off(checked);
        let (mut ok, mut bad): (Vec<_>, Vec<_>) =
            ranked.into_iter().partition(|g| g.closing_sim.accepted);
        stats.turn_rejected = bad.len();
        // Rejected: the least turn first, escapes last.
        let key = |g: &RankedGrasp| {
            if g.closing_sim.closed_through {
                f64::INFINITY
            } else {
                g.closing_sim.turn
            }
        };
        bad.sort_by(|a, b| key(a).total_cmp(&key(b)));
        ok.append(&mut bad);
        ok.extend(rest);
        ranked = ok;
    }
    timings.turn_check = t_turn.elapsed().as_secs_f64();
    for (i, g) in ranked.iter_mut().enumerate() {
        g.rank = i;
    }
    // Clarabel LP (and ε) on the best ranks: confirms the analytic test and
    // gives the margin; a disagreement drops the grasp.
    let top = params.epsilon_top.min(ranked.len());
    let checks: Vec<Result<(bool, f64, f64)>> = map_par(params.parallel, &ranked[..top], |g| {
        let w = primitive_wrenches(&g.contacts_place, &centroid, lc, &model)?;
        let t = force_closure_lp(&w)?;
        let eps = if params.compute_epsilon && t.force_closure {
            epsilon_quality(&w)?
        } else {
            0.0
        };
        Ok((t.force_closure, t.margin, eps))
    });
    let mut drop = vec![false; ranked.len()];
    for (i, c) in checks.into_iter().enumerate() {
        let (ok, margin, eps) = c?;
        ranked[i].lp_margin = margin;
        ranked[i].epsilon = eps;
        drop[i] = !ok;
    }
    let mut i = 0;
    ranked.retain(|_| {
        i += 1;
        !drop[i - 1]
    });
    for (i, g) in ranked.iter_mut().enumerate() {
        g.rank = i;
    }
    timings.ranking = t4.elapsed().as_secs_f64();
    Ok(finish(ranked, None, stats, timings))
}

/// Environment points of the pick-site cloud exactly as [`plan_grasps`] uses
/// them for the collision check (no constraint plane, object's own points
/// removed).
///
/// # Errors
/// As [`crate::build_planning_cloud`].
pub fn pick_site_points(
    object: &ObjectModel,
    site: &SiteInputs<'_>,
    max_aperture: f64,
    params: &CloudParams,
) -> Result<Vec<Point3<f64>>> {
    let p = CloudParams {
        constraint_plane: false,
        ..params.clone()
    };
    Ok(build_cloud_inner(object, site, max_aperture, &p, false)?.env_points)
}
