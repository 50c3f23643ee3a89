//! The work directory and its stage cache: what makes re-annotation incremental and builds resumable.
//!
//! The expensive results (detect: one track per tracking unit; reconstruct: one map of hands per unit)
//! are stored under `cache/{stage}/` keyed by the sha256 of everything they depend on ([`KeyParts`]: the
//! video file's identity, the unit, the model files' sha256s, the settings that change their output,
//! the cache format; never the caption rows). Entries are
//! written atomically, so a crash never leaves one half written.
//!
//! An entry keeps exactly what the stage computed: a binary encoding (postcard) in which every float,
//! NaN and infinities included, round-trips bit for bit, behind a magic line and the sha256 of the
//! payload, which is verified on every load. "Fresh" means one thing for `build`, `write` and `status
//! --verify`: the entry [`Loaded::Fresh`] loads and verifies. An entry that is present but does not
//! load ([`Loaded::Corrupt`], edited, truncated, of another format) is reported, and recomputed.
//!
//! Beside each entry its record (`{key}.rec`, written after the entry: its size, its sha256, and what
//! `status` needs to judge it, such as a track's frame size or the targets a reconstruction was made
//! for), so that `status` and `gc` decide from a few hundred bytes per entry instead of loading it;
//! `status --verify` and the build load entries. [`cache_reads`] counts what this process read of the
//! cache, for `status` to report.
//!
//! `index/` remembers, per video, the parts of the last key stored, so `egohafl status` can say *why*
//! something would re-run. A lock file (an OS advisory lock, released by the kernel when the process
//! dies) keeps two builds off one work directory. Every writer (a build, a write, an annotate task)
//! also holds `locks/tasks` shared; `gc` holds it alone ([`WorkDir::open_alone`]), so it never removes
//! an entry a running task is writing (whose keys are in no record yet): it is refused, naming the
//! running tasks, and an annotate task that starts while `gc` runs waits for it.

use crate::stage::{Cached, StageName};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// Bump when a stage's output for the same inputs changes (a new cache format, a changed algorithm).
pub const CACHE_FORMAT: u32 = 5;
/// The first bytes of every cache entry (then its key, 64 hex digits, then 32 bytes of sha256 of key and
/// payload, then the payload).
const ENTRY_MAGIC: &[u8] = b"egohafl-cache-v3\n";
/// The length of a key (hex sha256).
const KEY_LEN: usize = 64;
#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    #[error("another build (pid {pid}) is running on the work directory {path}; wait for it to finish, or use another --output")]
    Locked { path: PathBuf, pid: String },
    #[error("work directory {path}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{tasks} running on the work directory {path}: their new entries are in no record yet, so gc could remove them; run gc once they have ended")]
    TasksRunning { path: PathBuf, tasks: String },
}

/// The lock a build or write holds (an annotate task holds its own, under `locks/`).
const BUILD_LOCK: &str = "lock";
/// The lock every writer of a work directory holds shared and `gc` alone.
const TASKS_LOCK: &str = "tasks";

pub use crate::util::hash::file_sha256;

mod key;
pub mod stage;
mod housekeeping;
pub use key::{same_content, video_identity, KeyParts};
pub use stage::{CachedStage, UnitEntry, UnitKeys};

/// The parts of the last key stored for a video, per stage (any of its units).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct IndexEntry {
    pub video_id: String,
    pub stages: BTreeMap<StageName, KeyParts>,
    /// The whole file's sha256 when it was last tracked, with the identity it had then.
    #[serde(default)]
    pub content: Option<ContentRecord>,
    /// Per stage, the units (their `unit` key part) stored under the stage's last parts: a missing
    /// entry of one of them is gone, of another one new (`status` tells the two apart).
    #[serde(default)]
    pub units: BTreeMap<StageName, std::collections::BTreeSet<String>>,
    /// Per stage, the keys of the entries stored under the stage's last parts: what `gc` keeps of a
    /// video it cannot read now (its keys cannot be made without reading it). A stage with units and no
    /// list was stored by an egohafl before the lists: its keys are unknown ([`IndexEntry::kept_keys`]).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub keys: BTreeMap<StageName, std::collections::BTreeSet<String>>,
}

