//! End to end: a small relocation (3 stones, 2 rounds, quick settings) in the debug
//! profile; inventory tracking checked against the simulator's truth.

use std::path::PathBuf;

use relocate_mission::{RelocateConfig, RelocateError, centroid_errors, run};

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("relocate-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn small_relocation_tracks_every_stone() {
    let out = out_dir("small");
    let cfg = RelocateConfig {
        stones: 3,
        rounds: 2,
        seed: 2,
        out: out.clone(),
        grasp_samples: 300,
        swing_step: 3f64.to_radians(),
        quiet: true,
        ..RelocateConfig::default()
    };
    let o = run(&cfg).expect("mission runs");
    let r = &o.report;
    eprintln!("{}", relocate_mission::summary(r));
    assert!(r.complete);
    assert_eq!(r.mission, "relocate");
    assert_eq!(r.rounds, Some(2));
    assert_eq!(r.stones.len(), 3);
    assert_eq!(o.truth.len(), 3, "every stone segmented into the inventory");
    assert_eq!(r.objects_tracked, Some(3));
    assert!(r.grasp_successes <= r.grasp_attempts);
    assert!(
        r.stones_placed >= 2,
        "relocated every round: {}",
        r.stones_placed
    );
    let errs = centroid_errors(&o);
    assert_eq!(errs.len(), 3);
    for (name, e) in &errs {
        assert!(
            *e <= 0.05,
            "{name}: inventory centroid {e:.3} m off the truth"
        );
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    for k in [
        "mission",
        "seed",
        "stones_total",
        "stones_placed",
        "grasp_attempts",
        "grasp_successes",
        "slips",
        "stable",
        "stage_seconds",
        "wall_clock_s",
        "rounds",
        "objects_tracked",
    ] {
        assert!(v.get(k).is_some(), "report.json lacks {k}");
    }
    assert_eq!(v["objects_tracked"].as_u64(), Some(3));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn bad_input_is_refused() {
    for cfg in [
        RelocateConfig {
            stones: 0,
            ..RelocateConfig::default()
        },
        RelocateConfig {
            rounds: 0,
            ..RelocateConfig::default()
        },
        RelocateConfig {
            targets: Some(vec![[5.0, 5.0]]),
            ..RelocateConfig::default()
        },
        RelocateConfig {
            targets: Some(vec![[f64::NAN, 5.0]; 8]),
            ..RelocateConfig::default()
        },
        RelocateConfig {
            volume_range: [1.0, 0.5],
            ..RelocateConfig::default()
        },
    ] {
        let cfg = RelocateConfig {
            out: out_dir("bad"),
            quiet: true,
            ..cfg
        };
        assert!(matches!(run(&cfg), Err(RelocateError::Input(_))), "{cfg:?}");
    }
}
