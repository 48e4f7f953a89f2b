//! Flipping zone (§5.3.3): the object/gripper pose sequence of the reorientation manoeuvre.

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::bed::FlipBed;
use crate::error::ReorientError;
use crate::model::{GripperGeometry, ObjectModel};
use crate::ports::Reach;
use crate::regrasp::ReorientationGrasp;
use crate::settle::all_finite;

/// Where and how the flip is executed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlipZoneConfig {
    /// Pose of the machine's chassis (base frame: z up) in the world.
    pub t_world_base: Isometry3<f64>,
    /// Flipping zone centre in the base frame, (x, y) on the ground (m).
    pub zone_in_base: [f64; 2],
    /// Ground height of the flipping zone (world z, m).
    pub ground_height: f64,
    /// Lift height above the ground before rotating (m; dissertation: 1.5 m).
    pub lift_height: f64,
    /// Retreat distance along the approach before grasping and after releasing (m).
    pub retreat: f64,
    /// Extra release height above the grasp's drop offset (m).
    pub release_gap: f64,
    /// Number of intermediate poses of the rotation that are checked for reach.
    pub rotation_waypoints: usize,
    /// Flipping bed dug beside the pad (`None` = flip onto the flat pad, as in the
    /// dissertation). With a bed, the object waits on the flat pad at `zone_in_base`, is
    /// grasped there, lifted, rotated while it is carried over the bed, and placed in the
    /// bed in its settled intermediate pose.
    pub bed: Option<FlipBed>,
    /// (session 17) When no sequence from the zone pose whose approach points away from the
    /// chassis is fully reachable (or accepted), try the zone pose turned about the vertical
    /// by ±π/4, ±π/2, ±3π/4 and π as well (the stone is set down in the zone by the robot,
    /// so its yaw there is free). `false` = the outward zone yaw only (sessions 1–16).
    pub zone_yaw_search: bool,
}

impl Default for FlipZoneConfig {
    fn default() -> Self {
        Self {
            t_world_base: Isometry3::identity(),
            zone_in_base: [0.0, 4.5],
            ground_height: 0.0,
            lift_height: 1.5,
            retreat: 0.5,
            release_gap: 0.02,
            rotation_waypoints: 6,
            bed: None,
            zone_yaw_search: false,
        }
    }
}

impl FlipZoneConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ReorientError> {
        if !all_finite(&self.t_world_base)
            || !self.zone_in_base.iter().all(|c| c.is_finite())
            || !self.ground_height.is_finite()
        {
            return Err(ReorientError::NonFinite("flip zone pose"));
        }
        for (field, value) in [
            ("lift_height", self.lift_height),
            ("retreat", self.retreat),
            ("release_gap", self.release_gap),
        ] {
            crate::error::check_non_negative(field, value)?;
        }
        if self.zone_in_base[0].hypot(self.zone_in_base[1]) < 1e-6 {
            return Err(ReorientError::BadConfig {
                field: "zone_in_base",
                value: 0.0,
                why: "flipping zone must not be at the chassis origin",
            });
        }
        if let Some(b) = &self.bed {
            b.validate()?;
        }
        Ok(())
    }
}

/// Kind of one step of the manoeuvre.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StepKind {
    /// The object resting in the flipping zone (target of the transfer with a normal grasp).
    InZone,
    /// Open gripper retreated along the approach.
    PreGrasp,
    /// Gripper closed on the object with the reorientation grasp.
    Grasp,
    /// Object lifted.
    Lift,
    /// Intermediate poses of the rotation (index 1..=n).
    Rotate(usize),
    /// Object lowered to its release height with the intermediate orientation.
    Place,
    /// Jaws opened.
    Release,
    /// Gripper retreated; the object rests in the intermediate pose.
    Retreat,
}

/// One pose of the sequence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlipStep {
    /// What happens.
    pub kind: StepKind,
    /// Object pose (world).
    pub t_world_object: Isometry3<f64>,
    /// Gripper TCP pose (world); for `InZone` the TCP of the reorientation grasp.
    pub t_world_tcp: Isometry3<f64>,
    /// Jaw opening (rad).
    pub opening: f64,
    /// Reach port verdict for the gripper pose (always true for `InZone`).
    pub reachable: bool,
}

