//! The tracker on the real Pexels clip, in-process: a hand the palm detector finds late (it runs on
//! every 10th frame here) is tracked back over the held frames, so it keeps the frames a detector
//! running on every frame gives it; picked frames reach `on_pick` once each, in frame order, with their
//! final hands (those added by backward tracking included).

use crate::common::{root, video};
use egohafl::config::{DetectConfig, TrackScope};
use egohafl::detect::{HandDetector, ModelFiles};
use egohafl::track::{run_unit, Hands, Track, TrackUnit};

/// The clip's first 5 s: the hand comes into view at frame 58 (2.42 s at 23.976 fps).
const END: f64 = 5.0;

fn track(d: &DetectConfig, targets: Vec<f64>) -> (Track, Vec<(i64, usize)>) {
    let unit = TrackUnit { index: 0, start: 0.0, keep_from: 0.0, end: END, postroll: 0.0, targets, scope: TrackScope::Video };
    track_unit(&video("WolfgangLanger_Pexels.mp4"), d, &unit)
}

fn track_unit(path: &std::path::Path, d: &DetectConfig, unit: &TrackUnit) -> (Track, Vec<(i64, usize)>) {
    if std::env::var_os("ORT_DYLIB_PATH").is_none() {
        std::env::set_var("ORT_DYLIB_PATH", root().join(".cache/onnxruntime/libonnxruntime.so.1.31.1"));
    }
    let models = ModelFiles::load(d, |p| p.to_path_buf()).unwrap();
    let mut det = HandDetector::new(&models, d).unwrap();
    let mut picks = Vec::new();
    let t = run_unit(path, unit, (540, 1), Hands::Detect(&mut det), &mut |f, h| picks.push((f.index, h.len())), &|| {}).unwrap();
    (t, picks)
}

fn with_hand(t: &Track) -> Vec<i64> {
    t.frames.iter().filter(|f| !f.hands.is_empty()).map(|f| f.index).collect()
}

#[test]
fn a_hand_found_late_is_tracked_back_and_picks_see_its_final_hands() {
    let fps = 24000.0 / 1001.0;
    let every = DetectConfig { scope: TrackScope::Video, backtrack_seconds: 0.0, ..Default::default() };
    let (reference, _) = track(&every, vec![1.0]);
    let seen = with_hand(&reference);
    assert_eq!(seen.first(), Some(&58), "the palm detector on every frame finds the hand at frame 58");
    assert_eq!(reference.counts.palm_runs, reference.counts.frames, "no hand held: the palm detector runs on every frame");

    let sparse = DetectConfig { palm_stride: 10, ..every.clone() };
    let (late, _) = track(&sparse, vec![1.0]);
    assert_eq!(with_hand(&late).first(), Some(&60), "on every 10th frame it finds the hand at frame 60 and frames 58-59 are lost");
    assert_eq!(late.counts.backtracked, 0);

    // Frames 57..=61 and a late one are picked: 58 and 59 get their hand only after frame 60.
    let targets: Vec<f64> = [57, 58, 59, 60, 61, 100].iter().map(|&i| i as f64 / fps).collect();
    let back = DetectConfig { backtrack_seconds: 1.0, ..sparse };
    let (t, picks) = track(&back, targets);
    assert_eq!(with_hand(&t), seen, "tracked back, the hand has every frame the every-frame detector gives it");
    assert_eq!(t.counts.backtracked, 2, "frames 59 and 58; frame 57 has no hand");
    assert!(
        t.counts.palm_runs * 5 <= reference.counts.palm_runs,
        "{} palm runs against {}",
        t.counts.palm_runs,
        reference.counts.palm_runs
    );
    assert_eq!(picks, vec![(57, 0), (58, 1), (59, 1), (60, 1), (61, 1), (100, 1)], "each pick once, in order, with its final hands");
}

/// A hand the palm detector first finds just after a `window` block's end (the late-hand grid: the hand
/// at the mouth from about 2.4 s, found after 5 s) is tracked back onto the block's frames by the
/// block's post-roll, so the block keeps every hand one unit through the video gives its frames; the
/// same block without its post-roll loses them.
#[test]
fn a_hand_found_just_after_a_block_is_kept_by_the_block() {
    let grid = crate::common::late_hand_grid();
    let d = DetectConfig { scope: TrackScope::Window, ..Default::default() };
    let times: Vec<f64> = (0..40).map(|k| 0.125 * k as f64).collect();
    let block = egohafl::plan::units::window_units(&times, &d).remove(0);
    assert_eq!((block.keep_from, block.end, block.postroll), (0.0, 5.0, d.backtrack_seconds));
    let through = TrackUnit { end: 8.0, postroll: 0.0, scope: TrackScope::Video, ..block.clone() };
    let hands = |t: &Track| times.iter().map(|&x| t.pick(x).map_or(0, |f| f.hands.len())).collect::<Vec<_>>();
    let (reference, _) = track_unit(&grid, &d, &through);
    let (kept, picks) = track_unit(&grid, &d, &block);
    let (cut, _) = track_unit(&grid, &d, &TrackUnit { postroll: 0.0, ..block.clone() });
    let total = |v: &[usize]| v.iter().sum::<usize>();
    assert!(total(&hands(&cut)) < total(&hands(&reference)), "the input has a hand found only after the block: {:?}", hands(&cut));
    assert_eq!(hands(&kept), hands(&reference), "the block keeps what tracking through gives its frames");
    assert!(kept.counts.backtracked > 0, "found by tracking back");
    assert_eq!(picks.iter().map(|p| p.1).sum::<usize>(), total(&hands(&reference)), "the picks saw the final hands");
}

