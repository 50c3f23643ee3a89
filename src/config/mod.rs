//! The build configuration: a TOML file (`manifests/*.toml`) parsed into `BuildConfig` with unknown keys
//! rejected, every default a named constant. Relative paths are resolved against the config file's folder.
//! The parsed (unresolved) config is what provenance records, so it is the same on every machine.

mod detect;
mod inputs;
mod output;

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub const DEFAULT_CLIP_SECONDS: f64 = 3.0;
pub const DEFAULT_FRAMES_PER_CLIP: usize = 16;
/// EgoHaFL's split: 5K test clips of 247K.
pub const DEFAULT_TEST_FRACTION: f64 = 5000.0 / 247000.0;
pub const DEFAULT_SHORT_SIDE: u32 = 540;
pub const DEFAULT_DECODER_THREADS: usize = 1;
/// Reconstruct batches waiting for the reconstructor, at most (the workers block beyond it).
pub const DEFAULT_QUEUE_BATCHES: usize = 2;
pub const DEFAULT_MAX_SHARD_BYTES: u64 = 512 << 20;
/// About 16 KB a clip with 3D hands: 16384 rows make shards of a few hundred MB.
pub const DEFAULT_ROWS_PER_SHARD: usize = 16384;
pub const DEFAULT_MAX_ROW_GROUP_BYTES: usize = 64 << 20;
pub const DEFAULT_MAX_ROW_GROUP_ROWS: usize = 4096;
pub const DEFAULT_ZSTD_LEVEL: i32 = 3;
/// Bytes of encoded rows a build holds in memory before it spills them to the work directory.
pub const DEFAULT_SPILL_MEMORY_BYTES: usize = 64 << 20;
/// Upper bounds that keep a mistyped value from exhausting memory or threads (see `validate`).
pub const MAX_FRAMES_PER_CLIP: usize = 300;
pub const MAX_THREADS: usize = 1024;
/// The default output's parent, beside the config: the dataset is `out/{config file stem}`.
pub const DEFAULT_OUTPUT_PARENT: &str = "out";
pub const DEFAULT_BATCH_SIZE: usize = 32;
/// Videos annotated together before their crops go through the reconstructor in shared batches.
pub const DEFAULT_CHUNK_VIDEOS: usize = 16;
/// `[reconstruct] threads = 0`: ONNX Runtime intra-op threads = every core of the machine (see
/// [`ReconstructConfig::intra_threads`]).
pub const DEFAULT_RECONSTRUCT_THREADS: usize = 0;
/// SFHand's loader keeps hands with 0 < z < 2.5 m.
pub const DEFAULT_MIN_DEPTH_M: f64 = 0.0;
pub const DEFAULT_MAX_DEPTH_M: f64 = 2.5;
/// Horizontal field of view (degrees) of the pinhole K assumed for a clip without EgoVid intrinsics:
/// Ego4D's head-mounted cameras are mostly GoPros (see `docs/format.md` for the source and the range).
pub const DEFAULT_FALLBACK_HFOV_DEG: f64 = 90.0;

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config {path}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("config {path} is not valid")]
    Parse { path: PathBuf, source: Box<toml::de::Error> },
    #[error("config {path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BuildConfig {
    pub inputs: InputsConfig,
    #[serde(default)]
    pub plan: PlanConfig,
    #[serde(default)]
    pub decode: DecodeConfig,
    #[serde(default)]
    pub detect: DetectConfig,
    #[serde(default)]
    pub reconstruct: ReconstructConfig,
    #[serde(default)]
    pub place: PlaceConfig,
    #[serde(default)]
    pub write: WriteConfig,
    #[serde(default)]
    pub output: OutputConfig,
}

mod validate;
pub use detect::*;
pub use inputs::{ClipListsConfig, InputsConfig};
pub use output::OutputConfig;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlanConfig {
    pub clip_seconds: f64,
    pub frames_per_clip: usize,
    /// Fraction of videos (by a stable hash of `video_id`) in the test split when there is no test list.
    pub test_fraction: f64,
}

