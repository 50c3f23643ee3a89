//! `egohafl upload` against a loopback stand-in for the Hub (tests/hub/loopback_hub.py; the real Hub is
//! unreachable here): one commit listing every file with the right sha256 and size, nothing sent for
//! an unchanged dataset, an upload killed half-way completing on re-run, the stand-in accepting the real
//! `huggingface_hub` client's upload too, and the token never appearing anywhere.

use crate::common::{python, root, sample, text};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub(crate) const TOKEN: &str = "hf_egohafl_test_SECRET_7f3a9c";

pub(crate) struct Hub {
    child: Child,
    port: u16,
    pub(crate) store: PathBuf,
    log: PathBuf,
    _dir: tempfile::TempDir,
}

impl Hub {
    pub(crate) fn start(mode: &str, slow_xorb: &str) -> Hub {
        let dir = tempfile::tempdir().unwrap();
        let store = dir.path().join("store");
        Hub::start_in(mode, slow_xorb, dir, store.clone(), store.join("requests.log"))
    }

    /// A stand-in on `store` (which may be another's, or seeded with `tree.json` and `blobs/`), its
    /// requests logged to `log`.
    pub(crate) fn start_in(mode: &str, slow_xorb: &str, dir: tempfile::TempDir, store: PathBuf, log: PathBuf) -> Hub {
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        std::fs::create_dir_all(&store).unwrap();
        let child = Command::new(crate::common::python3())
            .arg(root().join("tests/hub/loopback_hub.py"))
            .env("PORT", port.to_string())
            .env("MODE", mode)
            .env("STORE", &store)
            .env("LOG", &log)
            .env("SLOW_XORB", slow_xorb)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let t = Instant::now();
        while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(t.elapsed() < Duration::from_secs(20), "loopback hub did not start");
            std::thread::sleep(Duration::from_millis(50));
        }
        Hub { child, port, store, log, _dir: dir }
    }

    pub(crate) fn endpoint(&self) -> String {
        format!("http://127.0.0.1:{}", self.port)
    }

    pub(crate) fn tree(&self) -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(self.store.join("tree.json")).unwrap_or_else(|_| b"{\"repos\":{},\"commits\":[]}".to_vec()))
            .unwrap()
    }

    pub(crate) fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Hub {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub(crate) fn upload_cmd(hub: &Hub, dataset: &Path, repo: &str, hf_home: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_egohafl"));
    c.args(["upload", dataset.to_str().unwrap(), "--repo", repo, "--endpoint", &hub.endpoint()])
        .env("HF_TOKEN", TOKEN)
        .env("HF_HOME", hf_home)
        .env("HF_HUB_DISABLE_TELEMETRY", "1")
        .env("HF_XET_CLIENT_LEGACY_DIRECT_XORB_UPLOAD", "1")
        .env("HF_XET_CLIENT_SHARD_API_VERSION", "1")
        .env_remove("HF_ENDPOINT");
    c
}

fn sha256_file(p: &Path) -> String {
    egohafl::detect::sha256_hex(&std::fs::read(p).unwrap())
}

fn all_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            all_files(&p, out)
        } else {
            out.push(p)
        }
    }
}

