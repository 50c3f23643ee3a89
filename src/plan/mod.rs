//! plan: caption rows -> clips. One `clip_seconds` window per caption row, anchored at the row's
//! start (the row's own times are kept for the output), `frames_per_clip` timestamps at the centres
//! of equal segments of the window, a split by video (test list, else a stable hash of `video_id`),
//! and the EgoVid K of the same video that overlaps the window most, else the nearest, else none.
//!
//! Contract: pure apart from probing each video's container for its frame rate and duration and
//! reading its identity, each remembered by the file's stat data ([`probe`]).
//! Clips that cannot be annotated (unknown, missing or unreadable video, window past the video's end,
//! duplicate uid) are dropped here with a [`Problem`] and a counted [`Reason`].
//!
//! The plan streams: the rows come sorted by video ([`crate::inputs::rows`]), a batch of videos is
//! probed (side by side) and planned at a time, and each video's clips go to the plan's store (in
//! memory up to [`PLAN_MEMORY`], then an anonymous temporary file): a [`Plan`] holds a [`VideoHead`]
//! per video (its entry, its probe, its clip counts), and [`Plan::video`] reads a video's clips back.
//! Memory: one batch of videos' rows, the store's budget, and a few hundred bytes a video.

use crate::config::PlanConfig;
use crate::decode::VideoInfo;
use crate::inputs::rows::SortedRows;
use crate::inputs::{CaptionRow, EgoVidClip, Intrinsics, IntrinsicsIndex, Sentences, VideoEntry};
use crate::report::{Problem, Reason, StageCounters};
use crate::stage::StageName;
use rayon::prelude::*;
use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

pub mod probe;
pub mod units;
pub use units::TrackUnit;
mod window;
pub use window::frame_times;
use window::window_of;

/// Slack when comparing a window's end with the video's duration (container durations are rounded).
const END_SLACK_SECONDS: f64 = 1e-3;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    Train,
    Test,
}

impl Split {
    pub const ALL: [Split; 2] = [Split::Train, Split::Test];
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Test => "test",
        }
    }
}

/// How a clip got its K.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum IntrinsicsMatch {
    /// The EgoVid clip of the same video overlapping the window most.
    Overlap,
    /// No overlap: the EgoVid clip of the same video nearest in time.
    Nearest,
    /// No EgoVid K: the K of the released clip list the clip came from.
    Listed,
    None,
}

/// The K a clip is placed with. One is shared by every clip placed with the same EgoVid clip.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ClipK {
    pub k: Intrinsics,
    /// The frame `k` is in: `None` for a 540-px short side (EgoVid's), else `w x h` pixels (a clip
    /// list's `vid_w x vid_h`).
    pub frame: Option<(u32, u32)>,
    /// The EgoVid clip's name (empty for a clip list's K).
    pub egovid: Arc<str>,
    /// The EgoVid clip's pose-fit cost, when known.
    pub cost: Option<f64>,
}

impl ClipK {
    fn of(c: &EgoVidClip) -> Arc<Self> {
        Arc::new(Self { k: c.k, frame: None, egovid: c.name.clone(), cost: c.cost })
    }
}

/// One planned clip. Compact: a release-sized plan holds a quarter of a million to millions (in its
/// store, a video's clips in memory at a time).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct ClipPlan {
    pub uid: Box<str>,
    pub video_id: Arc<str>,
    /// The caption row's own times.
    pub start_second: f64,
    pub end_second: f64,
    /// The annotated window `[window_start, window_end)`, `window_len` long (kept as given, so the
    /// frame times do not depend on `window_end - window_start` rounding).
    pub window_start: f64,
    pub window_end: f64,
    pub window_len: f64,
    pub sentences: Sentences,
    pub split: Split,
    /// Frames planned in the window (`frames_per_clip`).
    pub frames: u16,
    pub intrinsics_match: IntrinsicsMatch,
    /// The clip's K, shared with the other clips of its EgoVid clip; `None` with `IntrinsicsMatch::None`.
    pub k: Option<Arc<ClipK>>,
}

impl ClipPlan {
    /// The value of the `intrinsics_source` column.
    pub fn intrinsics_source(&self) -> String {
        let name = self.k.as_ref().map_or("", |k| &k.egovid);
        match self.intrinsics_match {
            IntrinsicsMatch::Overlap => format!("egovid:overlap:{name}"),
            IntrinsicsMatch::Nearest => format!("egovid:nearest:{name}"),
            IntrinsicsMatch::Listed => "clip_list".into(),
            IntrinsicsMatch::None => "none".into(),
        }
    }

