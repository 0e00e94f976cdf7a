//! Results that cannot be silently lost or corrupted: damaged part files (truncated mid-row, a
//! row deleted, one digit changed, emptied, another spec's part, no integrity record) are run
//! again by `--resume`, giving the clean run's tables, and refused by `merge` naming the file;
//! one writer per run directory (advisory locks, also when two start at the same instant, and a
//! killed writer's lock does not block `--resume`); a full or read-only disk gives a one-line
//! error naming the file, keeps every finished part, and `--resume` completes once space is back.

mod common;
use common::sweeps::{SPEC, dir, ok, pdesync, stderr, sweep, write_spec};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn part(out: &Path, c: u64) -> PathBuf {
    out.join("chunks").join(format!("part-{c:06}.csv"))
}

fn copy_dir(from: &Path, to: &Path) {
    let _ = std::fs::remove_dir_all(to);
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap().path();
        let target = to.join(e.file_name().unwrap());
        if e.is_dir() {
            copy_dir(&e, &target);
        } else {
            std::fs::copy(&e, &target).unwrap();
        }
    }
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The damage cases, each applied to chunk 2's part of a finished sweep in `out`; `other` is a
/// finished sweep of another spec.
fn damage(case: &str, out: &Path, other: &Path) {
    let p = part(out, 2);
    let text = String::from_utf8(read(&p)).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    match case {
        "truncated mid-row" => {
            // cut inside the fourth data row, well away from its line ends
            let start: usize = lines[..4].iter().map(|l| l.len() + 1).sum();
            std::fs::write(&p, &text[..start + lines[4].len() / 2]).unwrap();
        }
        "a deleted row" => {
            let mut kept: Vec<&str> = lines.clone();
            kept.remove(3);
            std::fs::write(&p, kept.join("\n") + "\n").unwrap();
        }
        "one changed digit" => {
            // a digit of a metric in the last data row (not the instance id)
            let row = lines.len() - 1;
            let at: usize = lines[..row].iter().map(|l| l.len() + 1).sum::<usize>()
                + lines[row]
                    .rfind(|c: char| c.is_ascii_digit() && c != '9')
                    .unwrap();
            let mut bytes = text.into_bytes();
            bytes[at] += 1;
            std::fs::write(&p, bytes).unwrap();
        }
        "an empty file" => std::fs::write(&p, b"").unwrap(),
        "another spec's part and record" => {
            std::fs::copy(part(other, 2), &p).unwrap();
            std::fs::copy(
                part(other, 2).with_extension("json"),
                p.with_extension("json"),
            )
            .unwrap();
        }
        "another spec's part" => {
            std::fs::copy(part(other, 2), &p).unwrap();
        }
        "no integrity record" => std::fs::remove_file(p.with_extension("json")).unwrap(),
        _ => unreachable!(),
    }
}

const CASES: [&str; 7] = [
    "truncated mid-row",
    "a deleted row",
    "one changed digit",
    "an empty file",
    "another spec's part and record",
    "another spec's part",
    "no integrity record",
];

/// A scratch directory with the spec, a finished sweep of it in chunks of 7, and a finished
/// sweep of another spec (seed 12).
fn finished_sweeps(name: &str) -> (PathBuf, PathBuf, PathBuf, PathBuf) {
    let d = dir(name);
    let spec = write_spec(&d, SPEC);
    let (clean, other) = (d.join("clean"), d.join("other"));
    ok(&sweep(
        &spec,
        &clean,
        &["--set", "chunk=7", "--no-plot"],
        None,
    ));
    let seed = ["--set", "chunk=7", "--set", "seed=12", "--no-plot"];
    ok(&sweep(&spec, &other, &seed, None));
    (d, spec, clean, other)
}

#[test]
fn resume_runs_damaged_parts_again_and_gives_the_clean_tables() {
    let (d, spec, clean, other) = finished_sweeps("damage");
    let table = read(&clean.join("instances.csv"));
    let summary = read(&clean.join("summary.json"));
    for case in CASES {
        let out = d.join("damaged");
        copy_dir(&clean, &out);
        damage(case, &out, &other);
        // a dry run sees the damage and writes nothing
        let o = pdesync()
            .args(["sweep", "--dry-run", "--json", "--set", "chunk=7", "--out"])
            .arg(&out)
            .arg(&spec)
            .output()
            .unwrap();
        ok(&o);
        let plan: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        // a part without its record is an interrupted write (unfinished), not damage
        let interrupted = case == "no integrity record";
        let damaged = if interrupted { vec![] } else { vec![2] };
        assert_eq!(plan["chunks_damaged"], serde_json::json!(damaged), "{case}");
        assert_eq!(plan["chunks_already_finished"], 5, "{case}");
        let o = sweep(
            &spec,
            &out,
            &["--set", "chunk=7", "--no-plot", "--resume"],
            None,
        );
        ok(&o);
        let err = stderr(&o);
        if interrupted {
            assert_eq!(err, "", "{case}");
        } else {
            assert!(
                err.contains("part-000002.csv") && err.contains("running chunk 2 again"),
                "{case}: {err}"
            );
            assert_eq!(err.trim_end().lines().count(), 1, "{case}: {err}");
        }
        assert_eq!(read(&out.join("instances.csv")), table, "{case}");
        assert_eq!(read(&out.join("summary.json")), summary, "{case}");
        let m: serde_json::Value =
            serde_json::from_slice(&read(&out.join("manifest.json"))).unwrap();
        assert_eq!(m["timings"]["chunks_rerun"], !interrupted as u64, "{case}");
        assert_eq!(m["timings"]["chunks_run"], 1, "{case}");
    }
}

