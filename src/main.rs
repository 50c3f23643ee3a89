//! The `egohafl` command line: `build`, `plan`, `annotate`, `write`, `status`, `gc`, `compare`, `upload`,
//! `export`, `ls`, `preview` and `bench`. Parses arguments (clap derive), runs the library, prints what
//! each command reports; the only place `anyhow` is used.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use egohafl::config::LoadedConfig;
use egohafl::pipeline::{build, plan_build, BuildOptions, BuildOutcome, Run};
use egohafl::report::count;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "egohafl", version, about = "Builds the EgoHaFL dataset: egocentric clips with captions and 3D hands")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Build the dataset described by CONFIG (Parquet shards + dataset card).
    Build {
        /// The build config (TOML; docs/format.md lists every key).
        config: PathBuf,
        /// Output folder (default: [output] dir of the config).
        #[arg(long, short)]
        output: Option<PathBuf>,
        /// Worker threads (videos annotated side by side). Output does not depend on it.
        #[arg(long, default_value_t = default_threads())]
        threads: usize,
        /// No progress bars even on a terminal.
        #[arg(long)]
        quiet: bool,
        /// Hash every video's whole file first and re-run the videos whose content is not the one their
        /// cache was built from (a change that kept size, mtime and the sampled ranges).
        #[arg(long)]
        verify: bool,
        /// Write there even if the output was built from another config file (it becomes this one's).
        #[arg(long)]
        force: bool,
    },
    /// Annotate a deterministic 1/N of the videos into the shared work directory (one cluster task).
    Annotate {
        /// The build config (TOML; docs/format.md lists every key).
        config: PathBuf,
        /// This task's index, 0-based (`$SLURM_ARRAY_TASK_ID`).
        #[arg(long)]
        shard: usize,
        /// How many annotate tasks there are. Always explicit: a resubmitted array task cannot know it.
        #[arg(long)]
        of: usize,
        /// Output folder (default: [output] dir of the config).
        #[arg(long, short)]
        output: Option<PathBuf>,
        /// Worker threads (output does not depend on it).
        #[arg(long, default_value_t = default_threads())]
        threads: usize,
        /// Write there even if the output was built from another config file (it becomes this one's).
        #[arg(long)]
        force: bool,
    },
    /// Assemble shards and card from the work directory once every annotate task has finished.
    Write {
        /// The build config (TOML; docs/format.md lists every key).
        config: PathBuf,
        /// The annotate task count (default: from the tasks' completion markers).
        #[arg(long)]
        of: Option<usize>,
        /// Output folder (default: [output] dir of the config).
        #[arg(long, short)]
        output: Option<PathBuf>,
        /// Worker threads (output does not depend on it).
        #[arg(long, default_value_t = default_threads())]
        threads: usize,
        /// Write there even if the output was built from another config file (it becomes this one's).
        #[arg(long)]
        force: bool,
    },
    /// Read the inputs and print the plan (clips per split, what would be dropped) without decoding.
    Plan {
        /// The build config (TOML; docs/format.md lists every key).
        config: PathBuf,
        /// Output folder (default: [output] dir of the config): its work directory's records of the
        /// videos' probes are read (a build's), so an unchanged video is not opened again.
        #[arg(long, short)]
        output: Option<PathBuf>,
    },
    /// Per video and expensive stage (detect, reconstruct): fresh in the cache, or what would re-run and why.
    Status {
        /// The build config (TOML; docs/format.md lists every key).
        config: PathBuf,
        /// Output folder (default: [output] dir of the config).
        #[arg(long, short)]
        output: Option<PathBuf>,
        /// List every video, not only those that would re-run.
        #[arg(long)]
        all: bool,
        /// Hash every video's whole file and compare it with the one its cache was built from.
        #[arg(long)]
        verify: bool,
        /// Print JSON (every video and stage, each reason as a code and a sentence) for scripts.
        #[arg(long)]
        json: bool,
        /// Also tell which of the dataset's files the Hub repo `owner/name` lacks or holds otherwise (what an upload would send).
        #[arg(long)]
        hub: Option<String>,
        /// With --hub: the branch or revision to compare with (default: main).
        #[arg(long, requires = "hub")]
        revision: Option<String>,
        /// With --hub: the Hub's address (default: HF_ENDPOINT, else the public Hub).
        #[arg(long, requires = "hub")]
        endpoint: Option<String>,
    },
    /// Remove cache entries that nothing in CONFIG refers to.
    Gc {
        /// The build config (TOML; docs/format.md lists every key).
        config: PathBuf,
        /// Output folder (default: [output] dir of the config).
        #[arg(long, short)]
        output: Option<PathBuf>,
        /// Say what would be removed, and remove nothing.
        #[arg(long)]
        dry_run: bool,
        /// Also remove the entries of the videos the config lists but that cannot be read now (kept otherwise).
        #[arg(long)]
        forget_unreadable: bool,
    },
    /// Compare two datasets clip by clip (what a re-annotation changed): clips in both or one only, hands
    /// matched per frame, per-field differences. Exits 0 when identical, 3 when they differ (1: an error).
    Compare {
        /// One side: a dataset folder, a folder of Hub-style shards, or SFHand's CSV lists.
        a: PathBuf,
        /// The other side, in any of the same forms.
        b: PathBuf,
        /// Print the comparison as JSON.
        #[arg(long)]
        json: bool,
        /// How many uids to list for each difference (the first, in uid order).
        #[arg(long, default_value_t = egohafl::publish::compare::LISTED_UIDS)]
        uids: usize,
    },
    /// Draw one clip's 16 frames with boxes, left/right colours and 2D skeletons as a contact sheet.
    Preview {
        /// A dataset folder written by `build`.
        dataset: PathBuf,
        /// The clip's uid (as in the `uid` column).
        uid: String,
        /// The PNG to write.
        #[arg(long, short, default_value = "clip.png")]
        output: PathBuf,
        /// The clip's video (default: the path recorded in the dataset's sources.json).
        #[arg(long)]
        video: Option<PathBuf>,
    },
    /// List a dataset's clips: uid, split, video, seconds, frames with hands, hands, hands with 3D,
    /// rejected 3D by reason, caption (tab-separated), to find what to preview or export.
    Ls {
        /// A dataset folder written by `build`.
        dataset: PathBuf,
        /// Only the clips of this video (its `video_id`).
        #[arg(long)]
        video: Option<String>,
        /// One JSON object a line (JSON Lines) instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Publish a built dataset to a Hugging Face dataset repo in one commit, sending only what changed.
    Upload {
        /// A dataset folder written by `build`.
        dataset: PathBuf,
        /// `owner/name`.
        #[arg(long)]
        repo: String,
        /// The branch to commit to (default: main).
        #[arg(long)]
        revision: Option<String>,
        /// Create the repo private (when it does not exist yet).
        #[arg(long)]
        private: bool,
        /// The Hub endpoint (default: HF_ENDPOINT, else huggingface.co).
        #[arg(long)]
        endpoint: Option<String>,
        /// Publish even a dataset with no rows (its commit deletes the shards the repo has).
        #[arg(long)]
        allow_empty: bool,
        /// Publish even a dataset with fewer rows in a split than the Hub's shards hold (a video lost
        /// since the last upload, say), or one that replaces Hub shards whose rows cannot be read.
        #[arg(long)]
        allow_shrink: bool,
        /// Seconds a Hub response may go without a byte before the request fails (and is retried).
        #[arg(long, default_value_t = 60)]
        timeout: u64,
    },
    /// Export a built dataset to another layout (`sfhand`: the CSVs + LMDB SFHand's loader reads).
    Export {
        /// The layout to write.
        #[arg(long, value_enum, default_value = "sfhand")]
        format: ExportFormat,
        /// A dataset folder written by `build`.
        dataset: PathBuf,
        /// The export folder (replaced whole when it holds an earlier export).
        out: PathBuf,
        /// MANO `.npz` (docs/models.md), required by `--format sfhand`: adds `vertices (N,778,3)` to every frame with MANO parameters.
        #[arg(long)]
        mano: Option<PathBuf>,
        /// Replace OUT even if it is not an earlier egohafl export.
        #[arg(long)]
        force: bool,
        /// Also write each source video as SFHand's shipped config reads it: `v1/videos_224p/{video_id}.mp4`,
        /// constant 30 fps, 224-px short side (then set `EgoHaFL_root` to that folder). Only videos whose
        /// source or encoding settings changed since the export OUT holds are encoded again.
        #[arg(long)]
        videos: bool,
        /// With --videos: hash each source video's whole file and refuse one that is not the file the
        /// build hashed when it tracked it (the size and sampled ranges are always checked).
        #[arg(long, requires = "videos")]
        verify: bool,
        /// Without --videos: leave out the videos of the export OUT holds (they are kept by default).
        #[arg(long, conflicts_with = "videos")]
        drop_videos: bool,
    },
    /// A dataset's quality as a page (index.html, summary.json): counts, distributions, jitter, worst videos.
    Report(egohafl::publish::report::cli::ReportArgs),
    /// Benchmarks (numbers for docs/PERFORMANCE.md).
    Bench {
        #[command(subcommand)]
        what: egohafl::bench::cli::BenchCmd,
    },
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum ExportFormat {
    Sfhand,
}

fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

fn print_summary(o: &BuildOutcome) {
    println!("egohafl build: {}", egohafl::util::fs::shown(&o.output).display());
    println!("  {:<11} {:>8} {:>8} {:>8} {:>9}", "stage", "kept", "cached", "dropped", "seconds");
    for (name, s) in o.stages.iter() {
        println!("  {:<11} {:>8} {:>8} {:>8} {:>9.2}", name, s.kept, s.cached, s.dropped_total(), s.seconds);
    }
    println!("  (a stage's seconds are summed over the threads it ran on; `total` below is wall time; place's `dropped` are hands whose 3D was rejected, kept with their 2D)");
    let c = &o.counts;
    let per_split: Vec<String> = c.clips.iter().map(|(s, n)| format!("{s} {n}")).collect();
    println!("  clips: {} ({})", o.rows(), per_split.join(", "));
    println!(
        "  videos: {}  frames: {}  frames with a hand: {}  hands: {} (right {}, left {})",
        c.videos, c.frames, c.frames_with_hands, c.hands, c.right_hands, c.left_hands
    );
    println!(
        "  detector: {} frames tracked, {} palm runs, {} landmark runs ({} hands tracked back, {} seen twice dropped)",
        o.detect.frames, o.detect.palm_runs, o.detect.landmark_runs, o.detect.backtracked, o.detect.duplicates
    );
    println!("  decoder: {} frames decoded, {} corrupt packets skipped", o.decoder.frames, o.decoder.corrupt_packets);
    println!("  shards: {} written, {} unchanged", o.shards_written, o.shards_unchanged);
    for w in &o.warnings {
        println!("  warning: {w}");
    }
    for (split, shards) in &o.shards {
        for s in shards {
            let what = if o.unchanged_paths.contains(&s.path) { "unchanged" } else { "wrote" };
            println!("  {what:<9} {} ({} rows, {} bytes)  [{split}]", s.path, s.rows, s.bytes);
        }
    }
    if let Some(e) = &c.reprojection {
        println!(
            "  hands with 3D: {}; reprojection error of the 3D joints: median {:.2} px, p90 {:.2} px (mean {:.2})",
            c.hands_placed, e.median_px, e.p90_px, e.mean_px
        );
    }
    for (what, m) in [
        ("hands kept with their 3D rejected (2D kept)", &c.hands_rejected),
        ("hands removed", &c.hands_dropped),
        ("dropped clips by reason", &c.dropped),
    ] {
        if !m.is_empty() {
            println!("  {what}: {}", m.iter().map(|(r, n)| format!("{r} {n}")).collect::<Vec<_>>().join(", "));
        }
    }
    if !o.problems.is_empty() {
        match o.rows() {
            // Nothing was written, failures.jsonl included: the list is only here.
            0 => println!("  {} problem(s) (nothing was written, so no failures.jsonl):", o.problems.len()),
            _ => println!("  {} problem(s), listed in {}:", o.problems.len(), o.output.join("failures.jsonl").display()),
        }
        for p in o.problems.iter().take(20) {
            println!("    {p}");
        }
        if o.problems.len() > 20 {
            println!("    ... and {} more", o.problems.len() - 20);
        }
    }
    println!("  total {:.2} s", o.seconds);
}

/// Exit status of a usage error (sysexits' EX_USAGE), apart from 2 (nothing built) and 1 (failure).
const EXIT_USAGE: u8 = 64;

fn run() -> Result<ExitCode> {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            // --help and --version are not errors.
            return Ok(if e.use_stderr() { ExitCode::from(EXIT_USAGE) } else { ExitCode::SUCCESS });
        }
    };
    let failpoint = std::env::var("EGOHAFL_FAILPOINT").ok();
    match cli.cmd {
        Cmd::Build { config, output, threads, quiet, verify, force } => {
            let progress = !quiet && std::io::stderr().is_terminal();
            if verify {
                let cfg = LoadedConfig::load(&config)?;
                for v in egohafl::pipeline::forget_changed(&cfg, &cfg.output_dir(output.as_deref()))? {
                    eprintln!("warning: video {v}: its file is not the one its cache was built from: annotating it again");
                }
            }
            return build_or_write(
                &config,
                output,
                BuildOptions { run: Run::Full, output: PathBuf::new(), threads, progress, failpoint, force },
            );
        }
        Cmd::Write { config, of, output, threads, force } => {
            return build_or_write(
                &config,
                output,
                BuildOptions { run: Run::Write { of }, output: PathBuf::new(), threads, progress: false, failpoint: None, force },
            );
        }
        Cmd::Annotate { config, shard, of, output, threads, force } => annotate(&config, (shard, of), output, (threads, force), failpoint)?,
        Cmd::Plan { config, output } => return print_plan(&config, output),
        Cmd::Status { config, output, all, verify, json, hub, revision, endpoint } => {
            let hub = hub.map(|repo| HubSide { repo, revision, endpoint });
            print_status(&config, output, (all, verify, json), hub.as_ref())?
        }
        Cmd::Gc { config, output, dry_run, forget_unreadable } => gc(&config, output, dry_run, forget_unreadable)?,
        Cmd::Upload { dataset, repo, revision, private, endpoint, allow_empty, allow_shrink, timeout } => {
            let endpoint = endpoint.or_else(|| std::env::var("HF_ENDPOINT").ok());
            let read_timeout = std::time::Duration::from_secs(timeout.max(1));
            upload(egohafl::publish::hub::UploadOptions {
                dataset,
                repo,
                revision,
                private,
                endpoint,
                allow_empty,
                allow_shrink,
                read_timeout,
            })?
        }
        Cmd::Export { format: ExportFormat::Sfhand, dataset, out, mano, force, videos, verify, drop_videos } => {
            let progress = std::io::stderr().is_terminal();
            export(egohafl::publish::export::ExportOptions { dataset, out, mano, force, videos, verify, drop_videos, progress })?
        }
        Cmd::Compare { a, b, json, uids } => return compare(&a, &b, json, uids),
        Cmd::Preview { dataset, uid, output, video } => {
            egohafl::publish::preview::preview(&dataset, &uid, video.as_deref(), &output)?;
            println!("wrote {}", output.display());
        }
        Cmd::Ls { dataset, video, json } => list(&dataset, video.as_deref(), json)?,
        Cmd::Report(args) => egohafl::publish::report::cli::run(args)?,
        Cmd::Bench { what } => egohafl::bench::cli::run(what)?,
    }
    Ok(ExitCode::SUCCESS)
}

