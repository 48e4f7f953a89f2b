//! Turn check: a short rigid-body simulation (rapier) of the coupled jaws
//! closing on the object where it rests at the pick (not in the
//! dissertation; used by the planner when
//! [`crate::PlannerParams::turn_check_top`] > 0).
//!
//! Why: in the rapier lift trials the grasps that failed were the ones during
//! whose closing the stone **turned** (median 12–28° against 4–6° for the
//! lifted ones), while the closing push itself was predicted well by the
//! coupled-closing model. The rotation comes from the couple of two squeeze
//! forces that are not collinear, from the first jaw's push against the
//! ground friction, and from the stone rolling on its support — three
//! effects that a quasi-static formula does not combine reliably on a
//! scanned hull whose underside is unknown. So the planner simulates the
//! closing instead, on what it knows:
//!
//! * the object is the **convex hull of the planner's model** at its pick
//!   pose (the model may be a scan hull), with the planner's mass estimate.
//!   A scanned object rests on an underside nobody saw, and its hull
//!   usually does not balance on its lowest vertices (it would fall over
//!   in the simulation before the jaws touch it). So the hull gets a flat
//!   **support footprint**: the lowest height `h` (in steps of
//!   [`ClosingSimParams::support_step`], at most
//!   [`ClosingSimParams::support_max_fraction`] of the object's height)
//!   such that the centroid's projection lies inside the footprint of the
//!   vertices below `h` with a margin of [`ClosingSimParams::support_margin`]
//!   × the object's size; the vertices below `h` are lifted onto that level
//!   and the simulated ground is raised to it (the jaws do not collide with
//!   it: the planner's plane check keeps them above the real ground). The
//!   object is dropped from 1 mm and settled for
//!   [`ClosingSimParams::settle_time`];
//! * the gripper is the planner's [`Gripper`]: a kinematic palm at the
//!   grasp's pick pose (moved with the object's settling motion, so the grasp
//!   keeps its place on the object), two dynamic jaws of
//!   [`ClosingSimParams::jaw_density`] on hinges, both driven towards one
//!   commanded angle by stiff spring-damper motors (one actuator), the
//!   command advancing at [`ClosingSimParams::close_speed`] while the sum of
//!   the hinge torques is below [`crate::GripperParams::max_closing_torque`];
//! * jaw–object friction is the gripper's μ, object–ground friction is
//!   [`crate::PlannerParams::ground_friction`]; no neighbours (the pick
//!   collision check already keeps the jaws clear of them).
//!
//! The closing ends when the drive has stalled at its torque limit with the
//! jaws at rest for 0.3 s, when the jaws close through (the object escaped),
//! or after [`ClosingSimParams::max_time`]. The result is the angle the
//! object turned between its settled pose and the end of the closing.

use crate::cloud::Plane;
use crate::convert::{g2iso, g2p, iso2g, p2g, v2g};
use crate::error::{GraspError, Result, non_negative, positive};
use crate::gripper::{Gripper, Jaw};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rapier3d_f64::math::Vector;
use rapier3d_f64::prelude::{
    CoefficientCombineRule, ColliderBuilder, Group, ImpulseJointHandle, InteractionGroups,
    InteractionTestMode, JointAxis, MotorModel, PhysicsWorld, RevoluteJointBuilder,
    RigidBodyBuilder, RigidBodyHandle,
};
use serde::{Deserialize, Serialize};

/// Parameters of the closing simulation (one flat struct; every value is a
/// choice of this crate, not from the dissertation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ClosingSimParams {
    /// Physics step, s (default 1/240).
    pub dt: f64,
    /// Rapier solver iterations per step (default 8).
    pub solver_iterations: usize,
    /// Settling time of the object on the ground before the jaws close, s
    /// (default 0.5).
    pub settle_time: f64,
    /// Closing speed of the drive's commanded angle, rad/s (default 0.4).
    pub close_speed: f64,
    /// Lag of each jaw behind the commanded angle when the drive is at its
    /// torque limit, rad (default 0.006): sets the linkage stiffness
    /// `k = T_max / (2 lag)`.
    pub link_lag: f64,
    /// Damping time of the linkage, s (default 0.01): damping = `k` × this.
    pub link_damping_time: f64,
    /// Jaw density, kg/m³ (default 7850, steel): jaw mass = prism volume ×
    /// density.
    pub jaw_density: f64,
    /// Longest closing simulated, s (default 4).
    pub max_time: f64,
    /// Step of the support-footprint height search, m (default 0.005).
    pub support_step: f64,
    /// Highest support footprint, as a fraction of the object's height
    /// above the ground (default 0.3).
    pub support_max_fraction: f64,
    /// Margin of the centroid's projection inside the footprint, as a
    /// fraction of the object's size (largest vertex distance; default
    /// 0.02).
    pub support_margin: f64,
}

