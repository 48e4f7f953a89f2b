//! Set-ups for the examples and tests that run one part of the mission on its own (the
//! flip harness, the zone-clearing test): HEAP mapped on a settled site, and a stone the
//! robot knows by its true mesh.

use drystone_planner::mesh::StoneMesh;
use drystone_planner::wall::WallStone;
use grasp2jaw::ObjectModel;
use mission_sim::field::{DENSITY, Robot, World, sample_surface, setup_heap};
use mission_sim::site::{Site, StillParams, StoneId};
use mission_sim::stones::{Stone, StoneParams, generate};
use nalgebra::{Isometry3, Point3, Translation3};

use crate::{InventoryStone, MissionError, WallMissionConfig};

/// The mission's site of `seed` with one generated stone of `mass_kg` (stone seed
/// `seed` × 7919) laid at (`at`, yaw `yaw`) and settled (at most 900 steps): the set-up of
/// the tests that run one part of the mission on one stone.
///
/// # Errors
/// The site, the stone or the laying failed.
pub fn lone_stone_site(
    cfg: &WallMissionConfig,
    seed: u64,
    mass_kg: f64,
    at: [f64; 2],
    yaw: f64,
) -> Result<(Site, Stone), MissionError> {
    let mut site = Site::new(cfg.site_params(seed))?;
    let stone = generate(
        &StoneParams {
            mass_kg,
            ..Default::default()
        },
        seed.wrapping_mul(7919),
    )?;
    site.lay_stone("s00", &stone, at[0], at[1], yaw)?;
    site.settle_still(&StillParams {
        max_steps: 900,
        ..Default::default()
    });
    Ok((site, stone))
}

/// HEAP on `site` (already settled) as the mission sets it up: the arm parked with the
/// gripper up in front of the cabin, `cfg`'s grasp samples, attempts and pick rules, and
/// the park recovery when `cfg.park_recovery`. No map yet.
///
/// # Errors
/// HEAP's set-up failed.
pub fn parked_heap(
    cfg: &WallMissionConfig,
    site: Site,
    seed: u64,
) -> Result<(World, Robot), MissionError> {
    let (world, mut robot) = setup_heap(
        site,
        &Point3::new(4.5, 0.0, 3.0),
        cfg.grasp_samples,
        cfg.max_grasp_attempts,
        seed,
    )?;
    robot.pick_rules = cfg.pick_rules.clone();
    if cfg.park_recovery {
        robot.motion.recovery = cfg.park_recovery_to(robot.rig.q.clone());
    }
    Ok((world, robot))
}

/// [`parked_heap`] with its map from a swing scan (`robot.map`).
///
/// # Errors
/// HEAP's set-up or the swing scan failed.
pub fn mapped_heap(
    cfg: &WallMissionConfig,
    site: Site,
    seed: u64,
) -> Result<(World, Robot), MissionError> {
    let (mut world, mut robot) = parked_heap(cfg, site, seed)?;
    let (map, _, _) = robot.swing_map(&mut world, cfg.swing_step)?;
    robot.map = map;
    Ok((world, robot))
}

/// The true pose of site stone `id` in the frame of its mesh about the CoM (`com`: the
/// generated stone's CoM in its own frame).
///
/// # Errors
/// `id` is not a stone of the site.
pub fn true_pose(
    world: &World,
    id: StoneId,
    com: &Point3<f64>,
) -> Result<Isometry3<f64>, MissionError> {
    Ok(world.site.stone_pose(id)? * Translation3::from(com.coords))
}

/// The one-stone set-up of the tests of a pick, a grasp check or a flip on their own.
pub struct LoneStone {
    /// The world: the site of [`lone_stone_site`].
    pub world: World,
    /// HEAP with its swing map ([`mapped_heap`]).
    pub robot: Robot,
    /// The generated stone.
    pub stone: Stone,
    /// Its true pose about its CoM ([`true_pose`]).
    pub t0: Isometry3<f64>,
    /// The robot's entry for it, known by its true mesh at `t0` ([`known_stone`] "s00").
    pub inv: InventoryStone,
}

/// A 600 kg stone laid in `cfg`'s flipping zone at yaw 0.4 rad on the site of `seed`
/// ([`lone_stone_site`]), HEAP mapped beside it ([`mapped_heap`]), and the stone known by its
/// true mesh at its true pose.
///
/// # Errors
/// Any step of the set-up failed.
pub fn lone_known_stone(cfg: &WallMissionConfig, seed: u64) -> Result<LoneStone, MissionError> {
    let (site, stone) = lone_stone_site(cfg, seed, 600.0, cfg.flip_zone, 0.4)?;
    let (world, robot) = mapped_heap(cfg, site, seed)?;
    let t0 = true_pose(&world, StoneId(0), &stone.mass.com)?;
    let inv = known_stone("s00", &stone, t0, seed, false)?;
    Ok(LoneStone {
        world,
        robot,
        stone,
        t0,
        inv,
    })
}

/// An inventory entry (id 0, record 0) of `stone` known by its true mesh about its CoM at
/// `t_map_model` (see [`true_pose`]): samples and models at 4 cm. `truth_trace` also stores
/// the truth's model frame (`InventoryStone::truth_stone_model`, used only by traces).
///
/// # Errors
/// The planner or the grasp planner rejects the mesh.
pub fn known_stone(
    name: &str,
    stone: &Stone,
    t_map_model: Isometry3<f64>,
    seed: u64,
    truth_trace: bool,
) -> Result<InventoryStone, MissionError> {
    let bad = |e: String| MissionError::Stage {
        stage: "harness",
        reason: e,
    };
    let com = stone.mass.com.coords;
    let mut mesh = stone.mesh.clone();
    mesh.map_vertices(|p| p - com);
    let planner_mesh = StoneMesh::new(mesh.vertices.clone(), mesh.triangles.clone())
        .map_err(|e| bad(e.to_string()))?;
    let wall_stone =
        WallStone::new(name, &planner_mesh, DENSITY).map_err(|e| bad(e.to_string()))?;
    let object = ObjectModel::new(mesh.vertices.clone(), mesh.triangles.clone(), 0.04, seed)
        .map_err(|e| bad(e.to_string()))?;
    Ok(InventoryStone {
        id: 0,
        samples: sample_surface(&mesh, 0.04),
        mesh,
        t_map_model,
        mass: stone.mass.mass,
        wall_stone,
        object,
        record: 0,
        truth_stone_model: truth_trace.then(|| Isometry3::from(Translation3::from(com))),
        measured: Vec::new(),
        gripper_boxes_model: Vec::new(),
    })
}
