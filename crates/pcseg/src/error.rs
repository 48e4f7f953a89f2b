//! The crate's error type.

use thiserror::Error;

/// Every failure of this crate.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum PcError {
    /// An input cloud or mesh had no points where some were needed.
    #[error("empty input: {0}")]
    Empty(String),
    /// A point or value was NaN or infinite.
    #[error("non-finite value: {0}")]
    NonFinite(String),
    /// A parameter was out of its valid range.
    #[error("invalid parameter: {0}")]
    InvalidParam(String),
    /// The input was geometrically degenerate (e.g. all points identical).
    #[error("degenerate input: {0}")]
    Degenerate(String),
    /// A file was malformed; the message names the line or byte offset.
    #[error("parse error: {0}")]
    Parse(String),
    /// An underlying I/O error.
    #[error("i/o error: {0}")]
    Io(#[from] std::io::Error),
    /// A mesh was not closed / manifold where a solid was required.
    #[error("mesh not watertight: {0}")]
    NotWatertight(String),
}

/// Result alias for this crate.
pub type Result<T> = std::result::Result<T, PcError>;

/// Checks that all points are finite and the slice is non-empty.
pub(crate) fn check_cloud(points: &[nalgebra::Point3<f64>], what: &str) -> Result<()> {
    if points.is_empty() {
        return Err(PcError::Empty(format!("{what} has no points")));
    }
    if let Some(i) = points
        .iter()
        .position(|p| !p.coords.iter().all(|c| c.is_finite()))
    {
        return Err(PcError::NonFinite(format!(
            "{what}: point {i} is {:?}",
            points[i]
        )));
    }
    Ok(())
}
