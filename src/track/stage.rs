//! stage: the detect stage of one tracking unit ([`DetectStage`]). Its track comes from the cache when
//! the executor found the unit's entry fresh ([`super::TrackCache`]'s load), else from one pass of the
//! tracker over the unit's frames (which decodes them, so decode's seconds are measured inside it, less
//! the detector's and the picks' hand-on),
//! stored under the unit's key. A cached track is decoded again around its picked frames only when a
//! later stage needs those frames (`replay`), running no detector. Either way each picked frame is
//! handed to `on_pick` with its final hands as the pass releases it. Counts the unit as tracked (kept)
//! or cached, and the detector's own seconds.

use super::{run_unit, Hands, Track, TrackError};
use crate::cache::{CacheError, UnitEntry, WorkDir};
use crate::decode::{DecodeCounts, Frame};
use crate::detect::{DetectorPool, Hand};
use crate::plan::{TrackUnit, VideoPlan};
use crate::stage::{Stage, StageCounters, StageName};

#[derive(Debug, thiserror::Error)]
pub enum DetectError {
    #[error(transparent)]
    Track(#[from] TrackError),
    #[error(transparent)]
    Cache(#[from] CacheError),
}

/// What the units of a run share: the work directory, the detectors, the annotation size and decoder
/// threads, and a tick per decoded frame (progress).
pub struct DetectStage<'a> {
    pub work: &'a WorkDir,
    pub pool: &'a DetectorPool,
    pub io: (u32, usize),
    pub tick: &'a (dyn Fn() + Sync),
}

/// One unit, as the detect stage takes it.
pub struct DetectUnit<'i> {
    pub vp: &'i VideoPlan,
    pub unit: &'i TrackUnit,
    /// The unit's entry: where a new track is stored.
    pub entry: &'i UnitEntry,
    /// The unit's track from the cache, when its entry was fresh.
    pub cached: Option<Track>,
    /// Decode a cached track's picked frames again (a later stage needs them).
    pub replay: bool,
    pub on_pick: &'i mut dyn FnMut(&Frame, &[Hand]),
}

/// A unit's track and where it came from.
pub struct Detected {
    pub track: Track,
    /// The detector ran (no fresh track in the cache).
    pub tracked: bool,
    /// What this run's decoding of the unit did; `None` when it was not decoded at all.
    pub decode: Option<DecodeCounts>,
}

impl Stage for DetectStage<'_> {
    const NAME: StageName = StageName::Detect;
    /// Decoding and detecting are one pass: the tracker measures the detector's seconds.
    const TIMED_BY_DRIVER: bool = false;
    type Input<'i> = DetectUnit<'i>;
    type Output<'i> = Detected;
    type Error = DetectError;
    fn run<'i>(&mut self, u: Self::Input<'i>, counters: &mut StageCounters) -> Result<Self::Output<'i>, DetectError> {
        let counts = |t: &Track| Some(DecodeCounts { frames: t.decoded_frames, corrupt_packets: t.corrupt_packets });
        let path = &u.vp.entry.path;
        let out = match u.cached {
            Some(mut track) if u.replay => {
                let replay = run_unit(path, u.unit, self.io, Hands::Replay(&track), u.on_pick, self.tick)?;
                // This run's decoding of it is the replay's (a cached track carries no seconds).
                track.decode_seconds = replay.decode_seconds;
                Detected { track, tracked: false, decode: counts(&replay) }
            }
            Some(track) => Detected { track, tracked: false, decode: None },
            None => {
                let on_pick = u.on_pick;
                let track = self
                    .pool
                    .with(|det| run_unit(path, u.unit, self.io, Hands::Detect(det), on_pick, self.tick))
                    .map_err(TrackError::from)??;
                self.work.store(&u.entry.key, &u.entry.parts, &u.vp.entry.uid, &track, None)?;
                Detected { decode: counts(&track), track, tracked: true }
            }
        };
        if out.tracked {
            counters.kept += 1;
        } else {
            counters.cached += 1;
        }
        counters.seconds += out.track.detect_seconds;
        Ok(out)
    }
}
