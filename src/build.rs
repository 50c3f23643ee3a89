//! The local executor: reads the inputs, plans, runs decode + detect over the videos in parallel
//! (rayon; one detector per worker), turns clip results into rows and writes each split's shards and
//! then the card (written last: its presence marks a complete dataset). Every problem met is collected,
//! counted by reason and written to `failures.jsonl`; one broken video never stops the build.
//!
//! Output is a function of the inputs alone: videos are annotated independently, results are gathered
//! in plan order and rows sorted by uid, so the shards are byte-identical whatever the thread count.

use crate::annotate::{annotate_video, AnnotateError, AnnotateSettings, ClipResult, VideoAnnotation};
use crate::assemble::Assembler;
use crate::config::ReconstructMode;
use crate::config::{ConfigError, LoadedConfig};
use crate::dataset::card::{self, CardInput, Counts, Provenance};
use crate::dataset::schema::{schema, ClipRow};
use crate::dataset::{ShardInfo, ShardWriter, WriteError};
use crate::detect::{DetectCounts, HandDetector, ModelFiles};
use crate::inputs::{self, captions, intrinsics, manifest, InputError, IntrinsicsIndex};
use crate::plan::{self, PlanInputs, Split, VideoPlan};
use crate::reconstruct::Reconstructor;
use crate::report::{Problem, Reason, StageCounters};
use crate::runtime::ModelError;
use parquet::file::metadata::KeyValue;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

/// Rows encoded per Arrow batch.
const ROWS_PER_BATCH: usize = 256;

#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Input(#[from] InputError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error("cannot start {threads} worker threads: {message}")]
    Threads { threads: usize, message: String },
}

#[derive(Debug, Clone)]
pub struct BuildOptions {
    pub output: PathBuf,
    pub threads: usize,
    pub progress: bool,
}

/// Everything a build found and did.
#[derive(Debug)]
pub struct BuildOutcome {
    pub output: PathBuf,
    pub shards: Vec<(String, Vec<ShardInfo>)>,
    pub counts: Counts,
    pub problems: Vec<Problem>,
    /// Per-stage counters in pipeline order.
    pub stages: Vec<(&'static str, StageCounters)>,
    pub detect: DetectCounts,
    pub seconds: f64,
}

impl BuildOutcome {
    pub fn rows(&self) -> u64 {
        self.counts.clips.values().sum()
    }
}

/// The inputs of a build, read.
pub struct ReadInputs {
    pub videos: BTreeMap<String, inputs::VideoEntry>,
    pub captions: Vec<captions::CaptionRow>,
    pub intrinsics: IntrinsicsIndex,
    pub test_list: Option<std::collections::BTreeSet<String>>,
    pub problems: Vec<Problem>,
}

pub fn read_inputs(cfg: &LoadedConfig) -> Result<ReadInputs, InputError> {
    let i = &cfg.config.inputs;
    let (videos, mut problems) = match (&i.manifest, &i.videos_dir) {
        (Some(m), _) => {
            let m = cfg.resolve(m);
            let root =
                i.data_root.as_ref().map(|r| cfg.resolve(r)).unwrap_or_else(|| m.parent().map(Path::to_path_buf).unwrap_or_default());
            manifest::read_manifest(&m, &root)?
        }
        (None, Some(d)) => manifest::read_videos_dir(&cfg.resolve(d))?,
        (None, None) => unreachable!("validated in LoadedConfig::load"),
    };
    let (captions, p) = captions::read_captions(&cfg.resolve(&i.captions))?;
    problems.extend(p);
    let intrinsics = match &i.intrinsics {
        Some(k) => {
            let (idx, p) = intrinsics::read_intrinsics(&cfg.resolve(k))?;
            problems.extend(p);
            idx
        }
        None => IntrinsicsIndex::default(),
    };
    let test_list = i.test_list.as_ref().map(|t| inputs::read_test_list(&cfg.resolve(t))).transpose()?;
    Ok(ReadInputs { videos, captions, intrinsics, test_list, problems })
}

/// Reads the inputs and plans (no decoding).
pub fn plan_build(cfg: &LoadedConfig) -> Result<(ReadInputs, plan::Plan), BuildError> {
    let inp = read_inputs(cfg)?;
    let p = plan::plan(
        &cfg.config.plan,
        &PlanInputs { videos: &inp.videos, captions: &inp.captions, intrinsics: &inp.intrinsics, test_list: inp.test_list.as_ref() },
    );
    Ok((inp, p))
}

pub fn provenance(cfg: &LoadedConfig, models: &ModelFiles, rec: Option<&Reconstructor>) -> Provenance {
    let mut p = Provenance {
        code_version: crate::CODE_VERSION.to_owned(),
        mode: cfg.config.reconstruct.effective_mode().name().into(),
        detector: format!("MediaPipe Hands (ONNX, {})", models.origin),
        models: BTreeMap::from([
            (crate::detect::PALM_MODEL_FILE.to_owned(), models.palm_sha256.clone()),
            (crate::detect::LANDMARK_MODEL_FILE.to_owned(), models.landmark_sha256.clone()),
        ]),
        track_scope: cfg.config.detect.scope.name().into(),
        config_sha256: crate::detect::sha256_hex(cfg.text.as_bytes()),
        config: cfg.text.clone(),
    };
    if let Some(r) = rec {
        let name =
            cfg.config.reconstruct.model.as_ref().and_then(|m| m.file_name()).map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        p.models.insert(format!("hamer: {name}"), r.model_sha256.clone());
        if let Some(m) = r.mano_sha256() {
            p.models.insert("mano".into(), m.to_owned());
        }
    }
    p
}

/// A pool of detectors shared by the workers (a session runs on one thread at a time).
pub struct DetectorPool {
    files: ModelFiles,
    cfg: crate::config::DetectConfig,
    free: Mutex<Vec<HandDetector>>,
    counts: Mutex<DetectCounts>,
}

impl DetectorPool {
    /// Loads the models once up front, so a broken model is refused before any work.
    pub fn new(files: ModelFiles, cfg: &crate::config::DetectConfig) -> Result<Self, ModelError> {
        let first = HandDetector::new(&files, cfg)?;
        Ok(Self { files, cfg: cfg.clone(), free: Mutex::new(vec![first]), counts: Mutex::new(DetectCounts::default()) })
    }

