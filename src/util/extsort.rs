//! An external sort of `(key, value)` byte records: memory bounded by a budget, whatever the number of
//! records. Records are buffered up to the budget, sorted by key (stably) and written as a run file;
//! [`Sorter::finish`] merges the runs into one stream in key order. Ties keep the order the records were
//! pushed in, so the output is a function of the input alone.
//!
//! Lifecycle: [`Sorter::new`] (a folder for the runs: anonymous temporary files, unlinked from the start,
//! so nothing is left behind whatever happens to the process), any number of [`Sorter::push`],
//! [`Sorter::finish`], then iterate. Memory: the budget, plus one record and one 64 KiB read buffer per
//! run while merging.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Seek, Write};
use std::path::{Path, PathBuf};

/// One record: its key and value.
pub type Record = (Vec<u8>, Vec<u8>);

pub struct Sorter {
    dir: PathBuf,
    budget: usize,
    buffered: Vec<Record>,
    bytes: usize,
    runs: Vec<File>,
}

impl Sorter {
    /// A sorter that keeps at most about `budget` bytes of records in memory, spilling runs into `dir`.
    pub fn new(dir: &Path, budget: usize) -> io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(Self { dir: dir.to_path_buf(), budget: budget.max(1), buffered: Vec::new(), bytes: 0, runs: Vec::new() })
    }

    pub fn push(&mut self, key: Vec<u8>, value: Vec<u8>) -> io::Result<()> {
        // Each record's heap and the vector's slot.
        self.bytes += key.len() + value.len() + 64;
        self.buffered.push((key, value));
        if self.bytes >= self.budget {
            self.spill()?;
        }
        Ok(())
    }

    fn spill(&mut self) -> io::Result<()> {
        if self.buffered.is_empty() {
            return Ok(());
        }
        self.buffered.sort_by(|a, b| a.0.cmp(&b.0));
        let mut w = BufWriter::with_capacity(1 << 20, tempfile::tempfile_in(&self.dir)?);
        for (k, v) in self.buffered.drain(..) {
            write_record(&mut w, &k, &v)?;
        }
        let mut f = w.into_inner().map_err(|e| e.into_error())?;
        f.rewind()?;
        self.runs.push(f);
        self.bytes = 0;
        Ok(())
    }

    /// The records in key order. With one run's worth of records, nothing is written.
    pub fn finish(mut self) -> io::Result<Merged> {
        let mut sources = Vec::new();
        if self.runs.is_empty() {
            self.buffered.sort_by(|a, b| a.0.cmp(&b.0));
            sources.push(Source::Memory(std::mem::take(&mut self.buffered).into_iter()));
        } else {
            self.spill()?;
            for f in std::mem::take(&mut self.runs) {
                sources.push(Source::Run(BufReader::with_capacity(64 << 10, f)));
            }
        }
        let mut m = Merged { sources, heap: BinaryHeap::new() };
        for i in 0..m.sources.len() {
            m.refill(i)?;
        }
        Ok(m)
    }
}

fn write_record(w: &mut impl Write, k: &[u8], v: &[u8]) -> io::Result<()> {
    let too_big = |_| io::Error::new(io::ErrorKind::InvalidInput, "a record over 4 GiB");
    w.write_all(&u32::try_from(k.len()).map_err(too_big)?.to_le_bytes())?;
    w.write_all(k)?;
    w.write_all(&u32::try_from(v.len()).map_err(too_big)?.to_le_bytes())?;
    w.write_all(v)
}

/// One length-prefixed field, or `None` at a clean end of the run.
fn read_field(r: &mut impl Read, at_start: bool) -> io::Result<Option<Vec<u8>>> {
    let mut len = [0u8; 4];
    match r.read_exact(&mut len) {
        Ok(()) => {}
        Err(e) if at_start && e.kind() == io::ErrorKind::UnexpectedEof => return Ok(None),
        Err(e) => return Err(e),
    }
    let mut v = vec![0u8; u32::from_le_bytes(len) as usize];
    r.read_exact(&mut v)?;
    Ok(Some(v))
}

