//! Intermediate pose generation (§5.3.1): drop the object with the desired grasp's
//! approach pointing straight down, let it settle, check the grasp, perturb and retry.

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::ReorientError;
use crate::model::{Grasp, Ground, ObjectModel};
use crate::ports::{GraspCheck, GraspGenerator, Verdict};
use parry3d_f64::shape::ConvexPolyhedron;

use crate::convert::{iso2g, p2g};
use crate::geometry::Obstacles;
use crate::settle::{
    SettleConfig, SimWorld, all_finite, is_resting_on_ground, near_pose, support_on_flat,
};

/// Parameters of the intermediate pose search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntermediateConfig {
    /// Height of the lowest vertex above the ground when released (m).
    pub drop_height: f64,
    /// Number of drops (the first unperturbed).
    pub max_attempts: usize,
    /// Largest perturbation of the initial orientation (rad); attempt k uses up to
    /// `max_perturbation · k / (max_attempts − 1)`.
    pub max_perturbation: f64,
    /// Horizontal position (x, y) of the drop in the simulation world (m).
    pub drop_xy: [f64; 2],
    /// Seed of the perturbations.
    pub seed: u64,
    /// If > 1: keep dropping until this many feasible poses are found and return the one
    /// needing the smallest rotation from `reference_up` (see [`find_intermediate_pose`]).
    pub feasible_to_compare: usize,
    /// Settling simulation parameters.
    pub settle: SettleConfig,
    /// If set (a horizontal world direction, e.g. a flipping bed's axis): each drop
    /// orientation is first turned about world z so that the desired grasp's closing axis
    /// (TCP x) points along it; perturbations are applied on top.
    pub align_closing_axis: Option<Vector3<f64>>,
    /// Robustness margin against execution error (rad): a settled pose is only accepted if
    /// the desired grasp is also feasible with the object tilted by ± this angle about the
    /// two horizontal world axes through its centre of mass (4 more port calls); 0 = off.
    pub robust_tilt: f64,
    /// Robustness margin against execution error (m): the object is also shifted by ± this
    /// distance along the two horizontal world axes (4 more port calls); 0 = off.
    pub robust_shift: f64,
    /// Reproducibility check (m): a pose where a desired grasp is feasible is accepted only
    /// if the object, released again from this height above it, settles back within 3° and
    /// 3 cm (one more settling simulation per such pose); 0 = off.
    pub rerelease_height: f64,
    /// Rest-pose search (0 = off): before the perturbed drops, up to this many rest poses
    /// are released and settled — stable faces of the convex hull
    /// ([`crate::restpose::rest_poses`]) turned about world z, in order of the desired
    /// grasp's approach tilt from the vertical, each kept only if the port accepts the
    /// grasp at the predicted resting pose.
    pub rest_pose_candidates: usize,
    /// Yaws tried per rest pose when predicting (evenly spaced over a full turn, starting
    /// at the yaw that aligns the closing axis with `align_closing_axis`, if set).
    pub rest_pose_yaws: usize,
    /// At most this many distinct rest poses (faces > 3° apart) are predicted.
    pub rest_pose_faces: usize,
    /// Rest poses with a smaller tipping angle (rad) are skipped (fragile).
    pub rest_pose_min_tipping: f64,
    /// Release height of a rest-pose candidate above first contact (m).
    pub rest_pose_drop_height: f64,
    /// If set (on a solid ground that is a flipping bed), the rest poses are those of the
    /// object in this groove ([`crate::restpose::groove_rest_poses`], started from the
    /// approach-down orientations at 6 yaws over half a turn, the 12 most stable flat rest
    /// poses at 4 yaws and 16 seeded random orientations), each also turned by 180° about the groove's vertical axis,
    /// ordered by approach tilt and predicted with the port at the computed resting pose.
    pub groove: Option<crate::restpose::Groove>,
    /// (session 9) Cradle search (0 = off): on a solid ground, before the rest-pose
    /// candidates, each distinct desired approach pointing straight down is turned about
    /// world z to this many yaws (evenly over a full turn) and, with the centre of mass above
    /// `drop_xy` or shifted 5 cm towards 6 azimuths, put at rest on exactly three blocks
    /// of the ground (tilted as needed, at most 40°; else at first contact); these poses are
    /// released `rest_pose_drop_height` above, least tilted first (at most 12), each only
    /// if the port accepts a grasp at the predicted pose. Meant for a bed of posts ([`crate::PostCradle`]), where the stone
    /// is held by friction near the orientation it was lowered in; the planner sets it from
    /// `FlipZoneConfig::bed` when this is 0.
    pub cradle_yaws: usize,
    /// (session 10) Least distance of the centre of mass (horizontal) inside the triangle of
    /// the three contact points for a cradle pose to be accepted (m; default 0.03, session 9
    /// used 0.01).
    pub cradle_com_margin: f64,
}

impl Default for IntermediateConfig {
    fn default() -> Self {
        Self {
            drop_height: 0.05,
            max_attempts: 30,
            max_perturbation: std::f64::consts::FRAC_PI_2,
            drop_xy: [0.0, 0.0],
            seed: 0,
            feasible_to_compare: 1,
            settle: SettleConfig::default(),
            align_closing_axis: None,
            robust_tilt: 0.0,
            robust_shift: 0.0,
            rerelease_height: 0.0,
            rest_pose_candidates: 12,
            rest_pose_yaws: 8,
            rest_pose_faces: 24,
            rest_pose_min_tipping: 1f64.to_radians(),
            rest_pose_drop_height: 0.005,
            groove: None,
            cradle_yaws: 0,
            cradle_com_margin: 0.03,
        }
    }
}

impl IntermediateConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ReorientError> {
        self.settle.validate()?;
        if !(self.drop_height.is_finite() && self.drop_height >= 0.0 && self.drop_height < 2.0) {
            return Err(ReorientError::BadConfig {
                field: "drop_height",
                value: self.drop_height,
                why: "must be in [0, 2) m",
            });
        }
        if self.max_attempts == 0 {
            return Err(ReorientError::BadConfig {
                field: "max_attempts",
                value: 0.0,
                why: "must be >= 1",
            });
        }
        crate::error::check_non_negative("max_perturbation", self.max_perturbation)?;
        crate::error::check_non_negative("cradle_com_margin", self.cradle_com_margin)?;
        if !self.drop_xy.iter().all(|c| c.is_finite()) {
            return Err(ReorientError::NonFinite("drop_xy"));
        }
        if !(self.robust_tilt.is_finite() && (0.0..=0.35).contains(&self.robust_tilt)) {
            return Err(ReorientError::BadConfig {
                field: "robust_tilt",
                value: self.robust_tilt,
                why: "must be in [0, 0.35] rad",
            });
        }
        if !(self.robust_shift.is_finite() && (0.0..=0.2).contains(&self.robust_shift)) {
            return Err(ReorientError::BadConfig {
                field: "robust_shift",
                value: self.robust_shift,
                why: "must be in [0, 0.2] m",
            });
        }
        if !(self.rerelease_height.is_finite() && (0.0..=0.5).contains(&self.rerelease_height)) {
            return Err(ReorientError::BadConfig {
                field: "rerelease_height",
                value: self.rerelease_height,
                why: "must be in [0, 0.5] m",
            });
        }
        if self.rest_pose_candidates > 0 && (self.rest_pose_yaws == 0 || self.rest_pose_faces == 0)
        {
            return Err(ReorientError::BadConfig {
                field: "rest_pose_yaws",
                value: self.rest_pose_yaws.min(self.rest_pose_faces) as f64,
                why: "rest_pose_yaws and rest_pose_faces must be >= 1 when rest poses are on",
            });
        }
        if !(self.rest_pose_min_tipping.is_finite()
            && (0.0..std::f64::consts::FRAC_PI_2).contains(&self.rest_pose_min_tipping))
        {
            return Err(ReorientError::BadConfig {
                field: "rest_pose_min_tipping",
                value: self.rest_pose_min_tipping,
                why: "must be in [0, pi/2) rad",
            });
        }
        if !(self.rest_pose_drop_height.is_finite()
            && (0.0..0.5).contains(&self.rest_pose_drop_height))
        {
            return Err(ReorientError::BadConfig {
                field: "rest_pose_drop_height",
                value: self.rest_pose_drop_height,
                why: "must be in [0, 0.5) m",
            });
        }
        if let Some(a) = self.align_closing_axis
            && !(a.iter().all(|c| c.is_finite()) && a.xy().norm() > 1e-6)
        {
            return Err(ReorientError::BadConfig {
                field: "align_closing_axis",
                value: a.xy().norm(),
                why: "must be finite with a non-zero horizontal part",
            });
        }
        Ok(())
    }
}

