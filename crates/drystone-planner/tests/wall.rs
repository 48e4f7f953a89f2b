//! Wall planner: analytic cases, bad input and properties.

use drystone_planner::PlannerError;
use drystone_planner::mesh::StoneMesh;
use drystone_planner::wall::{
    AsBuilt, CandidateOutcome, CandidateRoute, DefaultPorts, ElevationMap, FailureStage,
    PlacedWallStone, SurfaceMesh, WallConfig, WallPlanStatus, WallStone, WallTarget,
    face_deviation, plan_next_stone, rim_path, settle_wall, settle_wall_tilted, spfh,
    wall_equilibrium,
};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;

fn small_cfg() -> WallConfig {
    WallConfig {
        max_physics_candidates: 2,
        prescreen_candidates: 4,
        // these tests look at one pass's stats; the drop fallback (default on since
        // session 25) has its own test
        drop_fallback: 0,
        ..WallConfig::default()
    }
}

fn flat(z: f64) -> ElevationMap {
    ElevationMap::flat(-1.0, -2.0, 3.0, 2.0, 0.1, z).unwrap()
}

fn boxes(n: usize) -> Vec<WallStone> {
    (0..n)
        .map(|i| {
            WallStone::new(
                format!("box{i}"),
                &StoneMesh::cuboid(Vector3::new(0.5, 0.4, 0.3)),
                2700.0,
            )
            .unwrap()
        })
        .collect()
}

#[test]
fn config_defaults_are_valid_and_bad_fields_are_named() {
    WallConfig::default().validate().unwrap();
    let e = WallConfig {
        ground_cell: 0.0,
        ..WallConfig::default()
    }
    .validate()
    .unwrap_err();
    assert!(e.to_string().contains("ground_cell"), "{e}");
    let e = WallConfig {
        min_top_up: 2.0,
        ..WallConfig::default()
    }
    .validate()
    .unwrap_err();
    assert!(e.to_string().contains("min_top_up"), "{e}");
}

#[test]
fn bad_targets_are_errors() {
    assert!(WallTarget::double_faced(0.0, 1.0, 1.0, 0.5, Isometry3::identity()).is_err());
    assert!(WallTarget::double_faced(2.0, 1.0, 0.5, 1.0, Isometry3::identity()).is_err());
    // two faces facing the same way enclose nothing
    let q = |y: f64| {
        SurfaceMesh::quad(
            Point3::new(0.0, y, 0.0),
            Point3::new(2.0, y, 0.0),
            Point3::new(2.0, y, 1.0),
            Point3::new(0.0, y, 1.0),
        )
        .unwrap()
    };
    let top = SurfaceMesh::quad(
        Point3::new(0.0, -1.0, 1.0),
        Point3::new(2.0, -1.0, 1.0),
        Point3::new(2.0, 0.0, 1.0),
        Point3::new(0.0, 0.0, 1.0),
    )
    .unwrap();
    let e = WallTarget::from_goal_surfaces(&[q(-1.0), q(0.0)], &top, 0.05, Isometry3::identity())
        .unwrap_err();
    assert!(e.to_string().contains("enclose"), "{e}");
    // a horizontal "face"
    let e = WallTarget::from_goal_surfaces(
        std::slice::from_ref(&top),
        &top,
        0.05,
        Isometry3::identity(),
    )
    .unwrap_err();
    assert!(matches!(e, PlannerError::InvalidMesh { .. }), "{e}");
    assert!(SurfaceMesh::new(vec![], vec![]).is_err());
    assert!(SurfaceMesh::new(vec![Point3::origin(); 3], vec![[0, 1, 5]]).is_err());
}

#[test]
fn open_stone_mesh_is_rejected() {
    let mut m = StoneMesh::cuboid(Vector3::new(0.3, 0.2, 0.1));
    m.triangles.pop();
    let e = WallStone::new("open", &m, 2700.0).unwrap_err();
    assert!(matches!(e, PlannerError::NotWatertight { .. }), "{e}");
}

#[test]
fn box_rests_on_all_six_faces() {
    let s = &boxes(1)[0];
    assert_eq!(s.rest_normals().len(), 6);
    for n in s.rest_normals() {
        assert!((n.abs().max() - 1.0).abs() < 1e-9, "{n}");
    }
}

#[test]
fn empty_inventory_and_buried_target() {
    let target = WallTarget::double_faced(2.0, 1.0, 0.8, 0.6, Isometry3::identity()).unwrap();
    let ab = AsBuilt {
        terrain: flat(0.0),
        placed: vec![],
    };
    let e = plan_next_stone(&target, &ab, &[], &small_cfg(), &mut DefaultPorts).unwrap_err();
    assert_eq!(e, PlannerError::EmptyInventory);
    // terrain above the top of the target: nothing to build
    let high = AsBuilt {
        terrain: flat(2.0),
        placed: vec![],
    };
    let p = plan_next_stone(&target, &high, &boxes(1), &small_cfg(), &mut DefaultPorts).unwrap();
    assert_eq!(p.status, WallPlanStatus::NoSolution);
    assert!(p.reason.contains("complete"), "{}", p.reason);
}

#[test]
fn two_boxes_build_from_the_end_inside_the_target() {
    let target = WallTarget::double_faced(2.0, 1.0, 0.8, 0.6, Isometry3::identity()).unwrap();
    let mut ab = AsBuilt {
        terrain: flat(0.0),
        placed: vec![],
    };
    let mut inv = boxes(2);
    let cfg = small_cfg();
    for k in 0..2 {
        let p = plan_next_stone(&target, &ab, &inv, &cfg, &mut DefaultPorts).unwrap();
        assert_eq!(p.status, WallPlanStatus::Planned, "{}", p.reason);
        assert!(p.stability_margin.is_some_and(|m| m > 0.0));
        assert!((p.placement_direction.norm() - 1.0).abs() < 1e-9);
        assert!(p.placement_direction.z < 0.0);
        assert!(
            p.candidates
                .iter()
                .filter(|c| c.outcome == CandidateOutcome::Chosen)
                .count()
                == 1
        );
        let s = inv.remove(p.stone.unwrap());
        // every vertex inside the target within the tolerance, resting on the ground
        let m = s.mesh().transformed(&p.t_world_stone);
        for v in &m.vertices {
            let (d, covered) = target.outside_distance(v);
            assert!(covered && d <= cfg.face_tolerance + 1e-6, "{v} {d}");
            assert!(v.z > -0.01);
        }
        if k == 0 {
            // first stone at an end of the wall (keypoint), i.e. within 0.7 m of x = 0 or 2
            let x = p.t_world_stone.translation.vector.x;
            assert!(!(0.7..=1.3).contains(&x), "x = {x}");
        }
        ab.placed.push(PlacedWallStone {
            stone: s,
            t_world_stone: p.t_world_stone,
        });
    }
    // the two boxes do not overlap (their centres are at least a box width apart in the
    // plane or stacked)
    let c: Vec<_> = ab
        .placed
        .iter()
        .map(|p| p.stone.com_pose(&p.t_world_stone).translation.vector)
        .collect();
    let d = c[0] - c[1];
    assert!(
        d.x.abs() > 0.29 || d.y.abs() > 0.29 || d.z.abs() > 0.29,
        "{d}"
    );
    // the wall stands: settles < 2 cm, positive equilibrium margin
    let st = settle_wall(&ab, &cfg, 1.0).unwrap();
    assert!(st.max_displacement < 0.02, "{}", st.max_displacement);
    let eq = wall_equilibrium(&ab, &cfg).unwrap();
    assert!(eq.margin > 0.0, "{}", eq.margin);
    // keypoints where a stone meets the ground
    let rim = rim_path(&target, &ab, &cfg).unwrap();
    assert!(rim.iter().any(|r| r.keypoint && r.owner.is_some()));
    assert!(rim.iter().any(|r| r.owner.is_none()));
}

