//! (session 21) The final check's class for placed stones that left the site: a placed
//! stone whose centre of mass is under the terrain (or outside its grid) gets a reason that
//! says so, the report counts it, and a placed stone still on the site is left alone.

use mission_sim::report::{Report, StoneRecord};
use mission_sim::site::{Decomposition, Site, SiteParams, TerrainParams};
use mission_sim::stones::{fixtures_dir, load_set};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use wall_mission::left_site_check;

fn placed(name: &str) -> StoneRecord {
    StoneRecord {
        name: name.into(),
        status: "placed".into(),
        ..Default::default()
    }
}

#[test]
fn a_placed_stone_under_the_terrain_or_beyond_its_edge_is_its_own_class() {
    let mut site = Site::new(SiteParams {
        terrain: TerrainParams {
            size_x: 6.0,
            size_y: 6.0,
            seed: 3,
            ..Default::default()
        },
        decomposition: Decomposition::ConvexHull,
        ..Default::default()
    })
    .unwrap();
    let stones = load_set(&fixtures_dir().join("boulders")).unwrap();
    let on = site.lay_stone("on", &stones[0].1, -1.5, 0.0, 0.0).unwrap();
    let under = site
        .lay_stone("under", &stones[1].1, 1.5, 0.0, 0.0)
        .unwrap();
    let off = site.lay_stone("off", &stones[2].1, 0.0, 1.5, 0.0).unwrap();
    for _ in 0..60 {
        site.step();
    }
    let h = site.terrain().height_at(1.5, 0.0).unwrap();
    let r = UnitQuaternion::identity();
    site.set_stone_pose(
        under,
        &Isometry3::from_parts(Translation3::new(1.5, 0.0, h - 3.0), r),
    )
    .unwrap();
    site.set_stone_pose(
        off,
        // beyond the grid's edge (y = 3 m) and beyond the terrain's apron (session 22,
        // `SiteParams::terrain_margin`, 4 m by default)
        &Isometry3::from_parts(Translation3::new(0.0, 9.0, 0.4), r),
    )
    .unwrap();
    for _ in 0..10 {
        site.step();
    }
    assert_eq!(site.stone_left(on).unwrap(), None);

    let mut report = Report {
        stones: vec![placed("on"), placed("under"), placed("off")],
        ..Default::default()
    };
    // a failed stone that left is noted but not counted among the placed
    report.stones[2].status = "failed".into();
    report.stones[2].reason = Some("pick: miss".into());
    assert_eq!(left_site_check(&site, &mut report), 1);
    assert_eq!(report.placed_left_site, Some(1));
    assert_eq!(report.stones[0].reason, None);
    let why = report.stones[1].reason.clone().unwrap();
    assert!(
        why.starts_with("placed, then left the site: below the terrain"),
        "{why}"
    );
    assert!(
        why.contains("first seen: stone under left the site"),
        "{why}"
    );
    assert_eq!(report.stones[1].status, "placed");
    assert_eq!(report.stones[2].reason.as_deref(), Some("pick: miss"));
    // every stone event of the run is a note
    let notes: Vec<&String> = report
        .notes
        .iter()
        .filter(|n| n.starts_with("site event: "))
        .collect();
    assert!(
        notes
            .iter()
            .any(|n| n.contains("stone under left the site")),
        "{notes:?}"
    );
    assert!(
        notes
            .iter()
            .any(|n| n.contains("stone off left the site, beyond the terrain's edge")),
        "{notes:?}"
    );
    let json = serde_json::to_string(&report).unwrap();
    assert!(json.contains("\"placed_left_site\":1"), "{json}");
}
