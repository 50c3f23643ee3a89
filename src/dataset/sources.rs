//! `sources.json`, beside a dataset's shards: where each annotated video was read from and its
//! identity when it was tracked (for `preview` and `export --videos`; not part of the data). Earlier
//! versions wrote the path alone; both forms read. The identity (size and sampled ranges) is checked by
//! every `export --videos`; the whole file's sha256, where the build recorded one, by `--verify`.
//!
//! No local path is in it: a video is named by its path under the videos' root (the manifest's own
//! path, or the file name in `videos_dir`), and the root itself is kept in the dataset marker
//! (`.egohafl-dataset`, which is never published), so the file says nothing of the builder's machine.
//! On reading, a relative path is joined under the marker's root and must stay inside it, as a
//! manifest path must; files of earlier versions (absolute paths) read as they are.

use std::path::{Path, PathBuf};

/// One video of `sources.json`: its path, and (from this version on) its identity when it was tracked
/// ([`crate::cache::video_identity`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(untagged)]
pub enum Recorded {
    /// As earlier versions wrote it: the path alone.
    Path(PathBuf),
    With {
        path: PathBuf,
        identity: Option<String>,
        /// The whole file's sha256 when it was tracked (what `export --videos --verify` compares).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        sha256: Option<String>,
    },
}

impl Recorded {
    pub fn path(&self) -> &Path {
        match self {
            Recorded::Path(p) | Recorded::With { path: p, .. } => p,
        }
    }

    fn path_mut(&mut self) -> &mut PathBuf {
        match self {
            Recorded::Path(p) | Recorded::With { path: p, .. } => p,
        }
    }

    pub fn identity(&self) -> Option<&str> {
        match self {
            Recorded::Path(_) => None,
            Recorded::With { identity, .. } => identity.as_deref(),
        }
    }

    pub fn sha256(&self) -> Option<&str> {
        match self {
            Recorded::Path(_) => None,
            Recorded::With { sha256, .. } => sha256.as_deref(),
        }
    }
}

/// The part of the dataset marker this module reads: the videos' root on the machine that built it.
#[derive(serde::Deserialize)]
struct MarkerRoot {
    #[serde(default)]
    videos_root: Option<PathBuf>,
}

/// The videos' root recorded in a dataset's marker, if any.
fn videos_root(dataset: &Path) -> Option<PathBuf> {
    let bytes = crate::util::fs::read_bounded(&dataset.join(super::DATASET_MARKER), 1 << 20).ok()?;
    serde_json::from_slice::<MarkerRoot>(&bytes).ok()?.videos_root
}

/// A video's path as `sources.json` names it: under `root` when the video lies inside it (the
/// manifest's path), else its file name alone (never a local folder).
pub fn published_path(root: Option<&Path>, video: &Path) -> PathBuf {
    let full = crate::util::places::resolved(video);
    match root.map(|r| full.strip_prefix(crate::util::places::resolved(r))) {
        Some(Ok(rel)) if !rel.as_os_str().is_empty() => rel.to_path_buf(),
        _ => PathBuf::from(video.file_name().unwrap_or_default()),
    }
}

/// Every video recorded at build time (`sources.json`), by video id, with its path on this machine
/// (a relative path joined under the marker's videos root); `None` when the file is unreadable. A
/// relative path that cannot be located (no root recorded, or one that would leave it) is left out.
pub fn recorded_sources(dataset: &Path) -> Option<std::collections::BTreeMap<String, Recorded>> {
    let bytes = crate::util::fs::read_bounded(&dataset.join("sources.json"), 256 << 20).ok()?;
    let mut map: std::collections::BTreeMap<String, Recorded> = serde_json::from_slice(&bytes).ok()?;
    let root = videos_root(dataset);
    map.retain(|_, r| {
        let p = r.path_mut();
        if p.is_absolute() {
            return true;
        }
        let located = root.as_deref().and_then(|root| crate::inputs::manifest::confine(root, &p.to_string_lossy()).ok());
        located.map(|l| *p = l).is_some()
    });
    Some(map)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_forms_read() {
        let m: std::collections::BTreeMap<String, Recorded> =
            serde_json::from_str(r#"{"a": "/v/a.mp4", "b": {"path": "/v/b.mp4", "identity": "1 bytes, mtime 0, sha256(64 ranges) ab"}}"#)
                .unwrap();
        assert_eq!(m["a"].path(), Path::new("/v/a.mp4"));
        assert_eq!(m["a"].identity(), None);
        assert_eq!(m["b"].identity(), Some("1 bytes, mtime 0, sha256(64 ranges) ab"));
        assert_eq!(m["b"].sha256(), None);
        let c: Recorded = serde_json::from_str(r#"{"path": "/v/c.mp4", "identity": null, "sha256": "ff"}"#).unwrap();
        assert_eq!(c.sha256(), Some("ff"));
    }

    #[test]
    fn relative_paths_are_located_under_the_markers_root_and_confined() {
        let dir = tempfile::tempdir().unwrap();
        let (ds, root) = (dir.path().join("ds"), dir.path().join("videos"));
        std::fs::create_dir_all(root.join("sub")).unwrap();
        std::fs::create_dir_all(&ds).unwrap();
        std::fs::write(root.join("sub/a.mp4"), b"v").unwrap();
        assert_eq!(published_path(Some(&root), &root.join("sub/a.mp4")), PathBuf::from("sub/a.mp4"));
        assert_eq!(published_path(Some(&root), Path::new("/elsewhere/b.mp4")), PathBuf::from("b.mp4"));
        let sources =
            r#"{"a": {"path": "sub/a.mp4", "identity": null}, "b": {"path": "../../etc/passwd", "identity": null}, "c": "/old/c.mp4"}"#;
        std::fs::write(ds.join("sources.json"), sources).unwrap();
        let m = recorded_sources(&ds).unwrap();
        assert_eq!(m.keys().collect::<Vec<_>>(), ["c"], "no root recorded: relative paths cannot be located");
        let marker = serde_json::json!({ "videos_root": root });
        std::fs::write(ds.join(super::super::DATASET_MARKER), marker.to_string()).unwrap();
        let m = recorded_sources(&ds).unwrap();
        assert_eq!(m["a"].path(), root.join("sub/a.mp4"));
        assert!(!m.contains_key("b"), "a path leaving the root is refused");
        assert_eq!(m["c"].path(), Path::new("/old/c.mp4"), "an earlier version's absolute path reads as it is");
    }
}
