//! `egohafl bench release`: every command on a release-shaped dataset made by egohafl's own pipeline,
//! at two or more sizes, to show that memory is bounded by configuration and not by the dataset.
//!
//! The input: the two-handed 1-minute video of `bench long` (two hands in view most of the time),
//! hard-linked under `videos/` once per video id (hard links share the file's identity, so the video is
//! tracked and reconstructed once and every other id reads the cache: "track once, sample many"), and
//! an EgoHOD-shaped caption CSV of `clips_per_video` 3-s clips per video. A size of N clips is
//! `ceil(N / clips_per_video)` videos (247K clips at 26 a video is 9,600 videos, Ego4D's count).
//!
//! Every size shares one work directory (the cache), and a one-video seed build tracks and
//! reconstructs the video first, so every measured build is the assembly of a release from the cache:
//! planning, loading, placing, spilling and writing, what `write` does on a cluster.
//!
//! Each command runs as a child process (`wait4`: its own peak RSS and CPU) in the order a lab runs
//! them: `build`, `status`, `gc --dry-run`, `annotate --shard 0 --of 1` and `write` (of every shard: the
//! dataset's `data/` is removed first), `preview`, `report`, `export` without and with `--videos` (twice: the
//! second encodes nothing), `compare A A` and `compare A B` (B built from the same captions with every
//! 13th video left out and every 10th caption changed) and `report --against B`, `upload` to the loopback Hub (twice: the second
//! sends nothing) and `plan`. With the Hub, the re-annotation loop ([`edits`]) follows the uploads: one caption edited,
//! one video's clips removed, one new video's clips added, each rebuilt from the cache and uploaded, with
//! the shards each rebuild wrote and the files each upload sent (only the shards holding those clips,
//! and the card). It prints rows, wall, CPU and peak RSS per command and size, the growth of peak RSS and
//! of CPU per clip from the first size to the last, and what status read of the cache. Reported, never
//! asserted.

use super::BenchError;
use edits::{EditReport, Edits};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

mod edits;

pub struct ReleaseOptions {
    /// Clip counts to build and measure, smallest first.
    pub sizes: Vec<usize>,
    pub clips_per_video: usize,
    pub work: PathBuf,
    /// The clip `bench long` loops into the two-handed video.
    pub source: PathBuf,
    /// A HaMeR ONNX export (the test model will do: the shapes and the work are HaMeR's).
    pub model: PathBuf,
    /// A MANO `.npz` for the export's vertices.
    pub mano: PathBuf,
    pub threads: usize,
    /// The loopback Hub (`tests/hub/loopback_hub.py`) and the Python that runs it; no upload without.
    pub hub: Option<(PathBuf, PathBuf)>,
    /// Commands to leave out (`export`, `videos`, `compare`, `upload`, ...).
    pub skip: Vec<String>,
}

/// One child's figures.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Measured {
    pub command: String,
    pub clips: usize,
    pub wall_s: f64,
    pub cpu_s: f64,
    pub peak_rss_mib: f64,
    pub exit: i32,
    #[serde(skip)]
    pub stdout: String,
}

/// Runs `egohafl ARGS` (with `env`) as a child, waited for with `wait4` for its own rusage.
fn run(args: &[String], env: &[(&str, String)], log: &Path) -> Result<Measured, BenchError> {
    let exe = std::env::current_exe()?;
    let out_path = log.with_extension("out");
    let err_path = log.with_extension("err");
    let mut cmd = Command::new(exe);
    cmd.args(args).stdout(Stdio::from(std::fs::File::create(&out_path)?)).stderr(Stdio::from(std::fs::File::create(&err_path)?));
    for (k, v) in env {
        cmd.env(k, v);
    }
    let t = Instant::now();
    let child = cmd.spawn()?;
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: waits for our own child and fills the two out-parameters it is given.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut ru) };
    if r != pid {
        return Err(BenchError::Setup(format!("wait4 on {pid}: {}", std::io::Error::last_os_error())));
    }
    let wall = t.elapsed().as_secs_f64();
    let tv = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    let exit = if libc::WIFEXITED(status) { libc::WEXITSTATUS(status) } else { -1 };
    Ok(Measured {
        command: args.first().cloned().unwrap_or_default(),
        clips: 0,
        wall_s: wall,
        cpu_s: tv(ru.ru_utime) + tv(ru.ru_stime),
        peak_rss_mib: ru.ru_maxrss as f64 / 1024.0,
        exit,
        stdout: std::fs::read_to_string(&out_path).unwrap_or_default(),
    })
}

