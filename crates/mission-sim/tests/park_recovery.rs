//! Session 15: the arm's park recovery ([`mission_sim::recover`]). A TCP left high and close
//! to the cabin (wall mission seed 3, session 14: r 3.15 m, z 2.15 m, tool straight down)
//! cannot start any transfer: the first leg, the vertical lift, needs the boom beyond its
//! limit. Without recovery the transfer fails; with it the arm is parked by a joint-space
//! move and the transfer from the park pose arrives.

mod support;

use mission_sim::field::{Ctx, down_rotation, setup_heap};
use mission_sim::heap_motion::{MotionParams, transfer_waypoints};
use mission_sim::progress::Progress;
use mission_sim::recover::{ParkRecovery, ParkScene, gripper_points, park_path, park_target};

use nalgebra::{Isometry3, Point3, Translation3, Vector3};

/// The wall mission's park pose (gripper down, 4.5 m in front of the cabin, 3 m high).
fn park_q() -> Vec<f64> {
    let site = support::terrain_site(14.0, 3);
    let (_, robot) = setup_heap(site, &Point3::new(4.5, 0.0, 3.0), 100, 1, 1).unwrap();
    robot.rig.q.clone()
}

#[test]
fn a_trapped_transfer_fails_without_recovery_and_arrives_after_parking() {
    let q_park = park_q();
    let site = support::terrain_site(14.0, 3);
    let (mut world, mut robot) =
        setup_heap(site, &Point3::new(3.15, 0.0, 2.15), 100, 1, 1).unwrap();
    let q_trap = robot.rig.q.clone();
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
    {
        let mut ctx = Ctx {
            world: &mut world,
            robot: &mut robot,
            progress: &progress,
        };
        assert!(ctx.robot.motion.recovery.is_none());
        let err = ctx.transfer(&goal).expect_err("no recovery: trapped");
        assert!(err.contains("beyond its limits"), "{err}");
        assert_eq!(ctx.robot.rig.q, q_trap, "nothing moved");
    }
    robot.motion.recovery = Some(ParkRecovery::to(q_park.clone()));
    let mut ctx = Ctx {
        world: &mut world,
        robot: &mut robot,
        progress: &progress,
    };
    ctx.transfer(&goal).expect("transfer after parking");
    let end = ctx.robot.rig.tcp_pose().unwrap();
    assert!(
        (end.translation.vector - goal.translation.vector).norm() < 0.02,
        "ended at {:?}",
        end.translation
    );
}

#[test]
fn the_park_move_respects_the_joint_limits_and_the_map() {
    let q_park = park_q();
    let site = support::terrain_site(14.0, 3);
    let (world, mut robot) = setup_heap(site, &Point3::new(3.15, 0.0, 2.15), 100, 1, 1).unwrap();
    // a cabin yaw that differs from the park configuration's: it is kept
    let yaw = robot.rig.arm.arm_coords[0];
    robot.rig.q[yaw] = 0.4;
    let rec = ParkRecovery::to(q_park);
    let gripper = gripper_points(&world.gripper_body.boxes);
    let empty = ParkScene {
        gripper_tcp: &gripper,
        obstacles: &[],
        ground: (Vector3::z(), 0.0),
    };
    let q0 = robot.rig.q.clone();
    let m = park_path(&mut robot.rig, &rec, &robot.motion, &empty).expect("park move");
    assert_eq!(robot.rig.q, q0, "planning leaves the joints alone");
    assert_eq!(m.q.len(), m.tcp.len());
    assert!(m.q.len() > 5, "{} samples", m.q.len());
    let target = park_target(&robot.rig, &rec);
    assert_eq!(m.q.last().unwrap(), &target);
    assert!((target[yaw] - 0.4).abs() < 1e-12);
    let (lo, hi) = (
        robot.rig.model.lower_limits(),
        robot.rig.model.upper_limits(),
    );
    for q in &m.q {
        for (i, v) in q.iter().enumerate() {
            assert!(
                *v >= lo[i] - 1e-9 && *v <= hi[i] + 1e-9,
                "coordinate {i} at {v} outside [{}, {}]",
                lo[i],
                hi[i]
            );
        }
    }
    for w in m.q.windows(2) {
        let step = w[0]
            .iter()
            .zip(&w[1])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(step <= rec.step + 1e-9, "joint step {step}");
    }
    // the park TCP is 4.5 m out and 3 m up, turned with the cabin
    let end = m.tcp.last().unwrap().translation.vector;
    assert!((end.xy().norm() - 4.5).abs() < 0.05 && (end.z - 3.0).abs() < 0.05);
    assert!((end.y.atan2(end.x) - 0.4).abs() < 0.02, "{end:?}");
    // a mapped point on the way (where the TCP passes half-way) blocks the move
    let mid = m.tcp[m.tcp.len() / 2].translation.vector;
    let block = [Point3::from(mid)];
    let blocked = ParkScene {
        obstacles: &block,
        ..empty
    };
    let err = park_path(&mut robot.rig, &rec, &robot.motion, &blocked).unwrap_err();
    assert!(err.reason.contains("mapped point"), "{err}");
    assert!(err.sample > 0);
    // so does the ground: parked high, "parking" down to the trap configuration with the
    // ground plane 5 cm under the gripper's lowest point there fails on the ground check
    let t_trap = robot.rig.tcp_pose().unwrap();
    let lowest = gripper
        .iter()
        .map(|g| (t_trap * g).z)
        .fold(t_trap.translation.z, f64::min);
    let down = ParkRecovery::to(robot.rig.q.clone());
    robot.rig.q = target.clone();
    let ground = ParkScene {
        ground: (Vector3::z(), lowest - 0.05),
        ..empty
    };
    let err = park_path(&mut robot.rig, &down, &robot.motion, &ground).unwrap_err();
    assert!(err.reason.contains("ground"), "{err}");
    // ... and passes with the ground 0.5 m lower
    let ground = ParkScene {
        ground: (Vector3::z(), lowest - 0.5),
        ..empty
    };
    park_path(&mut robot.rig, &down, &robot.motion, &ground).expect("clear of the ground");
    // a park vector of the wrong length is an error, not a panic
    let bad = ParkRecovery::to(vec![0.0; 2]);
    assert!(park_path(&mut robot.rig, &bad, &robot.motion, &empty).is_err());
}

