//! The whole reorientation planner: intermediate pose → reorientation grasp → flip sequence.

use std::cell::Cell;
use std::time::Instant;

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::bed::SolidGround;
use crate::error::ReorientError;
use crate::flip::{FlipSequence, FlipZoneConfig, StepKind, plan_flip_sequence_accepting};
use crate::intermediate::{
    IntermediateConfig, IntermediateFailure, IntermediateOutcome,
    find_intermediate_pose_generating, generated_grasp,
};
use crate::model::{Grasp, GripperGeometry, Ground, ObjectModel};
use crate::ports::{GraspCheck, GraspGenerator, Reach, Verdict};
use crate::regrasp::{
    RegraspConfig, RegraspFailure, ReorientationGrasp, reorientation_grasp,
    reorientation_grasp_onto,
};
use crate::settle::{all_finite, near_pose, settle, support_on_flat};

/// All parameters of [`plan_reorientation`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReorientConfig {
    /// Intermediate pose search.
    pub intermediate: IntermediateConfig,
    /// Reorientation grasp search.
    pub regrasp: RegraspConfig,
    /// Flipping zone.
    pub flip: FlipZoneConfig,
    /// Two-flip fallback: number of seeded via poses (settled drops in random orientations)
    /// tried when the intermediate pose was found but no single flip reaches it; 0 disables.
    pub two_flip_via_poses: usize,
    /// When the first intermediate pose found cannot be reached by a single flip, the
    /// search is repeated (same seed) until up to this many further feasible intermediate
    /// poses are found, and each is tried as the flip's target before the two-flip
    /// fallback; 0 disables.
    pub alternative_intermediate_poses: usize,
    /// (session 10) Onto a bed of posts ([`crate::PostCradle`]): besides the nominal
    /// release (within 3° / 3 cm), releases from the place pose shifted by ± this distance
    /// along world x and y must also come to rest within 10° / 5 cm of the (equally shifted)
    /// planned pose (m; 0 = only the nominal release, as in session 9). A stone held on three point contacts can sit on a
    /// knife edge where one simulated release lands and a slightly different one tips off.
    pub post_landing_shift: f64,
    /// (session 10) Plan a flip even when the intermediate pose found first needs none (its
    /// up direction is within `RegraspConfig::min_flip_angle` of the initial one): the
    /// search then continues with the alternative intermediate poses and the two-flip
    /// fallback, so every call is a flip problem. `false` (default) ends such plans with
    /// [`PlanFailure::NoFlipNeeded`] as before. [`ReorientPlan::no_flip_needed_first`] records
    /// it either way.
    pub force_flip: bool,
    /// (session 18) Two-flip fallback: before the seeded random via poses, try the model's
    /// stable hull faces ([`crate::rest_poses`]) as via poses, ordered by the larger of the
    /// two flip angles (initial → via, via → intermediate), up to `two_flip_via_poses` of
    /// them. Splitting a large flip into two of about half the angle keeps the middle-plane
    /// approach steeper (its tilt below the horizontal is about (π − flip angle) / 2), which
    /// a machine that reaches the zone only with a steep tool can execute. `false`
    /// (default): the random via poses only (sessions 6–17).
    pub two_flip_rest_faces: bool,
}

impl Default for ReorientConfig {
    fn default() -> Self {
        Self {
            intermediate: IntermediateConfig::default(),
            regrasp: RegraspConfig::default(),
            flip: FlipZoneConfig::default(),
            two_flip_via_poses: 8,
            alternative_intermediate_poses: 3,
            post_landing_shift: 0.003,
            force_flip: false,
            two_flip_rest_faces: false,
        }
    }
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

/// One planned flip: its reorientation grasp and flipping-zone sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedFlip {
    /// The reorientation grasp.
    pub regrasp: ReorientationGrasp,
    /// The sequence; its `t_world_final` is where the object rests after this flip.
    pub sequence: FlipSequence,
}

/// Where the grasp to be used after the flip comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GraspSource {
    /// The caller's desired grasp with this index (into the ranked list given).
    Desired(usize),
    /// A grasp returned by the grasp generator ([`GraspGenerator`]) at a settled pose,
    /// because no desired grasp was feasible there.
    Regenerated,
}

