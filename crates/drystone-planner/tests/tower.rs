//! Tower API: the stand criterion on analytic stacks, the placement-noise model, and the
//! search on boxes (a cantilevered pose is never returned).

use drystone_planner::mesh::StoneMesh;
use drystone_planner::tower::{
    PlacedStone, StandCriterion, TowerConfig, TowerState, TowerStone, perturb_pose,
    search_tower_pose, settle_trace, top_support, tower_stands,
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

/// A tower state with only the base of [`stack`] placed, its top face the support.
fn base_placed(inv: &[TowerStone], cfg: &TowerConfig) -> TowerState {
    let mut state = TowerState::new(0.0, 0.0, 0.0);
    state.placed = vec![stack(0.0)[0].clone()];
    state.last_support = top_support(inv, 0.0, &state.placed, cfg);
    state
}

/// Asserts that `state`'s tower with the top box (stone 1) added at `pose` stands.
fn assert_top_stands(
    inv: &[TowerStone],
    state: &TowerState,
    pose: Isometry3<f64>,
    cfg: &TowerConfig,
) {
    let mut placed = state.placed.clone();
    placed.push(PlacedStone { stone: 1, pose });
    let rep = tower_stands(inv, 0.0, &placed, cfg, &StandCriterion::default());
    assert!(rep.stands, "{rep:?}");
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
    let state = base_placed(&inv, &cfg);
    let plan = search_tower_pose(&inv, &[1], &cur, &state, &cfg, 5).unwrap();
    let best = plan.best.expect("the small box fits on the big one");
    assert!(best.terms.com_margin >= cfg.com_margin);
    assert!(best.pose.translation.z > 0.1);
    // the returned pose stands
    assert_top_stands(&inv, &state, best.pose, &cfg);
}

#[test]
fn a_seat_seed_alone_finds_a_standing_pose_on_a_box() {
    let inv = two_boxes();
    // only the analytic seats: no random or face restarts
    let cfg = TowerConfig {
        n_local: 0,
        n_face_seeds: 0,
        n_seat_seeds: 2,
        noise_trials: 1,
        ..TowerConfig::default()
    };
    let cur = vec![UnitQuaternion::identity(); inv.len()];
    let state = base_placed(&inv, &cfg);
    let plan = search_tower_pose(&inv, &[1], &cur, &state, &cfg, 11).unwrap();
    let best = plan.best.expect("a seat of the cube on the slab");
    // the cube's faces have margin 5 cm, the slab's top inradius is 10 cm: margin 5 cm
    let seat = best.terms.seat_margin.expect("seeded from a seat");
    assert!((seat - 0.05).abs() < 1e-3, "{seat}");
    // face on face: the whole 0.01 m² face touches, the CoM is 5 cm above the slab top
    assert!((best.terms.area - 0.01).abs() < 1e-3, "{:?}", best.terms);
    assert!(
        (best.pose.translation.z - 0.15).abs() < 2e-3,
        "{:?}",
        best.pose
    );
    assert!(
        best.terms.ahead_margin.is_none(),
        "last stone: no look-ahead"
    );
    assert_top_stands(&inv, &state, best.pose, &cfg);
}

#[test]
fn look_ahead_rates_the_top_face_left_for_the_next_stone() {
    // two stones left: the slab offers a 10 cm inradius top, the cube 5 cm; the other
    // stone's face margin (5 cm or 5 cm / 10 cm) bounds the next level
    let inv = two_boxes();
    let cfg = TowerConfig {
        n_local: 0,
        n_face_seeds: 0,
        n_seat_seeds: 1,
        noise_trials: 0,
        ..TowerConfig::default()
    };
    let cur = vec![UnitQuaternion::identity(); inv.len()];
    let state = TowerState::new(0.0, 0.0, 0.0);
    let plan = search_tower_pose(&inv, &[0, 1], &cur, &state, &cfg, 3).unwrap();
    for c in &plan.per_stone {
        let a = c.terms.ahead_margin.expect("one more level to come");
        // next level margin = min(top inradius - 2 mm slack, next stone's face margin)
        assert!(a > 0.04 && a <= 0.05 + 1e-6, "{} {a}", c.stone);
    }
    assert_eq!(plan.per_stone.len(), 2);
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(12))]
    /// On a level rectangular top face and without loads, the seat margin of a box's
    /// face is the smaller of the top face's inradius and the face's own CoM margin.
    #[test]
    fn seat_margin_of_boxes_is_the_smaller_inradius(
        a in 0.06f64..0.3, b in 0.06f64..0.3, c in 0.03f64..0.1,
        x in 0.04f64..0.2, y in 0.04f64..0.2, z in 0.03f64..0.1,
    ) {
        use drystone_planner::tower::seed::{seat_on_face, stack_top_faces};
        let inv = vec![
            TowerStone::new("base", &StoneMesh::cuboid(Vector3::new(a, b, c)), 2700.0).unwrap(),
            TowerStone::new("top", &StoneMesh::cuboid(Vector3::new(x, y, z)), 2700.0).unwrap(),
        ];
        let placed = vec![PlacedStone { stone: 0, pose: Isometry3::translation(0.0, 0.0, c / 2.0) }];
        let tops = stack_top_faces(&inv, &placed, &Vector3::z(), 0.3, 1e-3);
        proptest::prop_assert_eq!(tops.len(), 1);
        let r_top = a.min(b) / 2.0;
        for (k, f) in inv[1].faces.iter().enumerate() {
            let s = seat_on_face(&inv[1], k, Some(&tops[0]), &nalgebra::Point3::origin(), &[], 16);
            let s = s.expect("a box face seats");
            let want = r_top.min(f.com_margin);
            proptest::prop_assert!((s.margin - want).abs() < 2e-4, "face {} {} vs {}", k, s.margin, want);
            proptest::prop_assert!((s.pose.translation.z - (c + f.normal.dot(&f.centroid.coords))).abs() < 1e-9);
        }
    }
}

