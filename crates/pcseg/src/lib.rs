//! Point-cloud processing: I/O, filters, normals, segmentation, features, segment-based registration, model detection, object inventory, surface reconstruction
//!
//! Dissertation reference: §2.3.4, §4.3.3-4.3.5, §6.2, §7.2.2.
//!
//! **Status: stub.** This crate is filled by its own issue; see `README.md`.
