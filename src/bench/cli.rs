//! The `egohafl bench` subcommands (clap derive) and their dispatch: each parses its options, resolves
//! its default inputs under the project root ([`super::bench_input`]) and runs one benchmark of this
//! module. The binary hands `egohafl bench ...` here.

use super::BenchError;
use crate::config::{LoadedConfig, TrackScope};
use clap::Subcommand;
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum BenchCmd {
    /// Decode+sample wall time against the `ffmpeg` CLI decoding and scaling the same frames.
    Decode {
        /// The build config (TOML; docs/format.md lists every key).
        config: PathBuf,
        /// Rounds (alternating; median and spread are reported).
        #[arg(long, default_value_t = 3)]
        repeat: usize,
    },
    /// Crops/s of the reconstruct stage against ONNX Runtime alone on the same batches.
    Infer {
        /// The build config (TOML; docs/format.md lists every key).
        config: PathBuf,
        /// Repeat the sample's crops this many times.
        #[arg(long, default_value_t = 20)]
        repeat: usize,
    },
    /// Pipeline overhead, peak RSS at 1x and 4x the videos, and 1 vs 2 threads, in one run.
    Scale {
        /// The build config (TOML; docs/format.md lists every key).
        config: PathBuf,
    },
    /// No-op and intrinsics-only rebuilds as a fraction of a full build.
    Incremental {
        /// The build config (TOML; docs/format.md lists every key).
        config: PathBuf,
        /// Worker threads (output does not depend on it).
        #[arg(long, default_value_t = super::default_threads())]
        threads: usize,
    },
    /// Per-frame detector cost of each tracking scope.
    Detect {
        /// The build config (TOML; docs/format.md lists every key).
        config: PathBuf,
        /// Scopes to measure (default: video, window, clip and sampled; `auto` picks video or window per video).
        #[arg(long, value_enum)]
        scope: Vec<TrackScope>,
    },
    /// Planning at release size: `egohafl plan` on a generated EgoHOD-shaped CSV, peak RSS and time.
    Plan {
        /// Caption rows (EgoHOD's release has about 4M).
        #[arg(long, default_value_t = 4_000_000)]
        rows: usize,
        /// Videos they spread over (hard links to the sample video).
        #[arg(long, default_value_t = 2000)]
        videos: usize,
        /// Where the generated inputs and the builds go.
        #[arg(long, default_value = "out/bench-plan")]
        work: PathBuf,
        /// The video every id links to.
        #[arg(long, default_value = ".cache/videos/WolfgangLanger_Pexels.mp4")]
        source: PathBuf,
    },
    /// Every command at release size: a dataset of SIZES clips (e.g. 50000,247000) built by egohafl
    /// from the two-handed input of `bench long`, then build, status, gc, write, preview, export (with
    /// and without --videos), compare, upload (loopback Hub) and plan as child processes: rows, wall,
    /// CPU and peak RSS per command, and their growth from the first size to the last.
    Release {
        /// Clip counts, smallest first.
        #[arg(long, value_delimiter = ',', default_value = "50000,247000")]
        sizes: Vec<usize>,
        /// 3-s clips per video (26: 247K clips are 9,600 videos, Ego4D's count).
        #[arg(long, default_value_t = 26)]
        clips_per_video: usize,
        /// Where the input, the datasets and the logs go (tens of GB at 247K clips: the exports).
        #[arg(long, default_value = "out/bench-release")]
        work: PathBuf,
        /// The clip `bench long` loops into the two-handed video.
        #[arg(long, default_value = ".cache/videos/WolfgangLanger_Pexels.mp4")]
        source: PathBuf,
        /// A HaMeR ONNX export (tests/models/hamer_mano.onnx will do).
        #[arg(long, default_value = "tests/models/hamer_mano.onnx")]
        model: PathBuf,
        /// A MANO `.npz` for the export's vertices (`python3 tests/mano_reference.py DIR 1` makes a synthetic one).
        #[arg(long)]
        mano: PathBuf,
        /// Worker threads (output does not depend on it).
        #[arg(long, default_value_t = super::default_threads())]
        threads: usize,
        /// The Python that runs the loopback Hub for the upload (tests/hub/loopback_hub.py).
        #[arg(long, default_value = "python3")]
        python: PathBuf,
        /// Commands to leave out: export, videos, compare, upload, edits (the re-annotation loop after the uploads).
        #[arg(long, value_delimiter = ',')]
        skip: Vec<String>,
    },
    /// Ego4D-shaped work made from the sample: a two-handed 1280x720 video looped to N minutes, each
    /// setting a child build, against the `video` scope.
    Long {
        /// Minutes of video.
        #[arg(long, default_value_t = 10.0)]
        minutes: f64,
        /// Captions covering ~6 % of the video (as EgoHaFL covers Ego4D) instead of every 3 s.
        #[arg(long)]
        sparse: bool,
        /// Settings: `video[:STRIDE[:BACKTRACK[:VIDEO_BLOCK]]]`, `window:PREROLL[:BLOCK[:STRIDE[:BACKTRACK]]]`,
        /// `auto:...` (seconds; STRIDE the palm stride in frames); the first is the reference.
        #[arg(long, value_delimiter = ',', default_value = "video,window:0,window:1,window:2,window:3")]
        settings: Vec<String>,
        /// A HaMeR ONNX export: hamer mode (else world-landmarks).
        #[arg(long)]
        model: Option<PathBuf>,
        /// Where the generated video and the builds go.
        #[arg(long, default_value = "out/bench-long")]
        work: PathBuf,
        /// The clip to loop.
        #[arg(long, default_value = ".cache/videos/WolfgangLanger_Pexels.mp4")]
        source: PathBuf,
        /// Worker threads (output does not depend on it); several (`1,2`): every setting runs at each,
        /// alternating, and the rounds table gives each one's speed-up over the first.
        #[arg(long, value_delimiter = ',', default_value = "1")]
        threads: Vec<usize>,
        /// Instead of builds: a 3-s caption every 0.5 s over the input and over each video of the
        /// sample, tracked in this process by `video` (one unit: the reference), `video` (its default
        /// blocks), `window` and `auto`; hands on every planned frame, overall and per block.
        #[arg(long)]
        sweep: bool,
        /// `--sweep`: the config whose videos are swept besides the generated input.
        #[arg(long, default_value = "manifests/sample.toml")]
        sample: PathBuf,
        /// A Python with mediapipe==0.10.21 (its own virtual environment): adds MediaPipe's own video
        /// mode on the same frames, one core (`docs/bench/mediapipe_video.py`).
        #[arg(long)]
        mediapipe: Option<PathBuf>,
        /// Alternating rounds of the MediaPipe comparison (median and spread are reported).
        #[arg(long, default_value_t = 3)]
        rounds: usize,
        /// Run the settings this many times, alternating (CPU per clip: median and spread; at
        /// `--threads 1` each build is pinned to one core).
        #[arg(long, default_value_t = 1)]
        cpu_rounds: usize,
    },
}

