//! fileid: what a file is, read cheaply. Its stat data ([`Stamp`]: size, mtime, ctime, inode and
//! device, what says, as in git's index, that it is the file that was read), a video's sampled
//! identity ([`video_identity`]: size, mtime and 64 ranges), and [`FileMemo`]: what was read from a
//! file (a video's probe and identity) remembered by its stamp, one small record a file in a folder,
//! so a command over 9,500 unchanged videos reads 9,500 records of a few hundred bytes instead of
//! opening 9,500 containers.
//!
//! Contract: a remembered value is given only while the file's stamp is the one it had when it was
//! read, and never with `verify`; records are written only through a memo opened writable, each whole
//! (temporary name, then rename), so tasks sharing the folder never read half a record; a damaged,
//! foreign or oversized record reads as none. A record is a cache of what can be read again: losing
//! one costs one read of its file.

use serde::{de::DeserializeOwned, Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Ranges hashed across a video for its identity (with size and modification time), and their length:
/// 256 KiB in 64 reads per video at most (every build and status reads them for every video, so the
/// cost stays near the old two 64 KiB ends on a network file system), and a change of more than
/// `size / IDENTITY_RANGES` bytes anywhere is seen; `--verify` hashes whole files for the rest.
const IDENTITY_RANGES: u64 = 64;
const IDENTITY_RANGE_BYTES: u64 = 4 << 10;

/// A file's stat data: what says, as in git's index, that it is the file that was read. A write
/// changes its ctime (which no user can set back), a swapped file its inode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stamp {
    pub size: u64,
    pub mtime_ns: i128,
    pub ctime_ns: i128,
    pub ino: u64,
    pub dev: u64,
}

impl Stamp {
    pub fn of(path: &Path) -> std::io::Result<Stamp> {
        use std::os::unix::fs::MetadataExt;
        let m = std::fs::metadata(path)?;
        let ns = |s: i64, n: i64| s as i128 * 1_000_000_000 + n as i128;
        Ok(Stamp {
            size: m.len(),
            mtime_ns: ns(m.mtime(), m.mtime_nsec()),
            ctime_ns: ns(m.ctime(), m.ctime_nsec()),
            ino: m.ino(),
            dev: m.dev(),
        })
    }
}

/// The largest record read (a video's is about 400 bytes).
const RECORD_MAX_BYTES: u64 = 64 << 10;

/// Values read from files, remembered by the files' stamps in a folder of records (one a file and
/// kind: `<dir>/<kind>/<sha256 of the path>.json`).
pub struct FileMemo {
    dir: Option<PathBuf>,
    writable: bool,
    verify: bool,
}

/// One file's remembered value.
#[derive(Serialize, Deserialize)]
struct Record<V> {
    stamp: Stamp,
    value: V,
}

/// How a process's memo lookups went: values given from records, and files read (no record, a
/// changed stamp, or `verify`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct MemoCounts {
    pub remembered: u64,
    pub read: u64,
}

static REMEMBERED: AtomicU64 = AtomicU64::new(0);
static READ: AtomicU64 = AtomicU64::new(0);

/// This process's memo lookups so far.
pub fn memo_counts() -> MemoCounts {
    MemoCounts { remembered: REMEMBERED.load(Ordering::Relaxed), read: READ.load(Ordering::Relaxed) }
}

impl FileMemo {
    /// No memo: every file is read.
    pub fn none() -> Self {
        Self { dir: None, writable: false, verify: true }
    }

    /// The memo in `dir`; `writable`: what is read is recorded (the commands that hold the work
    /// directory's lock); `verify`: nothing remembered is trusted.
    pub fn open(dir: &Path, writable: bool, verify: bool) -> Self {
        Self { dir: Some(dir.to_path_buf()), writable, verify }
    }

    fn record_path(&self, kind: &str, path: &Path) -> Option<PathBuf> {
        let hash = hex::encode(Sha256::digest(path.as_os_str().as_encoded_bytes()));
        Some(self.dir.as_ref()?.join(kind).join(format!("{}.json", &hash[..32])))
    }

