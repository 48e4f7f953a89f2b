//! The whole reorientation planner: intermediate pose → reorientation grasp → flip sequence.

use std::time::Instant;

use nalgebra::{Isometry3, Unit, Vector3};

use crate::error::ReorientError;
use crate::flip::{FlipSequence, FlipZoneConfig, StepKind, plan_flip_sequence};
use crate::intermediate::{
    IntermediateConfig, IntermediateFailure, IntermediateOutcome, find_intermediate_pose,
};
use crate::model::{Grasp, GripperGeometry, Ground, ObjectModel};
use crate::ports::{GraspCheck, Reach, Verdict};
use crate::regrasp::{RegraspConfig, RegraspFailure, ReorientationGrasp, reorientation_grasp};
use crate::settle::all_finite;

/// All parameters of [`plan_reorientation`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReorientConfig {
    /// Intermediate pose search.
    pub intermediate: IntermediateConfig,
    /// Reorientation grasp search.
    pub regrasp: RegraspConfig,
    /// Flipping zone.
    pub flip: FlipZoneConfig,
}

/// Why planning failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlanFailure {
    /// No settled pose with a feasible desired grasp.
    NoIntermediatePose(IntermediateFailure),
    /// The intermediate pose rests on the same face as the initial pose.
    NoFlipNeeded,
    /// No reorientation grasp.
    NoReorientationGrasp(RegraspFailure),
    /// Every reorientation grasp has an unreachable gripper pose in the flipping zone.
    FlipUnreachable(StepKind),
    /// After the flip the desired grasp is not feasible (object yawed in the zone).
    DesiredGraspAfterFlip(Verdict),
}

impl PlanFailure {
    /// Short stable name for reports.
    pub fn name(&self) -> String {
        match self {
            PlanFailure::NoIntermediatePose(f) => format!("no_intermediate_pose:{f:?}"),
            PlanFailure::NoFlipNeeded => "no_flip_needed".into(),
            PlanFailure::NoReorientationGrasp(f) => format!("no_reorientation_grasp:{f:?}"),
            PlanFailure::FlipUnreachable(k) => format!("flip_unreachable:{k:?}"),
            PlanFailure::DesiredGraspAfterFlip(v) => format!("desired_grasp_after_flip:{v:?}"),
        }
    }
}

/// A complete reorientation plan (or the reason there is none).
#[derive(Debug, Clone, PartialEq)]
pub struct ReorientPlan {
    /// The intermediate pose search and its attempts.
    pub intermediate: IntermediateOutcome,
    /// The chosen reorientation grasp.
    pub regrasp: Option<ReorientationGrasp>,
    /// The flipping-zone sequence; its `t_world_final` is the planned intermediate pose.
    pub sequence: Option<FlipSequence>,
    /// Set when planning failed.
    pub failure: Option<PlanFailure>,
    /// Wall-clock planning time (s).
    pub seconds: f64,
}

impl ReorientPlan {
    /// True if a full sequence was planned.
    pub fn is_feasible(&self) -> bool {
        self.failure.is_none() && self.sequence.is_some()
    }
}

