//! The crate's single error type.

use thiserror::Error;

/// Everything that can go wrong in mission-sim.
///
/// Bad input (NaN, empty or degenerate meshes, malformed files, invalid parameters) is reported
/// here with a message that says what was wrong and where. Non-convergence (e.g. a scene that
/// does not settle within the step budget) is a status on a result, not an error.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum SimError {
    /// A parameter struct failed validation.
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParam {
        /// Name of the offending field.
        name: &'static str,
        /// Why it was rejected.
        reason: String,
    },
    /// A mesh is unusable (empty, non-finite, degenerate, open, non-manifold, inverted).
    #[error("invalid mesh ({context}): {reason}")]
    InvalidMesh {
        /// Which mesh (file name, stone id, function).
        context: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A PLY file could not be parsed.
    #[error("malformed PLY {context}: {reason}")]
    MalformedPly {
        /// File name or other context.
        context: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A manifest file could not be parsed or is inconsistent.
    #[error("malformed manifest {context}: {reason}")]
    MalformedManifest {
        /// File name or other context.
        context: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A mission stage failed in a way the mission cannot route around.
    #[error("{stage}: {reason}")]
    Stage {
        /// Where.
        stage: &'static str,
        /// What.
        reason: String,
    },
    /// An id (stone, body) that does not exist in the site.
    #[error("unknown {kind} `{id}`")]
    UnknownId {
        /// What kind of object was looked up.
        kind: &'static str,
        /// The id that was not found.
        id: String,
    },
    /// A pose or vector with non-finite entries or a non-unit rotation.
    #[error("invalid pose/vector ({context}): {reason}")]
    InvalidPose {
        /// Which argument.
        context: String,
        /// What is wrong with it.
        reason: String,
    },
    /// File system error with the path involved.
    #[error("I/O error on {path}: {source}")]
    Io {
        /// The path that was read or written.
        path: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, SimError>;

impl SimError {
    pub(crate) fn param(name: &'static str, reason: impl Into<String>) -> Self {
        SimError::InvalidParam {
            name,
            reason: reason.into(),
        }
    }
    pub(crate) fn mesh(context: impl Into<String>, reason: impl Into<String>) -> Self {
        SimError::InvalidMesh {
            context: context.into(),
            reason: reason.into(),
        }
    }
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        SimError::Io {
            path: path.display().to_string(),
            source,
        }
    }
}

/// Why an arm motion of [`crate::field::Ctx`] (a move, a stroke, a transfer) did not end
/// where it was planned to. Callers route on the kind — a transfer tries its next transport
/// height, or parks and tries again, only after [`MoveError::Unreachable`]; a guarded
/// set-down takes [`MoveError::CarryStopped`] as its place — and report the text:
/// `Display` reads "motion: …", "carry stopped: …" or the message alone.
///
/// ```
/// use mission_sim::MoveError;
/// let e = MoveError::Unreachable("sample 3: IK".into());
/// assert!(e.is_unreachable());
/// assert_eq!(e.to_string(), "motion: sample 3: IK");
/// let e = e.map_message(|m| format!("{m} (from the park pose)"));
/// assert_eq!(String::from(e), "motion: sample 3: IK (from the park pose)");
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MoveError {
    /// HEAP cannot follow the path (IK, joint limits, reach), found before anything moved.
    Unreachable(String),
    /// The carried stone met another body and the arm stopped; the joints reached are kept.
    CarryStopped(String),
    /// Anything else: the simulator faulted, a pose could not be read, the held stone would
    /// pass a mapped stone, a park move failed.
    Other(String),
}

impl MoveError {
    /// HEAP cannot follow the path; nothing moved.
    pub fn is_unreachable(&self) -> bool {
        matches!(self, MoveError::Unreachable(_))
    }

    /// The carried stone met another body and the arm stopped there.
    pub fn is_carry_stopped(&self) -> bool {
        matches!(self, MoveError::CarryStopped(_))
    }

    /// The same kind with its message passed through `f` (a recovery naming what failed
    /// first).
    #[must_use]
    pub fn map_message(self, f: impl FnOnce(String) -> String) -> Self {
        match self {
            MoveError::Unreachable(m) => MoveError::Unreachable(f(m)),
            MoveError::CarryStopped(m) => MoveError::CarryStopped(f(m)),
            MoveError::Other(m) => MoveError::Other(f(m)),
        }
    }
}

impl std::fmt::Display for MoveError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MoveError::Unreachable(m) => write!(f, "motion: {m}"),
            MoveError::CarryStopped(m) => write!(f, "carry stopped: {m}"),
            MoveError::Other(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for MoveError {}

impl From<MoveError> for String {
    fn from(e: MoveError) -> Self {
        e.to_string()
    }
}

impl From<SimError> for MoveError {
    fn from(e: SimError) -> Self {
        MoveError::Other(e.to_string())
    }
}