/// `export`: its warnings and what it wrote.
fn export(o: egohafl::publish::export::ExportOptions) -> Result<()> {
    let r = egohafl::publish::export::export_sfhand(&o)?;
    for w in &r.warnings {
        eprintln!("warning: {}", egohafl::util::secrets::redact(w));
    }
    let v = match (o.videos, r.videos) {
        (true, n) => format!(", {n} videos at 30 fps ({} encoded, {} unchanged or shared)", r.videos_encoded, n - r.videos_encoded),
        (false, 0) => String::new(),
        (false, n) => format!(", {n} videos kept from the export replaced"),
    };
    println!(
        "wrote {}: {}, {} ({} without 3D left out){v}",
        o.out.display(),
        count(r.clips as u64, "clip"),
        count(r.hands as u64, "hand"),
        count(r.hands_without_3d as u64, "hand")
    );
    Ok(())
}

/// `compare`: the report (text or JSON); exit status 3 when the two differ.
fn compare(a: &std::path::Path, b: &std::path::Path, json: bool, uids: usize) -> Result<ExitCode> {
    let c = egohafl::publish::compare::compare_dirs(a, b, uids)?;
    if json {
        let mut v = serde_json::to_value(&c).expect("json");
        for (name, f) in &c.fields {
            v["fields"][name]["mean_abs"] = serde_json::json!(f.mean_abs());
        }
        v["identical"] = serde_json::json!(c.identical());
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
    } else {
        print!("{}", egohafl::publish::compare::render(&c));
    }
    Ok(if c.identical() { ExitCode::SUCCESS } else { ExitCode::from(3) })
}

