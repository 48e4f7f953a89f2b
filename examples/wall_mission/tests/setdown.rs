//! Session 19, the set-down re-localisation of the inventory phase on the stone's own points
//! (hand-made geometry, no site): a 0.8 x 0.5 x 0.3 m block with a 0.3 x 0.5 x 0.15 m step
//! on one end of its top lies on flat ground; a LiDAR at the cabin's height sees its top
//! and the sides facing it, and the ground around it. The robot believes the stone lies
//! where it was released: 5 cm higher and turned 4 degrees. The fit must find the true
//! pose.

mod support;

use mission_sim::adapters::IcpAlign;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use wall_mission::setdown_fit;

const H: [f64; 3] = [0.4, 0.25, 0.15];
const STEP: [f64; 3] = [0.15, 0.25, 0.075];
/// The step's centre in the model frame: on the top, over the -x end.
const STEP_AT: [f64; 3] = [-0.25, 0.0, 0.225];

/// The shape's surface (model frame, origin at the block's centre), points every `step`.
fn shape(step: f64) -> Vec<Point3<f64>> {
    let mut out: Vec<Point3<f64>> = support::block_surface(H, step)
        .into_iter()
        // the block's top under the step is inside the shape
        .filter(|p| !((p.z - H[2]).abs() < 1e-9 && p.x < STEP_AT[0] + STEP[0] - 1e-9))
        .collect();
    out.extend(
        support::block_surface(STEP, step)
            .into_iter()
            .map(|p| p + Vector3::new(STEP_AT[0], STEP_AT[1], STEP_AT[2]))
            .filter(|p| p.z > H[2] + 1e-9),
    );
    out
}

/// Where the stone truly lies: on the ground (z = 0), turned about the vertical.
fn truth() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(6.0, 1.0, H[2]),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.4),
    )
}

const SENSOR: [f64; 3] = [0.0, 0.0, 3.0];

/// Where the ray from `o` along the unit `d` (model frame) first enters the box of half
/// extents `h` centred at `c`, if it does.
fn box_entry(o: &Point3<f64>, d: &Vector3<f64>, c: [f64; 3], h: [f64; 3]) -> Option<f64> {
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    for k in 0..3 {
        let (a, b) = (c[k] - h[k] - o[k], c[k] + h[k] - o[k]);
        if d[k].abs() < 1e-12 {
            if a > 0.0 || b < 0.0 {
                return None;
            }
            continue;
        }
        let (t0, t1) = (a / d[k], b / d[k]);
        lo = lo.max(t0.min(t1));
        hi = hi.min(t0.max(t1));
    }
    (lo <= hi && hi > 0.0).then_some(lo.max(0.0))
}

/// The rescan (one LiDAR sweep): the points of the stone's surface and of the ground around
/// it, 3 / 5 cm apart, that the sensor sees (the first thing along each ray).
fn rescan() -> Vec<(Point3<f64>, Vec<Point3<f64>>)> {
    let t = truth();
    let o = Point3::new(SENSOR[0], SENSOR[1], SENSOR[2]);
    let om = t.inverse() * o;
    let seen = |p: &Point3<f64>| {
        let m = t.inverse() * p;
        let d = m - om;
        let dist = d.norm();
        let d = d / dist;
        [([0.0; 3], H), (STEP_AT, STEP)]
            .iter()
            .filter_map(|(c, h)| box_entry(&om, &d, *c, *h))
            .all(|e| e > dist - 0.005)
    };
    let mut pts: Vec<Point3<f64>> = shape(0.03).into_iter().map(|p| t * p).collect();
    for i in -30..=30 {
        for j in -30..=30 {
            pts.push(Point3::new(
                6.0 + i as f64 * 0.05,
                1.0 + j as f64 * 0.05,
                0.0,
            ));
        }
    }
    pts.retain(|p| seen(p));
    vec![(o, pts)]
}

fn errors(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation).to_degrees(),
    )
}

#[test]
fn the_set_down_fit_on_the_own_points_finds_the_stone_released_5_cm_up() {
    let samples = shape(0.04);
    let rays = rescan();
    let scan: Vec<Point3<f64>> = rays.iter().flat_map(|r| r.1.iter().copied()).collect();
    // the robot's map before the pick: the ground and the stone where it lay
    let segpts: Vec<Point3<f64>> = scan.iter().filter(|p| p.z > 0.02).copied().collect();
    let map = scan.clone();
    // released 5 cm up; it dropped and turned 4 degrees about its own vertical
    let belief = Translation3::new(0.0, 0.0, 0.05)
        * truth()
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 4f64.to_radians());
    let icp = IcpAlign::default();
    let (t, rmse) = setdown_fit(&icp, &map, &samples, &scan, &segpts, &belief).expect("a fit");
    let (dt, dr) = errors(&t, &truth());
    assert!(
        dt < 0.01 && dr < 1.0,
        "fit {dt:.3} m {dr:.1} deg (rmse {rmse:.4})"
    );
}

#[test]
fn the_ground_grid_of_a_set_down_leaves_out_where_the_stone_lay() {
    let rays = rescan();
    let scan: Vec<Point3<f64>> = rays.iter().flat_map(|r| r.1.iter().copied()).collect();
    let segpts: Vec<Point3<f64>> = scan.iter().filter(|p| p.z > 0.02).copied().collect();
    let c = Point3::from(truth().translation.vector);
    let g = wall_mission::setdown_ground(&scan, &segpts, &c).expect("a ground grid");
    // under the stone the ground is interpolated from around it (z = 0), not its top
    for (dx, dy) in [(0.0, 0.0), (0.2, 0.1), (-0.3, -0.1)] {
        let h = g.height_at(c.x + dx, c.y + dy);
        assert!(h.abs() < 0.02, "ground under the stone at {h:.3} m");
    }
}