/// The grasp with which the object is to be picked from the intermediate pose and placed
/// after the flip (object frame), and where it comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspAfterFlip {
    /// The grasp (object frame).
    pub grasp: Grasp,
    /// Desired or regenerated.
    pub source: GraspSource,
}

/// A complete reorientation plan (or the reason there is none).
#[derive(Debug, Clone, PartialEq)]
pub struct ReorientPlan {
    /// The intermediate pose search and its attempts.
    pub intermediate: IntermediateOutcome,
    /// Index of the desired grasp (into the ranked list) that is feasible at the end
    /// (`None` when the plan uses a regenerated grasp, see `after_flip`).
    pub desired_index: Option<usize>,
    /// The grasp to use after the flip, feasible at the planned final pose: a desired one
    /// or, with a grasp generator, a regenerated one; set for every feasible plan.
    pub after_flip: Option<GraspAfterFlip>,
    /// The reorientation grasp of the last flip (the one ending at the intermediate pose).
    pub regrasp: Option<ReorientationGrasp>,
    /// The last flip's sequence; its `t_world_final` is the planned intermediate pose.
    pub sequence: Option<FlipSequence>,
    /// All flips in execution order: one, or two with the two-flip fallback (the first
    /// ends at a settled via pose in the zone, the second starts there).
    pub flips: Vec<PlannedFlip>,
    /// Set when planning failed (for a failed fallback: the direct flip's reason).
    pub failure: Option<PlanFailure>,
    /// Wall-clock planning time (s).
    pub seconds: f64,
    /// (session 10) The intermediate pose found first needed no flip (the plan then ends
    /// with [`PlanFailure::NoFlipNeeded`] unless [`ReorientConfig::force_flip`] is set).
    pub no_flip_needed_first: bool,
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
/// The intermediate pose is simulated at the flipping-zone centre, or in the flipping bed
/// when `cfg.flip.bed` is set (overriding `cfg.intermediate.drop_xy`, and with a bed also
/// `align_closing_axis`); `check` is asked about poses there and about the final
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
    plan_reorientation_ranked(
        model,
        t_world_initial,
        initial_ground_height,
        std::slice::from_ref(desired),
        gripper,
        check,
        reach,
        cfg,
    )
}

/// [`plan_reorientation`] for a ranked list of desired grasps (best first, e.g. every top
/// grasp the placement planner accepts at the placement pose): the intermediate pose is
/// the first settled drop at which one of them is feasible
/// ([`find_intermediate_pose_ranked`](crate::intermediate::find_intermediate_pose_ranked)); `plan.desired_index` tells which.
///
/// If the intermediate pose exists but no single flip reaches it (no reorientation grasp,
/// unreachable gripper poses, or the desired grasp infeasible after the flip), up to
/// `cfg.two_flip_via_poses` seeded via poses are tried: settled drops in random
/// orientations in the zone, such that initial → via and via → intermediate both plan.
#[allow(clippy::too_many_arguments)]
pub fn plan_reorientation_ranked(
    model: &ObjectModel,
    t_world_initial: &Isometry3<f64>,
    initial_ground_height: f64,
    desired: &[Grasp],
    gripper: &GripperGeometry,
    check: &dyn GraspCheck,
    reach: &dyn Reach,
    cfg: &ReorientConfig,
) -> Result<ReorientPlan, ReorientError> {
    plan_impl(
        model,
        t_world_initial,
        initial_ground_height,
        desired,
        gripper,
        check,
        None,
        reach,
        cfg,
    )
}

