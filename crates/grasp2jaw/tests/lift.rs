//! Small version of the rapier lift trials (`examples/lift_trials.rs`): the
//! top-ranked grasp planned on a simulated scan must lift each of 3 fixture
//! boulders 1.5 m without slip. Skipped (with a message) if the fixtures are
//! absent.

mod support;

use grasp2jaw::Gripper;
use support::lift_sim::{
    FollowClosing, LiftConfig, Outcome, ScanAtRest, boulder_dir, load_stones, run_trial,
};

#[test]
fn top_grasp_lifts_three_boulders_without_slip() {
    let dir = boulder_dir();
    if !dir.join("manifest.json").exists() {
        eprintln!("fixtures/stones/boulders absent: lift test skipped");
        return;
    }
    let stones = load_stones(&dir).expect("fixture stones");
    let mut cfg = LiftConfig::default();
    // Fewer hypotheses keep the debug-profile test short; the example runs
    // the full 2000 × 10.
    cfg.planner.num_samples = 300;
    let g = Gripper::heap();
    for (i, target) in [0usize, 1, 2].into_iter().enumerate() {
        let r = run_trial(&stones, target, &g, &cfg, 7 + i as u64);
        eprintln!("{r:?}");
        assert_eq!(r.outcome, Outcome::Lifted, "{r:?}");
        assert!(r.max_slip <= cfg.slip_threshold, "{r:?}");
        assert!(r.lifted >= cfg.lift_height - cfg.slip_threshold, "{r:?}");
    }
}

/// `LiftConfig::follow_closing`: on a trial where the coupled jaws push the
/// stone 15 cm along the closing axis (dev seed 4, stone b003: planned shift
/// +0.152 m), the arm's lateral compliance moves the palm the other way
/// instead, and the stone moves less than half as far.
#[test]
fn arm_following_the_closing_moves_the_palm_instead_of_the_stone() {
    let dir = boulder_dir();
    if !dir.join("manifest.json").exists() {
        eprintln!("fixtures/stones/boulders absent: follow test skipped");
        return;
    }
    let stones = load_stones(&dir).expect("fixture stones");
    let g = Gripper::heap();
    // Both in the session-11 scene (scanned right after the settle), where
    // this push was found.
    let fixed = LiftConfig {
        follow_closing: None,
        scan_at_rest: None,
        ..LiftConfig::default()
    };
    let r0 = run_trial(&stones, 3, &g, &fixed, 4003);
    let follow = LiftConfig {
        follow_closing: Some(FollowClosing::default()),
        scan_at_rest: None,
        ..LiftConfig::default()
    };
    let r1 = run_trial(&stones, 3, &g, &follow, 4003);
    eprintln!(
        "fixed: stone shift {:+.3} m; follow: stone shift {:+.3} m, palm {:+.3} m",
        r0.shift_closing, r1.shift_closing, r1.follow_shift
    );
    assert_eq!(r0.follow_shift, 0.0);
    assert!(r0.shift_closing.abs() > 0.1, "{r0:?}");
    assert!(
        r1.shift_closing.abs() < 0.5 * r0.shift_closing.abs(),
        "{r1:?}"
    );
    assert!(r1.follow_shift.abs() > 0.08, "{r1:?}");
    assert!(
        r1.follow_shift.signum() != r0.shift_closing.signum(),
        "{r1:?}"
    );
}

/// `LiftConfig::scan_at_rest`: on a trial whose target is still rocking
/// after the 2 s settle (dev seed 4, stone b001: it turns 4.3 deg during the
/// approach without any gripper contact), waiting for rest before the scan
/// leaves it still while the gripper approaches.
#[test]
fn scanning_at_rest_stops_the_target_turning_during_the_approach() {
    let dir = boulder_dir();
    if !dir.join("manifest.json").exists() {
        eprintln!("fixtures/stones/boulders absent: rest test skipped");
        return;
    }
    let stones = load_stones(&dir).expect("fixture stones");
    let g = Gripper::heap();
    // Without the arm's follow, so only the scan time differs.
    let old = LiftConfig {
        follow_closing: None,
        scan_at_rest: None,
        ..LiftConfig::default()
    };
    let r0 = run_trial(&stones, 1, &g, &old, 4001);
    let rest = LiftConfig {
        scan_at_rest: Some(ScanAtRest::default()),
        ..old.clone()
    };
    let r1 = run_trial(&stones, 1, &g, &rest, 4001);
    eprintln!(
        "turn during the approach: default {:.2} deg (gripper force {:.0} N), at rest {:.2} deg",
        r0.turn_approach.to_degrees(),
        r0.approach_force,
        r1.turn_approach.to_degrees()
    );
    assert!(r0.approach_force < 1.0, "{r0:?}");
    assert!(r0.turn_approach > 2f64.to_radians(), "{r0:?}");
    assert!(r1.turn_approach < 0.5f64.to_radians(), "{r1:?}");
}
