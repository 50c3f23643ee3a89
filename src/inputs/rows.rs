//! The caption rows of a build on their way to the plan, sorted on disk, so that planning holds one
//! video's rows at a time and never the release's millions.
//!
//! Contract: [`RowSort::push`] takes the rows as the readers give them (captions, then the clip
//! lists, in file order); [`RowSort::finish`] gives [`SortedRows`]: the rows grouped by video, videos in
//! `video_id` order and each video's rows in the order they were read, each marked when its uid was
//! already seen on an earlier row (the first row with a uid is kept, as a reader of the file would keep
//! it). Two external sorts do it ([`crate::util::extsort`]: one by video, one by uid), in anonymous
//! temporary files of the given folder. Memory: the sort budget, one video's rows, and the positions
//! of the repeated rows.

use super::CaptionRow;
use crate::util::extsort::{Merged, Sorter};
use std::collections::HashSet;
use std::io;
use std::path::Path;

/// Bytes of rows each sort holds in memory before it writes a run.
pub const ROW_SORT_BUDGET: usize = 16 << 20;

pub struct RowSort {
    by_video: Sorter,
    by_uid: Sorter,
    seq: u64,
}

fn encode_err(e: postcard::Error) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, e)
}

impl RowSort {
    pub fn new(dir: &Path) -> io::Result<Self> {
        Ok(Self { by_video: Sorter::new(dir, ROW_SORT_BUDGET)?, by_uid: Sorter::new(dir, ROW_SORT_BUDGET / 4)?, seq: 0 })
    }

    /// Rows pushed so far.
    pub fn len(&self) -> usize {
        self.seq as usize
    }

    pub fn is_empty(&self) -> bool {
        self.seq == 0
    }

    pub fn push(&mut self, row: &CaptionRow) -> io::Result<()> {
        // The video id, a NUL (no video id holds one: the readers refuse it) and the row's position:
        // video id order, then read order.
        let mut key = Vec::with_capacity(row.video_id.len() + 9);
        key.extend_from_slice(row.video_id.as_bytes());
        key.push(0);
        key.extend_from_slice(&self.seq.to_be_bytes());
        self.by_video.push(key, postcard::to_stdvec(row).map_err(encode_err)?)?;
        self.by_uid.push(row.uid.as_bytes().to_vec(), self.seq.to_be_bytes().to_vec())?;
        self.seq += 1;
        Ok(())
    }

    pub fn finish(self) -> io::Result<SortedRows> {
        // Every row after the first of its uid (ties of a sort come in push order).
        let mut repeated = HashSet::new();
        let mut last: Option<Vec<u8>> = None;
        for r in self.by_uid.finish()? {
            let (uid, seq) = r?;
            if last.as_deref() == Some(uid.as_slice()) {
                repeated.insert(u64::from_be_bytes(seq.as_slice().try_into().map_err(|_| io::Error::from(io::ErrorKind::InvalidData))?));
            } else {
                last = Some(uid);
            }
        }
        Ok(SortedRows { rows: self.by_video.finish()?, repeated, count: self.seq as usize })
    }
}

/// The rows grouped by video ([`RowSort::finish`]).
pub struct SortedRows {
    rows: Merged,
    repeated: HashSet<u64>,
    /// Rows read.
    pub count: usize,
}

/// One video's rows, each with whether its uid is a repeat of an earlier row's.
pub type VideoRows = (String, Vec<(CaptionRow, bool)>);

impl SortedRows {
    /// No rows (a plan of nothing).
    pub fn empty(dir: &Path) -> io::Result<Self> {
        RowSort::new(dir)?.finish()
    }

    /// The next video's rows, in read order.
    pub fn next_video(&mut self) -> io::Result<Option<VideoRows>> {
        let Some(first) = self.rows.next().transpose()? else { return Ok(None) };
        let video_of = |key: &[u8]| key[..key.len().saturating_sub(9)].to_vec();
        let vid = video_of(&first.0);
        let mut rows = vec![self.decode(first)?];
        while self.rows.peek_key().is_some_and(|k| video_of(k) == vid) {
            let r = self.rows.next().transpose()?.expect("peeked");
            rows.push(self.decode(r)?);
        }
        Ok(Some((String::from_utf8_lossy(&vid).into_owned(), rows)))
    }

    fn decode(&self, (key, value): (Vec<u8>, Vec<u8>)) -> io::Result<(CaptionRow, bool)> {
        let seq = u64::from_be_bytes(key[key.len() - 8..].try_into().expect("8 bytes"));
        let row: CaptionRow = postcard::from_bytes(&value).map_err(encode_err)?;
        Ok((row, self.repeated.contains(&seq)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inputs::Sentences;

    fn row(uid: &str, video: &str, line: u32) -> CaptionRow {
        CaptionRow {
            uid: uid.into(),
            video_id: video.into(),
            start_second: line as f64,
            end_second: line as f64 + 3.0,
            sentences: Sentences::new(&["a"]),
            source: "c.csv:".into(),
            line,
            listed: None,
        }
    }

    #[test]
    fn rows_come_by_video_in_read_order_with_later_repeats_marked() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = RowSort::new(dir.path()).unwrap();
        let rows = [row("x", "vb", 1), row("y", "va", 2), row("x", "va", 3), row("z", "vb", 4), row("y", "vab", 5)];
        for r in &rows {
            s.push(r).unwrap();
        }
        let mut sorted = s.finish().unwrap();
        assert_eq!(sorted.count, 5);
        let mut got = Vec::new();
        while let Some((vid, rs)) = sorted.next_video().unwrap() {
            got.push((vid, rs.iter().map(|(r, rep)| (r.line, *rep)).collect::<Vec<_>>()));
        }
        let want = vec![
            ("va".to_owned(), vec![(2, false), (3, true)]),
            ("vab".to_owned(), vec![(5, true)]),
            ("vb".to_owned(), vec![(1, false), (4, false)]),
        ];
        assert_eq!(got, want);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "nothing named is left");
    }
}
