//! `egohafl bench long --sweep`: the hands each tracking setting keeps against one pass through the
//! whole video, at every offset. Each input (the two-handed video of `bench long`, the late-hand grid
//! of [`super::setting::make_late_hand_video`], and each video of the sample) gets a 3-s caption every [`SWEEP_STEP`] seconds, so a clip starts at every offset of the
//! block grid; each setting tracks the video in this process (no reconstruction) and the hands on
//! every planned frame are counted, overall and per `block_seconds` block, against the reference: the
//! `video` scope as one unit (`video_block_seconds = 0`), what MediaPipe's video mode would track.
//! CPU per clip is this process's CPU time (user + system) over the tracking, per planned clip.

use super::setting::LongOptions;
use super::{process_cpu, track_video, BenchError};
use crate::config::{DetectConfig, LoadedConfig, TrackScope};
use crate::detect::ModelFiles;
use crate::pipeline::{plan_build, BuildError, DetectorPool};
use crate::plan::VideoPlan;
use std::path::{Path, PathBuf};

/// A caption starts every this many seconds.
pub const SWEEP_STEP: f64 = 0.5;
/// A block is reported as losing hands below this share of the reference's.
const BLOCK_FLOOR: f64 = 0.95;

/// Caption rows every [`SWEEP_STEP`] seconds over a video of `duration` seconds.
pub fn sweep_captions(id: &str, duration: f64) -> String {
    let mut s = String::from("video_id,start_second,end_second,text\n");
    let mut k = 0u32;
    while SWEEP_STEP * k as f64 + 3.0 <= duration - 0.1 {
        let t = SWEEP_STEP * k as f64;
        s.push_str(&format!("{id},{t:.1},{:.1},#C C moves the hands.\n", t + 3.0));
        k += 1;
    }
    s
}

/// Plans one video with the sweep's captions (a config written under `dir`).
fn plan_video(video: &Path, dir: &Path) -> Result<(LoadedConfig, VideoPlan), BenchError> {
    std::fs::create_dir_all(dir)?;
    let id = video.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let info = crate::decode::probe(video)?;
    let name = video.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let root = std::fs::canonicalize(video.parent().unwrap_or(Path::new(".")))?;
    std::fs::write(dir.join("manifest.csv"), format!("video_uid,path\n{id},{name}\n"))?;
    std::fs::write(dir.join("captions.csv"), sweep_captions(&id, info.duration))?;
    let cfg = format!(
        "[inputs]\nmanifest = \"manifest.csv\"\ndata_root = \"{}\"\ncaptions = \"captions.csv\"\n[plan]\ntest_fraction = 0.0\n",
        root.display()
    );
    std::fs::write(dir.join("build.toml"), cfg)?;
    let cfg = LoadedConfig::load(&dir.join("build.toml"))?;
    let (_, plan) = plan_build(&cfg, &crate::util::fileid::FileMemo::none())?;
    let vp = plan.all().map_err(BuildError::from)?.into_iter().next();
    let vp = vp.ok_or_else(|| BenchError::Setup(format!("{}: no clip planned", video.display())))?;
    Ok((cfg, vp))
}

