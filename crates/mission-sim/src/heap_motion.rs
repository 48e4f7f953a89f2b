//! HEAP in the loop: heap-model kinematics and IK along Hermite-spline TCP paths through
//! waypoints (§4.5.1), driving a kinematic gripper body in the [`Site`].
//!
//! A path is planned as TCP waypoints (start, a point above it along the ground normal, a
//! transport point high above the structure, a point above the goal, the goal), interpolated
//! by cubic Hermite splines on the positions (tangents vertical at start and goal, so the
//! gripper leaves and arrives perpendicular to the ground) and slerp on the rotations. Every
//! sample is solved by IK, warm-started from the previous sample; a sample that cannot be
//! reached, needs a joint jump, or brings the TCP into the cabin/leg keep-out cylinder is
//! reported as a [`MotionFailure`] — nothing is ever teleported.

use heap_model::{Data, HeapArm, IkConfig, LidarMounts, Model, forward_kinematics, solve_ik};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rapier3d_f64::prelude::RigidBodyHandle;

use grasp2jaw::Gripper;

use crate::error::{Result, SimError};
use crate::site::Site;

/// Motion parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionParams {
    /// Height of the lift/approach point above start and goal along the ground normal, m.
    pub approach_height: f64,
    /// Minimum TCP height of the transport waypoint, m (above the tallest thing in between).
    pub transport_height: f64,
    /// Spline samples per metre of straight-line distance (at least 4 per segment).
    pub samples_per_m: f64,
    /// Smallest radius (from the yaw axis) of the transport waypoint, m.
    pub transport_min_radius: f64,
    /// Keep-out radius around the cabin yaw axis, m (cabin, legs), below `keep_out_top`.
    pub keep_out_radius: f64,
    /// Height of the keep-out cylinder, m.
    pub keep_out_top: f64,
    /// Largest joint change between consecutive samples, rad or m (no jumps).
    pub max_joint_step: f64,
    /// Arm recovery: when a transfer from the current pose fails, park the arm by a
    /// joint-space move and plan the transfer once more from there
    /// ([`crate::recover`]). `None` (the default): no recovery.
    pub recovery: Option<crate::recover::ParkRecovery>,
    /// (session 19) In [`transfer_waypoints`], the point above the goal carries the tool
    /// straight down (approach −z), as the transport points do, and the goal's own tilt is
    /// taken on in the final descent; `false` (the default): that point keeps the goal's
    /// tilt (sessions 1–18). For goals whose approach is far from vertical (the
    /// reorientation grasp's pre-grasp in the flipping zone), where the tilted tool high
    /// above the goal is at the tool / boom limits.
    pub level_above_goal: bool,
}

impl Default for MotionParams {
    fn default() -> Self {
        MotionParams {
            approach_height: 0.8,
            transport_height: 4.0,
            transport_min_radius: 4.6,
            samples_per_m: 4.0,
            keep_out_radius: 2.2,
            keep_out_top: 2.6,
            max_joint_step: 0.5,
            recovery: None,
            level_above_goal: false,
        }
    }
}

/// Why a path could not be executed.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionFailure {
    /// Index of the failing sample along the path.
    pub sample: usize,
    /// The TCP pose that failed.
    pub t_world_tcp: Isometry3<f64>,
    /// The TCP's position in the base frame of the rig that planned it (equal to
    /// `t_world_tcp`'s for a rig at the origin): the reach terms r and z of the failure's text.
    pub p_base_tcp: Vector3<f64>,
    /// What failed (IK error, keep-out, joint jump).
    pub reason: String,
}

impl std::fmt::Display for MotionFailure {
    /// "sample K at r R m, z Z m: reason", with r the TCP's horizontal distance from the
    /// base axis and z its height, both in the base frame.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let p = self.p_base_tcp;
        write!(
            f,
            "sample {} at r {:.2} m, z {:.2} m: {}",
            self.sample,
            p.xy().norm(),
            p.z,
            self.reason
        )
    }
}

/// A verified joint-space path.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    /// TCP poses along the path.
    pub tcp: Vec<Isometry3<f64>>,
    /// Joint vectors (full model coordinates) of every sample.
    pub q: Vec<Vec<f64>>,
    /// Cartesian path length of the TCP, m.
    pub length: f64,
    /// The base pose the joints were solved at (the planning rig's
    /// [`HeapRig::t_world_base`]; for the robot's rig its belief in its map).
    /// [`crate::field::World::execute`] moves the gripper along `tcp` while that is the true
    /// base pose, and along the true base · FK(`q`) when it is not.
    pub t_world_base: Isometry3<f64>,
}

