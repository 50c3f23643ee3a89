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

/// The last build's counts (`.egohafl/last_run.json`: the card's numbers, as the build found them).
pub fn last_counts(out: &Path) -> serde_json::Value {
    let p = out.join(".egohafl/last_run.json");
    let j: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap();
    j["counts"].clone()
}

pub fn python(args: &[&str]) -> String {
    let o = Command::new("python3").args(args).output().expect("python3 runs");
    let t = text(&o);
    assert!(o.status.success(), "python3 {args:?} failed:\n{t}");
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Every row of every shard of a dataset, as JSON-like values through arrow-rs.
pub fn shard_files(out: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(out.join("data")).unwrap().map(|e| e.unwrap().path()).collect();
    v.sort();
    v
}

pub struct Frame {
    pub frame_index: i64,
    pub timestamp: f64,
    pub hands: Vec<(bool, Vec<f32>)>,
}

pub struct Row {
    pub uid: String,
    pub video_id: String,
    pub clip_start: f64,
    pub intrinsics_source: String,
    pub fx: Option<f32>,
    pub frames: Vec<Frame>,
}

pub fn read_rows(out: &Path) -> Vec<Row> {
    use arrow::array::{Array, AsArray};
    use arrow::datatypes::{Float32Type, Float64Type, Int64Type};
    let mut rows = Vec::new();
    for p in shard_files(out) {
        let f = std::fs::File::open(&p).unwrap();
        let r = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f).unwrap().build().unwrap();
        for b in r {
            let b = b.unwrap();
            let uid = b.column_by_name("uid").unwrap().as_string::<i32>().clone();
            let vid = b.column_by_name("video_id").unwrap().as_string::<i32>().clone();
            let cs = b.column_by_name("clip_start").unwrap().as_primitive::<Float64Type>().clone();
            let src = b.column_by_name("intrinsics_source").unwrap().as_string::<i32>().clone();
            let fx = b.column_by_name("fx").unwrap().as_primitive::<Float32Type>().clone();
            let ann = b.column_by_name("annotation").unwrap().as_list::<i32>().clone();
            for i in 0..b.num_rows() {
                let fr = ann.value(i);
                let fr = fr.as_struct();
                let idx = fr.column_by_name("frame_index").unwrap().as_primitive::<Int64Type>();
                let ts = fr.column_by_name("timestamp").unwrap().as_primitive::<Float64Type>();
                let hands = fr.column_by_name("hands").unwrap().as_list::<i32>();
                let frames = (0..fr.len())
                    .map(|j| {
                        let h = hands.value(j);
                        let h = h.as_struct();
                        let right = h.column_by_name("is_right").unwrap().as_boolean();
                        let kp = h.column_by_name("keypoints_2d").unwrap().as_fixed_size_list();
                        let hs =
                            (0..h.len()).map(|k| (right.value(k), kp.value(k).as_primitive::<Float32Type>().values().to_vec())).collect();
                        Frame { frame_index: idx.value(j), timestamp: ts.value(j), hands: hs }
                    })
                    .collect();
                rows.push(Row {
                    uid: uid.value(i).to_owned(),
                    video_id: vid.value(i).to_owned(),
                    clip_start: cs.value(i),
                    intrinsics_source: src.value(i).to_owned(),
                    fx: fx.is_valid(i).then(|| fx.value(i)),
                    frames,
                });
            }
        }
    }
    rows
}

/// Runs the ffmpeg CLI (quiet, overwriting), asserting success.
pub fn ffmpeg(args: &[&str]) {
    let o = Command::new("ffmpeg").args(["-v", "error", "-y"]).args(args).output().expect("ffmpeg runs");
    assert!(o.status.success(), "ffmpeg {args:?}: {}", text(&o));
}
