//! The config a dataset folder is built from. The dataset's marker file (`.egohafl-dataset`, the
//! claim that egohafl wrote the folder) holds it: the config's resolved path and its file's sha256,
//! written by each write. A build, annotate or write from another config file at the same output is
//! refused before any work unless forced, naming both, so two configs never share a dataset without
//! being told. The same config is the same file: at the recorded path, or at the recorded place
//! relative to the dataset folder (a project folder copied or moved whole, config and output together);
//! an edited config is the same config (re-annotating after a change of model or captions is what it is
//! for).

use crate::config::LoadedConfig;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BuiltFrom {
    /// What the file is, for a person who opens it.
    pub written_by: String,
    /// The config file, resolved (symlinks and `..` followed).
    pub config: PathBuf,
    /// The same file as a path from the dataset folder (`../build.toml`).
    pub config_from_output: PathBuf,
    /// The sha256 of its text when it was last used.
    pub config_sha256: String,
    /// The folder the videos' paths are relative to, resolved: `sources.json` names each video under
    /// it (see `dataset::sources`), so that no published file holds it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub videos_root: Option<PathBuf>,
}

#[derive(Debug, thiserror::Error)]
pub enum OriginError {
    #[error(
        "{output} holds a dataset built from {recorded}, not from {config}: give this config its own `[output] dir` (or pass --output), or pass --force to rebuild that folder from this config"
    )]
    OtherConfig { output: PathBuf, recorded: PathBuf, config: PathBuf },
    #[error("cannot read the dataset marker {path} (egohafl's is a few hundred bytes of JSON): move it away, or pass --force to rebuild that folder from this config")]
    Marker { path: PathBuf, source: std::io::Error },
}

/// The most a dataset marker may hold (egohafl's are a few hundred bytes).
pub const MARKER_MAX: u64 = 1 << 20;

impl BuiltFrom {
    pub fn of(cfg: &LoadedConfig, output: &Path) -> Self {
        let config = crate::util::places::resolved(&cfg.path);
        BuiltFrom {
            written_by: "egohafl build: README.md, data/, failures.jsonl, sources.json here are egohafl's".into(),
            config_from_output: relative(&crate::util::places::resolved(output), &config),
            config,
            config_sha256: crate::util::hash::sha256_hex(cfg.text.as_bytes()),
            videos_root: cfg.videos_root().map(|r| crate::util::places::resolved(&r)),
        }
    }

    /// Whether two records name the same config file (see the module doc).
    fn same_config(&self, other: &BuiltFrom) -> bool {
        self.config == other.config || self.config_from_output == other.config_from_output
    }

    /// The record in a dataset folder's marker, if it holds one (a marker of an egohafl before the
    /// record holds a line of text: no record).
    pub fn read(output: &Path) -> Option<Self> {
        Self::read_checked(output).ok().flatten()
    }

    /// [`BuiltFrom::read`], telling a marker that is there but cannot be read (too large, not a
    /// regular file) from one without a record.
    pub fn read_checked(output: &Path) -> Result<Option<Self>, OriginError> {
        let path = output.join(crate::dataset::DATASET_MARKER);
        match crate::util::fs::read_bounded(&path, MARKER_MAX) {
            Ok(b) => Ok(serde_json::from_slice(&b).ok()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(source) => Err(OriginError::Marker { path, source }),
        }
    }

    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = serde_json::to_vec_pretty(self).expect("a record serialises");
        b.push(b'\n');
        b
    }
}

/// Refuses a config file other than the one the output was last written from, unless `force`.
pub fn check(cfg: &LoadedConfig, output: &Path, force: bool) -> Result<(), OriginError> {
    let now = BuiltFrom::of(cfg, output);
    let was = match BuiltFrom::read_checked(output) {
        Err(_) if force => None,
        r => r?,
    };
    match was {
        Some(was) if !was.same_config(&now) && !force => {
            Err(OriginError::OtherConfig { output: output.to_path_buf(), recorded: was.config, config: now.config })
        }
        _ => Ok(()),
    }
}

/// `to` as a path from the folder `from` (both absolute): `..` up to their common ancestor, then down.
fn relative(from: &Path, to: &Path) -> PathBuf {
    let (a, b): (Vec<_>, Vec<_>) = (from.components().collect(), to.components().collect());
    let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut out: PathBuf = std::iter::repeat_n("..", a.len() - common).collect();
    out.extend(&b[common..]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(dir: &Path, name: &str, extra: &str) -> LoadedConfig {
        let p = dir.join(name);
        std::fs::write(&p, format!("[inputs]\nvideos_dir = 'v'\ncaptions = 'c.csv'\n{extra}")).unwrap();
        LoadedConfig::load(&p).unwrap()
    }

    #[test]
    fn another_config_is_refused_an_edited_one_is_not() {
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("out");
        std::fs::create_dir_all(&out).unwrap();
        let record =
            |c: &LoadedConfig| std::fs::write(out.join(crate::dataset::DATASET_MARKER), BuiltFrom::of(c, &out).to_bytes()).unwrap();
        let a = cfg(d.path(), "a.toml", "");
        check(&a, &out, false).unwrap();
        // An older marker (a line of text) holds no record: any config may write.
        std::fs::write(out.join(crate::dataset::DATASET_MARKER), "written by egohafl build\n").unwrap();
        check(&a, &out, false).unwrap();
        record(&a);
        assert_eq!(BuiltFrom::read(&out).unwrap().config, crate::util::places::resolved(&d.path().join("a.toml")));
        // The same file edited: the same config.
        let a2 = cfg(d.path(), "a.toml", "[plan]\nclip_seconds = 2.0\n");
        check(&a2, &out, false).unwrap();
        let b = cfg(d.path(), "b.toml", "");
        let e = check(&b, &out, false).unwrap_err().to_string();
        assert!(e.contains("a.toml") && e.contains("b.toml") && e.contains("--force"), "{e}");
        check(&b, &out, true).unwrap();
        // The folder copied whole (config and output): the config is where the record says, from the output.
        let copy = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(copy.path().join("out")).unwrap();
        std::fs::copy(out.join(crate::dataset::DATASET_MARKER), copy.path().join("out").join(crate::dataset::DATASET_MARKER)).unwrap();
        let moved = cfg(copy.path(), "a.toml", "");
        check(&moved, &copy.path().join("out"), false).unwrap();
        assert!(check(&cfg(copy.path(), "b.toml", ""), &copy.path().join("out"), false).is_err());
        assert_eq!(relative(Path::new("/x/y/out"), Path::new("/x/a.toml")), PathBuf::from("../../a.toml"));
    }
}
