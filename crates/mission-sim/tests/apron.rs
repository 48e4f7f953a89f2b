//! The terrain's apron (session 22, `SiteParams::terrain_margin`) and the freezing of stones
//! that left the site: the grid's heights are those without the apron, the site runs exactly
//! as without it until a stone nears the grid's edge, a stone rolling over the old edge
//! stays on the site, and a stone that left is taken out of the physics.

mod support;

use mission_sim::site::{
    LeftSite, SettleParams, Site, SiteParams, StoneEventKind, StoneId, Terrain, TerrainParams,
};
use nalgebra::{Isometry3, Translation3};

fn params(margin: f64) -> SiteParams {
    SiteParams {
        terrain: TerrainParams {
            size_x: 6.0,
            size_y: 6.0,
            seed: 7,
            ..Default::default()
        },
        terrain_margin: margin,
        ..Default::default()
    }
}

fn boulder_site(margin: f64, x: f64) -> (Site, StoneId) {
    let mut site = Site::new(params(margin)).unwrap();
    let stone = support::boulders().swap_remove(3).1;
    let id = site.lay_stone("b", &stone, x, 0.0, 0.0).unwrap();
    (site, id)
}

fn set_velocity(site: &mut Site, id: StoneId, v: [f64; 3]) {
    let b = site.stone_body(id).unwrap();
    if let Some(body) = site.world_mut().bodies.get_mut(b) {
        body.set_linvel(
            rapier3d_f64::parry::math::Vector::new(v[0], v[1], v[2]),
            true,
        );
    }
}

#[test]
fn the_apron_keeps_the_grid_and_makes_the_terrain_larger() {
    let p = params(4.0);
    let grid = Terrain::generate(&p.terrain).unwrap();
    let a = grid.with_apron(&p.terrain, 16);
    assert_eq!((a.nx, a.ny), (grid.nx + 32, grid.ny + 32));
    assert!((a.origin[0] - (grid.origin[0] - 4.0)).abs() < 1e-12);
    for j in 0..grid.ny {
        for i in 0..grid.nx {
            // bit-identical, not merely close
            assert_eq!(
                a.heights[(j + 16) * a.nx + i + 16],
                grid.heights[j * grid.nx + i]
            );
        }
    }
    // the apron continues the waves: its first ring differs from the grid's edge by about
    // one cell's slope and roughness, not by a step
    for j in 0..grid.ny {
        let edge = a.heights[(j + 16) * a.nx + 16];
        let out = a.heights[(j + 16) * a.nx + 15];
        assert!((edge - out).abs() < 0.1, "row {j}: {edge} vs {out}");
    }
    // the same apron node from a larger grid has the same height (roughness keyed on the
    // node's position, not on the draw order)
    let big = TerrainParams {
        size_x: 8.0,
        size_y: 8.0,
        ..p.terrain.clone()
    };
    let b = Terrain::generate(&big).unwrap().with_apron(&big, 12);
    // world (−7, −7) is node (0, 0) of both aprons (origins −3 − 4 and −4 − 3)
    assert!((a.origin[0] - b.origin[0]).abs() < 1e-12);
    assert_eq!(a.heights[0], b.heights[0]);
    // a site with the margin has the same grid as one without
    let with = Site::new(params(4.0)).unwrap();
    let without = Site::new(params(0.0)).unwrap();
    assert_eq!(with.terrain(), without.terrain());
    assert!(!with.apron_added());
    assert_eq!(with.physics_terrain(), with.terrain());
}

#[test]
fn a_site_runs_exactly_as_without_the_apron_until_a_stone_nears_the_edge() {
    let (mut a, ia) = boulder_site(4.0, 0.0);
    let (mut b, ib) = boulder_site(0.0, 0.0);
    for _ in 0..300 {
        a.step();
        b.step();
    }
    assert!(!a.apron_added());
    let (pa, pb) = (a.stone_pose(ia).unwrap(), b.stone_pose(ib).unwrap());
    assert_eq!(pa, pb, "bit-identical poses");
}

#[test]
fn a_stone_rolling_over_the_grid_edge_stays_on_the_apron() {
    let run = |margin: f64| {
        let (mut site, id) = boulder_site(margin, 1.5);
        site.settle(&SettleParams::default());
        // sliding towards +x at 6 m/s: 1.5 m to the grid's edge
        set_velocity(&mut site, id, [6.0, 0.0, 0.0]);
        for _ in 0..600 {
            site.step();
        }
        site
    };
    let plain = run(0.0);
    let left: Vec<_> = plain
        .stone_events()
        .iter()
        .filter(|e| matches!(e.kind, StoneEventKind::Left(LeftSite::BeyondEdge { .. })))
        .collect();
    assert_eq!(
        left.len(),
        1,
        "without the apron it falls off: {:?}",
        plain.stone_events()
    );
    let site = run(4.0);
    assert!(site.apron_added());
    assert!(site.stone_events().is_empty(), "{:?}", site.stone_events());
    let c = site.stone_pose(StoneId(0)).unwrap().translation.vector;
    assert!(c.x > 3.0, "it went over the old edge: {c:?}");
    let h = site
        .physics_terrain()
        .height_at(c.x, c.y)
        .expect("over the apron");
    assert!(c.z > h && c.z < h + 1.0, "resting on it: {c:?}, ground {h}");
    assert_eq!(site.stone_left(StoneId(0)).unwrap(), None);
}

#[test]
fn a_stone_that_left_the_site_is_frozen() {
    let (mut site, id) = boulder_site(4.0, 0.0);
    site.settle(&SettleParams::default());
    let h = site.terrain().height_at(1.0, -1.0).unwrap();
    let pose = site.stone_pose(id).unwrap();
    let under = Isometry3::from_parts(Translation3::new(1.0, -1.0, h - 2.0), pose.rotation);
    site.set_stone_pose(id, &under).unwrap();
    site.step();
    assert!(matches!(
        site.stone_events().first().map(|e| e.kind),
        Some(StoneEventKind::Left(LeftSite::BelowTerrain { .. }))
    ));
    let at = site.stone_pose(id).unwrap();
    for _ in 0..60 {
        site.step();
    }
    // it no longer falls, moves or keeps the site from settling
    assert_eq!(site.stone_pose(id).unwrap(), at);
    let (v, w) = site.stone_velocity(id).unwrap();
    assert_eq!((v.norm(), w.norm()), (0.0, 0.0));
    assert!(site.settle(&SettleParams::default()).settled);
    assert!(site.stone_left(id).unwrap().is_some());
}
