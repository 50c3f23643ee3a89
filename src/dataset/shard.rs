//! Parquet shards of one split: `data/{split}-{i:05}-of-{n:05}.parquet`, zstd, page statistics (column
//! and offset indexes), content-defined chunking, row groups bounded by rows and bytes, and a new shard
//! once the current one passes `max_shard_bytes`.
//!
//! Lifecycle as arrow-rs's writer: [`ShardWriter::try_new`], [`ShardWriter::write`] (any number of
//! times, rows in their final order), [`ShardWriter::finish`]. Shards are written under hidden temporary
//! names, fsynced, and renamed to their final names only in `finish`, once their count is known; shards
//! of the split left by an earlier build under other names are then removed. Nothing visible is ever half
//! written.

use super::schema::{schema, to_batch, ClipRow};
use super::WriteError;
use crate::config::WriteConfig;
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::{CdcOptions, EnabledStatistics, WriterProperties};
use sha2::{Digest, Sha256};
use std::fs::File;
use std::path::{Path, PathBuf};

/// A finished shard.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ShardInfo {
    /// Path relative to the dataset folder (`data/train-00000-of-00001.parquet`).
    pub path: String,
    pub rows: u64,
    pub bytes: u64,
    pub sha256: String,
}

struct Open {
    temp: PathBuf,
    writer: ArrowWriter<File>,
    rows: u64,
}

pub struct ShardWriter {
    data_dir: PathBuf,
    split: String,
    props: WriterProperties,
    max_shard_bytes: u64,
    current: Option<Open>,
    done: Vec<(PathBuf, u64)>,
}

pub fn writer_properties(cfg: &WriteConfig, metadata: Vec<KeyValue>) -> Result<WriterProperties, WriteError> {
    let level = ZstdLevel::try_new(cfg.zstd_level).map_err(|source| WriteError::Parquet { path: PathBuf::new(), source })?;
    let mut b = WriterProperties::builder()
        .set_compression(Compression::ZSTD(level))
        .set_statistics_enabled(EnabledStatistics::Page)
        .set_max_row_group_row_count(Some(cfg.max_row_group_rows))
        .set_max_row_group_bytes(Some(cfg.max_row_group_bytes))
        .set_key_value_metadata(Some(metadata));
    if cfg.content_defined_chunking {
        b = b.set_content_defined_chunking(Some(CdcOptions::default()));
    }
    Ok(b.build())
}

impl ShardWriter {
    pub fn try_new(dataset_dir: &Path, split: &str, cfg: &WriteConfig, metadata: Vec<KeyValue>) -> Result<Self, WriteError> {
        let data_dir = dataset_dir.join("data");
        std::fs::create_dir_all(&data_dir).map_err(|source| WriteError::Io { path: data_dir.clone(), source })?;
        Ok(Self {
            data_dir,
            split: split.to_owned(),
            props: writer_properties(cfg, metadata)?,
            max_shard_bytes: cfg.max_shard_bytes,
            current: None,
            done: Vec::new(),
        })
    }

    fn open(&mut self) -> Result<&mut Open, WriteError> {
        if self.current.is_none() {
            let temp = self.data_dir.join(format!(".{}-{:05}.parquet.tmp-{}", self.split, self.done.len(), std::process::id()));
            let file = File::create(&temp).map_err(|source| WriteError::Io { path: temp.clone(), source })?;
            let writer = ArrowWriter::try_new(file, schema(), Some(self.props.clone()))
                .map_err(|source| WriteError::Parquet { path: temp.clone(), source })?;
            self.current = Some(Open { temp, writer, rows: 0 });
        }
        Ok(self.current.as_mut().expect("opened above"))
    }

    /// Appends rows (in their final order) and rolls to a new shard when this one is full.
    pub fn write(&mut self, rows: &[ClipRow]) -> Result<(), WriteError> {
        if rows.is_empty() {
            return Ok(());
        }
        let batch = to_batch(rows)?;
        let max = self.max_shard_bytes;
        let open = self.open()?;
        open.writer.write(&batch).map_err(|source| WriteError::Parquet { path: open.temp.clone(), source })?;
        open.rows += rows.len() as u64;
        if (open.writer.bytes_written() + open.writer.in_progress_size()) as u64 >= max {
            self.close_current()?;
        }
        Ok(())
    }

