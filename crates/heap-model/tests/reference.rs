//! FK and Jacobians against Pinocchio (fixtures/reference/heap_kinematics.json, written by
//! tools/pinocchio_kinematics.py), and Jacobians against finite differences.

use heap_model::{Data, Model, forward_kinematics, frame_jacobian};
use nalgebra::{Isometry3, Matrix3, UnitQuaternion, Vector3};
use serde_json::Value;

fn reference() -> Value {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fixtures/reference/heap_kinematics.json"
    );
    let text = std::fs::read_to_string(path).expect("reference fixture present");
    serde_json::from_str(&text).expect("valid json")
}

fn f(v: &Value) -> f64 {
    v.as_f64().expect("number")
}

#[test]
fn coordinates_match_pinocchio_order_and_limits() {
    let r = reference();
    let model = Model::heap().unwrap();
    let names: Vec<&str> = r["joint_names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(model.coordinate_names(), names);
    for (i, (lo, hi)) in model
        .lower_limits()
        .iter()
        .zip(model.upper_limits())
        .enumerate()
    {
        assert_eq!(*lo, f(&r["lower"][i]));
        assert_eq!(hi, f(&r["upper"][i]));
    }
}

#[test]
fn fk_and_jacobian_match_pinocchio_to_1e9() {
    let r = reference();
    let model = Model::heap().unwrap();
    let mut data = Data::new(&model);
    let names = model
        .coordinate_names()
        .iter()
        .map(|s| s.to_string())
        .collect::<Vec<_>>();
    let configs = r["configs"].as_array().unwrap();
    assert_eq!(configs.len(), 50);
    let mut worst_pose: f64 = 0.0;
    let mut worst_jac: f64 = 0.0;
    let mut frames_checked = 0;
    for c in configs {
        let q: Vec<f64> = names.iter().map(|n| f(&c["q"][n.as_str()])).collect();
        forward_kinematics(&model, &mut data, &q).unwrap();
        let placements = c["placements"].as_object().unwrap();
        assert_eq!(
            placements.len(),
            model.links.len(),
            "every link is a reference frame"
        );
        for (name, p) in placements {
            let id = model.frame_id(name).unwrap();
            let t = data.link_poses[id];
            let rt = t.rotation.to_rotation_matrix().into_inner();
            for k in 0..3 {
                worst_pose =
                    worst_pose.max((t.translation.vector[k] - f(&p["translation"][k])).abs());
            }
            for row in 0..3 {
                for col in 0..3 {
                    worst_pose =
                        worst_pose.max((rt[(row, col)] - f(&p["rotation"][row * 3 + col])).abs());
                }
            }
            frames_checked += 1;
        }
        for frame in ["gripper_tcp", "jaw_right_tip"] {
            let id = model.frame_id(frame).unwrap();
            let j = frame_jacobian(&model, &mut data, id).unwrap().clone();
            let jr = &c["jacobians"][frame];
            for row in 0..6 {
                for col in 0..model.nq() {
                    worst_jac = worst_jac.max((j[(row, col)] - f(&jr[row][col])).abs());
                }
            }
        }
    }
    assert_eq!(frames_checked, 50 * model.links.len());
    assert!(
        worst_pose <= 1e-9,
        "worst placement deviation {worst_pose:e}"
    );
    assert!(worst_jac <= 1e-9, "worst Jacobian deviation {worst_jac:e}");
}

fn numeric_jacobian(model: &Model, frame: usize, q: &[f64]) -> nalgebra::Matrix6xX<f64> {
    let h = 1e-6;
    let mut data = Data::new(model);
    let mut out = nalgebra::Matrix6xX::zeros(q.len());
    for c in 0..q.len() {
        let mut qp = q.to_vec();
        let mut qm = q.to_vec();
        qp[c] += h;
        qm[c] -= h;
        forward_kinematics(model, &mut data, &qp).unwrap();
        let tp: Isometry3<f64> = data.link_poses[frame];
        forward_kinematics(model, &mut data, &qm).unwrap();
        let tm: Isometry3<f64> = data.link_poses[frame];
        let v: Vector3<f64> = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
        let w: Vector3<f64> = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * h);
        for k in 0..3 {
            out[(k, c)] = v[k];
            out[(k + 3, c)] = w[k];
        }
    }
    out
}

#[test]
fn jacobian_matches_finite_differences() {
    let model = Model::heap().unwrap();
    let mut data = Data::new(&model);
    let lo = model.lower_limits();
    let hi = model.upper_limits();
    let mut worst: f64 = 0.0;
    for s in 0..40 {
        // deterministic quasi-random configurations inside the limits
        let q: Vec<f64> = (0..model.nq())
            .map(|i| {
                let u = ((s as f64 + 1.0) * (0.618_033_988_75 + 0.1 * i as f64)).fract();
                lo[i] + u * (hi[i] - lo[i])
            })
            .collect();
        forward_kinematics(&model, &mut data, &q).unwrap();
        for frame in ["gripper_tcp", "jaw_right_tip", "lidar_stick", "jaw_left"] {
            let id = model.frame_id(frame).unwrap();
            let j = frame_jacobian(&model, &mut data, id).unwrap().clone();
            let n = numeric_jacobian(&model, id, &q);
            worst = worst.max((j - n).abs().max());
            forward_kinematics(&model, &mut data, &q).unwrap();
        }
    }
    assert!(worst < 1e-6, "finite-difference deviation {worst:e}");
}

#[test]
fn mimic_jaw_follows_driver() {
    let model = Model::heap().unwrap();
    let mut data = Data::new(&model);
    let mut q = model.neutral();
    let jaw = model.coordinate("jaw_left").unwrap();
    q[jaw] = 0.4;
    forward_kinematics(&model, &mut data, &q).unwrap();
    let g = data.link_poses[model.frame_id("gripper").unwrap()];
    let l = g.inverse() * data.link_poses[model.frame_id("jaw_left").unwrap()];
    let r = g.inverse() * data.link_poses[model.frame_id("jaw_right").unwrap()];
    // left jaw turns about +z, right about -z by the same angle: mirror images in y
    let yaw_l = l.rotation.euler_angles().2;
    let yaw_r = r.rotation.euler_angles().2;
    assert!((yaw_l + yaw_r).abs() < 1e-12, "{yaw_l} {yaw_r}");
    assert!((yaw_l - (0.4 - 0.25_f64.asin())).abs() < 1e-12);
    let _ = (
        Matrix3::<f64>::identity(),
        UnitQuaternion::<f64>::identity(),
    );
}