    pub fn with<T>(&self, f: impl FnOnce(&mut HandDetector) -> T) -> Result<T, ModelError> {
        let taken = self.free.lock().expect("detector pool lock").pop();
        let mut det = match taken {
            Some(d) => d,
            None => HandDetector::new(&self.files, &self.cfg)?,
        };
        let before = det.counts;
        let out = f(&mut det);
        {
            let mut c = self.counts.lock().expect("counts lock");
            c.frames += det.counts.frames - before.frames;
            c.palm_runs += det.counts.palm_runs - before.palm_runs;
            c.landmark_runs += det.counts.landmark_runs - before.landmark_runs;
        }
        self.free.lock().expect("detector pool lock").push(det);
        Ok(out)
    }

    pub fn counts(&self) -> DetectCounts {
        *self.counts.lock().expect("counts lock")
    }
}

fn progress_bar(len: u64, enabled: bool, what: &str) -> indicatif::ProgressBar {
    if !enabled {
        return indicatif::ProgressBar::hidden();
    }
    let pb = indicatif::ProgressBar::with_draw_target(Some(len), indicatif::ProgressDrawTarget::stderr());
    pb.set_style(
        indicatif::ProgressStyle::with_template("{prefix:>9} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
            .expect("static template")
            .progress_chars("=> "),
    );
    pb.set_prefix(what.to_owned());
    pb
}

/// Runs decode + detect over every planned video; results in plan order.
pub fn annotate_all(
    cfg: &LoadedConfig,
    videos: &[VideoPlan],
    pool: &DetectorPool,
    pb: &indicatif::ProgressBar,
) -> Vec<Result<VideoAnnotation, AnnotateError>> {
    let settings = annotate_settings(cfg);
    let out = videos
        .par_iter()
        .map(|vp| {
            let r = pool.with(|det| annotate_video(vp, &settings, det, &mut |_| {})).map_err(AnnotateError::from).and_then(|r| r);
            pb.inc(1);
            pb.set_message(vp.entry.uid.clone());
            r
        })
        .collect();
    out
}

pub fn annotate_settings(cfg: &LoadedConfig) -> AnnotateSettings {
    AnnotateSettings {
        scope: cfg.config.detect.scope,
        short_side: cfg.config.decode.short_side,
        decoder_threads: cfg.config.decode.decoder_threads,
        crops: cfg.config.reconstruct.effective_mode() == ReconstructMode::Hamer,
    }
}

/// Loads the reconstructor a config asks for (HaMeR mode only), refusing a broken export at start.
pub fn load_reconstructor(cfg: &LoadedConfig) -> Result<Option<Reconstructor>, ModelError> {
    let r = &cfg.config.reconstruct;
    if r.effective_mode() != ReconstructMode::Hamer {
        return Ok(None);
    }
    let model = cfg.resolve(r.model.as_ref().expect("validated: hamer mode has a model"));
    let mano = r.mano_model.as_ref().map(|m| cfg.resolve(m));
    Reconstructor::new(r, &model, mano.as_deref()).map(Some)
}

/// Runs every crop of a chunk of annotated videos through the reconstructor, in shared batches, and
/// files the results by `(frame_index, hand)` on their video.
pub fn reconstruct_chunk(rec: &mut Reconstructor, anns: &mut [Result<VideoAnnotation, AnnotateError>]) -> Result<(), ModelError> {
    let mut jobs: Vec<(&[f32], bool)> = Vec::new();
    for a in anns.iter().flatten() {
        jobs.extend(a.crops.iter().map(|c| (c.3.as_slice(), c.2)));
    }
    let mut results = rec.run(&jobs)?.into_iter();
    for a in anns.iter_mut().flatten() {
        for (fi, j, _, _) in std::mem::take(&mut a.crops) {
            if let Some(r) = results.next() {
                a.recon.insert((fi, j), r);
            }
        }
    }
    Ok(())
}

pub fn build(cfg: &LoadedConfig, opts: &BuildOptions) -> Result<BuildOutcome, BuildError> {
    let t0 = Instant::now();
    let threads = opts.threads.max(1);
    let workers = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| BuildError::Threads { threads, message: e.to_string() })?;
    let mut stages: Vec<(&'static str, StageCounters)> = Vec::new();

    let t = Instant::now();
    let inp = read_inputs(cfg)?;
    let mut problems = inp.problems.clone();
    let mut s_in = StageCounters { kept: inp.captions.len() as u64, ..Default::default() };
    for p in &inp.problems {
        s_in.drop(p.reason, p.clips);
    }
    s_in.seconds = t.elapsed().as_secs_f64();
    stages.push(("inputs", s_in));

    let plan = workers.install(|| {
        plan::plan(
            &cfg.config.plan,
            &PlanInputs { videos: &inp.videos, captions: &inp.captions, intrinsics: &inp.intrinsics, test_list: inp.test_list.as_ref() },
        )
    });
    problems.extend(plan.problems.iter().cloned());
    stages.push(("plan", plan.counters.clone()));

    let files = ModelFiles::load(&cfg.config.detect, |p| cfg.resolve(p))?;
    let pool = DetectorPool::new(files.clone(), &cfg.config.detect)?;
    let mut rec = load_reconstructor(cfg)?;
    let mode = cfg.config.reconstruct.effective_mode();
    let mut assembler = Assembler::new(mode, &cfg.config.place);
    let mut s_dec = StageCounters::default();
    let mut s_det = StageCounters::default();
    let mut s_rec = StageCounters::default();
    let mut rows: BTreeMap<Split, Vec<ClipRow>> = BTreeMap::new();
    let mut counts = Counts::default();
    let pb = progress_bar(plan.videos.len() as u64, opts.progress, "annotate");
    // Videos run in chunks (a fixed size, so batches never depend on the thread count): decode + detect
    // in parallel, then the chunk's crops through the reconstructor in shared batches.
    for chunk in plan.videos.chunks(cfg.config.reconstruct.chunk_videos) {
        let mut results = workers.install(|| annotate_all(cfg, chunk, &pool, &pb));
        if let Some(r) = rec.as_mut() {
            let t = Instant::now();
            let before = r.crops_run;
            reconstruct_chunk(r, &mut results)?;
            s_rec.kept += r.crops_run - before;
            s_rec.seconds += t.elapsed().as_secs_f64();
        }
        for (vp, res) in chunk.iter().zip(results) {
            let ann = match res {
                Ok(a) => a,
                Err(e) => {
                    let reason = match e {
                        AnnotateError::Decode(_) => Reason::UnreadableVideo,
                        AnnotateError::Model(_) => Reason::ModelError,
                    };
                    let n = vp.clips.len() as u64;
                    problems.push(Problem {
                        stage: "decode",
                        reason,
                        subject: format!("video {}", vp.entry.uid),
                        message: e.to_string(),
                        clips: n,
                    });
                    s_dec.drop(reason, n);
                    continue;
                }
            };
            s_dec.seconds += ann.decode_seconds;
            s_det.seconds += ann.detect_seconds;
            counts.videos += 1;
            for (c, r) in vp.clips.iter().zip(&ann.clips) {
                match r {
                    ClipResult::Frames(frames) => {
                        s_dec.kept += 1;
                        s_det.kept += 1;
                        rows.entry(c.split).or_default().push(assembler.clip_row(c, &ann, frames));
                    }
                    ClipResult::Missing { planned, found } => {
                        s_dec.drop(Reason::FramesMissing, 1);
                        problems.push(Problem {
                            stage: "decode",
                            reason: Reason::FramesMissing,
                            subject: format!("clip {}", c.uid),
                            message: format!(
                                "video {} has frames for {found} of the {planned} planned timestamps (it ends early or is truncated)",
                                vp.entry.uid
                            ),
                            clips: 1,
                        });
                    }
                }
            }
        }
    }
    pb.finish_and_clear();
    counts.hands_dropped = assembler.hands_dropped.clone();
    counts.mean_reprojection_error_px = assembler.mean_reprojection_error().map(|e| (e * 1000.0).round() / 1000.0);
    stages.push(("decode", s_dec));
    stages.push(("detect", s_det));
    if rec.is_some() {
        stages.push(("reconstruct", s_rec));
    }
    let place_stage = StageCounters { kept: assembler.hands_placed, seconds: 0.0, ..Default::default() };
    if mode != ReconstructMode::Off {
        stages.push(("place", place_stage));
    }

    // write: shards per split, then the card last.
    let t = Instant::now();
    let out_dir = &opts.output;
    std::fs::create_dir_all(out_dir).map_err(|source| WriteError::Io { path: out_dir.clone(), source })?;
    let card_path = out_dir.join("README.md");
    if card_path.exists() {
        // The card marks a complete dataset: take it away while the shards change.
        std::fs::remove_file(&card_path).map_err(|source| WriteError::Io { path: card_path.clone(), source })?;
    }
    let prov = provenance(cfg, &files, rec.as_ref());
    let meta = vec![KeyValue::new("egohafl".to_owned(), serde_json::to_string(&prov).expect("provenance serialises"))];
    let mut shards = Vec::new();
    let mut s_write = StageCounters::default();
    for split in Split::ALL {
        let mut split_rows = rows.remove(&split).unwrap_or_default();
        split_rows.sort_by(|a, b| a.uid.cmp(&b.uid));
        counts.clips.insert(split.name().to_owned(), split_rows.len() as u64);
        for r in &split_rows {
            for f in &r.frames {
                counts.frames += 1;
                counts.frames_with_hands += (!f.hands.is_empty()) as u64;
                counts.hands += f.hands.len() as u64;
                counts.right_hands += f.hands.iter().filter(|h| h.is_right).count() as u64;
                counts.left_hands += f.hands.iter().filter(|h| !h.is_right).count() as u64;
            }
        }
        let mut w = ShardWriter::try_new(out_dir, split.name(), &cfg.config.write, meta.clone())?;
        for chunk in split_rows.chunks(ROWS_PER_BATCH) {
            w.write(chunk)?;
        }
        let info = if split_rows.is_empty() {
            crate::dataset::shard::remove_stale(&out_dir.join("data"), split.name(), &[])?;
            drop(w);
            Vec::new()
        } else {
            w.finish()?
        };
        s_write.kept += split_rows.len() as u64;
        shards.push((split.name().to_owned(), info));
    }
    for p in &problems {
        *counts.dropped.entry(p.reason.as_str().to_owned()).or_default() += p.clips;
    }
    counts.dropped.retain(|_, n| *n > 0);
    let text = card::render(&CardInput { name: &cfg.config.output.name, splits: &shards, counts: &counts, provenance: &prov }, &schema());
    write_failures(out_dir, &problems)?;
    write_sources(out_dir, &plan.videos)?;
    crate::atomic::write_file(&card_path, text.as_bytes()).map_err(|source| WriteError::Io { path: card_path.clone(), source })?;
    s_write.seconds = t.elapsed().as_secs_f64();
    stages.push(("write", s_write));
    Ok(BuildOutcome {
        output: out_dir.clone(),
        shards,
        counts,
        problems,
        stages,
        detect: pool.counts(),
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// `sources.json`: where each annotated video was read from (for `preview`; not part of the data).
fn write_sources(out_dir: &Path, videos: &[VideoPlan]) -> Result<(), WriteError> {
    let path = out_dir.join("sources.json");
    let map: BTreeMap<&str, PathBuf> = videos
        .iter()
        .map(|v| (v.entry.uid.as_str(), std::fs::canonicalize(&v.entry.path).unwrap_or_else(|_| v.entry.path.clone())))
        .collect();
    let text = serde_json::to_string_pretty(&map).expect("paths serialise");
    crate::atomic::write_file(&path, text.as_bytes()).map_err(|source| WriteError::Io { path, source })
}

/// `failures.jsonl`: one JSON object a line per problem (stage, reason, subject, message, clips).
fn write_failures(out_dir: &Path, problems: &[Problem]) -> Result<(), WriteError> {
    let path = out_dir.join("failures.jsonl");
    let mut s = String::new();
    for p in problems {
        s.push_str(&serde_json::to_string(p).expect("problem serialises"));
        s.push('\n');
    }
    crate::atomic::write_file(&path, s.as_bytes()).map_err(|source| WriteError::Io { path, source })
}