/// Runs a command that must succeed (exit 0, or 3 for `compare` finding differences).
fn must(name: &str, args: &[String], env: &[(&str, String)], logs: &Path, ok: &[i32]) -> Result<Measured, BenchError> {
    let m = run(args, env, &logs.join(name.replace(' ', "_")))?;
    if !ok.contains(&m.exit) {
        let err = std::fs::read_to_string(logs.join(format!("{}.err", name.replace(' ', "_")))).unwrap_or_default();
        return Err(BenchError::Setup(format!("`egohafl {}` exited {}: {}", args.join(" "), m.exit, err.trim())));
    }
    Ok(Measured { command: name.to_owned(), ..m })
}

/// The EgoHOD-shaped captions of `videos` videos, `per_video` 3-s clips each (starts spread over the
/// video's first 57 s); with `variant`, every 13th video is left out and every 10th caption changed
/// (the clips of the videos kept are A's, so B reads A's cache: one unit's hands serve every video).
fn write_captions(path: &Path, ids: &[String], per_video: usize, variant: bool) -> Result<usize, BenchError> {
    use std::io::Write;
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(w, "video_id,start_second,end_second,text")?;
    let mut n = 0;
    for (i, v) in ids.iter().enumerate() {
        for j in 0..per_video {
            let k = i * per_video + j;
            if variant && i % 13 == 12 {
                continue;
            }
            let start = clip_start(j, per_video);
            let text = if variant && k % 10 == 3 { "#C C changes the caption." } else { "#C C moves the hands over the table." };
            writeln!(w, "{v},{start:.1},{:.1},\"['{text}']\"", start + 3.0)?;
            n += 1;
        }
    }
    w.flush()?;
    Ok(n)
}

/// The start of a video's `j`-th of `per_video` clips: spread over its first 57 s, to a tenth of a second.
fn clip_start(j: usize, per_video: usize) -> f64 {
    (j as f64 * 57.0 / per_video.max(1) as f64 * 10.0).round() / 10.0
}

/// `videos/{id}.mp4` hard links to the two-handed video, for every id.
fn link_videos(video: &Path, dir: &Path, ids: &[String]) -> Result<(), BenchError> {
    std::fs::create_dir_all(dir)?;
    for id in ids {
        let p = dir.join(format!("{id}.mp4"));
        if !p.exists() {
            std::fs::hard_link(video, &p)?;
        }
    }
    Ok(())
}

fn write_config(o: &ReleaseOptions, dir: &Path, captions: &Path, videos: &Path) -> Result<PathBuf, BenchError> {
    let abs = |p: &Path| std::fs::canonicalize(p).map_err(|e| BenchError::Setup(format!("{}: {e}", p.display())));
    // One work directory for every size and B: the video is tracked and reconstructed once.
    let work = o.work.join("work");
    std::fs::create_dir_all(&work)?;
    let cfg = format!(
        "[inputs]\nvideos_dir = \"{}\"\ncaptions = \"{}\"\n[reconstruct]\nmodel = \"{}\"\n[place]\nrefine = false\n[output]\nname = \"EgoHaFL release-size bench\"\nwork_dir = \"{}\"\n",
        abs(videos)?.display(),
        abs(captions)?.display(),
        abs(&o.model)?.display(),
        abs(&work)?.display()
    );
    let p = dir.join("build.toml");
    std::fs::write(&p, cfg)?;
    Ok(p)
}

/// The loopback Hub, for the upload, stopped when dropped.
struct Hub(std::process::Child, u16);

