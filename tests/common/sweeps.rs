//! Helpers of the sweep tests: the binary, scratch directories, a spec, file snapshots.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A small sweep of the paper's scenario: 40 instances, every distribution kind, random phases
/// and the random term; the backend pinned to the CPU.
pub const SPEC: &str = r#"
scenario = "paper"
instances = 40
seed = 11
grid = 24
dt = 1e-3
t_end = 0.3
random_phases = true
# pinned: the tests compare with "the CPU" (on a machine with a GPU, auto would pick it)
backend = "cpu"

[amplitudes]
D1 = { dist = "uniform", low = 0, high = 5 }
A = { dist = "log_uniform", low = 0.1, high = 4 }
A0 = { dist = "choice", values = [0, 3, 5] }

[gains]
shared = { dist = "uniform", low = 0.05, high = 0.95 }

# the bounded random term: every equality below holds for the noise draws too
[noise]
hold = 0.002
d0 = { dist = "uniform", low = 0, high = 2 }
d1 = { dist = "fixed", value = 1 }
f = { dist = "log_uniform", low = 0.1, high = 1 }
"#;

pub fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pdesync-sweep-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub fn sweep(spec: &Path, out: &Path, extra: &[&str], threads: Option<&str>) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_pdesync"));
    cmd.arg("sweep")
        .arg(spec)
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .args(extra);
    if let Some(t) = threads {
        cmd.env("RAYON_NUM_THREADS", t);
    }
    cmd.output().unwrap()
}

pub fn write_spec(d: &Path, text: &str) -> PathBuf {
    write_named(d, "spec.toml", text)
}

pub fn write_named(d: &Path, name: &str, text: &str) -> PathBuf {
    let p = d.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Every file under a directory with its bytes.
pub fn snapshot(d: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![d.to_path_buf()];
    while let Some(p) = stack.pop() {
        for e in std::fs::read_dir(&p).unwrap() {
            let e = e.unwrap().path();
            if e.is_dir() {
                stack.push(e);
            } else {
                out.insert(
                    e.strip_prefix(d).unwrap().to_path_buf(),
                    std::fs::read(&e).unwrap(),
                );
            }
        }
    }
    out
}

pub fn ok(o: &Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// The binary under test.
pub fn pdesync() -> Command {
    Command::new(env!("CARGO_BIN_EXE_pdesync"))
}

/// Stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}
