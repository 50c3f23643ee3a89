//! Cache entries that prove what they are (issue 17): an entry holds its own key and is refused in
//! another's place; a video changed anywhere is a new video (sampled ranges), and `--verify` hashes whole
//! files for a change between them; `gc --dry-run` removes nothing.

use crate::common::{egohafl, ffmpeg, text, video};
use crate::fixture::Fixture;
use std::path::{Path, PathBuf};

/// A stage's cache entries (`{key}.bin`; each has its record, `{key}.rec`, beside it).
fn entries(f: &Fixture, stage: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(f.out().join(".egohafl/cache").join(stage))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "bin"))
        .collect();
    v.sort();
    v
}

fn swap(a: &Path, b: &Path) {
    let (x, y) = (std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
    std::fs::write(a, y).unwrap();
    std::fs::write(b, x).unwrap();
}

/// Overwrites `len` bytes at `at` and gives the file back its modification time.
fn overwrite_keeping_mtime(p: &Path, at: usize, len: usize) {
    let mtime = std::fs::metadata(p).unwrap().modified().unwrap();
    let mut b = std::fs::read(p).unwrap();
    for (i, x) in b[at..at + len].iter_mut().enumerate() {
        *x = x.wrapping_add(1 + (i % 7) as u8);
    }
    std::fs::write(p, &b).unwrap();
    std::fs::File::options().write(true).open(p).unwrap().set_modified(mtime).unwrap();
}

#[test]
fn swapped_cache_entries_are_refused_and_recomputed() {
    let f = Fixture::built("");
    let det = entries(&f, "detect");
    assert_eq!(det.len(), 2, "one track per video: {det:?}");
    swap(&det[0], &det[1]);
    let rec = entries(&f, "reconstruct");
    if rec.len() == 2 {
        swap(&rec[0], &rec[1]);
    }
    // The records show each entry is not the size written under its key; `--verify` loads them and
    // says what they are.
    let s = f.status();
    assert!(s.counts("detect") == (0, 2) && s.has("detect", "entry_damaged", "not the"), "{s}");
    let v = f.status_with(&["--verify"]);
    assert!(v.counts("detect") == (0, 2) && v.has("detect", "entry_damaged", "moved or swapped"), "{v}");
    let t = f.build();
    assert_eq!(f.counters("detect").0, 2, "both tracks computed again:\n{t}");
    assert!(t.contains("moved or swapped") && t.contains("recomputed"), "{t}");
    f.assert_equals_clean_build();
}

#[test]
fn a_video_changed_anywhere_is_a_new_video_and_verify_hashes_whole_files() {
    let f = Fixture::new("");
    // A 30-s pexels at a high rate (far over the 256 KiB the identity samples).
    let big = f.path("videos/pexels.mp4");
    let src = video("WolfgangLanger_Pexels.mp4");
    ffmpeg(&[
        "-stream_loop",
        "1",
        "-i",
        src.to_str().unwrap(),
        "-t",
        "30",
        "-c:v",
        "libx264",
        "-preset",
        "ultrafast",
        "-crf",
        "12",
        "-g",
        "30",
        "-an",
        big.to_str().unwrap(),
    ]);
    let len = std::fs::metadata(&big).unwrap().len() as usize;
    assert!(len > 8 << 20 && len < 24 << 20, "{len} bytes: a 400 kB change must span a gap between ranges");
    f.build();
    // 400 kB changed in the middle, size and mtime kept: a new identity, the video tracked again.
    overwrite_keeping_mtime(&big, len / 2, 400_000);
    let s = f.status();
    assert!(s.has("detect", "changed", "changed: video"), "{s}");
    assert!(s.has("reconstruct", "track_reruns", "its track re-runs"), "not 'not tracked yet': {s}");
    f.build();
    // Pexels' two units (5-s blocks 0-5 and 5-10 s: the 30-s copy is sparsely captioned, so `auto` cuts
    // it in blocks) are tracked again.
    assert_eq!(f.counters("detect").0, 2, "the changed video tracked again");
    f.assert_equals_clean_build();
    // A few bytes between two sampled ranges: the sampled identity holds, `--verify` sees it.
    let last = len - (4 << 10);
    let gap = last / 63 * 32 - 16_000; // ranges are 4 KiB at multiples of last / 63
    overwrite_keeping_mtime(&big, gap, 64);
    assert_eq!(f.status().counts("detect"), (2, 0), "the sampled identity cannot see this change");
    let v = f.status_with(&["--verify"]);
    assert!(v.0["verified"]["changed"] == serde_json::json!(["pexels"]) && v.has("detect", "content_changed", "video content"), "{v}");
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_egohafl"));
    let o = c.args(["build", f.config().to_str().unwrap(), "--output", f.out().to_str().unwrap(), "--quiet", "--verify"]).output().unwrap();
    assert!(o.status.success() && text(&o).contains("video pexels: its file is not the one"), "{}", text(&o));
    assert_eq!(f.counters("detect").0, 2, "build --verify re-ran the changed video's two units");
    f.assert_equals_clean_build();
    let v = f.status_with(&["--verify"]);
    assert!(v.0["verified"] == serde_json::json!({ "changed": [], "unverified": 0 }), "{v}");
}

#[test]
fn gc_dry_run_removes_nothing() {
    let f = Fixture::built("");
    // Every entry of this build is of the old settings once they change: exactly what gc removes.
    let old = entries(&f, "detect").len() + entries(&f, "reconstruct").len();
    let base = std::fs::read_to_string(f.config()).unwrap();
    f.write("build.toml", &base.replace("[detect]\n", "[detect]\nmin_presence = 0.6\n"));
    f.build();
    let before = entries(&f, "detect").len() + entries(&f, "reconstruct").len();
    let (cfg, out) = (f.config(), f.out());
    let gc = |dry: bool| {
        let mut a = vec!["gc", cfg.to_str().unwrap(), "--output", out.to_str().unwrap()];
        if dry {
            a.push("--dry-run");
        }
        let o = egohafl(&a);
        assert!(o.status.success(), "{}", text(&o));
        text(&o)
    };
    let t = gc(true);
    assert!(old >= 3 && t.contains(&format!("would remove {old} cache entries")), "the {old} entries of the old settings: {t}");
    assert_eq!(entries(&f, "detect").len() + entries(&f, "reconstruct").len(), before, "a dry run removed something");
    assert!(gc(false).contains(&format!("removed {old} cache entries")));
    assert_eq!(entries(&f, "detect").len() + entries(&f, "reconstruct").len(), before - old);
}

/// The videos' disk unmounted (the folder moved away), then a manifest row's file gone: `gc` keeps the
/// entries of every video the config lists but cannot read now, naming them, and removes them only with
/// `--forget-unreadable`; the videos back, a rebuild runs no model.
#[test]
fn gc_keeps_the_entries_of_videos_it_cannot_read_now() {
    let f = Fixture::built("");
    let all = entries(&f, "detect").len() + entries(&f, "reconstruct").len();
    let (cfg, out) = (f.config(), f.out());
    let gc = |more: &[&str]| {
        let mut a = vec!["gc", cfg.to_str().unwrap(), "--output", out.to_str().unwrap()];
        a.extend(more);
        let o = egohafl(&a);
        assert!(o.status.success(), "{}", text(&o));
        text(&o)
    };
    std::fs::rename(f.path("videos"), f.path("videos.away")).unwrap();
    let t = gc(&["--dry-run"]);
    assert!(t.contains("would remove 0 cache entries"), "{t}");
    assert!(t.contains(&format!("2 videos not readable now (carphone, pexels): their {all} entries are kept")), "{t}");
    assert!(gc(&[]).contains("removed 0 cache entries"));
    // status says the same of them, in text and JSON, and judges nothing it cannot read.
    let o = egohafl(&["status", cfg.to_str().unwrap(), "--output", out.to_str().unwrap(), "--json"]);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|_| panic!("{}", text(&o)));
    assert_eq!(j["unreadable"], serde_json::json!(["carphone", "pexels"]), "{j}");
    let t = text(&egohafl(&["status", cfg.to_str().unwrap(), "--output", out.to_str().unwrap()]));
    assert!(t.contains("2 videos cannot be read now (carphone, pexels): not judged"), "{t}");
    assert_eq!(entries(&f, "detect").len() + entries(&f, "reconstruct").len(), all, "nothing removed");
    std::fs::rename(f.path("videos.away"), f.path("videos")).unwrap();
    f.build();
    assert_eq!(f.counters("detect"), (0, crate::fixture::BLOCKS), "no detector ran");
    assert_eq!(f.counters("reconstruct").0, 0, "no HaMeR ran");
    // One file gone (a manifest row whose video was deleted): its entries stay until told.
    let carphone = entries(&f, "detect").len() + entries(&f, "reconstruct").len();
    std::fs::remove_file(f.path("videos/carphone.mp4")).unwrap();
    let t = gc(&[]);
    assert!(t.contains("1 video not readable now (carphone)") && t.contains("removed 0 cache entries"), "{t}");
    let t = gc(&["--forget-unreadable"]);
    assert!(t.contains("removed 2 cache entries"), "carphone's track and reconstruction: {t}");
    assert_eq!(entries(&f, "detect").len() + entries(&f, "reconstruct").len(), carphone - 2);
}