    /// The `kind` value of the file at `path`: remembered while its stamp holds, else `read` (and
    /// recorded, when the memo is writable and the file did not change while it was read). A file
    /// that cannot be stat'ed is read, so `read` says why it cannot be.
    pub fn get_or<V, E>(&self, kind: &str, path: &Path, read: impl FnOnce() -> Result<V, E>) -> Result<V, E>
    where
        V: Serialize + DeserializeOwned,
    {
        let (Some(at), Ok(stamp)) = (self.record_path(kind, path), Stamp::of(path)) else {
            READ.fetch_add(1, Ordering::Relaxed);
            return read();
        };
        if !self.verify {
            let rec = crate::util::fs::read_bounded(&at, RECORD_MAX_BYTES).ok().and_then(|b| serde_json::from_slice::<Record<V>>(&b).ok());
            if let Some(rec) = rec.filter(|r| r.stamp == stamp) {
                REMEMBERED.fetch_add(1, Ordering::Relaxed);
                return Ok(rec.value);
            }
        }
        READ.fetch_add(1, Ordering::Relaxed);
        let value = read()?;
        if self.writable && Stamp::of(path).is_ok_and(|s| s == stamp) {
            // A record lost (a full disk, a read-only folder) costs one read next time: not an error.
            let _ = write_record(&at, &Record { stamp, value: &value });
        }
        Ok(value)
    }
}

/// A record written whole: a temporary name in its folder, then renamed (no fsync: a record lost in a
/// crash is read again from its file).
fn write_record<V: Serialize>(at: &Path, rec: &Record<&V>) -> std::io::Result<()> {
    std::fs::create_dir_all(crate::util::atomic::parent_dir(at))?;
    let temp = crate::util::atomic::temp_path(at);
    let bytes = serde_json::to_vec(rec).map_err(std::io::Error::other)?;
    let placed = std::fs::write(&temp, bytes).and_then(|()| std::fs::rename(&temp, at));
    if placed.is_err() {
        let _ = std::fs::remove_file(&temp);
    }
    placed
}

/// A video file's identity: size, modification time and the sha256 of [`IDENTITY_RANGES`] ranges spread
/// evenly over the file, the first and the last included (the whole file when it is smaller than them).
/// `egohafl status --verify` hashes whole files.
pub fn video_identity(path: &Path) -> std::io::Result<String> {
    let meta = std::fs::metadata(path)?;
    let mtime = meta.modified().ok().and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok()).map_or(0, |d| d.as_nanos());
    let mut f = File::open(path)?;
    let mut h = Sha256::new();
    let len = meta.len();
    let mut buf = vec![0u8; IDENTITY_RANGE_BYTES as usize];
    if len <= IDENTITY_RANGES * IDENTITY_RANGE_BYTES {
        std::io::copy(&mut f, &mut h)?;
    } else {
        let last = len - IDENTITY_RANGE_BYTES;
        let step = last / (IDENTITY_RANGES - 1);
        for i in 0..IDENTITY_RANGES - 1 {
            f.seek(SeekFrom::Start(step * i))?;
            f.read_exact(&mut buf)?;
            h.update(&buf);
        }
        // The last spread range and the file's last bytes overlap (they are at most 63 bytes apart):
        // one read gives both, hashed as two ranges (the identity of earlier versions, read once).
        let from = step * (IDENTITY_RANGES - 1);
        let mut tail = vec![0u8; (len - from) as usize];
        f.seek(SeekFrom::Start(from))?;
        f.read_exact(&mut tail)?;
        h.update(&tail[..IDENTITY_RANGE_BYTES as usize]);
        h.update(&tail[(last - from) as usize..]);
    }
    Ok(format!("{len} bytes, mtime {mtime}, sha256({IDENTITY_RANGES} ranges) {}", hex::encode(h.finalize())))
}

/// Whether two [`video_identity`] strings name the same content: the same size and sampled ranges,
/// whatever the modification times (a copy of a file is the same video).
pub fn same_content(a: &str, b: &str) -> bool {
    let content = |s: &str| -> Option<(String, String)> {
        let (len, rest) = s.split_once(" bytes, ")?;
        let (_, hash) = rest.rsplit_once(' ')?;
        Some((len.to_owned(), hash.to_owned()))
    };
    content(a).is_some_and(|x| Some(x) == content(b))
}

#[cfg(test)]
mod tests {
    use super::*;
    use sha2::{Digest, Sha256};

