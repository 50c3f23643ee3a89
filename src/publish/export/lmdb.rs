//! The export's LMDB (`EgoHaFL_lmdb/`, keyed by uid), written in bounded transactions: values are
//! committed every [`BATCH_BYTES`], and the map grows before a batch that could overfill it (and, should
//! LMDB still report it full, doubles and the batch is written again). Memory: one batch, whatever the
//! dataset's size.
//!
//! Lifecycle: [`LmdbWriter::try_new`], any number of [`LmdbWriter::put`], [`LmdbWriter::finish`] (the
//! last commit and an fsync). Dropped unfinished, the uncommitted batch is lost and the folder holds
//! what was committed: the export writes into a temporary folder that a failure removes.

use heed::types::Bytes;
use std::path::{Path, PathBuf};

/// Bytes of values committed per write transaction.
pub const BATCH_BYTES: usize = 64 << 20;
/// The map's first size; it grows as values are written.
const INITIAL_MAP: usize = 256 << 20;
/// LMDB's page size on the machines it runs on here.
const PAGE: usize = 4096;

pub struct LmdbWriter {
    dir: PathBuf,
    env: heed::Env,
    db: heed::Database<Bytes, Bytes>,
    batch: Vec<(Vec<u8>, Vec<u8>)>,
    batch_bytes: usize,
    /// Bytes the written values take in the map (an estimate from below, pages included).
    used: usize,
    map_size: usize,
}

/// What a value of `len` bytes takes in the map: its own pages when it overflows one, else its share
/// of a leaf page and the tree above it.
fn footprint(key: usize, value: usize) -> usize {
    let n = key + value + 16;
    if n > PAGE / 2 {
        n.div_ceil(PAGE) * PAGE
    } else {
        2 * n
    }
}

impl LmdbWriter {
    pub fn try_new(dir: &Path) -> Result<Self, heed::Error> {
        std::fs::create_dir_all(dir)?;
        // SAFETY: the folder is the export's own temporary one; nothing else opens this environment.
        let env = unsafe { heed::EnvOpenOptions::new().map_size(INITIAL_MAP).max_dbs(1).open(dir) }?;
        let mut wtxn = env.write_txn()?;
        let db: heed::Database<Bytes, Bytes> = env.create_database(&mut wtxn, None)?;
        wtxn.commit()?;
        Ok(Self { dir: dir.to_path_buf(), env, db, batch: Vec::new(), batch_bytes: 0, used: 0, map_size: INITIAL_MAP })
    }

    pub fn put(&mut self, key: Vec<u8>, value: Vec<u8>) -> Result<(), heed::Error> {
        self.batch_bytes += key.len() + value.len();
        self.batch.push((key, value));
        if self.batch_bytes >= BATCH_BYTES {
            self.commit()?;
        }
        Ok(())
    }

    /// Sets the map to `size` bytes (no transaction is open between batches).
    fn grow(&mut self, size: usize) -> Result<(), heed::Error> {
        // SAFETY: called only between transactions, by the one writer of this environment.
        unsafe { self.env.resize(size) }?;
        self.map_size = size;
        Ok(())
    }

    fn commit(&mut self) -> Result<(), heed::Error> {
        if self.batch.is_empty() {
            return Ok(());
        }
        let need: usize = self.batch.iter().map(|(k, v)| footprint(k.len(), v.len())).sum();
        let want = (self.used + need) * 3 / 2 + (64 << 20);
        if want > self.map_size {
            self.grow(want.next_multiple_of(PAGE))?;
        }
        loop {
            match self.write_batch() {
                Err(heed::Error::Mdb(heed::MdbError::MapFull)) => self.grow(self.map_size * 2)?,
                other => break other?,
            }
        }
        self.used += need;
        self.batch.clear();
        self.batch_bytes = 0;
        Ok(())
    }

    fn write_batch(&self) -> Result<(), heed::Error> {
        let mut wtxn = self.env.write_txn()?;
        for (k, v) in &self.batch {
            self.db.put(&mut wtxn, k, v)?;
        }
        wtxn.commit()
    }

    /// Commits the last batch and syncs the environment to disk.
    pub fn finish(mut self) -> Result<(), heed::Error> {
        self.commit()?;
        self.env.force_sync()
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_past_the_first_map_size_are_all_written() {
        let dir = tempfile::tempdir().unwrap();
        let mut w = LmdbWriter::try_new(dir.path()).unwrap();
        // 320 values of 1 MiB: past the first map of 256 MiB and across several batches.
        for i in 0..320u32 {
            w.put(format!("uid-{i:04}").into_bytes(), vec![(i % 251) as u8; 1 << 20]).unwrap();
        }
        w.finish().unwrap();
        let env = unsafe { heed::EnvOpenOptions::new().max_dbs(1).open(dir.path()) }.unwrap();
        let rtxn = env.read_txn().unwrap();
        let db: heed::Database<Bytes, Bytes> = env.open_database(&rtxn, None).unwrap().unwrap();
        assert_eq!(db.len(&rtxn).unwrap(), 320);
        assert_eq!(db.get(&rtxn, b"uid-0300").unwrap().unwrap(), vec![(300 % 251) as u8; 1 << 20].as_slice());
    }
}
