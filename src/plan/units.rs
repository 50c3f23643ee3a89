//! units: a video's tracking units, planned from its clips' timestamps and the detect settings. A unit
//! is one stretch of the video tracked in one pass with a fresh tracker (the detect stage's unit of
//! work and of its cache, and reconstruct's: one entry per unit each). Which units a video has depends
//! on the scope (`video`: the whole video, or 60-s blocks of a long one; `window`: fixed blocks holding
//! a planned frame; `clip`/`sampled`: each clip's window), never on the thread count; a `video` or
//! `window` unit's identity does not depend on the caption rows, so new rows find their tracks.
//!
//! Contract: pure; a [`VideoPlan`] and a [`DetectConfig`] in, the units in time order out.

use crate::config::{DetectConfig, TrackScope, AUTO_VIDEO_SHARE};
use crate::decode::Segment;
use crate::plan::{ClipPlan, VideoPlan};
use sha2::{Digest, Sha256};

/// One stretch of a video tracked in one pass with a fresh tracker.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackUnit {
    /// The block number (`window`), 0 (`video`), or the window's rank (`clip`, `sampled`).
    pub index: u32,
    /// Decoding and tracking start here (seconds).
    pub start: f64,
    /// Frames before this are tracked but not recorded (the pre-roll).
    pub keep_from: f64,
    /// Recorded through the first frame at or after this (`f64::INFINITY`: the video's end).
    pub end: f64,
    /// Tracked this long past `end` (seconds) without recording: hands acquired there are tracked
    /// back onto the unit's last frames, as one pass through the whole video would (`video` and `window`
    /// blocks; the pass stops it once it can no longer change the unit's frames).
    pub postroll: f64,
    /// The planned timestamps picked from this unit, sorted.
    pub targets: Vec<f64>,
    pub scope: TrackScope,
}

impl TrackUnit {
    /// The frames decoding the unit is expected to take (its span, its post-roll and the first frame
    /// past them), for the progress bar: an estimate, settled when the unit ends.
    pub fn frames_estimate(&self, duration: f64, fps: f64) -> u64 {
        let duration = duration.max(0.0);
        let span = ((self.end + self.postroll).min(duration) - self.start.min(duration)).max(0.0);
        (span * fps).max(0.0) as u64 + 1
    }

    /// The decode segment of the unit: its span, its targets numbered in order.
    pub fn segment(&self) -> Segment {
        Segment {
            start: self.start,
            end: self.end + self.postroll,
            targets: self.targets.iter().enumerate().map(|(i, &t)| (t, i)).collect(),
        }
    }

    /// What the unit's track depends on besides the video and the detector, in words (a cache key part).
    /// Clip-bound scopes name their timestamps; `video` and `window` do not depend on them.
    pub fn identity(&self, d: &DetectConfig) -> String {
        match self.scope {
            TrackScope::Video if self.end.is_infinite() && self.start == 0.0 => "whole video".into(),
            TrackScope::Video => format!(
                "video block {} of {} s, pre-roll {} s, post-roll {} s",
                self.index, d.video_block_seconds, d.preroll_seconds, self.postroll
            ),
            TrackScope::Window | TrackScope::Auto => {
                format!("block {} of {} s, pre-roll {} s, post-roll {} s", self.index, d.block_seconds, d.preroll_seconds, self.postroll)
            }
            TrackScope::Clip | TrackScope::Sampled => {
                let bytes: Vec<u8> = self.targets.iter().flat_map(|t| t.to_bits().to_le_bytes()).collect();
                format!("{} window {}..{} timestamps {}", self.scope.name(), self.start, self.end, hex::encode(Sha256::digest(&bytes)))
            }
        }
    }
}

/// The distinct planned timestamps of a video, sorted.
pub fn planned_times(vp: &VideoPlan) -> Vec<f64> {
    let mut t: Vec<f64> = vp.clips.iter().flat_map(|c| c.timestamps()).collect();
    t.sort_by(f64::total_cmp);
    t.dedup_by(|a, b| a.total_cmp(b).is_eq());
    t
}

/// The seconds of video the `window` units of `times` track (pre-rolls included, overlaps once).
fn window_span(times: &[f64], d: &DetectConfig) -> f64 {
    let mut covered = 0.0;
    let mut reach = f64::NEG_INFINITY;
    for u in window_units(times, d) {
        let from = u.start.max(reach);
        covered += (u.end - from).max(0.0);
        reach = reach.max(u.end);
    }
    covered
}

/// The scope a video is tracked with: the configured one, with `auto` decided for this video (`video`
/// when its blocks would cover at least [`AUTO_VIDEO_SHARE`] of its duration).
pub fn video_scope(vp: &VideoPlan, d: &DetectConfig) -> TrackScope {
    scope_for(&planned_times(vp), vp.info.duration, d)
}

