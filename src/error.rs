//! The library's typed error. Every variant names the file (and, where it
//! applies, the field) so the binary can print one clear line and exit non-zero.

use std::path::PathBuf;

/// Result alias used across the crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in husky-sim, with enough context for a user
/// to fix their input without reading the source.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file involved.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// An output could not be written (a full disk, a vanished directory): a
    /// run-time failure, not bad input. `path` is the output's final name;
    /// an earlier file there is left as it was.
    #[error("writing {path}: {source} (an earlier file there is kept)")]
    Write {
        /// The output's final name.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// A file could not be parsed (TOML / JSON syntax, unknown field, wrong type).
    #[error("{path}: {message}")]
    Parse {
        /// The file involved.
        path: PathBuf,
        /// The parser's message, which names the field and position.
        message: String,
    },
    /// A value parsed but is out of range or inconsistent.
    #[error("{path}: field `{field}`: expected {expected}")]
    Invalid {
        /// The file involved.
        path: PathBuf,
        /// Dotted path of the offending field, e.g. `forward.sigma`.
        field: String,
        /// What a valid value looks like (and, where useful, what was found).
        expected: String,
    },
    /// A command-line value is out of range or malformed.
    #[error("{flag} {value:?}: expected {expected}")]
    Arg {
        /// The flag, e.g. `--shard`.
        flag: String,
        /// The value given.
        value: String,
        /// What a valid value looks like.
        expected: String,
    },
    /// A policy file is unusable: corrupt, or its metadata does not fit.
    #[error("policy {path}: {message}")]
    Policy {
        /// The policy file.
        path: PathBuf,
        /// Why it was refused.
        message: String,
    },
    /// A URDF could not be loaded or lacks what the robot needs.
    #[error("URDF {path}: {message}")]
    Urdf {
        /// The URDF file.
        path: PathBuf,
        /// Why it was refused.
        message: String,
    },
    /// Training or simulation diverged or failed at run time.
    #[error("{0}")]
    Runtime(String),
    /// The run was interrupted (SIGINT); partial outputs were finalised.
    #[error("interrupted")]
    Interrupted,
}

impl Error {
    /// Shorthand for [`Error::Invalid`].
    pub fn invalid(
        path: impl Into<PathBuf>,
        field: impl Into<String>,
        expected: impl Into<String>,
    ) -> Self {
        Error::Invalid {
            path: path.into(),
            field: field.into(),
            expected: expected.into(),
        }
    }

    /// Shorthand for [`Error::Arg`].
    pub fn arg(
        flag: impl Into<String>,
        value: impl std::fmt::Display,
        expected: impl Into<String>,
    ) -> Self {
        Error::Arg {
            flag: flag.into(),
            value: value.to_string(),
            expected: expected.into(),
        }
    }

    /// Shorthand for [`Error::Write`].
    pub fn write(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Write {
            path: path.into(),
            source,
        }
    }

    /// Shorthand for [`Error::Io`].
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}