impl Default for PlanConfig {
    fn default() -> Self {
        Self { clip_seconds: DEFAULT_CLIP_SECONDS, frames_per_clip: DEFAULT_FRAMES_PER_CLIP, test_fraction: DEFAULT_TEST_FRACTION }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DecodeConfig {
    /// Frames are scaled down (never up) so that their short side is at most this, aspect kept.
    pub short_side: u32,
    /// FFmpeg frame threads per video (videos themselves run in parallel).
    pub decoder_threads: usize,
}

impl Default for DecodeConfig {
    fn default() -> Self {
        Self { short_side: DEFAULT_SHORT_SIDE, decoder_threads: DEFAULT_DECODER_THREADS }
    }
}

/// Where the 3D hand comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ReconstructMode {
    /// 2D detection only: the 3D columns stay null.
    Off,
    /// A user-supplied HaMeR ONNX export (`model`): MANO parameters, 3D joints, metric `camera_t`.
    Hamer,
    /// No licence-bound weights: 3D joints from MediaPipe's world landmarks, placed by least squares.
    WorldLandmarks,
}

impl ReconstructMode {
    pub fn name(self) -> &'static str {
        match self {
            ReconstructMode::Off => "detect-only",
            ReconstructMode::Hamer => "hamer",
            ReconstructMode::WorldLandmarks => "world-landmarks",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExecutionProvider {
    Cpu,
    /// CUDA, when the ONNX Runtime library in use was built with it (refused at start otherwise).
    Cuda,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReconstructConfig {
    /// Unset: `hamer` when `model` is set, else `world-landmarks`.
    pub mode: Option<ReconstructMode>,
    /// The HaMeR ONNX export (contract in docs/models.md).
    pub model: Option<PathBuf>,
    /// MANO `.npz` (converted from MANO_RIGHT.pkl): 3D joints when the export has no `pred_keypoints_3d`.
    pub mano_model: Option<PathBuf>,
    /// Crops per reconstructor run. Batches are cut within one tracking block, in frame order, so their
    /// make-up never depends on the thread count.
    pub batch_size: usize,
    /// Videos assembled together (their rows are made once all their hands are reconstructed).
    pub chunk_videos: usize,
    /// Full batches waiting for the reconstructor, at most; a worker with one more waits. Crops held:
    /// at most `batch_size x (queue_batches + 1 + build threads)` (0.79 MB each).
    pub queue_batches: usize,
    pub execution_provider: ExecutionProvider,
    /// ONNX Runtime intra-op threads for the reconstructor; 0 (default): every core.
    pub threads: usize,
    /// The OpenCV whose `warpAffine` HaMeR's crop reproduces: `opencv4` (default) or `opencv5`.
    pub crop: CropKernel,
}

impl Default for ReconstructConfig {
    fn default() -> Self {
        Self {
            mode: None,
            model: None,
            mano_model: None,
            batch_size: DEFAULT_BATCH_SIZE,
            chunk_videos: DEFAULT_CHUNK_VIDEOS,
            queue_batches: DEFAULT_QUEUE_BATCHES,
            execution_provider: ExecutionProvider::Cpu,
            threads: DEFAULT_RECONSTRUCT_THREADS,
            crop: Default::default(),
        }
    }
}

impl ReconstructConfig {
    /// The reconstructor's intra-op threads: `threads`, or for 0 every core. The reconstructor runs on
    /// its own thread beside the annotate workers, but a HaMeR ViT-H crop costs about fifty tracked
    /// frames, so the workers spend most of the build waiting on the bounded crop queue: the cores they
    /// leave idle are the reconstructor's (its pool sleeps rather than spins when idle). Outputs do not depend on it (ONNX Runtime's CPU
    /// kernels split work over outputs, not over reductions; measured byte-identical, docs/PERFORMANCE.md).
    /// ONNX Runtime's intra-op threads: `threads`, or the machine's cores for 0, never more than the
    /// cores (more only contend for them, and a pool of 1,024 under an address-space limit, as SGE's
    /// `h_vmem` sets, left ONNX Runtime waiting forever for threads it could not start).
    pub fn intra_threads(&self) -> usize {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        match self.threads {
            0 => cores,
            n => n.min(cores),
        }
    }

    pub fn effective_mode(&self) -> ReconstructMode {
        self.mode.unwrap_or(if self.model.is_some() { ReconstructMode::Hamer } else { ReconstructMode::WorldLandmarks })
    }
}

/// The K a clip without intrinsics is placed with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FallbackK {
    /// A pinhole camera of `fallback_hfov_deg` horizontal field of view (an egocentric camera).
    Hfov,
    /// HaMeR's demo focal `5000 / 256 * max(W, H)` (a ~3-degree telephoto; for comparison with HaMeR).
    HamerDemo,
}

/// What the world-landmarks mode fits to the 2D keypoints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WorldFit {
    /// Rotation + translation (6-DoF PnP): the landmarks are turned into camera axes.
    RotationTranslation,
    /// Translation only: the landmarks' own axes are taken as the camera's.
    Translation,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlaceConfig {
    /// Refine `camera_t` by least squares so the 3D joints project onto the detected 2D keypoints.
    pub refine: bool,
    /// Hands outside `min_depth < z < max_depth` (metres) keep their 2D; their 3D is rejected (`depth_window`).
    pub min_depth: f64,
    pub max_depth: f64,
    /// At most this many hands per frame are kept (best score first); the only filter that removes hands.
    pub max_hands_per_frame: usize,
    /// The K of a clip without intrinsics: `hfov` (default) or `hamer-demo`.
    pub fallback_k: FallbackK,
    /// The horizontal field of view (degrees) of the `hfov` fallback.
    pub fallback_hfov_deg: f64,
    /// World-landmarks mode: `rotation-translation` (default) or `translation`.
    pub world_fit: WorldFit,
}

impl Default for PlaceConfig {
    fn default() -> Self {
        Self {
            refine: true,
            min_depth: DEFAULT_MIN_DEPTH_M,
            max_depth: DEFAULT_MAX_DEPTH_M,
            max_hands_per_frame: DEFAULT_MAX_HANDS,
            fallback_k: FallbackK::Hfov,
            fallback_hfov_deg: DEFAULT_FALLBACK_HFOV_DEG,
            world_fit: WorldFit::RotationTranslation,
        }
    }
}

/// Which OpenCV's `warpAffine` the uint8 crop reproduces: HaMeR's `setup.py` leaves `opencv-python`
/// unpinned, and 4.x and 5.x differ by up to a few gray levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CropKernel {
    /// OpenCV 4.x (4.10 to 4.14 measured): fixed-point 1/32-px coordinates, 15-bit weights.
    #[default]
    OpenCv4,
    /// OpenCV 5.x (5.1 measured): float32 coordinates and lerps.
    OpenCv5,
}

impl CropKernel {
    /// The crop's version in the reconstruct key (a new kernel is a new result).
    pub fn version(self) -> &'static str {
        match self {
            CropKernel::OpenCv4 => "hamer-vitdet-opencv-exact-v2",
            CropKernel::OpenCv5 => "hamer-vitdet-opencv5-float-v1",
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WriteConfig {
    /// The shard count of a split is the power of two that keeps shards at about this many rows.
    pub rows_per_shard: usize,
    /// A shard larger than this is reported (lower `rows_per_shard`).
    pub max_shard_bytes: u64,
    pub max_row_group_bytes: usize,
    pub max_row_group_rows: usize,
    pub zstd_level: i32,
    /// Parquet content-defined chunking (pages cut by content, so re-writes deduplicate on the Hub).
    pub content_defined_chunking: bool,
    /// Bytes of encoded rows held in memory on their way to the write stage; past it they wait in the
    /// work directory's `spill/` (about the dataset's size, uncompressed). Never changes the shards.
    pub spill_memory_bytes: usize,
}

impl WriteConfig {
    /// The settings that shape a shard's bytes (what a shard's content key holds besides its rows).
    pub fn shard_settings(&self) -> String {
        format!(
            "rows_per_shard {} max_shard_bytes {} max_row_group_bytes {} max_row_group_rows {} zstd_level {} content_defined_chunking {}",
            self.rows_per_shard,
            self.max_shard_bytes,
            self.max_row_group_bytes,
            self.max_row_group_rows,
            self.zstd_level,
            self.content_defined_chunking
        )
    }
}

impl Default for WriteConfig {
    fn default() -> Self {
        Self {
            rows_per_shard: DEFAULT_ROWS_PER_SHARD,
            max_shard_bytes: DEFAULT_MAX_SHARD_BYTES,
            max_row_group_bytes: DEFAULT_MAX_ROW_GROUP_BYTES,
            max_row_group_rows: DEFAULT_MAX_ROW_GROUP_ROWS,
            zstd_level: DEFAULT_ZSTD_LEVEL,
            content_defined_chunking: true,
            spill_memory_bytes: DEFAULT_SPILL_MEMORY_BYTES,
        }
    }
}

/// An f32 setting as an f64 with the digits it was written with (0.099, not 0.0989999994635582): its
/// shortest decimal form, which parses back to the same f32.
fn as_written(v: f32) -> f64 {
    v.to_string().parse().unwrap_or(v as f64)
}

pub(crate) fn f32_as_written<S: serde::Serializer>(v: &f32, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_f64(as_written(*v))
}

/// A parsed config with the folder its relative paths are resolved against.
#[derive(Debug, Clone)]
pub struct LoadedConfig {
    pub config: BuildConfig,
    pub path: PathBuf,
    pub base_dir: PathBuf,
    /// The config file's text, recorded in provenance.
    pub text: String,
}

impl LoadedConfig {
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read { path: path.to_path_buf(), source })?;
        let config: BuildConfig =
            toml::from_str(&text).map_err(|source| ConfigError::Parse { path: path.to_path_buf(), source: Box::new(source) })?;
        let base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let loaded = Self { config, path: path.to_path_buf(), base_dir, text };
        loaded.validate()?;
        Ok(loaded)
    }

