//! The local executor: reads the inputs, plans, and runs the stages over the videos: each video's
//! tracking units (decode + detect) on the rayon workers, one detector per worker, their crops through
//! the reconstructor in bounded batches ([`executor`]), then place and write. The expensive results come
//! from the work directory's stage cache when their key is fresh ([`crate::cache`]), so a rebuild does
//! only the work whose inputs changed and a killed build resumes where it stopped. Every problem met
//! is collected, counted by reason and written to `failures.jsonl`; one broken video never stops the
//! build.
//!
//! Output is a function of the inputs alone: units are independent, results are gathered in plan
//! order, batches are cut within a unit and rows are sorted by uid, so the shards are byte-identical
//! whatever the thread count and whatever was cached.

pub mod drive;
mod executor;
pub mod freshness;
mod markers;
pub mod origin;
mod prepare;
mod shrink;
mod status;
mod write;

pub use crate::detect::DetectorPool;
pub use crate::inputs::{read_inputs, InputsStage, ReadInputs};
pub use executor::{CachedStages, Models};
pub use markers::AnnotateMarker;
pub use prepare::{plan_build, provenance};
pub use status::{forget_changed, gc, status, status_of, GcReport, StageStatus, StatusReport, Why, WhyCode};
pub use write::{WriteOutcome, DATASET_MARKER};

use crate::cache::{CacheError, WorkDir};
use crate::config::{ConfigError, LoadedConfig};
use crate::dataset::card::Counts;
use crate::dataset::{ShardInfo, WriteError};
use crate::detect::{DetectCounts, ModelFiles};
use crate::inputs::InputError;
use crate::plan::Plan;
use crate::report::{Problem, Reason, StageReport};
use crate::runtime::ModelError;
use crate::util::failpoint::Point;
use crate::util::progress::Bar;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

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
    /// One video could not be annotated (reported and skipped by the executor), with the cause.
    #[error("the video cannot be annotated ({})", reason.as_str())]
    Video { reason: Reason, source: Box<dyn std::error::Error + Send + Sync> },
    #[error(transparent)]
    Cache(#[from] CacheError),
    #[error(transparent)]
    Plan(#[from] crate::plan::PlanError),
    #[error("annotate shards {missing:?} of {of} have not completed (no annotate/I-of-{of}.json in the work directory); run or resubmit them first")]
    ShardsMissing { missing: Vec<usize>, of: usize },
    #[error("no annotate shard has completed in this work directory{}; run `egohafl annotate --shard I --of N` for every shard first", of.map(|n| format!(" (for --of {n})")).unwrap_or_default())]
    NoMarkers { of: Option<usize> },
    #[error("annotate shards {stale:?} of {of} were run for another plan (captions, videos, models or settings changed since); re-run them with `egohafl annotate --shard I --of {of}`, then write")]
    ShardsStale { stale: Vec<usize>, of: usize },
    #[error("--shard {shard} is not below --of {of}")]
    BadShard { shard: usize, of: usize },
    #[error("cannot start {threads} worker threads: --threads must be in 1 ..= {}", crate::config::MAX_THREADS)]
    ThreadCount { threads: usize },
    #[error("cannot start {threads} worker threads")]
    Threads { threads: usize, source: rayon::ThreadPoolBuildError },
    #[error("{which}")]
    Place { which: &'static str, source: crate::util::places::PlaceError },
    #[error(
        "work_dir {path} holds files egohafl did not write (no `{}/` in it): a work directory lies inside the output, or is a new, empty or earlier egohafl work directory; choose another",
        crate::cache::CACHE_DIR
    )]
    ForeignWorkDir { path: PathBuf },
    #[error(transparent)]
    Origin(#[from] origin::OriginError),
    #[error("cannot compare the plan with the last build's ({path}; the plan is sorted in the system's temporary folder)")]
    Freshness { path: PathBuf, source: std::io::Error },
}

/// Refuses an output or work directory that is, holds or lies in an input (or is the root or the home
/// folder), and a work directory outside the output that holds someone else's files.
fn check_places(cfg: &LoadedConfig, output: &Path) -> Result<(), BuildError> {
    let inputs = cfg.input_places();
    let place = |which| move |source| BuildError::Place { which, source };
    crate::util::places::check_target(output, &inputs).map_err(place("the output"))?;
    let work = cfg.work_dir(output);
    crate::util::places::check_target(&work, &inputs).map_err(place("work_dir"))?;
    let inside = crate::util::places::resolved(&work).starts_with(crate::util::places::resolved(output));
    let owned = |w: &Path| std::fs::read_dir(w).map_or(true, |mut d| d.next().is_none()) || w.join(crate::cache::CACHE_DIR).is_dir();
    if !inside && work.exists() && !owned(&work) {
        return Err(BuildError::ForeignWorkDir { path: work });
    }
    Ok(())
}

/// What a run does: everything, one annotate shard of a cluster job, or the final write.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Run {
    /// Plan, annotate every video, write.
    #[default]
    Full,
    /// Annotate a deterministic 1/`of` of the videos (plan order, index mod `of` == `shard`) into the
    /// shared work directory; write `annotate/{shard}-of-{of}.json` (the completion marker) last.
    Annotate { shard: usize, of: usize },
    /// Assemble the dataset from the cache once every annotate shard has its marker; runs no model.
    Write { of: Option<usize> },
}

