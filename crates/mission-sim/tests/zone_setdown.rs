//! `mission_sim::field::set_down_guarded`, the flipping zone's set-down (session 22): a held
//! stone set down onto a spot where another stone lies stops on the contact (the arm's force
//! limit) and leaves the lying stone in place. Before session 31 `set_down_holding` pushed the
//! kinematic carried stone through it (dev s6, session 21: a stone launched at 38 m/s); its
//! transfer is guarded now too, and stops with an error.

mod support;

use mission_sim::field::{Ctx, set_down_guarded, set_down_holding, setup_heap};
use mission_sim::progress::Progress;
use mission_sim::site::{StillParams, StoneEventKind, StoneId};

use nalgebra::{Isometry3, Point3, Translation3, Vector3};

/// Boulder 0 lying near (5, 0) (where it settled); boulder 1 held 1.2 m above it; the release pose puts the
/// held stone's origin where the lying stone's is.
fn held_over_lying() -> (
    mission_sim::field::World,
    mission_sim::field::Robot,
    Isometry3<f64>,
    Vector3<f64>,
) {
    let mut site = support::terrain_site(14.0, 3);
    let set = support::boulders();
    site.lay_stone("lying", &set[0].1, 5.0, 0.0, 0.0).unwrap();
    site.settle_still(&StillParams::default());
    let lying = site.stone_pose(StoneId(0)).unwrap().translation.vector;
    let (mut world, mut robot) = setup_heap(
        site,
        &Point3::new(lying.x, lying.y, lying.z + 2.0),
        100,
        1,
        1,
    )
    .unwrap();
    let tcp = robot.rig.tcp_pose().unwrap();
    let t_world_stone = Isometry3::from_parts(
        Translation3::new(lying.x, lying.y, lying.z + 1.2),
        Default::default(),
    );
    support::carry_stone(&mut world, &tcp, &set[1].1, &t_world_stone);
    let t_release = Translation3::new(0.0, 0.0, -1.2) * tcp;
    (world, robot, t_release, lying)
}

fn launched(world: &mission_sim::field::World) -> usize {
    world
        .site
        .stone_events()
        .iter()
        .filter(|e| matches!(e.kind, StoneEventKind::Launched))
        .count()
}

/// How far the lying stone (stone 0) is from where it lay, m.
fn moved_from(world: &mission_sim::field::World, lying: &Vector3<f64>) -> f64 {
    let now = world
        .site
        .stone_pose(StoneId(0))
        .unwrap()
        .translation
        .vector;
    (now - lying).norm()
}

#[test]
fn set_down_holding_stops_on_the_lying_stone_too() {
    // session 31: `set_down_holding`'s transfer runs through `Ctx::plan_and_move`, which is
    // guarded while carrying; before, this scene shoved the lying stone (the defect the
    // guarded set-down was built for). The stall is an error here (the stone is dropped
    // where the arm stopped), not a release pose reached
    let (mut world, mut robot, t_release, lying) = held_over_lying();
    let progress = Progress::new(1, true);
    let mut ctx = Ctx {
        world: &mut world,
        robot: &mut robot,
        progress: &progress,
    };
    let why = set_down_holding(&mut ctx, &t_release, &[]).expect_err("the descent must stop");
    assert!(why.starts_with("carry stopped"), "{why}");
    assert!(world.carried.is_none(), "dropped where held");
    let moved = moved_from(&world, &lying);
    assert!(moved < 0.1, "the lying stone moved {moved:.3} m");
    assert_eq!(launched(&world), 0, "{:?}", world.site.stone_events());
}

#[test]
fn a_guarded_set_down_stops_on_the_lying_stone_and_leaves_it() {
    let (mut world, mut robot, t_release, lying) = held_over_lying();
    let progress = Progress::new(1, true);
    let mut ctx = Ctx {
        world: &mut world,
        robot: &mut robot,
        progress: &progress,
    };
    let stopped = set_down_guarded(&mut ctx, &t_release, &[]).expect("reachable");
    let why = stopped.expect("the descent must stop on the lying stone");
    assert!(why.contains("met another stone"), "{why}");
    assert!(world.carried.is_none(), "released");
    let moved = moved_from(&world, &lying);
    assert!(moved < 0.1, "the lying stone moved {moved:.3} m");
    assert_eq!(launched(&world), 0, "{:?}", world.site.stone_events());
    // nothing moves faster than 2 m/s after the settle
    assert!(mission_sim::carry::check_speeds(&world.site, None, 2.0).is_ok());
}

#[test]
fn a_guarded_set_down_on_free_ground_reaches_the_release_pose() {
    let (mut world, mut robot, t_release, _) = held_over_lying();
    // the same descent 3 m beside the lying stone
    let t_release = Translation3::new(0.0, 3.0, 0.3) * t_release;
    let progress = Progress::new(1, true);
    let mut ctx = Ctx {
        world: &mut world,
        robot: &mut robot,
        progress: &progress,
    };
    let stopped = set_down_guarded(&mut ctx, &t_release, &[]).expect("reachable");
    assert!(stopped.is_none(), "{stopped:?}");
    assert_eq!(launched(&world), 0);
}