impl Default for ClosingSimParams {
    fn default() -> Self {
        Self {
            dt: 1.0 / 240.0,
            solver_iterations: 8,
            settle_time: 0.5,
            close_speed: 0.4,
            link_lag: 0.006,
            link_damping_time: 0.01,
            jaw_density: 7850.0,
            max_time: 4.0,
            support_step: 0.005,
            support_max_fraction: 0.3,
            support_margin: 0.02,
        }
    }
}

impl ClosingSimParams {
    /// Checks every field.
    ///
    /// # Errors
    /// Non-finite or non-positive step, speed, lag, density or time, zero
    /// solver iterations, negative settle or damping time.
    pub fn validate(&self) -> Result<()> {
        positive("closing_sim.dt", self.dt)?;
        positive("closing_sim.close_speed", self.close_speed)?;
        positive("closing_sim.link_lag", self.link_lag)?;
        non_negative("closing_sim.link_damping_time", self.link_damping_time)?;
        positive("closing_sim.jaw_density", self.jaw_density)?;
        positive("closing_sim.max_time", self.max_time)?;
        non_negative("closing_sim.settle_time", self.settle_time)?;
        positive("closing_sim.support_step", self.support_step)?;
        non_negative("closing_sim.support_margin", self.support_margin)?;
        if !(self.support_max_fraction.is_finite()
            && (0.0..1.0).contains(&self.support_max_fraction))
        {
            return Err(GraspError::InvalidParameter {
                name: "closing_sim.support_max_fraction",
                value: self.support_max_fraction,
                reason: "must be in [0, 1)",
            });
        }
        if self.solver_iterations == 0 {
            return Err(GraspError::InvalidParameter {
                name: "closing_sim.solver_iterations",
                value: 0.0,
                reason: "must be > 0",
            });
        }
        Ok(())
    }
}

/// What the closing simulation predicts for one grasp.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClosingSimResult {
    /// The grasp was simulated (false: not among the checked ranks, no
    /// ground plane, or torque limit unknown).
    pub checked: bool,
    /// Angle the object turned while the jaws closed, rad (NaN unchecked).
    pub turn: f64,
    /// Displacement of the object's centre of mass along the TCP closing
    /// axis `y` while the jaws closed, m (NaN unchecked).
    pub shift: f64,
    /// Angle the object turned while settling on the ground before the
    /// closing, rad (large values mean the model does not rest the way it
    /// was scanned).
    pub settle_turn: f64,
    /// The jaws closed through (the object escaped from between them).
    pub closed_through: bool,
    /// The drive stalled at its torque limit with the jaws at rest (a
    /// grip); false if the time ran out first.
    pub stalled: bool,
    /// Simulated closing time, s.
    pub time: f64,
    /// Height of the support footprint above the model's lowest vertex, m.
    #[serde(default)]
    pub support_height: f64,
    /// Accepted by the turn check: not closed through and (applied by the
    /// planner) turned at most [`crate::PlannerParams::turn_max`]; true when
    /// unchecked.
    pub accepted: bool,
}

impl Default for ClosingSimResult {
    /// Unchecked: NaN values, accepted.
    fn default() -> Self {
        Self {
            checked: false,
            turn: f64::NAN,
            shift: f64::NAN,
            settle_turn: f64::NAN,
            closed_through: false,
            stalled: false,
            time: 0.0,
            support_height: f64::NAN,
            accepted: true,
        }
    }
}

/// The convex hull of `pts` as a collider, relative to `origin`.
fn hull_builder(pts: &[Point3<f64>], origin: &Vector3<f64>) -> Option<ColliderBuilder> {
    let v: Vec<Vector> = pts.iter().map(|p| p2g(&(p - origin))).collect();
    ColliderBuilder::convex_hull(&v)
}

