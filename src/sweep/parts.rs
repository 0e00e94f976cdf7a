//! Part files: one CSV per chunk of instances (`chunks/part-NNNNNN.csv`), each with an
//! integrity record beside it (`chunks/part-NNNNNN.json`: the chunk, its first instance, the
//! row count, the byte length, a CRC-32 of the bytes and the fingerprint of the spec that wrote
//! it). Both are written atomically, the record after the part, so a part without a record
//! (an interruption between the two) counts as unfinished. A chunk counts as finished only when
//! its part reads back with the recorded length and checksum, the record belongs to this spec
//! and this chunk, and the rows are the chunk's instances in order under the table's header.

use crate::error::{Error, Result};
use crate::reports::{sweep_table, write_atomic, write_json};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub fn part_path(dir: &Path, chunk: u64) -> PathBuf {
    dir.join("chunks").join(format!("part-{chunk:06}.csv"))
}

pub fn record_path(dir: &Path, chunk: u64) -> PathBuf {
    dir.join("chunks").join(format!("part-{chunk:06}.json"))
}

/// CRC-32 (IEEE) of some bytes, as eight hex digits.
pub fn checksum(bytes: &[u8]) -> String {
    format!("{:08x}", crc32fast::hash(bytes))
}

/// The integrity record of one part file.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PartRecord {
    pub chunk: u64,
    /// Global id of the part's first instance.
    pub first: u64,
    pub rows: u64,
    pub bytes: u64,
    /// CRC-32 of the part's bytes.
    pub crc32: String,
    /// Fingerprint of the spec that wrote the part ([`super::Sweep::fingerprint`]).
    pub spec: String,
}

/// What is expected of chunk `chunk`'s part.
#[derive(Clone, Debug)]
pub struct Expected<'a> {
    pub chunk: u64,
    pub first: u64,
    pub rows: u64,
    pub spec: &'a str,
    /// The spec's fingerprint before sweeps could grow (`instances` included), also accepted.
    pub legacy_spec: &'a str,
    pub header: &'a [String],
}

/// The state of one chunk's part on disk.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PartState {
    Finished,
    /// No part file (the chunk has not run, or it was interrupted before its part was written).
    Missing,
    /// A part file without its integrity record: the writer stopped between the two (killed,
    /// disk full). The chunk has to run again; nothing finished was lost.
    Unrecorded,
    /// A part file that cannot be trusted, and why.
    Damaged(String),
}

/// Writes chunk `e.chunk`'s rows as its part file, then its integrity record.
pub fn write_part(dir: &Path, e: &Expected, rows: &[Vec<f64>]) -> Result<()> {
    let path = part_path(dir, e.chunk);
    let enc = |e: csv::Error| Error::Encode {
        path: path.clone(),
        message: e.to_string(),
    };
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(e.header).map_err(enc)?;
    for r in rows {
        w.write_record(r.iter().map(|&v| sweep_table::field(v)))
            .map_err(enc)?;
    }
    let bytes = w.into_inner().map_err(|err| Error::Encode {
        path: path.clone(),
        message: err.to_string(),
    })?;
    write_atomic(&path, &bytes)?;
    let record = PartRecord {
        chunk: e.chunk,
        first: e.first,
        rows: rows.len() as u64,
        bytes: bytes.len() as u64,
        crc32: checksum(&bytes),
        spec: e.spec.to_string(),
    };
    write_json(&record_path(dir, e.chunk), &record)
}

/// Removes chunk `chunk`'s part and record (a part superseded by a grown sweep).
pub fn remove_part(dir: &Path, chunk: u64) -> Result<()> {
    for path in [record_path(dir, chunk), part_path(dir, chunk)] {
        match std::fs::remove_file(&path) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(crate::error::Error::remove(path, e)),
        }
    }
    Ok(())
}

