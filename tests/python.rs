//! The Python package end to end: creates a virtual environment under `target/`, installs
//! `python/` into it with pip (maturin, the build backend, and numpy, pandas, matplotlib and
//! pytest come from the package registry) and runs its pytest suite (`python/tests`), which
//! compares the bindings with this build's `pdesync` binary.
//!
//! Without Python 3 (with venv and pip) or without the registry the test prints a notice and
//! passes, unless `PDESYNC_REQUIRE_PYTHON=1` (set by `.ci/run`). The build of the extension
//! reuses the library this test build compiled: python/ is a member of the workspace and the
//! two resolve the same features (see the root Cargo.toml's dev-dependencies).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn required() -> bool {
    std::env::var("PDESYNC_REQUIRE_PYTHON").is_ok_and(|v| v == "1")
}

/// Skips (or fails, when required) with a notice.
fn unavailable(why: &str) {
    assert!(!required(), "PDESYNC_REQUIRE_PYTHON=1 but {why}");
    eprintln!("{why}: the Python tests are skipped (set PDESYNC_REQUIRE_PYTHON=1 to fail instead)");
}

fn run(cmd: &mut Command) -> Output {
    let shown = format!("{cmd:?}");
    cmd.output()
        .unwrap_or_else(|e| panic!("cannot start {shown}: {e}"))
}

fn tail(o: &Output) -> String {
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(60)..].join("\n")
}

#[test]
fn the_python_package_installs_and_its_tests_pass() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let python = std::env::var("PDESYNC_PYTHON").unwrap_or_else(|_| "python3".into());
    let probe = Command::new(&python)
        .args(["-c", "import sys, venv; assert sys.version_info >= (3, 9)"])
        .output();
    if !probe.is_ok_and(|o| o.status.success()) {
        unavailable(&format!("no Python >= 3.9 with venv ('{python}')"));
        return;
    }
    let venv: PathBuf = repo.join("target").join("python-venv");
    let bin = venv.join("bin");
    if !bin.join("python").exists() {
        let o = run(Command::new(&python).arg("-m").arg("venv").arg(&venv));
        assert!(o.status.success(), "python -m venv: {}", tail(&o));
    }
    let py = bin.join("python");
    // the test extras: pytest, pandas, matplotlib (numpy is the package's own dependency)
    let o = run(Command::new(&py)
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
        ])
        .arg(format!("{}[test]", repo.join("python").display()))
        .env("PIP_NO_INPUT", "1"));
    if !o.status.success() {
        let text = tail(&o);
        let offline = [
            "Could not find a version",
            "No matching distribution",
            "Failed to establish",
            "Temporary failure in name resolution",
            "Network is unreachable",
        ]
        .iter()
        .any(|m| text.contains(m));
        if offline {
            unavailable(&format!("pip cannot reach the package registry:\n{text}"));
            return;
        }
        panic!("pip install ./python failed:\n{text}");
    }
    let o = run(Command::new(&py)
        .args(["-m", "pytest", "-q", "-p", "no:cacheprovider"])
        .arg(repo.join("python").join("tests"))
        .env("PDESYNC_CLI", env!("CARGO_BIN_EXE_pdesync"))
        .current_dir(repo));
    assert!(o.status.success(), "pytest python/tests:\n{}", tail(&o));
    eprintln!("{}", tail(&o));
}