#[test]
fn flush_box_face_is_within_tolerance() {
    // a vertical 2 x 1 wall, 0.5 thick; one box flush with the front face y = -0.25
    let target = WallTarget::double_faced(2.0, 1.0, 0.5, 0.5, Isometry3::identity()).unwrap();
    let s = WallStone::new("b", &StoneMesh::cuboid(Vector3::new(0.6, 0.5, 0.4)), 2700.0).unwrap();
    let ab = AsBuilt {
        terrain: flat(0.0),
        placed: vec![PlacedWallStone {
            stone: s,
            t_world_stone: Isometry3::translation(0.3, 0.0, 0.2),
        }],
    };
    let d = face_deviation(&target, &ab, 0, 0.05, 0.10, &WallConfig::default()).unwrap();
    assert!(d.built_cells > 20, "{}", d.built_cells);
    assert!(d.within_fraction > 0.95, "{}", d.within_fraction);
    assert!(d.mean_abs_distance < 0.02, "{}", d.mean_abs_distance);
    // moved 0.15 m back from the face: outside the 10 cm tolerance
    let mut ab2 = ab.clone();
    ab2.placed[0].t_world_stone = Isometry3::translation(0.3, 0.15, 0.2);
    let target2 = WallTarget::double_faced(2.0, 1.0, 0.8, 0.8, Isometry3::identity()).unwrap();
    let d2 = face_deviation(&target2, &ab2, 0, 0.05, 0.10, &WallConfig::default()).unwrap();
    assert!(d2.within_fraction < 0.05, "{}", d2.within_fraction);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// The elevation map from points never leaves the range of the points' heights.
    #[test]
    fn elevation_map_stays_in_point_range(zs in proptest::collection::vec(-1.0f64..1.0, 3..30)) {
        let pts: Vec<Point3<f64>> = zs
            .iter()
            .enumerate()
            .map(|(i, &z)| Point3::new((i % 5) as f64 * 0.2, (i / 5) as f64 * 0.2, z))
            .collect();
        let m = ElevationMap::from_points(&pts, 0.0, 0.0, 1.0, 1.2, 0.1).unwrap();
        let lo = zs.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = zs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        for h in &m.heights {
            prop_assert!(*h >= lo - 1e-12 && *h <= hi + 1e-12);
        }
    }

    /// Descriptors are invariant under rigid motions of cloud and query together.
    #[test]
    fn spfh_rigid_invariance(r in -3.0f64..3.0, p in -1.5f64..1.5, y in -3.0f64..3.0,
                             tx in -2.0f64..2.0) {
        let mut pts = Vec::new();
        let mut nrm = Vec::new();
        for i in 0..40 {
            let a = i as f64 * 0.7;
            let q = Point3::new(0.05 * a.cos() * (1.0 + 0.1 * (3.0 * a).sin()), 0.05 * a.sin(), 0.01 * (i % 7) as f64);
            pts.push(q);
            nrm.push(Vector3::new(q.x, q.y, 0.3).normalize());
        }
        let at = [Point3::new(0.003, -0.002, 0.011)];
        let t = Isometry3::from_parts(Translation3::new(tx, 0.5, -1.0), UnitQuaternion::from_euler_angles(r, p, y));
        let a = spfh(&pts, &nrm, &at, 0.06);
        let pt: Vec<_> = pts.iter().map(|q| t * q).collect();
        let nt: Vec<_> = nrm.iter().map(|n| t * n).collect();
        let b = spfh(&pt, &nt, &[t * at[0]], 0.06);
        let diff: f64 = a[0].iter().zip(&b[0]).map(|(x, y)| (x - y).abs()).sum();
        // binning may flip a value sitting on a bin border: at most one neighbour moves
        prop_assert!(diff <= 2.0 / 40.0 * 3.0 + 1e-9, "{}", diff);
    }
}

#[test]
fn valley_candidates_sit_in_the_bottom_of_a_groove() {
    // terrain with a V-shaped groove across the wall at x = 0.6 (slopes of 0.25)
    let (x0, y0, cell, nx, ny) = (-1.0, -2.0, 0.05, 81, 81);
    let mut h = Vec::with_capacity(nx * ny);
    for _iy in 0..ny {
        for ix in 0..nx {
            let x = x0 + ix as f64 * cell;
            h.push(0.25 * (x - 0.6f64).abs());
        }
    }
    let terrain = ElevationMap::new(x0, y0, cell, nx, ny, h).unwrap();
    let target = WallTarget::double_faced(2.0, 1.0, 0.8, 0.6, Isometry3::identity()).unwrap();
    let ab = AsBuilt {
        terrain,
        placed: vec![],
    };
    let inv = boxes(1);
    let cfg = small_cfg();
    let p = plan_next_stone(&target, &ab, &inv, &cfg, &mut DefaultPorts).unwrap();
    let valley: Vec<_> = p
        .candidates
        .iter()
        .filter(|c| c.route == CandidateRoute::Valley)
        .collect();
    assert!(!valley.is_empty());
    // the lowest valley candidate is centred over the groove (the lowest resting CoM of
    // a flat-bottomed box in a symmetric V), within the refined slide step
    let com = |c: &&drystone_planner::wall::CandidateReport| {
        inv[c.stone].com_pose(&c.t_world_stone).translation.vector
    };
    let low = valley
        .iter()
        .min_by(|a, b| com(a).z.total_cmp(&com(b).z))
        .unwrap();
    let x = com(low).x;
    assert!((x - 0.6).abs() <= 0.03, "x = {x}");
    // ... and no candidate of the other routes in the same orientation sits lower
    let z_other = p
        .candidates
        .iter()
        .filter(|c| {
            c.route != CandidateRoute::Valley
                && c.t_world_stone
                    .rotation
                    .angle_to(&low.t_world_stone.rotation)
                    < 1e-3
        })
        .map(|c| com(&c).z)
        .fold(f64::INFINITY, f64::min);
    assert!(com(low).z <= z_other + 1e-9, "{} vs {z_other}", com(low).z);
    // without valley candidates there are none
    let off = WallConfig {
        valley_candidates: false,
        ..cfg
    };
    let p = plan_next_stone(&target, &ab, &inv, &off, &mut DefaultPorts).unwrap();
    assert!(
        p.candidates
            .iter()
            .all(|c| c.route != CandidateRoute::Valley)
    );
}

#[test]
fn physics_shape_offset_is_validated() {
    let m = StoneMesh::cuboid(Vector3::new(0.5, 0.4, 0.3));
    let dev = 25f64.to_radians();
    let e = WallStone::with_physics_shape("neg", &m, 2700.0, dev, Some(-0.001)).unwrap_err();
    assert!(e.to_string().contains("planar_offset"), "{e}");
    let e = WallStone::with_physics_shape("nan", &m, 2700.0, dev, Some(f64::NAN)).unwrap_err();
    assert!(e.to_string().contains("planar_offset"), "{e}");
    for o in [None, Some(0.0), Some(WallStone::PLANAR_OFFSET)] {
        let s = WallStone::with_physics_shape("box", &m, 2700.0, dev, o).unwrap();
        assert_eq!(s.rest_normals().len(), 6);
    }
}