    /// The config as published (the card): every path relative to the config file's folder where it
    /// lies inside it (both resolved: symlinks, `..` and the working directory followed, so a config
    /// named by its bare file name, by a relative path or through a symlinked project folder publishes
    /// the same text), else reduced to `<outside>/NAME`, so that nothing of the builder's file system
    /// layout leaves the machine.
    pub fn published_text(&self) -> String {
        let base = crate::util::places::resolved(&self.base_dir);
        let publish = |p: &PathBuf| -> PathBuf {
            match crate::util::places::resolved(&self.resolve(p)).strip_prefix(&base) {
                Ok(rel) if rel.as_os_str().is_empty() => PathBuf::from("."),
                Ok(rel) => rel.to_path_buf(),
                Err(_) => PathBuf::from("<outside>").join(p.file_name().unwrap_or_default()),
            }
        };
        let opt = |p: &Option<PathBuf>| p.as_ref().map(publish);
        let mut c = self.config.clone();
        let i = &mut c.inputs;
        (i.manifest, i.videos_dir, i.data_root, i.intrinsics, i.test_list) =
            (opt(&i.manifest), opt(&i.videos_dir), opt(&i.data_root), opt(&i.intrinsics), opt(&i.test_list));
        i.captions = opt(&i.captions);
        i.egovid_metadata = opt(&i.egovid_metadata);
        if let Some(l) = &mut i.clips {
            (l.train, l.test) = (opt(&l.train), opt(&l.test));
        }
        c.detect.models_dir = opt(&c.detect.models_dir);
        c.reconstruct.model = opt(&c.reconstruct.model);
        c.reconstruct.mano_model = opt(&c.reconstruct.mano_model);
        c.output.dir = opt(&c.output.dir);
        c.output.work_dir = opt(&c.output.work_dir);
        toml::to_string(&c).expect("the config serialises to TOML")
    }