/// The HEAP model with its IK and current joint state, standing at a base pose in the world.
///
/// The "world" of a rig is the frame its base pose is given in: for the robot's rig
/// ([`crate::field::Robot::rig`]) the robot's map, the base pose being its belief
/// ([`crate::field::Robot::t_map_base`]); for the simulator's machine (inside
/// [`crate::field::World`]) the site, the base pose being the truth.
///
/// heap-model's kinematics work in the base (root) frame. The rig's world-frame queries
/// ([`HeapRig::tcp_pose`], [`HeapRig::lidar_poses`], [`HeapRig::self_filter`],
/// [`HeapRig::ik`], [`HeapRig::reachable`], [`HeapRig::plan`], [`HeapRig::check`],
/// [`HeapRig::yaw_origin`], [`HeapRig::transfer_waypoints`]) go through the base pose
/// [`HeapRig::t_world_base`] (identity by default: the base at the world origin, as in every
/// session before 27; at identity the queries are the base-frame ones, bit for bit).
#[derive(Debug, Clone)]
pub struct HeapRig {
    /// Kinematic model.
    pub model: Model,
    /// Analytic arm description.
    pub arm: HeapArm,
    /// LiDAR mounting frames.
    pub mounts: LidarMounts,
    /// Current joint vector.
    pub q: Vec<f64>,
    data: Data,
    /// The base's pose in the rig's world (see the type's doc).
    t_world_base: Isometry3<f64>,
    /// Its inverse.
    t_base_world: Isometry3<f64>,
    /// Whether the base pose is not the identity (false: no transform is applied at all).
    moved: bool,
}

impl HeapRig {
    /// HEAP from the embedded URDF, base at the world origin, neutral configuration.
    ///
    /// # Errors
    /// If the URDF fails to load (it is embedded, so only after a broken edit).
    pub fn heap() -> Result<Self> {
        let (model, arm) = HeapArm::heap().map_err(heap_err)?;
        let mounts = LidarMounts::heap(&model).map_err(heap_err)?;
        let data = Data::new(&model);
        let q = model.neutral();
        Ok(HeapRig {
            model,
            arm,
            mounts,
            q,
            data,
            t_world_base: Isometry3::identity(),
            t_base_world: Isometry3::identity(),
            moved: false,
        })
    }

    /// The rig with its base at `t_world_base` ([`HeapRig::set_base`]).
    pub fn with_base(mut self, t_world_base: Isometry3<f64>) -> Self {
        self.set_base(t_world_base);
        self
    }

    /// Puts the base at `t_world_base` (joints unchanged): every world-frame query of the rig
    /// goes through this pose from now on.
    pub fn set_base(&mut self, t_world_base: Isometry3<f64>) {
        self.t_world_base = t_world_base;
        self.t_base_world = t_world_base.inverse();
        self.moved = t_world_base != Isometry3::identity();
    }

    /// The base's pose in the world (identity unless [`HeapRig::set_base`] moved it).
    pub fn t_world_base(&self) -> Isometry3<f64> {
        self.t_world_base
    }

    /// A world pose in the base frame.
    pub fn to_base(&self, t_world: &Isometry3<f64>) -> Isometry3<f64> {
        if self.moved {
            self.t_base_world * t_world
        } else {
            *t_world
        }
    }

    /// A base-frame pose in the world.
    pub fn to_world(&self, t_base: &Isometry3<f64>) -> Isometry3<f64> {
        if self.moved {
            self.t_world_base * t_base
        } else {
            *t_base
        }
    }

    /// A world point in the base frame.
    pub fn point_to_base(&self, p: &Point3<f64>) -> Point3<f64> {
        if self.moved {
            self.t_base_world * p
        } else {
            *p
        }
    }

    /// A base-frame point in the world.
    pub fn point_to_world(&self, p: &Point3<f64>) -> Point3<f64> {
        if self.moved {
            self.t_world_base * p
        } else {
            *p
        }
    }

    /// The origin of the cabin's yaw axis in the world (heap-model's
    /// [`HeapArm::yaw_origin`] is in the base frame).
    pub fn yaw_origin(&self) -> Vector3<f64> {
        self.point_to_world(&Point3::from(self.arm.yaw_origin()))
            .coords
    }

    /// The direction of the cabin's yaw axis in the world (the base's z axis).
    pub fn yaw_axis(&self) -> Vector3<f64> {
        if self.moved {
            self.t_world_base.rotation * Vector3::z()
        } else {
            Vector3::z()
        }
    }

    /// The cabin yaw (joint value) that faces the world point `p`: its azimuth about the
    /// yaw axis, in the base frame.
    pub fn yaw_towards(&self, p: &Point3<f64>) -> f64 {
        let o = self.arm.yaw_origin();
        let p = self.point_to_base(p);
        (p.y - o.y).atan2(p.x - o.x)
    }

    /// [`transfer_waypoints`] about this rig's cabin: the ends taken into the base frame, the
    /// swing planned there (about the base's z axis through its origin), the waypoints
    /// returned in the world.
    pub fn transfer_waypoints(
        &self,
        from: &Isometry3<f64>,
        to: &Isometry3<f64>,
        p: &MotionParams,
    ) -> Vec<Isometry3<f64>> {
        if !self.moved {
            return transfer_waypoints(from, to, p);
        }
        transfer_waypoints(&self.to_base(from), &self.to_base(to), p)
            .iter()
            .map(|t| self.to_world(t))
            .collect()
    }

    /// Sets the cabin yaw (arm otherwise unchanged).
    pub fn set_yaw(&mut self, yaw: f64) {
        self.q[self.arm.arm_coords[0]] = yaw;
    }

