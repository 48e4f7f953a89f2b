//! Session 20, the place stroke's check: a stroke that stops more than `stroke_retry` short
//! of the planned pose is tried once more straight down, and with `stroke_abort` a second
//! short stroke puts the stone back instead of releasing it.

use wall_mission::{InHandParams, StrokeNext, WallMissionConfig, stroke_next};

fn params(retry: Option<f64>, abort: bool) -> InHandParams {
    InHandParams {
        multistart: false,
        spin: false,
        min_support: 0.5,
        stroke_retry: retry,
        stroke_abort: abort,
        stroke_spin: None,
        global: false,
    }
}

#[test]
fn without_the_check_every_stroke_releases() {
    let p = params(None, true);
    for short in [0.0, 0.05, 0.3, 2.0] {
        assert_eq!(stroke_next(&p, short, false), StrokeNext::Release);
        assert_eq!(stroke_next(&p, short, true), StrokeNext::Release);
    }
}

#[test]
fn a_short_stroke_is_retried_once_then_put_back_or_released() {
    let abort = params(Some(0.05), true);
    let keep = params(Some(0.05), false);
    // within the gap: released at once
    assert_eq!(stroke_next(&abort, 0.049, false), StrokeNext::Release);
    assert_eq!(stroke_next(&abort, 0.049, true), StrokeNext::Release);
    // short: straight down once
    assert_eq!(stroke_next(&abort, 0.21, false), StrokeNext::StraightDown);
    assert_eq!(stroke_next(&keep, 0.21, false), StrokeNext::StraightDown);
    // still short after the retry: put back with the abort, else released
    assert_eq!(stroke_next(&abort, 0.21, true), StrokeNext::PutBack);
    assert_eq!(stroke_next(&keep, 0.21, true), StrokeNext::Release);
}

#[test]
fn the_mission_config_passes_the_check_on_and_defaults_it_off() {
    let mut cfg = WallMissionConfig::default();
    assert_eq!(cfg.inhand_params().stroke_retry, None);
    assert!(!cfg.inhand_params().stroke_abort);
    cfg.stroke_retry = Some(0.05);
    cfg.stroke_abort = true;
    let p = cfg.inhand_params();
    assert_eq!(p.stroke_retry, Some(0.05));
    assert!(p.stroke_abort);
}
