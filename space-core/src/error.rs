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
    #[error("I/O error on {path}")]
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
    #[error("cannot (de)serialise {what} as JSON")]
    Json {
        /// What was being (de)serialised.
        what: String,
        /// The underlying serde error.
        #[source]
        source: serde_json::Error,
    },
    /// An arm failed (a real robot's fault, a diverging simulation); build
    /// it with [`Error::arm_fault`].
    #[error("arm fault during {context}")]
    ArmFault {
        /// What the arm was doing, as a noun phrase (`"a control tick"`).
        context: String,
        /// The arm's own error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A policy failed to produce an action chunk.
    #[error("policy fault: {reason}")]
    PolicyFault {
        /// What the policy reported.
        reason: String,
    },
    /// A saved adapter file is malformed, of an unknown format, or states a
    /// channel layout, unit or rotation convention this build does not read.
    #[error("{file}: {reason}")]
    AdapterFile {
        /// The file's path as given (`adapter JSON` for text).
        file: String,
        /// What is wrong, in words.
        reason: String,
    },
    /// A saved adapter was calibrated on another robot model, controller or
    /// control rate than the one it is about to drive.
    #[error("{file} was calibrated on {recorded}; this run is {deployed}")]
    AdapterMismatch {
        /// The file's path as given.
        file: String,
        /// Where it was calibrated: `ur5 (ur5 controller) at 15 Hz`.
        recorded: String,
        /// Where it would run, in the same words.
        deployed: String,
    },
    /// A call came before the one it needs (a callback front-end's order).
    #[error("called out of order: {what}")]
    CallOrder {
        /// Which call, and what it needs first.
        what: &'static str,
    },
}

/// `Result` with the `space-core` [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An [`Error::ArmFault`]: the arm's own error `source`, raised while
    /// doing `context` (a noun phrase: `"a control tick"`, `"the reset to
    /// home"`).
    pub fn arm_fault(
        context: impl Into<String>,
        source: impl Into<Box<dyn std::error::Error + Send + Sync>>,
    ) -> Self {
        Error::ArmFault {
            context: context.into(),
            source: source.into(),
        }
    }
}

/// An error and its chain of sources on one line, `outer: inner: innermost`,
/// as anyhow's `{:#}` prints them: for an error kept as text (a rollout's
/// fault reason) that would otherwise lose its causes.
///
/// ```
/// use space_core::{Error, ErrorChain};
/// let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
/// let e = Error::arm_fault("the reset to home", io);
/// assert_eq!(e.to_string(), "arm fault during the reset to home");
/// assert_eq!(
///     ErrorChain(&e).to_string(),
///     "arm fault during the reset to home: no such file"
/// );
/// ```
#[derive(Clone, Copy, Debug)]
pub struct ErrorChain<'a>(pub &'a (dyn std::error::Error + 'static));

impl std::fmt::Display for ErrorChain<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.0)?;
        let mut cause = self.0.source();
        while let Some(c) = cause {
            write!(f, ": {c}")?;
            cause = c.source();
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io;

    fn not_found() -> io::Error {
        io::Error::new(io::ErrorKind::NotFound, "no such file (os error 2)")
    }

    /// Each error names itself once and leaves its causes to `source()`:
    /// walking the chain (anyhow's `{:#}`) prints each cause exactly once.
    #[test]
    fn chains_print_each_cause_once() {
        let cases = [
            Error::Io {
                path: "/data/ep.mcap".into(),
                source: not_found(),
            },
            Error::Json {
                what: "action adapter".into(),
                source: serde_json::from_str::<f64>("{").unwrap_err(),
            },
            Error::arm_fault("a control tick", not_found()),
            Error::arm_fault(
                "the reset to home",
                Error::Io {
                    path: "/dev/arm".into(),
                    source: not_found(),
                },
            ),
        ];
        for e in &cases {
            let chain = ErrorChain(e).to_string();
            let mut cause: Option<&(dyn std::error::Error + 'static)> = Some(e);
            let mut levels = 0;
            while let Some(c) = cause {
                let own = c.to_string();
                assert_eq!(chain.matches(&own).count(), 1, "{own:?} in {chain:?}");
                cause = c.source();
                levels += 1;
            }
            assert!(levels >= 2, "{chain}: no source");
        }
        let chain = ErrorChain(&cases[3]).to_string();
        assert_eq!(
            chain,
            "arm fault during the reset to home: I/O error on /dev/arm: no such file (os error 2)"
        );
        assert_eq!(chain.matches("no such file").count(), 1);
        assert!(matches!(
            &cases[3],
            Error::ArmFault { source, .. } if source.downcast_ref::<Error>().is_some()
        ));
    }
}
