//! EKF + ICP localization on a simulated 90 m closed box path of a skid-steer robot with
//! wheel slip (§2.3.1). Scans are sampled from the scene surfaces within range (no
//! occlusion), expressed in the base frame.

use icp_slam::synthetic::{Surface, open_box, sample};
use icp_slam::{Correction, EkfConfig, Localizer, LocalizerConfig, OdometryEkf};
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

fn yard() -> Vec<Surface> {
    let mut s = vec![
        Surface::Rect {
            origin: Point3::new(-8.0, -8.0, 0.0),
            u: Vector3::x() * 46.0,
            v: Vector3::y() * 31.0,
        },
        Surface::Rect {
            origin: Point3::new(-8.0, -8.0, 0.0),
            u: Vector3::x() * 46.0,
            v: Vector3::z() * 3.0,
        },
        Surface::Rect {
            origin: Point3::new(-8.0, 23.0, 0.0),
            u: Vector3::x() * 46.0,
            v: Vector3::z() * 3.0,
        },
        Surface::Rect {
            origin: Point3::new(-8.0, -8.0, 0.0),
            u: Vector3::y() * 31.0,
            v: Vector3::z() * 3.0,
        },
        Surface::Rect {
            origin: Point3::new(38.0, -8.0, 0.0),
            u: Vector3::y() * 31.0,
            v: Vector3::z() * 3.0,
        },
    ];
    // pillars and crates along the route give along-track structure
    for k in 0..8 {
        let x = -2.0 + 5.0 * k as f64;
        s.extend(open_box(
            Point3::new(x, 4.0 + (k % 3) as f64, 0.0),
            Vector3::new(1.0, 1.0, 1.0 + 0.3 * (k % 2) as f64),
        ));
        s.extend(open_box(
            Point3::new(x + 2.0, -4.0 - (k % 2) as f64, 0.0),
            Vector3::new(0.6, 1.2, 2.0),
        ));
    }
    s
}

fn scan(surfaces: &[Surface], t_world_base: &Isometry3<f64>, seed: u64) -> Vec<Point3<f64>> {
    let inv = t_world_base.inverse();
    let c = t_world_base.translation.vector;
    // only sample surfaces near the robot (cheap), then keep points within 15 m
    let near: Vec<Surface> = surfaces
        .iter()
        .copied()
        .filter(|s| {
            icp_slam::synthetic::distance_to(std::slice::from_ref(s), &Point3::from(c)) < 15.0
        })
        .collect();
    sample(&near, 20.0, 0.02, seed)
        .into_iter()
        .filter(|p| (p.coords - c).norm() < 15.0)
        .map(|p| inv * p)
        .collect()
}

#[test]
fn box_path_with_slip() {
    let world = yard();
    let prior_map = sample(&world, 20.0, 0.01, 1);
    let mut loc = Localizer::new(
        &prior_map,
        Isometry3::identity(),
        LocalizerConfig::default(),
    )
    .unwrap();
    let mut ekf = OdometryEkf::new(EkfConfig::default()).unwrap();
    let mut odom_only = OdometryEkf::new(EkfConfig::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let mut n = |s: f64| -> f64 { s * rng.sample::<f64, _>(StandardNormal) };

    // truth: 30 m x 15 m rectangle (90 m), 1 m/s straight, turn in place at 0.5 rad/s
    let (dt, mut x, mut y, mut th) = (0.05, 0.0f64, 0.0f64, 0.0f64);
    let mut plan = Vec::new();
    for len in [30.0, 15.0, 30.0, 15.0] {
        plan.push((1.0, 0.0, len));
        plan.push((0.0, 0.5, std::f64::consts::FRAC_PI_2 / 0.5));
    }
    let (mut step, mut travelled) = (0usize, 0.0);
    let (mut accepted, mut rejected_injected, mut injected) = (0, 0, 0);
    for (v, w, duration) in plan {
        let steps = (duration / dt).round() as usize;
        for _ in 0..steps {
            x += v * th.cos() * dt;
            y += v * th.sin() * dt;
            th += w * dt;
            travelled += v * dt;
            step += 1;
            // skid-steer wheel odometry: 6 % slip on speed, turning rate 40 % off
            let (wv, ww) = (v * 1.06 + n(0.02), w * 1.4 + n(0.05));
            let gyro = w + 0.003 + n(0.003); // biased gyro
            for e in [&mut ekf, &mut odom_only] {
                e.predict(dt).unwrap();
                e.update_wheels(wv, ww).unwrap();
                e.update_gyro(gyro).unwrap();
            }
            if step % 20 == 0 {
                let truth = Isometry3::new(Vector3::new(x, y, 0.0), Vector3::z() * th);
                let pts = scan(&world, &truth, step as u64);
                let t_odom_base = ekf.pose();
                let (c, _) = loc.correct(&pts, &t_odom_base).unwrap();
                if matches!(c, Correction::Accepted(_)) {
                    accepted += 1;
                }
                if step % 200 == 0 {
                    // an injected wrong match 3 m off must be rejected
                    injected += 1;
                    let wrong =
                        Isometry3::translation(3.0, -1.0, 0.0) * loc.t_world_base(&t_odom_base);
                    if matches!(loc.propose(&wrong, &t_odom_base), Correction::Rejected(_)) {
                        rejected_injected += 1;
                    }
                }
            }
        }
    }
    let truth = Vector3::new(x, y, 0.0);
    let est = loc.t_world_base(&ekf.pose()).translation.vector;
    let odo = odom_only.pose().translation.vector;
    let (e_loc, e_odo) = ((est - truth).xy().norm(), (odo - truth).xy().norm());
    println!(
        "travelled {travelled:.1} m: final error EKF+ICP {e_loc:.3} m, odometry only {e_odo:.2} m; \
         accepted {accepted}, injected {injected}, rejected {rejected_injected}"
    );
    assert!((89.0..91.0).contains(&travelled));
    assert!(
        e_odo > 2.0,
        "odometry alone should drift by metres, got {e_odo}"
    );
    assert!(e_loc <= 0.10, "final error {e_loc}");
    assert_eq!(rejected_injected, injected);
    assert!(injected >= 5 && accepted > 50);
}
