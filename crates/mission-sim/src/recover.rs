//! Arm recovery: a collision-checked joint-space move back to a known park configuration.
//!
//! Every planned path starts at the arm's current joints. A stage that fails half-way (a
//! spin scan with no reachable pose, a set-down that cannot reach its release pose, a pick
//! whose lift ended close to the cabin) can leave the arm where no later path can start:
//! the vertical lift every transfer begins with needs a joint beyond its limit (wall
//! mission, seed 3, session 14: TCP at r 3.15 m, z 2.15 m, `boom` beyond its limits for
//! every later path). The robot's way out is a move in joint space, not along a TCP path:
//! from any joint vector within the limits, the straight line in joint space to the park
//! configuration stays within the limits (the limits are a box), so it needs no IK.
//!
//! [`ParkRecovery`] (in [`MotionParams::recovery`], default off) makes
//! [`Ctx::transfer`] do that when a transfer from the current pose fails: park once, then
//! plan the transfer again from the park pose. The park move is checked before anything
//! moves ([`park_path`]): every sample within the joint limits, the joint step bounded, the
//! TCP and the gripper outside the cabin/leg keep-out cylinder (one that is inside at the
//! start may only leave it), the gripper (and a held stone, [`Ctx::transfer_holding`]) clear
//! of the ground plane and of the mapped points (the robot's map, never the simulator's
//! truth), and the boom, stick and rotator clear of the mapped points
//! ([`ParkRecovery::check_arm`]). A
//! TCP close to the ground is first lifted straight up. It is executed with the arm's force
//! limit and the physics guard ([`crate::carry::execute_guarded`]).

use icp_slam::PointTree;
use nalgebra::{Isometry3, Point3, Translation3, Vector3};

use crate::carry::{CarryCheck, execute_guarded, move_guarded};
use crate::error::MoveError;
use crate::field::{Ctx, trace_enabled};
use crate::heap_motion::{HeapRig, Motion, MotionFailure, MotionParams};
use crate::sensors::corner_bounds;

/// The park configuration and the limits of the move there ([`MotionParams::recovery`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ParkRecovery {
    /// Park joint vector (full model coordinates). The cabin yaw and the jaw of the current
    /// joints are kept: the park pose is in front of the cabin wherever it points.
    pub q_park: Vec<f64>,
    /// Largest change of a joint between two samples of the park move, rad or m.
    pub step: f64,
    /// Smallest distance of the gripper from a mapped point or the ground plane during the
    /// park move, m. Mapped points already this close at the start are not counted (the
    /// stone just let go, the neighbours of a failed grasp).
    pub clearance: f64,
    /// A gripper lower than this above the ground plane is first lifted straight up, m.
    pub lift_below: f64,
    /// Height of that lift, m.
    pub lift: f64,
    /// Also keep the arm's links (boom, stick, telescope, rotator: heap-model's URDF
    /// collision boxes, inflated by `clearance`) clear of the mapped points along the park
    /// move; points the machine already touches at the start are not counted. Off = the
    /// gripper (and a held stone) only, as in session 15.
    pub check_arm: bool,
    /// When the straight joint-space line to the park configuration fails a check, try
    /// "boom first": the boom alone turned by this much (rad) in the direction that raises
    /// the TCP, then the straight line; 0 = the straight line only (session 15).
    pub boom_raise: f64,
    /// When the straight line and boom first both fail, search further via poses (session
    /// 17, [`park_vias`]): the telescope retracted first, retracted and then the boom raised,
    /// the boom raised twice as far, the stick first, and raised then turned to another cabin
    /// yaw (±0.35, ±0.7 rad) with the park pose at that yaw. Off = straight line and boom
    /// first only (session 16).
    pub via_search: bool,
}

impl ParkRecovery {
    /// Recovery to `q_park` with the default limits: joint step 0.05, clearance 0.1 m,
    /// lift of 0.5 m when the gripper is less than 1 m above the ground, the arm's links
    /// checked against the map, boom first (0.3 rad) when the straight line fails, then the
    /// via search ([`ParkRecovery::via_search`]).
    pub fn to(q_park: Vec<f64>) -> Self {
        ParkRecovery {
            q_park,
            step: 0.05,
            clearance: 0.1,
            lift_below: 1.0,
            lift: 0.5,
            check_arm: true,
            boom_raise: 0.3,
            via_search: true,
        }
    }
}

