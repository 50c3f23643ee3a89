//! An append-only byte store that stays in memory up to a budget and then moves to an anonymous
//! temporary file (unlinked from the start: nothing is left behind, whatever happens to the process).
//! What it holds is read back by `(offset, length)`. Memory: the budget.

use std::fs::File;
use std::io::{self, Write};
use std::os::unix::fs::FileExt;
use std::path::PathBuf;

pub struct Spool {
    dir: PathBuf,
    budget: usize,
    mem: Vec<u8>,
    file: Option<File>,
    len: u64,
}

impl Spool {
    /// A spool that keeps up to `budget` bytes in memory, then writes to a file in `dir`.
    pub fn new(dir: PathBuf, budget: usize) -> Self {
        Self { dir, budget, mem: Vec::new(), file: None, len: 0 }
    }

    /// Appends `bytes`; returns where they start.
    pub fn append(&mut self, bytes: &[u8]) -> io::Result<u64> {
        let at = self.len;
        match self.file.as_mut() {
            Some(f) => f.write_all(bytes)?,
            None if self.mem.len() + bytes.len() <= self.budget => self.mem.extend_from_slice(bytes),
            None => {
                let mut f = tempfile::tempfile_in(&self.dir)?;
                f.write_all(&self.mem)?;
                f.write_all(bytes)?;
                self.mem = Vec::new();
                self.file = Some(f);
            }
        }
        self.len += bytes.len() as u64;
        Ok(at)
    }

    /// The `len` bytes at `at`.
    pub fn read(&self, at: u64, len: usize) -> io::Result<Vec<u8>> {
        let mut out = vec![0u8; len];
        match &self.file {
            Some(f) => f.read_exact_at(&mut out, at)?,
            None => {
                let src = usize::try_from(at).ok().and_then(|a| self.mem.get(a..a + len));
                out.copy_from_slice(src.ok_or_else(|| io::Error::new(io::ErrorKind::UnexpectedEof, "past the spool's end"))?);
            }
        }
        Ok(out)
    }

    /// Whether it went to disk.
    pub fn on_disk(&self) -> bool {
        self.file.is_some()
    }
}

impl std::fmt::Debug for Spool {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Spool({} bytes, {})", self.len, if self.on_disk() { "on disk" } else { "in memory" })
    }
}

impl Default for Spool {
    fn default() -> Self {
        Self::new(std::env::temp_dir(), usize::MAX)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_come_back_from_memory_and_from_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = Spool::new(dir.path().to_path_buf(), 10);
        let a = s.append(b"hello").unwrap();
        assert!(!s.on_disk());
        let b = s.append(b", spooled world").unwrap();
        assert!(s.on_disk());
        let c = s.append(b"!").unwrap();
        assert_eq!((a, b, c), (0, 5, 20));
        assert_eq!(s.read(0, 5).unwrap(), b"hello");
        assert_eq!(s.read(b, 15).unwrap(), b", spooled world");
        assert_eq!(s.read(c, 1).unwrap(), b"!");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "an anonymous file");
    }
}