impl IndexEntry {
    /// The keys of this video's entries, for a `gc` that cannot read the video: `None` when a stage's
    /// are unknown (stored by an egohafl before the lists), so nothing of the cache may be removed.
    pub fn kept_keys(&self) -> Option<std::collections::BTreeSet<String>> {
        let mut out = std::collections::BTreeSet::new();
        for (stage, units) in &self.units {
            match self.keys.get(stage) {
                Some(k) => out.extend(k.iter().cloned()),
                None if units.is_empty() => {}
                None => return None,
            }
        }
        Some(out)
    }
}

/// A video's whole-file sha256, recorded when a build tracked it (what `--verify` compares against).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContentRecord {
    pub identity: String,
    pub sha256: String,
}

/// What the cache keeps beside an entry (`{key}.rec`): enough for `status` and `gc` to judge it
/// without reading it. Written after the entry, so a record always describes an entry that was whole.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EntryRecord {
    /// The entry file's size and sha256.
    pub bytes: u64,
    pub sha256: String,
    /// A track's annotation frame size.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<(u32, u32)>,
    /// A reconstruction's: the digest of the targets (picked timestamps) of the unit it holds the hands of.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub targets: Option<String>,
}

/// What an entry's record says, without reading the entry.
#[derive(Debug)]
pub enum Indexed {
    /// The record, and an entry file of the recorded size beside it.
    Present(EntryRecord),
    Missing,
    /// An entry without a record (written by an egohafl before records, or a store killed between the
    /// two): only loading it can tell.
    Unrecorded,
    /// The entry's size is not the recorded one (truncated or replaced): it would be recomputed.
    Altered(String),
}

/// What this process has read of work-directory caches: bytes, records and entries.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct CacheReads {
    pub bytes: u64,
    pub records: u64,
    pub entries: u64,
}

static READ_BYTES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
static READ_RECORDS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
static READ_ENTRIES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// What this process has read of caches so far (entries, their records, the per-video index).
pub fn cache_reads() -> CacheReads {
    use std::sync::atomic::Ordering::Relaxed;
    CacheReads { bytes: READ_BYTES.load(Relaxed), records: READ_RECORDS.load(Relaxed), entries: READ_ENTRIES.load(Relaxed) }
}

fn counted_read(path: &Path, counter: &std::sync::atomic::AtomicU64) -> std::io::Result<Vec<u8>> {
    use std::sync::atomic::Ordering::Relaxed;
    let bytes = std::fs::read(path)?;
    READ_BYTES.fetch_add(bytes.len() as u64, Relaxed);
    counter.fetch_add(1, Relaxed);
    Ok(bytes)
}

/// What loading a cache entry found.
#[derive(Debug)]
pub enum Loaded<T> {
    Fresh(T),
    Missing,
    /// Present but unusable: why, in words (for the report).
    Corrupt(String),
}

impl<T> Loaded<T> {
    /// The value of a fresh entry.
    pub fn into_fresh(self) -> Option<T> {
        match self {
            Loaded::Fresh(v) => Some(v),
            _ => None,
        }
    }
}

/// An entry's bytes: magic, its key, sha256 of key and payload, payload.
pub fn encode_entry<T: Serialize>(key: &str, value: &T) -> Vec<u8> {
    let payload = postcard::to_stdvec(value).expect("cache entries serialise");
    let mut out = Vec::with_capacity(ENTRY_MAGIC.len() + KEY_LEN + 32 + payload.len());
    out.extend_from_slice(ENTRY_MAGIC);
    out.extend_from_slice(key.as_bytes());
    out.extend_from_slice(&Sha256::new().chain_update(key.as_bytes()).chain_update(&payload).finalize());
    out.extend_from_slice(&payload);
    out
}

/// The record of an entry's bytes.
fn record_of<T: Cached>(bytes: &[u8], value: &T, targets: Option<&str>) -> EntryRecord {
    EntryRecord {
        bytes: bytes.len() as u64,
        sha256: hex::encode(Sha256::digest(bytes)),
        frame: value.frame_size(),
        targets: targets.map(str::to_owned),
    }
}

