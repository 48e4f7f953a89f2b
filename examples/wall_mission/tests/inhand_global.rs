//! Session 24, the held-stone fit from large errors (`--inhand-global`; hand-made
//! geometry, no site): a 0.8 x 0.5 x 0.3 m block with a bump on one corner of its top is
//! held at a known pose in the TCP frame; the lift-pose scan sees only the half of it that
//! faces the cabin, plus a neighbour block under it and a ground patch. The held points are
//! cut out around the grasp's contact midpoint and the fit recovers the held pose from a
//! belief 0.4 m and 35 deg off (a grasp that pushed the stone), which ICP from the belief
//! on the scan does not.

mod support;

use mission_sim::adapters::IcpAlign;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use wall_mission::{HeldFitParams, held_fit, held_points};

use support::{H, bumped_block as shape, held};

/// Where the jaws touch the held stone (TCP frame): the model's ±y faces' centres.
fn contact_mid() -> Point3<f64> {
    let t = held();
    let a = t * Point3::new(0.0, H[1], 0.0);
    let b = t * Point3::new(0.0, -H[1], 0.0);
    Point3::from((a.coords + b.coords) / 2.0)
}

/// The lift-pose scan (TCP frame) and how many of its points are the held stone's: the
/// half of the held stone that faces the sensor (direction `view` from the stone), a
/// neighbour block 0.3 m below it and a ground patch 1.5 m below it.
fn lift_scan(view: &Vector3<f64>) -> (Vec<Point3<f64>>, usize) {
    let t = held();
    let c = t * Point3::origin();
    let stone: Vec<Point3<f64>> = shape(0.02)
        .into_iter()
        .map(|p| t * p)
        .filter(|p| (p - c).dot(view) > -0.05)
        .collect();
    let n = stone.len();
    let low = stone.iter().map(|p| p.x).fold(f64::INFINITY, f64::min);
    let mut out = stone;
    // a neighbour block under the held stone (TCP -x is down here), 0.3 m clear of it
    out.extend(
        support::block_surface([0.3, 0.35, 0.25], 0.03)
            .into_iter()
            .map(|p| p + Vector3::new(low - 0.3 - 0.3, 0.3, -0.2)),
    );
    // ground 1.5 m below the stone's lowest point
    for i in 0..40 {
        for j in 0..40 {
            out.push(Point3::new(
                low - 1.5,
                -1.2 + i as f64 * 0.06,
                -1.2 + j as f64 * 0.06,
            ));
        }
    }
    (out, n)
}

fn errors(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation).to_degrees(),
    )
}

fn far_belief() -> Isometry3<f64> {
    held()
        * Isometry3::from_parts(
            Translation3::new(0.25, -0.25, 0.2),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 35f64.to_radians()),
        )
}

#[test]
fn the_held_points_are_the_cluster_at_the_contacts() {
    let view = Vector3::new(0.3, 0.2, 1.0).normalize();
    let (scan, n) = lift_scan(&view);
    let p = HeldFitParams::default();
    let h = held_points(&scan, &contact_mid(), &p).expect("a cluster at the contacts");
    assert_eq!(h.len(), n, "the held cluster holds the stone's points only");
    // an anchor far from every point finds nothing
    let away = Point3::new(3.0, 3.0, 3.0);
    assert!(held_points(&scan, &away, &p).is_none());
}

#[test]
fn the_held_fit_recovers_a_pose_pushed_40_cm_and_35_deg_off() {
    let samples = shape(0.04);
    let view = Vector3::new(0.3, 0.2, 1.0).normalize();
    let (scan, _) = lift_scan(&view);
    let belief = far_belief();
    let (t0, r0) = errors(&belief, &held());
    assert!(t0 > 0.3 && r0 > 30.0, "belief {t0:.3} m {r0:.1} deg");
    let icp = IcpAlign::default();
    // ICP from the belief on the scan (the session-23 default refinement) does not get there
    if let Some((t, _)) = mission_sim::field::relocalize_with(&icp, &samples, &scan, &belief) {
        let (dt, dr) = errors(&t, &held());
        assert!(
            dt > 0.05 || dr > 5.0,
            "the single-start fit {dt:.3} m {dr:.1} deg: the test no longer needs the held fit"
        );
    }
    let p = HeldFitParams::default();
    let h = held_points(&scan, &contact_mid(), &p).expect("held points");
    let f = held_fit(&icp, &samples, &h, &belief, &p).expect("a held fit");
    let (dt, dr) = errors(&f.t, &held());
    assert!(
        dt < 0.02 && dr < 3.0,
        "held fit {dt:.3} m {dr:.1} deg (explained {:.2}, support {:.2}, rmse {:.4})",
        f.explained,
        f.support,
        f.rmse
    );
    assert!(f.explained > 0.9, "explained {:.2}", f.explained);
}

#[test]
fn the_held_fit_refuses_points_that_are_not_the_model() {
    // a flat plate is not the block: no fit explains it and sees enough of the model
    let samples = shape(0.04);
    let plate: Vec<Point3<f64>> = (0..30)
        .flat_map(|i| {
            (0..30).map(move |j| Point3::new(-0.5, -0.6 + i as f64 * 0.04, -0.6 + j as f64 * 0.04))
        })
        .collect();
    let p = HeldFitParams::default();
    let f = held_fit(&IcpAlign::default(), &samples, &plate, &held(), &p);
    assert!(f.is_none(), "a fit on a plate: {f:?}");
}
