//! The settings and inputs `bench long` and its MediaPipe comparison share: a build setting
//! ([`Setting`], parsed from `video:...` / `window:...`), the options ([`LongOptions`]), the generated
//! two-handed video, its captions and the child build's config.

use super::BenchError;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The generated input's folder under the work folder: apart from the builds' outputs, which egohafl
/// never writes inside the videos' folder.
pub const INPUT_DIR: &str = "input";

/// One build setting: a name and the `[detect]` lines it sets.
pub struct Setting {
    pub name: String,
    pub detect: String,
}

/// How the settings are written, for messages and `--help`.
pub const SETTING_SYNTAX: &str = "`video[:STRIDE[:BACKTRACK[:VIDEO_BLOCK]]]`, `window:PREROLL[:BLOCK[:STRIDE[:BACKTRACK]]]` or `auto:...` as window (seconds; STRIDE the palm stride in frames); omitted parts are the defaults";

impl Setting {
    /// `video[:STRIDE[:BACKTRACK[:VIDEO_BLOCK]]]`, or `window`/`auto` with `:PREROLL[:BLOCK[:STRIDE[:BACKTRACK]]]`.
    pub fn parse(s: &str) -> Result<Setting, BenchError> {
        use crate::config::{
            DEFAULT_BACKTRACK_SECONDS, DEFAULT_BLOCK_SECONDS, DEFAULT_PALM_STRIDE, DEFAULT_PREROLL_SECONDS, DEFAULT_VIDEO_BLOCK_SECONDS,
        };
        let bad = || BenchError::Setup(format!("setting `{s}`: use {SETTING_SYNTAX}"));
        let parts: Vec<&str> = s.split(':').collect();
        let num = |i: usize, d: f64| parts.get(i).map_or(Ok(d), |v| v.parse::<f64>().map_err(|_| bad()));
        let tracker = |stride: f64, back: f64| format!("palm_stride = {}\nbacktrack_seconds = {back:?}\n", stride as usize);
        let detect = match parts[0] {
            "video" if parts.len() <= 4 => format!(
                "scope = \"video\"\nvideo_block_seconds = {:?}\n{}",
                num(3, DEFAULT_VIDEO_BLOCK_SECONDS)?,
                tracker(num(1, DEFAULT_PALM_STRIDE as f64)?, num(2, DEFAULT_BACKTRACK_SECONDS)?)
            ),
            "window" | "auto" if parts.len() <= 5 => format!(
                "scope = \"{}\"\npreroll_seconds = {:?}\nblock_seconds = {:?}\n{}",
                parts[0],
                num(1, DEFAULT_PREROLL_SECONDS)?,
                num(2, DEFAULT_BLOCK_SECONDS)?,
                tracker(num(3, DEFAULT_PALM_STRIDE as f64)?, num(4, DEFAULT_BACKTRACK_SECONDS)?)
            ),
            _ => return Err(bad()),
        };
        Ok(Setting { name: s.into(), detect })
    }
}

pub struct LongOptions {
    pub minutes: f64,
    pub sparse: bool,
    pub work: PathBuf,
    /// Worker threads; several: every setting runs at each, alternating.
    pub threads: Vec<usize>,
    /// A HaMeR ONNX export (hamer mode); else world-landmarks.
    pub model: Option<PathBuf>,
    pub settings: Vec<Setting>,
    pub source: PathBuf,
    /// A Python with mediapipe==0.10.21: adds MediaPipe's own video mode on the same job.
    pub mediapipe: Option<PathBuf>,
    /// Alternating rounds of that comparison.
    pub rounds: usize,
    /// Alternating rounds of the settings themselves (CPU per clip: median and spread; pinned to one core
    /// at one thread).
    pub cpu_rounds: usize,
}

/// Makes (once) the two-handed video: one minute encoded from the Pexels clip, longer ones that minute
/// looped by stream copy (no re-encode, so an hour-long input takes seconds).
pub fn make_video(source: &Path, minutes: f64, dir: &Path) -> Result<PathBuf, BenchError> {
    std::fs::create_dir_all(dir)?;
    let out = dir.join(format!("two-handed-{minutes}min.mp4"));
    if out.is_file() {
        return Ok(out);
    }
    let tmp = dir.join(format!(".two-handed-{minutes}min.tmp.mp4"));
    let mut cmd = Command::new("ffmpeg");
    cmd.args(["-v", "error", "-y", "-stream_loop", "-1", "-i"]);
    if minutes <= 1.0 {
        let grid = "[0:v]split=2[a][b];[b]hflip[m];[a]split=2[a1][a2];[m]split=2[m1][m2];[a1][m1]hstack[t];[m2][a2]hstack[u];[t][u]vstack,format=yuv420p[v]";
        cmd.arg(source).args(["-t", &format!("{}", minutes * 60.0), "-filter_complex", grid, "-map", "[v]", "-an"]);
        cmd.args(["-c:v", "libx264", "-preset", "veryfast", "-crf", "23", "-g", "96"]);
    } else {
        cmd.arg(make_video(source, 1.0, dir)?).args(["-t", &format!("{}", minutes * 60.0), "-c", "copy"]);
    }
    ffmpeg(cmd.arg(&tmp))?;
    std::fs::rename(&tmp, &out)?;
    Ok(out)
}