/// [`plan_reorientation_ranked`] with a placement grasp generator: the settled object is
/// handed back to the placement grasp planner (§5.3.3).
///
/// Wherever the desired grasps are all infeasible on a settled pose (a drop of the
/// intermediate search, see [`find_intermediate_pose_generating`], or the final pose of a
/// flip), `generator` is asked for grasps feasible both at that pose and at the placement
/// pose; if it returns one, the pose is accepted. `plan.after_flip` records the grasp to
/// use after the flip and whether it is desired or regenerated (`plan.desired_index` is then
/// `None`). Without the desired grasps failing the plan is the same as without a generator.
///
/// # Examples
/// ```
/// use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
/// use reorient::*;
/// let (v, t) = synthetic::cuboid(Vector3::new(0.5, 0.35, 0.3));
/// let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
/// let t0 = Isometry3::translation(2.0, 0.0, 0.3);
/// // desired: approach along object -x; never feasible according to this port
/// let rot = UnitQuaternion::rotation_between(&Vector3::z(), &-Vector3::x()).unwrap();
/// let desired = Grasp { t_object_tcp: Isometry3::from_parts(Translation3::new(0.9, 0.0, 0.0), rot), opening: 0.3 };
/// let only_regenerated = |_: &ObjectModel, _: &Isometry3<f64>, g: &Grasp| {
///     if *g == desired { Verdict::Collides } else { Verdict::Feasible }
/// };
/// // the generator offers a grasp from object +y at poses where object +y points up
/// let rot_y = UnitQuaternion::rotation_between(&Vector3::z(), &-Vector3::y()).unwrap();
/// let from_y = Grasp { t_object_tcp: Isometry3::from_parts(Translation3::new(0.0, 0.8, 0.0), rot_y), opening: 0.3 };
/// let generator = |_: &ObjectModel, t: &Isometry3<f64>| {
///     if (t.rotation * Vector3::y()).z > 0.9 { vec![from_y] } else { vec![] }
/// };
/// let reach = |_: &Isometry3<f64>, _: f64| true;
/// let plan = plan_reorientation_generating(&m, &t0, 0.0, &[desired], &GripperGeometry::heap_like(),
///     &only_regenerated, &generator, &reach, &ReorientConfig::default()).unwrap();
/// assert!(plan.is_feasible(), "{:?}", plan.failure);
/// let used = plan.after_flip.unwrap();
/// assert_eq!(used.source, GraspSource::Regenerated);
/// assert_eq!(used.grasp, from_y);
/// ```
#[allow(clippy::too_many_arguments)]
pub fn plan_reorientation_generating(
    model: &ObjectModel,
    t_world_initial: &Isometry3<f64>,
    initial_ground_height: f64,
    desired: &[Grasp],
    gripper: &GripperGeometry,
    check: &dyn GraspCheck,
    generator: &dyn GraspGenerator,
    reach: &dyn Reach,
    cfg: &ReorientConfig,
) -> Result<ReorientPlan, ReorientError> {
    plan_impl(
        model,
        t_world_initial,
        initial_ground_height,
        desired,
        gripper,
        check,
        Some(generator),
        reach,
        cfg,
    )
}

/// Yaws of the cradle search on a bed of posts when `IntermediateConfig::cradle_yaws` is 0.
const CRADLE_YAWS: usize = 12;