    fn close_current(&mut self) -> Result<(), WriteError> {
        if let Some(open) = self.current.take() {
            let temp = open.temp.clone();
            let perr = |source| WriteError::Parquet { path: temp.clone(), source };
            // `into_inner` writes the footer and hands the file back.
            let file = open.writer.into_inner().map_err(perr)?;
            file.sync_all().map_err(|source| WriteError::Io { path: temp.clone(), source })?;
            self.done.push((temp, open.rows));
        }
        Ok(())
    }

    /// Closes the last shard, gives every shard its final name and removes shards of this split that an
    /// earlier build left under other names.
    pub fn finish(mut self) -> Result<Vec<ShardInfo>, WriteError> {
        self.close_current()?;
        let n = self.done.len();
        let mut out = Vec::with_capacity(n);
        for (i, (temp, rows)) in std::mem::take(&mut self.done).into_iter().enumerate() {
            let name = shard_name(&self.split, i, n);
            let target = self.data_dir.join(&name);
            let bytes = std::fs::read(&temp).map_err(|source| WriteError::Io { path: temp.clone(), source })?;
            crate::atomic::rename(&temp, &target).map_err(|source| WriteError::Io { path: target.clone(), source })?;
            out.push(ShardInfo {
                path: format!("data/{name}"),
                rows,
                bytes: bytes.len() as u64,
                sha256: hex::encode(Sha256::digest(&bytes)),
            });
        }
        remove_stale(&self.data_dir, &self.split, &out)?;
        Ok(out)
    }
}

impl Drop for ShardWriter {
    fn drop(&mut self) {
        // An abandoned writer leaves nothing behind that looks like a shard.
        if let Some(open) = self.current.take() {
            let _ = std::fs::remove_file(&open.temp);
        }
        for (temp, _) in &self.done {
            let _ = std::fs::remove_file(temp);
        }
    }
}

pub fn shard_name(split: &str, i: usize, n: usize) -> String {
    format!("{split}-{i:05}-of-{n:05}.parquet")
}

/// Removes `data/{split}-*-of-*.parquet` files not in `keep` (left by a build with another shard count).
pub fn remove_stale(data_dir: &Path, split: &str, keep: &[ShardInfo]) -> Result<(), WriteError> {
    let Ok(rd) = std::fs::read_dir(data_dir) else {
        return Ok(());
    };
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let ours = name.starts_with(&format!("{split}-")) && name.ends_with(".parquet") && name.contains("-of-");
        if ours && !keep.iter().any(|s| s.path.ends_with(&name)) {
            std::fs::remove_file(e.path()).map_err(|source| WriteError::Io { path: e.path(), source })?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::schema::tests::sample_row;
    use super::*;

    #[test]
    fn rolls_by_size_names_by_count_and_removes_stale() {
        let dir = tempfile::tempdir().unwrap();
        let stale = dir.path().join("data/train-00000-of-00009.parquet");
        std::fs::create_dir_all(stale.parent().unwrap()).unwrap();
        std::fs::write(&stale, b"old").unwrap();
        let cfg = WriteConfig { max_shard_bytes: 1, ..WriteConfig::default() };
        let mut w = ShardWriter::try_new(dir.path(), "train", &cfg, vec![]).unwrap();
        for i in 0..3 {
            w.write(&[sample_row(&format!("u{i}"), 1)]).unwrap();
        }
        let shards = w.finish().unwrap();
        assert_eq!(shards.len(), 3);
        assert_eq!(shards[2].path, "data/train-00002-of-00003.parquet");
        assert!(!stale.exists());
        let names: Vec<_> =
            std::fs::read_dir(dir.path().join("data")).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        assert_eq!(names.len(), 3, "{names:?}");
        let f = File::open(dir.path().join(&shards[0].path)).unwrap();
        let r = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f).unwrap();
        assert_eq!(r.metadata().file_metadata().num_rows(), 1);
    }

    #[test]
    fn dropped_writer_leaves_no_files() {
        let dir = tempfile::tempdir().unwrap();
        {
            let mut w = ShardWriter::try_new(dir.path(), "test", &WriteConfig::default(), vec![]).unwrap();
            w.write(&[sample_row("a", 0)]).unwrap();
        }
        assert_eq!(std::fs::read_dir(dir.path().join("data")).unwrap().count(), 0);
    }
}
