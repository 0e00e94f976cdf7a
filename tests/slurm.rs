//! `examples/sweeps/slurm.sbatch` on a real single-node Slurm (Debian's slurmctld, slurmd and
//! munge, started by tests/slurm/cluster.sh): a job array of shards and the afterok merge give
//! the tables of an unsharded run, byte for byte.
//!
//! Without Slurm installed the test prints a notice and passes, unless
//! `PDESYNC_REQUIRE_SLURM=1` (set by `.ci/run`, which installs the packages).

use std::path::{Path, PathBuf};
use std::process::Command;

const SPEC: &str = r#"
scenario = "paper"
instances = 45
chunk = 8
seed = 2027
grid = 20
dt = 1e-3
t_end = 0.2
random_phases = true

[amplitudes]
D1 = { dist = "uniform", low = 0, high = 5 }
A = { dist = "log_uniform", low = 0.1, high = 4 }

[gains]
shared = { dist = "uniform", low = 0.05, high = 0.95 }

[noise]
hold = 0.005
d1 = { dist = "uniform", low = 0, high = 2 }
"#;

fn have(program: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {program}")])
        .output()
        .is_ok_and(|o| o.status.success())
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn a_slurm_array_and_its_merge_equal_an_unsharded_run() {
    let required = std::env::var("PDESYNC_REQUIRE_SLURM").is_ok_and(|v| v == "1");
    let missing: Vec<&str> = ["slurmctld", "slurmd", "sbatch", "munged"]
        .into_iter()
        .filter(|p| !have(p))
        .collect();
    if !missing.is_empty() {
        assert!(
            !required,
            "PDESYNC_REQUIRE_SLURM=1 but {missing:?} are not installed"
        );
        eprintln!(
            "no Slurm ({missing:?} missing): test skipped (set PDESYNC_REQUIRE_SLURM=1 to fail instead)"
        );
        return;
    }
    let d: PathBuf = std::env::temp_dir().join(format!("pdesync-slurm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let spec = d.join("spec.toml");
    std::fs::write(&spec, SPEC).unwrap();
    let bin = env!("CARGO_BIN_EXE_pdesync");

    let whole = d.join("whole");
    let o = Command::new(bin)
        .args(["sweep", "--quiet"])
        .arg(&spec)
        .arg("--out")
        .arg(&whole)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let sharded = d.join("sharded");
    let o = Command::new("bash")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/slurm/cluster.sh"
        ))
        .arg(d.join("cluster"))
        .arg(&spec)
        .arg(&sharded)
        .arg(bin)
        .arg("3")
        .output()
        .unwrap();
    let log = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success(), "the Slurm run failed:\n{log}");
    eprintln!("{}", log.trim());

    // three shards ran as array tasks, each with its own manifest, and the merge completed
    // (the shards' manifests; their lock files lie beside them)
    let shards: Vec<_> = std::fs::read_dir(sharded.join("shards"))
        .unwrap()
        .flatten()
        .filter(|e| e.path().extension().is_some_and(|x| x == "json"))
        .collect();
    assert_eq!(shards.len(), 3);
    for s in &shards {
        let m: serde_json::Value = serde_json::from_slice(&read(&s.path())).unwrap();
        assert_eq!(m["shard"]["count"], 3);
        assert_eq!(m["complete"], true);
    }
    let manifest: serde_json::Value =
        serde_json::from_slice(&read(&sharded.join("manifest.json"))).unwrap();
    assert_eq!(manifest["complete"], true);
    for f in ["instances.csv", "summary.json"] {
        assert!(
            read(&sharded.join(f)) == read(&whole.join(f)),
            "{f} of the Slurm run differs from the unsharded run's"
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}