#[test]
fn upload_commits_every_file_once_and_then_nothing() {
    let s = sample();
    let hub = Hub::start("xet", "0");
    let home = tempfile::tempdir().unwrap();
    let o = upload_cmd(&hub, &s.out, "lab/egohafl-sample", home.path()).output().unwrap();
    let first = text(&o);
    assert!(o.status.success(), "{first}");
    assert!(first.contains("in one commit"), "{first}");
    let tree = hub.tree();
    assert_eq!(tree["commits"].as_array().unwrap().len(), 1, "one commit: {tree}");
    let files = &tree["repos"]["lab/egohafl-sample"]["revs"]["main"];
    let mut expected = vec![("README.md".to_string(), s.out.join("README.md"))];
    for p in crate::common::shard_files(&s.out) {
        expected.push((format!("data/{}", p.file_name().unwrap().to_string_lossy()), p));
    }
    assert_eq!(files.as_object().unwrap().len(), expected.len(), "{files}");
    for (path, local) in &expected {
        let f = &files[path];
        assert_eq!(f["sha256"], sha256_file(local), "{path}");
        assert_eq!(f["size"], std::fs::metadata(local).unwrap().len(), "{path}");
    }
    assert!(!files.as_object().unwrap().keys().any(|k| k.contains("failures") || k.contains("sources") || k.contains(".egohafl")));
    // Unchanged dataset, fresh Xet cache: nothing sent, no commit.
    let log_before = hub.log().len();
    let home2 = tempfile::tempdir().unwrap();
    let o = upload_cmd(&hub, &s.out, "lab/egohafl-sample", home2.path()).output().unwrap();
    let second = text(&o);
    assert!(o.status.success(), "{second}");
    assert!(second.contains("up to date"), "{second}");
    let new_requests = &hub.log()[log_before..];
    assert!(
        !new_requests.contains("/commit/") && !new_requests.contains("/v1/xorbs/") && !new_requests.contains("/preupload/"),
        "an unchanged upload sent content:\n{new_requests}"
    );
    assert_eq!(hub.tree()["commits"].as_array().unwrap().len(), 1);
    // The token appears nowhere: output, the Hub's log, the Xet cache, the dataset folder.
    for t in [&first, &second] {
        assert!(!t.contains(TOKEN));
    }
    assert!(!hub.log().contains(TOKEN));
    let mut files = Vec::new();
    for d in [home.path(), home2.path(), s.out.as_path(), hub.store.as_path()] {
        all_files(d, &mut files);
    }
    for f in files {
        let bytes = std::fs::read(&f).unwrap();
        assert!(!bytes.windows(TOKEN.len()).any(|w| w == TOKEN.as_bytes()), "the token is written in {}", f.display());
    }
}

#[test]
fn an_upload_killed_half_way_completes_on_rerun() {
    let s = sample();
    let hub = Hub::start("xet", "3");
    let home = tempfile::tempdir().unwrap();
    let mut child = upload_cmd(&hub, &s.out, "lab/killed", home.path()).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    let t = Instant::now();
    while !hub.log().contains("/v1/xorbs/") {
        assert!(t.elapsed() < Duration::from_secs(60), "the upload never reached the content transfer:\n{}", hub.log());
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(hub.tree()["commits"].as_array().unwrap().is_empty(), "no commit from the killed upload");
    drop(hub);
    let hub = Hub::start("xet", "0");
    let o = upload_cmd(&hub, &s.out, "lab/killed", home.path()).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let tree = hub.tree();
    assert_eq!(tree["commits"].as_array().unwrap().len(), 1);
    assert_eq!(tree["repos"]["lab/killed"]["revs"]["main"]["README.md"]["sha256"], sha256_file(&s.out.join("README.md")));
}

#[test]
fn the_stand_in_hub_accepts_the_real_python_client() {
    let s = sample();
    for mode in ["xet", "regular"] {
        let hub = Hub::start(mode, "0");
        let home = tempfile::tempdir().unwrap();
        let script = format!(
            "import os\nos.environ['HF_HOME'] = {home:?}\nos.environ['HF_HUB_DISABLE_TELEMETRY'] = '1'\n\
             os.environ['HF_XET_CLIENT_LEGACY_DIRECT_XORB_UPLOAD'] = '1'\nos.environ['HF_XET_CLIENT_SHARD_API_VERSION'] = '1'\n\
             from huggingface_hub import HfApi\napi = HfApi(endpoint={ep:?}, token='hf_python_client')\n\
             api.create_repo('lab/py', repo_type='dataset', exist_ok=True)\n\
             api.upload_folder(repo_id='lab/py', repo_type='dataset', folder_path={dir:?}, allow_patterns=['README.md', 'data/*.parquet'])\n\
             print(sorted(e.path for e in api.list_repo_tree('lab/py', repo_type='dataset', recursive=True)))\n",
            home = home.path().display().to_string(),
            ep = hub.endpoint(),
            dir = s.out.display().to_string()
        );
        let out = python(&["-c", &script]);
        assert!(out.contains("README.md") && out.contains("data/train-00000-of-00001.parquet"), "{mode}: {out}");
        let tree = hub.tree();
        let f = &tree["repos"]["lab/py"]["revs"]["main"]["data/train-00000-of-00001.parquet"];
        assert_eq!(f["sha256"], sha256_file(&s.out.join("data/train-00000-of-00001.parquet")), "{mode}");
        // The ranged reads `upload` makes of the Hub's footers, as the real client (and pyarrow
        // through it, as `datasets` does) makes them, and a whole download, in both modes: in Xet mode
        // the stand-in keeps each file rebuilt from the xorbs it was sent, as the Hub serves it.
        let script = format!(
            "import hashlib, os\nos.environ['HF_HOME'] = {home:?}\nos.environ['HF_HUB_DISABLE_TELEMETRY'] = '1'\n\
             from huggingface_hub import HfFileSystem, hf_hub_download\nimport pyarrow.parquet as pq\n\
             fs = HfFileSystem(endpoint={ep:?}, token='hf_python_client')\n\
             with fs.open('datasets/lab/py/data/train-00000-of-00001.parquet', 'rb', block_size=4096) as f:\n    \
             print('rows', pq.ParquetFile(f).metadata.num_rows)\n\
             p = hf_hub_download('lab/py', 'data/train-00000-of-00001.parquet', repo_type='dataset', endpoint={ep:?}, token='hf_python_client', cache_dir={cache:?})\n\
             print('sha256', hashlib.sha256(open(p, 'rb').read()).hexdigest())\n",
            home = home.path().display().to_string(),
            ep = hub.endpoint(),
            cache = home.path().join("dl").display().to_string(),
        );
        let out = python(&["-c", &script]);
        let local = egohafl::dataset::read::check_dataset(&s.out).unwrap()["train"];
        assert!(out.contains(&format!("rows {local}")), "{mode}: {out}");
        assert!(out.contains(&format!("sha256 {}", sha256_file(&s.out.join("data/train-00000-of-00001.parquet")))), "{mode}: {out}");
        assert!(hub.log().contains("GET /datasets/lab/py/resolve/main/data/train-00000-of-00001.parquet"), "{}", hub.log());
    }
}

#[test]
fn upload_refuses_incomplete_datasets_and_missing_tokens() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("data")).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_egohafl"))
        .args(["upload", dir.path().to_str().unwrap(), "--repo", "a/b", "--endpoint", "http://127.0.0.1:9"])
        .env("HF_TOKEN", TOKEN)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(text(&o).contains("not a complete dataset"), "{}", text(&o));
    let home = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_egohafl"))
        .args(["upload", sample().out.to_str().unwrap(), "--repo", "a/b", "--endpoint", "http://127.0.0.1:9"])
        .env_remove("HF_TOKEN")
        .env_remove("HF_TOKEN_PATH")
        .env("HF_HOME", home.path())
        .output()
        .unwrap();
    assert!(text(&o).contains("no Hugging Face token"), "{}", text(&o));
}

