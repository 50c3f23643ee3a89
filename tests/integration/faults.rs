//! The fault suite: each scenario asserts a clear message or a counted skip, and that nothing already
//! produced is lost or corrupted. Crashes are real SIGKILLs at named points of the build (a failpoint
//! pauses there until the test acts), followed by a rerun that must equal a clean build byte for byte.
//! docs/operations.md lists every scenario and what the user sees.

use crate::common::{python, text, video};
use crate::fixture::{Fixture, BLOCKS, CAPTIONS};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn failures(f: &Fixture) -> String {
    std::fs::read_to_string(f.out().join("failures.jsonl")).unwrap_or_default()
}

fn has_failure(f: &Fixture, reason: &str, subject: &str) {
    let s = failures(f);
    assert!(
        s.lines().any(|l| l.contains(&format!("\"reason\":\"{reason}\"")) && l.contains(subject)),
        "no {reason} about {subject} in:\n{s}"
    );
}

/// Starts a build paused at `point`; returns it once it is waiting there, with its marker file.
fn start_paused(f: &Fixture, point: &str) -> (Child, std::path::PathBuf) {
    let marker = f.path(&format!("paused-{point}"));
    let child = Command::new(env!("CARGO_BIN_EXE_egohafl"))
        .args(["build", f.config().to_str().unwrap(), "--output", f.out().to_str().unwrap(), "--quiet", "--threads", "2"])
        .env("EGOHAFL_FAILPOINT", format!("{point}:pause={}", marker.display()))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while !marker.exists() {
        assert!(t.elapsed() < Duration::from_secs(120), "the build never reached {point}");
        std::thread::sleep(Duration::from_millis(20));
    }
    (child, marker)
}

fn kill(mut c: Child) {
    c.kill().unwrap(); // SIGKILL
    c.wait().unwrap();
}

/// Every visible Parquet file reads whole; no temporary file looks like a shard.
fn assert_no_half_files(out: &Path) {
    let Ok(rd) = std::fs::read_dir(out.join("data")) else { return };
    for e in rd.flatten() {
        let name = e.file_name().into_string().unwrap();
        if name.starts_with('.') {
            continue; // temporary names are hidden from readers and globs
        }
        assert!(name.ends_with(".parquet"), "{name}");
        python(&["-c", &format!("import pyarrow.parquet as pq; pq.read_table('{}')", e.path().display())]);
    }
}

/// Every egohafl temporary name (`.NAME.tmp-PID[.N]`) under `dir`, the work directory included.
fn temporaries(dir: &Path) -> Vec<String> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.contains(".tmp-") {
            v.push(e.path().display().to_string());
        }
        if e.path().is_dir() {
            v.extend(temporaries(&e.path()));
        }
    }
    v
}

/// Runs `script` in a private mount namespace with a tmpfs of `kib` KiB at `$M` (a real full disk:
/// ENOSPC, not a file-size limit), `$E` the egohafl binary; returns its output. The tmpfs goes with
/// the namespace, so the script itself reports what it left.
fn on_small_tmpfs(kib: u64, script: &str) -> String {
    let m = tempfile::tempdir().unwrap();
    let full = format!("set -u; mount -t tmpfs -o size={kib}k tmpfs \"$M\" || exit 99; {script}");
    let o = std::process::Command::new("unshare")
        .args(["-Urm", "bash", "-c", &full])
        .env("M", m.path())
        .env("E", env!("CARGO_BIN_EXE_egohafl"))
        .output()
        .unwrap();
    assert_ne!(o.status.code(), Some(99), "could not mount a tmpfs in a user namespace: {}", text(&o));
    text(&o)
}

