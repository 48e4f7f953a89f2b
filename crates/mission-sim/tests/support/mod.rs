//! What several integration tests build the same way: a square rough-terrain site, the
//! fixture boulders, and a stone held at HEAP's TCP.
// each test file uses only some of these
#![allow(dead_code)]

use grasp2jaw::{
    CloudParams, GraspPlan, Gripper, ObjectModel, PlanRequest, PlannerParams, SiteInputs,
};
use mission_sim::field::{Robot, World, setup_heap};
use mission_sim::site::{
    Decomposition, SettleParams, Site, SiteParams, StillParams, StoneId, TerrainParams,
};
use mission_sim::stones::{ManifestEntry, Stone, fixtures_dir, load_set};

use nalgebra::{Isometry3, Point3, Translation3, Vector3};

/// A site of `size` × `size` m of the default rough terrain made with `seed`, no stones.
pub fn terrain_site(size: f64, seed: u64) -> Site {
    Site::new(SiteParams {
        terrain: TerrainParams {
            size_x: size,
            size_y: size,
            seed,
            ..Default::default()
        },
        ..Default::default()
    })
    .unwrap()
}

/// The fixture boulders (`fixtures/stones/boulders`) in manifest order.
pub fn boulders() -> Vec<(ManifestEntry, Stone)> {
    load_set(&fixtures_dir().join("boulders")).unwrap()
}

/// Fixture boulder 3 settled on gentle 6 m × 6 m terrain (seed 7, convex-hull dynamics):
/// the site, the stone, its id and its settled pose.
pub fn settled_boulder() -> (Site, Stone, StoneId, Isometry3<f64>) {
    let mut site = Site::new(SiteParams {
        terrain: TerrainParams {
            size_x: 6.0,
            size_y: 6.0,
            seed: 7,
            ..Default::default()
        },
        decomposition: Decomposition::ConvexHull,
        ..Default::default()
    })
    .unwrap();
    let stone = boulders().swap_remove(3).1;
    let id = site.lay_stone("b", &stone, 0.0, 0.0, 0.0).unwrap();
    site.settle(&SettleParams::default());
    let pose = site.stone_pose(id).unwrap();
    (site, stone, id, pose)
}

/// The grasp planner's plan for `object` picked and placed at the same `at`, with
/// `num_samples` surface samples and 5 cm voxels.
pub fn plan_in_place(
    gripper: &Gripper,
    object: &ObjectModel,
    at: SiteInputs,
    num_samples: usize,
) -> GraspPlan {
    let p = PlannerParams {
        num_samples,
        cloud: CloudParams {
            voxel_size: 0.05,
            ..CloudParams::default()
        },
        ..PlannerParams::default()
    };
    grasp2jaw::plan_grasps(
        gripper,
        &p,
        &PlanRequest {
            object,
            pick: at,
            place: at,
        },
    )
    .unwrap()
}

/// Adds `stone` at `t_world_stone` as the stone the gripper carries (kinematic, held at
/// the TCP pose `tcp`).
pub fn carry_stone(
    world: &mut World,
    tcp: &Isometry3<f64>,
    stone: &Stone,
    t_world_stone: &Isometry3<f64>,
) {
    let id = world
        .site
        .add_stone("carried", stone, t_world_stone)
        .unwrap();
    world.site.set_stone_carried(id, true).unwrap();
    world.carried = Some((id, tcp.inverse() * t_world_stone));
    world.site.refresh_queries();
}

/// Boulder 0 resting on the terrain at (5, 0); boulder 1 carried at the TCP beside it, at
/// (5, -1.6) and 5 cm above the resting stone's origin height. Returns the TCP pose too.
pub fn carried_beside_resting() -> (World, Robot, Isometry3<f64>) {
    let mut site = terrain_site(14.0, 3);
    let set = boulders();
    site.lay_stone("resting", &set[0].1, 5.0, 0.0, 0.0).unwrap();
    site.settle_still(&StillParams::default());
    let z0 = site.stone_pose(StoneId(0)).unwrap().translation.z;
    let (mut world, mut robot) = setup_heap(site, &Point3::new(5.0, -1.6, 3.0), 100, 1, 1).unwrap();
    let tcp = robot.rig.tcp_pose().unwrap();
    let t_world_stone =
        Isometry3::from_parts(Translation3::new(5.0, -1.6, z0 + 0.05), Default::default());
    carry_stone(&mut world, &tcp, &set[1].1, &t_world_stone);
    (world, robot, tcp)
}

/// Where the resting stone of [`carried_beside_resting`] (stone 0) is now.
pub fn resting_position(world: &World) -> Vector3<f64> {
    world
        .site
        .stone_pose(StoneId(0))
        .unwrap()
        .translation
        .vector
}
