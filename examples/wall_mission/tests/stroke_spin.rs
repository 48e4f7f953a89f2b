//! Session 23, the place stroke's spin re-measure: a stroke that stops more than
//! `stroke_spin` short of the planned pose measures the held stone again on a spin scan
//! (only when no spin scan was made for this placement) and strokes once more.

use wall_mission::{WallMissionConfig, stroke_spin_due};

#[test]
fn only_a_stroke_short_by_more_than_the_gap_is_measured_again() {
    assert!(!stroke_spin_due(0.1, 0.0, false));
    assert!(!stroke_spin_due(0.1, 0.1, false));
    assert!(stroke_spin_due(0.1, 0.1001, false));
    assert!(stroke_spin_due(0.1, 0.65, false));
}

#[test]
fn a_placement_already_spun_is_not_spun_again() {
    for short in [0.0, 0.2, 2.0] {
        assert!(!stroke_spin_due(0.1, short, true));
    }
}

#[test]
fn the_option_is_off_by_default_and_reaches_the_place_parameters() {
    let mut cfg = WallMissionConfig::default();
    assert_eq!(cfg.inhand_params().stroke_spin, None);
    cfg.stroke_spin = Some(0.1);
    assert_eq!(cfg.inhand_params().stroke_spin, Some(0.1));
}