/// One drop of the search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attempt {
    /// Perturbation angle applied to the initial orientation (rad).
    pub perturbation: f64,
    /// Settled pose (or last pose if not settled).
    pub t_world_object: Isometry3<f64>,
    /// Thresholds held before the time limit.
    pub settled: bool,
    /// Centre of mass inside the support polygon and touching the ground (on a solid
    /// ground: see [`is_resting_on_ground`]); false also when the re-release check failed.
    pub supported: bool,
    /// With `rerelease_height > 0`, for a pose where a desired grasp was feasible: whether
    /// the object, released again from that height above the pose, came back to it
    /// (< 3°, < 3 cm). A failed check makes the pose unsupported.
    pub rerelease_ok: Option<bool>,
    /// Port verdict (only evaluated for settled, supported poses): `Feasible` if any of the
    /// desired grasps is, else the verdict of the best-ranked one.
    pub verdict: Option<Verdict>,
    /// Index (into the ranked desired grasps) of the best-ranked feasible grasp.
    pub grasp_index: Option<usize>,
    /// Simulated seconds.
    pub sim_time: f64,
    /// Final kinetic energy per kg.
    pub energy_per_kg: f64,
    /// For a drop released in a rest pose: its index into [`crate::restpose::rest_poses`]
    /// of the object (flat ground), or into the groove rest poses found by the search (with
    /// `groove` set; twins turned by 180° share the index); `None` for the perturbed drops.
    pub rest_pose: Option<usize>,
    /// With a grasp generator ([`find_intermediate_pose_generating`]): the grasp it
    /// returned at this pose when none of the desired grasps was feasible here (then
    /// `grasp_index` is `None` and `verdict` is `Feasible`); `None` otherwise.
    pub regenerated: Option<Grasp>,
}

/// Why no intermediate pose was found (most common reason over the attempts).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum IntermediateFailure {
    /// The object never came to rest within the time limit.
    NeverSettled,
    /// It came to rest but is not supported by the ground (e.g. fell off a mesh edge).
    Unsupported,
    /// The desired grasp collides on every settled pose.
    GraspCollides,
    /// The desired grasp is unreachable on every settled pose.
    GraspUnreachable,
}

/// Result of the intermediate pose search.
#[derive(Debug, Clone, PartialEq)]
pub struct IntermediateOutcome {
    /// The chosen settled pose where the desired grasp is feasible.
    pub t_world_object: Option<Isometry3<f64>>,
    /// Index into `attempts` of the chosen pose.
    pub chosen: Option<usize>,
    /// Index of the desired grasp (into the ranked list given) that is feasible there.
    pub grasp_index: Option<usize>,
    /// With a grasp generator: the generated grasp feasible at the chosen pose, when no
    /// desired grasp is (`grasp_index` is then `None`).
    pub regenerated: Option<Grasp>,
    /// Every drop, in order.
    pub attempts: Vec<Attempt>,
    /// Set when no pose was found.
    pub failure: Option<IntermediateFailure>,
}

/// Rotation that makes the grasp's approach point straight down (world −z).
pub fn approach_down_rotation(grasp: &Grasp) -> UnitQuaternion<f64> {
    let a = grasp.approach().into_inner();
    let down = -Vector3::z();
    UnitQuaternion::rotation_between(&a, &down).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    })
}

/// Checks that `grasp` is a grasp of this object: finite, and its approach line passes
/// within the object's radius of the centre of mass with the TCP outside-ish of the object.
pub fn validate_grasp(model: &ObjectModel, grasp: &Grasp) -> Result<(), ReorientError> {
    if !all_finite(&grasp.t_object_tcp) || !grasp.opening.is_finite() {
        return Err(ReorientError::NonFinite("desired grasp"));
    }
    let p = grasp.t_object_tcp.translation.vector;
    let a = grasp.approach().into_inner();
    let c = model.com().coords;
    let along = (c - p).dot(&a);
    let off = ((c - p) - a * along).norm();
    if off > model.radius() {
        return Err(ReorientError::GraspNotOnObject(format!(
            "approach line passes {off:.3} m from the centre of mass, object radius {:.3} m",
            model.radius()
        )));
    }
    if along < -0.5 * model.radius() || (p - c).norm() > 4.0 * model.radius() + 3.0 {
        return Err(ReorientError::GraspNotOnObject(format!(
            "TCP is {:.3} m from the centre of mass and {along:.3} m ahead of it along the approach",
            (p - c).norm()
        )));
    }
    Ok(())
}

/// Finds a settled pose of `model` on `ground` at which `desired` (a grasp in the object
/// frame) is feasible according to `check`.
///
/// The first drop is oriented so that the grasp approaches vertically from the top;
/// later drops perturb that orientation by seeded random rotations of growing size.
/// With `cfg.feasible_to_compare > 1` and `reference_up` (the initial ground's up
/// direction in the object frame) the feasible pose needing the smallest flip is chosen.
pub fn find_intermediate_pose(
    model: &ObjectModel,
    ground: &Ground,
    desired: &Grasp,
    check: &dyn GraspCheck,
    reference_up: Option<Unit<Vector3<f64>>>,
    cfg: &IntermediateConfig,
) -> Result<IntermediateOutcome, ReorientError> {
    find_intermediate_pose_ranked(
        model,
        ground,
        std::slice::from_ref(desired),
        check,
        reference_up,
        cfg,
    )
}

/// Like [`find_intermediate_pose`] for a ranked list of desired grasps (best first), e.g.
/// all top grasps the placement grasp planner accepts at the placement pose.
///
/// The drops are oriented by the distinct approaches of the grasps (rank order, cycled;
/// approaches within 10° of an earlier one are skipped), unperturbed first. At each settled,
/// supported pose the grasps are checked in rank order and the first feasible one is
/// recorded; the search stops at the first pose with a feasible grasp (or, with
/// `cfg.feasible_to_compare > 1`, compares that many such poses as described above).
pub fn find_intermediate_pose_ranked(
    model: &ObjectModel,
    ground: &Ground,
    desired: &[Grasp],
    check: &dyn GraspCheck,
    reference_up: Option<Unit<Vector3<f64>>>,
    cfg: &IntermediateConfig,
) -> Result<IntermediateOutcome, ReorientError> {
    find_intermediate_pose_generating(model, ground, desired, check, None, reference_up, cfg)
}

