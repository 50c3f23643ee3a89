//! Parquet shards of one split: `data/{split}-{i:05}-of-{n:05}.parquet`, zstd, page statistics (column
//! and offset indexes), content-defined chunking, row groups bounded by rows and bytes.
//!
//! Layout is stable so that re-annotation rewrites little: a split of `r` rows has
//! `n = next_power_of_two(ceil(r / rows_per_shard))` shards, and a clip goes to the shard
//! `sha256(video_id) mod n` (all clips of a video together), rows sorted by uid inside it. Adding a video
//! changes only its shard while `n` stays; `n` doubles as the split grows, so shards stay bounded.
//! Each shard is written by a [`ShardWriter`] (rows in their final order, a batch at a time; its size and
//! sha256 computed as it is written): a hidden temporary name, fsync, rename.

use super::schema::{schema, to_batch, ClipRow};
use super::WriteError;
use crate::config::WriteConfig;
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::{CdcOptions, EnabledStatistics, WriterProperties};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// Rows encoded per Arrow batch.
pub const ROWS_PER_BATCH: usize = 256;

/// A finished shard.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ShardInfo {
    /// Path relative to the dataset folder (`data/train-00000-of-00001.parquet`).
    pub path: String,
    pub rows: u64,
    pub bytes: u64,
    pub sha256: String,
}

/// The writer settings of every shard. No key-value metadata: a shard holds its rows and the schema
/// (the provenance is the card's), so its bytes change only when its rows or these settings do.
pub fn writer_properties(cfg: &WriteConfig) -> Result<WriterProperties, WriteError> {
    let level = ZstdLevel::try_new(cfg.zstd_level).map_err(|source| WriteError::Parquet { path: PathBuf::new(), source })?;
    let mut b = WriterProperties::builder()
        .set_compression(Compression::ZSTD(level))
        .set_statistics_enabled(EnabledStatistics::Page)
        .set_max_row_group_row_count(Some(cfg.max_row_group_rows))
        .set_max_row_group_bytes(Some(cfg.max_row_group_bytes));
    if cfg.content_defined_chunking {
        b = b.set_content_defined_chunking(Some(CdcOptions::default()));
    }
    Ok(b.build())
}

pub fn shard_name(split: &str, i: usize, n: usize) -> String {
    format!("{split}-{i:05}-of-{n:05}.parquet")
}

/// How many shards a split of `rows` rows has.
pub fn shard_count(rows: usize, rows_per_shard: usize) -> usize {
    rows.div_ceil(rows_per_shard.max(1)).max(1).next_power_of_two()
}

/// The shard of a video's clips: [`bucket_hash`] mod `n`.
pub fn bucket(video_id: &str, n: usize) -> usize {
    (bucket_hash(video_id) % n.max(1) as u64) as usize
}

/// The first 8 bytes (big-endian) of `sha256(video_id)`: a video's place in every shard count (and, as a
/// fraction, its split without a test list).
pub use crate::util::hash::bucket_hash;

/// A file that hashes and counts what is written to it, so a finished shard's size and sha256 are known
/// without reading it back.
struct Hashing {
    file: std::fs::File,
    sha: Sha256,
    bytes: u64,
}

impl std::io::Write for Hashing {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.file.write(buf)?;
        self.sha.update(&buf[..n]);
        self.bytes += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

/// One shard being written. Lifecycle as arrow-rs's writer: [`ShardWriter::try_new`], any number of
/// [`ShardWriter::write`] (rows in their final order), [`ShardWriter::finish`], which fsyncs and renames
/// the hidden temporary file into place. Dropped unfinished (an error, say), it leaves nothing behind.
pub struct ShardWriter {
    target: PathBuf,
    temp: PathBuf,
    name: String,
    writer: Option<ArrowWriter<std::io::BufWriter<Hashing>>>,
    rows: u64,
    renamed: bool,
}

impl ShardWriter {
    pub fn try_new(data_dir: &Path, name: &str, props: &WriterProperties) -> Result<Self, WriteError> {
        std::fs::create_dir_all(data_dir).map_err(|source| WriteError::Io { path: data_dir.to_path_buf(), source })?;
        let target = data_dir.join(name);
        let temp = crate::util::atomic::temp_path(&target);
        let file = std::fs::File::create(&temp).map_err(|source| WriteError::Io { path: temp.clone(), source })?;
        let file = std::io::BufWriter::with_capacity(1 << 20, Hashing { file, sha: Sha256::new(), bytes: 0 });
        let mut w = Self { target, temp, name: name.to_owned(), writer: None, rows: 0, renamed: false };
        w.writer = Some(
            ArrowWriter::try_new(file, schema(), Some(props.clone()))
                .map_err(|source| WriteError::Parquet { path: w.target.clone(), source })?,
        );
        Ok(w)
    }

    /// Writes rows (in their final order), [`ROWS_PER_BATCH`] to an Arrow batch.
    pub fn write(&mut self, rows: &[ClipRow]) -> Result<(), WriteError> {
        let writer = self.writer.as_mut().expect("not finished");
        for chunk in rows.chunks(ROWS_PER_BATCH) {
            writer.write(&to_batch(chunk)?).map_err(|source| WriteError::Parquet { path: self.target.clone(), source })?;
        }
        self.rows += rows.len() as u64;
        Ok(())
    }

    pub fn finish(self) -> Result<ShardInfo, WriteError> {
        self.finish_staged()?.commit()
    }