/// A fresh build on a full disk fails, and leaves no temporary file (a 0-byte cache entry, say) that
/// later builds would keep; a rebuild that runs out of room leaves the previous dataset whole, card
/// included (it reads, and `upload` takes it as far as the Hub).
#[test]
fn a_full_tmpfs_leaves_the_previous_dataset_whole_and_no_temporary_file() {
    let f = Fixture::new("");
    let cfg = f.config();
    let t = on_small_tmpfs(
        60,
        &format!("\"$E\" build {} -o \"$M/out\" --quiet; echo \"EXIT=$?\"; echo TEMPS; find \"$M\" -name '*.tmp-*'; echo END; test -e \"$M/out/README.md\" && echo CARD", cfg.display()),
    );
    assert!(t.contains("EXIT=1"), "{t}");
    assert!(t.contains("TEMPS\nEND"), "temporary files left: {t}");
    assert!(!t.contains("CARD"), "{t}");
    // A rebuild with changed intrinsics, on the copy of a finished build with 4 KB left.
    f.build();
    let card = egohafl::detect::sha256_hex(&std::fs::read(f.out().join("README.md")).unwrap());
    f.write("k.csv", &crate::fixture::INTRINSICS.replace("770,770", "650,650"));
    let size_kib = crate::common::python(&[
        "-c",
        &format!(
            "import os\nprint(sum(os.path.getsize(os.path.join(d, n)) for d, _, fs in os.walk('{}') for n in fs) // 1024)",
            f.out().display()
        ),
    ]);
    let kib = size_kib.trim().parse::<u64>().unwrap() * 2 + 512;
    let t = on_small_tmpfs(
        kib,
        &format!(
            "cp -a {out} \"$M/out\" || exit 98; free=$(( $(stat -f -c '%a*%S' \"$M\") - 4096 )); head -c $free /dev/zero > \"$M/fill\"; \
             \"$E\" build {cfg} -o \"$M/out\" --quiet; echo \"EXIT=$?\"; echo TEMPS; find \"$M\" -name '*.tmp-*'; echo END; \
             echo \"CARD=$(sha256sum < \"$M/out/README.md\" | cut -c1-64)\"; rm \"$M/fill\"; \"$E\" compare \"$M/out\" \"$M/out\" > /dev/null; echo \"READS=$?\"; \
             HF_TOKEN=hf_tmpfs_test_token HF_HOME=\"$M/hf\" \"$E\" upload \"$M/out\" --repo lab/tmpfs --endpoint http://127.0.0.1:9 2>&1 | sed 's/^/UPLOAD: /'",
            out = f.out().display(),
            cfg = cfg.display()
        ),
    );
    assert!(t.contains("EXIT=1"), "{t}");
    assert!(t.contains("TEMPS\nEND"), "temporary files left: {t}");
    assert!(t.contains(&format!("CARD={card}")), "the old card survives: {t}");
    assert!(t.contains("READS=0"), "{t}");
    // Uploadable: `upload` takes it (every shard read back, the card there) and stops only at the Hub,
    // which this test does not run.
    assert!(t.contains("UPLOAD: error: the Hub (http://127.0.0.1:9") && !t.contains("not a complete dataset"), "{t}");
    f.build();
    f.assert_equals_clean_build();
}

