//! (session 26) The tilt filter before HEAP moves (`--reach-tilt-filter DEG`,
//! `graspcheck::choose_by_tilt`): a goal that turns the stone's vertical far over has no
//! grasp HEAP reaches at both ends, the same goal turned only about the vertical has one,
//! and the filter takes the second.

use mission_sim::field::Ctx;
use mission_sim::progress::Progress;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use wall_mission::WallMissionConfig;
use wall_mission::graspcheck::{CheckCandidate, check_stone, planned_tilt_deg, select_by_tilt};
use wall_mission::harness::{LoneStone, lone_known_stone};

#[test]
fn a_goal_turned_over_is_unreachable_and_the_filter_takes_the_upright_one() {
    let cfg = WallMissionConfig::default();
    let seed = 6;
    let LoneStone {
        mut world,
        mut robot,
        t0,
        inv,
        ..
    } = lone_known_stone(&cfg, seed).expect("set-up");
    // a goal 4.7 m in front of the cabin, 0.6 m above where the stone lies (a second
    // course): turned over (150° about a horizontal axis) and turned about the vertical only
    let at = Translation3::new(0.0, 4.7, t0.translation.vector.z + 0.6);
    let over = Isometry3::from_parts(
        at,
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 150f64.to_radians()) * t0.rotation,
    );
    let upright = Isometry3::from_parts(
        at,
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 90f64.to_radians()) * t0.rotation,
    );
    assert!((planned_tilt_deg(&t0.rotation, &over) - 150.0).abs() < 1e-6);
    assert!(planned_tilt_deg(&t0.rotation, &upright) < 1e-6);
    let progress = Progress::new(1, true);
    let mut ctx = Ctx {
        world: &mut world,
        robot: &mut robot,
        progress: &progress,
    };
    // HEAP's reach decides: no grasp of the stone reaches the turned-over goal, one reaches
    // the upright goal (the pick's own grasp planning and reach filter)
    let over_check = check_stone(&mut ctx, &inv, &[], &over);
    assert!(over_check.is_err(), "turned over: {over_check:?}");
    let upright_check = check_stone(&mut ctx, &inv, &[], &upright);
    assert!(upright_check.is_ok(), "upright: {upright_check:?}");
    // the filter: the plan's choice (turned over) first, then the upright candidate
    let cand = |t: Isometry3<f64>, cost: f64| CheckCandidate {
        stone: 0,
        t_world_stone: t,
        cost,
        report: None,
    };
    let order = vec![cand(over, f64::NEG_INFINITY), cand(upright, 1.0)];
    let inventory = vec![inv];
    let s = select_by_tilt(&order, &inventory, &[0], 75.0);
    assert_eq!(s.taken, Some(1));
    assert_eq!(s.checks, 2);
    assert!(
        s.results[0].1.contains("tilts its vertical 150 deg"),
        "{:?}",
        s.results
    );
    // a limit beyond the plan's tilt keeps the plan's choice
    assert_eq!(
        select_by_tilt(&order, &inventory, &[0], 160.0).taken,
        Some(0)
    );
    // only the turned-over pose: nothing passes (the mission then builds the plan's choice)
    assert_eq!(
        select_by_tilt(&order[..1], &inventory, &[0], 75.0).taken,
        None
    );
    // a stone missing from the plan map fails its check, it is not taken
    assert_eq!(select_by_tilt(&order, &inventory, &[5], 75.0).taken, None);
}