/// [`video_scope`] for a video of `duration` seconds with these sorted planned times.
pub fn scope_for(times: &[f64], duration: f64, d: &DetectConfig) -> TrackScope {
    match d.scope {
        TrackScope::Auto if duration.is_finite() && duration > 0.0 && window_span(times, d) >= AUTO_VIDEO_SHARE * duration => {
            TrackScope::Video
        }
        TrackScope::Auto => TrackScope::Window,
        s => s,
    }
}

/// The tracking units of a video for the configured scope, in time order.
pub fn units(vp: &VideoPlan, d: &DetectConfig) -> Vec<TrackUnit> {
    let times = planned_times(vp);
    let scope = scope_for(&times, vp.info.duration, d);
    let unit = |index, start: f64, keep_from, end, targets| TrackUnit {
        index,
        start: start.max(0.0),
        keep_from,
        end,
        postroll: 0.0,
        targets,
        scope,
    };
    match scope {
        TrackScope::Video if times.is_empty() => Vec::new(),
        TrackScope::Video => video_units(&times, vp.info.duration, d),
        TrackScope::Window | TrackScope::Auto => window_units(&times, d),
        TrackScope::Clip | TrackScope::Sampled => {
            let mut order: Vec<&ClipPlan> = vp.clips.iter().collect();
            order.sort_by(|a, b| a.window_start.total_cmp(&b.window_start).then(a.uid.cmp(&b.uid)));
            let mut out: Vec<TrackUnit> = Vec::new();
            for c in order {
                match out.last_mut() {
                    Some(u) if c.window_start < u.end => {
                        u.end = u.end.max(c.window_end);
                        u.targets.extend(c.timestamps());
                    }
                    _ => out.push(unit(out.len() as u32, c.window_start, c.window_start, c.window_end, c.timestamps())),
                }
            }
            for u in &mut out {
                u.targets.sort_by(f64::total_cmp);
                u.targets.dedup_by(|a, b| a.total_cmp(b).is_eq());
            }
            out
        }
    }
}

/// The `video` scope's units for sorted planned times: the whole video as one unit, or, for a video
/// longer than one and a half `video_block_seconds`, the blocks of that grid holding a planned frame
/// (the last one to the video's end), each tracked from `preroll_seconds` before it to
/// `backtrack_seconds` after it, so blocks run side by side. The grid depends on the duration only.
pub fn video_units(times: &[f64], duration: f64, d: &DetectConfig) -> Vec<TrackUnit> {
    let len = d.video_block_seconds;
    let blocks = if len > 0.0 && duration.is_finite() { (duration / len).round().max(1.0) as u32 } else { 1 };
    let mut out: Vec<TrackUnit> = Vec::new();
    for &t in times {
        let b = ((t.max(0.0) / len).floor() as u32).min(blocks - 1);
        match out.last_mut() {
            Some(u) if u.index == b => u.targets.push(t),
            _ => {
                // One block (b = 0, the last): from 0 to the end, no pre-roll or post-roll.
                let from = b as f64 * len;
                let last = b + 1 == blocks;
                out.push(TrackUnit {
                    index: b,
                    start: (from - d.preroll_seconds).max(0.0),
                    keep_from: from,
                    end: if last { f64::INFINITY } else { from + len },
                    postroll: if last { 0.0 } else { d.backtrack_seconds },
                    targets: vec![t],
                    scope: TrackScope::Video,
                });
            }
        }
    }
    out
}