#[derive(Debug, Clone)]
pub struct BuildOptions {
    pub run: Run,
    pub output: PathBuf,
    /// Stop (as if killed) at a named point: for the fault tests only (`EGOHAFL_FAILPOINT`).
    pub failpoint: Option<String>,
    pub threads: usize,
    pub progress: bool,
    /// Build even where the output was built from another config file (it becomes this one's).
    pub force: bool,
}

/// Everything a build found and did.
#[derive(Debug)]
pub struct BuildOutcome {
    pub output: PathBuf,
    pub shards: Vec<(String, Vec<ShardInfo>)>,
    pub counts: Counts,
    pub problems: Vec<Problem>,
    /// Per-stage counters in pipeline order.
    pub stages: StageReport,
    pub detect: DetectCounts,
    /// What this run's decoding did (frames, corrupt packets skipped).
    pub decoder: crate::decode::DecodeCounts,
    pub seconds: f64,
    pub shards_written: u64,
    pub shards_unchanged: u64,
    /// Shards (`data/...`) left as they were.
    pub unchanged_paths: std::collections::BTreeSet<String>,
    pub warnings: Vec<String>,
    /// Why nothing was planned (one line), when nothing was.
    pub why_empty: Option<String>,
}

impl BuildOutcome {
    pub fn rows(&self) -> u64 {
        self.counts.clips.values().sum()
    }
}

/// A bar that moves with every decoded frame, with rate and ETA: its length is the frames the selected
/// videos' tracking units span (estimated from their durations and frame rates).
fn frames_progress(cfg: &LoadedConfig, plan: &Plan, videos: &[usize], enabled: bool, what: &str) -> Result<Bar, BuildError> {
    if !enabled {
        return Ok(Bar::hidden());
    }
    let mut frames = 0;
    for &i in videos {
        let vp = plan.video(i)?;
        // Each unit settles its own estimate when it ends (see `util::progress`).
        frames +=
            crate::track::units(&vp, &cfg.config.detect).iter().map(|u| u.frames_estimate(vp.info.duration, vp.info.fps)).sum::<u64>();
    }
    let template = "{prefix:>9} [{bar:30}] {human_pos}/{human_len} frames {per_sec} ETA {eta} ({elapsed})";
    Ok(Bar::frames(frames, template, what.to_owned()))
}

/// This process's peak resident set size (Linux `VmHWM`), in KiB; 0 where unknown.
pub fn peak_rss_kib() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| l.split_whitespace().nth(1)?.parse().ok()))
        .unwrap_or(0)
}

/// A failpoint for the fault tests (see [`crate::util::failpoint`]), from the options rather than the environment.
pub fn failpoint(opts: &BuildOptions, at: Point) {
    if let Some(fp) = opts.failpoint.as_deref() {
        crate::util::failpoint::act(fp, at);
    }
}