    /// Resolves a path from the config against the config file's folder.
    pub fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.base_dir.join(p)
        }
    }

    /// The folder the videos' paths are relative to: the manifest's data root (`[inputs] data_root`,
    /// else the manifest's folder), or `[inputs] videos_dir`.
    pub fn videos_root(&self) -> Option<PathBuf> {
        let i = &self.config.inputs;
        match (&i.manifest, &i.videos_dir) {
            (Some(m), _) => Some(match &i.data_root {
                Some(r) => self.resolve(r),
                None => self.resolve(m).parent().map(Path::to_path_buf).unwrap_or_default(),
            }),
            (None, d) => d.as_ref().map(|d| self.resolve(d)),
        }
    }

    /// The work directory for an output folder: `[output] work_dir`, else `<output>/.egohafl`.
    pub fn work_dir(&self, output: &Path) -> PathBuf {
        match &self.config.output.work_dir {
            Some(w) => self.resolve(w),
            None => output.join(".egohafl"),
        }
    }

    /// What the build reads and never writes over: the videos folder (or the manifest's data root: no
    /// target inside it either), the manifest's folder, and the caption, clip-list, intrinsics,
    /// test-list and metadata files.
    pub fn input_places(&self) -> Vec<crate::util::places::Input> {
        use crate::util::places::Input;
        let i = &self.config.inputs;
        let mut v = Vec::new();
        if let Some(d) = &i.videos_dir {
            v.push(Input::dir("the videos folder", self.resolve(d)));
        }
        if let Some(m) = &i.manifest {
            let m = self.resolve(m);
            let folder = m.parent().filter(|p| !p.as_os_str().is_empty()).map_or_else(|| PathBuf::from("."), Path::to_path_buf);
            match &i.data_root {
                Some(d) => v.push(Input::dir("the videos' data root", self.resolve(d))),
                // The manifest's folder as the data root: a folder of its own when the videos are in it
                // (the Ego4D CLI's download folder), else a project folder (see below).
                None if holds_videos(&folder) => v.push(Input::dir("the videos' folder (the manifest's)", folder.clone())),
                None => {}
            }
            // Not a folder a target may not lie in: a project folder holding the manifest, the captions
            // and `out/` is the usual layout. Being it or holding it is refused.
            v.push(Input::file("the manifest's folder", folder));
        }
        let files = [
            ("the captions file", &i.captions),
            ("the intrinsics", &i.intrinsics),
            ("the test list", &i.test_list),
            ("the EgoVid metadata", &i.egovid_metadata),
        ];
        for (what, f) in files {
            if let Some(f) = f {
                v.push(Input::at(what, self.resolve(f)));
            }
        }
        if let Some(l) = &i.clips {
            for f in [&l.train, &l.test].into_iter().flatten() {
                v.push(Input::at("a clip list", self.resolve(f)));
            }
        }
        v
    }