/// 2-D convex hull (counter-clockwise, monotone chain).
fn hull_2d(mut p: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: &[f64; 2], a: &[f64; 2], b: &[f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut h: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = h.len();
        let it: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for q in it {
            while h.len() >= start + 2 && cross(&h[h.len() - 2], &h[h.len() - 1], q) <= 0.0 {
                h.pop();
            }
            h.push(*q);
        }
        h.pop();
    }
    h
}

/// Signed distance of `q` inside the counter-clockwise convex polygon `h`
/// (negative outside; `-inf` for fewer than 3 vertices).
fn inside_distance(h: &[[f64; 2]], q: &[f64; 2]) -> f64 {
    if h.len() < 3 {
        return f64::NEG_INFINITY;
    }
    let mut d = f64::INFINITY;
    for i in 0..h.len() {
        let (a, b) = (h[i], h[(i + 1) % h.len()]);
        let e = [b[0] - a[0], b[1] - a[1]];
        let len = (e[0] * e[0] + e[1] * e[1]).sqrt();
        if len > 0.0 {
            d = d.min((e[0] * (q[1] - a[1]) - e[1] * (q[0] - a[0])) / len);
        }
    }
    d
}

/// Support footprint height above the lowest vertex (module docs):
/// `heights` of the vertices above the lowest one, their in-plane
/// coordinates `xy`, the centroid's in-plane coordinates `c`.
fn support_height(
    params: &ClosingSimParams,
    heights: &[f64],
    xy: &[[f64; 2]],
    c: &[f64; 2],
    size: f64,
) -> f64 {
    let top = heights.iter().copied().fold(0.0, f64::max);
    let h_max = params.support_max_fraction * top;
    let margin = params.support_margin * size;
    let mut h = params.support_step.min(h_max);
    loop {
        let foot: Vec<[f64; 2]> = heights
            .iter()
            .zip(xy)
            .filter(|(d, _)| **d <= h)
            .map(|(_, p)| *p)
            .collect();
        if inside_distance(&hull_2d(foot), c) >= margin || h >= h_max {
            return h;
        }
        h = (h + params.support_step).min(h_max);
    }
}

/// Hinge angle of a jaw body relative to the palm (rotation about the TCP z).
fn hinge_angle(palm: &Isometry3<f64>, jaw: &Isometry3<f64>) -> f64 {
    let r = (palm.rotation.inverse() * jaw.rotation).to_rotation_matrix();
    let m = r.matrix();
    m[(1, 0)].atan2(m[(0, 0)])
}

