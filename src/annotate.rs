//! annotate: one video's decode + detect. Builds the decode segments the tracking scope needs, runs
//! the tracker over the decoded frames, and keeps the hands found on each clip's planned frames.
//!
//! Contract: a [`VideoPlan`] in, a [`VideoAnnotation`] out with one [`ClipResult`] per planned clip, in
//! plan order. A video that cannot be decoded is an error for the whole video (the executor reports
//! and skips it); a clip whose frames the video does not have is a `ClipResult::Missing`.
//! The result depends only on the video and the settings, never on thread count or timing.

use crate::config::TrackScope;
use crate::decode::{sample, DecodeError, Decoder, Event, Frame, Segment};
use crate::detect::{DetectCounts, Hand, HandDetector, Tracker};
use crate::plan::VideoPlan;
use crate::runtime::ModelError;
use std::collections::BTreeMap;
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum AnnotateError {
    #[error(transparent)]
    Decode(#[from] DecodeError),
    #[error(transparent)]
    Model(#[from] ModelError),
}

/// Hands on one planned frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameAnnotation {
    pub frame_index: i64,
    /// The decoded frame's presentation time (seconds).
    pub timestamp: f64,
    pub hands: Vec<Hand>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum ClipResult {
    Frames(Vec<FrameAnnotation>),
    /// The video has no frame for some planned timestamps (it ends early).
    Missing {
        planned: usize,
        found: usize,
    },
}

#[derive(Debug, Clone)]
pub struct VideoAnnotation {
    pub video_id: String,
    /// The annotation frame size: the pixel frame of every box and keypoint.
    pub width: u32,
    pub height: u32,
    pub clips: Vec<ClipResult>,
    pub counts: DetectCounts,
    pub decoded_frames: u64,
    pub corrupt_packets: u64,
    pub decode_seconds: f64,
    pub detect_seconds: f64,
    /// HaMeR crops of every hand on every picked frame, when asked for: `(frame_index, hand, is_right,
    /// 3x256x256 CHW)`, in decode order. The reconstruct stage consumes and clears them.
    pub crops: Vec<(i64, usize, bool, Vec<f32>)>,
    /// Reconstructions by `(frame_index, hand)`, filled by the reconstruct stage.
    pub recon: std::collections::BTreeMap<(i64, usize), crate::reconstruct::Reconstruction>,
}

#[derive(Debug, Clone)]
pub struct AnnotateSettings {
    pub scope: TrackScope,
    pub short_side: u32,
    pub decoder_threads: usize,
    /// Cut HaMeR crops of the hands on picked frames.
    pub crops: bool,
}

/// The decode segments for a scope: the whole video (from 0 to the last window) for `video`, else the
/// clip windows, overlapping ones merged. Target ids are `clip * frames_per_clip + k`.
pub fn segments(vp: &VideoPlan, scope: TrackScope) -> Vec<Segment> {
    let n = vp.clips.first().map_or(0, |c| c.timestamps.len());
    let targets_of = |ci: usize| vp.clips[ci].timestamps.iter().enumerate().map(move |(k, &t)| (t, ci * n + k));
    let mut segs: Vec<Segment> = Vec::new();
    if scope == TrackScope::Video {
        let end = vp.clips.iter().map(|c| c.window_end).fold(0.0, f64::max);
        let mut targets: Vec<(f64, usize)> = (0..vp.clips.len()).flat_map(targets_of).collect();
        targets.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        return vec![Segment { start: 0.0, end, targets }];
    }
    let mut order: Vec<usize> = (0..vp.clips.len()).collect();
    order.sort_by(|&a, &b| vp.clips[a].window_start.total_cmp(&vp.clips[b].window_start).then(a.cmp(&b)));
    for ci in order {
        let c = &vp.clips[ci];
        match segs.last_mut() {
            Some(s) if c.window_start < s.end => {
                s.end = s.end.max(c.window_end);
                s.targets.extend(targets_of(ci));
            }
            _ => segs.push(Segment { start: c.window_start, end: c.window_end, targets: targets_of(ci).collect() }),
        }
    }
    for s in &mut segs {
        s.targets.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    }
    segs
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
    let n = vp.clips.first().map_or(0, |c| c.timestamps.len());
    let segs = segments(vp, settings.scope);
    let mut picked: Vec<Option<FrameAnnotation>> = vec![None; vp.clips.len() * n];
    let mut tracker = Tracker::default();
    let counts_before = det.counts;
    let mut recent: BTreeMap<i64, Vec<Hand>> = BTreeMap::new();
    let mut failure: Option<ModelError> = None;
    let mut detect_seconds = 0.0;
    let scope = settings.scope;
    let mut crops: Vec<(i64, usize, bool, Vec<f32>)> = Vec::new();
    let mut cropped_last: Option<i64> = None;
    let unresolved = sample(&mut dec, &segs, &mut |ev| {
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
                        recent.insert(f.index, h);
                        while recent.len() > 3 {
                            recent.pop_first();
                        }
                    }
                }
            }
            Event::Pick { frame, ids } => {
                let hands = match recent.get(&frame.index) {
                    Some(h) => h.clone(),
                    None if scope == TrackScope::Sampled => match run(det, &mut tracker, frame) {
                        Some(h) => {
                            recent.insert(frame.index, h.clone());
                            while recent.len() > 3 {
                                recent.pop_first();
                            }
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
    let _ = unresolved;
    let clips = (0..vp.clips.len())
        .map(|ci| {
            let frames: Vec<FrameAnnotation> = picked[ci * n..(ci + 1) * n].iter().flatten().cloned().collect();
            if frames.len() == n {
                ClipResult::Frames(frames)
            } else {
                ClipResult::Missing { planned: n, found: frames.len() }
            }
        })
        .collect();
    let total = t0.elapsed().as_secs_f64();
    let c = det.counts;
    Ok(VideoAnnotation {
        video_id: vp.entry.uid.clone(),
        width,
        height,
        clips,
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
        recon: Default::default(),
    })
}