#[allow(clippy::too_many_arguments)]
fn plan_impl(
    model: &ObjectModel,
    t_world_initial: &Isometry3<f64>,
    initial_ground_height: f64,
    desired: &[Grasp],
    gripper: &GripperGeometry,
    check: &dyn GraspCheck,
    generator: Option<&dyn GraspGenerator>,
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
    crate::error::check_non_negative("post_landing_shift", cfg.post_landing_shift)?;
    let flat = Ground::Flat {
        height: cfg.flip.ground_height,
    };
    let up0 = Unit::new_normalize(t_world_initial.rotation.inverse() * Vector3::z());
    // the drop is simulated at the flipping-zone centre (or in the bed), so the port sees
    // zone poses
    let zone = cfg.flip.t_world_base
        * nalgebra::Point3::new(cfg.flip.zone_in_base[0], cfg.flip.zone_in_base[1], 0.0);
    let bed_solid = cfg
        .flip
        .bed
        .map(|b| b.solid_world(&cfg.flip.t_world_base, cfg.flip.ground_height));
    let (ground, icfg) = match (&cfg.flip.bed, &bed_solid) {
        (Some(bed), Some(solid)) if bed.posts.is_some() => {
            // (session 9) a cradle of posts: no trench axis, no groove; the cradle search
            // lowers the approach-down orientation at 12 yaws onto the tips
            let t_bed = bed.t_world_bed(&cfg.flip.t_world_base, cfg.flip.ground_height);
            (
                Ground::Solid(solid.clone()),
                IntermediateConfig {
                    drop_xy: [t_bed.translation.x, t_bed.translation.y],
                    cradle_yaws: if cfg.intermediate.cradle_yaws == 0 {
                        CRADLE_YAWS
                    } else {
                        cfg.intermediate.cradle_yaws
                    },
                    ..cfg.intermediate
                },
            )
        }
        (Some(bed), Some(solid)) => {
            let t_bed = bed.t_world_bed(&cfg.flip.t_world_base, cfg.flip.ground_height);
            (
                Ground::Solid(solid.clone()),
                IntermediateConfig {
                    drop_xy: [t_bed.translation.x, t_bed.translation.y],
                    align_closing_axis: Some(bed.axis_world(&cfg.flip.t_world_base)),
                    groove: cfg
                        .intermediate
                        .groove
                        .or(Some(crate::restpose::Groove::of_bed(
                            bed,
                            &cfg.flip.t_world_base,
                            cfg.flip.ground_height,
                        ))),
                    ..cfg.intermediate
                },
            )
        }
        _ => (
            flat.clone(),
            IntermediateConfig {
                drop_xy: [zone.x, zone.y],
                ..cfg.intermediate
            },
        ),
    };
    let inter = find_intermediate_pose_generating(
        model,
        &ground,
        desired,
        check,
        generator,
        Some(up0),
        &icfg,
    )?;
    let mut plan = ReorientPlan {
        intermediate: inter.clone(),
        desired_index: None,
        after_flip: None,
        regrasp: None,
        sequence: None,
        flips: Vec::new(),
        failure: None,
        seconds: 0.0,
        no_flip_needed_first: false,
    };
    let (Some(t1), Some(target)) = (
        inter.t_world_object,
        grasp_at_pose(desired, inter.grasp_index, inter.regenerated),
    ) else {
        plan.failure = Some(PlanFailure::NoIntermediatePose(
            inter.failure.unwrap_or(IntermediateFailure::NeverSettled),
        ));
        plan.seconds = t_start.elapsed().as_secs_f64();
        return Ok(plan);
    };
    let final_check = FinalCheck {
        check,
        generator,
        model,
        cfg,
        target,
        used: Cell::new(None),
    };
    let accept_final = |t: &Isometry3<f64>| final_check.accept(t);
    let ctx = FlipCtx {
        model,
        gripper,
        reach,
        cfg,
    };
    let direct = ctx.plan_one(
        t_world_initial,
        initial_ground_height,
        &t1,
        bed_solid.as_ref(),
        &accept_final,
    )?;
    let failure = match direct {
        Ok(f) => {
            plan.set_after_flip(final_check.used.get());
            plan.regrasp = Some(f.regrasp);
            plan.sequence = Some(f.sequence.clone());
            plan.flips.push(f);
            plan.seconds = t_start.elapsed().as_secs_f64();
            return Ok(plan);
        }
        Err(e) => e,
    };
    plan.failure = Some(failure);
    plan.no_flip_needed_first = failure == PlanFailure::NoFlipNeeded;
    // with `force_flip`, a first pose that needs no flip is treated like one no single
    // flip reaches: the alternatives and the two-flip fallback are tried
    let give_up_no_flip = failure == PlanFailure::NoFlipNeeded && !cfg.force_flip;
    // other intermediate poses: the search continued until up to
    // `cfg.alternative_intermediate_poses` more feasible poses are found, each tried directly
    if !give_up_no_flip && cfg.alternative_intermediate_poses > 0 {
        let more = IntermediateConfig {
            feasible_to_compare: cfg.alternative_intermediate_poses + 1,
            ..icfg
        };
        let all = find_intermediate_pose_generating(
            model,
            &ground,
            desired,
            check,
            generator,
            Some(up0),
            &more,
        )?;
        for (k, a) in all.attempts.iter().enumerate().filter(|(_, a)| {
            a.verdict == Some(Verdict::Feasible)
                && (a.t_world_object.rotation.angle_to(&t1.rotation) > 3f64.to_radians()
                    || (a.t_world_object.translation.vector - t1.translation.vector).norm() > 0.03)
        }) {
            let (Some(target), t_alt) = (
                grasp_at_pose(desired, a.grasp_index, a.regenerated),
                a.t_world_object,
            ) else {
                continue;
            };
            let alt_check = FinalCheck {
                check,
                generator,
                model,
                cfg,
                target,
                used: Cell::new(None),
            };
            let accept = |t: &Isometry3<f64>| alt_check.accept(t);
            if let Ok(f) = ctx.plan_one(
                t_world_initial,
                initial_ground_height,
                &t_alt,
                bed_solid.as_ref(),
                &accept,
            )? {
                plan.failure = None;
                plan.set_after_flip(alt_check.used.get());
                plan.intermediate = IntermediateOutcome {
                    t_world_object: Some(t_alt),
                    chosen: Some(k),
                    grasp_index: a.grasp_index,
                    regenerated: a.regenerated,
                    ..all.clone()
                };
                plan.regrasp = Some(f.regrasp);
                plan.sequence = Some(f.sequence.clone());
                plan.flips.push(f);
                plan.seconds = t_start.elapsed().as_secs_f64();
                return Ok(plan);
            }
        }
    }
    if give_up_no_flip || cfg.two_flip_via_poses == 0 {
        plan.seconds = t_start.elapsed().as_secs_f64();
        return Ok(plan);
    }
    // two-flip fallback through a settled via pose
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.intermediate.seed ^ 0x7f1f_0b5e);
    let h = cfg.flip.ground_height;
    let mut via_rotations = Vec::new();
    if cfg.two_flip_rest_faces {
        let up1 = t1.rotation.inverse() * Vector3::z();
        let mut faces: Vec<(f64, UnitQuaternion<f64>)> = crate::restpose::rest_poses(model)?
            .iter()
            .filter_map(|f| {
                let up = -f.normal.into_inner();
                let (a, b) = (up.angle(&up0.into_inner()), up.angle(&up1));
                (a.min(b) >= cfg.regrasp.min_flip_angle).then_some((a.max(b), f.rotation))
            })
            .collect();
        faces.sort_by(|x, y| x.0.total_cmp(&y.0));
        via_rotations.extend(faces.iter().take(cfg.two_flip_via_poses).map(|f| f.1));
    }
    for _ in 0..cfg.two_flip_via_poses {
        via_rotations.push(random_rotation(&mut rng));
    }
    for r in via_rotations {
        let r_iso = Isometry3::from_parts(nalgebra::Translation3::identity(), r);
        let c = r_iso * model.com();
        let start = Isometry3::from_parts(
            nalgebra::Translation3::new(
                zone.x - c.x,
                zone.y - c.y,
                h + cfg.intermediate.drop_height - model.lowest_height(&r_iso),
            ),
            r,
        );
        // via poses rest on the flat pad (with a bed, the second flip goes into it)
        let s = settle(model, &flat, &start, &cfg.intermediate.settle)?;
        if !s.settled
            || !support_on_flat(
                model,
                &s.t_world_object,
                h,
                cfg.intermediate.settle.support_tolerance,
            )
            .is_supported(cfg.intermediate.settle.support_tolerance)
        {
            continue;
        }
        let Ok(first) = ctx.plan_one(
            t_world_initial,
            initial_ground_height,
            &s.t_world_object,
            None,
            &|_| true,
        )?
        else {
            continue;
        };
        let from = first.sequence.t_world_final;
        let Ok(second) = ctx.plan_one(&from, h, &t1, bed_solid.as_ref(), &accept_final)? else {
            continue;
        };
        plan.failure = None;
        plan.set_after_flip(final_check.used.get());
        plan.regrasp = Some(second.regrasp);
        plan.sequence = Some(second.sequence.clone());
        plan.flips = vec![first, second];
        break;
    }
    plan.seconds = t_start.elapsed().as_secs_f64();
    Ok(plan)
}

