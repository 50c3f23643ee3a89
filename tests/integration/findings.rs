//! The fault probe's smaller findings of issue 17, one test each (docs/operations.md keeps the table):
//! gc with one config keeps another's entries on a shared work directory, abandoned temporary records
//! of killed writes are removed, a refused `write` creates nothing, and no shard has 0 rows (a depth window no
//! hand can pass is said: `nothing_lost::the_depth_window_rejects_the_3d_and_keeps_the_hand`).

use crate::common::{egohafl, text};
use crate::fixture::Fixture;

/// Cache entries of both cached stages (`{key}.bin`; their records, `{key}.rec`, aside).
fn entries(f: &Fixture) -> usize {
    let bins = |s: &&str| {
        let dir = std::fs::read_dir(f.out().join(".egohafl/cache").join(s)).unwrap();
        dir.filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "bin")).count()
    };
    ["detect", "reconstruct"].iter().map(bins).sum()
}

#[test]
fn gc_with_one_config_keeps_the_entries_of_another_on_the_same_work_directory() {
    let f = Fixture::built("");
    let base = std::fs::read_to_string(f.config()).unwrap();
    f.write("other.toml", &base.replace("[detect]\n", "[detect]\nmin_presence = 0.6\n"));
    let other = |more: &[&str]| {
        let mut a = vec!["build", "--quiet"];
        let (c, out) = (f.path("other.toml"), f.out());
        a.extend([c.to_str().unwrap(), "--output", out.to_str().unwrap()]);
        a.extend(more);
        egohafl(&a)
    };
    let o = other(&[]);
    assert!(!o.status.success() && text(&o).contains("--force"), "another config at the same output is refused: {}", text(&o));
    let o = other(&["--force"]);
    assert!(o.status.success(), "{}", text(&o));
    let both = entries(&f);
    let o = egohafl(&["gc", f.config().to_str().unwrap(), "--output", f.out().to_str().unwrap()]);
    let t = text(&o);
    assert!(o.status.success() && t.contains("removed 0 cache entries") && t.contains("other.toml"), "{t}");
    assert_eq!(entries(&f), both, "the other config's entries stay");
    // Its own status is still fresh: nothing of its own was removed either.
    let o = egohafl(&["status", "--json", f.path("other.toml").to_str().unwrap(), "--output", f.out().to_str().unwrap()]);
    assert_eq!(crate::fixture::Status::of(&o).counts("detect"), (2, 0), "{}", text(&o));
}

#[test]
fn abandoned_records_of_killed_writes_are_removed_and_a_refused_write_creates_nothing() {
    let f = Fixture::built("");
    // What a write killed between writing and renaming a shard record leaves (pid 999999 is gone).
    let left = f.out().join(".egohafl/shards/.train-00000-of-00001.parquet.json.tmp-999999.0");
    std::fs::write(&left, "{").unwrap();
    f.build();
    assert!(!left.exists(), "the abandoned record is removed");
    let fresh = f.path("never-built");
    let o = egohafl(&["write", f.config().to_str().unwrap(), "--output", fresh.to_str().unwrap()]);
    assert!(!o.status.success() && text(&o).contains("no annotate shard"), "{}", text(&o));
    assert!(!fresh.join(".egohafl").exists(), "a refused write creates no work directory");
}

#[test]
fn no_shard_has_zero_rows() {
    // Three clips of two videos over four shards: two buckets at least are empty.
    let f = Fixture::new("[write]\nrows_per_shard = 1");
    f.write("captions.csv", &format!("{}pexels,6.0,9.0,C waves.\n", crate::fixture::CAPTIONS));
    f.build();
    let rows = crate::common::python(&[
        "-c",
        &format!(
        "import glob, pyarrow.parquet as pq\nprint(sorted(pq.ParquetFile(p).metadata.num_rows for p in glob.glob('{}/data/*.parquet')))",
        f.out().display()
    ),
    ]);
    assert!(!rows.contains("[0") && !rows.contains(" 0"), "a 0-row shard: {rows}");
    let n: Vec<u64> = rows.trim().trim_matches(['[', ']']).split(", ").map(|x| x.parse().unwrap()).collect();
    assert_eq!(n.iter().sum::<u64>(), 3, "every clip in some shard: {rows}");
}

