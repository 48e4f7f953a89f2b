//! Object reorientation: physically settled intermediate pose, reorientation grasp and flipping-zone sequence
//!
//! Dissertation reference: §5.3.
//!
//! **Status: stub.** This crate is filled by its own issue; see `README.md`.