    /// Planned frame times, seconds from the start of the video: the centres of `frames` equal
    /// segments of the window.
    pub fn timestamps(&self) -> Vec<f64> {
        frame_times(self.window_start, self.window_len, self.frames as usize)
    }
}

#[derive(Debug, Clone)]
pub struct VideoPlan {
    pub entry: VideoEntry,
    pub info: VideoInfo,
    /// The file's identity when it was probed ([`crate::util::fileid::video_identity`]).
    pub identity: String,
    pub clips: Vec<ClipPlan>,
}

/// Bytes of planned clips the plan holds in memory before its store moves to a temporary file.
pub const PLAN_MEMORY: usize = 16 << 20;
/// Videos probed side by side and planned together.
const PROBE_BATCH: usize = 64;

/// A planned video without its clips (they are in the plan's store): what the commands that go
/// through the videos one at a time need to know of all of them.
#[derive(Debug, Clone)]
pub struct VideoHead {
    pub entry: VideoEntry,
    pub info: VideoInfo,
    pub identity: String,
    /// Clips planned, and of them in each split (`Split::ALL` order).
    pub clips: usize,
    pub by_split: [usize; 2],
    /// Where its encoded clips are in the store.
    at: (u64, usize),
}

#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error(
        "cannot hold the plan: its temporary file or the caption rows' sort failed (check the free space of the temporary folder, $TMPDIR)"
    )]
    Store(#[from] std::io::Error),
}

#[derive(Debug, Default)]
pub struct Plan {
    pub videos: Vec<VideoHead>,
    store: crate::util::spool::Spool,
    pub problems: Vec<Problem>,
    /// Videos dropped as missing or unreadable now (plan order): listed, so `gc` keeps their entries.
    pub unreadable: Vec<String>,
    /// What planning counted, handed on to the plan stage's counters by [`PlanStage`] (then empty).
    pub counters: StageCounters,
    /// What planning looked for, to say why a plan is empty.
    pub looked_for: LookedFor,
    /// What is worth a look but drops nothing (test-list ids that match no video, an empty test split).
    pub warnings: Vec<String>,
}

/// The videos that caption rows asked for, and the first that was not there.
#[derive(Debug, Default, Clone)]
pub struct LookedFor {
    pub caption_rows: usize,
    pub videos_listed: usize,
    pub videos: usize,
    pub missing: usize,
    pub first_missing: Option<std::path::PathBuf>,
    /// Clips planned from released clip lists (their split is the list's).
    pub listed_clips: usize,
}

impl Plan {
    pub fn clip_count(&self) -> usize {
        self.videos.iter().map(|v| v.clips).sum()
    }

    /// Clips planned in a split.
    pub fn split_count(&self, split: Split) -> usize {
        let i = Split::ALL.iter().position(|s| *s == split).expect("a split of Split::ALL");
        self.videos.iter().map(|v| v.by_split[i]).sum()
    }

    /// Video `i` with its clips, read back from the store.
    pub fn video(&self, i: usize) -> Result<VideoPlan, PlanError> {
        let h = &self.videos[i];
        let bytes = self.store.read(h.at.0, h.at.1)?;
        let clips: Vec<ClipPlan> = postcard::from_bytes(&bytes).map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, e))?;
        Ok(VideoPlan { entry: h.entry.clone(), info: h.info.clone(), identity: h.identity.clone(), clips })
    }

    /// Every video with its clips (a small plan's: benchmarks and tests; commands go one at a time).
    pub fn all(&self) -> Result<Vec<VideoPlan>, PlanError> {
        (0..self.videos.len()).map(|i| self.video(i)).collect()
    }

    /// Stores a planned video's clips and keeps its head.
    fn keep(&mut self, v: VideoPlan) -> Result<(), PlanError> {
        let bytes = postcard::to_stdvec(&v.clips).map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, e))?;
        let at = (self.store.append(&bytes)?, bytes.len());
        let mut by_split = [0; 2];
        for c in &v.clips {
            by_split[Split::ALL.iter().position(|s| *s == c.split).expect("a split of Split::ALL")] += 1;
        }
        self.videos.push(VideoHead { entry: v.entry, info: v.info, identity: v.identity, clips: v.clips.len(), by_split, at });
        Ok(())
    }

    /// Why the plan holds no clip, in one line; `None` when it holds one.
    pub fn why_empty(&self) -> Option<String> {
        if self.clip_count() > 0 {
            return None;
        }
        let l = &self.looked_for;
        Some(if l.caption_rows == 0 {
            "no clip planned: no caption row could be read (see the problems listed)".to_owned()
        } else if l.videos == 0 {
            format!(
                "no clip planned: none of the {} caption rows names one of the {} listed videos (check that `video_id` holds Ego4D video uids)",
                l.caption_rows, l.videos_listed
            )
        } else if let Some(first) = &l.first_missing {
            let dir = first.parent().map(|d| d.display().to_string()).unwrap_or_default();
            format!(
                "no clip planned: {} of the {} videos looked for are missing under {dir}; the first is {} (download them there, or point `data_root` / `videos_dir` at their folder)",
                l.missing,
                l.videos,
                first.display()
            )
        } else {
            format!("no clip planned: {} videos looked for, none gave a usable window (see the problems listed)", l.videos)
        })
    }
}