/// The `window` scope's units for sorted planned times: the fixed blocks holding one, each starting its
/// pre-roll before the block and tracked `backtrack_seconds` past it, unrecorded (a hand first found
/// there is tracked back onto the block's last frames, as tracking through would; the pass stops that
/// post-roll as soon as it can no longer change the block's frames).
pub fn window_units(times: &[f64], d: &DetectConfig) -> Vec<TrackUnit> {
    let mut out: Vec<TrackUnit> = Vec::new();
    for &t in times {
        let b = (t.max(0.0) / d.block_seconds).floor() as u32;
        match out.last_mut() {
            Some(u) if u.index == b => u.targets.push(t),
            _ => {
                let from = b as f64 * d.block_seconds;
                let start = (from - d.preroll_seconds).max(0.0);
                out.push(TrackUnit {
                    index: b,
                    start,
                    keep_from: from,
                    end: from + d.block_seconds,
                    postroll: d.backtrack_seconds,
                    targets: vec![t],
                    scope: TrackScope::Window,
                });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_units_are_fixed_blocks_whatever_the_clips() {
        let d = DetectConfig { scope: TrackScope::Window, block_seconds: 10.0, preroll_seconds: 3.0, ..Default::default() };
        let u = window_units(&[1.0, 9.9, 10.0, 35.0], &d);
        let got: Vec<(u32, f64, f64, f64, usize)> = u.iter().map(|u| (u.index, u.start, u.keep_from, u.end, u.targets.len())).collect();
        assert_eq!(got, vec![(0, 0.0, 0.0, 10.0, 2), (1, 7.0, 10.0, 20.0, 1), (3, 27.0, 30.0, 40.0, 1)]);
        // Each tracked on past its end, as far as a hand found there could be tracked back.
        assert!(u.iter().all(|u| u.postroll == d.backtrack_seconds && u.segment().end == u.end + d.backtrack_seconds));
        assert_eq!(u[1].identity(&d), format!("block 1 of 10 s, pre-roll 3 s, post-roll {} s", d.backtrack_seconds));
        // Another set of rows in the same blocks gives the same units, so the same tracks.
        let v = window_units(&[2.0, 12.0, 31.0], &d);
        assert_eq!(u.iter().map(|u| u.identity(&d)).collect::<Vec<_>>(), v.iter().map(|u| u.identity(&d)).collect::<Vec<_>>());
    }

    #[test]
    fn a_long_video_is_tracked_as_long_blocks_and_a_short_one_whole() {
        let d = DetectConfig {
            scope: TrackScope::Video,
            video_block_seconds: 60.0,
            preroll_seconds: 1.5,
            backtrack_seconds: 2.0,
            ..Default::default()
        };
        let times: Vec<f64> = (0..80).map(|k| 3.0 * k as f64).collect();
        // 240 s: four blocks, each with its pre-roll and post-roll; the last one runs to the end.
        let u = video_units(&times, 240.0, &d);
        let got: Vec<(u32, f64, f64, f64, f64, usize)> =
            u.iter().map(|u| (u.index, u.start, u.keep_from, u.end, u.postroll, u.targets.len())).collect();
        assert_eq!(
            got,
            vec![
                (0, 0.0, 0.0, 60.0, 2.0, 20),
                (1, 58.5, 60.0, 120.0, 2.0, 20),
                (2, 118.5, 120.0, 180.0, 2.0, 20),
                (3, 178.5, 180.0, f64::INFINITY, 0.0, 20)
            ]
        );
        assert_eq!(u[1].segment().end, 122.0, "decoding runs through the post-roll");
        assert_eq!(u[1].identity(&d), "video block 1 of 60 s, pre-roll 1.5 s, post-roll 2 s");
        // 250 s: the 70-s rest is the last block; 80 s: one unit, the whole video, as before.
        assert_eq!(video_units(&times, 250.0, &d).last().map(|u| (u.keep_from, u.end)), Some((180.0, f64::INFINITY)));
        let whole = video_units(&times[..27], 80.0, &d);
        assert_eq!(whole.len(), 1);
        assert_eq!((whole[0].start, whole[0].end, whole[0].identity(&d).as_str()), (0.0, f64::INFINITY, "whole video"));
        // 0: never split; no duration: one unit; blocks without a planned frame do not run.
        assert_eq!(video_units(&times, 240.0, &DetectConfig { video_block_seconds: 0.0, ..d.clone() }).len(), 1);
        assert_eq!(video_units(&times, f64::NAN, &d).len(), 1);
        assert_eq!(video_units(&[10.0, 200.0], 240.0, &d).iter().map(|u| u.index).collect::<Vec<_>>(), vec![0, 3]);
    }

    #[test]
    fn auto_tracks_a_densely_captioned_video_as_one_unit() {
        let d = DetectConfig { scope: TrackScope::Auto, block_seconds: 5.0, preroll_seconds: 1.0, ..Default::default() };
        // Blocks 0, 1 and 3 of a 40-s video: 0-5, 4-10 (its pre-roll counted once), 14-20: 16 s.
        assert_eq!(window_span(&[1.0, 9.0, 16.0], &d), 16.0);
        assert_eq!(scope_for(&[1.0, 9.0, 16.0], 40.0, &d), TrackScope::Window);
        // A clip every 3 s: every block, the whole video.
        let dense: Vec<f64> = (0..13).map(|k| 3.0 * k as f64).collect();
        assert_eq!(scope_for(&dense, 40.0, &d), TrackScope::Video);
        assert_eq!(scope_for(&dense, f64::NAN, &d), TrackScope::Window, "no duration: blocks");
        let w = DetectConfig { scope: TrackScope::Window, ..d };
        assert_eq!(scope_for(&dense, 40.0, &w), TrackScope::Window, "an explicit scope is kept");
    }
}
