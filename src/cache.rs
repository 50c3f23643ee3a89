//! The work directory and its stage cache: what makes re-annotation incremental and builds resumable.
//!
//! The expensive per-video results (detect; reconstruct) are stored under `cache/` keyed by the sha256
//! of everything they depend on ([`KeyParts`]: the video file's identity, the planned timestamps, the
//! model files' sha256s, the settings that change their output, the cache format). Entries are
//! written atomically, so an entry's presence is its completion marker; a crash never leaves one half
//! written. `index/` remembers, per video, the parts of the last key stored, so `egohafl status` can say
//! *why* something would re-run. A lock file (an OS advisory lock, released by the kernel when the
//! process dies) keeps two builds off one work directory.

use crate::annotate::VideoAnnotation;
use crate::reconstruct::Reconstruction;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Bump when a stage's output for the same inputs changes (a new cache format, a changed algorithm).
pub const CACHE_FORMAT: u32 = 1;
/// Bytes hashed at each end of a video for its identity (with size and modification time).
const IDENTITY_BYTES: u64 = 64 << 10;

#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    #[error("another build (pid {pid}) is running on the work directory {path}; wait for it to finish, or use another --output")]
    Locked { path: PathBuf, pid: String },
    #[error("work directory {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
}

/// What a key is made of, by name (so a changed key can be explained).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct KeyParts(pub BTreeMap<String, String>);

impl KeyParts {
    pub fn with(mut self, name: &str, value: impl Into<String>) -> Self {
        self.0.insert(name.to_owned(), value.into());
        self
    }

    pub fn key(&self) -> String {
        hex::encode(Sha256::digest(serde_json::to_vec(&self.0).expect("strings serialise")))
    }

    /// The names of the parts that differ from `old`.
    pub fn changed_from(&self, old: &KeyParts) -> Vec<String> {
        let mut names: Vec<String> = self.0.keys().chain(old.0.keys()).cloned().collect();
        names.sort();
        names.dedup();
        names.into_iter().filter(|n| self.0.get(n) != old.0.get(n)).collect()
    }
}

/// A video file's identity: size, modification time and the sha256 of its first and last 64 KiB.
pub fn video_identity(path: &Path) -> std::io::Result<String> {
    let meta = std::fs::metadata(path)?;
    let mtime = meta.modified().ok().and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok()).map_or(0, |d| d.as_nanos());
    let mut f = File::open(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; IDENTITY_BYTES as usize];
    let n = (&mut f).take(IDENTITY_BYTES).read(&mut buf)?;
    h.update(&buf[..n]);
    if meta.len() > IDENTITY_BYTES {
        f.seek(SeekFrom::Start(meta.len().saturating_sub(IDENTITY_BYTES).max(IDENTITY_BYTES)))?;
        let n = f.read(&mut buf)?;
        h.update(&buf[..n]);
    }
    Ok(format!("{} bytes, mtime {mtime}, sha256(ends) {}", meta.len(), hex::encode(h.finalize())))
}

/// The last keys stored for a video, per stage.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct IndexEntry {
    pub video_id: String,
    pub stages: BTreeMap<String, KeyParts>,
}

/// An open, locked work directory.
pub struct WorkDir {
    root: PathBuf,
    _lock: File,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CacheError + '_ {
    move |source| CacheError::Io { path: path.to_path_buf(), source }
}

impl WorkDir {
    /// Opens (creating) `root` and takes its lock, or says who holds it.
    pub fn open(root: &Path) -> Result<Self, CacheError> {
        Self::open_with_lock(root, "lock")
    }