/// The split of a video: the test list when given, else a stable hash of its id.
pub fn split_of(video_id: &str, test_list: Option<&BTreeSet<String>>, test_fraction: f64) -> Split {
    if let Some(list) = test_list {
        return if list.contains(video_id) { Split::Test } else { Split::Train };
    }
    let x = crate::util::hash::bucket_hash(video_id) as f64 / 18446744073709551616.0;
    if x < test_fraction {
        Split::Test
    } else {
        Split::Train
    }
}

/// Chooses the EgoVid clip whose K a window of a video uses (frames counted at the clip's own fps
/// from EgoVid's metadata, else the video's `fps`).
pub fn match_intrinsics(clips: &[&EgoVidClip], fps: f64, start: f64, end: f64) -> Option<(usize, IntrinsicsMatch)> {
    let mut best_overlap: Option<(f64, usize)> = None;
    let mut best_gap: Option<(f64, usize)> = None;
    for (i, c) in clips.iter().enumerate() {
        let fps = c.fps.unwrap_or(fps);
        let (cs, ce) = (c.start_frame as f64 / fps, (c.end_frame + 1) as f64 / fps);
        let overlap = end.min(ce) - start.max(cs);
        if overlap > 0.0 {
            if best_overlap.is_none_or(|(o, _)| overlap > o) {
                best_overlap = Some((overlap, i));
            }
        } else {
            let gap = -overlap;
            if best_gap.is_none_or(|(g, _)| gap < g) {
                best_gap = Some((gap, i));
            }
        }
    }
    match (best_overlap, best_gap) {
        (Some((_, i)), _) => Some((i, IntrinsicsMatch::Overlap)),
        (None, Some((_, i))) => Some((i, IntrinsicsMatch::Nearest)),
        _ => None,
    }
}

/// The EgoVid clips of a video whose K can describe its frames: a principal point outside the
/// video's frame at a 540-px short side is a K for another aspect, reported once and not used.
fn usable_egovid<'a>(index: &'a IntrinsicsIndex, vid: &str, info: &VideoInfo, out: &mut Plan) -> Vec<&'a EgoVidClip> {
    let Some(clips) = index.by_video.get(vid) else { return Vec::new() };
    let s = crate::inputs::intrinsics::K_SHORT_SIDE / info.width.min(info.height).max(1) as f64;
    let (w, h) = (info.width as f64 * s, info.height as f64 * s);
    clips
        .iter()
        .filter(|c| {
            let inside = (0.0..=w).contains(&c.k.cx) && (0.0..=h).contains(&c.k.cy);
            if !inside {
                let message = format!(
                    "principal point ({}, {}) lies outside video {vid}'s frame at a 540-px short side ({w:.0} x {h:.0}): a K for another aspect; not used",
                    c.k.cx, c.k.cy
                );
                out.problem(Reason::BadIntrinsics, format!("EgoVid clip {}", c.name), message, 0);
            }
            inside
        })
        .collect()
}

pub struct PlanInputs<'a> {
    pub videos: &'a BTreeMap<String, VideoEntry>,
    /// The caption rows, sorted by video (consumed).
    pub captions: SortedRows,
    pub intrinsics: &'a IntrinsicsIndex,
    pub test_list: Option<&'a BTreeSet<String>>,
    /// Videos' probes and identities remembered by their stat data ([`probe`]).
    pub files: &'a crate::util::fileid::FileMemo,
}

impl Plan {
    fn problem(&mut self, reason: Reason, subject: String, message: String, clips: u64) {
        self.problems.push(Problem { stage: StageName::Plan, reason, subject, message, clips });
        self.counters.drop(reason, clips);
    }
}

