//! One error type for the library and the command line. Messages are short, lowercase and
//! name what was wrong; the binary prints them on one line and exits with code 2.

use std::path::PathBuf;

pub type Result<T, E = Error> = std::result::Result<T, E>;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter, flag or scenario that cannot be simulated as given.
    #[error("{0}")]
    Input(String),
    /// The state of an instance stopped being finite.
    #[error("instance {instance}: the state became non-finite at t = {t} (step {step})")]
    NonFinite {
        instance: usize,
        t: f64,
        step: usize,
    },
    /// A file or directory that could not be written or read.
    #[error("cannot write '{}': {source}", path.display())]
    Io {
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
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}
