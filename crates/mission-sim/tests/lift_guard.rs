//! `mission_sim::carry::move_guarded`, the straight move the pick's lift runs on
//! (`Ctx::try_grasp`), and `Ctx::plan_and_move` / `Ctx::transfer` while carrying (the
//! place's transfer, back-outs): a carried stone driven sideways into a resting stone stops
//! at the contact (the arm's force limit) instead of shoving it; a clear lift runs to its end.

mod support;

use mission_sim::carry::{self, CarryCheck};
use mission_sim::field::{Ctx, Robot, World};
use mission_sim::progress::Progress;
use mission_sim::site::StoneId;

use nalgebra::{Isometry3, Translation3, Vector3};

/// The scene of [`support::carried_beside_resting`] (stone 0 resting at (5, 0); stone 1
/// carried at the TCP beside it at (5, -1.6)) with `act` run on it from the TCP pose; returns
/// the world and robot after it, the start TCP, the resting stone's position before, and
/// what `act` returned.
fn carried_scene<T>(
    act: impl FnOnce(&mut Ctx<'_>, Isometry3<f64>) -> T,
) -> (World, Robot, Isometry3<f64>, Vector3<f64>, T) {
    let (mut world, mut robot, tcp) = support::carried_beside_resting();
    let before = support::resting_position(&world);
    let progress = Progress::new(1, true);
    let mut ctx = Ctx {
        world: &mut world,
        robot: &mut robot,
        progress: &progress,
    };
    let out = act(&mut ctx, tcp);
    (world, robot, tcp, before, out)
}

#[test]
fn a_guarded_move_into_a_resting_stone_stops_and_leaves_it() {
    let (world, mut robot, tcp, before, r) = carried_scene(|ctx, tcp| {
        let goal = Translation3::new(0.0, 3.2, 0.0) * tcp;
        carry::move_guarded(ctx, &[tcp, goal], &CarryCheck::default())
    });
    let why = r.expect_err("the arm must stop at the contact");
    assert!(why.is_carry_stopped(), "{why}");
    // the arm stopped part of the way: its joints are those of a sample short of the goal
    let now = robot.rig.tcp_pose().unwrap();
    let went = (now.translation.vector - tcp.translation.vector).norm();
    assert!(went > 0.05 && went < 3.0, "the TCP went {went:.3} m");
    let moved = (support::resting_position(&world) - before).norm();
    assert!(moved < 0.05, "the resting stone moved {moved:.3} m");
    assert!(carry::check_speeds(&world.site, Some(StoneId(1)), 1.0).is_ok());
}

#[test]
fn a_clear_lift_runs_to_its_end() {
    let (world, mut robot, tcp, _, r) = carried_scene(|ctx, tcp| {
        let up = Translation3::new(0.0, 0.0, 0.5) * tcp;
        carry::move_guarded(ctx, &[tcp, up], &CarryCheck::default())
    });
    let up = Translation3::new(0.0, 0.0, 0.5) * tcp;
    let run = r.expect("nothing is in the way");
    assert_eq!(run.executed, run.samples);
    assert!(run.stalled.is_none());
    let now = robot.rig.tcp_pose().unwrap();
    assert!((now.translation.vector - up.translation.vector).norm() < 1e-3);
    // the carried stone went up with the TCP
    let z = world.site.stone_pose(StoneId(1)).unwrap().translation.z;
    let z_expected = (up * world.carried.unwrap().1).translation.z;
    assert!((z - z_expected).abs() < 1e-3, "{z} vs {z_expected}");
}

#[test]
fn plan_and_move_while_carrying_stops_at_the_contact() {
    // session 31: the place's transfer ran unguarded and drove a carried stone into the
    // wall's top (two placed stones launched off the site)
    let (world, mut robot, tcp, before, r) = carried_scene(|ctx, tcp| {
        let goal = Translation3::new(0.0, 3.2, 0.0) * tcp;
        ctx.plan_and_move(&[tcp, goal], true)
    });
    let why = r.expect_err("the arm must stop at the contact");
    assert!(why.is_carry_stopped(), "{why}");
    assert!(why.to_string().starts_with("carry stopped: "), "{why}");
    // the joints reached are kept: the TCP is part of the way, not at the start or the goal
    let now = robot.rig.tcp_pose().unwrap();
    let went = (now.translation.vector - tcp.translation.vector).norm();
    assert!(went > 0.05 && went < 3.0, "the TCP went {went:.3} m");
    // and the carried stone is where the kept joints put it (robot and simulator agree)
    let (id, t_tcp_stone) = world.carried.unwrap();
    let at = world.site.stone_pose(id).unwrap().translation.vector;
    assert!(((now * t_tcp_stone).translation.vector - at).norm() < 1e-3);
    let moved = (support::resting_position(&world) - before).norm();
    assert!(moved < 0.05, "the resting stone moved {moved:.3} m");
    assert!(carry::check_speeds(&world.site, Some(StoneId(1)), 1.0).is_ok());
}

#[test]
fn a_transfer_that_stops_at_a_contact_tries_no_other_height() {
    // a transfer is lift, swing, descend: the descent onto the resting stone's place
    // presses the carried stone into it; the transfer ends there with "carry stopped"
    // instead of trying the next transport height from where it started
    let (world, mut robot, tcp, before, r) =
        carried_scene(|ctx, tcp| ctx.transfer(&(Translation3::new(0.0, 1.6, 0.0) * tcp)));
    let goal = Translation3::new(0.0, 1.6, 0.0) * tcp;
    let why = r.expect_err("the descent meets the resting stone");
    assert!(why.is_carry_stopped(), "{why}");
    let now = robot.rig.tcp_pose().unwrap();
    assert!((now.translation.vector - goal.translation.vector).norm() > 0.05);
    let moved = (support::resting_position(&world) - before).norm();
    assert!(moved < 0.05, "the resting stone moved {moved:.3} m");
}
