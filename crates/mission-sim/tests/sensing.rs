//! Sensors see the stones' exact meshes, not their convex dynamics colliders: a U-shaped
//! stone (a channel along y, open at the top and at both ends) simulated with one convex
//! hull is scanned by a LiDAR, the drone and straight rays, and no return lies in the part
//! of the hull the channel leaves empty.

use mission_sim::mesh::Mesh;
use mission_sim::sensors::{ExternalCloudParams, LidarModel, SweepLimits, external_cloud, sweep};
use mission_sim::site::{
    Decomposition, HitTarget, Site, SiteParams, StoneId, TerrainParams, stone_shape,
};
use mission_sim::stones::{GNEISS_DENSITY, Stone};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rapier3d_f64::parry::math::{Pose, Vector};
use rapier3d_f64::prelude::Ray;

/// Half length of the prism along y, m.
const HALF_Y: f64 = 0.5;
/// Channel: |x| < 0.2, floor at z = 0.25, posts up to z = 0.6 (outer |x| < 0.5).
const NOTCH_X: f64 = 0.2;
const FLOOR_Z: f64 = 0.25;
const TOP_Z: f64 = 0.6;

/// The U profile in (x, z), counter-clockwise, and a triangulation of it.
fn u_profile() -> (Vec<[f64; 2]>, Vec<[usize; 3]>) {
    let ring = vec![
        [-0.5, 0.0],         // 0 A
        [0.5, 0.0],          // 1 B
        [0.5, FLOOR_Z],      // 2 C
        [0.5, TOP_Z],        // 3 G
        [NOTCH_X, TOP_Z],    // 4 H
        [NOTCH_X, FLOOR_Z],  // 5 D
        [-NOTCH_X, FLOOR_Z], // 6 E
        [-NOTCH_X, TOP_Z],   // 7 I
        [-0.5, TOP_Z],       // 8 J
        [-0.5, FLOOR_Z],     // 9 F
    ];
    // base slab fanned from A, then the two posts
    let tris = vec![
        [0, 1, 2],
        [0, 2, 5],
        [0, 5, 6],
        [0, 6, 9],
        [5, 2, 3],
        [5, 3, 4],
        [9, 6, 7],
        [9, 7, 8],
    ];
    (ring, tris)
}

/// The U profile extruded over y ∈ [−HALF_Y, HALF_Y] as a closed outward mesh, in world
/// coordinates (x, y, z) = (u, y, v); returned with its centre of mass.
fn u_stone() -> (Stone, Point3<f64>) {
    let (ring, caps) = u_profile();
    let n = ring.len();
    let mut vertices = Vec::new();
    for y in [-HALF_Y, HALF_Y] {
        for p in &ring {
            vertices.push(Point3::new(p[0], y, p[1]));
        }
    }
    let mut triangles = Vec::new();
    for c in &caps {
        triangles.push([c[0] as u32, c[2] as u32, c[1] as u32]);
        triangles.push([(c[0] + n) as u32, (c[1] + n) as u32, (c[2] + n) as u32]);
    }
    for i in 0..n {
        let j = (i + 1) % n;
        let (a, b, c, d) = (i as u32, j as u32, (j + n) as u32, (i + n) as u32);
        triangles.push([a, b, c]);
        triangles.push([a, c, d]);
    }
    let mut mesh = Mesh::new(vertices, triangles).unwrap();
    if mesh.signed_volume() < 0.0 {
        for t in &mut mesh.triangles {
            t.swap(1, 2);
        }
    }
    assert!(mesh.topology().is_closed_oriented_manifold());
    let com = mesh.mass_properties(GNEISS_DENSITY).unwrap().com;
    mesh.map_vertices(|p| p - com.coords);
    (Stone::from_mesh(mesh, GNEISS_DENSITY).unwrap(), com)
}

fn flat_site() -> Site {
    Site::new(SiteParams {
        terrain: TerrainParams {
            size_x: 8.0,
            size_y: 8.0,
            amplitude: 0.0,
            roughness: 0.0,
            ..Default::default()
        },
        decomposition: Decomposition::ConvexHull,
        ..Default::default()
    })
    .unwrap()
}

/// Inside the convex hull but in the empty channel (1 cm margins), in the U's own frame.
fn in_excess(p: &Point3<f64>) -> bool {
    p.x.abs() < NOTCH_X - 0.01
        && p.z > FLOOR_Z + 0.01
        && p.z < TOP_Z + 0.01
        && p.y.abs() < HALF_Y + 0.01
}

