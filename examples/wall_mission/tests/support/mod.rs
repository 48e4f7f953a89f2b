//! Shared helpers of the wall mission's integration tests.
#![allow(dead_code)] // each test binary uses only some of them

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// Half extents (m) of the in-hand tests' block.
pub const H: [f64; 3] = [0.4, 0.25, 0.15];
/// Half extents (m) of the bump on the block's top (it makes the shape asymmetric).
pub const BUMP: [f64; 3] = [0.15, 0.1, 0.075];
/// The bump's centre in the model frame: on the top, over the +x +y corner.
pub const BUMP_AT: [f64; 3] = [0.22, 0.12, 0.225];

/// The in-hand tests' stone (model frame): block [`H`] with bump [`BUMP`] at [`BUMP_AT`],
/// surface points every `step`.
pub fn bumped_block(step: f64) -> Vec<Point3<f64>> {
    let mut out = block_surface(H, step);
    // the bump, without the part of its bottom that lies on the block's top
    out.extend(
        block_surface(BUMP, step)
            .into_iter()
            .map(|p| p + Vector3::new(BUMP_AT[0], BUMP_AT[1], BUMP_AT[2]))
            .filter(|p| p.z > H[2] + 1e-9),
    );
    // the top of the block under the bump is inside the shape
    out.retain(|p| {
        let under = (p.z - H[2]).abs() < 1e-9
            && (p.x - BUMP_AT[0]).abs() < BUMP[0] - 1e-9
            && (p.y - BUMP_AT[1]).abs() < BUMP[1] - 1e-9;
        !under
    });
    out
}

/// The in-hand tests' held pose in the TCP frame: the stone hangs below the palm (TCP -x),
/// turned.
pub fn held() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(-0.45, 0.02, 0.01),
        UnitQuaternion::from_euler_angles(0.3, -0.2, 0.9),
    )
}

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

/// A pose at (`x`, `y`, `z`) turned `yaw` (rad) about the vertical.
pub fn at(x: f64, y: f64, z: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    )
}

/// Ground points (z = 0) every `step` over a square of half side `half` around `c`, the
/// footprints of blocks [`H`] at `blocks` left out (seen from above, the ground there is
/// hidden).
pub fn ground(
    c: &Point3<f64>,
    half: f64,
    step: f64,
    blocks: &[Isometry3<f64>],
) -> Vec<Point3<f64>> {
    let n = (2.0 * half / step) as i64;
    let mut out = Vec::new();
    for i in 0..=n {
        for j in 0..=n {
            let p = Point3::new(
                c.x - half + i as f64 * step,
                c.y - half + j as f64 * step,
                0.0,
            );
            let under = blocks.iter().any(|t| {
                let q = t.inverse() * p;
                q.x.abs() < H[0] && q.y.abs() < H[1]
            });
            if !under {
                out.push(p);
            }
        }
    }
    out
}
