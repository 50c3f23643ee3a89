//! `egohafl bench`: the measurements behind docs/PERFORMANCE.md, run on a build config's videos.
//! Each prints a Markdown table. Timings are medians of repeated runs on this machine; they are
//! reported, never asserted.
//!
//! - `decode`: our decode+sample (one pass, scaled once to the annotation size) against the `ffmpeg`
//!   CLI decoding and scaling the same frames with the same filter and thread count.
//! - `detect`: the detector's cost per annotated frame for each tracking scope.

use crate::config::{DetectConfig, LoadedConfig, TrackScope};
use crate::decode::{sample, Decoder, Frame, Segment};
use crate::detect::{Hand, HandDetector, ModelFiles};
use crate::pipeline::{plan_build, BuildError, DetectorPool};
use crate::plan::VideoPlan;
use crate::stage::StageName;
use crate::track::{run_unit, units, Hands, Track, TrackError, TrackUnit};
use std::path::{Path, PathBuf};
use std::process::Command;

pub mod cli;
pub mod long;
pub mod plan;
pub mod release;
pub mod setting;
pub mod sweep;
pub mod versus;
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error(transparent)]
    Build(#[from] BuildError),
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error(transparent)]
    Decode(#[from] crate::decode::DecodeError),
    #[error(transparent)]
    Track(#[from] TrackError),
    #[error(transparent)]
    Model(#[from] crate::runtime::ModelError),
    #[error("the ffmpeg CLI failed ({0}); install it (apt-get install ffmpeg) to compare against it")]
    Ffmpeg(String),
    #[error("the ffmpeg CLI cannot be started (install it, apt-get install ffmpeg, to compare against it)")]
    FfmpegSpawn(#[source] std::io::Error),
    #[error("benchmark set-up: {0}")]
    Setup(String),
    #[error("benchmark set-up")]
    Io(#[from] std::io::Error),
    #[error("benchmark set-up: cannot read {path}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("benchmark set-up")]
    Csv(#[from] csv::Error),
    #[error("benchmark set-up")]
    Toml(#[from] toml::ser::Error),
    #[error("benchmark set-up")]
    Json(#[from] serde_json::Error),
    #[error(transparent)]
    Input(#[from] crate::inputs::InputError),
    #[error(transparent)]
    Dataset(#[from] crate::dataset::read::ReadError),
    #[error("benchmark set-up: {what}")]
    Context { what: String, source: Box<dyn std::error::Error + Send + Sync> },
}

/// The worker threads a bench uses by default: every core.
pub fn default_threads() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}

/// A bench input given by a default path relative to the project (the sample video under `.cache/`):
/// as given when it exists, else under the project root this binary was built from; else an error
/// naming both places and how to get it (never an ffmpeg failure further on).
pub fn bench_input(path: &Path) -> Result<PathBuf, BenchError> {
    if path.exists() {
        return Ok(path.to_path_buf());
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let under_root = root.join(path);
    if path.is_relative() && under_root.exists() {
        return Ok(under_root);
    }
    Err(BenchError::Setup(format!(
        "{} is missing (looked here and under the project root {}): run `bash .ci/setup.sh` in the project, which fetches the sample videos, or pass --source",
        path.display(),
        root.display()
    )))
}

/// A video's tracking units for `scope`, tracked with `det`; `on_pick` sees every picked frame.
pub fn track_video(
    cfg: &LoadedConfig,
    d: &DetectConfig,
    vp: &VideoPlan,
    det: &mut HandDetector,
    on_pick: &mut dyn FnMut(&Frame, &[Hand]),
) -> Result<Vec<(TrackUnit, Track)>, TrackError> {
    let io = (cfg.config.decode.short_side, cfg.config.decode.decoder_threads);
    units(vp, d)
        .into_iter()
        .map(|u| Ok((u.clone(), run_unit(&vp.entry.path, &u, io, Hands::Detect(&mut *det), on_pick, &|| {})?)))
        .collect()
}

/// The decode segments of a scope's units.
fn unit_segments(vp: &VideoPlan, d: &DetectConfig) -> Vec<Segment> {
    units(vp, d).into_iter().map(|u| Segment { end: u.end.min(vp.info.duration + 1.0), ..u.segment() }).collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn time_ffmpeg(args: &[String]) -> Result<f64, BenchError> {
    let t = Instant::now();
    let out = Command::new("ffmpeg").args(args).output().map_err(BenchError::FfmpegSpawn)?;
    if !out.status.success() {
        return Err(BenchError::Ffmpeg(String::from_utf8_lossy(&out.stderr).trim().to_owned()));
    }
    Ok(t.elapsed().as_secs_f64())
}

pub fn decode(cfg: &LoadedConfig, repeat: usize) -> Result<(), BenchError> {
    let (_, plan) = plan_build(cfg, &crate::util::fileid::FileMemo::none())?;
    let videos = plan.all().map_err(BuildError::from)?;
    let threads = cfg.config.decode.decoder_threads.max(1);
    println!("| video | mode | frames decoded | egohafl s | ffmpeg CLI s | ratio |");
    println!("|---|---|---|---|---|---|");
    let (mut ours_total, mut cli_total) = (0.0, 0.0);
    for vp in &videos {
        for scope in [TrackScope::Video, TrackScope::Window] {
            let segs = unit_segments(vp, &DetectConfig { scope, ..cfg.config.detect.clone() });
            let mut ours = Vec::new();
            let mut cli = Vec::new();
            let mut frames = 0;
            let mut size = (0, 0);
            for _ in 0..repeat.max(1) {
                let t = Instant::now();
                let mut dec = Decoder::open(&vp.entry.path, cfg.config.decode.short_side, threads)?;
                size = dec.out_size();
                let mut n = 0u64;
                sample(&mut dec, &segs, &mut |ev| {
                    if let crate::decode::Event::Frame(_) = ev {
                        n += 1;
                    }
                    crate::decode::Flow::Continue
                })?;
                ours.push(t.elapsed().as_secs_f64());
                frames = n;
                let mut secs = 0.0;
                for s in &segs {
                    let mut args: Vec<String> = vec!["-v".into(), "error".into(), "-threads".into(), threads.to_string()];
                    if s.start > 0.0 {
                        args.extend(["-ss".into(), format!("{:.6}", s.start)]);
                    }
                    args.extend([
                        "-i".into(),
                        vp.entry.path.display().to_string(),
                        "-t".into(),
                        format!("{:.6}", s.end - s.start),
                        "-an".into(),
                        "-filter_threads".into(),
                        "1".into(),
                        "-vf".into(),
                        format!("scale={}:{}:flags=bilinear,format=rgb24", size.0, size.1),
                        "-f".into(),
                        "null".into(),
                        "-".into(),
                    ]);
                    secs += time_ffmpeg(&args)?;
                }
                cli.push(secs);
            }
            let (o, c) = (median(ours), median(cli));
            ours_total += o;
            cli_total += c;
            println!(
                "| {} ({}x{}) | {} | {frames} | {o:.3} | {c:.3} | {:.2}x |",
                vp.entry.uid,
                size.0,
                size.1,
                if scope == TrackScope::Video { "whole video" } else { "window blocks" },
                o / c
            );
        }
    }
    println!("| **all** | | | {ours_total:.3} | {cli_total:.3} | {:.2}x |", ours_total / cli_total.max(1e-9));
    Ok(())
}

/// Crops/s of the reconstruct stage (batching, ONNX Runtime, MANO, un-flip) against ONNX Runtime alone
/// on the same batches. The sample's crops are repeated `repeat` times to make the run long enough.
pub fn infer(cfg: &LoadedConfig, repeat: usize) -> Result<(), BenchError> {
    let (_, plan) = plan_build(cfg, &crate::util::fileid::FileMemo::none())?;
    let videos = plan.all().map_err(BuildError::from)?;
    let files = ModelFiles::load(&cfg.config.detect, |p| cfg.resolve(p))?;
    let pool = DetectorPool::new(files, &cfg.config.detect)?;
    let Some(mut rec) = crate::reconstruct::Reconstructor::from_config(cfg, &crate::runtime::ModelMemo::none())? else {
        return Err(BenchError::Setup("bench infer needs a config with [reconstruct] model (HaMeR mode)".into()));
    };
    let mut crops: Vec<(Vec<f32>, bool)> = Vec::new();
    for vp in &videos {
        let kernel = cfg.config.reconstruct.crop;
        let mut cut =
            |f: &Frame, hands: &[Hand]| {
                crops.extend(hands.iter().map(|h| {
                    (crate::reconstruct::crop::hamer_crop_with(&f.image, h.box_center, h.box_size, h.is_right, kernel), h.is_right)
                }))
            };
        pool.with(|det| track_video(cfg, &cfg.config.detect, vp, det, &mut cut))??;
    }
    if crops.is_empty() {
        println!("no hand crops in this config's videos");
        return Ok(());
    }
    let jobs: Vec<(&[f32], bool)> = (0..repeat.max(1)).flat_map(|_| crops.iter().map(|(c, r)| (c.as_slice(), *r))).collect();
    let b = rec.batch_size();
    // Pack the batches once for the ONNX Runtime-only side.
    let plane = 3 * crate::reconstruct::crop::PATCH * crate::reconstruct::crop::PATCH;
    let packed: Vec<(Vec<f32>, usize)> = jobs
        .chunks(b)
        .map(|ch| {
            let rows = rec.rows_for(ch.len());
            let mut v = vec![0f32; rows * plane];
            for (i, c) in ch.iter().enumerate() {
                v[i * plane..(i + 1) * plane].copy_from_slice(c.0);
            }
            (v, rows)
        })
        .collect();
    rec.run(&jobs[..b.min(jobs.len())])?; // warm-up
    let t = Instant::now();
    for (v, rows) in &packed {
        rec.run_packed(v, *rows)?;
    }
    let ort_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let out = rec.run(&jobs)?;
    let stage_s = t.elapsed().as_secs_f64();
    let n = out.len() as f64;
    println!("| crops | batch | ONNX Runtime alone crops/s | reconstruct stage crops/s | stage / ORT time |");
    println!("|---|---|---|---|---|");
    println!("| {} | {b} | {:.1} | {:.1} | {:.3} |", out.len(), n / ort_s, n / stage_s, stage_s / ort_s);
    Ok(())
}

/// A full build of `cfg` into a fresh folder, then a no-op rebuild and an intrinsics-only rebuild (every
/// K of a flat-CSV intrinsics file scaled by 1.01), each as a fraction of the full build's wall time.
pub fn incremental(cfg: &LoadedConfig, threads: usize) -> Result<(), BenchError> {
    let tmp = tempfile::tempdir()?;
    let out = tmp.path().join("dataset");
    let opts = crate::pipeline::BuildOptions {
        run: crate::pipeline::Run::Full,
        output: out.clone(),
        threads,
        progress: false,
        failpoint: None,
        force: false,
    };
    let time = |c: &LoadedConfig| -> Result<f64, BenchError> {
        let t = Instant::now();
        crate::pipeline::build(c, &opts)?;
        Ok(t.elapsed().as_secs_f64())
    };
    let full = time(cfg)?;
    let noop = time(cfg)?;
    let Some(k) = cfg.config.inputs.intrinsics.as_ref().map(|k| cfg.resolve(k)).filter(|k| k.is_file()) else {
        println!(
            "| full build s | no-op rebuild s | no-op / full |\n|---|---|---|\n| {full:.2} | {noop:.3} | {:.2} % |",
            100.0 * noop / full
        );
        return Ok(());
    };
    let text = std::fs::read_to_string(&k)?;
    let scaled: String = text
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            match (f.len(), f.get(3).and_then(|v| v.parse::<f64>().ok())) {
                (7, Some(fx)) if !l.starts_with('#') => {
                    format!("{},{},{},{},{},{},{}\n", f[0], f[1], f[2], fx * 1.01, f[4].parse::<f64>().unwrap_or(1.0) * 1.01, f[5], f[6])
                }
                _ => format!("{l}\n"),
            }
        })
        .collect();
    let k2 = tmp.path().join("intrinsics.csv");
    std::fs::write(&k2, scaled)?;
    let mut cfg2 = cfg.clone();
    cfg2.config.inputs.intrinsics = Some(k2);
    let intr = time(&cfg2)?;
    println!("| full build s | no-op rebuild s | no-op / full | intrinsics-only rebuild s | intrinsics-only / full |");
    println!("|---|---|---|---|---|");
    println!("| {full:.2} | {noop:.3} | {:.2} % | {intr:.3} | {:.2} % |", 100.0 * noop / full, 100.0 * intr / full);
    Ok(())
}

/// Copies a CSV with every row repeated `k` times, `_c{n}` appended to column `col` of copy `n`.
fn replicate_csv(src: &std::path::Path, dst: &std::path::Path, col: &str, comment: bool, k: usize) -> Result<(), BenchError> {
    let e = |m: String| BenchError::Setup(m);
    let mut r = csv::ReaderBuilder::new().flexible(true).comment(comment.then_some(b'#')).from_path(src)?;
    let h = r.headers()?.clone();
    let c = h.iter().position(|x| x == col).ok_or_else(|| e(format!("{} has no {col}", src.display())))?;
    let mut w = csv::Writer::from_path(dst)?;
    w.write_record(&h)?;
    let recs: Vec<csv::StringRecord> = r.records().collect::<Result<_, _>>()?;
    for n in 0..k {
        for rec in &recs {
            let f: Vec<String> = rec.iter().enumerate().map(|(j, v)| if j == c { format!("{v}_c{n}") } else { v.to_owned() }).collect();
            w.write_record(&f)?;
        }
    }
    Ok(w.flush()?)
}

/// Gives every video of the replicated `dir/manifest.csv` a file of its own in `dir/videos` (the stage
/// cache is content-addressed: identical files would share results): the source video with a few bytes
/// appended, which demuxers ignore. Rewrites the manifest to point at them; returns the folder.
fn replicate_videos(dir: &std::path::Path, root: &std::path::Path) -> Result<std::path::PathBuf, BenchError> {
    let e = |m: String| BenchError::Setup(m);
    let videos = dir.join("videos");
    std::fs::create_dir_all(&videos)?;
    let mut r = csv::Reader::from_path(dir.join("manifest.csv"))?;
    let h = r.headers()?.clone();
    let (ui, pi) = (h.iter().position(|x| x == "video_uid").unwrap_or(0), h.iter().position(|x| x == "path").unwrap_or(1));
    let recs: Vec<csv::StringRecord> = r.records().collect::<Result<_, _>>()?;
    let mut w = csv::Writer::from_path(dir.join("manifest.csv"))?;
    w.write_record(&h)?;
    for rec in &recs {
        let uid = rec.get(ui).unwrap_or_default();
        let src = crate::inputs::manifest::confine(root, rec.get(pi).unwrap_or_default()).map_err(e)?;
        let mut bytes = std::fs::read(&src).map_err(|source| BenchError::Read { path: src.clone(), source })?;
        bytes.extend_from_slice(format!("egohafl-copy-{uid}").as_bytes());
        let name = format!("{uid}.mp4");
        std::fs::write(videos.join(&name), bytes)?;
        let f: Vec<&str> = rec.iter().enumerate().map(|(j, v)| if j == pi { name.as_str() } else { v }).collect();
        w.write_record(&f)?;
    }
    w.flush()?;
    Ok(videos)
}

/// Writes a copy of a manifest-based config with every video listed `k` times (uids `_c0`..), with its
/// captions, intrinsics (flat CSV) and test list to match; returns the new config's path.
pub fn replicate_config(cfg: &LoadedConfig, k: usize, dir: &std::path::Path) -> Result<std::path::PathBuf, BenchError> {
    let e = |m: String| BenchError::Setup(m);
    let abs = |p: std::path::PathBuf| std::fs::canonicalize(&p).unwrap_or(p);
    let i = &cfg.config.inputs;
    let manifest =
        i.manifest.as_ref().map(|m| cfg.resolve(m)).ok_or_else(|| e("bench scale needs a config with [inputs] manifest".into()))?;
    let root = i.data_root.as_ref().map(|r| cfg.resolve(r)).unwrap_or_else(|| manifest.parent().unwrap().to_path_buf());
    replicate_csv(&manifest, &dir.join("manifest.csv"), "video_uid", false, k)?;
    let videos = replicate_videos(dir, &root)?;
    let captions =
        i.captions.as_ref().ok_or_else(|| e("bench scale replicates `[inputs] captions`; this config has clip lists instead".into()))?;
    replicate_csv(&cfg.resolve(captions), &dir.join("captions.csv"), "video_id", false, k)?;
    let mut c = cfg.config.clone();
    c.inputs.manifest = Some(dir.join("manifest.csv"));
    c.inputs.data_root = Some(abs(videos));
    c.inputs.captions = Some(dir.join("captions.csv"));
    c.inputs.videos_dir = None;
    if let Some(k0) = &i.intrinsics {
        let k0 = cfg.resolve(k0);
        if k0.is_file() {
            replicate_csv(&k0, &dir.join("intrinsics.csv"), "video_uid", true, k)?;
            c.inputs.intrinsics = Some(dir.join("intrinsics.csv"));
        } else {
            c.inputs.intrinsics = Some(abs(k0));
        }
    }
    if let Some(t) = &i.test_list {
        let ids = crate::inputs::read_test_list(&cfg.resolve(t))?;
        let text: String = (0..k).flat_map(|n| ids.iter().map(move |v| format!("{v}_c{n}\n"))).collect();
        std::fs::write(dir.join("test.txt"), text)?;
        c.inputs.test_list = Some(dir.join("test.txt"));
    }
    if let Some(d) = &c.detect.models_dir {
        c.detect.models_dir = Some(abs(cfg.resolve(d)));
    }
    if let Some(m) = &c.reconstruct.model {
        c.reconstruct.model = Some(abs(cfg.resolve(m)));
    }
    if let Some(m) = &c.reconstruct.mano_model {
        c.reconstruct.mano_model = Some(abs(cfg.resolve(m)));
    }
    c.output.work_dir = None;
    let p = dir.join("build.toml");
    std::fs::write(&p, toml::to_string(&c)?)?;
    Ok(p)
}

/// One child build's figures.
pub struct ChildRun {
    pub wall: f64,
    /// The child's peak RSS (its own `VmHWM`, from `last_run.json`).
    pub rss_kib: u64,
    /// User + system CPU seconds of the child.
    pub cpu: f64,
    /// `last_build.json`: the stage counters.
    pub stages: serde_json::Value,
    /// The build's `last_run.json`: its counts and the detector's model calls.
    pub run: serde_json::Value,
    /// The build's printed summary.
    pub summary: String,
}

/// `getrusage(who)`: `RUSAGE_SELF` (this process) or `RUSAGE_CHILDREN` (the waited-for children).
pub fn rusage(who: libc::c_int) -> libc::rusage {
    // SAFETY: getrusage fills the struct it is given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(who, &mut u) };
    u
}

/// User + system CPU seconds of a [`rusage`].
fn cpu_seconds(u: &libc::rusage) -> f64 {
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    t(u.ru_utime) + t(u.ru_stime)
}

/// CPU seconds of the waited-for children (the child builds).
pub fn children_cpu() -> f64 {
    cpu_seconds(&rusage(libc::RUSAGE_CHILDREN))
}

/// CPU seconds of this process.
pub fn process_cpu() -> f64 {
    cpu_seconds(&rusage(libc::RUSAGE_SELF))
}

/// Runs `egohafl build` as a child process into a fresh folder.
pub fn child_build(config: &std::path::Path, out: &std::path::Path, threads: usize) -> Result<ChildRun, BenchError> {
    child_build_on(config, out, threads, None)
}

/// [`child_build`], pinned to one core with `taskset` when `core` is given.
pub fn child_build_on(
    config: &std::path::Path,
    out: &std::path::Path,
    threads: usize,
    core: Option<usize>,
) -> Result<ChildRun, BenchError> {
    let exe = std::env::current_exe()?;
    let mut cmd = match core {
        Some(c) => {
            let mut t = Command::new("taskset");
            t.args(["-c", &c.to_string()]).arg(exe);
            t
        }
        None => Command::new(exe),
    };
    let (t, cpu0) = (Instant::now(), children_cpu());
    let o = cmd
        .args([
            "build",
            &config.display().to_string(),
            "--output",
            &out.display().to_string(),
            "--quiet",
            "--threads",
            &threads.to_string(),
        ])
        .output()?;
    let (wall, cpu) = (t.elapsed().as_secs_f64(), children_cpu() - cpu0);
    let summary = String::from_utf8_lossy(&o.stdout).into_owned();
    if !o.status.success() {
        return Err(BenchError::Setup(format!("build failed: {summary}{}", String::from_utf8_lossy(&o.stderr))));
    }
    let read = |f: &str| -> serde_json::Value {
        std::fs::read(out.join(".egohafl").join(f)).ok().and_then(|b| serde_json::from_slice(&b).ok()).unwrap_or_default()
    };
    let run = read("last_run.json");
    let rss_kib = run["peak_rss_kib"].as_u64().unwrap_or(0);
    Ok(ChildRun { wall, rss_kib, cpu, stages: read("last_build.json"), run, summary })
}

fn clips_line(summary: &str) -> String {
    summary.lines().find(|l| l.trim_start().starts_with("clips:")).unwrap_or("").trim().to_owned()
}

fn stage_seconds(stages: &serde_json::Value, stage: StageName) -> f64 {
    stages[stage.as_str()]["seconds"].as_f64().unwrap_or(0.0)
}

/// One machine's scaling figures, each a ratio measured in this one run: the whole pipeline against
/// decode alone plus inference alone (1 thread), peak RSS at 1x and 4x the config's videos, and 1 vs 2
/// threads on the 4x set.
pub fn scale(cfg: &LoadedConfig) -> Result<(), BenchError> {
    let tmp = tempfile::tempdir()?;
    let one = replicate_config(cfg, 1, &mkdir(tmp.path().join("x1"))?)?;
    let four = replicate_config(cfg, 4, &mkdir(tmp.path().join("x4"))?)?;
    // Decode alone, one thread, the same segments as the pipeline's.
    let (_, plan) = plan_build(cfg, &crate::util::fileid::FileMemo::none())?;
    let videos = plan.all().map_err(BuildError::from)?;
    let t = Instant::now();
    for vp in &videos {
        for seg in unit_segments(vp, &cfg.config.detect) {
            let mut dec = Decoder::open(&vp.entry.path, cfg.config.decode.short_side, cfg.config.decode.decoder_threads.max(1))?;
            sample(&mut dec, &[seg], &mut |_| crate::decode::Flow::Continue)?;
        }
    }
    let decode_alone = t.elapsed().as_secs_f64();
    let r1 = child_build(&one, &tmp.path().join("o1"), 1)?;
    let (w1, rss1, clips1) = (r1.wall, r1.rss_kib, clips_line(&r1.summary));
    let inference_alone = stage_seconds(&r1.stages, StageName::Detect) + stage_seconds(&r1.stages, StageName::Reconstruct);
    let r4 = child_build(&four, &tmp.path().join("o4a"), 1)?;
    let (w4a, rss4, clips4) = (r4.wall, r4.rss_kib, clips_line(&r4.summary));
    let w4b = child_build(&four, &tmp.path().join("o4b"), 2)?.wall;
    let overhead = w1 / (decode_alone + inference_alone) - 1.0;
    println!("| measure | value | target |");
    println!("|---|---|---|");
    println!("| sets | 1x: {clips1}; 4x: {clips4} | |");
    println!("| whole pipeline, 1 thread (s) | {w1:.2} | |");
    println!(
        "| decode alone + inference alone, 1 thread (s) | {decode_alone:.2} + {inference_alone:.2} = {:.2} | |",
        decode_alone + inference_alone
    );
    println!("| pipeline overhead | {:.1} % | < 10 % |", 100.0 * overhead);
    println!("| peak RSS 1x / 4x (MiB) | {:.0} / {:.0} | |", rss1 as f64 / 1024.0, rss4 as f64 / 1024.0);
    println!("| peak RSS 4x vs 1x | {:+.1} % | flat within 10 % |", 100.0 * (rss4 as f64 / rss1.max(1) as f64 - 1.0));
    println!("| 4x build, 1 / 2 threads (s) | {w4a:.2} / {w4b:.2} | |");
    println!("| speed-up 1 -> 2 threads | {:.2}x | >= 1.8x |", w4a / w4b);
    Ok(())
}

fn mkdir(p: std::path::PathBuf) -> Result<std::path::PathBuf, BenchError> {
    std::fs::create_dir_all(&p)?;
    Ok(p)
}

pub fn detect(cfg: &LoadedConfig, scopes: &[TrackScope]) -> Result<(), BenchError> {
    let (_, plan) = plan_build(cfg, &crate::util::fileid::FileMemo::none())?;
    let videos = plan.all().map_err(BuildError::from)?;
    let files = ModelFiles::load(&cfg.config.detect, |p| cfg.resolve(p))?;
    let pool = DetectorPool::new(files, &cfg.config.detect)?;
    let sampled: u64 = videos.iter().map(|v| v.clips.iter().map(|c| c.frames as u64).sum::<u64>()).sum();
    println!("| scope | frames tracked | palm runs | landmark runs | detect s | ms / tracked frame | ms / annotated frame | annotated frames with a hand |");
    println!("|---|---|---|---|---|---|---|---|");
    for &scope in scopes {
        let d = DetectConfig { scope, ..cfg.config.detect.clone() };
        let (mut secs, mut tracked, mut palm, mut lm, mut with_hand) = (0.0, 0, 0, 0, 0u64);
        for vp in &videos {
            let tracks = pool.with(|det| track_video(cfg, &d, vp, det, &mut |_, _| {}))??;
            let parts: Vec<_> = tracks.iter().map(|(u, t)| (u, t, None)).collect();
            let a = crate::place::picks::VideoPicks::gather(&vp.entry.uid, &parts);
            for (_, t) in &tracks {
                secs += t.detect_seconds;
                tracked += t.counts.frames;
                palm += t.counts.palm_runs;
                lm += t.counts.landmark_runs;
            }
            for c in &vp.clips {
                if let Ok(f) = a.clip_frames(c) {
                    with_hand += f.iter().filter(|f| !f.hands.is_empty()).count() as u64;
                }
            }
        }
        println!(
            "| {} | {tracked} | {palm} | {lm} | {secs:.2} | {:.1} | {:.1} | {with_hand} / {sampled} |",
            scope.name(),
            secs * 1000.0 / tracked.max(1) as f64,
            secs * 1000.0 / sampled.max(1) as f64
        );
    }
    Ok(())
}
