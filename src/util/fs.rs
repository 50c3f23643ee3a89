//! fs: reading the small files egohafl keeps beside its outputs (markers, records, `sources.json`)
//! with a bound: a file that is not a regular file, or is larger than its kind can be, is refused
//! before it is read, so a damaged or hostile folder cannot make a reader allocate without limit.

use std::io::Read;
use std::path::Path;

/// The bytes of the regular file at `path`, refused (`InvalidData`) when it is not a regular file or
/// holds more than `max` bytes.
pub fn read_bounded(path: &Path, max: u64) -> std::io::Result<Vec<u8>> {
    let f = std::fs::File::open(path)?;
    let meta = f.metadata()?;
    if !meta.is_file() {
        return Err(std::io::Error::new(std::io::ErrorKind::InvalidData, "not a regular file"));
    }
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

#[cfg(test)]
mod tests {
    #[test]
    fn bounded_reads_refuse_large_files_and_folders() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f");
        std::fs::write(&p, b"12345").unwrap();
        assert_eq!(super::read_bounded(&p, 5).unwrap(), b"12345");
        assert!(super::read_bounded(&p, 4).is_err());
        assert!(super::read_bounded(dir.path(), 1 << 20).is_err());
    }
}
