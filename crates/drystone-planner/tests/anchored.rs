//! Anchored placed stones (session 18): fixed bodies in the planner's simulations.

use drystone_planner::mesh::StoneMesh;
use drystone_planner::wall::{
    AsBuilt, DefaultPorts, ElevationMap, PlacedWallStone, WallConfig, WallPlanStatus, WallStone,
    WallTarget, plan_next_stone, settle_wall,
};
use nalgebra::{Isometry3, Vector3};

fn block(id: &str) -> WallStone {
    WallStone::new(id, &StoneMesh::cuboid(Vector3::new(0.5, 0.4, 0.3)), 2700.0).unwrap()
}

fn ground() -> ElevationMap {
    ElevationMap::flat(-1.0, -2.0, 3.0, 2.0, 0.1, 0.0).unwrap()
}

#[test]
fn an_anchored_stone_stays_where_it_is_given_and_a_free_one_falls() {
    assert!(!block("b").is_anchored(), "a new stone is not anchored");
    // 0.5 m above the ground: it falls unless anchored
    let pose = Isometry3::translation(0.0, 0.0, 0.65);
    let wall = |anchored: bool| AsBuilt {
        terrain: ground(),
        placed: vec![PlacedWallStone {
            stone: block("b").anchored(anchored),
            t_world_stone: pose,
        }],
    };
    let cfg = WallConfig::default();
    let free = settle_wall(&wall(false), &cfg, 1.0).unwrap();
    assert!(free.max_displacement > 0.3, "{:?}", free.displacement);
    let fixed = settle_wall(&wall(true), &cfg, 1.0).unwrap();
    assert!(fixed.max_displacement < 1e-9, "{:?}", fixed.displacement);
    assert!(
        (fixed.poses[0].translation.vector - pose.translation.vector).norm() < 1e-9,
        "{:?}",
        fixed.poses[0]
    );
}

#[test]
fn a_placed_stone_given_above_its_support_blocks_the_next_one_unless_anchored() {
    let target = WallTarget::double_faced(2.0, 1.0, 0.8, 0.6, Isometry3::identity()).unwrap();
    let cfg = WallConfig {
        max_physics_candidates: 2,
        prescreen_candidates: 4,
        final_check_time: 2.0,
        // the whole-wall checks start from the as-built poses
        wall_check_from_settled: false,
        ..WallConfig::default()
    };
    let mut ab = AsBuilt {
        terrain: ground(),
        placed: vec![],
    };
    let mut inv = vec![block("b0"), block("b1")];
    let first = plan_next_stone(&target, &ab, &inv, &cfg, &mut DefaultPorts).unwrap();
    assert_eq!(first.status, WallPlanStatus::Planned, "{}", first.reason);
    let s = inv.remove(first.stone.unwrap());
    // "measured" 2 cm above where it rests: it drops in the long check (1 cm allowed)
    ab.placed.push(PlacedWallStone {
        stone: s,
        t_world_stone: Isometry3::translation(0.0, 0.0, 0.02) * first.t_world_stone,
    });
    let off = plan_next_stone(&target, &ab, &inv, &cfg, &mut DefaultPorts).unwrap();
    assert_eq!(off.status, WallPlanStatus::NoSolution, "{}", off.reason);
    // anchored, it holds where it was measured and the second box is planned
    let s = ab.placed[0].stone.clone().anchored(true);
    ab.placed[0].stone = s;
    let on = plan_next_stone(&target, &ab, &inv, &cfg, &mut DefaultPorts).unwrap();
    assert_eq!(on.status, WallPlanStatus::Planned, "{}", on.reason);
    assert!(on.stats.final_check_worst.is_some_and(|w| w.0 <= 0.01));
}
