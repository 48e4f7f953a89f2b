//! Session 27 (docs/s54-preset.md, design item 1): the rig's base pose. A rig whose base
//! stands at a pose B answers every world-frame query as the rig at the origin answers the
//! same query moved by B: forward kinematics, LiDAR mounts, IK, reach, planned and checked
//! motions, the cabin keep-out, the self-filter, the yaw axis and the park move.

use mission_sim::heap_motion::{HeapRig, MotionParams, linear_path, transfer_waypoints};
use mission_sim::recover::{ParkRecovery, ParkScene, park_path};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A few base poses: a pure yaw, a long shift, and seeded random ones (shift up to 12 m,
/// yaw any, tilt up to 0.15 rad, height ±0.5 m).
fn bases() -> Vec<Isometry3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(27);
    let mut out = vec![
        Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 2.0),
        ),
        Isometry3::translation(10.0, -3.0, 0.0),
    ];
    for _ in 0..4 {
        let t = Translation3::new(
            rng.random_range(-12.0..12.0),
            rng.random_range(-12.0..12.0),
            rng.random_range(-0.5..0.5),
        );
        let r = UnitQuaternion::from_euler_angles(
            rng.random_range(-0.15..0.15),
            rng.random_range(-0.15..0.15),
            rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
        );
        out.push(Isometry3::from_parts(t, r));
    }
    out
}

/// The tool pointing straight down, turned `yaw` about the vertical.
fn down(yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        * UnitQuaternion::rotation_between(&Vector3::x(), &Vector3::z()).unwrap()
}

/// Targets in the base frame, seeded: r 3.5–6.5 m, any azimuth, z 0.3–3 m, the tool down
/// and turned.
fn targets(n: usize) -> Vec<Isometry3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    (0..n)
        .map(|_| {
            let r = rng.random_range(3.5..6.5);
            let a: f64 = rng.random_range(-3.1..3.1);
            let z = rng.random_range(0.3..3.0);
            Isometry3::from_parts(
                Translation3::new(r * a.cos(), r * a.sin(), z),
                down(rng.random_range(-1.0..1.0)),
            )
        })
        .collect()
}

fn pose_err(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    (a.translation.vector - b.translation.vector)
        .norm()
        .max(a.rotation.angle_to(&b.rotation))
}

