//! hub: a built dataset folder -> a Hugging Face dataset repository, with `hf-hub`. Creates the repo
//! if missing, asks the Hub which files it already has (`paths-info`), and sends the shards and the card
//! that differ in **one commit**, deleting shards the repo has under `data/` that the folder no longer
//! has. An unchanged dataset sends nothing; an interrupted upload re-runs from the start and, since a
//! commit is atomic on the Hub and Xet deduplicates content, duplicates nothing. Transient failures are
//! retried by `hf-hub`. An upload that would leave a split with fewer rows than the Hub's shards hold
//! is refused without `--allow-shrink` ([`shrink`]: counted from the Hub's own shards).
//!
//! The token comes from `HF_TOKEN`, `HF_TOKEN_PATH` or `$HF_HOME/token` (the standard places); it is
//! handed to the client and never printed, logged or written anywhere by egohafl.

pub mod http;
pub mod shrink;

use hf_hub::repository::{CommitOperation, RepoTreeEntry, RepoTypeDataset};
use hf_hub::HFClient;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum PublishError {
    #[error("{path} is not a complete dataset (no README.md card): build it first, or let the build finish")]
    Incomplete { path: PathBuf },
    #[error("cannot read {path}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path} holds no rows (an empty or failed build); refusing to publish it, since the commit would delete the shards on the Hub: fix the build, or pass --allow-empty")]
    Empty { path: PathBuf },
    #[error("repo `{repo}` is not a Hub repo id: it must be `owner/name`, each of letters, digits, `-`, `_` and `.`, starting and ending with a letter or digit, without `--` or `..`, the name at most 96 characters")]
    BadRepo { repo: String },
    #[error("refusing to publish a shard egohafl cannot read back")]
    Shard(#[from] crate::dataset::read::ReadError),
    #[error("refusing to upload to {repo}: {why}; check that every video was built (the build warns of lost clips by video), or pass --allow-shrink to publish the smaller dataset")]
    Shrink { repo: String, why: String },
    #[error("refusing to upload to {repo}: the Hub's rows are unknown: {why}, so whether this upload deletes rows cannot be told; try again later, or pass --allow-shrink to replace those shards whatever they hold")]
    RowsUnknown { repo: String, why: String },
    #[error("no Hugging Face token: set HF_TOKEN, or log in so that $HF_HOME/token exists")]
    NoToken,
    #[error("no Hugging Face token: the token file {path} is not read ({why}); a token file is a regular file of at most 64 KiB: fix it, or set HF_TOKEN")]
    TokenFile { path: PathBuf, why: String },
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
    /// Publish a dataset with no rows (deleting the Hub's shards).
    pub allow_empty: bool,
    /// Publish a dataset with fewer rows in a split than the Hub's shards hold (or replace shards whose
    /// rows cannot be read).
    pub allow_shrink: bool,
    /// How long a Hub response may go without a byte (default [`http::READ_TIMEOUT`]).
    pub read_timeout: std::time::Duration,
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

impl UploadReport {
    /// What [`behind`] found, as `status --hub` prints it.
    pub fn render_behind(&self, repo: &str) -> String {
        match self.uploaded.len() + self.deleted.len() {
            0 => format!("hub {repo}: up to date ({} files)\n", self.unchanged.len()),
            n => {
                let mut s = format!("hub {repo}: behind by {n} file(s) ({} unchanged)\n", self.unchanged.len());
                for f in &self.uploaded {
                    s += &format!("  lacks    {f}\n");
                }
                for f in &self.deleted {
                    s += &format!("  stale    {f} (the dataset no longer has it)\n");
                }
                s
            }
        }
    }
}

/// The files of a dataset folder that are published: the card, the report's figure while the card shows
/// it (`report --card`), and every shard (not the work directory, `failures.jsonl`, `sources.json` or a
/// report's page, which hold local paths).
pub fn dataset_files(dir: &Path) -> Result<Vec<LocalFile>, PublishError> {
    let card = dir.join("README.md");
    if !card.is_file() {
        return Err(PublishError::Incomplete { path: dir.to_path_buf() });
    }
    let shows = crate::util::fs::read_bounded(&card, crate::util::fs::RECORD_MAX)
        .is_ok_and(|b| crate::publish::report::card::card_shows_figure(&String::from_utf8_lossy(&b)));
    let mut paths = vec![("README.md".to_owned(), card)];
    let figure = dir.join(crate::publish::report::card::CARD_FIGURE);
    if shows && figure.is_file() {
        paths.push((crate::publish::report::card::CARD_FIGURE.to_owned(), figure));
    }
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
            let (size, sha256, git_oid) = hashes(&local).map_err(|source| PublishError::Io { path: local.clone(), source })?;
            Ok(LocalFile { path_in_repo, local, size, sha256, git_oid })
        })
        .collect()
}