/// What the park move must keep clear of, as the robot knows it.
pub struct ParkScene<'a> {
    /// Points of the gripper in the TCP frame.
    pub gripper_tcp: &'a [Point3<f64>],
    /// Points of the held stone's model in the TCP frame, as the robot believes it holds it
    /// (empty: nothing held). They are checked like the gripper's points.
    pub held_tcp: &'a [Point3<f64>],
    /// Mapped obstacle points, world frame.
    pub obstacles: &'a [Point3<f64>],
    /// Ground plane: unit normal `n` and offset `d` with `n·p = d` on the plane.
    pub ground: (Vector3<f64>, f64),
}

/// Sample points of gripper boxes (8 corners each, TCP frame): a 3 × 3 × 3 lattice of
/// each box's axis-aligned bounds.
pub fn gripper_points(boxes: &[[Point3<f64>; 8]]) -> Vec<Point3<f64>> {
    let mut out = Vec::with_capacity(boxes.len() * 27);
    for b in boxes {
        let (lo, hi) = corner_bounds(b);
        for i in 0..3 {
            for j in 0..3 {
                for k in 0..3 {
                    let f = Vector3::new(i as f64, j as f64, k as f64) * 0.5;
                    out.push(lo + (hi - lo).component_mul(&f));
                }
            }
        }
    }
    out
}

/// The TCP and the `gripper` points (TCP frame) with the TCP at `t`, world frame: what the
/// park checks test against the keep-out, the ground and the map.
fn tcp_and_gripper_at(t: &Isometry3<f64>, gripper: &[Point3<f64>]) -> Vec<Point3<f64>> {
    std::iter::once(Point3::origin())
        .chain(gripper.iter().copied())
        .map(|g| t * g)
        .collect()
}

/// The park configuration for the rig's current joints: `q_park` with the current cabin
/// yaw and jaw.
pub fn park_target(rig: &HeapRig, rec: &ParkRecovery) -> Vec<f64> {
    let mut q = rec.q_park.clone();
    let yaw = rig.arm.arm_coords[0];
    for c in [yaw, rig.arm.jaw_coord] {
        if let (Some(t), Some(v)) = (q.get_mut(c), rig.q.get(c)) {
            *t = *v;
        }
    }
    q
}

