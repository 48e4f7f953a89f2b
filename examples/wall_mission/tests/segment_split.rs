//! The stock-field segment split (session 20): two stones bridged by low ground points are
//! split into one segment each; a single stone stays whole.

use nalgebra::Point3;
use wall_mission::split_bridged_segment;

/// The top of a dome-shaped stone of radius `r` and height `h` centred at (`x`, `y`), as
/// the cabin sees it: points every 4 cm over its footprint.
fn dome(x: f64, y: f64, r: f64, h: f64) -> Vec<Point3<f64>> {
    let mut out = Vec::new();
    let n = (r / 0.04).ceil() as i32;
    for i in -n..=n {
        for j in -n..=n {
            let (dx, dy) = (i as f64 * 0.04, j as f64 * 0.04);
            let d2 = (dx * dx + dy * dy) / (r * r);
            if d2 <= 1.0 {
                out.push(Point3::new(x + dx, y + dy, h * (1.0 - d2).sqrt()));
            }
        }
    }
    out
}

/// Ground points 0–3 cm high along y = 0 from `x0` to `x1` (what the ground plane's margin
/// left between two stones).
fn bridge(x0: f64, x1: f64) -> Vec<Point3<f64>> {
    let mut out = Vec::new();
    let mut x = x0;
    while x <= x1 {
        for k in -2..=2 {
            out.push(Point3::new(
                x,
                k as f64 * 0.04,
                0.03 * ((x * 37.0).sin().abs()),
            ));
        }
        x += 0.04;
    }
    out
}

#[test]
fn two_stones_bridged_by_ground_points_are_split_and_every_point_kept() {
    let a = dome(0.0, 0.0, 0.5, 0.45);
    let b = dome(1.3, 0.0, 0.55, 0.5);
    let mut pts = a.clone();
    pts.extend(b.iter().copied());
    pts.extend(bridge(0.45, 0.8));
    let parts = split_bridged_segment(&pts, 0.12, 0.12, 40);
    assert_eq!(
        parts.len(),
        2,
        "sizes {:?}",
        parts.iter().map(Vec::len).collect::<Vec<_>>()
    );
    assert_eq!(parts.iter().map(Vec::len).sum::<usize>(), pts.len());
    // each part is one stone: its points lie on one side of the gap
    for part in &parts {
        let left = part.iter().filter(|p| p.x < 0.6).count();
        let right = part.len() - left;
        assert!(
            left.min(right) * 10 < part.len(),
            "left {left} right {right}"
        );
    }
}

#[test]
fn a_single_stone_with_ground_points_at_its_foot_stays_whole() {
    let mut pts = dome(0.0, 0.0, 0.6, 0.5);
    pts.extend(bridge(0.55, 0.9));
    let parts = split_bridged_segment(&pts, 0.12, 0.12, 40);
    assert_eq!(parts.len(), 1);
    assert_eq!(parts[0].len(), pts.len());
}

#[test]
fn too_few_points_are_returned_whole() {
    let pts = dome(0.0, 0.0, 0.1, 0.1);
    assert!(pts.len() < 80);
    let parts = split_bridged_segment(&pts, 0.12, 0.12, 40);
    assert_eq!(parts, vec![pts]);
}
