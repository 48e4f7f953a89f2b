//! The on-edge drop pass (session 28, `WallConfig::edge_drop`): a stone too wide to lie
//! flat anywhere in a narrow target is stood on edge over the drop points.

use drystone_planner::mesh::StoneMesh;
use drystone_planner::wall::{
    AsBuilt, CandidateOutcome, DefaultPorts, ElevationMap, WallConfig, WallPlanStatus, WallStone,
    WallTarget, plan_next_stone,
};
use nalgebra::{Isometry3, Vector3};

fn slab(id: &str, size: [f64; 3]) -> WallStone {
    WallStone::new(
        id,
        &StoneMesh::cuboid(Vector3::new(size[0], size[1], size[2])),
        2700.0,
    )
    .unwrap()
}

/// 2 m long, 1 m high, 0.6 m at the foot and 0.4 m at the top, on flat ground; only the
/// two flat resting facets of a stone are resting orientations (`max_rest_faces` 2), so
/// the ordinary passes and the drop fallback see the slabs lying flat only.
fn narrow_target_and_config(edge_drop: bool) -> (WallTarget, AsBuilt, WallConfig) {
    let target = WallTarget::double_faced(2.0, 1.0, 0.6, 0.4, Isometry3::identity()).unwrap();
    let ab = AsBuilt {
        terrain: ElevationMap::flat(-1.0, -2.0, 3.0, 2.0, 0.1, 0.0).unwrap(),
        placed: vec![],
    };
    let cfg = WallConfig {
        max_physics_candidates: 2,
        prescreen_candidates: 4,
        band_widenings: 0,
        max_rest_faces: 2,
        edge_drop,
        ..WallConfig::default()
    };
    (target, ab, cfg)
}

#[test]
fn a_slab_wider_than_a_narrow_target_is_stood_on_edge_inside_it() {
    // 0.9 x 0.7 x 0.25 m: lying flat it is 0.7 m across a target at most 0.6 m deep
    let inv = vec![slab("slab", [0.9, 0.7, 0.25])];
    let (target, ab, off) = narrow_target_and_config(false);
    let p = plan_next_stone(&target, &ab, &inv, &off, &mut DefaultPorts).unwrap();
    assert_eq!(p.status, WallPlanStatus::NoSolution, "{}", p.reason);
    assert!(p.candidates.iter().all(|c| !c.on_edge));

    let (_, _, on) = narrow_target_and_config(true);
    let p = plan_next_stone(&target, &ab, &inv, &on, &mut DefaultPorts).unwrap();
    assert_eq!(p.status, WallPlanStatus::Planned, "{}", p.reason);
    assert!(p.reason.contains("on-edge drop"), "{}", p.reason);
    // 8 on-edge rotations over each drop point the slab is too wide at
    assert!(
        p.stats.edge_jobs >= 8 && p.stats.edge_jobs % 8 == 0,
        "{:?}",
        p.stats
    );
    let c = p
        .candidates
        .iter()
        .find(|c| c.outcome == CandidateOutcome::Chosen)
        .expect("a chosen candidate");
    assert!(c.on_edge);
    // its 0.25 m axis across the wall (y), and every hull vertex inside the target
    let r = p.t_world_stone.rotation;
    assert!((r * Vector3::z()).y.abs() > 0.95, "{r:?}");
    let hull = inv[0].mesh().transformed(&p.t_world_stone);
    for v in &hull.vertices {
        let (d, covered) = target.outside_distance(v);
        assert!(covered && d <= on.face_tolerance, "{v:?} outside by {d}");
        assert!(v.z > -0.01 && v.z < 1.0 + on.face_tolerance, "{v:?}");
    }
}

#[test]
fn only_the_stones_wider_than_the_target_get_on_edge_drops() {
    // 2.5 m long: beyond the 2 m target's ends in every pose, so every pass fails and the
    // on-edge drop pass runs; the 0.3 m wide one is not wider than the target anywhere
    let (target, ab, on) = narrow_target_and_config(true);
    let narrow = vec![slab("narrow", [2.5, 0.3, 0.25])];
    let p = plan_next_stone(&target, &ab, &narrow, &on, &mut DefaultPorts).unwrap();
    assert_eq!(p.status, WallPlanStatus::NoSolution, "{}", p.reason);
    assert!(p.reason.contains("on-edge drop"), "{}", p.reason);
    assert_eq!(p.stats.edge_jobs, 0, "{:?}", p.stats);
    let wide = vec![slab("wide", [2.5, 0.7, 0.25])];
    let p = plan_next_stone(&target, &ab, &wide, &on, &mut DefaultPorts).unwrap();
    assert_eq!(p.status, WallPlanStatus::NoSolution, "{}", p.reason);
    assert!(p.reason.contains("on-edge drop"), "{}", p.reason);
    assert!(p.stats.edge_jobs >= 8, "{:?}", p.stats);
    assert!(p.candidates.iter().all(|c| c.on_edge));
    // 0.5 m: narrower than the target at the drop points (0.6 m at the foot), wider than
    // its 0.4 m top: on edge only with `edge_drop_top`
    let mid = vec![slab("mid", [2.5, 0.5, 0.25])];
    let p = plan_next_stone(&target, &ab, &mid, &on, &mut DefaultPorts).unwrap();
    assert!(p.reason.contains("on-edge drop"), "{}", p.reason);
    assert_eq!(p.stats.edge_jobs, 0, "{:?}", p.stats);
    let top = WallConfig {
        edge_drop_top: true,
        ..on
    };
    let p = plan_next_stone(&target, &ab, &mid, &top, &mut DefaultPorts).unwrap();
    assert!(p.stats.edge_jobs >= 8, "{:?}", p.stats);
}