#[test]
fn the_long_check_runs_on_the_chosen_candidate_and_can_reject_it() {
    let target = WallTarget::double_faced(2.0, 1.0, 0.8, 0.6, Isometry3::identity()).unwrap();
    let mut ab = AsBuilt {
        terrain: flat(0.0),
        placed: vec![],
    };
    let mut inv = boxes(2);
    let cfg = WallConfig {
        final_check_time: 2.0,
        ..small_cfg()
    };
    let p = plan_next_stone(&target, &ab, &inv, &cfg, &mut DefaultPorts).unwrap();
    // no placed stone yet: no whole-wall check
    assert_eq!(p.stats.final_checks, 0);
    let s = inv.remove(p.stone.unwrap());
    ab.placed.push(PlacedWallStone {
        stone: s,
        t_world_stone: p.t_world_stone,
    });
    let p = plan_next_stone(&target, &ab, &inv, &cfg, &mut DefaultPorts).unwrap();
    assert_eq!(p.status, WallPlanStatus::Planned, "{}", p.reason);
    assert_eq!(p.stats.final_checks, 1);
    // a tolerance no simulated body meets: every checked candidate is dropped
    let strict = WallConfig {
        max_final_move: 1e-12,
        final_check_candidates: 2,
        ..cfg
    };
    let p = plan_next_stone(&target, &ab, &inv, &strict, &mut DefaultPorts).unwrap();
    assert_eq!(p.status, WallPlanStatus::NoSolution);
    // the remaining box's furthest stage over every rim band: the whole-wall check
    assert_eq!(p.stone_stages.len(), 1);
    // (its other feasible candidates, never long-checked, stay Feasible)
    assert!(
        p.stone_stages[0].stage >= FailureStage::WallMoved,
        "{:?}",
        p.stone_stages
    );
    assert!(
        p.stone_stages[0]
            .by_stage
            .get("WallMoved")
            .is_some_and(|&n| n >= 1)
    );
}

#[path = "../examples/common/mod.rs"]
mod common;

#[test]
fn planar_physics_shape_rests_boulders_on_their_faces() {
    let dir = common::fixture_dir("boulders");
    let dev = 25f64.to_radians();
    // per shape (planar, plain hull): displacement of each boulder in 3 s on its largest
    // stable facet, released 1 mm above flat terrain
    let mut moves = [Vec::new(), Vec::new()];
    let mut margins = [Vec::new(), Vec::new()];
    for id in ["b000", "b001", "b002", "b003", "b004"] {
        let Ok(mesh) = common::read_ply(&dir.join(format!("{id}.ply"))) else {
            eprintln!("fixtures/stones/boulders absent: skipped");
            return;
        };
        for (k, o) in [Some(WallStone::PLANAR_OFFSET), None]
            .into_iter()
            .enumerate()
        {
            let s = WallStone::with_physics_shape(id, &mesh, 2700.0, dev, o).unwrap();
            let n = s.rest_normals()[0];
            let q = UnitQuaternion::rotation_between(&n, &-Vector3::z()).unwrap();
            let zmin = s
                .hull()
                .vertices
                .iter()
                .map(|v| (q * v.coords).z)
                .fold(f64::INFINITY, f64::min);
            let t_com = Isometry3::from_parts(Translation3::new(1.0, 0.0, -zmin + 0.001), q);
            let ab = AsBuilt {
                terrain: flat(0.0),
                placed: vec![PlacedWallStone {
                    t_world_stone: s.mesh_pose(&t_com),
                    stone: s,
                }],
            };
            let st = settle_wall(&ab, &WallConfig::default(), 3.0).unwrap();
            moves[k].push(st.max_displacement);
            let mut settled = ab.clone();
            settled.placed[0].t_world_stone = st.poses[0];
            // margins of the settled stone: rapier manifolds without / with face quads,
            // polygon contacts (the default)
            let manifolds = WallConfig {
                polygon_contacts: false,
                face_quads: false,
                ..WallConfig::default()
            };
            let quads = WallConfig {
                polygon_contacts: false,
                ..WallConfig::default()
            };
            let m = [manifolds, quads, WallConfig::default()]
                .map(|c| wall_equilibrium(&settled, &c).unwrap().margin);
            eprintln!(
                "{id} shape {k}: settled margin parry {:.3}, face quads {:.3}, polygons {:.3}",
                m[0], m[1], m[2]
            );
            margins[k].push(m[2]);
        }
    }
    // polygon contacts: every boulder lying still on a face has a positive margin
    // (rapier's manifolds gave −2 for 3 of 5 planar and 4 of 5 plain-hull shapes)
    assert!(
        margins.iter().flatten().all(|&m| m > 0.0),
        "polygon-contact margins {margins:?}"
    );
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (mp, mh) = (mean(&moves[0]), mean(&moves[1]));
    eprintln!(
        "settle on the largest facet (m): planar {:?}, plain hull {:?}",
        moves[0], moves[1]
    );
    // measured (debug test build): planar 3.9/3.4/1.2/2.3/14.0 mm, plain hull
    // 5.0/9.4/3.7/9.7/8.8 mm — better on average, not on every stone
    assert!(moves[0].iter().all(|&m| m < 0.03), "{moves:?}");
    assert!(mp <= mh, "planar mean {mp} > plain hull mean {mh}");
}

/// A 0.8 x 0.8 x 0.4 m base box on flat terrain and a 0.4 m cube on it shifted by `dx`
/// along the base's x axis, the whole stack turned by `yaw` about z.
fn wall_stack(dx: f64, yaw: f64) -> AsBuilt {
    let base = WallStone::new(
        "base",
        &StoneMesh::cuboid(Vector3::new(0.8, 0.8, 0.4)),
        2700.0,
    )
    .unwrap();
    let top = WallStone::new(
        "top",
        &StoneMesh::cuboid(Vector3::new(0.4, 0.4, 0.4)),
        2700.0,
    )
    .unwrap();
    let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
    let at = |s: &WallStone, x: f64, z: f64| {
        let c = q * Vector3::new(x, 0.0, z) + Vector3::new(1.0, 0.0, 0.0);
        s.mesh_pose(&Isometry3::from_parts(Translation3::from(c), q))
    };
    AsBuilt {
        terrain: flat(0.0),
        placed: vec![
            PlacedWallStone {
                t_world_stone: at(&base, 0.0, 0.2),
                stone: base,
            },
            PlacedWallStone {
                t_world_stone: at(&top, dx, 0.6),
                stone: top,
            },
        ],
    }
}

#[test]
fn wall_equilibrium_agrees_with_rapier_on_offset_stacks() {
    // the cube's CoM leaves the base at dx = 0.4
    let cfg = WallConfig::default();
    for yaw in [0.0, 0.5] {
        let mut last = f64::INFINITY;
        for dx in [0.0, 0.15, 0.3, 0.45, 0.55] {
            let ab = wall_stack(dx, yaw);
            let m = wall_equilibrium(&ab, &cfg).unwrap().margin;
            let stands = settle_wall(&ab, &cfg, 2.0).unwrap().max_displacement < 0.01;
            assert_eq!(
                m >= 0.0,
                stands,
                "yaw {yaw}, dx {dx}: margin {m}, rapier stands {stands}"
            );
            // more overhang, smaller margin
            assert!(m <= last + 1e-6, "yaw {yaw}, dx {dx}: {m} after {last}");
            last = m;
        }
    }
    // the rapier-manifold contacts (session 5) on the same stacks, for comparison only
    let manifolds = WallConfig {
        polygon_contacts: false,
        ..cfg
    };
    for dx in [0.0, 0.3] {
        let m = wall_equilibrium(&wall_stack(dx, 0.5), &manifolds)
            .unwrap()
            .margin;
        eprintln!("dx {dx}, yaw 0.5: rapier-manifold margin {m:.3}");
    }
}