/// Why an entry's bytes do not load as the entry of a key.
#[derive(Debug, thiserror::Error)]
pub enum EntryError {
    #[error("not an egohafl cache entry of this version")]
    NotAnEntry,
    #[error("truncated")]
    Truncated,
    #[error("checksum mismatch (the entry was altered or damaged)")]
    Checksum,
    #[error("holds the entry of key {stored}, not its own (moved or swapped)")]
    Swapped { stored: String },
    #[error("does not decode")]
    Decode(#[source] postcard::Error),
}

/// Decodes and verifies an entry's bytes as the entry of `key`; `Err` says why it does not load (an
/// entry of another key, moved or swapped into this one's place, is refused).
pub fn decode_entry<T: serde::de::DeserializeOwned>(key: &str, bytes: &[u8]) -> Result<T, EntryError> {
    let rest = bytes.strip_prefix(ENTRY_MAGIC).ok_or(EntryError::NotAnEntry)?;
    if rest.len() < KEY_LEN + 32 {
        return Err(EntryError::Truncated);
    }
    let (stored, rest) = rest.split_at(KEY_LEN);
    let (sum, payload) = rest.split_at(32);
    if Sha256::new().chain_update(stored).chain_update(payload).finalize().as_slice() != sum {
        return Err(EntryError::Checksum);
    }
    if stored != key.as_bytes() {
        return Err(EntryError::Swapped { stored: String::from_utf8_lossy(stored).into_owned() });
    }
    postcard::from_bytes(payload).map_err(EntryError::Decode)
}

/// The folder of the stage cache in a work directory: one folder per [`StageName::CACHED`] stage in it.
pub const CACHE_DIR: &str = "cache";
/// Per video, the stage keys its cache entries were computed under (`index/{video hash}.json`).
pub const INDEX_DIR: &str = "index";
/// Per shard written, its rows' content key (`shards/{name}.json`), so an unchanged shard is kept.
pub const SHARDS_DIR: &str = "shards";
/// The rows of the build in progress, on their way to the write stage ([`crate::dataset::spill`]).
pub const SPILL_DIR: &str = "spill";
/// The annotate shards' own locks (`locks/annotate-I-of-N`).
pub const LOCKS_DIR: &str = "locks";
/// The folder of the inputs' file records ([`WorkDir::file_memo`]: videos' probes and identities).
pub const FILES_DIR: &str = "files";
/// The annotate shards' completion markers (`annotate/I-of-N.json`).
pub const MARKERS_DIR: &str = "annotate";

/// An open, locked work directory.
pub struct WorkDir {
    root: PathBuf,
    /// Held for the life of a writing `WorkDir`; `None` for a read-only one.
    _lock: Option<File>,
    /// `locks/tasks`, shared (any writer) or alone (`gc`).
    _tasks: Option<File>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CacheError + '_ {
    move |source| CacheError::Io { path: path.to_path_buf(), source }
}

impl WorkDir {
    /// Opens (creating) `root` and takes its lock, or says who holds it.
    pub fn open(root: &Path) -> Result<Self, CacheError> {
        Self::open_with_lock(root, BUILD_LOCK)
    }

    /// Opens with a named lock: annotate shards of one work directory each take their own
    /// (`locks/annotate-I-of-N`), so they run side by side; a build or write takes `lock`.
    pub fn open_with_lock(root: &Path, lock_name: &str) -> Result<Self, CacheError> {
        let mut w = Self::locked(root, lock_name)?;
        // Shared with every other writer; waits while a gc holds it alone (gc is short).
        let tasks = Self::tasks_file(root)?;
        tasks.lock_shared().map_err(io(&root.join(LOCKS_DIR).join(TASKS_LOCK)))?;
        w._tasks = Some(tasks);
        Ok(w)
    }

