use thiserror::Error;

/// A robot description that cannot be read or does not describe a usable chain. Every variant
/// names the file (or the robot, for robots built in code).
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RobotError {
    /// The file cannot be read.
    #[error("{file}: cannot read")]
    Read {
        /// The file.
        file: String,
        /// Why.
        source: std::io::Error,
    },
    /// The TOML does not parse or does not match the robot format (the message has the line).
    #[error("{file}: {message}")]
    Parse {
        /// The file.
        file: String,
        /// The parser's message, with line and column.
        message: String,
    },
    /// Parsed, but the values are not a usable robot.
    #[error("{file}: {what}")]
    Invalid {
        /// The file.
        file: String,
        /// What is wrong.
        what: String,
    },
    /// The URDF does not parse.
    #[error("{file}: invalid URDF: {message}")]
    Urdf {
        /// The URDF file.
        file: String,
        /// The parser's message.
        message: String,
    },
    /// A link named in the robot file is not in the URDF.
    #[error("{file}: the URDF has no link named `{link}`")]
    NoSuchLink {
        /// The URDF file.
        file: String,
        /// The missing link.
        link: String,
    },
    /// The tip is not below the root.
    #[error("{file}: no chain of joints leads from link `{root}` to link `{tip}`")]
    NoChain {
        /// The URDF file.
        file: String,
        /// Root link.
        root: String,
        /// Tip link.
        tip: String,
    },
    /// A joint named in the robot file is not on the chain.
    #[error("{file}: joint `{joint}` is not a movable joint on the chain from `{root}` to `{tip}`")]
    NoSuchJoint {
        /// The URDF file.
        file: String,
        /// The joint named.
        joint: String,
        /// Root link.
        root: String,
        /// Tip link.
        tip: String,
    },
}

/// Joint values that do not fit the robot.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum PostureError {
    /// Not one value per learned joint.
    #[error("{got} joint values given, the robot has {expected} learned joints")]
    WrongLength {
        /// Learned joints.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// NaN or infinite.
    #[error("joint `{joint}`: value {value} is not finite")]
    NotFinite {
        /// The joint.
        joint: String,
        /// The value.
        value: f64,
    },
}
