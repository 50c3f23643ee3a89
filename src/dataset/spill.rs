//! The rows of a build on their way to the shards, spilled as clips are placed, so that no stage holds
//! the dataset: the write stage reads back one shard's rows at a time, in their final order, a batch
//! at a time.
//!
//! Contract: [`RowSpill::try_new`] takes a folder (the work directory's `spill/`) and a memory budget;
//! [`RowSpill::push`] appends a row (postcard, every float bit for bit) and keeps 16 bytes of it in
//! memory (its video's bucket hash and its offset). Encoded rows stay in memory until the budget is
//! reached; past it every split's rows go to a file of its own in the folder (hidden temporary names,
//! removed when the spill is dropped, and by the next build if a killed one left them), so a small
//! build touches no disk and a large one holds at most the budget. [`RowSpill::finish`] gives each
//! split's [`SpilledSplit`], whose [`SpilledSplit::shards`] are the buckets of
//! [`super::shard::bucket`] for a shard count, each bucket's rows in uid order (a stable sort: ties keep
//! the order they were pushed, as the in-memory sort of the whole split did), read back by
//! [`SpilledSplit::raw`] (the bytes, to hash) or [`SpilledSplit::rows`] (decoded). Memory: the budget,
//! 16 bytes a row, one shard's uids while it is sorted, and the batch being read.

use super::schema::ClipRow;
use std::fs::File;
use std::io::{self, Write};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

/// A row's place in its split's spill file: its video's bucket hash and the record's offset.
#[derive(Debug, Clone, Copy)]
struct Entry {
    bucket_hash: u64,
    offset: u64,
}

/// One split being spilled: the bytes from `flushed` on are in `buf`, those before in `file`.
struct SplitWriter {
    path: PathBuf,
    file: Option<File>,
    buf: Vec<u8>,
    flushed: u64,
    entries: Vec<Entry>,
}

impl SplitWriter {
    fn at(&self) -> u64 {
        self.flushed + self.buf.len() as u64
    }

    /// Moves the buffered bytes to the file (made on first use).
    fn flush(&mut self) -> io::Result<()> {
        if self.buf.is_empty() {
            return Ok(());
        }
        let file = match self.file.as_mut() {
            Some(f) => f,
            None => self.file.insert(File::options().read(true).write(true).create_new(true).open(&self.path)?),
        };
        file.write_all(&self.buf)?;
        self.flushed += self.buf.len() as u64;
        self.buf.clear();
        Ok(())
    }
}

/// A build's rows, per split, being spilled.
pub struct RowSpill {
    splits: Vec<SplitWriter>,
    /// Bytes of encoded rows held before they go to disk.
    budget: usize,
    /// Past the budget once: every later row goes to its file through a small buffer.
    on_disk: bool,
}

/// Bytes a split buffers before writing once its rows are on disk.
const WRITE_BUFFER: usize = 1 << 20;

fn bad_data(what: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, what)
}

impl RowSpill {
    /// A spill of one split per name, holding up to `budget` bytes of rows in memory before it writes
    /// them to files in `dir` (created when first needed).
    pub fn try_new(dir: &Path, splits: &[&str], budget: usize) -> io::Result<Self> {
        let mut out = Vec::with_capacity(splits.len());
        for name in splits {
            let path = crate::util::atomic::temp_path(&dir.join(format!("rows-{name}")));
            out.push(SplitWriter { path, file: None, buf: Vec::new(), flushed: 0, entries: Vec::new() });
        }
        Ok(Self { splits: out, budget, on_disk: false })
    }