/// An export that runs out of room (onto a small tmpfs) fails, leaves the export it was replacing whole
/// and no temporary folder or file beside it.
#[test]
fn an_export_that_runs_out_of_room_leaves_the_previous_export_and_no_temporary_folder() {
    let f = Fixture::built("");
    let mano = crate::common::mano_npz();
    let first = f.path("first");
    let o = crate::common::egohafl(&["export", f.out().to_str().unwrap(), first.to_str().unwrap(), "--mano", mano.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let size_kib = crate::common::python(&[
        "-c",
        &format!(
            "import os\nprint(sum(os.path.getsize(os.path.join(d, n)) for d, _, fs in os.walk('{}') for n in fs) // 1024)",
            first.display()
        ),
    ]);
    let kib = size_kib.trim().parse::<u64>().unwrap() + 256;
    let t = on_small_tmpfs(
        kib,
        &format!(
            "cp -a {first} \"$M/sfhand\" || exit 98; before=$(cd \"$M/sfhand\" && find . -type f -exec sha256sum {{}} + | sort | sha256sum); \
             \"$E\" export {ds} \"$M/sfhand\" --mano {mano} --videos; echo \"EXIT=$?\"; echo LEFT; find \"$M\" -mindepth 1 \\( -name '*.tmp*' -o -name '*.old-*' \\); echo END; \
             after=$(cd \"$M/sfhand\" && find . -type f -exec sha256sum {{}} + | sort | sha256sum); test \"$before\" = \"$after\" && echo SAME",
            first = first.display(),
            ds = f.out().display(),
            mano = mano.display()
        ),
    );
    assert!(t.contains("EXIT=1"), "{t}");
    assert!(t.contains("LEFT\nEND"), "temporary files left: {t}");
    assert!(t.contains("SAME"), "the previous export changed: {t}");
}

fn sigkill_then_resume(point: &str) {
    let f = Fixture::new("");
    let (child, _marker) = start_paused(&f, point);
    kill(child);
    assert!(!f.out().join("README.md").exists(), "a killed build must not look complete");
    assert_no_half_files(&f.out());
    f.build();
    f.assert_equals_clean_build();
}

#[test]
fn sigkill_during_decode_resumes_to_the_same_bytes() {
    sigkill_then_resume("decode");
}

#[test]
fn sigkill_during_inference_resumes_to_the_same_bytes() {
    sigkill_then_resume("inference");
}

/// A SIGKILL after a video's tracks are stored and before its whole-file sha256 is recorded: the
/// resumed build records it (it is missing for that content), so `sources.json` is a clean build's,
/// `status --verify` finds every record, and a damaged index is mended the same way.
#[test]
fn sigkill_between_a_track_and_its_whole_file_hash_resumes_to_the_same_bytes() {
    let f = Fixture::new("");
    let (child, _marker) = start_paused(&f, "content");
    kill(child);
    f.build();
    f.assert_equals_clean_build();
    let hashed = |f: &Fixture| -> usize {
        let s: serde_json::Value = serde_json::from_slice(&std::fs::read(f.out().join("sources.json")).unwrap()).unwrap();
        s.as_object().unwrap().values().filter(|v| v["sha256"].as_str().is_some_and(|h| h.len() == 64)).count()
    };
    let videos = hashed(&f);
    assert!(videos >= 2, "every video's whole-file sha256 in sources.json: {videos}");
    let o = crate::common::egohafl(&["status", f.config().to_str().unwrap(), "--output", f.out().to_str().unwrap(), "--verify"]);
    assert!(text(&o).contains("0 without a whole-file record"), "{}", text(&o));
    // The index damaged (every record gone): the next build records each hash again.
    for e in std::fs::read_dir(f.out().join(".egohafl/index")).unwrap().flatten() {
        std::fs::write(e.path(), "{").unwrap();
    }
    f.build();
    assert_eq!(hashed(&f), videos, "a damaged index is mended");
}

#[test]
fn sigkill_during_the_shard_rename_resumes_to_the_same_bytes() {
    // Kill while rewriting over an existing dataset: the old shards stay whole.
    let f = Fixture::built("");
    f.write("k.csv", &crate::fixture::INTRINSICS.replace("770,770", "600,600"));
    let (child, _m) = start_paused(&f, "rename");
    kill(child);
    assert_no_half_files(&f.out());
    f.build();
    f.assert_equals_clean_build();
}

#[test]
fn an_abort_at_the_rename_point_resumes_too() {
    let f = Fixture::new("");
    let o = f.build_into(&f.out(), &[("EGOHAFL_FAILPOINT", "rename:abort")]);
    assert!(!o.status.success());
    assert_no_half_files(&f.out());
    f.build();
    f.assert_equals_clean_build();
}

#[test]
fn a_second_build_on_the_same_work_directory_is_refused_until_the_first_is_gone() {
    // A built fixture: every build passes the decode point, cached or not, so this one waits there
    // holding the lock, and the last build is a cached one.
    let f = Fixture::built("");
    let (child, marker) = start_paused(&f, "decode");
    let o = f.build_into(&f.out(), &[]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(t.contains("another build (pid") && t.contains("is running on the work directory"), "{t}");
    let pid = child.id();
    assert!(t.contains(&pid.to_string()), "the message names the running build's pid: {t}");
    kill(child);
    let _ = std::fs::remove_file(marker);
    f.build(); // the dead process holds no lock
}

#[test]
fn a_video_that_disappears_mid_build_is_reported_and_skipped() {
    let f = Fixture::new("");
    let (mut child, marker) = start_paused(&f, "decode");
    std::fs::remove_file(f.path("videos/carphone.mp4")).unwrap();
    std::fs::remove_file(marker).unwrap();
    assert!(child.wait().unwrap().success());
    has_failure(&f, "unreadable_video", "video carphone");
    assert!(std::fs::read_to_string(f.out().join("README.md")).unwrap().contains("| clips (train) | 1 |"));
}

#[test]
fn a_model_replaced_mid_build_does_not_mix_models() {
    let f = Fixture::new("");
    let original = crate::common::root().join("tests/models/hamer_mano.onnx");
    let (mut child, marker) = start_paused(&f, "decode");
    std::fs::copy(crate::common::root().join("tests/models/hamer_tiny.onnx"), f.path("hamer.onnx")).unwrap();
    std::fs::remove_file(marker).unwrap();
    assert!(child.wait().unwrap().success());
    // The whole build used the model loaded at start, and the card says which.
    let sha = egohafl::detect::sha256_hex(&std::fs::read(&original).unwrap());
    assert!(std::fs::read_to_string(f.out().join("README.md")).unwrap().contains(&sha));
    let s = f.status();
    assert!(s.has("reconstruct", "changed", "changed: hamer model"), "the next build re-runs reconstruct for the new model: {s}");
    f.build();
    assert_eq!(f.counters("detect"), (0, BLOCKS));
    f.assert_equals_clean_build();
}

#[test]
fn a_full_disk_while_writing_a_shard_fails_clearly_and_loses_nothing() {
    let f = Fixture::built("");
    let good = Fixture::shards(&f.out());
    let card = std::fs::read(f.out().join("README.md")).unwrap();
    f.write("k.csv", &crate::fixture::INTRINSICS.replace("770,770", "650,650"));
    // A file-size limit stands in for a full disk: writes past half the shard's size fail with EFBIG.
    let limit_kib = (good[0].1.len() / 2048).max(1);
    let o = f.build_with_file_limit(limit_kib);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(t.contains("data/") && t.contains(".parquet"), "the message names the shard: {t}");
    assert!(t.to_lowercase().contains("file too large") || t.contains("No space"), "{t}");
    // The old shard is still there, whole; no half file; the cache is intact (no model re-runs).
    let digest = |v: &[(String, Vec<u8>)]| v.iter().map(|(n, b)| (n.clone(), egohafl::detect::sha256_hex(b))).collect::<Vec<_>>();
    assert_eq!(digest(&good), digest(&Fixture::shards(&f.out())), "the old shard must survive untouched");
    assert_no_half_files(&f.out());
    // The previous dataset is whole: its card is still there (it reads as complete, `upload` takes
    // it), and the failed write left no temporary file anywhere.
    assert_eq!(std::fs::read(f.out().join("README.md")).unwrap(), card, "the old card survives a failed write");
    assert_eq!(temporaries(&f.out()), Vec::<String>::new());
    let o = crate::common::egohafl(&["compare", f.out().to_str().unwrap(), f.out().to_str().unwrap()]);
    assert!(o.status.success(), "the old dataset reads: {}", text(&o));
    f.build();
    assert_eq!(f.counters("detect"), (0, BLOCKS));
    f.assert_equals_clean_build();
}

#[test]
fn a_corrupt_cache_entry_is_recomputed() {
    let f = Fixture::built("");
    for e in std::fs::read_dir(f.out().join(".egohafl/cache/detect")).unwrap().flatten() {
        std::fs::write(e.path(), b"{\"truncated").unwrap();
    }
    f.build();
    assert_eq!(f.counters("detect"), (BLOCKS, 0), "unreadable entries are recomputed");
    f.assert_equals_clean_build();
}

#[test]
fn gc_removes_only_unreferenced_entries() {
    let f = Fixture::built("");
    f.write("captions.csv", "video_id,start_second,end_second,text\npexels,3.0,6.0,C raises the hand.\n");
    let o = crate::common::egohafl(&["gc", f.config().to_str().unwrap(), "--output", f.out().to_str().unwrap()]);
    assert!(text(&o).contains("removed 2 cache entries"), "carphone's detect and reconstruct: {}", text(&o));
    f.build();
    assert_eq!(f.counters("detect"), (0, 1), "pexels' block still cached");
}

/// One bad input: the file it adds under `videos/` (if any), its manifest row, its caption row and
/// intrinsics row (if any), and the reason and subject it must be reported under.
struct Bad {
    file: Option<(&'static str, Vec<u8>)>,
    manifest: Option<&'static str>,
    caption: Option<&'static str>,
    intrinsics: Option<&'static str>,
    reason: &'static str,
    /// The subject; `{manifest}` / `{caption}` / `{k}` stand for `manifest.csv:LINE` / `captions.csv:LINE` /
    /// `k.csv:LINE` of its row.
    subject: &'static str,
}

/// Every input fault, in one build: each is reported with its reason and named in the summary, and
/// the good clips (pexels 3-6 s, carphone 0.5-3.5 s) are still written.
#[test]
fn input_faults_are_each_named_counted_and_skipped_in_one_build() {
    let pexels = std::fs::read(video("WolfgangLanger_Pexels.mp4")).unwrap();
    let bikes = std::fs::read(video("bikes.mp4")).unwrap();
    // Pexels with bytes flipped a third of the way in: it opens and decodes, but the decoder refuses
    // the packets they fall in, and the clip at 6 s loses one of its planned frames.
    let mut garbled = pexels.clone();
    let third = garbled.len() / 3;
    for off in (third..third + 60_000).step_by(3000) {
        garbled[off..off + 200].iter_mut().for_each(|b| *b ^= 0x5A);
    }
    let bad = |file, manifest, caption, intrinsics, reason, subject| Bad { file, manifest, caption, intrinsics, reason, subject };
    let faults = [
        bad(
            Some(("garbled.mp4", garbled)),
            Some("garbled,garbled.mp4"),
            Some("garbled,6.0,9.0,x"),
            None,
            "frames_missing",
            "clip garbled_6.0",
        ),
        // Pexels keeps its index first: a tenth of it still opens, and the clip at 12 s has no frames.
        bad(
            Some(("cut.mp4", pexels[..pexels.len() / 10].to_vec())),
            Some("cut,cut.mp4"),
            Some("cut,12.0,15.0,x"),
            None,
            "frames_missing",
            "clip cut_12.0",
        ),
        // bikes keeps its index last: half of it does not open.
        bad(
            Some(("headless.mp4", bikes[..bikes.len() / 2].to_vec())),
            Some("headless,headless.mp4"),
            Some("headless,0.0,3.0,x"),
            None,
            "unreadable_video",
            "video headless",
        ),
        bad(Some(("zero.mp4", Vec::new())), Some("zero,zero.mp4"), Some("zero,0.0,3.0,x"), None, "unreadable_video", "video zero"),
        bad(
            Some(("notes.mp4", b"meeting notes, not a video".to_vec())),
            Some("notes,notes.mp4"),
            Some("notes,0.0,3.0,x"),
            None,
            "unreadable_video",
            "video notes",
        ),
        bad(None, Some("gone,gone.mp4"), Some("gone,0.0,3.0,x"), None, "missing_video", "video gone"),
        bad(None, None, Some("pexels,three,6.0,x"), None, "bad_caption_row", "{caption}"),
        bad(None, None, Some("pexels,3.0,6.0,again"), None, "duplicate_uid", "{caption}"),
        bad(None, None, Some("pexels,-2.0,1.0,x"), None, "bad_caption_row", "{caption}"),
        bad(None, None, Some("carphone,2.0,5.0,x"), None, "past_video_end", "clip carphone_2.0"),
        bad(None, None, Some("nobody,0,3,x"), None, "unknown_video", "{caption}"),
        bad(None, None, None, Some("carphone,0,100,abc,1,1,1"), "bad_intrinsics", "{k}"),
        // Manifest paths that leave the data root, relative or absolute (the file exists: outside.mp4).
        bad(None, Some("up,../outside.mp4"), Some("up,0,3,x"), None, "bad_manifest_row", "{manifest}"),
        bad(None, Some("abs,ABSOLUTE"), Some("abs,0,3,x"), None, "bad_manifest_row", "{manifest}"),
    ];
    let f = Fixture::new("");
    std::fs::copy(video("bikes.mp4"), f.path("outside.mp4")).unwrap();
    // A directory where a file should be cannot be read, even by root.
    std::fs::create_dir_all(f.path("videos/dir.mp4")).unwrap();
    let (mut manifest, mut captions, mut k) = (
        std::fs::read_to_string(f.path("manifest.csv")).unwrap() + "dir,dir.mp4\n",
        format!("{CAPTIONS}dir,0.0,3.0,x\n"),
        crate::fixture::INTRINSICS.to_owned(),
    );
    let mut expected = vec![("unreadable_video", "video dir".to_owned())];
    for b in &faults {
        if let Some((name, bytes)) = &b.file {
            std::fs::write(f.path(&format!("videos/{name}")), bytes).unwrap();
        }
        for (row, text) in [(b.manifest, &mut manifest), (b.caption, &mut captions), (b.intrinsics, &mut k)] {
            if let Some(row) = row {
                text.push_str(&row.replace("ABSOLUTE", f.path("outside.mp4").to_str().unwrap()));
                text.push('\n');
            }
        }
        let subject = b
            .subject
            .replace("{manifest}", &format!("manifest.csv:{}", manifest.lines().count()))
            .replace("{caption}", &format!("captions.csv:{}", captions.lines().count()))
            .replace("{k}", &format!("k.csv:{}", k.lines().count()));
        expected.push((b.reason, subject));
        if b.reason == "bad_manifest_row" {
            // The refused video's caption row names a video the list does not have.
            expected.push(("unknown_video", format!("captions.csv:{}", captions.lines().count())));
        }
    }
    f.write("manifest.csv", &manifest);
    f.write("captions.csv", &captions);
    f.write("k.csv", &k);
    let t = f.build();
    for (reason, subject) in &expected {
        has_failure(&f, reason, subject);
        assert!(t.contains(subject.as_str()), "the summary names {subject}:\n{t}");
    }
    assert_eq!(failures(&f).lines().count(), expected.len(), "one report per fault:\n{}", failures(&f));
    assert!(failures(&f).contains("leaves the data root") && failures(&f).contains("absolute"), "{}", failures(&f));
    let card = std::fs::read_to_string(f.out().join("README.md")).unwrap();
    assert!(card.contains("| clips (train) | 2 |"), "the good clips are written:\n{card}");
    // The corrupt packets are counted (last_run.json, the summary) and named by video.
    let run = crate::common::last_run(&f.out());
    let corrupt = run["decoder"]["corrupt_packets"].as_u64().unwrap();
    assert!(corrupt > 0, "{run}");
    assert!(t.contains(&format!("{corrupt} corrupt packets skipped")), "{t}");
    assert!(t.contains(&format!("video garbled: the decoder skipped {corrupt} corrupt packet(s)")), "{t}");
}
