//! The pick loop's rules on the planner's grasps (`field::PickRules`) and the squeeze
//! geometry they use (`grasping::squeeze_geometry`).

use grasp2jaw::object::sphere_mesh;
use grasp2jaw::{
    CloudParams, Gripper, ObjectModel, PlanRequest, Plane, PlannerParams, RankedGrasp, SiteInputs,
};
use mission_sim::field::{PickRules, worst_edge_squeeze};
use mission_sim::grasping::squeeze_geometry;
use nalgebra::{Isometry3, Point3, Vector3};

#[test]
fn contacts_at_opposite_pad_edges_lean_the_squeeze_line() {
    // parallel pads pushing along ±y, contacts 0.6 m apart along y
    let push = [Vector3::new(0.0, -1.0, 0.0), Vector3::new(0.0, 1.0, 0.0)];
    let centred = squeeze_geometry(
        [Point3::new(-0.4, 0.3, 0.0), Point3::new(-0.4, -0.3, 0.0)],
        push,
    )
    .unwrap();
    assert!(centred.worst() < 1e-9, "{centred:?}");
    assert!(centred.across < 1e-12);
    // at opposite edges of a 0.32 m wide pad: atan(0.32 / 0.6) = 28.1°, outside μ = 0.5's cone
    let edges = squeeze_geometry(
        [Point3::new(-0.4, 0.3, 0.16), Point3::new(-0.4, -0.3, -0.16)],
        push,
    )
    .unwrap();
    let want = (0.32f64 / 0.6).atan();
    assert!((edges.off[0] - want).abs() < 1e-9, "{edges:?}");
    assert!((edges.off[1] - want).abs() < 1e-9, "{edges:?}");
    assert!((edges.across - 0.32).abs() < 1e-12);
    assert!(edges.worst() > 0.5f64.atan());
    assert!(squeeze_geometry([Point3::origin(); 2], push).is_none());
}

fn sphere_plan(radius: f64) -> (Gripper, Vec<RankedGrasp>, Isometry3<f64>, Vec<Point3<f64>>) {
    let g = Gripper::heap();
    let (v, f) = sphere_mesh(radius, 16);
    let samples = v.clone();
    let obj = ObjectModel::new(v, f, 0.05, 3).unwrap();
    let ground = Plane::new(Vector3::z(), Point3::origin()).unwrap();
    let t_pick = Isometry3::translation(0.0, 0.0, radius);
    let site = SiteInputs {
        map: &[],
        models: &[],
        ground: Some(ground),
        t_map_object: t_pick,
    };
    let p = PlannerParams {
        num_samples: 300,
        cloud: CloudParams {
            voxel_size: 0.05,
            ..CloudParams::default()
        },
        ..PlannerParams::default()
    };
    let plan = grasp2jaw::plan_grasps(
        &g,
        &p,
        &PlanRequest {
            object: &obj,
            pick: site,
            place: site,
        },
    )
    .unwrap();
    assert!(plan.grasps.len() > 3, "{:?}", plan.no_grasp);
    (g, plan.grasps, t_pick, samples)
}

#[test]
fn failed_grasps_and_their_neighbours_go_last() {
    let (g, grasps, t_pick, _) = sphere_plan(0.5);
    let rules = PickRules {
        distinct_retry: Some((0.15, 20f64.to_radians())),
        ..PickRules::default()
    };
    let order: Vec<&RankedGrasp> = grasps.iter().collect();
    // nothing failed yet: the planner's order
    let same = rules.after_failures(order.clone(), &t_pick, &[]);
    assert!(same.iter().zip(&order).all(|(a, b)| std::ptr::eq(*a, *b)));
    // the best one failed: it and every grasp within 0.15 m and 20° of it go last
    let failed = [t_pick.inverse() * grasps[0].t_map_tcp_pick];
    let next = rules.after_failures(order.clone(), &t_pick, &failed);
    assert_eq!(next.len(), grasps.len());
    let similar = |x: &RankedGrasp| {
        let t = t_pick.inverse() * x.t_map_tcp_pick;
        (t.translation.vector - failed[0].translation.vector).norm() <= 0.15
            && t.rotation.angle_to(&failed[0].rotation) <= 20f64.to_radians()
    };
    let first_similar = next.iter().position(|x| similar(x)).unwrap();
    assert!(
        next[first_similar..].iter().all(|x| similar(x)) || first_similar == 0,
        "similar grasps are not all at the end"
    );
    assert!(std::ptr::eq(*next.last().unwrap(), &grasps[0]) || similar(next.last().unwrap()));
    if next.iter().any(|x| !similar(x)) {
        assert!(
            !similar(next[0]),
            "a dissimilar grasp exists but is not first"
        );
    }
    // the rule off: the planner's order even after failures
    let off = PickRules {
        distinct_retry: None,
        ..PickRules::default()
    };
    let kept = off.after_failures(order.clone(), &t_pick, &failed);
    assert!(kept.iter().zip(&order).all(|(a, b)| std::ptr::eq(*a, *b)));
    // the edge rule on a sphere: a finite angle below 90°, and the order is a permutation
    for x in &grasps {
        let a = worst_edge_squeeze(&g, x, &t_pick, &sphere_plan_samples(0.5)).unwrap();
        assert!(
            a.is_finite() && a > 0.0 && a < std::f64::consts::FRAC_PI_2,
            "{a}"
        );
    }
}

fn sphere_plan_samples(radius: f64) -> Vec<Point3<f64>> {
    sphere_mesh(radius, 16).0
}

#[test]
fn the_edge_rule_puts_narrow_grasps_after_wide_ones() {
    let (g, grasps, t_pick, samples) = sphere_plan(0.5);
    let strict = PickRules {
        // limit atan(0.5) − 10° = 16.6°: atan(e / d) with e up to the 0.4 m jaw width
        edge_squeeze_margin: Some(10f64.to_radians()),
        distinct_retry: None,
        squeeze_cone_margin: None,
    };
    let limit = 0.5f64.atan() - 10f64.to_radians();
    let order = strict.order(&g, &grasps, &t_pick, &samples);
    assert_eq!(order.len(), grasps.len());
    let pass: Vec<bool> = order
        .iter()
        .map(|x| worst_edge_squeeze(&g, x, &t_pick, &samples).is_some_and(|a| a <= limit))
        .collect();
    // passing grasps first, then the others
    let first_fail = pass.iter().position(|p| !p).unwrap_or(pass.len());
    assert!(pass[first_fail..].iter().all(|p| !p), "{pass:?}");
}
