//! fs: reading the small files egohafl keeps beside its outputs (markers, records, `sources.json`)
//! and the tokens it is given, with a bound: a file that is not a regular file, or is larger than its kind can be, is refused
//! before it is read, so a damaged or hostile folder cannot make a reader allocate without limit;
//! and paths as messages show them ([`shown`]).

use std::io::Read;
use std::path::Path;

/// The largest record of egohafl's own that is read (the dataset's marker, annotate markers, shard
/// records, `clips.json`, a config's keys, an export's video records): far above what a release makes
/// (a few MB at 10,000 videos), so only a damaged or hostile file meets it, and no reader allocates
/// more.
pub const RECORD_MAX: u64 = 256 << 20;

/// The file at `path` opened for reading if it is a regular file (`InvalidData` if not). Opened without
/// blocking, so a FIFO in its place is refused rather than waited on for a writer.
pub fn open_regular(path: &Path) -> std::io::Result<std::fs::File> {
    use std::os::unix::fs::OpenOptionsExt;
    let f = std::fs::OpenOptions::new().read(true).custom_flags(libc::O_NONBLOCK).open(path)?;
    if !f.metadata()?.is_file() {
        return Err(std::io::Error::new(std::io::ErrorKind::InvalidData, "not a regular file"));
    }
    Ok(f)
}

/// The bytes of the regular file at `path`, refused (`InvalidData`) when it is not a regular file or
/// holds more than `max` bytes.
pub fn read_bounded(path: &Path, max: u64) -> std::io::Result<Vec<u8>> {
    let f = open_regular(path)?;
    let meta = f.metadata()?;
    if meta.len() > max {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("{} bytes, over the {max} such a file can hold", meta.len()),
        ));
    }
    let mut out = Vec::with_capacity(meta.len() as usize);
    // The file may grow while it is read: never past the bound.
    f.take(max + 1).read_to_end(&mut out)?;
    if out.len() as u64 > max {
        return Err(std::io::Error::new(std::io::ErrorKind::InvalidData, format!("over the {max} bytes such a file can hold")));
    }
    Ok(out)
}

/// `path` as a message shows it: `..` and `.` resolved through the folders that exist (so a symlinked
/// folder's `..` is its target's parent, not the link's), the part that does not exist yet appended,
/// and relative to the current folder when under it (`out/sample`, not `manifests/../out/sample`).
/// Display only: commands use the path they were given.
pub fn shown(path: &Path) -> std::path::PathBuf {
    let mut existing = path;
    let mut rest = Vec::new();
    let real = loop {
        match existing.canonicalize() {
            Ok(r) => break Some(r),
            Err(_) => match (existing.parent(), existing.file_name()) {
                (Some(parent), Some(name)) => {
                    rest.push(name.to_owned());
                    existing = if parent.as_os_str().is_empty() { Path::new(".") } else { parent };
                }
                _ => break None,
            },
        }
    };
    let Some(mut real) = real else { return path.to_path_buf() };
    real.extend(rest.iter().rev());
    match std::env::current_dir()
        .ok()
        .and_then(|d| d.canonicalize().ok())
        .and_then(|cwd| real.strip_prefix(cwd).ok().map(Path::to_path_buf))
    {
        Some(rel) if rel.as_os_str().is_empty() => ".".into(),
        Some(rel) => rel,
        None => real,
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_path_is_shown_resolved_through_what_exists() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().canonicalize().unwrap();
        std::fs::create_dir_all(root.join("manifests")).unwrap();
        std::fs::create_dir_all(root.join("deep/inner")).unwrap();
        std::os::unix::fs::symlink(root.join("deep/inner"), root.join("link")).unwrap();
        // `..` of an existing folder, then a part that does not exist yet.
        assert_eq!(super::shown(&root.join("manifests/../out/sample")), root.join("out/sample"));
        // Through a symlink, `..` is the target's parent (a lexical tidy would say `root/x`).
        assert_eq!(super::shown(&root.join("link/../x")), root.join("deep/x"));
        assert_eq!(super::shown(&root.join("manifests/./")), root.join("manifests"));
        // Nothing of it exists (a relative path from a folder that is gone): shown as given.
        assert_eq!(super::shown(std::path::Path::new("")), std::path::PathBuf::from(""));
    }

    #[test]
    fn bounded_reads_refuse_large_files_and_folders() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f");
        std::fs::write(&p, b"12345").unwrap();
        assert_eq!(super::read_bounded(&p, 5).unwrap(), b"12345");
        assert!(super::read_bounded(&p, 4).is_err());
        assert!(super::read_bounded(dir.path(), 1 << 20).is_err());
        // A FIFO is refused at once (never waited on for a writer), as is a character device.
        let fifo = dir.path().join("fifo");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        assert_eq!(super::read_bounded(&fifo, 1 << 20).unwrap_err().kind(), std::io::ErrorKind::InvalidData);
        assert!(super::read_bounded(std::path::Path::new("/dev/zero"), 1 << 20).is_err());
    }
}