/// Plans a reorientation of `model` resting at `t_world_initial` on flat ground so that
/// `desired` (object frame) becomes feasible.
///
/// The intermediate pose is simulated at the flipping-zone centre (overriding
/// `cfg.intermediate.drop_xy`); `check` is asked about poses there and about the final
/// planned pose; `reach` about every gripper pose of the flip sequence.
///
/// # Examples
/// ```
/// use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
/// use reorient::*;
/// let (v, t) = synthetic::cuboid(Vector3::new(0.5, 0.35, 0.3));
/// let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
/// // resting on its -z face; the desired grasp approaches along object -x (needs a flip)
/// let t0 = Isometry3::translation(2.0, 0.0, 0.3);
/// let rot = UnitQuaternion::rotation_between(&Vector3::z(), &-Vector3::x()).unwrap();
/// let desired = Grasp { t_object_tcp: Isometry3::from_parts(Translation3::new(0.9, 0.0, 0.0), rot), opening: 0.3 };
/// let always = |_: &ObjectModel, _: &Isometry3<f64>, _: &Grasp| Verdict::Feasible;
/// let reach = |_: &Isometry3<f64>, _: f64| true;
/// let plan = plan_reorientation(&m, &t0, 0.0, &desired, &GripperGeometry::heap_like(),
///     &always, &reach, &ReorientConfig::default()).unwrap();
/// assert!(plan.is_feasible(), "{:?}", plan.failure);
/// ```
#[allow(clippy::too_many_arguments)]
pub fn plan_reorientation(
    model: &ObjectModel,
    t_world_initial: &Isometry3<f64>,
    initial_ground_height: f64,
    desired: &Grasp,
    gripper: &GripperGeometry,
    check: &dyn GraspCheck,
    reach: &dyn Reach,
    cfg: &ReorientConfig,
) -> Result<ReorientPlan, ReorientError> {
    let t_start = Instant::now();
    if !all_finite(t_world_initial) || !initial_ground_height.is_finite() {
        return Err(ReorientError::NonFinite("initial pose or ground height"));
    }
    gripper.validate()?;
    cfg.flip.validate()?;
    cfg.regrasp.validate()?;
    let ground = Ground::Flat {
        height: cfg.flip.ground_height,
    };
    let up0 = Unit::new_normalize(t_world_initial.rotation.inverse() * Vector3::z());
    // the drop is simulated at the flipping-zone centre, so the port sees zone poses
    let zone = cfg.flip.t_world_base
        * nalgebra::Point3::new(cfg.flip.zone_in_base[0], cfg.flip.zone_in_base[1], 0.0);
    let icfg = IntermediateConfig {
        drop_xy: [zone.x, zone.y],
        ..cfg.intermediate
    };
    let inter = find_intermediate_pose(model, &ground, desired, check, Some(up0), &icfg)?;
    let mut plan = ReorientPlan {
        intermediate: inter.clone(),
        regrasp: None,
        sequence: None,
        failure: None,
        seconds: 0.0,
    };
    let Some(t1) = inter.t_world_object else {
        plan.failure = Some(PlanFailure::NoIntermediatePose(
            inter.failure.unwrap_or(IntermediateFailure::NeverSettled),
        ));
        plan.seconds = t_start.elapsed().as_secs_f64();
        return Ok(plan);
    };
    let rg = reorientation_grasp(
        model,
        t_world_initial,
        initial_ground_height,
        &t1,
        cfg.flip.ground_height,
        gripper,
        &cfg.regrasp,
    )?;
    if rg.candidates.is_empty() {
        plan.failure = Some(match rg.failure {
            Some(RegraspFailure::NoFlipNeeded) => PlanFailure::NoFlipNeeded,
            Some(f) => PlanFailure::NoReorientationGrasp(f),
            None => PlanFailure::NoReorientationGrasp(RegraspFailure::NoJawContact),
        });
        plan.seconds = t_start.elapsed().as_secs_f64();
        return Ok(plan);
    }
    let mut last = None;
    for c in &rg.candidates {
        let seq = plan_flip_sequence(
            model,
            t_world_initial,
            initial_ground_height,
            &t1,
            c,
            gripper,
            reach,
            &cfg.flip,
        )?;
        if let Some(k) = seq.first_unreachable {
            last = Some(PlanFailure::FlipUnreachable(k));
            continue;
        }
        let v = check.check(model, &seq.t_world_final, desired);
        if v != Verdict::Feasible {
            last = Some(PlanFailure::DesiredGraspAfterFlip(v));
            continue;
        }
        plan.regrasp = Some(*c);
        plan.sequence = Some(seq);
        plan.seconds = t_start.elapsed().as_secs_f64();
        return Ok(plan);
    }
    plan.failure = last;
    plan.seconds = t_start.elapsed().as_secs_f64();
    Ok(plan)
}