/// The planned manoeuvre.
#[derive(Debug, Clone, PartialEq)]
pub struct FlipSequence {
    /// Steps in execution order.
    pub steps: Vec<FlipStep>,
    /// Object pose in the flipping zone before the flip.
    pub t_world_zone: Isometry3<f64>,
    /// Planned resting intermediate pose after the flip.
    pub t_world_final: Isometry3<f64>,
    /// Rotation about world z applied when moving to the zone (rad).
    pub zone_yaw: f64,
    /// Approach tilt below the horizontal at the grasp (rad).
    pub approach_tilt: f64,
    /// First step whose gripper pose is unreachable.
    pub first_unreachable: Option<StepKind>,
}

/// Plans the flipping-zone sequence for a reorientation grasp.
///
/// With a flipping bed (`cfg.bed`) the final pose is the settled pose in the bed
/// `t_world_intermediate` itself or its twin turned by π about the vertical through the
/// trench centre line (the trench is symmetric); the rotation is carried out while the
/// lifted object moves over the bed.
///
/// On flat ground the rotation maps the intermediate ground's up direction onto world z; among the
/// rotations that do (differing by a final yaw) the first whose gripper poses are all
/// reachable is used, trying the minimal rotation first. If none is, the sequence that
/// stays reachable longest is returned with `first_unreachable` set.
///
/// `t_world_initial` is the object's current resting pose, `t_world_intermediate` the
/// settled intermediate pose (only its orientation relative to the ground is used).
#[allow(clippy::too_many_arguments)]
pub fn plan_flip_sequence(
    model: &ObjectModel,
    t_world_initial: &Isometry3<f64>,
    initial_ground_height: f64,
    t_world_intermediate: &Isometry3<f64>,
    regrasp: &ReorientationGrasp,
    gripper: &GripperGeometry,
    reach: &dyn Reach,
    cfg: &FlipZoneConfig,
) -> Result<FlipSequence, ReorientError> {
    plan_flip_sequence_accepting(
        model,
        t_world_initial,
        initial_ground_height,
        t_world_intermediate,
        regrasp,
        gripper,
        reach,
        cfg,
        cfg.bed.as_ref(),
        &|_| true,
    )
}

/// [`plan_flip_sequence`] where a fully reachable sequence is only returned if `accept`
/// approves its final object pose (the final yaw is free: e.g. the desired grasp must be
/// feasible there). If none is approved, the last fully reachable sequence is returned
/// (the caller sees the rejection), else the one that stays reachable longest.
#[allow(clippy::too_many_arguments)]
pub(crate) fn plan_flip_sequence_accepting(
    model: &ObjectModel,
    t_world_initial: &Isometry3<f64>,
    initial_ground_height: f64,
    t_world_intermediate: &Isometry3<f64>,
    regrasp: &ReorientationGrasp,
    gripper: &GripperGeometry,
    reach: &dyn Reach,
    cfg: &FlipZoneConfig,
    onto_bed: Option<&FlipBed>,
    accept: &dyn Fn(&Isometry3<f64>) -> bool,
) -> Result<FlipSequence, ReorientError> {
    cfg.validate()?;
    if !all_finite(t_world_initial) || !all_finite(t_world_intermediate) {
        return Err(ReorientError::NonFinite("initial or intermediate pose"));
    }
    let t_o_tcp = regrasp.grasp.t_object_tcp;
    let base = cfg.t_world_base;
    let zone = base * Point3::new(cfg.zone_in_base[0], cfg.zone_in_base[1], 0.0);
    let origin = base.translation.vector;
    let outward = Vector3::new(zone.x - origin.x, zone.y - origin.y, 0.0);
    let outward = if outward.norm() > 1e-9 {
        outward.normalize()
    } else {
        Vector3::x()
    };
    // yaw so the horizontal part of the approach points away from the chassis (the gripper
    // sits between chassis and object, facing outwards)
    let a0 = t_world_initial.rotation * (t_o_tcp.rotation * Vector3::z());
    let h = Vector3::new(a0.x, a0.y, 0.0);
    let yaw = if h.norm() > 1e-6 {
        outward.y.atan2(outward.x) - h.y.atan2(h.x)
    } else {
        0.0
    };
    let offsets: &[f64] = if cfg.zone_yaw_search && onto_bed.is_none() {
        &ZONE_YAW_OFFSETS
    } else {
        &ZONE_YAW_OFFSETS[..1]
    };
    let mut best: Option<FlipSequence> = None;
    let mut rejected: Option<FlipSequence> = None;
    for &offset in offsets {
        let yaw = yaw + offset;
        if let Some(seq) = sequences_at_zone_yaw(
            model,
            t_world_initial,
            initial_ground_height,
            t_world_intermediate,
            t_o_tcp,
            regrasp,
            gripper,
            reach,
            cfg,
            onto_bed,
            accept,
            yaw,
            &mut best,
            &mut rejected,
        ) {
            return Ok(seq);
        }
    }
    rejected
        .or(best)
        .ok_or(ReorientError::NonFinite("flip sequence"))
}