    /// Finishes the file under its temporary name, fsynced: the shard is whole but not in place until
    /// [`Staged::commit`], so a write that fails later leaves every earlier shard as it was.
    pub fn finish_staged(mut self) -> Result<Staged, WriteError> {
        let writer = self.writer.take().expect("finish called once");
        let out = writer.into_inner().map_err(|source| WriteError::Parquet { path: self.target.clone(), source })?;
        let hashing = out.into_inner().map_err(|e| WriteError::Io { path: self.temp.clone(), source: e.into_error() })?;
        hashing.file.sync_all().map_err(|source| WriteError::Io { path: self.temp.clone(), source })?;
        let Hashing { file, sha, bytes } = hashing;
        drop(file);
        // The staged file owns the temporary name from here.
        self.renamed = true;
        let info = ShardInfo { path: format!("data/{}", self.name), rows: self.rows, bytes, sha256: hex::encode(sha.finalize()) };
        Ok(Staged { temp: std::mem::take(&mut self.temp), target: std::mem::take(&mut self.target), info, done: false })
    }
}

impl Drop for ShardWriter {
    fn drop(&mut self) {
        // Unfinished or failed (in `finish` too): the temporary file goes; the target is untouched.
        if !self.renamed {
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}

/// A finished shard under its temporary name; dropped without [`Staged::commit`], the file goes.
pub struct Staged {
    temp: PathBuf,
    target: PathBuf,
    pub info: ShardInfo,
    done: bool,
}

impl Staged {
    /// Renames the shard into place (and fsyncs its folder).
    pub fn commit(mut self) -> Result<ShardInfo, WriteError> {
        crate::util::atomic::rename(&self.temp, &self.target).map_err(|source| WriteError::Io { path: self.target.clone(), source })?;
        self.done = true;
        Ok(self.info.clone())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}

/// Writes `rows` (in their final order) as one shard at `data_dir/name`, atomically.
pub fn write_shard(data_dir: &Path, name: &str, rows: &[ClipRow], props: &WriterProperties) -> Result<ShardInfo, WriteError> {
    let mut w = ShardWriter::try_new(data_dir, name, props)?;
    w.write(rows)?;
    w.finish()
}

/// Whether `name` is a shard of `split` (`{split}-*-of-*.parquet`) that is not in `keep`.
fn stale_shard(name: &str, split: &str, keep: &[ShardInfo]) -> bool {
    let ours = name.starts_with(&format!("{split}-")) && name.ends_with(".parquet") && name.contains("-of-");
    ours && !keep.iter().any(|s| s.path.ends_with(name))
}

/// Whether `data/` holds a shard of `split` not in `keep` (that [`remove_stale`] would remove).
pub fn has_stale(data_dir: &Path, split: &str, keep: &[ShardInfo]) -> bool {
    let Ok(rd) = std::fs::read_dir(data_dir) else { return false };
    rd.flatten().any(|e| stale_shard(&e.file_name().to_string_lossy(), split, keep))
}

/// Removes `data/{split}-*-of-*.parquet` files not in `keep` (left by a build with another shard count),
/// and temporary files that killed builds left behind.
pub fn remove_stale(data_dir: &Path, split: &str, keep: &[ShardInfo]) -> Result<(), WriteError> {
    let Ok(rd) = std::fs::read_dir(data_dir) else { return Ok(()) };
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let temp = name.starts_with(&format!(".{split}-")) && name.contains(".tmp-");
        if temp || stale_shard(&name, split, keep) {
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
    fn shard_counts_are_powers_of_two_and_buckets_stable() {
        assert_eq!(shard_count(0, 100), 1);
        assert_eq!(shard_count(100, 100), 1);
        assert_eq!(shard_count(101, 100), 2);
        assert_eq!(shard_count(301, 100), 4);
        assert_eq!(bucket("video-a", 8), bucket("video-a", 8));
        let spread: std::collections::BTreeSet<usize> = (0..100).map(|i| bucket(&format!("v{i}"), 4)).collect();
        assert_eq!(spread.len(), 4);
    }

    #[test]
    fn a_shard_is_written_whole_and_stale_ones_removed() {
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("data");
        std::fs::create_dir_all(&data).unwrap();
        std::fs::write(data.join("train-00000-of-00009.parquet"), b"old").unwrap();
        std::fs::write(data.join(".train-00001-of-00002.parquet.tmp-123"), b"half").unwrap();
        let props = writer_properties(&WriteConfig::default()).unwrap();
        let (a, b) = (sample_row("a", 1), sample_row("b", 0));
        let info = write_shard(&data, &shard_name("train", 0, 1), &[a, b], &props).unwrap();
        assert_eq!(info.rows, 2);
        let bytes = std::fs::read(data.join("train-00000-of-00001.parquet")).unwrap();
        assert_eq!(
            (info.bytes, info.sha256.as_str()),
            (bytes.len() as u64, hex::encode(Sha256::digest(&bytes)).as_str()),
            "hashed while written"
        );
        remove_stale(&data, "train", std::slice::from_ref(&info)).unwrap();
        let names: Vec<_> = std::fs::read_dir(&data).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        assert_eq!(names, vec!["train-00000-of-00001.parquet".to_string()]);
        let f = std::fs::File::open(data.join("train-00000-of-00001.parquet")).unwrap();
        let r = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f).unwrap();
        assert_eq!(r.metadata().file_metadata().num_rows(), 2);
    }
}