struct FlipCtx<'a> {
    model: &'a ObjectModel,
    gripper: &'a GripperGeometry,
    reach: &'a dyn Reach,
    cfg: &'a ReorientConfig,
}

impl FlipCtx<'_> {
    /// One flip from a resting pose to the orientation of `t_to`: the first reorientation
    /// grasp candidate whose sequence is reachable and whose final pose `accept` approves.
    fn plan_one(
        &self,
        t_from: &Isometry3<f64>,
        from_ground: f64,
        t_to: &Isometry3<f64>,
        onto: Option<&SolidGround>,
        accept: &dyn Fn(&Isometry3<f64>) -> bool,
    ) -> Result<Result<PlannedFlip, PlanFailure>, ReorientError> {
        let cfg = self.cfg;
        let rg = match onto {
            Some(solid) => reorientation_grasp_onto(
                self.model,
                t_from,
                from_ground,
                t_to,
                solid,
                self.gripper,
                &cfg.regrasp,
            )?,
            None => reorientation_grasp(
                self.model,
                t_from,
                from_ground,
                t_to,
                cfg.flip.ground_height,
                self.gripper,
                &cfg.regrasp,
            )?,
        };
        let bed = if onto.is_some() {
            cfg.flip.bed.as_ref()
        } else {
            None
        };
        if rg.candidates.is_empty() {
            return Ok(Err(match rg.failure {
                Some(RegraspFailure::NoFlipNeeded) => PlanFailure::NoFlipNeeded,
                Some(f) => PlanFailure::NoReorientationGrasp(f),
                None => PlanFailure::NoReorientationGrasp(RegraspFailure::NoJawContact),
            }));
        }
        let mut last = PlanFailure::NoReorientationGrasp(RegraspFailure::NoJawContact);
        for c in &rg.candidates {
            let seq = plan_flip_sequence_accepting(
                self.model,
                t_from,
                from_ground,
                t_to,
                c,
                self.gripper,
                self.reach,
                &cfg.flip,
                bed,
                accept,
            )?;
            if let Some(k) = seq.first_unreachable {
                last = PlanFailure::FlipUnreachable(k);
                continue;
            }
            if !accept(&seq.t_world_final) {
                last = PlanFailure::DesiredGraspAfterFlip(Verdict::Collides);
                continue;
            }
            // (session 8) a release higher than the usual drop offsets, or one with the
            // vertical retreat, into a solid bed: the release is simulated (object dropped
            // from the place pose) and must land within 3 deg / 3 cm of the planned pose
            // (session 9) onto a cradle of posts every release is checked this way: the
            // stone is held there by friction, so how it lands decides where it stays
            if let Some(solid) = onto
                && (c.retreat_vertical
                    || c.drop_offset > cfg.regrasp.max_drop_offset + 1e-9
                    || bed.is_some_and(|b| b.posts.is_some()))
            {
                let place = seq
                    .steps
                    .iter()
                    .find(|s| s.kind == StepKind::Place)
                    .map(|s| s.t_world_object);
                let on_posts = bed.is_some_and(|b| b.posts.is_some());
                let lands_from = |shift: Vector3<f64>,
                                  max_angle_deg: f64,
                                  max_dist: f64|
                 -> Result<bool, ReorientError> {
                    let Some(t_place) = place else {
                        return Ok(false);
                    };
                    let t_shift = Translation3::from(shift);
                    let s = settle(
                        self.model,
                        &Ground::Solid(solid.clone()),
                        &(t_shift * t_place),
                        &cfg.intermediate.settle,
                    )?;
                    let t_end = t_shift * seq.t_world_final;
                    Ok(s.settled
                        && near_pose(
                            self.model,
                            &s.t_world_object,
                            &t_end,
                            max_angle_deg.to_radians(),
                            max_dist,
                        ))
                };
                let mut lands = lands_from(Vector3::zeros(), 3.0, 0.03)?;
                // (session 10) onto posts: slightly shifted releases must land as well
                let d = cfg.post_landing_shift;
                if lands && on_posts && d > 0.0 {
                    for shift in [
                        Vector3::new(d, 0.0, 0.0),
                        Vector3::new(-d, 0.0, 0.0),
                        Vector3::new(0.0, d, 0.0),
                        Vector3::new(0.0, -d, 0.0),
                    ] {
                        // a shifted release touches the tips elsewhere on the stone, so it
                        // may rest a few degrees differently: only a stone that tips off
                        // (or rolls) beyond 10 deg / 5 cm is rejected
                        if !lands_from(shift, 10.0, 0.05)? {
                            lands = false;
                            break;
                        }
                    }
                }
                if !lands {
                    last = PlanFailure::NoReorientationGrasp(RegraspFailure::ReleaseBlocked);
                    continue;
                }
            }
            return Ok(Ok(PlannedFlip {
                regrasp: *c,
                sequence: seq,
            }));
        }
        Ok(Err(last))
    }
}

