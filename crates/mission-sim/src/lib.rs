//! Simulated construction site for the drystone missions (dissertation chapters 4–7).
//!
//! The simulation and the integration of the seven library crates:
//!
//! - [`mesh`]: closed triangle meshes with exact mass properties, topology checks, PLY/OBJ I/O;
//! - [`stones`]: the seeded generator of irregular, non-convex stones and the committed
//!   fixture sets under `fixtures/stones/` (`cargo run -p mission-sim --bin gen-stones`);
//! - [`site`]: seeded rough terrain and stones as rapier rigid bodies (convex decomposition
//!   colliders, exact mass properties), stepping, settled check, raycasts, as-built export.
//!
//! - [`sensors`]: VLP-16 sweeps (icp-slam's beam pattern) raycast in the site, cone-limited
//!   close-ups, a drone-like external cloud, the gripper box filter;
//! - [`heap_motion`]: heap-model IK along Hermite-spline TCP paths with keep-out and
//!   joint-jump checks, the kinematic gripper body;
//! - [`grasping`]: jaws closing on the true stone, friction-cone and load-margin check,
//!   seeded slip, load cell;
//! - [`adapters`]: icp-slam ICP as pcseg's `Align`, reorient's `GraspCheck`/`Reach` from
//!   grasp2jaw and heap-model;
//! - [`field`]: the robot in the loop shared by the missions (world, robot, pick-and-place
//!   skills with slip detection and regrasp, drone-cloud registration);
//! - [`report`]: `report.json` (schema in README), stage timers, elevation SVG;
//! - [`grasp_costs`]: the grasp-cost distributions (Fig. 4.10, Table 5.4) of a mission's plans;
//! - [`progress`]: terminal progress and the summary table;
//! - [`recover`]: the arm's joint-space move back to its park configuration after a failed
//!   transfer;
//! - [`walk`]: the walk check of the chassis footprint along a path against the map's cells
//!   above the ground, and the walk itself with odometry drift and the re-localisation by a
//!   swing scan (docs/s54-preset.md item 2; not used by a mission yet).
//!
//! The wall mission itself is `examples/wall_mission` (`cargo run --release -p wall_mission`).
//!
//! ```
//! use mission_sim::stones::{generate, StoneParams};
//! let stone = generate(&StoneParams { mass_kg: 800.0, ..Default::default() }, 42).unwrap();
//! assert!(stone.convexity().unwrap() < 1.0); // not convex
//! println!("{} triangles, extents {:?}", stone.mesh.triangles.len(), stone.principal_extents);
//!
//! use mission_sim::site::{Decomposition, SettleParams, Site, SiteParams, TerrainParams};
//! use nalgebra::{Isometry3, Point3, Vector3};
//! let mut site = Site::new(SiteParams {
//!     terrain: TerrainParams { size_x: 4.0, size_y: 4.0, ..Default::default() },
//!     decomposition: Decomposition::ConvexHull,
//!     ..Default::default()
//! }).unwrap();
//! let z = site.terrain().height_at(0.0, 0.0).unwrap() + 1.0;
//! let id = site.add_stone("s", &stone, &Isometry3::translation(0.0, 0.0, z)).unwrap();
//! let hit = site.raycast(&Point3::new(0.0, 0.0, 5.0), &-Vector3::z(), 10.0).unwrap().unwrap();
//! assert_eq!(hit.target, mission_sim::site::HitTarget::Stone(id));
//! let report = site.settle(&SettleParams::default());
//! assert!(report.settled);
//! ```
#![warn(missing_docs)]

pub mod adapters;
pub mod carry;
pub mod cli;
pub mod convert;
pub mod error;
pub mod field;
pub mod grasp_costs;
pub mod grasping;
pub mod heap_motion;
pub mod mesh;
pub mod progress;
pub mod recover;
pub mod report;
pub mod sensors;
pub mod site;
pub mod stones;
pub mod walk;

pub use error::{MoveError, Result, SimError};
