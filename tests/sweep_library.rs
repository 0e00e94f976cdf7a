//! The sweep engine from Rust alone (no binary): run, resume and merge a sharded sweep, and get
//! the command line's tables bit for bit.

mod common;
use common::sweeps::{SPEC, dir, ok, sweep, write_spec};
use pdesync::sweep::{Event, Formats, Shard, Summary, Sweep, SweepSpec, merge};
use std::sync::Mutex;

fn spec(chunk: u64) -> SweepSpec {
    SweepSpec::parse(SPEC, &[format!("chunk={chunk}")], "SPEC").unwrap()
}

fn read(p: &std::path::Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn a_library_sweep_runs_resumes_and_merges_to_the_cli_tables() {
    let d = dir("library");
    // the command line's unsharded run
    let spec_file = write_spec(&d, SPEC);
    let cli = d.join("cli");
    ok(&sweep(
        &spec_file,
        &cli,
        &["--set", "chunk=6", "--no-plot", "--jsonl"],
        None,
    ));

    // the same sweep from the library, with its progress
    let lib = d.join("lib");
    let seen = Mutex::new(Vec::new());
    let on = |e: Event| {
        if let Event::Progress { done, total } = e {
            seen.lock().unwrap().push((done, total));
        }
    };
    let formats = Formats {
        jsonl: true,
        parquet: false,
    };
    let s = Sweep::new(spec(6), &lib)
        .unwrap()
        .with_formats(formats)
        .unwrap();
    let outcome = s.run(false, &on).unwrap();
    assert_eq!(outcome.chunks, 7);
    assert_eq!(outcome.chunks_run, 7);
    assert_eq!(outcome.backend, "cpu");
    for f in ["instances.csv", "instances.jsonl", "summary.json"] {
        assert_eq!(read(&lib.join(f)), read(&cli.join(f)), "{f}");
    }
    let summary = outcome.summary.unwrap();
    assert_eq!(Summary::read(&lib).unwrap(), summary);
    assert_eq!(summary.instances, 40);
    let seen = seen.into_inner().unwrap();
    assert_eq!(seen.iter().map(|p| p.0).max(), Some(40));
    assert!(seen.iter().all(|&(_, total)| total == 40));
    // a finished run is refused unless resumed; resumed, it keeps every chunk
    let again = s.run(false, &|_| {}).unwrap_err().to_string();
    assert!(again.contains("already holds a sweep"), "{again}");
    let resumed = s.run(true, &|_| {}).unwrap();
    assert_eq!((resumed.chunks_run, resumed.chunks_resumed), (0, 7));
    assert_eq!(
        read(&lib.join("instances.csv")),
        read(&cli.join("instances.csv"))
    );

    // three shards; shard 1 loses a part (an interrupted run) and is resumed
    let sharded = d.join("sharded");
    for i in 0..3 {
        let shard = Sweep::new(spec(6), &sharded)
            .unwrap()
            .with_shard(Some(Shard::new(i, 3).unwrap()));
        let o = shard.run(false, &|_| {}).unwrap();
        assert!(o.summary.is_none());
        assert_eq!(o.chunks_run, [3, 2, 2][i as usize]);
    }
    let lost = sharded.join("chunks").join("part-000004.csv");
    std::fs::remove_file(&lost).unwrap();
    let e = merge(&sharded, formats, &|_| {}).unwrap_err().to_string();
    assert!(
        e.contains("part-000004.csv") && e.contains("nothing was merged"),
        "{e}"
    );
    let shard1 = Sweep::new(spec(6), &sharded)
        .unwrap()
        .with_shard(Some(Shard::parse("1/3").unwrap()));
    assert_eq!(shard1.plan().chunks_already_finished, 1);
    let o = shard1.run(true, &|_| {}).unwrap();
    assert_eq!((o.chunks_run, o.chunks_resumed), (1, 1));
    let merged = merge(&sharded, formats, &|_| {}).unwrap();
    assert_eq!(merged.shards, 3);
    assert_eq!(merged.backends, vec!["cpu".to_string()]);
    for f in ["instances.csv", "instances.jsonl", "summary.json"] {
        assert_eq!(read(&sharded.join(f)), read(&cli.join(f)), "{f}");
    }
    assert_eq!(merged.summary, summary);
}

#[test]
fn a_cancelled_batch_stops_with_interrupted_from_another_thread() {
    use pdesync::batch::Cancel;
    use pdesync::{Amplitudes, Error, Precision, backend::cpu};
    let amps = Amplitudes {
        D0: 1.0,
        D1: 1.0,
        A: 2.0,
        A0: 3.0,
        A1: 3.0,
    };
    // a horizon of 10^6 steps (about a minute per instance here): only the flag can end it
    let cancel = Cancel::new();
    let batch = common::paper_batch(amps, 20, 1e-3, 1000.0, 1.0).with_cancel(cancel.clone());
    let already = Cancel::new();
    already.cancel();
    let e = cpu::run(&batch.clone().with_cancel(already), Precision::F64, None).unwrap_err();
    assert!(matches!(e, Error::Interrupted), "{e}");
    let stopper = std::thread::spawn(move || {
        std::thread::sleep(std::time::Duration::from_millis(200));
        cancel.cancel();
    });
    let e = cpu::run(&batch, Precision::F32, None).unwrap_err();
    stopper.join().unwrap();
    assert!(matches!(e, Error::Interrupted), "{e}");
    assert_eq!(e.to_string(), "interrupted");
}

#[test]
fn a_sweep_cancelled_after_its_first_chunk_resumes_to_the_clean_tables() {
    use pdesync::batch::Cancel;
    let d = dir("cancelled");
    let clean = d.join("clean");
    Sweep::new(spec(6), &clean)
        .unwrap()
        .run(false, &|_| {})
        .unwrap();
    // cancelled from the progress of the first chunk (a sweep runs its chunks one after the
    // other): that chunk's part is written, the next chunk stops before it starts
    let cut = d.join("cut");
    let cancel = Cancel::new();
    let s = Sweep::new(spec(6), &cut)
        .unwrap()
        .with_cancel(cancel.clone());
    let on = |e: Event| {
        if let Event::Progress { done, .. } = e
            && done >= 6
        {
            cancel.cancel();
        }
    };
    let e = s.run(false, &on).unwrap_err();
    assert!(matches!(e, pdesync::Error::Interrupted), "{e}");
    assert!(!cut.join("instances.csv").exists());
    let parts = std::fs::read_dir(cut.join("chunks"))
        .unwrap()
        .filter(|e| {
            let name = e.as_ref().unwrap().file_name();
            let name = name.to_string_lossy().into_owned();
            name.starts_with("part-") && name.ends_with(".csv")
        })
        .count();
    assert_eq!(parts, 1, "only the first chunk finished");
    let resumed = Sweep::new(spec(6), &cut)
        .unwrap()
        .run(true, &|_| {})
        .unwrap();
    assert_eq!((resumed.chunks_run, resumed.chunks_resumed), (6, 1));
    for f in ["instances.csv", "summary.json"] {
        assert_eq!(read(&cut.join(f)), read(&clean.join(f)), "{f}");
    }
}
