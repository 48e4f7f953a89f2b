//! Simulated construction site and the integration of all drystone crates into tower, relocate and wall missions
//!
//! Dissertation reference: chapters 4-7.
//!
//! **Status: stub.** This crate is filled by its own issue; see `README.md`.