/// The outcome of a run that wrote no dataset (an annotate shard, or a build with no usable clip).
fn unwritten(
    opts: &BuildOptions,
    counts: Counts,
    problems: Vec<Problem>,
    stages: StageReport,
    detect: DetectCounts,
    t0: Instant,
    warnings: Vec<String>,
) -> BuildOutcome {
    BuildOutcome {
        output: opts.output.clone(),
        shards: Vec::new(),
        counts,
        problems,
        stages,
        detect,
        decoder: Default::default(),
        seconds: t0.elapsed().as_secs_f64(),
        shards_written: 0,
        shards_unchanged: 0,
        unchanged_paths: Default::default(),
        warnings,
        why_empty: None,
    }
}

fn thread_pool(threads: usize) -> Result<rayon::ThreadPool, BuildError> {
    if !(1..=crate::config::MAX_THREADS).contains(&threads) {
        return Err(BuildError::ThreadCount { threads });
    }
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().map_err(|source| BuildError::Threads { threads, source })
}

fn open_work(cfg: &LoadedConfig, opts: &BuildOptions) -> Result<WorkDir, BuildError> {
    let root = cfg.work_dir(&opts.output);
    Ok(match opts.run {
        Run::Annotate { shard, of } if shard >= of => return Err(BuildError::BadShard { shard, of }),
        Run::Annotate { shard, of } => WorkDir::open_with_lock(&root, &format!("{}/annotate-{shard}-of-{of}", crate::cache::LOCKS_DIR))?,
        // Nothing to write from: refused before the work directory is created.
        Run::Write { of } if !root.join(crate::cache::CACHE_DIR).is_dir() => return Err(BuildError::NoMarkers { of }),
        _ => WorkDir::open(&root)?,
    })
}

pub fn build(cfg: &LoadedConfig, opts: &BuildOptions) -> Result<BuildOutcome, BuildError> {
    let root = cfg.work_dir(&opts.output);
    let (out_was, root_was) = (opts.output.exists(), root.exists());
    let r = run_build(cfg, opts);
    // A build that could not start (no captions, no model, no ONNX Runtime) leaves no work directory
    // (and no output folder) where there was none: only what it made itself, and only while that holds
    // nothing but its skeleton (locks, empty folders, remembered probes).
    if r.is_err() && !root_was && WorkDir::remove_if_skeleton(&root) && !out_was {
        let _ = std::fs::remove_dir(&opts.output);
    }
    r
}