/// One video that cannot be read now (its file replaced by bytes that are not a video) is one verdict,
/// `unreadable_video`, made once by the plan, everywhere: the build reports, counts and skips it and
/// keeps its entries; `status` names it and judges nothing of it; `gc` keeps its entries; an annotate
/// shard carries it as its problem into `write`, whose check of the shard's marker holds while the
/// video stays unreadable. Back as it was, `write` sees the plan changed, and a rebuild runs no model.
#[test]
fn an_unreadable_video_is_one_verdict_everywhere() {
    let f = Fixture::built("");
    let all = entries(&f, "detect").len() + entries(&f, "reconstruct").len();
    let (cfg, out) = (f.config().display().to_string(), f.out().display().to_string());
    let run = |args: &[&str]| {
        let mut a = vec![args[0], cfg.as_str(), "--output", out.as_str()];
        a.extend(&args[1..]);
        egohafl(&a)
    };
    let video = f.path("videos/carphone.mp4");
    let (original, mtime) = (std::fs::read(&video).unwrap(), std::fs::metadata(&video).unwrap().modified().unwrap());
    std::fs::write(&video, b"this is not a video any more").unwrap();
    let unreadable = |t: &str| t.contains("unreadable_video") && t.contains("video carphone");

    let t = f.build();
    let failures = std::fs::read_to_string(f.out().join("failures.jsonl")).unwrap();
    assert!(unreadable(&failures), "the build reports it: {failures}\n{t}");
    assert_eq!(entries(&f, "detect").len() + entries(&f, "reconstruct").len(), all, "its entries are kept");
    let o = run(&["status", "--json"]);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|_| panic!("{}", text(&o)));
    assert_eq!(j["unreadable"], serde_json::json!(["carphone"]), "{j}");
    assert!(j["videos"].as_array().unwrap().iter().all(|e| e["video"] != "carphone"), "not judged: {j}");
    let t = text(&run(&["gc", "--dry-run"]));
    assert!(t.contains("1 video not readable now (carphone)") && t.contains("would remove 0 cache entries"), "{t}");

    let o = run(&["annotate", "--shard", "0", "--of", "1"]);
    assert!(o.status.success() && unreadable(&text(&o)), "the shard's problem: {}", text(&o));
    let o = run(&["write", "--of", "1"]);
    assert!(o.status.success(), "the marker holds while the video stays unreadable: {}", text(&o));
    let failures = std::fs::read_to_string(f.out().join("failures.jsonl")).unwrap();
    assert!(unreadable(&failures), "write carries the shard's problem: {failures}");

    // Back as it was (its bytes and mtime: a disk mounted again).
    std::fs::write(&video, original).unwrap();
    std::fs::File::options().write(true).open(&video).unwrap().set_modified(mtime).unwrap();
    let o = run(&["write", "--of", "1"]);
    assert!(!o.status.success() && text(&o).contains("were run for another plan"), "{}", text(&o));
    f.build();
    assert_eq!(f.counters("detect"), (0, crate::fixture::BLOCKS), "no detector ran");
    assert_eq!(f.counters("reconstruct").0, 0, "no HaMeR ran");
}