#[test]
fn seat_candidates_set_a_box_flat_on_the_course_below() {
    // a 1 m wall whose first course is one 1.0 x 0.6 x 0.3 box: the next box must go on top
    let target = WallTarget::double_faced(1.0, 1.0, 0.6, 0.6, Isometry3::identity()).unwrap();
    let base = WallStone::new(
        "base",
        &StoneMesh::cuboid(Vector3::new(1.0, 0.6, 0.3)),
        2700.0,
    )
    .unwrap();
    let ab = AsBuilt {
        terrain: flat(0.0),
        placed: vec![PlacedWallStone {
            t_world_stone: base.mesh_pose(&Isometry3::translation(0.5, 0.0, 0.15)),
            stone: base,
        }],
    };
    let inv = vec![
        WallStone::new(
            "top",
            &StoneMesh::cuboid(Vector3::new(0.5, 0.4, 0.3)),
            2700.0,
        )
        .unwrap(),
    ];
    let cfg = WallConfig {
        verify_candidates: 1,
        ..small_cfg()
    };
    let p = plan_next_stone(&target, &ab, &inv, &cfg, &mut DefaultPorts).unwrap();
    assert_eq!(p.status, WallPlanStatus::Planned, "{}", p.reason);
    assert!(p.stats.seats > 0);
    let seats: Vec<_> = p
        .candidates
        .iter()
        .filter(|c| c.route == CandidateRoute::Seat)
        .collect();
    assert!(!seats.is_empty());
    // every seat candidate that passed the geometry lies flat on the base's top
    for c in seats.iter().filter(|c| {
        c.outcome == CandidateOutcome::NotSimulated
            || c.outcome == CandidateOutcome::Feasible
            || c.outcome == CandidateOutcome::Chosen
    }) {
        let z = inv[0].com_pose(&c.t_world_stone).translation.vector.z;
        // on one of its faces: CoM 0.15, 0.2 or 0.25 above the base's top z = 0.3
        assert!(
            [0.45, 0.5, 0.55].iter().any(|h| (z - h).abs() < 0.02),
            "seat z {z}"
        );
    }
    // the cheapest seat that passed the geometry stands in rapier with a positive margin
    let best = seats
        .iter()
        .filter(|c| {
            matches!(
                c.outcome,
                CandidateOutcome::NotSimulated
                    | CandidateOutcome::Feasible
                    | CandidateOutcome::Chosen
            )
        })
        .min_by(|a, b| a.terms.total.total_cmp(&b.terms.total))
        .expect("a seat passed the geometric checks");
    let mut ab2 = ab.clone();
    ab2.placed.push(PlacedWallStone {
        stone: inv[0].clone(),
        t_world_stone: best.t_world_stone,
    });
    let st = settle_wall(&ab2, &cfg, 1.5).unwrap();
    assert!(st.max_displacement < 0.01, "{}", st.max_displacement);
    let eq = wall_equilibrium(&ab2, &cfg).unwrap();
    assert!(eq.margin > 0.1, "{}", eq.margin);
}

#[test]
fn course_rule_keeps_the_next_stone_in_the_lowest_course() {
    // a 2 m wall on flat ground; one tall box (0.45 m) already stands at one end: the
    // course level is the open ground (0), so no stone may sit on top of the box
    let target = WallTarget::double_faced(2.0, 1.0, 0.8, 0.6, Isometry3::identity()).unwrap();
    let tall = WallStone::new(
        "tall",
        &StoneMesh::cuboid(Vector3::new(0.5, 0.4, 0.45)),
        2700.0,
    )
    .unwrap();
    let ab = AsBuilt {
        terrain: flat(0.0),
        placed: vec![PlacedWallStone {
            stone: tall,
            t_world_stone: Isometry3::translation(0.3, -0.15, 0.225),
        }],
    };
    let inv = boxes(2);
    // session 8's section level: the stone goes onto the ground, not onto the box
    let v3 = WallConfig {
        course_rule: true,
        ..small_cfg()
    };
    let p = plan_next_stone(&target, &ab, &inv, &v3, &mut DefaultPorts).unwrap();
    assert_eq!(p.status, WallPlanStatus::Planned, "{}", p.reason);
    assert!(p.stats.course_level_m.unwrap().abs() < 0.02);
    assert!(p.terms.course_height_m <= v3.course_band + 1e-9);
    let z = inv[p.stone.unwrap()]
        .com_pose(&p.t_world_stone)
        .translation
        .z;
    assert!(z < 0.3, "CoM {z}");
    // session 7's rim level (v1)
    let cfg = WallConfig {
        course_rule: true,
        course_section: false,
        ..small_cfg()
    };
    let p = plan_next_stone(&target, &ab, &inv, &cfg, &mut DefaultPorts).unwrap();
    assert_eq!(p.status, WallPlanStatus::Planned, "{}", p.reason);
    let level = p.stats.course_level_m.unwrap();
    assert!(level.abs() < 0.02, "course level {level}");
    // seats on the box (bottom at 0.45 m) are dropped by the rule
    assert!(p.stats.above_course > 0);
    assert!(
        p.candidates
            .iter()
            .any(|c| matches!(c.outcome, CandidateOutcome::AboveCourse(h) if h > cfg.course_band))
    );
    // every simulated candidate and the chosen one start with their lowest point in the band
    let s = &inv[p.stone.unwrap()];
    let lowest = s
        .mesh()
        .transformed(&p.t_world_stone)
        .vertices
        .iter()
        .map(|v| v.z)
        .fold(f64::INFINITY, f64::min);
    assert!(lowest < level + cfg.course_band, "lowest point {lowest}");
    assert!(p.terms.course_height_m <= cfg.course_band + 1e-9);
    // without the rule nothing is dropped for its height
    let off = WallConfig {
        course_rule: false,
        ..cfg
    };
    let q = plan_next_stone(&target, &ab, &inv, &off, &mut DefaultPorts).unwrap();
    assert_eq!(q.stats.above_course, 0);
    assert!(q.stats.course_level_m.is_none());
}

/// A 2 m wall (base 1.4 m) with a row of three 0.6 × 0.4 × 0.4 m boxes along each face
/// and the interior between them (|y| < 0.2 m) open down to the terrain.
fn faced_rows() -> (WallTarget, AsBuilt) {
    let target = WallTarget::double_faced(2.0, 1.0, 1.4, 1.0, Isometry3::identity()).unwrap();
    let mut placed = Vec::new();
    for (k, y) in [-0.4, 0.4].into_iter().enumerate() {
        for (j, x) in [0.35, 1.0, 1.65].into_iter().enumerate() {
            placed.push(PlacedWallStone {
                stone: WallStone::new(
                    format!("row{k}{j}"),
                    &StoneMesh::cuboid(Vector3::new(0.6, 0.4, 0.4)),
                    2700.0,
                )
                .unwrap(),
                t_world_stone: Isometry3::translation(x, y, 0.2),
            });
        }
    }
    (
        target,
        AsBuilt {
            terrain: flat(0.0),
            placed,
        },
    )
}

