//! End to end: a small wall (5 stones) with coarse settings, asserting on its report.

use std::path::PathBuf;

use wall_mission::{MissionError, WallMissionConfig, run};

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wall-mission-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn small_wall_end_to_end() {
    let out = out_dir("small");
    let cfg = WallMissionConfig {
        stones: 5,
        seed: 3,
        out: out.clone(),
        // a short, low wall that 5 stones can start
        wall: [2.5, 1.2, 1.4, 1.0],
        grasp_samples: 250,
        recon_cell: 0.06,
        planner_physics_candidates: 2,
        swing_step: 4f64.to_radians(),
        quiet: true,
        ..WallMissionConfig::default()
    };
    let r = run(&cfg).expect("mission runs");
    assert!(r.complete);
    assert_eq!(r.stones_total, 5);
    assert_eq!(r.stones.len(), 5);
    // honest floor: at least 3 of 5 stones in the wall, the wall standing
    assert!(
        r.stones_placed >= 3,
        "placed {} of 5: {:#?}",
        r.stones_placed,
        r.stones
    );
    assert!(
        r.stable,
        "max settle displacement {}",
        r.max_settle_displacement_m
    );
    assert!(
        r.placement_deviation_mean_m < 0.15,
        "{}",
        r.placement_deviation_mean_m
    );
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
    let err = wall_mission::target_from_mesh(&m)
        .err()
        .expect("open mesh refused");
    assert!(err.to_string().contains("not a closed"), "{err}");
}
