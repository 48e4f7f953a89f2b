//! Executing a planned flip in rapier: a kinematic gripper body holds the object through a
//! fixed joint (rigid, slip-free grasp), follows the planned TCP poses, releases the object
//! at the place pose, retreats, and the object settles.

use nalgebra::{Isometry3, Translation3};
use rapier3d_f64::prelude::{
    ColliderBuilder, ColliderHandle, FixedJointBuilder, RigidBodyBuilder, RigidBodyHandle,
};

use crate::convert::{iso2g, p2g};
use crate::error::ReorientError;
use crate::flip::{FlipSequence, StepKind};
use crate::model::{GripperGeometry, Ground, ObjectModel};
use crate::settle::{SettleConfig, SimWorld};

/// Parameters of the execution simulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExecuteConfig {
    /// Settling and world parameters.
    pub settle: SettleConfig,
    /// Gripper linear speed (m/s).
    pub linear_speed: f64,
    /// Gripper angular speed (rad/s).
    pub angular_speed: f64,
    /// Hold time at the place pose before releasing (s).
    pub dwell: f64,
}

impl Default for ExecuteConfig {
    fn default() -> Self {
        Self {
            settle: SettleConfig::default(),
            linear_speed: 0.5,
            angular_speed: 0.5,
            dwell: 0.3,
        }
    }
}

/// Outcome of an executed flip.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Execution {
    /// Where the object came to rest.
    pub t_world_object: Isometry3<f64>,
    /// Angle between the executed and the planned final orientation (rad).
    pub orientation_error: f64,
    /// Horizontal distance between executed and planned centre of mass (m).
    pub position_error: f64,
    /// The object settled after the release.
    pub settled: bool,
    /// Simulated seconds of the whole manoeuvre.
    pub sim_time: f64,
    /// (session 10) How far the object's centre of mass moved while it settled in the
    /// flipping zone before the grasp (m); the grasp is taken on the object where it rests.
    pub zone_drift: f64,
}

fn gripper_colliders(
    sim: &mut SimWorld,
    body: RigidBodyHandle,
    gripper: &GripperGeometry,
    opening: f64,
    friction: f64,
) -> Vec<ColliderHandle> {
    gripper
        .polyhedra(opening)
        .iter()
        .filter_map(|(_, v)| {
            let pts: Vec<_> = v.iter().map(p2g).collect();
            ColliderBuilder::convex_hull(&pts)
        })
        .map(|c| {
            sim.world
                .insert_collider(c.density(0.0).friction(friction), Some(body))
        })
        .collect()
}

/// Simulates `seq` (planned by [`crate::flip::plan_flip_sequence`]) on flat ground.
pub fn simulate_flip(
    model: &ObjectModel,
    seq: &FlipSequence,
    t_object_tcp: &Isometry3<f64>,
    grasp_opening: f64,
    gripper: &GripperGeometry,
    ground_height: f64,
    cfg: &ExecuteConfig,
) -> Result<Execution, ReorientError> {
    if !ground_height.is_finite() {
        return Err(ReorientError::NonFinite("ground height"));
    }
    simulate_flip_on(
        model,
        seq,
        t_object_tcp,
        grasp_opening,
        gripper,
        &Ground::Flat {
            height: ground_height,
        },
        cfg,
    )
}

