//! The same inputs give byte-identical shards whatever the thread count; sampled frames sit within half
//! a frame of the plan; intrinsics are matched per clip as planned.

use crate::common::{build, read_rows, root, sample, shard_files};
use egohafl::decode::probe;

#[test]
fn one_and_two_threads_give_identical_shards() {
    let two = &sample().out;
    let dir = tempfile::tempdir().unwrap();
    let one = dir.path().join("one");
    let summary = build(&root().join("manifests/sample.toml"), &one, 1);
    // The decoder's work is reported (summary and last_run.json) and, like the data, is the same at any thread count.
    let decoder = |out: &std::path::Path| {
        let j = crate::common::last_run(out);
        (
            j["decoder"]["frames"].as_u64().unwrap(),
            j["decoder"]["corrupt_packets"].as_u64().unwrap(),
            j["detector"]["frames"].as_u64().unwrap(),
        )
    };
    let (frames, corrupt, tracked) = decoder(&one);
    assert_eq!(decoder(two), (frames, corrupt, tracked), "1 and 2 threads decode the same frames");
    assert!(frames >= tracked && tracked > 0 && corrupt == 0, "decoded {frames}, tracked {tracked}, corrupt {corrupt}");
    assert!(summary.contains(&format!("decoder: {frames} frames decoded, 0 corrupt packets skipped")), "{summary}");
    // The stage table says what place's `dropped` are: hands kept with their 2D, not removed.
    assert!(summary.contains("place's `dropped` are hands whose 3D was rejected, kept with their 2D"), "{summary}");
    let (a, b) = (shard_files(two), shard_files(&one));
    assert_eq!(a.len(), b.len());
    assert!(!a.is_empty());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.file_name(), y.file_name());
        assert!(std::fs::read(x).unwrap() == std::fs::read(y).unwrap(), "{} differs between 1 and 2 threads", x.display());
    }
    assert_eq!(std::fs::read(two.join("README.md")).unwrap(), std::fs::read(one.join("README.md")).unwrap(), "card differs");
}

#[test]
fn frames_are_within_half_a_frame_of_the_plan() {
    let rows = read_rows(&sample().out);
    assert!(!rows.is_empty());
    for r in &rows {
        let info = probe(&root().join(".cache/videos").join(format!("{}.mp4", r.video_id))).unwrap();
        assert_eq!(r.frames.len(), 16, "{}", r.uid);
        for (k, f) in r.frames.iter().enumerate() {
            let planned = r.clip_start + (k as f64 + 0.5) * 3.0 / 16.0;
            assert!((f.timestamp - planned).abs() <= 0.5 / info.fps + 1e-6, "{} frame {k}: {} vs planned {planned}", r.uid, f.timestamp);
            assert_eq!(f.frame_index, (f.timestamp * info.fps).round() as i64, "{} frame {k}", r.uid);
        }
    }
}

#[test]
fn intrinsics_come_from_the_overlapping_egovid_clip_or_none() {
    let rows = read_rows(&sample().out);
    let by_uid = |u: &str| rows.iter().find(|r| r.uid == u).unwrap_or_else(|| panic!("no row {u}"));
    let a = by_uid("WolfgangLanger_Pexels_0.0");
    assert_eq!(a.intrinsics_source, "egovid:overlap:WolfgangLanger_Pexels_0_239");
    // K is stored in pixels of the annotation frame: 770 at a 540-px short side is 513.33 at 360.
    assert!((a.k.unwrap()[0] - 770.0 * 360.0 / 540.0).abs() < 1e-3, "{:?}", a.k);
    // 9-12 s at 23.976 fps = frames 216-288: overlaps 240-471 more than 0-239.
    assert_eq!(by_uid("WolfgangLanger_Pexels_9.0").intrinsics_source, "egovid:overlap:WolfgangLanger_Pexels_240_471");
    let c = by_uid("carphone_pristine_0.5");
    // No K: placed with the egocentric fallback (90-degree horizontal field of view), and the row says so
    // and carries that K (176x144: fx = 88 px).
    assert_eq!(c.intrinsics_source, "fallback:hfov90");
    assert_eq!(c.k.map(|k| k[0]), Some(88.0));
}