fn on_floor(p: &Point3<f64>) -> bool {
    p.x.abs() < NOTCH_X - 0.01 && (p.z - FLOOR_Z).abs() < 0.003 && p.y.abs() < HALF_Y
}

fn exact_lidar() -> LidarModel {
    LidarModel {
        range_sigma: 0.0,
        dropout: 0.0,
        ..LidarModel::vlp16()
    }
}

/// Scans the U at `t_world_u` (pose of the profile frame) with a LiDAR looking down the
/// channel and the nadir drone; returns (points in the excess, points on the floor), both
/// in the U's frame.
fn scan_counts(site: &Site, t_world_u: &Isometry3<f64>) -> (usize, usize) {
    let lidar_pose = t_world_u
        * Isometry3::from_parts(
            Translation3::new(0.0, -2.0, 0.45),
            UnitQuaternion::identity(),
        );
    let scan = sweep(
        site,
        &exact_lidar(),
        &lidar_pose,
        &SweepLimits::default(),
        3,
    )
    .unwrap();
    let drone = ExternalCloudParams {
        centre: [t_world_u.translation.x, t_world_u.translation.y],
        size: 2.0,
        spacing: 0.02,
        max_off_nadir: 0.0,
        range_sigma: 0.0,
        frame_offset: ([0.0; 3], 0.0),
        ..Default::default()
    };
    let cloud = external_cloud(site, &drone, 4).unwrap();
    let inv = t_world_u.inverse();
    let local: Vec<Point3<f64>> = scan.points.iter().chain(&cloud).map(|p| inv * p).collect();
    (
        local.iter().filter(|p| in_excess(p)).count(),
        local.iter().filter(|p| on_floor(p)).count(),
    )
}

#[test]
fn sensors_see_the_concavity_that_the_dynamics_hull_fills() {
    let (stone, com) = u_stone();
    // the dynamics collider is the hull: a ray down the channel stops at its top, z = 0.6
    let (hull, parts) = stone_shape(&stone.mesh, Decomposition::ConvexHull).unwrap();
    assert_eq!(parts, 1);
    let ray = Ray::new(
        Vector::new(0.0, 0.0, 5.0 - com.z),
        Vector::new(0.0, 0.0, -1.0),
    );
    let toi = hull
        .cast_ray(&Pose::IDENTITY, &ray, 10.0, true)
        .expect("the hull is hit");
    assert!(
        ((5.0 - toi) - TOP_Z).abs() < 1e-6,
        "hull top at {}",
        5.0 - toi
    );

    let mut site = flat_site();
    let t0 = Isometry3::translation(com.x, com.y, com.z + 0.001);
    let id = site.add_stone("u", &stone, &t0).unwrap();
    assert_eq!(site.stones()[id.0].convex_parts, 1);
    // the same ray through the site reaches the channel floor
    let hit = site
        .raycast(&Point3::new(0.0, 0.0, 5.0), &-Vector3::z(), 10.0)
        .unwrap()
        .unwrap();
    assert_eq!(hit.target, HitTarget::Stone(StoneId(0)));
    assert!(
        (hit.point.z - (FLOOR_Z + 0.001)).abs() < 1e-6,
        "{}",
        hit.point.z
    );
    assert!(hit.normal.z > 0.99, "{:?}", hit.normal);
    // the solids-only cast (jaws, truth rays) sees the same surface
    let solid = site
        .raycast_solids(&Point3::new(0.05, 0.1, 5.0), &-Vector3::z(), 10.0)
        .unwrap()
        .unwrap();
    assert!((solid.point.z - (FLOOR_Z + 0.001)).abs() < 1e-6);

    let u0 = Isometry3::translation(0.0, 0.0, 0.001);
    let (excess, floor) = scan_counts(&site, &u0);
    assert_eq!(excess, 0, "returns inside the hull's excess region");
    assert!(floor > 100, "only {floor} returns on the channel floor");

    // the sensing mesh follows the body: turn and move the stone, scan again
    let turn = Isometry3::from_parts(
        Translation3::new(1.5, -0.7, 0.001),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.6),
    );
    site.set_stone_pose(id, &(turn * Isometry3::translation(com.x, com.y, com.z)))
        .unwrap();
    let (excess, floor) = scan_counts(&site, &turn);
    assert_eq!(excess, 0, "after the move");
    assert!(floor > 100, "after the move: {floor}");
    // and a carried (kinematic, re-inserted) stone keeps it
    site.set_stone_carried(id, true).unwrap();
    let (excess, floor) = scan_counts(&site, &turn);
    assert_eq!(excess, 0, "carried");
    assert!(floor > 100, "carried: {floor}");
}