/// `build` and `write`: the summary, and exit status 2 when no clip could be annotated.
fn build_or_write(config: &std::path::Path, output: Option<PathBuf>, opts: BuildOptions) -> Result<ExitCode> {
    let cfg = LoadedConfig::load(config)?;
    let opts = BuildOptions { output: cfg.output_dir(output.as_deref()), ..opts };
    let what = if matches!(opts.run, Run::Write { .. }) { "writing" } else { "building" };
    let outcome = build(&cfg, &opts).with_context(|| format!("{what} {}", config.display()))?;
    print_summary(&outcome);
    if outcome.rows() == 0 {
        match &outcome.why_empty {
            Some(why) => eprintln!("error: no clip could be annotated: {why}"),
            None => eprintln!("error: no clip could be annotated; see the problems above"),
        }
        return Ok(ExitCode::from(2));
    }
    Ok(ExitCode::SUCCESS)
}

fn annotate(
    config: &std::path::Path,
    (shard, of): (usize, usize),
    output: Option<PathBuf>,
    (threads, force): (usize, bool),
    failpoint: Option<String>,
) -> Result<()> {
    let cfg = LoadedConfig::load(config)?;
    let output = cfg.output_dir(output.as_deref());
    // A bar on a terminal; none in a cluster task's log.
    let progress = std::io::stderr().is_terminal();
    let o = build(&cfg, &BuildOptions { run: Run::Annotate { shard, of }, output, threads, progress, failpoint, force })
        .with_context(|| format!("annotate shard {shard} of {of} of {}", config.display()))?;
    for (name, s) in o.stages.iter() {
        println!("  {:<11} ran {:>6}  cached {:>6}  dropped {:>6}  ({})", name, s.kept, s.cached, s.dropped_total(), s.unit.as_str());
    }
    for p in &o.problems {
        println!("  {p}");
    }
    println!("annotate shard {shard} of {of}: done ({:.2} s)", o.seconds);
    Ok(())
}