    /// The work directory's folders made and the lock `lock_name` taken (`locks/tasks` not yet held).
    fn locked(root: &Path, lock_name: &str) -> Result<Self, CacheError> {
        let stages = StageName::CACHED.map(|s| Path::new(CACHE_DIR).join(s.as_str()));
        for p in stages.iter().map(PathBuf::as_path).chain([INDEX_DIR, SHARDS_DIR, LOCKS_DIR, MARKERS_DIR].map(Path::new)) {
            let p = root.join(p);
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
                let pid = match pid.trim() {
                    "" => "unknown".to_owned(),
                    p => p.to_owned(),
                };
                return Err(CacheError::Locked { path: root.to_path_buf(), pid });
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(CacheError::Io { path: lock_path, source: e }),
        }
        f.set_len(0).map_err(io(&lock_path))?;
        let _ = write!(f, "{}", std::process::id());
        let _ = f.flush();
        Ok(Self { root: root.to_path_buf(), _lock: Some(f), _tasks: None })
    }

    fn tasks_file(root: &Path) -> Result<File, CacheError> {
        let p = root.join(LOCKS_DIR).join(TASKS_LOCK);
        std::fs::OpenOptions::new().create(true).truncate(false).read(true).write(true).open(&p).map_err(io(&p))
    }

    /// Opens without the lock and without creating or writing anything, to read (`egohafl status` while
    /// a build runs, or on a read-only output). A folder that does not exist reads as an empty cache.
    pub fn open_readonly(root: &Path) -> Self {
        Self { root: root.to_path_buf(), _lock: None, _tasks: None }
    }

    /// Whether a build ever used this work directory.
    pub fn exists(&self) -> bool {
        self.root.join(CACHE_DIR).is_dir()
    }

    fn entry(&self, stage: StageName, key: &str) -> PathBuf {
        self.root.join(CACHE_DIR).join(stage.as_str()).join(format!("{key}.bin"))
    }

    fn record_path(&self, stage: StageName, key: &str) -> PathBuf {
        self.root.join(CACHE_DIR).join(stage.as_str()).join(format!("{key}.rec"))
    }

    /// An entry's record, if it has one.
    pub fn record(&self, stage: StageName, key: &str) -> Option<EntryRecord> {
        serde_json::from_slice(&counted_read(&self.record_path(stage, key), &READ_RECORDS).ok()?).ok()
    }

    /// What a stage's entry is, judged from its record and the entry file's size (never its content).
    pub fn indexed<T: Cached>(&self, key: &str) -> Indexed {
        let entry = self.entry(T::STAGE, key);
        let Ok(meta) = std::fs::metadata(&entry) else { return Indexed::Missing };
        match self.record(T::STAGE, key) {
            None => Indexed::Unrecorded,
            Some(r) if r.bytes == meta.len() => Indexed::Present(r),
            Some(r) => Indexed::Altered(format!(
                "cache entry {} is {} bytes, not the {} recorded when it was written (truncated or replaced)",
                entry.display(),
                meta.len(),
                r.bytes
            )),
        }
    }

    /// Writes an entry's record (after the entry).
    fn store_record(&self, stage: StageName, key: &str, record: &EntryRecord) -> Result<(), CacheError> {
        let p = self.record_path(stage, key);
        crate::util::atomic::write_file(&p, &serde_json::to_vec(record).expect("records serialise")).map_err(io(&p))
    }

    /// Notes the targets a reconstruction entry now serves (the build, when a unit's new targets need
    /// the same hands): its record is rewritten only when they changed.
    pub fn note_targets<T: Cached>(&self, key: &str, targets: &str) -> Result<(), CacheError> {
        match self.record(T::STAGE, key) {
            Some(r) if r.targets.as_deref() == Some(targets) => Ok(()),
            Some(mut r) => {
                r.targets = Some(targets.to_owned());
                self.store_record(T::STAGE, key, &r)
            }
            None => Ok(()),
        }
    }

    fn index_path(&self, video_id: &str) -> PathBuf {
        self.root.join(INDEX_DIR).join(format!("{}.json", &hex::encode(Sha256::digest(video_id.as_bytes()))[..32]))
    }

