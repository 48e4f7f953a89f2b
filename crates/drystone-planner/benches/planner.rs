#[path = "../examples/common/mod.rs"]
mod common;

use criterion::{Criterion, criterion_group, criterion_main};
use drystone_planner::faces::{FaceConfig, partition_faces};
use drystone_planner::mesh::StoneMesh;
use drystone_planner::wall::{
    AsBuilt, DefaultPorts, ElevationMap, PlacedWallStone, WallConfig, WallStone, WallTarget,
    plan_next_stone, wall_equilibrium,
};
use nalgebra::{Isometry3, Vector3};

fn bench(c: &mut Criterion) {
    let m = StoneMesh::cuboid(Vector3::new(0.3, 0.2, 0.1));
    c.bench_function("mass_properties_box", |b| {
        b.iter(|| m.mass_properties(2700.0).unwrap())
    });
    // the VSA face partition of a fixture boulder (a stone's set-up; session 33)
    if let Ok(boulder) = common::read_ply(&common::fixture_dir("boulders").join("b000.ply")) {
        let boulder = boulder.cleaned(1e-9).unwrap();
        c.bench_function("partition_faces_boulder_b000", |b| {
            b.iter(|| partition_faces(&boulder, &FaceConfig::default()).unwrap())
        });
    }
    // first stone of a 2 m x 1 m wall from 4 boxes (geometry + physics + equilibrium)
    let target = WallTarget::double_faced(2.0, 1.0, 0.8, 0.6, Isometry3::identity()).unwrap();
    let as_built = AsBuilt {
        terrain: ElevationMap::flat(-1.0, -2.0, 3.0, 2.0, 0.1, 0.0).unwrap(),
        placed: vec![],
    };
    let stones: Vec<WallStone> = (0..4)
        .map(|i| {
            let e = Vector3::new(0.5 + 0.05 * i as f64, 0.4, 0.3);
            WallStone::new(format!("b{i}"), &StoneMesh::cuboid(e), 2700.0).unwrap()
        })
        .collect();
    let cfg = WallConfig::default();
    c.bench_function("wall_plan_first_stone_4_boxes", |b| {
        b.iter(|| plan_next_stone(&target, &as_built, &stones, &cfg, &mut DefaultPorts).unwrap())
    });
    // whole-wall equilibrium of a 3-box stack: polygon contacts (default) vs rapier's
    // manifolds (session 6)
    let mut stack = as_built.clone();
    for (k, s) in stones.iter().take(3).enumerate() {
        let t = Isometry3::translation(1.0 + 0.1 * k as f64, 0.0, 0.15 + 0.3 * k as f64);
        stack.placed.push(PlacedWallStone {
            t_world_stone: s.mesh_pose(&t),
            stone: s.clone(),
        });
    }
    c.bench_function("wall_equilibrium_3_boxes_polygon_contacts", |b| {
        b.iter(|| wall_equilibrium(&stack, &cfg).unwrap())
    });
    let manifolds = WallConfig {
        polygon_contacts: false,
        ..cfg
    };
    c.bench_function("wall_equilibrium_3_boxes_rapier_manifolds", |b| {
        b.iter(|| wall_equilibrium(&stack, &manifolds).unwrap())
    });
}

/// Tower: one pose search (default config: 5 random + 3 face restarts with descent, 3
/// analytic seats, settling + 2 noise trials) for a cube on a slab.
fn bench_tower(c: &mut Criterion) {
    use drystone_planner::tower::{
        PlacedStone, TowerConfig, TowerState, TowerStone, search_tower_pose, top_support,
    };
    use nalgebra::UnitQuaternion;
    let inv = vec![
        TowerStone::new(
            "slab",
            &StoneMesh::cuboid(Vector3::new(0.2, 0.2, 0.1)),
            2700.0,
        )
        .unwrap(),
        TowerStone::new(
            "cube",
            &StoneMesh::cuboid(Vector3::new(0.1, 0.1, 0.1)),
            2700.0,
        )
        .unwrap(),
    ];
    let cfg = TowerConfig::default();
    let cur = vec![UnitQuaternion::identity(); inv.len()];
    let mut state = TowerState::new(0.0, 0.0, 0.0);
    state.placed = vec![PlacedStone {
        stone: 0,
        pose: Isometry3::translation(0.0, 0.0, 0.05),
    }];
    state.last_support = top_support(&inv, 0.0, &state.placed, &cfg);
    c.bench_function("tower_pose_search_cube_on_slab", |b| {
        b.iter(|| search_tower_pose(&inv, &[1], &cur, &state, &cfg, 5).unwrap())
    });
    let seats_only = TowerConfig {
        n_local: 0,
        n_face_seeds: 0,
        ..cfg
    };
    c.bench_function("tower_pose_search_cube_on_slab_seats_only", |b| {
        b.iter(|| search_tower_pose(&inv, &[1], &cur, &state, &seats_only, 5).unwrap())
    });
    // session 5: cost of the max-area face quads (tower::contact) in a settle of two
    // 16-gon prisms (1 s, every step builds 2 face-face manifolds)
    let prisms = vec![
        TowerStone::new("p0", &prism16(0.05, 0.03), 2600.0).unwrap(),
        TowerStone::new("p1", &prism16(0.04, 0.03), 2600.0).unwrap(),
    ];
    let placed = vec![
        PlacedStone {
            stone: 0,
            pose: Isometry3::translation(0.0, 0.0, 0.015),
        },
        PlacedStone {
            stone: 1,
            pose: Isometry3::translation(0.0, 0.0, 0.0452),
        },
    ];
    for (name, face_quads) in [
        ("tower_settle_1s_two_16gon_prisms_face_quads", true),
        ("tower_settle_1s_two_16gon_prisms_parry_faces", false),
    ] {
        let cfg = TowerConfig {
            face_quads,
            ..TowerConfig::default()
        };
        c.bench_function(name, |b| {
            b.iter(|| drystone_planner::tower::simulate_tower(&prisms, 0.0, &placed, 1.0, &cfg))
        });
    }
}

/// Prism of height `h` over a regular 16-gon of circumradius `r`, axis z, centred.
fn prism16(r: f64, h: f64) -> StoneMesh {
    let n = 16u32;
    let mut v = Vec::new();
    for z in [-h / 2.0, h / 2.0] {
        for k in 0..n {
            let a = f64::from(k) * std::f64::consts::TAU / f64::from(n);
            v.push(nalgebra::Point3::new(r * a.cos(), r * a.sin(), z));
        }
    }
    v.push(nalgebra::Point3::new(0.0, 0.0, -h / 2.0));
    v.push(nalgebra::Point3::new(0.0, 0.0, h / 2.0));
    let mut t = Vec::new();
    for k in 0..n {
        let k1 = (k + 1) % n;
        t.push([k, k1, k1 + n]);
        t.push([k, k1 + n, k + n]);
        t.push([2 * n, k1, k]);
        t.push([2 * n + 1, k + n, k1 + n]);
    }
    StoneMesh::new(v, t).unwrap()
}

criterion_group!(benches, bench, bench_tower);
criterion_main!(benches);