/// `gc` with one config while an annotate task of another runs on the same work directory: gc is
/// refused while the task runs (its new entries are in no record yet), naming it, and never removes
/// what the task wrote; the task's `write` then finds every result.
#[test]
fn gc_never_removes_what_a_running_annotate_task_writes() {
    let f = Fixture::built("");
    let base = std::fs::read_to_string(f.config()).unwrap();
    f.write("other.toml", &base.replace("[detect]\n", "[detect]\nmin_presence = 0.6\n"));
    let (other, out) = (f.path("other.toml"), f.out());
    let mut task = std::process::Command::new(env!("CARGO_BIN_EXE_egohafl"))
        .args(["annotate", other.to_str().unwrap(), "--output", out.to_str().unwrap(), "--shard", "0", "--of", "1"])
        .args(["--force", "--threads", "1"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let (mut refused, mut ran) = (0, 0);
    loop {
        let running = task.try_wait().unwrap().is_none();
        let o = egohafl(&["gc", f.config().to_str().unwrap(), "--output", out.to_str().unwrap()]);
        let t = text(&o);
        if o.status.success() {
            ran += 1;
        } else {
            assert!(t.contains("annotate task 0 of 1 (pid") && t.contains("run gc once they have ended"), "{t}");
            refused += 1;
        }
        if !running {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
    let status = task.wait().unwrap();
    assert!(status.success(), "the annotate task");
    assert!(refused > 0 && ran > 0, "gc ran {ran} times, was refused {refused} times: the loop did not overlap the task");
    let o = egohafl(&["write", other.to_str().unwrap(), "--output", out.to_str().unwrap(), "--force"]);
    assert!(o.status.success(), "the task's results are all there: {}", text(&o));
}