    /// Loads and verifies an entry. A writable work directory gives a fresh entry without a record
    /// (an older egohafl's) its record.
    fn load_entry<T: Cached>(&self, key: &str) -> Loaded<T> {
        let p = self.entry(T::STAGE, key);
        match counted_read(&p, &READ_ENTRIES) {
            Ok(bytes) => match decode_entry::<T>(key, &bytes) {
                Ok(v) => {
                    if self._lock.is_some() && !self.record_path(T::STAGE, key).exists() {
                        let _ = self.store_record(T::STAGE, key, &record_of(&bytes, &v, None));
                    }
                    Loaded::Fresh(v)
                }
                Err(why) => Loaded::Corrupt(format!("cache entry {} {}", p.display(), crate::util::error::chain(&why))),
            },
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Loaded::Missing,
            Err(e) => Loaded::Corrupt(format!("cache entry {} cannot be read: {e}", p.display())),
        }
    }

    /// A stage's entry, loaded and verified: what "fresh" means for the build, `write` and
    /// `status --verify` alike.
    pub fn load<T: Cached>(&self, key: &str) -> Loaded<T> {
        self.load_entry(key)
    }

    /// Stores a stage's entry (atomically), then its record (with `targets`, a reconstruction's unit
    /// targets digest), and notes its key's parts in the video's index.
    pub fn store<T: Cached>(
        &self,
        key: &str,
        parts: &KeyParts,
        video_id: &str,
        value: &T,
        targets: Option<&str>,
    ) -> Result<(), CacheError> {
        let p = self.entry(T::STAGE, key);
        let bytes = encode_entry(key, value);
        crate::util::atomic::write_file(&p, &bytes).map_err(io(&p))?;
        self.store_record(T::STAGE, key, &record_of(&bytes, value, targets))?;
        self.note(video_id, T::STAGE, T::OWN_PARTS, parts, key)
    }

    pub fn index(&self, video_id: &str) -> IndexEntry {
        counted_read(&self.index_path(video_id), &READ_RECORDS)
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .unwrap_or_else(|| IndexEntry { video_id: video_id.to_owned(), ..Default::default() })
    }

    /// Records a video's whole-file sha256 (after a build tracked it).
    pub fn note_content(&self, video_id: &str, content: ContentRecord) -> Result<(), CacheError> {
        self.update_index(video_id, |e| e.content = Some(content))
    }

    /// Removes a stage's entry and its record (`build --verify`, for a video whose file changed
    /// unseen). Returns whether an entry was there.
    pub fn forget(&self, stage: StageName, key: &str) -> Result<bool, CacheError> {
        let p = self.entry(stage, key);
        let _ = std::fs::remove_file(self.record_path(stage, key));
        match std::fs::remove_file(&p) {
            Ok(()) => Ok(true),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(false),
            Err(e) => Err(CacheError::Io { path: p, source: e }),
        }
    }

    fn note(&self, video_id: &str, stage: StageName, own: &[&str], parts: &KeyParts, key: &str) -> Result<(), CacheError> {
        self.update_index(video_id, |e| {
            let same = e.stages.get(&stage).is_some_and(|old| old.without(own) == parts.without(own));
            let units = e.units.entry(stage).or_default();
            // Units an earlier egohafl stored (no list): their keys stay unknown until the parts change.
            let unlisted = same && !units.is_empty() && !e.keys.contains_key(&stage);
            if !same {
                units.clear();
                e.keys.insert(stage, Default::default());
            }
            units.extend(parts.0.get(stage::UNIT_PART).cloned());
            if !unlisted {
                e.keys.entry(stage).or_default().insert(key.to_owned());
            }
            e.stages.insert(stage, parts.clone());
        })
    }

    /// Reads a video's index entry, changes it and writes it back (atomically).
    fn update_index(&self, video_id: &str, change: impl FnOnce(&mut IndexEntry)) -> Result<(), CacheError> {
        let mut e = self.index(video_id);
        change(&mut e);
        let p = self.index_path(video_id);
        crate::util::atomic::write_file(&p, &serde_json::to_vec_pretty(&e).expect("index serialises")).map_err(io(&p))
    }

