//! Grasp pose planning for a 2-jaw gripper on point clouds, collision-free at pick and at place, with force closure and the cost cascade
//!
//! Dissertation reference: §4.4, §5.2.
//!
//! **Status: stub.** This crate is filled by its own issue; see `README.md`.
