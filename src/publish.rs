//! publish: a built dataset folder -> a Hugging Face dataset repository, with `hf-hub`. Creates the repo
//! if missing, asks the Hub which files it already has (`paths-info`), and sends the shards and the card
//! that differ in **one commit**, deleting shards the repo has under `data/` that the folder no longer
//! has. An unchanged dataset sends nothing; an interrupted upload re-runs from the start and, since a
//! commit is atomic on the Hub and Xet deduplicates content, duplicates nothing. Transient failures are
//! retried by `hf-hub`.
//!
//! The token comes from `HF_TOKEN`, `HF_TOKEN_PATH` or `$HF_HOME/token` (the standard places); it is
//! handed to the client and never printed, logged or written anywhere by egohafl.

use hf_hub::repository::{CommitOperation, RepoTreeEntry, RepoTypeDataset};
use hf_hub::HFClient;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum PublishError {
    #[error("{path} is not a complete dataset (no README.md card): build it first, or let the build finish")]
    Incomplete { path: PathBuf },
    #[error("cannot read {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("repo `{repo}` must be `owner/name`")]
    BadRepo { repo: String },
    #[error("no Hugging Face token: set HF_TOKEN, or log in so that $HF_HOME/token exists")]
    NoToken,
    #[error("the Hub ({endpoint}) refused or failed: {message}")]
    Hub { endpoint: String, message: String },
}

#[derive(Debug, Clone)]
pub struct UploadOptions {
    pub dataset: PathBuf,
    pub repo: String,
    pub revision: Option<String>,
    pub private: bool,
    /// Default: `HF_ENDPOINT`, else the public Hub.
    pub endpoint: Option<String>,
}

/// One file to publish.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalFile {
    pub path_in_repo: String,
    pub local: PathBuf,
    pub size: u64,
    pub sha256: String,
    /// Git's blob id (what the Hub reports for files stored in git rather than LFS/Xet).
    pub git_oid: String,
}

#[derive(Debug, Default)]
pub struct UploadReport {
    pub uploaded: Vec<String>,
    pub unchanged: Vec<String>,
    pub deleted: Vec<String>,
    pub commit: Option<String>,
}

/// The files of a dataset folder that are published: the card and every shard (not the work
/// directory, `failures.jsonl` or `sources.json`, which hold local paths).
pub fn dataset_files(dir: &Path) -> Result<Vec<LocalFile>, PublishError> {
    let card = dir.join("README.md");
    if !card.is_file() {
        return Err(PublishError::Incomplete { path: dir.to_path_buf() });
    }
    let mut paths = vec![("README.md".to_owned(), card)];
    let data = dir.join("data");
    let rd = std::fs::read_dir(&data).map_err(|source| PublishError::Io { path: data.clone(), source })?;
    let mut shards: Vec<(String, PathBuf)> = rd
        .flatten()
        .map(|e| (e.file_name().to_string_lossy().into_owned(), e.path()))
        .filter(|(n, _)| n.ends_with(".parquet") && !n.starts_with('.'))
        .map(|(n, p)| (format!("data/{n}"), p))
        .collect();
    shards.sort();
    paths.extend(shards);
    paths
        .into_iter()
        .map(|(path_in_repo, local)| {
            let bytes = std::fs::read(&local).map_err(|source| PublishError::Io { path: local.clone(), source })?;
            let mut g = sha1::Sha1::new();
            sha1::Digest::update(&mut g, format!("blob {}\0", bytes.len()).as_bytes());
            sha1::Digest::update(&mut g, &bytes);
            Ok(LocalFile {
                path_in_repo,
                local,
                size: bytes.len() as u64,
                sha256: hex::encode(Sha256::digest(&bytes)),
                git_oid: hex::encode(sha1::Digest::finalize(g)),
            })
        })
        .collect()
}

