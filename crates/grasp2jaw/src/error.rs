//! The crate's single error type.

use thiserror::Error;

/// Everything that can go wrong when building models or planning grasps.
///
/// Bad input is reported here; a plan that simply finds no grasp is *not* an
/// error but a [`crate::NoGraspReason`] on the [`crate::GraspPlan`].
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum GraspError {
    /// A scalar parameter is out of its valid range (NaN, negative, zero ...).
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// Parameter name as spelled in the struct.
        name: &'static str,
        /// The offending value.
        value: f64,
        /// What was expected.
        reason: &'static str,
    },
    /// The object mesh is unusable (open, degenerate, non-finite ...).
    #[error("invalid object mesh: {0}")]
    InvalidMesh(String),
    /// A point cloud is unusable (empty where points are needed, NaN ...).
    #[error("invalid point cloud `{name}`: {reason}")]
    InvalidCloud {
        /// Which cloud.
        name: &'static str,
        /// What was wrong.
        reason: String,
    },
    /// A pose is not a rigid transform (non-unit quaternion, NaN translation).
    #[error("invalid pose `{name}`: {reason}")]
    InvalidPose {
        /// Which pose.
        name: &'static str,
        /// What was wrong.
        reason: String,
    },
    /// The conic solver could not be set up.
    #[error("solver setup failed: {0}")]
    Solver(String),
}

/// Shorthand result type.
pub type Result<T> = std::result::Result<T, GraspError>;

/// Checks that `value` is finite and strictly positive.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(GraspError::InvalidParameter {
            name,
            value,
            reason: "must be finite and > 0",
        })
    }
}

/// Checks that `value` is finite and non-negative.
pub(crate) fn non_negative(name: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(GraspError::InvalidParameter {
            name,
            value,
            reason: "must be finite and >= 0",
        })
    }
}
