//! Point-cloud processing for robotic handling of irregular objects: I/O, filters,
//! normals, segmentation, features, segment-based registration, model detection,
//! object inventory and surface reconstruction.
//!
//! Dissertation reference: §2.3.4, §4.3.3-4.3.5, §6.2, §7.2.2.
//!
//! Modules: [`io`] (PLY/PCD/XYZ clouds, PLY/OBJ/STL meshes, streaming PLY),
//! [`filters`] (voxel grid, crops, statistical outlier removal), [`normals`] (PCA
//! normals and curvature), [`ransac`], [`cluster`] (Euclidean and conditional
//! Euclidean clustering), [`segment`] (§4.3.3 map segmentation), [`features`] (ISS,
//! FPFH, SHOT, descriptor matching, geometric consistency grouping),
//! [`registration`] (§4.3.4 with the [`registration::Align`] ICP port),
//! [`detection`] (§6.2), [`inventory`] (§4.3.5), [`recon`] (watertight
//! reconstruction and mass properties), [`rectangle`] (§2.3.4 planar rectangles
//! of known size and the candidate manager).
//!
//! ```
//! use nalgebra::Point3;
//! use pcseg::segment::{segment, SegmentParams};
//! // a flat ground patch with one box-shaped "stone" on it
//! let mut pts = Vec::new();
//! for i in 0..60 {
//!     for j in 0..60 {
//!         pts.push(Point3::new(i as f64 * 0.05, j as f64 * 0.05, 0.0));
//!     }
//! }
//! for i in 0..12 {
//!     for j in 0..12 {
//!         for k in 0..12 {
//!             if i == 0 || i == 11 || j == 0 || j == 11 || k == 11 {
//!                 pts.push(Point3::new(1.0 + i as f64 * 0.04, 1.0 + j as f64 * 0.04, 0.12 + k as f64 * 0.04));
//!             }
//!         }
//!     }
//! }
//! let s = segment(&pts, &SegmentParams::default()).unwrap();
//! assert_eq!(s.segments.len(), 1);
//! assert!((s.segments[0].centroid.x - 1.22).abs() < 0.05);
//! ```
#![warn(missing_docs)]

pub mod cluster;
pub mod detection;
pub mod error;
pub mod features;
pub mod filters;
mod hash;
pub mod inventory;
pub mod io;
pub mod kdtree;
pub mod normals;
pub mod ransac;
pub mod recon;
pub mod rectangle;
pub mod registration;
pub mod segment;
pub mod types;

pub use error::{PcError, Result};
pub use kdtree::KdTree;
pub use types::{Mesh, PointCloud, bounding_box, centroid};
