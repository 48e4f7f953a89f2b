//! Tower API: the stand criterion on analytic stacks, the placement-noise model, and the
//! search on boxes (a cantilevered pose is never returned).

use drystone_planner::mesh::StoneMesh;
use drystone_planner::tower::{
    PlacedStone, StandCriterion, TowerConfig, TowerState, TowerStone, perturb_pose,
    search_tower_pose, top_support, tower_stands,
};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn two_boxes() -> Vec<TowerStone> {
    vec![
        TowerStone::new(
            "base",
            &StoneMesh::cuboid(Vector3::new(0.2, 0.2, 0.1)),
            2700.0,
        )
        .unwrap(),
        TowerStone::new(
            "top",
            &StoneMesh::cuboid(Vector3::new(0.1, 0.1, 0.1)),
            2700.0,
        )
        .unwrap(),
    ]
}

fn stack(dx: f64) -> Vec<PlacedStone> {
    vec![
        PlacedStone {
            stone: 0,
            pose: Isometry3::translation(0.0, 0.0, 0.05),
        },
        PlacedStone {
            stone: 1,
            pose: Isometry3::translation(dx, 0.0, 0.15),
        },
    ]
}

#[test]
fn stand_criterion_accepts_a_centred_stack_and_rejects_a_cantilever() {
    let inv = two_boxes();
    let cfg = TowerConfig::default();
    let crit = StandCriterion {
        seconds: 1.5,
        ..StandCriterion::default()
    };
    let ok = tower_stands(&inv, 0.0, &stack(0.03), &cfg, &crit);
    assert!(ok.stands, "{ok:?}");
    assert!(ok.max_displacement < 2e-3);
    // top CoM 2 cm beyond the base edge (0.1 m): it must fall
    let bad = tower_stands(&inv, 0.0, &stack(0.12), &cfg, &crit);
    assert!(!bad.stands, "{bad:?}");
    assert!(bad.max_displacement > 0.01);
}

#[test]
fn perturbation_has_the_requested_size() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let p = Isometry3::new(Vector3::new(0.1, 0.2, 0.3), Vector3::new(0.2, 0.1, -0.3));
    for _ in 0..20 {
        let q = perturb_pose(&p, 2e-3, 1f64.to_radians(), 0.0, &mut rng);
        let d = (q.translation.vector - p.translation.vector).norm();
        assert!((d - 2e-3).abs() < 1e-12, "{d}");
        assert!((q.rotation.angle_to(&p.rotation) - 1f64.to_radians()).abs() < 1e-9);
    }
}

#[test]
fn search_on_a_box_keeps_the_com_over_the_support() {
    let inv = two_boxes();
    let cfg = TowerConfig {
        n_local: 1,
        n_face_seeds: 1,
        max_descent_iters: 1,
        noise_trials: 1,
        ..TowerConfig::default()
    };
    let cur = vec![UnitQuaternion::identity(); inv.len()];
    let mut state = TowerState::new(0.0, 0.0, 0.0);
    state.placed = vec![stack(0.0)[0].clone()];
    state.last_support = top_support(&inv, 0.0, &state.placed, &cfg);
    let plan = search_tower_pose(&inv, &[1], &cur, &state, &cfg, 5).unwrap();
    let best = plan.best.expect("the small box fits on the big one");
    assert!(best.terms.com_margin >= cfg.com_margin);
    assert!(best.pose.translation.z > 0.1);
    // the returned pose stands
    let mut placed = state.placed.clone();
    placed.push(PlacedStone {
        stone: 1,
        pose: best.pose,
    });
    let rep = tower_stands(&inv, 0.0, &placed, &cfg, &StandCriterion::default());
    assert!(rep.stands, "{rep:?}");
}
