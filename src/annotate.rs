//! annotate: one video's decode + detect. Builds the decode segments the tracking scope needs, runs
//! the tracker over the decoded frames, and keeps the hands found on every planned timestamp.
//!
//! Contract: a [`VideoPlan`] in, a [`VideoAnnotation`] out: one [`Pick`] per distinct planned timestamp
//! of the video (clips sharing a timestamp share its pick), from which [`VideoAnnotation::clip_frames`]
//! gives each clip its frames. A video that cannot be decoded is an error for the whole video (the
//! executor reports and skips it); a timestamp the video has no frame for has no pick, and the clips
//! needing it are dropped as `frames_missing`. The result depends only on the video and the settings,
//! never on thread count or timing, and it serialises exactly (the stage cache stores it).

use crate::config::TrackScope;
use crate::decode::{sample, DecodeError, Decoder, Event, Frame, Segment};
use crate::detect::{DetectCounts, Hand, HandDetector, Tracker};
use crate::plan::{ClipPlan, VideoPlan};
use crate::reconstruct::Reconstruction;
use crate::runtime::ModelError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum AnnotateError {
    #[error(transparent)]
    Decode(#[from] DecodeError),
    #[error(transparent)]
    Model(#[from] ModelError),
}

/// Hands on one decoded frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameAnnotation {
    pub frame_index: i64,
    /// The decoded frame's presentation time (seconds).
    pub timestamp: f64,
    pub hands: Vec<Hand>,
}

/// The frame picked for one planned timestamp.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pick {
    pub planned: f64,
    pub frame: FrameAnnotation,
}

/// One HaMeR crop: `(frame_index, hand, is_right, 3x256x256 CHW)`.
pub type Crop = (i64, usize, bool, Vec<f32>);

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct VideoAnnotation {
    pub video_id: String,
    /// The annotation frame size: the pixel frame of every box and keypoint.
    pub width: u32,
    pub height: u32,
    /// Sorted by planned time.
    pub picks: Vec<Pick>,
    pub counts: DetectCounts,
    pub decoded_frames: u64,
    pub corrupt_packets: u64,
    #[serde(skip)]
    pub decode_seconds: f64,
    #[serde(skip)]
    pub detect_seconds: f64,
    /// HaMeR crops of every hand on every picked frame, when asked for, in decode order. The reconstruct
    /// stage consumes them.
    #[serde(skip)]
    pub crops: Vec<Crop>,
    /// Reconstructions by `(frame_index, hand)`, filled by the reconstruct stage.
    #[serde(skip)]
    pub recon: BTreeMap<(i64, usize), Reconstruction>,
}

impl VideoAnnotation {
    /// A clip's frames, in order; `Err((planned, found))` when the video lacks some.
    pub fn clip_frames(&self, clip: &ClipPlan) -> Result<Vec<FrameAnnotation>, (usize, usize)> {
        let frames: Vec<FrameAnnotation> = clip
            .timestamps
            .iter()
            .filter_map(|t| self.picks.binary_search_by(|p| p.planned.total_cmp(t)).ok().map(|i| self.picks[i].frame.clone()))
            .collect();
        if frames.len() == clip.timestamps.len() {
            Ok(frames)
        } else {
            Err((clip.timestamps.len(), frames.len()))
        }
    }
}

#[derive(Debug, Clone)]
pub struct AnnotateSettings {
    pub scope: TrackScope,
    pub short_side: u32,
    pub decoder_threads: usize,
    /// Cut HaMeR crops of the hands on picked frames.
    pub crops: bool,
}

/// The distinct planned timestamps of a video, sorted.
pub fn planned_times(vp: &VideoPlan) -> Vec<f64> {
    let mut t: Vec<f64> = vp.clips.iter().flat_map(|c| c.timestamps.iter().copied()).collect();
    t.sort_by(f64::total_cmp);
    t.dedup_by(|a, b| a.total_cmp(b).is_eq());
    t
}

/// The decode segments for a scope: the whole video (from 0 to the last window) for `video`, else the
/// clip windows, overlapping ones merged. Target ids index [`planned_times`].
pub fn segments(vp: &VideoPlan, scope: TrackScope) -> Vec<Segment> {
    let times = planned_times(vp);
    let id_of = |t: f64| times.binary_search_by(|x| x.total_cmp(&t)).expect("planned time listed");
    if scope == TrackScope::Video {
        let end = vp.clips.iter().map(|c| c.window_end).fold(0.0, f64::max);
        return vec![Segment { start: 0.0, end, targets: times.iter().enumerate().map(|(i, &t)| (t, i)).collect() }];
    }
    let mut order: Vec<&ClipPlan> = vp.clips.iter().collect();
    order.sort_by(|a, b| a.window_start.total_cmp(&b.window_start).then(a.uid.cmp(&b.uid)));
    let mut segs: Vec<Segment> = Vec::new();
    for c in order {
        let ts = c.timestamps.iter().map(|&t| (t, id_of(t)));
        match segs.last_mut() {
            Some(s) if c.window_start < s.end => {
                s.end = s.end.max(c.window_end);
                s.targets.extend(ts);
            }
            _ => segs.push(Segment { start: c.window_start, end: c.window_end, targets: ts.collect() }),
        }
    }
    for s in &mut segs {
        s.targets.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        s.targets.dedup_by(|a, b| a.1 == b.1);
    }
    segs
}

