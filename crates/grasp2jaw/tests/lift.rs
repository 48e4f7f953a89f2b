//! Small version of the rapier lift trials (`examples/lift_trials.rs`): the
//! top-ranked grasp planned on a simulated scan must lift each of 3 fixture
//! boulders 1.5 m without slip. Skipped (with a message) if the fixtures are
//! absent.

mod support;

use grasp2jaw::Gripper;
use support::lift_sim::{LiftConfig, Outcome, boulder_dir, load_stones, run_trial};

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