/// `preview --video` refuses a video that cannot be the row's (another size, too short), naming both.
#[test]
fn preview_checks_the_video_against_the_row() {
    let f = Fixture::built("");
    let png = f.path("p.png");
    let carphone = f.path("videos/carphone.mp4");
    let o =
        egohafl(&["preview", f.out().to_str().unwrap(), "pexels_3.0", "-o", png.to_str().unwrap(), "--video", carphone.to_str().unwrap()]);
    let t = text(&o);
    assert!(!o.status.success() && t.contains("is not the video of clip `pexels_3.0`") && t.contains("176x144"), "{t}");
    assert!(!png.exists(), "nothing drawn");
    // The right video, cut before the clip's frames: refused for its length.
    let short = f.path("short.mp4");
    crate::common::ffmpeg(&["-i", f.path("videos/pexels.mp4").to_str().unwrap(), "-t", "2", "-c", "copy", short.to_str().unwrap()]);
    let o = egohafl(&["preview", f.out().to_str().unwrap(), "pexels_3.0", "-o", png.to_str().unwrap(), "--video", short.to_str().unwrap()]);
    assert!(!o.status.success() && text(&o).contains("the clip's last annotated frame is at"), "{}", text(&o));
    let o = egohafl(&[
        "preview",
        f.out().to_str().unwrap(),
        "pexels_3.0",
        "-o",
        png.to_str().unwrap(),
        "--video",
        f.path("videos/pexels.mp4").to_str().unwrap(),
    ]);
    assert!(o.status.success() && png.is_file(), "{}", text(&o));
}

/// A build with nothing usable exits 2 and names no failures.jsonl it did not write.
#[test]
fn an_empty_build_names_no_file_it_did_not_write() {
    let f = Fixture::new("");
    for v in ["pexels", "carphone"] {
        std::fs::remove_file(f.path(&format!("videos/{v}.mp4"))).unwrap();
    }
    let o = f.build_into(&f.out(), &[]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(2), "{t}");
    assert!(t.contains("nothing was written, so no failures.jsonl") && !t.contains("listed in"), "{t}");
    assert!(!f.out().join("failures.jsonl").exists());
}

/// The benches find their default inputs from any folder, and say what is missing and how to get it.
#[test]
fn bench_defaults_resolve_from_the_project_root() {
    let dir = tempfile::tempdir().unwrap();
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_egohafl"));
    let o = c.current_dir(dir.path()).args(["bench", "plan", "--rows", "20", "--videos", "2", "--work", "w"]).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_egohafl"));
    let o = c.current_dir(dir.path()).args(["bench", "long", "--source", "nowhere/clip.mp4", "--work", "w"]).output().unwrap();
    let t = text(&o);
    assert!(
        !o.status.success() && t.contains("nowhere/clip.mp4 is missing") && t.contains(".ci/setup.sh") && !t.contains("install it"),
        "{t}"
    );
}

/// A clip after a hole in the video's timestamps, whose block's pre-roll has no frame, is reported: its
/// hands (in view before the hole) cannot be acquired there, and the warning says how to track across it.
#[test]
fn a_block_whose_pre_roll_lies_in_a_hole_is_reported() {
    let f = Fixture::new("");
    let src = crate::common::pexels_12s();
    // Timestamps jump by 15 s after 5 s: 6-9 s of the clip plays at 21-24 s; the (default 5-s) block from
    // 20 s has its (default 1.5-s) pre-roll, 18.5-20 s, in the hole.
    crate::common::ffmpeg(&[
        "-i",
        src.to_str().unwrap(),
        "-vf",
        "setpts='if(gt(T,5),PTS+15/TB,PTS)'",
        "-vsync",
        "passthrough",
        "-c:v",
        "libx264",
        "-preset",
        "ultrafast",
        "-an",
        f.path("videos/pexels.mp4").to_str().unwrap(),
    ]);
    f.write("captions.csv", "video_id,start_second,end_second,text\npexels,21.0,24.0,C holds the hand.\ncarphone,0.5,3.5,C talks.\n");
    let t = f.build();
    assert!(t.contains("video pexels: the tracking block from 20.0 s has no decoded frame in its pre-roll (18.5 .. 20.0 s"), "{t}");
    assert!(!t.contains("video carphone: the tracking block"), "{t}");
    // Tracked across the hole (scope video), the hands are there and nothing is reported.
    let base = std::fs::read_to_string(f.config()).unwrap();
    f.write("build.toml", &base.replace("[detect]\n", "[detect]\nscope = \"video\"\n"));
    let t = f.build();
    assert!(!t.contains("has no decoded frame in its pre-roll"), "{t}");
    assert!(crate::common::last_counts(&f.out())["frames_with_hands"].as_u64().unwrap() > 0, "{t}");
}