fn run_build(cfg: &LoadedConfig, opts: &BuildOptions) -> Result<BuildOutcome, BuildError> {
    let t0 = Instant::now();
    let workers = thread_pool(opts.threads)?;
    check_places(cfg, &opts.output)?;
    if !matches!(opts.run, Run::Annotate { .. }) {
        // Before any work: a folder holding someone else's README.md or data/ is refused, not overwritten.
        write::check_output_folder(&opts.output)?;
    }
    origin::check(cfg, &opts.output, opts.force)?;
    let work = open_work(cfg, opts)?;
    // write: every annotate shard must have finished (checked here, before any input is read) for the
    // plan seen now (checked once the plan is made); their problems are carried into the dataset's.
    let markers = match opts.run {
        Run::Write { of } => Some(markers::completed(&work, of)?),
        _ => None,
    };
    let mut stages = StageReport::default();
    // The plan probes its videos on the workers.
    // Probes and identities remembered by the videos' stat data (recorded here, for status, gc and plan).
    let (inp, plan) = workers.install(|| prepare::read_and_plan(cfg, &work.file_memo(false), &mut stages))?;
    let mut problems: Vec<Problem> = inp.problems.into_iter().chain(plan.problems.iter().cloned()).collect();
    let files = ModelFiles::load(&cfg.config.detect, |p| cfg.resolve(p))?;
    // `write` runs no model: it loads none (no detector, no HaMeR: a 2.7-GB export on the write node),
    // and takes the reconstructor's identity from its files, as `status` does.
    // The HaMeR export's hashes remembered by their stat data: a cluster's tasks do not each read it.
    let memo = crate::runtime::ModelMemo::open(&work.file(crate::runtime::MODEL_MEMO), false);
    let Models { pool, mut rec, stages: cached } = Models::load(cfg, &files, matches!(opts.run, Run::Write { .. }), &memo)?;
    memo.save().map_err(|source| WriteError::Io { path: work.file(crate::runtime::MODEL_MEMO), source })?;
    let selected: Vec<usize> = match opts.run {
        Run::Annotate { shard, of } => markers::shard_videos(plan.videos.len(), shard, of),
        _ => (0..plan.videos.len()).collect(),
    };
    // The HaMeR export is read only when some hand must be made: up front when the records say so
    // (a broken export refused before any work), else never (a rebuild whose hands are all cached).
    if let Some(r) = rec.as_mut() {
        if cached.hands_to_make(&work, cfg, &plan, &selected)? {
            r.get()?;
        }
    }
    let shard_problems = match markers {
        Some((of, m)) => markers::verify(m, of, cfg, &plan, &cached)?,
        None => BTreeMap::new(),
    };
    let pb = frames_progress(cfg, &plan, &selected, opts.progress, "annotate")?;
    let mut a = executor::Annotate {
        cfg,
        work: &work,
        pool: &pool,
        stages: &cached,
        workers: &workers,
        cache_only: matches!(opts.run, Run::Write { .. }),
        keep_rows: !matches!(opts.run, Run::Annotate { .. }),
        progress: &pb,
        failpoint: opts.failpoint.as_deref(),
        shard_problems,
    }
    .run(&plan, &selected, rec.as_mut())?;
    pb.finish_and_clear();
    problems.extend(a.problems.iter().cloned());
    stages.append(std::mem::take(&mut a.stages));
    // This config's record of the keys it uses, for gc with another config on this work directory.
    let suffix = match opts.run {
        Run::Annotate { shard, of } => format!("-annotate-{shard}-of-{of}"),
        _ => String::new(),
    };
    work.note_config(&format!("{}{suffix}", config_id(cfg)), &cfg.path, &a.keys)?;
    if let Run::Annotate { shard, of } = opts.run {
        // The shard's completion marker, written last.
        let plan_fp = markers::fingerprint(cfg, &plan, &selected, &cached)?;
        markers::write(&work, &AnnotateMarker { shard, of, plan: plan_fp, problems: a.video_problems })?;
        let decoder = a.decoder;
        let counts = card_counts(a.videos, &a.placed, &a.rows, &problems);
        return Ok(BuildOutcome { decoder, ..unwritten(opts, counts, problems, stages, pool.counts(), t0, a.warnings) });
    }
    finish(cfg, opts, &Finish { work: &work, plan: &plan, files: &files, stages: &cached, pool: &pool, t0 }, a, problems, stages)
}

/// The card's counts, made in this one place: the videos annotated, the rows' clips, frames and hands,
/// the place stage's hands, and the clips dropped, by reason, from the problems.
fn card_counts(videos: u64, placed: &crate::place::PlacedHands, rows: &write::Rows, problems: &[Problem]) -> Counts {
    let mut counts = Counts { videos, ..Default::default() };
    rows.count_into(&mut counts);
    placed.count_into(&mut counts);
    for p in problems {
        *counts.dropped.entry(p.reason.as_str().to_owned()).or_default() += p.clips;
    }
    counts.dropped.retain(|_, n| *n > 0);
    counts
}

/// A config's id in the work directory's records: of its file's absolute path.
pub fn config_id(cfg: &LoadedConfig) -> String {
    use sha2::Digest;
    let path = std::fs::canonicalize(&cfg.path).unwrap_or_else(|_| cfg.path.clone());
    hex::encode(&sha2::Sha256::digest(path.to_string_lossy().as_bytes())[..16])
}

struct Finish<'a> {
    work: &'a WorkDir,
    plan: &'a Plan,
    files: &'a ModelFiles,
    stages: &'a CachedStages,
    pool: &'a DetectorPool,
    t0: Instant,
}