    /// Removes cache entries whose key is not in `keep` (with their records), and temporary files left
    /// by killed builds (with `dry_run`, removes nothing). Returns `(entries and temporary files removed,
    /// bytes freed)`: a record goes with its entry and is not counted apart.
    pub fn gc(&self, keep: &std::collections::BTreeSet<String>, dry_run: bool) -> Result<(u64, u64), CacheError> {
        let (mut n, mut bytes) = (0, 0);
        for stage in StageName::CACHED {
            let dir = self.root.join(CACHE_DIR).join(stage.as_str());
            for e in std::fs::read_dir(&dir).map_err(io(&dir))?.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                let key = name.split('.').next().unwrap_or_default();
                // A temporary file of a process that is gone (a live one's is being written: skipped).
                let temp = match crate::util::atomic::temp_owner(&name) {
                    Some(pid) if crate::util::atomic::is_abandoned(pid) => true,
                    Some(_) => continue,
                    // Another hidden file is not an entry: left alone.
                    None if name.starts_with('.') => continue,
                    None => false,
                };
                if temp || !keep.contains(key) {
                    bytes += e.metadata().map(|m| m.len()).unwrap_or(0);
                    if !dry_run {
                        std::fs::remove_file(e.path()).map_err(io(&e.path()))?;
                    }
                    n += (temp || !name.ends_with(".rec")) as u64;
                }
            }
        }
        Ok((n, bytes))
    }

    /// Records the keys a config's last run referred to (`configs/{id}.json`), so that `gc` with another
    /// config sharing this work directory keeps them.
    pub fn note_config(&self, id: &str, config: &Path, keys: &std::collections::BTreeSet<String>) -> Result<(), CacheError> {
        let dir = self.root.join("configs");
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        let p = dir.join(format!("{id}.json"));
        let v = serde_json::json!({ "config": config, "keys": keys });
        crate::util::atomic::write_file(&p, &serde_json::to_vec(&v).expect("json")).map_err(io(&p))
    }

    /// The keys other configs' last runs referred to (every record whose id does not start with `mine`),
    /// and those configs' paths.
    pub fn other_configs(&self, mine: &str) -> (std::collections::BTreeSet<String>, Vec<String>) {
        let (mut keys, mut paths) = (std::collections::BTreeSet::new(), Vec::new());
        for e in std::fs::read_dir(self.root.join("configs")).into_iter().flatten().flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with(mine) || !name.ends_with(".json") {
                continue;
            }
            let read = crate::util::fs::read_bounded(&e.path(), crate::util::fs::RECORD_MAX).ok();
            let Some(v) = read.and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok()) else { continue };
            keys.extend(v["keys"].as_array().into_iter().flatten().filter_map(|k| k.as_str().map(str::to_owned)));
            paths.extend(v["config"].as_str().map(str::to_owned));
        }
        paths.sort();
        paths.dedup();
        (keys, paths)
    }

    /// A sidecar file of the work directory (shard keys, the last build's counters).
    pub fn file(&self, rel: &str) -> PathBuf {
        self.root.join(rel)
    }

    /// What was read of the inputs' files (a video's probe and identity), remembered by their stat
    /// data: recorded through a writing work directory, read through any; with `verify`, nothing
    /// remembered is trusted.
    pub fn file_memo(&self, verify: bool) -> crate::util::fileid::FileMemo {
        crate::util::fileid::FileMemo::open(&self.root.join(FILES_DIR), self._lock.is_some(), verify)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn entries_keep_every_float_and_refuse_alterations() {
        let key = KeyParts::default().with("video", "v1").key();
        let v: Vec<f32> = vec![f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -0.0, 1.5e-42, 3.25];
        let bytes = encode_entry(&key, &v);
        let back: Vec<f32> = decode_entry(&key, &bytes).unwrap();
        assert_eq!(back.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), v.iter().map(|x| x.to_bits()).collect::<Vec<_>>());
        let mut altered = bytes.clone();
        *altered.last_mut().unwrap() ^= 1;
        assert!(decode_entry::<Vec<f32>>(&key, &altered).unwrap_err().to_string().contains("checksum"));
        assert!(decode_entry::<Vec<f32>>(&key, &bytes[..bytes.len() - 3]).is_err());
        assert!(decode_entry::<Vec<f32>>(&key, b"[1.0, 2.0]").unwrap_err().to_string().contains("not an egohafl cache entry"));
        // Another key's entry in this one's place is refused.
        let other = KeyParts::default().with("video", "v2").key();
        assert!(decode_entry::<Vec<f32>>(&other, &bytes).unwrap_err().to_string().contains("moved or swapped"));
    }
}