#[test]
fn hearting_candidates_fill_the_interior_between_two_face_rows() {
    let (target, ab) = faced_rows();
    let inv = vec![
        WallStone::new(
            "heart",
            &StoneMesh::cuboid(Vector3::new(0.5, 0.3, 0.3)),
            2700.0,
        )
        .unwrap(),
    ];
    let cfg = WallConfig {
        hearting_candidates: true,
        band_widenings: 0,
        ..small_cfg()
    };
    let p = plan_next_stone(&target, &ab, &inv, &cfg, &mut DefaultPorts).unwrap();
    assert!(p.stats.hearting_points > 0, "{:?}", p.stats);
    assert!(p.stats.hearting > 0, "{:?}", p.stats);
    // some hearting candidates that pass the geometric checks sit down in the gap; all pay
    // the hearting cost instead of the face terms
    let in_gap: Vec<_> = p
        .candidates
        .iter()
        .filter(|c| c.route == CandidateRoute::Hearting)
        .filter(|c| {
            !matches!(
                c.outcome,
                CandidateOutcome::OutsideTarget(_)
                    | CandidateOutcome::BeyondEnds
                    | CandidateOutcome::NoSupport(_)
                    | CandidateOutcome::TopNormal(..)
            )
        })
        .collect();
    assert!(
        !in_gap.is_empty(),
        "no hearting candidate passed the geometry"
    );
    let low = in_gap
        .iter()
        .filter(|c| {
            let t = inv[c.stone].com_pose(&c.t_world_stone).translation.vector;
            t.y.abs() < 0.1 && t.z < 0.3
        })
        .count();
    assert!(low > 0, "no hearting candidate down in the gap");
    for c in &in_gap {
        assert_eq!(c.terms.hearting, cfg.hearting_cost);
        assert_eq!(c.terms.gap_face_m3, 0.0);
        assert_eq!(c.terms.face_miss_fraction, 0.0);
    }
    // off: no hearting candidate
    let off = WallConfig {
        hearting_candidates: false,
        ..cfg
    };
    let q = plan_next_stone(&target, &ab, &inv, &off, &mut DefaultPorts).unwrap();
    assert!(
        q.candidates
            .iter()
            .all(|c| c.route != CandidateRoute::Hearting)
    );
    assert_eq!(q.stats.hearting, 0);
}

#[test]
fn section_course_level_sees_the_open_interior_that_the_rim_misses() {
    // both face rows stand, set 0.1 m back from the face foot: the rim (read 5 cm inside
    // the face) meets the bare terrain in front of them, but the section's median over
    // the width reads the rows' top where they cover more than half of it (0.8 of 1.4 m),
    // so the course level is 0.4 m
    let (target, ab) = faced_rows();
    let inv = boxes(1);
    let cfg = WallConfig {
        course_rule: true,
        w_course_size: 0.0,
        band_widenings: 0,
        ..small_cfg()
    };
    let p = plan_next_stone(&target, &ab, &inv, &cfg, &mut DefaultPorts).unwrap();
    let level = p.stats.course_level_m.unwrap();
    assert!((level - 0.4).abs() < 0.02, "section course level {level}");
    // on bare ground the level is the terrain
    let bare = AsBuilt {
        terrain: flat(0.0),
        placed: Vec::new(),
    };
    let p = plan_next_stone(&target, &bare, &inv, &cfg, &mut DefaultPorts).unwrap();
    assert!(p.stats.course_level_m.unwrap().abs() < 1e-9);
}

fn cuboids(sizes: &[[f64; 3]]) -> Vec<WallStone> {
    sizes
        .iter()
        .enumerate()
        .map(|(i, s)| {
            WallStone::new(
                format!("c{i}"),
                &StoneMesh::cuboid(Vector3::new(s[0], s[1], s[2])),
                2700.0,
            )
            .unwrap()
        })
        .collect()
}

#[test]
fn big_first_places_a_stone_of_the_larger_half_low_and_falls_back_when_none_fits() {
    let target = WallTarget::double_faced(2.0, 1.0, 0.8, 0.6, Isometry3::identity()).unwrap();
    let ab = AsBuilt {
        terrain: flat(0.0),
        placed: vec![],
    };
    let cfg = WallConfig {
        big_first_quantile: 0.5,
        ..small_cfg()
    };
    // two small and two larger boxes: only the larger half is eligible in the first pass
    let inv = cuboids(&[
        [0.3, 0.25, 0.2],
        [0.5, 0.4, 0.3],
        [0.3, 0.25, 0.2],
        [0.5, 0.4, 0.3],
    ]);
    let p = plan_next_stone(&target, &ab, &inv, &cfg, &mut DefaultPorts).unwrap();
    assert_eq!(p.status, WallPlanStatus::Planned, "{}", p.reason);
    let s = p.stone.unwrap();
    assert!(s == 1 || s == 3, "stone {s}: {}", p.reason);
    assert!(p.reason.contains("big stones first"), "{}", p.reason);
    assert!(p.candidates.iter().all(|c| c.stone == 1 || c.stone == 3));
    // the large stones cannot fit the 0.8 m base in any orientation: the call falls back
    // to every stone
    let inv = cuboids(&[
        [0.5, 0.4, 0.3],
        [1.0, 0.95, 0.95],
        [1.0, 0.95, 0.95],
        [0.5, 0.4, 0.3],
    ]);
    let p = plan_next_stone(&target, &ab, &inv, &cfg, &mut DefaultPorts).unwrap();
    assert_eq!(p.status, WallPlanStatus::Planned, "{}", p.reason);
    let s = p.stone.unwrap();
    assert!(s == 0 || s == 3, "stone {s}: {}", p.reason);
    assert!(p.reason.contains("found nothing"), "{}", p.reason);
    // a bad quantile is a named config error
    let e = WallConfig {
        big_first_quantile: 1.0,
        ..WallConfig::default()
    }
    .validate()
    .unwrap_err();
    assert!(e.to_string().contains("big_first_quantile"), "{e}");
}

#[test]
fn gap_bedding_proposes_seats_over_the_gap_between_two_stones_only_when_on() {
    let target = WallTarget::double_faced(2.0, 1.0, 0.8, 0.6, Isometry3::identity()).unwrap();
    // two blocks across the wall with 0.2 m of bare terrain between them along it
    let block = |x: f64| PlacedWallStone {
        stone: WallStone::new(
            format!("b{x}"),
            &StoneMesh::cuboid(Vector3::new(0.7, 0.72, 0.3)),
            2700.0,
        )
        .unwrap(),
        t_world_stone: Isometry3::translation(x, 0.0, 0.15),
    };
    let ab = AsBuilt {
        terrain: flat(0.0),
        placed: vec![block(0.5), block(1.4)],
    };
    let inv = cuboids(&[[0.8, 0.5, 0.2]]);
    // one pass: its stats and candidates are the plan's
    let off = WallConfig {
        band_widenings: 0,
        ..small_cfg()
    };
    let on = WallConfig {
        gap_candidates: true,
        ..off
    };
    let p = plan_next_stone(&target, &ab, &inv, &on, &mut DefaultPorts).unwrap();
    assert!(p.stats.gaps >= 1, "{:?}", p.stats);
    assert!(p.stats.gap >= 1, "{:?}", p.stats);
    let over_gap: Vec<_> = p
        .candidates
        .iter()
        .filter(|c| c.route == CandidateRoute::Gap)
        .collect();
    assert!(!over_gap.is_empty());
    // a gap seat that passed geometry sits with its centre over the gap, on top of the
    // blocks (x 0.85 .. 1.05 is bare; the stone is longer than the gap)
    let geometric = |o: &CandidateOutcome| {
        !matches!(
            o,
            CandidateOutcome::OutsideTarget(_)
                | CandidateOutcome::BeyondEnds
                | CandidateOutcome::NoSupport(_)
                | CandidateOutcome::DepthRatio(_)
                | CandidateOutcome::TopNormal(..)
        )
    };
    let seated: Vec<_> = over_gap.iter().filter(|c| geometric(&c.outcome)).collect();
    assert!(
        !seated.is_empty(),
        "{:?}",
        over_gap.iter().map(|c| c.outcome).collect::<Vec<_>>()
    );
    for c in &seated {
        let t = c.t_world_stone.translation.vector;
        assert!((t.x - 0.95).abs() < 0.2 && t.z > 0.3, "{t:?}");
    }
    // off (the default): no gap route at all
    let p = plan_next_stone(&target, &ab, &inv, &off, &mut DefaultPorts).unwrap();
    assert_eq!(p.stats.gaps, 0);
    assert!(p.candidates.iter().all(|c| c.route != CandidateRoute::Gap));
    let e = WallConfig {
        gap_bearing: -0.1,
        ..WallConfig::default()
    }
    .validate()
    .unwrap_err();
    assert!(e.to_string().contains("gap_bearing"), "{e}");
}

