//! Reorientation grasp (§5.3.2): a grasp aligned with the middle plane between the initial
//! ground plane and the intermediate ground plane, both expressed in the object frame.

use nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3,
};
use rayon::prelude::*;

use crate::bed::SolidGround;
use crate::error::ReorientError;
use crate::geometry::{
    CloseStop, Closure, FirstContact, GripperShapes, Obstacles, advance, close_until_contact,
    jaw_contact_normals, object_distance, obstacle_clearance, slide_until_contact,
};
use crate::model::{Grasp, GripperGeometry, ObjectModel, Plane};
use crate::settle::all_finite;

/// Parameters of the reorientation grasp search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegraspConfig {
    /// Largest offset of the intermediate ground plane (object dropped from this height, m).
    pub max_drop_offset: f64,
    /// Number of non-zero offsets tried (evenly spaced up to `max_drop_offset`).
    pub drop_offset_steps: usize,
    /// Largest rotation of the approach within the middle plane away from the direction
    /// towards the planes' intersection line (rad).
    pub max_in_plane_angle: f64,
    /// Number of in-plane rotations tried on each side.
    pub in_plane_steps: usize,
    /// Clearance kept from planes and object while approaching (m).
    pub clearance: f64,
    /// Jaw–object distance that counts as contact while closing (m).
    pub contact_tolerance: f64,
    /// Smallest opening per jaw (rad); closing beyond it without contact fails.
    pub min_opening: f64,
    /// Largest gap of the second jaw after the first touches (m).
    pub max_jaw_gap: f64,
    /// Largest distance from the centre of mass to the contact axis, relative to the
    /// object's radius.
    pub max_com_axis_ratio: f64,
    /// Flip angles below this need no reorientation (rad).
    pub min_flip_angle: f64,
    /// (session 8) Onto a solid ground: when the approach line cannot start clear of the
    /// solid at the release, approach at the pick only and retreat straight up after the
    /// release (see [`ReorientationGrasp::retreat_vertical`]).
    pub vertical_retreat_fallback: bool,
    /// (session 8) For a vertical retreat: how far each jaw opens beyond the grasp opening
    /// to let go (rad, capped at the gripper's `max_opening`).
    pub release_opening: f64,
    /// (session 8) Onto a solid ground only: if no candidate exists up to
    /// `max_drop_offset`, higher releases are tried in steps of `solid_drop_offset_step` up
    /// to this offset (m; the object then falls into the bed).
    pub max_drop_offset_solid: f64,
    /// Step of the higher releases onto a solid ground (m; 0 = off).
    pub solid_drop_offset_step: f64,
    /// (session 11) When one jaw touches and the other stops more than `max_jaw_gap` short,
    /// the approach line is moved along the closing axis towards the touching jaw by half the
    /// difference of the two gaps and the approach repeated, up to this many times
    /// (0 = off, the session-10 behaviour).
    pub recentre_steps: usize,
    /// (session 11) Largest tilt of the reorientation grasp's approach from the vertical
    /// (pointing down) at the pick and at the release (rad; `None` = no limit). A machine
    /// that reaches the flipping zone only with its tool near vertical (e.g. HEAP, about
    /// 60°) sets it; candidates beyond it fail with [`RegraspFailure::ApproachTooTilted`].
    /// The approach keeps its world tilt during the flip's yaw moves, so the pick and the
    /// release are the poses where it is checked.
    pub max_approach_tilt: Option<f64>,
    /// (session 21) Friction-cone test of the closed grasp (`None` = off, sessions 1–20):
    /// the line between the two jaw contacts (the squeeze line) must lie inside the friction
    /// cone around each contact's push direction (the object's inward contact normal, see
    /// [`FrictionCone`]); candidates that fail it fail with
    /// [`RegraspFailure::OutsideFrictionCone`].
    pub friction_cone: Option<FrictionCone>,
}

/// (session 21) The friction-cone test of a two-jaw grasp ([`RegraspConfig::friction_cone`]).
///
/// Two contacts can only squeeze along the line joining them, so the grasp holds by friction
/// only while that line leans less than `atan μ` from each contact's normal. The contact
/// normal is taken from the object's model at the contact: the mesh face's normal where a jaw
/// edge or corner (a tip) touches a face, the jaw face's (pad's) normal where an object
/// vertex or edge touches a pad face (parry's contact query of the nearest jaw part).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionCone {
    /// Jaw–object friction coefficient μ (the cone's half-angle is `atan μ`).
    pub friction: f64,
    /// Margin kept inside the cone (rad): the squeeze line may lean at most
    /// `atan μ − margin` from each contact normal.
    pub margin: f64,
}

impl FrictionCone {
    /// Largest accepted angle between the squeeze line and a contact's push direction (rad).
    pub fn max_angle(&self) -> f64 {
        self.friction.atan() - self.margin
    }

    /// Checks μ (finite, > 0) and the margin (finite, ≥ 0, smaller than the cone).
    pub fn validate(&self) -> Result<(), ReorientError> {
        if !(self.friction.is_finite() && self.friction > 0.0) {
            return Err(ReorientError::BadConfig {
                field: "friction_cone.friction",
                value: self.friction,
                why: "must be finite and > 0",
            });
        }
        if !(self.margin.is_finite() && self.margin >= 0.0 && self.max_angle() > 0.0) {
            return Err(ReorientError::BadConfig {
                field: "friction_cone.margin",
                value: self.margin,
                why: "must be >= 0 and smaller than atan(friction)",
            });
        }
        Ok(())
    }
}

/// (session 21) How far the squeeze line of two contacts leans out of each contact's push
/// direction (rad): for contact `k` at `points[k]` with the object's outward normal
/// `normals[k]`, the angle between the inward normal `-normals[k]` and the direction towards
/// the other contact. `None` if the contacts coincide or a normal is zero.
///
/// # Examples
/// ```
/// use nalgebra::{Point3, Vector3};
/// // a box squeezed across its x faces: the line is along both normals
/// let a = reorient::regrasp::squeeze_angles(
///     [Point3::new(-0.5, 0.0, 0.0), Point3::new(0.5, 0.0, 0.0)],
///     [-Vector3::x(), Vector3::x()],
/// ).unwrap();
/// assert!(a[0].abs() < 1e-12 && a[1].abs() < 1e-12);
/// ```
pub fn squeeze_angles(points: [Point3<f64>; 2], normals: [Vector3<f64>; 2]) -> Option<[f64; 2]> {
    let axis = (points[1] - points[0]).try_normalize(1e-9)?;
    let n0 = normals[0].try_normalize(1e-12)?;
    let n1 = normals[1].try_normalize(1e-12)?;
    let off = |dir: Vector3<f64>, n: Vector3<f64>| dir.dot(&-n).clamp(-1.0, 1.0).acos();
    Some([off(axis, n0), off(-axis, n1)])
}

