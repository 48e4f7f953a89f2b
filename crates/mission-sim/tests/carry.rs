//! `mission_sim::carry`: a carried (kinematic) stone swept sideways through a resting stone.
//! Unguarded ([`World::execute`]) it shoves the other stone with unlimited force; guarded
//! ([`carry::execute_guarded`]) the arm stops at the contact and the other stone stays put.
//! The robot-side sweep test finds the same collision from point clouds alone.

mod support;

use mission_sim::carry::{self, CarryCheck};
use mission_sim::field::World;
use mission_sim::heap_motion::Motion;
use mission_sim::site::StoneId;

use nalgebra::{Isometry3, Point3, Translation3, Vector3};

/// Stone 0 resting at (5, 0); stone 1 carried beside it at (5, -1.6) at the same height,
/// and a straight sideways TCP path of 3.2 m (5 cm samples) that sweeps stone 1 through
/// stone 0.
fn scene() -> (World, Motion) {
    let (world, _robot, tcp) = support::carried_beside_resting();
    let tcp_path: Vec<Isometry3<f64>> = (0..=64)
        .map(|k| Translation3::new(0.0, 0.05 * k as f64, 0.0) * tcp)
        .collect();
    let motion = Motion {
        tcp: tcp_path,
        q: Vec::new(),
        length: 3.2,
        t_world_base: Isometry3::identity(),
    };
    (world, motion)
}

fn resting_shift(world: &World, before: &Vector3<f64>) -> f64 {
    (support::resting_position(world) - before).norm()
}

#[test]
fn an_unguarded_kinematic_carry_shoves_the_resting_stone() {
    // the defect the guard is for (session 11's launch in relocate): documents that the
    // plain execution pushes with unlimited force
    let (mut world, motion) = scene();
    let before = support::resting_position(&world);
    world.execute(&motion).unwrap();
    let moved = resting_shift(&world, &before);
    assert!(moved > 0.3, "the resting stone moved only {moved:.3} m");
}

#[test]
fn a_guarded_carry_stops_at_the_contact_and_leaves_the_resting_stone() {
    let (mut world, motion) = scene();
    let before = support::resting_position(&world);
    let check = CarryCheck::default();
    let run = carry::execute_guarded(&mut world, &motion, &check).unwrap();
    assert!(run.stalled.is_some(), "the arm must stop: {run:?}");
    assert!(
        run.executed > 0 && run.executed < run.samples,
        "executed {} of {}",
        run.executed,
        run.samples
    );
    let moved = resting_shift(&world, &before);
    assert!(moved < 0.05, "the resting stone moved {moved:.3} m");
    let overlap = world
        .site
        .stone_penetration_shifted(StoneId(1), &Vector3::zeros())
        .unwrap();
    assert!(
        overlap <= check.contact_depth + 0.05,
        "stopped {overlap:.3} m deep"
    );
    // nothing is flying
    assert!(carry::check_speeds(&world.site, Some(StoneId(1)), 1.0).is_ok());
}

#[test]
fn the_robot_side_sweep_test_sees_the_collision_in_the_clouds() {
    let (world, motion) = scene();
    // the robot's view: surface samples of both stones at their current poses (here the
    // exact meshes stand in for the inventory clouds)
    let cloud = |id: StoneId| -> Vec<Point3<f64>> {
        let t = world.site.stone_pose(id).unwrap();
        world.site.stones()[id.0]
            .mesh
            .vertices
            .iter()
            .map(|p| t * p)
            .collect()
    };
    let obstacles = icp_slam::PointTree::new(&cloud(StoneId(0))).unwrap();
    let t_tcp_world = motion.tcp[0].inverse();
    let held: Vec<Point3<f64>> = cloud(StoneId(1)).iter().map(|p| t_tcp_world * p).collect();
    let hit = carry::sweep_hit(&motion.tcp, &held, &obstacles, 0.15);
    let (k, d) = hit.expect("the sideways sweep passes through the resting stone");
    assert!(k > 0 && k < motion.tcp.len(), "first hit at sample {k}");
    assert!(d < 0.15);
    // raised 3 m above it the same sweep is clear
    let high: Vec<Isometry3<f64>> = motion
        .tcp
        .iter()
        .map(|t| Translation3::new(0.0, 0.0, 3.0) * t)
        .collect();
    assert!(carry::sweep_hit(&high, &held, &obstacles, 0.15).is_none());
    // clearance 0 turns the test off
    assert!(carry::sweep_hit(&motion.tcp, &held, &obstacles, 0.0).is_none());
}

#[test]
fn the_speed_guard_names_a_fast_stone() {
    let (mut world, _) = scene();
    // the carried stone moves 0.25 m per step (a kinematic body): not a fault, it is
    // excluded; nothing else moves
    assert!(carry::check_speeds(&world.site, Some(StoneId(1)), 10.0).is_ok());
    let t = world.site.stone_pose(StoneId(1)).unwrap();
    world
        .site
        .move_carried_stone(StoneId(1), &(Translation3::new(0.0, 0.0, 0.5) * t))
        .unwrap();
    world.site.step();
    let (id, v) = carry::fastest_stone(&world.site, None).unwrap();
    assert_eq!(id, StoneId(1));
    assert!(v > 10.0, "{v}");
    let e = carry::check_speeds(&world.site, None, 10.0).unwrap_err();
    assert!(e.to_string().contains("simulation fault: stone 1"), "{e}");
}
