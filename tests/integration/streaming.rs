//! The release-size paths at small size (issue 27): exports that keep their videos, compare's merge by
//! uid (duplicates, the release's float32 times, Hub and SFHand lists as a side), status from the
//! cache's records, and the write stage's spill (on disk it gives the rows it gives in memory, and a
//! full disk there loses nothing). The memory bounds themselves are measured by `egohafl bench release`
//! (docs/PERFORMANCE.md), never timed here.

use crate::common::{egohafl, python, text};
use crate::fixture::Fixture;
use std::os::unix::fs::MetadataExt;
use std::path::Path;

fn export(ds: &Path, out: &Path, extra: &[&str]) -> String {
    let mano = crate::common::mano_npz();
    let mut a = vec!["export", ds.to_str().unwrap(), out.to_str().unwrap(), "--mano", mano.to_str().unwrap()];
    a.extend_from_slice(extra);
    let o = egohafl(&a);
    assert!(o.status.success(), "{}", text(&o));
    text(&o)
}

fn videos_of(out: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(out.join("v1/videos_224p"))
        .map(|d| d.flatten().map(|e| e.file_name().into_string().unwrap()).filter(|n| n.ends_with(".mp4")).collect())
        .unwrap_or_default();
    v.sort();
    v
}

#[test]
fn a_second_export_encodes_no_video_a_changed_source_is_encoded_again_and_none_is_dropped_silently() {
    // A build of its own: the dataset's sources.json names this fixture's videos, which the test changes.
    let f = Fixture::new("");
    f.build();
    let out = f.path("sfhand");
    let t = export(&f.out(), &out, &["--videos"]);
    assert!(t.contains("2 videos at 30 fps (2 encoded, 0 unchanged or shared)"), "{t}");
    let pexels = out.join("v1/videos_224p/pexels.mp4");
    let (bytes, inode) = (std::fs::read(&pexels).unwrap(), std::fs::metadata(&pexels).unwrap().ino());
    // Unchanged sources and settings: nothing is encoded; the new export holds the same files.
    let t = export(&f.out(), &out, &["--videos"]);
    assert!(t.contains("2 videos at 30 fps (0 encoded, 2 unchanged or shared)"), "{t}");
    assert_eq!(std::fs::read(&pexels).unwrap(), bytes);
    assert_eq!(std::fs::metadata(&pexels).unwrap().ino(), inode, "linked from the export it replaced, not copied");
    // Without --videos the earlier videos stay, and the warning says so; --drop-videos leaves them out.
    let t = export(&f.out(), &out, &[]);
    assert!(t.contains("2 videos kept from the export replaced") && t.contains("kept 2 video(s)") && t.contains("--drop-videos"), "{t}");
    assert_eq!(videos_of(&out), ["carphone.mp4", "pexels.mp4"]);
    let t = export(&f.out(), &out, &["--videos"]);
    assert!(t.contains("(0 encoded, 2 unchanged or shared)"), "kept videos keep their record: {t}");
    // A changed source (bytes appended: the demuxer ignores them, the identity does not) is encoded again.
    let src = f.path("videos/pexels.mp4");
    let mut b = std::fs::read(&src).unwrap();
    b.extend_from_slice(b"changed");
    std::fs::write(&src, b).unwrap();
    // Not the video the labels were made on until the dataset is built from it (issue 28).
    let mano = crate::common::mano_npz();
    let o = egohafl(&["export", f.out().to_str().unwrap(), out.to_str().unwrap(), "--mano", mano.to_str().unwrap(), "--videos"]);
    assert!(
        !o.status.success()
            && text(&o).contains("video `pexels`")
            && text(&o).contains("is not the video the dataset's labels were made on"),
        "{}",
        text(&o)
    );
    f.build();
    let t = export(&f.out(), &out, &["--videos"]);
    assert!(t.contains("2 videos at 30 fps (1 encoded, 1 unchanged or shared)"), "{t}");
    let t = export(&f.out(), &out, &["--drop-videos"]);
    assert!(t.contains("--drop-videos: the 2 video(s) of the export replaced are not in the new one"), "{t}");
    assert!(videos_of(&out).is_empty());
}