/// Hands on each planned frame of a video under one setting, with the CPU seconds it took.
fn hands_per_frame(
    cfg: &LoadedConfig,
    d: &DetectConfig,
    vp: &VideoPlan,
    pool: &DetectorPool,
) -> Result<(Vec<(f64, usize)>, f64), BenchError> {
    let cpu = process_cpu();
    let tracks = pool.with(|det| track_video(cfg, d, vp, det, &mut |_, _| {}))??;
    let cpu = process_cpu() - cpu;
    let mut out = Vec::new();
    for (u, t) in &tracks {
        for &time in &u.targets {
            out.push((time, t.pick(time).map_or(0, |f| f.hands.len())));
        }
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok((out, cpu))
}

/// The sweep's settings: the reference first.
fn settings(base: &DetectConfig) -> Vec<(&'static str, DetectConfig)> {
    vec![
        ("video, one unit (reference)", DetectConfig { scope: TrackScope::Video, video_block_seconds: 0.0, ..base.clone() }),
        ("video (default blocks)", DetectConfig { scope: TrackScope::Video, ..base.clone() }),
        ("window (defaults)", DetectConfig { scope: TrackScope::Window, ..base.clone() }),
        ("auto (the default)", DetectConfig { scope: TrackScope::Auto, ..base.clone() }),
    ]
}

/// Hands per block of `block` seconds.
fn per_block(hands: &[(f64, usize)], block: f64) -> Vec<u64> {
    let mut out: Vec<u64> = Vec::new();
    for &(t, n) in hands {
        let b = (t / block).floor() as usize;
        if out.len() <= b {
            out.resize(b + 1, 0);
        }
        out[b] += n as u64;
    }
    out
}

/// The video files a config's inputs list, in id order.
pub fn config_videos(cfg: &LoadedConfig) -> Result<Vec<PathBuf>, BenchError> {
    let (_, plan) = plan_build(cfg, &crate::util::fileid::FileMemo::none())?;
    Ok(plan.all().map_err(BuildError::from)?.into_iter().map(|vp| vp.entry.path).collect())
}

pub fn sweep(o: &LongOptions, sample_videos: &[PathBuf]) -> Result<(), BenchError> {
    let dir = o.work.join(super::setting::INPUT_DIR);
    let mut inputs = vec![super::setting::make_video(&o.source, o.minutes, &dir)?, super::setting::make_late_hand_video(&o.source, &dir)?];
    inputs.extend(sample_videos.iter().cloned());
    let base = DetectConfig::default();
    println!(
        "A 3-s caption every {SWEEP_STEP} s; hands on every planned frame against the `video` scope as one unit, per {} s block.\n",
        base.block_seconds
    );
    println!("| input | setting | clips | hands | vs reference | worst block | blocks under {:.0} % | CPU s / clip | hands per block (reference in brackets) |", BLOCK_FLOOR * 100.0);
    println!("|---|---|---|---|---|---|---|---|---|");
    let mut pool: Option<DetectorPool> = None;
    for video in &inputs {
        let stem = video.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let (cfg, vp) = plan_video(video, &o.work.join(format!("sweep-{stem}")))?;
        if pool.is_none() {
            let files = ModelFiles::load(&cfg.config.detect, |p| cfg.resolve(p))?;
            pool = Some(DetectorPool::new(files, &cfg.config.detect)?);
        }
        let pool = pool.as_ref().expect("set above");
        let mut reference: Option<(u64, Vec<u64>)> = None;
        for (name, d) in settings(&base) {
            let (hands, cpu) = hands_per_frame(&cfg, &d, &vp, pool)?;
            let blocks = per_block(&hands, base.block_seconds);
            let total: u64 = blocks.iter().sum();
            let (ref_total, ref_blocks) = reference.get_or_insert_with(|| (total, blocks.clone())).clone();
            let shares: Vec<f64> = blocks.iter().zip(&ref_blocks).filter(|(_, &r)| r > 0).map(|(&b, &r)| b as f64 / r as f64).collect();
            let worst = shares.iter().copied().fold(f64::INFINITY, f64::min);
            let under = shares.iter().filter(|&&s| s < BLOCK_FLOOR).count();
            let each: Vec<String> =
                blocks.iter().zip(&ref_blocks).map(|(b, r)| if b == r { b.to_string() } else { format!("{b} ({r})") }).collect();
            let pct = |x: f64| if x.is_finite() { format!("{:.2} %", 100.0 * x) } else { "- (none in the reference)".into() };
            println!(
                "| {stem} | {name} | {} | {total} | {} | {} | {under} of {} | {:.4} | {} |",
                vp.clips.len(),
                pct(if ref_total > 0 { total as f64 / ref_total as f64 } else { f64::NAN }),
                pct(worst),
                shares.len(),
                cpu / vp.clips.len().max(1) as f64,
                each.join(" ")
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_caption_starts_every_half_second_and_blocks_sum_their_frames() {
        let c = sweep_captions("v", 5.0);
        // Starts 0.0 .. 1.5 (a 3-s clip ends by 4.9 s).
        assert_eq!(c.lines().count() - 1, 4, "{c}");
        assert!(c.lines().nth(4).unwrap().starts_with("v,1.5,4.5,"));
        assert_eq!(per_block(&[(0.1, 2), (4.9, 1), (5.0, 2), (12.0, 1)], 5.0), vec![3, 2, 1]);
    }
}
