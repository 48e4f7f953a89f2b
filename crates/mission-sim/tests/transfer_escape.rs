//! Session 14: a TCP left high and close to the cabin (wall mission seed 3: r 3.15 m,
//! z 2.15 m, tool straight down) cannot start any transfer, because the first leg, the
//! vertical lift, needs the boom beyond its limit; `Ctx::transfer` first moves the arm
//! straight out from the cabin and then transfers.

mod support;

use mission_sim::field::{Ctx, down_rotation, setup_heap};
use mission_sim::heap_motion::{MotionParams, transfer_waypoints};
use mission_sim::progress::Progress;

use nalgebra::{Isometry3, Point3, Translation3};

#[test]
fn a_transfer_from_a_workspace_corner_moves_out_first() {
    let site = support::terrain_site(14.0, 3);
    let (mut world, mut robot) =
        setup_heap(site, &Point3::new(3.15, 0.0, 2.15), 100, 1, 1).unwrap();
    let cur = robot.rig.tcp_pose().unwrap();
    let goal = Isometry3::from_parts(Translation3::new(5.5, 1.0, 1.6), down_rotation(0.0));
    // the trap: no transport height gives a path the arm can follow from here
    for h in [4.2, 3.7, 3.2, 2.7, 2.2] {
        let mp = MotionParams {
            transport_height: h,
            ..robot.motion.clone()
        };
        let path = transfer_waypoints(&cur, &goal, &mp);
        assert!(
            robot.rig.plan(&path, &robot.motion).is_err(),
            "height {h}: the direct transfer is feasible, so this start is no trap"
        );
    }
    let progress = Progress::new(1, true);
    let mut ctx = Ctx {
        world: &mut world,
        robot: &mut robot,
        progress: &progress,
    };
    ctx.transfer(&goal).expect("transfer after moving out");
    let end = ctx.robot.rig.tcp_pose().unwrap();
    assert!(
        (end.translation.vector - goal.translation.vector).norm() < 0.02,
        "ended at {:?}",
        end.translation
    );
}
