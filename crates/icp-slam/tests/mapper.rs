//! Mapper on a short synthetic swing: a sensor on a 0.5 m arm yaws back and forth above
//! the structured scene while the state estimate drifts in yaw. Scan matching must pull
//! the trajectory back to the truth (this fails if the scan-matching constraints are
//! rejected and the graph falls back to odometry).

use icp_slam::synthetic::{distance_to, sample, structured_scene};
use icp_slam::{Mapper, MapperConfig, StampedPose, ate_rmse};
use nalgebra::{Isometry3, Vector3};

fn sensor_pose(yaw: f64) -> Isometry3<f64> {
    Isometry3::rotation(Vector3::z() * yaw) * Isometry3::translation(0.5, 0.0, 1.0)
}

#[test]
fn short_swing_beats_drifting_odometry() {
    let scene = structured_scene();
    // the odometry below errs by 10 mrad of yaw and 3 % of distance per step: tell the
    // mapper (its odometry gate and edge weights depend on it)
    let cfg = MapperConfig {
        odom_sigma_rotation: 0.01,
        odom_sigma_translation: 0.005,
        ..MapperConfig::default()
    };
    let mut mapper = Mapper::new(cfg).unwrap();
    let (mut truth, mut odom_traj, mut stamps) = (Vec::new(), Vec::new(), Vec::new());
    let (mut accepted, mut matched) = (0, 0);
    let mut odom = sensor_pose(0.0);
    let mut prev = sensor_pose(0.0);
    for k in 0..30 {
        let t = 0.1 * k as f64;
        let yaw = 0.6 * (std::f64::consts::TAU * t / 3.0).sin();
        let pose = sensor_pose(yaw);
        // state estimate: true increment, 3 % too long, plus 10 mrad of yaw per step
        let d = prev.inverse() * pose;
        let noisy = Isometry3::new(d.translation.vector * 1.03, Vector3::z() * 0.01);
        odom = odom * noisy * Isometry3::from_parts(Default::default(), d.rotation);
        prev = pose;
        // a scan: fresh samples of every surface (σ = 1 cm), in the sensor frame
        let scan: Vec<_> = sample(&scene, 150.0, 0.01, 100 + k)
            .iter()
            .map(|p| pose.inverse() * p)
            .collect();
        let up = mapper.process(t, &scan, &odom).unwrap();
        if up.node.is_some() {
            truth.push((t, pose));
            odom_traj.push((t, odom));
            stamps.push(t);
        }
        if up.icp.is_some() {
            matched += 1;
            accepted += usize::from(up.icp_accepted);
        }
    }
    let est: Vec<StampedPose> = stamps
        .iter()
        .copied()
        .zip(mapper.graph().nodes().iter().copied())
        .collect();
    // every node's rotation stays a unit quaternion: the mapper composes ICP results and
    // graph poses node after node (reference⁻¹ · prediction, reference · ICP), and a
    // non-unit quaternion's norm error triples per accepted node, which scales every
    // rotated submap point (the session-5 root cause of swing_sequence's failure at t ≈ 2 s)
    let worst = mapper
        .graph()
        .nodes()
        .iter()
        .map(|n| (n.rotation.norm() - 1.0).abs())
        .fold(0.0, f64::max);
    println!("worst |q| - 1 over the nodes: {worst:.3e}");
    assert!(worst < 1e-9, "node quaternion norm off by {worst:e}");
    let ate = ate_rmse(&truth, &est).unwrap();
    let odom_ate = ate_rmse(&truth, &odom_traj).unwrap();
    println!("ATE mapper {ate:.4} m, odometry {odom_ate:.4} m, accepted {accepted}/{matched}");
    assert!(truth.len() >= 25, "{} nodes", truth.len());
    assert!(odom_ate > 0.03, "odometry should drift: {odom_ate}");
    assert!(ate < 0.02, "mapper ATE {ate} (odometry {odom_ate})");
    assert!(
        accepted * 10 >= matched * 9,
        "{accepted}/{matched} ICP edges"
    );
    // the map lies on the true surfaces
    let map = mapper.map();
    assert!(!map.is_empty());
    let rmse = (map
        .iter()
        .map(|p| distance_to(&scene, p).powi(2))
        .sum::<f64>()
        / map.len() as f64)
        .sqrt();
    println!("map RMSE {rmse:.4} m over {} points", map.len());
    // σ = 1 cm isotropic sample noise, 3 cm voxel centroids: the floor is ≈ 1.2 cm
    assert!(rmse < 0.02, "map RMSE {rmse}");
}
