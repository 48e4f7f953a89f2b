//! Site physics, raycasts and export on small scenes.

use mission_sim::mesh::Mesh;
use mission_sim::site::{Decomposition, HitTarget, SettleParams, Site, SiteParams, TerrainParams};
use mission_sim::stones::{Stone, fixtures_dir, load_set};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

fn small_site(decomposition: Decomposition) -> Site {
    Site::new(SiteParams {
        terrain: TerrainParams {
            size_x: 6.0,
            size_y: 6.0,
            seed: 7,
            ..Default::default()
        },
        decomposition,
        ..Default::default()
    })
    .unwrap()
}

fn boulder(k: usize) -> Stone {
    load_set(&fixtures_dir().join("boulders"))
        .unwrap()
        .swap_remove(k)
        .1
}

#[test]
fn downward_rays_hit_the_terrain_at_its_height() {
    let site = small_site(Decomposition::ConvexHull);
    let t = site.terrain();
    let mut spread = (f64::INFINITY, f64::NEG_INFINITY);
    for k in 0..50 {
        let x = -2.9 + 0.117 * k as f64;
        let y = 2.7 - 0.109 * k as f64;
        let h = t.height_at(x, y).unwrap();
        spread = (spread.0.min(h), spread.1.max(h));
        let hit = site
            .raycast(&Point3::new(x, y, 5.0), &Vector3::new(0.0, 0.0, -1.0), 20.0)
            .unwrap()
            .expect("ray must hit the terrain");
        assert_eq!(hit.target, HitTarget::Terrain);
        assert!(
            (hit.point.z - h).abs() < 1e-9,
            "at ({x},{y}): {} vs {h}",
            hit.point.z
        );
        assert!(hit.normal.z > 0.5);
    }
    assert!(
        spread.1 - spread.0 > 0.05,
        "terrain is not rough: {spread:?}"
    );
    assert!(
        site.raycast(
            &Point3::new(0.0, 0.0, 5.0),
            &Vector3::new(0.0, 0.0, 1.0),
            20.0
        )
        .unwrap()
        .is_none()
    );
}

#[test]
fn a_dropped_boulder_settles_on_the_terrain_and_rays_see_it() {
    let mut site = small_site(Decomposition::default());
    let stone = boulder(0);
    let h0 = site.terrain().height_at(0.0, 0.0).unwrap();
    let pose = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, h0 + stone.principal_extents.x / 2.0 + 0.2),
        UnitQuaternion::from_euler_angles(0.3, 0.2, 0.1),
    );
    let id = site.add_stone("b000", &stone, &pose).unwrap();
    assert!(
        site.stones()[0].convex_parts >= 2,
        "V-HACD made one part only"
    );
    let top = site
        .raycast(
            &Point3::new(0.0, 0.0, 10.0),
            &Vector3::new(0.0, 0.0, -1.0),
            20.0,
        )
        .unwrap()
        .unwrap();
    assert_eq!(top.target, HitTarget::Stone(id));
    let report = site.settle(&SettleParams::default());
    assert!(report.settled, "{report:?}");
    let p = site.stone_pose(id).unwrap();
    let ground = site
        .terrain()
        .height_at(p.translation.x, p.translation.y)
        .unwrap();
    // resting: CoM above the ground but not higher than the stone is long
    let dz = p.translation.z - ground;
    assert!(
        dz > 0.05 && dz < stone.principal_extents.x,
        "CoM {dz} m above ground"
    );
    // and it does not move on
    let before = p.translation.vector;
    for _ in 0..60 {
        site.step();
    }
    let after = site.stone_pose(id).unwrap().translation.vector;
    assert!(
        (after - before).norm() < 0.01,
        "drifted {} m",
        (after - before).norm()
    );
    assert!(site.kinetic_energy() < 1.0);
}

