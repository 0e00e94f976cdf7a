//! Stopping a running batch or sweep from another thread: a shared flag that the backends
//! poll (the CPU every [`Cancel::POLL_STEPS`] steps of each chunk, the GPU between its chunks,
//! a sweep before each of its chunks). A run that sees it set returns [`Error::Interrupted`]
//! and writes nothing half-way: a sweep keeps the parts already written, so `--resume`
//! continues it. The Python bindings set it on KeyboardInterrupt; the CLI on SIGINT.

use crate::error::{Error, Result};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A cancellation flag; clones share it.
#[derive(Clone, Debug, Default)]
pub struct Cancel(Arc<AtomicBool>);

impl Cancel {
    /// Steps between two polls inside a CPU chunk: at the paper's size a chunk of 64 lanes
    /// takes about 60 µs a step, so a request is seen within a few milliseconds.
    pub const POLL_STEPS: usize = 64;

    pub fn new() -> Cancel {
        Cancel::default()
    }

    /// Asks every run holding this flag to stop.
    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }

    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }

    /// `Err(Error::Interrupted)` once cancelled.
    pub fn check(&self) -> Result<()> {
        if self.is_cancelled() {
            Err(Error::Interrupted)
        } else {
            Ok(())
        }
    }
}

/// [`Cancel::check`] on an optional flag.
pub fn check(cancel: Option<&Cancel>) -> Result<()> {
    cancel.map_or(Ok(()), Cancel::check)
}