#[test]
fn merge_refuses_a_damaged_shard_part_naming_the_file() {
    let (d, spec, whole, other) = finished_sweeps("merge-damage");
    let sharded = d.join("sharded");
    for i in 0..3 {
        let shard = format!("{i}/3");
        ok(&sweep(
            &spec,
            &sharded,
            &["--set", "chunk=7", "--shard", &shard],
            None,
        ));
    }
    let finished = d.join("finished");
    copy_dir(&sharded, &finished);
    for case in CASES {
        let out = d.join("damaged");
        copy_dir(&finished, &out);
        damage(case, &out, &other);
        let o = pdesync()
            .args(["merge", "--no-plot", "--quiet"])
            .arg(&out)
            .output()
            .unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{case}: {err}");
        assert!(
            err.contains("part-000002.csv") && err.contains("nothing was merged"),
            "{case}: {err}"
        );
        assert_eq!(err.trim_end().lines().count(), 1, "{case}: {err}");
        assert!(!out.join("instances.csv").exists(), "{case}");
        assert!(!out.join("summary.json").exists(), "{case}");
        // chunk 2 belongs to shard 2/3: resuming it repairs the part, and the merge equals
        // the unsharded run
        ok(&sweep(
            &spec,
            &out,
            &["--set", "chunk=7", "--shard", "2/3", "--resume"],
            None,
        ));
        ok(&pdesync()
            .args(["merge", "--no-plot", "--quiet"])
            .arg(&out)
            .output()
            .unwrap());
        assert_eq!(
            read(&out.join("instances.csv")),
            read(&whole.join("instances.csv")),
            "{case}"
        );
        assert_eq!(
            read(&out.join("summary.json")),
            read(&whole.join("summary.json")),
            "{case}"
        );
    }
}

/// A sweep that takes a few seconds on one thread (150 chunks of 4 instances).
fn slow_args() -> Vec<&'static str> {
    vec![
        "--set",
        "instances=600",
        "--set",
        "chunk=4",
        "--set",
        "t_end=0.5",
        "--no-plot",
    ]
}

