//! housekeeping: what keeps a work directory safe to share and to clean: `gc`'s exclusive hold
//! ([`WorkDir::open_alone`], refused naming the running annotate tasks), the removal of temporaries
//! killed processes left ([`WorkDir::remove_abandoned_temps`]) and of a work directory a build that
//! could not start made ([`WorkDir::remove_if_skeleton`]).

use super::{
    io, CacheError, WorkDir, BUILD_LOCK, CACHE_DIR, FILES_DIR, INDEX_DIR, LOCKS_DIR, MARKERS_DIR, SHARDS_DIR, SPILL_DIR, TASKS_LOCK,
};
use crate::stage::StageName;
use std::fs::File;
use std::io::Read;
use std::path::Path;

impl WorkDir {
    /// Opens for `gc`: the build's lock, and `locks/tasks` alone, so no task writes while gc removes.
    /// Refused while an annotate task runs, naming it (its pid).
    pub fn open_alone(root: &Path) -> Result<Self, CacheError> {
        let mut w = Self::locked(root, BUILD_LOCK)?;
        let tasks = Self::tasks_file(root)?;
        match tasks.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(CacheError::TasksRunning { path: root.to_path_buf(), tasks: w.running_tasks() })
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io(&root.join(LOCKS_DIR).join(TASKS_LOCK))(e)),
        }
        w._tasks = Some(tasks);
        Ok(w)
    }

    /// The annotate tasks whose lock is held, as a message names them ("annotate task 0 of 2 (pid 7)").
    fn running_tasks(&self) -> String {
        let dir = self.root.join(LOCKS_DIR);
        let mut names: Vec<String> = std::fs::read_dir(&dir)
            .into_iter()
            .flatten()
            .flatten()
            .filter_map(|e| {
                let name = e.file_name().to_string_lossy().into_owned();
                let (shard, of) = name.strip_prefix("annotate-")?.split_once("-of-")?;
                let mut f = std::fs::OpenOptions::new().read(true).write(true).open(e.path()).ok()?;
                match f.try_lock() {
                    Err(std::fs::TryLockError::WouldBlock) => {
                        let mut pid = String::new();
                        let _ = f.read_to_string(&mut pid);
                        Some(format!("annotate task {shard} of {of} (pid {})", pid.trim()))
                    }
                    _ => None,
                }
            })
            .collect();
        names.sort();
        match names.len() {
            0 => "a task is".to_owned(),
            1 => format!("{} is", names[0]),
            _ => format!("{} are", names.join(", ")),
        }
    }

    /// Removes a work directory that holds nothing but a fresh one's skeleton (folders, lock files no
    /// live process holds, the probe and model memos, which are cheap to make again); returns whether
    /// it did. Anything else in it (an entry, a record, another task's held lock) keeps it whole.
    pub fn remove_if_skeleton(root: &Path) -> bool {
        fn only_skeleton(dir: &Path, rel: &Path) -> bool {
            let Ok(rd) = std::fs::read_dir(dir) else { return false };
            rd.flatten().all(|e| {
                let (path, rel) = (e.path(), rel.join(e.file_name()));
                match e.file_type() {
                    Ok(t) if t.is_dir() => only_skeleton(&path, &rel),
                    Ok(t) if t.is_file() => {
                        let lock = rel == Path::new(BUILD_LOCK) || rel.starts_with(LOCKS_DIR);
                        let memo = rel.starts_with(FILES_DIR) || rel == Path::new(crate::runtime::MODEL_MEMO);
                        memo || (lock && File::open(&path).is_ok_and(|f| f.try_lock().is_ok()))
                    }
                    _ => false,
                }
            })
        }
        only_skeleton(root, Path::new("")) && std::fs::remove_dir_all(root).is_ok()
    }

    /// Removes every temporary file a killed process left anywhere in the work directory (its root's
    /// records, `shards/`, `index/`, `spill/`, `configs/`, `annotate/`, `files/*`, each stage's cache):
    /// every file egohafl writes there is written under one temporary scheme (`.NAME.tmp-PID.N`,
    /// [`crate::util::atomic::temp_path`]), and only those of processes that are gone are removed.
    /// Returns how many.
    pub fn remove_abandoned_temps(&self) -> Result<usize, CacheError> {
        let mut dirs = vec![self.root.clone()];
        for d in [SHARDS_DIR, INDEX_DIR, SPILL_DIR, MARKERS_DIR, "configs"] {
            dirs.push(self.root.join(d));
        }
        for stage in StageName::CACHED {
            dirs.push(self.root.join(CACHE_DIR).join(stage.as_str()));
        }
        let files = self.root.join(FILES_DIR);
        dirs.extend(std::fs::read_dir(&files).into_iter().flatten().flatten().map(|e| e.path()).filter(|p| p.is_dir()));
        let mut n = 0;
        for d in dirs {
            n += crate::util::atomic::remove_abandoned_temps_in(&d).map_err(io(&d))?;
        }
        Ok(n)
    }
}
