//! The local executor's annotate loop: videos in chunks of `chunk_videos`; within a chunk every
//! tracking unit of every video runs on the rayon workers (so spare threads work on the same long
//! video), while one thread runs the reconstructor on the crop batches they send through a bounded
//! channel. Once a chunk's units and batches are done, each video is closed in plan order by the stages
//! driven on this thread: reconstruct stores its units' entries ([`ReconstructStore`]), decode joins its
//! units into each clip's picks and drops clips that lack frames ([`DecodeJoin`]), and place
//! ([`PlaceStage`]) turns each clip into its row, handing its counts on when the run is done. Every stage is driven through [`Driven`]; the detect counters of the units that
//! ran on the workers are merged in plan order. Every batch is cut within one unit, so nothing depends
//! on the thread count or on timing.

mod join;
mod stages;
mod unit;

pub use stages::{CachedStages, Models};

use super::drive::{Driven, Tally};
use super::BuildError;
use crate::cache::stage::unit_keys;
use crate::cache::{UnitKeys, WorkDir};
use crate::config::LoadedConfig;
use crate::detect::DetectorPool;
use crate::place::{PlaceClip, PlaceStage, PlacedHands};
use crate::plan::{Plan, VideoPlan};
use crate::reconstruct::batch::{CropBatch, ReconstructInfer, ReconstructStore, UnitDone, UnitRecon};
use crate::reconstruct::cached::targets_digest;
use crate::reconstruct::LazyReconstructor;
use crate::report::{Problem, Reason, StageCounters, StageReport};
use crate::stage::Cached;
use crate::stage::StageName;
use crate::track::{DetectStage, TrackUnit};
use crate::util::failpoint::Point;
use join::{DecodeJoin, VideoDone};
use rayon::prelude::*;
use std::collections::BTreeMap;
use unit::{run_job, UnitCtx, UnitOutcome};

/// What the annotate loop needs.
pub struct Annotate<'a> {
    pub cfg: &'a LoadedConfig,
    pub work: &'a WorkDir,
    pub pool: &'a DetectorPool,
    /// The cached stages, their keys and identities.
    pub stages: &'a CachedStages,
    pub workers: &'a rayon::ThreadPool,
    pub cache_only: bool,
    /// Whether the placed rows are kept for a write (an annotate shard only counts them).
    pub keep_rows: bool,
    pub progress: &'a crate::util::progress::Bar,
    /// The fault tests' failpoint spec ([`crate::util::failpoint`]).
    pub failpoint: Option<&'a str>,
    /// Problems recorded by annotate shards, by subject (used by `write` for their videos).
    pub shard_problems: BTreeMap<String, Problem>,
}

/// What the annotate loop produced.
pub struct Annotated {
    /// Every placed clip's row, counted and (when the run writes a dataset) spilled.
    pub rows: super::write::Rows,
    /// Videos annotated (their units done, their clips joined).
    pub videos: u64,
    /// What the place stage counted for the card.
    pub placed: PlacedHands,
    pub problems: Vec<Problem>,
    /// Problems of whole videos (an annotate shard's marker carries them).
    pub video_problems: Vec<Problem>,
    pub warnings: Vec<String>,
    /// The decode and detect stages' counters, and reconstruct's and place's where the mode runs them.
    pub stages: StageReport,
    pub decoder: crate::decode::DecodeCounts,
    /// The cache keys this run's videos refer to (the work directory's record of this config, for gc).
    pub keys: std::collections::BTreeSet<String>,
}

/// The stages driven on the executor's thread, in plan order, and the detect counters the workers'
/// units hand back (merged in the same order).
struct Stages<'a> {
    detect: Tally<DetectStage<'a>>,
    keep: Driven<ReconstructStore<'a>>,
    join: Driven<DecodeJoin>,
    place: Driven<PlaceStage<'a>>,
}