/// A video's rows that can be clips: a repeated uid or an unknown video is a problem, and the row is
/// dropped. The rest are sorted by uid (a total order: uids are unique now).
fn usable_rows(rows: Vec<(CaptionRow, bool)>, videos: &BTreeMap<String, VideoEntry>, out: &mut Plan) -> Vec<CaptionRow> {
    let mut kept = Vec::with_capacity(rows.len());
    for (row, repeated) in rows {
        if repeated {
            out.problem(Reason::DuplicateUid, row.subject(), format!("uid `{}` appears again; the first row is kept", row.uid), 1);
        } else if !videos.contains_key(&*row.video_id) {
            let message = format!(
                "video `{}` is not among the listed videos (the manifest's rows, or the video files of `videos_dir`); add it there or drop the row",
                row.video_id
            );
            out.problem(Reason::UnknownVideo, row.subject(), message, 1);
        } else {
            kept.push(row);
        }
    }
    kept.sort_unstable_by(|a, b| a.uid.cmp(&b.uid));
    kept
}

/// One probed video's clips: a window past the video's end is a problem, and the clip is dropped.
#[allow(clippy::too_many_arguments)]
fn video_clips(
    cfg: &PlanConfig,
    inp: &PlanRefs,
    vid: &str,
    rows: Vec<CaptionRow>,
    info: &VideoInfo,
    fps: f64,
    duration: f64,
    out: &mut Plan,
) -> Vec<ClipPlan> {
    let egovid = usable_egovid(inp.intrinsics, vid, info, out);
    let shared: Vec<Arc<ClipK>> = egovid.iter().map(|c| ClipK::of(c)).collect();
    let mut clips = Vec::with_capacity(rows.len());
    for row in rows {
        let listed = row.listed.as_deref();
        let (ws, we) = listed.map_or((row.start_second, row.start_second + cfg.clip_seconds), |l| (l.window_start, l.window_end));
        let (we, len) = window_of(ws, we, cfg.clip_seconds);
        if we > duration + END_SLACK_SECONDS {
            let message = format!("window {ws:.3}-{we:.3} s runs past the end of video {vid} ({duration:.3} s)");
            out.problem(Reason::PastVideoEnd, format!("clip {}", row.uid), message, 1);
            continue;
        }
        let (k, m) = match (match_intrinsics(&egovid, fps, ws, we), listed.and_then(|l| l.k)) {
            (Some((i, how)), _) => (Some(shared[i].clone()), how),
            (None, Some((k, w, h))) => {
                (Some(Arc::new(ClipK { k, frame: Some((w, h)), egovid: Arc::from(""), cost: None })), IntrinsicsMatch::Listed)
            }
            (None, None) => (None, IntrinsicsMatch::None),
        };
        out.looked_for.listed_clips += usize::from(listed.is_some());
        let split = match listed {
            Some(l) if l.test => Split::Test,
            Some(_) => Split::Train,
            None => split_of(vid, inp.test_list, cfg.test_fraction),
        };
        clips.push(ClipPlan {
            uid: row.uid,
            video_id: row.video_id,
            start_second: row.start_second,
            end_second: row.end_second,
            window_start: ws,
            window_end: we,
            window_len: len,
            sentences: row.sentences,
            split,
            frames: cfg.frames_per_clip as u16,
            intrinsics_match: m,
            k,
        });
    }
    clips.sort_by(|a, b| a.window_start.total_cmp(&b.window_start).then_with(|| a.uid.cmp(&b.uid)));
    clips
}

/// The inputs a plan reads but does not consume.
struct PlanRefs<'a> {
    videos: &'a BTreeMap<String, VideoEntry>,
    intrinsics: &'a IntrinsicsIndex,
    test_list: Option<&'a BTreeSet<String>>,
    files: &'a crate::util::fileid::FileMemo,
}

/// Plans every clip, video by video in `video_id` order, a batch of videos at a time (probed side by
/// side), each video's clips into the plan's store (see the module doc).
pub fn plan(cfg: &PlanConfig, inp: PlanInputs) -> Result<Plan, PlanError> {
    plan_in(cfg, inp, std::env::temp_dir(), PLAN_MEMORY)
}

