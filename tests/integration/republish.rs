//! The re-annotation loop (change captions, a model or intrinsics; rebuild; `compare`; `upload`) as a
//! user runs it: a shard's bytes are a function of its rows (not of the working folder, the config's
//! comments, the output folder), no published file holds a local path, `compare` accounts for every
//! row of both sides, a list made from a build rebuilds the same clips, and `status` tells what a
//! caption edit changes and what the Hub lacks.

use crate::common::{egohafl, mano_npz, python, text};
use crate::fixture::Fixture;
use crate::publish::{upload_cmd, Hub};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// `egohafl ARGS` run in `cwd`, with `env`.
fn run_in(cwd: &Path, args: &[&str], env: &[(&str, &Path)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_egohafl"));
    c.current_dir(cwd).args(args);
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().unwrap()
}

fn ok(o: &Output) -> String {
    let t = text(o);
    assert!(o.status.success(), "{t}");
    t
}

fn status_json(config: &Path, more: &[&str]) -> serde_json::Value {
    let out = config.parent().unwrap().join("out");
    let mut args = vec!["status", config.to_str().unwrap(), "--output", out.to_str().unwrap(), "--json"];
    args.extend(more);
    let o = egohafl(&args);
    serde_json::from_slice(&o.stdout).unwrap_or_else(|_| panic!("{}", text(&o)))
}

#[test]
fn a_shard_changes_only_with_its_rows() {
    let f = Fixture::built("");
    let before = Fixture::shards(&f.out());
    let dir = f.dir.path();
    let name = dir.file_name().unwrap().to_str().unwrap();
    // The config by its bare name from its folder, by a relative path from the parent, and through a
    // symlinked project folder: no shard is rewritten.
    let link = tempfile::tempdir().unwrap();
    std::os::unix::fs::symlink(dir, link.path().join("proj")).unwrap();
    let linked = link.path().join("proj");
    let runs: [(&Path, String, String); 3] = [
        (dir, "build.toml".into(), "out".into()),
        (dir.parent().unwrap(), format!("{name}/build.toml"), format!("{name}/out")),
        (link.path(), linked.join("build.toml").display().to_string(), linked.join("out").display().to_string()),
    ];
    for (cwd, cfg, out) in &runs {
        let t = ok(&run_in(cwd, &["build", cfg, "--output", out, "--quiet"], &[]));
        assert!(t.contains("0 written"), "{cfg} from {}: {t}", cwd.display());
        assert_eq!(Fixture::shards(&f.out()), before, "{cfg} from {}", cwd.display());
    }
    // A comment in the config changes the card (its sha256) and no shard.
    let card = std::fs::read_to_string(f.out().join("README.md")).unwrap();
    let config = std::fs::read_to_string(f.config()).unwrap();
    f.write("build.toml", &format!("# re-annotated on Tuesday\n{config}"));
    let t = ok(&run_in(dir, &["build", "build.toml", "--output", "out", "--quiet"], &[]));
    assert!(t.contains("0 written, 1 unchanged"), "{t}");
    assert_eq!(Fixture::shards(&f.out()), before);
    assert_ne!(std::fs::read_to_string(f.out().join("README.md")).unwrap(), card, "the card records the config's sha256");
    // Another output folder (the same work directory: nothing recomputed): the same bytes.
    f.write("build.toml", &format!("{config}\n[output]\ndir = \"elsewhere\"\nwork_dir = \"out/.egohafl\"\n"));
    ok(&run_in(dir, &["build", "build.toml", "--quiet"], &[]));
    assert_eq!(Fixture::shards(&f.path("elsewhere")), before, "another output folder, the same shards");
    // A shard's footer holds the Arrow schema and nothing of egohafl's.
    let keys = python(&["-c", &format!(
        "import glob, pyarrow.parquet as pq\nprint(sorted({{k.decode() for p in glob.glob('{}/data/*.parquet') for k in (pq.ParquetFile(p).metadata.metadata or {{}})}}))",
        f.out().display()
    )]);
    assert_eq!(keys.trim(), "['ARROW:schema']");
}

/// Every file a user publishes (the card and the shards, what `upload` sends) and `sources.json`,
/// searched for the local paths and the user name.
fn assert_no_local_path(out: &Path, sent: &[PathBuf], local: &[String]) {
    let mut files: Vec<PathBuf> = vec![out.join("README.md"), out.join("sources.json")];
    files.extend(crate::common::shard_files(out));
    files.extend(sent.iter().cloned());
    for p in &files {
        let bytes = std::fs::read(p).unwrap();
        for l in local {
            assert!(!bytes.windows(l.len()).any(|w| w == l.as_bytes()), "{} holds `{l}`", p.display());
        }
    }
}

#[test]
fn no_published_file_holds_a_local_path() {
    let f = Fixture::built("");
    let dir = f.dir.path().to_path_buf();
    // The intrinsics outside the config's folder, under a home folder of their own.
    let home = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(home.path().join("egovid")).unwrap();
    std::fs::copy(f.path("k.csv"), home.path().join("egovid/k.csv")).unwrap();
    let config = std::fs::read_to_string(f.config()).unwrap();
    let k = home.path().join("egovid/k.csv");
    f.write("build.toml", &config.replace("intrinsics = \"k.csv\"", &format!("intrinsics = \"{}\"", k.display())));
    let user = String::from_utf8(Command::new("id").arg("-un").output().unwrap().stdout).unwrap().trim().to_owned();
    let mut local =
        vec![dir.display().to_string(), std::fs::canonicalize(&dir).unwrap().display().to_string(), home.path().display().to_string()];
    if !user.is_empty() {
        local.push(format!("/{user}/"));
    }
    // By bare name (in the config's folder), then by relative path from its parent.
    let name = dir.file_name().unwrap().to_str().unwrap().to_owned();
    ok(&run_in(&dir, &["build", "build.toml", "--output", "out", "--quiet"], &[("HOME", home.path())]));
    let card = std::fs::read_to_string(f.out().join("README.md")).unwrap();
    assert!(card.contains("<outside>/k.csv") && card.contains("manifest = \"manifest.csv\""), "{card}");
    assert_no_local_path(&f.out(), &[], &local);
    ok(&run_in(dir.parent().unwrap(), &["build", &format!("{name}/build.toml"), "--output", &format!("{name}/out"), "--quiet"], &[]));
    assert_eq!(std::fs::read_to_string(f.out().join("README.md")).unwrap(), card, "the same card from another folder");
    // sources.json names each video under the videos' root; preview still finds it there.
    let sources: serde_json::Value = serde_json::from_slice(&std::fs::read(f.out().join("sources.json")).unwrap()).unwrap();
    assert_eq!(sources["pexels"]["path"], "pexels.mp4", "{sources}");
    let uid = crate::common::read_dataset_uids(&f.out()).into_iter().find(|u| u.starts_with("pexels")).unwrap();
    ok(&egohafl(&["preview", f.out().to_str().unwrap(), &uid, "-o", f.path("clip.png").to_str().unwrap()]));
    // What upload sends: exactly the card and the shards, inline here, each kept by the stand-in.
    let hub = Hub::start("regular", "0");
    let hf_home = tempfile::tempdir().unwrap();
    ok(&upload_cmd(&hub, &f.out(), "lab/paths", hf_home.path()).output().unwrap());
    let sent: Vec<PathBuf> = std::fs::read_dir(hub.store.join("blobs")).unwrap().map(|e| e.unwrap().path()).collect();
    let tree = hub.tree();
    let files = tree["repos"]["lab/paths"]["revs"]["main"].as_object().unwrap().clone();
    assert_eq!(sent.len(), files.len(), "{tree}");
    assert!(files.keys().all(|k| k == "README.md" || k.starts_with("data/")), "{tree}");
    assert_no_local_path(&f.out(), &sent, &local);
}

#[test]
fn compare_counts_the_rows_each_side_refuses() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let head = "uid,video_id,start_second,end_second,caption,fx,fy,cx,cy,vid_w,vid_h\n";
    std::fs::create_dir_all(d.join("a")).unwrap();
    std::fs::create_dir_all(d.join("b")).unwrap();
    std::fs::write(d.join("a/EgoHaFL_train.csv"), format!("{head}u1,v,0.0,3.0,C waves.,,,,,,\n,v,3.0,6.0,no uid,,,,,,\n")).unwrap();
    std::fs::write(d.join("b/EgoHaFL_train.csv"), format!("{head}u1,v,0.0,3.0,C waves.,,,,,,\nu2,v,9.0,8.0,backwards,,,,,,\n")).unwrap();
    let o = egohafl(&["compare", d.join("a").to_str().unwrap(), d.join("b").to_str().unwrap(), "--json"]);
    let c: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|_| panic!("{}", text(&o)));
    assert_eq!(o.status.code(), Some(3), "{c}");
    assert_eq!((c["clips_both"].as_u64(), c["only_a"].as_u64(), c["only_b"].as_u64()), (Some(1), Some(0), Some(0)), "{c}");
    assert_eq!((c["refused_a"].as_u64(), c["refused_b"].as_u64()), (Some(1), Some(1)), "{c}");
    assert!(c["refused_a_rows"][0].as_str().unwrap().starts_with("EgoHaFL_train.csv:3"), "{c}");
    assert!(c["refused_b_rows"][0].as_str().unwrap().contains("does not run forwards"), "{c}");
    assert_eq!(c["identical"], false, "{c}");
    let t = text(&egohafl(&["compare", d.join("a").to_str().unwrap(), d.join("b").to_str().unwrap()]));
    assert!(t.contains("rows of A its reader refused") && t.trim_end().ends_with("different"), "{t}");
}

