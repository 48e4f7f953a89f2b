//! The as-built feedback helpers and the spin-scan hole fill on hand-made geometry.

use drystone_planner::mesh::StoneMesh;
use drystone_planner::wall::ElevationMap;
use nalgebra::{Isometry3, Point3, Vector3};
use wall_mission::{gripper_hole_fill, hull_penetration, placed_stone_points, terrain_penetration};

#[test]
fn hull_penetration_is_the_depth_of_the_deepest_point() {
    // 1 m cube centred at (2, 0, 0.5)
    let cube = StoneMesh::cuboid(Vector3::new(1.0, 1.0, 1.0));
    let t = Isometry3::translation(2.0, 0.0, 0.5);
    // 0.1 m inside the -x face, 0.3 m inside the top face (the nearest face counts)
    let pts = [Point3::new(1.6, 0.0, 0.5), Point3::new(2.0, 0.0, 0.7)];
    assert!((hull_penetration(&pts[..1], &cube, &t) - 0.1).abs() < 1e-9);
    assert!((hull_penetration(&pts, &cube, &t) - 0.3).abs() < 1e-9);
    // outside: 0
    assert_eq!(
        hull_penetration(&[Point3::new(3.0, 0.0, 0.5)], &cube, &t),
        0.0
    );
}

#[test]
fn terrain_penetration_and_own_points() {
    let map = ElevationMap::flat(-2.0, -2.0, 2.0, 2.0, 0.2, 0.1).expect("flat map");
    assert!((terrain_penetration(&[Point3::new(0.0, 0.0, 0.04)], &map) - 0.06).abs() < 1e-9);
    assert_eq!(
        terrain_penetration(&[Point3::new(0.0, 0.0, 0.5)], &map),
        0.0
    );
    // ground points and points at a neighbour's surface go, the stone's own stay
    let scan = vec![
        Point3::new(0.0, 0.0, 0.12), // ground (within 5 cm of the map)
        Point3::new(0.0, 0.0, 0.4),  // own
        Point3::new(0.5, 0.0, 0.4),  // on the neighbour
        Point3::new(0.3, 0.0, 0.4),  // own, 0.2 m from the neighbour
    ];
    let nb = vec![vec![Point3::new(0.51, 0.0, 0.4)]];
    let own = placed_stone_points(&scan, &map, &nb, 0.05, 0.04);
    assert_eq!(own, vec![scan[1], scan[3]]);
}

#[test]
fn hole_fill_closes_only_the_hole_next_to_the_gripper() {
    // a 0.4 m sphere sampled densely, with two caps missing: one inside a "jaw box" on +y,
    // one on -z more than `near` (8 cm) from it
    let mut cloud = Vec::new();
    let n = 60;
    for i in 0..n {
        for j in 0..2 * n {
            let th = std::f64::consts::PI * (i as f64 + 0.5) / n as f64;
            let ph = std::f64::consts::PI * j as f64 / n as f64;
            let p = Point3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()) * 0.4;
            if p.y > 0.3 || p.z < -0.3 {
                continue;
            }
            cloud.push(p);
        }
    }
    let jaw = [
        [-0.1, 0.35, -0.1],
        [0.1, 0.35, -0.1],
        [0.1, 0.5, -0.1],
        [-0.1, 0.5, -0.1],
        [-0.1, 0.35, 0.1],
        [0.1, 0.35, 0.1],
        [0.1, 0.5, 0.1],
        [-0.1, 0.5, 0.1],
    ]
    .map(|[x, y, z]| Point3::new(x, y, z));
    let fill = gripper_hole_fill(&cloud, &[jaw], 0.04, 0.04, 0.08);
    assert!(fill.len() > 10, "only {} fill points", fill.len());
    // all fill points lie in the +y hole (on the hull's cap plane y ≈ 0.3), none in the -z one
    assert!(fill.iter().all(|p| p.y > 0.25), "{fill:?}");
    assert!(fill.iter().all(|p| p.z > -0.25));
    // no box, no fill; a NaN cell, no fill
    assert!(gripper_hole_fill(&cloud, &[], 0.04, 0.04, 0.2).is_empty());
    assert!(gripper_hole_fill(&cloud, &[jaw], f64::NAN, 0.04, 0.2).is_empty());
}

