//! `sources.json`, beside a dataset's shards: where each annotated video was read from and its
//! identity when it was tracked (for `preview` and `export --videos`; not part of the data). Earlier
//! versions wrote the path alone; both forms read. The identity (size and sampled ranges) is checked by
//! every `export --videos`; the whole file's sha256, where the build recorded one, by `--verify`.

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

/// Every video recorded at build time (`sources.json`), by video id; `None` when it is unreadable.
pub fn recorded_sources(dataset: &Path) -> Option<std::collections::BTreeMap<String, Recorded>> {
    let text = std::fs::read_to_string(dataset.join("sources.json")).ok()?;
    serde_json::from_str(&text).ok()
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
}