/// Makes (once) the late-hand input: the clip in a 2x2 grid whose two rows are both [clip | mirrored
/// clip] (1280x720, libx264's defaults at CRF 20, so keyframes about 10 s apart), encoded once (19.7 s)
/// and looped three times by concat stream copy (1 minute). The hand that comes to the mouth about 2.4 s
/// into each loop is found by the palm detector only after the 5-s block ends and recovered by
/// tracking back: a block keeps it only by tracking on past its end.
pub fn make_late_hand_video(source: &Path, dir: &Path) -> Result<PathBuf, BenchError> {
    std::fs::create_dir_all(dir)?;
    let out = dir.join("late-hand-grid-1min.mp4");
    if out.is_file() {
        return Ok(out);
    }
    let (once, list, tmp) = (dir.join(".late-hand-once.mp4"), dir.join(".late-hand-list.txt"), dir.join(".late-hand.tmp.mp4"));
    let grid = "[0:v]split=2[a][b];[b]hflip[m];[a][m]hstack,split=2[r1][r2];[r1][r2]vstack,format=yuv420p[v]";
    ffmpeg(
        Command::new("ffmpeg")
            .args(["-v", "error", "-y", "-i"])
            .arg(source)
            .args(["-filter_complex", grid, "-map", "[v]", "-an"])
            .args(["-c:v", "libx264", "-crf", "20"])
            .arg(&once),
    )?;
    let name = once.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    std::fs::write(&list, format!("file '{name}'\n").repeat(3))?;
    ffmpeg(
        Command::new("ffmpeg").args(["-v", "error", "-y", "-f", "concat", "-safe", "0", "-i"]).arg(&list).args(["-c", "copy"]).arg(&tmp),
    )?;
    std::fs::rename(&tmp, &out)?;
    let _ = (std::fs::remove_file(&once), std::fs::remove_file(&list));
    Ok(out)
}

fn ffmpeg(cmd: &mut Command) -> Result<(), BenchError> {
    let o = cmd.output().map_err(BenchError::FfmpegSpawn)?;
    if !o.status.success() {
        return Err(BenchError::Ffmpeg(String::from_utf8_lossy(&o.stderr).trim().to_owned()));
    }
    Ok(())
}

/// Caption rows: dense (every 3 s) or sparse (one 3-s clip per 50 s, at offsets that do not follow
/// the clip's 19.7-s loop).
pub fn captions(minutes: f64, sparse: bool) -> String {
    let end = minutes * 60.0 - 3.5;
    let mut s = String::from("video_id,start_second,end_second,text\n");
    let mut k = 0u32;
    loop {
        let t = if sparse { 50.0 * k as f64 + ((k * 17) % 47) as f64 } else { 3.0 * k as f64 };
        if t > end {
            break;
        }
        s.push_str(&format!("long,{t:.1},{:.1},#C C moves the hands.\n", t + 3.0));
        k += 1;
    }
    s
}

pub fn write_config(o: &LongOptions, video: &Path, setting: &Setting, dir: &Path) -> Result<PathBuf, BenchError> {
    std::fs::create_dir_all(dir)?;
    let name = video.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let root = std::fs::canonicalize(video.parent().unwrap_or(Path::new(".")))?;
    std::fs::write(dir.join("manifest.csv"), format!("video_uid,path\nlong,{name}\n"))?;
    std::fs::write(dir.join("captions.csv"), captions(o.minutes, o.sparse))?;
    let reconstruct = match &o.model {
        Some(m) => format!("[reconstruct]\nmodel = \"{}\"\n", std::fs::canonicalize(m)?.display()),
        None => String::new(),
    };
    let cfg = format!(
        "[inputs]\nmanifest = \"manifest.csv\"\ndata_root = \"{}\"\ncaptions = \"captions.csv\"\n[plan]\ntest_fraction = 0.0\n[detect]\n{}{reconstruct}",
        root.display(),
        setting.detect
    );
    let p = dir.join("build.toml");
    std::fs::write(&p, cfg)?;
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sparse_captions_cover_about_six_percent_and_dense_every_three_seconds() {
        let rows = |s: &str| s.lines().count() - 1;
        let dense = captions(10.0, false);
        assert_eq!(rows(&dense), 199);
        let sparse = captions(10.0, true);
        let covered = 3.0 * rows(&sparse) as f64 / 600.0;
        assert!((0.05..0.07).contains(&covered), "{covered}");
        assert!(Setting::parse("window:2:10").unwrap().detect.contains("preroll_seconds = 2.0"));
        let w = Setting::parse("window:1:5:4:2.5").unwrap().detect;
        assert!(w.contains("block_seconds = 5.0") && w.contains("palm_stride = 4") && w.contains("backtrack_seconds = 2.5"), "{w}");
        assert!(Setting::parse("video:3").unwrap().detect.contains("palm_stride = 3"));
        assert!(Setting::parse("auto:0:5").unwrap().detect.contains("scope = \"auto\""));
        assert!(Setting::parse("nope").is_err());
        assert!(Setting::parse("video:1:2:0").unwrap().detect.contains("video_block_seconds = 0.0"));
        assert!(Setting::parse("video:1:2:3:4").is_err());
    }
}
