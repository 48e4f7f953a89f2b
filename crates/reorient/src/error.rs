//! The crate's error type: bad input only. Planning failures are statuses on results.

/// Errors for malformed or degenerate input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ReorientError {
    /// The object mesh is malformed (empty, NaN, bad index, open, inward oriented …).
    #[error("object mesh: {0}")]
    BadMesh(String),
    /// The mesh encloses no (or negative) volume.
    #[error("object mesh encloses volume {volume} m^3, which is not positive")]
    ZeroVolume {
        /// Signed volume that was computed.
        volume: f64,
    },
    /// A numeric parameter is outside its valid range.
    #[error("config: `{field}` = {value} is invalid ({why})")]
    BadConfig {
        /// Name of the offending field.
        field: &'static str,
        /// Value given.
        value: f64,
        /// What is expected.
        why: &'static str,
    },
    /// A pose or vector input contains NaN or infinity.
    #[error("non-finite input: {0}")]
    NonFinite(&'static str),
    /// The desired grasp is not on the object (its jaws do not reach it).
    #[error("desired grasp is not on the object: {0}")]
    GraspNotOnObject(String),
    /// The gripper description is degenerate.
    #[error("gripper geometry: {0}")]
    BadGripper(String),
    /// The ground description is malformed.
    #[error("ground: {0}")]
    BadGround(String),
}

/// `Ok` when `value` is finite and > 0, else [`ReorientError::BadConfig`] naming `field`.
pub(crate) fn check_positive(field: &'static str, value: f64) -> Result<(), ReorientError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ReorientError::BadConfig {
            field,
            value,
            why: "must be finite and > 0",
        })
    }
}

/// `Ok` when `value` is finite and >= 0, else [`ReorientError::BadConfig`] naming `field`.
pub(crate) fn check_non_negative(field: &'static str, value: f64) -> Result<(), ReorientError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ReorientError::BadConfig {
            field,
            value,
            why: "must be finite and >= 0",
        })
    }
}
