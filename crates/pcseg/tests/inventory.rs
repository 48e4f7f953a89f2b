//! Object inventory (§4.3.5) on a scanned synthetic scene: grasp/release
//! bookkeeping with T = T_release · T_grasp⁻¹ (eq. 4.3), realignment after a move
//! with a pose error through the ICP port (the test ICP of `tests/common`), every
//! object accounted for throughout, and typed errors for bad input.
mod common;

use common::*;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use pcseg::PcError;
use pcseg::inventory::{Inventory, ObjectState};

/// The ids of the inventory, sorted.
fn ids(inv: &Inventory) -> Vec<u64> {
    let mut v: Vec<u64> = inv.objects().iter().map(|o| o.id).collect();
    v.sort_unstable();
    v
}

/// Points of stone `k` (1-based label) in a scan.
fn stone_points(scan: &Scan, k: usize) -> Vec<Point3<f64>> {
    (0..scan.points.len())
        .filter(|&i| scan.labels[i] == k)
        .map(|i| scan.points[i])
        .collect()
}

#[test]
fn grasp_release_and_realign_track_every_object() {
    let mut scene = Scene::random(7, 5);
    let scan = lidar_scan(&scene, 7, 8, 0.3f64.to_radians(), 0.003);
    let mut inv = Inventory::new();
    let mut added = Vec::new();
    for k in 1..=scene.stones.len() {
        let pts = stone_points(&scan, k);
        if pts.len() >= 200 {
            added.push((k, inv.add(pts.clone(), None).unwrap(), pts));
        }
    }
    assert!(added.len() >= 3, "only {} stones scanned", added.len());
    let all_ids: Vec<u64> = added.iter().map(|a| a.1).collect();
    assert_eq!(ids(&inv), all_ids, "ids are sequential and unique");
    let (k, id, before) = added[0].clone();

    // grasp with the gripper at T_MG^grasp above the stone, release elsewhere
    let c0 = pcseg::centroid(&before);
    let g = Isometry3::from_parts(
        Translation3::new(c0.x, c0.y, c0.z + 0.6),
        UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.3),
    );
    let shift = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.0),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.15),
    );
    let r = Isometry3::translation(0.4, -0.3, 0.0) * g * shift;
    inv.grasp(id, g).unwrap();
    assert!(matches!(
        inv.get(id).unwrap().state,
        ObjectState::Grasped { .. }
    ));
    assert_eq!(
        ids(&inv),
        all_ids,
        "a grasped object is still in the inventory"
    );
    let t = inv.release(id, r).unwrap();
    // eq. 4.3, and the cloud/centroid moved by exactly that transform
    let t_expected = r * g.inverse();
    assert!((t.to_homogeneous() - t_expected.to_homogeneous()).norm() < 1e-12);
    let o = inv.get(id).unwrap();
    assert_eq!(o.state, ObjectState::InMap);
    assert_eq!(o.cloud.len(), before.len());
    for (a, b) in before.iter().zip(&o.cloud) {
        assert!((t_expected * a - b).norm() < 1e-12);
    }
    assert!((o.centroid - t_expected * c0).norm() < 1e-9);
    // the object keeps its pose relative to the gripper
    assert!((g.inverse() * c0 - r.inverse() * o.centroid).norm() < 1e-9);
    // the other objects did not move
    for (_, oid, pts) in &added[1..] {
        assert_eq!(&inv.get(*oid).unwrap().cloud, pts);
    }

    // the real placement differs from the commanded one by a small pose error;
    // the rescan sees the stone where it really is
    let err = Isometry3::from_parts(
        Translation3::new(0.025, -0.015, 0.01),
        UnitQuaternion::from_euler_angles(0.01, -0.015, 0.03),
    );
    let t_real = Isometry3::translation(o.centroid.x, o.centroid.y, o.centroid.z)
        * err
        * Isometry3::translation(-o.centroid.x, -o.centroid.y, -o.centroid.z)
        * t_expected;
    scene.stones[k - 1].pose = t_real * scene.stones[k - 1].pose;
    let rescan = lidar_scan(&scene, 8, 8, 0.3f64.to_radians(), 0.003);
    let moved_before = inv.get(id).unwrap().cloud.clone();
    // the test ICP with a final correspondence gate of 1.5 cm (with the default
    // 5 cm gate the rotation residual was 0.54° instead of 0.45°; the map also
    // holds the terrain around the stone's base)
    let icp = TestIcp {
        iterations: 60,
        max_distance: 0.1,
        min_distance: 0.015,
    };
    let correction = inv.realign(id, &rescan.points, &icp).unwrap();
    let o = inv.get(id).unwrap();
    // the realigned cloud is the original one moved by the true placement
    let worst = before
        .iter()
        .zip(&o.cloud)
        .map(|(a, b)| (t_real * a - b).norm())
        .fold(0.0, f64::max);
    let worst_before = before
        .iter()
        .zip(&moved_before)
        .map(|(a, b)| (t_real * a - b).norm())
        .fold(0.0, f64::max);
    eprintln!("realign: worst point error {worst_before:.4} m before, {worst:.4} m after");
    assert!(worst_before > 0.03, "the pose error must be noticeable");
    assert!(worst < 0.01, "worst point error after realign {worst} m");
    let rot_before = t_expected.rotation.angle_to(&t_real.rotation);
    let rot_err = (correction * t_expected)
        .rotation
        .angle_to(&t_real.rotation);
    eprintln!(
        "realign: rotation error {:.3}° before, {:.3}° after",
        rot_before.to_degrees(),
        rot_err.to_degrees()
    );
    assert!(rot_err < 1f64.to_radians(), "rotation error {rot_err} rad");
    assert!((o.centroid - pcseg::centroid(&o.cloud)).norm() < 1e-9);
    assert_eq!(ids(&inv), all_ids, "no object lost or added");
    for (_, oid, pts) in &added[1..] {
        assert_eq!(&inv.get(*oid).unwrap().cloud, pts);
    }

    // the map points to remove when grasping an object are around its centroid
    let idx = inv.removal_indices(id, &rescan.points, 1.0).unwrap();
    let mine = (0..rescan.points.len())
        .filter(|&i| rescan.labels[i] == k)
        .collect::<std::collections::HashSet<_>>();
    let inside = idx.iter().filter(|i| mine.contains(i)).count();
    assert!(
        inside as f64 >= 0.95 * mine.len() as f64,
        "{inside}/{}",
        mine.len()
    );
    for &i in &idx {
        assert!((rescan.points[i] - inv.get(id).unwrap().centroid).norm() <= 1.0);
    }
}

