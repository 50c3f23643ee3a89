//! Shared helpers: paths, running the binary, one sample build shared by the tests that only read it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The sample videos `.ci/setup.sh` fetches. Their absence is a set-up error, not a skip.
pub fn video(name: &str) -> PathBuf {
    let p = root().join(".cache/videos").join(name);
    assert!(p.is_file(), "{} is missing: run `bash .ci/setup.sh` first", p.display());
    p
}

pub fn egohafl(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_egohafl")).args(args).output().expect("run egohafl");
    out
}

pub fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// Builds `config` into `out` with `threads` workers; panics with the output if it fails.
pub fn build(config: &Path, out: &Path, threads: usize) -> String {
    let o = egohafl(&["build", config.to_str().unwrap(), "--output", out.to_str().unwrap(), "--threads", &threads.to_string(), "--quiet"]);
    let t = text(&o);
    assert!(o.status.success(), "build failed:\n{t}");
    t
}

pub struct SampleBuild {
    _dir: tempfile::TempDir,
    pub out: PathBuf,
}

/// `manifests/{name}.toml` built into a temp folder with 2 threads (the sample videos are checked first).
fn build_manifest(name: &str) -> SampleBuild {
    video("WolfgangLanger_Pexels.mp4");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join(name);
    build(&root().join(format!("manifests/{name}.toml")), &out, 2);
    SampleBuild { _dir: dir, out }
}

/// The bundled sample, built once per test process with 2 threads.
pub fn sample() -> &'static SampleBuild {
    static S: OnceLock<SampleBuild> = OnceLock::new();
    S.get_or_init(|| build_manifest("sample"))
}

/// The bundled sample in HaMeR mode (`manifests/sample-hamer.toml`, the test export), built once per
/// test process with 2 threads.
pub fn sample_hamer() -> &'static SampleBuild {
    static S: OnceLock<SampleBuild> = OnceLock::new();
    S.get_or_init(|| build_manifest("sample-hamer"))
}

/// The Pexels hand clip cut at its keyframe at 12.012 s, by stream copy: the same packets, so the same
/// frames, and the same hands on every frame a fixture clip takes (tracking runs forwards from the start
/// and back at most `backtrack_seconds`), at 62 % of the frames to track. Made once ([`derived`]).
pub fn pexels_12s() -> PathBuf {
    derived("WolfgangLanger_Pexels.mp4", "12s", &["-c", "copy", "-t", "12.012"])
}

/// The late-hand grid (`bench long --sweep`'s input, its first 8 s): the Pexels clip in a 2x2 grid whose
/// rows are both [clip | mirrored clip], 1280x720, libx264's defaults at CRF 20. The hand that comes to
/// the mouth about 2.4 s in is found by the palm detector only after 5 s, and tracked back. Made once.
pub fn late_hand_grid() -> PathBuf {
    let grid = "[0:v]split=2[a][b];[b]hflip[m];[a][m]hstack,split=2[r1][r2];[r1][r2]vstack,format=yuv420p[v]";
    derived(
        "WolfgangLanger_Pexels.mp4",
        "grid8s",
        &["-t", "8", "-filter_complex", grid, "-map", "[v]", "-an", "-c:v", "libx264", "-crf", "20"],
    )
}

/// A hand-free sample video (carphone, bikes) at 10 fps: the palm detector runs on every frame of a
/// video without hands (carphone at its 30 fps is about a third of a fixture build's CPU), and a 3-s
/// clip's 16 frames are still 16 distinct frames (0.1875 s apart, frames 0.1 s apart). Same size, same
/// duration, same scenes.
pub fn at_10fps(source: &str) -> PathBuf {
    derived(source, "10fps", &["-vf", "fps=10", "-c:v", "libx264", "-crf", "12", "-threads", "1", "-an"])
}

