//! snapshot: which build's files a reader read. A write removes the card (`README.md`) before it
//! renames its first shard and writes it again last, so a folder with a card holds one build's shards;
//! a reader that stats the card and every shard before it reads and again after it has read knows it
//! read one build's rows (the same files, by device, inode, size and modification time) or that a
//! build wrote the folder meanwhile.

use super::ReadError;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

/// The card and the shards of a dataset folder, as their stat data says.
#[derive(Debug, PartialEq)]
pub struct Snapshot {
    dir: PathBuf,
    files: Vec<(PathBuf, [i64; 5])>,
}

fn stamp(m: &std::fs::Metadata) -> [i64; 5] {
    [m.dev() as i64, m.ino() as i64, m.size() as i64, m.mtime(), m.mtime_nsec()]
}

impl Snapshot {
    /// The folder's card and shards now; a folder without its card (being written, or a write that
    /// was killed) is refused.
    pub fn take(dir: &Path) -> Result<Snapshot, ReadError> {
        let card = dir.join("README.md");
        let mut files = Vec::new();
        match std::fs::metadata(&card) {
            Ok(m) => files.push((card, stamp(&m))),
            Err(_) => return Err(ReadError::Incomplete { path: dir.to_path_buf() }),
        }
        for (_, p) in super::shards(dir)? {
            let m = std::fs::metadata(&p).map_err(|source| ReadError::Io { path: p.clone(), source })?;
            files.push((p, stamp(&m)));
        }
        Ok(Snapshot { dir: dir.to_path_buf(), files })
    }

    /// Refuses a folder whose card or shards are not the files this snapshot saw.
    pub fn still_holds(&self) -> Result<(), ReadError> {
        match Snapshot::take(&self.dir) {
            Ok(now) if now == *self => Ok(()),
            _ => Err(ReadError::Changed { path: self.dir.clone() }),
        }
    }
}
