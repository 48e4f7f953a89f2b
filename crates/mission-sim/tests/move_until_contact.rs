//! `Ctx::move_until_contact`: a straight stroke carrying a stone stops where the carried
//! stone starts to press into another one, and runs to its end when nothing is in the way.

mod support;

use mission_sim::field::{Ctx, setup_heap};
use mission_sim::progress::Progress;
use mission_sim::site::{StillParams, StoneId};

use nalgebra::{Isometry3, Point3, Translation3, Vector3};

/// A site with stone 0 resting on the ground at (5, 0) and stone 1 carried 1.2 m under
/// the TCP, which is parked 3.4 m above the ground over stone 0 (or `dy` beside it).
fn scene(dy: f64) -> (mission_sim::field::World, mission_sim::field::Robot) {
    let mut site = support::terrain_site(14.0, 3);
    let set = support::boulders();
    site.lay_stone("below", &set[0].1, 5.0, 0.0, 0.0).unwrap();
    site.settle_still(&StillParams::default());
    let (mut world, mut robot) = setup_heap(site, &Point3::new(5.0, dy, 3.4), 100, 1, 1).unwrap();
    let tcp = robot.rig.tcp_pose().unwrap();
    let t_world_stone = Isometry3::from_parts(
        Translation3::from(tcp.translation.vector - Vector3::new(0.0, 0.0, 1.2)),
        Default::default(),
    );
    support::carry_stone(&mut world, &tcp, &set[1].1, &t_world_stone);
    (world, robot)
}

fn stroke(robot: &mut mission_sim::field::Robot, depth: f64) -> [Isometry3<f64>; 2] {
    let a = robot.rig.tcp_pose().unwrap();
    let mut b = a;
    b.translation.vector.z -= depth;
    [a, b]
}

#[test]
fn the_stroke_stops_where_the_carried_stone_presses_into_another() {
    let (mut world, mut robot) = scene(0.0);
    let progress = Progress::new(1, true);
    let wp = stroke(&mut robot, 2.0);
    let z0 = world.site.stone_pose(StoneId(1)).unwrap().translation.z;
    let below0 = world
        .site
        .stone_pose(StoneId(0))
        .unwrap()
        .translation
        .vector;
    let mut ctx = Ctx {
        world: &mut world,
        robot: &mut robot,
        progress: &progress,
    };
    let (done, stopped) = ctx.move_until_contact(&wp, 0.01).unwrap();
    assert!(stopped, "the 2 m stroke must stop on the stone below");
    let n_full = (2.0 * ctx.robot.motion.samples_per_m).round() as usize;
    assert!(
        done >= 1 && done < n_full,
        "executed {done} of about {n_full} samples"
    );
    let z1 = ctx.world.site.stone_pose(StoneId(1)).unwrap().translation.z;
    assert!(z0 - z1 > 0.05, "the carried stone went down ({z0} -> {z1})");
    assert!(z0 - z1 < 2.0 - 1e-3, "but not all the way ({z0} -> {z1})");
    // where it stopped the carried stone presses at most one path step deeper than the
    // threshold, and one step further down it would press deeper than the threshold
    let step = 1.0 / ctx.robot.motion.samples_per_m;
    let here = ctx
        .world
        .site
        .stone_penetration_shifted(StoneId(1), &Vector3::zeros())
        .unwrap();
    assert!(here <= 0.01 + step, "penetration where it stopped: {here}");
    let further = ctx
        .world
        .site
        .stone_penetration_shifted(StoneId(1), &Vector3::new(0.0, 0.0, -step))
        .unwrap();
    assert!(further > 0.01, "one step further: {further}");
    // the stone below was not pushed away
    let below = ctx
        .world
        .site
        .stone_pose(StoneId(0))
        .unwrap()
        .translation
        .vector;
    assert!((below - below0).norm() < 0.05, "{below0:?} -> {below:?}");
}

#[test]
fn the_stroke_runs_to_its_end_beside_the_stone() {
    // 2 m to the side nothing is in the way
    let (mut world, mut robot) = scene(2.0);
    let progress = Progress::new(1, true);
    let wp = stroke(&mut robot, 1.5);
    let z0 = world.site.stone_pose(StoneId(1)).unwrap().translation.z;
    let mut ctx = Ctx {
        world: &mut world,
        robot: &mut robot,
        progress: &progress,
    };
    let (_, stopped) = ctx.move_until_contact(&wp, 0.01).unwrap();
    assert!(!stopped);
    let z1 = ctx.world.site.stone_pose(StoneId(1)).unwrap().translation.z;
    assert!(
        (z0 - z1 - 1.5).abs() < 0.02,
        "went down {} m of 1.5",
        z0 - z1
    );
}