    /// Appends a row to split `split` (an index into the names given to [`RowSpill::try_new`]).
    pub fn push(&mut self, split: usize, row: &ClipRow) -> io::Result<()> {
        let body = postcard::to_stdvec(row).map_err(|e| bad_data(format!("a row does not encode: {e}")))?;
        let uid = row.uid.as_bytes();
        let (uid_len, body_len) = (u32::try_from(uid.len()), u32::try_from(body.len()));
        let (Ok(uid_len), Ok(body_len)) = (uid_len, body_len) else {
            return Err(bad_data(format!("row `{}` is over 4 GiB", row.uid)));
        };
        let s = &mut self.splits[split];
        s.entries.push(Entry { bucket_hash: super::shard::bucket_hash(&row.video_id), offset: s.at() });
        s.buf.extend_from_slice(&uid_len.to_le_bytes());
        s.buf.extend_from_slice(uid);
        s.buf.extend_from_slice(&body_len.to_le_bytes());
        s.buf.extend_from_slice(&body);
        if self.on_disk {
            if s.buf.len() >= WRITE_BUFFER {
                s.flush()?;
            }
        } else if self.splits.iter().map(|s| s.buf.len()).sum::<usize>() > self.budget {
            self.on_disk = true;
            if let Some(dir) = self.splits[0].path.parent() {
                std::fs::create_dir_all(dir)?;
            }
            for s in &mut self.splits {
                s.flush()?;
            }
        }
        Ok(())
    }

    /// Rows pushed to split `split` so far.
    pub fn len(&self, split: usize) -> usize {
        self.splits[split].entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.splits.iter().all(|s| s.entries.is_empty())
    }

    /// Whether rows went to disk (past the budget).
    pub fn on_disk(&self) -> bool {
        self.on_disk
    }

    /// Hands every split's rows over for reading, in the order of the names given.
    pub fn finish(mut self) -> io::Result<Vec<SpilledSplit>> {
        let on_disk = self.on_disk;
        let mut out = Vec::new();
        for mut s in std::mem::take(&mut self.splits) {
            if on_disk {
                // A failed flush still removes the file (SpilledSplit's drop, or this one's).
                if let Err(e) = s.flush() {
                    let _ = std::fs::remove_file(&s.path);
                    return Err(e);
                }
            }
            let held = match s.file.take() {
                Some(f) => Held::File(f),
                None => Held::Memory(std::mem::take(&mut s.buf)),
            };
            out.push(SpilledSplit { path: s.path, held, entries: s.entries });
        }
        Ok(out)
    }
}

impl Drop for RowSpill {
    fn drop(&mut self) {
        // Only files of an unfinished spill are left here (an error on the way): they go.
        for s in self.splits.iter().filter(|s| s.file.is_some()) {
            let _ = std::fs::remove_file(&s.path);
        }
    }
}

/// Where a split's rows are.
enum Held {
    Memory(Vec<u8>),
    File(File),
}

impl Held {
    fn read_exact_at(&self, buf: &mut [u8], at: u64) -> io::Result<()> {
        match self {
            Held::File(f) => f.read_exact_at(buf, at),
            Held::Memory(m) => {
                let src = usize::try_from(at)
                    .ok()
                    .and_then(|a| m.get(a..a + buf.len()))
                    .ok_or_else(|| bad_data(format!("no spilled bytes at {at}")))?;
                buf.copy_from_slice(src);
                Ok(())
            }
        }
    }
}

/// One split's spilled rows, read back shard by shard. Its file, if it has one, is removed when this
/// is dropped.
pub struct SpilledSplit {
    path: PathBuf,
    held: Held,
    entries: Vec<Entry>,
}

impl SpilledSplit {
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The non-empty buckets for `n` shards, in bucket order: `(bucket, record offsets in uid order)`.
    /// Reads every row's uid once (the rows themselves are not read).
    pub fn shards(&self, n: usize) -> io::Result<Vec<(usize, Vec<u64>)>> {
        let n = n.max(1);
        let mut by_bucket: Vec<Vec<u64>> = vec![Vec::new(); n];
        for e in &self.entries {
            by_bucket[(e.bucket_hash % n as u64) as usize].push(e.offset);
        }
        let mut out = Vec::new();
        for (i, offsets) in by_bucket.into_iter().enumerate().filter(|(_, o)| !o.is_empty()) {
            out.push((i, self.sorted_by_uid(offsets)?));
        }
        Ok(out)
    }

