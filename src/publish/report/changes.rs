//! changes: the clips `--against` finds added (in the dataset, not in the other side), removed (in the
//! other side only) and changed (in both, differing as `compare` judges), in total and per video. Each
//! uid's outcome goes to an external sort by video; [`Tally::finish`] merges it a video at a time and
//! keeps the [`VIDEOS`] videos with the most changes. The first uids of each kind are kept in uid order.

use crate::dataset::read::ReadClip;
use crate::util::extsort::Sorter;
use std::io;
use std::path::Path;

/// Videos listed (most changes first).
pub const VIDEOS: usize = 50;
/// Uids listed per kind.
pub const UIDS: usize = 20;

#[derive(Debug, Default, Clone, PartialEq, serde::Serialize)]
pub struct VideoChanges {
    pub video: String,
    pub added: u64,
    pub removed: u64,
    pub changed: u64,
    /// Its first changed (or added, or removed) uids, in uid order.
    pub uids: Vec<String>,
}

#[derive(Debug, Default, Clone, PartialEq, serde::Serialize)]
pub struct Changes {
    pub added: u64,
    pub removed: u64,
    pub changed: u64,
    pub unchanged: u64,
    pub added_uids: Vec<String>,
    pub removed_uids: Vec<String>,
    pub changed_uids: Vec<String>,
    /// Videos with a change.
    pub videos_changed: u64,
    pub videos: Vec<VideoChanges>,
}

pub struct Tally {
    c: Changes,
    sort: Sorter,
}

impl Tally {
    pub fn new(tmp: &Path) -> io::Result<Tally> {
        Ok(Tally { c: Changes::default(), sort: Sorter::new(tmp, 4 << 20)? })
    }

    /// One uid: its first copy in the dataset (`a`) and in the other side (`b`).
    pub fn add(&mut self, a: Option<&ReadClip>, b: Option<&ReadClip>, differ: bool) -> io::Result<()> {
        let (kind, clip) = match (a, b) {
            (Some(x), None) => (b'a', x),
            (None, Some(y)) => (b'r', y),
            (Some(x), Some(_)) if differ => (b'c', x),
            (Some(_), Some(_)) => {
                self.c.unchanged += 1;
                return Ok(());
            }
            (None, None) => return Ok(()),
        };
        let (n, uids) = match kind {
            b'a' => (&mut self.c.added, &mut self.c.added_uids),
            b'r' => (&mut self.c.removed, &mut self.c.removed_uids),
            _ => (&mut self.c.changed, &mut self.c.changed_uids),
        };
        *n += 1;
        if uids.len() < UIDS {
            uids.push(clip.row.uid.clone());
        }
        let mut value = vec![kind];
        value.extend_from_slice(clip.row.uid.as_bytes());
        self.sort.push(clip.row.video_id.as_bytes().to_vec(), value)
    }

    pub fn finish(self) -> io::Result<Changes> {
        let Tally { mut c, sort } = self;
        let mut merged = sort.finish()?;
        let mut videos: Vec<VideoChanges> = Vec::new();
        while let Some((video, values)) = merged.next_group()? {
            let mut v = VideoChanges { video: String::from_utf8_lossy(&video).into_owned(), ..Default::default() };
            for value in &values {
                match value.first() {
                    Some(b'a') => v.added += 1,
                    Some(b'r') => v.removed += 1,
                    _ => v.changed += 1,
                }
                if v.uids.len() < 5 {
                    v.uids.push(String::from_utf8_lossy(&value[1..]).into_owned());
                }
            }
            c.videos_changed += 1;
            videos.push(v);
            let total = |v: &VideoChanges| v.added + v.removed + v.changed;
            videos.sort_by(|x, y| total(y).cmp(&total(x)).then_with(|| x.video.cmp(&y.video)));
            videos.truncate(VIDEOS);
        }
        c.videos = videos;
        Ok(c)
    }
}