#[test]
fn bad_inventory_input_is_a_typed_error() {
    let mut inv = Inventory::new();
    assert!(matches!(inv.add(vec![], None), Err(PcError::Empty(_))));
    assert!(matches!(
        inv.add(vec![Point3::new(f64::NAN, 0.0, 0.0)], None),
        Err(PcError::NonFinite(_))
    ));
    assert!(inv.objects().is_empty(), "failed adds add nothing");
    let cloud: Vec<Point3<f64>> = (0..50)
        .map(|i| {
            Point3::new(
                i as f64 * 0.01,
                (i % 7) as f64 * 0.01,
                (i % 3) as f64 * 0.01,
            )
        })
        .collect();
    let id = inv.add(cloud.clone(), None).unwrap();
    let icp = TestIcp::default();
    let e = Isometry3::identity();
    assert!(matches!(
        inv.grasp(id + 1, e),
        Err(PcError::InvalidParam(_))
    ));
    assert!(matches!(inv.release(id, e), Err(PcError::InvalidParam(_))));
    assert!(matches!(
        inv.realign(id + 1, &cloud, &icp),
        Err(PcError::InvalidParam(_))
    ));
    assert!(matches!(inv.realign(id, &[], &icp), Err(PcError::Empty(_))));
    assert!(matches!(
        inv.realign(id, &[Point3::new(0.0, f64::INFINITY, 0.0)], &icp),
        Err(PcError::NonFinite(_))
    ));
    assert!(inv.removal_indices(id + 1, &cloud, 1.0).is_err());
    inv.grasp(id, e).unwrap();
    assert!(matches!(inv.grasp(id, e), Err(PcError::InvalidParam(_))));
    // nothing changed by the failed calls
    let o = inv.get(id).unwrap();
    assert_eq!(o.cloud, cloud);
    assert_eq!(inv.objects().len(), 1);
    // a second object gets a new id, ids are never reused
    let id2 = inv
        .add(cloud.iter().map(|p| p + Vector3::x()).collect(), None)
        .unwrap();
    assert_ne!(id, id2);
    assert_eq!(inv.nearest(&Point3::new(1.2, 0.0, 0.0)).unwrap().id, id2);
}
