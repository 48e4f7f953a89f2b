//! (session 21) A stone that left the site — its centre of mass under the terrain surface or
//! outside the terrain grid — is classed so by `Site::stone_left`, and `Site::step` logs
//! its first leaving and its first launch (faster than `LAUNCH_SPEED`) once each.

mod support;

use mission_sim::site::{LAUNCH_SPEED, LeftSite, StoneEventKind, StoneId};
use nalgebra::{Isometry3, Translation3};

#[test]
fn a_resting_stone_is_on_the_site() {
    let (site, _stone, id, _pose) = support::settled_boulder();
    assert_eq!(site.stone_left(id).unwrap(), None);
    assert!(site.stone_events().is_empty(), "{:?}", site.stone_events());
}

#[test]
fn a_stone_under_the_terrain_is_below_it() {
    let (mut site, _stone, id, pose) = support::settled_boulder();
    let h = site.terrain().height_at(1.0, -1.0).unwrap();
    let under = Isometry3::from_parts(Translation3::new(1.0, -1.0, h - 2.0), pose.rotation);
    site.set_stone_pose(id, &under).unwrap();
    match site.stone_left(id).unwrap() {
        Some(LeftSite::BelowTerrain { depth }) => {
            assert!((depth - 2.0).abs() < 1e-9, "{depth}")
        }
        other => panic!("{other:?}"),
    }
    // nothing is logged until the site steps; then once, however long it falls
    assert!(site.stone_events().is_empty());
    for _ in 0..30 {
        site.step();
    }
    let left: Vec<_> = site
        .stone_events()
        .iter()
        .filter(|e| matches!(e.kind, StoneEventKind::Left(_)))
        .collect();
    assert_eq!(left.len(), 1, "{:?}", site.stone_events());
    assert_eq!(left[0].stone, id);
    assert!(matches!(
        left[0].kind,
        StoneEventKind::Left(LeftSite::BelowTerrain { .. })
    ));
    assert!(left[0].describe(&site).contains("below the terrain"));
}

#[test]
fn a_stone_beyond_the_edge_is_beyond_it_and_a_thrown_one_is_launched() {
    // the site is 6 m × 6 m centred on the origin: x = 4.5 is 1.5 m beyond its edge
    let (mut site, _stone, id, pose) = support::settled_boulder();
    let out = Isometry3::from_parts(Translation3::new(4.5, 0.0, 0.5), pose.rotation);
    site.set_stone_pose(id, &out).unwrap();
    match site.stone_left(id).unwrap() {
        Some(LeftSite::BeyondEdge { distance }) => {
            assert!((distance - 1.5).abs() < 1e-9, "{distance}")
        }
        other => panic!("{other:?}"),
    }
    assert!(site.stone_left(StoneId(7)).is_err());
    // thrown sideways faster than the launch speed
    let (mut site, _stone, id, _pose) = support::settled_boulder();
    let h = site.stone_body(id).unwrap();
    if let Some(b) = site.world_mut().bodies.get_mut(h) {
        b.set_linvel(
            rapier3d_f64::parry::math::Vector::new(2.0 * LAUNCH_SPEED, 0.0, 5.0),
            true,
        );
    }
    site.step();
    let first = site.stone_events().first().cloned().unwrap();
    assert_eq!(first.kind, StoneEventKind::Launched);
    assert!(first.velocity.norm() > LAUNCH_SPEED);
    assert!(first.carried.is_empty());
    for _ in 0..120 {
        site.step();
    }
    let kinds: Vec<_> = site.stone_events().iter().map(|e| e.kind).collect();
    assert_eq!(kinds.len(), 2, "{kinds:?}");
    assert!(matches!(
        kinds[1],
        StoneEventKind::Left(LeftSite::BeyondEdge { .. })
    ));
}

#[test]
fn the_speed_guard_skips_a_stone_that_left_the_site() {
    // a stone falling under the terrain is in free fall forever; the guard of later motions
    // must not fail on it (session 21: one such stone failed 15 picks of a wall run)
    let (mut site, _stone, id, pose) = support::settled_boulder();
    let h = site.terrain().height_at(1.0, -1.0).unwrap();
    // first thrown fast while still on the site: the guard names it
    let thrown = Isometry3::from_parts(Translation3::new(1.0, -1.0, h + 1.0), pose.rotation);
    site.set_stone_pose(id, &thrown).unwrap();
    let b = site.stone_body(id).unwrap();
    if let Some(body) = site.world_mut().bodies.get_mut(b) {
        body.set_linvel(
            rapier3d_f64::parry::math::Vector::new(0.0, 0.0, -2.0 * LAUNCH_SPEED),
            true,
        );
    }
    assert!(mission_sim::carry::check_speeds(&site, None, LAUNCH_SPEED).is_err());
    // the same speed under the terrain: left the site, not counted
    let under = Isometry3::from_parts(Translation3::new(1.0, -1.0, h - 2.0), pose.rotation);
    site.set_stone_pose(id, &under).unwrap();
    if let Some(body) = site.world_mut().bodies.get_mut(b) {
        body.set_linvel(
            rapier3d_f64::parry::math::Vector::new(0.0, 0.0, -2.0 * LAUNCH_SPEED),
            true,
        );
    }
    assert!(site.stone_left(id).unwrap().is_some());
    assert!(mission_sim::carry::fastest_stone(&site, None).is_none());
    assert!(mission_sim::carry::check_speeds(&site, None, LAUNCH_SPEED).is_ok());
}