/// An MPEG-TS (no keyframe index: a seek lands on a frame that is no keyframe, and nothing decodes
/// until the next one) keeps every hand in the `window`, `auto` and `video` scopes, with no false
/// "hole" warning; a video with a real hole in its timestamps still gets the warning.
#[test]
fn an_intact_mpeg_ts_keeps_every_hand_and_a_real_hole_is_still_one() {
    let f = crate::fixture::Fixture::new("");
    let src = crate::common::pexels_12s();
    let (gop, hole) = (f.path("videos/gop.ts"), f.path("videos/hole.mp4"));
    crate::common::ffmpeg(&["-i", src.to_str().unwrap(), "-t", "12", "-g", "120", "-f", "mpegts", gop.to_str().unwrap()]);
    // Frames from 3.4 s to 5.2 s dropped, the others keeping their timestamps: the pre-roll of the
    // block from 5.0 s (3.5 .. 5.0 s) has no frame at all.
    crate::common::ffmpeg(&[
        "-i",
        src.to_str().unwrap(),
        "-vf",
        "select='not(between(t,3.4,5.2))'",
        "-fps_mode",
        "passthrough",
        "-an",
        hole.to_str().unwrap(),
    ]);
    f.write("manifest.csv", "video_uid,path\ngop,gop.ts\nhole,hole.mp4\n");
    f.write(
        "captions.csv",
        "video_id,start_second,end_second,text\ngop,0.0,3.0,C a.\ngop,6.0,9.0,C b.\nhole,0.0,3.0,C a.\nhole,6.0,9.0,C b.\n",
    );
    let base = std::fs::read_to_string(f.config()).unwrap();
    for scope in ["window", "auto", "video"] {
        f.write("build.toml", &base.replace("[detect]\nmax_hands = 1\n", &format!("[detect]\nmax_hands = 1\nscope = \"{scope}\"\n")));
        let out = f.path(&format!("out-{scope}"));
        let o = f.build_into(&out, &[]);
        let t = crate::common::text(&o);
        assert!(o.status.success(), "{t}");
        assert!(!t.contains("video gop:"), "{scope}: a false warning for the intact .ts: {t}");
        let rows = crate::common::read_rows(&out);
        let with_hand = |uid: &str| rows.iter().find(|r| r.uid == uid).map(|r| r.frames.iter().filter(|fr| !fr.hands.is_empty()).count());
        assert_eq!(with_hand("gop_6.0"), Some(16), "{scope}: {t}");
        if scope == "window" {
            assert!(t.contains("video hole: the tracking block from 5.0 s has no decoded frame in its pre-roll"), "{t}");
        }
    }
}

/// One hand is one row: on the mirrored Pexels clip MediaPipe's tracking held the (one) left hand
/// twice on frames 82-90, two ROIs overlapping too little to converge, and backward tracking could add
/// a third copy. Every frame from 2 to 5 s is sampled (72 a clip), with the default two hands a frame.
#[test]
fn a_hand_seen_twice_is_one_hand() {
    let f = crate::fixture::Fixture::new("");
    let mir = f.path("videos/mir.mp4");
    crate::common::ffmpeg(&[
        "-i",
        video("WolfgangLanger_Pexels.mp4").to_str().unwrap(),
        "-t",
        "8",
        "-vf",
        "hflip",
        "-an",
        mir.to_str().unwrap(),
    ]);
    f.write("manifest.csv", "video_uid,path\nmir,mir.mp4\n");
    f.write("captions.csv", "video_id,start_second,end_second,text\nmir,2.0,5.0,C a.\n");
    let base = std::fs::read_to_string(f.config()).unwrap();
    assert!(base.contains("[detect]\nmax_hands = 1\n") && base.contains("[plan]\n"), "{base}");
    let cfg = base
        .replace("[detect]\nmax_hands = 1\n", "[detect]\nmax_hands = 2\nscope = \"video\"\n")
        .replace("[plan]\n", "[plan]\nframes_per_clip = 72\n");
    f.write("build.toml", &cfg);
    let t = f.build();
    let rows = crate::common::read_rows(&f.out());
    let frames: Vec<_> = rows.iter().flat_map(|r| &r.frames).collect();
    assert_eq!(frames.len(), 72);
    let twice: Vec<i64> = frames.iter().filter(|fr| fr.hands.iter().filter(|h| !h.is_right).count() > 1).map(|fr| fr.frame_index).collect();
    assert!(twice.is_empty(), "frames holding two left hands: {twice:?}\n{t}");
    // Every frame that had the hand keeps it (62 of the 72; the duplicates were on frames that have it).
    let with_hand = frames.iter().filter(|fr| !fr.hands.is_empty()).count();
    assert_eq!(with_hand, 62, "{t}");
    assert!(t.contains("seen twice dropped") && !t.contains(" 0 seen twice dropped"), "the duplicates are counted: {t}");
}
