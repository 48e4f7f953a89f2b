//! Simulated construction site for the drystone missions (dissertation chapters 4–7).
//!
//! So far this crate provides the simulation foundations:
//!
//! - [`mesh`]: closed triangle meshes with exact mass properties, topology checks, PLY/OBJ I/O;
//! - [`stones`]: the seeded generator of irregular, non-convex stones and the committed
//!   fixture sets under `fixtures/stones/` (`cargo run -p mission-sim --bin gen-stones`).
//!
//! ```
//! use mission_sim::stones::{generate, StoneParams};
//! let stone = generate(&StoneParams { mass_kg: 800.0, ..Default::default() }, 42).unwrap();
//! assert!(stone.convexity().unwrap() < 1.0); // not convex
//! println!("{} triangles, extents {:?}", stone.mesh.triangles.len(), stone.principal_extents);
//! ```
#![warn(missing_docs)]

pub mod convert;
pub mod error;
pub mod mesh;
pub mod site;
pub mod stones;

pub use error::{Result, SimError};
