//! The scan of a held stone (the wall mission's spin scan, any scan while holding): the
//! gripper body and the self-filter follow the jaws to the angle where the closing stopped
//! (`GripperBody::set_jaw_angle`, as `Ctx::try_grasp` does), so the filter takes the pads
//! and a thin margin, not the space the open jaws would sweep.

mod support;

use mission_sim::grasping::{close_jaws_coupled, jaw_faces};
use mission_sim::heap_motion::GripperBody;
use mission_sim::mesh::Mesh;
use mission_sim::sensors::{corner_bounds, inside_corners};
use mission_sim::site::StoneId;
use mission_sim::stones::Stone;

use nalgebra::{Point3, UnitQuaternion, Vector3};

/// Half extents of the held box in the TCP frame: 0.7 m along the tool axis, 1 m across the
/// closing axis (wider than the 0.7 m between the jaw pivots: the jaws stop on its edges
/// next to the palm, turned about 17°, and its side faces stay open to the rays), 0.6 m
/// along the hinges.
const HALF: [f64; 3] = [0.35, 0.5, 0.3];
/// Its centre on the tool axis, TCP frame (its top face 0.5 m below the palm).
const CENTRE_X: f64 = -0.35;

/// Distance of `p` (TCP frame) to the surface of the held box.
fn off_box(p: &Point3<f64>) -> f64 {
    let q = [p.x - CENTRE_X, p.y, p.z];
    let d: Vec<f64> = (0..3).map(|k| q[k].abs() - HALF[k]).collect();
    let outside = Vector3::new(d[0].max(0.0), d[1].max(0.0), d[2].max(0.0)).norm();
    outside + d.iter().cloned().fold(f64::MIN, f64::max).min(0.0).abs()
}

#[test]
fn a_held_box_keeps_its_points_between_the_jaws_and_loses_only_the_pads() {
    let site = support::terrain_site(14.0, 3);
    let (mut world, mut robot) =
        mission_sim::field::setup_heap(site, &Point3::new(5.0, 0.0, 3.0), 100, 1, 7).unwrap();
    let tcp = robot.rig.tcp_pose().unwrap();
    let stone = Stone::from_mesh(
        Mesh::cuboid(Vector3::new(HALF[0], HALF[1], HALF[2])),
        2700.0,
    )
    .unwrap();
    let t_tcp_stone = nalgebra::Translation3::new(CENTRE_X, 0.0, 0.0);
    support::carry_stone(&mut world, &tcp, &stone, &(tcp * t_tcp_stone));
    assert_eq!(world.carried.map(|c| c.0), Some(StoneId(0)));

    // close the linked jaws from fully open onto the box, as the pick does
    let open = robot.gripper.params().max_opening_angle;
    let jaws = jaw_faces(&robot.gripper, open, &world.slip);
    let closing = close_jaws_coupled(&world.site, &tcp, &jaws, &world.slip).unwrap();
    assert!(closing.contacts.iter().all(|c| c.is_some()), "{closing:?}");
    // the angle the actuator stopped at (the closing's 1° stages leave the faces within a
    // stage of the edges)
    let closed = open - closing.stage as f64 * jaws[0].angle_step;
    // the inner faces pass the box's edges at (0, ±0.5) at tan φ = 0.15 / 0.5
    let expect = (0.15f64 / 0.5).atan().to_degrees();
    assert!(
        (closed.to_degrees() - expect).abs() < 2.5,
        "{} deg",
        closed.to_degrees()
    );
    // spin scans of one seed (the stone turned about the tool axis in front of the cabin,
    // as the wall mission's spin scan does): raw (no box filter) and at the closed angle
    let mut scan = |world: &mut mission_sim::field::World, theta: f64, margin: f64| {
        world
            .gripper_body
            .set_jaw_angle(&mut world.site, theta)
            .unwrap();
        world.gripper_body.filter_margin = margin;
        robot.scans = 0;
        let mut out = Vec::new();
        for k in -3..=3 {
            let pose = tcp * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), k as f64 * 0.5);
            robot.rig.q = robot.rig.ik(&pose, None).unwrap();
            world
                .site
                .set_stone_pose(StoneId(0), &(pose * t_tcp_stone))
                .unwrap();
            let focus = Some((Point3::from(pose.translation.vector), 1.6));
            let inv = pose.inverse();
            out.extend(
                robot
                    .cabin_scan(world, focus)
                    .unwrap()
                    .iter()
                    .map(|p| inv * p),
            );
        }
        (out, world.gripper_body.boxes.clone())
    };
    let m = GripperBody::DEFAULT_FILTER_MARGIN;
    let (raw, closed_boxes) = scan(&mut world, closed, -1e3);
    let (kept, _) = scan(&mut world, closed, m);
    let on_stone = |p: &&Point3<f64>| off_box(p) < 0.05;
    let stone_raw: Vec<_> = raw.iter().filter(on_stone).collect();
    let stone_kept = kept.iter().filter(on_stone).count();
    assert!(
        stone_raw.len() > 300,
        "the box was seen: {}",
        stone_raw.len()
    );

    // no point of the filtered scan lies on a pad or the palm (or within the margin)
    let in_gripper =
        |p: &Point3<f64>, margin: f64| closed_boxes.iter().any(|c| inside_corners(p, c, margin));
    assert!(kept.iter().all(|p| !in_gripper(p, m)));
    // every stone point of the raw scan that is not within the margin of a pad is kept, in
    // particular the side faces, which lie between the jaws' outer faces
    let must_keep: Vec<_> = stone_raw.iter().filter(|p| !in_gripper(p, m)).collect();
    assert_eq!(
        stone_kept,
        must_keep.len(),
        "kept {stone_kept} of {}",
        must_keep.len()
    );
    let beside_pads = must_keep
        .iter()
        .filter(|p| p.y.abs() > HALF[1] - 0.02)
        .count();
    assert!(beside_pads > 50, "side-face points kept: {beside_pads}");
    // what is lost lies at the edges the pads touch (within 0.15 m of them, under the pads'
    // 0.2 m half width and the margin)
    let lost: Vec<_> = stone_raw.iter().filter(|p| in_gripper(p, m)).collect();
    assert!(
        lost.iter()
            .all(|p| p.x > -0.15 && p.y.abs() > HALF[1] - 0.15 && p.z.abs() < 0.2 + m + 0.01),
        "{lost:?}"
    );
    // session 14's filter (the open jaws' axis-aligned bounds, 8 cm margin) took far more
    let open_bounds: Vec<_> = robot
        .gripper
        .bodies(open)
        .iter()
        .map(|b| corner_bounds(&b.vertices()))
        .collect();
    let lost_before = stone_raw
        .iter()
        .filter(|p| {
            open_bounds
                .iter()
                .any(|(lo, hi)| (0..3).all(|k| p[k] >= lo[k] - 0.08 && p[k] <= hi[k] + 0.08))
        })
        .count();
    assert!(
        lost_before > 5 * lost.len().max(1),
        "session 14 lost {lost_before}, now {} of {}",
        lost.len(),
        stone_raw.len()
    );
    eprintln!(
        "held box: {} stone points raw, {} kept at the closed angle ({:.1} deg); the open \
         bounds would lose {lost_before}",
        stone_raw.len(),
        stone_kept,
        closed.to_degrees(),
    );
    let _ = stone_kept;
    // the release opens the jaws again
    world.release().unwrap();
    assert_eq!(world.gripper_body.jaw_angle, Some(open));
}