/// The captions of the round trips: a two-sentence row, a row whose end precedes its start (EgoHOD
/// keeps it; the window is 3 s from the start), and a clip on the video without hands.
const ROUND_TRIP_CAPTIONS: &str = "video_id,start_second,end_second,text\n\
    pexels,3.0,6.0,\"['C raises the hand.', 'C waves.']\"\n\
    pexels,7.0,6.5,C lowers the hand.\n\
    carphone,0.5,3.5,C talks on the phone.\n";

/// A config of the fixture's inputs with `clips` as the plan, into `out`, sharing the fixture's cache.
fn list_config(f: &Fixture, name: &str, clips: &str, out: &str) -> PathBuf {
    f.write(
        name,
        &format!(
            "[inputs]\nmanifest = \"manifest.csv\"\ndata_root = \"videos\"\nclips = {{ {clips} }}\nintrinsics = \"k.csv\"\n[reconstruct]\nmodel = \"hamer.onnx\"\n{}[place]\nrefine = false\n[output]\ndir = \"{out}\"\nwork_dir = \"out/.egohafl\"\n",
            crate::fixture::DETECT
        ),
    );
    f.path(name)
}

#[test]
fn lists_made_from_a_build_rebuild_its_clips() {
    let f = Fixture::new("");
    f.write("captions.csv", ROUND_TRIP_CAPTIONS);
    f.build();
    let out = f.out();
    let before = Fixture::shards(&out);
    // `ls` shows the annotated window, not the caption row's times.
    let ls = ok(&egohafl(&["ls", out.to_str().unwrap()]));
    assert!(ls.contains("\t7.000-10.000\t"), "{ls}");
    // The dataset's own data/ folder, as the Hub holds it, is the plan: the same clips, windows,
    // sentences and K, so the same bytes.
    std::fs::create_dir_all(f.path("release")).unwrap();
    ok(&Command::new("cp").args(["-r", out.join("data").to_str().unwrap(), f.path("release/data").to_str().unwrap()]).output().unwrap());
    let cfg = list_config(&f, "from-release.toml", "train = \"release/data\"", "rebuilt");
    let plan = ok(&egohafl(&["plan", cfg.to_str().unwrap()]));
    assert!(plan.contains("train: 3 clips"), "{plan}");
    ok(&egohafl(&["build", cfg.to_str().unwrap(), "--quiet"]));
    assert_eq!(Fixture::shards(&f.path("rebuilt")), before, "the release as the plan rebuilds the same shards");
    // The SFHand export's CSVs (SFHand's window: the end 1.5 frames later) plan the same windows.
    let exp = f.path("exp");
    ok(&egohafl(&["export", "--format", "sfhand", out.to_str().unwrap(), exp.to_str().unwrap(), "--mano", mano_npz().to_str().unwrap()]));
    let c = egohafl(&["compare", out.to_str().unwrap(), exp.to_str().unwrap(), "--json"]);
    let j: serde_json::Value = serde_json::from_slice(&c.stdout).unwrap_or_else(|_| panic!("{}", text(&c)));
    assert!(c.status.success() && j["identical"] == true && j["clips_both"] == 3, "the export's windows are the build's: {j}");
    let cfg = list_config(&f, "from-export.toml", "train = \"exp/EgoHaFL_train.csv\"", "from-export");
    ok(&egohafl(&["build", cfg.to_str().unwrap(), "--quiet"]));
    let c = egohafl(&["compare", out.to_str().unwrap(), f.path("from-export").to_str().unwrap(), "--json"]);
    let j: serde_json::Value = serde_json::from_slice(&c.stdout).unwrap();
    // The export keeps the window, not the caption row's own end (7.0-6.5 is 7.0-10.0 there): that
    // clip's `times` differ; every hand is the same.
    assert_eq!(j["clips_both"], 3, "{j}");
    assert_eq!(j["clip_fields"].as_object().unwrap().keys().collect::<Vec<_>>(), ["times"], "{j}");
    assert_eq!(j["clip_fields"]["times"]["uids"], serde_json::json!(["pexels_7.0"]), "{j}");
    assert_eq!(j["clips_hands_differ"], 0, "{j}");
    assert!(j["fields"].as_object().unwrap().values().all(|v| v["differing"] == 0), "{j}");
    assert_eq!(j["hands_a"], j["hands_matched"], "{j}");
}

