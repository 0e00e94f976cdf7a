//! The `pdesync` binary: everything happens in [`pdesync::main_with_args`] (the crate's
//! private `cli` module); main only sets the exit code.

/// mimalloc for the binary (a library user keeps their own allocator). A run's results are
/// many small vectors per instance (sups, snapshots, the theorem reports), allocated on the
/// worker threads and freed on the main one; glibc's allocator spent a measurable share of a
/// run on them (docs/benchmarks-log.md).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    quiet_wayland_probe();
    let code = pdesync::main_with_args(std::env::args_os());
    std::process::ExitCode::from(code as u8)
}

/// Looking for GPU adapters loads the Vulkan drivers, and Mesa's probe for a Wayland display
/// prints "error: XDG_RUNTIME_DIR is invalid or not set in the environment." twice when the
/// variable is unset (batch jobs, containers, CI) — a message that reads like a pdesync error
/// and means nothing for compute. With the variable pointing at the temporary directory the
/// probe finds no display and stays silent; a valid value is left alone.
fn quiet_wayland_probe() {
    let valid =
        std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| std::path::Path::new(&d).is_dir());
    if !valid {
        // SAFETY: called first thing in main, before any other thread exists.
        unsafe { std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir()) };
    }
}
