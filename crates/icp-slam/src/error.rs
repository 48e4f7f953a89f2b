//! The crate's error type.

use thiserror::Error;

/// Everything that can go wrong in `icp-slam`. Bad input is an `Err`; non-convergence
/// and degeneracy are statuses on results, not errors.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum IcpError {
    /// A point cloud had no points (after removing non-finite ones).
    #[error("{what}: point cloud is empty (or all points are non-finite)")]
    EmptyCloud {
        /// Which cloud.
        what: &'static str,
    },
    /// A point (or normal) had a NaN or infinite coordinate.
    #[error("{what}: point {index} is not finite")]
    NonFinitePoint {
        /// Which cloud.
        what: &'static str,
        /// Index of the first offending point.
        index: usize,
    },
    /// Fewer points than the algorithm needs.
    #[error("{what}: {got} points, need at least {need}")]
    TooFewPoints {
        /// Which cloud.
        what: &'static str,
        /// Number of usable points.
        got: usize,
        /// Minimum required.
        need: usize,
    },
    /// A pose had a non-finite translation or rotation.
    #[error("{what}: pose is not finite")]
    NonFinitePose {
        /// Which pose.
        what: &'static str,
    },
    /// A configuration value is out of range.
    #[error("invalid config: {field} = {value} ({reason})")]
    InvalidConfig {
        /// Field name.
        field: &'static str,
        /// Offending value.
        value: f64,
        /// What is required.
        reason: &'static str,
    },
    /// Two slices that must have the same length do not.
    #[error("{what}: length mismatch ({a} vs {b})")]
    LengthMismatch {
        /// Which inputs.
        what: &'static str,
        /// First length.
        a: usize,
        /// Second length.
        b: usize,
    },
    /// A pose-graph edge refers to a node that does not exist.
    #[error("pose graph: edge {edge} refers to unknown node {node}")]
    UnknownNode {
        /// Edge index.
        edge: usize,
        /// Missing node id.
        node: usize,
    },
    /// Some nodes of the pose graph are not connected to the fixed node.
    #[error("pose graph: node {node} is not connected to the fixed node 0")]
    DisconnectedGraph {
        /// First unreachable node.
        node: usize,
    },
    /// An information matrix was not finite or not positive semi-definite.
    #[error("pose graph: edge {edge} has an invalid information matrix")]
    InvalidInformation {
        /// Edge index.
        edge: usize,
    },
    /// The sparse linear solver failed (e.g. the system is singular).
    #[error("linear solver failed: {0}")]
    Solver(String),
    /// Parsing a text format (TUM trajectory) failed.
    #[error("parse error at line {line}: {reason}")]
    Parse {
        /// 1-based line number.
        line: usize,
        /// What was wrong.
        reason: String,
    },
    /// An I/O error (message only, so the enum stays `Clone + PartialEq`).
    #[error("i/o error: {0}")]
    Io(String),
}

impl From<std::io::Error> for IcpError {
    fn from(e: std::io::Error) -> Self {
        IcpError::Io(e.to_string())
    }
}

/// Result alias.
pub type Result<T> = std::result::Result<T, IcpError>;

/// Check every point is finite and the cloud is non-empty.
pub(crate) fn check_cloud(what: &'static str, pts: &[nalgebra::Point3<f64>]) -> Result<()> {
    if pts.is_empty() {
        return Err(IcpError::EmptyCloud { what });
    }
    if let Some(index) = pts
        .iter()
        .position(|p| !p.coords.iter().all(|c| c.is_finite()))
    {
        return Err(IcpError::NonFinitePoint { what, index });
    }
    Ok(())
}

/// Check an isometry is finite.
pub(crate) fn check_pose(what: &'static str, t: &nalgebra::Isometry3<f64>) -> Result<()> {
    let ok = t.translation.vector.iter().all(|c| c.is_finite())
        && t.rotation.coords.iter().all(|c| c.is_finite());
    if ok {
        Ok(())
    } else {
        Err(IcpError::NonFinitePose { what })
    }
}

/// Check `v` is finite and `> 0`.
pub(crate) fn check_positive(field: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(IcpError::InvalidConfig {
            field,
            value,
            reason: "must be finite and > 0",
        })
    }
}