/// A copy of a dataset's shards as pyarrow writes them: `how` edits the table `t` first.
pub(crate) fn copy_with(ds: &Path, to: &Path, how: &str) {
    std::fs::create_dir_all(to.join("data")).unwrap();
    python(&[
        "-c",
        &format!(
            "import glob, os, pyarrow as pa, pyarrow.compute as pc, pyarrow.parquet as pq\n\
             for f in sorted(glob.glob('{}/data/*.parquet')):\n    t = pq.read_table(f)\n{how}\n    pq.write_table(t, os.path.join('{}/data', os.path.basename(f)))\n",
            ds.display(),
            to.display()
        ),
    ]);
}

fn compare(a: &Path, b: &Path, extra: &[&str]) -> (Option<i32>, serde_json::Value) {
    let mut args = vec!["compare", a.to_str().unwrap(), b.to_str().unwrap(), "--json"];
    args.extend_from_slice(extra);
    let o = egohafl(&args);
    let v = serde_json::from_slice(&o.stdout).unwrap_or_else(|_| panic!("{}", text(&o)));
    (o.status.code(), v)
}

#[test]
fn compare_names_what_differs_counts_duplicates_and_reads_hub_and_sfhand_lists() {
    let f = Fixture::built("");
    let ds = f.out();
    let (code, c) = compare(&ds, &ds, &[]);
    assert_eq!((code, &c["identical"], &c["clips_both"]), (Some(0), &serde_json::json!(true), &serde_json::json!(2)), "{c}");
    // The Hub release's columns of this very dataset (times as float32): the same clips.
    let hub = f.path("hub");
    copy_with(
        &ds,
        &hub,
        "    t = t.select(['uid', 'video_id', 'start_second', 'end_second', 'caption', 'fx', 'fy', 'cx', 'cy', 'vid_w', 'vid_h'])",
    );
    let (code, c) = compare(&ds, &hub, &[]);
    assert_eq!((code, &c["identical"], &c["hands_compared"]), (Some(0), &serde_json::json!(true), &serde_json::json!(false)), "{c}");
    // Its own SFHand export's CSVs: the windows SFHand is given are the clips' windows.
    let exp = f.path("sfhand");
    export(&ds, &exp, &[]);
    let (code, c) = compare(&ds, &exp, &[]);
    assert_eq!((code, &c["identical"], &c["clips_both"]), (Some(0), &serde_json::json!(true), &serde_json::json!(2)), "{c}");
    // The export's CSV named alone is still the export's (its folder holds the marker), read as the
    // build reads it; a copy elsewhere is a plain SFHand list, whose window ends 1.5 frames later.
    let (code, c) = compare(&exp.join("EgoHaFL_train.csv"), &ds, &[]);
    assert_eq!((code, &c["identical"]), (Some(0), &serde_json::json!(true)), "{c}");
    std::fs::copy(exp.join("EgoHaFL_train.csv"), f.path("EgoHaFL_train.csv")).unwrap();
    let (code, c) = compare(&f.path("EgoHaFL_train.csv"), &ds, &[]);
    assert_eq!(code, Some(3), "a plain CSV's window is SFHand's, 1.5 frames longer: {c}");
    assert_eq!(c["clip_fields"]["times"]["clips"], 2, "{c}");
    // A uid twice, the copy with another caption: a difference, named.
    let dup = f.path("dup");
    copy_with(
        &ds,
        &dup,
        "    if 'pexels' in t.column('video_id').to_pylist():\n        x = t.slice(t.column('video_id').to_pylist().index('pexels'), 1)\n        i = x.schema.get_field_index('caption')\n        x = x.set_column(i, x.schema.field(i), pa.array(['another'], pa.string()))\n        t = pa.concat_tables([t, x])",
    );
    let (code, c) = compare(&ds, &dup, &[]);
    assert_eq!(code, Some(3), "{c}");
    assert_eq!((&c["duplicates_b"], &c["duplicates_b_uids"]), (&serde_json::json!(1), &serde_json::json!(["pexels_3.0"])), "{c}");
    // The first uids of every difference, at most --uids of them.
    let moved = f.path("moved");
    copy_with(&ds, &moved, "    i = t.schema.get_field_index('vid_w')\n    t = t.set_column(i, t.schema.field(i), pc.add(t.column('vid_w'), pa.scalar(2, pa.int32())))");
    let (_, c) = compare(&ds, &moved, &["--uids", "1"]);
    assert_eq!(c["clip_fields"]["frame_size"]["clips"], 2, "{c}");
    assert_eq!(c["clip_fields"]["frame_size"]["uids"].as_array().unwrap().len(), 1, "{c}");
    let t = text(&egohafl(&["compare", ds.to_str().unwrap(), moved.to_str().unwrap(), "--uids", "1"]));
    assert!(t.contains("frame_size (2): carphone_0.5 ...") && t.ends_with("different\n"), "{t}");
    // Not a side at all: said, with what the folder holds.
    let t = text(&egohafl(&["compare", ds.to_str().unwrap(), f.path("videos").to_str().unwrap()]));
    assert!(t.contains("is not something compare reads") && t.contains("pexels.mp4"), "{t}");
}