impl Default for RegraspConfig {
    fn default() -> Self {
        Self {
            max_drop_offset: 0.12,
            drop_offset_steps: 3,
            max_in_plane_angle: std::f64::consts::FRAC_PI_2,
            in_plane_steps: 3,
            clearance: 0.02,
            contact_tolerance: 0.008,
            min_opening: 0.0,
            max_jaw_gap: 0.06,
            max_com_axis_ratio: 0.5,
            min_flip_angle: 0.05,
            vertical_retreat_fallback: true,
            release_opening: 0.15,
            max_drop_offset_solid: 0.52,
            solid_drop_offset_step: 0.1,
            recentre_steps: 2,
            max_approach_tilt: None,
            friction_cone: None,
        }
    }
}

impl RegraspConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ReorientError> {
        let nonneg = crate::error::check_non_negative;
        nonneg("max_drop_offset", self.max_drop_offset)?;
        nonneg("max_in_plane_angle", self.max_in_plane_angle)?;
        nonneg("clearance", self.clearance)?;
        nonneg("min_opening", self.min_opening)?;
        nonneg("max_jaw_gap", self.max_jaw_gap)?;
        nonneg("max_com_axis_ratio", self.max_com_axis_ratio)?;
        nonneg("min_flip_angle", self.min_flip_angle)?;
        nonneg("release_opening", self.release_opening)?;
        nonneg("max_drop_offset_solid", self.max_drop_offset_solid)?;
        nonneg("solid_drop_offset_step", self.solid_drop_offset_step)?;
        if let Some(t) = self.max_approach_tilt
            && !(t.is_finite() && t > 0.0 && t <= std::f64::consts::PI)
        {
            return Err(ReorientError::BadConfig {
                field: "max_approach_tilt",
                value: t,
                why: "must be in (0, pi] rad",
            });
        }
        if let Some(c) = &self.friction_cone {
            c.validate()?;
        }
        if !(self.contact_tolerance.is_finite()
            && self.contact_tolerance > 0.0
            && self.contact_tolerance < self.clearance.max(1e-9))
        {
            return Err(ReorientError::BadConfig {
                field: "contact_tolerance",
                value: self.contact_tolerance,
                why: "must be > 0 and < clearance",
            });
        }
        Ok(())
    }
}

/// The middle plane between two ground planes in the object frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MiddlePlane {
    /// The bisecting plane (normal from the intermediate towards the initial ground side).
    pub plane: Plane,
    /// In-plane direction perpendicular to the planes' intersection line, pointing towards
    /// it (`None` when the planes are parallel, i.e. a 180° flip).
    pub towards_corner: Option<Unit<Vector3<f64>>>,
    /// Angle between the two ground normals = the rotation the flip needs (rad).
    pub flip_angle: f64,
}

/// Bisector of the wedge `{initial ≥ 0} ∩ {intermediate ≥ 0}` in which the object lies.
/// `None` if the planes coincide in orientation (no flip needed).
pub fn middle_plane(initial: &Plane, intermediate: &Plane) -> Option<MiddlePlane> {
    let (na, nb) = (
        initial.normal.into_inner(),
        intermediate.normal.into_inner(),
    );
    let d = na - nb;
    let dn = d.norm();
    if dn < 1e-9 {
        return None;
    }
    let s = na + nb;
    let sn = s.norm();
    Some(MiddlePlane {
        plane: Plane {
            normal: Unit::new_unchecked(d / dn),
            offset: (initial.offset - intermediate.offset) / dn,
        },
        towards_corner: (sn > 1e-6).then(|| Unit::new_unchecked(-s / sn)),
        flip_angle: na.dot(&nb).clamp(-1.0, 1.0).acos(),
    })
}

/// A reorientation grasp and how it was obtained.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReorientationGrasp {
    /// The grasp in the object frame.
    pub grasp: Grasp,
    /// Offset of the intermediate ground plane: the object is released this high (m).
    pub drop_offset: f64,
    /// What the approaching open gripper touched first.
    pub first_contact: FirstContact,
    /// Rotation needed by the flip (rad).
    pub flip_angle: f64,
    /// Rotation of the approach within the middle plane (rad).
    pub in_plane_angle: f64,
    /// The middle plane used (object frame, for offset `drop_offset`).
    pub middle_plane: Plane,
    /// Gap of each jaw to the object at the grasp (m).
    pub jaw_gaps: [f64; 2],
    /// Distance of the centre of mass to the contact axis (m).
    pub com_axis_distance: f64,
    /// (session 21) With [`RegraspConfig::friction_cone`]: how far the squeeze line leans out
    /// of each jaw contact's push direction ([`squeeze_angles`], rad); `None` when the test
    /// is off.
    pub squeeze_off: Option<[f64; 2]>,
    /// `false` (the usual case): the whole approach line is clear of the ground at the pick
    /// and at the release, and the open gripper retreats back along the approach after the
    /// release. `true` (session 8, onto a solid ground only, when the usual approach cannot
    /// start clear of it): the approach is checked against the initial ground only, the
    /// gripper at the grasp (closed, and opening) against the solid at the release, and the
    /// open gripper retreats straight up (world z) from the release pose instead.
    pub retreat_vertical: bool,
    /// Opening of each jaw at the release and during the retreat (rad): the gripper's
    /// `max_opening` for the usual grasp, the grasp opening + [`RegraspConfig::release_opening`]
    /// for a vertical retreat (a fully open gripper would not fit a flipping bed).
    pub release_opening: f64,
}

/// Why no reorientation grasp was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RegraspFailure {
    /// The two ground planes have the same orientation; nothing to flip.
    NoFlipNeeded,
    /// The gripper could not be placed clear of the planes or object at the start.
    StartBlocked,
    /// The jaws closed to the minimum opening without touching the object.
    NoJawContact,
    /// Closing the jaws swept them through a ground plane (even after backing off).
    JawsHitGround,
    /// Jaws closed but the second jaw stayed too far from the object.
    OneSidedContact,
    /// The contact axis passes too far from the centre of mass.
    ComOffAxis,
    /// (session 8) A grasp found with the approach checked at the pick only collides with
    /// the solid intermediate ground at the release, or its open gripper cannot retreat
    /// straight up from there.
    ReleaseBlocked,
    /// (session 11) The approach is tilted from the vertical by more than
    /// [`RegraspConfig::max_approach_tilt`] at the pick or at the release.
    ApproachTooTilted,
    /// (session 21) The squeeze line leaves a contact's friction cone
    /// ([`RegraspConfig::friction_cone`]), or a jaw's contact normal could not be found.
    OutsideFrictionCone,
}

/// All valid candidates, best first, or the most common failure.
#[derive(Debug, Clone, PartialEq)]
pub struct RegraspOutcome {
    /// Valid grasps, best first (object touched first, small offset, small in-plane angle).
    pub candidates: Vec<ReorientationGrasp>,
    /// Set when `candidates` is empty.
    pub failure: Option<RegraspFailure>,
    /// Candidate approaches evaluated.
    pub evaluated: usize,
    /// How often each failure occurred over the evaluated candidates.
    pub failure_counts: Vec<(RegraspFailure, usize)>,
}

