//! Every bad input named by the input formats gives a clear message naming it, is counted, and the rest
//! of the build completes: bad caption rows, unknown videos, missing / truncated / zero-byte / non-video
//! files, a clip past the end, a bad .npy, a manifest path leaving the data root.

use crate::common::{egohafl, read_rows, text, video};
use egohafl::inputs::npy::to_npy_f64;
use std::path::Path;

struct Fixture {
    _dir: tempfile::TempDir,
    config: std::path::PathBuf,
    out: std::path::PathBuf,
}

fn write(p: &Path, bytes: &[u8]) {
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(p, bytes).unwrap();
}

fn fixture() -> Fixture {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let videos = d.join("videos");
    std::fs::create_dir_all(&videos).unwrap();
    std::fs::copy(video("carphone_pristine.mp4"), videos.join("good.mp4")).unwrap();
    write(&videos.join("zero.mp4"), b"");
    write(&videos.join("text.mp4"), b"this is a caption file renamed to mp4, not a video");
    // Pexels keeps its index (moov) first: cut, it still opens but ends after a few seconds.
    let pexels = std::fs::read(video("WolfgangLanger_Pexels.mp4")).unwrap();
    write(&videos.join("truncated.mp4"), &pexels[..pexels.len() / 4]);
    // carphone keeps its index last: cut, it does not open at all.
    let car = std::fs::read(video("carphone_pristine.mp4")).unwrap();
    write(&videos.join("headless.mp4"), &car[..car.len() / 2]);
    write(
        &d.join("manifest.csv"),
        b"video_uid,path\ngood,good.mp4\nmissing,missing.mp4\nzero,zero.mp4\ntext,text.mp4\ntruncated,truncated.mp4\nheadless,headless.mp4\nescape,../outside.mp4\n",
    );
    write(
        &d.join("captions.csv"),
        b"video_id,start_second,end_second,text\n\
good,0.0,3.0,C holds the phone.\n\
good,0.0,3.0,duplicate uid row\n\
good,abc,3.0,non-numeric start\n\
good,0.5,0.2,end before start is kept as EgoHOD keeps it\n\
good,0.5\n\
good,2.0,5.0,past the end of a 4 s video\n\
nosuchvideo,0,3,unknown video\n\
missing,0,3,missing file\n\
zero,0,3,zero-byte file\n\
text,0,3,not a video\n\
truncated,0.0,3.0,early part survives\n\
truncated,15.0,18.0,late part is cut off\n\
headless,0,3,index cut off\n",
    );
    let poses = d.join("poses");
    write(&poses.join("good_0_119/intri.npy"), &to_npy_f64(&[3, 3], &[300.0, 0.0, 88.0, 0.0, 300.0, 72.0, 0.0, 0.0, 1.0]));
    write(&poses.join("truncated_0_100/intri.npy"), b"\x93NUMPY broken");
    // A shape whose value count overflows (2^63 + 1) x 2, Fortran order, 16 data bytes: refused, not a panic.
    let overflow = format!("{{'descr': '<f8', 'fortran_order': True, 'shape': ({}, 2), }}", (1u64 << 63) + 1);
    write(&poses.join("good_120_200/intri.npy"), &egohafl::inputs::npy::npy_with_header(&overflow, &[0u8; 16]));
    let config = d.join("build.toml");
    write(
        &config,
        format!(
            "[inputs]\nmanifest = \"manifest.csv\"\ndata_root = \"videos\"\ncaptions = \"captions.csv\"\nintrinsics = \"poses\"\n[plan]\ntest_fraction = 0.0\n[detect]\nscope = \"video\"\n"
        )
        .as_bytes(),
    );
    let out = d.join("out");
    Fixture { _dir: dir, config, out }
}