    /// Poses in the world of [cabin horizontal, cabin vertical, stick] LiDARs at the current
    /// joints.
    ///
    /// # Errors
    /// Forward-kinematics errors (bad joint vector).
    pub fn lidar_poses(&mut self) -> Result<[Isometry3<f64>; 3]> {
        let poses = self.lidar_poses_in_base()?;
        Ok(poses.map(|t| self.to_world(&t)))
    }

    /// [`HeapRig::lidar_poses`] in the base frame.
    ///
    /// # Errors
    /// Forward-kinematics errors (bad joint vector).
    pub fn lidar_poses_in_base(&mut self) -> Result<[Isometry3<f64>; 3]> {
        forward_kinematics(&self.model, &mut self.data, &self.q).map_err(heap_err)?;
        self.mounts.poses(&self.data).map_err(heap_err)
    }

    /// TCP pose in the world at the current joints.
    ///
    /// # Errors
    /// Forward-kinematics errors.
    pub fn tcp_pose(&mut self) -> Result<Isometry3<f64>> {
        let t = self.tcp_pose_in_base()?;
        Ok(self.to_world(&t))
    }

    /// [`HeapRig::tcp_pose`] in the base frame.
    ///
    /// # Errors
    /// Forward-kinematics errors.
    pub fn tcp_pose_in_base(&mut self) -> Result<Isometry3<f64>> {
        forward_kinematics(&self.model, &mut self.data, &self.q).map_err(heap_err)?;
        Ok(self.data.link_poses[self.arm.tcp_frame])
    }

    /// IK for one TCP pose in the world, warm-started from `q_ref` (or the current joints).
    ///
    /// # Errors
    /// The heap-model error (out of reach, joint limit, singular, not converged) as text.
    pub fn ik(
        &mut self,
        t_world_tcp: &Isometry3<f64>,
        q_ref: Option<&[f64]>,
    ) -> std::result::Result<Vec<f64>, String> {
        let t_base_tcp = self.to_base(t_world_tcp);
        self.ik_in_base(&t_base_tcp, q_ref)
    }

    /// [`HeapRig::ik`] for a TCP pose in the base frame.
    ///
    /// # Errors
    /// The heap-model error (out of reach, joint limit, singular, not converged) as text.
    pub fn ik_in_base(
        &mut self,
        t_base_tcp: &Isometry3<f64>,
        q_ref: Option<&[f64]>,
    ) -> std::result::Result<Vec<f64>, String> {
        let qr = q_ref.map(|q| q.to_vec()).unwrap_or_else(|| self.q.clone());
        let cfg = IkConfig {
            pos_tol: 1e-6,
            rot_tol: 1e-6,
            ..IkConfig::default()
        };
        solve_ik(
            &self.model,
            &self.arm,
            &mut self.data,
            t_base_tcp,
            Some(&qr),
            &cfg,
        )
        .map(|s| s.q)
        .map_err(|e| e.to_string())
    }

    /// heap-model's self-filter for the current joints (machine points in scans), for world
    /// points ([`RigSelfFilter`]).
    ///
    /// # Errors
    /// Forward-kinematics errors.
    pub fn self_filter(&mut self, margin: f64) -> Result<RigSelfFilter> {
        forward_kinematics(&self.model, &mut self.data, &self.q).map_err(heap_err)?;
        let inner =
            heap_model::SelfFilter::new(&self.model, &self.data, margin).map_err(heap_err)?;
        Ok(RigSelfFilter {
            inner,
            t_base_world: self.moved.then_some(self.t_base_world),
        })
    }

    /// Whether the TCP pose (world) is reachable (IK succeeds) — the reach port for other
    /// crates.
    pub fn reachable(&mut self, t_world_tcp: &Isometry3<f64>) -> bool {
        self.ik(t_world_tcp, None).is_ok()
    }

    /// Plans a path through `waypoints` (TCP poses) with vertical end tangents, checks every
    /// sample by IK and keep-out, starting from the current joints. On success the rig's
    /// joints are NOT changed (call [`HeapRig::commit`]).
    pub fn plan(
        &mut self,
        waypoints: &[Isometry3<f64>],
        p: &MotionParams,
    ) -> std::result::Result<Motion, MotionFailure> {
        self.check(hermite_path(waypoints, p.samples_per_m), p)
    }