/// [`simulate_flip`] on any ground, e.g. the site with a flipping bed
/// (`Ground::Solid(bed.solid_world(..))`): the object starts at the sequence's zone pose,
/// which must rest on that ground.
pub fn simulate_flip_on(
    model: &ObjectModel,
    seq: &FlipSequence,
    t_object_tcp: &Isometry3<f64>,
    grasp_opening: f64,
    gripper: &GripperGeometry,
    ground: &Ground,
    cfg: &ExecuteConfig,
) -> Result<Execution, ReorientError> {
    cfg.settle.validate()?;
    crate::error::check_positive("linear_speed", cfg.linear_speed)?;
    crate::error::check_positive("angular_speed", cfg.angular_speed)?;
    let mut sim = SimWorld::new(model, ground, &seq.t_world_zone, &cfg.settle)?;
    let mass = model.mass();
    let s0 = sim.run_until_settled(mass, &cfg.settle);
    let mut time = s0.sim_time;
    // (session 10) the planned grasp (object frame) is taken on the object where it actually
    // rests: a stone put down in the zone can creep or slide a little before it settles, and
    // a grasp closed at the planned world pose would then hold it off-centre (a 7 cm offset
    // carried to a bed of posts tips the stone off them). Following the planned TCP path
    // from there carries the object along the planned object poses.
    let actual = sim.pose();
    let tcp_start = actual * t_object_tcp;
    let local_on_object = *t_object_tcp;
    let zone_drift = (actual * model.com() - seq.t_world_zone * model.com()).norm();
    let g = sim
        .world
        .insert_body(RigidBodyBuilder::kinematic_position_based().pose(iso2g(&tcp_start)));
    let mut cols = gripper_colliders(
        &mut sim,
        g,
        gripper,
        (grasp_opening + 0.02).min(gripper.max_opening),
        cfg.settle.friction,
    );
    let joint = sim.world.insert_impulse_joint(
        g,
        sim.body,
        FixedJointBuilder::new()
            .local_frame1(iso2g(&Isometry3::identity()))
            .local_frame2(iso2g(&local_on_object))
            .contacts_enabled(false),
    );
    let dt = cfg.settle.dt;
    let mut current = tcp_start;
    let go_to = |sim: &mut SimWorld,
                 current: &mut Isometry3<f64>,
                 target: &Isometry3<f64>,
                 time: &mut f64| {
        let d = (target.translation.vector - current.translation.vector).norm();
        let a = current.rotation.angle_to(&target.rotation);
        let dur = (d / cfg.linear_speed).max(a / cfg.angular_speed);
        let n = ((dur / dt).ceil() as usize).max(1);
        let start = *current;
        for i in 1..=n {
            let f = i as f64 / n as f64;
            let tr = start.translation.vector.lerp(&target.translation.vector, f);
            let rot = start.rotation.slerp(&target.rotation, f);
            let p = Isometry3::from_parts(Translation3::from(tr), rot);
            sim.world.bodies[g].set_next_kinematic_position(iso2g(&p));
            sim.world.step();
            *time += dt;
        }
        *current = *target;
    };
    let mut released = false;
    for st in &seq.steps {
        match st.kind {
            StepKind::InZone | StepKind::PreGrasp | StepKind::Grasp => {}
            StepKind::Lift | StepKind::Rotate(_) | StepKind::Place => {
                go_to(&mut sim, &mut current, &st.t_world_tcp, &mut time);
            }
            StepKind::Release => {
                let hold = (cfg.dwell / dt).ceil() as usize;
                for _ in 0..hold {
                    sim.world.bodies[g].set_next_kinematic_position(iso2g(&current));
                    sim.world.step();
                    time += dt;
                }
                sim.world.remove_impulse_joint(joint);
                for c in cols.drain(..) {
                    sim.world.remove_collider(c);
                }
                // the opening planned for the release (the gripper's maximum for the usual
                // grasp)
                cols = gripper_colliders(
                    &mut sim,
                    g,
                    gripper,
                    st.opening.min(gripper.max_opening),
                    cfg.settle.friction,
                );
                released = true;
            }
            StepKind::Retreat => {
                go_to(&mut sim, &mut current, &st.t_world_tcp, &mut time);
            }
        }
    }
    if !released {
        sim.world.remove_impulse_joint(joint);
    }
    let _ = cols;
    let s = sim.run_until_settled(mass, &cfg.settle);
    time += s.sim_time;
    let planned = seq.t_world_final;
    let c_exec = s.t_world_object * model.com();
    let c_plan = planned * model.com();
    Ok(Execution {
        t_world_object: s.t_world_object,
        orientation_error: planned.rotation.angle_to(&s.t_world_object.rotation),
        position_error: (c_exec.xy() - c_plan.xy()).norm(),
        settled: s.settled,
        sim_time: time,
        zone_drift,
    })
}