/// A file's size, sha256 and git blob id, read in blocks (never held whole): the size first, for the
/// blob header, then one pass that feeds both hashes.
fn hashes(path: &Path) -> std::io::Result<(u64, String, String)> {
    use std::io::Read;
    let mut f = crate::util::fs::open_regular(path)?;
    let size = f.metadata()?.len();
    let mut g = sha1::Sha1::new();
    sha1::Digest::update(&mut g, format!("blob {size}\0").as_bytes());
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut read = 0u64;
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        sha1::Digest::update(&mut g, &buf[..n]);
        h.update(&buf[..n]);
        read += n as u64;
    }
    if read != size {
        return Err(std::io::Error::other(format!("changed while it was read ({size} bytes, then {read})")));
    }
    Ok((size, hex::encode(h.finalize()), hex::encode(sha1::Digest::finalize(g))))
}

/// Whether a Hub tree entry holds this file's content: its size, and its sha256 (LFS/Xet) or git blob oid.
fn same(remote: &RepoTreeEntry, f: &LocalFile) -> bool {
    match remote {
        RepoTreeEntry::File { oid, size, lfs, .. } => {
            *size == f.size && (lfs.as_ref().and_then(|l| l.sha256.as_deref()) == Some(f.sha256.as_str()) || *oid == f.git_oid)
        }
        _ => false,
    }
}

/// Whether a token is available in one of the standard places; each one found is registered with
/// the redaction layer, so no message can print it, whatever its form (the value is not kept here).
fn token_available() -> bool {
    crate::util::secrets::register_hub_tokens(&hf_hub::hf_home())
}

/// How many files hf-hub's Xet client chunks and hashes at once, set through
/// [`XET_FILE_INGESTION_ENV`] by `main` unless the user set it. The client's default (8) holds up to
/// 8 files' buffers at once, so an upload's peak grew with the release (hf-hub 1.0.0 alone, random
/// data: 16 files of 30 MB, 739 MiB; 4 of 500 MB, 867 MiB). One at a time: 278 and 322 MiB, and
/// about 340 MiB at most however many files follow (its xorbs of 64 MB in flight are what remain).
pub const XET_FILE_INGESTION: &str = "1";
pub const XET_FILE_INGESTION_ENV: &str = "HF_XET_DATA_MAX_CONCURRENT_FILE_INGESTION";

/// How often `hf-hub` retries a request that failed transiently (a connection error, a timeout, 429 or
/// 5xx), and the base of its exponential backoff (waits of about 2, 4, 8, ... times the base, jittered).
/// It is the one retry layer: every Hub request goes through it, listings and uploads alike.
pub const HUB_RETRIES: usize = 5;
pub const HUB_RETRY_BASE_DELAY: std::time::Duration = std::time::Duration::from_millis(100);

/// A message with every secret masked ([`crate::util::secrets::redact`]: the registered tokens, any
/// `Authorization:` value or `Bearer` credential, anything shaped like a Hub token).
pub fn redact(message: &str) -> String {
    crate::util::secrets::redact(message)
}