impl Hub {
    fn start(python: &Path, script: &Path, store: &Path) -> Result<Hub, BenchError> {
        let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
        let child = Command::new(python)
            .arg(script)
            .env("PORT", port.to_string())
            .env("MODE", "xet")
            .env("STORE", store)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()?;
        let t = Instant::now();
        while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
            if t.elapsed().as_secs() > 20 {
                return Err(BenchError::Setup("the loopback Hub did not start".into()));
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        Ok(Hub(child, port))
    }
}

impl Drop for Hub {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Bytes of the files under a folder (as allocated on disk).
fn folder_bytes(dir: &Path) -> u64 {
    use std::os::unix::fs::MetadataExt;
    let mut total = 0;
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        match e.metadata() {
            Ok(m) if m.is_dir() => total += folder_bytes(&e.path()),
            Ok(m) => total += m.blocks() * 512,
            Err(_) => {}
        }
    }
    total
}

/// Free bytes on the file system of `dir`.
fn free_bytes(dir: &Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
    // SAFETY: statvfs fills the struct it is given from a valid NUL-terminated path.
    let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
    (unsafe { libc::statvfs(c.as_ptr(), &mut s) } == 0).then(|| s.f_bavail as u64 * s.f_frsize as u64)
}

/// A number after `key` in a command's output (`cache read: 123 bytes`).
fn number_after(text: &str, key: &str) -> Option<f64> {
    text.split(key).nth(1)?.split_whitespace().next()?.trim_matches(|c: char| !c.is_ascii_digit() && c != '.').parse().ok()
}

/// What one size measured.
#[derive(Debug, Default, serde::Serialize)]
pub struct SizeReport {
    pub clips: usize,
    pub videos: usize,
    pub hands: u64,
    pub frames: u64,
    pub runs: Vec<Measured>,
    /// `status`: bytes of cache read, and the (video, cached stage) lookups it answered.
    pub status_bytes: f64,
    pub status_lookups: usize,
    pub status_entries_loaded: f64,
    /// `gc --dry-run`: bytes of cache entries and records read.
    pub gc_bytes: f64,
    /// What was not run, and why (disk space).
    pub notes: Vec<String>,
    /// The re-annotation loop: each edit's rebuild and upload.
    pub edits: Vec<EditReport>,
}

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

/// One size's runs: where its logs go and what each command measured.
struct Runs<'a> {
    clips: usize,
    logs: &'a Path,
    runs: Vec<Measured>,
}

impl Runs<'_> {
    /// Runs one command (its exit status must be one of `ok`) and keeps what it measured.
    fn run(&mut self, what: &str, args: &[&str], env: &[(&str, String)], ok: &[i32]) -> Result<Measured, BenchError> {
        let m = must(what, &s(args), env, self.logs, ok)?;
        eprintln!("  {} clips: {:<22} {:>8.1} s wall {:>8.1} s CPU {:>8.0} MiB", self.clips, m.command, m.wall_s, m.cpu_s, m.peak_rss_mib);
        self.runs.push(m.clone());
        Ok(m)
    }
}

