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
