//! unit: one tracking unit's work in a build, on a worker thread: the one planner
//! ([`crate::cache::stage::plan_unit`], what `status` explains) judges and loads the unit's cached
//! entries, reconstruct says whether its entry lacks hands ([`ReconUnit::lacks`]), and the executor drives the detect stage ([`DetectStage`]) with
//! reconstruct's crop cut as the pass's `on_pick` (crops are cut while the frame is decoded and sent
//! to the reconstructor in batches, [`crate::reconstruct::batch`]). A unit's hands are reconstructed
//! together, in frame order, or not at all: its reconstruct entry holds exactly the hands its picked
//! frames need, computed in the batches a clean build forms, because ONNX Runtime's results for a crop
//! can depend (by an ulp) on its place in its batch. So a unit whose needed hands change (a caption row
//! added, moved or removed in its block) has all of them reconstructed again, and an incremental build
//! equals a clean one byte for byte. A unit whose track is cached is then decoded again around its
//! picked frames only, running no detector.

use super::super::drive::Driven;
use super::super::BuildError;
use super::CachedStages;
use crate::cache::stage::{plan_unit, Planner, Verdict};
use crate::cache::{UnitKeys, WorkDir};
use crate::config::LoadedConfig;
use crate::decode::DecodeCounts;
use crate::detect::DetectorPool;
use crate::plan::VideoPlan;
use crate::reconstruct::batch::{Batcher, CropBatch, ReconUnit, UnitHands, UnitRecon};
use crate::report::{Reason, StageCounters};
use crate::stage::Cached;
use crate::track::{DetectError, DetectStage, DetectUnit, Track, TrackError};
use std::sync::mpsc::SyncSender;

/// What the units of a build share.
pub struct UnitCtx<'a> {
    pub cfg: &'a LoadedConfig,
    pub work: &'a WorkDir,
    pub pool: &'a DetectorPool,
    pub stages: &'a CachedStages,
    /// `write`: results must come from the cache; nothing runs.
    pub cache_only: bool,
    /// The reconstructor's queue (HaMeR mode).
    pub crops: Option<&'a SyncSender<CropBatch>>,
    /// The frames bar: each unit is a piece of it, settled when the unit ends.
    pub progress: &'a crate::util::progress::Bar,
}

/// A unit's results and where they came from.
pub struct UnitOutcome {
    pub track: Track,
    /// The detector ran (no fresh track in the cache).
    pub tracked: bool,
    /// What this run's decoding of the unit did; `None` when it was not decoded at all.
    pub decode: Option<DecodeCounts>,
    /// The unit's reconstructions (HaMeR mode) as its frames left them, for reconstruct to close.
    pub recon: Option<UnitHands>,
    /// Cache entries that were present but did not load (recomputed), in words.
    pub corrupt: Vec<String>,
    /// The detect stage's counters of this unit.
    pub detect: StageCounters,
}

impl From<TrackError> for BuildError {
    fn from(e: TrackError) -> Self {
        match e {
            TrackError::Decode(d) => BuildError::Video { reason: Reason::UnreadableVideo, source: Box::new(d) },
            TrackError::Model(m) => BuildError::Video { reason: Reason::ModelError, source: Box::new(m) },
        }
    }
}

impl From<DetectError> for BuildError {
    fn from(e: DetectError) -> Self {
        match e {
            DetectError::Track(t) => t.into(),
            DetectError::Cache(c) => c.into(),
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

/// One unit on a worker thread (`job` numbers its crop batches): the detect stage driven for it, its
/// counters handed back with the outcome (the executor merges them in unit order).
pub fn run_job(ctx: &UnitCtx, job: usize, vp: &VideoPlan, k: &UnitKeys) -> Result<UnitOutcome, BuildError> {
    // The unit's share of the bar, settled however the unit ends.
    let piece = ctx.progress.piece(k.unit.frames_estimate(vp.info.duration, vp.info.fps));
    let entry = k.entry(Track::STAGE).expect("detect is a cached stage");
    // The one planner, loading every entry (the build uses them): what `status` explains.
    let mut plan = plan_unit(&ctx.stages.list(), &Planner { work: ctx.work, cfg: ctx.cfg, vp, load: true }, k);
    let corrupt = plan.damaged();
    let cached = plan.take::<Track>().filter(|_| plan.verdict(Track::STAGE) == Some(&Verdict::Fresh));
    let mut recon = ctx.stages.reconstruct().map(|stage| ReconUnit::new(plan.take::<UnitRecon>(), stage.crop));
    let replay = cached.as_ref().is_some_and(|t| recon.as_ref().is_some_and(|r| r.lacks(t, &k.unit.targets)));
    if ctx.cache_only && (cached.is_none() || replay || recon.as_ref().is_some_and(|r| !r.loaded())) {
        return Err(missing_from_cache(&corrupt));
    }
    if let (Some(r), Some(tx)) = (recon.as_mut(), ctx.crops) {
        r.send_to(Batcher::new(job, ctx.cfg.config.reconstruct.batch_size, tx));
    }
    let d = &ctx.cfg.config.decode;
    let tick = || piece.tick();
    let mut detect = Driven::new(DetectStage { work: ctx.work, pool: ctx.pool, io: (d.short_side, d.decoder_threads), tick: &tick });
    let mut on_pick = |frame: &crate::decode::Frame, hands: &[crate::detect::Hand]| {
        if let Some(r) = recon.as_mut() {
            r.cut(frame, hands);
        }
    };
    let out = detect.run(DetectUnit { vp, unit: &k.unit, entry, cached, replay, on_pick: &mut on_pick })?;
    let recon = recon.map(|r| r.finish(&out.track, &k.unit.targets));
    let mut track = out.track;
    track.keep_picked(&k.unit.targets);
    Ok(UnitOutcome { track, tracked: out.tracked, decode: out.decode, recon, corrupt, detect: detect.into_counters() })
}