/// [`plan`], with the store's folder and memory budget given.
pub fn plan_in(cfg: &PlanConfig, inp: PlanInputs, dir: std::path::PathBuf, memory: usize) -> Result<Plan, PlanError> {
    let mut out = Plan { store: crate::util::spool::Spool::new(dir, memory), ..Default::default() };
    let refs = PlanRefs { videos: inp.videos, intrinsics: inp.intrinsics, test_list: inp.test_list, files: inp.files };
    let mut rows = inp.captions;
    out.looked_for = LookedFor { caption_rows: rows.count, videos_listed: refs.videos.len(), ..Default::default() };
    let mut batch: Vec<(String, Vec<CaptionRow>)> = Vec::with_capacity(PROBE_BATCH);
    while let Some((vid, video_rows)) = rows.next_video()? {
        let kept = usable_rows(video_rows, refs.videos, &mut out);
        if kept.is_empty() {
            continue;
        }
        out.looked_for.videos += 1;
        batch.push((vid, kept));
        if batch.len() >= PROBE_BATCH {
            plan_batch(cfg, &refs, std::mem::take(&mut batch), &mut out)?;
        }
    }
    plan_batch(cfg, &refs, batch, &mut out)?;
    test_split_warnings(cfg, &refs, &mut out);
    Ok(out)
}

/// A batch of videos: probed side by side (results in video order), then planned in order.
fn plan_batch(cfg: &PlanConfig, refs: &PlanRefs, batch: Vec<(String, Vec<CaptionRow>)>, out: &mut Plan) -> Result<(), PlanError> {
    let probed: Vec<Result<probe::Probed, probe::ProbeError>> =
        batch.par_iter().map(|(vid, _)| probe::probed(&refs.videos[vid.as_str()].path, refs.files)).collect();
    for ((vid, rows), info) in batch.into_iter().zip(probed) {
        if let Some(v) = plan_video(cfg, refs, &vid, rows, info, out) {
            out.keep(v)?;
        }
    }
    Ok(())
}

/// The plan stage: the read inputs in, the plan out; counts clips planned and dropped by reason.
pub struct PlanStage<'a>(pub &'a PlanConfig);

impl crate::stage::Stage for PlanStage<'_> {
    const NAME: crate::stage::StageName = crate::stage::StageName::Plan;
    type Input<'i> = PlanInputs<'i>;
    type Output<'i> = Plan;
    type Error = PlanError;
    fn run<'i>(&mut self, input: Self::Input<'i>, counters: &mut StageCounters) -> Result<Self::Output<'i>, Self::Error> {
        let mut p = plan(self.0, input)?;
        counters.merge(&std::mem::take(&mut p.counters));
        Ok(p)
    }
}

/// One video's plan, or `None` (counted) when it cannot be read or keeps no clip.
fn plan_video(
    cfg: &PlanConfig,
    refs: &PlanRefs,
    vid: &str,
    rows: Vec<CaptionRow>,
    probed: Result<probe::Probed, probe::ProbeError>,
    out: &mut Plan,
) -> Option<VideoPlan> {
    let entry = refs.videos[vid].clone();
    let probe::Probed { info, identity } = match probed {
        Ok(i) => i,
        Err(e) => {
            let reason = if entry.path.exists() { Reason::UnreadableVideo } else { Reason::MissingVideo };
            if reason == Reason::MissingVideo {
                out.looked_for.missing += 1;
                // Videos are planned in order: the first one set is the first missing.
                out.looked_for.first_missing.get_or_insert_with(|| entry.path.clone());
            }
            out.problem(reason, format!("video {vid}"), crate::util::error::chain(&e), rows.len() as u64);
            out.unreadable.push(vid.to_owned());
            return None;
        }
    };
    let fps = entry.fps.unwrap_or(info.fps);
    let duration = entry.duration.map_or(info.duration, |d| d.min(info.duration));
    let clips = video_clips(cfg, refs, vid, rows, &info, fps, duration, out);
    out.counters.kept += clips.len() as u64;
    (!clips.is_empty()).then_some(VideoPlan { entry, info, identity, clips })
}