    /// Offsets (in push order) sorted by their rows' uids, stably.
    fn sorted_by_uid(&self, offsets: Vec<u64>) -> io::Result<Vec<u64>> {
        let mut keyed: Vec<(Box<[u8]>, u64)> = Vec::with_capacity(offsets.len());
        for off in offsets {
            let mut len = [0u8; 4];
            self.held.read_exact_at(&mut len, off)?;
            let mut uid = vec![0u8; u32::from_le_bytes(len) as usize];
            self.held.read_exact_at(&mut uid, off + 4)?;
            keyed.push((uid.into_boxed_slice(), off));
        }
        // `str` order is byte order, the order the in-memory sort of `String`s gave.
        keyed.sort_by(|a, b| a.0.cmp(&b.0));
        Ok(keyed.into_iter().map(|(_, off)| off).collect())
    }

    /// The encoded row at a record offset.
    pub fn raw(&self, offset: u64) -> io::Result<Vec<u8>> {
        let mut len = [0u8; 4];
        self.held.read_exact_at(&mut len, offset)?;
        let body_at = offset + 4 + u32::from_le_bytes(len) as u64;
        self.held.read_exact_at(&mut len, body_at)?;
        let mut body = vec![0u8; u32::from_le_bytes(len) as usize];
        self.held.read_exact_at(&mut body, body_at + 4)?;
        Ok(body)
    }

    /// The rows at these record offsets, decoded.
    pub fn rows(&self, offsets: &[u64]) -> io::Result<Vec<ClipRow>> {
        offsets
            .iter()
            .map(|&o| postcard::from_bytes(&self.raw(o)?).map_err(|e| bad_data(format!("spilled row at {o} does not decode: {e}"))))
            .collect()
    }
}

impl Drop for SpilledSplit {
    fn drop(&mut self) {
        if matches!(self.held, Held::File(_)) {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::schema::tests::sample_row;
    use super::super::shard::bucket;
    use super::*;

    #[test]
    fn rows_come_back_bucketed_in_uid_order_bit_for_bit_from_memory_and_from_disk() {
        for budget in [usize::MAX, 0, 3_000] {
            spill_round_trip(budget);
        }
    }

    fn spill_round_trip(budget: usize) {
        let dir = tempfile::tempdir().unwrap();
        let mut spill = RowSpill::try_new(dir.path(), &["train", "test"], budget).unwrap();
        let mut want = Vec::new();
        for (i, uid) in ["d", "b", "a", "c", "e", "b"].into_iter().enumerate() {
            let mut r = sample_row(uid, i % 3);
            r.video_id = format!("video-{}", i % 3);
            r.frames[0].timestamp = f64::from_bits(0x7ff8_0000_0000_0001); // a NaN payload survives
            spill.push(0, &r).unwrap();
            want.push(r);
        }
        spill.push(1, &sample_row("t", 1)).unwrap();
        assert_eq!((spill.len(0), spill.len(1)), (6, 1));
        assert_eq!(spill.on_disk(), budget != usize::MAX);
        let mut splits = spill.finish().unwrap().into_iter();
        let train = splits.next().unwrap();
        let n = 2;
        // The reference: the whole split stably sorted by uid, then filtered by bucket.
        let mut sorted = want.clone();
        sorted.sort_by(|a, b| a.uid.cmp(&b.uid));
        let mut seen = 0;
        for (i, offsets) in train.shards(n).unwrap() {
            let rows = train.rows(&offsets).unwrap();
            let expect: Vec<&ClipRow> = sorted.iter().filter(|r| bucket(&r.video_id, n) == i).collect();
            assert_eq!(rows.len(), expect.len());
            for (got, exp) in rows.iter().zip(expect) {
                assert_eq!(postcard::to_stdvec(got).unwrap(), postcard::to_stdvec(exp).unwrap());
            }
            seen += rows.len();
        }
        assert_eq!(seen, 6);
        let files = || std::fs::read_dir(dir.path()).unwrap().count();
        assert_eq!(files(), if budget == usize::MAX { 0 } else { 2 }, "on disk past the budget only ({budget})");
        drop(train);
        drop(splits);
        assert_eq!(files(), 0, "the spill removes its files");
    }
}