    /// Checks an explicit TCP pose sequence (IK warm-started sample to sample, keep-out,
    /// joint jumps) from the current joints; see [`HeapRig::plan`].
    pub fn check(
        &mut self,
        tcp: Vec<Isometry3<f64>>,
        p: &MotionParams,
    ) -> std::result::Result<Motion, MotionFailure> {
        let mut q_prev = self.q.clone();
        let mut qs = Vec::with_capacity(tcp.len());
        let mut out_tcp: Vec<Isometry3<f64>> = Vec::with_capacity(tcp.len());
        for (i, t) in tcp.iter().enumerate() {
            let p_base_tcp = self.to_base(t).translation.vector;
            let fail = |reason| MotionFailure {
                sample: i,
                t_world_tcp: *t,
                p_base_tcp,
                reason,
            };
            let q = self.reach_sample(t, &q_prev, p).map_err(fail)?;
            if i > 0 {
                let jump = self.joint_jump(&q, &q_prev);
                if jump > p.max_joint_step {
                    // a jump between two samples may only be the sampling (the tool turns
                    // fast over a short stretch): bisect the stretch up to 4 times (16
                    // sub-samples); a jump that stays is a change of IK branch
                    let t_prev = out_tcp.last().copied().unwrap_or(*t);
                    let sub = self.bisect(&t_prev, &q_prev, t, p, 4).map_err(fail)?;
                    for (ts, qs_) in sub {
                        out_tcp.push(ts);
                        qs.push(qs_);
                    }
                    q_prev = qs.last().cloned().unwrap_or(q);
                    continue;
                }
            }
            q_prev = q.clone();
            out_tcp.push(*t);
            qs.push(q);
        }
        let tcp = out_tcp;
        let length = tcp
            .windows(2)
            .map(|w| (w[1].translation.vector - w[0].translation.vector).norm())
            .sum();
        Ok(Motion {
            tcp,
            q: qs,
            length,
            t_world_base: self.t_world_base,
        })
    }

    /// One path sample: the cabin keep-out test of the TCP pose `t` (world; the cylinder
    /// stands on the base), then the IK warm-started at `q_prev`; returns the joints, or why
    /// the sample fails.
    fn reach_sample(
        &mut self,
        t: &Isometry3<f64>,
        q_prev: &[f64],
        p: &MotionParams,
    ) -> std::result::Result<Vec<f64>, String> {
        let t = self.to_base(t);
        let yaw_axis = self.arm.yaw_origin();
        let pos = t.translation.vector;
        let r = ((pos.x - yaw_axis.x).powi(2) + (pos.y - yaw_axis.y).powi(2)).sqrt();
        if r < p.keep_out_radius && pos.z < p.keep_out_top {
            return Err(format!(
                "TCP {r:.2} m from the cabin axis at height {:.2} m (keep-out {:.2} m)",
                pos.z, p.keep_out_radius
            ));
        }
        self.ik_in_base(&t, Some(q_prev))
            .map_err(|e| format!("IK: {e}"))
    }

    /// Largest change of an arm joint (wrapped) between two joint vectors.
    fn joint_jump(&self, q: &[f64], q_prev: &[f64]) -> f64 {
        self.arm
            .arm_coords
            .iter()
            .map(|&c| wrap_angle(q[c] - q_prev[c]).abs())
            .fold(0.0, f64::max)
    }

    /// Samples between `a` (joints `qa`) and `b`, halving the stretch until every joint step
    /// is within `p.max_joint_step` (at most `depth` halvings); returns the samples after `a`
    /// up to and including `b`, or why it failed.
    fn bisect(
        &mut self,
        a: &Isometry3<f64>,
        qa: &[f64],
        b: &Isometry3<f64>,
        p: &MotionParams,
        depth: usize,
    ) -> std::result::Result<Vec<Sample>, String> {
        let qb = self.reach_sample(b, qa, p)?;
        let jump = self.joint_jump(&qb, qa);
        if jump <= p.max_joint_step {
            return Ok(vec![(*b, qb)]);
        }
        if depth == 0 {
            return Err(format!("joint jump of {jump:.2} between samples"));
        }
        let mid = Isometry3::from_parts(
            Translation3::from(a.translation.vector.lerp(&b.translation.vector, 0.5)),
            a.rotation.slerp(&b.rotation, 0.5),
        );
        let mut first = self.bisect(a, qa, &mid, p, depth - 1)?;
        let qm = first
            .last()
            .map(|x| x.1.clone())
            .unwrap_or_else(|| qa.to_vec());
        first.extend(self.bisect(&mid, &qm, b, p, depth - 1)?);
        Ok(first)
    }

    /// Adopts the final joints of an executed motion.
    pub fn commit(&mut self, motion: &Motion) {
        if let Some(q) = motion.q.last() {
            self.q = q.clone();
        }
    }
}

/// One path sample: TCP pose and the joints that reach it.
type Sample = (Isometry3<f64>, Vec<f64>);

/// heap-model's [`heap_model::SelfFilter`] of a [`HeapRig`] at its base pose: takes world
/// points (moved into the base frame for the test), returns them unchanged.
#[derive(Debug, Clone)]
pub struct RigSelfFilter {
    inner: heap_model::SelfFilter,
    /// The world-to-base transform (`None`: the base is at the world origin).
    t_base_world: Option<Isometry3<f64>>,
}

impl RigSelfFilter {
    /// The filter in the base frame.
    pub fn in_base(&self) -> &heap_model::SelfFilter {
        &self.inner
    }

    /// True if the world point `p` lies inside a primitive of the machine inflated by the
    /// margin ([`heap_model::SelfFilter::is_on_machine`]).
    pub fn is_on_machine(&self, p: &Point3<f64>) -> bool {
        match &self.t_base_world {
            Some(t) => self.inner.is_on_machine(&(t * p)),
            None => self.inner.is_on_machine(p),
        }
    }