/// Largest joint difference between the current joints and the park configuration.
pub fn distance_to_park(rig: &HeapRig, rec: &ParkRecovery) -> f64 {
    let target = park_target(rig, rec);
    rig.q
        .iter()
        .zip(&target)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

/// Plans the joint-space move from the rig's current joints to the park configuration and
/// checks every sample: joint limits, keep-out cylinder (`p`, for the TCP and every gripper
/// and held-stone point; one inside it at the start may only get out), ground clearance (a
/// gripper or held-stone point closer than `rec.clearance` to the ground may not go lower),
/// the mapped obstacles (`scene.obstacles` farther than `rec.clearance` from the gripper
/// and the held stone at the start must stay so) and, with `rec.check_arm`, the arm's
/// links (heap-model's collision boxes inflated by `rec.clearance` may not reach a mapped
/// point they did not touch at the start). The rig's joints are not changed.
///
/// # Errors
/// A [`MotionFailure`] naming the first failing sample: a park vector of the wrong length,
/// a joint beyond its limits, the keep-out, the ground or an obstacle.
pub fn park_path(
    rig: &mut HeapRig,
    rec: &ParkRecovery,
    p: &MotionParams,
    scene: &ParkScene<'_>,
) -> Result<Motion, MotionFailure> {
    let target = park_target(rig, rec);
    let direct = checked_joint_path(rig, rec, p, scene, std::slice::from_ref(&target));
    let Err(first) = direct else {
        return direct;
    };
    let mut reason = first.reason.clone();
    if let Some((rise, via)) = boom_first_via(rig, rec) {
        match checked_joint_path(rig, rec, p, scene, &[via, target]) {
            Ok(m) => return Ok(m),
            Err(f) => {
                reason = format!(
                    "{reason}; boom first (TCP up {rise:.2} m): sample {}: {}",
                    f.sample, f.reason
                );
            }
        }
    }
    if rec.via_search {
        let mut tried = 0;
        for (name, legs) in park_vias(rig, rec) {
            tried += 1;
            match checked_joint_path(rig, rec, p, scene, &legs) {
                Ok(m) => {
                    if trace_enabled() {
                        eprintln!("[trace] park move: via search: {name} ({reason})");
                    }
                    return Ok(m);
                }
                Err(f) if tried <= 2 => {
                    reason = format!("{reason}; {name}: sample {}: {}", f.sample, f.reason);
                }
                Err(_) => {}
            }
        }
        reason = format!("{reason}; {tried} via paths tried, none clear");
    }
    Err(MotionFailure { reason, ..first })
}

/// The via paths of [`ParkRecovery::via_search`], in the order they are tried: each a name
/// and the joint vectors to pass through, the last one a park configuration (the current
/// cabin yaw's, or another yaw's for the turned paths). Joints are clamped to their limits;
/// a path whose vias do not move a joint is left out. The rig's joints are not changed.
pub fn park_vias(rig: &mut HeapRig, rec: &ParkRecovery) -> Vec<(String, Vec<Vec<f64>>)> {
    let q0 = rig.q.clone();
    if rec.q_park.len() != q0.len() {
        return Vec::new();
    }
    let target = park_target(rig, rec);
    let [yaw, boom, stick, tele, ..] = rig.arm.arm_coords;
    let (lo, hi) = (rig.model.lower_limits(), rig.model.upper_limits());
    let clamp = |q: &mut Vec<f64>| {
        for (i, v) in q.iter_mut().enumerate() {
            if let (Some(l), Some(h)) = (lo.get(i), hi.get(i)) {
                *v = v.clamp(*l, *h);
            }
        }
    };
    let with = |base: &[f64], sets: &[(usize, f64)]| {
        let mut q = base.to_vec();
        for &(i, v) in sets {
            if let Some(x) = q.get_mut(i) {
                *x = v;
            }
        }
        clamp(&mut q);
        q
    };
    let at = |q: &[f64], i: usize| q.get(i).copied().unwrap_or(0.0);
    // the boom direction that raises the TCP (boom_first_via's choice), else +1
    let up = match boom_first_via(
        rig,
        &ParkRecovery {
            boom_raise: rec.boom_raise.max(0.3),
            ..rec.clone()
        },
    ) {
        Some((_, v)) if at(&v, boom) < at(&q0, boom) => -1.0,
        _ => 1.0,
    };
    let raise = rec.boom_raise.max(0.3);
    let retracted = with(&q0, &[(tele, at(&target, tele))]);
    let raised_of = |q: &[f64], by: f64| with(q, &[(boom, at(q, boom) + up * by)]);
    let mut out: Vec<(String, Vec<Vec<f64>>)> = vec![
        (
            "telescope first".into(),
            vec![retracted.clone(), target.clone()],
        ),
        (
            "telescope, then boom up".into(),
            vec![
                retracted.clone(),
                raised_of(&retracted, raise),
                target.clone(),
            ],
        ),
        (
            "boom up twice as far".into(),
            vec![raised_of(&q0, 2.0 * raise), target.clone()],
        ),
        (
            "stick first".into(),
            vec![with(&q0, &[(stick, at(&target, stick))]), target.clone()],
        ),
    ];
    let raised = raised_of(&retracted, raise);
    for dy in [0.35, -0.35, 0.7, -0.7] {
        let y = at(&q0, yaw) + dy;
        let turned = with(&raised, &[(yaw, y)]);
        let park_there = with(&target, &[(yaw, y)]);
        out.push((
            format!("up and turned {dy:+.2} rad"),
            vec![retracted.clone(), raised.clone(), turned, park_there],
        ));
    }
    // drop vias that equal the joints before them (a joint already at its limit or value)
    for (_, legs) in &mut out {
        let mut prev = q0.clone();
        legs.retain(|q| {
            let moved = q.iter().zip(&prev).any(|(a, b)| (a - b).abs() > 1e-9);
            if moved {
                prev = q.clone();
            }
            moved
        });
    }
    out.retain(|(_, legs)| !legs.is_empty());
    out
}

/// The via configuration of [`park_path`]'s "boom first" path: the rig's current joints
/// with the boom alone turned by `rec.boom_raise` (within its limits) in the direction that
/// raises the TCP more, and how far the TCP rises (m). `None` when `boom_raise` is not
/// positive, the park vector has the wrong length, or neither direction raises the TCP by
/// more than 5 cm. The rig's joints are not changed.
pub fn boom_first_via(rig: &mut HeapRig, rec: &ParkRecovery) -> Option<(f64, Vec<f64>)> {
    if rec.boom_raise <= 0.0 || rec.q_park.len() != rig.q.len() {
        return None;
    }
    let boom = rig.arm.arm_coords[1];
    let q0 = rig.q.clone();
    let z_at = |rig: &mut HeapRig, q: &[f64]| {
        rig.q = q.to_vec();
        rig.tcp_pose().map(|t| t.translation.z).unwrap_or(f64::NAN)
    };
    let (lo, hi) = (rig.model.lower_limits(), rig.model.upper_limits());
    let mut best: Option<(f64, Vec<f64>)> = None;
    for sign in [1.0, -1.0] {
        let mut q = q0.clone();
        let (l, h) = (lo.get(boom).copied(), hi.get(boom).copied());
        let (Some(l), Some(h), Some(b)) = (l, h, q.get_mut(boom)) else {
            continue;
        };
        *b = (*b + sign * rec.boom_raise).clamp(l, h);
        let z = z_at(rig, &q);
        if z.is_finite() && best.as_ref().is_none_or(|(bz, _)| z > *bz) {
            best = Some((z, q));
        }
    }
    let z0 = z_at(rig, &q0);
    rig.q = q0;
    best.filter(|(z, _)| *z > z0 + 0.05)
        .map(|(z, q)| (z - z0, q))
}

/// The joint-space polyline from the rig's current joints through `legs` (full joint
/// vectors), sampled with joint steps of at most `rec.step` and checked as [`park_path`]
/// describes. The rig's joints are not changed.
///
/// # Errors
/// As [`park_path`].
pub fn checked_joint_path(
    rig: &mut HeapRig,
    rec: &ParkRecovery,
    p: &MotionParams,
    scene: &ParkScene<'_>,
    legs: &[Vec<f64>],
) -> Result<Motion, MotionFailure> {
    let q0 = rig.q.clone();
    let start = rig.tcp_pose().unwrap_or_else(|_| Isometry3::identity());
    let base = rig.t_world_base();
    let fail = |sample: usize, t: Isometry3<f64>, reason: String| MotionFailure {
        sample,
        t_world_tcp: t,
        p_base_tcp: if base == Isometry3::identity() {
            t.translation.vector
        } else {
            (base.inverse() * t).translation.vector
        },
        reason,
    };
    if rec.q_park.len() != q0.len() {
        return Err(fail(
            0,
            start,
            format!(
                "park configuration has {} coordinates, the model {}",
                rec.q_park.len(),
                q0.len()
            ),
        ));
    }
    // the samples: the start, then every leg in joint steps of at most `rec.step`
    let mut samples = vec![q0.clone()];
    for leg in legs {
        let from = samples.last().cloned().unwrap_or_else(|| q0.clone());
        let span = from
            .iter()
            .zip(leg)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let n = ((span / rec.step.max(1e-3)).ceil() as usize).max(1);
        samples.extend((1..=n).map(|k| {
            let f = k as f64 / n as f64;
            from.iter()
                .zip(leg)
                .map(|(a, b)| a + f * (b - a))
                .collect::<Vec<f64>>()
        }));
    }
    let n = samples.len() - 1;
    let (normal, offset) = scene.ground;
    let height = |q: &Point3<f64>| normal.dot(&q.coords) - offset;
    // obstacle points already within the clearance of the gripper at the start are not
    // what the move would run into
    let carried: Vec<Point3<f64>> = scene
        .gripper_tcp
        .iter()
        .chain(scene.held_tcp)
        .copied()
        .collect();
    let near_start = |o: &Point3<f64>| {
        carried
            .iter()
            .any(|g| (start * g - o).norm() < rec.clearance)
    };
    let kept: Vec<Point3<f64>> = scene
        .obstacles
        .iter()
        .filter(|o| !near_start(o))
        .copied()
        .collect();
    let tree = if kept.is_empty() || rec.clearance <= 0.0 {
        None
    } else {
        PointTree::new(&kept).ok()
    };
    // the arm's links: mapped points the machine (inflated by the clearance) does not touch
    // at the start; the chassis and the cabin do not move (the yaw is kept), so what they
    // touch is dropped here
    let arm_kept: Vec<Point3<f64>> = if rec.check_arm && rec.clearance > 0.0 {
        match rig.self_filter(rec.clearance) {
            Ok(sf) => scene
                .obstacles
                .iter()
                .filter(|o| !sf.is_on_machine(o))
                .copied()
                .collect(),
            Err(e) => return Err(fail(0, start, format!("arm geometry: {e}"))),
        }
    } else {
        Vec::new()
    };
    // the keep-out cylinder stands on the base: the depth is taken in the base frame
    let yaw_axis = rig.arm.yaw_origin();
    let mut tcp = Vec::with_capacity(n + 1);
    let mut qs = Vec::with_capacity(n + 1);
    let mut prev_low = f64::INFINITY;
    let mut prev_depth = 0.0_f64;
    let mut result = Ok(());
    for (k, q) in samples.into_iter().enumerate() {
        if !rig.model.within_limits(&q, 1e-9) {
            result = Err(fail(k, start, "a joint beyond its limits".into()));
            break;
        }
        rig.q = q.clone();
        let t = match rig.tcp_pose() {
            Ok(t) => t,
            Err(e) => {
                result = Err(fail(k, start, e.to_string()));
                break;
            }
        };
        let pts = tcp_and_gripper_at(&t, &carried);
        // how deep the gripper is in the keep-out cylinder: a gripper already inside at the
        // start (a stage may end there) may leave it, but no sample may go deeper
        let depth = pts
            .iter()
            .map(|w| {
                let w = rig.point_to_base(w);
                let r = ((w.x - yaw_axis.x).powi(2) + (w.y - yaw_axis.y).powi(2)).sqrt();
                (p.keep_out_radius - r).min(p.keep_out_top - w.z)
            })
            .fold(f64::NEG_INFINITY, f64::max);
        if k == 0 {
            prev_depth = depth.max(0.0);
        } else if depth > 0.0 && depth > prev_depth + 1e-6 {
            result = Err(fail(
                k,
                t,
                format!(
                    "gripper {depth:.2} m inside the keep-out (radius {:.2} m, top {:.2} m) and going deeper",
                    p.keep_out_radius, p.keep_out_top
                ),
            ));
            break;
        } else {
            prev_depth = depth.max(0.0);
        }
        let low = pts.iter().map(height).fold(f64::INFINITY, f64::min);
        if low < rec.clearance && low < prev_low - 1e-3 {
            result = Err(fail(
                k,
                t,
                format!("gripper {low:.2} m above the ground plane and going lower"),
            ));
            break;
        }
        prev_low = low;
        if let Some(tree) = &tree
            && let Some((i, d)) = pts
                .iter()
                .map(|w| {
                    let (i, d2) = tree.nearest(w);
                    (i, d2.sqrt())
                })
                .find(|&(_, d)| d < rec.clearance)
        {
            let at = kept
                .get(i)
                .map(|o| format!(" at ({:.2}, {:.2}, {:.2})", o.x, o.y, o.z))
                .unwrap_or_default();
            result = Err(fail(
                k,
                t,
                format!("gripper {d:.2} m from a mapped point{at}"),
            ));
            break;
        }
        if !arm_kept.is_empty() {
            let hit = match rig.self_filter(rec.clearance) {
                Ok(sf) => arm_kept.iter().find(|o| sf.is_on_machine(o)).copied(),
                Err(e) => {
                    result = Err(fail(k, t, format!("arm geometry: {e}")));
                    break;
                }
            };
            if let Some(o) = hit {
                result = Err(fail(
                    k,
                    t,
                    format!(
                        "arm within {:.2} m of a mapped point at ({:.2}, {:.2}, {:.2})",
                        rec.clearance, o.x, o.y, o.z
                    ),
                ));
                break;
            }
        }
        tcp.push(t);
        qs.push(q);
    }
    rig.q = q0;
    result?;
    let length = tcp
        .windows(2)
        .map(|w| (w[1].translation.vector - w[0].translation.vector).norm())
        .sum();
    Ok(Motion {
        tcp,
        q: qs,
        length,
        t_world_base: base,
    })
}

impl Ctx<'_> {
    /// Brings the arm to the park configuration of `self.robot.motion.recovery`: a gripper
    /// lower than `lift_below` above the ground is first lifted straight up by `lift` (if
    /// that path is reachable), then the joint-space move of [`park_path`] against the
    /// robot's map and ground plane, executed with the arm's force limit and the physics
    /// guard.
    ///
    /// # Errors
    /// No recovery configured, the park move fails a check (nothing moved then, apart from
    /// the lift), or the arm stopped on the way (the joints reached are kept).
    pub fn park(&mut self) -> Result<(), String> {
        self.park_holding(&[])
    }

    /// [`Ctx::park`] with a held stone: `held_tcp` are its model points in the TCP frame
    /// (the robot's belief), checked like the gripper's against the keep-out, the ground
    /// and the map.
    ///
    /// # Errors
    /// As [`Ctx::park`].
    pub fn park_holding(&mut self, held_tcp: &[Point3<f64>]) -> Result<(), String> {
        let Some(rec) = self.robot.motion.recovery.clone() else {
            return Err("no park configuration".into());
        };
        let gripper = gripper_points(&self.world.gripper_body.boxes);
        let ground = (self.robot.ground.normal, self.robot.ground.offset);
        let here = self.robot.rig.tcp_pose().map_err(|e| e.to_string())?;
        let carried: Vec<Point3<f64>> = gripper.iter().chain(held_tcp).copied().collect();
        let low = tcp_and_gripper_at(&here, &carried)
            .iter()
            .map(|w| ground.0.dot(&w.coords) - ground.1)
            .fold(f64::INFINITY, f64::min);
        let check = CarryCheck::default();
        if low < rec.lift_below {
            let up = Isometry3::from_parts(
                Translation3::from(here.translation.vector + Vector3::z() * rec.lift),
                here.rotation,
            );
            let lifted = move_guarded(self, &[here, up], &check);
            if trace_enabled() {
                eprintln!(
                    "[trace] park: gripper {low:.2} m above the ground, lift {:.2} m: {}",
                    rec.lift,
                    lifted
                        .as_ref()
                        .map(|_| "done".to_string())
                        .unwrap_or_else(|e| e.to_string())
                );
            }
        }
        // the map points near the arm's path only (the move spans a few metres)
        let from = self.robot.rig.tcp_pose().map_err(|e| e.to_string())?;
        // distances about the base's z axis (through its origin)
        let rig = &self.robot.rig;
        let radius = |p: &Point3<f64>| rig.point_to_base(p).coords.xy().norm();
        let reach = (radius(&Point3::from(from.translation.vector)) + 8.0).max(10.0);
        let obstacles: Vec<Point3<f64>> = self
            .robot
            .map
            .iter()
            .filter(|q| radius(q) < reach)
            .copied()
            .collect();
        let scene = ParkScene {
            gripper_tcp: &gripper,
            held_tcp,
            obstacles: &obstacles,
            ground,
        };
        let motion =
            park_path(&mut self.robot.rig, &rec, &self.robot.motion, &scene).map_err(|f| {
                let why = format!("park move: {f}");
                if trace_enabled() {
                    eprintln!("[trace] {why}");
                }
                why
            })?;
        let run = execute_guarded(self.world, &motion, &check).map_err(|e| e.to_string())?;
        if let Some(q) = run.executed.checked_sub(1).and_then(|k| motion.q.get(k)) {
            self.robot.rig.q = q.clone();
        }
        if let Some(why) = run.stalled {
            return Err(format!("park move stopped: {why}"));
        }
        let to = self.robot.rig.tcp_pose().map_err(|e| e.to_string())?;
        // r and z about the base (the rig's base frame)
        let (from, to) = (self.robot.rig.to_base(&from), self.robot.rig.to_base(&to));
        let msg = format!(
            "arm parked: TCP from r {:.2} m z {:.2} m to r {:.2} m z {:.2} m ({} joint-space samples)",
            from.translation.vector.xy().norm(),
            from.translation.z,
            to.translation.vector.xy().norm(),
            to.translation.z,
            motion.q.len()
        );
        if trace_enabled() {
            eprintln!("[trace] {msg}");
        }
        self.progress.note(&msg);
        Ok(())
    }

    /// [`Ctx::transfer`]'s recovery: after the transfer from the current pose failed with
    /// `first`, park (unless already parked) and plan the transfer once more from there.
    ///
    /// # Errors
    /// Already at the park configuration (`first` is returned), the park move failed, or
    /// the transfer from the park pose failed too.
    pub fn transfer_after_park(
        &mut self,
        goal: &Isometry3<f64>,
        first: MoveError,
    ) -> Result<(), MoveError> {
        self.transfer_after_park_holding(goal, first, &[])
    }

    /// [`Ctx::transfer`] while holding a stone whose model points in the TCP frame are
    /// `held_tcp` (the robot's belief): the park move of the recovery checks them too
    /// ([`Ctx::park_holding`]). With an empty `held_tcp` it is [`Ctx::transfer`].
    ///
    /// # Errors
    /// As [`Ctx::transfer`].
    pub fn transfer_holding(
        &mut self,
        goal: &Isometry3<f64>,
        held_tcp: &[Point3<f64>],
    ) -> Result<(), MoveError> {
        match self.transfer_from_here(goal) {
            Err(e) if e.is_unreachable() && self.robot.motion.recovery.is_some() => {
                self.transfer_after_park_holding(goal, e, held_tcp)
            }
            r => r,
        }
    }

    /// [`Ctx::transfer_after_park`] with a held stone (`held_tcp`, TCP frame).
    ///
    /// # Errors
    /// As [`Ctx::transfer_after_park`].
    pub fn transfer_after_park_holding(
        &mut self,
        goal: &Isometry3<f64>,
        first: MoveError,
        held_tcp: &[Point3<f64>],
    ) -> Result<(), MoveError> {
        let Some(rec) = self.robot.motion.recovery.clone() else {
            return Err(first);
        };
        if distance_to_park(&self.robot.rig, &rec) < 1e-3 {
            return Err(first);
        }
        self.after_park_holding(first, held_tcp, |ctx| ctx.transfer_from_here(goal))
    }

    /// Parks holding a stone (`held_tcp`, TCP frame; [`Ctx::park_holding`]) after the motion
    /// that failed with `first`, then runs `again` from the park pose; either error names
    /// `first`.
    ///
    /// # Errors
    /// The park move failed (`first`'s kind, the park's reason added to its message), or
    /// `again` failed from the park pose (its kind, `first` added to its message).
    pub fn after_park_holding<T>(
        &mut self,
        first: MoveError,
        held_tcp: &[Point3<f64>],
        again: impl FnOnce(&mut Self) -> Result<T, MoveError>,
    ) -> Result<T, MoveError> {
        if let Err(e) = self.park_holding(held_tcp) {
            return Err(first.map_message(|m| format!("{m}; {e}")));
        }
        again(self).map_err(|e| {
            e.map_message(|m| format!("{m} (from the park pose; before parking: {first})"))
        })
    }
}
