//! `egohafl upload` against a hostile stand-in Hub (tests/hub/loopback_hub.py's faults): the token
//! never travels to another host (a listing's `next` page elsewhere, a redirect to another host), a
//! listing always ends (a `next` that repeats), a Hub that stalls is given up, and a footer that lies
//! (a length past the cap, a row count its row groups deny) is no row count. Each ends in a clear
//! error within a minute.

use crate::common::text;
use crate::fixture::Fixture;
use crate::publish::{upload_cmd, Hub, TOKEN};
use std::time::{Duration, Instant};

/// An upload with a short read timeout, timed; killed (and failed) past 60 s.
fn upload(hub: &Hub, f: &Fixture, repo: &str, home: &std::path::Path) -> (Option<i32>, String, Duration) {
    let mut c = upload_cmd(hub, &f.out(), repo, home);
    c.args(["--timeout", "2"]).stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped());
    let t = Instant::now();
    let mut child = c.spawn().unwrap();
    loop {
        if let Some(_status) = child.try_wait().unwrap() {
            let o = child.wait_with_output().unwrap();
            return (o.status.code(), text(&o), t.elapsed());
        }
        if t.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            let o = child.wait_with_output().unwrap();
            return (None, text(&o), t.elapsed());
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A second stand-in (another port: another origin) that logs what reaches it.
fn elsewhere(store: Option<&std::path::Path>) -> Hub {
    let dir = tempfile::tempdir().unwrap();
    let store = store.map_or_else(|| dir.path().join("store"), |s| s.to_path_buf());
    let log = dir.path().join("elsewhere.log");
    Hub::start_in("xet", "0", dir, store, log)
}

/// Edits a caption so that the next build's train shard differs from the Hub's (the shrink proof
/// then reads the Hub's footer).
fn change_a_shard(f: &Fixture, n: usize) {
    let captions = std::fs::read_to_string(f.path("captions.csv")).unwrap();
    f.write("captions.csv", &captions.replacen("C raises the hand.", &format!("C raises the hand ({n})."), 1));
    f.build();
}

#[test]
fn a_listing_follows_its_own_pages_and_never_sends_the_token_elsewhere() {
    let f = Fixture::built("");
    let hub = Hub::start("xet", "0");
    let home = tempfile::tempdir().unwrap();
    let (code, t, _) = upload(&hub, &f, "lab/pages", home.path());
    assert_eq!(code, Some(0), "{t}");
    // The Hub's own pagination, one entry a page: followed to the end (the stale shard is found).
    std::fs::write(hub.store.join("tree-pages"), "").unwrap();
    change_a_shard(&f, 1);
    let (code, t, _) = upload(&hub, &f, "lab/pages", home.path());
    assert_eq!(code, Some(0), "{t}");
    assert!(hub.log().contains("GET /api/datasets/lab/pages/tree/main/data"), "{}", hub.log());
    std::fs::remove_file(hub.store.join("tree-pages")).unwrap();

    // A `next` on another host: not followed, so the token never reaches it.
    let other = elsewhere(None);
    std::fs::write(hub.store.join("tree-next"), format!("{}/api/datasets/lab/pages/tree/main/data?cursor=1", other.endpoint())).unwrap();
    change_a_shard(&f, 2);
    let (code, t, took) = upload(&hub, &f, "lab/pages", home.path());
    assert_eq!(code, Some(1), "{t}");
    assert!(t.contains("not on the endpoint's host") && t.contains("nothing was committed"), "{t}");
    assert!(other.log().is_empty(), "the other host was asked: {}", other.log());
    assert!(!t.contains(TOKEN) && took < Duration::from_secs(60), "{t}");

    // A `next` that is the page itself: refused, not followed forever.
    std::fs::write(hub.store.join("tree-next"), "self").unwrap();
    let (code, t, took) = upload(&hub, &f, "lab/pages", home.path());
    assert_eq!(code, Some(1), "{t}");
    assert!(t.contains("a page it already gave"), "{t}");
    let pages = hub.log().lines().filter(|l| l.contains("/tree/main/data")).count();
    assert!(pages < 20 && took < Duration::from_secs(60), "{pages} tree requests in {took:?}");
}

#[test]
fn a_redirect_to_another_host_carries_no_token() {
    let f = Fixture::built("");
    let hub = Hub::start("xet", "0");
    let home = tempfile::tempdir().unwrap();
    let (code, t, _) = upload(&hub, &f, "lab/cdn", home.path());
    assert_eq!(code, Some(0), "{t}");
    // The Hub's files served from another origin (as from a CDN), the same bytes.
    let cdn = elsewhere(Some(&hub.store));
    std::fs::write(hub.store.join("resolve-redirect"), cdn.endpoint()).unwrap();
    change_a_shard(&f, 1);
    let (code, t, _) = upload(&hub, &f, "lab/cdn", home.path());
    assert_eq!(code, Some(0), "{t}");
    let log = cdn.log();
    let served: Vec<&str> = log.lines().filter(|l| l.contains("/resolve/")).collect();
    assert!(!served.is_empty(), "the footer was read from the other host: {}", cdn.log());
    assert!(served.iter().all(|l| l.ends_with("auth=False")), "Authorization reached the other host: {served:?}");
    assert!(hub.log().lines().any(|l| l.contains("/resolve/") && l.ends_with("auth=True")), "{}", hub.log());
}

#[test]
fn a_hub_that_stalls_is_given_up_within_a_minute() {
    let f = Fixture::built("");
    let hub = Hub::start("xet", "0");
    let home = tempfile::tempdir().unwrap();
    let (code, t, _) = upload(&hub, &f, "lab/stall", home.path());
    assert_eq!(code, Some(0), "{t}");
    change_a_shard(&f, 1);
    // hf-hub's own request (paths-info), and egohafl's listing with a body that stops half-way.
    for stall in ["paths-info", "tree-body"] {
        std::fs::write(hub.store.join("stall"), stall).unwrap();
        let (code, t, took) = upload(&hub, &f, "lab/stall", home.path());
        eprintln!("stall {stall}: {took:?}\n{t}");
        assert_eq!(code, Some(1), "{stall}: {t}");
        assert!(t.contains("nothing was committed") && t.contains("timed out"), "{stall}: {t}");
        assert!(took < Duration::from_secs(60), "{stall}: {took:?}");
    }
}

/// A Parquet file of 7 rows whose footer declares 0 (its row group still holds 7): the footer's
/// `num_rows` (Thrift field 3 of FileMetaData, zigzag 14) set to 0 in place, the same length.
fn zero_row_footer() -> Vec<u8> {
    use arrow::array::Int32Array;
    let batch = arrow::record_batch::RecordBatch::try_from_iter([("x", std::sync::Arc::new(Int32Array::from(vec![1; 7])) as _)]).unwrap();
    let mut buf = Vec::new();
    let mut w = parquet::arrow::ArrowWriter::try_new(&mut buf, batch.schema(), None).unwrap();
    w.write(&batch).unwrap();
    w.close().unwrap();
    let n = buf.len();
    let len = u32::from_le_bytes(buf[n - 8..n - 4].try_into().unwrap()) as usize;
    let footer = n - 8 - len;
    let at = (footer..n - 8).find(|&i| buf[i] == 0x16 && buf[i + 1] == 0x0e).expect("num_rows in the footer");
    buf[at + 1] = 0;
    let meta = parquet::file::metadata::ParquetMetaDataReader::new().parse_and_finish(&bytes_of(&buf)).unwrap();
    assert_eq!((meta.file_metadata().num_rows(), meta.row_group(0).num_rows()), (0, 7), "the footer lies as meant");
    buf
}

fn bytes_of(b: &[u8]) -> std::fs::File {
    use std::io::Write;
    let mut f = tempfile::tempfile().unwrap();
    f.write_all(b).unwrap();
    f
}

/// 18 MiB ending in a footer length of 17 MiB: a footer past the cap.
fn long_footer() -> Vec<u8> {
    let mut b = b"PAR1".to_vec();
    b.resize(18 << 20, 0);
    let n = b.len();
    b[n - 8..n - 4].copy_from_slice(&(17u32 << 20).to_le_bytes());
    b[n - 4..].copy_from_slice(b"PAR1");
    b
}

#[test]
fn a_hub_footer_that_lies_is_no_row_count() {
    use sha2::Digest;
    let f = Fixture::built("");
    for (name, bytes, said) in [
        ("zero rows", zero_row_footer(), "declares 0 rows where its row groups hold 7"),
        ("long footer", long_footer(), "past the 16777216 a Parquet footer may have"),
    ] {
        // The Hub already holds a train shard of another build: these bytes.
        let dir = tempfile::tempdir().unwrap();
        let store = dir.path().join("store");
        let sha = hex::encode(sha2::Sha256::digest(&bytes));
        std::fs::create_dir_all(store.join("blobs")).unwrap();
        std::fs::write(store.join("blobs").join(&sha), &bytes).unwrap();
        let file = serde_json::json!({"size": bytes.len(), "sha256": sha, "oid": "0".repeat(40), "lfs": true});
        let tree = serde_json::json!({"repos": {"lab/liar": {"type": "dataset", "private": false,
            "revs": {"main": {"data/train-00000-of-00009.parquet": file}}}}, "commits": []});
        std::fs::write(store.join("tree.json"), tree.to_string()).unwrap();
        let log = store.join("requests.log");
        let hub = Hub::start_in("regular", "0", dir, store, log);
        let home = tempfile::tempdir().unwrap();
        let (code, t, took) = upload(&hub, &f, "lab/liar", home.path());
        eprintln!("{name}: {took:?}\n{t}");
        assert_eq!(code, Some(1), "{name}: {t}");
        assert!(
            t.contains("the Hub's rows are unknown") && t.contains("data/train-00000-of-00009.parquet") && t.contains(said),
            "{name}: {t}"
        );
        assert!(took < Duration::from_secs(60), "{name}: {took:?}");
        assert!(!hub.log().contains("/commit/"), "{name}: nothing committed: {}", hub.log());
    }
}

/// Credentials in URLs never print: a password in the endpoint, a token (percent-encoded) in the
/// address a redirect sends the footer read to, each in a failing upload's message.
#[test]
fn credentials_in_urls_never_print() {
    let f = Fixture::built("");
    let hub = Hub::start("xet", "0");
    let home = tempfile::tempdir().unwrap();
    let (code, t, _) = upload(&hub, &f, "lab/creds", home.path());
    assert_eq!(code, Some(0), "{t}");
    // The Hub's files "moved" to an address that holds the token, percent-encoded, and refuses.
    let encoded = TOKEN.replace('_', "%5F");
    std::fs::write(hub.store.join("resolve-redirect"), format!("http://127.0.0.1:9/x?token={encoded}&sig={encoded}")).unwrap();
    change_a_shard(&f, 1);
    let (code, t, _) = upload(&hub, &f, "lab/creds", home.path());
    assert_eq!(code, Some(1), "{t}");
    assert!(t.contains("the Hub's rows are unknown") && t.contains("Connection refused"), "{t}");
    assert!(!t.contains(TOKEN) && !t.contains(&encoded), "{t}");
    // A password in the endpoint, on a failing listing.
    std::fs::remove_file(hub.store.join("resolve-redirect")).unwrap();
    std::fs::write(hub.store.join("fail-tree"), "").unwrap();
    let c = upload_cmd(&hub, &f.out(), "lab/creds", home.path());
    let with_password = hub.endpoint().replace("http://", "http://alice:s3cretpw@");
    let args: Vec<String> = c.get_args().map(|a| a.to_string_lossy().replace(&hub.endpoint(), &with_password)).collect();
    let mut c2 = std::process::Command::new(c.get_program());
    c2.args(&args).envs(c.get_envs().filter_map(|(k, v)| v.map(|v| (k.to_owned(), v.to_owned()))));
    let o = c2.output().unwrap();
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    assert!(!t.contains("s3cretpw") && !t.contains(TOKEN), "{t}");
}
