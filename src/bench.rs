//! `egohafl bench`: the measurements behind docs/PERFORMANCE.md, run on a build config's videos.
//! Each prints a Markdown table. Timings are medians of repeated runs on this machine; they are
//! reported, never asserted.
//!
//! - `decode`: our decode+sample (one pass, scaled once to the annotation size) against the `ffmpeg`
//!   CLI decoding and scaling the same frames with the same filter and thread count.
//! - `detect`: the detector's cost per annotated frame for each tracking scope.

use crate::annotate::{annotate_video, segments, AnnotateSettings};
use crate::build::{plan_build, BuildError, DetectorPool};
use crate::config::{LoadedConfig, TrackScope};
use crate::decode::{sample, Decoder};
use crate::detect::ModelFiles;
use std::process::Command;
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error(transparent)]
    Build(#[from] BuildError),
    #[error(transparent)]
    Decode(#[from] crate::decode::DecodeError),
    #[error(transparent)]
    Annotate(#[from] crate::annotate::AnnotateError),
    #[error(transparent)]
    Model(#[from] crate::runtime::ModelError),
    #[error("the ffmpeg CLI failed ({0}); install it (apt-get install ffmpeg) to compare against it")]
    Ffmpeg(String),
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn time_ffmpeg(args: &[String]) -> Result<f64, BenchError> {
    let t = Instant::now();
    let out = Command::new("ffmpeg").args(args).output().map_err(|e| BenchError::Ffmpeg(e.to_string()))?;
    if !out.status.success() {
        return Err(BenchError::Ffmpeg(String::from_utf8_lossy(&out.stderr).trim().to_owned()));
    }
    Ok(t.elapsed().as_secs_f64())
}

pub fn decode(cfg: &LoadedConfig, repeat: usize) -> Result<(), BenchError> {
    let (_, plan) = plan_build(cfg)?;
    let threads = cfg.config.decode.decoder_threads.max(1);
    println!("| video | mode | frames decoded | egohafl s | ffmpeg CLI s | ratio |");
    println!("|---|---|---|---|---|---|");
    let (mut ours_total, mut cli_total) = (0.0, 0.0);
    for vp in &plan.videos {
        for scope in [TrackScope::Video, TrackScope::Clip] {
            let segs = segments(vp, scope);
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
                if scope == TrackScope::Video { "whole video" } else { "clip windows" },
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
    let (_, plan) = plan_build(cfg)?;
    let files = ModelFiles::load(&cfg.config.detect, |p| cfg.resolve(p))?;
    let pool = DetectorPool::new(files, &cfg.config.detect)?;
    let Some(mut rec) = crate::build::load_reconstructor(cfg)? else {
        return Err(BenchError::Ffmpeg("bench infer needs a config with [reconstruct] model (HaMeR mode)".into()));
    };
    let settings = AnnotateSettings { crops: true, ..crate::build::annotate_settings(cfg) };
    let mut crops: Vec<(Vec<f32>, bool)> = Vec::new();
    for vp in &plan.videos {
        let a = pool.with(|det| annotate_video(vp, &settings, det, &mut |_| {}))??;
        crops.extend(a.crops.into_iter().map(|c| (c.3, c.2)));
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
    let tmp = tempfile::tempdir().map_err(|e| BenchError::Ffmpeg(e.to_string()))?;
    let out = tmp.path().join("dataset");
    let opts = crate::build::BuildOptions { run: crate::build::Run::Full, output: out.clone(), threads, progress: false, failpoint: None };
    let time = |c: &LoadedConfig| -> Result<f64, BenchError> {
        let t = Instant::now();
        crate::build::build(c, &opts)?;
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
    let text = std::fs::read_to_string(&k).map_err(|e| BenchError::Ffmpeg(e.to_string()))?;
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
    std::fs::write(&k2, scaled).map_err(|e| BenchError::Ffmpeg(e.to_string()))?;
    let mut cfg2 = cfg.clone();
    cfg2.config.inputs.intrinsics = Some(k2);
    let intr = time(&cfg2)?;
    println!("| full build s | no-op rebuild s | no-op / full | intrinsics-only rebuild s | intrinsics-only / full |");
    println!("|---|---|---|---|---|");
    println!("| {full:.2} | {noop:.3} | {:.2} % | {intr:.3} | {:.2} % |", 100.0 * noop / full, 100.0 * intr / full);
    Ok(())
}

pub fn detect(cfg: &LoadedConfig, scopes: &[TrackScope]) -> Result<(), BenchError> {
    let (_, plan) = plan_build(cfg)?;
    let files = ModelFiles::load(&cfg.config.detect, |p| cfg.resolve(p))?;
    let pool = DetectorPool::new(files, &cfg.config.detect)?;
    let sampled: u64 = plan.videos.iter().map(|v| v.clips.iter().map(|c| c.timestamps.len() as u64).sum::<u64>()).sum();
    println!("| scope | frames tracked | palm runs | landmark runs | detect s | ms / tracked frame | ms / annotated frame | annotated frames with a hand |");
    println!("|---|---|---|---|---|---|---|---|");
    for &scope in scopes {
        let settings = AnnotateSettings { scope, crops: false, ..crate::build::annotate_settings(cfg) };
        let (mut secs, mut tracked, mut palm, mut lm, mut with_hand) = (0.0, 0, 0, 0, 0u64);
        for vp in &plan.videos {
            let a = pool.with(|det| annotate_video(vp, &settings, det, &mut |_| {}))??;
            secs += a.detect_seconds;
            tracked += a.counts.frames;
            palm += a.counts.palm_runs;
            lm += a.counts.landmark_runs;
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
