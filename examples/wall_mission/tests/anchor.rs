//! The as-built anchor rule and the wall-alone diagnosis (session 18) on hand-made boxes.

use drystone_planner::mesh::StoneMesh;
use drystone_planner::wall::{AsBuilt, ElevationMap, PlacedWallStone, WallConfig, WallStone};
use nalgebra::{Isometry3, Vector3};
use wall_mission::{AnchorVerdict, anchor_verdict, wall_alone_diagnosis};

fn block(id: &str, size: [f64; 3]) -> WallStone {
    WallStone::new(
        id,
        &StoneMesh::cuboid(Vector3::new(size[0], size[1], size[2])),
        2700.0,
    )
    .expect("box")
}

fn wall(placed: Vec<(WallStone, [f64; 3])>) -> AsBuilt {
    AsBuilt {
        terrain: ElevationMap::flat(-2.0, -2.0, 2.0, 2.0, 0.1, 0.0).expect("flat"),
        placed: placed
            .into_iter()
            .map(|(stone, [x, y, z])| PlacedWallStone {
                stone,
                t_world_stone: Isometry3::translation(x, y, z),
            })
            .collect(),
    }
}

#[test]
fn a_stone_resting_on_the_older_wall_is_adopted_and_one_that_falls_is_anchored() {
    let cfg = WallConfig::default();
    let base = || (block("base", [0.6, 0.6, 0.3]), [0.0, 0.0, 0.15]);
    // 1 cm above the base's top: it drops 1 cm and is adopted at its settled pose
    let top = wall(vec![
        base(),
        (block("top", [0.4, 0.4, 0.2]), [0.0, 0.0, 0.41]),
    ]);
    let (v, moved) = anchor_verdict(&top, &cfg, 0.03, 3f64.to_radians());
    let (d, _) = moved.expect("settled");
    assert!(d > 0.005 && d < 0.03, "moved {d}");
    match v {
        AnchorVerdict::Adopt(t) => assert!((t.translation.z - 0.40).abs() < 0.01, "{t:?}"),
        AnchorVerdict::Anchor => panic!("a stone 1 cm above its support must be adopted"),
    }
    // its centre 0.15 m past the base's edge: it tips off and is anchored
    let over = wall(vec![
        base(),
        (block("over", [0.4, 0.4, 0.2]), [0.45, 0.0, 0.40]),
    ]);
    let (v, moved) = anchor_verdict(&over, &cfg, 0.03, 3f64.to_radians());
    assert_eq!(v, AnchorVerdict::Anchor, "moved {moved:?}");
    assert!(moved.is_some_and(|(d, r)| d > 0.03 || r > 3f64.to_radians()));
    // the older stone is fixed in the verdict's settle, not in the caller's wall
    assert!(!over.placed[0].stone.is_anchored());
}

#[test]
fn the_diagnosis_names_interpenetrating_neighbours_and_anchored_stones_stay() {
    let cfg = WallConfig::default();
    // two 0.5 m boxes on the ground whose hulls overlap by 0.1 m in x
    let a = || block("a", [0.5, 0.5, 0.5]);
    let ab = wall(vec![(a(), [0.0, 0.0, 0.25]), (a(), [0.4, 0.0, 0.25])]);
    let d = wall_alone_diagnosis(&ab, &cfg, 1.0).expect("settled");
    assert_eq!(d.len(), 2);
    for s in &d {
        assert!(
            (s.neighbour_penetration - 0.1).abs() < 0.01,
            "{s:?} should overlap its neighbour by 0.1 m"
        );
        assert_eq!(s.deepest_neighbour, Some(1 - s.index));
        assert!(s.terrain_penetration < 0.01 && s.lowest_above_terrain.abs() < 0.01);
        assert!(!s.anchored);
    }
    // pushed apart in the planner's physics
    assert!(d.iter().any(|s| s.moved > 0.02), "{d:?}");
    // anchored, neither moves
    let fixed = AsBuilt {
        placed: ab
            .placed
            .iter()
            .map(|p| PlacedWallStone {
                stone: p.stone.clone().anchored(true),
                t_world_stone: p.t_world_stone,
            })
            .collect(),
        ..ab.clone()
    };
    let d = wall_alone_diagnosis(&fixed, &cfg, 1.0).expect("settled");
    assert!(d.iter().all(|s| s.anchored && s.moved < 1e-9), "{d:?}");
}

#[test]
fn the_ground_re_measure_keeps_the_nodes_under_placed_stones() {
    use nalgebra::Point3;
    use wall_mission::remeasure_terrain_keeping;
    let map = || ElevationMap::flat(-1.0, -1.0, 1.0, 1.0, 0.2, 0.0).expect("flat");
    // a placed stone's model: its top at z = 0.3 over x, y in [-0.1, 0.1]
    let model: Vec<Point3<f64>> = (0..5)
        .flat_map(|i| {
            (0..5).map(move |j| Point3::new(-0.1 + 0.05 * i as f64, -0.1 + 0.05 * j as f64, 0.3))
        })
        .collect();
    // the rescan sees the stone's top 0.1 m higher than the model (belief off) and flat
    // ground 0.05 m up at x = 0.6
    let mut scan: Vec<Point3<f64>> = model
        .iter()
        .map(|p| p + Vector3::new(0.0, 0.0, 0.1))
        .collect();
    for k in 0..5 {
        scan.push(Point3::new(0.6 + 0.01 * k as f64, 0.0, 0.05));
    }
    let c = Point3::new(0.0, 0.0, 0.0);
    let mut old = map();
    remeasure_terrain_keeping(
        &mut old,
        &scan,
        std::slice::from_ref(&model),
        &c,
        1.0,
        0.06,
        false,
    );
    assert!(
        old.height_at(0.0, 0.0) > 0.3,
        "session 17: the ground rose into the stone"
    );
    let mut kept = map();
    remeasure_terrain_keeping(&mut kept, &scan, &[model], &c, 1.0, 0.06, true);
    assert!(
        kept.height_at(0.0, 0.0).abs() < 1e-9,
        "{}",
        kept.height_at(0.0, 0.0)
    );
    // off the stone the ground is re-measured either way
    assert!((kept.height_at(0.6, 0.0) - 0.05).abs() < 1e-9);
    assert!((old.height_at(0.6, 0.0) - 0.05).abs() < 1e-9);
}