/// Session 14: the support check says whether a planned pose rests on measured surface.
#[test]
fn unmeasured_support_counts_contacts_far_from_the_scan() {
    use drystone_planner::wall::{AsBuilt, PlacedWallStone, WallStone};
    use wall_mission::unmeasured_support;
    // a 1 m cube (model frame at its centre) resting on flat ground at z = 0
    let cube = mission_sim::mesh::Mesh::cuboid(Vector3::new(0.5, 0.5, 0.5));
    let all = mission_sim::field::sample_surface(&cube, 0.03);
    // a scan that saw the sides and the top but not the bottom face (z = −0.5)
    let no_bottom: Vec<Point3<f64>> = all.iter().filter(|p| p.z > -0.45).copied().collect();
    let map = ElevationMap::flat(-3.0, -3.0, 3.0, 3.0, 0.2, 0.0).expect("flat map");
    let ground = AsBuilt {
        terrain: map.clone(),
        placed: Vec::new(),
    };
    let t = Isometry3::translation(0.0, 0.0, 0.5);
    let seen =
        unmeasured_support(&cube.vertices, &all, &t, &ground, 0.02, 0.06, None).expect("check");
    assert!(seen.contact > 100, "{seen:?}");
    assert_eq!(seen.unmeasured, 0, "{seen:?}");
    let blind = unmeasured_support(&cube.vertices, &no_bottom, &t, &ground, 0.02, 0.06, None)
        .expect("check");
    assert_eq!(blind.contact, seen.contact);
    // the bottom's rim lies within 6 cm of the seen sides; its inside does not
    assert!(blind.unmeasured_fraction() > 0.6, "{blind:?}");
    // turned over (bottom face up), it rests on its measured top: no unmeasured contact
    let flipped = Isometry3::from_parts(
        nalgebra::Translation3::new(0.0, 0.0, 0.5),
        nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    );
    let top = unmeasured_support(
        &cube.vertices,
        &no_bottom,
        &flipped,
        &ground,
        0.02,
        0.06,
        None,
    )
    .expect("check");
    assert_eq!(top.unmeasured, 0, "{top:?}");
    // lifted 0.1 m off the ground: no contact at all
    let up = Isometry3::translation(0.0, 0.0, 0.6);
    let free = unmeasured_support(&cube.vertices, &no_bottom, &up, &ground, 0.02, 0.06, None)
        .expect("check");
    assert_eq!(free.contact, 0);
    assert_eq!(free.unmeasured_fraction(), 0.0);
    // resting on a placed stone's top (another cube below) counts as contact too
    let below = WallStone::new(
        "below",
        &StoneMesh::cuboid(Vector3::new(1.0, 1.0, 1.0)),
        2500.0,
    )
    .expect("stone");
    let stacked = AsBuilt {
        terrain: map,
        placed: vec![PlacedWallStone {
            stone: below,
            t_world_stone: Isometry3::translation(0.0, 0.0, 0.5),
        }],
    };
    let on_top = Isometry3::translation(0.0, 0.0, 1.5);
    let s = unmeasured_support(
        &cube.vertices,
        &no_bottom,
        &on_top,
        &stacked,
        0.02,
        0.06,
        None,
    )
    .expect("check");
    assert_eq!(s.contact, blind.contact);
    assert_eq!(s.unmeasured, blind.unmeasured);
    // a region: only unmeasured contact within `near` of a box counts (a "jaw" box beside
    // the bottom's +x half counts that half; one above the top counts nothing)
    let jaw_low = [(Point3::new(0.6, -0.5, -0.6), Point3::new(0.8, 0.5, -0.4))];
    let half = unmeasured_support(
        &cube.vertices,
        &no_bottom,
        &t,
        &ground,
        0.02,
        0.06,
        Some((&jaw_low[..], 0.6)),
    )
    .expect("check");
    assert!(
        half.unmeasured > 0 && half.unmeasured < blind.unmeasured,
        "{half:?}"
    );
    let jaw_high = [(Point3::new(-0.5, -0.5, 0.6), Point3::new(0.5, 0.5, 0.8))];
    let none = unmeasured_support(
        &cube.vertices,
        &no_bottom,
        &t,
        &ground,
        0.02,
        0.06,
        Some((&jaw_high[..], 0.2)),
    )
    .expect("check");
    assert_eq!(none.unmeasured, 0, "{none:?}");
    assert_eq!(none.contact, blind.contact);
    // no measured points: an error, not a silent pass
    assert!(unmeasured_support(&cube.vertices, &[], &t, &ground, 0.02, 0.06, None).is_err());
}
