//! Rectangle detector and candidate manager (§2.3.4) on simulated LiDAR scans: a
//! vertical rectangular panel of known size and a wrong-size panel stand among
//! stones on rough terrain; every scan is raycast with its own noise and swing
//! jitter. The manager must confirm the right panel after repeated detections
//! (not before the third, eq. 2.1) and never hold a candidate at the wrong panel.
mod common;

use common::*;
use nalgebra::{Point3, Vector3};
use pcseg::rectangle::{
    CandidateManager, CandidateParams, Measurement, RectangleParams, RectangleSize,
    detect_rectangles,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A vertical rectangle: centre, unit normal (horizontal), length along the
/// horizontal in-plane axis, width along z.
struct Panel {
    centre: Point3<f64>,
    normal: Vector3<f64>,
    length: f64,
    width: f64,
}

impl Panel {
    /// Facing the sensor at `sensor`, its lower edge 0.2 m above the terrain.
    fn facing(
        scene: &Scene,
        sensor: &Point3<f64>,
        x: f64,
        y: f64,
        length: f64,
        width: f64,
    ) -> Self {
        let z = scene.terrain.h(x, y) + 0.2 + width / 2.0;
        let n = Vector3::new(sensor.x - x, sensor.y - y, 0.0).normalize();
        Panel {
            centre: Point3::new(x, y, z),
            normal: n,
            length,
            width,
        }
    }

    fn length_axis(&self) -> Vector3<f64> {
        Vector3::z().cross(&self.normal).normalize()
    }

    fn raycast(&self, o: &Point3<f64>, d: &Vector3<f64>) -> Option<f64> {
        let dn = d.dot(&self.normal);
        if dn.abs() < 1e-9 {
            return None;
        }
        let t = (self.centre - o).dot(&self.normal) / dn;
        let q = o + d * t - self.centre;
        (t > 0.0
            && q.dot(&self.length_axis()).abs() <= self.length / 2.0
            && q.z.abs() <= self.width / 2.0)
            .then_some(t)
    }
}

/// One swinging-LiDAR scan (as `common::lidar_scan`: 16 beams −45°…−8°, azimuth
/// ±70°, yaw swing ±0.6 rad over `n_sweeps`) of the scene plus the panels.
fn scan(
    scene: &Scene,
    panels: &[Panel],
    seed: u64,
    n_sweeps: usize,
    sigma: f64,
) -> Vec<Point3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let o = Point3::new(0.0, 0.0, 3.0);
    let az_step = 0.3f64.to_radians();
    let mut out = Vec::new();
    // one random ring phase per scan; within the scan the sweeps shift the rings by
    // the golden-ratio fraction of the ring spacing (even coverage, as lidar_scan)
    let phase = rng.random_range(0.0..1.0);
    for s in 0..n_sweeps {
        let yaw = -0.6 + 1.2 * s as f64 / (n_sweeps - 1) as f64 + rng.random_range(-0.01..0.01);
        let frac = (s as f64 * 0.618_034 + phase).fract();
        for b in 0..16 {
            let el = (-45.0 + 37.0 * (b as f64 + frac) / 16.0).to_radians();
            let mut az = -70f64.to_radians();
            while az < 70f64.to_radians() {
                let a = yaw + az;
                let d = Vector3::new(el.cos() * a.cos(), el.cos() * a.sin(), el.sin());
                let mut t = scene.raycast(&o, &d, 20.0).map(|h| h.0);
                for p in panels {
                    if let Some(tp) = p.raycast(&o, &d)
                        && t.is_none_or(|t| tp < t)
                    {
                        t = Some(tp);
                    }
                }
                if let Some(t) = t {
                    let n: f64 =
                        (0..4).map(|_| rng.random_range(-1.0..1.0)).sum::<f64>() * sigma * 0.866;
                    out.push(o + d * (t + n));
                }
                az += az_step;
            }
        }
    }
    out
}