#[test]
fn on_edge_orientations_stand_a_stone_too_wide_for_the_top_on_its_side() {
    // 0.8 m base, 0.6 m top: a 0.7 m wide slab is too wide for the top lying flat
    let target = WallTarget::double_faced(2.0, 1.0, 0.8, 0.6, Isometry3::identity()).unwrap();
    let ab = AsBuilt {
        terrain: flat(0.0),
        placed: vec![],
    };
    let inv = cuboids(&[[0.9, 0.7, 0.3]]);
    let off = WallConfig {
        band_widenings: 0,
        ..small_cfg()
    };
    let on = WallConfig {
        edge_candidates: true,
        ..off
    };
    let p = plan_next_stone(&target, &ab, &inv, &on, &mut DefaultPorts).unwrap();
    assert!(p.stats.edge_jobs >= 1, "{:?}", p.stats);
    assert!(p.stats.edge >= 1, "{:?}", p.stats);
    // some candidate stands on edge: the 0.3 m axis across the wall, the 0.9 m along it
    let on_edge = p.candidates.iter().any(|c| {
        let r = c.t_world_stone.rotation;
        (r * Vector3::z()).y.abs() > 0.95 && (r * Vector3::x()).x.abs() > 0.95
    });
    assert!(on_edge);
    // a stone narrow enough to lie flat at the top gets none
    let narrow = cuboids(&[[0.9, 0.4, 0.3]]);
    let p = plan_next_stone(&target, &ab, &narrow, &on, &mut DefaultPorts).unwrap();
    assert_eq!(p.stats.edge_jobs, 0, "{:?}", p.stats);
    // off (the default): none
    let p = plan_next_stone(&target, &ab, &inv, &off, &mut DefaultPorts).unwrap();
    assert_eq!((p.stats.edge_jobs, p.stats.edge), (0, 0));
}

/// A 2 m × 1 m target on flat ground, `n` boxes and the small config with a final check
/// of `final_check_time` s; the first planned box is placed, reported `lift` m above its
/// planned pose. Returns the target, the as-built wall, the boxes left and the config.
fn one_box_placed(
    n: usize,
    final_check_time: f64,
    lift: f64,
) -> (WallTarget, AsBuilt, Vec<WallStone>, WallConfig) {
    let target = WallTarget::double_faced(2.0, 1.0, 0.8, 0.6, Isometry3::identity()).unwrap();
    let mut ab = AsBuilt {
        terrain: flat(0.0),
        placed: vec![],
    };
    let mut inv = boxes(n);
    let cfg = WallConfig {
        final_check_time,
        ..small_cfg()
    };
    let p = plan_next_stone(&target, &ab, &inv, &cfg, &mut DefaultPorts).unwrap();
    let s = inv.remove(p.stone.unwrap());
    ab.placed.push(PlacedWallStone {
        stone: s,
        t_world_stone: Isometry3::translation(0.0, 0.0, lift) * p.t_world_stone,
    });
    (target, ab, inv, cfg)
}

#[test]
fn settling_the_as_built_wall_first_forgives_a_stone_given_above_its_support() {
    // the first box as "measured": 2 cm above where it rests (the long check allows 1 cm)
    let (target, ab, inv, cfg) = one_box_placed(2, 2.0, 0.02);
    // session 13's default, whole-wall checks from the candidate's settled state: the
    // given stone has dropped onto its support in the candidate's settle, and the
    // checks start it there
    assert!(cfg.wall_check_from_settled);
    let from = plan_next_stone(&target, &ab, &inv, &cfg, &mut DefaultPorts).unwrap();
    assert_eq!(from.status, WallPlanStatus::Planned, "{}", from.reason);
    let cfg = WallConfig {
        wall_check_from_settled: false,
        ..cfg
    };
    // off (the default) and checks from the as-built poses: the long check sees the
    // given stone drop, every candidate fails
    assert!(!cfg.settle_as_built);
    let off = plan_next_stone(&target, &ab, &inv, &cfg, &mut DefaultPorts).unwrap();
    assert_eq!(off.status, WallPlanStatus::NoSolution, "{}", off.reason);
    assert!(off.stats.as_built_settle.is_none());
    let worst = off
        .stats
        .wall_moved_worst
        .expect("a whole-wall check failed");
    assert_eq!(worst.moved_stone, Some(0), "{worst:?}");
    assert!(worst.moved_m > 0.015, "{worst:?}");
    assert!(off.reason.contains("placed #0 (box"), "{}", off.reason);
    // on: the wall is settled first and the next box is planned on it
    let on = WallConfig {
        settle_as_built: true,
        ..cfg
    };
    let p = plan_next_stone(&target, &ab, &inv, &on, &mut DefaultPorts).unwrap();
    assert_eq!(p.status, WallPlanStatus::Planned, "{}", p.reason);
    let m = p.stats.as_built_settle.expect("settled");
    assert_eq!(m.moved_stone, Some(0));
    assert!(m.moved_m > 0.015 && m.moved_m < 0.03, "{m:?}");
    assert!(p.stats.final_check_worst.is_some_and(|w| w.0 <= 0.01));
}

/// `cfg` with a long-check tolerance nothing meets, one candidate per round and no band
/// widening: a call ends without a solution unless a later pass finds one.
fn long_check_fails(cfg: &WallConfig) -> WallConfig {
    WallConfig {
        max_final_move: 1e-12,
        verify_candidates: 1,
        final_check_candidates: 1,
        band_widenings: 0,
        ..*cfg
    }
}

#[test]
fn wall_check_rounds_go_on_down_the_feasible_list_when_the_cheapest_fail() {
    let (target, ab, inv, cfg) = one_box_placed(3, 1.0, 0.0);
    let strict = long_check_fails(&cfg);
    let one = plan_next_stone(&target, &ab, &inv, &strict, &mut DefaultPorts).unwrap();
    assert_eq!(one.status, WallPlanStatus::NoSolution);
    assert!(one.stats.feasible >= 2, "{:?}", one.stats);
    assert_eq!((one.stats.wall_checks, one.stats.final_checks), (1, 1));
    let rounds = WallConfig {
        wall_check_rounds: 4,
        ..strict
    };
    let four = plan_next_stone(&target, &ab, &inv, &rounds, &mut DefaultPorts).unwrap();
    assert_eq!(four.status, WallPlanStatus::NoSolution);
    let n = four.stats.feasible.min(4);
    assert_eq!((four.stats.wall_checks, four.stats.final_checks), (n, n));
    // with the default tolerance the first round already finds one
    let ok = WallConfig {
        wall_check_rounds: 4,
        band_widenings: 0,
        ..cfg
    };
    let p = plan_next_stone(&target, &ab, &inv, &ok, &mut DefaultPorts).unwrap();
    assert_eq!(p.status, WallPlanStatus::Planned, "{}", p.reason);
}