#[test]
fn rest_window_measures_the_motion_of_the_last_window() {
    // A box released 20 mm above the ground and judged after 0.05 s is still in free fall
    // (it has fallen g/2 · 0.05² = 12.3 mm): over the last 0.025 s its mean speed is
    // g/2 (0.05² − 0.025²) / 0.025 = 0.368 m/s (semi-implicit Euler at dt = 1/240 s: 5 %
    // more), so the window test must report that speed and fail the stone.
    let inv = two_boxes();
    let cfg = TowerConfig::default();
    let placed = [PlacedStone {
        stone: 1,
        pose: Isometry3::translation(0.0, 0.0, 0.07),
    }];
    let crit = StandCriterion {
        seconds: 0.05,
        rest_window: 0.025,
        ..StandCriterion::default()
    };
    let rep = tower_stands(&inv, 0.0, &placed, &cfg, &crit);
    let expected = 9.81 / 2.0 * (0.05f64.powi(2) - 0.025f64.powi(2)) / 0.025;
    assert!(
        (rep.window_speed - expected).abs() < 0.1 * expected,
        "{} vs {expected}",
        rep.window_speed
    );
    assert!(!rep.stands, "{rep:?}");
    // the same box resting on the ground: at rest by the window test, and the trace's
    // samples agree with the judge's final displacement
    let rest = [PlacedStone {
        stone: 1,
        pose: Isometry3::translation(0.0, 0.0, 0.0505),
    }];
    let crit = StandCriterion {
        seconds: 1.5,
        ..StandCriterion::default()
    };
    let rep = tower_stands(&inv, 0.0, &rest, &cfg, &crit);
    assert!(rep.stands && rep.window_speed < 5e-4, "{rep:?}");
    let trace = settle_trace(&inv, 0.0, &rest, 1.5, 36, &cfg);
    assert_eq!(trace.len(), 10);
    let last = trace.last().unwrap();
    assert!((last.displacements[0] - rep.max_displacement).abs() < 1e-9);
}