#[test]
fn candidate_manager_confirms_the_known_panel_and_ignores_the_wrong_size() {
    let sensor = Point3::new(0.0, 0.0, 3.0);
    let mut scene = Scene::random(31, 6);
    let good = Panel::facing(&scene, &sensor, 4.0, 1.6, 1.2, 0.8);
    let wrong = Panel::facing(&scene, &sensor, 4.0, -1.8, 0.7, 0.45);
    // clutter: the stones, except those standing in front of or inside a panel
    let blocked = |p: &Panel, s: &Point3<f64>| {
        let (az_p, az_s) = (p.centre.y.atan2(p.centre.x), s.y.atan2(s.x));
        (az_p - az_s).abs() < 0.35 && s.coords.xy().norm() < p.centre.coords.xy().norm() + 1.5
    };
    scene.stones.retain(|s| {
        let c = Point3::from(s.pose.translation.vector);
        !blocked(&good, &c) && !blocked(&wrong, &c)
    });
    assert!(
        scene.stones.len() >= 2,
        "clutter left: {}",
        scene.stones.len()
    );
    let (good_c, good_n, good_u) = (good.centre, good.normal, good.length_axis());
    let wrong_c = wrong.centre;
    let panels = [good, wrong];

    let sizes = [RectangleSize {
        length: 1.2,
        width: 0.8,
    }];
    let params = RectangleParams::default();
    let mut manager = CandidateManager::new(CandidateParams::default()).unwrap();
    let mut detected_scans = 0;
    for k in 0..5u64 {
        let pts = scan(&scene, &panels, 100 + k, 6, 0.01);
        let dets = detect_rectangles(&pts, &sensor, &sizes, &params).unwrap();
        // the wrong-size panel is visible as a planar rectangle: with the size check
        // opened up it is found, so its rejection below is the size match's doing
        let loose = RectangleParams {
            size_tolerance: 2.0,
            ..params
        };
        let seen = detect_rectangles(&pts, &sensor, &sizes, &loose).unwrap();
        assert!(
            seen.iter()
                .any(|d| (Point3::from(d.pose.translation.vector) - wrong_c).norm() < 0.05),
            "scan {k}: wrong panel not even seen as a rectangle: {seen:?}"
        );
        let mut found_good = false;
        for d in &dets {
            let c = Point3::from(d.pose.translation.vector);
            assert!(
                (c - wrong_c).norm() > 0.5,
                "scan {k}: the wrong-size panel was detected: {d:?}"
            );
            if (c - good_c).norm() < 0.05 {
                found_good = true;
                let rot = d.pose.rotation;
                let (x, z) = (rot * Vector3::x(), rot * Vector3::z());
                assert!(z.dot(&good_n) > 5f64.to_radians().cos(), "{d:?}");
                assert!(x.dot(&good_u).abs() > 5f64.to_radians().cos(), "{d:?}");
                assert!(
                    (d.size.length - 1.2).abs() < 0.1 && (d.size.width - 0.8).abs() < 0.1,
                    "{d:?}"
                );
            }
        }
        eprintln!(
            "scan {k}: {} points, {} detections, panel found: {found_good}",
            pts.len(),
            dets.len()
        );
        detected_scans += found_good as usize;
        let ms: Vec<Measurement> = dets
            .iter()
            .map(|d| Measurement::conclusive(d.pose))
            .collect();
        manager.update(&ms);
        if detected_scans < 3 {
            assert!(
                manager.accepted().is_none(),
                "accepted after {detected_scans} detections"
            );
        }
        for c in manager.candidates() {
            assert!((Point3::from(c.pose.translation.vector) - wrong_c).norm() > 0.5);
        }
    }
    assert!(
        detected_scans >= 4,
        "panel detected in only {detected_scans}/5 scans"
    );
    let acc = manager.accepted().expect("the panel is confirmed");
    let err = (Point3::from(acc.pose.translation.vector) - good_c).norm();
    assert!(err < 0.03, "confirmed panel {err} m from the truth");
    assert!(acc.measurements >= 3);
    // a rectangle size nothing in the scene has gives no detection at all
    let pts = scan(&scene, &panels, 200, 6, 0.01);
    let none = detect_rectangles(
        &pts,
        &sensor,
        &[RectangleSize {
            length: 2.0,
            width: 1.5,
        }],
        &params,
    )
    .unwrap();
    assert!(none.is_empty(), "{none:?}");
}