/// [`find_intermediate_pose_ranked`] with an optional placement grasp generator (the
/// placement grasp planner asked again at the settled pose, [`GraspGenerator`]).
///
/// Everything is as without it (drop orientations, rest-pose order, checks of the desired
/// grasps first) except that at a settled, supported pose where none of the desired grasps
/// is feasible, the generator is asked; if it returns a grasp, the pose counts as feasible
/// and the grasp is recorded ([`Attempt::regenerated`], [`IntermediateOutcome::regenerated`]).
/// The generator's grasps are taken as feasible at the pose it was asked about (its
/// contract); with robustness margins set they must also pass [`robust_verdict`] with
/// `check`, and the first that does is used. A rest-pose candidate is kept if a desired grasp
/// or a generated one is feasible at its predicted resting pose. A generated grasp that is
/// not a grasp of the object (see [`validate_grasp`]) is an error. With `generator: None`
/// this is exactly [`find_intermediate_pose_ranked`].
#[allow(clippy::too_many_arguments)]
pub fn find_intermediate_pose_generating(
    model: &ObjectModel,
    ground: &Ground,
    desired: &[Grasp],
    check: &dyn GraspCheck,
    generator: Option<&dyn GraspGenerator>,
    reference_up: Option<Unit<Vector3<f64>>>,
    cfg: &IntermediateConfig,
) -> Result<IntermediateOutcome, ReorientError> {
    cfg.validate()?;
    ground.validate()?;
    let Some(first) = desired.first() else {
        return Err(ReorientError::GraspNotOnObject(
            "the list of desired grasps is empty".into(),
        ));
    };
    for g in desired {
        validate_grasp(model, g)?;
    }
    // drop orientations: each distinct approach (> 10° apart, rank order) pointing down,
    // cycled over the attempts
    let base_rotation = |g: &Grasp| {
        let r = approach_down_rotation(g);
        match cfg.align_closing_axis {
            Some(axis) => r_aligned(r, g, &axis),
            None => r,
        }
    };
    // with closing-axis alignment, grasps with the same approach but closing axes > 10°
    // apart need different drop yaws, so they are distinct bases too
    let closing = |g: &Grasp| g.t_object_tcp.rotation * Vector3::x();
    let cos10 = 10f64.to_radians().cos();
    type Base = (Unit<Vector3<f64>>, Vector3<f64>, UnitQuaternion<f64>);
    let mut bases: Vec<Base> = vec![(first.approach(), closing(first), base_rotation(first))];
    for g in &desired[1..] {
        let a = g.approach();
        let x = closing(g);
        if bases.iter().all(|(b, bx, _)| {
            b.dot(&a) < cos10 || (cfg.align_closing_axis.is_some() && bx.dot(&x).abs() < cos10)
        }) {
            bases.push((a, x, base_rotation(g)));
        }
    }
    let obstacles = match ground {
        Ground::Solid(g) => Some(
            Obstacles::new(g)
                .ok_or_else(|| ReorientError::BadGround("a block has no 3-D convex hull".into()))?,
        ),
        _ => None,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut out = IntermediateOutcome {
        t_world_object: None,
        chosen: None,
        grasp_index: None,
        regenerated: None,
        attempts: Vec::new(),
        failure: None,
    };
    let drop_pose_for = |rot: UnitQuaternion<f64>, height: f64| {
        let c = IntermediateConfig {
            drop_height: height,
            ..*cfg
        };
        match &obstacles {
            Some(obs) => drop_pose_solid(model, obs, rot, &c),
            None => drop_pose(model, ground, rot, &c),
        }
    };
    // one drop: settle, support, port, re-release
    let run_drop = |start: &Isometry3<f64>,
                    angle: f64,
                    rest_pose: Option<usize>|
     -> Result<Attempt, ReorientError> {
        let mut sim = SimWorld::new(model, ground, start, &cfg.settle)?;
        let s = sim.run_until_settled(model.mass(), &cfg.settle);
        let supported = match ground {
            Ground::Flat { height } => support_on_flat(
                model,
                &s.t_world_object,
                *height,
                cfg.settle.support_tolerance,
            )
            .is_supported(cfg.settle.support_tolerance),
            // on terrain: resting above the lowest terrain point and not falling
            Ground::Mesh { vertices, .. } => {
                let floor = vertices.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
                model.lowest_height(&s.t_world_object) > floor - 1.0
            }
            Ground::Solid(g) => {
                s.settled && is_resting_on_ground(model, &s.t_world_object, g, &cfg.settle)?
            }
        };
        let (verdict, grasp_index) = if s.settled && supported {
            let mut first_verdict = None;
            let mut found = None;
            for (i, g) in desired.iter().enumerate() {
                let v = robust_verdict(
                    check,
                    model,
                    &s.t_world_object,
                    g,
                    cfg.robust_tilt,
                    cfg.robust_shift,
                );
                first_verdict.get_or_insert(v);
                if v == Verdict::Feasible {
                    found = Some(i);
                    break;
                }
            }
            (
                if found.is_some() {
                    Some(Verdict::Feasible)
                } else {
                    first_verdict
                },
                found,
            )
        } else {
            (None, None)
        };
        // no desired grasp works here: hand the settled pose to the grasp generator
        let mut regenerated = None;
        let mut verdict = verdict;
        if s.settled
            && supported
            && grasp_index.is_none()
            && let Some(generator) = generator
        {
            regenerated = generated_grasp(generator, check, model, &s.t_world_object, cfg)?;
            if regenerated.is_some() {
                verdict = Some(Verdict::Feasible);
            }
        }
        // a feasible pose must also be reproducible: released again from a little above
        // it (as the flip releases the stone), the object comes back to it
        let mut rerelease_ok = None;
        let (mut supported, mut verdict, mut grasp_index) = (supported, verdict, grasp_index);
        if verdict == Some(Verdict::Feasible) && cfg.rerelease_height > 0.0 {
            let up = Translation3::new(0.0, 0.0, cfg.rerelease_height) * s.t_world_object;
            let mut again = SimWorld::new(model, ground, &up, &cfg.settle)?;
            let a = again.run_until_settled(model.mass(), &cfg.settle);
            let ok = a.settled
                && near_pose(
                    model,
                    &a.t_world_object,
                    &s.t_world_object,
                    3f64.to_radians(),
                    0.03,
                );
            rerelease_ok = Some(ok);
            if !ok {
                supported = false;
                verdict = None;
                grasp_index = None;
                regenerated = None;
            }
        }
        Ok(Attempt {
            perturbation: angle,
            t_world_object: s.t_world_object,
            settled: s.settled,
            supported,
            verdict,
            grasp_index,
            rerelease_ok,
            sim_time: s.sim_time,
            energy_per_kg: s.energy_per_kg,
            rest_pose,
            regenerated,
        })
    };
    let mut best: Option<(f64, usize)> = None;
    let mut feasible = 0usize;
    // records an attempt; true when the search may stop
    let mut record = |out: &mut IntermediateOutcome, a: Attempt| {
        let k = out.attempts.len();
        let t = a.t_world_object;
        let ok = a.verdict == Some(Verdict::Feasible);
        out.attempts.push(a);
        if ok {
            feasible += 1;
            let cost = match reference_up {
                Some(up) => {
                    let down_obj = t.rotation.inverse() * Vector3::z();
                    up.dot(&down_obj).clamp(-1.0, 1.0).acos()
                }
                None => k as f64,
            };
            if best.is_none_or(|(c, _)| cost < c) {
                best = Some((cost, k));
            }
            return feasible >= cfg.feasible_to_compare.max(1);
        }
        false
    };
    // 1. quasi-static rest poses, predicted feasible (a desired grasp, else a generated
    // one), lowest approach tilt first
    let predicted_ok = |t: &Isometry3<f64>| {
        desired
            .iter()
            .any(|g| check.check(model, t, g) == Verdict::Feasible)
            || generator.is_some_and(|g| !g.generate(model, t).is_empty())
    };
    let mut done = false;
    // 0. (session 9) cradle: the approach-down orientations at several yaws, with the
    // centre of mass above `drop_xy` or shifted by 5 cm towards 6 azimuths, put at rest on
    // three blocks (the tips of a post cradle, tilted as needed; least tilt first), else at
    // first contact; each released just above that pose if the port accepts it there
    if cfg.cradle_yaws > 0
        && let Some(obs) = obstacles.as_ref()
    {
        let mut solved: Vec<(f64, Isometry3<f64>)> = Vec::new();
        let mut unsolved: Vec<Isometry3<f64>> = Vec::new();
        for b in &bases {
            for k in 0..cfg.cradle_yaws {
                let yaw = std::f64::consts::TAU * k as f64 / cfg.cradle_yaws as f64;
                let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * b.2;
                let mut any = false;
                for s in 0..7 {
                    let xy = if s == 0 {
                        cfg.drop_xy
                    } else {
                        let a = std::f64::consts::TAU * (s - 1) as f64 / 6.0;
                        [
                            cfg.drop_xy[0] + CRADLE_SHIFT * a.cos(),
                            cfg.drop_xy[1] + CRADLE_SHIFT * a.sin(),
                        ]
                    };
                    let c = IntermediateConfig {
                        drop_xy: xy,
                        ..*cfg
                    };
                    if let Some(t) = cradle_pose(model, obs, rot, &c) {
                        solved.push((t.rotation.angle_to(&rot), t));
                        any = true;
                    }
                }
                if !any {
                    unsolved.push(drop_pose_for(rot, 0.0));
                }
            }
        }
        solved.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut tried = 0usize;
        for rest in solved.into_iter().map(|s| s.1).chain(unsolved) {
            if tried >= CRADLE_MAX_DROPS {
                break;
            }
            if !predicted_ok(&rest) {
                continue;
            }
            tried += 1;
            let start = Translation3::new(0.0, 0.0, cfg.rest_pose_drop_height) * rest;
            let a = run_drop(&start, 0.0, None)?;
            if record(&mut out, a) {
                done = true;
                break;
            }
        }
    }
    let candidates = match (cfg.rest_pose_candidates, &cfg.groove, ground) {
        (0, _, _) => Vec::new(),
        _ if done => Vec::new(),
        (_, Some(groove), Ground::Solid(_)) => {
            let b: Vec<_> = bases.iter().map(|b| b.2).collect();
            groove_candidates(model, desired, &predicted_ok, cfg, groove, &b)?
        }
        _ => rest_pose_candidates(model, desired, &predicted_ok, cfg, drop_pose_for)?,
    };
    for c in &candidates {
        let a = run_drop(&c.start, 0.0, Some(c.face))?;
        if record(&mut out, a) {
            done = true;
            break;
        }
    }
    // 2. fallback: drops with the approach pointing down, then seeded perturbations
    for k in 0..cfg.max_attempts {
        if done {
            break;
        }
        let bound = if cfg.max_attempts > 1 {
            cfg.max_perturbation * k as f64 / (cfg.max_attempts - 1) as f64
        } else {
            0.0
        };
        let base = bases[k % bases.len()].2;
        let (rot, angle) = if k < bases.len() {
            (base, 0.0)
        } else {
            let axis = random_unit(&mut rng);
            let angle = rng.random_range(0.0..=1.0) * bound;
            (UnitQuaternion::from_axis_angle(&axis, angle) * base, angle)
        };
        let start = drop_pose_for(rot, cfg.drop_height);
        let a = run_drop(&start, angle, None)?;
        done = record(&mut out, a);
    }
    if let Some((_, k)) = best {
        out.chosen = Some(k);
        out.grasp_index = out.attempts[k].grasp_index;
        out.regenerated = out.attempts[k].regenerated;
        out.t_world_object = Some(out.attempts[k].t_world_object);
    } else {
        let count = |f: &dyn Fn(&Attempt) -> bool| out.attempts.iter().filter(|a| f(a)).count();
        let reasons = [
            (IntermediateFailure::NeverSettled, count(&|a| !a.settled)),
            (
                IntermediateFailure::Unsupported,
                count(&|a| a.settled && !a.supported),
            ),
            (
                IntermediateFailure::GraspCollides,
                count(&|a| a.verdict == Some(Verdict::Collides)),
            ),
            (
                IntermediateFailure::GraspUnreachable,
                count(&|a| a.verdict == Some(Verdict::Unreachable)),
            ),
        ];
        out.failure = reasons.iter().max_by_key(|r| r.1).map(|r| r.0);
    }
    Ok(out)
}

/// The port's verdict on `grasp` at `t_world_object`, and, if that is feasible, also at
/// the poses an execution error could produce: the object tilted by ±`tilt` about the world
/// x and y axes through its centre of mass and shifted by ±`shift` along world x and y
/// (a zero margin skips its checks). The first non-feasible verdict is returned.
///
/// # Examples
/// ```
/// use nalgebra::{Isometry3, Vector3};
/// use reorient::intermediate::robust_verdict;
/// use reorient::*;
/// let (v, t) = synthetic::cuboid(Vector3::new(0.3, 0.3, 0.3));
/// let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull)?;
/// let g = Grasp { t_object_tcp: Isometry3::translation(0.0, 0.0, 1.0), opening: 0.3 };
/// // a port that only accepts exactly level poses
/// let level = |_: &ObjectModel, t: &Isometry3<f64>, _: &Grasp| {
///     if t.rotation.angle() < 1e-9 { Verdict::Feasible } else { Verdict::Collides }
/// };
/// let t = Isometry3::translation(0.0, 0.0, 0.3);
/// assert_eq!(robust_verdict(&level, &m, &t, &g, 0.0, 0.0), Verdict::Feasible);
/// assert_eq!(robust_verdict(&level, &m, &t, &g, 0.05, 0.0), Verdict::Collides);
/// # Ok::<(), ReorientError>(())
/// ```
pub fn robust_verdict(
    check: &dyn GraspCheck,
    model: &ObjectModel,
    t_world_object: &Isometry3<f64>,
    grasp: &Grasp,
    tilt: f64,
    shift: f64,
) -> Verdict {
    let v = check.check(model, t_world_object, grasp);
    if v != Verdict::Feasible {
        return v;
    }
    let com = t_world_object * model.com();
    let mut poses: Vec<Isometry3<f64>> = Vec::with_capacity(8);
    if tilt > 0.0 {
        for axis in [Vector3::x_axis(), Vector3::y_axis()] {
            for s in [-1.0, 1.0] {
                let r = UnitQuaternion::from_axis_angle(&axis, s * tilt);
                // rotate about the world-frame centre of mass
                let about = Translation3::from(com.coords) * r * Translation3::from(-com.coords);
                poses.push(about * t_world_object);
            }
        }
    }
    if shift > 0.0 {
        for d in [Vector3::x(), Vector3::y()] {
            for s in [-1.0, 1.0] {
                poses.push(Translation3::from(d * (s * shift)) * t_world_object);
            }
        }
    }
    for t in &poses {
        let v = check.check(model, t, grasp);
        if v != Verdict::Feasible {
            return v;
        }
    }
    Verdict::Feasible
}

/// The first grasp `generator` returns for the object at `t_world_object` that is a grasp of
/// the object and, with robustness margins set, also passes [`robust_verdict`] with `check`
/// (without margins the generator's word is taken). A generated grasp that is not a grasp
/// of the object is an error naming the generator.
pub(crate) fn generated_grasp(
    generator: &dyn GraspGenerator,
    check: &dyn GraspCheck,
    model: &ObjectModel,
    t_world_object: &Isometry3<f64>,
    cfg: &IntermediateConfig,
) -> Result<Option<Grasp>, ReorientError> {
    for g in generator.generate(model, t_world_object) {
        validate_grasp(model, &g).map_err(|e| match e {
            ReorientError::GraspNotOnObject(m) => ReorientError::GraspNotOnObject(format!(
                "grasp generator returned a grasp whose {m}"
            )),
            ReorientError::NonFinite(_) => {
                ReorientError::NonFinite("a grasp returned by the grasp generator")
            }
            other => other,
        })?;
        if (cfg.robust_tilt == 0.0 && cfg.robust_shift == 0.0)
            || robust_verdict(
                check,
                model,
                t_world_object,
                &g,
                cfg.robust_tilt,
                cfg.robust_shift,
            ) == Verdict::Feasible
        {
            return Ok(Some(g));
        }
    }
    Ok(None)
}

/// A rest pose turned about world z, predicted feasible.
struct Candidate {
    start: Isometry3<f64>,
    face: usize,
}

/// Rest poses of `model` (stable hull faces, tipping angle ≥ the minimum), ordered by the
/// smallest approach tilt of the desired grasps from the vertical (then by tipping angle),
/// each tried at `rest_pose_yaws` yaws; a (face, yaw) is kept if the port accepts one of
/// the grasps at the predicted resting pose `predict(rotation)`.
fn rest_pose_candidates(
    model: &ObjectModel,
    desired: &[Grasp],
    feasible_at: &dyn Fn(&Isometry3<f64>) -> bool,
    cfg: &IntermediateConfig,
    predict: impl Fn(UnitQuaternion<f64>, f64) -> Isometry3<f64>,
) -> Result<Vec<Candidate>, ReorientError> {
    let poses = crate::restpose::rest_poses(model)?;
    let mut order: Vec<(f64, f64, usize, usize)> = Vec::new();
    for (i, p) in poses.iter().enumerate() {
        if p.tipping_angle < cfg.rest_pose_min_tipping {
            continue;
        }
        let (tilt, gi) = desired
            .iter()
            .enumerate()
            .map(|(j, g)| (p.tilt_from_down(&g.approach()), j))
            .fold((f64::INFINITY, 0), |a, b| if b.0 < a.0 { b } else { a });
        order.push((tilt, p.tipping_angle, i, gi));
    }
    order.sort_by(|a, b| a.0.total_cmp(&b.0).then(b.1.total_cmp(&a.1)));
    let cos3 = 3f64.to_radians().cos();
    let mut kept: Vec<Vector3<f64>> = Vec::new();
    let mut out = Vec::new();
    for (_, _, i, gi) in order {
        if kept.len() >= cfg.rest_pose_faces || out.len() >= cfg.rest_pose_candidates {
            break;
        }
        let p = &poses[i];
        let n = p.normal.into_inner();
        if kept.iter().any(|k| k.dot(&n) > cos3) {
            continue;
        }
        kept.push(n);
        let base = match cfg.align_closing_axis {
            Some(axis) => r_aligned(p.rotation, &desired[gi], &axis),
            None => p.rotation,
        };
        for j in 0..cfg.rest_pose_yaws {
            if out.len() >= cfg.rest_pose_candidates {
                break;
            }
            let yaw = std::f64::consts::TAU * j as f64 / cfg.rest_pose_yaws as f64;
            let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * base;
            let t = predict(rot, 0.0);
            if feasible_at(&t) {
                out.push(Candidate {
                    start: predict(rot, cfg.rest_pose_drop_height),
                    face: i,
                });
            }
        }
    }
    Ok(out)
}

/// Rest poses of `model` in `groove` (see [`IntermediateConfig::groove`]), ordered by the
/// smallest approach tilt of the desired grasps (then by well depth); kept if the port
/// accepts a grasp at the resting pose.
fn groove_candidates(
    model: &ObjectModel,
    desired: &[Grasp],
    feasible_at: &dyn Fn(&Isometry3<f64>) -> bool,
    cfg: &IntermediateConfig,
    groove: &crate::restpose::Groove,
    bases: &[UnitQuaternion<f64>],
) -> Result<Vec<Candidate>, ReorientError> {
    let mut starts = Vec::new();
    for b in bases {
        // yaws over half a turn: the half-turned twins are added below
        for k in 0..6 {
            let yaw = std::f64::consts::PI * k as f64 / 6.0;
            starts.push(UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * b);
        }
    }
    for p in crate::restpose::rest_poses(model)?.iter().take(12) {
        for k in 0..4 {
            let yaw = std::f64::consts::FRAC_PI_4 * k as f64;
            starts.push(UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * p.rotation);
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x9e57_9e57);
    for _ in 0..16 {
        let axis = random_unit(&mut rng);
        let angle = rng.random_range(0.0..std::f64::consts::PI);
        starts.push(UnitQuaternion::from_axis_angle(&axis, angle));
    }
    let rests = crate::restpose::groove_rest_poses(model, groove, &starts);
    // the groove is symmetric under a half turn about its vertical axis
    let t_g = groove.t_world_groove;
    let twin =
        t_g * Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI),
        ) * t_g.inverse();
    let mut order: Vec<(f64, f64, usize, Isometry3<f64>)> = Vec::new();
    for (i, r) in rests.iter().enumerate() {
        for t in [r.t_world_object, twin * r.t_world_object] {
            let tilt = desired
                .iter()
                .map(|g| {
                    let a = t.rotation * g.approach().into_inner();
                    (-a.z).clamp(-1.0, 1.0).acos()
                })
                .fold(f64::INFINITY, f64::min);
            order.push((tilt, r.well_depth, i, t));
        }
    }
    order.sort_by(|a, b| a.0.total_cmp(&b.0).then(b.1.total_cmp(&a.1)));
    let mut out = Vec::new();
    for (n, (_, _, i, t)) in order.into_iter().enumerate() {
        if n >= 2 * cfg.rest_pose_faces || out.len() >= cfg.rest_pose_candidates {
            break;
        }
        if feasible_at(&t) {
            out.push(Candidate {
                start: Translation3::new(0.0, 0.0, cfg.rest_pose_drop_height) * t,
                face: i,
            });
        }
    }
    Ok(out)
}

