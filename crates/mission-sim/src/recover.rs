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
//! start may only leave it), the gripper clear of the
//! ground plane and of the mapped points (the robot's map, never the simulator's truth). A
//! TCP close to the ground is first lifted straight up. It is executed with the arm's force
//! limit and the physics guard ([`crate::carry::execute_guarded`]).

use icp_slam::PointTree;
use nalgebra::{Isometry3, Point3, Translation3, Vector3};

use crate::carry::{CarryCheck, execute_guarded, move_guarded};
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
}

impl ParkRecovery {
    /// Recovery to `q_park` with the default limits: joint step 0.05, clearance 0.1 m,
    /// lift of 0.5 m when the gripper is less than 1 m above the ground.
    pub fn to(q_park: Vec<f64>) -> Self {
        ParkRecovery {
            q_park,
            step: 0.05,
            clearance: 0.1,
            lift_below: 1.0,
            lift: 0.5,
        }
    }
}

/// What the park move must keep clear of, as the robot knows it.
pub struct ParkScene<'a> {
    /// Points of the gripper in the TCP frame.
    pub gripper_tcp: &'a [Point3<f64>],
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
/// point; a gripper inside it at the start may only get out), ground clearance (a gripper point closer than `rec.clearance` to the ground may
/// not go lower) and the mapped obstacles (`scene.obstacles` farther than `rec.clearance`
/// from the gripper at the start must stay so). The rig's joints are not changed.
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
    let q0 = rig.q.clone();
    let start = rig.tcp_pose().unwrap_or_else(|_| Isometry3::identity());
    let fail = |sample: usize, t: Isometry3<f64>, reason: String| MotionFailure {
        sample,
        t_world_tcp: t,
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
    let target = park_target(rig, rec);
    let span = q0
        .iter()
        .zip(&target)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let n = ((span / rec.step.max(1e-3)).ceil() as usize).max(1);
    let (normal, offset) = scene.ground;
    let height = |q: &Point3<f64>| normal.dot(&q.coords) - offset;
    // obstacle points already within the clearance of the gripper at the start are not
    // what the move would run into
    let near_start = |o: &Point3<f64>| {
        scene
            .gripper_tcp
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
    let yaw_axis = rig.arm.yaw_origin();
    let mut tcp = Vec::with_capacity(n + 1);
    let mut qs = Vec::with_capacity(n + 1);
    let mut prev_low = f64::INFINITY;
    let mut prev_depth = 0.0_f64;
    let mut result = Ok(());
    for k in 0..=n {
        let f = k as f64 / n as f64;
        let q: Vec<f64> = q0
            .iter()
            .zip(&target)
            .map(|(a, b)| a + f * (b - a))
            .collect();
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
        let pts = tcp_and_gripper_at(&t, scene.gripper_tcp);
        // how deep the gripper is in the keep-out cylinder: a gripper already inside at the
        // start (a stage may end there) may leave it, but no sample may go deeper
        let depth = pts
            .iter()
            .map(|w| {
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
            && let Some(d) = pts
                .iter()
                .map(|w| tree.nearest(w).1.sqrt())
                .find(|&d| d < rec.clearance)
        {
            result = Err(fail(k, t, format!("gripper {d:.2} m from a mapped point")));
            break;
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
    Ok(Motion { tcp, q: qs, length })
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
        let Some(rec) = self.robot.motion.recovery.clone() else {
            return Err("no park configuration".into());
        };
        let gripper = gripper_points(&self.world.gripper_body.boxes);
        let ground = (self.robot.ground.normal, self.robot.ground.offset);
        let here = self.robot.rig.tcp_pose().map_err(|e| e.to_string())?;
        let low = tcp_and_gripper_at(&here, &gripper)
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
                        .unwrap_or_else(|e| e.clone())
                );
            }
        }
        // the map points near the arm's path only (the move spans a few metres)
        let from = self.robot.rig.tcp_pose().map_err(|e| e.to_string())?;
        let reach = (from.translation.vector.xy().norm() + 8.0).max(10.0);
        let obstacles: Vec<Point3<f64>> = self
            .robot
            .map
            .iter()
            .filter(|q| q.coords.xy().norm() < reach)
            .copied()
            .collect();
        let scene = ParkScene {
            gripper_tcp: &gripper,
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
        first: String,
    ) -> Result<(), String> {
        let Some(rec) = self.robot.motion.recovery.clone() else {
            return Err(first);
        };
        if distance_to_park(&self.robot.rig, &rec) < 1e-3 {
            return Err(first);
        }
        self.park().map_err(|e| format!("{first}; {e}"))?;
        self.transfer_from_here(goal)
            .map_err(|e| format!("{e} (from the park pose; before parking: {first})"))
    }
}