/// Zone yaws tried by [`FlipZoneConfig::zone_yaw_search`], relative to the outward one.
const ZONE_YAW_OFFSETS: [f64; 8] = [
    0.0,
    std::f64::consts::FRAC_PI_4,
    -std::f64::consts::FRAC_PI_4,
    std::f64::consts::FRAC_PI_2,
    -std::f64::consts::FRAC_PI_2,
    3.0 * std::f64::consts::FRAC_PI_4,
    -3.0 * std::f64::consts::FRAC_PI_4,
    std::f64::consts::PI,
];

/// The sequences of one zone yaw: returns the first fully reachable and accepted one;
/// otherwise updates `best` (reachable longest) and `rejected` (reachable, not accepted).
#[allow(clippy::too_many_arguments)]
fn sequences_at_zone_yaw(
    model: &ObjectModel,
    t_world_initial: &Isometry3<f64>,
    initial_ground_height: f64,
    t_world_intermediate: &Isometry3<f64>,
    t_o_tcp: Isometry3<f64>,
    regrasp: &ReorientationGrasp,
    gripper: &GripperGeometry,
    reach: &dyn Reach,
    cfg: &FlipZoneConfig,
    onto_bed: Option<&FlipBed>,
    accept: &dyn Fn(&Isometry3<f64>) -> bool,
    yaw: f64,
    best: &mut Option<FlipSequence>,
    rejected: &mut Option<FlipSequence>,
) -> Option<FlipSequence> {
    let base = cfg.t_world_base;
    let zone = base * Point3::new(cfg.zone_in_base[0], cfg.zone_in_base[1], 0.0);
    let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
    let r_zone = rz * t_world_initial.rotation;
    let rest = model.lowest_height(t_world_initial) - initial_ground_height;
    let t_zone = place_com(model, r_zone, zone.x, zone.y, cfg.ground_height + rest);
    let a_zone = t_zone.rotation * (t_o_tcp.rotation * Vector3::z());
    let approach_tilt = (-a_zone.z).clamp(-1.0, 1.0).asin();
    // the intermediate ground's up direction in the object frame, seen at the zone pose
    let up_obj = t_world_intermediate.rotation.inverse() * Vector3::z();
    let m = t_zone.rotation * up_obj;
    let q_min = UnitQuaternion::rotation_between(&m, &Vector3::z()).unwrap_or_else(|| {
        let ax = Vector3::new(a_zone.x, a_zone.y, 0.0);
        let ax = if ax.norm() > 1e-6 { ax } else { Vector3::x() };
        UnitQuaternion::from_axis_angle(&Unit::new_normalize(ax), std::f64::consts::PI)
    });
    // The final yaw is free on flat ground: try the minimal rotation first, then the same
    // composed with yaws (π brings the gripper back to the chassis side after the swing).
    let finals: Vec<Isometry3<f64>> = match onto_bed {
        Some(bed) if bed.posts.is_some() => {
            // (session 9) the settled pose on the posts, or its twins turned about the
            // vertical through the bed centre by the posts' symmetry angle
            let t_bed = bed.t_world_bed(&base, cfg.ground_height);
            let n = bed.posts.map_or(1, |p| p.count);
            let o = t_bed.translation.vector;
            (0..n)
                .map(|k| {
                    let a = std::f64::consts::TAU * k as f64 / n as f64;
                    Translation3::new(o.x, o.y, 0.0)
                        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a)
                        * Translation3::new(-o.x, -o.y, 0.0)
                        * t_world_intermediate
                })
                .collect()
        }
        Some(bed) => {
            // the settled pose in the bed, or its twin turned by π about the vertical
            // through the trench centre line next to the centre of mass
            let t_bed = bed.t_world_bed(&base, cfg.ground_height);
            let c = t_world_intermediate * model.com();
            let u = t_bed.rotation * Vector3::y();
            let o = t_bed.translation.vector;
            let foot = o + u * (c.coords - o).dot(&u);
            let turn = Translation3::new(foot.x, foot.y, 0.0)
                * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
                * Translation3::new(-foot.x, -foot.y, 0.0);
            vec![*t_world_intermediate, turn * t_world_intermediate]
        }
        None => FINAL_YAWS
            .iter()
            .map(|&gamma| {
                let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), gamma) * q_min;
                place_com(
                    model,
                    q * t_zone.rotation,
                    zone.x,
                    zone.y,
                    cfg.ground_height,
                )
            })
            .collect(),
    };
    for t_final in finals {
        let seq = sequence_for(
            model, &t_zone, &t_final, t_o_tcp, regrasp, gripper, reach, cfg,
        );
        let seq = FlipSequence {
            zone_yaw: yaw,
            approach_tilt,
            ..seq
        };
        if seq.first_unreachable.is_none() {
            if accept(&seq.t_world_final) {
                return Some(seq);
            }
            *rejected = Some(seq);
            continue;
        }
        let reached = |s: &FlipSequence| s.steps.iter().take_while(|x| x.reachable).count();
        if best.as_ref().is_none_or(|b| reached(&seq) > reached(b)) {
            *best = Some(seq);
        }
    }
    None
}

