//! Simulated construction site for the drystone missions (dissertation chapters 4–7).
//!
//! So far this crate provides the simulation foundations:
//!
//! - [`mesh`]: closed triangle meshes with exact mass properties, topology checks, PLY/OBJ I/O;
//! - [`stones`]: the seeded generator of irregular, non-convex stones and the committed
//!   fixture sets under `fixtures/stones/` (`cargo run -p mission-sim --bin gen-stones`);
//! - [`site`]: seeded rough terrain and stones as rapier rigid bodies (convex decomposition
//!   colliders, exact mass properties), stepping, settled check, raycasts, as-built export.
//!
//! Not yet here (see `README.md`): the gripper in physics with slip detection, sensors,
//! HEAP in the loop, port adapters and the missions.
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
pub mod convert;
pub mod error;
pub mod grasping;
pub mod heap_motion;
pub mod mesh;
pub mod progress;
pub mod report;
pub mod sensors;
pub mod site;
pub mod stones;

pub use error::{Result, SimError};
