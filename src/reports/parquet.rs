//! The per-instance table as Apache Parquet (`instances.parquet`, cargo feature `parquet`):
//! `instance` as a required INT64, every other column an optional DOUBLE, null where a value
//! does not exist (the CSV's empty fields). One row group per chunk of the sweep, so memory
//! stays at one chunk of rows however many instances there are.

use crate::error::{Error, Result};
use parquet::basic::Compression;
use parquet::data_type::{DoubleType, Int64Type};
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::parser::parse_message_type;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub struct ParquetTable {
    path: PathBuf,
    writer: SerializedFileWriter<File>,
    columns: usize,
}

impl ParquetTable {
    /// A new table at `path` (the caller renames it into place when complete).
    pub fn create(path: &Path, header: &[String]) -> Result<ParquetTable> {
        let enc = |e: parquet::errors::ParquetError| Error::Encode {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let mut schema = String::from("message instances {\n  required int64 instance;\n");
        for name in &header[1..] {
            schema.push_str(&format!("  optional double {name};\n"));
        }
        schema.push('}');
        let schema = Arc::new(parse_message_type(&schema).map_err(enc)?);
        let props = WriterProperties::builder()
            .set_compression(Compression::UNCOMPRESSED)
            .set_created_by(format!("pdesync {}", env!("CARGO_PKG_VERSION")))
            .build();
        let file = File::create(path).map_err(|e| Error::write(path, e))?;
        let writer = SerializedFileWriter::new(file, schema, Arc::new(props)).map_err(enc)?;
        Ok(ParquetTable {
            path: path.to_path_buf(),
            writer,
            columns: header.len(),
        })
    }

    /// Appends one row group; `rows` are full table rows (NaN = no value).
    pub fn write_rows(&mut self, rows: &[Vec<f64>]) -> Result<()> {
        let enc = |e: parquet::errors::ParquetError| Error::Encode {
            path: self.path.clone(),
            message: e.to_string(),
        };
        let mut group = self.writer.next_row_group().map_err(enc)?;
        let mut c = 0;
        while let Some(mut col) = group.next_column().map_err(enc)? {
            if c == 0 {
                let ids: Vec<i64> = rows.iter().map(|r| r[0] as i64).collect();
                col.typed::<Int64Type>()
                    .write_batch(&ids, None, None)
                    .map_err(enc)?;
            } else {
                let defs: Vec<i16> = rows.iter().map(|r| (!r[c].is_nan()) as i16).collect();
                let values: Vec<f64> = rows.iter().map(|r| r[c]).filter(|x| !x.is_nan()).collect();
                col.typed::<DoubleType>()
                    .write_batch(&values, Some(&defs), None)
                    .map_err(enc)?;
            }
            col.close().map_err(enc)?;
            c += 1;
        }
        debug_assert_eq!(c, self.columns);
        group.close().map_err(enc)?;
        Ok(())
    }

    /// Writes the footer and flushes the file to disk.
    pub fn finish(self) -> Result<()> {
        let path = self.path.clone();
        let file = self.writer.into_inner().map_err(|e| Error::Encode {
            path: path.clone(),
            message: e.to_string(),
        })?;
        file.sync_all().map_err(|e| Error::write(&path, e))
    }
}