const FINAL_YAWS: [f64; 8] = [
    0.0,
    std::f64::consts::PI,
    std::f64::consts::FRAC_PI_2,
    -std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_4,
    -std::f64::consts::FRAC_PI_4,
    3.0 * std::f64::consts::FRAC_PI_4,
    -3.0 * std::f64::consts::FRAC_PI_4,
];

#[allow(clippy::too_many_arguments)]
fn sequence_for(
    model: &ObjectModel,
    t_zone: &Isometry3<f64>,
    t_final: &Isometry3<f64>,
    t_o_tcp: Isometry3<f64>,
    regrasp: &ReorientationGrasp,
    gripper: &GripperGeometry,
    reach: &dyn Reach,
    cfg: &FlipZoneConfig,
) -> FlipSequence {
    let t_zone = *t_zone;
    let t_final = *t_final;
    // the flip rotation (world), applied about the centre of mass while the lifted object
    // is carried horizontally to above its final position (no move on flat ground)
    let q = t_final.rotation * t_zone.rotation.inverse();
    let t_lift = Translation3::new(0.0, 0.0, cfg.lift_height) * t_zone;
    let com_lift = t_lift * model.com();
    let com_end = t_final * model.com();
    let com_over = Vector3::new(com_end.x, com_end.y, com_lift.z);
    let rotate_about_com = |frac: f64| -> Isometry3<f64> {
        let qs = UnitQuaternion::identity().slerp(&q, frac);
        let r = qs * t_lift.rotation;
        let c = com_lift.coords.lerp(&com_over, frac);
        let t = c - r * model.com().coords;
        Isometry3::from_parts(Translation3::from(t), r)
    };
    let t_place = Translation3::new(0.0, 0.0, regrasp.drop_offset + cfg.release_gap) * t_final;
    let back = Translation3::new(0.0, 0.0, -cfg.retreat);
    let q_open = gripper.max_opening;
    let q_grasp = regrasp.grasp.opening;
    let mut steps = Vec::new();
    let mut push = |kind, t_o: Isometry3<f64>, t_tcp: Isometry3<f64>, opening: f64| {
        let reachable = kind == StepKind::InZone || reach.reachable(&t_tcp, opening);
        steps.push(FlipStep {
            kind,
            t_world_object: t_o,
            t_world_tcp: t_tcp,
            opening,
            reachable,
        });
    };
    let tcp_zone = t_zone * t_o_tcp;
    push(StepKind::InZone, t_zone, tcp_zone, q_open);
    push(StepKind::PreGrasp, t_zone, tcp_zone * back, q_open);
    push(StepKind::Grasp, t_zone, tcp_zone, q_grasp);
    push(StepKind::Lift, t_lift, t_lift * t_o_tcp, q_grasp);
    let n = cfg.rotation_waypoints.max(1);
    for i in 1..=n {
        let t = rotate_about_com(i as f64 / n as f64);
        push(StepKind::Rotate(i), t, t * t_o_tcp, q_grasp);
    }
    push(StepKind::Place, t_place, t_place * t_o_tcp, q_grasp);
    // the jaws open to the grasp's release opening (fully for the usual grasp)
    let q_release = if regrasp.retreat_vertical {
        regrasp.release_opening
    } else {
        q_open
    };
    push(StepKind::Release, t_place, t_place * t_o_tcp, q_release);
    // back along the approach, or (a grasp whose approach was checked at the pick only)
    // straight up from the release pose
    let t_retreat = if regrasp.retreat_vertical {
        Translation3::new(0.0, 0.0, cfg.retreat) * t_place * t_o_tcp
    } else {
        t_place * t_o_tcp * back
    };
    push(StepKind::Retreat, t_final, t_retreat, q_release);
    let first_unreachable = steps.iter().find(|s| !s.reachable).map(|s| s.kind);
    FlipSequence {
        steps,
        t_world_zone: t_zone,
        t_world_final: t_final,
        zone_yaw: 0.0,
        approach_tilt: 0.0,
        first_unreachable,
    }
}

