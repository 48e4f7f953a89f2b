//! Session 19: the support-first physics order and the rough-terrain test; session 20:
//! the inward slide of fitted poses.

use drystone_planner::mesh::StoneMesh;
use drystone_planner::wall::{
    AsBuilt, DefaultPorts, ElevationMap, WallConfig, WallPlanStatus, WallStone, WallTarget,
    plan_next_stone, terrain_roughness,
};
use nalgebra::{Isometry3, Vector3};

fn small_cfg() -> WallConfig {
    WallConfig {
        max_physics_candidates: 2,
        prescreen_candidates: 4,
        ..WallConfig::default()
    }
}

fn target() -> WallTarget {
    WallTarget::double_faced(2.0, 1.0, 0.8, 0.6, Isometry3::identity()).unwrap()
}

/// A map over the small target's footprint with heights `z(x, y)`.
fn map(z: impl Fn(f64, f64) -> f64) -> ElevationMap {
    let (x0, y0, cell, nx, ny) = (-1.0, -2.0, 0.1, 41, 41);
    let mut h = Vec::with_capacity(nx * ny);
    for iy in 0..ny {
        for ix in 0..nx {
            h.push(z(x0 + ix as f64 * cell, y0 + iy as f64 * cell));
        }
    }
    ElevationMap::new(x0, y0, cell, nx, ny, h).unwrap()
}

fn one_box() -> Vec<WallStone> {
    vec![
        WallStone::new(
            "box0",
            &StoneMesh::cuboid(Vector3::new(0.5, 0.4, 0.3)),
            2700.0,
        )
        .unwrap(),
    ]
}

#[test]
fn terrain_roughness_is_zero_on_planes_and_measures_bumps_under_the_target_only() {
    let t = target();
    let flat = terrain_roughness(&t, &map(|_, _| 0.0)).unwrap();
    assert!(flat.abs() < 1e-12, "{flat}");
    let tilted = terrain_roughness(&t, &map(|x, y| 0.05 * x - 0.02 * y + 0.3)).unwrap();
    assert!(tilted.abs() < 1e-9, "{tilted}");
    // a cosine of amplitude a along the 2 m wall, even about its middle (so the plane
    // fit takes out no slope): RMS about a / sqrt(2) over the whole period
    let a = 0.02;
    let wavy = terrain_roughness(&t, &map(|x, _| a * (std::f64::consts::PI * x).cos())).unwrap();
    assert!((wavy - a / 2f64.sqrt()).abs() < 0.004, "{wavy}");
    // bumps outside the footprint (|y| > 0.4 m) do not count
    let outside =
        terrain_roughness(&t, &map(|_, y| if y.abs() > 0.6 { 0.3 } else { 0.0 })).unwrap();
    assert!(outside.abs() < 1e-12, "{outside}");
    // a map that does not reach under the target
    let far = ElevationMap::flat(10.0, 10.0, 12.0, 12.0, 0.1, 0.0).unwrap();
    assert_eq!(terrain_roughness(&t, &far), None);
}

#[test]
fn rough_recycling_acts_on_rough_terrain_only() {
    let t = target();
    let inv = one_box();
    let cfg = small_cfg();
    let plan = |terrain: ElevationMap, cfg: &WallConfig| {
        let ab = AsBuilt {
            terrain,
            placed: vec![],
        };
        plan_next_stone(&t, &ab, &inv, cfg, &mut DefaultPorts).unwrap()
    };
    let flat = plan(map(|_, _| 0.0), &cfg);
    assert!(!flat.stats.rough_recycling);
    let bumpy = |x: f64, y: f64| 0.01 * ((7.0 * x).sin() + (5.0 * y).cos());
    assert!(terrain_roughness(&t, &map(bumpy)).unwrap() > cfg.rough_terrain_rms);
    assert!(plan(map(bumpy), &cfg).stats.rough_recycling);
    let off = WallConfig {
        rough_check_recycling: 0.0,
        ..cfg
    };
    assert!(!plan(map(bumpy), &off).stats.rough_recycling);
    let high = WallConfig {
        rough_terrain_rms: 1.0,
        ..cfg
    };
    assert!(!plan(map(bumpy), &high).stats.rough_recycling);
}

