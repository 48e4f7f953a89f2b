//! The pick rules added in session 19: centred closing (`field::centred_grasp`), the point
//! clusters the re-localisation after a miss tries (`field::miss_clusters`) and the similar-grasp
//! test (`PickRules::similar_to_failed`).

mod support;

use grasp2jaw::{Gripper, ObjectModel, Plane, RankedGrasp, SiteInputs};
use mission_sim::field::{CentreClosing, PickRules, centred_grasp, miss_clusters};
use mission_sim::grasping::{PointHash, SlipParams, close_jaws_coupled, jaw_faces, neighbour_risk};
use mission_sim::site::Site;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// A settled boulder on gentle terrain, and the planner's grasps on its exact mesh at its
/// settled pose.
fn boulder_plan() -> (Site, Gripper, Vec<RankedGrasp>) {
    let (site, stone, _, pose) = support::settled_boulder();
    let g = Gripper::heap();
    let obj = ObjectModel::new(
        stone.mesh.vertices.clone(),
        stone.mesh.triangles.clone(),
        0.04,
        5,
    )
    .unwrap();
    let low = stone
        .mesh
        .vertices
        .iter()
        .map(|v| (pose * v).z)
        .fold(f64::INFINITY, f64::min);
    let ground = Plane::new(Vector3::z(), Point3::new(0.0, 0.0, low)).unwrap();
    let at = SiteInputs {
        map: &[],
        models: &[],
        ground: Some(ground),
        t_map_object: pose,
    };
    let plan = support::plan_in_place(&g, &obj, at, 400);
    (site, g, plan.grasps)
}

#[test]
fn a_centred_grasp_closes_without_pushing_the_modelled_stone() {
    let (site, g, grasps) = boulder_plan();
    let slip = SlipParams::default();
    // grasps the planner expects to push the stone at least 4 cm
    let pushing: Vec<&RankedGrasp> = grasps
        .iter()
        .filter(|r| r.closing_shift.abs() >= 0.04)
        .take(6)
        .collect();
    assert!(pushing.len() >= 3, "{} pushing grasps", pushing.len());
    let (mut planned_push, mut centred_push) = (0.0, 0.0);
    for r in pushing {
        let c = centred_grasp(r);
        // the centred TCP is the planned one moved along its closing axis only
        let d = r.t_map_tcp_pick.inverse() * c.t_map_tcp_pick;
        assert!((d.translation.vector - Vector3::new(0.0, -r.closing_shift, 0.0)).norm() < 1e-9);
        assert!(d.rotation.angle() < 1e-9);
        assert_eq!(c.closing_shift, 0.0);
        // the pick-to-place relation of the contacts is unchanged
        let rel = |x: &RankedGrasp| x.t_map_tcp_pick * x.t_map_tcp_place.inverse();
        assert!((rel(&c).to_homogeneous() - rel(r).to_homogeneous()).norm() < 1e-9);
        let jaws = jaw_faces(&g, r.opening_angle, &slip);
        let a = close_jaws_coupled(&site, &r.t_map_tcp_pick, &jaws, &slip).unwrap();
        let b = close_jaws_coupled(&site, &c.t_map_tcp_pick, &jaws, &slip).unwrap();
        planned_push += a.push.norm();
        centred_push += b.push.norm();
    }
    // the planner's pushes happen in the simulator, and centring removes most of them
    assert!(planned_push > 0.1, "planned {planned_push}");
    assert!(
        centred_push < 0.5 * planned_push,
        "centred {centred_push}, planned {planned_push}"
    );
}

