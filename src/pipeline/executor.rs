//! The local executor's annotate loop: videos in chunks of `chunk_videos`; within a chunk every
//! tracking unit of every video runs on the rayon workers (so spare threads work on the same long
//! video), while one thread runs the reconstructor on the crop batches they send through a bounded
//! channel. Once a chunk's units and batches are done, its new reconstructions are stored per unit and
//! the place stage ([`crate::place::Placer`], made here) turns each video's picks into its rows.
//! Results are gathered in plan order and every batch is cut within one unit, so nothing depends on
//! the thread count or on timing.

use super::keys::{unit_keys, ReconId, UnitKeys};
use super::unit::{run_job, UnitCtx, UnitOutcome};
use super::{BuildError, DetectorPool};
use crate::cache::WorkDir;
use crate::config::LoadedConfig;
use crate::dataset::card::Counts;
use crate::dataset::schema::ClipRow;
use crate::detect::ModelFiles;
use crate::inputs::InputError;
use crate::place::picks::VideoPicks;
use crate::place::Placer;
use crate::plan::{Split, VideoPlan};
use crate::reconstruct::batch::{reconstruct_batches, CropBatch, UnitRecon};
use crate::reconstruct::Reconstructor;
use crate::report::{Problem, Reason, StageCounters};
use crate::stage::StageName;
use crate::util::failpoint::Point;
use rayon::prelude::*;
use std::collections::BTreeMap;

/// What the annotate loop needs.
pub struct Annotate<'a> {
    pub cfg: &'a LoadedConfig,
    pub work: &'a WorkDir,
    pub pool: &'a DetectorPool,
    pub files: &'a ModelFiles,
    pub workers: &'a rayon::ThreadPool,
    pub cache_only: bool,
    pub rec_id: Option<&'a ReconId>,
    pub progress: &'a indicatif::ProgressBar,
    /// The fault tests' failpoint spec ([`crate::util::failpoint`]).
    pub failpoint: Option<&'a str>,
    /// Problems recorded by annotate shards, by subject (used by `write` for their videos).
    pub shard_problems: BTreeMap<String, Problem>,
}

/// What the annotate loop produced.
#[derive(Default)]
pub struct Annotated {
    pub rows: BTreeMap<Split, Vec<ClipRow>>,
    pub counts: Counts,
    pub problems: Vec<Problem>,
    /// Problems of whole videos (an annotate shard's marker carries them).
    pub video_problems: Vec<Problem>,
    pub warnings: Vec<String>,
    pub decode: StageCounters,
    pub detect: StageCounters,
    pub reconstruct: StageCounters,
    /// The place stage's counters (`None` when the mode places nothing).
    pub place: Option<StageCounters>,
    pub decoder: crate::decode::DecodeCounts,
    /// The cache keys this run's videos refer to (the work directory's record of this config, for gc).
    pub keys: std::collections::BTreeSet<String>,
}

