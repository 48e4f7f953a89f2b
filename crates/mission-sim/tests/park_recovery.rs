//! Session 15: the arm's park recovery ([`mission_sim::recover`]). A TCP left high and close
//! to the cabin (wall mission seed 3, session 14: r 3.15 m, z 2.15 m, tool straight down)
//! cannot start any transfer: the first leg, the vertical lift, needs the boom beyond its
//! limit. Without recovery the transfer fails; with it the arm is parked by a joint-space
//! move and the transfer from the park pose arrives.

mod support;

use mission_sim::field::{Ctx, down_rotation, setup_heap};
use mission_sim::heap_motion::{MotionParams, transfer_waypoints};
use mission_sim::progress::Progress;
use mission_sim::recover::{
    ParkRecovery, ParkScene, boom_first_via, checked_joint_path, gripper_points, park_path,
    park_target,
};

use nalgebra::{Isometry3, Point3, Translation3, Vector3};

/// A scene with only the gripper: nothing held, no mapped point, the ground at z = 0.
fn free_scene(gripper: &[Point3<f64>]) -> ParkScene<'_> {
    ParkScene {
        gripper_tcp: gripper,
        held_tcp: &[],
        obstacles: &[],
        ground: (Vector3::z(), 0.0),
    }
}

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
        assert!(err.is_unreachable(), "{err}");
        assert!(err.to_string().contains("beyond its limits"), "{err}");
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
    // the checks themselves: the via search (tested below) would find a way around
    let rec = ParkRecovery {
        via_search: false,
        ..ParkRecovery::to(q_park)
    };
    let gripper = gripper_points(&world.gripper_body.boxes);
    let empty = free_scene(&gripper);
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
    let scene = free_scene(&gripper);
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

/// Session 16: the park move checks the arm's links (boom, stick, ...) and a held stone
/// against the map, not only the gripper. A mapped point at the middle of the stick, where
/// it passes half-way through the move and far from every gripper point of the path,
/// passes the gripper-only check and blocks the move with `check_arm`; a held stone's
/// point that would sweep through a mapped point blocks it too.
#[test]
fn the_park_move_checks_the_stick_and_a_held_stone_against_the_map() {
    let q_park = park_q();
    let site = support::terrain_site(14.0, 3);
    let (world, mut robot) = setup_heap(site, &Point3::new(3.15, 0.0, 2.15), 100, 1, 1).unwrap();
    let gripper = gripper_points(&world.gripper_body.boxes);
    let empty = free_scene(&gripper);
    // the checks themselves: the via search (tested below) would find a way around
    let rec = ParkRecovery {
        via_search: false,
        ..ParkRecovery::to(q_park)
    };
    assert!(rec.check_arm, "the arm check is on by default");
    let m = park_path(&mut robot.rig, &rec, &robot.motion, &empty).expect("park move");
    // a point on the stick's box (URDF: 2.6 m × 0.45 m × 0.5 m, centred 0.9 m along the
    // stick link) at the middle sample that the machine, inflated by 0.15 m, does not touch
    // at the start and that no gripper point of the path comes near
    let mid = m.q.len() / 2;
    let model = &robot.rig.model.clone();
    let stick = model.frame_id("stick").unwrap();
    let mut data = heap_model::Data::new(model);
    heap_model::forward_kinematics(model, &mut data, &m.q[0]).unwrap();
    let at_start = heap_model::SelfFilter::new(model, &data, rec.clearance + 0.05).unwrap();
    heap_model::forward_kinematics(model, &mut data, &m.q[mid]).unwrap();
    let t_stick = data.link_poses[stick];
    let gripper_path: Vec<Point3<f64>> = m
        .tcp
        .iter()
        .flat_map(|t| {
            std::iter::once(Point3::origin())
                .chain(gripper.iter().copied())
                .map(move |g| t * g)
        })
        .collect();
    let nearest_gripper = |p: &Point3<f64>| {
        gripper_path
            .iter()
            .map(|w| (w - p).norm())
            .fold(f64::INFINITY, f64::min)
    };
    let p_stick = (0..=12)
        .flat_map(|i| {
            let x = -0.4 + 0.2 * i as f64;
            [0.25, -0.25].map(|z| t_stick * Point3::new(x, 0.0, z))
        })
        .find(|p| !at_start.is_on_machine(p) && nearest_gripper(p) > 0.5)
        .expect("a point on the stick that it reaches only during the move");
    let block = [p_stick];
    let blocked = ParkScene {
        obstacles: &block,
        ..empty
    };
    let gripper_only = ParkRecovery {
        check_arm: false,
        ..rec.clone()
    };
    park_path(&mut robot.rig, &gripper_only, &robot.motion, &blocked)
        .expect("the gripper-only check does not see the stick's point");
    let err = park_path(&mut robot.rig, &rec, &robot.motion, &blocked).unwrap_err();
    assert!(err.reason.contains("arm within"), "{err}");
    assert!(err.sample > 0 && err.sample <= mid, "sample {}", err.sample);
    // a point the arm touches at the start is not counted (it does not move into it)
    heap_model::forward_kinematics(model, &mut data, &m.q[0]).unwrap();
    let touched = [data.link_poses[stick] * Point3::new(0.9, 0.0, 0.0)];
    let touching = ParkScene {
        obstacles: &touched,
        ..empty
    };
    park_path(&mut robot.rig, &rec, &robot.motion, &touching)
        .expect("a point the stick touches at the start is ignored");
    // a held stone: one model point 0.8 m under the TCP's jaws (TCP x points back along
    // the tool, so "ahead of the jaws" is −x); a mapped point where it passes half-way
    let held = [Point3::new(-0.8, 0.0, 0.0)];
    let p_held = m.tcp[mid] * held[0];
    let far = nearest_gripper(&p_held);
    let obstacle = [p_held];
    let without = ParkScene {
        obstacles: &obstacle,
        ..empty
    };
    let with = ParkScene {
        held_tcp: &held,
        ..without
    };
    if far > rec.clearance {
        park_path(&mut robot.rig, &gripper_only, &robot.motion, &without)
            .expect("nothing held: the point is clear of the gripper");
    }
    let err = park_path(&mut robot.rig, &gripper_only, &robot.motion, &with).unwrap_err();
    assert!(err.reason.contains("mapped point"), "{err}");
    assert!(err.sample > 0);
}

