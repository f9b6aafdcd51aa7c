//! The one error type of `space-core`.

use std::path::PathBuf;

/// Everything that can go wrong in `space-core`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A slice or matrix had the wrong length or shape.
    #[error("shape mismatch: expected {expected}, got {got}")]
    ShapeMismatch {
        /// What was expected (a length or a shape, in words).
        expected: String,
        /// What was given.
        got: String,
    },
    /// A user-set parameter is out of its valid range.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// Name of the parameter, as the config field is spelled.
        name: &'static str,
        /// The offending value, formatted.
        value: String,
        /// Why it is rejected and what range is allowed.
        reason: String,
    },
    /// A user-set value is outside its [`RangeSpec`](crate::RangeSpec).
    #[error("invalid parameter `{name}` = {value}: must be in {range}")]
    OutOfRange {
        /// Name of the parameter, as the config field is spelled.
        name: &'static str,
        /// The offending value, formatted.
        value: String,
        /// The valid range, formatted (e.g. `(0, 100] Hz`).
        range: String,
    },
    /// A name (calibration pattern, compression, ...) that is not one of its type's names.
    #[error("unknown {kind} `{name}`; known: {known}")]
    UnknownName {
        /// What was being named.
        kind: &'static str,
        /// The name given.
        name: String,
        /// The names that exist, comma-separated.
        known: String,
    },
    /// Too few calibration pairs to fit the 6×6 map plus intercept.
    #[error("calibration needs at least {needed} finite (Δp, u) pairs, got {got} ({rejected} non-finite pairs rejected)")]
    TooFewPairs {
        /// Minimum number of finite pairs needed.
        needed: usize,
        /// Finite pairs given.
        got: usize,
        /// Pairs rejected because a component was NaN or infinite.
        rejected: usize,
    },
    /// The calibration data does not excite every direction of the 6-D delta space.
    #[error("calibration data is rank-deficient: {pairs} pairs excite only {rank} of 6 delta directions; unexcited directions (base frame, [lin xyz, ang xyz]): {unexcited}. Move the arm along those directions during calibration, or set a ridge term")]
    RankDeficient {
        /// Numerical rank of the centred delta matrix.
        rank: usize,
        /// Number of finite pairs used.
        pairs: usize,
        /// The unexcited directions, formatted as unit 6-vectors.
        unexcited: String,
    },
    /// A command was outside its limit (the checked setter refused it).
    #[error("{what} = {value} exceeds its limit {limit}")]
    LimitExceeded {
        /// What was limited.
        what: &'static str,
        /// The value given.
        value: f64,
        /// The limit.
        limit: f64,
    },
    /// A value was NaN or infinite where a finite number is required.
    #[error("non-finite value in {what}")]
    NonFinite {
        /// Where the non-finite value was found.
        what: &'static str,
    },
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A dataset file is malformed, truncated or corrupt.
    #[error("{path}: {reason}")]
    Dataset {
        /// The file.
        path: PathBuf,
        /// What is wrong, in words.
        reason: String,
    },
    /// Serialising or deserialising JSON failed.
    #[error("{what}: {source}")]
    Json {
        /// What was being (de)serialised.
        what: String,
        /// The underlying serde error.
        #[source]
        source: serde_json::Error,
    },
    /// An arm failed during a control tick (a real robot's fault, a diverging simulation).
    #[error("arm fault: {reason}")]
    ArmFault {
        /// What the arm reported.
        reason: String,
    },
    /// A policy failed to produce an action chunk.
    #[error("policy fault: {reason}")]
    PolicyFault {
        /// What the policy reported.
        reason: String,
    },
}

/// `Result` with the `space-core` [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