    /// Opens with a named lock: annotate shards of one work directory each take their own
    /// (`locks/annotate-I-of-N`), so they run side by side; a build or write takes `lock`.
    pub fn open_with_lock(root: &Path, lock_name: &str) -> Result<Self, CacheError> {
        for d in ["cache/detect", "cache/reconstruct", "index", "shards", "locks", "annotate"] {
            let p = root.join(d);
            std::fs::create_dir_all(&p).map_err(io(&p))?;
        }
        let lock_path = root.join(lock_name);
        let mut f =
            std::fs::OpenOptions::new().create(true).truncate(false).read(true).write(true).open(&lock_path).map_err(io(&lock_path))?;
        match f.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut pid = String::new();
                let _ = f.read_to_string(&mut pid);
                return Err(CacheError::Locked { path: root.to_path_buf(), pid: pid.trim().to_owned() });
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(CacheError::Io { path: lock_path, source: e }),
        }
        f.set_len(0).map_err(io(&lock_path))?;
        let _ = write!(f, "{}", std::process::id());
        let _ = f.flush();
        Ok(Self { root: root.to_path_buf(), _lock: f })
    }

    /// Opens without the lock, to read (`egohafl status` while a build runs).
    pub fn open_readonly(root: &Path) -> Result<Self, CacheError> {
        let lock_path = root.join("lock");
        std::fs::create_dir_all(root).map_err(io(root))?;
        let f = std::fs::OpenOptions::new().create(true).truncate(false).read(true).write(true).open(&lock_path).map_err(io(&lock_path))?;
        Ok(Self { root: root.to_path_buf(), _lock: f })
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    fn entry(&self, stage: &str, key: &str) -> PathBuf {
        self.root.join("cache").join(stage).join(format!("{key}.json"))
    }

    fn index_path(&self, video_id: &str) -> PathBuf {
        self.root.join("index").join(format!("{}.json", &hex::encode(Sha256::digest(video_id.as_bytes()))[..32]))
    }

    /// Loads an entry; a missing or unreadable one is `None` (the stage re-runs and rewrites it).
    fn load<T: serde::de::DeserializeOwned>(&self, stage: &str, key: &str) -> Option<T> {
        let bytes = std::fs::read(self.entry(stage, key)).ok()?;
        serde_json::from_slice(&bytes).ok()
    }

    fn store<T: Serialize>(&self, stage: &str, key: &str, value: &T) -> Result<(), CacheError> {
        let p = self.entry(stage, key);
        let bytes = serde_json::to_vec(value).expect("cache entries serialise");
        crate::atomic::write_file(&p, &bytes).map_err(io(&p))
    }

    pub fn has(&self, stage: &str, key: &str) -> bool {
        self.entry(stage, key).is_file()
    }

    pub fn load_detect(&self, key: &str) -> Option<VideoAnnotation> {
        self.load("detect", key)
    }

    pub fn store_detect(&self, key: &str, parts: &KeyParts, a: &VideoAnnotation) -> Result<(), CacheError> {
        self.store("detect", key, a)?;
        self.note(&a.video_id, "detect", parts)
    }

    pub fn load_recon(&self, key: &str) -> Option<BTreeMap<(i64, usize), Reconstruction>> {
        let v: Vec<((i64, usize), Reconstruction)> = self.load("reconstruct", key)?;
        Some(v.into_iter().collect())
    }

    pub fn store_recon(
        &self,
        key: &str,
        parts: &KeyParts,
        video_id: &str,
        r: &BTreeMap<(i64, usize), Reconstruction>,
    ) -> Result<(), CacheError> {
        let v: Vec<(&(i64, usize), &Reconstruction)> = r.iter().collect();
        self.store("reconstruct", key, &v)?;
        self.note(video_id, "reconstruct", parts)
    }

    pub fn index(&self, video_id: &str) -> IndexEntry {
        std::fs::read(self.index_path(video_id))
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .unwrap_or_else(|| IndexEntry { video_id: video_id.to_owned(), ..Default::default() })
    }

    fn note(&self, video_id: &str, stage: &str, parts: &KeyParts) -> Result<(), CacheError> {
        let mut e = self.index(video_id);
        e.stages.insert(stage.to_owned(), parts.clone());
        let p = self.index_path(video_id);
        crate::atomic::write_file(&p, &serde_json::to_vec_pretty(&e).expect("index serialises")).map_err(io(&p))
    }

    /// Removes cache entries whose key is not in `keep`, and temporary files left by killed builds.
    /// Returns `(entries removed, bytes freed)`.
    pub fn gc(&self, keep: &std::collections::BTreeSet<String>) -> Result<(u64, u64), CacheError> {
        let (mut n, mut bytes) = (0, 0);
        for stage in ["detect", "reconstruct"] {
            let dir = self.root.join("cache").join(stage);
            for e in std::fs::read_dir(&dir).map_err(io(&dir))?.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                let key = name.trim_end_matches(".json");
                let temp = name.starts_with('.') && name.contains(".tmp-");
                if temp || !keep.contains(key) {
                    bytes += e.metadata().map(|m| m.len()).unwrap_or(0);
                    std::fs::remove_file(e.path()).map_err(io(&e.path()))?;
                    n += 1;
                }
            }
        }
        Ok((n, bytes))
    }

    /// A sidecar file of the work directory (shard keys, the last build's counters).
    pub fn file(&self, rel: &str) -> PathBuf {
        self.root.join(rel)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_change_with_their_parts_and_say_which() {
        let a = KeyParts::default().with("video", "v1").with("model", "m1");
        let b = a.clone().with("model", "m2");
        assert_ne!(a.key(), b.key());
        assert_eq!(a.key(), a.clone().key());
        assert_eq!(b.changed_from(&a), vec!["model".to_string()]);
    }

    #[test]
    fn a_second_open_is_refused_while_the_first_holds_the_lock() {
        let dir = tempfile::tempdir().unwrap();
        let first = WorkDir::open(dir.path()).unwrap();
        let e = WorkDir::open(dir.path()).err().expect("second open refused");
        assert!(e.to_string().contains(&std::process::id().to_string()), "{e}");
        drop(first);
        WorkDir::open(dir.path()).expect("free again once the first is gone");
    }

    #[test]
    fn identity_changes_with_content() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("v.mp4");
        std::fs::write(&p, vec![1u8; 200_000]).unwrap();
        let a = video_identity(&p).unwrap();
        let mut b = vec![1u8; 200_000];
        b[199_999] = 2;
        std::fs::write(&p, b).unwrap();
        assert_ne!(a, video_identity(&p).unwrap());
    }
}
