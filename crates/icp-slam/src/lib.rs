//! ICP, scan-pair assembly, submap matching, pose-graph SLAM and EKF + ICP localization
//! for LiDARs (dissertation §2.3.1, §4.3.2, §5.2.1, §7.2.2).
//!
//! ```
//! use icp_slam::{IcpConfig, Target, register};
//! use nalgebra::{Isometry3, Point3, Vector3};
//! // three orthogonal planes (a room corner): fully constrained
//! let mut pts = Vec::new();
//! for i in 0..30 {
//!     for j in 0..30 {
//!         let (a, b) = (i as f64 * 0.05, j as f64 * 0.05);
//!         pts.push(Point3::new(a, b, 0.0));
//!         pts.push(Point3::new(a, 0.0, b));
//!         pts.push(Point3::new(0.0, a, b));
//!     }
//! }
//! let truth = Isometry3::new(Vector3::new(0.05, -0.03, 0.02), Vector3::new(0.0, 0.0, 0.05));
//! let source: Vec<_> = pts.iter().map(|p| truth.inverse() * p).collect();
//! let target = Target::new(pts, 10).unwrap();
//! let r = register(&source, &target, &Isometry3::identity(), &IcpConfig::default()).unwrap();
//! assert!(r.converged());
//! assert!((r.transform.translation.vector - truth.translation.vector).norm() < 1e-3);
//! ```
#![warn(missing_docs)]

pub mod assembly;
pub mod cloud;
#[cfg(feature = "sim")]
mod convert;
pub mod error;
pub mod icp;
pub mod localization;
pub mod mapper;
pub mod pose_graph;
pub mod se3;
#[cfg(feature = "sim")]
pub mod sim;
pub mod synthetic;
pub mod trajectory;

pub use assembly::{AssembledScan, Lidar, Scan, SelfFilter, assemble_pair};
pub use cloud::{
    NnGrid, PointTree, crop_cylinder, density_cap, estimate_normals, estimate_planes,
    random_downsample, remove_sphere, voxel_downsample, voxel_subsample, voxel_subsample_indices,
};
pub use error::{IcpError, Result};
pub use icp::{
    IcpConfig, IcpMethod, IcpResult, IcpStatus, RobustKernel, Target, register, register_best,
};
pub use localization::{Correction, EkfConfig, Localizer, LocalizerConfig, OdometryEkf};
pub use mapper::{Mapper, MapperConfig, MapperUpdate};
pub use pose_graph::{Edge, GraphConfig, OptimizeReport, PoseGraph};
pub use trajectory::{StampedPose, ate_rmse, interpolate, read_tum, rpe_trans_pct, write_tum};
