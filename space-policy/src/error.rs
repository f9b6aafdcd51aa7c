//! The one error type of `space-policy`.

use std::path::PathBuf;

/// Everything that can go wrong in `space-policy`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A user-set parameter is out of its valid range.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// Name of the parameter, as the config field is spelled.
        name: &'static str,
        /// The offending value, formatted.
        value: String,
        /// Why it is rejected and what is allowed.
        reason: String,
    },
    /// A slice had the wrong length, or a tensor the wrong shape.
    #[error("shape mismatch in {what}: expected {expected}, got {got}")]
    ShapeMismatch {
        /// What was being checked.
        what: String,
        /// What was expected.
        expected: String,
        /// What was given.
        got: String,
    },
    /// Training data that cannot be used as given.
    #[error("source `{source_name}`{}: {reason}", episode_id.map(|e| format!(", episode {e}")).unwrap_or_default())]
    Data {
        /// Name of the training source.
        source_name: String,
        /// The offending episode's id, when one episode is at fault.
        episode_id: Option<u64>,
        /// What is wrong.
        reason: String,
    },
    /// Training produced a NaN or infinite loss or gradient.
    #[error("non-finite {what} at optimiser step {step}")]
    NonFinite {
        /// What became non-finite (`"loss"`, `"gradient norm"`).
        what: &'static str,
        /// Optimiser step at which it happened.
        step: u64,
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
    /// A checkpoint file is malformed or corrupt.
    #[error("{path}: corrupt checkpoint: {reason}")]
    CorruptCheckpoint {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// A checkpoint file is well-formed but does not match what it is loaded
    /// into (another model's weights, another format version, other data).
    #[error("{path}: checkpoint mismatch in {what}: expected {expected}, found {found}")]
    CheckpointMismatch {
        /// The file.
        path: PathBuf,
        /// What does not match.
        what: String,
        /// What was expected.
        expected: String,
        /// What the file holds.
        found: String,
    },
    /// An error from `space-core` (relabelling, datasets).
    #[error(transparent)]
    Core {
        /// The underlying `space-core` error.
        #[from]
        source: space_core::Error,
    },
}

/// `Result` with the `space-policy` [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub(crate) fn invalid(
        name: &'static str,
        value: impl ToString,
        reason: impl Into<String>,
    ) -> Self {
        Error::InvalidParameter {
            name,
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    pub(crate) fn shape(
        what: impl Into<String>,
        expected: impl ToString,
        got: impl ToString,
    ) -> Self {
        Error::ShapeMismatch {
            what: what.into(),
            expected: expected.to_string(),
            got: got.to_string(),
        }
    }

    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use space_core::ErrorChain;

    fn not_found() -> std::io::Error {
        std::io::Error::new(std::io::ErrorKind::NotFound, "no such file (os error 2)")
    }

    /// Walking the chain (anyhow's `{:#}` in the CLI) prints the I/O cause
    /// exactly once, directly or through a `space-core` error.
    #[test]
    fn chains_print_the_io_cause_once() {
        let direct = Error::io("/m/model.json", not_found());
        let core = Error::from(space_core::Error::Io {
            path: "/d/ep.mcap".into(),
            source: not_found(),
        });
        for (e, want) in [
            (
                &direct,
                "I/O error on /m/model.json: no such file (os error 2)",
            ),
            (&core, "I/O error on /d/ep.mcap: no such file (os error 2)"),
        ] {
            let chain = ErrorChain(e).to_string();
            assert_eq!(chain, want);
            assert_eq!(chain.matches("no such file").count(), 1, "{chain}");
        }
    }
}