/// A listing the commit depends on failed (after `hf-hub`'s retries): the upload stops, naming it.
fn listing_failed(what: &str, endpoint: &str, e: &(dyn std::error::Error + 'static)) -> PublishError {
    PublishError::Hub {
        endpoint: endpoint.to_owned(),
        message: format!(
            "could not {what}, so nothing was committed (a transient error is retried {HUB_RETRIES} times): {}",
            redact(&crate::util::error::chain(e))
        ),
    }
}

/// What the commit holds: the files the Hub does not have as they are here, and the deletion of the
/// shards it has under `data/` that this dataset no longer produces. A listing that fails stops the
/// upload: guessing "nothing there" would re-upload everything (paths-info) or keep stale shards beside
/// the new ones (tree), doubling rows on the Hub.
async fn plan_commit(
    repo: &hf_hub::repository::HFRepository<RepoTypeDataset>,
    hub: &http::Hub<'_>,
    files: &[LocalFile],
    revision: Option<&String>,
) -> Result<(Vec<CommitOperation>, UploadReport, Vec<RepoTreeEntry>), PublishError> {
    let endpoint = hub.endpoint;
    let wanted: Vec<String> = files.iter().map(|f| f.path_in_repo.clone()).collect();
    let existing = repo
        .get_paths_info()
        .paths(wanted)
        .maybe_revision(revision.cloned())
        .send()
        .await
        .map_err(|e| listing_failed("ask the Hub which files it has (paths-info)", endpoint, &e))?;
    let mut report = UploadReport::default();
    let mut ops = Vec::new();
    for f in files {
        let have = existing.iter().any(|e| matches!(e, RepoTreeEntry::File { path, .. } if *path == f.path_in_repo) && same(e, f));
        if have {
            report.unchanged.push(f.path_in_repo.clone());
        } else {
            ops.push(CommitOperation::add_file(f.path_in_repo.clone(), f.local.clone()));
            report.uploaded.push(f.path_in_repo.clone());
        }
    }
    let repo_id = format!("{}/{}", repo.owner(), repo.name());
    let remote = match hub.list_tree(&repo_id, revision.map_or("main", String::as_str), "data").await {
        Ok(v) => v,
        // A repo (or revision) with no data/ folder yet has nothing stale.
        Err(e) if e.is_not_found() => Vec::new(),
        Err(e) => return Err(listing_failed("list the repo's data/ folder", endpoint, &e)),
    };
    for e in &remote {
        if let RepoTreeEntry::File { path, .. } = e {
            if path.ends_with(".parquet") && !files.iter().any(|f| f.path_in_repo == *path) {
                ops.push(CommitOperation::delete(path.clone()));
                report.deleted.push(path.clone());
            }
        }
    }
    Ok((ops, report, remote))
}

/// The Hub's rule for a repo id `owner/name`, checked before anything is read or sent.
fn repo_parts(repo: &str) -> Option<(&str, &str)> {
    let part = |s: &str| {
        let ok_char = |c: char| c.is_ascii_alphanumeric() || "-_.".contains(c);
        let edge = |c: Option<char>| c.is_some_and(|c| c.is_ascii_alphanumeric());
        !s.is_empty()
            && s.len() <= 96
            && s.chars().all(ok_char)
            && edge(s.chars().next())
            && edge(s.chars().last())
            && !s.contains("--")
            && !s.contains("..")
    };
    repo.split_once('/').filter(|(o, n)| part(o) && part(n))
}

/// A client for `endpoint` (default: `HF_ENDPOINT`, else the public Hub), with the one retry layer and
/// egohafl's HTTP client ([`http::client`]: timeouts, redirects); the token egohafl read, if any.
struct Clients {
    hf: HFClient,
    http: reqwest::Client,
    token: Option<String>,
}

impl Clients {
    fn new(endpoint: Option<&String>, read_timeout: std::time::Duration) -> Result<Clients, PublishError> {
        let failed = |message: String| PublishError::Hub { endpoint: endpoint.cloned().unwrap_or_default(), message: redact(&message) };
        let http = http::client(read_timeout).map_err(failed)?;
        let mut b = HFClient::builder().retry_max_attempts(HUB_RETRIES).retry_base_delay(HUB_RETRY_BASE_DELAY).client(http.clone());
        // The token as egohafl read it (bounded; hf-hub's own reading is off: `own_token_resolution`).
        let token = crate::util::secrets::hub_token(&hf_hub::hf_home());
        if let Some(t) = &token {
            b = b.token(t.clone());
        }
        if let Some(e) = endpoint {
            b = b.endpoint(e.clone());
        }
        Ok(Clients { hf: b.build().map_err(|e| failed(e.to_string()))?, http, token })
    }

    fn hub(&self) -> http::Hub<'_> {
        http::Hub { http: &self.http, endpoint: self.hf.endpoint(), token: self.token.as_deref() }
    }
}