/// gc with nothing to remove takes no lock and writes nothing, so it works where the work directory
/// cannot be written (here its lock file cannot be opened for writing: it is a folder).
#[test]
fn gc_with_nothing_to_remove_writes_nothing() {
    let f = Fixture::built("");
    let lock = f.out().join(".egohafl/lock");
    std::fs::remove_file(&lock).unwrap();
    std::fs::create_dir(&lock).unwrap();
    let o = egohafl(&["gc", f.config().to_str().unwrap(), "--output", f.out().to_str().unwrap()]);
    assert!(o.status.success() && text(&o).contains("removed 0 cache entries"), "{}", text(&o));
    std::fs::remove_dir(&lock).unwrap();
}

/// What status says would re-run is what the build re-runs: a unit whose track entry is gone has its
/// track and its hands computed again (status said "its track would re-run first" for reconstruct,
/// and the build then reused the hands).
#[test]
fn status_and_the_build_agree_on_a_lost_track() {
    let f = Fixture::built("");
    let det = f.out().join(".egohafl/cache/detect");
    let mut tracks: Vec<_> = std::fs::read_dir(&det).unwrap().map(|e| e.unwrap().path()).collect();
    tracks.sort();
    // Remove both tracks: pexels' (with hands) is among them.
    for t in &tracks {
        std::fs::remove_file(t).unwrap();
    }
    let s = f.status();
    assert!(s.has("reconstruct", "track_reruns", "its track re-runs, and its hands are reconstructed with it"), "{s}");
    assert_eq!(s.counts("reconstruct"), (0, 2), "{s}");
    assert!(s.has("detect", "entry_gone", "its cache entry is gone"), "a deleted track is gone, not new: {s}");
    f.build();
    assert_eq!(f.counters("reconstruct"), (16, 0), "the hands are reconstructed with the track, as status said");
    f.assert_equals_clean_build();
}

/// A build killed while it writes `last_run.json` leaves its temporary file; the next build removes
/// it, as it removes every temporary of a process that is gone anywhere in the work directory and
/// the output (the marker's included). A live process's temporary is never touched.
#[test]
fn a_kill_in_last_runs_write_leaves_nothing_the_next_build_keeps() {
    let f = Fixture::built("");
    let work = f.out().join(".egohafl");
    let o = f.build_into(&f.out(), &[("EGOHAFL_FAILPOINT", "last-run:abort")]);
    assert!(!o.status.success(), "the failpoint aborts: {}", text(&o));
    let temps = |dir: &std::path::Path| -> Vec<String> {
        std::fs::read_dir(dir)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains(".tmp-"))
            .collect()
    };
    let left = temps(&work);
    assert!(left.iter().any(|n| n.starts_with(".last_run.json.tmp-")), "the kill left its temporary: {left:?}");
    // Others of gone processes, beside a live one's (this test's own pid).
    let gone =
        [f.out().join("..egohafl-dataset.tmp-999999.0"), work.join(".clips.json.tmp-999999.3"), work.join("configs/.x.json.tmp-999999.0")];
    let live = work.join(format!(".last_build.json.tmp-{}.0", std::process::id()));
    for p in gone.iter().chain([&live]) {
        std::fs::write(p, "half").unwrap();
    }
    f.build();
    assert!(temps(&work) == [live.file_name().unwrap().to_string_lossy().into_owned()], "left: {:?}", temps(&work));
    assert!(gone.iter().all(|p| !p.exists()), "every abandoned temporary is removed");
}

/// A build that cannot start (its captions file missing, its model missing) creates no output folder
/// and no work directory where there was none; one that holds a cache keeps it.
#[test]
fn a_build_that_cannot_start_leaves_no_folder_behind() {
    let f = Fixture::new("");
    let cfg = std::fs::read_to_string(f.config()).unwrap();
    for (what, broken) in
        [("captions", cfg.replace("captions.csv", "no-such-captions.csv")), ("model", cfg.replace("hamer.onnx", "no-such.onnx"))]
    {
        f.write("broken.toml", &broken);
        let out = f.path(&format!("never-{what}"));
        let o = egohafl(&["build", f.path("broken.toml").to_str().unwrap(), "--output", out.to_str().unwrap(), "--quiet"]);
        assert!(!o.status.success(), "{what}: {}", text(&o));
        assert!(!out.exists(), "{what}: the refused build left {}", out.display());
    }
    // An output with a cache: a failed start keeps everything.
    f.build();
    let o = egohafl(&["build", f.path("broken.toml").to_str().unwrap(), "--output", f.out().to_str().unwrap(), "--quiet", "--force"]);
    assert!(!o.status.success());
    assert!(f.out().join(".egohafl/cache").is_dir() && f.out().join("README.md").is_file());
}