/// Simulates the coupled jaws closing on the object resting on `ground`
/// (see the module docs).
///
/// `object_vertices` are the model's vertices at the pick pose (map frame),
/// `centroid` its centre of mass there, `mass` its mass (kg),
/// `ground_friction` the object–ground friction
/// coefficient, `t_map_tcp` the grasp's TCP pose at the pick and
/// `opening_angle` the jaws' opening at the end of the approach.
///
/// # Errors
/// Invalid parameters, a non-positive mass, a negative friction, a gripper
/// whose torque limit is 0 (unknown), a non-finite pose, or vertices
/// without a 3-D convex hull.
#[allow(clippy::too_many_arguments)]
pub fn simulate_closing(
    gripper: &Gripper,
    params: &ClosingSimParams,
    object_vertices: &[Point3<f64>],
    centroid: &Point3<f64>,
    mass: f64,
    ground_friction: f64,
    ground: &Plane,
    t_map_tcp: &Isometry3<f64>,
    opening_angle: f64,
) -> Result<ClosingSimResult> {
    params.validate()?;
    positive("mass", mass)?;
    non_negative("ground_friction", ground_friction)?;
    let gp = gripper.params();
    positive("max_closing_torque", gp.max_closing_torque)?;
    if !opening_angle.is_finite() {
        return Err(GraspError::InvalidParameter {
            name: "opening_angle",
            value: opening_angle,
            reason: "must be finite",
        });
    }
    if !(t_map_tcp.translation.vector.iter().all(|v| v.is_finite())
        && t_map_tcp.rotation.coords.iter().all(|v| v.is_finite()))
    {
        return Err(GraspError::InvalidPose {
            name: "t_map_tcp",
            reason: "non-finite translation or rotation".into(),
        });
    }
    if object_vertices.len() < 4
        || object_vertices
            .iter()
            .chain(std::iter::once(centroid))
            .any(|p| !p.iter().all(|v| v.is_finite()))
    {
        return Err(GraspError::InvalidMesh(format!(
            "closing simulation: need at least 4 finite vertices, got {}",
            object_vertices.len()
        )));
    }
    let n = ground.normal;
    let mut world = PhysicsWorld {
        gravity: v2g(&(-9.81 * n)),
        ..Default::default()
    };
    world.integration_parameters.dt = params.dt;
    world.integration_parameters.num_solver_iterations = params.solver_iterations;
    let size = object_vertices
        .iter()
        .map(|p| (p - object_vertices[0]).norm())
        .fold(0.0, f64::max);
    // Small objects: scale rapier's length unit (allowed penetration,
    // prediction distance) with them.
    world.integration_parameters.length_unit = (10.0 * size).clamp(1e-3, 1.0);

    // Support footprint (module docs).
    let lowest = object_vertices
        .iter()
        .map(|p| ground.distance(p))
        .fold(f64::INFINITY, f64::min);
    let e1 = n
        .cross(&Vector3::x())
        .try_normalize(1e-6)
        .unwrap_or_else(|| n.cross(&Vector3::y()).normalize());
    let e2 = n.cross(&e1);
    let heights: Vec<f64> = object_vertices
        .iter()
        .map(|p| ground.distance(p) - lowest)
        .collect();
    let xy: Vec<[f64; 2]> = object_vertices
        .iter()
        .map(|p| [e1.dot(&p.coords), e2.dot(&p.coords)])
        .collect();
    let h = support_height(
        params,
        &heights,
        &xy,
        &[e1.dot(&centroid.coords), e2.dot(&centroid.coords)],
        size,
    );
    let verts: Vec<Point3<f64>> = object_vertices
        .iter()
        .zip(&heights)
        .map(|(p, d)| p + n * (h - d).max(0.0))
        .collect();
    // Collision groups: the ground touches only the object (group 2), the
    // gripper (group 3) only the object.
    let g_ground = InteractionGroups::new(Group::GROUP_1, Group::GROUP_2, InteractionTestMode::And);
    let g_object = InteractionGroups::new(Group::GROUP_2, Group::ALL, InteractionTestMode::And);
    let g_gripper =
        InteractionGroups::new(Group::GROUP_3, Group::GROUP_2, InteractionTestMode::And);

    // Ground: a slab under the raised plane, 100 object sizes wide.
    let rot_ground = UnitQuaternion::rotation_between(&Vector3::z(), &n).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    });
    let half = (100.0 * size).max(1.0);
    let t_ground = Isometry3::from_parts(
        Translation3::from(n * (ground.offset + lowest + h - half)),
        rot_ground,
    );
    world.insert_collider(
        ColliderBuilder::cuboid(half, half, half)
            .position(iso2g(&t_ground))
            .friction(ground_friction)
            .restitution(0.0)
            .collision_groups(g_ground),
        None,
    );

    // Object: the footprinted hull 1 mm above the raised plane, settled.
    let lift = n * 0.001;
    let mean = centroid.coords;
    let col = hull_builder(&verts, &mean)
        .ok_or_else(|| {
            GraspError::InvalidMesh("closing simulation: the model has no 3-D convex hull".into())
        })?
        .mass(mass)
        .friction(ground_friction)
        .restitution(0.0)
        .collision_groups(g_object);
    let t0 = Isometry3::from_parts(Translation3::from(mean + lift), UnitQuaternion::identity());
    let (stone, _) = world.insert(RigidBodyBuilder::dynamic().pose(iso2g(&t0)), col);
    for _ in 0..(params.settle_time / params.dt).ceil() as usize {
        world.step();
    }
    let pose_of = |w: &PhysicsWorld, h: RigidBodyHandle| g2iso(w.bodies[h].position());
    let t_settled = pose_of(&world, stone);
    // The grasp moves with the object's settling (relative to the scanned
    // pose, i.e. before the 2 mm lift).
    let t_scan = Isometry3::from_parts(Translation3::from(mean), UnitQuaternion::identity());
    let t_tcp = t_settled * t_scan.inverse() * t_map_tcp;
    let com_settled = g2p(world.bodies[stone].center_of_mass());

    // Gripper: kinematic palm, two dynamic jaws on motorised hinges.
    let mu = gp.friction;
    let t_max = gp.max_closing_torque;
    let k_link = t_max / (2.0 * params.link_lag);
    let c_link = k_link * params.link_damping_time;
    let palm = world.insert_body(RigidBodyBuilder::kinematic_position_based().pose(iso2g(&t_tcp)));
    let palm_col = hull_builder(&gripper.palm().vertices(), &Vector3::zeros())
        .ok_or_else(|| GraspError::Solver("closing simulation: palm hull".into()))?
        .friction(mu)
        .friction_combine_rule(CoefficientCombineRule::Min)
        .collision_groups(g_gripper);
    world.insert_collider(palm_col, Some(palm));
    let jaw_volume = gp.jaw_length * gp.jaw_thickness * gp.jaw_width;
    let mut jaws: Vec<(RigidBodyHandle, ImpulseJointHandle, f64)> = Vec::new();
    for jaw in [Jaw::Left, Jaw::Right] {
        let pv = gripper.pivot(jaw);
        let s = jaw.sign();
        // Body frame at the pivot; the collider is the jaw at θ = 0 and
        // the body is rotated by -s θ about the hinge (z) to open it.
        let col = hull_builder(&gripper.jaw(jaw, 0.0).vertices(), &pv.coords)
            .ok_or_else(|| GraspError::Solver("closing simulation: jaw hull".into()))?
            .mass(params.jaw_density * jaw_volume)
            .friction(mu)
            .friction_combine_rule(CoefficientCombineRule::Min)
            .collision_groups(g_gripper);
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -s * opening_angle);
        let pose = t_tcp * Isometry3::from_parts(Translation3::from(pv.coords), rot);
        let (b, _) = world.insert(RigidBodyBuilder::dynamic().pose(iso2g(&pose)), col);
        let joint = RevoluteJointBuilder::new(Vector::Z)
            .local_anchor1(p2g(&pv))
            .local_anchor2(Vector::ZERO)
            .contacts_enabled(false)
            .motor_model(MotorModel::ForceBased)
            .motor_position(-s * opening_angle, k_link, c_link)
            .motor_max_force(2.0 * t_max);
        let j = world.insert_impulse_joint(palm, b, joint);
        jaws.push((b, j, s));
    }
    let angles = |w: &PhysicsWorld| -> [f64; 2] {
        let palm_pose = pose_of(w, palm);
        let mut out = [0.0; 2];
        for (k, (b, _, s)) in jaws.iter().enumerate() {
            out[k] = -s * hinge_angle(&palm_pose, &pose_of(w, *b));
        }
        out
    };
    // The drive: one commanded angle for both hinges; it never leads the
    // mean jaw angle by more than the torque limit allows.
    let min_angle = gripper.min_opening_angle();
    let mut cmd = opening_angle;
    let mut last = [f64::NAN; 2];
    let (mut calm, mut t) = (0.0, 0.0);
    let (mut closed_through, mut stalled) = (false, false);
    while t < params.max_time {
        let th = angles(&world);
        let floor = 0.5 * (th[0] + th[1]) - t_max / (2.0 * k_link);
        let next = cmd - params.close_speed * params.dt;
        let at_limit = next <= floor;
        cmd = next.max(floor);
        for (_, j, s) in &jaws {
            if let Some(jt) = world.impulse_joints.get_mut(*j, true) {
                jt.data
                    .set_motor_position(JointAxis::AngX, -s * cmd, k_link, c_link);
            }
        }
        world.bodies[palm].set_next_kinematic_position(iso2g(&t_tcp));
        world.step();
        t += params.dt;
        let th = angles(&world);
        let mut moving = false;
        for k in 0..2 {
            if th[k] < min_angle + 0.02 {
                closed_through = true;
            }
            if !last[k].is_nan() && ((th[k] - last[k]) / params.dt).abs() > 0.01 {
                moving = true;
            }
            last[k] = th[k];
        }
        if closed_through {
            break;
        }
        calm = if moving || !at_limit {
            0.0
        } else {
            calm + params.dt
        };
        if calm > 0.3 && t > 0.5 {
            stalled = true;
            break;
        }
    }
    let t_end = pose_of(&world, stone);
    let com_end = g2p(world.bodies[stone].center_of_mass());
    Ok(ClosingSimResult {
        checked: true,
        turn: t_end.rotation.angle_to(&t_settled.rotation),
        shift: (t_tcp.rotation * Vector3::y()).dot(&(com_end - com_settled)),
        settle_turn: t_settled.rotation.angle(),
        closed_through,
        stalled,
        time: t,
        support_height: h,
        accepted: !closed_through,
    })
}