/// Computes reorientation grasps for moving the object from `t_world_initial` (resting on
/// the plane `z = initial_ground_height`) to the orientation of `t_world_intermediate`
/// (resting on `z = intermediate_ground_height`).
///
/// # Examples
/// ```
/// use nalgebra::{Isometry3, Vector3};
/// use reorient::{regrasp, synthetic, CollisionApprox, GripperGeometry, ObjectModel};
/// let (v, t) = synthetic::cuboid(Vector3::new(0.5, 0.35, 0.3));
/// let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
/// let t0 = Isometry3::translation(0.0, 0.0, 0.3);
/// // the intermediate pose rests on the box's +x face (a 90° flip about y)
/// let t1 = Isometry3::new(Vector3::new(0.0, 0.0, 0.5), Vector3::y() * std::f64::consts::FRAC_PI_2);
/// let out = regrasp::reorientation_grasp(&m, &t0, 0.0, &t1, 0.0,
///     &GripperGeometry::heap_like(), &regrasp::RegraspConfig::default()).unwrap();
/// assert!(!out.candidates.is_empty());
/// ```
pub fn reorientation_grasp(
    model: &ObjectModel,
    t_world_initial: &Isometry3<f64>,
    initial_ground_height: f64,
    t_world_intermediate: &Isometry3<f64>,
    intermediate_ground_height: f64,
    gripper: &GripperGeometry,
    cfg: &RegraspConfig,
) -> Result<RegraspOutcome, ReorientError> {
    if !intermediate_ground_height.is_finite() {
        return Err(ReorientError::NonFinite("ground height"));
    }
    reorientation_grasp_impl(
        model,
        t_world_initial,
        initial_ground_height,
        t_world_intermediate,
        Target::Flat(intermediate_ground_height),
        gripper,
        cfg,
    )
}

/// [`reorientation_grasp`] onto a solid intermediate ground (world frame), e.g. a flipping
/// bed ([`crate::FlipBed::solid_world`]); the initial ground is the flat site ground.
///
/// The middle-plane geometry (§5.3.2) uses the horizontal plane through the object's
/// lowest point at `t_world_intermediate` as the intermediate ground plane (on flat ground
/// that is the ground itself); the gripper is then checked against the real pieces: the
/// initial ground plane at the pick pose and the solid intermediate ground at the release
/// pose (both in the object frame), during the approach, at the grasp and while closing.
/// With a drop offset δ the solid is lowered by δ (the object is released δ higher).
pub fn reorientation_grasp_onto(
    model: &ObjectModel,
    t_world_initial: &Isometry3<f64>,
    initial_ground_height: f64,
    t_world_intermediate: &Isometry3<f64>,
    intermediate_ground: &SolidGround,
    gripper: &GripperGeometry,
    cfg: &RegraspConfig,
) -> Result<RegraspOutcome, ReorientError> {
    intermediate_ground.validate()?;
    reorientation_grasp_impl(
        model,
        t_world_initial,
        initial_ground_height,
        t_world_intermediate,
        Target::Solid(intermediate_ground),
        gripper,
        cfg,
    )
}

enum Target<'a> {
    Flat(f64),
    Solid(&'a SolidGround),
}

fn reorientation_grasp_impl(
    model: &ObjectModel,
    t_world_initial: &Isometry3<f64>,
    initial_ground_height: f64,
    t_world_intermediate: &Isometry3<f64>,
    target: Target<'_>,
    gripper: &GripperGeometry,
    cfg: &RegraspConfig,
) -> Result<RegraspOutcome, ReorientError> {
    cfg.validate()?;
    gripper.validate()?;
    if !all_finite(t_world_initial) || !all_finite(t_world_intermediate) {
        return Err(ReorientError::NonFinite("initial or intermediate pose"));
    }
    if !initial_ground_height.is_finite() {
        return Err(ReorientError::NonFinite("ground height"));
    }
    let plane_a = Plane::horizontal(initial_ground_height).transformed(&t_world_initial.inverse());
    let h_b = match target {
        Target::Flat(h) => h,
        Target::Solid(_) => model.lowest_height(t_world_intermediate),
    };
    let plane_b0 = Plane::horizontal(h_b).transformed(&t_world_intermediate.inverse());
    let mut out = RegraspOutcome {
        candidates: Vec::new(),
        failure: None,
        evaluated: 0,
        failure_counts: Vec::new(),
    };
    let mut fails: Vec<RegraspFailure> = Vec::new();
    let n_off = cfg.drop_offset_steps;
    let mut offsets: Vec<f64> = (0..=n_off)
        .map(|k| {
            if n_off == 0 {
                0.0
            } else {
                cfg.max_drop_offset * k as f64 / n_off as f64
            }
        })
        .collect();
    // onto a solid ground (a flipping bed): higher releases, tried only while nothing works
    if matches!(target, Target::Solid(_)) && cfg.solid_drop_offset_step > 0.0 {
        let mut d = cfg.max_drop_offset + cfg.solid_drop_offset_step;
        while d <= cfg.max_drop_offset_solid + 1e-9 {
            offsets.push(d);
            d += cfg.solid_drop_offset_step;
        }
    }
    for (k, &delta) in offsets.iter().enumerate() {
        if k > n_off && !out.candidates.is_empty() {
            break;
        }
        let plane_b = Plane {
            normal: plane_b0.normal,
            offset: plane_b0.offset - delta,
        };
        let Some(mid) = middle_plane(&plane_a, &plane_b) else {
            out.failure = Some(RegraspFailure::NoFlipNeeded);
            return Ok(out);
        };
        if mid.flip_angle < cfg.min_flip_angle {
            out.failure = Some(RegraspFailure::NoFlipNeeded);
            return Ok(out);
        }
        let (obs, split) = match target {
            Target::Flat(_) => (Obstacles::from_planes(&[plane_a, plane_b]), None),
            Target::Solid(g) => {
                // the solid at the release pose (object δ higher), in the object frame
                let t_obj_world =
                    (nalgebra::Translation3::new(0.0, 0.0, delta) * t_world_intermediate).inverse();
                let release = || {
                    Obstacles::new(&g.transformed(&t_obj_world))
                        .ok_or_else(|| ReorientError::BadGround("degenerate block".into()))
                };
                let split = PickRelease {
                    pick: Obstacles::from_planes(&[plane_a]),
                    release: release()?,
                    up: t_world_intermediate.rotation.inverse() * Vector3::z(),
                };
                (release()?.with_planes(&[plane_a]), Some(split))
            }
        };
        // the in-plane directions are independent: evaluate them in parallel (rayon),
        // collected in their fixed order so the result does not depend on the threads
        let angles = in_plane_angles(cfg, mid.towards_corner.is_some());
        let results: Vec<_> = angles
            .par_iter()
            .map(|&psi| try_candidate(model, gripper, cfg, &obs, split.as_ref(), &mid, psi, delta))
            .collect();
        // (session 11) the approach's tilt from the vertical at the pick and the release
        let too_tilted = |c: &ReorientationGrasp| {
            cfg.max_approach_tilt.is_some_and(|max| {
                let a = c.grasp.t_object_tcp.rotation * Vector3::z();
                [t_world_initial, t_world_intermediate]
                    .iter()
                    .any(|t| approach_tilt(&(t.rotation * a)) > max + 1e-9)
            })
        };
        for r in results {
            let r = match r {
                Ok(c) if too_tilted(&c) => Err(RegraspFailure::ApproachTooTilted),
                r => r,
            };
            out.evaluated += 1;
            match r {
                Ok(c) => out.candidates.push(c),
                Err(f) => fails.push(f),
            }
        }
        if out
            .candidates
            .iter()
            .any(|c| c.first_contact == FirstContact::Object)
        {
            break;
        }
    }
    let rank = |c: &ReorientationGrasp| {
        (
            (c.first_contact != FirstContact::Object) as u8,
            (c.drop_offset * 1e3).round() as i64,
            c.retreat_vertical as u8,
            (c.in_plane_angle.abs() * 1e3).round() as i64,
        )
    };
    out.candidates.sort_by(|a, b| {
        rank(a)
            .cmp(&rank(b))
            .then(a.com_axis_distance.total_cmp(&b.com_axis_distance))
    });
    if out.candidates.is_empty() {
        out.failure = most_common(&fails);
    }
    for f in &fails {
        match out.failure_counts.iter_mut().find(|(g, _)| g == f) {
            Some((_, n)) => *n += 1,
            None => out.failure_counts.push((*f, 1)),
        }
    }
    Ok(out)
}