fn random_unit(rng: &mut ChaCha8Rng) -> Unit<Vector3<f64>> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let n = v.norm();
        if n > 1e-3 && n <= 1.0 {
            return Unit::new_unchecked(v / n);
        }
    }
}

/// `r` turned about world z so that the grasp's closing axis (TCP x) points along `axis`
/// (either sign; the smaller turn).
fn r_aligned(r: UnitQuaternion<f64>, g: &Grasp, axis: &Vector3<f64>) -> UnitQuaternion<f64> {
    let x = r * (g.t_object_tcp.rotation * Vector3::x());
    if x.xy().norm() < 1e-6 {
        return r;
    }
    let mut yaw = axis.y.atan2(axis.x) - x.y.atan2(x.x);
    // the axis has no sign: bring the turn into [-π/2, π/2]
    yaw = (yaw + std::f64::consts::FRAC_PI_2).rem_euclid(std::f64::consts::PI)
        - std::f64::consts::FRAC_PI_2;
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * r
}

/// Pose with rotation `rot`, centre of mass above `drop_xy` and the object `drop_height`
/// above first contact with a solid ground (found by bisection on the height, the object
/// as its mesh vertices against the pieces).
fn drop_pose_solid(
    model: &ObjectModel,
    obs: &Obstacles,
    rot: UnitQuaternion<f64>,
    cfg: &IntermediateConfig,
) -> Isometry3<f64> {
    let r = Isometry3::from_parts(Translation3::identity(), rot);
    let com = r * model.com();
    let low = model.lowest_height(&r);
    let verts: Vec<_> = model.hull_points().iter().map(|p| r * p).collect();
    let hull = ConvexPolyhedron::from_convex_hull(&verts.iter().map(p2g).collect::<Vec<_>>());
    let at = |z: f64| Vector3::new(cfg.drop_xy[0] - com.x, cfg.drop_xy[1] - com.y, z - low);
    let clear = |z: f64| {
        let t = at(z);
        if !obs
            .planes
            .iter()
            .all(|pl| verts.iter().all(|p| pl.signed_distance(&(p + t)) >= 0.0))
        {
            return false;
        }
        match &hull {
            Some(h) => {
                let pose = iso2g(&Isometry3::from_parts(
                    Translation3::from(t),
                    UnitQuaternion::identity(),
                ));
                obs.blocks.iter().all(|b| {
                    !parry3d_f64::query::intersection_test(
                        &pose,
                        h,
                        &parry3d_f64::math::Pose::IDENTITY,
                        b,
                    )
                    .map(|i| i.intersecting)
                    .unwrap_or(true)
                })
            }
            None => verts.iter().all(|p| obs.point_distance(&(p + t)) >= 0.0),
        }
    };
    // bracket: from the highest piece top near the drop down to the lowest half-space
    let mut hi = obs
        .blocks
        .iter()
        .flat_map(|b| b.points().iter().map(|p| p.z))
        .chain(obs.planes.iter().map(|p| p.offset.abs() + 1.0))
        .fold(0.0f64, f64::max)
        + 1.0;
    let mut lo = hi - 20.0;
    if clear(lo) {
        hi = lo;
    } else {
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if clear(mid) {
                hi = mid;
            } else {
                lo = mid;
            }
            if hi - lo < 1e-3 {
                break;
            }
        }
    }
    Isometry3::from_parts(Translation3::from(at(hi + cfg.drop_height)), rot)
}

