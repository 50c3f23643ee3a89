//! Crash-safe file output: every file is written under a temporary name in its final folder,
//! fsynced, renamed into place, and the folder fsynced, so a crash never leaves a half file that
//! looks whole. Readers only ever see complete files or none.

use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// The temporary name used while `path` is being written (same folder, so the rename is atomic):
/// `.{name}.tmp-{pid}.{n}`, with `n` new for every call, so two threads writing the same file never
/// share a temporary file (one would rename the other's away).
pub fn temp_path(path: &Path) -> PathBuf {
    static SEQ: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = SEQ.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}.{n}", std::process::id()))
}

/// A file being written; it appears under its final name only after [`AtomicFile::commit`].
/// Dropped without commit, the temporary file is removed.
pub struct AtomicFile {
    target: PathBuf,
    temp: PathBuf,
    writer: Option<BufWriter<File>>,
}

impl AtomicFile {
    pub fn create(target: &Path) -> io::Result<Self> {
        if let Some(parent) = target.parent() {
            fs::create_dir_all(parent)?;
        }
        let temp = temp_path(target);
        let file = File::create(&temp)?;
        Ok(Self { target: target.to_path_buf(), temp, writer: Some(BufWriter::new(file)) })
    }

    /// Flushes, fsyncs, renames into place and fsyncs the folder. A failure on the way (a full disk
    /// at the flush, say) removes the temporary file.
    pub fn commit(mut self) -> io::Result<()> {
        let writer = self.writer.take().expect("commit called once");
        let placed = (|| {
            let file = writer.into_inner().map_err(|e| e.into_error())?;
            file.sync_all()?;
            drop(file);
            fs::rename(&self.temp, &self.target)
        })();
        if placed.is_err() {
            let _ = fs::remove_file(&self.temp);
        }
        placed?;
        sync_dir(parent_dir(&self.target))
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.writer.as_mut().expect("not committed").write(buf)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.writer.as_mut().expect("not committed").flush()
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.writer.is_some() {
            let _ = fs::remove_file(&self.temp);
        }
    }
}

/// Writes `bytes` to `path` atomically.
pub fn write_file(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes)?;
    f.commit()
}

/// Fsyncs a file that another writer (FFmpeg, say) finished under a temporary name, then renames it
/// into place and fsyncs the folder.
/// A failure removes the temporary file.
pub fn sync_and_rename(temp: &Path, target: &Path) -> io::Result<()> {
    let placed = File::open(temp).and_then(|f| f.sync_all()).and_then(|()| rename(temp, target));
    if placed.is_err() {
        let _ = fs::remove_file(temp);
    }
    placed
}

/// Renames `from` to `to` and fsyncs the destination folder.
pub fn rename(from: &Path, to: &Path) -> io::Result<()> {
    fs::rename(from, to)?;
    sync_dir(parent_dir(to))
}

/// Removes the temporary files ([`temp_path`]) of `names` in `dir` that a killed process left (its pid
/// is gone). Only egohafl's own temporary names are touched. Returns how many were removed.
pub fn remove_abandoned_temps(dir: &Path, names: &[&str]) -> io::Result<usize> {
    remove_abandoned(dir, |file| names.iter().find_map(|name| left_by(file, &format!(".{name}.tmp-"))))
}

/// Removes every abandoned temporary file (`.NAME.tmp-PID[.N]` of a process that is gone) in a folder
/// of egohafl's own (the work directory's `shards/`, `index/`): there, any name is one egohafl wrote.
pub fn remove_abandoned_temps_in(dir: &Path) -> io::Result<usize> {
    remove_abandoned(dir, temp_owner)
}

/// The pid whose temporary file ([`temp_path`]: `.NAME.tmp-PID[.N]`) a name is, whatever `NAME`.
pub fn temp_owner(file: &str) -> Option<u32> {
    let at = file.rfind(".tmp-").filter(|_| file.starts_with('.'))?;
    left_by(&file[at..], ".tmp-")
}

/// Whether a name is the temporary file of another process that is gone (abandoned: safe to remove).
pub fn is_abandoned(pid: u32) -> bool {
    pid != std::process::id() && process_gone(pid)
}

/// Removes the files of `dir` whose name `left` reads as a temporary of a process that is gone.
fn remove_abandoned(dir: &Path, left: impl Fn(&str) -> Option<u32>) -> io::Result<usize> {
    let mut n = 0;
    let Ok(rd) = fs::read_dir(dir) else { return Ok(0) };
    for e in rd.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        if left(&file).is_some_and(is_abandoned) {
            fs::remove_file(e.path())?;
            n += 1;
        }
    }
    Ok(n)
}

/// The pid in a temporary name `{prefix}{pid}` or `{prefix}{pid}.{n}` (egohafl's `.{name}.tmp-{pid}.{n}`
/// and kin), if it is one.
pub fn left_by(file_name: &str, prefix: &str) -> Option<u32> {
    let rest = file_name.strip_prefix(prefix)?;
    let (pid, seq) = rest.split_once('.').unwrap_or((rest, "0"));
    seq.bytes().all(|b| b.is_ascii_digit()).then_some(())?;
    pid.parse().ok()
}

/// Whether no process with this pid runs (its temporary files are abandoned).
pub fn process_gone(pid: u32) -> bool {
    !Path::new(&format!("/proc/{pid}")).exists()
}

/// The folder a path is in (`.` for a bare file name, whose `parent()` is empty).
pub fn parent_dir(p: &Path) -> &Path {
    p.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."))
}

fn sync_dir(dir: &Path) -> io::Result<()> {
    File::open(dir)?.sync_all()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uncommitted_file_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("a.bin");
        {
            let mut f = AtomicFile::create(&target).unwrap();
            f.write_all(b"half").unwrap();
        }
        assert!(!target.exists());
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn every_write_has_its_own_temporary_name() {
        let p = Path::new("/x/index.json");
        let (a, b) = (temp_path(p), temp_path(p));
        assert_ne!(a, b);
        let name = a.file_name().unwrap().to_string_lossy().into_owned();
        assert_eq!(left_by(&name, ".index.json.tmp-"), Some(std::process::id()));
        assert_eq!(left_by(".index.json.tmp-42", ".index.json.tmp-"), Some(42));
        assert_eq!(left_by(".index.json.tmp-42.x", ".index.json.tmp-"), None);
        // Two threads writing the same file at once both succeed.
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("same.json");
        std::thread::scope(|s| {
            for i in 0..8u8 {
                let t = &target;
                s.spawn(move || (0..50).for_each(|_| write_file(t, &[i; 64]).unwrap()));
            }
        });
        assert_eq!(fs::read(&target).unwrap().len(), 64);
    }

    #[test]
    fn committed_file_has_its_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("sub/a.bin");
        write_file(&target, b"whole").unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"whole");
        assert!(!temp_path(&target).exists());
    }
}