/// Angle of a world direction from straight down (rad).
pub(crate) fn approach_tilt(approach_world: &Vector3<f64>) -> f64 {
    (-approach_world.z / approach_world.norm().max(1e-12))
        .clamp(-1.0, 1.0)
        .acos()
}

fn in_plane_angles(cfg: &RegraspConfig, has_corner: bool) -> Vec<f64> {
    if has_corner {
        let mut v = vec![0.0];
        for i in 1..=cfg.in_plane_steps {
            let a = cfg.max_in_plane_angle * i as f64 / cfg.in_plane_steps as f64;
            v.push(a);
            v.push(-a);
        }
        v
    } else {
        (0..8)
            .map(|i| i as f64 * std::f64::consts::TAU / 8.0)
            .collect()
    }
}

fn most_common(f: &[RegraspFailure]) -> Option<RegraspFailure> {
    let mut best: Option<(RegraspFailure, usize)> = None;
    for &x in f {
        let n = f.iter().filter(|&&y| y == x).count();
        if best.is_none_or(|(_, m)| n > m) {
            best = Some((x, n));
        }
    }
    best.map(|b| b.0)
}

/// The obstacles of a flip onto a solid ground, split by when they matter: the initial
/// ground at the pick, the solid at the release (both in the object frame), and the world
/// up direction at the release in the object frame.
struct PickRelease {
    pick: Obstacles,
    release: Obstacles,
    up: Vector3<f64>,
}

#[allow(clippy::too_many_arguments)]
fn try_candidate(
    model: &ObjectModel,
    gripper: &GripperGeometry,
    cfg: &RegraspConfig,
    obs: &Obstacles,
    split: Option<&PickRelease>,
    mid: &MiddlePlane,
    psi: f64,
    delta: f64,
) -> Result<ReorientationGrasp, RegraspFailure> {
    let y = mid.plane.normal.into_inner();
    let u = match mid.towards_corner {
        Some(u) => u.into_inner(),
        None => {
            let t = if y.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            (t - y * y.dot(&t)).normalize()
        }
    };
    let z = (u * psi.cos() + y.cross(&u) * psi.sin()).normalize();
    let com = model.com();
    let on_plane = com - y * mid.plane.signed_distance(&com);
    let (r, vertical) = match grasp_along_obstacles(model, gripper, cfg, obs, &z, &y, &on_plane) {
        Ok(r) => (r, None),
        // the approach line runs into the solid at the release (e.g. a near-horizontal
        // approach into a bank of a flipping bed): approach at the pick only, then check
        // the grasp at the release and retreat straight up
        Err(RegraspFailure::StartBlocked) if split.is_some() && cfg.vertical_retreat_fallback => {
            let sp = split.ok_or(RegraspFailure::StartBlocked)?;
            let r = grasp_along_obstacles(model, gripper, cfg, &sp.pick, &z, &y, &on_plane)?;
            let q = (r.grasp.opening + cfg.release_opening).min(gripper.max_opening);
            release_check(model, gripper, sp, &r.grasp, q)?;
            (r, Some(q))
        }
        Err(e) => return Err(e),
    };
    Ok(ReorientationGrasp {
        grasp: r.grasp,
        drop_offset: delta,
        first_contact: r.first_contact,
        flip_angle: mid.flip_angle,
        in_plane_angle: psi,
        middle_plane: mid.plane,
        jaw_gaps: r.jaw_gaps,
        com_axis_distance: r.com_axis_distance,
        squeeze_off: r.squeeze_off,
        retreat_vertical: vertical.is_some(),
        release_opening: vertical.unwrap_or(gripper.max_opening),
    })
}

/// At the release (object frame, solid ground lowered by the drop offset): the closed
/// gripper and the jaws while opening to `q1` stay clear of the solid, and the gripper
/// opened to `q1` can move straight up by [`RETREAT_CHECK`] without touching the object or
/// the solid.
fn release_check(
    model: &ObjectModel,
    gripper: &GripperGeometry,
    sp: &PickRelease,
    grasp: &Grasp,
    q1: f64,
) -> Result<(), RegraspFailure> {
    let tcp = grasp.t_object_tcp;
    let q0 = grasp.opening;
    for k in 0..=3 {
        let q = q0 + (q1 - q0) * k as f64 / 3.0;
        let shapes = if k == 0 {
            GripperShapes::new(gripper, q)
        } else {
            GripperShapes::jaws_only(gripper, q)
        }
        .ok_or(RegraspFailure::ReleaseBlocked)?;
        if obstacle_clearance(&shapes, &tcp, &sp.release) < 0.0 {
            return Err(RegraspFailure::ReleaseBlocked);
        }
    }
    let open = GripperShapes::new(gripper, q1).ok_or(RegraspFailure::ReleaseBlocked)?;
    let up = sp
        .up
        .try_normalize(1e-9)
        .ok_or(RegraspFailure::ReleaseBlocked)?;
    if translate_until_contact(&open, &tcp, &up, model, &sp.release, RETREAT_CHECK) < RETREAT_CHECK
    {
        return Err(RegraspFailure::ReleaseBlocked);
    }
    Ok(())
}

