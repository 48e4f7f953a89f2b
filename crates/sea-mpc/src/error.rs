//! The crate's error type.

use thiserror::Error;

/// Everything that can go wrong in `sea-mpc`; each message says what and where.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum SeaMpcError {
    /// The URDF text could not be parsed.
    #[error("malformed URDF: {0}")]
    UrdfParse(String),
    /// The URDF does not describe a tree (no root, several roots, loops, unknown links).
    #[error("URDF structure: {0}")]
    UrdfStructure(String),
    /// A moving body has no (or zero) mass.
    #[error("missing inertia: body of joint `{joint}` has zero mass (link `{link}`)")]
    MissingInertia {
        /// Joint that moves the body.
        joint: String,
        /// Link whose inertial is missing.
        link: String,
    },
    /// A link inertia is not physical (negative mass, non-finite or not positive semi-definite).
    #[error("invalid inertia on link `{link}`: {reason}")]
    InvalidInertia {
        /// Offending link.
        link: String,
        /// What is wrong.
        reason: String,
    },
    /// A joint type the dynamics do not support.
    #[error("unsupported joint `{joint}` of type {kind}")]
    UnsupportedJoint {
        /// Joint name.
        joint: String,
        /// Its URDF type.
        kind: String,
    },
    /// A vector has the wrong length.
    #[error("dimension mismatch for `{what}`: expected {expected}, got {got}")]
    Dimension {
        /// Which argument.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// A state or input contains NaN or infinity.
    #[error("non-finite value in `{what}` at index {index}")]
    NonFinite {
        /// Which argument.
        what: &'static str,
        /// First offending index.
        index: usize,
    },
    /// A name (frame, joint) is not in the model.
    #[error("unknown {kind} `{name}`")]
    UnknownName {
        /// "frame" or "joint".
        kind: &'static str,
        /// The name looked up.
        name: String,
    },
    /// A parameter is out of its valid range.
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: String,
        /// Why it is invalid.
        reason: String,
    },
    /// A matrix that must be positive (semi-)definite is not.
    #[error("matrix `{0}` is not positive definite")]
    NotPositiveDefinite(String),
    /// A simulation or solver produced non-finite numbers.
    #[error("diverged: {0}")]
    Diverged(String),
    /// The target cannot be reached.
    #[error("unreachable: {0}")]
    Unreachable(String),
}

/// Result alias.
pub type Result<T> = std::result::Result<T, SeaMpcError>;

/// Check that a slice has length `n` and only finite entries.
pub(crate) fn check_vec(what: &'static str, x: &[f64], n: usize) -> Result<()> {
    if x.len() != n {
        return Err(SeaMpcError::Dimension {
            what,
            expected: n,
            got: x.len(),
        });
    }
    if let Some(index) = x.iter().position(|v| !v.is_finite()) {
        return Err(SeaMpcError::NonFinite { what, index });
    }
    Ok(())
}