impl Annotate<'_> {
    /// Annotates the plan's videos `videos` (indices, in plan order), a chunk read from the plan at a time.
    pub fn run(mut self, plan: &Plan, videos: &[usize], mut rec: Option<&mut LazyReconstructor>) -> Result<Annotated, BuildError> {
        let cfg = self.cfg;
        let mut st = Stages {
            detect: Tally::default(),
            keep: Driven::new(ReconstructStore(self.work)),
            join: Driven::new(DecodeJoin),
            place: Driven::new(PlaceStage::new(cfg.config.reconstruct.effective_mode(), &cfg.config.place)),
        };
        let mut out = Annotated {
            rows: super::write::Rows::new(self.work, self.keep_rows, cfg.config.write.spill_memory_bytes)?,
            videos: 0,
            placed: Default::default(),
            problems: Vec::new(),
            video_problems: Vec::new(),
            warnings: Vec::new(),
            stages: Default::default(),
            decoder: Default::default(),
            keys: Default::default(),
        };
        for indices in videos.chunks(cfg.config.reconstruct.chunk_videos) {
            let owned: Vec<VideoPlan> = indices.iter().map(|&i| plan.video(i)).collect::<Result<_, _>>()?;
            let chunk: &[&VideoPlan] = &owned.iter().collect::<Vec<_>>();
            self.failpoint(Point::Decode);
            let keys: Vec<Vec<UnitKeys>> = chunk.iter().map(|vp| unit_keys(&self.stages.list(), cfg, vp)).collect();
            let jobs: Vec<(usize, &UnitKeys)> = keys.iter().enumerate().flat_map(|(v, ks)| ks.iter().map(move |k| (v, k))).collect();
            let (outcomes, mut fresh, infer) = self.run_units(chunk, &jobs, rec.as_deref_mut())?;
            drop(jobs);
            if let Some(infer) = infer {
                st.keep.absorb(&infer);
            }
            let mut outcomes = outcomes.into_iter().enumerate();
            for (vp, k) in chunk.iter().zip(keys) {
                let mine: Vec<(usize, Result<UnitOutcome, BuildError>)> = outcomes.by_ref().take(k.len()).collect();
                self.finish_video(vp, k, mine, &mut fresh, &mut st, &mut out)?;
            }
        }
        st.detect.record(&mut out.stages);
        st.join.record(&mut out.stages);
        if self.stages.reconstruct().is_some() {
            st.keep.record(&mut out.stages);
        }
        // The place stage's results travel on with the rows: its counters, the card's hand counts, a warning.
        let place = if st.place.stage().places() { st.place.record(&mut out.stages) } else { st.place.into_stage() };
        let (placed, warning) = place.finish();
        out.placed = placed;
        out.warnings.extend(warning);
        Ok(out)
    }

    /// Runs a chunk's units on the workers and its crops through the reconstructor, side by side; gives
    /// each unit's outcome, the new reconstructions by job, and the inference's counters.
    #[allow(clippy::type_complexity)]
    fn run_units(
        &self,
        chunk: &[&VideoPlan],
        jobs: &[(usize, &UnitKeys)],
        rec: Option<&mut LazyReconstructor>,
    ) -> Result<(Vec<Result<UnitOutcome, BuildError>>, BTreeMap<usize, UnitRecon>, Option<StageCounters>), BuildError> {
        let queue = self.cfg.config.reconstruct.queue_batches;
        let (tx, rx) = std::sync::mpsc::sync_channel::<CropBatch>(queue);
        std::thread::scope(|s| {
            let has_rec = rec.is_some();
            let handle = rec.map(|r| {
                s.spawn(move || {
                    self.failpoint(Point::Inference);
                    let mut infer = Driven::new(ReconstructInfer(r));
                    let fresh = infer.run(rx);
                    fresh.map(|f| (f, infer.into_counters()))
                })
            });
            let outcomes = {
                let ctx = UnitCtx {
                    cfg: self.cfg,
                    work: self.work,
                    pool: self.pool,
                    stages: self.stages,
                    cache_only: self.cache_only,
                    crops: has_rec.then_some(&tx),
                    progress: self.progress,
                };
                self.workers.install(|| jobs.par_iter().enumerate().map(|(j, (v, k))| run_job(&ctx, j, chunk[*v], k)).collect())
            };
            drop(tx);
            let (fresh, infer) = match handle {
                Some(h) => {
                    let (fresh, infer) = h.join().expect("the reconstruct thread does not panic")?;
                    (fresh, Some(infer))
                }
                None => (BTreeMap::new(), None),
            };
            Ok((outcomes, fresh, infer))
        })
    }

    fn failpoint(&self, at: Point) {
        if let Some(fp) = self.failpoint {
            crate::util::failpoint::act(fp, at);
        }
    }

    /// A video whose units are done, in plan order: its units closed by reconstruct, then decode's
    /// join and place's rows; or, when it failed, its problem.
    fn finish_video(
        &mut self,
        vp: &VideoPlan,
        keys: Vec<UnitKeys>,
        units: Vec<(usize, Result<UnitOutcome, BuildError>)>,
        fresh: &mut BTreeMap<usize, UnitRecon>,
        st: &mut Stages,
        out: &mut Annotated,
    ) -> Result<(), BuildError> {
        let done: Result<Vec<(usize, UnitOutcome)>, BuildError> = units.into_iter().map(|(j, r)| r.map(|u| (j, u))).collect();
        let mut done = match done {
            Ok(v) => v,
            Err(BuildError::Video { reason, source }) => {
                // The report is where the cause becomes text: failures.jsonl and the summary.
                let p = self.video_failed(vp, crate::util::error::chain(&*source), reason);
                let Ok(_) = st.join.run(VideoDone::Failed(&p));
                out.video_problems.push(p.clone());
                out.problems.push(p);
                return Ok(());
            }
            Err(e) => return Err(e),
        };
        self.close_units(vp, &keys, &mut done, fresh, st, out)?;
        // The whole-file sha256 belongs with the tracks: taken when a unit was tracked, and taken again
        // by any later run that finds it missing (a kill between the two, a damaged index).
        let recorded = || self.work.index(&vp.entry.uid).content.is_some_and(|c| crate::cache::same_content(&c.identity, &vp.identity));
        if done.iter().any(|(_, u)| u.tracked) || !recorded() {
            self.failpoint(Point::Content);
            self.note_content(vp)?;
        }
        let units: Vec<(&TrackUnit, &UnitOutcome)> = keys.iter().zip(&done).map(|(k, (_, u))| (&k.unit, u)).collect();
        let Ok(Some(g)) = st.join.run(VideoDone::Units { vp, units: &units }) else { return Ok(()) };
        out.videos += 1;
        out.decoder.add(g.decoder);
        out.warnings.extend(g.warnings);
        out.problems.extend(g.problems);
        for (clip, p) in &g.clips {
            let Ok(row) = st.place.run(PlaceClip { clip, picks: &g.picks, frames: g.picks.frames(p) });
            out.rows.push(clip.split, row)?;
        }
        Ok(())
    }

    /// Each unit of a finished video: its keys noted for gc, its detect counters merged, and its
    /// reconstruct entry closed (a decoded unit's becomes exactly the hands just reconstructed).
    fn close_units(
        &self,
        vp: &VideoPlan,
        keys: &[UnitKeys],
        done: &mut [(usize, UnitOutcome)],
        fresh: &mut BTreeMap<usize, UnitRecon>,
        st: &mut Stages,
        out: &mut Annotated,
    ) -> Result<(), BuildError> {
        for ((j, u), k) in done.iter_mut().zip(keys) {
            out.keys.extend(k.keys().map(str::to_owned));
            st.detect.absorb(&u.detect);
            if let (Some(unit), Some(entry)) = (u.recon.as_mut(), k.entry(UnitRecon::STAGE)) {
                let fresh = u.decode.is_some().then(|| fresh.remove(j));
                let targets = &targets_digest(&k.unit);
                st.keep.run(UnitDone { video: &vp.entry.uid, entry, targets, unit, fresh })?;
            }
        }
        Ok(())
    }

    /// Records the whole file's sha256 of a video just tracked, for `--verify` (one sequential read,
    /// small beside decoding it).
    fn note_content(&self, vp: &VideoPlan) -> Result<(), BuildError> {
        // The identity its keys were made with: the plan's.
        let identity = vp.identity.clone();
        match crate::util::hash::file_sha256(&vp.entry.path) {
            Ok(sha256) => Ok(self.work.note_content(&vp.entry.uid, crate::cache::ContentRecord { identity, sha256 })?),
            // Unreadable now: nothing recorded, and `--verify` says so.
            Err(_) => Ok(()),
        }
    }

    /// A failed video's problem (the annotate shard's own, when `write` meets a video a shard failed).
    fn video_failed(&mut self, vp: &VideoPlan, message: String, reason: Reason) -> Problem {
        let subject = format!("video {}", vp.entry.uid);
        let stage = failed_stage(reason);
        self.shard_problems.remove(&subject).unwrap_or(Problem { stage, reason, subject, message, clips: vp.clips.len() as u64 })
    }
}

/// The stage a video's failure is filed under: the detector's model errors under detect, everything
/// the decoder meets (or a video missing from the cache) under decode. Either way the video's clips are
/// counted as dropped by decode, the stage that counts clips through tracking.
fn failed_stage(reason: Reason) -> StageName {
    match reason {
        Reason::ModelError => StageName::Detect,
        _ => StageName::Decode,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_detector_model_error_is_filed_under_detect() {
        assert_eq!(failed_stage(Reason::ModelError), StageName::Detect);
        assert_eq!(failed_stage(Reason::UnreadableVideo), StageName::Decode);
    }
}