/// Length of the straight-up retreat checked at the release (m).
const RETREAT_CHECK: f64 = 0.5;

/// Travel of the gripper from `t_object_tcp` along `dir` (object frame) until it touches
/// the object or the obstacles, up to `max_travel`.
fn translate_until_contact(
    shapes: &GripperShapes,
    t_object_tcp: &Isometry3<f64>,
    dir: &Vector3<f64>,
    model: &ObjectModel,
    obs: &Obstacles,
    max_travel: f64,
) -> f64 {
    // express the move as an approach along the tcp z axis of a rotated frame
    let Some(r) = UnitQuaternion::rotation_between(&(t_object_tcp.rotation * Vector3::z()), dir)
    else {
        // dir is opposite to the approach
        let flipped = t_object_tcp.rotation
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        return slide_along(shapes, t_object_tcp, &flipped, model, obs, max_travel);
    };
    slide_along(
        shapes,
        t_object_tcp,
        &(r * t_object_tcp.rotation),
        model,
        obs,
        max_travel,
    )
}

fn slide_along(
    shapes: &GripperShapes,
    t_object_tcp: &Isometry3<f64>,
    frame: &UnitQuaternion<f64>,
    model: &ObjectModel,
    obs: &Obstacles,
    max_travel: f64,
) -> f64 {
    // the parts expressed in a frame whose z axis is the direction of travel
    let rel = frame.inverse() * t_object_tcp.rotation;
    let parts: Vec<_> = shapes
        .parts
        .iter()
        .filter_map(|(_, v)| {
            let pts: Vec<Point3<f64>> = v.iter().map(|p| rel * p).collect();
            let gv: Vec<_> = pts.iter().map(crate::convert::p2g).collect();
            parry3d_f64::shape::ConvexPolyhedron::from_convex_hull(&gv).map(|c| (c, pts))
        })
        .collect();
    let moved = GripperShapes {
        owner: vec![None; parts.len()],
        parts,
    };
    let start = Isometry3::from_parts(t_object_tcp.translation, *frame);
    slide_until_contact(&moved, &start, model, obs, 0.0, max_travel).0
}

/// A grasp found by moving the open gripper along a fixed approach and closing it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ApproachGrasp {
    /// The grasp (object frame).
    pub grasp: Grasp,
    /// What the open gripper touched first.
    pub first_contact: FirstContact,
    /// Gap of each jaw to the object (m).
    pub jaw_gaps: [f64; 2],
    /// Distance of the centre of mass to the line through the two contact-patch centroids.
    pub com_axis_distance: f64,
    /// (session 21) With [`RegraspConfig::friction_cone`]: the squeeze line's lean out of each
    /// jaw contact's push direction ([`squeeze_angles`], rad); `None` when the test is off.
    pub squeeze_off: Option<[f64; 2]>,
}

/// Moves the open gripper along `approach` (object frame) with its jaws moving in the plane
/// through `plane_point` with normal `jaw_plane_normal`, until it touches the object or a
/// plane (keeping `cfg.clearance`), then closes the jaws until they touch the object.
///
/// The approach line is centred on the object's extent along the closing axis inside the
/// jaws' slab. If the jaw tips would swing through a plane while closing, the gripper backs
/// off along the approach in 5 cm steps. The result is accepted if both jaws touch, the
/// contact patches lie on opposite sides of the centre of mass, and the contact axis passes
/// within `cfg.max_com_axis_ratio` × radius of the centre of mass.
pub fn grasp_along(
    model: &ObjectModel,
    gripper: &GripperGeometry,
    cfg: &RegraspConfig,
    planes: &[Plane],
    approach: &Vector3<f64>,
    jaw_plane_normal: &Vector3<f64>,
    plane_point: &Point3<f64>,
) -> Result<ApproachGrasp, RegraspFailure> {
    grasp_along_obstacles(
        model,
        gripper,
        cfg,
        &Obstacles::from_planes(planes),
        approach,
        jaw_plane_normal,
        plane_point,
    )
}

/// [`grasp_along`] with a solid ground (object frame) instead of planes.
pub fn grasp_along_ground(
    model: &ObjectModel,
    gripper: &GripperGeometry,
    cfg: &RegraspConfig,
    ground_in_object: &SolidGround,
    approach: &Vector3<f64>,
    jaw_plane_normal: &Vector3<f64>,
    plane_point: &Point3<f64>,
) -> Result<ApproachGrasp, RegraspFailure> {
    let obs = Obstacles::new(ground_in_object).ok_or(RegraspFailure::StartBlocked)?;
    grasp_along_obstacles(
        model,
        gripper,
        cfg,
        &obs,
        approach,
        jaw_plane_normal,
        plane_point,
    )
}

