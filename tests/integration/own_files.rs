//! Issue #11, items 2-4 and 7: egohafl never destroys what it did not write, bare file names work, the
//! card goes through a YAML serializer (awkward names load in `datasets` and `huggingface_hub`), nothing
//! private is published, and messages say each thing once.

use crate::common::{egohafl, python, sample, text};
use crate::fixture::Fixture;
use std::path::Path;

#[test]
fn build_refuses_a_folder_with_a_users_readme_or_data() {
    for own in ["README.md", "data/notes.txt"] {
        let f = Fixture::new("");
        let mine = f.out().join(own);
        std::fs::create_dir_all(mine.parent().unwrap()).unwrap();
        std::fs::write(&mine, "my own file").unwrap();
        let o = f.build_into(&f.out(), &[]);
        let t = text(&o);
        assert_eq!(o.status.code(), Some(1), "{own}: {t}");
        assert!(t.contains("was not written by egohafl") && t.contains(".egohafl-dataset"), "{own}: {t}");
        assert_eq!(std::fs::read_to_string(&mine).unwrap(), "my own file", "{own} untouched");
        assert!(!f.out().join(".egohafl").exists(), "{own}: refused before any work");
    }
    // A folder egohafl wrote is rebuilt as usual.
    let f = Fixture::built("");
    assert!(f.out().join(".egohafl-dataset").is_file());
    f.build();
}

