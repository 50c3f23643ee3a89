//! What this dataset folder last published to a repo (`.egohafl/published/<id>.json`: the files with
//! their sha256s and git oids, and the rows per split), so that the next upload knows how many rows the
//! Hub holds: when the repo's `data/` is exactly what was recorded, its rows are the recorded rows. An
//! upload that would leave a split with fewer rows than the Hub has, or delete shards egohafl has no
//! record of, is a shrink, refused without `--allow-shrink`.

use super::LocalFile;
use hf_hub::repository::RepoTreeEntry;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Published {
    pub repo: String,
    pub revision: String,
    /// `path_in_repo -> (size, sha256, git oid)` of the shards.
    pub shards: BTreeMap<String, (u64, String, String)>,
    pub rows: BTreeMap<String, u64>,
}

fn path(dataset: &Path, endpoint: &str, repo: &str, revision: &str) -> PathBuf {
    let id = hex::encode(&Sha256::digest(format!("{endpoint}\n{repo}\n{revision}").as_bytes())[..16]);
    dataset.join(".egohafl/published").join(format!("{id}.json"))
}

pub fn load(dataset: &Path, endpoint: &str, repo: &str, revision: &str) -> Option<Published> {
    serde_json::from_slice(&std::fs::read(path(dataset, endpoint, repo, revision)).ok()?).ok()
}

/// Records a finished upload; a folder that cannot take it (read-only) only loses the record.
pub fn store(dataset: &Path, endpoint: &str, p: &Published) -> Result<(), std::io::Error> {
    let at = path(dataset, endpoint, &p.repo, &p.revision);
    if let Some(d) = at.parent() {
        std::fs::create_dir_all(d)?;
    }
    crate::util::atomic::write_file(&at, &serde_json::to_vec_pretty(p).expect("record serialises"))
}

pub fn of(repo: &str, revision: &str, files: &[LocalFile], rows: &BTreeMap<String, u64>) -> Published {
    let shards = files
        .iter()
        .filter(|f| f.path_in_repo.ends_with(".parquet"))
        .map(|f| (f.path_in_repo.clone(), (f.size, f.sha256.clone(), f.git_oid.clone())))
        .collect();
    Published { repo: repo.to_owned(), revision: revision.to_owned(), shards, rows: rows.clone() }
}

/// Whether the repo's `data/` shards are exactly the recorded ones.
fn matches(record: &Published, remote: &[RepoTreeEntry]) -> bool {
    let shards: Vec<(&String, &RepoTreeEntry)> = remote
        .iter()
        .filter_map(|e| match e {
            RepoTreeEntry::File { path, .. } if path.ends_with(".parquet") => Some((path, e)),
            _ => None,
        })
        .collect();
    shards.len() == record.shards.len()
        && shards.iter().all(|(p, e)| record.shards.get(*p).is_some_and(|(size, sha, oid)| super::same_content(e, *size, sha, oid)))
}

/// Why this upload shrinks the dataset on the Hub, if it does.
pub fn shrink(record: Option<&Published>, remote: &[RepoTreeEntry], rows: &BTreeMap<String, u64>, deleted: &[String]) -> Option<String> {
    match record {
        Some(r) if matches(r, remote) => {
            let lost: Vec<String> = r
                .rows
                .iter()
                .filter(|(s, n)| rows.get(*s).copied().unwrap_or(0) < **n)
                .map(|(s, n)| format!("{s} {n} -> {}", rows.get(s).copied().unwrap_or(0)))
                .collect();
            (!lost.is_empty()).then(|| format!("it would leave fewer rows than the Hub has ({})", lost.join(", ")))
        }
        _ if !deleted.is_empty() => Some(format!(
            "it would delete {} shard(s) of the Hub's data/ that this folder has no record of uploading (first: {}), so how many rows go is unknown",
            deleted.len(),
            deleted[0]
        )),
        _ => None,
    }
}