#[test]
fn bad_inputs_are_named_counted_and_skipped() {
    let f = fixture();
    let o = egohafl(&["build", f.config.to_str().unwrap(), "--output", f.out.to_str().unwrap(), "--quiet", "--threads", "2"]);
    let t = text(&o);
    assert!(o.status.success(), "the build must complete with the good clips:\n{t}");

    let rows = read_rows(&f.out);
    let mut uids: Vec<&str> = rows.iter().map(|r| r.uid.as_str()).collect();
    uids.sort();
    assert_eq!(uids, vec!["good_0.0", "good_0.5", "truncated_0.0"], "{t}");
    let good = rows.iter().find(|r| r.uid == "good_0.0").unwrap();
    assert_eq!(good.intrinsics_source, "egovid:overlap:good_0_119");
    // 300 px at a 540-px short side, stored in pixels of the 176x144 frame.
    assert!((good.k.unwrap()[0] - 300.0 * 144.0 / 540.0).abs() < 1e-3, "{:?}", good.k);

    let failures = std::fs::read_to_string(f.out.join("failures.jsonl")).unwrap();
    let lines: Vec<serde_json::Value> = failures.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let has = |reason: &str, subject: &str, words: &str| {
        let hit = lines.iter().any(|l| {
            l["reason"] == reason && l["subject"].as_str().unwrap().contains(subject) && l["message"].as_str().unwrap().contains(words)
        });
        assert!(hit, "no {reason} problem about `{subject}` saying `{words}` in:\n{failures}");
        assert!(t.contains(subject), "the summary does not name `{subject}`:\n{t}");
    };
    has("duplicate_uid", "captions.csv:3", "good_0.0");
    has("bad_caption_row", "captions.csv:4", "abc");
    has("bad_caption_row", "captions.csv:6", "missing");
    has("past_video_end", "clip good_2.0", "runs past the end");
    has("unknown_video", "captions.csv:8", "nosuchvideo");
    has("missing_video", "video missing", "missing.mp4");
    has("unreadable_video", "video zero", "empty");
    has("unreadable_video", "video text", "text.mp4");
    has("unreadable_video", "video headless", "headless.mp4");
    has("frames_missing", "clip truncated_15.0", "ends early");
    has("bad_intrinsics", "truncated_0_100/intri.npy", "npy");
    has("bad_intrinsics", "good_120_200/intri.npy", "more values than memory can");
    has("bad_manifest_row", "manifest.csv:8", "leaves the data root");

    // The card counts the drops by reason.
    let card = std::fs::read_to_string(f.out.join("README.md")).unwrap();
    for (reason, n) in [
        ("bad_caption_row", 2),
        ("unreadable_video", 3),
        ("missing_video", 1),
        ("past_video_end", 1),
        ("frames_missing", 1),
        ("duplicate_uid", 1),
        ("unknown_video", 1),
    ] {
        assert!(card.contains(&format!("| `{reason}` | {n} |")), "card lacks {reason} = {n}:\n{card}");
    }
}

#[test]
fn nothing_usable_exits_non_zero() {
    let f = fixture();
    let captions = f.config.parent().unwrap().join("captions.csv");
    std::fs::write(&captions, "video_id,start_second,end_second,text\nmissing,0,3,x\nzero,0,3,y\n").unwrap();
    let o = egohafl(&["build", f.config.to_str().unwrap(), "--output", f.out.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("no clip could be annotated"));
}

/// An MPEG-TS with 300 packets cut out of a GOP: the frames FFmpeg decodes after the cut without their
/// references (concealed) are not handed out as the video's; every frame handed out is the intact
/// stream's at the same index, the cut is counted as corrupt packets, and frames are missing (a hole)
/// until the next key frame.
#[test]
fn frames_decoded_without_their_references_after_a_ts_cut_are_not_annotated() {
    use egohafl::decode::{Decoder, Flow};
    let dir = tempfile::tempdir().unwrap();
    let ts = dir.path().join("intact.ts");
    crate::common::ffmpeg(&["-i", crate::common::pexels_12s().to_str().unwrap(), "-c", "copy", "-f", "mpegts", ts.to_str().unwrap()]);
    let bytes = std::fs::read(&ts).unwrap();
    let at = (bytes.len() / 188 / 3) * 188;
    let cut_ts = dir.path().join("cut.ts");
    std::fs::write(&cut_ts, [&bytes[..at], &bytes[at + 300 * 188..]].concat()).unwrap();
    let frames = |p: &std::path::Path| {
        let mut d = Decoder::open(p, 256, 1).unwrap();
        let mut out = std::collections::BTreeMap::new();
        d.run(&mut |f| {
            out.insert(f.index, f.image.as_raw().clone());
            Flow::Continue
        })
        .unwrap();
        (out, d.corrupt_packets, d.concealed_frames)
    };
    let (intact, corrupt, concealed) = frames(&ts);
    assert_eq!((corrupt, concealed), (0, 0), "the intact stream");
    let (cut, corrupt, concealed) = frames(&cut_ts);
    assert!(corrupt > 0 && concealed > 0, "the cut is seen: {corrupt} corrupt packets, {concealed} concealed frames");
    let differing: Vec<i64> = cut.iter().filter(|(i, img)| intact.get(i) != Some(img)).map(|(i, _)| *i).collect();
    assert!(differing.is_empty(), "frames handed out that are not the video's: {differing:?}");
    assert!(cut.len() + 10 < intact.len(), "a hole where the cut was: {} of {} frames", cut.len(), intact.len());
}
