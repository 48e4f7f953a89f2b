//! The crate's error type.

/// Everything that can go wrong in the planner: bad input, described precisely.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum PlannerError {
    /// A mesh is empty, has out-of-range indices, non-finite coordinates or is degenerate.
    #[error("invalid mesh ({what}): {reason}")]
    InvalidMesh {
        /// Which mesh (stone id or role).
        what: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A mesh is not closed (watertight), so it encloses no volume.
    #[error(
        "mesh {what} is not watertight: {open_edges} edges are not shared by exactly two triangles"
    )]
    NotWatertight {
        /// Which mesh.
        what: String,
        /// Number of boundary / non-manifold edges.
        open_edges: usize,
    },
    /// A configuration value is out of its valid range.
    #[error("invalid config: {field} = {value} ({reason})")]
    InvalidConfig {
        /// The field name.
        field: &'static str,
        /// Its value, printed.
        value: String,
        /// The valid range.
        reason: &'static str,
    },
    /// The set of available stones is empty.
    #[error("empty inventory: no stones to plan with")]
    EmptyInventory,
    /// Non-finite or otherwise invalid numeric input.
    #[error("invalid input ({what}): {reason}")]
    InvalidInput {
        /// Which input.
        what: String,
        /// Why.
        reason: String,
    },
    /// The conic solver could not even be set up.
    #[error("solver setup failed: {0}")]
    Solver(String),
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, PlannerError>;

/// Checks that every named config value is finite and > 0.
pub(crate) fn check_positive(fields: &[(&'static str, f64)]) -> Result<()> {
    check_range(fields, |v| v > 0.0, "must be finite and > 0")
}

/// Checks that every named config value is finite and >= 0.
pub(crate) fn check_non_negative(fields: &[(&'static str, f64)]) -> Result<()> {
    check_range(fields, |v| v >= 0.0, "must be finite and >= 0")
}

/// Checks that every named config value is finite and satisfies `ok`; the error names the
/// first one that is not, with `reason`.
pub(crate) fn check_range(
    fields: &[(&'static str, f64)],
    ok: impl Fn(f64) -> bool,
    reason: &'static str,
) -> Result<()> {
    for &(field, v) in fields {
        if !(v.is_finite() && ok(v)) {
            return Err(PlannerError::InvalidConfig {
                field,
                value: v.to_string(),
                reason,
            });
        }
    }
    Ok(())
}
