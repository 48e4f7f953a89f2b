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
