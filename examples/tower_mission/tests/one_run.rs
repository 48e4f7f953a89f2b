//! One mission run in the debug profile, judged by its report.json; bad input exits 2.

use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tower_mission"))
}

#[test]
fn bad_input_exits_2() {
    for args in [
        &["--runs", "0"][..],
        &["--runs", "many"],
        &["--seed", "-1"],
        &["--bogus"],
        &["--set", "granite"],
        &["--pool", "some"],
        &["--collider", "spheres"],
        &["--state", "oracle"],
        &["--redetect", "icp"],
        &["--grasp-samples", "0"],
        &["--mount", "wrist"],
        &["--jaw-swap", "maybe"],
        &["--search-retries", "9"],
        &["--search-retries", "x"],
        &["--look-ahead", "9"],
        &["--look-ahead", "-1"],
        &["--check", "hull"],
        &["--check-copies", "0"],
        &["--check-copies", "9"],
        &["--min-view2", "low"],
        &["--min-view2", "NaN"],
        &["--execution", "arm"],
        &["--support-fallback", "yes"],
        &["--retry-support", "both"],
        &["--state-fallback", "maybe"],
        &["--assign-views", "second"],
        &["--look-when", "sometimes"],
        &["--look-when", "above-x"],
        &["--look-when", "above--1"],
        &["--more-retries", "9"],
        &["--first-run", "1000001"],
        &["--out", "/proc/no/such/dir"],
    ] {
        let out = bin().args(args).output().expect("run binary");
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(!out.stderr.is_empty(), "{args:?}: no message");
    }
}

#[test]
fn one_run_writes_a_consistent_report() {
    let dir = std::env::temp_dir().join(format!("tower_mission_test_{}", std::process::id()));
    let out = bin()
        .args(["--runs", "1", "--seed", "1", "--out"])
        .arg(&dir)
        .output()
        .expect("run binary");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(dir.join("report.json")).expect("report.json");
    let r: serde_json::Value = serde_json::from_str(&text).expect("json");
    assert_eq!(r["mission"], "tower");
    assert_eq!(r["complete"], true);
    assert_eq!(r["runs"], 1);
    assert_eq!(r["stones_total"], 6);
    let run = &r["per_run"][0];
    assert_eq!(run["stones"].as_array().map(Vec::len), Some(6));
    // every table stone has a detection record; detections are within 1 cm of the truth
    let dets = run["detections"].as_array().expect("detections");
    assert_eq!(dets.len(), 6);
    assert!(
        dets.iter().any(|d| d["detected"] == true),
        "nothing detected"
    );
    for d in dets.iter().filter(|d| d["detected"] == true) {
        assert!(d["error_m"].as_f64().expect("error") < 0.01, "{d}");
    }
    // at least the first stone was placed, re-detected and its deviation measured
    let levels = run["levels"].as_array().expect("levels");
    assert!(!levels.is_empty(), "no stone placed: {}", run["failure"]);
    let dev = levels[0]["placement_deviation_m"]
        .as_f64()
        .expect("deviation");
    assert!(dev.is_finite() && dev < 0.02, "deviation {dev}");
    let f = r["all_four_fraction"].as_f64().expect("fraction");
    assert_eq!(f, if run["all_four"] == true { 1.0 } else { 0.0 });
    assert!(run["all_four"] == true || run["failure"].is_string());
    let _ = std::fs::remove_dir_all(&dir);
}
