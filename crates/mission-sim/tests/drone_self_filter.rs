//! Session 17: the drone cloud held the gripper. The mapping swing left the gripper body
//! (a sensor body the drone's rays hit) where the last swing scan posed it, behind the
//! cabin, while the joints went back to the park pose; the drone survey then saw the
//! gripper there and `merge_external` put those points into the map, where the park move's
//! checks met them (wall mission, session 16: park moves refused by mapped points 3.5 m up).
//! Now the swing poses the gripper body at the restored joints, and the registered drone
//! points on the robot (self-filter and gripper boxes at the survey's joints) are left out.

mod support;

use mission_sim::field::{DRONE_SELF_MARGIN, Robot, World, setup_heap};
use mission_sim::sensors::{ExternalCloudParams, external_cloud, remove_inside_boxes};

use nalgebra::{Isometry3, Point3};

/// Map points inside the gripper boxes (+ `margin`) with the TCP at `tcp`.
fn on_gripper(world: &World, map: &[Point3<f64>], tcp: &Isometry3<f64>, margin: f64) -> usize {
    let boxes: Vec<_> = world
        .gripper_body
        .boxes
        .iter()
        .map(|b| (*tcp, *b))
        .collect();
    map.len() - remove_inside_boxes(map, &boxes, margin).len()
}

/// HEAP parked as in the wall mission, the mapping swing done (12 yaws), the drone cloud
/// taken; returns the site, robot, drone points, drone params and the last swing yaw's TCP.
fn surveyed() -> (
    World,
    Robot,
    Vec<Point3<f64>>,
    ExternalCloudParams,
    Isometry3<f64>,
) {
    let site = support::terrain_site(16.0, 5);
    let (mut world, mut robot) =
        setup_heap(site, &Point3::new(4.5, 0.0, 3.0), 100, 1, 1).expect("heap");
    let step = 30f64.to_radians();
    let (map, _, n) = robot.swing_map(&mut world, step).expect("swing");
    robot.map = map;
    let q0 = robot.rig.q.clone();
    robot
        .rig
        .set_yaw(-std::f64::consts::PI + (n - 1) as f64 * step);
    let last = robot.rig.tcp_pose().expect("fk");
    robot.rig.q = q0;
    let p = ExternalCloudParams {
        spacing: 0.08,
        ..Default::default()
    };
    let drone = external_cloud(&world.site, &p, 7).expect("drone");
    (world, robot, drone, p, last)
}

#[test]
fn the_drone_cloud_merged_into_the_map_holds_no_point_of_the_robot() {
    let (world, mut robot, drone, p, last) = surveyed();
    let here = robot.rig.tcp_pose().expect("fk");
    // the drone sees the gripper where the joints are (the swing put the body back) ...
    let t = p.t_site_drone();
    let site_pts: Vec<Point3<f64>> = drone.iter().map(|q| t * q).collect();
    let seen_here = on_gripper(&world, &site_pts, &here, 0.05);
    assert!(
        seen_here > 20,
        "the drone sees {seen_here} gripper points at the park pose"
    );
    assert_eq!(
        on_gripper(&world, &site_pts, &last, 0.05),
        0,
        "the gripper body stayed at the last swing yaw"
    );
    // ... and no drone point of it reaches the map
    let note = robot
        .merge_external(Some(&world.gripper_body), &drone, &p, 3)
        .expect("registered");
    assert!(note.contains("on the gripper"), "{note}");
    let left = on_gripper(&world, &robot.map, &here, 0.05);
    assert_eq!(
        left, 0,
        "{left} map points on the gripper after the merge ({note})"
    );
    // the machine's own geometry: no map point inside heap-model's self-filter either
    let sf = robot.rig.self_filter(0.0).expect("self filter");
    let on_machine = robot.map.iter().filter(|q| sf.is_on_machine(q)).count();
    assert_eq!(on_machine, 0, "{on_machine} map points inside the machine");
    // the terrain around the robot is still merged
    assert!(robot.map.len() > drone.len() / 2, "map {}", robot.map.len());
}

#[test]
fn the_mapping_swing_keeps_no_point_where_the_gripper_swept() {
    let site = support::terrain_site(16.0, 5);
    let (mut world, mut robot) =
        setup_heap(site, &Point3::new(4.5, 0.0, 3.0), 100, 1, 1).expect("heap");
    let step = 30f64.to_radians();
    let (map, raw, n) = robot.swing_map(&mut world, step).expect("swing");
    assert!(raw > map.len() && !map.is_empty());
    let q0 = robot.rig.q.clone();
    for k in 0..n {
        robot.rig.set_yaw(-std::f64::consts::PI + k as f64 * step);
        let tcp = robot.rig.tcp_pose().expect("fk");
        let on = on_gripper(&world, &map, &tcp, 0.09);
        assert_eq!(on, 0, "yaw {k}: {on} map points on the gripper");
    }
    robot.rig.q = q0;
}

#[test]
fn merging_without_the_self_filter_puts_the_gripper_into_the_map() {
    let (world, mut robot, drone, p, _) = surveyed();
    let here = robot.rig.tcp_pose().expect("fk");
    robot
        .merge_external(None, &drone, &p, 3)
        .expect("registered");
    let left = on_gripper(&world, &robot.map, &here, DRONE_SELF_MARGIN);
    assert!(
        left > 10,
        "{left} map points on the gripper without the filter"
    );
}
