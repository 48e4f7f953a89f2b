//! Set-up shared by the examples.

pub mod quarry;
