//! Arms with series-elastic actuators: rigid-body dynamics from URDF, SEA plant, IK, inverse-dynamics baseline, MPC-tau, MPC-v_m, stiffness analysis
//!
//! Dissertation reference: chapter 3, §2.5.
//!
//! **Status: stub.** This crate is filled by its own issue; see `README.md`.
