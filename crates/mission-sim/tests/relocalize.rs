//! Multi-start ICP finds a stone that has turned far from the guess (e.g. tipped over after
//! its release), where ICP from the guess alone is not asked to.

use mission_sim::adapters::IcpAlign;
use mission_sim::field::{principal_box_rotations, relocalize_multistart, relocalize_with};
use mission_sim::stones::{fixtures_dir, load_set};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

#[test]
fn a_stone_turned_150_degrees_is_found_from_the_planned_pose() {
    let stone = load_set(&fixtures_dir().join("boulders"))
        .unwrap()
        .swap_remove(3)
        .1;
    let samples: Vec<Point3<f64>> = stone.mesh.vertices.clone();
    let rots = principal_box_rotations(&samples);
    assert_eq!(rots.len(), 24);
    assert!(rots[0].angle() < 1e-12);

    let guess = Isometry3::from_parts(
        Translation3::new(2.0, -1.0, 0.6),
        UnitQuaternion::from_euler_angles(0.1, -0.2, 0.4),
    );
    let turn = UnitQuaternion::from_axis_angle(
        &nalgebra::Unit::new_normalize(Vector3::new(1.0, 0.3, 0.2)),
        150f64.to_radians(),
    );
    let truth = Isometry3::from_parts(Translation3::new(2.03, -0.98, 0.58), turn * guess.rotation);
    // what a scan from above sees: the upper part of the stone
    let world: Vec<Point3<f64>> = samples.iter().map(|p| truth * p).collect();
    let scan: Vec<Point3<f64>> = world
        .iter()
        .filter(|p| p.z > truth.translation.z - 0.1)
        .copied()
        .collect();
    assert!(scan.len() > 200, "{} scan points", scan.len());

    let icp = IcpAlign::default();
    let err = |t: &Isometry3<f64>| {
        (
            (t.translation.vector - truth.translation.vector).norm(),
            t.rotation.angle_to(&truth.rotation).to_degrees(),
        )
    };
    let single = relocalize_with(&icp, &samples, &scan, &guess).map(|r| err(&r.0));
    let (t, rmse) = relocalize_multistart(&icp, &samples, &scan, &guess, |_| true)
        .expect("multi-start finds a fit");
    let (dt, dr) = err(&t);
    assert!(
        dt < 0.02 && dr < 3.0 && rmse < 0.01,
        "multi-start: {dt:.3} m {dr:.1} deg rmse {rmse:.4} (single start: {single:?})"
    );
    // the case needs the other starts: ICP from the guess alone ends far off (175° here)
    assert!(
        single.is_none_or(|(_, r)| r > 20.0),
        "single start found it: {single:?}"
    );
    // from the right orientation both agree; a filter that takes nothing gives nothing
    let near = Isometry3::from_parts(guess.translation, truth.rotation);
    let (t1, _) = relocalize_with(&icp, &samples, &scan, &near).unwrap();
    assert!(err(&t1).1 < 3.0);
    assert!(relocalize_multistart(&icp, &samples, &scan, &guess, |_| false).is_none());
}