    /// The output folder: `--output` when given, else `[output] dir`.
    pub fn output_dir(&self, cli: Option<&Path>) -> PathBuf {
        match cli {
            Some(p) => p.to_path_buf(),
            None => match &self.config.output.dir {
                Some(d) => self.resolve(d),
                None => {
                    let stem = self.path.file_stem().map_or_else(|| "dataset".into(), |s| s.to_string_lossy().into_owned());
                    self.base_dir.join(DEFAULT_OUTPUT_PARENT).join(stem)
                }
            },
        }
    }
}

/// Whether a folder directly holds a video file (by extension), read from its listing alone.
fn holds_videos(dir: &Path) -> bool {
    const VIDEO_EXTENSIONS: [&str; 6] = ["mp4", "mov", "mkv", "ts", "webm", "avi"];
    std::fs::read_dir(dir).into_iter().flatten().flatten().any(|e| {
        Path::new(&e.file_name())
            .extension()
            .and_then(|x| x.to_str())
            .is_some_and(|x| VIDEO_EXTENSIONS.iter().any(|v| x.eq_ignore_ascii_case(v)))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn f32_settings_are_echoed_as_written() {
        let c = load_str("[inputs]\nvideos_dir = 'v'\ncaptions = 'c.csv'\n[detect]\nbox_rescale = 11.1\n").unwrap_err().to_string();
        assert!(c.contains("box_rescale = 11.1 is outside"), "{c}");
        let d = DetectConfig { min_presence: 0.099, ..Default::default() };
        let t = toml::to_string(&d).unwrap();
        assert!(t.contains("min_presence = 0.099\n"), "{t}");
    }

    fn load_str(s: &str) -> Result<LoadedConfig, ConfigError> {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.toml");
        std::fs::write(&p, s).unwrap();
        LoadedConfig::load(&p)
    }

    #[test]
    fn defaults_fill_missing_sections() {
        let c = load_str("[inputs]\nvideos_dir = 'v'\ncaptions = 'c.csv'\n").unwrap();
        assert_eq!(c.config.plan.frames_per_clip, 16);
        assert_eq!(c.config.detect.scope, TrackScope::Auto);
        assert_eq!(c.config.decode.short_side, 540);
    }

    #[test]
    fn unknown_keys_are_rejected() {
        let e =
            crate::util::error::chain(&load_str("[inputs]\nvideos_dir = 'v'\ncaptions = 'c.csv'\n[plan]\nclip_secs = 2\n").unwrap_err());
        assert!(e.contains("clip_secs") && e.contains("is not valid"), "{e}");
    }

    #[test]
    fn out_of_range_values_name_the_key_and_the_range() {
        for (section, key, value) in [
            ("write", "max_row_group_bytes", "0"),
            ("detect", "box_rescale", "-2"),
            ("plan", "frames_per_clip", "1000000"),
            ("write", "zstd_level", "100"),
            ("write", "zstd_level", "-5"),
            ("detect", "min_detection_score", "5"),
            ("place", "max_hands_per_frame", "0"),
            ("place", "fallback_hfov_deg", "180"),
            ("plan", "clip_seconds", "nan"),
        ] {
            let e = load_str(&format!("[inputs]\nvideos_dir = 'v'\ncaptions = 'c.csv'\n[{section}]\n{key} = {value}\n")).unwrap_err();
            let m = e.to_string();
            assert!(m.contains(&format!("[{section}] {key} = ")) && m.contains("allowed range"), "{key}: {m}");
        }
    }

    #[test]
    fn manifest_and_videos_dir_together_are_refused() {
        let e = load_str("[inputs]\nmanifest = 'm.csv'\nvideos_dir = 'v'\ncaptions = 'c.csv'\n").unwrap_err();
        assert!(e.to_string().contains("both `manifest` and `videos_dir`"), "{e}");
    }

    #[test]
    fn clip_lists_replace_captions() {
        let c = load_str("[inputs]\nvideos_dir = 'v'\nclips = { train = 'EgoHaFL_train.csv', test = 'EgoHaFL_test.csv' }\n").unwrap();
        assert_eq!(c.config.inputs.clips.unwrap().test, Some(PathBuf::from("EgoHaFL_test.csv")));
        for (extra, want) in [
            ("captions = 'c.csv'\nclips = { train = 't.csv' }", "both `captions` and `clips`"),
            ("clips = {}", "names no list"),
            ("clips = { train = 't.csv' }\ntest_list = 'x.txt'", "`test_list`"),
            ("clips = { train = 't.csv' }\n[plan]\ntest_fraction = 0.1", "test_fraction has no effect"),
            ("", "needs `captions`"),
        ] {
            let e = load_str(&format!("[inputs]\nvideos_dir = 'v'\n{extra}\n")).unwrap_err();
            assert!(e.to_string().contains(want), "{extra}: {e}");
        }
    }

    #[test]
    fn a_licence_is_a_hub_id() {
        let load = |l: &str| load_str(&format!("[inputs]\nvideos_dir = 'v'\ncaptions = 'c.csv'\n[output]\n{l}\n"));
        assert!(load("license = 'cc-by-nc-4.0'").is_ok());
        let e = load("license = 'CC BY-NC 4.0'").unwrap_err().to_string();
        assert!(e.contains("not a Hub licence id") && e.contains("\"cc-by-nc-4.0\""), "{e}");
        assert!(load("license = 'other'").unwrap_err().to_string().contains("license_name"));
        assert!(load("license = 'other'\nlicense_name = 'ego4d'").is_ok());
    }

    #[test]
    fn needs_a_video_source() {
        let e = load_str("[inputs]\ncaptions = 'c.csv'\n").unwrap_err();
        assert!(e.to_string().contains("videos_dir"), "{e}");
    }
}