fn remember(recent: &mut BTreeMap<i64, Vec<Hand>>, index: i64, hands: Vec<Hand>) {
    recent.insert(index, hands);
    while recent.len() > 3 {
        recent.pop_first();
    }
}

/// Decodes and detects one video. `keep` receives every picked frame (for preview and later stages).
pub fn annotate_video(
    vp: &VideoPlan,
    settings: &AnnotateSettings,
    det: &mut HandDetector,
    keep: &mut dyn FnMut(&Frame),
) -> Result<VideoAnnotation, AnnotateError> {
    let t0 = Instant::now();
    let mut dec = Decoder::open(&vp.entry.path, settings.short_side, settings.decoder_threads)?;
    let (width, height) = dec.out_size();
    let times = planned_times(vp);
    let segs = segments(vp, settings.scope);
    let mut picked: Vec<Option<FrameAnnotation>> = vec![None; times.len()];
    let mut tracker = Tracker::default();
    let counts_before = det.counts;
    let mut recent: BTreeMap<i64, Vec<Hand>> = BTreeMap::new();
    let mut failure: Option<ModelError> = None;
    let mut detect_seconds = 0.0;
    let scope = settings.scope;
    let mut crops: Vec<Crop> = Vec::new();
    let mut cropped_last: Option<i64> = None;
    sample(&mut dec, &segs, &mut |ev| {
        if failure.is_some() {
            return;
        }
        let mut run = |det: &mut HandDetector, tracker: &mut Tracker, f: &Frame| -> Option<Vec<Hand>> {
            let t = Instant::now();
            let r = det.track(&f.image, tracker);
            detect_seconds += t.elapsed().as_secs_f64();
            r.map_err(|e| failure = Some(e)).ok()
        };
        match ev {
            Event::SegmentStart(_) => {
                if scope != TrackScope::Video {
                    tracker.reset();
                }
                recent.clear();
            }
            Event::Frame(f) => {
                if scope != TrackScope::Sampled {
                    if let Some(h) = run(det, &mut tracker, f) {
                        remember(&mut recent, f.index, h);
                    }
                }
            }
            Event::Pick { frame, ids } => {
                let hands = match recent.get(&frame.index) {
                    Some(h) => h.clone(),
                    None if scope == TrackScope::Sampled => match run(det, &mut tracker, frame) {
                        Some(h) => {
                            remember(&mut recent, frame.index, h.clone());
                            h
                        }
                        None => return,
                    },
                    None => Vec::new(),
                };
                keep(frame);
                if settings.crops && cropped_last != Some(frame.index) {
                    cropped_last = Some(frame.index);
                    for (j, h) in hands.iter().enumerate() {
                        crops.push((
                            frame.index,
                            j,
                            h.is_right,
                            crate::reconstruct::crop::hamer_crop(&frame.image, h.box_center, h.box_size, h.is_right),
                        ));
                    }
                }
                for &id in ids {
                    picked[id] = Some(FrameAnnotation { frame_index: frame.index, timestamp: frame.time, hands: hands.clone() });
                }
            }
        }
    })?;
    if let Some(e) = failure {
        return Err(e.into());
    }
    crops.sort_by_key(|c| (c.0, c.1));
    let picks = times.iter().zip(picked).filter_map(|(&planned, f)| f.map(|frame| Pick { planned, frame })).collect();
    let total = t0.elapsed().as_secs_f64();
    let c = det.counts;
    Ok(VideoAnnotation {
        video_id: vp.entry.uid.clone(),
        width,
        height,
        picks,
        counts: DetectCounts {
            frames: c.frames - counts_before.frames,
            palm_runs: c.palm_runs - counts_before.palm_runs,
            landmark_runs: c.landmark_runs - counts_before.landmark_runs,
        },
        decoded_frames: dec.decoded_frames,
        corrupt_packets: dec.corrupt_packets,
        decode_seconds: (total - detect_seconds).max(0.0),
        detect_seconds,
        crops,
        recon: BTreeMap::new(),
    })
}

/// HaMeR crops for an already detected video (a cached detection meeting a new reconstructor): decodes
/// only the picked frames' windows and cuts each cached hand's crop, running no detector.
pub fn recrop_video(vp: &VideoPlan, ann: &VideoAnnotation, settings: &AnnotateSettings) -> Result<Vec<Crop>, AnnotateError> {
    let mut dec = Decoder::open(&vp.entry.path, settings.short_side, settings.decoder_threads)?;
    let segs = segments(vp, TrackScope::Sampled);
    let by_index: BTreeMap<i64, &FrameAnnotation> = ann.picks.iter().map(|p| (p.frame.frame_index, &p.frame)).collect();
    let mut crops: Vec<Crop> = Vec::new();
    let mut done = std::collections::BTreeSet::new();
    sample(&mut dec, &segs, &mut |ev| {
        if let Event::Pick { frame, .. } = ev {
            if let Some(f) = by_index.get(&frame.index) {
                if done.insert(frame.index) {
                    for (j, h) in f.hands.iter().enumerate() {
                        crops.push((
                            frame.index,
                            j,
                            h.is_right,
                            crate::reconstruct::crop::hamer_crop(&frame.image, h.box_center, h.box_size, h.is_right),
                        ));
                    }
                }
            }
        }
    })?;
    // Decode order of picks can differ from the video pass; order crops canonically.
    crops.sort_by_key(|c| (c.0, c.1));
    Ok(crops)
}
