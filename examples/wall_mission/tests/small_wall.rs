//! End to end: a small wall (5 stones) with coarse settings, asserting on its report.

use std::path::PathBuf;

use wall_mission::{MissionError, WallMissionConfig, run};

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wall-mission-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
#[ignore = "rapier 0.36 debug assertion 'stale cached body qualification table' when a stone switches kinematic/dynamic; passes the release run, run with --release -- --ignored"]
fn small_wall_end_to_end() {
    let out = out_dir("small");
    // the configuration of `wall_mission --stones 5 --seed 3 --quick` (release run: 2 of 5
    // placed, see the mission-sim README)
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
    assert!(r.complete);
    assert_eq!(r.stones_total, 5);
    assert_eq!(r.stones.len(), 5);
    // honest floor from the measured run: at least 2 of 5 stones placed
    assert!(
        r.stones_placed >= 2,
        "placed {} of 5: {:#?}",
        r.stones_placed,
        r.stones
    );
    for s in r.stones.iter().filter(|s| s.status == "placed") {
        let d = s
            .placement_deviation_m
            .expect("placed stones carry a deviation");
        assert!(d.is_finite() && d < 0.5, "{}: deviation {d}", s.name);
        assert!(s.grasp_successes >= 1);
    }
    // every stone that is not placed says why
    for s in r.stones.iter().filter(|s| s.status != "placed") {
        assert!(s.reason.is_some(), "{} has no reason", s.name);
    }
    assert!(r.grasp_attempts >= r.stones_placed);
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
    ] {
        assert!(v.get(k).is_some(), "report.json lacks {k}");
    }
    assert!(out.join("elevation.svg").exists());
    assert!(out.join("as_built.obj").exists());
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