/// Horizontal shift of the centre of mass from the cradle centre in the cradle search (m).
const CRADLE_SHIFT: f64 = 0.05;
/// At most this many cradle poses are released and settled per search.
const CRADLE_MAX_DROPS: usize = 12;

/// (session 9) The pose near rotation `rot` at which the object's hull touches exactly
/// three blocks of a solid ground (e.g. the tips of a [`crate::PostCradle`]) with its centre
/// of mass above `drop_xy`: the rotation is tilted about the horizontal world axes through
/// the centre of mass and the height adjusted (Newton's method on the three signed hull-to-
/// block distances, finite differences). `None` unless the ground has exactly three blocks,
/// the solve converges to < 1 mm within a 40° tilt, the centre of mass projects inside the
/// triangle of the three contact points (≥ 1 cm margin) and the half-spaces are clear by
/// ≥ 1 cm.
fn cradle_pose(
    model: &ObjectModel,
    obs: &Obstacles,
    rot: UnitQuaternion<f64>,
    cfg: &IntermediateConfig,
) -> Option<Isometry3<f64>> {
    use parry3d_f64::math::Pose;
    if obs.blocks.len() != 3 {
        return None;
    }
    let hull = ConvexPolyhedron::from_convex_hull(
        &model.hull_points().iter().map(p2g).collect::<Vec<_>>(),
    )?;
    let com = model.com();
    let start = drop_pose_solid(
        model,
        obs,
        rot,
        &IntermediateConfig {
            drop_height: 0.0,
            ..*cfg
        },
    );
    let z0 = (start * com).z;
    let pose_of = |x: &Vector3<f64>| {
        let r = UnitQuaternion::from_scaled_axis(Vector3::new(x.x, x.y, 0.0)) * rot;
        let c = r * com.coords;
        Isometry3::from_parts(
            Translation3::new(cfg.drop_xy[0] - c.x, cfg.drop_xy[1] - c.y, x.z - c.z),
            r,
        )
    };
    let contacts = |x: &Vector3<f64>| -> Option<[parry3d_f64::query::Contact; 3]> {
        let p = iso2g(&pose_of(x));
        let mut out = Vec::with_capacity(3);
        for b in &obs.blocks {
            out.push(parry3d_f64::query::contact(&p, &hull, &Pose::IDENTITY, b, 10.0).ok()??);
        }
        out.try_into().ok()
    };
    let resid =
        |x: &Vector3<f64>| contacts(x).map(|c| Vector3::new(c[0].dist, c[1].dist, c[2].dist));
    let mut x = Vector3::new(0.0, 0.0, z0);
    let mut converged = false;
    for _ in 0..20 {
        let f = resid(&x)?;
        if f.amax() < 1e-3 {
            converged = true;
            break;
        }
        let mut j = nalgebra::Matrix3::zeros();
        for k in 0..3 {
            let h = 1e-4;
            let mut xp = x;
            xp[k] += h;
            let fp = resid(&xp)?;
            j.set_column(k, &((fp - f) / h));
        }
        let mut dx = j.try_inverse()? * (-f);
        let ang = dx.xy().norm();
        if ang > 0.1 {
            dx *= 0.1 / ang;
        }
        x += dx;
        if x.xy().norm() > 40f64.to_radians() {
            return None;
        }
    }
    if !converged {
        return None;
    }
    let t = pose_of(&x);
    let c = contacts(&x)?;
    // contact points on the blocks (world: the blocks are at the identity), centre of mass inside their triangle
    let pts: Vec<Vector3<f64>> = c
        .iter()
        .map(|k| Vector3::new(k.point2.x, k.point2.y, k.point2.z))
        .collect();
    let g = (t * com).coords;
    for i in 0..3 {
        let (a, b, o) = (pts[i], pts[(i + 1) % 3], pts[(i + 2) % 3]);
        let e = (b - a).xy();
        let n = nalgebra::Vector2::new(-e.y, e.x).try_normalize(1e-9)?;
        let side = n.dot(&(o - a).xy()).signum();
        if side * n.dot(&(g - a).xy()) < cfg.cradle_com_margin {
            return None;
        }
    }
    let verts: Vec<_> = model.hull_points().iter().map(|p| t * p).collect();
    if !obs
        .planes
        .iter()
        .all(|pl| verts.iter().all(|p| pl.signed_distance(p) >= 0.01))
    {
        return None;
    }
    Some(t)
}