    #[test]
    fn the_identity_reads_each_range_once_and_is_what_it_was() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("v.mp4");
        let bytes: Vec<u8> = (0..1_000_003u32).map(|i| (i.wrapping_mul(2654435761) >> 24) as u8).collect();
        std::fs::write(&p, &bytes).unwrap();
        // The identity as earlier versions computed it: 64 spread ranges, then the last bytes again.
        let (len, r) = (bytes.len() as u64, IDENTITY_RANGE_BYTES);
        let last = len - r;
        let mut h = Sha256::new();
        for i in 0..IDENTITY_RANGES {
            let at = (last / (IDENTITY_RANGES - 1) * i) as usize;
            h.update(&bytes[at..at + r as usize]);
        }
        h.update(&bytes[last as usize..]);
        let id = video_identity(&p).unwrap();
        assert!(id.starts_with("1000003 bytes, mtime ") && id.ends_with(&hex::encode(h.finalize())), "{id}");
    }

    #[test]
    fn a_copy_has_the_same_content_and_an_edit_does_not() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("v.mp4");
        std::fs::write(&p, vec![7u8; 10_000]).unwrap();
        let a = video_identity(&p).unwrap();
        let q = dir.path().join("copy.mp4");
        std::fs::write(&q, vec![7u8; 10_000]).unwrap();
        assert!(same_content(&a, &video_identity(&q).unwrap()));
        std::fs::write(&q, vec![8u8; 10_000]).unwrap();
        assert!(!same_content(&a, &video_identity(&q).unwrap()));
        assert!(!same_content(&a, "not an identity"));
    }

    #[test]
    fn identity_changes_with_content() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("v.mp4");
        std::fs::write(&p, vec![1u8; 200_000]).unwrap();
        let a = video_identity(&p).unwrap();
        let mut b = vec![1u8; 200_000];
        b[199_999] = 2;
        std::fs::write(&p, &b).unwrap();
        assert_ne!(a, video_identity(&p).unwrap());
        // A large file changed in the middle only, with its size and mtime kept, is a new identity.
        let mut big = vec![7u8; 10 << 20];
        std::fs::write(&p, &big).unwrap();
        let mtime = std::fs::metadata(&p).unwrap().modified().unwrap();
        let a = video_identity(&p).unwrap();
        big[(5 << 20)..(5 << 20) + 400_000].fill(9);
        std::fs::write(&p, &big).unwrap();
        std::fs::File::options().write(true).open(&p).unwrap().set_modified(mtime).unwrap();
        assert_ne!(a, video_identity(&p).unwrap(), "a 400 kB change in the middle");
    }

    #[test]
    fn a_value_is_remembered_while_the_file_is_unchanged() {
        let dir = tempfile::tempdir().unwrap();
        let (p, memo_dir) = (dir.path().join("v.mp4"), dir.path().join("memo"));
        std::fs::write(&p, b"one").unwrap();
        let reads = std::cell::Cell::new(0);
        let size = |m: &FileMemo| {
            m.get_or("size", &p, || -> std::io::Result<u64> {
                reads.set(reads.get() + 1);
                Ok(std::fs::metadata(&p)?.len())
            })
        };
        // A read-only memo records nothing; a writable one records, and the next lookup reads no file.
        assert_eq!(size(&FileMemo::open(&memo_dir, false, false)).unwrap(), 3);
        assert!(!memo_dir.exists(), "read-only: no record written");
        let memo = FileMemo::open(&memo_dir, true, false);
        assert_eq!((size(&memo).unwrap(), size(&memo).unwrap(), reads.get()), (3, 3, 2));
        assert_eq!(size(&FileMemo::open(&memo_dir, false, false)).unwrap(), 3);
        assert_eq!(reads.get(), 2, "remembered by a read-only memo too");
        // `verify` reads again; a rewrite (new mtime/ctime, here also a new size) is read again.
        assert_eq!((size(&FileMemo::open(&memo_dir, false, true)).unwrap(), reads.get()), (3, 3));
        std::fs::write(&p, b"three").unwrap();
        assert_eq!((size(&memo).unwrap(), reads.get()), (5, 4));
        // The same size and mtime set back: the ctime still tells.
        let mtime = std::fs::metadata(&p).unwrap().modified().unwrap();
        std::thread::sleep(std::time::Duration::from_millis(20));
        std::fs::write(&p, b"THREE").unwrap();
        std::fs::File::options().write(true).open(&p).unwrap().set_modified(mtime).unwrap();
        let got: String = memo.get_or("text", &p, || std::fs::read_to_string(&p)).unwrap();
        assert_eq!(got, "THREE");
        std::fs::write(&p, b"three").unwrap();
        std::fs::File::options().write(true).open(&p).unwrap().set_modified(mtime).unwrap();
        let again: String = memo.get_or("text", &p, || std::fs::read_to_string(&p)).unwrap();
        assert_eq!(again, "three", "same size, same mtime, new ctime: read again");
        // A damaged record reads as none; a missing file is read (and its error given).
        for rec in std::fs::read_dir(memo_dir.join("size")).unwrap() {
            std::fs::write(rec.unwrap().path(), b"{not json").unwrap();
        }
        assert_eq!((size(&memo).unwrap(), reads.get()), (5, 5));
        std::fs::remove_file(&p).unwrap();
        assert!(size(&memo).is_err());
    }
}
