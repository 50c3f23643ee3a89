//! egohafl: builds the EgoHaFL dataset (egocentric 3-second clips with a caption and per-frame hands).
//!
//! Data flows one way through small stages, each a function of typed inputs to typed outputs with its
//! own counters (see `docs/design.md`):
//!
//! [`inputs`] (manifest, captions, intrinsics) -> [`plan`] (clips, timestamps, split, K) ->
//! [`decode`] (FFmpeg frames at the annotation size) -> [`detect`] / [`track`] (MediaPipe Hands,
//! tracked per unit) -> [`reconstruct`] (HaMeR crops, their batches and the model) -> [`place`] (a
//! video's picked frames, `camera_t` under each clip's K, the filters, rows) -> [`dataset`] (Parquet
//! shards + dataset card). [`stage`] names them and holds their contract ([`stage::Stage`]: what one call
//! takes, gives and counts; [`stage::Cached`]: a cached stage's entries); [`cache::CachedStage`] is a
//! cached stage's key and freshness, implemented by detect ([`track`]) and [`reconstruct`];
//! [`pipeline`] is the local executor that lists them once and drives them ([`pipeline::drive`]) into
//! one [`report::StageReport`].
//!
//! Only `main.rs` uses `anyhow`; every boundary here has its own `thiserror` enum.

// The stage contract, the config that builds the stages, and what they report.
pub mod config;
pub mod report;
pub mod stage;

// The stages, in pipeline order.
pub mod inputs;
pub mod plan;
pub mod decode;
pub mod detect;
pub mod track;
pub mod reconstruct;
pub mod place;
pub mod dataset;

// Running them: the executor, its stage cache, the ONNX Runtime they infer with, and the benchmarks.
pub mod pipeline;
pub mod cache;
pub mod runtime;
pub mod bench;

// Working with a built dataset: publishing, exporting, drawing and comparing.
pub mod publish;

pub mod util;

// What the process sets before any thread starts (`main` calls it first).
pub mod startup;

/// The code version recorded in every output's provenance.
pub const CODE_VERSION: &str = env!("CARGO_PKG_VERSION");
