//! Point-cloud processing for robotic handling of irregular objects: I/O, filters,
//! normals, segmentation, features, segment-based registration, model detection,
//! object inventory and surface reconstruction.
//!
//! Dissertation reference: §2.3.4, §4.3.3-4.3.5, §6.2, §7.2.2.
#![warn(missing_docs)]

pub mod cluster;
pub mod detection;
pub mod error;
pub mod features;
pub mod filters;
pub mod inventory;
pub mod io;
pub mod kdtree;
pub mod normals;
pub mod ransac;
pub mod recon;
pub mod registration;
pub mod segment;
pub mod types;

pub use error::{PcError, Result};
pub use kdtree::KdTree;
pub use types::{Mesh, PointCloud, bounding_box, centroid};
