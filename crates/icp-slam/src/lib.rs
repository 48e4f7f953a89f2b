//! ICP, scan-pair assembly, submap matching, pose-graph SLAM and EKF + ICP localization for LiDARs
//!
//! Dissertation reference: §2.3.1, §4.3.2, §5.2.1, §7.2.2.
//!
//! **Status: stub.** This crate is filled by its own issue; see `README.md`.