    /// The world points that are not on the machine (and finite), in input order.
    pub fn filter(&self, points: &[Point3<f64>]) -> Vec<Point3<f64>> {
        match &self.t_base_world {
            None => self.inner.filter(points),
            Some(_) => points
                .iter()
                .filter(|p| p.coords.iter().all(|x| x.is_finite()) && !self.is_on_machine(p))
                .copied()
                .collect(),
        }
    }

    /// Per world point: `true` if it is kept by [`RigSelfFilter::filter`].
    pub fn keep_mask(&self, points: &[Point3<f64>]) -> Vec<bool> {
        points
            .iter()
            .map(|p| p.coords.iter().all(|x| x.is_finite()) && !self.is_on_machine(p))
            .collect()
    }

    /// The margin (m).
    pub fn margin(&self) -> f64 {
        self.inner.margin()
    }
}

/// `a` wrapped into [−π, π) (rad).
pub(crate) fn wrap_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    (a + std::f64::consts::PI).rem_euclid(t) - std::f64::consts::PI
}

fn heap_err(e: heap_model::HeapError) -> SimError {
    SimError::param("heap-model", e.to_string())
}

/// Waypoints of a transfer from `from` to `to` (TCP poses): lift along +z, transport at
/// `transport_height` (or above both ends), descend along −z. With
/// [`MotionParams::level_above_goal`] the point above `to` has the tool straight down.
/// The swing is about the z axis through the frame's origin: for a rig whose base is not
/// at the world origin use [`HeapRig::transfer_waypoints`].
pub fn transfer_waypoints(
    from: &Isometry3<f64>,
    to: &Isometry3<f64>,
    p: &MotionParams,
) -> Vec<Isometry3<f64>> {
    let up = |t: &Isometry3<f64>, h: f64| {
        Isometry3::from_parts(
            Translation3::from(t.translation.vector + Vector3::z() * h),
            t.rotation,
        )
    };
    let a = up(from, p.approach_height);
    let mut b = up(to, p.approach_height);
    if p.level_above_goal {
        b.rotation = straight_down(&b.rotation);
    }
    let top = p.transport_height.max(a.translation.z).max(b.translation.z);
    // swing around the cabin: the transport point is at the mean radius and mean azimuth
    // of the two ends (about the yaw axis at the origin), not on the chord
    let (pa, pb) = (a.translation.vector, b.translation.vector);
    let (ra, rb) = (pa.xy().norm(), pb.xy().norm());
    let (aa, ab) = (pa.y.atan2(pa.x), pb.y.atan2(pb.x));
    let mut d = ab - aa;
    if d > std::f64::consts::PI {
        d -= std::f64::consts::TAU;
    } else if d < -std::f64::consts::PI {
        d += std::f64::consts::TAU;
    }
    // ... but not closer to the cabin than `transport_min_radius` (the arm cannot be high
    // close in). Long swings get a transport point every ≤ 50° of azimuth, so that the
    // spline follows the circle instead of cutting in towards the cabin.
    let n_mid = ((d.abs() / 50f64.to_radians()).ceil() as usize).max(1);
    let mut out = vec![*from, a];
    for k in 1..=n_mid {
        let f = k as f64 / (n_mid + 1) as f64;
        let rm = (ra + f * (rb - ra)).max(p.transport_min_radius);
        let am = aa + f * d;
        // the transport points carry the tool straight down (approach −z), where HEAP's
        // arm reaches farthest; the ends keep their own tilt
        let r_mid = a.rotation.slerp(&b.rotation, f);
        out.push(Isometry3::from_parts(
            Translation3::new(rm * am.cos(), rm * am.sin(), top),
            straight_down(&r_mid),
        ));
    }
    out.extend([b, *to]);
    out
}

/// `r` turned by the smallest rotation that points its approach (−x) straight down (−z);
/// `r` itself when its approach points straight up.
fn straight_down(r: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(&(r * -Vector3::x()), &-Vector3::z())
        .unwrap_or_else(UnitQuaternion::identity)
        * r
}

/// Straight-line TCP samples from `a` to `b` (slerp of the rotation), at least 2, about
/// `samples_per_m` per metre, both ends included.
pub fn linear_path(
    a: &Isometry3<f64>,
    b: &Isometry3<f64>,
    samples_per_m: f64,
) -> Vec<Isometry3<f64>> {
    let len = (b.translation.vector - a.translation.vector).norm();
    let ang = a.rotation.angle_to(&b.rotation);
    let k = ((len * samples_per_m.max(0.1)).ceil() as usize)
        .max((ang / 0.1).ceil() as usize)
        .max(1);
    interpolate_poses(a, b, k)
}

