//! Failpoints for the fault tests: named points where a process can be stopped dead (as a SIGKILL
//! would) or paused so a test can act there. `EGOHAFL_FAILPOINT=name:abort` aborts at `name`;
//! `name:pause=FILE` writes FILE and waits (up to two minutes) until the test removes it. Unset, a
//! failpoint costs one environment read.

use crate::stage::StageName;
use std::time::{Duration, Instant};

/// The named points (their names are what `EGOHAFL_FAILPOINT` gives before the `:`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Point {
    /// A worker is about to decode a tracking unit.
    Decode,
    /// A batch of crops is about to go through the reconstructor.
    Inference,
    /// The build is about to write the dataset.
    Write,
    /// A shard is about to be renamed over the old one.
    Rename,
    /// An export is about to be swapped in for the previous one.
    ExportSwap,
    /// A model (the hand detector's, HaMeR) is about to be loaded: `write` must never get here.
    ModelLoad,
    /// A video's tracks are stored and its whole-file sha256 is about to be recorded.
    Content,
    /// `last_run.json` is written under its temporary name and about to be renamed into place.
    LastRun,
}

impl Point {
    /// The points at a stage's start are named after the stage.
    pub fn as_str(self) -> &'static str {
        match self {
            Point::Decode => StageName::Decode.as_str(),
            Point::Inference => "inference",
            Point::Write => StageName::Write.as_str(),
            Point::Rename => "rename",
            Point::ExportSwap => "export-swap",
            Point::ModelLoad => "model-load",
            Point::LastRun => "last-run",
            Point::Content => "content",
        }
    }
}

/// Acts on `spec` (`point:action`) if it names `at`.
pub fn act(spec: &str, at: Point) {
    let Some((point, action)) = spec.split_once(':') else { return };
    if point != at.as_str() {
        return;
    }
    match action {
        "abort" => std::process::abort(),
        a if a.starts_with("pause=") => {
            let marker = std::path::Path::new(&a["pause=".len()..]);
            let _ = std::fs::write(marker, std::process::id().to_string());
            let t = Instant::now();
            while marker.exists() && t.elapsed().as_secs() < 120 {
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        _ => {}
    }
}

/// The failpoint `at`, as set in the environment.
pub fn hit(at: Point) {
    if let Ok(spec) = std::env::var("EGOHAFL_FAILPOINT") {
        act(&spec, at);
    }
}