/// One size: the dataset built, then every command on it.
fn one_size(o: &ReleaseOptions, video: &Path, clips: usize) -> Result<SizeReport, BenchError> {
    let per = o.clips_per_video.max(1);
    let n_videos = clips.div_ceil(per);
    let ids: Vec<String> = (0..n_videos).map(super::plan::video_id).collect();
    let videos = o.work.join("videos");
    link_videos(video, &videos, &ids)?;
    let dir = o.work.join(format!("size-{clips}"));
    let _ = std::fs::remove_dir_all(&dir);
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs)?;
    let mut rep = SizeReport { videos: n_videos, ..Default::default() };
    rep.clips = write_captions(&dir.join("captions.csv"), &ids, per, false)?;
    let cfg = write_config(o, &dir, &dir.join("captions.csv"), &videos)?.display().to_string();
    let out = dir.join("a").display().to_string();
    let th = o.threads.to_string();
    let mut r = Runs { clips, logs: &logs, runs: Vec::new() };
    r.run("build", &["build", &cfg, "-o", &out, "--threads", &th, "--quiet"], &[], &[0])?;
    let run_json: serde_json::Value = serde_json::from_slice(&std::fs::read(o.work.join("work/last_run.json"))?)?;
    rep.hands = run_json["counts"]["hands"].as_u64().unwrap_or(0);
    rep.frames = run_json["counts"]["frames"].as_u64().unwrap_or(0);
    let st = r.run("status", &["status", &cfg, "-o", &out], &[], &[0])?;
    rep.status_bytes = number_after(&st.stdout, "cache read:").unwrap_or(0.0);
    rep.status_entries_loaded = number_after(&st.stdout, "records, ").unwrap_or(0.0);
    rep.status_lookups = 2 * n_videos;
    let gc = r.run("gc --dry-run", &["gc", &cfg, "-o", &out, "--dry-run"], &[], &[0])?;
    rep.gc_bytes = number_after(&gc.stdout, "cache read:").unwrap_or(f64::NAN);
    r.run("annotate (cached)", &["annotate", &cfg, "-o", &out, "--shard", "0", "--of", "1", "--threads", &th], &[], &[0])?;
    std::fs::remove_dir_all(dir.join("a/data"))?;
    r.run("write", &["write", &cfg, "-o", &out, "--of", "1", "--threads", &th], &[], &[0])?;
    // EgoHOD's uid without a uid column: `{video_id}_{start}`, the start as Python prints a float.
    let uid = format!("{}_{:?}", ids[n_videos / 2], clip_start(per / 2, per));
    r.run("preview", &["preview", &out, &uid, "-o", &dir.join("clip.png").display().to_string()], &[], &[0])?;
    let skip = |c: &str| o.skip.iter().any(|x| x == c);
    r.run("report", &["report", &out, "-o", &dir.join("report").display().to_string()], &[], &[0])?;
    if !skip("export") {
        exports(o, &dir, &out, &mut r, &mut rep)?;
    }
    if !skip("compare") {
        r.run("compare A A", &["compare", &out, &out], &[], &[0])?;
        write_captions(&dir.join("captions-b.csv"), &ids, per, true)?;
        let bdir = dir.join("b-config");
        std::fs::create_dir_all(&bdir)?;
        let bcfg = write_config(o, &bdir, &dir.join("captions-b.csv"), &videos)?.display().to_string();
        let bout = dir.join("b").display().to_string();
        must("build B", &s(&["build", &bcfg, "-o", &bout, "--threads", &th, "--quiet"]), &[], &logs, &[0])?;
        r.run("compare A B", &["compare", &out, &bout], &[], &[3])?;
        r.run("report --against B", &["report", &out, "-o", &dir.join("report-b").display().to_string(), "--against", &bout], &[], &[0])?;
        std::fs::remove_dir_all(&bout)?;
    }
    if let (Some((python, script)), false) = (&o.hub, skip("upload")) {
        let edit = Edits { o, video, ids: &ids, per, cfg: &cfg, captions: &dir.join("captions.csv") };
        rep.edits = uploads(python, script, &dir, &out, &mut r, (!skip("edits")).then_some(&edit))?;
    }
    r.run("plan", &["plan", &cfg], &[], &[0])?;
    rep.runs = r.runs.into_iter().map(|m| Measured { clips: rep.clips, ..m }).collect();
    Ok(rep)
}

/// `export`, then `export --videos` into it and again (an export replacing another needs room for both:
/// the new one is whole before the swap; where there is not, the report says what did not run).
fn exports(o: &ReleaseOptions, dir: &Path, out: &str, r: &mut Runs, rep: &mut SizeReport) -> Result<(), BenchError> {
    let exp = dir.join("export").display().to_string();
    let mano = o.mano.display().to_string();
    r.run("export", &["export", out, &exp, "--mano", &mano], &[], &[0])?;
    let size = folder_bytes(Path::new(&exp));
    let room = |need: u64| free_bytes(dir).is_some_and(|f| f > need + need / 8);
    let gb = |b: u64| b as f64 / 1e9;
    if !o.skip.iter().any(|x| x == "videos") {
        if !room(size) {
            rep.notes.push(format!(
                "export --videos ran into an empty folder: replacing the {:.1} GB export needs that much again free ({:.1} GB free)",
                gb(size),
                gb(free_bytes(dir).unwrap_or(0))
            ));
            std::fs::remove_dir_all(&exp)?;
        }
        r.run("export --videos", &["export", out, &exp, "--mano", &mano, "--videos"], &[], &[0])?;
        if room(size) {
            r.run("export --videos (again)", &["export", out, &exp, "--mano", &mano, "--videos"], &[], &[0])?;
        } else {
            rep.notes.push(format!(
                "export --videos (again) not run: replacing the {:.1} GB export needs that much again free ({:.1} GB free); the smaller sizes and the tests show it encodes nothing",
                gb(size),
                gb(free_bytes(dir).unwrap_or(0))
            ));
        }
    }
    std::fs::remove_dir_all(&exp)?;
    Ok(())
}

