//! The stock-field layout: footprints keep their gap, keep-out regions stay free, a full
//! field and bad input are errors.

use proptest::prelude::*;
use wall_mission::{StockArea, stock_layout};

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
