//! Shared helpers of the wall mission's integration tests.

use nalgebra::Point3;

/// Points on the faces of a centred box with half extents `h` (model frame), every `step`.
pub fn block_surface(h: [f64; 3], step: f64) -> Vec<Point3<f64>> {
    let mut out = Vec::new();
    let n = |e: f64| (2.0 * e / step).ceil() as i64;
    for ax in 0..3 {
        let (u, v) = ((ax + 1) % 3, (ax + 2) % 3);
        for s in [-1.0, 1.0] {
            for i in 0..=n(h[u]) {
                for j in 0..=n(h[v]) {
                    let mut p = [0.0; 3];
                    p[ax] = s * h[ax];
                    p[u] = (-h[u] + i as f64 * step).min(h[u]);
                    p[v] = (-h[v] + j as f64 * step).min(h[v]);
                    out.push(Point3::new(p[0], p[1], p[2]));
                }
            }
        }
    }
    out
}