/// Session 16 (wall mission seed 6, full default): a pick left the arm stretched out low (TCP
/// at r 7.9 m, gripper 0.29 m above the ground, the stick at its limit), the lift failed and
/// the straight park line brought the gripper within 0.07 m of a mapped point at its first
/// sample, so every later transfer failed. "Boom first" raises the boom alone, then takes
/// the straight line: a mapped point on the straight line's early samples blocks the
/// straight line and not the boom-first path.
#[test]
fn boom_first_parks_where_the_straight_line_meets_a_mapped_point() {
    let q_park = park_q();
    let site = support::terrain_site(14.0, 3);
    let (world, mut robot) = setup_heap(site, &Point3::new(6.5, 0.0, 1.2), 100, 1, 1).unwrap();
    let gripper = gripper_points(&world.gripper_body.boxes);
    let empty = free_scene(&gripper);
    // the checks themselves: the via search (tested below) would find a way around
    let rec = ParkRecovery {
        via_search: false,
        ..ParkRecovery::to(q_park)
    };
    assert!(rec.boom_raise > 0.0, "boom first is on by default");
    let straight = ParkRecovery {
        boom_raise: 0.0,
        ..rec.clone()
    };
    let m = park_path(&mut robot.rig, &straight, &robot.motion, &empty).expect("straight");
    let world_pts = |t: &Isometry3<f64>| -> Vec<Point3<f64>> {
        std::iter::once(Point3::origin())
            .chain(gripper.iter().copied())
            .map(|g| t * g)
            .collect()
    };
    let start_pts = world_pts(&m.tcp[0]);
    // the boom-first path without obstacles
    let (rise, via) = boom_first_via(&mut robot.rig, &rec).expect("the boom raises the TCP");
    assert!(rise > 0.05);
    let target = park_target(&robot.rig, &rec);
    let bf = checked_joint_path(&mut robot.rig, &rec, &robot.motion, &empty, &[via, target])
        .expect("boom first, nothing mapped");
    let bf_pts: Vec<Point3<f64>> = bf.tcp.iter().flat_map(&world_pts).collect();
    // a gripper point of the straight line far (> 0.3 m) from the start's gripper and from
    // every gripper point of a boom-first path
    let block = m
        .tcp
        .iter()
        .flat_map(&world_pts)
        .find(|w| {
            start_pts.iter().all(|s| (s - w).norm() > 0.3)
                && bf_pts.iter().all(|s| (s - w).norm() > 0.3)
        })
        .expect("the straight line and boom first part");
    let obstacle = [block];
    let blocked = ParkScene {
        obstacles: &obstacle,
        ..empty
    };
    let err = park_path(&mut robot.rig, &straight, &robot.motion, &blocked).unwrap_err();
    assert!(err.reason.contains("mapped point"), "{err}");
    let q0 = robot.rig.q.clone();
    let m = park_path(&mut robot.rig, &rec, &robot.motion, &blocked).expect("boom first");
    assert_eq!(robot.rig.q, q0, "planning leaves the joints alone");
    // the first leg turns the boom only, and the TCP goes up
    let boom = robot.rig.arm.arm_coords[1];
    let moved: Vec<usize> = (0..q0.len())
        .filter(|&i| (m.q[1][i] - q0[i]).abs() > 1e-12)
        .collect();
    assert_eq!(moved, vec![boom], "first step moves {moved:?}");
    assert!(m.tcp[1].translation.z > m.tcp[0].translation.z);
    assert_eq!(m.q.last().unwrap(), &park_target(&robot.rig, &rec));
    for t in &m.tcp {
        for w in world_pts(t) {
            assert!((w - block).norm() >= rec.clearance, "passes {w:?}");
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
}

/// Session 17: a park refused by both the straight line and boom first left the arm where
/// it was for the rest of the run (wall mission 12-stone seed 4, session 16: five later
/// picks failed from the same pose). The via search ([`ParkRecovery::via_search`]) tries
/// the telescope first, other boom raises, the stick first and other cabin yaws: with a
/// mapped point on the straight line and one on the boom-first path it parks clear of both,
/// and without it the move is refused.
#[test]
fn the_via_search_parks_when_the_straight_line_and_boom_first_are_blocked() {
    let q_park = park_q();
    let site = support::terrain_site(14.0, 3);
    let (world, mut robot) = setup_heap(site, &Point3::new(6.5, 0.0, 1.2), 100, 1, 1).unwrap();
    let gripper = gripper_points(&world.gripper_body.boxes);
    let empty = free_scene(&gripper);
    assert!(ParkRecovery::to(q_park.clone()).via_search, "on by default");
    // the gripper's check only: the points are picked on the gripper's paths (the arm's
    // links sweep other places, which would make the choice of points longer)
    let rec = ParkRecovery {
        check_arm: false,
        ..ParkRecovery::to(q_park)
    };
    let world_pts = |t: &Isometry3<f64>| -> Vec<Point3<f64>> {
        std::iter::once(Point3::origin())
            .chain(gripper.iter().copied())
            .map(|g| t * g)
            .collect()
    };
    let path_pts = |m: &mission_sim::heap_motion::Motion| -> Vec<Point3<f64>> {
        m.tcp.iter().flat_map(&world_pts).collect()
    };
    let target = park_target(&robot.rig, &rec);
    let straight = checked_joint_path(
        &mut robot.rig,
        &rec,
        &robot.motion,
        &empty,
        std::slice::from_ref(&target),
    )
    .expect("straight, nothing mapped");
    let (_, via) = boom_first_via(&mut robot.rig, &rec).expect("the boom raises the TCP");
    let bf = checked_joint_path(&mut robot.rig, &rec, &robot.motion, &empty, &[via, target])
        .expect("boom first, nothing mapped");
    let start_pts = world_pts(&straight.tcp[0]);
    let far_from_start = |w: &Point3<f64>| start_pts.iter().all(|s| (s - w).norm() > 0.3);
    // a point on each of the two paths, away from the start, and the last third of the
    // straight line (where every path comes together) left free
    let cut = straight.tcp.len() * 2 / 3;
    let tail: Vec<Point3<f64>> = straight.tcp[cut..].iter().flat_map(&world_pts).collect();
    let free_tail = |w: &Point3<f64>| tail.iter().all(|s| (s - w).norm() > 0.5);
    // (on the later half of the boom-first path: its first samples are every raise's)
    let bf_pts = path_pts(&bf);
    let a = path_pts(&straight)
        .into_iter()
        .find(|w| far_from_start(w) && free_tail(w) && bf_pts.iter().all(|s| (s - w).norm() > 0.3))
        .expect("a point on the straight line");
    // the boom's raise (its first leg, 0.3 rad in steps of `rec.step`) is shared with the
    // turned paths: b lies on the second leg, away from it
    let raise_n = (rec.boom_raise / rec.step).ceil() as usize + 1;
    let raise_pts: Vec<Point3<f64>> = bf.tcp[..raise_n].iter().flat_map(&world_pts).collect();
    let b = bf.tcp[raise_n..]
        .iter()
        .flat_map(&world_pts)
        .find(|w| {
            free_tail(w) && (w - a).norm() > 0.3 && raise_pts.iter().all(|s| (s - w).norm() > 0.3)
        })
        .expect("a point on the boom-first path");
    let obstacles = [a, b];
    let blocked = ParkScene {
        obstacles: &obstacles,
        ..empty
    };
    let without = ParkRecovery {
        via_search: false,
        ..rec.clone()
    };
    let err = park_path(&mut robot.rig, &without, &robot.motion, &blocked).unwrap_err();
    assert!(err.reason.contains("boom first"), "{err}");
    let q0 = robot.rig.q.clone();
    let m = park_path(&mut robot.rig, &rec, &robot.motion, &blocked).expect("a via path");
    assert_eq!(robot.rig.q, q0, "planning leaves the joints alone");
    for t in &m.tcp {
        for w in world_pts(t) {
            for o in &obstacles {
                assert!((w - o).norm() >= rec.clearance, "passes {o:?} at {w:?}");
            }
        }
    }
    // it ends parked: the park configuration at some cabin yaw
    let end = m.q.last().unwrap();
    let yaw = robot.rig.arm.arm_coords[0];
    for (i, (e, p)) in end.iter().zip(&park_target(&robot.rig, &rec)).enumerate() {
        if i != yaw {
            assert!((e - p).abs() < 1e-9, "joint {i}: {e} vs park {p}");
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
}