enum Source {
    Memory(std::vec::IntoIter<Record>),
    Run(BufReader<File>),
}

impl Source {
    fn next(&mut self) -> io::Result<Option<Record>> {
        match self {
            Source::Memory(it) => Ok(it.next()),
            Source::Run(r) => {
                let Some(k) = read_field(r, true)? else { return Ok(None) };
                let v = read_field(r, false)?.ok_or_else(|| io::Error::from(io::ErrorKind::UnexpectedEof))?;
                Ok(Some((k, v)))
            }
        }
    }
}

/// The merged stream of a [`Sorter`]'s records, in key order (ties: push order).
pub struct Merged {
    sources: Vec<Source>,
    /// The next record of each source: `(key, source)`, smallest first; runs are in push order, so the
    /// source index breaks ties as push order does.
    heap: BinaryHeap<Reverse<(Vec<u8>, usize, Vec<u8>)>>,
}

impl Merged {
    fn refill(&mut self, i: usize) -> io::Result<()> {
        if let Some((k, v)) = self.sources[i].next()? {
            self.heap.push(Reverse((k, i, v)));
        }
        Ok(())
    }

    /// The key of the next record, without taking it.
    pub fn peek_key(&self) -> Option<&[u8]> {
        self.heap.peek().map(|Reverse((k, _, _))| k.as_slice())
    }

    /// The next key and every value pushed with it, in push order (`None` at the end).
    pub fn next_group(&mut self) -> io::Result<Option<(Vec<u8>, Vec<Vec<u8>>)>> {
        let Some((key, first)) = self.next().transpose()? else { return Ok(None) };
        let mut values = vec![first];
        while self.peek_key() == Some(key.as_slice()) {
            values.push(self.next().transpose()?.expect("peeked").1);
        }
        Ok(Some((key, values)))
    }
}

impl Iterator for Merged {
    type Item = io::Result<Record>;
    fn next(&mut self) -> Option<Self::Item> {
        let Reverse((k, i, v)) = self.heap.pop()?;
        Some(self.refill(i).map(|()| (k, v)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_come_back_in_key_order_ties_in_push_order_across_runs() {
        let dir = tempfile::tempdir().unwrap();
        // A budget of about three records: many runs.
        let mut s = Sorter::new(dir.path(), 3 * 70).unwrap();
        let mut x = 12345u64;
        let mut want = Vec::new();
        for i in 0..200u32 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let key = vec![(x >> 60) as u8];
            want.push((key.clone(), i.to_le_bytes().to_vec()));
            s.push(key, i.to_le_bytes().to_vec()).unwrap();
        }
        assert!(s.runs.len() > 10, "spilled to runs");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "runs are anonymous files");
        let merged = s.finish().unwrap();
        assert_eq!(merged.peek_key(), Some(&[0u8][..]));
        let got: Vec<Record> = merged.map(Result::unwrap).collect();
        want.sort_by(|a, b| a.0.cmp(&b.0)); // stable: the reference
        assert_eq!(got, want);
        // The same records a key at a time.
        let mut s = Sorter::new(dir.path(), 3 * 70).unwrap();
        want.iter().for_each(|(k, v)| s.push(k.clone(), v.clone()).unwrap());
        let mut merged = s.finish().unwrap();
        let mut regrouped = Vec::new();
        while let Some((k, vs)) = merged.next_group().unwrap() {
            assert!(regrouped.last().is_none_or(|(last, _): &Record| *last < k), "one group a key");
            regrouped.extend(vs.into_iter().map(|v| (k.clone(), v)));
        }
        assert_eq!(regrouped, want);
    }

    #[test]
    fn a_small_input_stays_in_memory() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = Sorter::new(dir.path(), 1 << 20).unwrap();
        s.push(b"b".to_vec(), b"2".to_vec()).unwrap();
        s.push(b"a".to_vec(), b"1".to_vec()).unwrap();
        let got: Vec<Record> = s.finish().unwrap().map(Result::unwrap).collect();
        assert_eq!(got, vec![(b"a".to_vec(), b"1".to_vec()), (b"b".to_vec(), b"2".to_vec())]);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
