//! One error type for the library and the command line. Messages are short, lowercase and
//! name what was wrong; the binary prints them on one line and exits with code 2.

use std::path::PathBuf;

pub type Result<T, E = Error> = std::result::Result<T, E>;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter, flag or scenario that cannot be simulated as given.
    #[error("{0}")]
    Input(String),
    /// A named value that cannot be simulated as given: `key` is its name as the message
    /// spells it (a spec's key, a flag without its dashes, or a model quantity: "dt",
    /// "gains", "amplitudes.A", "noise d0"), `message` the whole one-line message.
    #[error("{message}")]
    Invalid { key: String, message: String },
    /// The state of an instance stopped being finite.
    #[error("instance {instance}: the state became non-finite at t = {t} (step {step})")]
    NonFinite {
        instance: usize,
        t: f64,
        step: usize,
    },
    /// A file or directory that could not be read, written, removed, renamed or locked.
    #[error("cannot {op} '{}': {source}", path.display())]
    Io {
        op: IoOp,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The GPU backend could not run: no adapter, out of memory, device lost, a timeout.
    #[error("gpu: {0}")]
    Gpu(String),
    /// The run was stopped through its [`crate::batch::Cancel`] flag (Ctrl-C).
    #[error("interrupted")]
    Interrupted,
    /// Serialising an output failed.
    #[error("cannot encode '{}': {message}", path.display())]
    Encode { path: PathBuf, message: String },
}

impl Error {
    pub fn input(message: impl Into<String>) -> Self {
        Error::Input(message.into())
    }
    /// The value of `key` is wrong; `message` says how (and names it).
    pub fn invalid(key: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Invalid {
            key: key.into(),
            message: message.into(),
        }
    }
    /// The key of an [`Error::Invalid`]: which parameter was wrong.
    pub fn key(&self) -> Option<&str> {
        match self {
            Error::Invalid { key, .. } => Some(key),
            _ => None,
        }
    }
    /// True for the errors of bad input ([`Error::Input`], [`Error::Invalid`]).
    pub fn is_input(&self) -> bool {
        matches!(self, Error::Input(_) | Error::Invalid { .. })
    }
    /// An input error with `context` before its message ("instance 3: ..."), its key kept;
    /// other errors unchanged.
    pub fn in_context(self, context: impl std::fmt::Display) -> Self {
        match self {
            Error::Input(m) => Error::Input(format!("{context}: {m}")),
            Error::Invalid { key, message } => Error::Invalid {
                key,
                message: format!("{context}: {message}"),
            },
            other => other,
        }
    }
    fn io(op: IoOp, path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            op,
            path: path.into(),
            source,
        }
    }
    /// `path` could not be read (or opened for reading).
    pub fn read(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::io(IoOp::Read, path, source)
    }
    /// `path` could not be created or written.
    pub fn write(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::io(IoOp::Write, path, source)
    }
    /// `path` could not be removed.
    pub fn remove(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::io(IoOp::Remove, path, source)
    }
    /// A finished file could not be renamed to `path`.
    pub fn rename(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::io(IoOp::Rename, path, source)
    }
    /// The lock file `path` could not be locked (an error, not another holder).
    pub fn lock(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::io(IoOp::Lock, path, source)
    }
}

/// What an [`Error::Io`] was doing: the verb of its message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IoOp {
    Read,
    Write,
    Remove,
    Rename,
    Lock,
}

impl std::fmt::Display for IoOp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            IoOp::Read => "read",
            IoOp::Write => "write",
            IoOp::Remove => "remove",
            IoOp::Rename => "rename",
            IoOp::Lock => "lock",
        })
    }
}