/// Pose with rotation `rot`, centre of mass above `drop_xy`, lowest vertex `drop_height`
/// above the ground below it.
fn drop_pose(
    model: &ObjectModel,
    ground: &Ground,
    rot: UnitQuaternion<f64>,
    cfg: &IntermediateConfig,
) -> Isometry3<f64> {
    let r = Isometry3::from_parts(Translation3::identity(), rot);
    let com = r * model.com();
    let low = model.lowest_height(&r);
    let floor = match ground {
        Ground::Flat { height } => *height,
        Ground::Mesh { vertices, .. } => {
            let rad = model.radius();
            vertices
                .iter()
                .filter(|p| (p.x - cfg.drop_xy[0]).hypot(p.y - cfg.drop_xy[1]) <= rad)
                .map(|p| p.z)
                .fold(f64::NEG_INFINITY, f64::max)
                .max(vertices.iter().map(|p| p.z).fold(f64::INFINITY, f64::min))
        }
        // solid grounds use `drop_pose_solid`
        Ground::Solid(_) => 0.0,
    };
    let t = Vector3::new(
        cfg.drop_xy[0] - com.x,
        cfg.drop_xy[1] - com.y,
        floor + cfg.drop_height - low,
    );
    Isometry3::from_parts(Translation3::from(t), rot)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::CollisionApprox;
    use crate::synthetic;
    use nalgebra::Point3;

    /// A box turned corner-down (35° about x, 25° about y) is put at rest on the three tips
    /// of the default post cradle: the solved pose touches all three tips, and released
    /// 5 mm above it, the box stays within 6° of it (held by friction), still far from
    /// lying on a face — on flat ground it would fall onto one.
    #[test]
    fn cradle_holds_a_tilted_box_where_it_was_put() {
        let (v, t) = synthetic::cuboid(Vector3::new(0.35, 0.3, 0.2));
        let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
        let bed = crate::FlipBed {
            centre_in_base: [0.0, 0.0],
            posts: Some(crate::PostCradle::default()),
            ..crate::FlipBed::default()
        };
        bed.validate().unwrap();
        let solid = bed.solid_world(&Isometry3::identity(), 0.0);
        assert_eq!(solid.blocks.len(), 3);
        let obs = Obstacles::new(&solid).unwrap();
        let cfg = IntermediateConfig::default();
        let rot = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 35f64.to_radians())
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 25f64.to_radians());
        let rest = cradle_pose(&m, &obs, rot, &cfg).expect("three-contact pose");
        // every tip is touched (within 1 mm), the centre of mass is above the centre
        let hull = ConvexPolyhedron::from_convex_hull(
            &m.hull_points().iter().map(p2g).collect::<Vec<_>>(),
        )
        .unwrap();
        for b in &obs.blocks {
            let c = parry3d_f64::query::contact(
                &iso2g(&rest),
                &hull,
                &parry3d_f64::math::Pose::IDENTITY,
                b,
                1.0,
            )
            .unwrap()
            .unwrap();
            assert!(c.dist.abs() < 1e-3, "{}", c.dist);
        }
        assert!((rest * m.com()).coords.xy().norm() < 1e-9);
        let start = Translation3::new(0.0, 0.0, 0.005) * rest;
        let s = crate::settle::settle(&m, &Ground::Solid(solid), &start, &cfg.settle).unwrap();
        assert!(s.settled, "{s:?}");
        let moved = s
            .t_world_object
            .rotation
            .angle_to(&rest.rotation)
            .to_degrees();
        // (measured 4.8°: rapier lets the corner slip a little on the tips)
        assert!(moved < 6.0, "moved {moved} deg");
        // angle of the nearest face normal from the vertical
        let r = s.t_world_object.rotation;
        let face_tilt = [Vector3::x(), Vector3::y(), Vector3::z()]
            .iter()
            .map(|a| (r * a).z.abs().clamp(-1.0, 1.0).acos().to_degrees())
            .fold(f64::INFINITY, f64::min);
        assert!(face_tilt > 10.0, "face tilt {face_tilt} deg");
        // a cradle needs three blocks
        let flat = Obstacles::new(&crate::SolidGround::flat(0.0)).unwrap();
        assert!(cradle_pose(&m, &flat, rot, &cfg).is_none());
    }

    fn top_grasp_on_box() -> (ObjectModel, Grasp) {
        let (v, t) = synthetic::cuboid(Vector3::new(0.5, 0.35, 0.25));
        let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
        // approach along object -x (from +x side): the box must rest on its -x face
        let rot = UnitQuaternion::rotation_between(&Vector3::z(), &-Vector3::x()).unwrap();
        let g = Grasp {
            t_object_tcp: Isometry3::from_parts(Translation3::new(1.0, 0.0, 0.0), rot),
            opening: 0.3,
        };
        (m, g)
    }

    /// A grasp check that accepts every pose.
    fn always(_: &ObjectModel, _: &Isometry3<f64>, _: &Grasp) -> Verdict {
        Verdict::Feasible
    }

    /// [`find_intermediate_pose`] on the default ground, with no reference up.
    fn find_on_ground(
        m: &ObjectModel,
        g: &Grasp,
        check: &dyn GraspCheck,
        cfg: &IntermediateConfig,
    ) -> Result<IntermediateOutcome, ReorientError> {
        find_intermediate_pose(m, &Ground::default(), g, check, None, cfg)
    }

    #[test]
    fn first_drop_rests_on_the_face_opposite_the_approach() {
        let (m, g) = top_grasp_on_box();
        let out = find_on_ground(&m, &g, &always, &IntermediateConfig::default()).unwrap();
        let t = out.t_world_object.unwrap();
        assert_eq!(out.chosen, Some(0));
        // the approach (object -x) points down in the world
        let a = t.rotation * g.approach().into_inner();
        assert!(a.z < -0.99, "{a:?}");
        assert!(m.lowest_height(&t).abs() < 0.01);
    }

    #[test]
    fn perturbs_until_port_accepts() {
        let (m, g) = top_grasp_on_box();
        // accept only poses where the object's +z axis points up: needs a different face
        let want_z_up = |_: &ObjectModel, t: &Isometry3<f64>, _: &Grasp| {
            if (t.rotation * Vector3::z()).z > 0.9 {
                Verdict::Feasible
            } else {
                Verdict::Collides
            }
        };
        // the perturbation search alone (rest poses off)
        let cfg = IntermediateConfig {
            max_attempts: 40,
            max_perturbation: 2.5,
            rest_pose_candidates: 0,
            ..Default::default()
        };
        let out = find_on_ground(&m, &g, &want_z_up, &cfg).unwrap();
        assert!(out.t_world_object.is_some(), "{:?}", out.failure);
        assert!(out.chosen.unwrap() > 0);
        assert!(out.attempts.iter().all(|a| a.rest_pose.is_none()));
        let never = |_: &ObjectModel, _: &Isometry3<f64>, _: &Grasp| Verdict::Unreachable;
        let cfg = IntermediateConfig {
            max_attempts: 3,
            ..Default::default()
        };
        let out = find_on_ground(&m, &g, &never, &cfg).unwrap();
        assert_eq!(out.failure, Some(IntermediateFailure::GraspUnreachable));
        assert_eq!(out.attempts.len(), 3);
    }

    /// The robustness margin rejects a pose whose grasp is feasible only within a narrower
    /// tilt band than the margin, and checks tilts about the centre of mass.
    #[test]
    fn robust_margin_rejects_fragile_poses() {
        let (m, g) = top_grasp_on_box();
        let t = Isometry3::from_parts(
            Translation3::new(0.3, -0.2, 0.5),
            approach_down_rotation(&g),
        );
        let com0 = t * m.com();
        // feasible only while the approach is within 2° of straight down and the COM stays
        // within 1 cm of where it is (a tilt about the COM does not move it)
        let port = |o: &ObjectModel, tt: &Isometry3<f64>, gg: &Grasp| {
            let a = tt.rotation * gg.approach().into_inner();
            let c = tt * o.com();
            let off = (-a.z).clamp(-1.0, 1.0).acos();
            if off < 2f64.to_radians()
                && (c - com0).xy().norm() < 0.01
                && (c.z - com0.z).abs() < 1e-9
            {
                Verdict::Feasible
            } else {
                Verdict::Collides
            }
        };
        assert_eq!(
            robust_verdict(&port, &m, &t, &g, 0.0, 0.0),
            Verdict::Feasible
        );
        assert_eq!(
            robust_verdict(&port, &m, &t, &g, 1f64.to_radians(), 0.0),
            Verdict::Feasible
        );
        assert_eq!(
            robust_verdict(&port, &m, &t, &g, 3f64.to_radians(), 0.0),
            Verdict::Collides
        );
        assert_eq!(
            robust_verdict(&port, &m, &t, &g, 0.0, 0.005),
            Verdict::Feasible
        );
        assert_eq!(
            robust_verdict(&port, &m, &t, &g, 0.0, 0.02),
            Verdict::Collides
        );
        let bad = IntermediateConfig {
            robust_tilt: f64::NAN,
            ..Default::default()
        };
        assert!(bad.validate().is_err());
    }

    /// With the re-release check a box resting on a face is accepted (it comes back), and
    /// the attempt records the check; a bad height is a config error.
    #[test]
    fn rerelease_check_accepts_a_stable_face() {
        let (m, g) = top_grasp_on_box();
        let cfg = IntermediateConfig {
            rerelease_height: 0.02,
            ..Default::default()
        };
        let out = find_on_ground(&m, &g, &always, &cfg).unwrap();
        assert_eq!(out.chosen, Some(0));
        assert_eq!(out.attempts[0].rerelease_ok, Some(true));
        let off = find_on_ground(&m, &g, &always, &IntermediateConfig::default()).unwrap();
        assert_eq!(off.attempts[0].rerelease_ok, None);
        let bad = IntermediateConfig {
            rerelease_height: -0.1,
            ..Default::default()
        };
        assert!(bad.validate().is_err());
    }

    /// With rest poses on, the port's wish (object +z up) is met by the first drop: the
    /// box released already lying on its -z face (the only stable face the port accepts),
    /// where it stays; the perturbed drops are not needed.
    #[test]
    fn rest_pose_candidate_meets_the_port_first() {
        let (m, g) = top_grasp_on_box();
        let want_z_up = |_: &ObjectModel, t: &Isometry3<f64>, _: &Grasp| {
            if (t.rotation * Vector3::z()).z > 0.99 {
                Verdict::Feasible
            } else {
                Verdict::Collides
            }
        };
        let out = find_on_ground(&m, &g, &want_z_up, &IntermediateConfig::default()).unwrap();
        assert_eq!(out.chosen, Some(0), "{:?}", out.failure);
        assert_eq!(out.attempts.len(), 1);
        let a = out.attempts[0];
        let face = a.rest_pose.expect("a rest-pose drop");
        let poses = crate::restpose::rest_poses(&m).unwrap();
        assert!(poses[face].normal.z < -0.99);
        assert!(a.settled && a.supported);
        let t = out.t_world_object.unwrap();
        assert!((t.rotation * Vector3::z()).z > 0.999);
        // a port that accepts nothing: every candidate is rejected at the prediction, the
        // fallback drops run and the failure is reported as before
        let never = |_: &ObjectModel, _: &Isometry3<f64>, _: &Grasp| Verdict::Collides;
        let cfg = IntermediateConfig {
            max_attempts: 2,
            ..Default::default()
        };
        let out = find_on_ground(&m, &g, &never, &cfg).unwrap();
        assert_eq!(out.attempts.len(), 2);
        assert_eq!(out.failure, Some(IntermediateFailure::GraspCollides));
        let bad = IntermediateConfig {
            rest_pose_yaws: 0,
            ..Default::default()
        };
        assert!(bad.validate().is_err());
    }

    /// A generator whose grasp is not a grasp of the object is an error naming the
    /// generator; one returning nothing leaves the search as without it.
    #[test]
    fn bad_generated_grasp_is_an_error() {
        let (m, g) = top_grasp_on_box();
        let never = |_: &ObjectModel, _: &Isometry3<f64>, _: &Grasp| Verdict::Collides;
        let far = Grasp {
            t_object_tcp: Isometry3::translation(0.0, 9.0, 0.0),
            opening: 0.3,
        };
        let bad = |_: &ObjectModel, _: &Isometry3<f64>| vec![far];
        let cfg = IntermediateConfig {
            max_attempts: 2,
            rest_pose_candidates: 0,
            ..Default::default()
        };
        let r = find_intermediate_pose_generating(
            &m,
            &Ground::default(),
            &[g],
            &never,
            Some(&bad),
            None,
            &cfg,
        );
        match r {
            Err(ReorientError::GraspNotOnObject(msg)) => {
                assert!(msg.contains("grasp generator"), "{msg}")
            }
            other => panic!("{other:?}"),
        }
        let none = |_: &ObjectModel, _: &Isometry3<f64>| Vec::new();
        let a = find_intermediate_pose_generating(
            &m,
            &Ground::default(),
            &[g],
            &never,
            Some(&none),
            None,
            &cfg,
        )
        .unwrap();
        let b = find_on_ground(&m, &g, &never, &cfg).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.failure, Some(IntermediateFailure::GraspCollides));
    }

    #[test]
    fn grasp_far_from_object_is_rejected() {
        let (m, mut g) = top_grasp_on_box();
        g.t_object_tcp.translation.vector.y = 5.0;
        let r = find_on_ground(&m, &g, &always, &IntermediateConfig::default());
        assert!(matches!(r, Err(ReorientError::GraspNotOnObject(_))));
        let _ = Point3::<f64>::origin();
    }
}