impl ReorientPlan {
    fn set_after_flip(&mut self, used: Option<GraspAfterFlip>) {
        self.after_flip = used;
        self.desired_index = match used.map(|u| u.source) {
            Some(GraspSource::Desired(i)) => Some(i),
            _ => None,
        };
    }
}

/// The grasp found feasible at a settled pose: the desired one with index `index`, else
/// the regenerated one.
fn grasp_at_pose(
    desired: &[Grasp],
    index: Option<usize>,
    regenerated: Option<Grasp>,
) -> Option<GraspAfterFlip> {
    match (index, regenerated) {
        (Some(i), _) => desired.get(i).map(|g| GraspAfterFlip {
            grasp: *g,
            source: GraspSource::Desired(i),
        }),
        (None, Some(g)) => Some(GraspAfterFlip {
            grasp: g,
            source: GraspSource::Regenerated,
        }),
        (None, None) => None,
    }
}

/// The check of a flip's final pose: the grasp found at the intermediate pose (with the
/// robustness margins), else, with a generator, a grasp it returns at the final pose; the
/// accepted grasp is remembered in `used` (the last accepted pose is the plan's final one).
struct FinalCheck<'a> {
    check: &'a dyn GraspCheck,
    generator: Option<&'a dyn GraspGenerator>,
    model: &'a ObjectModel,
    cfg: &'a ReorientConfig,
    target: GraspAfterFlip,
    used: Cell<Option<GraspAfterFlip>>,
}

