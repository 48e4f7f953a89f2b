//! Model of the HEAP walking excavator: kinematics, IK, reach, hydraulic cylinders, sensor mounts, self-filter, gripper geometry
//!
//! Dissertation reference: §4.2, §5.3.3, §5.4, §7.2.1; eqs. 2.7-2.13.
//!
//! **Status: stub.** This crate is filled by its own issue; see `README.md`.