/// `upload` to the stand-in Hub, then again (nothing to send); then, with `edits`, the re-annotation
/// loop: each edit rebuilt and uploaded.
fn uploads(
    python: &Path,
    script: &Path,
    dir: &Path,
    out: &str,
    r: &mut Runs,
    edits: Option<&Edits>,
) -> Result<Vec<EditReport>, BenchError> {
    let store = dir.join("hub-store");
    let hub = Hub::start(python, script, &store)?;
    let home = dir.join("hf-home");
    let env = [
        ("HF_TOKEN", "hf_benchbenchbenchbench".to_owned()),
        ("HF_HOME", home.display().to_string()),
        ("HF_HUB_DISABLE_TELEMETRY", "1".to_owned()),
        ("HF_XET_CLIENT_LEGACY_DIRECT_XORB_UPLOAD", "1".to_owned()),
        ("HF_XET_CLIENT_SHARD_API_VERSION", "1".to_owned()),
    ];
    let endpoint = format!("http://127.0.0.1:{}", hub.1);
    let args = ["upload", out, "--repo", "bench/release", "--endpoint", &endpoint];
    r.run("upload", &args, &env, &[0])?;
    r.run("upload (again)", &args, &env, &[0])?;
    let reports = match edits {
        Some(e) => edits::run(e, r, out, &args, &env)?,
        None => Vec::new(),
    };
    drop(hub);
    std::fs::remove_dir_all(&store)?;
    Ok(reports)
}

/// One video's build into the shared work directory: the tracks and reconstructions every size reads.
fn seed(o: &ReleaseOptions, video: &Path) -> Result<(), BenchError> {
    let dir = o.work.join("seed");
    let _ = std::fs::remove_dir_all(&dir);
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs)?;
    let ids = vec![super::plan::video_id(0)];
    link_videos(video, &o.work.join("videos"), &ids)?;
    write_captions(&dir.join("captions.csv"), &ids, o.clips_per_video.max(1), false)?;
    let cfg = write_config(o, &dir, &dir.join("captions.csv"), &o.work.join("videos"))?.display().to_string();
    let out = dir.join("out").display().to_string();
    let th = o.threads.to_string();
    let m = must("seed build", &s(&["build", &cfg, "-o", &out, "--threads", &th, "--quiet"]), &[], &logs, &[0])?;
    eprintln!("seed (tracks and reconstructs the video once): {:.1} s wall, {:.1} s CPU, {:.0} MiB", m.wall_s, m.cpu_s, m.peak_rss_mib);
    std::fs::remove_dir_all(&dir)?;
    Ok(())
}

pub fn release(o: &ReleaseOptions) -> Result<(), BenchError> {
    for (what, p) in [("--model", &o.model), ("--mano", &o.mano)] {
        if !p.is_file() {
            return Err(BenchError::Setup(format!("{what} {} is not a file", p.display())));
        }
    }
    std::fs::create_dir_all(&o.work)?;
    let video = super::setting::make_video(&o.source, 1.0, &o.work.join(super::setting::INPUT_DIR))?;
    seed(o, &video)?;
    let mut sizes = Vec::new();
    for &n in &o.sizes {
        eprintln!("size {n} clips:");
        sizes.push(one_size(o, &video, n)?);
    }
    std::fs::write(o.work.join("release.json"), serde_json::to_vec_pretty(&sizes)?)?;
    print_tables(&sizes);
    Ok(())
}