#[test]
fn the_wall_check_budget_goes_on_past_a_cheapest_candidate_that_passes_short_and_fails_long() {
    // session 26: with the default round (`verify_candidates` 3) the cheapest feasible
    // candidate passes the short check, fails the long one, and the pass ends there; a
    // budget of K checks the next ones in cost order until K went through the checks
    let (target, ab, inv, cfg) = one_box_placed(3, 1.0, 0.0);
    let strict = WallConfig {
        max_final_move: 1e-12,
        band_widenings: 0,
        wall_check_budget: 0,
        ..cfg
    };
    let one = plan_next_stone(&target, &ab, &inv, &strict, &mut DefaultPorts).unwrap();
    assert_eq!(one.status, WallPlanStatus::NoSolution);
    assert!(one.stats.feasible >= 2, "{:?}", one.stats);
    assert_eq!((one.stats.wall_checks, one.stats.final_checks), (1, 1));
    for k in [2, 4] {
        let budget = WallConfig {
            wall_check_budget: k,
            ..strict
        };
        let p = plan_next_stone(&target, &ab, &inv, &budget, &mut DefaultPorts).unwrap();
        assert_eq!(p.status, WallPlanStatus::NoSolution);
        // the same feasible list, checked further down
        assert_eq!(p.stats.feasible, one.stats.feasible, "{:?}", p.stats);
        let n = p.stats.feasible.min(k);
        assert_eq!((p.stats.wall_checks, p.stats.final_checks), (n, n), "k {k}");
    }
    // with the default tolerance the budget changes nothing: the cheapest passes
    let ok = WallConfig {
        band_widenings: 0,
        ..cfg
    };
    let p0 = plan_next_stone(
        &target,
        &ab,
        &inv,
        &WallConfig {
            wall_check_budget: 0,
            ..ok
        },
        &mut DefaultPorts,
    )
    .unwrap();
    let p4 = plan_next_stone(
        &target,
        &ab,
        &inv,
        &WallConfig {
            wall_check_budget: 4,
            ..ok
        },
        &mut DefaultPorts,
    )
    .unwrap();
    assert_eq!(p0.status, WallPlanStatus::Planned, "{}", p0.reason);
    assert_eq!((p4.stone, p4.t_world_stone), (p0.stone, p0.t_world_stone));
}

#[test]
fn a_box_stands_under_a_lateral_load_below_friction_and_slides_above_it() {
    let b = boxes(1).remove(0);
    let t = Isometry3::translation(1.0, 0.0, 0.15);
    let ab = AsBuilt {
        terrain: flat(0.0),
        placed: vec![PlacedWallStone {
            t_world_stone: b.mesh_pose(&t),
            stone: b,
        }],
    };
    let cfg = WallConfig::default();
    // friction 0.6; the 0.5 x 0.4 x 0.3 box tips only beyond a load of 0.4 / 0.3 = 1.33
    let low = settle_wall_tilted(&ab, &cfg, 1.0, &Vector3::new(0.3, 0.0, 0.0)).unwrap();
    assert!(low.max_displacement < 0.005, "{low:?}");
    let high = settle_wall_tilted(&ab, &cfg, 1.0, &Vector3::new(0.9, 0.0, 0.0)).unwrap();
    assert!(high.max_displacement > 0.2, "{high:?}");
    // and the whole-wall margin of a box on the ground is about the friction
    let e = wall_equilibrium(&ab, &cfg).unwrap();
    assert!((e.margin - 0.6).abs() < 0.05, "{}", e.margin);
}

#[test]
fn the_rescue_pass_runs_only_after_every_pass_failed_and_checks_deeper() {
    let (target, ab, inv, cfg) = one_box_placed(3, 1.0, 0.0);
    let strict = long_check_fails(&cfg);
    let off = plan_next_stone(&target, &ab, &inv, &strict, &mut DefaultPorts).unwrap();
    assert_eq!(off.status, WallPlanStatus::NoSolution);
    assert!(!off.reason.contains("rescue"), "{}", off.reason);
    assert_eq!(off.stats.wall_checks, 1);
    let rescue = WallConfig {
        rescue_budget: 2,
        ..strict
    };
    let r = plan_next_stone(&target, &ab, &inv, &rescue, &mut DefaultPorts).unwrap();
    assert_eq!(r.status, WallPlanStatus::NoSolution);
    assert!(r.reason.contains("rescue pass (budget x2)"), "{}", r.reason);
    // the rescue pass: 3 rounds of whole-wall checks, physics until 3 feasible
    assert!(
        r.stats.feasible >= off.stats.feasible.min(3),
        "{:?}",
        r.stats
    );
    assert_eq!(
        r.stats.wall_checks,
        r.stats.feasible.min(3),
        "{:?}",
        r.stats
    );
    assert!(r.stats.wall_checks > off.stats.wall_checks, "{:?}", r.stats);
    // a call that finds a stone never runs it
    let ok = WallConfig {
        rescue_budget: 2,
        band_widenings: 0,
        ..cfg
    };
    let p = plan_next_stone(&target, &ab, &inv, &ok, &mut DefaultPorts).unwrap();
    assert_eq!(p.status, WallPlanStatus::Planned, "{}", p.reason);
    assert!(!p.reason.contains("rescue"), "{}", p.reason);
}

#[test]
fn the_drop_fallback_runs_only_when_every_pass_failed_with_drop_candidates_only() {
    let (target, ab, inv, cfg) = one_box_placed(3, 1.0, 0.0);
    assert_eq!(WallConfig::default().drop_fallback, 12);
    let strict = long_check_fails(&cfg);
    let off = plan_next_stone(&target, &ab, &inv, &strict, &mut DefaultPorts).unwrap();
    assert_eq!(off.status, WallPlanStatus::NoSolution);
    assert!(!off.reason.contains("drop fallback"), "{}", off.reason);
    let on = WallConfig {
        drop_fallback: 6,
        drop_checks: 3,
        ..strict
    };
    let d = plan_next_stone(&target, &ab, &inv, &on, &mut DefaultPorts).unwrap();
    assert_eq!(d.status, WallPlanStatus::NoSolution);
    assert!(
        d.reason
            .contains("drop fallback over the 6 lowest ground nodes"),
        "{}",
        d.reason
    );
    // the last pass is the drop pass: no descriptor matches fitted, every fit a hearting
    // drop over one of at most 6 drop points, nothing above the wall's lowest ground
    assert!(
        d.stats.hearting_points >= 1 && d.stats.hearting_points <= 6,
        "{:?}",
        d.stats
    );
    assert_eq!(d.stats.fitted, d.stats.hearting, "{:?}", d.stats);
    assert!(d.stats.hearting > 0, "{:?}", d.stats);
    // session 26: the drop pass computes no descriptor matches (the normal passes do)
    assert!(off.stats.matches > 0, "{:?}", off.stats);
    assert_eq!(d.stats.matches, 0, "{:?}", d.stats);
    for c in &d.candidates {
        assert!(
            matches!(c.route, CandidateRoute::Hearting | CandidateRoute::Rolled),
            "{:?}",
            c.route
        );
    }
    // its whole-wall checks go on to `drop_checks` (each feasible one fails the strict
    // long check)
    assert!(d.stats.feasible >= 1, "{:?}", d.stats);
    assert_eq!(
        d.stats.wall_checks,
        d.stats.feasible.min(3),
        "{:?}",
        d.stats
    );
    // a call that finds a stone never runs it: the same plan as without it
    let ok = WallConfig {
        drop_fallback: 6,
        band_widenings: 0,
        ..cfg
    };
    let p = plan_next_stone(&target, &ab, &inv, &ok, &mut DefaultPorts).unwrap();
    assert_eq!(p.status, WallPlanStatus::Planned, "{}", p.reason);
    assert!(!p.reason.contains("drop fallback"), "{}", p.reason);
    let p0 = plan_next_stone(
        &target,
        &ab,
        &inv,
        &WallConfig {
            drop_fallback: 0,
            ..ok
        },
        &mut DefaultPorts,
    )
    .unwrap();
    assert_eq!(p.t_world_stone, p0.t_world_stone);
    assert_eq!(p.stone, p0.stone);
}

