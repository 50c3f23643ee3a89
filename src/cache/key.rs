//! key: what a cache key is made of ([`KeyParts`], by name, so a changed key can say what changed)
//! and a video file's identity ([`video_identity`]: its size, modification time and sampled ranges),
//! the part every key of a video starts from.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// Ranges hashed across a video for its identity (with size and modification time), and their length:
/// 256 KiB in 64 reads per video at most (every build and status reads them for every video, so the
/// cost stays near the old two 64 KiB ends on a network file system), and a change of more than
/// `size / IDENTITY_RANGES` bytes anywhere is seen; `--verify` hashes whole files for the rest.
const IDENTITY_RANGES: u64 = 64;
const IDENTITY_RANGE_BYTES: u64 = 4 << 10;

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

    /// The parts without those named (to compare keys of different units of one video).
    pub fn without(&self, names: &[&str]) -> Self {
        Self(self.0.iter().filter(|(k, _)| !names.contains(&k.as_str())).map(|(k, v)| (k.clone(), v.clone())).collect())
    }

    /// The names of the parts that differ from `old`.
    pub fn changed_from(&self, old: &KeyParts) -> Vec<String> {
        let mut names: Vec<String> = self.0.keys().chain(old.0.keys()).cloned().collect();
        names.sort();
        names.dedup();
        names.into_iter().filter(|n| self.0.get(n) != old.0.get(n)).collect()
    }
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

    #[test]
    fn keys_change_with_their_parts_and_say_which() {
        let a = KeyParts::default().with("video", "v1").with("model", "m1");
        let b = a.clone().with("model", "m2");
        assert_ne!(a.key(), b.key());
        assert_eq!(a.key(), a.clone().key());
        assert_eq!(b.changed_from(&a), vec!["model".to_string()]);
    }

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
}