fn q_err(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn identity_base_is_the_origin_rig() {
    let rig = HeapRig::heap().unwrap();
    assert_eq!(rig.t_world_base(), Isometry3::identity());
    let p = Isometry3::from_parts(Translation3::new(1.0, -2.0, 3.0), down(0.4));
    assert_eq!(rig.to_world(&p), p);
    assert_eq!(rig.to_base(&p), p);
    assert_eq!(rig.yaw_origin(), rig.arm.yaw_origin());
    assert_eq!(rig.yaw_axis(), Vector3::z());
    // setting a moved base and back to the identity restores the origin rig
    let mut moved = rig.clone().with_base(Isometry3::translation(1.0, 0.0, 0.0));
    assert_ne!(moved.to_world(&p), p);
    moved.set_base(Isometry3::identity());
    assert_eq!(moved.to_world(&p), p);
}

#[test]
fn fk_and_lidar_poses_of_a_moved_base_are_the_origin_ones_moved() {
    let mut origin = HeapRig::heap().unwrap();
    let configs: Vec<Vec<f64>> = targets(5)
        .iter()
        .filter_map(|t| origin.ik(t, None).ok())
        .collect();
    assert!(
        configs.len() >= 3,
        "only {} reachable targets",
        configs.len()
    );
    for b in bases() {
        let mut moved = origin.clone().with_base(b);
        for q in &configs {
            origin.q.clone_from(q);
            moved.q.clone_from(q);
            let t0 = origin.tcp_pose().unwrap();
            let t1 = moved.tcp_pose().unwrap();
            assert!(pose_err(&(b * t0), &t1) < 1e-9, "tcp at base {b:?}");
            assert!(pose_err(&moved.tcp_pose_in_base().unwrap(), &t0) < 1e-12);
            let l0 = origin.lidar_poses().unwrap();
            let l1 = moved.lidar_poses().unwrap();
            for (a, c) in l0.iter().zip(&l1) {
                assert!(pose_err(&(b * a), c) < 1e-9, "lidar at base {b:?}");
            }
        }
        // the yaw axis stands on the base
        let o = b * Point3::from(origin.arm.yaw_origin());
        assert!((moved.yaw_origin() - o.coords).norm() < 1e-9);
        assert!((moved.yaw_axis() - b.rotation * Vector3::z()).norm() < 1e-12);
    }
}

#[test]
fn ik_and_reach_of_a_moved_base_are_the_origin_ones_moved() {
    let mut origin = HeapRig::heap().unwrap();
    // a far target and one inside the chassis are unreachable at every base
    let mut ts = targets(12);
    ts.push(Isometry3::from_parts(
        Translation3::new(15.0, 0.0, 1.0),
        down(0.0),
    ));
    let mut n_reach = 0;
    for b in bases() {
        let mut moved = origin.clone().with_base(b);
        for t in &ts {
            let q0 = origin.ik(t, None);
            let q1 = moved.ik(&(b * t), None);
            assert_eq!(q0.is_ok(), q1.is_ok(), "target {t:?} base {b:?}");
            assert_eq!(origin.reachable(t), moved.reachable(&(b * t)));
            if let (Ok(q0), Ok(q1)) = (q0, q1) {
                n_reach += 1;
                assert!(
                    q_err(&q0, &q1) < 1e-9,
                    "joints differ by {}",
                    q_err(&q0, &q1)
                );
                moved.q = q1;
                assert!(pose_err(&moved.tcp_pose().unwrap(), &(b * t)) < 1e-6);
            }
        }
        // the cabin yaw that faces a point moves with the base
        for t in &ts {
            let p = Point3::from(t.translation.vector);
            let d = moved.yaw_towards(&(b * p)) - origin.yaw_towards(&p);
            assert!(d.sin().abs() < 1e-9 && d.cos() > 0.0, "yaw differs by {d}");
        }
    }
    assert!(
        n_reach >= 6 * 6,
        "only {n_reach} reachable target/base pairs"
    );
    // the same world target is out of reach of a base moved 10 m away
    let t = ts[0];
    let mut far = origin
        .clone()
        .with_base(Isometry3::translation(10.0, 10.0, 0.0));
    if origin.reachable(&t) {
        assert!(!far.reachable(&t));
    }
}

#[test]
fn planned_transfers_and_the_keep_out_move_with_the_base() {
    let mut origin = HeapRig::heap().unwrap();
    let p = MotionParams::default();
    let a = Isometry3::from_parts(Translation3::new(5.5, 0.0, 1.0), down(0.0));
    let c = Isometry3::from_parts(Translation3::new(0.0, 5.5, 1.2), down(1.2));
    let q_a = origin.ik(&a, None).expect("start reachable");
    origin.q.clone_from(&q_a);
    let m0 = origin
        .plan(&transfer_waypoints(&a, &c, &p), &p)
        .expect("transfer at the origin");
    // into the cabin: clear of IK, not of the keep-out
    let start = Isometry3::from_parts(Translation3::new(3.0, 0.0, 0.5), down(0.0));
    let cabin = Isometry3::from_parts(Translation3::new(2.0, 0.0, 0.5), down(0.0));
    let q_start = origin.ik(&start, None).expect("stroke start reachable");
    for b in bases() {
        let mut moved = origin.clone().with_base(b);
        moved.q.clone_from(&q_a);
        let (wa, wc) = (b * a, b * c);
        let w1 = moved.transfer_waypoints(&wa, &wc, &p);
        let w0 = transfer_waypoints(&a, &c, &p);
        assert_eq!(w0.len(), w1.len());
        for (x, y) in w0.iter().zip(&w1) {
            assert!(pose_err(&(b * x), y) < 1e-9, "waypoint at base {b:?}");
        }
        let m1 = moved.plan(&w1, &p).expect("the moved transfer plans");
        // the spline's end tangents are the world's vertical (the lift off the ground), so
        // only a level base gives the origin's path moved
        if (b.rotation * Vector3::z()).z > 1.0 - 1e-12 {
            assert_eq!(m0.q.len(), m1.q.len());
            for ((x, y), t0) in m0.q.iter().zip(&m1.q).zip(&m0.tcp) {
                // the IK's redundancy may settle differently within its tolerance: the
                // joints reach the same TCP
                moved.q.clone_from(y);
                let t1 = moved.tcp_pose().unwrap();
                assert!(pose_err(&(b * t0), &t1) < 1e-6, "base {b:?}");
                assert!(q_err(x, y) < 1e-9, "joints differ by {}", q_err(x, y));
            }
            assert!((m0.length - m1.length).abs() < 1e-9);
        }
        // the stroke into the cabin fails at the keep-out at every base; the stroke from
        // the cabin outwards (clear at the origin) stays clear
        moved.q.clone_from(&q_start);
        let err = moved
            .check(linear_path(&(b * start), &(b * cabin), 4.0), &p)
            .unwrap_err();
        assert!(err.reason.contains("keep-out"), "{err:?}");
        let out = Isometry3::from_parts(Translation3::new(4.0, 0.0, 0.5), down(0.0));
        moved
            .check(linear_path(&(b * start), &(b * out), 4.0), &p)
            .expect("outwards stays clear");
    }
    // a world target next to the origin's cabin is no keep-out for a base 6 m away (it is
    // 4 m in front of that cabin)
    let mut far = origin
        .clone()
        .with_base(Isometry3::translation(-6.0, 0.0, 0.0));
    far.q = far
        .ik(
            &Isometry3::from_parts(Translation3::new(-1.0, 0.0, 0.5), down(0.0)),
            None,
        )
        .expect("reachable from the far base");
    let stroke = linear_path(
        &Isometry3::from_parts(Translation3::new(-1.0, 0.0, 0.5), down(0.0)),
        &Isometry3::from_parts(Translation3::new(-2.0, 0.0, 0.5), down(0.0)),
        4.0,
    );
    far.check(stroke, &p).expect("no keep-out at the far base");
}

#[test]
fn the_self_filter_moves_with_the_base() {
    let mut origin = HeapRig::heap().unwrap();
    let q = origin
        .ik(
            &Isometry3::from_parts(Translation3::new(5.0, 1.0, 1.5), down(0.3)),
            None,
        )
        .unwrap();
    origin.q.clone_from(&q);
    let sf0 = origin.self_filter(0.1).unwrap();
    // points on the machine (along the yaw axis, the chassis) and around it
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let pts: Vec<Point3<f64>> = (0..4000)
        .map(|_| {
            Point3::new(
                rng.random_range(-4.0..7.0),
                rng.random_range(-4.0..4.0),
                rng.random_range(-0.5..4.5),
            )
        })
        .collect();
    let mask0 = sf0.keep_mask(&pts);
    let n_on = mask0.iter().filter(|k| !**k).count();
    assert!(n_on > 50, "only {n_on} points on the machine");
    for b in bases() {
        let mut moved = origin.clone().with_base(b);
        moved.q.clone_from(&q);
        let sf1 = moved.self_filter(0.1).unwrap();
        let wpts: Vec<Point3<f64>> = pts.iter().map(|p| b * p).collect();
        let mask1 = sf1.keep_mask(&wpts);
        let differ = mask0.iter().zip(&mask1).filter(|(x, y)| x != y).count();
        // a point exactly on a primitive's surface may flip by rounding: none expected
        assert_eq!(differ, 0, "base {b:?}");
        let kept = sf1.filter(&wpts);
        assert_eq!(kept.len(), pts.len() - n_on);
        // the kept points are the world points themselves
        assert!(kept.iter().all(|k| wpts.contains(k)));
    }
}

#[test]
fn the_park_move_and_its_checks_move_with_the_base() {
    let mut origin = HeapRig::heap().unwrap();
    let q_park = origin
        .ik(
            &Isometry3::from_parts(Translation3::new(4.5, 0.0, 3.0), down(0.0)),
            None,
        )
        .unwrap();
    let q_low = origin
        .ik(
            &Isometry3::from_parts(Translation3::new(5.5, 0.5, 0.8), down(0.2)),
            None,
        )
        .unwrap();
    // the straight joint-space line only (no boom-first, no via search)
    let rec = ParkRecovery {
        boom_raise: 0.0,
        via_search: false,
        ..ParkRecovery::to(q_park)
    };
    let p = MotionParams::default();
    let gripper = vec![
        Point3::origin(),
        Point3::new(-0.3, 0.3, 0.3),
        Point3::new(-0.3, -0.3, -0.3),
    ];
    // a mapped boulder beside the path (clear)
    let clear: Vec<Point3<f64>> = (0..20)
        .map(|k| Point3::new(6.5 + 0.02 * k as f64, -2.5, 0.5))
        .collect();
    let plan = |rig: &mut HeapRig, b: &Isometry3<f64>, obstacles: &[Point3<f64>]| {
        let obst: Vec<Point3<f64>> = obstacles.iter().map(|o| b * o).collect();
        let n = b.rotation * Vector3::z();
        let scene = ParkScene {
            gripper_tcp: &gripper,
            held_tcp: &[],
            obstacles: &obst,
            ground: (n, n.dot(&b.translation.vector)),
        };
        rig.q.clone_from(&q_low);
        park_path(rig, &rec, &p, &scene)
    };
    let id = Isometry3::identity();
    let m0 = plan(&mut origin, &id, &clear).expect("park clear at the origin");
    // ... and one in its way: points around the TCP half-way along the clear park move
    let mid = m0.tcp[m0.tcp.len() / 2].translation.vector;
    let blocking: Vec<Point3<f64>> = (0..20)
        .map(|k| Point3::from(mid + Vector3::new(0.02 * k as f64 - 0.2, 0.0, 0.0)))
        .collect();
    let f0 = plan(&mut origin, &id, &blocking).expect_err("blocked at the origin");
    // plus a base that puts the park move where the origin rig's keep-out cylinder stands
    // (a keep-out taken about the world origin would cut it)
    let mut bs = bases();
    bs.push(Isometry3::translation(-5.2, -0.4, 0.0));
    for b in bs {
        let mut moved = origin.clone().with_base(b);
        let m1 = plan(&mut moved, &b, &clear).expect("park clear at the moved base");
        assert_eq!(m0.q.len(), m1.q.len());
        for ((x, y), (t0, t1)) in m0.q.iter().zip(&m1.q).zip(m0.tcp.iter().zip(&m1.tcp)) {
            assert!(q_err(x, y) < 1e-12);
            assert!(pose_err(&(b * t0), t1) < 1e-9);
        }
        let f1 = plan(&mut moved, &b, &blocking).expect_err("blocked at the moved base");
        assert_eq!(f0.sample, f1.sample, "{} / {}", f0.reason, f1.reason);
    }
}

#[test]
fn a_park_move_into_the_cabin_keep_out_is_refused_at_every_base() {
    let mut origin = HeapRig::heap().unwrap();
    let at = |rig: &mut HeapRig, x: f64| {
        rig.ik(
            &Isometry3::from_parts(Translation3::new(x, 0.0, 0.5), down(0.0)),
            None,
        )
        .unwrap()
    };
    // a "park" configuration 2 m from the cabin axis, 0.5 m high: inside the keep-out
    let q_in = at(&mut origin, 2.0);
    let q_start = at(&mut origin, 3.0);
    let q_out = at(&mut origin, 4.0);
    let p = MotionParams::default();
    let scene = |b: &Isometry3<f64>| {
        let n = b.rotation * Vector3::z();
        (n, n.dot(&b.translation.vector))
    };
    for b in std::iter::once(Isometry3::identity()).chain(bases()) {
        let mut rig = origin.clone().with_base(b);
        let s = ParkScene {
            gripper_tcp: &[],
            held_tcp: &[],
            obstacles: &[],
            ground: scene(&b),
        };
        rig.q.clone_from(&q_start);
        let err = park_path(&mut rig, &ParkRecovery::to(q_in.clone()), &p, &s)
            .expect_err("into the keep-out");
        assert!(err.reason.contains("keep-out"), "base {b:?}: {err:?}");
        // outwards is clear
        rig.q.clone_from(&q_start);
        park_path(&mut rig, &ParkRecovery::to(q_out.clone()), &p, &s).expect("outwards");
    }
}
