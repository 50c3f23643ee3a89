//! probe: what the plan reads of a video file, its container's probe ([`VideoInfo`]) and its identity
//! ([`video_identity`], the part every cache key of the video starts from), read once per file version:
//! remembered by the file's stat data ([`FileMemo`], kind [`KIND`]) and read again only when its size,
//! mtime, ctime, inode or device changed, or with `--verify`, as git's index answers `status`. At
//! release size (9,500 videos) opening every container was most of what `status`, `gc` and `plan` did.
//!
//! Contract: the same file gives the same [`Probed`] whether read or remembered (the floats are kept
//! by their bits, so a remembered plan is the read one byte for byte); a file that cannot be read gives
//! its error, and nothing is remembered of it.

use crate::decode::{probe, VideoInfo};
use crate::util::fileid::{video_identity, FileMemo};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The memo kind of a video's probe and identity.
pub const KIND: &str = "video";

/// A video file as the plan read it.
#[derive(Debug, Clone, PartialEq)]
pub struct Probed {
    pub info: VideoInfo,
    /// Its size, mtime and sampled ranges ([`video_identity`]).
    pub identity: String,
}

/// Why a video cannot be planned: its container does not open, or its identity cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum ProbeError {
    #[error(transparent)]
    Decode(#[from] crate::decode::DecodeError),
    #[error("cannot read video {path} to take its identity")]
    Identity { path: std::path::PathBuf, source: std::io::Error },
}

/// [`Probed`] as its record holds it (floats by their bits: JSON's decimal is not always exact).
#[derive(Serialize, Deserialize)]
struct Record {
    width: u32,
    height: u32,
    fps_bits: u64,
    duration_bits: u64,
    frames: Option<u64>,
    codec: String,
    identity: String,
}

/// The video at `path`, remembered or read.
pub fn probed(path: &Path, memo: &FileMemo) -> Result<Probed, ProbeError> {
    let rec = memo.get_or(KIND, path, || -> Result<Record, ProbeError> {
        let info = probe(path)?;
        let identity = video_identity(path).map_err(|source| ProbeError::Identity { path: path.to_path_buf(), source })?;
        Ok(Record {
            width: info.width,
            height: info.height,
            fps_bits: info.fps.to_bits(),
            duration_bits: info.duration.to_bits(),
            frames: info.frames,
            codec: info.codec,
            identity,
        })
    })?;
    let info = VideoInfo {
        width: rec.width,
        height: rec.height,
        fps: f64::from_bits(rec.fps_bits),
        duration: f64::from_bits(rec.duration_bits),
        frames: rec.frames,
        codec: rec.codec,
    };
    Ok(Probed { info, identity: rec.identity })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_remembered_probe_is_the_read_one() {
        // The bundled sample's video (fetched by .ci/setup.sh, which the test command runs first).
        let video = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(".cache/videos/carphone_pristine.mp4");
        assert!(video.is_file(), "{} is missing: run `bash .ci/setup.sh --test`", video.display());
        let dir = tempfile::tempdir().unwrap();
        let memo = FileMemo::open(dir.path(), true, false);
        let before = crate::util::fileid::memo_counts();
        let read = probed(&video, &memo).unwrap();
        let again = probed(&video, &memo).unwrap();
        let after = crate::util::fileid::memo_counts();
        assert_eq!(read, again);
        assert_eq!(read.info.fps.to_bits(), probe(&video).unwrap().fps.to_bits());
        assert!(after.remembered > before.remembered, "the second lookup came from the record");
        // A file that is not a video: its error, nothing remembered.
        let junk = dir.path().join("junk.mp4");
        std::fs::write(&junk, b"not a video").unwrap();
        assert!(matches!(probed(&junk, &memo), Err(ProbeError::Decode(_))));
        assert!(matches!(probed(&junk, &memo), Err(ProbeError::Decode(_))), "read again: nothing was remembered");
    }
}
