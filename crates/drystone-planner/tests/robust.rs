//! The plan robustness check (session 22, `WallConfig::robust_variants`): a box on flat
//! ground survives perturbed starts; with a limit below the shift every start is refused.

use drystone_planner::mesh::StoneMesh;
use drystone_planner::wall::{
    AsBuilt, DefaultPorts, ElevationMap, WallConfig, WallPlan, WallPlanStatus, WallStone,
    WallTarget, plan_next_stone,
};
use nalgebra::{Isometry3, Vector3};

fn plan_box(cfg: &WallConfig) -> WallPlan {
    let target = WallTarget::double_faced(2.0, 1.0, 0.8, 0.6, Isometry3::identity()).unwrap();
    let ab = AsBuilt {
        terrain: ElevationMap::flat(-1.0, -2.0, 3.0, 2.0, 0.1, 0.0).unwrap(),
        placed: vec![],
    };
    let s = WallStone::new(
        "box",
        &StoneMesh::cuboid(Vector3::new(0.5, 0.4, 0.3)),
        2700.0,
    )
    .unwrap();
    let cfg = WallConfig {
        max_physics_candidates: 2,
        prescreen_candidates: 4,
        // the first stone goes through the whole-wall checks (and so the robustness check)
        wall_check_first: true,
        ..*cfg
    };
    plan_next_stone(&target, &ab, &[s], &cfg, &mut DefaultPorts).unwrap()
}

#[test]
fn a_box_on_flat_ground_is_robust_and_a_limit_below_the_shift_refuses_it() {
    let off = plan_box(&WallConfig::default());
    assert_eq!(off.status, WallPlanStatus::Planned, "{}", off.reason);
    assert_eq!(off.stats.robust_checks, 0);

    let on = plan_box(&WallConfig {
        robust_variants: 4,
        ..WallConfig::default()
    });
    assert_eq!(on.status, WallPlanStatus::Planned, "{}", on.reason);
    assert!(on.stats.robust_checks > 0);
    assert_eq!(on.stats.robust_refused, 0);

    // the shifted starts rest where they were put, 2.5 cm from the settled pose
    let strict = plan_box(&WallConfig {
        robust_variants: 4,
        robust_max_move: 0.01,
        ..WallConfig::default()
    });
    assert_eq!(
        strict.status,
        WallPlanStatus::NoSolution,
        "{}",
        strict.reason
    );
    // (the stats and candidates are the last pass's: a widened band with no rim point left)
    assert!(
        strict.reason.contains("failed the robustness check"),
        "{}",
        strict.reason
    );
}
