//! The stock-field layout: footprints keep their gap, keep-out regions stay free, a full
//! field and bad input are errors.

use proptest::prelude::*;
use wall_mission::{
    STOCK_INNER_RADIUS, StockArea, WallMissionConfig, lay_out_stock_field, mission_stock_area,
    stock_layout,
};

fn area() -> StockArea {
    StockArea {
        radius: [3.7, 6.6],
        inner_edge: 2.95,
        keep_out_boxes: vec![[-3.5, 2.6, 3.5, 6.6]],
        keep_out_discs: vec![[-0.714, -3.732, 0.9]],
        step: 0.05,
    }
}

fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt()
}

#[test]
fn thirty_boulder_footprints_fit_half_a_metre_apart() {
    // footprint radii of the default field's size range (0.35..0.7 m)
    let radii: Vec<f64> = (0..30)
        .map(|k| 0.35 + 0.35 * ((k * 7) % 30) as f64 / 29.0)
        .collect();
    let l = stock_layout(&radii, 0.5, &area()).expect("fits");
    assert_eq!(l.len(), 30);
    for i in 0..30 {
        for j in 0..i {
            assert!(dist(l[i], l[j]) >= radii[i] + radii[j] + 0.5 - 1e-9);
        }
        let r = dist(l[i], (0.0, 0.0));
        assert!((3.7 - 1e-9..=6.6 + 1e-9).contains(&r), "stone {i} at r {r}");
        assert!(r - radii[i] >= 2.95 - 1e-9);
        assert!(dist(l[i], (-0.714, -3.732)) >= 0.9 + radii[i] + 0.5 - 1e-9);
    }
}

#[test]
fn a_full_field_is_an_error_that_says_how_many_fitted() {
    let radii = vec![0.6; 200];
    let e = stock_layout(&radii, 0.5, &area()).unwrap_err().to_string();
    assert!(e.contains("stock field full"), "{e}");
    assert!(e.contains("of 200 fitted"), "{e}");
}

#[test]
fn bad_input_is_an_error() {
    assert!(stock_layout(&[0.5, f64::NAN], 0.5, &area()).is_err());
    assert!(stock_layout(&[0.5], -0.1, &area()).is_err());
    let mut a = area();
    a.radius = [5.0, 4.0];
    assert!(stock_layout(&[0.5], 0.5, &a).is_err());
}

#[test]
fn the_mission_layout_lowers_the_gap_then_raises_the_outer_radius_then_lowers_a_raised_inner_one() {
    // 30 stones fit at 0.5 m: one note, the layout of stock_layout itself
    let radii: Vec<f64> = (0..30)
        .map(|k| 0.35 + 0.35 * ((k * 7) % 30) as f64 / 29.0)
        .collect();
    let f = lay_out_stock_field(&radii, 0.5, &area()).expect("fits");
    assert_eq!(f.centres, stock_layout(&radii, 0.5, &area()).expect("fits"));
    assert_eq!((f.gap, f.outer_radius, f.notes.len()), (0.5, 6.6, 1));
    // the fewest stones of 0.6 m that do not fit 0.2 m apart within 6.6 m: the gap goes
    // down to 0.2 m before the field grows outward
    let n = (30..80)
        .find(|&n| stock_layout(&vec![0.6; n], 0.2, &area()).is_err())
        .expect("a count that needs more room");
    let radii = vec![0.6; n];
    let f = lay_out_stock_field(&radii, 0.5, &area()).expect("fits");
    assert!((f.gap - 0.2).abs() < 1e-9, "gap {}", f.gap);
    assert!(f.outer_radius > 6.6, "outer {}", f.outer_radius);
    assert!(f.notes.iter().any(|n| n.contains("gap lowered")));
    assert!(f.notes.iter().any(|n| n.contains("outer radius raised")));
    // the same stones from an inner radius of 5.5 m do not fit even at 7.2 m: the inner radius
    // comes back toward the default, and every centre lies at or beyond where it stopped
    let mut a = area();
    a.radius[0] = 5.5;
    let f = lay_out_stock_field(&radii, 0.5, &a).expect("fits after lowering");
    assert_eq!(f.centres.len(), n);
    let lowered = f
        .notes
        .iter()
        .filter(|n| n.contains("inner radius lowered by 0.1 m"))
        .count();
    assert!(lowered >= 1, "{:?}", f.notes);
    let inner = (5.5 - 0.1 * lowered as f64).max(STOCK_INNER_RADIUS);
    for c in &f.centres {
        assert!(
            dist(*c, (0.0, 0.0)) >= inner - 1e-6,
            "centre {c:?} inside {inner}"
        );
    }
    // and a field that fits nowhere is still an error
    assert!(lay_out_stock_field(&vec![0.6; 200], 0.5, &a).is_err());
}

#[test]
fn the_mission_area_starts_at_the_configured_inner_radius() {
    let cfg = WallMissionConfig::default();
    let a = mission_stock_area(&cfg, &nalgebra::Vector3::new(0.0, 4.6, 0.0));
    assert_eq!(a.radius, [STOCK_INNER_RADIUS, 6.6]);
    let cfg = WallMissionConfig {
        stock_inner_radius: 4.0,
        ..Default::default()
    };
    assert!(cfg.validate().is_ok());
    let a = mission_stock_area(&cfg, &nalgebra::Vector3::new(0.0, 4.6, 0.0));
    assert_eq!(a.radius, [4.0, 6.6]);
    for bad in [0.0, 6.7, f64::NAN] {
        let cfg = WallMissionConfig {
            stock_inner_radius: bad,
            ..Default::default()
        };
        assert!(cfg.validate().is_err(), "{bad}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn footprints_never_closer_than_the_gap(
        radii in proptest::collection::vec(0.2f64..0.8, 1..16),
        gap in 0.0f64..0.8,
    ) {
        if let Ok(l) = stock_layout(&radii, gap, &area()) {
            prop_assert_eq!(l.len(), radii.len());
            for i in 0..l.len() {
                for j in 0..i {
                    prop_assert!(dist(l[i], l[j]) >= radii[i] + radii[j] + gap - 1e-9);
                }
                // outside the wall's box by the gap
                let (x, y) = l[i];
                let dx = (-3.5 - x).max(x - 3.5).max(0.0);
                let dy = (2.6 - y).max(y - 6.6).max(0.0);
                prop_assert!((dx * dx + dy * dy).sqrt() >= radii[i] + gap - 1e-9);
            }
        }
    }
}