impl FinalCheck<'_> {
    fn accept(&self, t: &Isometry3<f64>) -> bool {
        if robust_feasible(self.check, self.model, t, &self.target.grasp, self.cfg) {
            self.used.set(Some(self.target));
            return true;
        }
        // a generated grasp that is not a grasp of the object counts as none here (at the
        // intermediate search it is an error)
        let Some(g) = self.generator.and_then(|gen_| {
            generated_grasp(gen_, self.check, self.model, t, &self.cfg.intermediate)
                .ok()
                .flatten()
        }) else {
            return false;
        };
        self.used.set(Some(GraspAfterFlip {
            grasp: g,
            source: GraspSource::Regenerated,
        }));
        true
    }
}

/// Whether `target` is feasible on the object at `t_world_object` and stays so under the
/// intermediate search's robustness tilt and shift.
fn robust_feasible(
    check: &dyn GraspCheck,
    model: &ObjectModel,
    t_world_object: &Isometry3<f64>,
    target: &Grasp,
    cfg: &ReorientConfig,
) -> bool {
    crate::intermediate::robust_verdict(
        check,
        model,
        t_world_object,
        target,
        cfg.intermediate.robust_tilt,
        cfg.intermediate.robust_shift,
    ) == Verdict::Feasible
}

/// Uniformly distributed rotation (Shoemake).
fn random_rotation(rng: &mut ChaCha8Rng) -> UnitQuaternion<f64> {
    let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
    let tau = std::f64::consts::TAU;
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        (1.0 - u1).sqrt() * (tau * u2).sin(),
        (1.0 - u1).sqrt() * (tau * u2).cos(),
        u1.sqrt() * (tau * u3).sin(),
        u1.sqrt() * (tau * u3).cos(),
    ))
}
