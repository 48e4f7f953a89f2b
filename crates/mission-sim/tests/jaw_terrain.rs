//! The jaw-terrain pick rule (`field::PickRules::jaw_terrain_clearance`) and the clearance it
//! uses (`field::jaw_terrain_clearance` over `field::TerrainLows`).

mod support;

use grasp2jaw::object::sphere_mesh;
use grasp2jaw::{Gripper, ObjectModel, Plane, RankedGrasp, SiteInputs};
use mission_sim::field::{PickRules, TerrainLows, jaw_terrain_clearance};
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

fn sphere_grasps(radius: f64) -> (Gripper, Vec<RankedGrasp>) {
    let g = Gripper::heap();
    let (v, f) = sphere_mesh(radius, 16);
    let obj = ObjectModel::new(v, f, 0.05, 3).unwrap();
    let ground = Plane::new(Vector3::z(), Point3::origin()).unwrap();
    let site = SiteInputs {
        map: &[],
        models: &[],
        ground: Some(ground),
        t_map_object: Isometry3::translation(0.0, 0.0, radius),
    };
    let plan = support::plan_in_place(&g, &obj, site, 300);
    assert!(plan.grasps.len() > 3, "{:?}", plan.no_grasp);
    (g, plan.grasps)
}

/// Flat terrain at height `z`: a 0.1 m grid over x, y in [-3, 3].
fn flat(z: f64) -> Vec<Point3<f64>> {
    let mut out = Vec::new();
    for i in -30..=30 {
        for j in -30..=30 {
            out.push(Point3::new(i as f64 * 0.1, j as f64 * 0.1, z));
        }
    }
    out
}

/// The TCP at `(x, y, z)` with its `+x` axis (palm side, opposite the approach) straight up.
fn top_down(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    let r = Rotation3::from_axis_angle(&Vector3::y_axis(), -std::f64::consts::FRAC_PI_2);
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

#[test]
fn a_top_down_grasp_clears_flat_terrain_by_its_lowest_jaw_tip() {
    let (gripper, grasps) = sphere_grasps(0.5);
    let mut g = grasps[0].clone();
    g.t_map_tcp_pick = top_down(0.2, -0.1, 1.0);
    assert!((g.t_map_tcp_pick * Vector3::x() - Vector3::z()).norm() < 1e-12);
    // the jaws reach lowest (along -x) at the smaller of the two angles they take
    let theta = g
        .opening_angle
        .min(g.contact_angles[0])
        .min(g.contact_angles[1]);
    let want = 1.0 + gripper.tip_x(theta);
    for z0 in [0.0, 0.25] {
        let terrain = TerrainLows::new(&flat(z0));
        let got = jaw_terrain_clearance(&gripper, &g, &terrain).unwrap();
        assert!(
            (got - (want - z0)).abs() < 1e-9,
            "z0 {z0}: {got} vs {}",
            want - z0
        );
    }
    // lowered by 1 m, the tips are below the terrain
    g.t_map_tcp_pick = top_down(0.2, -0.1, 0.0);
    let got = jaw_terrain_clearance(&gripper, &g, &TerrainLows::new(&flat(0.0))).unwrap();
    assert!((got - (want - 1.0)).abs() < 1e-9 && got < 0.0, "{got}");
    // no mapped column near the jaws: no clearance
    g.t_map_tcp_pick = top_down(10.0, 0.0, 0.0);
    assert!(jaw_terrain_clearance(&gripper, &g, &TerrainLows::new(&flat(0.0))).is_none());
    // a low point farther than the 3 x 3 columns around every corner is not their terrain
    let mut far_pit = flat(0.0);
    far_pit.push(Point3::new(0.2, 2.9, -0.4));
    g.t_map_tcp_pick = top_down(0.2, -0.1, 1.0);
    let got = jaw_terrain_clearance(&gripper, &g, &TerrainLows::new(&far_pit)).unwrap();
    assert!((got - want).abs() < 1e-9, "{got}");
    // terrain raised by 0.25 m around the lowest jaw corner (every column of its 3 x 3
    // within 1.3 m) lowers the clearance by that much
    let lowest = [grasp2jaw::Jaw::Left, grasp2jaw::Jaw::Right]
        .into_iter()
        .flat_map(|j| gripper.jaw(j, theta).vertices())
        .map(|v| g.t_map_tcp_pick * v)
        .min_by(|a, b| a.z.total_cmp(&b.z))
        .unwrap();
    let raised: Vec<Point3<f64>> = flat(0.0)
        .into_iter()
        .map(|p| {
            let near = (p.xy() - lowest.xy()).norm() < 1.3;
            Point3::new(p.x, p.y, if near { 0.25 } else { 0.0 })
        })
        .collect();
    let got = jaw_terrain_clearance(&gripper, &g, &TerrainLows::new(&raised)).unwrap();
    assert!(
        (got - (want - 0.25)).abs() < 1e-9,
        "{got} vs {}",
        want - 0.25
    );
}

#[test]
fn grasps_whose_jaws_come_near_the_terrain_go_last_in_their_order() {
    let (gripper, grasps) = sphere_grasps(0.5);
    let terrain = TerrainLows::new(&flat(0.0));
    // four grasps at known heights: tips 0.30, -0.05, 0.02 and 0.20 m above the terrain
    let theta = |g: &RankedGrasp| {
        g.opening_angle
            .min(g.contact_angles[0])
            .min(g.contact_angles[1])
    };
    let tips = [0.30, -0.05, 0.02, 0.20];
    let placed: Vec<RankedGrasp> = tips
        .iter()
        .zip(&grasps)
        .map(|(h, g)| {
            let mut g = g.clone();
            g.t_map_tcp_pick = top_down(0.0, 0.0, h - gripper.tip_x(theta(&g)));
            g
        })
        .collect();
    for (g, h) in placed.iter().zip(tips) {
        let d = jaw_terrain_clearance(&gripper, g, &terrain).unwrap();
        assert!((d - h).abs() < 1e-9, "{d} vs {h}");
    }
    let order: Vec<&RankedGrasp> = placed.iter().collect();
    let off = PickRules::default();
    assert_eq!(off.jaw_terrain_clearance, None);
    let same = off.clear_of_terrain(&gripper, order.clone(), &terrain);
    assert!(same.iter().zip(&order).all(|(a, b)| std::ptr::eq(*a, *b)));
    let rules = PickRules {
        jaw_terrain_clearance: Some(0.05),
        ..PickRules::default()
    };
    let got = rules.clear_of_terrain(&gripper, order, &terrain);
    let want = [0usize, 3, 1, 2];
    for (g, k) in got.iter().zip(want) {
        assert!(std::ptr::eq(*g, &placed[k]), "expected grasp {k} here");
    }
}