/// A Hub listing that fails (500) stops the upload with a clear message, after retries, and commits
/// nothing: the old shards can never end up beside the new ones. The error never shows the token, even
/// when the Hub's error body echoes it.
#[test]
fn a_failing_listing_stops_the_commit_and_never_shows_the_token() {
    let s = sample();
    let hub = Hub::start("xet", "0");
    let home = tempfile::tempdir().unwrap();
    let o = upload_cmd(&hub, &s.out, "lab/listing", home.path()).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let commits = hub.tree()["commits"].as_array().unwrap().len();
    for route in ["tree", "paths-info"] {
        let flag = hub.store.join(format!("fail-{route}"));
        std::fs::write(&flag, "").unwrap();
        let before = hub.log().lines().filter(|l| l.contains(&format!("/{route}/")) && l.contains("lab/listing")).count();
        let home = tempfile::tempdir().unwrap();
        let o = upload_cmd(&hub, &s.out, "lab/listing", home.path()).output().unwrap();
        let t = text(&o);
        assert!(!o.status.success(), "{route}: {t}");
        assert!(t.contains("so nothing was committed"), "{route}: {t}");
        // hf-hub's retries are the one retry layer: the route was asked once and retried HUB_RETRIES times.
        let asked = hub.log().lines().filter(|l| l.contains(&format!("/{route}/")) && l.contains("lab/listing")).count() - before;
        assert_eq!(asked, 1 + egohafl::publish::hub::HUB_RETRIES, "{route}: requests to the failing route");
        assert!(!t.contains(TOKEN) && !t.contains("SECRET"), "{route}: the token is redacted: {t}");
        assert_eq!(hub.tree()["commits"].as_array().unwrap().len(), commits, "{route}: no commit");
        std::fs::remove_file(&flag).unwrap();
    }
}