fn print_plan(config: &std::path::Path, output: Option<PathBuf>) -> Result<ExitCode> {
    let cfg = LoadedConfig::load(config)?;
    let work = egohafl::cache::WorkDir::open_readonly(&cfg.work_dir(&cfg.output_dir(output.as_deref())));
    let (inp, plan) = plan_build(&cfg, &work.file_memo(false))?;
    println!("videos listed: {}  caption rows read: {}  EgoVid clips with K: {}", inp.videos.len(), inp.caption_rows, inp.intrinsics.len());
    println!("videos planned: {}  clips planned: {}", plan.videos.len(), plan.clip_count());
    for split in egohafl::plan::Split::ALL {
        let n = plan.split_count(split);
        println!("  {}: {}", split.name(), count(n as u64, "clip"));
    }
    for p in inp.problems.iter().chain(&plan.problems) {
        println!("  {p}");
    }
    for w in &plan.warnings {
        println!("  warning: {w}");
    }
    if let Some(why) = plan.why_empty() {
        eprintln!("error: {why}");
        return Ok(ExitCode::from(2));
    }
    Ok(ExitCode::SUCCESS)
}

fn gc(config: &std::path::Path, output: Option<PathBuf>, dry_run: bool, forget_unreadable: bool) -> Result<()> {
    let cfg = LoadedConfig::load(config)?;
    let out = cfg.output_dir(output.as_deref());
    let Some(r) = egohafl::pipeline::gc(&cfg, &out, dry_run, forget_unreadable)? else {
        println!("no build has used {} yet: nothing to remove", cfg.work_dir(&out).display());
        return Ok(());
    };
    print!("{}", r.render(dry_run));
    let c = egohafl::cache::cache_reads();
    println!("cache read: {} bytes ({} records, {} entries loaded): gc needs only the keys", c.bytes, c.records, c.entries);
    Ok(())
}