/// `n + 1` poses from `a` to `b` (`n` ≥ 1 steps): the translation interpolated linearly, the
/// rotation by slerp, both ends included.
pub fn interpolate_poses(a: &Isometry3<f64>, b: &Isometry3<f64>, n: usize) -> Vec<Isometry3<f64>> {
    let n = n.max(1);
    (0..=n)
        .map(|i| {
            let t = i as f64 / n as f64;
            Isometry3::from_parts(
                Translation3::from(a.translation.vector.lerp(&b.translation.vector, t)),
                a.rotation.slerp(&b.rotation, t),
            )
        })
        .collect()
}

/// [`linear_path`] through every waypoint in turn: one straight segment per pair, the shared
/// ends kept once.
pub fn linear_polyline(waypoints: &[Isometry3<f64>], samples_per_m: f64) -> Vec<Isometry3<f64>> {
    let mut path = Vec::new();
    for w in waypoints.windows(2) {
        let seg = linear_path(&w[0], &w[1], samples_per_m);
        let skip = usize::from(!path.is_empty());
        path.extend(seg.into_iter().skip(skip));
    }
    path
}

/// Cubic Hermite interpolation of TCP positions through `waypoints` (Catmull–Rom tangents
/// inside, vertical tangents at the two ends), slerp of rotations per segment; about
/// `samples_per_m` samples per metre, at least 4 per segment, both ends included.
pub fn hermite_path(waypoints: &[Isometry3<f64>], samples_per_m: f64) -> Vec<Isometry3<f64>> {
    let n = waypoints.len();
    if n < 2 {
        return waypoints.to_vec();
    }
    let p: Vec<Vector3<f64>> = waypoints.iter().map(|w| w.translation.vector).collect();
    // vertical at both ends; with ≥ 4 waypoints also at the second and the second-to-last,
    // so the lift and the final descent are straight vertical strokes
    let tangent = |i: usize| -> Vector3<f64> {
        let seg = |a: usize, b: usize| (p[b] - p[a]).norm();
        if i == 0 || (i == 1 && n >= 4) {
            Vector3::z() * seg(i, i + 1)
        } else if i == n - 1 || (i == n - 2 && n >= 4) {
            -Vector3::z() * seg(i - 1, i)
        } else {
            0.5 * (p[i + 1] - p[i - 1])
        }
    };
    let mut out = vec![waypoints[0]];
    for i in 0..n - 1 {
        let (p0, p1, m0, m1) = (p[i], p[i + 1], tangent(i), tangent(i + 1));
        let len = (p1 - p0).norm();
        let k = ((len * samples_per_m.max(0.1)).ceil() as usize).max(4);
        for s in 1..=k {
            let t = s as f64 / k as f64;
            let (t2, t3) = (t * t, t * t * t);
            let h00 = 2.0 * t3 - 3.0 * t2 + 1.0;
            let h10 = t3 - 2.0 * t2 + t;
            let h01 = -2.0 * t3 + 3.0 * t2;
            let h11 = t3 - t2;
            let pos = p0 * h00 + m0 * h10 + p1 * h01 + m1 * h11;
            let rot: UnitQuaternion<f64> =
                waypoints[i].rotation.slerp(&waypoints[i + 1].rotation, t);
            out.push(Isometry3::from_parts(Translation3::from(pos), rot));
        }
    }
    out
}

/// The kinematic gripper body in the site: palm and jaws as sensor boxes (seen by LiDAR rays,
/// so scans contain gripper points; never pushing stones), posed at the TCP.
///
/// Made by [`GripperBody::with_jaws`], the jaw boxes follow the hinge angle the robot
/// commands or measures ([`GripperBody::set_jaw_angle`]): open for the approach, at the angle
/// where the closing stopped while a stone is held, so the rays and the self-filter see the
/// jaws where they are.
#[derive(Debug, Clone)]
pub struct GripperBody {
    /// The rapier body.
    pub body: RigidBodyHandle,
    /// Tag of its colliders ([`crate::site::HitTarget::Other`]).
    pub tag: u64,
    /// Boxes in the TCP frame (8 corners each, in the order of grasp2jaw's
    /// `Prism::vertices`), for the geometric self-filter.
    pub boxes: Vec<[Point3<f64>; 8]>,
    /// The gripper the boxes are the palm and jaws of (`None`: fixed boxes from
    /// [`GripperBody::add`]).
    pub gripper: Option<Gripper>,
    /// Jaw hinge angle the boxes are posed at, rad (`None` for fixed boxes).
    pub jaw_angle: Option<f64>,
    /// Margin around the boxes of the geometric self-filter, m: what the LiDAR range noise
    /// (σ 1.5 cm, 3σ) and the 1° closing step (1.7 cm at a 1 m jaw tip) leave uncertain
    /// about where the gripper's surface is. Default [`GripperBody::DEFAULT_FILTER_MARGIN`].
    pub filter_margin: f64,
}

impl GripperBody {
    /// Default [`GripperBody::filter_margin`], m (session 14 and before: 0.08).
    pub const DEFAULT_FILTER_MARGIN: f64 = 0.05;