#[test]
fn as_built_export_round_trips() {
    let mut site = small_site(Decomposition::ConvexHull);
    let stone = boulder(1);
    site.add_stone("b001", &stone, &Isometry3::translation(1.0, 0.5, 1.5))
        .unwrap();
    let dir = std::env::temp_dir().join(format!("msim-export-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let ply = dir.join("scene.ply");
    site.export(&ply).unwrap();
    let back = Mesh::read_ply(&ply).unwrap();
    let parts = site.as_built().unwrap();
    let nt: usize = parts.iter().map(|p| p.1.triangles.len()).sum();
    assert_eq!(back.triangles.len(), nt);
    let obj = dir.join("scene.obj");
    site.export(&obj).unwrap();
    let text = std::fs::read_to_string(&obj).unwrap();
    assert!(text.contains("o terrain") && text.contains("o b001"));
    // the exported stone sits where the body is
    let (_, m) = &parts[1];
    let c = m.mass_properties(2700.0).unwrap().com;
    assert!((c - Point3::new(1.0, 0.5, 1.5)).norm() < 1e-6);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_input_is_an_error() {
    let mut site = small_site(Decomposition::ConvexHull);
    let stone = boulder(2);
    let mut bad = Isometry3::identity();
    bad.translation.x = f64::NAN;
    assert!(site.add_stone("x", &stone, &bad).is_err());
    assert!(
        site.raycast(&Point3::origin(), &Vector3::zeros(), 1.0)
            .is_err()
    );
    assert!(
        site.raycast(&Point3::new(f64::NAN, 0.0, 0.0), &Vector3::z(), 1.0)
            .is_err()
    );
    assert!(site.stone_pose(mission_sim::site::StoneId(5)).is_err());
    let p = SiteParams {
        dt: 0.0,
        ..Default::default()
    };
    assert!(Site::new(p).is_err());
    let p = SiteParams {
        terrain: TerrainParams {
            cell: -1.0,
            ..Default::default()
        },
        ..Default::default()
    };
    assert!(Site::new(p).is_err());
}

/// Picking up, carrying and releasing stones repeatedly (kinematic ↔ dynamic) while two
/// other stones rest against them: rapier's debug assertions (solver-graph caches) and its
/// island manager must stay consistent, the pose must survive each switch, and a carried
/// stone must follow its kinematic target and fall when released.
#[test]
fn carrying_and_releasing_stones_keeps_rapier_consistent() {
    let mut site = small_site(Decomposition::ConvexHull);
    let mut ids = Vec::new();
    for (k, x) in [(0usize, -1.0), (1, 0.2), (2, 1.4)] {
        let z = site.terrain().height_at(x, 0.0).unwrap() + 0.9;
        let t = Isometry3::translation(x, 0.0, z);
        ids.push(site.add_stone(&format!("b{k}"), &boulder(k), &t).unwrap());
    }
    site.settle(&SettleParams::default());
    for round in 0..4 {
        let id = ids[round % ids.len()];
        let before = site.stone_pose(id).unwrap();
        let old_body = site.stone_body(id).unwrap();
        site.set_stone_carried(id, true).unwrap();
        assert_ne!(
            site.stone_body(id).unwrap(),
            old_body,
            "body was not replaced"
        );
        let after = site.stone_pose(id).unwrap();
        assert!((after.translation.vector - before.translation.vector).norm() < 1e-12);
        assert!(after.rotation.angle_to(&before.rotation) < 1e-12);
        // lift 0.6 m in 30 steps, then hold for 10 steps
        for s in 1..=40 {
            let dz = 0.6 * (s.min(30) as f64) / 30.0;
            let t = Translation3::new(0.0, 0.0, dz) * before;
            site.move_carried_stone(id, &t).unwrap();
            site.step();
        }
        let lifted = site.stone_pose(id).unwrap();
        assert!(
            (lifted.translation.z - before.translation.z - 0.6).abs() < 1e-9,
            "carried stone did not follow: {} vs {}",
            lifted.translation.z,
            before.translation.z
        );
        // a second request for the same state is a no-op
        site.set_stone_carried(id, true).unwrap();
        site.set_stone_carried(id, false).unwrap();
        let rep = site.settle(&SettleParams::default());
        let dropped = site.stone_pose(id).unwrap();
        assert!(
            dropped.translation.z < lifted.translation.z - 0.3,
            "released stone did not fall: {} -> {} (round {round})",
            lifted.translation.z,
            dropped.translation.z
        );
        assert!(rep.kinetic_energy.is_finite());
    }
}

/// A stone added (and ray-queried) between steps must be simulated at the next step: it
/// falls onto the terrain instead of hanging where it was inserted.
#[test]
fn a_stone_added_between_steps_falls() {
    let mut site = small_site(Decomposition::ConvexHull);
    site.settle(&SettleParams::default());
    let z0 = site.terrain().height_at(0.0, 0.0).unwrap() + 1.5;
    let id = site
        .add_stone("b", &boulder(3), &Isometry3::translation(0.0, 0.0, z0))
        .unwrap();
    assert!(
        site.raycast(&Point3::new(0.0, 0.0, 5.0), &-Vector3::z(), 10.0)
            .unwrap()
            .is_some()
    );
    for _ in 0..20 {
        site.step();
    }
    let z = site.stone_pose(id).unwrap().translation.z;
    assert!(z < z0 - 0.1, "stone did not fall: {z0} -> {z}");
    let rep = site.settle(&SettleParams::default());
    assert!(rep.settled, "{rep:?}");
}
