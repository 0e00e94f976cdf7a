//! Long computations run without the GIL, on a thread of their own, while the calling thread
//! waits (woken as soon as it ends, else every 50 ms): between waits it delivers the run's events to Python and checks
//! for signals. On KeyboardInterrupt (Ctrl-C) it sets the run's [`Cancel`] flag, waits for the
//! run to stop (the CPU polls the flag every 64 steps of a chunk, a sweep between chunks) and
//! raises. Other Python threads run meanwhile, so two threads can run two batches at once.

use crate::errors::{panic_message, to_py};
use pdesync::batch::Cancel;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::Duration;

/// A rayon pool of `threads` workers (None: rayon's global pool, every core).
pub fn pool(threads: Option<usize>) -> PyResult<Option<rayon::ThreadPool>> {
    match threads {
        None => Ok(None),
        Some(0) => Err(crate::errors::input("threads must be at least 1")),
        Some(t) => rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .map(Some)
            .map_err(|e| PyValueError::new_err(format!("cannot start {t} worker threads: {e}"))),
    }
}

/// Runs `work` on its own thread (inside `threads`' pool) without the GIL; `poll` runs with the
/// GIL between waits (events, progress). Errors, panics included, come back as exceptions.
pub fn run<T: Send>(
    py: Python<'_>,
    threads: Option<usize>,
    cancel: &Cancel,
    mut poll: impl FnMut(Python<'_>) -> PyResult<()>,
    work: impl FnOnce() -> pdesync::Result<T> + Send,
) -> PyResult<T> {
    let pool = pool(threads)?;
    let (done_tx, done_rx) = std::sync::mpsc::channel::<()>();
    // a Receiver is not Sync: the waits borrow it from the detached closures through a lock
    let done_rx = std::sync::Mutex::new(done_rx);
    std::thread::scope(|s| {
        let handle = s.spawn(move || {
            // dropped when the work ends, panics included: wakes the waiting thread at once
            let _done = done_tx;
            let body = move || catch_unwind(AssertUnwindSafe(work));
            match &pool {
                Some(p) => p.install(body),
                None => body(),
            }
        });
        loop {
            let finished = py.detach(|| {
                let rx = done_rx.lock().unwrap_or_else(|p| p.into_inner());
                matches!(
                    rx.recv_timeout(Duration::from_millis(50)),
                    Err(std::sync::mpsc::RecvTimeoutError::Disconnected)
                )
            });
            let polled = poll(py);
            let signalled = if finished { Ok(()) } else { py.check_signals() };
            if let Err(e) = polled.and(signalled) {
                cancel.cancel();
                let _ = py.detach(|| handle.join());
                return Err(e);
            }
            if finished {
                break;
            }
        }
        match py.detach(|| handle.join()) {
            Ok(Ok(Ok(value))) => Ok(value),
            Ok(Ok(Err(e))) => Err(to_py(e)),
            Ok(Err(panic)) | Err(panic) => Err(panic_message(panic)),
        }
    })
}