#[test]
fn status_decides_from_the_records_and_verify_loads_the_entries() {
    let f = Fixture::built("");
    let s = f.status();
    assert!(s.counts("detect") == (2, 0) && s.counts("reconstruct") == (2, 0), "{s}");
    let (bytes, _, loaded, keys) = s.reads();
    assert_eq!(loaded, 0, "no entry loaded: {s}");
    assert_eq!(keys, 4, "{s}");
    assert!(bytes < 2048 * keys, "a few hundred bytes a key: {s}");
    assert_eq!(f.status_with(&["--verify"]).reads().2, 4, "--verify loads every entry");
    // A truncated entry reads as one to re-run from its record alone.
    let dir = f.out().join(".egohafl/cache/detect");
    let bin = std::fs::read_dir(&dir).unwrap().flatten().map(|e| e.path()).find(|p| p.extension().is_some_and(|x| x == "bin")).unwrap();
    let b = std::fs::read(&bin).unwrap();
    std::fs::write(&bin, &b[..b.len() - 10]).unwrap();
    let s = f.status();
    assert!(s.counts("detect") == (1, 1) && s.has("detect", "entry_damaged", "truncated or replaced"), "{s}");
    assert_eq!(s.reads().2, 0, "{s}");
}

#[test]
fn rows_spilled_to_disk_are_the_rows_held_in_memory_and_a_full_spill_loses_nothing() {
    let mem = Fixture::built("");
    let disk = Fixture::new("[write]\nspill_memory_bytes = 0\n");
    disk.build();
    let names = |out: &Path| Fixture::shards(out).into_iter().map(|s| s.0).collect::<Vec<_>>();
    assert_eq!(names(&mem.out()), names(&disk.out()));
    // The same rows in the same order (the files differ only in the config they record).
    let same = python(&[
        "-c",
        &format!(
            "import glob, os, pyarrow.parquet as pq\n\
             a = sorted(glob.glob('{}/data/*.parquet')); b = sorted(glob.glob('{}/data/*.parquet'))\n\
             print(all(pq.read_table(x).equals(pq.read_table(y)) for x, y in zip(a, b)), len(a))",
            mem.out().display(),
            disk.out().display()
        ),
    ]);
    assert_eq!(same.trim(), "True 1");
    let spill = disk.out().join(".egohafl/spill");
    assert_eq!(std::fs::read_dir(&spill).unwrap().count(), 0, "the spill's files go once written");
    // A file-size limit (a full disk) while spilling: a clear error naming the spill folder, the
    // dataset as it was, no spill file left.
    let good = Fixture::shards(&disk.out());
    disk.write("k.csv", &crate::fixture::INTRINSICS.replace("770,770", "650,650"));
    let o = disk.build_with_file_limit(8);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(t.contains("cannot spill the build's rows into") && t.contains(".egohafl/spill") && t.contains("free room"), "{t}");
    assert_eq!(Fixture::shards(&disk.out()), good, "the dataset is untouched");
    assert_eq!(std::fs::read_dir(&spill).unwrap().count(), 0, "no spill file left: {t}");
    disk.build();
}
