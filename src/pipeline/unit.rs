//! One tracking unit's work in a build: its track from the cache or from the tracker, and the crops of
//! the hands on its picked frames (cut while the frame is decoded and sent to the reconstructor in
//! batches, [`crate::reconstruct::batch`]). A unit's hands are reconstructed together, in frame order,
//! or not at all: its reconstruct entry holds exactly the hands its picked frames need, computed in the
//! batches a clean build forms, because ONNX Runtime's results for a crop can depend (by an ulp) on its
//! place in its batch.
//! So a unit whose needed hands change (a caption row added, moved or removed in its block) has all of
//! them reconstructed again, and an incremental build equals a clean one byte for byte. A unit whose
//! track is cached is then decoded again around its picked frames only, running no detector.

use super::drive::Driven;
use super::keys::UnitKeys;
use super::{BuildError, DetectorPool};
use crate::cache::{Loaded, WorkDir};
use crate::config::LoadedConfig;
use crate::decode::{DecodeCounts, Frame};
use crate::detect::Hand;
use crate::plan::VideoPlan;
use crate::reconstruct::batch::{Batcher, CropBatch, UnitRecon};
use crate::report::{Reason, StageCounters};
use crate::stage::{Stage, StageName};
use crate::track::{run_unit, Hands, Track, TrackError};
use std::collections::BTreeSet;
use std::sync::mpsc::SyncSender;

/// What the units of a build share.
pub struct UnitCtx<'a> {
    pub cfg: &'a LoadedConfig,
    pub work: &'a WorkDir,
    pub pool: &'a DetectorPool,
    /// `write`: results must come from the cache; nothing runs.
    pub cache_only: bool,
    /// The reconstructor's queue (HaMeR mode).
    pub crops: Option<&'a SyncSender<CropBatch>>,
    pub tick: &'a (dyn Fn() + Sync),
}

/// A unit's results and where they came from.
pub struct UnitOutcome {
    pub track: Track,
    /// The detector ran (no fresh track in the cache).
    pub tracked: bool,
    /// What this run's decoding of the unit did; `None` when it was not decoded at all.
    pub decode: Option<DecodeCounts>,
    /// The unit's cached reconstructions (HaMeR mode), to which the new ones are added.
    pub recon: Option<UnitRecon>,
    /// The reconstruct entry loaded (else it is stored, even empty, once the unit is done).
    pub recon_loaded: bool,
    /// Crops sent to the reconstructor, and needed hands whose reconstruction was cached.
    pub crops_sent: u64,
    pub recon_cached: u64,
    /// Cache entries that were present but did not load (recomputed), in words.
    pub corrupt: Vec<String>,
    /// The detect stage's counters of this unit.
    pub detect: StageCounters,
}

/// The loaded value of a fresh entry; a corrupt entry is noted (to be reported) and treated as missing.
/// A unit's cached track, refused when its frame size is not the annotation size of the video as probed
/// now (an entry of another video, or of this one before it changed).
pub fn load_track(work: &WorkDir, key: &str, vp: &VideoPlan, short_side: u32) -> Loaded<Track> {
    match work.load::<Track>(key) {
        Loaded::Fresh(t) => {
            let want = crate::decode::annotation_size(vp.info.width, vp.info.height, short_side);
            if (t.width, t.height) == want {
                Loaded::Fresh(t)
            } else {
                Loaded::Corrupt(format!(
                    "cache entry {key} (detect) is a track of a {}x{} frame, not of this video's {}x{}",
                    t.width, t.height, want.0, want.1
                ))
            }
        }
        other => other,
    }
}

pub fn fresh_or_note<T>(l: Loaded<T>, corrupt: &mut Vec<String>) -> Option<T> {
    match l {
        Loaded::Fresh(v) => Some(v),
        Loaded::Missing => None,
        Loaded::Corrupt(why) => {
            corrupt.push(why);
            None
        }
    }
}

/// The hands on a unit's picked frames: `(frame_index, hand)`.
pub fn needed_hands(track: &Track, targets: &[f64]) -> BTreeSet<(i64, usize)> {
    targets.iter().filter_map(|&t| track.pick(t)).flat_map(|f| (0..f.hands.len()).map(move |j| (f.index, j))).collect()
}

impl From<TrackError> for BuildError {
    fn from(e: TrackError) -> Self {
        match e {
            TrackError::Decode(d) => BuildError::Video { reason: Reason::UnreadableVideo, source: Box::new(d) },
            TrackError::Model(m) => BuildError::Video { reason: Reason::ModelError, source: Box::new(m) },
        }
    }
}

fn missing_from_cache(what: &[String]) -> BuildError {
    let what = if what.is_empty() { "no cache entry".to_owned() } else { what.join("; ") };
    BuildError::Video {
        reason: Reason::UnreadableVideo,
        source: format!("this video's annotate results are missing from the work directory ({what}): re-run the annotate shard that holds it (or a full build)").into(),
    }
}

