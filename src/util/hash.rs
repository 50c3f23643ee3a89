//! The sha256s egohafl records (models, configs, shards, videos), as lowercase hex: of bytes in
//! memory, or of a file streamed in 1 MiB blocks (memory does not grow with the file).

use sha2::{Digest, Sha256};
use std::path::Path;

pub fn sha256_hex(bytes: &[u8]) -> String {
    hex::encode(Sha256::digest(bytes))
}

/// The first 8 bytes (big-endian) of `sha256(video_id)`: where a video goes, the same on every machine
/// (its shard, `dataset::shard::bucket`; its split without a test list, `plan::split_of`).
pub fn bucket_hash(video_id: &str) -> u64 {
    use sha2::Digest;
    let h = sha2::Sha256::digest(video_id.as_bytes());
    u64::from_be_bytes(h[..8].try_into().expect("8 bytes"))
}

/// The sha256 of a file's content, read in blocks.
pub fn file_sha256(path: &Path) -> std::io::Result<String> {
    use std::io::Read;
    let mut f = std::fs::File::open(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            return Ok(hex::encode(h.finalize()));
        }
        h.update(&buf[..n]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_hashes_as_its_bytes() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("f");
        let bytes: Vec<u8> = (0..3_000_000u32).map(|i| (i % 251) as u8).collect();
        std::fs::write(&p, &bytes).unwrap();
        assert_eq!(file_sha256(&p).unwrap(), sha256_hex(&bytes));
        assert_eq!(sha256_hex(b""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
    }
}
