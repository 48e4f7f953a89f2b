//! Where the next stone goes: tower pose search (physics) and double-faced dry-stone wall
//! planner (geometry + physics), after chapters 6 and 7 of Wermelinger (ETH 2021).
//!
//! Modules:
//! - [`mesh`]: stone meshes — cleaning, watertightness, mass properties, principal frame;
//! - [`faces`]: face partition by Variational Shape Approximation, face adjacency, edges;
//! - [`support`]: support polygons from contact points (PCA plane, 2-D hull, area, normal);
//! - [`equilibrium`]: rigid-block limit analysis (friction cones, Clarabel SOCP) and a
//!   stability margin;
//! - [`tower`]: the tower pose search of §6.3 in rapier;
//! - [`wall`]: the double-faced wall planner of §7.2.3 (ground map, rim path, keypoints,
//!   descriptor matching, heuristics, rapier settling, equilibrium margin).
//!
//! ```
//! use drystone_planner::mesh::{StoneMesh, principal_frame};
//! use nalgebra::Vector3;
//! let m = StoneMesh::cuboid(Vector3::new(0.3, 0.2, 0.1));
//! let p = m.mass_properties(2700.0).unwrap();
//! assert!((p.mass - 0.006 * 2700.0).abs() < 1e-9);
//! let f = principal_frame(&p);
//! assert!(f.translation.vector.norm() < 1e-12);
//! ```
#![warn(missing_docs)]

mod convert;
pub mod equilibrium;
pub mod error;
pub mod faces;
pub mod mesh;
pub(crate) mod physics;
pub mod support;
pub mod tower;
pub mod wall;

pub use error::{PlannerError, Result};
