//! The crate's error type.

use thiserror::Error;

/// Everything that can go wrong in `heap-model`. Bad input is always an `Err` naming what
/// and where; the library never panics on it.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum HeapError {
    /// The URDF text could not be parsed (malformed XML or missing required attributes).
    #[error("malformed URDF: {0}")]
    UrdfParse(String),
    /// The URDF has no links.
    #[error("URDF has no links")]
    EmptyModel,
    /// Two links or two joints share a name.
    #[error("duplicate {kind} name `{name}`")]
    DuplicateName {
        /// "link" or "joint".
        kind: &'static str,
        /// The repeated name.
        name: String,
    },
    /// A joint refers to a link that does not exist.
    #[error("joint `{joint}` refers to unknown link `{link}`")]
    UnknownLink {
        /// Joint name.
        joint: String,
        /// Missing link name.
        link: String,
    },
    /// The joint graph is not a tree: a link has two parents, there is a cycle, or there is
    /// not exactly one root.
    #[error("kinematic structure is not a tree: {0}")]
    NotATree(String),
    /// A link that moves with a joint has no inertia, a non-positive mass or an inertia
    /// tensor that is not positive definite. Massless links are only allowed as fixed frames.
    #[error("link `{link}`: invalid inertia: {reason}")]
    InvalidInertia {
        /// Link name.
        link: String,
        /// What is wrong.
        reason: String,
    },
    /// A joint type the model does not support (floating, planar, spherical).
    #[error("joint `{joint}`: unsupported joint type `{kind}`")]
    UnsupportedJoint {
        /// Joint name.
        joint: String,
        /// The URDF type.
        kind: String,
    },
    /// A joint's axis is zero or not finite, its origin is not finite, or its limits are
    /// not finite / ordered.
    #[error("joint `{joint}`: {reason}")]
    InvalidJoint {
        /// Joint name.
        joint: String,
        /// What is wrong.
        reason: String,
    },
    /// A `<mimic>` tag refers to an unknown joint, to a fixed joint, to another mimic joint
    /// or has a non-finite multiplier/offset.
    #[error("joint `{joint}`: bad mimic: {reason}")]
    BadMimic {
        /// The mimicking joint.
        joint: String,
        /// What is wrong.
        reason: String,
    },
    /// A collision geometry the self-filter cannot represent (meshes, capsules).
    #[error("link `{link}`: unsupported collision geometry `{kind}`")]
    UnsupportedGeometry {
        /// Link name.
        link: String,
        /// Geometry kind.
        kind: String,
    },
    /// A collision geometry has non-finite or non-positive dimensions.
    #[error("link `{link}`: invalid collision geometry: {reason}")]
    InvalidGeometry {
        /// Link name.
        link: String,
        /// What is wrong.
        reason: String,
    },
    /// A joint vector of the wrong length.
    #[error("joint vector has length {got}, model has {expected} coordinates")]
    DimensionMismatch {
        /// Model coordinates.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// A NaN or infinite joint coordinate.
    #[error("joint coordinate {index} (`{joint}`) is not finite: {value}")]
    NonFiniteJoint {
        /// Coordinate index.
        index: usize,
        /// Joint name.
        joint: String,
        /// The value.
        value: f64,
    },
    /// A `Data` was created for a different model.
    #[error("Data was created for a model with {data_links} links, this model has {model_links}")]
    DataMismatch {
        /// Links in the model.
        model_links: usize,
        /// Links the data was made for.
        data_links: usize,
    },
    /// No link/frame of that name.
    #[error("unknown frame `{0}`")]
    UnknownFrame(String),
    /// No joint of that name (or it is not an independent coordinate).
    #[error("unknown joint `{0}` (or not an independent coordinate)")]
    UnknownJoint(String),
    /// The model does not have the HEAP structure the analytic IK exploits.
    #[error("model does not have the HEAP arm structure: {0}")]
    UnsupportedStructure(String),
    /// A pose with non-finite translation or rotation.
    #[error("pose {what} is not finite")]
    NonFinitePose {
        /// Which part.
        what: &'static str,
    },
    /// A pose whose quaternion is not of unit norm.
    #[error("pose quaternion has norm {norm}, expected 1 (tolerance 1e-9)")]
    NonUnitQuaternion {
        /// The norm found.
        norm: f64,
    },
    /// A configuration parameter is out of its valid range.
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// IK: the wrist point is farther than (or closer than) the arm can reach.
    #[error(
        "target out of reach: wrist point {distance:.4} m from the boom pivot, reachable {min_reach:.4}..{max_reach:.4} m"
    )]
    OutOfReach {
        /// Distance from the boom pivot to the required wrist point.
        distance: f64,
        /// Shortest reachable distance.
        min_reach: f64,
        /// Longest reachable distance.
        max_reach: f64,
    },
    /// IK: geometric solutions exist but each violates a joint limit; `joint` is the joint
    /// of the least-violating candidate.
    #[error("target needs joint `{joint}` beyond its limits (by {violation:.4})")]
    JointLimit {
        /// Violated joint.
        joint: String,
        /// How far outside the limit (rad or m) the best candidate was.
        violation: f64,
    },
    /// IK: the Jacobian lost rank at the point where the refinement stalled.
    #[error("IK stalled at a singular configuration (smallest singular value {sigma_min:.3e})")]
    Singular {
        /// Smallest singular value of the arm Jacobian there.
        sigma_min: f64,
    },
    /// IK: the refinement ran out of iterations; the residual is reported.
    #[error(
        "IK did not converge: position error {pos_err:.3e} m, rotation error {rot_err:.3e} rad"
    )]
    NotConverged {
        /// Remaining position error (m).
        pos_err: f64,
        /// Remaining rotation error (rad).
        rot_err: f64,
    },
    /// A cylinder length outside the range the geometry can produce.
    #[error("cylinder `{cylinder}`: length {length} m outside {min}..{max} m")]
    CylinderRange {
        /// Cylinder name.
        cylinder: String,
        /// Requested length.
        length: f64,
        /// Shortest length over the joint range.
        min: f64,
        /// Longest length over the joint range.
        max: f64,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, HeapError>;