/// `status --hub`: the repo to compare the dataset folder with.
struct HubSide {
    repo: String,
    revision: Option<String>,
    endpoint: Option<String>,
}

fn print_status(
    config: &std::path::Path,
    output: Option<PathBuf>,
    (all, verify, json): (bool, bool, bool),
    hub: Option<&HubSide>,
) -> Result<()> {
    let cfg = LoadedConfig::load(config)?;
    let out = cfg.output_dir(output.as_deref());
    let rep = egohafl::pipeline::status_of(&cfg, &out, verify)?;
    let behind = match hub {
        Some(h) => Some(egohafl::publish::hub::behind(&out, &h.repo, h.revision.as_ref(), h.endpoint.as_ref())?),
        None => None,
    };
    if json {
        let mut j = rep.to_json(&cfg.work_dir(&out), verify);
        if let (Some(b), Some(h)) = (&behind, hub) {
            j["hub"] = serde_json::json!({ "repo": h.repo, "lacks": b.uploaded, "unchanged": b.unchanged, "stale": b.deleted });
        }
        println!("{}", serde_json::to_string_pretty(&j)?);
        return Ok(());
    }
    print!("{}", rep.render(&cfg.work_dir(&out), all, verify));
    if let (Some(b), Some(h)) = (&behind, hub) {
        print!("{}", b.render_behind(&h.repo));
    }
    let r = &rep.reads;
    println!("cache read: {} bytes ({} records, {} entries loaded) for {} keys", r.bytes, r.records, r.entries, rep.keys.len());
    Ok(())
}