fn spawn_sweep(spec: &Path, out: &Path, extra: &[&str]) -> std::process::Child {
    pdesync()
        .arg("sweep")
        .arg(spec)
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .args(extra)
        .env("RAYON_NUM_THREADS", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn wait_for(p: &Path) {
    let t = Instant::now();
    while !p.exists() {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "{} never appeared",
            p.display()
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn one_writer_per_run_directory() {
    let d = dir("lock");
    let spec = write_spec(&d, SPEC);
    let slow = slow_args();
    let clean = d.join("clean");
    ok(&sweep(&spec, &clean, &slow, Some("2")));

    // a second sweep or a resume into a directory being written is refused
    let out = d.join("busy");
    let mut first = spawn_sweep(&spec, &out, &slow);
    wait_for(&out.join("manifest.json"));
    for extra in [&[][..], &["--resume"][..]] {
        let args: Vec<&str> = slow.iter().copied().chain(extra.iter().copied()).collect();
        let o = sweep(&spec, &out, &args, None);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(
            stderr(&o).contains("in use by another pdesync"),
            "{}",
            stderr(&o)
        );
        assert_eq!(stderr(&o).trim_end().lines().count(), 1);
    }
    // killed mid-sweep: its lock goes with it, and --resume completes to the clean tables
    first.kill().unwrap();
    first.wait().unwrap();
    assert!(
        !out.join("instances.csv").exists(),
        "the sweep was not interrupted"
    );
    let resume: Vec<&str> = slow.iter().copied().chain(["--resume"]).collect();
    ok(&sweep(&spec, &out, &resume, Some("2")));
    assert_eq!(
        read(&out.join("instances.csv")),
        read(&clean.join("instances.csv"))
    );

    // two sweeps started at the same instant: exactly one runs, the other is refused
    let out = d.join("race");
    let a = spawn_sweep(&spec, &out, &slow);
    let b = spawn_sweep(&spec, &out, &slow);
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    let codes = [a.status.code(), b.status.code()];
    assert!(
        codes.contains(&Some(0)) && codes.contains(&Some(2)),
        "{codes:?}: {} / {}",
        stderr(&a),
        stderr(&b)
    );
    let loser = if a.status.success() { &b } else { &a };
    let err = stderr(loser);
    assert!(
        err.contains("in use by another pdesync") || err.contains("already holds a sweep"),
        "{err}"
    );
    assert_eq!(
        read(&out.join("instances.csv")),
        read(&clean.join("instances.csv"))
    );

    // shards of one sweep run side by side; the same shard twice, or a merge beside them, not
    let out = d.join("shards");
    let shard = |i: &'static str| -> Vec<&'static str> {
        slow.iter().copied().chain(["--shard", i]).collect()
    };
    let mut s0 = spawn_sweep(&spec, &out, &shard("0/2"));
    wait_for(&out.join("shards").join("shard-00000-of-00002.json"));
    let o = sweep(&spec, &out, &shard("0/2"), None);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("in use by another pdesync"),
        "{}",
        stderr(&o)
    );
    let o = pdesync().arg("merge").arg(&out).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("in use by another pdesync"),
        "{}",
        stderr(&o)
    );
    ok(&sweep(&spec, &out, &shard("1/2"), Some("1")));
    assert!(s0.wait().unwrap().success());
    ok(&pdesync()
        .args(["merge", "--no-plot", "--quiet"])
        .arg(&out)
        .output()
        .unwrap());
    assert_eq!(
        read(&out.join("instances.csv")),
        read(&clean.join("instances.csv"))
    );
}

/// A tmpfs mounted for the test, unmounted when dropped.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(at: &Path, size: &str) -> Option<Tmpfs> {
        std::fs::create_dir_all(at).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(at)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| Tmpfs(at.to_path_buf()))
    }

    fn remount(&self, options: &str) {
        let s = Command::new("mount")
            .args(["-o", &format!("remount,{options}")])
            .arg(&self.0)
            .status()
            .unwrap();
        assert!(s.success(), "remount {options}");
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn a_full_or_read_only_disk_loses_nothing_and_resume_completes() {
    let d = dir("full");
    let spec = write_spec(&d, SPEC);
    let clean = d.join("clean");
    ok(&sweep(
        &spec,
        &clean,
        &["--set", "chunk=4", "--no-plot"],
        None,
    ));
    // 10 parts of about 9 KB each: 48 KiB hold the manifest and a few parts, not all
    let Some(fs) = Tmpfs::mount(&d.join("mnt"), "48k") else {
        assert!(
            std::env::var_os("PDESYNC_REQUIRE_TMPFS").is_none(),
            "cannot mount a tmpfs (PDESYNC_REQUIRE_TMPFS is set)"
        );
        eprintln!("skipped: mounting a tmpfs needs root");
        return;
    };
    let out = fs.0.join("run");
    let args = ["--set", "chunk=4", "--no-plot"];
    let o = sweep(&spec, &out, &args, None);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.contains(&out.display().to_string()) && err.contains("No space left"),
        "{err}"
    );
    // every part on disk passed its checks (none half-written), at least one finished
    let plan = |out: &Path| -> serde_json::Value {
        let o = pdesync()
            .args(["sweep", "--dry-run", "--json", "--set", "chunk=4", "--out"])
            .arg(out)
            .arg(&spec)
            .output()
            .unwrap();
        ok(&o);
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let p = plan(&out);
    assert_eq!(p["chunks_damaged"], serde_json::json!([]));
    let finished = p["chunks_already_finished"].as_u64().unwrap();
    assert!((1..10).contains(&finished), "{finished} parts finished");
    // read-only: the same one-line refusal, nothing lost
    fs.remount("ro");
    let resume = ["--set", "chunk=4", "--no-plot", "--resume"];
    let o = sweep(&spec, &out, &resume, None);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(stderr(&o).trim_end().lines().count(), 1, "{}", stderr(&o));
    assert!(
        stderr(&o).contains(&out.display().to_string()),
        "{}",
        stderr(&o)
    );
    assert_eq!(plan(&out)["chunks_already_finished"], finished);
    // space is back: resume completes to the clean run's tables
    fs.remount("rw,size=4m");
    let o = sweep(&spec, &out, &resume, None);
    ok(&o);
    assert_eq!(
        read(&out.join("instances.csv")),
        read(&clean.join("instances.csv"))
    );
    assert_eq!(
        read(&out.join("summary.json")),
        read(&clean.join("summary.json"))
    );
    let m: serde_json::Value = serde_json::from_slice(&read(&out.join("manifest.json"))).unwrap();
    assert_eq!(m["timings"]["chunks_resumed"], finished);
}
