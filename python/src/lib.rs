//! `pdesync._core`: the Python extension module over the pdesync library. It turns keywords
//! and NumPy arrays into the library's batches, sweeps and analyses, runs them without the GIL
//! (interruptible by Ctrl-C) and returns arrays and JSON text; the pure-Python package
//! `pdesync` around it adds the documented signatures, frames and figures.

mod analysis;
mod batch;
mod detach;
mod errors;
mod sweep;

use pyo3::prelude::*;

/// mimalloc for the extension's own allocations, as for the `pdesync` binary: a batch's
/// results are many small vectors per instance, allocated on the worker threads and freed on
/// another; glibc's allocator spent a measurable share of a CPU run on them
/// (docs/benchmarks-log.md). It serves Rust's allocations only; Python's and NumPy's keep
/// their allocators.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let input_error = m.py().get_type::<errors::InputError>();
    // the parameter an error concerns; None unless the error names one (set per instance)
    input_error.setattr("key", m.py().None())?;
    m.add("InputError", input_error)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("SIGMA_POINTS", pdesync::theory::SigmaGrid::DEFAULT_POINTS)?;
    m.add_function(wrap_pyfunction!(batch::simulate_batch, m)?)?;
    m.add_function(wrap_pyfunction!(batch::run, m)?)?;
    m.add_class::<batch::RunResult>()?;
    m.add_class::<sweep::PySweep>()?;
    m.add_function(wrap_pyfunction!(sweep::merge, m)?)?;
    m.add_function(wrap_pyfunction!(analysis::gains, m)?)?;
    m.add_function(wrap_pyfunction!(analysis::constants, m)?)?;
    m.add_function(wrap_pyfunction!(analysis::adapters, m)?)?;
    m.add_function(wrap_pyfunction!(analysis::bench, m)?)?;
    Ok(())
}