fn grasp_along_obstacles(
    model: &ObjectModel,
    gripper: &GripperGeometry,
    cfg: &RegraspConfig,
    planes: &Obstacles,
    approach: &Vector3<f64>,
    jaw_plane_normal: &Vector3<f64>,
    plane_point: &Point3<f64>,
) -> Result<ApproachGrasp, RegraspFailure> {
    let y = jaw_plane_normal.normalize();
    let z = (approach - y * y.dot(approach)).normalize();
    let x = y.cross(&z);
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        Matrix3::from_columns(&[x, y, z]),
    ));
    let com = model.com();
    let half_w = gripper.jaw_half_width().max(0.05);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in model.vertices() {
        if (p - plane_point).dot(&y).abs() <= half_w {
            let s = (p - plane_point).dot(&x);
            lo = lo.min(s);
            hi = hi.max(s);
        }
    }
    let lateral0 = if lo <= hi { 0.5 * (lo + hi) } else { 0.0 };
    let along = (com - plane_point).dot(&z);
    let reach = gripper
        .polyhedra(gripper.max_opening)
        .iter()
        .flat_map(|(_, v)| v.iter())
        .map(|p| p.coords.norm())
        .fold(0.0, f64::max);
    let full_back = model.radius() + reach + 0.5;
    let open =
        GripperShapes::new(gripper, gripper.max_opening).ok_or(RegraspFailure::StartBlocked)?;
    // one approach with the approach line shifted `lateral` along the closing axis
    let approach_at =
        |lateral: f64| -> Result<(Isometry3<f64>, Closure, FirstContact), RegraspFailure> {
            // start far back along the approach; if that pose is blocked (e.g. a near-horizontal
            // approach whose far start lies inside a bank of a flipping bed), start closer, but
            // always at least 0.5 m of free travel plus the object's radius behind its centre
            let mut found = None;
            for frac in [1.0, 0.8, 0.6, 0.45] {
                let back = (full_back * frac).max(model.radius() + 0.5);
                let start_pt: Point3<f64> = plane_point + x * lateral + z * (along - back);
                let start = Isometry3::from_parts(Translation3::from(start_pt.coords), rot);
                if obstacle_clearance(&open, &start, planes) >= cfg.clearance
                    && object_distance(&open, &start, model).is_some_and(|d| d >= cfg.clearance)
                {
                    found = Some((back, start));
                    break;
                }
            }
            let Some((back, start)) = found else {
                return Err(RegraspFailure::StartBlocked);
            };
            let (s0, first) =
                slide_until_contact(&open, &start, model, planes, cfg.clearance, 4.0 * back);
            // closing swings the jaw tips forward: back off along the approach if they would
            // cross a plane
            let mut s = s0;
            let mut backed_off = 0;
            loop {
                let tcp = advance(&start, s);
                match close_until_contact(
                    gripper,
                    &tcp,
                    model,
                    planes,
                    gripper.max_opening,
                    cfg.min_opening,
                    cfg.contact_tolerance,
                ) {
                    Ok(c) => return Ok((tcp, c, first)),
                    Err(CloseStop::Plane) if backed_off < 10 && s > 0.05 => {
                        s -= 0.05;
                        backed_off += 1;
                    }
                    Err(CloseStop::Plane) => return Err(RegraspFailure::JawsHitGround),
                    Err(CloseStop::NoContact) => return Err(RegraspFailure::NoJawContact),
                }
            }
        };
    let mut lateral = lateral0;
    let mut recentred = 0usize;
    let (tcp, closure, first, c0, c1) = loop {
        let (tcp, closure, first) = approach_at(lateral)?;
        let [Some(c0), Some(c1)] = closure.contacts else {
            return Err(RegraspFailure::NoJawContact);
        };
        let [g0, g1] = closure.jaw_gaps;
        if g0.max(g1) <= cfg.max_jaw_gap {
            break (tcp, closure, first, c0, c1);
        }
        if recentred >= cfg.recentre_steps || !(g0.is_finite() && g1.is_finite()) {
            return Err(RegraspFailure::OneSidedContact);
        }
        // (session 11) one jaw touches, the other stops short: the stone lies off-centre
        // towards the touching jaw, so the approach line moves that way by half the
        // difference of the gaps and the approach is repeated, as a machine would centre
        // its open gripper on the stone it sees
        let near = if g0 > g1 { c1 } else { c0 };
        let side = (near - tcp.translation.vector).coords.dot(&x).signum();
        lateral += side * 0.5 * (g0 - g1).abs();
        recentred += 1;
    };
    let xa = tcp.rotation * Vector3::x();
    if (c0 - com).dot(&xa) * (c1 - com).dot(&xa) >= 0.0 {
        return Err(RegraspFailure::OneSidedContact);
    }
    let axis = c1 - c0;
    let com_d = if axis.norm() > 1e-9 {
        (com - c0).cross(&axis).norm() / axis.norm()
    } else {
        f64::INFINITY
    };
    if com_d > cfg.max_com_axis_ratio * model.radius() {
        return Err(RegraspFailure::ComOffAxis);
    }
    // (session 21) the friction-cone test: the squeeze line between the contact-patch
    // centroids inside both cones around the contact normals
    let squeeze_off = match &cfg.friction_cone {
        None => None,
        Some(cone) => {
            let reach = cfg.max_jaw_gap + cfg.contact_tolerance + 0.02;
            let [Some(n0), Some(n1)] =
                jaw_contact_normals(gripper, &tcp, model, closure.opening, reach)
            else {
                return Err(RegraspFailure::OutsideFrictionCone);
            };
            let off =
                squeeze_angles([c0, c1], [n0, n1]).ok_or(RegraspFailure::OutsideFrictionCone)?;
            if off[0].max(off[1]) > cone.max_angle() {
                return Err(RegraspFailure::OutsideFrictionCone);
            }
            Some(off)
        }
    };
    Ok(ApproachGrasp {
        grasp: Grasp {
            t_object_tcp: tcp,
            opening: closure.opening,
        },
        first_contact: first,
        jaw_gaps: closure.jaw_gaps,
        com_axis_distance: com_d,
        squeeze_off,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::CollisionApprox;
    use crate::synthetic;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn unit_box() -> ObjectModel {
        let (v, t) = synthetic::cuboid(Vector3::new(0.5, 0.35, 0.3));
        ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap()
    }

    #[test]
    fn middle_plane_of_90_degree_flip_is_diagonal() {
        // box [-0.5,0.5]x[-0.35,0.35]x[-0.3,0.3]: initial ground z = -0.3, next ground x = 0.5
        let a = Plane {
            normal: Vector3::z_axis(),
            offset: -0.3,
        };
        let b = Plane {
            normal: -Vector3::x_axis(),
            offset: -0.5,
        };
        let m = middle_plane(&a, &b).unwrap();
        assert!((m.flip_angle - FRAC_PI_2).abs() < 1e-12);
        let n = m.plane.normal;
        let e = Vector3::new(1.0, 0.0, 1.0).normalize();
        assert!((n.into_inner() - e).norm() < 1e-12, "{n:?}");
        // the corner edge (x = 0.5, z = -0.3) lies on the middle plane
        assert!(m.plane.signed_distance(&Point3::new(0.5, 0.2, -0.3)).abs() < 1e-12);
        // points equidistant to both planes lie on it
        let p = Point3::new(0.1, 0.0, 0.1); // 0.4 from both
        assert!(m.plane.signed_distance(&p).abs() < 1e-12);
        let u = m.towards_corner.unwrap();
        assert!((u.into_inner() - Vector3::new(1.0, 0.0, -1.0).normalize()).norm() < 1e-12);
    }

    #[test]
    fn middle_plane_of_180_degree_flip_is_halfway() {
        let a = Plane::horizontal(-0.3);
        let b = Plane {
            normal: -Vector3::z_axis(),
            offset: -0.3,
        };
        let m = middle_plane(&a, &b).unwrap();
        assert!((m.flip_angle - PI).abs() < 1e-12);
        assert!(m.towards_corner.is_none());
        assert!(m.plane.signed_distance(&Point3::new(0.2, -0.1, 0.0)).abs() < 1e-12);
        assert!(middle_plane(&a, &a).is_none());
    }

    #[test]
    fn box_90_degree_grasp_is_in_middle_plane_and_symmetric() {
        let m = unit_box();
        let t0 = Isometry3::translation(0.0, 0.0, 0.3);
        let t1 = Isometry3::new(Vector3::new(0.0, 0.0, 0.5), Vector3::y() * FRAC_PI_2);
        let out = reorientation_grasp(
            &m,
            &t0,
            0.0,
            &t1,
            0.0,
            &crate::model::GripperGeometry::heap_like(),
            &RegraspConfig::default(),
        )
        .unwrap();
        let c = out
            .candidates
            .first()
            .unwrap_or_else(|| panic!("no grasp: {out:?}"));
        assert!((c.flip_angle - FRAC_PI_2).abs() < 1e-9);
        // jaw plane normal (tcp y) is the middle-plane normal (1,0,1)/√2 of the object frame
        let y = c.grasp.t_object_tcp.rotation * Vector3::y();
        let n = Vector3::new(1.0, 0.0, 1.0).normalize();
        assert!(y.dot(&n).abs() > 1.0 - 1e-9, "{y:?}");
        // approach lies in the middle plane
        let z = c.grasp.approach();
        assert!(z.dot(&n).abs() < 1e-9);
        // the tcp is on the middle plane (offset plane if dropped)
        let p = Point3::from(c.grasp.t_object_tcp.translation.vector);
        assert!(c.middle_plane.signed_distance(&p).abs() < 1e-9);
        // contacts straddle the centre of mass along the closing axis, jaws close on the box
        assert!(
            c.com_axis_distance <= RegraspConfig::default().max_com_axis_ratio * m.radius(),
            "{c:?}"
        );
        assert!(c.grasp.opening > 0.0 && c.grasp.opening < 0.8);
        // the jaws close on the y faces (|y| = 0.35) -> symmetric gaps
        assert!(
            (c.jaw_gaps[0] - c.jaw_gaps[1]).abs() < 0.03,
            "{:?}",
            c.jaw_gaps
        );
        if c.in_plane_angle == 0.0 {
            let xa = c.grasp.t_object_tcp.rotation * Vector3::x();
            assert!(xa.y.abs() > 0.99, "closing along y, got {xa:?}");
        }
    }

    /// (session 11) The approach-tilt limit: a 90° flip of a box has its least tilted
    /// approach at 45° from the vertical (towards the corner); in-plane rotations by ψ tilt
    /// it to acos(cos ψ / √2) (52.2° at ψ = ±30°). A 50° limit keeps only candidates within
    /// it at both poses, a 40° limit none.
    #[test]
    fn approach_tilt_limit_filters_candidates_at_pick_and_release() {
        let m = unit_box();
        let g = crate::model::GripperGeometry::heap_like();
        let t0 = Isometry3::translation(0.0, 0.0, 0.3);
        let t1 = Isometry3::new(Vector3::new(0.0, 0.0, 0.5), Vector3::y() * FRAC_PI_2);
        let run = |limit: Option<f64>| {
            let cfg = RegraspConfig {
                max_approach_tilt: limit.map(f64::to_radians),
                ..RegraspConfig::default()
            };
            reorientation_grasp(&m, &t0, 0.0, &t1, 0.0, &g, &cfg).unwrap()
        };
        let tilt_deg = |t: &Isometry3<f64>, c: &ReorientationGrasp| {
            approach_tilt(&(t.rotation * c.grasp.approach())).to_degrees()
        };
        let free = run(None);
        assert!(
            free.candidates
                .iter()
                .any(|c| tilt_deg(&t0, c) > 50.0 + 1e-6),
            "without a limit some candidate is tilted beyond 50 deg: {free:?}"
        );
        let at50 = run(Some(50.0));
        assert!(!at50.candidates.is_empty(), "{at50:?}");
        for c in &at50.candidates {
            for t in [&t0, &t1] {
                assert!(tilt_deg(t, c) <= 50.0 + 1e-6, "{c:?}");
            }
            // the analytic tilt at the pick
            let expect = (c.in_plane_angle.cos() / 2f64.sqrt()).acos().to_degrees();
            assert!((tilt_deg(&t0, c) - expect).abs() < 1e-6, "{c:?}");
        }
        assert!(at50.candidates.len() < free.candidates.len());
        let at40 = run(Some(40.0));
        assert!(at40.candidates.is_empty(), "{at40:?}");
        assert!(
            at40.failure_counts
                .iter()
                .any(|(f, n)| *f == RegraspFailure::ApproachTooTilted && *n > 0),
            "{at40:?}"
        );
        let bad = RegraspConfig {
            max_approach_tilt: Some(0.0),
            ..RegraspConfig::default()
        };
        assert!(bad.validate().is_err());
    }

    /// (session 11) Re-centring: a box sheared along x (x += 0.4 z, a parallelogram
    /// cross-section) grasped from the top. Centred on its extent, one jaw touches the
    /// overhanging top edge while the other stops more than `max_jaw_gap` short; with
    /// re-centring the approach line moves towards the touching jaw and both jaws touch.
    #[test]
    fn recentring_turns_a_one_sided_grasp_into_a_two_sided_one() {
        let g = crate::model::GripperGeometry::heap_like();
        let (mut v, t) = synthetic::cuboid(Vector3::new(0.4, 0.3, 0.3));
        for p in &mut v {
            p.x += 0.4 * p.z;
        }
        let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
        let ground = Plane::horizontal(-0.3);
        let grasp = |steps: usize| {
            let cfg = RegraspConfig {
                recentre_steps: steps,
                ..RegraspConfig::default()
            };
            grasp_along(
                &m,
                &g,
                &cfg,
                &[ground],
                &-Vector3::z(),
                &Vector3::y(),
                &m.com(),
            )
        };
        assert_eq!(grasp(0), Err(RegraspFailure::OneSidedContact));
        let r = grasp(2).expect("re-centred grasp");
        let max_gap = RegraspConfig::default().max_jaw_gap;
        assert!(r.jaw_gaps.iter().all(|&gap| gap <= max_gap), "{r:?}");
        // the approach line moved off the extent's centre (x = 0)
        assert!(
            r.grasp.t_object_tcp.translation.vector.x.abs() > 0.01,
            "{r:?}"
        );
    }

    /// (session 21) The friction-cone test on analytic cases, each grasped from the top
    /// (approach −z, jaws closing along x) with `heap_like`, and accepted without the test:
    /// a box squeezed across its parallel x faces passes (the squeeze line lies along both
    /// face normals); a trapezoidal prism whose squeezed faces lean 40° from the vertical (a
    /// wedge steeper than the 26.6° cone of μ = 0.5) fails; a slab wider than the open tips,
    /// touched only by the jaw tips on its top face (the contacts lie beyond the tips, the
    /// normals point along the approach), fails.
    #[test]
    fn friction_cone_test_passes_parallel_faces_and_rejects_wedges_and_tip_contacts() {
        let g = crate::model::GripperGeometry::heap_like();
        let cone = FrictionCone {
            friction: 0.5,
            margin: 2f64.to_radians(),
        };
        let run = |m: &ObjectModel, ground: f64, with: bool| {
            let cfg = RegraspConfig {
                friction_cone: with.then_some(cone),
                ..RegraspConfig::default()
            };
            grasp_along(
                m,
                &g,
                &cfg,
                &[Plane::horizontal(ground)],
                &-Vector3::z(),
                &Vector3::y(),
                &m.com(),
            )
        };
        // the box: contacts on the x faces, squeeze line along x
        let (v, t) = synthetic::cuboid(Vector3::new(0.4, 0.35, 0.3));
        let boxed = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
        let free = run(&boxed, -0.3, false).expect("box grasp without the test");
        assert_eq!(free.squeeze_off, None);
        let r = run(&boxed, -0.3, true).expect("box grasp passes the cone test");
        let off = r.squeeze_off.expect("angles recorded");
        assert!(off[0].max(off[1]) < 5f64.to_radians(), "{off:?}");
        // the wedge: x half-width 0.55 at the bottom (z = -0.3), narrowing by tan 40° per m of
        // height to 0.05 at the top (z = +0.3); its x faces' normals lean 40° up from ±x
        let (mut v, t) = synthetic::cuboid(Vector3::new(1.0, 0.35, 0.3));
        let k = 40f64.to_radians().tan();
        for p in &mut v {
            p.x = p.x.signum() * (0.55 - k * (p.z + 0.3)).max(0.05);
        }
        let wedge = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
        let w = run(&wedge, -0.3, false).expect("wedge grasp without the test");
        assert!(w.jaw_gaps.iter().all(|&d| d <= 0.06), "{w:?}");
        assert_eq!(
            run(&wedge, -0.3, true),
            Err(RegraspFailure::OutsideFrictionCone)
        );
        // a steeper cone (μ = 1, 45°) accepts the 40° wedge: the test measures the lean
        let wide = RegraspConfig {
            friction_cone: Some(FrictionCone {
                friction: 1.0,
                margin: 0.0,
            }),
            ..RegraspConfig::default()
        };
        let r = grasp_along(
            &wedge,
            &g,
            &wide,
            &[Plane::horizontal(-0.3)],
            &-Vector3::z(),
            &Vector3::y(),
            &wedge.com(),
        )
        .expect("the 40 deg wedge inside a 45 deg cone");
        let off = r.squeeze_off.unwrap();
        for a in off {
            assert!((a.to_degrees() - 40.0).abs() < 3.0, "{off:?}");
        }
        // the slab: 3.2 m long, wider than the open tips' span, so the tips close on its top
        let (v, t) = synthetic::cuboid(Vector3::new(1.6, 0.35, 0.2));
        let slab = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
        let s = run(&slab, -0.2, false).expect("slab grasp without the test");
        let tcp = s.grasp.t_object_tcp;
        let tip_z = (0..2)
            .flat_map(|j| g.jaw_parts(j, s.grasp.opening))
            .flatten()
            .map(|q| (tcp * q).z)
            .fold(f64::INFINITY, f64::min);
        assert!(tip_z > 0.18, "the jaws stay above the top face: {tip_z}");
        // both contact normals are the top face's (+z), along the approach
        let normals = crate::geometry::jaw_contact_normals(&g, &tcp, &slab, s.grasp.opening, 0.1);
        for n in normals {
            let n = n.expect("a contact normal");
            assert!(n.z > 0.99, "{n:?}");
        }
        assert_eq!(
            run(&slab, -0.2, true),
            Err(RegraspFailure::OutsideFrictionCone)
        );
    }

    #[test]
    fn friction_cone_config_is_validated() {
        let bad = |c: FrictionCone| {
            RegraspConfig {
                friction_cone: Some(c),
                ..RegraspConfig::default()
            }
            .validate()
            .is_err()
        };
        assert!(bad(FrictionCone {
            friction: 0.0,
            margin: 0.0
        }));
        assert!(bad(FrictionCone {
            friction: 0.5,
            margin: 0.5
        }));
        assert!(bad(FrictionCone {
            friction: f64::NAN,
            margin: 0.0
        }));
        assert!(!bad(FrictionCone {
            friction: 0.5,
            margin: 0.1
        }));
        // squeeze angles of a tilted pair: contacts offset along z by tan 30° per m across
        let a = squeeze_angles(
            [
                Point3::new(-0.5, 0.0, 0.0),
                Point3::new(0.5, 0.0, 30f64.to_radians().tan()),
            ],
            [-Vector3::x(), Vector3::x()],
        )
        .unwrap();
        assert!(
            (a[0].to_degrees() - 30.0).abs() < 1e-3 && (a[1].to_degrees() - 30.0).abs() < 1e-3,
            "{a:?}"
        );
        assert!(squeeze_angles([Point3::origin(); 2], [Vector3::x(), -Vector3::x()]).is_none());
    }

    #[test]
    fn identical_planes_need_no_flip() {
        let m = unit_box();
        let t0 = Isometry3::translation(0.0, 0.0, 0.3);
        let t1 = Isometry3::new(Vector3::new(2.0, 1.0, 0.3), Vector3::z() * 0.7);
        let out = reorientation_grasp(
            &m,
            &t0,
            0.0,
            &t1,
            0.0,
            &crate::model::GripperGeometry::heap_like(),
            &RegraspConfig::default(),
        )
        .unwrap();
        assert!(out.candidates.is_empty());
        assert_eq!(out.failure, Some(RegraspFailure::NoFlipNeeded));
    }

    #[test]
    fn translation_until_contact_matches_box_geometry() {
        // closed gripper pointing down (tcp z = -world z, x = world x), jaw tips 1.3 m
        // ahead of the tcp; box [-0.5,0.5]x[-0.35,0.35]x[-0.3,0.3]
        let m = unit_box();
        let g = crate::model::GripperGeometry::heap_like();
        let shapes = GripperShapes::new(&g, 0.0).unwrap();
        let rot = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI);
        let none = Obstacles::from_planes(&[]);
        let above = Isometry3::from_parts(Translation3::new(0.0, 0.0, 1.7), rot);
        // down: the tips (1.3 m ahead, at z = 0.4) touch the top face after 0.1 m
        let down = translate_until_contact(&shapes, &above, &-Vector3::z(), &m, &none, 2.0);
        assert!((down - 0.1).abs() < 1e-3, "{down}");
        // up: nothing in the way
        let up = translate_until_contact(&shapes, &above, &Vector3::z(), &m, &none, 2.0);
        assert_eq!(up, 2.0);
        // a roof at z = 2.2 stops the palm (0.4 m behind the tcp: its top is at z = 2.1)
        let roof = Plane {
            normal: -Vector3::z_axis(),
            offset: -2.2,
        };
        let obs = Obstacles::from_planes(&[roof]);
        let up = translate_until_contact(&shapes, &above, &Vector3::z(), &m, &obs, 2.0);
        assert!((up - 0.1).abs() < 1e-9, "{up}");
        // sideways (+x) with the tips below the top face: the tip quad reaches x = 0.181 at
        // z = 0.3, so it meets the box's top edge (x = -0.5) after 2 - 0.5 - 0.181 m
        let beside = Isometry3::from_parts(Translation3::new(-2.0, 0.0, 1.5), rot);
        let side = translate_until_contact(&shapes, &beside, &Vector3::x(), &m, &none, 3.0);
        let x_tip = 0.43 + (0.11 - 0.43) * (0.35 / 0.45);
        assert!((side - (2.0 - 0.5 - x_tip)).abs() < 2e-3, "{side}");
    }
}