/// Checks chunk `e.chunk`'s part against its record and what the spec expects.
pub fn check_part(dir: &Path, e: &Expected) -> PartState {
    let path = part_path(dir, e.chunk);
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(err) if err.kind() == std::io::ErrorKind::NotFound => return PartState::Missing,
        Err(err) => return PartState::Damaged(format!("cannot be read ({err})")),
    };
    let damaged = |why: String| PartState::Damaged(why);
    let record_file = record_path(dir, e.chunk);
    let record: PartRecord = match std::fs::read(&record_file) {
        Ok(r) => match serde_json::from_slice(&r) {
            Ok(rec) => rec,
            Err(_) => {
                return damaged(format!(
                    "its record {} is unreadable",
                    record_file.display()
                ));
            }
        },
        Err(err) if err.kind() == std::io::ErrorKind::NotFound => return PartState::Unrecorded,
        Err(err) => {
            return damaged(format!(
                "its record {} cannot be read ({err})",
                record_file.display()
            ));
        }
    };
    if record.spec != e.spec && record.spec != e.legacy_spec {
        return damaged("was written by another sweep spec".into());
    }
    if record.chunk != e.chunk || record.first != e.first || record.rows != e.rows {
        return damaged(format!(
            "its record is for chunk {} ({} rows from instance {}), expected chunk {} ({} rows from instance {})",
            record.chunk, record.rows, record.first, e.chunk, e.rows, e.first
        ));
    }
    if bytes.len() as u64 != record.bytes {
        let how = if (bytes.len() as u64) < record.bytes {
            "truncated"
        } else {
            "longer than recorded"
        };
        return damaged(format!(
            "{how}: {} bytes, {} recorded",
            bytes.len(),
            record.bytes
        ));
    }
    let crc = checksum(&bytes);
    if crc != record.crc32 {
        return damaged(format!(
            "checksum {crc} differs from the recorded {}",
            record.crc32
        ));
    }
    // the rows themselves: the table's header, then the chunk's instances in order
    match rows_of(&bytes, e) {
        Ok(()) => PartState::Finished,
        Err(why) => damaged(why),
    }
}

fn rows_of(bytes: &[u8], e: &Expected) -> std::result::Result<(), String> {
    let mut rd = csv::Reader::from_reader(bytes);
    let header = rd.headers().map_err(|err| err.to_string())?;
    if header.len() != e.header.len() || header.iter().zip(e.header).any(|(a, b)| a != b) {
        return Err("its header is not this sweep's table header".into());
    }
    let mut n = 0u64;
    for rec in rd.records() {
        let rec = rec.map_err(|err| format!("row {}: {err}", n + 1))?;
        let id: Option<u64> = rec.get(0).and_then(|v| v.parse().ok());
        if id != Some(e.first + n) {
            return Err(format!(
                "row {} is instance {}, expected {}",
                n + 1,
                rec.get(0).unwrap_or("?"),
                e.first + n
            ));
        }
        n += 1;
    }
    if n != e.rows {
        return Err(format!("{n} rows, expected {}", e.rows));
    }
    Ok(())
}

/// The rows of a verified part, as numbers (NaN for empty fields).
pub fn read_rows(
    dir: &Path,
    chunk: u64,
    f: &mut dyn FnMut(&csv::StringRecord) -> Result<()>,
) -> Result<u64> {
    let path = part_path(dir, chunk);
    let bad = |e: csv::Error| Error::input(format!("{}: {e}", path.display()));
    let mut rd = csv::Reader::from_path(&path).map_err(bad)?;
    let mut n = 0;
    for rec in rd.records() {
        f(&rec.map_err(bad)?)?;
        n += 1;
    }
    Ok(n)
}

/// Removes the temporaries of parts and records that were being written when a sweep was
/// interrupted.
pub fn remove_temporaries(dir: &Path) {
    if let Ok(entries) = std::fs::read_dir(dir.join("chunks")) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.contains(".csv.tmp") || name.contains(".json.tmp") {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}