    /// Adds the gripper (boxes given as 8 corners in the TCP frame) at `t_world_tcp`.
    ///
    /// # Errors
    /// Degenerate boxes or a bad pose.
    pub fn add(
        site: &mut Site,
        tag: u64,
        boxes: Vec<[Point3<f64>; 8]>,
        t_world_tcp: &Isometry3<f64>,
    ) -> Result<Self> {
        let body = site.add_kinematic_sensor_body(tag, box_shapes(&boxes)?, t_world_tcp)?;
        Ok(GripperBody {
            body,
            tag,
            boxes,
            gripper: None,
            jaw_angle: None,
            filter_margin: Self::DEFAULT_FILTER_MARGIN,
        })
    }

    /// Adds `gripper`'s palm and jaws at hinge angle `theta` (rad) at `t_world_tcp`.
    ///
    /// # Errors
    /// A non-finite angle, degenerate boxes or a bad pose.
    pub fn with_jaws(
        site: &mut Site,
        tag: u64,
        gripper: &Gripper,
        theta: f64,
        t_world_tcp: &Isometry3<f64>,
    ) -> Result<Self> {
        let theta = checked_angle(gripper, theta)?;
        let mut g = Self::add(site, tag, jaw_boxes(gripper, theta), t_world_tcp)?;
        g.gripper = Some(gripper.clone());
        g.jaw_angle = Some(theta);
        Ok(g)
    }

    /// Poses the jaw boxes (sensor colliders and self-filter) at hinge angle `theta`, rad,
    /// clamped to the gripper's range. A no-op when the angle is unchanged.
    ///
    /// # Errors
    /// Fixed boxes (made by [`GripperBody::add`]), a non-finite angle, or a site error.
    pub fn set_jaw_angle(&mut self, site: &mut Site, theta: f64) -> Result<()> {
        let gripper = self
            .gripper
            .as_ref()
            .ok_or_else(|| SimError::param("jaw angle", "the gripper body has fixed boxes"))?;
        let theta = checked_angle(gripper, theta)?;
        if self.jaw_angle == Some(theta) {
            return Ok(());
        }
        let boxes = jaw_boxes(gripper, theta);
        site.set_sensor_body_parts(self.body, self.tag, box_shapes(&boxes)?)?;
        self.boxes = boxes;
        self.jaw_angle = Some(theta);
        Ok(())
    }

    /// Opens the jaws fully ([`GripperBody::set_jaw_angle`] at the largest opening angle);
    /// a no-op for fixed boxes.
    ///
    /// # Errors
    /// A site error.
    pub fn open_jaws(&mut self, site: &mut Site) -> Result<()> {
        match &self.gripper {
            Some(g) => {
                let open = g.params().max_opening_angle;
                self.set_jaw_angle(site, open)
            }
            None => Ok(()),
        }
    }

    /// Moves the gripper to `t_world_tcp`.
    ///
    /// # Errors
    /// Bad pose.
    pub fn set_pose(&self, site: &mut Site, t_world_tcp: &Isometry3<f64>) -> Result<()> {
        site.set_kinematic_pose(self.body, t_world_tcp)
    }
}

fn checked_angle(gripper: &Gripper, theta: f64) -> Result<f64> {
    if !theta.is_finite() {
        return Err(SimError::param(
            "jaw angle",
            format!("must be finite, got {theta}"),
        ));
    }
    Ok(theta.clamp(
        gripper.min_opening_angle(),
        gripper.params().max_opening_angle,
    ))
}

fn jaw_boxes(gripper: &Gripper, theta: f64) -> Vec<[Point3<f64>; 8]> {
    gripper.bodies(theta).iter().map(|b| b.vertices()).collect()
}