impl Annotate<'_> {
    pub fn run(mut self, videos: &[&VideoPlan], mut rec: Option<&mut Reconstructor>) -> Result<Annotated, BuildError> {
        let mut placer = Placer::new(self.cfg.config.reconstruct.effective_mode(), &self.cfg.config.place);
        let mut out = Annotated {
            decode: StageCounters::of(StageName::Decode),
            detect: StageCounters::of(StageName::Detect),
            reconstruct: StageCounters::of(StageName::Reconstruct),
            ..Default::default()
        };
        for chunk in videos.chunks(self.cfg.config.reconstruct.chunk_videos) {
            self.failpoint(Point::Decode);
            let keys: Vec<Result<Vec<UnitKeys>, InputError>> = chunk
                .iter()
                .map(|vp| {
                    unit_keys(self.cfg, vp, self.files, self.rec_id)
                        .map_err(|source| InputError::Io { path: vp.entry.path.clone(), source })
                })
                .collect();
            let jobs: Vec<(usize, &UnitKeys)> = keys
                .iter()
                .enumerate()
                .filter_map(|(v, k)| k.as_ref().ok().map(|k| (v, k)))
                .flat_map(|(v, ks)| ks.iter().map(move |k| (v, k)))
                .collect();
            let before = rec.as_ref().map_or(0.0, |r| r.infer_seconds);
            let (outcomes, mut fresh) = self.run_units(chunk, &jobs, rec.as_deref_mut())?;
            drop(jobs);
            if let Some(r) = rec.as_ref() {
                out.reconstruct.seconds += r.infer_seconds - before;
            }
            let mut outcomes = outcomes.into_iter().enumerate();
            for (vp, k) in chunk.iter().zip(keys) {
                let mine: Vec<(usize, Result<UnitOutcome, BuildError>)> = match &k {
                    Ok(ks) => outcomes.by_ref().take(ks.len()).collect(),
                    Err(_) => Vec::new(),
                };
                let k = k.map_err(|e| BuildError::Video { reason: Reason::UnreadableVideo, source: Box::new(e) });
                self.finish_video(vp, k, mine, &mut fresh, &mut placer, &mut out)?;
            }
        }
        // The place stage's results travel on with the rows: its counters, the card's hand counts, a warning.
        out.place = placer.counters();
        placer.count_into(&mut out.counts);
        out.warnings.extend(placer.warning());
        Ok(out)
    }

    /// Runs a chunk's units on the workers and its crops through the reconstructor, side by side.
    #[allow(clippy::type_complexity)]
    fn run_units(
        &self,
        chunk: &[&VideoPlan],
        jobs: &[(usize, &UnitKeys)],
        rec: Option<&mut Reconstructor>,
    ) -> Result<(Vec<Result<UnitOutcome, BuildError>>, BTreeMap<usize, UnitRecon>), BuildError> {
        let queue = self.cfg.config.reconstruct.queue_batches;
        let (tx, rx) = std::sync::mpsc::sync_channel::<CropBatch>(queue);
        let progress = self.progress;
        let tick = move || progress.inc(1);
        std::thread::scope(|s| {
            let has_rec = rec.is_some();
            let handle = rec.map(|r| {
                s.spawn(move || {
                    self.failpoint(Point::Inference);
                    reconstruct_batches(r, rx)
                })
            });
            let outcomes = {
                let ctx = UnitCtx {
                    cfg: self.cfg,
                    work: self.work,
                    pool: self.pool,
                    cache_only: self.cache_only,
                    crops: has_rec.then_some(&tx),
                    tick: &tick,
                };
                self.workers.install(|| jobs.par_iter().enumerate().map(|(j, (v, k))| run_job(&ctx, j, chunk[*v], k)).collect())
            };
            drop(tx);
            let fresh = match handle {
                Some(h) => h.join().expect("the reconstruct thread does not panic")?,
                None => BTreeMap::new(),
            };
            Ok((outcomes, fresh))
        })
    }

    fn failpoint(&self, at: Point) {
        if let Some(fp) = self.failpoint {
            crate::util::failpoint::act(fp, at);
        }
    }

    fn finish_video(
        &mut self,
        vp: &VideoPlan,
        keys: Result<Vec<UnitKeys>, BuildError>,
        units: Vec<(usize, Result<UnitOutcome, BuildError>)>,
        fresh: &mut BTreeMap<usize, UnitRecon>,
        placer: &mut Placer,
        out: &mut Annotated,
    ) -> Result<(), BuildError> {
        let keys = keys.and_then(|k| {
            let mut done = Vec::new();
            for (j, r) in units {
                done.push((j, r?));
            }
            Ok((k, done))
        });
        let (keys, mut done) = match keys {
            Ok(v) => v,
            Err(BuildError::Video { reason, source }) => {
                // The report is where the cause becomes text: failures.jsonl and the summary.
                self.video_failed(vp, source.to_string(), reason, out);
                return Ok(());
            }
            Err(e) => return Err(e),
        };
        self.store_units(vp, &keys, &mut done, fresh, out)?;
        if done.iter().any(|(_, u)| u.tracked) {
            self.note_content(vp, &keys)?;
        }
        let decoded = done.iter().any(|(_, u)| u.decode.is_some());
        let gathered: Vec<_> = keys.iter().zip(&done).map(|(k, (_, u))| (&k.unit, &u.track, u.recon.as_ref())).collect();
        let picks = VideoPicks::gather(&vp.entry.uid, &gathered);
        out.counts.videos += 1;
        for c in &vp.clips {
            match picks.clip_frames(c) {
                Ok(frames) => {
                    out.decode.kept += 1;
                    if !decoded {
                        out.decode.cached += 1;
                    }
                    out.rows.entry(c.split).or_default().push(placer.clip_row(c, &picks, &frames));
                }
                Err((planned, found)) => {
                    out.decode.drop(Reason::FramesMissing, 1);
                    out.problems.push(Problem {
                        stage: StageName::Decode,
                        reason: Reason::FramesMissing,
                        subject: format!("clip {}", c.uid),
                        message: format!(
                            "video {} has a decoded frame within half a frame interval for {found} of the {planned} planned timestamps (it ends early, is truncated, has a hole in its timestamps or starts without a keyframe); the clip is dropped",
                            vp.entry.uid
                        ),
                        clips: 1,
                    });
                }
            }
        }
        Ok(())
    }

    /// Each unit of a finished video: its reconstruct entry stored (a decoded unit's becomes exactly the
    /// hands just reconstructed), its keys noted for gc, its counters added.
    fn store_units(
        &self,
        vp: &VideoPlan,
        keys: &[UnitKeys],
        done: &mut [(usize, UnitOutcome)],
        fresh: &mut BTreeMap<usize, UnitRecon>,
        out: &mut Annotated,
    ) -> Result<(), BuildError> {
        for k in keys {
            out.keys.insert(k.track_key.clone());
            out.keys.extend(k.recon.as_ref().map(|r| r.0.clone()));
        }
        let corrupt: u64 = done.iter().filter_map(|(_, u)| u.decode).map(|d| d.corrupt_packets).sum();
        if corrupt > 0 {
            out.warnings.push(format!(
                "video {}: the decoder skipped {corrupt} corrupt packet(s); frames they held are missing, and a clip that needs one is dropped as frames_missing",
                vp.entry.uid
            ));
        }
        for ((j, u), k) in done.iter_mut().zip(keys) {
            out.warnings.extend(u.corrupt.iter().map(|c| format!("video {}: {c}; recomputed", vp.entry.uid)));
            if u.track.preroll_frames == Some(0) {
                out.warnings.push(format!(
                    "video {}: the tracking block from {:.1} s has no decoded frame in its pre-roll ({:.1} .. {:.1} s: a hole in the video's timestamps), so a hand already in view at {:.1} s may be missed in its clips; set [detect] scope = \"video\" to track across the hole",
                    vp.entry.uid, k.unit.keep_from, k.unit.start, k.unit.keep_from, k.unit.keep_from
                ));
            }
            if let (Some(have), Some((key, parts))) = (u.recon.as_mut(), k.recon.as_ref()) {
                let new = fresh.remove(j);
                if u.decode.is_some() {
                    *have = new.unwrap_or_default();
                }
                if u.decode.is_some() || !u.recon_loaded {
                    self.work.store(key, parts, &vp.entry.uid, &*have)?;
                }
            }
            if u.tracked {
                out.detect.kept += 1;
            } else {
                out.detect.cached += 1;
            }
            out.detect.seconds += u.track.detect_seconds;
            out.decode.seconds += u.track.decode_seconds;
            out.decoder.add(u.decode.unwrap_or_default());
            out.reconstruct.kept += u.crops_sent;
            out.reconstruct.cached += u.recon_cached;
        }
        Ok(())
    }

    /// Records the whole file's sha256 of a video just tracked, for `--verify` (one sequential read,
    /// small beside decoding it).
    fn note_content(&self, vp: &VideoPlan, keys: &[UnitKeys]) -> Result<(), BuildError> {
        let Some(identity) = keys.first().and_then(|k| k.track_parts.0.get("video")) else { return Ok(()) };
        match super::write::file_sha256(&vp.entry.path) {
            Ok(sha256) => Ok(self.work.note_content(&vp.entry.uid, crate::cache::ContentRecord { identity: identity.clone(), sha256 })?),
            // Unreadable now: nothing recorded, and `--verify` says so.
            Err(_) => Ok(()),
        }
    }

    fn video_failed(&mut self, vp: &VideoPlan, message: String, reason: Reason, out: &mut Annotated) {
        let n = vp.clips.len() as u64;
        let subject = format!("video {}", vp.entry.uid);
        let stage = failed_stage(reason);
        let p = self.shard_problems.remove(&subject).unwrap_or(Problem { stage, reason, subject, message, clips: n });
        out.decode.drop(p.reason, n);
        out.video_problems.push(p.clone());
        out.problems.push(p);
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
