//! The `pdesync` binary: everything happens in [`pdesync::cli`]; main only sets the exit code.
fn main() -> std::process::ExitCode {
    let code = pdesync::cli::main_with_args(std::env::args_os());
    std::process::ExitCode::from(code as u8)
}