fn runtime() -> Result<tokio::runtime::Runtime, PublishError> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|source| PublishError::Io { path: PathBuf::from("tokio runtime"), source })
}

/// What an upload of the dataset folder would send, without sending anything (`status --hub`): the
/// files the Hub lacks or holds otherwise (`uploaded`), those it has as they are (`unchanged`) and its
/// shards the folder no longer has (`deleted`). A repo that does not exist yet lacks every file.
pub fn behind(dataset: &Path, repo: &str, revision: Option<&String>, endpoint: Option<&String>) -> Result<UploadReport, PublishError> {
    let (owner, name) = repo_parts(repo).ok_or_else(|| PublishError::BadRepo { repo: repo.to_owned() })?;
    let files = dataset_files(dataset)?;
    // Registers any token with the redaction layer; a public repo needs none.
    let _ = token_available();
    let clients = Clients::new(endpoint, http::READ_TIMEOUT)?;
    let client = &clients.hf;
    let endpoint = client.endpoint().to_owned();
    runtime()?.block_on(async {
        let repo = client.dataset(owner, name);
        let exists = repo.exists().send().await.map_err(|e| listing_failed("ask the Hub whether the repo exists", &endpoint, &e))?;
        if !exists {
            return Ok(UploadReport { uploaded: files.iter().map(|f| f.path_in_repo.clone()).collect(), ..Default::default() });
        }
        Ok(plan_commit(&repo, &clients.hub(), &files, revision).await?.1)
    })
}

pub fn upload(opts: &UploadOptions) -> Result<UploadReport, PublishError> {
    let (owner, name) = repo_parts(&opts.repo).ok_or_else(|| PublishError::BadRepo { repo: opts.repo.clone() })?;
    let files = dataset_files(&opts.dataset)?;
    // Every row read back before anything is sent: a damaged shard is never published.
    let rows = crate::dataset::read::check_dataset(&opts.dataset)?;
    if rows.values().sum::<u64>() == 0 && !opts.allow_empty {
        return Err(PublishError::Empty { path: opts.dataset.clone() });
    }
    if !token_available() {
        return Err(match crate::util::secrets::refused_token_file(&hf_hub::hf_home()) {
            Some((path, why)) => PublishError::TokenFile { path, why },
            None => PublishError::NoToken,
        });
    }
    let clients = Clients::new(opts.endpoint.as_ref(), opts.read_timeout)?;
    let client = &clients.hf;
    let endpoint = client.endpoint().to_owned();
    let hub = |e: hf_hub::HFError| PublishError::Hub { endpoint: endpoint.clone(), message: redact(&e.to_string()) };
    runtime()?.block_on(async {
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
        let (ops, report, remote) = plan_commit(&repo, &clients.hub(), &files, opts.revision.as_ref()).await?;
        if !opts.allow_shrink {
            let at = shrink::At { hub: clients.hub(), repo: &opts.repo, revision: opts.revision.as_deref().unwrap_or("main") };
            match shrink::check(&at, &remote, &files, &rows).await {
                Some(shrink::Held::Fewer(why)) => return Err(PublishError::Shrink { repo: opts.repo.clone(), why }),
                Some(shrink::Held::Unknown(why)) => return Err(PublishError::RowsUnknown { repo: opts.repo.clone(), why }),
                None => {}
            }
        }
        let mut report = report;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repo_ids_follow_the_hubs_rule() {
        for ok in ["me/egohafl", "ut-vision/EgoHaFL", "a/b.c_d-e", "org9/x"] {
            assert!(repo_parts(ok).is_some(), "{ok}");
        }
        for bad in ["me/bad name", "me", "/x", "me/", "me/a/b", "me/-x", "me/x.", "me/a--b", "me/a..b", "m\u{e9}/x"] {
            assert!(repo_parts(bad).is_none(), "{bad}");
        }
    }
}