#[test]
fn support_first_defers_the_fits_whose_com_is_nearer_the_edge_than_asked() {
    let t = target();
    let inv = one_box();
    let ab = AsBuilt {
        terrain: map(|_, _| 0.0),
        placed: vec![],
    };
    let run = |x: f64| {
        let cfg = WallConfig {
            support_first_com: x,
            ..small_cfg()
        };
        plan_next_stone(&t, &ab, &inv, &cfg, &mut DefaultPorts).unwrap()
    };
    let off = run(0.0);
    assert_eq!(off.stats.support_deferred, 0);
    // a 0.5 x 0.4 x 0.3 box lying on a face has its CoM 0.15-0.25 m inside its corners:
    // 0.1 m defers none of the flat fits, 100 m defers every fit and still plans
    let low = run(0.1);
    let all = run(100.0);
    assert_eq!(low.status, WallPlanStatus::Planned, "{}", low.reason);
    assert_eq!(all.status, WallPlanStatus::Planned, "{}", all.reason);
    assert_eq!(
        all.stats.support_deferred,
        all.stats.geometric_ok + all.stats.physics_support
    );
    assert!(all.stats.support_deferred > 0);
    assert!(
        low.stats.support_deferred < all.stats.support_deferred,
        "{} vs {}",
        low.stats.support_deferred,
        all.stats.support_deferred
    );
}

/// An octagonal slab (circumradius `r`, height `h`): eight bottom corners, so on a bumpy
/// map the polygon of those touching it (and the CoM's distance inside it) varies with
/// the position, which a box's four corners do not.
fn octagon(r: f64, h: f64) -> WallStone {
    let mut v = Vec::new();
    for z in [-0.5 * h, 0.5 * h] {
        for i in 0..8 {
            let a = std::f64::consts::TAU * i as f64 / 8.0;
            v.push(nalgebra::Point3::new(r * a.cos(), r * a.sin(), z));
        }
    }
    let mut t: Vec<[u32; 3]> = Vec::new();
    for i in 1..7u32 {
        t.push([0, i + 1, i]);
        t.push([8, 8 + i, 8 + i + 1]);
    }
    for i in 0..8u32 {
        let j = (i + 1) % 8;
        t.push([i, j, 8 + j]);
        t.push([i, 8 + j, 8 + i]);
    }
    WallStone::new("oct0", &StoneMesh::new(v, t).unwrap(), 2700.0).unwrap()
}

#[test]
fn inward_slide_moves_poorly_supported_fits_only_when_asked() {
    let t = target();
    let inv = vec![octagon(0.28, 0.25)];
    // bumps of +-4 cm: only some of the slab's bottom corners lie within the 2 cm
    // support tolerance of the map, more at some places than at others
    let ab = AsBuilt {
        terrain: map(|x, y| 0.02 * ((7.0 * x).sin() + (5.0 * y).cos())),
        placed: vec![],
    };
    let run = |x: f64| {
        let cfg = WallConfig {
            slide_com: x,
            ..small_cfg()
        };
        plan_next_stone(&t, &ab, &inv, &cfg, &mut DefaultPorts).unwrap()
    };
    let off = run(0.0);
    assert_eq!(off.stats.slid, 0);
    // lying flat on all eight corners the CoM is 0.26 m inside; 0.2 m needs at least
    // six neighbouring corners on the map
    let on = run(0.2);
    assert_eq!(on.status, WallPlanStatus::Planned, "{}", on.reason);
    assert!(on.stats.slid > 0, "{:?}", on.stats);
    assert!(on.stats.slid <= on.stats.geometric_ok + on.stats.physics_support);
    // no pose of the slab has its CoM 1 m inside: nothing slides
    assert_eq!(run(1.0).stats.slid, 0);
}