pub fn run(what: BenchCmd) -> Result<(), BenchError> {
    let load = |c: &PathBuf| LoadedConfig::load(c);
    match what {
        BenchCmd::Decode { config, repeat } => crate::bench::decode(&load(&config)?, repeat)?,
        BenchCmd::Infer { config, repeat } => crate::bench::infer(&load(&config)?, repeat)?,
        BenchCmd::Scale { config } => crate::bench::scale(&load(&config)?)?,
        BenchCmd::Incremental { config, threads } => crate::bench::incremental(&load(&config)?, threads)?,
        BenchCmd::Detect { config, scope } => {
            let scopes =
                if scope.is_empty() { vec![TrackScope::Video, TrackScope::Window, TrackScope::Clip, TrackScope::Sampled] } else { scope };
            crate::bench::detect(&load(&config)?, &scopes)?
        }
        BenchCmd::Plan { rows, videos, work, source } => {
            let source = crate::bench::bench_input(&source)?;
            crate::bench::plan::plan(&crate::bench::plan::PlanBenchOptions { rows, videos, work, source })?
        }
        BenchCmd::Release { sizes, clips_per_video, work, source, model, mano, threads, python, skip } => {
            let source = crate::bench::bench_input(&source)?;
            let model = crate::bench::bench_input(&model)?;
            let hub = crate::bench::bench_input(std::path::Path::new("tests/hub/loopback_hub.py")).ok().map(|s| (python, s));
            crate::bench::release::release(&crate::bench::release::ReleaseOptions {
                sizes,
                clips_per_video,
                work,
                source,
                model,
                mano,
                threads,
                hub,
                skip,
            })?
        }
        BenchCmd::Long { minutes, sparse, settings, model, work, source, threads, sweep, sample, mediapipe, rounds, cpu_rounds } => {
            let settings = settings.iter().map(|s| crate::bench::setting::Setting::parse(s)).collect::<Result<Vec<_>, _>>()?;
            let source = crate::bench::bench_input(&source)?;
            if threads.is_empty() || threads.contains(&0) {
                return Err(BenchError::Setup("--threads: give one or more thread counts of at least 1 (e.g. `--threads 1,2`)".into()));
            }
            let options = crate::bench::setting::LongOptions {
                minutes,
                sparse,
                work,
                threads,
                model,
                settings,
                source,
                mediapipe,
                rounds,
                cpu_rounds,
            };
            if sweep {
                let cfg = LoadedConfig::load(&crate::bench::bench_input(&sample)?)?;
                crate::bench::sweep::sweep(&options, &crate::bench::sweep::config_videos(&cfg)?)?
            } else {
                crate::bench::long::long(&options)?
            }
        }
    }
    Ok(())
}