/// `ls`: a line (or a JSON object) per clip, printed as the shards are read.
fn list(dataset: &std::path::Path, video: Option<&str>, json: bool) -> Result<()> {
    use egohafl::publish::list::{list, ListError, HEADER};
    use std::io::Write;
    egohafl::dataset::read::shards(dataset)?; // a folder that is no dataset: refused before the header
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    if !json {
        writeln!(out, "{HEADER}")?;
    }
    let n = list(dataset, video, &mut |l| {
        if json {
            serde_json::to_writer(&mut out, &l).map_err(std::io::Error::from)?;
            writeln!(out)?;
        } else {
            writeln!(out, "{}", l.text())?;
        }
        Ok::<(), ListError>(())
    })?;
    out.flush()?;
    if !json {
        eprintln!("{}", count(n, "clip"));
    }
    Ok(())
}

fn upload(o: egohafl::publish::hub::UploadOptions) -> Result<()> {
    let repo = o.repo.clone();
    let r = egohafl::publish::hub::upload(&o)?;
    for f in &r.uploaded {
        println!("  upload   {f}");
    }
    for f in &r.deleted {
        println!("  delete   {f}");
    }
    match &r.commit {
        Some(c) => println!(
            "{repo}: {} uploaded, {} unchanged, {} deleted in one commit ({c})",
            r.uploaded.len(),
            r.unchanged.len(),
            r.deleted.len()
        ),
        None => println!("{repo}: up to date ({} files unchanged, nothing sent)", r.unchanged.len()),
    }
    Ok(())
}

/// The error and its causes, each once (every error returns its cause rather than print it).
fn report(e: &anyhow::Error) -> String {
    egohafl::util::error::chain(e.as_ref())
}

fn main() -> ExitCode {
    egohafl::startup::prepare_process();
    match run() {
        Ok(code) => code,
        Err(e) => {
            // The last line of defence: no error prints a registered secret or a credential.
            eprintln!("error: {}", egohafl::util::secrets::redact(&report(&e)));
            ExitCode::from(1)
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn each_cause_is_said_once() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file or directory (os error 2)");
        let e = egohafl::config::ConfigError::Read { path: "x.toml".into(), source: io };
        let e = anyhow::Error::new(e).context("building x.toml");
        let r = super::report(&e);
        assert_eq!(r.matches("No such file or directory").count(), 1, "{r}");
        assert!(r.starts_with("building x.toml: cannot read config x.toml"), "{r}");
    }
}
