//! pdesync's errors as Python exceptions: bad input raises `pdesync.InputError` (a subclass of
//! `ValueError`) with the command line's one-line message, a missing file `FileNotFoundError`,
//! other file errors `OSError`, a state that stopped being finite `FloatingPointError`, an
//! interrupted run `KeyboardInterrupt`, and everything else (GPU failures, encoding, a panic
//! inside the library) `RuntimeError`. Nothing aborts the interpreter.

use pyo3::exceptions::{
    PyFileNotFoundError, PyFloatingPointError, PyKeyboardInterrupt, PyOSError, PyRuntimeError,
    PyValueError,
};
use pyo3::prelude::*;
use pyo3::{PyErr, create_exception};

create_exception!(
    _core,
    InputError,
    PyValueError,
    "A parameter, spec or file that pdesync cannot simulate as given (the CLI's exit code 2)."
);

/// The exception of a library error.
pub fn to_py(e: pdesync::Error) -> PyErr {
    use pdesync::Error;
    let text = e.to_string();
    match e {
        Error::Input(_) => InputError::new_err(text),
        Error::Invalid { key, .. } => with_key(InputError::new_err(text), key),
        Error::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(text)
        }
        Error::Io { .. } => PyOSError::new_err(text),
        Error::NonFinite { .. } => PyFloatingPointError::new_err(text),
        Error::Interrupted => PyKeyboardInterrupt::new_err(text),
        Error::Gpu(_) | Error::Encode { .. } => PyRuntimeError::new_err(text),
    }
}

/// An `InputError` with its `key` attribute: the parameter that was wrong (`pdesync::Error::key`,
/// e.g. "dt", "gains", "amplitudes.A"). Without one, the class attribute (None) answers.
fn with_key(err: PyErr, key: String) -> PyErr {
    Python::attach(|py| {
        // an attribute that cannot be set leaves the exception as it is
        let _ = err.value(py).setattr("key", key);
    });
    err
}

/// An input error raised from the bindings' own checks.
pub fn input(message: impl Into<String>) -> PyErr {
    InputError::new_err(message.into())
}

/// The message of a caught panic.
pub fn panic_message(payload: Box<dyn std::any::Any + Send>) -> PyErr {
    let what = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into());
    PyRuntimeError::new_err(format!(
        "pdesync panicked (a bug; please report it): {what}"
    ))
}