/// Whether the Hub already has this content at this path.
fn same(remote: &RepoTreeEntry, f: &LocalFile) -> bool {
    match remote {
        RepoTreeEntry::File { oid, size, lfs, .. } => {
            *size == f.size && (lfs.as_ref().and_then(|l| l.sha256.as_deref()) == Some(f.sha256.as_str()) || *oid == f.git_oid)
        }
        _ => false,
    }
}

/// Whether a token is available in one of the standard places (the value is not kept).
fn token_available() -> bool {
    if std::env::var("HF_TOKEN").is_ok_and(|t| !t.trim().is_empty()) {
        return true;
    }
    if let Ok(p) = std::env::var("HF_TOKEN_PATH") {
        if std::fs::read_to_string(p).is_ok_and(|t| !t.trim().is_empty()) {
            return true;
        }
    }
    std::fs::read_to_string(hf_hub::hf_home().join("token")).is_ok_and(|t| !t.trim().is_empty())
}

pub fn upload(opts: &UploadOptions) -> Result<UploadReport, PublishError> {
    let files = dataset_files(&opts.dataset)?;
    let (owner, name) = opts
        .repo
        .split_once('/')
        .filter(|(o, n)| !o.is_empty() && !n.is_empty() && !n.contains('/'))
        .ok_or_else(|| PublishError::BadRepo { repo: opts.repo.clone() })?;
    if !token_available() {
        return Err(PublishError::NoToken);
    }
    let mut b = HFClient::builder();
    if let Some(e) = &opts.endpoint {
        b = b.endpoint(e.clone());
    }
    let client =
        b.build().map_err(|e| PublishError::Hub { endpoint: opts.endpoint.clone().unwrap_or_default(), message: e.to_string() })?;
    let endpoint = client.endpoint().to_owned();
    let hub = |e: hf_hub::HFError| PublishError::Hub { endpoint: endpoint.clone(), message: e.to_string() };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|source| PublishError::Io { path: PathBuf::from("tokio runtime"), source })?;
    rt.block_on(async {
        client
            .create_repository()
            .repo_id(&opts.repo)
            .repo_type(RepoTypeDataset)
            .private(opts.private)
            .exist_ok(true)
            .send()
            .await
            .map_err(hub)?;
        let repo = client.dataset(owner, name);
        let wanted: Vec<String> = files.iter().map(|f| f.path_in_repo.clone()).collect();
        let existing = repo.get_paths_info().paths(wanted).maybe_revision(opts.revision.clone()).send().await.unwrap_or_default();
        let mut report = UploadReport::default();
        let mut ops = Vec::new();
        for f in &files {
            let have = existing.iter().any(|e| matches!(e, RepoTreeEntry::File { path, .. } if *path == f.path_in_repo) && same(e, f));
            if have {
                report.unchanged.push(f.path_in_repo.clone());
            } else {
                ops.push(CommitOperation::add_file(f.path_in_repo.clone(), f.local.clone()));
                report.uploaded.push(f.path_in_repo.clone());
            }
        }
        // Shards the repo has that this build does not produce (an earlier shard count, say).
        if let Ok(stream) = repo.list_tree().maybe_revision(opts.revision.clone()).path_in_repo("data".to_owned()).recursive(true).send() {
            use futures_util::StreamExt;
            let entries: Vec<_> = stream.collect().await;
            for e in entries.into_iter().flatten() {
                if let RepoTreeEntry::File { path, .. } = e {
                    if path.ends_with(".parquet") && !files.iter().any(|f| f.path_in_repo == path) {
                        ops.push(CommitOperation::delete(path.clone()));
                        report.deleted.push(path);
                    }
                }
            }
        }
        if ops.is_empty() {
            return Ok(report);
        }
        let msg = format!("egohafl: {} file(s) uploaded, {} deleted", report.uploaded.len(), report.deleted.len());
        let info =
            repo.create_commit().operations(ops).commit_message(msg).maybe_revision(opts.revision.clone()).send().await.map_err(hub)?;
        report.commit = info.commit_url.or(info.commit_oid);
        Ok(report)
    })
}
