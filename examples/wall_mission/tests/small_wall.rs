//! End to end: a small wall (5 stones, `--quick` settings) in the debug profile, asserting on
//! its report.

use std::path::PathBuf;

use wall_mission::{MissionError, WallMissionConfig, run};

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wall-mission-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Runs in CI in the debug profile (≈ 80 s of test time on the 2-core machine). Until
/// session 3 it was ignored: rapier 0.36's query-only collision update, which the site used
/// to refresh ray queries, left new and re-typed bodies out of the island manager (debug
/// assertions fired; stones added between steps were not simulated at all).
#[test]
fn small_wall_end_to_end() {
    let out = out_dir("small");
    // the configuration of `wall_mission --stones 5 --seed 3 --quick`
    let cfg = WallMissionConfig {
        stones: 5,
        seed: 3,
        out: out.clone(),
        grasp_samples: 300,
        recon_cell: 0.06,
        planner_physics_candidates: 2,
        swing_step: 3f64.to_radians(),
        quiet: true,
        ..WallMissionConfig::default()
    };
    let r = run(&cfg).expect("mission runs");
    eprintln!("{}", wall_mission::summary(&r));
    assert!(r.complete);
    assert_eq!(r.mission, "wall");
    assert_eq!(r.seed, 3);
    assert_eq!(r.stones_total, 5);
    assert_eq!(r.stones.len(), 5);
    assert!(
        r.stones_placed >= 1,
        "placed {} of 5: {:#?}",
        r.stones_placed,
        r.stones
    );
    // aggregates agree with the per-stone records
    let placed: Vec<_> = r.stones.iter().filter(|s| s.status == "placed").collect();
    assert_eq!(r.stones_placed, placed.len());
    assert!(r.placements_out_of_wall <= r.stones_placed);
    assert_eq!(
        r.grasp_attempts,
        r.stones.iter().map(|s| s.grasp_attempts).sum::<usize>()
    );
    assert!(r.grasp_successes <= r.grasp_attempts);
    assert!(r.grasp_successes >= r.stones_placed);
    assert!(r.slips <= r.grasp_attempts);
    assert!((0.0..=1.0).contains(&r.first_attempt_success));
    assert!((0.0..=1.0).contains(&r.face_within_10cm_fraction));
    assert!(r.attempts_per_placement >= 1.0);
    assert!(r.face_deviation_mean_m.is_finite() && r.face_deviation_mean_m >= 0.0);
    assert!(r.max_settle_displacement_m.is_finite() && r.max_settle_displacement_m >= 0.0);
    assert_eq!(r.stable, r.max_settle_displacement_m <= 0.02);
    assert!(r.wall_clock_s > 0.0);
    let mut devs = Vec::new();
    for s in &placed {
        assert!(s.grasp_successes >= 1);
        assert!(s.planned_pose.is_some());
        assert!(s.in_wall.is_some());
        // a deviation is a measurement only where the ICP refinement succeeded
        match s.placement_deviation_m {
            Some(d) => {
                assert!(d.is_finite() && d < 0.5, "{}: deviation {d}", s.name);
                assert!(s.refined_pose.is_some());
                devs.push(d);
            }
            None => {
                assert!(s.refined_pose.is_none());
                assert!(s.reason.as_deref().is_some_and(|m| m.contains("ICP")));
            }
        }
    }
    let mean = if devs.is_empty() {
        0.0
    } else {
        devs.iter().sum::<f64>() / devs.len() as f64
    };
    assert!((r.placement_deviation_mean_m - mean).abs() < 1e-9);
    // every stone that is not placed says why
    for s in r.stones.iter().filter(|s| s.status != "placed") {
        assert!(s.reason.is_some(), "{} has no reason", s.name);
    }
    let text = std::fs::read_to_string(out.join("report.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for k in [
        "mission",
        "seed",
        "stones_total",
        "stones_placed",
        "placements_out_of_wall",
        "grasp_attempts",
        "grasp_successes",
        "slips",
        "reorientations",
        "attempts_per_placement",
        "placement_deviation_mean_m",
        "face_deviation_mean_m",
        "face_within_10cm_fraction",
        "stable",
        "max_settle_displacement_m",
        "stage_seconds",
        "wall_clock_s",
        "grasp_cost_table",
    ] {
        assert!(v.get(k).is_some(), "report.json lacks {k}");
    }
    // the file is the final report, not an intermediate one
    assert_eq!(v["complete"], serde_json::Value::Bool(true));
    assert_eq!(v["stones_placed"].as_u64(), Some(r.stones_placed as u64));
    assert_eq!(v["stones"].as_array().map(|a| a.len()), Some(5));
    assert!(
        v["stage_seconds"]
            .as_object()
            .is_some_and(|m| !m.is_empty())
    );
    for f in [
        "elevation.svg",
        "as_built.obj",
        "as_built.ply",
        "target.ply",
        "grasp_costs.svg",
    ] {
        let len = std::fs::metadata(out.join(f)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 100, "{f} missing or empty");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn bad_input_is_refused() {
    let zero = WallMissionConfig {
        stones: 0,
        out: out_dir("zero"),
        quiet: true,
        ..WallMissionConfig::default()
    };
    assert!(matches!(run(&zero), Err(MissionError::Input(_))));
    // an output "folder" below a regular file cannot be created
    let file = std::env::temp_dir().join(format!("wall-mission-file-{}", std::process::id()));
    std::fs::write(&file, b"x").unwrap();
    let bad_out = WallMissionConfig {
        out: file.join("sub"),
        quiet: true,
        ..WallMissionConfig::default()
    };
    assert!(matches!(run(&bad_out), Err(MissionError::Output { .. })));
    let _ = std::fs::remove_file(&file);
    // an open target mesh (one triangle missing)
    let mut m =
        wall_mission::wall_prism([5.0, 3.0, 1.6, 0.9], &wall_mission::default_wall_frame(5.0));
    m.triangles.pop();
    let err = wall_mission::target_from_mesh(&m).expect_err("open mesh refused");
    assert!(err.to_string().contains("not a closed"), "{err}");
}
