//! `adapters::ReplanGraspGenerator`, reorient's grasp-generator port from grasp2jaw: the
//! grasps it returns are reachable by HEAP at the settled pose and at the placement pose,
//! a stone walled in by scene points gets none, and its plan budget holds.

mod support;

use grasp2jaw::{Plane, SiteInputs};
use mission_sim::adapters::{HeapReach, ReplanGraspGenerator, t_reorient_tcp};
use mission_sim::field::setup_heap;

use nalgebra::{Isometry3, Point3, Translation3};
use reorient::GraspGenerator;

struct Fixture {
    robot: mission_sim::field::Robot,
    object: grasp2jaw::ObjectModel,
    reo: reorient::ObjectModel,
    /// The stone resting on the ground (z = 0) in the flipping zone.
    t_settled: Isometry3<f64>,
    /// The same orientation at the wall.
    t_place: Isometry3<f64>,
}

fn fixture() -> Fixture {
    let site = support::terrain_site(10.0, 2);
    let (_world, robot) = setup_heap(site, &Point3::new(4.5, 0.0, 3.0), 120, 1, 1).unwrap();
    let set = support::boulders();
    let mesh = &set[0].1.mesh;
    let object =
        grasp2jaw::ObjectModel::new(mesh.vertices.clone(), mesh.triangles.clone(), 0.04, 1)
            .unwrap();
    let reo = reorient::ObjectModel::new(
        mesh.vertices.clone(),
        mesh.triangles.clone(),
        2700.0,
        reorient::CollisionApprox::ConvexHull,
    )
    .unwrap();
    let z_min = mesh.vertices.iter().map(|p| p.z).fold(f64::MAX, f64::min);
    Fixture {
        robot,
        object,
        reo,
        t_settled: Isometry3::from(Translation3::new(-0.7, -3.7, -z_min)),
        t_place: Isometry3::from(Translation3::new(0.0, 4.6, -z_min)),
    }
}

fn ground() -> Plane {
    Plane::new(nalgebra::Vector3::z(), Point3::origin()).unwrap()
}

#[test]
fn returned_grasps_are_reachable_at_the_settled_and_the_placement_pose() {
    let f = fixture();
    let reach = HeapReach::new(f.robot.rig.clone());
    let place = SiteInputs {
        map: &[],
        models: &[],
        ground: Some(ground()),
        t_map_object: f.t_place,
    };
    let generator = ReplanGraspGenerator::new(
        &f.robot.gripper,
        f.robot.grasp_params.clone(),
        &f.object,
        &[],
        ground(),
        place,
        Some(&reach),
        3,
        2,
    );
    let grasps = generator.generate(&f.reo, &f.t_settled);
    assert!(
        !grasps.is_empty(),
        "a free boulder on flat ground has grasps"
    );
    assert!(grasps.len() <= 3);
    assert_eq!(generator.calls(), 1);
    assert_eq!(generator.returned(), grasps.len());
    let mut rig = f.robot.rig.clone();
    for g in &grasps {
        // back in grasp2jaw's TCP convention, at both poses
        for t in [f.t_settled, f.t_place] {
            let tcp = t * g.t_object_tcp * t_reorient_tcp();
            assert!(rig.reachable(&tcp), "returned grasp not reachable at {t:?}");
            // the TCP is at the stone (within its size), not somewhere else
            let d = (tcp.translation.vector - t.translation.vector).norm();
            assert!(d < 1.5, "TCP {d:.2} m from the stone's frame");
        }
        assert!(g.opening.is_finite());
    }
    // the budget: the second plan is the last one
    let _ = generator.generate(&f.reo, &f.t_settled);
    assert!(generator.generate(&f.reo, &f.t_settled).is_empty());
    assert_eq!(generator.calls(), 2);
}

#[test]
fn a_walled_in_stone_gets_no_grasp() {
    let f = fixture();
    // a dense shell of scene points from 0.12 m to 0.52 m beyond the stone's footprint
    // and a lid 0.12 m over its top: no jaw fits anywhere around it, from any direction
    let c = f.t_settled.translation.vector;
    let verts: Vec<Point3<f64>> = f
        .object
        .vertices()
        .iter()
        .map(|p| f.t_settled * p)
        .collect();
    let r_fp = verts
        .iter()
        .map(|p| (p.coords - c).xy().norm())
        .fold(0.0, f64::max);
    let top = verts.iter().map(|p| p.z).fold(f64::MIN, f64::max);
    let mut shell = Vec::new();
    let r_in = r_fp + 0.12;
    let step = 0.05;
    let n = (2.0 * (r_in + 0.4) / step) as i32;
    for i in 0..=n {
        for j in 0..=n {
            for k in 0..=((top + 0.6) / step) as i32 {
                let p = Point3::new(
                    c.x - r_in - 0.4 + i as f64 * step,
                    c.y - r_in - 0.4 + j as f64 * step,
                    k as f64 * step,
                );
                let d = (p.coords - c).xy().norm();
                if d < r_in + 0.4 && (d > r_in || p.z > top + 0.12) {
                    shell.push(p);
                }
            }
        }
    }
    let reach = HeapReach::new(f.robot.rig.clone());
    let place = SiteInputs {
        map: &[],
        models: &[],
        ground: Some(ground()),
        t_map_object: f.t_place,
    };
    let generator = ReplanGraspGenerator::new(
        &f.robot.gripper,
        f.robot.grasp_params.clone(),
        &f.object,
        &shell,
        ground(),
        place,
        Some(&reach),
        3,
        4,
    );
    assert!(generator.generate(&f.reo, &f.t_settled).is_empty());
    assert_eq!(generator.calls(), 1);
    assert_eq!(generator.returned(), 0);
}
