//! Run directories that know what they are: every directory pdesync writes (a run, a sweep,
//! exact gains, the paper's figures, a scaling study) records its kind in `.pdesync-kind`, and
//! a command refuses a directory of another kind, or a non-empty one pdesync did not write,
//! with one line naming what is there. `--force` lets a command write there anyway, except into
//! a sweep's directory (its chunks are never replaced); exact gains may join a sweep's
//! directory, where `crate::sweep::check_gains_fit` decides.

use super::{write_atomic, written_by};
use crate::error::{Error, Result};
use std::fs;
use std::path::Path;

/// The file that records a directory's kind.
pub const KIND_FILE: &str = ".pdesync-kind";

/// The kinds, as the commands that write them: `run`, `sweep`, `gains`, `figures`,
/// `bench --scaling`.
pub const KINDS: [&str; 5] = ["run", "sweep", "gains", "figures", "bench --scaling"];

/// The kind of `dir`: its `.pdesync-kind`, else (directories written before the marker) its
/// manifest's command, a sweep's `chunks/` or `shards/`, the figures' `fig1.png`, a scaling
/// study's `scaling.json` or a lone `gains.json`.
pub fn kind_of(dir: &Path) -> Option<String> {
    if let Ok(k) = fs::read_to_string(dir.join(KIND_FILE)) {
        return Some(k.trim().to_string());
    }
    // a merged sweep's manifest says "sweep + merge"
    if let Some(c) = written_by(dir) {
        return Some(if c.starts_with("sweep") {
            "sweep".into()
        } else {
            c
        });
    }
    let has = |name: &str| dir.join(name).exists();
    let legacy = if has("chunks") || has("shards") {
        "sweep"
    } else if has("fig1.png") {
        "figures"
    } else if has("scaling.json") {
        "bench --scaling"
    } else if has("gains.json") {
        "gains"
    } else {
        return None;
    };
    Some(legacy.into())
}

/// What a command of `kind` writes, for the messages.
fn output_of(kind: &str) -> &'static str {
    match kind {
        "run" => "a run",
        "sweep" => "a sweep",
        "gains" => "exact gains",
        "figures" => "the figures",
        "bench --scaling" => "a scaling study",
        _ => "this command's output",
    }
}

/// Refuses `dir` for a command of kind `kind` when it holds another kind's output or, not
/// empty, nothing pdesync wrote; `force` allows both except a sweep's directory. A missing or
/// empty directory, or one of the same kind (the command's own business), passes.
pub fn check_dir(dir: &Path, kind: &str, force: bool) -> Result<()> {
    let Ok(entries) = fs::read_dir(dir) else {
        return Ok(());
    };
    let shown = dir.display();
    let ours = output_of(kind);
    // every kind but a sweep has --force (a sweep never writes over another command's files)
    let way_out = if kind == "sweep" {
        "choose another --out"
    } else {
        "choose another --out, or --force to write there anyway"
    };
    match kind_of(dir) {
        Some(k) if k == kind => Ok(()),
        // exact gains beside a sweep: its plots draw them (the fit is checked by the caller)
        Some(k) if k == "sweep" && kind == "gains" => Ok(()),
        Some(k) if k == "sweep" => Err(Error::input(format!(
            "'{shown}' holds the output of 'pdesync sweep' (its chunks and manifest.json); {ours} would mix its files with it and is never written there: choose another --out"
        ))),
        Some(_) if force => Ok(()),
        Some(k) => Err(Error::input(format!(
            "'{shown}' holds the output of 'pdesync {k}'; {ours} would mix its files with it: {way_out}"
        ))),
        None => {
            let mut names: Vec<String> = entries
                .flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                // pdesync's own files of a writer that is starting right now: the kind file,
                // its temporary, the write probe, a sweep's lock (two sweeps started at the
                // same instant: the lock refuses the second, not this check)
                .filter(|n| !n.starts_with(".pdesync-") && n != ".lock")
                .collect();
            if names.is_empty() || force {
                return Ok(());
            }
            names.sort();
            let more = names.len().saturating_sub(3);
            names.truncate(3);
            Err(Error::input(format!(
                "'{shown}' is not empty ({}{}) and was not written by pdesync; {ours} would mix its files with them: {way_out}",
                names.join(", "),
                if more > 0 {
                    format!(" and {more} more")
                } else {
                    String::new()
                }
            )))
        }
    }
}

/// Records `kind` in `dir` (created by the caller) unless it already has a kind, recorded or
/// detected (exact gains beside a sweep leave it a sweep; a forced write leaves the old kind).
pub fn mark_dir(dir: &Path, kind: &str) -> Result<()> {
    if kind_of(dir).is_some() {
        return Ok(());
    }
    write_atomic(&dir.join(KIND_FILE), format!("{kind}\n").as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("pdesync-kind-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn kinds_are_recorded_and_other_kinds_refused() {
        let d = scratch("kinds");
        // empty: anything may write; then it is a figures directory
        check_dir(&d, "figures", false).unwrap();
        mark_dir(&d, "figures").unwrap();
        assert_eq!(kind_of(&d).as_deref(), Some("figures"));
        check_dir(&d, "figures", false).unwrap();
        let e = check_dir(&d, "run", false).unwrap_err().to_string();
        assert!(
            e.contains("holds the output of 'pdesync figures'") && e.contains("--force"),
            "{e}"
        );
        check_dir(&d, "run", true).unwrap();
        // a sweep is never forced; gains may join it
        let s = scratch("sweep");
        fs::create_dir(s.join("chunks")).unwrap();
        assert_eq!(kind_of(&s).as_deref(), Some("sweep"));
        let e = check_dir(&s, "run", true).unwrap_err().to_string();
        assert!(e.contains("never written there"), "{e}");
        check_dir(&s, "gains", false).unwrap();
        mark_dir(&s, "sweep").unwrap();
        mark_dir(&s, "gains").unwrap();
        assert_eq!(kind_of(&s).as_deref(), Some("sweep"));
        // a foreign non-empty directory names what is there
        let f = scratch("foreign");
        for n in ["a.txt", "b.txt", "c.txt", "d.txt"] {
            fs::write(f.join(n), b"x").unwrap();
        }
        let e = check_dir(&f, "gains", false).unwrap_err().to_string();
        assert!(
            e.contains("(a.txt, b.txt, c.txt and 1 more) and was not written by pdesync"),
            "{e}"
        );
        check_dir(&f, "gains", true).unwrap();
        // a writer starting in an empty directory leaves only pdesync's own names for a moment
        let w = scratch("starting");
        for n in [".pdesync-kind.tmp123", ".pdesync-write-test", ".lock"] {
            fs::write(w.join(n), b"").unwrap();
        }
        check_dir(&w, "sweep", false).unwrap();
        let _ = fs::remove_dir_all(w);
        for d in [d, s, f] {
            let _ = fs::remove_dir_all(d);
        }
    }
}
