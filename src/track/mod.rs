//! track: the detect stage. Cuts a video into tracking units (per the scope), runs the hand tracker
//! over each unit's frames and records every tracked frame's hands: the unit's [`Track`].
//!
//! Contract: a [`TrackUnit`] in, a [`Track`] out. For the `video` and `window` scopes (and `auto`, which
//! picks one of them per video) a unit's track depends only on the video, the detector and its
//! settings, never on the caption rows: rows choose which units run and which of their frames are
//! picked ([`Track::pick`]), so new rows on a tracked video run no detector. Units are independent of
//! each other (each starts with an empty tracker), so they run side by side, on one video as on many,
//! with the same result. Within a unit, a hand the palm detector acquires is tracked backwards over
//! the unit's latest frames (`backtrack_seconds`, held in memory for that). `on_pick` sees each picked
//! frame with its final hands, once, in frame order: when it leaves that hold (the reconstruct stage
//! cuts its crops there, so no frame is kept longer). A track serialises exactly (the stage cache
//! stores it).

use crate::decode::DecodeError;
use crate::detect::{DetectCounts, Hand};
use crate::runtime::ModelError;
use serde::{Deserialize, Serialize};

#[derive(Debug, thiserror::Error)]
pub enum TrackError {
    #[error(transparent)]
    Decode(#[from] DecodeError),
    #[error(transparent)]
    Model(#[from] ModelError),
}

impl crate::stage::Cached for Track {
    const STAGE: crate::stage::StageName = crate::stage::StageName::Detect;
    const OWN_PARTS: &'static [&'static str] = &[crate::cache::stage::UNIT_PART];
    fn frame_size(&self) -> Option<(u32, u32)> {
        Some((self.width, self.height))
    }
}

/// Hands on one tracked frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackFrame {
    pub index: i64,
    /// Presentation time (seconds).
    pub time: f64,
    pub hands: Vec<Hand>,
}

/// One unit's result: every recorded frame's hands, in presentation order.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Track {
    /// The annotation frame size: the pixel frame of every box and keypoint.
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    pub frames: Vec<TrackFrame>,
    pub counts: DetectCounts,
    pub decoded_frames: u64,
    pub corrupt_packets: u64,
    /// `window` scope: the frames the tracker saw in the unit's pre-roll (none: a hole in the video's
    /// timestamps there, so hands already in view at the block's start had no frames to be acquired on).
    pub preroll_frames: Option<u32>,
    #[serde(skip)]
    pub decode_seconds: f64,
    #[serde(skip)]
    pub detect_seconds: f64,
}

/// The frame nearest `t` among `frames` (sorted by time; ties go to the earlier), if within half a
/// frame interval plus a millisecond: the same rule as [`crate::decode::sample`]'s picks.
pub fn pick_in(frames: &[TrackFrame], fps: f64, t: f64) -> Option<&TrackFrame> {
    let tolerance = 0.5 / fps + 1e-3;
    let i = frames.partition_point(|f| f.time < t);
    let best = match (i.checked_sub(1).map(|j| &frames[j]), frames.get(i)) {
        (Some(b), Some(a)) if t - b.time <= a.time - t => b,
        (_, Some(a)) => a,
        (Some(b), None) => b,
        (None, None) => return None,
    };
    ((best.time - t).abs() <= tolerance).then_some(best)
}

impl Track {
    pub fn pick(&self, t: f64) -> Option<&TrackFrame> {
        pick_in(&self.frames, self.fps, t)
    }

    /// Keeps only the frames picked for `targets` (what assembly needs), so a finished unit holds a
    /// few frames, not its whole block. [`Track::pick`] gives the same frames afterwards.
    pub fn keep_picked(&mut self, targets: &[f64]) {
        let keep: std::collections::BTreeSet<i64> = targets.iter().filter_map(|&t| self.pick(t)).map(|f| f.index).collect();
        self.frames.retain(|f| keep.contains(&f.index));
        self.frames.shrink_to_fit();
    }
}

/// The units are planned with the clips ([`crate::plan::units`]); re-exported where the tracker reads them.
pub use crate::plan::units::{planned_times, scope_for, units, video_scope, video_units, window_units, TrackUnit};

mod cached;
mod pass;
mod stage;
pub use cached::TrackCache;
pub use pass::{run_unit, Hands};
pub use stage::{DetectError, DetectStage, DetectUnit, Detected};

#[cfg(test)]
mod tests {
    use super::*;

    fn frames(times: &[f64]) -> Vec<TrackFrame> {
        times.iter().enumerate().map(|(i, &t)| TrackFrame { index: i as i64, time: t, hands: Vec::new() }).collect()
    }

    #[test]
    fn picks_are_the_nearest_frame_within_half_a_frame_ties_to_the_earlier() {
        let f = frames(&[0.0, 0.1, 0.2, 0.5]);
        assert_eq!(pick_in(&f, 10.0, 0.12).unwrap().index, 1);
        assert_eq!(pick_in(&f, 10.0, 0.15).unwrap().index, 1, "a tie goes to the earlier frame");
        assert_eq!(pick_in(&f, 10.0, 0.16).unwrap().index, 2);
        assert!(pick_in(&f, 10.0, 0.35).is_none(), "in a hole: no distant frame");
        assert_eq!(pick_in(&f, 10.0, 0.54).unwrap().index, 3, "after the last frame, within half a frame");
        assert!(pick_in(&f, 10.0, 0.6).is_none());
        assert!(pick_in(&[], 10.0, 0.0).is_none());
    }
}