/// `ffmpeg -i <sample video> <args>`, made once per target folder (keyed by the source's length) in
/// the target's scratch folder, under a temporary name of its own and renamed, so that no test reads a
/// half file (two that make it at once each write a whole one).
fn derived(source: &str, tag: &str, args: &[&str]) -> PathBuf {
    let src = video(source);
    let len = std::fs::metadata(&src).unwrap().len();
    let stem = source.trim_end_matches(".mp4");
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("{stem}-{tag}-of-{len}.mp4"));
    if !out.is_file() {
        let tmp = out.with_extension(format!("{}-{:?}.mp4", std::process::id(), std::thread::current().id()).replace(['(', ')'], ""));
        let mut all = vec!["-i", src.to_str().unwrap()];
        all.extend_from_slice(args);
        all.push(tmp.to_str().unwrap());
        ffmpeg(&all);
        std::fs::rename(&tmp, &out).unwrap();
    }
    out
}

/// The synthetic MANO model (`tests/mano_reference.py`, seeded, so always the same file), made once
/// per test process (its torch import costs about 2 s a run); exports read it with `--mano`.
pub fn mano_npz() -> PathBuf {
    static M: OnceLock<tempfile::TempDir> = OnceLock::new();
    let dir = M.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        python(&[root().join("tests/mano_reference.py").to_str().unwrap(), d.path().to_str().unwrap(), "1"]);
        d
    });
    dir.path().join("mano.npz")
}

/// The last build's record (`.egohafl/last_run.json`: wall time, the card's counts, the detector's
/// and the decoder's work), as scripts read it rather than the printed summary.
pub fn last_run(out: &Path) -> serde_json::Value {
    let p = out.join(".egohafl/last_run.json");
    serde_json::from_slice(&std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

/// The last build's counts (`last_run.json`'s `counts`: the card's numbers, as the build found them).
pub fn last_counts(out: &Path) -> serde_json::Value {
    last_run(out)["counts"].clone()
}

/// The interpreter `python3` names, resolved once: a version manager's shim (pyenv's) costs about 50 ms
/// a call, and the suite makes a few hundred.
pub fn python3() -> &'static Path {
    static P: OnceLock<PathBuf> = OnceLock::new();
    P.get_or_init(|| {
        let o = Command::new("python3").args(["-c", "import sys; print(sys.executable)"]).output().expect("python3 runs");
        assert!(o.status.success(), "python3: {}", text(&o));
        PathBuf::from(String::from_utf8_lossy(&o.stdout).trim())
    })
}

pub fn python(args: &[&str]) -> String {
    let o = Command::new(python3()).args(args).output().expect("python3 runs");
    let t = text(&o);
    assert!(o.status.success(), "python3 {args:?} failed:\n{t}");
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Every uid of a dataset, as pyarrow reads its `uid` column.
pub fn read_dataset_uids(out: &Path) -> Vec<String> {
    let code = format!(
        "import glob, pyarrow.parquet as pq\nfor f in sorted(glob.glob('{}/data/*.parquet')):\n    print('\\n'.join(pq.read_table(f, columns=['uid']).column('uid').to_pylist()))",
        out.display()
    );
    python(&["-c", &code]).lines().filter(|l| !l.is_empty()).map(str::to_owned).collect()
}

/// The shard files of a dataset, in name order.
pub fn shard_files(out: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(out.join("data")).unwrap().map(|e| e.unwrap().path()).collect();
    v.sort();
    v
}

/// Every row of a dataset, read by egohafl's own reader (the one `upload` and `export` trust) into the
/// writer's row type, so the tests check the schema the writer defines rather than restating it.
pub fn read_rows(out: &Path) -> Vec<egohafl::dataset::ClipRow> {
    egohafl::dataset::read::read_dataset(out).unwrap_or_else(|e| panic!("{}: {e}", out.display())).into_iter().map(|c| c.row).collect()
}

/// Runs the ffmpeg CLI (quiet, overwriting), asserting success.
pub fn ffmpeg(args: &[&str]) {
    let o = Command::new("ffmpeg").args(["-v", "error", "-y"]).args(args).output().expect("ffmpeg runs");
    assert!(o.status.success(), "ffmpeg {args:?}: {}", text(&o));
}