/// Only the marker claims a folder: a README.md that merely says "Built with egohafl" leaves the folder
/// the user's. An export folder is never a build's output (the next export would replace the dataset);
/// `export --force` never takes a file or the current folder, and leaves no temporary export behind.
#[test]
fn folders_are_claimed_by_the_marker_only_and_exports_stay_exports() {
    let f = Fixture::new("");
    std::fs::create_dir_all(f.out()).unwrap();
    let readme = "# Notes\n\nBuilt with egohafl, then edited by hand.\n";
    std::fs::write(f.out().join("README.md"), readme).unwrap();
    std::fs::write(f.out().join("sources.json"), "{}").unwrap();
    let o = f.build_into(&f.out(), &[]);
    assert!(!o.status.success() && text(&o).contains("was not written by egohafl"), "{}", text(&o));
    assert_eq!(std::fs::read_to_string(f.out().join("README.md")).unwrap(), readme);
    assert_eq!(std::fs::read_to_string(f.out().join("sources.json")).unwrap(), "{}");
    std::fs::remove_dir_all(f.out()).unwrap();
    f.build();
    let mano = crate::common::mano_npz();
    let export = f.path("export");
    let run = |args: &[&str]| egohafl(args);
    let (ds, ex, m) = (f.out(), export.clone(), mano.clone());
    let o = run(&["export", ds.to_str().unwrap(), ex.to_str().unwrap(), "--mano", m.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    // A build into the export folder is refused before any work, and leaves it as it was.
    let before: Vec<_> = std::fs::read_dir(&export).unwrap().map(|e| e.unwrap().file_name()).collect();
    let o = f.build_into(&export, &[]);
    assert!(!o.status.success() && text(&o).contains("is an egohafl export"), "{}", text(&o));
    let after: Vec<_> = std::fs::read_dir(&export).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(before, after, "nothing created in the export folder");
    // --force onto a user's file: refused, the file kept under its own name.
    let file = f.path("notes.txt");
    std::fs::write(&file, "mine").unwrap();
    let o = run(&["export", ds.to_str().unwrap(), file.to_str().unwrap(), "--mano", m.to_str().unwrap(), "--force"]);
    assert!(!o.status.success() && text(&o).contains("is a file, not a folder"), "{}", text(&o));
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "mine");
    // Into the current folder: refused up front, nothing left behind.
    let here = f.path("here");
    std::fs::create_dir_all(&here).unwrap();
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_egohafl"));
    let o = c.current_dir(&here).args(["export", ds.to_str().unwrap(), ".", "--mano", m.to_str().unwrap(), "--force"]).output().unwrap();
    assert!(!o.status.success() && text(&o).contains("is the current folder"), "{}", text(&o));
    let temps: Vec<_> = std::fs::read_dir(f.dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp-"))
        .collect();
    assert!(temps.is_empty(), "temporary exports left: {temps:?}");
}

#[test]
fn bare_file_names_work_for_preview_and_export() {
    let s = sample();
    let dir = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_egohafl")).args(args).current_dir(dir.path()).output().unwrap();
        let t = text(&o);
        assert!(o.status.success(), "{args:?}: {t}");
        t
    };
    run(&["preview", s.out.to_str().unwrap(), "WolfgangLanger_Pexels_3.0", "-o", "clip.png"]);
    assert!(dir.path().join("clip.png").is_file());
    let f = Fixture::built("");
    let mano = crate::common::mano_npz();
    let ds = f.out();
    run(&["export", ds.to_str().unwrap(), "out", "--mano", mano.to_str().unwrap()]);
    assert!(dir.path().join("out/EgoHaFL_train.csv").is_file());
    run(&["export", ds.to_str().unwrap(), "out", "--mano", mano.to_str().unwrap()]);
    // an earlier export is replaced
}

fn card_and_load(out: &Path) -> String {
    python(&[
        "-c",
        &format!(
            "import datasets, json\n\
             from huggingface_hub import DatasetCard\n\
             card = DatasetCard.load('{0}/README.md', repo_type='dataset')\n\
             d = datasets.load_dataset('{0}')\n\
             print(json.dumps([card.data.pretty_name, card.data.license, card.data.to_dict().get('license_link'), sorted(card.data.tags), d['train'].num_rows]))",
            out.display()
        ),
    ])
}

#[test]
fn awkward_names_round_trip_through_the_card() {
    let name = "EgoHaFL: sample #2 \"quoted\" 'single' — ünïcödé [x] {y} & *z*";
    let f = Fixture::built(&format!("[output]\nname = {}\n", serde_json::to_string(name).unwrap()));
    let got: serde_json::Value = serde_json::from_str(&card_and_load(&f.out())).unwrap();
    assert_eq!(got[0], name);
    assert_eq!(got[1], "unknown", "not Ego4D's videos, no licence configured: {got}");
    let tags: Vec<&str> = got[3].as_array().unwrap().iter().map(|t| t.as_str().unwrap()).collect();
    assert!(tags.contains(&"mano") && tags.contains(&"3d-hand-pose"), "hamer mode tags: {tags:?}");
    assert_eq!(got[4], 2);
    // A world-landmarks build is not tagged `mano`; its card describes the columns itself.
    let s = sample();
    let got: serde_json::Value = serde_json::from_str(&card_and_load(&s.out)).unwrap();
    assert!(!got[3].as_array().unwrap().iter().any(|t| t == "mano"), "{got}");
    let card = std::fs::read_to_string(s.out.join("README.md")).unwrap();
    for needle in ["## Columns", "`camera_t`", "metres in the camera frame", "`rejection`", "annotation frame"] {
        assert!(card.contains(needle), "the card says {needle}");
    }
}

/// Every published file (what `upload` sends: the card and the shards) is free of the build's absolute
/// paths, even with a config written with absolute paths.
#[test]
fn nothing_private_is_published() {
    let f = Fixture::built("");
    let abs = f.dir.path().canonicalize().unwrap();
    let cfg = std::fs::read_to_string(f.config()).unwrap();
    let cfg = cfg
        .replace("\"manifest.csv\"", &format!("\"{}/manifest.csv\"", abs.display()))
        .replace("\"videos\"", &format!("\"{}/videos\"", abs.display()))
        .replace("\"captions.csv\"", "\"/elsewhere/../captions-link.csv\"".replace("/elsewhere/..", &abs.display().to_string()).as_str());
    f.write("build.toml", &cfg);
    std::fs::copy(f.path("captions.csv"), f.path("captions-link.csv")).unwrap();
    f.build();
    let mut published = vec![f.out().join("README.md")];
    published.extend(crate::common::shard_files(&f.out()));
    let needle = abs.display().to_string();
    for p in &published {
        let bytes = std::fs::read(p).unwrap();
        let hit = bytes.windows(needle.len()).any(|w| w == needle.as_bytes());
        assert!(!hit, "{} holds the build's path {needle}", p.display());
    }
    let card = std::fs::read_to_string(f.out().join("README.md")).unwrap();
    assert!(card.contains("manifest = \"manifest.csv\""), "paths inside the config's folder are made relative:\n{card}");
}

#[test]
fn messages_say_each_thing_once() {
    let o = egohafl(&["build", "/nonexistent/config.toml"]);
    let t = text(&o);
    assert_eq!(t.matches("No such file or directory").count(), 1, "{t}");
    let dir = tempfile::tempdir().unwrap();
    let c = dir.path().join("c.toml");
    std::fs::write(&c, "[inputs]\nvideos_dir = 'v'\ncaptions = 'c.csv'\n[detect]\nscop = 'video'\n").unwrap();
    let t = text(&egohafl(&["build", c.to_str().unwrap()]));
    assert_eq!(t.matches("unknown field `scop`").count(), 1, "{t}");
    // A no-op rebuild says its shards are unchanged, not written.
    let f = Fixture::built("");
    let t = f.build();
    assert!(t.contains("shards: 0 written, 1 unchanged") && !t.contains("  wrote "), "{t}");
    assert!(t.contains("unchanged data/train-"), "{t}");
}
