//! (session 23) `flip::clear_zone`: a stone left lying in the flipping zone is carried out
//! of it to a free spot, seen free by the cabin LiDARs, and its inventory pose follows it.

use mission_sim::field::Ctx;
use mission_sim::progress::Progress;
use mission_sim::report::{StageTimer, StoneRecord};
use mission_sim::site::StoneId;
use wall_mission::WallMissionConfig;
use wall_mission::flip::{CLEAR_GAP, CLEAR_RADII, FlipParams, clear_spots, clear_zone};
use wall_mission::harness::{LoneStone, lone_known_stone, true_pose};

/// The spots lie on the zone's side of the chassis, within the radii, clear of the zone by
/// the stone's radius plus the gap; those clear of every other zone spot come first.
#[test]
fn clear_spots_keep_off_the_zone_and_on_its_side() {
    let zone = [-0.85, -4.42];
    let spots = clear_spots(zone, 0.7);
    assert!(spots.len() >= 10, "{}", spots.len());
    let others = wall_mission::flip::zone_spots(zone);
    let mut blocking_seen = false;
    for s in &spots {
        let r = s[0].hypot(s[1]);
        assert!(
            (CLEAR_RADII[0] - 1e-9..=CLEAR_RADII[1] + 1e-9).contains(&r),
            "{s:?}"
        );
        assert!((s[0] - zone[0]).hypot(s[1] - zone[1]) >= 0.7 + CLEAR_GAP - 1e-9);
        // the zone's side: less than 90° from the zone's direction
        assert!(s[0] * zone[0] + s[1] * zone[1] > 0.0, "{s:?}");
        let blocks = others[1..]
            .iter()
            .any(|o| (s[0] - o[0]).hypot(s[1] - o[1]) < 0.7 + CLEAR_GAP);
        assert!(!blocking_seen || blocks, "a free spot after a blocking one");
        blocking_seen |= blocks;
    }
}

#[test]
fn a_stone_lying_in_the_zone_is_carried_out_and_tracked() {
    let cfg = WallMissionConfig::default();
    let seed = 6;
    let LoneStone {
        mut world,
        mut robot,
        stone,
        t0,
        mut inv,
    } = lone_known_stone(&cfg, seed).expect("set-up");
    let zone = cfg.flip_zone;
    let com = stone.mass.com;
    let radius = inv
        .samples
        .iter()
        .map(|q| {
            let p = t0 * q;
            (p.x - t0.translation.x).hypot(p.y - t0.translation.y)
        })
        .fold(0.0, f64::max);
    let progress = Progress::new(1, true);
    let mut ctx = Ctx {
        world: &mut world,
        robot: &mut robot,
        progress: &progress,
    };
    let mut rec = StoneRecord {
        name: "s00".into(),
        ..StoneRecord::default()
    };
    let mut timer = StageTimer::default();
    let fp = FlipParams {
        clear_zone: true,
        ..FlipParams::from_config(&cfg, seed)
    };
    let note = clear_zone(&mut ctx, &mut inv, zone, 0.0, &fp, &mut rec, &mut timer)
        .expect("the zone is cleared");
    eprintln!("clear_zone: {note}");
    let t1 = true_pose(ctx.world, StoneId(0), &com).expect("pose");
    let d = (t1.translation.x - zone[0]).hypot(t1.translation.y - zone[1]);
    // the set-down may stop or roll a little short of the spot
    assert!(
        d > radius + CLEAR_GAP - 0.3,
        "{note}: the stone is {d:.2} m from the zone (radius {radius:.2})"
    );
    let err = (inv.t_map_model.translation.vector - t1.translation.vector).norm();
    assert!(err < 0.15, "{note}: belief {err:.2} m from the truth");
    let turn = inv.t_map_model.rotation.angle_to(&t1.rotation).to_degrees();
    assert!(
        turn < 15.0,
        "{note}: belief turned {turn:.0}° from the truth"
    );
    assert!(ctx.world.carried.is_none());
    assert!(ctx.world.site.stone_events().is_empty());
}