/// How many test-list ids match no listed video (with the first few), and whether the test split is empty.
fn test_split_warnings(cfg: &PlanConfig, inp: &PlanRefs, out: &mut Plan) {
    if let Some(list) = inp.test_list {
        let unknown: Vec<&str> = list.iter().filter(|v| !inp.videos.contains_key(*v)).map(String::as_str).collect();
        if !unknown.is_empty() {
            let first: Vec<&str> = unknown.iter().take(5).copied().collect();
            out.warnings.push(format!(
                "{} of the {} test-list ids match no listed video (first: {}); check the list against the manifest",
                unknown.len(),
                list.len(),
                first.join(", ")
            ));
        }
    }
    let test = out.split_count(Split::Test);
    let listed = out.looked_for.listed_clips > 0;
    // `test_fraction = 0` without a list asks for no test split.
    if test == 0 && out.clip_count() > 0 && (inp.test_list.is_some() || cfg.test_fraction > 0.0 || listed) {
        let why = if listed {
            "the clip lists give no test clip (`[inputs] clips` names no `test` list, or none of its clips was planned)"
        } else if inp.test_list.is_some() {
            "no planned clip's video is in the test list"
        } else {
            "no video hashed into the test split (see `[plan] test_fraction`)"
        };
        out.warnings.push(format!("the test split is empty: {why}"));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inputs::EgoVidClip;

    #[test]
    fn split_is_stable_and_near_the_fraction() {
        let n = 20000;
        let test = (0..n).filter(|i| split_of(&format!("video-{i}"), None, 0.1) == Split::Test).count();
        assert!((1800..2200).contains(&test), "{test}");
        assert_eq!(split_of("abc", None, 0.5), split_of("abc", None, 0.5));
        let list: BTreeSet<String> = ["abc".to_string()].into();
        assert_eq!(split_of("abc", Some(&list), 0.0), Split::Test);
        assert_eq!(split_of("abd", Some(&list), 1.0), Split::Train);
    }

    fn k(fx: f64) -> Intrinsics {
        Intrinsics { fx, fy: fx, cx: 1.0, cy: 1.0 }
    }

    #[test]
    fn intrinsics_prefer_overlap_then_nearest() {
        let clips = [
            EgoVidClip { name: "v_0_29".into(), start_frame: 0, end_frame: 29, k: k(1.0), fps: None, cost: None },
            EgoVidClip { name: "v_30_119".into(), start_frame: 30, end_frame: 119, k: k(2.0), fps: None, cost: Some(3.0) },
            EgoVidClip { name: "v_300_330".into(), start_frame: 300, end_frame: 330, k: k(3.0), fps: None, cost: None },
        ];
        let refs: Vec<&EgoVidClip> = clips.iter().collect();
        let (i, m) = match_intrinsics(&refs, 30.0, 0.5, 3.5).unwrap();
        assert_eq!((i, m), (1, IntrinsicsMatch::Overlap));
        assert_eq!((refs[i].k.fx, refs[i].cost), (2.0, Some(3.0)));
        assert_eq!(match_intrinsics(&refs, 30.0, 6.0, 9.0), Some((2, IntrinsicsMatch::Nearest)));
        assert!(match_intrinsics(&[], 30.0, 0.0, 3.0).is_none());
    }

    #[test]
    fn a_clips_own_fps_places_its_frames() {
        // Frames 0..29 at 10 fps cover 0-3 s; at the video's 30 fps they would cover 0-1 s.
        let c = EgoVidClip { name: "v_0_29".into(), start_frame: 0, end_frame: 29, k: k(1.0), fps: Some(10.0), cost: None };
        let refs = [&c];
        assert!(matches!(match_intrinsics(&refs, 30.0, 2.0, 2.5), Some((_, IntrinsicsMatch::Overlap))));
        let c30 = EgoVidClip { fps: None, ..c.clone() };
        assert!(matches!(match_intrinsics(&[&c30], 30.0, 2.0, 2.5), Some((_, IntrinsicsMatch::Nearest))));
    }

    #[test]
    fn a_k_for_another_aspect_is_reported_and_not_used() {
        let mut idx = IntrinsicsIndex::default();
        let mk = |name: &str, cx: f64| EgoVidClip {
            name: name.into(),
            start_frame: 0,
            end_frame: 90,
            k: Intrinsics { fx: 500.0, fy: 500.0, cx, cy: 270.0 },
            fps: None,
            cost: None,
        };
        // A 4:3 video is 720 x 540 at a 540-px short side: cx = 900 belongs to a 16:9 (960-wide) frame.
        idx.by_video.insert("v".into(), vec![mk("v_0_90", 360.0), mk("v_90_180", 900.0)]);
        let info = VideoInfo { width: 1440, height: 1080, fps: 30.0, duration: 60.0, frames: None, codec: "h264".into() };
        let mut out = Plan::default();
        let ok = usable_egovid(&idx, "v", &info, &mut out);
        assert_eq!(ok.iter().map(|c| &*c.name).collect::<Vec<_>>(), vec!["v_0_90"]);
        assert_eq!(out.problems.len(), 1);
        assert!(out.problems[0].subject.contains("v_90_180") && out.problems[0].message.contains("another aspect"), "{:?}", out.problems);
    }
}