/// Pose with rotation `r`, centre of mass above (x, y) and lowest vertex at height `z_low`.
fn place_com(
    model: &ObjectModel,
    r: UnitQuaternion<f64>,
    x: f64,
    y: f64,
    z_low: f64,
) -> Isometry3<f64> {
    let t0 = Isometry3::from_parts(Translation3::identity(), r);
    let c = t0 * model.com();
    let low = model.lowest_height(&t0);
    Isometry3::from_parts(Translation3::new(x - c.x, y - c.y, z_low - low), r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::CollisionApprox;
    use crate::regrasp::{RegraspConfig, reorientation_grasp};
    use crate::synthetic;
    use std::f64::consts::FRAC_PI_2;

    /// A box lying at `t0`, to be turned a quarter about y onto `t1`, and its best
    /// reorientation grasp for the HEAP-like gripper.
    fn box_quarter_flip() -> (
        ObjectModel,
        Isometry3<f64>,
        Isometry3<f64>,
        GripperGeometry,
        ReorientationGrasp,
    ) {
        let (v, t) = synthetic::cuboid(Vector3::new(0.5, 0.35, 0.3));
        let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
        let t0 = Isometry3::new(Vector3::new(3.0, -2.0, 0.3), Vector3::z() * 0.4);
        let t1 = Isometry3::new(Vector3::new(0.0, 0.0, 0.5), Vector3::y() * FRAC_PI_2);
        let g = GripperGeometry::heap_like();
        let rg = reorientation_grasp(&m, &t0, 0.0, &t1, 0.0, &g, &RegraspConfig::default())
            .unwrap()
            .candidates[0];
        (m, t0, t1, g, rg)
    }

    #[test]
    fn box_flip_sequence_lands_in_intermediate_orientation() {
        let (m, t0, t1, g, rg) = box_quarter_flip();
        let always = |_: &Isometry3<f64>, _: f64| true;
        let cfg = FlipZoneConfig::default();
        let seq = plan_flip_sequence(&m, &t0, 0.0, &t1, &rg, &g, &always, &cfg).unwrap();
        assert!(seq.first_unreachable.is_none());
        // final orientation has the same "up" in the object frame as the intermediate pose
        let up_final = seq.t_world_final.rotation.inverse() * Vector3::z();
        let up_int = t1.rotation.inverse() * Vector3::z();
        assert!(up_final.dot(&up_int) > 1.0 - 1e-9);
        // resting on the ground at the zone
        assert!(m.lowest_height(&seq.t_world_final).abs() < 1e-9);
        let c = seq.t_world_final * m.com();
        assert!((c.x - 0.0).abs() < 1e-9 && (c.y - 4.5).abs() < 1e-9);
        // approach points away from the chassis (+y) horizontally
        let a = seq.t_world_zone.rotation * rg.grasp.approach().into_inner();
        assert!(a.y > 0.0 && a.x.abs() < 1e-9, "{a:?}");
        // lift is 1.5 m
        let lift = seq.steps.iter().find(|s| s.kind == StepKind::Lift).unwrap();
        assert!(
            (lift.t_world_object.translation.z - seq.t_world_zone.translation.z - 1.5).abs() < 1e-9
        );
        // the gripper keeps its pose relative to the object while holding it
        for s in &seq.steps {
            if matches!(
                s.kind,
                StepKind::Grasp | StepKind::Lift | StepKind::Rotate(_) | StepKind::Place
            ) {
                let rel = s.t_world_object.inverse() * s.t_world_tcp;
                assert!(
                    (rel.translation.vector - rg.grasp.t_object_tcp.translation.vector).norm()
                        < 1e-9
                );
            }
        }
        // a reach model that refuses low tilts makes the grasp unreachable
        let steep_only = |t: &Isometry3<f64>, _: f64| (t.rotation * Vector3::z()).z < -0.95;
        let seq = plan_flip_sequence(&m, &t0, 0.0, &t1, &rg, &g, &steep_only, &cfg).unwrap();
        assert!(seq.first_unreachable.is_some());
    }

    #[test]
    fn zone_yaw_search_turns_the_zone_pose_when_the_outward_approach_is_unreachable() {
        let (m, t0, t1, g, rg) = box_quarter_flip();
        // a reach model that refuses every pose whose approach points outward (+y) at all
        let not_outward = |t: &Isometry3<f64>, _: f64| (t.rotation * Vector3::z()).y <= 0.1;
        let off = FlipZoneConfig::default();
        let seq = plan_flip_sequence(&m, &t0, 0.0, &t1, &rg, &g, &not_outward, &off).unwrap();
        assert!(seq.first_unreachable.is_some());
        let on = FlipZoneConfig {
            zone_yaw_search: true,
            ..off
        };
        let seq = plan_flip_sequence(&m, &t0, 0.0, &t1, &rg, &g, &not_outward, &on).unwrap();
        assert!(
            seq.first_unreachable.is_none(),
            "{:?}",
            seq.first_unreachable
        );
        let a = seq.t_world_zone.rotation * rg.grasp.approach().into_inner();
        assert!(a.y <= 0.1, "{a:?}");
        // the zone pose still rests on the ground at the zone centre, the final pose keeps
        // the intermediate "up"
        assert!(m.lowest_height(&seq.t_world_zone).abs() < 1e-9);
        let up_final = seq.t_world_final.rotation.inverse() * Vector3::z();
        let up_int = t1.rotation.inverse() * Vector3::z();
        assert!(up_final.dot(&up_int) > 1.0 - 1e-9);
    }

    #[test]
    fn vertical_retreat_lifts_the_partly_open_gripper_straight_up() {
        let (m, t0, t1, g, rg) = box_quarter_flip();
        assert!(!rg.retreat_vertical && rg.release_opening == g.max_opening);
        let always = |_: &Isometry3<f64>, _: f64| true;
        let cfg = FlipZoneConfig::default();
        let step = |s: &FlipSequence, k: StepKind| *s.steps.iter().find(|x| x.kind == k).unwrap();
        // the usual grasp: fully open, back along the approach
        let seq = plan_flip_sequence(&m, &t0, 0.0, &t1, &rg, &g, &always, &cfg).unwrap();
        let (rel, ret) = (step(&seq, StepKind::Release), step(&seq, StepKind::Retreat));
        assert_eq!(rel.opening, g.max_opening);
        let a = rel.t_world_tcp.rotation * Vector3::z();
        let d = ret.t_world_tcp.translation.vector - rel.t_world_tcp.translation.vector;
        assert!((d + a * cfg.retreat).norm() < 1e-9, "{d:?}");
        // a vertical-retreat grasp: opened by the release opening only, lifted straight up
        let rv = ReorientationGrasp {
            retreat_vertical: true,
            release_opening: rg.grasp.opening + 0.1,
            ..rg
        };
        let seq = plan_flip_sequence(&m, &t0, 0.0, &t1, &rv, &g, &always, &cfg).unwrap();
        let (rel, ret) = (step(&seq, StepKind::Release), step(&seq, StepKind::Retreat));
        assert!((rel.opening - (rg.grasp.opening + 0.1)).abs() < 1e-12);
        assert_eq!(ret.opening, rel.opening);
        let d = ret.t_world_tcp.translation.vector - rel.t_world_tcp.translation.vector;
        assert!((d - Vector3::z() * cfg.retreat).norm() < 1e-9, "{d:?}");
        assert!(ret.t_world_tcp.rotation.angle_to(&rel.t_world_tcp.rotation) < 1e-12);
    }
}