fn print_tables(sizes: &[SizeReport]) {
    println!(
        "input: the two-handed 1-minute video hard-linked per video id; every command a child process (wait4: its own peak RSS and CPU)\n"
    );
    println!("| clips | videos | hands | hands a frame | status: cache bytes read per (video, stage) | status: entries loaded | gc: cache bytes read |");
    println!("|---|---|---|---|---|---|---|");
    for r in sizes {
        println!(
            "| {} | {} | {} | {:.2} | {:.0} | {:.0} | {:.0} |",
            r.clips,
            r.videos,
            r.hands,
            r.hands as f64 / r.frames.max(1) as f64,
            r.status_bytes / r.status_lookups.max(1) as f64,
            r.status_entries_loaded,
            r.gc_bytes
        );
    }
    println!();
    for r in sizes {
        for n in &r.notes {
            println!("{} clips: {n}", r.clips);
        }
    }
    edits::print_table(sizes);
    println!();
    let Some((last, earlier)) = sizes.split_last() else { return };
    let head: Vec<String> = sizes.iter().map(|r| format!("{} clips: wall s / CPU s / peak MiB", r.clips)).collect();
    let ratios: Vec<String> =
        earlier.iter().map(|e| format!("peak RSS {} / {} | CPU per clip {} / {}", last.clips, e.clips, last.clips, e.clips)).collect();
    // One size: no ratio columns (an empty cell would be a column the separator row lacks).
    let row = |first: &str, cells: &[String], ratios: &[String]| {
        let mut all = vec![first.to_owned()];
        all.extend(cells.iter().cloned());
        all.extend(ratios.iter().cloned());
        format!("| {} |", all.join(" | "))
    };
    println!("{}", row("command", &head, &ratios));
    println!("|---|{}{}", "---|".repeat(sizes.len()), "---|---|".repeat(earlier.len()));
    // Commands by name, in the order the first size ran them (a size may have left one out).
    let run_of = |r: &'_ SizeReport, name: &str| r.runs.iter().find(|x| x.command == name).cloned();
    for name in sizes[0].runs.iter().map(|x| x.command.clone()) {
        let cells: Vec<String> = sizes
            .iter()
            .map(|r| run_of(r, &name).map_or("not run".into(), |x| format!("{:.1} / {:.1} / {:.0}", x.wall_s, x.cpu_s, x.peak_rss_mib)))
            .collect();
        let per_clip = |x: &Measured| x.cpu_s / x.clips.max(1) as f64;
        let ratios: Vec<String> = earlier
            .iter()
            .map(|e| match (run_of(last, &name), run_of(e, &name)) {
                (Some(m), Some(x)) => {
                    format!("{:.2}x | {:.2}x", m.peak_rss_mib / x.peak_rss_mib.max(1e-9), per_clip(&m) / per_clip(&x).max(1e-12))
                }
                _ => "- | -".into(),
            })
            .collect();
        println!("{}", row(&name, &cells, &ratios));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn captions_have_the_asked_clips_and_the_variant_differs() {
        let dir = tempfile::tempdir().unwrap();
        let ids = vec!["a".to_owned(), "b".to_owned()];
        assert_eq!(write_captions(&dir.path().join("c.csv"), &ids, 26, false).unwrap(), 52);
        let text = std::fs::read_to_string(dir.path().join("c.csv")).unwrap();
        assert!(text.lines().nth(1).unwrap().starts_with("a,0.0,3.0,"), "{text}");
        assert!(text.lines().last().unwrap().starts_with("b,54.8,57.8,"), "{text}");
        let ids: Vec<String> = (0..13).map(|i| i.to_string()).collect();
        assert_eq!(write_captions(&dir.path().join("b.csv"), &ids, 26, true).unwrap(), 12 * 26);
        assert_eq!(number_after("cache read: 1234 bytes (3 records, 0 entries loaded)", "cache read:"), Some(1234.0));
    }
}
