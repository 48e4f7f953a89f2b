//! Where the next stone goes: tower pose search (physics) and double-faced dry-stone wall planner (geometry + physics)
//!
//! Dissertation reference: chapters 6, 7.
//!
//! **Status: stub.** This crate is filled by its own issue; see `README.md`.