fn box_shapes(
    boxes: &[[Point3<f64>; 8]],
) -> Result<Vec<(Isometry3<f64>, rapier3d_f64::parry::shape::SharedShape)>> {
    boxes
        .iter()
        .map(|b| {
            let pts: Vec<_> = b.iter().map(crate::convert::p2g).collect();
            rapier3d_f64::parry::shape::SharedShape::convex_hull(&pts)
                .map(|s| (Isometry3::identity(), s))
                .ok_or_else(|| SimError::mesh("gripper box", "degenerate box"))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_polyline_keeps_each_shared_waypoint_once() {
        let a = Isometry3::translation(0.0, 0.0, 0.0);
        let b = Isometry3::translation(1.0, 0.0, 0.0);
        let c = Isometry3::translation(1.0, 2.0, 0.0);
        let ab = linear_path(&a, &b, 4.0);
        let bc = linear_path(&b, &c, 4.0);
        let path = linear_polyline(&[a, b, c], 4.0);
        assert_eq!(path.len(), ab.len() + bc.len() - 1);
        assert_eq!(path[ab.len() - 1], b);
        assert_eq!(*path.last().unwrap(), c);
        // consecutive samples never repeat (no doubled corner)
        assert!(path.windows(2).all(|w| w[0] != w[1]));
        assert!(linear_polyline(&[a], 4.0).is_empty());
    }

    #[test]
    fn hermite_hits_waypoints_and_leaves_vertically() {
        let a = Isometry3::translation(5.0, 0.0, 0.5);
        let b = Isometry3::translation(0.0, 5.0, 1.0);
        let w = transfer_waypoints(&a, &b, &MotionParams::default());
        let path = hermite_path(&w, 4.0);
        assert!((path[0].translation.vector - a.translation.vector).norm() < 1e-12);
        let last = path.last().unwrap();
        assert!((last.translation.vector - b.translation.vector).norm() < 1e-12);
        let d = path[1].translation.vector - path[0].translation.vector;
        assert!(d.normalize().z > 0.95, "first step {d:?}");
        let d = last.translation.vector - path[path.len() - 2].translation.vector;
        assert!(d.normalize().z < -0.95, "last step {d:?}");
    }

    #[test]
    fn level_above_goal_points_the_tool_down_above_a_tilted_goal_only() {
        let a = Isometry3::translation(5.0, 0.0, 0.5);
        // a goal approached 20° below the horizontal, outwards
        let t = 20f64.to_radians();
        let approach = Vector3::new(t.cos(), 0.0, -t.sin());
        let r = UnitQuaternion::rotation_between(&-Vector3::x(), &approach).unwrap();
        let b = Isometry3::from_parts(Translation3::new(0.0, 4.5, 0.8), r);
        let down = |w: &Isometry3<f64>| (w.rotation * -Vector3::x()).z;
        let off = transfer_waypoints(&a, &b, &MotionParams::default());
        let on = transfer_waypoints(
            &a,
            &b,
            &MotionParams {
                level_above_goal: true,
                ..MotionParams::default()
            },
        );
        assert_eq!(off.len(), on.len());
        let n = on.len();
        // the point above the goal: tilted as the goal without, straight down with
        assert!((down(&off[n - 2]) - approach.z).abs() < 1e-9);
        assert!(down(&on[n - 2]) < -1.0 + 1e-9);
        assert_eq!(on[n - 2].translation, off[n - 2].translation);
        // the goal and the lift are the same; the transport points are at the same places,
        // tool down (their roll is slerped towards the point above the goal)
        assert_eq!(on[n - 1], b);
        assert_eq!(on[..2], off[..2]);
        for k in 2..n - 2 {
            assert_eq!(on[k].translation, off[k].translation, "waypoint {k}");
            assert!(down(&on[k]) < -1.0 + 1e-9, "waypoint {k}");
        }
    }

    #[test]
    fn reachable_transfer_plans_and_unreachable_fails() {
        let mut rig = HeapRig::heap().unwrap();
        let down = UnitQuaternion::rotation_between(&Vector3::x(), &Vector3::z()).unwrap();
        let a = Isometry3::from_parts(Translation3::new(5.5, 0.0, 1.0), down);
        let b = Isometry3::from_parts(Translation3::new(0.0, 5.5, 1.2), down);
        let q0 = rig.ik(&a, None).expect("start reachable");
        rig.q = q0;
        let p = MotionParams::default();
        let m = rig
            .plan(&transfer_waypoints(&a, &b, &p), &p)
            .expect("transfer");
        assert!(m.length > 7.0);
        // 30 m away: out of reach, reported with the failing sample
        let far = Isometry3::from_parts(Translation3::new(30.0, 0.0, 1.0), down);
        let err = rig.plan(&transfer_waypoints(&a, &far, &p), &p).unwrap_err();
        assert!(err.sample > 0 && err.reason.contains("IK"), "{err:?}");
        // into the cabin: keep-out
        let start = Isometry3::from_parts(Translation3::new(3.0, 0.0, 0.5), down);
        let cabin = Isometry3::from_parts(Translation3::new(2.0, 0.0, 0.5), down);
        assert!(rig.reachable(&cabin), "IK alone would allow it");
        rig.q = rig.ik(&start, None).unwrap();
        let err = rig.check(linear_path(&start, &cabin, 4.0), &p).unwrap_err();
        assert!(err.reason.contains("keep-out"), "{err:?}");
    }

    #[test]
    fn a_sparsely_sampled_turn_is_bisected_not_a_jump() {
        let mut rig = HeapRig::heap().unwrap();
        let down = UnitQuaternion::rotation_between(&Vector3::x(), &Vector3::z()).unwrap();
        let a = Isometry3::from_parts(Translation3::new(5.0, 0.0, 1.5), down);
        // the same point, the tool turned 1.2 rad about its own axis: one rotator step of
        // 1.2 rad if sampled at the two ends only
        let b = a * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 1.2);
        rig.q = rig.ik(&a, None).expect("start reachable");
        let p = MotionParams::default();
        let m = rig.check(vec![a, b], &p).expect("bisected");
        assert!(m.tcp.len() > 2, "{} samples", m.tcp.len());
        assert_eq!(m.tcp.len(), m.q.len());
        assert_eq!(*m.tcp.last().unwrap(), b);
        for w in m.q.windows(2) {
            assert!(rig.joint_jump(&w[1], &w[0]) <= p.max_joint_step + 1e-9);
        }
        // without room to bisect the same turn is a joint jump
        let tight = MotionParams {
            max_joint_step: 0.01,
            ..MotionParams::default()
        };
        let err = rig.check(vec![a, b], &tight).unwrap_err();
        assert!(err.reason.contains("joint jump"), "{err:?}");
    }
}