#[test]
fn centring_follows_the_rule_mode() {
    let (_, g, grasps) = boulder_plan();
    let shifted = grasps
        .iter()
        .filter(|r| r.closing_shift.abs() >= 0.01)
        .count();
    assert!(shifted > 0);
    let none = PointHash::default();
    let rules = |m| PickRules {
        centre_closing: m,
        neighbour_clearance: Some(0.1),
        ..PickRules::default()
    };
    let (off, n_off) = rules(CentreClosing::Off).centred(&g, &grasps, &[], &none);
    assert_eq!(n_off, 0);
    // (RankedGrasp holds NaN diagnostics: compare the poses)
    let poses =
        |v: &[RankedGrasp]| -> Vec<Isometry3<f64>> { v.iter().map(|r| r.t_map_tcp_pick).collect() };
    assert_eq!(poses(&off), poses(&grasps));
    let (all, n_all) = rules(CentreClosing::All).centred(&g, &grasps, &[], &none);
    assert_eq!(n_all, shifted);
    assert!(all.iter().all(|r| r.closing_shift.abs() < 0.01));
    // no neighbour flags any grasp: nothing to centre
    let (_, n_flagged) = rules(CentreClosing::Flagged).centred(&g, &grasps, &[], &none);
    assert_eq!(n_flagged, 0);
    // a wall of neighbour points beside the first grasp that pushes >= 4 cm: it flags that
    // grasp; the grasp is replaced exactly when its centred variant is not flagged
    let r = grasps
        .iter()
        .position(|r| r.closing_shift.abs() >= 0.04)
        .unwrap();
    let t = grasps[r].t_map_tcp_pick;
    let surface: Vec<Point3<f64>> = vec![t * Point3::new(-0.3, 0.0, 0.0)];
    let s = grasps[r].closing_shift;
    let wall: Vec<Point3<f64>> = (-2..=2)
        .flat_map(|i| {
            (-2..=2).map(move |k| {
                t * Point3::new(
                    -0.3 + 0.03 * i as f64,
                    s + 0.05 * s.signum(),
                    0.03 * k as f64,
                )
            })
        })
        .collect();
    let hash = PointHash::new(&wall, 0.05);
    let clear = |h: &RankedGrasp| {
        neighbour_risk(
            &g,
            &h.t_map_tcp_pick,
            h.opening_angle,
            h.closing_shift,
            &surface,
            &hash,
            0.1,
        )
        .clear(2)
    };
    assert!(!clear(&grasps[r]), "the wall should flag the grasp");
    let c = centred_grasp(&grasps[r]);
    let (out, _) = rules(CentreClosing::Flagged).centred(&g, &grasps, &surface, &hash);
    let want = if clear(&c) {
        c.t_map_tcp_pick
    } else {
        grasps[r].t_map_tcp_pick
    };
    assert_eq!(out[r].t_map_tcp_pick, want);
}

#[test]
fn miss_clusters_are_the_near_linked_components_nearest_first() {
    // a 40-point row at x 0..2, a 35-point row 0.5 m off in y, a 20-point row (too few
    // points), a 40-point row 3 m away (outside the search radius), a stray point
    let row = |n: usize, y: f64, z: f64| -> Vec<Point3<f64>> {
        (0..n).map(|i| Point3::new(0.05 * i as f64, y, z)).collect()
    };
    let mut pts = row(40, 0.0, 0.0);
    pts.extend(row(35, 0.5, 0.0));
    pts.extend(row(20, -0.5, 0.0));
    pts.extend(row(40, 3.0, 0.0));
    pts.push(Point3::new(0.5, 0.0, 0.5));
    // believed centroid next to the second row's centroid (0.85, 0.5, 0)
    let found = miss_clusters(&pts, &Point3::new(0.85, 0.45, 0.0));
    let sizes: Vec<usize> = found.iter().map(|c| c.2.len()).collect();
    assert_eq!(sizes, vec![35, 40]);
    assert!((found[0].1 - Point3::new(0.85, 0.5, 0.0)).norm() < 1e-9);
    assert!((found[0].0 - 0.05).abs() < 1e-9);
    assert!((found[1].1 - Point3::new(0.975, 0.0, 0.0)).norm() < 1e-9);
    assert!(found[0].0 < found[1].0);
    // links of 8 cm: rows of 5 cm spacing hold together; at 10 cm spacing nothing links
    let sparse: Vec<Point3<f64>> = (0..40)
        .map(|i| Point3::new(0.1 * i as f64, 0.0, 0.0))
        .collect();
    assert!(miss_clusters(&sparse, &Point3::new(2.0, 0.0, 0.0)).is_empty());
}

#[test]
fn similar_grasps_are_near_in_the_object_frame() {
    let rules = PickRules::default();
    let (_, _, grasps) = boulder_plan();
    let r = &grasps[0];
    let t_pick = Isometry3::translation(1.0, 2.0, 0.5);
    let failed = [t_pick.inverse() * r.t_map_tcp_pick];
    assert!(rules.similar_to_failed(r, &t_pick, &failed));
    // the same grasp after the stone moved with it is still the same grasp
    let moved = Isometry3::from_parts(
        Translation3::new(0.4, 0.0, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.5),
    );
    let mut m = r.clone();
    m.t_map_tcp_pick = moved * r.t_map_tcp_pick;
    assert!(rules.similar_to_failed(&m, &(moved * t_pick), &failed));
    // 0.3 m away along the closing axis it is another grasp
    let mut o = r.clone();
    o.t_map_tcp_pick = r.t_map_tcp_pick * Translation3::new(0.0, 0.3, 0.0);
    assert!(!rules.similar_to_failed(&o, &t_pick, &failed));
}