#[test]
fn status_tells_what_a_caption_edit_changes_and_what_the_hub_lacks() {
    let f = Fixture::new("");
    // carphone in the test split: two splits, two shards.
    f.write("test.txt", "carphone\n");
    let config = std::fs::read_to_string(f.config()).unwrap().replace("[plan]\ntest_fraction = 0.0\n", "");
    f.write("build.toml", &config.replace("[inputs]\n", "[inputs]\ntest_list = \"test.txt\"\n"));
    f.build();
    let cfg = f.config();
    let j = status_json(&cfg, &[]);
    assert_eq!(j["dataset"]["recorded"], true, "{j}");
    assert_eq!(j["dataset"]["shards"], serde_json::json!([]), "{j}");
    let hub = Hub::start("xet", "0");
    let home = tempfile::tempdir().unwrap();
    ok(&upload_cmd(&hub, &f.out(), "lab/fresh", home.path()).output().unwrap());
    // One caption edited, one row added on a tracked video, carphone's row removed.
    f.write("captions.csv", "video_id,start_second,end_second,text\npexels,3.0,6.0,C lifts the hand.\npexels,6.0,9.0,C lowers the hand.\n");
    let j = status_json(&cfg, &["--hub", "lab/fresh", "--endpoint", &hub.endpoint()]);
    let d = &j["dataset"];
    assert_eq!(
        (d["changed"]["clips"].as_u64(), d["added"]["clips"].as_u64(), d["removed"]["clips"].as_u64()),
        (Some(1), Some(1), Some(1)),
        "{j}"
    );
    assert_eq!(d["changed"]["uids"], serde_json::json!(["pexels_3.0"]), "{j}");
    assert_eq!(d["shards"], serde_json::json!(["data/test-00000-of-00001.parquet", "data/train-00000-of-00001.parquet"]), "{j}");
    assert_eq!(j["hub"]["lacks"], serde_json::json!([]), "the Hub has what the folder holds now: {j}");
    let t = text(&egohafl(&["status", cfg.to_str().unwrap(), "--output", f.out().to_str().unwrap()]));
    assert!(t.contains("1 caption row(s) added, 1 changed, 1 removed since the last build: a build rewrites 2 shard(s)"), "{t}");
    // Only the caption edit: one shard and the card.
    f.write(
        "captions.csv",
        "video_id,start_second,end_second,text\npexels,3.0,6.0,C lifts the hand.\ncarphone,0.5,3.5,C talks on the phone.\n",
    );
    let j = status_json(&cfg, &[]);
    assert_eq!(j["dataset"]["shards"], serde_json::json!(["data/train-00000-of-00001.parquet"]), "{j}");
    let t = f.build();
    assert!(t.contains("1 written, 1 unchanged"), "{t}");
    let j = status_json(&cfg, &["--hub", "lab/fresh", "--endpoint", &hub.endpoint()]);
    assert_eq!(j["dataset"]["shards"], serde_json::json!([]), "fresh after the build: {j}");
    assert_eq!(j["hub"]["lacks"], serde_json::json!(["README.md", "data/train-00000-of-00001.parquet"]), "{j}");
    let t = ok(&upload_cmd(&hub, &f.out(), "lab/fresh", home.path()).output().unwrap());
    assert!(t.contains("2 uploaded, 1 unchanged, 0 deleted"), "{t}");
    let commits = hub.tree()["commits"].as_array().unwrap().clone();
    let last: Vec<String> =
        commits.last().unwrap()["ops"].as_array().unwrap().iter().filter_map(|o| o["path"].as_str().map(str::to_owned)).collect();
    assert_eq!(last, ["README.md", "data/train-00000-of-00001.parquet"], "{commits:?}");
    // A comment alone: no shard written, and the upload commits the card alone.
    let config = std::fs::read_to_string(&cfg).unwrap();
    f.write("build.toml", &format!("# a comment\n{config}"));
    assert!(f.build().contains("0 written, 2 unchanged"));
    let t = ok(&upload_cmd(&hub, &f.out(), "lab/fresh", home.path()).output().unwrap());
    assert!(t.contains("1 uploaded, 2 unchanged"), "{t}");
}