#[test]
fn an_empty_dataset_is_not_published() {
    let s = sample();
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(empty.join("data")).unwrap();
    std::fs::copy(s.out.join("README.md"), empty.join("README.md")).unwrap();
    let hub = Hub::start("xet", "0");
    let home = tempfile::tempdir().unwrap();
    let o = upload_cmd(&hub, &empty, "lab/empty", home.path()).output().unwrap();
    let t = text(&o);
    assert!(!o.status.success() && t.contains("holds no rows") && t.contains("--allow-empty"), "{t}");
    assert!(hub.log().is_empty(), "nothing was sent: {}", hub.log());
}

/// A rebuild that lost a video says so by video, and `upload` refuses to publish the loss (the Hub
/// would lose those rows) unless told with `--allow-shrink`. The Hub's rows are counted from the Hub's
/// own shards (ranged reads of their footers), so a copy of the folder on another machine, or a record
/// beside the dataset claiming fewer rows, changes nothing.
#[test]
fn a_shrunk_dataset_is_named_at_build_and_refused_at_upload() {
    let f = crate::fixture::Fixture::built("");
    let hub = Hub::start("xet", "0");
    let home = tempfile::tempdir().unwrap();
    let o = upload_cmd(&hub, &f.out(), "lab/shrink", home.path()).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    // carphone gone (an unmounted disk, say): its clip vanishes from train.
    let carphone = f.path("carphone.kept");
    std::fs::rename(f.path("videos/carphone.mp4"), &carphone).unwrap();
    let t = f.build();
    assert!(t.contains("split train has 1 clip, the previous build 2: 1 video(s) lost clips (carphone 1 -> 0)"), "{t}");
    let commits = hub.tree()["commits"].as_array().unwrap().len();
    let refused = "fewer rows than the Hub has (train 2 -> 1, counted from the Hub's own shards)";
    let home = tempfile::tempdir().unwrap();
    let o = upload_cmd(&hub, &f.out(), "lab/shrink", home.path()).output().unwrap();
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(t.contains(refused) && t.contains("--allow-shrink"), "{t}");
    assert!(hub.log().contains("GET /datasets/lab/shrink/resolve/main/data/train-"), "the Hub's shard was read: {}", hub.log());
    // A copy of the folder (no local state at all) and a record claiming the Hub holds 1 row: the same.
    let copy = f.path("copy");
    assert!(Command::new("cp").arg("-r").arg(f.out()).arg(&copy).status().unwrap().success());
    std::fs::remove_dir_all(copy.join(".egohafl")).ok();
    let o = upload_cmd(&hub, &copy, "lab/shrink", home.path()).output().unwrap();
    assert!(o.status.code() == Some(1) && text(&o).contains(refused), "{}", text(&o));
    let published = f.out().join(".egohafl/published");
    std::fs::create_dir_all(&published).unwrap();
    let lie = serde_json::json!({"repo": "lab/shrink", "revision": "main", "shards": {}, "rows": {"train": 1, "test": 0}});
    for name in ["record.json", &format!("{}.json", "0".repeat(32))] {
        std::fs::write(published.join(name), lie.to_string()).unwrap();
    }
    let o = upload_cmd(&hub, &f.out(), "lab/shrink", home.path()).output().unwrap();
    assert!(o.status.code() == Some(1) && text(&o).contains(refused), "{}", text(&o));
    assert_eq!(hub.tree()["commits"].as_array().unwrap().len(), commits, "nothing committed");
    let o = upload_cmd(&hub, &f.out(), "lab/shrink", home.path()).arg("--allow-shrink").output().unwrap();
    assert!(o.status.success() && text(&o).contains("in one commit"), "{}", text(&o));
    // The next upload of the same dataset finds the Hub holding what it has: nothing to refuse.
    let o = upload_cmd(&hub, &f.out(), "lab/shrink", home.path()).output().unwrap();
    assert!(o.status.success() && text(&o).contains("up to date"), "{}", text(&o));
    // carphone back: the split grows, its replaced shard is read (1 row) and the upload goes through.
    std::fs::rename(&carphone, f.path("videos/carphone.mp4")).unwrap();
    f.build();
    let o = upload_cmd(&hub, &f.out(), "lab/shrink", home.path()).output().unwrap();
    assert!(o.status.success() && text(&o).contains("in one commit"), "{}", text(&o));
}

