//! join: the decode stage's close of each video, in plan order once its units are done. Joins the
//! units' tracks and reconstructions into the video's picks ([`VideoPicks`]) and gives each clip its
//! picked frames, or drops it as `frames_missing` when the decoder gave no frame within half a frame
//! interval of one of its timestamps. Decode counts clips: kept (served from cache when no unit of the
//! video was decoded in this run) and dropped by reason, a failed video's clips included.
//!
//! Decoding itself happens inside the tracker's pass over a unit's frames ([`crate::track::run_unit`]),
//! on the workers; the seconds it took are measured there and added here.

use super::unit::UnitOutcome;
use crate::decode::DecodeCounts;
use crate::place::picks::VideoPicks;
use crate::plan::{ClipPlan, VideoPlan};
use crate::report::{Problem, Reason, StageCounters};
use crate::stage::{Stage, StageName};
use crate::track::TrackUnit;

/// A video whose units are done, or that failed.
pub enum VideoDone<'i> {
    /// Every unit ran: each with its outcome, in unit order.
    Units { vp: &'i VideoPlan, units: &'i [(&'i TrackUnit, &'i UnitOutcome)] },
    /// The video could not be annotated (its problem says why); its clips are dropped.
    Failed(&'i Problem),
}

/// A video's picks and the clips that have all their frames.
pub struct Joined<'i> {
    pub picks: VideoPicks,
    /// Each kept clip, in plan order, with its picks ([`VideoPicks::clip_picks`]).
    pub clips: Vec<(&'i ClipPlan, Vec<usize>)>,
    /// A `frames_missing` problem per dropped clip.
    pub problems: Vec<Problem>,
    /// What the decoder met (corrupt packets, a pre-roll with no frame) and cache entries recomputed.
    pub warnings: Vec<String>,
    /// This run's decoding of the video's units.
    pub decoder: DecodeCounts,
}

/// The decode stage's per-video close.
pub struct DecodeJoin;

impl Stage for DecodeJoin {
    const NAME: StageName = StageName::Decode;
    /// Decoding is timed inside the tracker's pass.
    const TIMED_BY_DRIVER: bool = false;
    type Input<'i> = VideoDone<'i>;
    type Output<'i> = Option<Joined<'i>>;
    type Error = std::convert::Infallible;
    fn run<'i>(&mut self, input: Self::Input<'i>, counters: &mut StageCounters) -> Result<Self::Output<'i>, Self::Error> {
        let (vp, units) = match input {
            VideoDone::Failed(p) => {
                counters.drop(p.reason, p.clips);
                return Ok(None);
            }
            VideoDone::Units { vp, units } => (vp, units),
        };
        let decoded = units.iter().any(|(_, u)| u.decode.is_some());
        counters.seconds += units.iter().map(|(_, u)| u.track.decode_seconds).sum::<f64>();
        let joined: Vec<_> = units.iter().map(|(unit, u)| (*unit, &u.track, u.recon.as_ref().map(|r| &r.hands))).collect();
        let picks = VideoPicks::gather(&vp.entry.uid, &joined);
        let mut out =
            Joined { picks, clips: Vec::new(), problems: Vec::new(), warnings: warnings(vp, units), decoder: DecodeCounts::default() };
        for (_, u) in units {
            out.decoder.add(u.decode.unwrap_or_default());
        }
        for c in &vp.clips {
            match out.picks.clip_picks(c) {
                Ok(p) => {
                    counters.kept += 1;
                    counters.cached += u64::from(!decoded);
                    out.clips.push((c, p));
                }
                Err((planned, found)) => {
                    counters.drop(Reason::FramesMissing, 1);
                    out.problems.push(frames_missing(vp, c, planned, found));
                }
            }
        }
        Ok(Some(out))
    }
}

fn frames_missing(vp: &VideoPlan, c: &ClipPlan, planned: usize, found: usize) -> Problem {
    Problem {
        stage: StageName::Decode,
        reason: Reason::FramesMissing,
        subject: format!("clip {}", c.uid),
        message: format!(
            "video {} has a decoded frame within half a frame interval for {found} of the {planned} planned timestamps (it ends early, is truncated, has a hole in its timestamps or starts without a keyframe); the clip is dropped",
            vp.entry.uid
        ),
        clips: 1,
    }
}

/// A video's warnings: corrupt packets the decoder skipped, cache entries recomputed, and tracking
/// blocks whose pre-roll held no frame.
fn warnings(vp: &VideoPlan, units: &[(&TrackUnit, &UnitOutcome)]) -> Vec<String> {
    let uid = &vp.entry.uid;
    let mut w = Vec::new();
    let corrupt: u64 = units.iter().filter_map(|(_, u)| u.decode).map(|d| d.corrupt_packets).sum();
    if corrupt > 0 {
        w.push(format!(
            "video {uid}: the decoder skipped {corrupt} corrupt packet(s); frames they held are missing, and a clip that needs one is dropped as frames_missing"
        ));
    }
    for (unit, u) in units {
        w.extend(u.corrupt.iter().map(|c| format!("video {uid}: {c}; recomputed")));
        if u.track.preroll_frames == Some(0) {
            w.push(format!(
                "video {uid}: the tracking block from {:.1} s has no decoded frame in its pre-roll ({:.1} .. {:.1} s: a hole in the video's timestamps), so a hand already in view at {:.1} s may be missed in its clips; set [detect] scope = \"video\" to track across the hole",
                unit.keep_from, unit.start, unit.keep_from, unit.keep_from
            ));
        }
    }
    w
}
