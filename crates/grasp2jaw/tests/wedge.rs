//! Wedge check (`PlannerParams::wedge_max_fraction`) on fixture boulder b031
//! (733 kg, 1.35 × 1.02 × 0.48 m), the stone whose top-ranked grasp failed in
//! the lift trials on dev seeds 1–6, 10 and 11. In the trial of dev seed 2
//! (trial seed 2031) the plan's top three ranks close the HEAP jaws across
//! the stone's 1.29 m length at a contact angle φ ≈ 19.7°, where the squeeze
//! pushes the stone out of the jaws' mouth; all three slipped out, while
//! ranks 3 and 4 (across its 0.97 m width, φ ≈ 9.2°) lifted it. Skipped (with
//! a message) if the fixtures are absent.

mod support;

use grasp2jaw::{GraspPlan, Gripper, RankedGrasp};
use support::lift_sim::{LiftConfig, Outcome, boulder_dir, load_stones, plan_trial, run_trial};

fn phi_max(g: &RankedGrasp) -> f64 {
    g.contact_angles[0].max(g.contact_angles[1])
}

#[test]
fn wedge_check_lifts_b031_on_dev_seed_2() {
    let dir = boulder_dir();
    if !dir.join("manifest.json").exists() {
        eprintln!("fixtures/stones/boulders absent: wedge test skipped");
        return;
    }
    let stones = load_stones(&dir).expect("fixture stones");
    let i = stones.iter().position(|s| s.id == "b031").expect("b031");
    let g = Gripper::heap();
    let mut off = LiftConfig::default();
    off.planner.wedge_max_fraction = None;
    let mut on = off.clone();
    on.planner.wedge_max_fraction = Some(0.5);
    let seed = 2000 + i as u64;
    let limit = 0.5 * g.params().friction.atan();
    let (p_off, _) = plan_trial(&stones, i, &g, &off, seed).expect("plan");
    let (p_on, _) = plan_trial(&stones, i, &g, &on, seed).expect("plan");
    let over = |p: &GraspPlan| p.grasps.iter().filter(|g| phi_max(g) > limit).count();
    eprintln!(
        "b031 seed 2: {} grasps, {} with phi > {:.1} deg; top phi without the check {:.1} deg, with it {:.1} deg",
        p_off.grasps.len(),
        over(&p_off),
        limit.to_degrees(),
        phi_max(&p_off.grasps[0]).to_degrees(),
        phi_max(&p_on.grasps[0]).to_degrees()
    );
    // Without the check the top rank opens the mouth beyond the limit.
    assert!(phi_max(&p_off.grasps[0]) > limit);
    assert_eq!(p_off.stats.wedge_rejected, 0);
    // With it: the same grasps, every one within the limit first.
    assert_eq!(p_on.grasps.len(), p_off.grasps.len());
    assert_eq!(p_on.stats.wedge_rejected, over(&p_off));
    let n_ok = p_on.grasps.len() - over(&p_on);
    assert!(n_ok > 0);
    assert!(p_on.grasps[..n_ok].iter().all(|g| phi_max(g) <= limit));
    assert!(p_on.grasps[n_ok..].iter().all(|g| phi_max(g) > limit));
    let key = |g: &RankedGrasp| {
        let t = g.t_map_tcp_place.translation.vector;
        [t.x, t.y, t.z, g.opening_angle].map(|v| (v * 1e6).round() as i64)
    };
    let mut a: Vec<_> = p_off.grasps.iter().map(key).collect();
    let mut b: Vec<_> = p_on.grasps.iter().map(key).collect();
    a.sort_unstable();
    b.sort_unstable();
    assert_eq!(a, b);
    // Executed in the harness: the old top rank slips out, the new one lifts.
    let r_off = run_trial(&stones, i, &g, &off, seed);
    let r_on = run_trial(&stones, i, &g, &on, seed);
    eprintln!("off: {r_off:?}\non: {r_on:?}");
    assert_eq!(r_off.outcome, Outcome::Slipped, "{r_off:?}");
    assert_eq!(r_on.outcome, Outcome::Lifted, "{r_on:?}");
}

#[test]
fn wedge_fraction_outside_0_1_is_an_error() {
    for f in [-0.1, 1.5, f64::NAN] {
        let p = grasp2jaw::PlannerParams {
            wedge_max_fraction: Some(f),
            ..grasp2jaw::PlannerParams::default()
        };
        assert!(p.validate().is_err(), "fraction {f}");
    }
    let p = grasp2jaw::PlannerParams {
        wedge_max_fraction: Some(0.5),
        ..grasp2jaw::PlannerParams::default()
    };
    assert!(p.validate().is_ok());
}