/// Wall mission seed 3 (session 15): a stage ended with a gripper point inside the cabin
/// keep-out, and the park move failed at its first sample. A gripper that starts inside may
/// leave the keep-out; one that starts outside may not enter it.
#[test]
fn a_gripper_inside_the_keep_out_may_leave_it_but_not_enter() {
    let q_park = park_q();
    let site = support::terrain_site(14.0, 3);
    let (world, mut robot) = setup_heap(site, &Point3::new(3.15, 0.0, 2.15), 100, 1, 1).unwrap();
    let rec = ParkRecovery::to(q_park);
    let gripper = gripper_points(&world.gripper_body.boxes);
    let scene = ParkScene {
        gripper_tcp: &gripper,
        obstacles: &[],
        ground: (Vector3::z(), 0.0),
    };
    // a keep-out that reaches past the start (TCP at r 3.15 m) but not to the park pose
    // (r 4.5 m): the start is inside it
    let wide = MotionParams {
        keep_out_radius: 3.4,
        ..robot.motion.clone()
    };
    let t0 = robot.rig.tcp_pose().unwrap();
    assert!(t0.translation.vector.xy().norm() < wide.keep_out_radius);
    let m = park_path(&mut robot.rig, &rec, &wide, &scene).expect("leaving the keep-out");
    let yaw_axis = robot.rig.arm.yaw_origin();
    let depth = |t: &Isometry3<f64>| {
        std::iter::once(Point3::origin())
            .chain(gripper.iter().copied())
            .map(|g| {
                let w = t * g;
                let r = ((w.x - yaw_axis.x).powi(2) + (w.y - yaw_axis.y).powi(2)).sqrt();
                (wide.keep_out_radius - r).min(wide.keep_out_top - w.z)
            })
            .fold(f64::NEG_INFINITY, f64::max)
            .max(0.0)
    };
    assert!(depth(&m.tcp[0]) > 0.0, "the start is inside");
    assert_eq!(
        depth(m.tcp.last().unwrap()),
        0.0,
        "the park pose is outside"
    );
    for w in m.tcp.windows(2) {
        assert!(depth(&w[1]) <= depth(&w[0]) + 1e-6, "went deeper");
    }
    // the reverse move, from the park pose into the keep-out, is refused
    let into = ParkRecovery::to(robot.rig.q.clone());
    robot.rig.q = m.q.last().unwrap().clone();
    let err = park_path(&mut robot.rig, &into, &wide, &scene).unwrap_err();
    assert!(err.reason.contains("keep-out"), "{err}");
    assert!(err.sample > 0);
}