/// The place counters, the write stage and the run's records in the work directory.
fn finish(
    cfg: &LoadedConfig,
    opts: &BuildOptions,
    f: &Finish,
    done: executor::Annotated,
    problems: Vec<Problem>,
    mut stages: StageReport,
) -> Result<BuildOutcome, BuildError> {
    let executor::Annotated { rows, mut warnings, decoder, videos, placed, .. } = done;
    failpoint(opts, Point::Write);
    let counts = card_counts(videos, &placed, &rows, &problems);
    let empty = rows.is_empty();
    let Some(rows) = rows.finish()?.filter(|_| !empty) else {
        // Nothing usable (every video missing, say an unmounted disk): the previous output stays whole.
        warnings.push(format!(
            "no clip could be annotated: nothing was written, {} is left as it was",
            crate::util::fs::shown(&opts.output).display()
        ));
        return Ok(BuildOutcome { decoder, ..unwritten(opts, counts, problems, stages, f.pool.counts(), f.t0, warnings) });
    };
    let prov = provenance(cfg, f.files, f.stages);
    let about = crate::dataset::card::About::new(&cfg.config.output, f.plan.videos.iter().map(|v| v.entry.uid.as_str()));
    let out = drive::once(
        write::WriteStage {
            out_dir: &opts.output,
            work: f.work,
            cfg: &cfg.config.write,
            name: &cfg.config.output.name,
            about: &about,
            provenance: &prov,
            counts: &counts,
            problems: &problems,
            videos: &f.plan.videos,
            built_from: &origin::BuiltFrom::of(cfg, &opts.output),
            failpoint: &|n| failpoint(opts, n),
        },
        rows,
        &mut stages,
    )?;
    // After the dataset: the plan it was built from, for `status` to tell what a caption edit changes.
    let written = out.shards.iter().map(|(s, infos)| (s.clone(), (infos.len(), infos.iter().map(|i| i.rows).sum()))).collect();
    freshness::record(&f.work.file(freshness::RECORD), f.plan, written, cfg.config.write.rows_per_shard)
        .map_err(|source| WriteError::Io { path: f.work.file(freshness::RECORD), source })?;
    let outcome = BuildOutcome {
        output: opts.output.clone(),
        shards: out.shards,
        counts,
        problems,
        stages,
        detect: f.pool.counts(),
        decoder,
        seconds: f.t0.elapsed().as_secs_f64(),
        shards_written: out.written,
        shards_unchanged: out.unchanged,
        unchanged_paths: out.unchanged_paths,
        warnings: f.plan.warnings.iter().cloned().chain(warnings).chain(out.warnings).collect(),
        why_empty: f.plan.why_empty(),
    };
    record_run(f.work, &outcome)?;
    Ok(outcome)
}

/// `last_run.json` (wall time, peak RSS, the dataset's counts as the card gives them, the detector's
/// model calls, the frames decoded and corrupt packets skipped) and
/// `last_build.json` (the stage counters) in the work directory: what scripts and tests read, rather
/// than the printed summary.
fn record_run(work: &WorkDir, outcome: &BuildOutcome) -> Result<(), BuildError> {
    let run = serde_json::json!({ "wall_seconds": outcome.seconds, "peak_rss_kib": peak_rss_kib(), "counts": outcome.counts, "detector": outcome.detect, "decoder": outcome.decoder });
    let p = work.file("last_run.json");
    let written = (|| {
        use std::io::Write;
        let mut f = crate::util::atomic::AtomicFile::create(&p)?;
        f.write_all(&serde_json::to_vec_pretty(&run).expect("json"))?;
        crate::util::failpoint::hit(Point::LastRun);
        f.commit()
    })();
    written.map_err(|source| WriteError::Io { path: p, source })?;
    let p = work.file("last_build.json");
    crate::util::atomic::write_file(&p, &serde_json::to_vec_pretty(&outcome.stages).expect("counters serialise"))
        .map_err(|source| WriteError::Io { path: p, source })?;
    Ok(())
}