/// The detect stage of one tracking unit: its track from the cache, or from one pass of the tracker over
/// its frames (which decodes them, so decode's seconds are measured inside it). Counts the unit as
/// tracked (kept) or cached, and the detector's own seconds.
pub struct TrackStage<'c>(pub &'c UnitCtx<'c>);

impl Stage for TrackStage<'_> {
    const NAME: StageName = StageName::Detect;
    const TIMED_BY_DRIVER: bool = false;
    /// `(job, video, unit)`: the job numbers the unit's crop batches.
    type Input<'i> = (usize, &'i VideoPlan, &'i UnitKeys);
    type Output<'i> = UnitOutcome;
    type Error = BuildError;
    fn run<'i>(&mut self, (job, vp, k): Self::Input<'i>, counters: &mut StageCounters) -> Result<Self::Output<'i>, BuildError> {
        let u = unit_job(self.0, job, vp, k)?;
        if u.tracked {
            counters.kept += 1;
        } else {
            counters.cached += 1;
        }
        counters.seconds += u.track.detect_seconds;
        Ok(u)
    }
}

/// One unit on a worker thread: the detect stage driven for it, its counters handed back with the
/// outcome (the executor merges them in unit order).
pub fn run_job(ctx: &UnitCtx, job: usize, vp: &VideoPlan, k: &UnitKeys) -> Result<UnitOutcome, BuildError> {
    let mut d = Driven::new(TrackStage(ctx));
    let mut u = d.run((job, vp, k))?;
    u.detect = d.into_counters();
    Ok(u)
}

fn unit_job(ctx: &UnitCtx, job: usize, vp: &VideoPlan, k: &UnitKeys) -> Result<UnitOutcome, BuildError> {
    let mut corrupt = Vec::new();
    let cached = fresh_or_note(load_track(ctx.work, &k.track_key, vp, ctx.cfg.config.decode.short_side), &mut corrupt);
    let loaded: Option<Option<UnitRecon>> = k.recon.as_ref().map(|(key, _)| fresh_or_note(ctx.work.load::<UnitRecon>(key), &mut corrupt));
    let recon_loaded = loaded.as_ref().is_some_and(Option::is_some);
    let recon: Option<UnitRecon> = loaded.map(Option::unwrap_or_default);
    let have = recon.as_ref();
    // Whether the cached track's picked frames need other hands than the entry holds (then all of them
    // are reconstructed again, in a clean build's batches).
    let lacking =
        cached.as_ref().is_some_and(|t| have.is_some_and(|h| !needed_hands(t, &k.unit.targets).iter().copied().eq(h.keys().copied())));
    if ctx.cache_only && (cached.is_none() || lacking || (have.is_some() && !recon_loaded)) {
        return Err(missing_from_cache(&corrupt));
    }
    let mut batcher = ctx.crops.filter(|_| have.is_some()).map(|tx| Batcher::new(job, ctx.cfg.config.reconstruct.batch_size, tx));
    let kernel = ctx.cfg.config.reconstruct.crop;
    let mut cut = |frame: &Frame, hands: &[Hand]| {
        if let Some(b) = batcher.as_mut() {
            b.cut(frame, hands, kernel);
        }
    };
    let d = &ctx.cfg.config.decode;
    let io = (d.short_side, d.decoder_threads);
    let counts = |t: &Track| Some(DecodeCounts { frames: t.decoded_frames, corrupt_packets: t.corrupt_packets });
    let (track, tracked, decode) = match cached {
        Some(t) if lacking => {
            let replay = run_unit(&vp.entry.path, &k.unit, io, Hands::Replay(&t), &mut cut, ctx.tick)?;
            (t, false, counts(&replay))
        }
        Some(t) => (t, false, None),
        None => {
            let t = ctx.pool.with(|det| run_unit(&vp.entry.path, &k.unit, io, Hands::Detect(det), &mut cut, ctx.tick))??;
            ctx.work.store(&k.track_key, &k.track_parts, &vp.entry.uid, &t, None)?;
            let c = counts(&t);
            (t, true, c)
        }
    };
    let crops_sent = batcher.map(Batcher::finish).unwrap_or(0);
    let needed = if recon.is_some() { needed_hands(&track, &k.unit.targets).len() as u64 } else { 0 };
    let mut track = track;
    track.keep_picked(&k.unit.targets);
    let recon_cached = needed.saturating_sub(crops_sent);
    Ok(UnitOutcome {
        track,
        tracked,
        decode,
        recon,
        recon_loaded,
        crops_sent,
        recon_cached,
        corrupt,
        detect: StageCounters::of(StageName::Detect),
    })
}