/// Session 14: a box dropped on a rough 0.2 m terrain map (a triangle mesh: bumps of
/// ±1 cm on a 1 % slope) comes to rest in 3 s and then stays put in two more runs,
/// each from the last one's end pose (as a planned stone is settled in one call and
/// checked in the next). With rapier's contact clustering it keeps creeping.
fn box_on_bumps_creep(cfg: &WallConfig) -> (f64, f64) {
    let (nx, ny) = (30, 20);
    let heights: Vec<f64> = (0..nx * ny)
        .map(|k| {
            let (i, j) = ((k % nx) as f64, (k / nx) as f64);
            0.01 * (1.7 * i + 0.3 * j).sin() * (0.9 * j - 0.4 * i).cos() + 0.002 * i
        })
        .collect();
    let terrain = ElevationMap::new(-3.0, -2.0, 0.2, nx, ny, heights).unwrap();
    let cube = StoneMesh::cuboid(Vector3::new(0.4, 0.3, 0.2));
    let stone = WallStone::new("box", &cube, 2700.0).unwrap();
    let z = terrain.height_at(-0.3, 0.1) + 0.1 + 0.03;
    let mut ab = AsBuilt {
        terrain,
        placed: vec![PlacedWallStone {
            t_world_stone: stone.mesh_pose(&Isometry3::translation(-0.3, 0.1, z)),
            stone,
        }],
    };
    let mut runs = Vec::new();
    for seconds in [3.0, 2.0, 2.0] {
        let st = settle_wall(&ab, cfg, seconds).unwrap();
        ab.placed[0].t_world_stone = st.poses[0];
        runs.push(st.max_displacement);
    }
    (runs[1], runs[2])
}

#[test]
fn a_box_at_rest_on_a_rough_terrain_stays_put_across_restarts() {
    let cfg = WallConfig::default();
    assert!(!cfg.terrain_contact_clustering);
    let (a, b) = box_on_bumps_creep(&cfg);
    assert!(a < 2e-4 && b < 2e-4, "moves {a} m, then {b} m");
    let clustered = WallConfig {
        terrain_contact_clustering: true,
        ..WallConfig::default()
    };
    let (ca, cb) = box_on_bumps_creep(&clustered);
    // the reason for the default (rapier 0.36): clustered, the same box creeps
    assert!(
        ca.max(cb) > 3e-4,
        "clustering off: {a} / {b} m; on: {ca} / {cb} m"
    );
}

/// Session 15: on a flat map (a slab) every contact pair of the wall's worlds is one
/// convex shape against another and has a single manifold, and rapier (0.36) clusters
/// only pairs with more than one (composite shapes such as the rough map's triangle
/// mesh), so `terrain_contact_clustering` changes nothing there, stone on stone
/// included: the same two-box stack settles to bit-identical poses with it on and off.
#[test]
fn contact_clustering_leaves_stones_on_a_flat_map_unchanged() {
    let lower = WallStone::new(
        "lower",
        &StoneMesh::cuboid(Vector3::new(0.6, 0.4, 0.3)),
        2700.0,
    )
    .unwrap();
    let upper = WallStone::new(
        "upper",
        &StoneMesh::cuboid(Vector3::new(0.5, 0.3, 0.2)),
        2700.0,
    )
    .unwrap();
    let turn = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.35);
    let ab = AsBuilt {
        terrain: flat(0.0),
        placed: vec![
            PlacedWallStone {
                t_world_stone: lower.mesh_pose(&Isometry3::translation(0.3, 0.1, 0.16)),
                stone: lower,
            },
            PlacedWallStone {
                t_world_stone: upper.mesh_pose(&Isometry3::from_parts(
                    Translation3::new(0.42, 0.05, 0.45),
                    turn,
                )),
                stone: upper,
            },
        ],
    };
    let off = settle_wall(&ab, &WallConfig::default(), 1.5).unwrap();
    let on = settle_wall(
        &ab,
        &WallConfig {
            terrain_contact_clustering: true,
            ..WallConfig::default()
        },
        1.5,
    )
    .unwrap();
    // the stones did fall and touch (so the contacts were solved)
    assert!(off.max_displacement > 0.01, "{}", off.max_displacement);
    assert_eq!(off.poses, on.poses);
    assert_eq!(off.max_displacement, on.max_displacement);
}

#[test]
fn fit_support_reports_a_box_on_flat_ground_as_seen_by_the_support_test() {
    let target = WallTarget::double_faced(2.0, 1.0, 0.8, 0.6, Isometry3::identity()).unwrap();
    let ab = AsBuilt {
        terrain: flat(0.0),
        placed: vec![],
    };
    let inv = boxes(1);
    let cfg = small_cfg();
    let p = plan_next_stone(&target, &ab, &inv, &cfg, &mut DefaultPorts).unwrap();
    assert_eq!(p.status, WallPlanStatus::Planned, "{}", p.reason);
    let simulated = |o: &CandidateOutcome| {
        matches!(
            o,
            CandidateOutcome::Chosen
                | CandidateOutcome::Feasible
                | CandidateOutcome::Unsettled(..)
                | CandidateOutcome::NeighbourMoved(..)
                | CandidateOutcome::Unstable(..)
                | CandidateOutcome::WallMoved(..)
        )
    };
    let mut n = 0;
    for c in &p.candidates {
        if !simulated(&c.outcome) {
            assert!(c.fit_support.is_none(), "{:?}", c.outcome);
            continue;
        }
        let fs = c
            .fit_support
            .expect("a simulated candidate has its fit support");
        n += 1;
        if c.outcome == CandidateOutcome::Chosen {
            // a 0.5 x 0.4 x 0.3 box on a face: four bottom corners on the terrain, the
            // CoM half the shorter bottom side inside (0.15 or 0.2 m), no slope
            assert!(fs.touching >= 4, "{fs:?}");
            let d = fs.com_inside_m.expect("a polygon");
            assert!((d - 0.15).abs() < 0.01 || (d - 0.2).abs() < 0.01, "{fs:?}");
            assert!(fs.max_slope_deg < 1.0, "{fs:?}");
            assert_eq!(fs.steep_fraction, 0.0);
            assert_eq!(fs.supporters, 1, "the terrain only");
        }
    }
    assert!(n >= 1, "no simulated candidate");
}