/// A Hub shard whose rows cannot be read (here: the stand-in serves garbled bytes) is a possible
/// shrink: replacing it is refused, naming it and saying the Hub's rows are unknown (not that the
/// dataset is smaller), unless `--allow-shrink`. A Hub that serves its bytes (Xet mode) is read: a
/// second upload after an edit goes through.
#[test]
fn a_hub_shard_of_unknown_rows_is_not_replaced_without_allow_shrink() {
    let f = crate::fixture::Fixture::built("");
    let hub = Hub::start("xet", "0");
    let home = tempfile::tempdir().unwrap();
    let o = upload_cmd(&hub, &f.out(), "lab/unknown", home.path()).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let captions = std::fs::read_to_string(f.path("captions.csv")).unwrap();
    f.write("captions.csv", &captions.replace("C raises the hand.", "C lifts the hand."));
    f.build();
    let o = upload_cmd(&hub, &f.out(), "lab/unknown", home.path()).output().unwrap();
    assert!(o.status.success(), "the Hub's shard is read in Xet mode: {}", text(&o));
    assert!(hub.log().contains("GET /datasets/lab/unknown/resolve/main/data/train-"), "{}", hub.log());
    std::fs::write(hub.store.join("garble-resolve"), "").unwrap();
    f.write("captions.csv", &captions);
    f.build();
    let o = upload_cmd(&hub, &f.out(), "lab/unknown", home.path()).output().unwrap();
    let t = text(&o);
    assert!(
        o.status.code() == Some(1)
            && t.contains("the Hub's rows are unknown: the rows of the Hub's data/train-")
            && t.contains("cannot be read"),
        "{t}"
    );
    assert!(!t.contains("smaller dataset"), "{t}");
    assert!(!t.contains(TOKEN), "{t}");
    let o = upload_cmd(&hub, &f.out(), "lab/unknown", home.path()).arg("--allow-shrink").output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
}

/// A token from each standard place, in each form (long and short, with and without `hf_`), never
/// appears in the output or any file written, even when the Hub's error echoes the Authorization header.
#[test]
fn no_token_prints_wherever_it_came_from() {
    let s = sample();
    let hub = Hub::start("xet", "0");
    std::fs::write(hub.store.join("fail-tree"), "").unwrap();
    std::fs::write(hub.store.join("fail-paths-info"), "").unwrap();
    let tokens = ["hf_egohafl_test_SECRET_7f3a9c", "probe_private_endpoint_token_9d2e", "shortk", "hf_ab"];
    for token in tokens {
        for place in ["HF_TOKEN", "HF_TOKEN_PATH", "HF_HOME/token"] {
            let home = tempfile::tempdir().unwrap();
            let mut c = upload_cmd(&hub, &s.out, "lab/tokens", home.path());
            c.env_remove("HF_TOKEN").env_remove("HF_TOKEN_PATH");
            match place {
                "HF_TOKEN" => {
                    c.env("HF_TOKEN", token);
                }
                "HF_TOKEN_PATH" => {
                    let f = home.path().join("elsewhere-token");
                    std::fs::write(&f, format!("{token}\n")).unwrap();
                    c.env("HF_TOKEN_PATH", &f);
                }
                _ => std::fs::write(home.path().join("token"), token).unwrap(),
            }
            let o = c.output().unwrap();
            let t = text(&o);
            assert!(!o.status.success(), "{place} {token}: the failing listing stops the upload: {t}");
            assert!(t.contains("so nothing was committed"), "{place} {token}: {t}");
            assert!(!t.contains(token), "{place}: the token `{token}` is printed: {t}");
            let mut files = Vec::new();
            all_files(s.out.as_path(), &mut files);
            all_files(home.path(), &mut files);
            // The token's own files (ours) apart, nothing egohafl or hf-hub wrote holds it.
            files.retain(|f| !matches!(f.file_name().and_then(|n| n.to_str()), Some("token" | "elsewhere-token")));
            for f in files {
                let bytes = std::fs::read(&f).unwrap();
                assert!(!bytes.windows(token.len()).any(|w| w == token.as_bytes()), "{place}: `{token}` is written in {}", f.display());
            }
        }
    }
    // The Hub did receive them (the echo had something to leak).
    assert!(hub.log().contains("auth=True"), "{}", hub.log());
}
