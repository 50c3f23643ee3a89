//! The stage contract: every stage of the pipeline by name, the unit each stage's counters count, which
//! stages the work directory caches, [`Cached`] (the type of a cached stage's entries) and [`Stage`]
//! (what one call of a stage takes, gives and counts), with the counters and drop reasons it counts in.
//!
//! A stage is one module with one small contract (docs/design.md has the table); the executor
//! ([`crate::pipeline`]) drives every stage through [`Stage`] in [`StageName::ALL`] order and keeps one
//! [`StageCounters`] per stage. A cached stage also implements `cache::CachedStage` (its key, its
//! freshness) in its module, and is listed once in the executor's list of cached stages, which keys,
//! `status`, gc and the annotate markers loop over. Adding a stage means one variant here, one module
//! with its `Stage` impl (and `CachedStage`, if cached), and its line in the executor.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The stages, in pipeline order. Their names are stable: they appear in summaries, `last_build.json`
/// and `failures.jsonl`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StageName {
    Inputs,
    Plan,
    Decode,
    Detect,
    Reconstruct,
    Place,
    Write,
}

/// What a stage's `kept`, `cached` and `dropped` count.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Unit {
    #[default]
    Clips,
    Videos,
    Blocks,
    Crops,
    Hands,
    Shards,
}

/// The contract of a cached stage's entry type: which stage's cache (`cache/{STAGE}/`) holds it. The
/// work directory's `load` and `store` are typed by it, so an entry is always read as what its stage wrote.
pub trait Cached: Serialize + serde::de::DeserializeOwned {
    const STAGE: StageName;
    /// The names of the key parts that are a unit's own (its identity, the key of the entry it was
    /// made from): the rest is shared by every unit of a video, and compared to say why one re-runs.
    const OWN_PARTS: &'static [&'static str] = &[];
    /// The annotation frame size the entry was made at, kept in its record (a track's); `None` by default.
    fn frame_size(&self) -> Option<(u32, u32)> {
        None
    }
}

/// One stage's contract with the executor: which stage it is ([`Stage::NAME`], so its counters' unit
/// and its place in every report), what one call takes and gives, and what it counts. A stage counts
/// into the counters it is handed (kept, served from cache, dropped by [`crate::report::Reason`]) and
/// never records them itself; the driver ([`crate::pipeline::drive`]) makes them, times the calls and
/// files them under `NAME`. Nothing in a stage knows which executor runs it (local, one annotate shard
/// of a Slurm array) or how many threads there are.
///
/// A stage that runs once per unit (a tracking unit on a worker thread, a video in plan order) is
/// called once per unit; copies that ran on workers hand their counters back to be merged in unit
/// order, so the counts never depend on scheduling.
pub trait Stage {
    const NAME: StageName;
    /// Whether the driver adds each call's wall time to the stage's seconds (the default). `false` for
    /// a stage whose work is interleaved with another's and which so measures its own: the tracker
    /// decodes and detects in one pass over the frames; inference waits on a channel between batches.
    const TIMED_BY_DRIVER: bool = true;
    /// What one call takes, and what it gives (which may borrow from what it took).
    type Input<'i>;
    type Output<'i>;
    type Error;
    /// One call: counts into `counters`, which are in `NAME.unit()`.
    fn run<'i>(&mut self, input: Self::Input<'i>, counters: &mut StageCounters) -> Result<Self::Output<'i>, Self::Error>;
}

impl StageName {
    /// The stages whose results the work directory caches, in pipeline order.
    pub const CACHED: [StageName; 2] = [StageName::Detect, StageName::Reconstruct];

    pub const ALL: [StageName; 7] = [
        StageName::Inputs,
        StageName::Plan,
        StageName::Decode,
        StageName::Detect,
        StageName::Reconstruct,
        StageName::Place,
        StageName::Write,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            StageName::Inputs => "inputs",
            StageName::Plan => "plan",
            StageName::Decode => "decode",
            StageName::Detect => "detect",
            StageName::Reconstruct => "reconstruct",
            StageName::Place => "place",
            StageName::Write => "write",
        }
    }

    /// The unit of this stage's counters.
    pub fn unit(self) -> Unit {
        match self {
            StageName::Inputs | StageName::Plan | StageName::Decode => Unit::Clips,
            StageName::Detect => Unit::Blocks,
            StageName::Reconstruct => Unit::Crops,
            StageName::Place => Unit::Hands,
            StageName::Write => Unit::Shards,
        }
    }
}

impl Unit {
    pub fn as_str(self) -> &'static str {
        match self {
            Unit::Clips => "clips",
            Unit::Videos => "videos",
            Unit::Blocks => "blocks",
            Unit::Crops => "crops",
            Unit::Hands => "hands",
            Unit::Shards => "shards",
        }
    }
}

impl std::fmt::Display for StageName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.as_str())
    }
}

/// Why something was dropped; the names are stable (they appear in the card and `failures.jsonl`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reason {
    BadCaptionRow,
    DuplicateUid,
    UnknownVideo,
    BadIntrinsics,
    BadManifestRow,
    MissingVideo,
    UnreadableVideo,
    PastVideoEnd,
    FramesMissing,
    ModelError,
    /// A hand kept with its 3D rejected by the place stage's filters (counted by hand; the filter is named per hand).
    Hand3dRejected,
}

impl Reason {
    pub fn as_str(self) -> &'static str {
        match self {
            Reason::BadCaptionRow => "bad_caption_row",
            Reason::DuplicateUid => "duplicate_uid",
            Reason::UnknownVideo => "unknown_video",
            Reason::BadIntrinsics => "bad_intrinsics",
            Reason::BadManifestRow => "bad_manifest_row",
            Reason::MissingVideo => "missing_video",
            Reason::UnreadableVideo => "unreadable_video",
            Reason::PastVideoEnd => "past_video_end",
            Reason::FramesMissing => "frames_missing",
            Reason::ModelError => "model_error",
            Reason::Hand3dRejected => "hand_3d_rejected",
        }
    }
}

/// Counters of one stage, in the stage's [`Unit`].
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct StageCounters {
    pub unit: Unit,
    pub kept: u64,
    /// Units served from the stage cache instead of being computed.
    pub cached: u64,
    pub dropped: BTreeMap<Reason, u64>,
    pub seconds: f64,
}

impl StageCounters {
    /// Zeroed counters in `stage`'s unit.
    pub fn of(stage: StageName) -> Self {
        Self { unit: stage.unit(), ..Default::default() }
    }
    pub fn drop(&mut self, reason: Reason, n: u64) {
        *self.dropped.entry(reason).or_default() += n;
    }
    pub fn dropped_total(&self) -> u64 {
        self.dropped.values().sum()
    }
    pub fn merge(&mut self, other: &StageCounters) {
        self.kept += other.kept;
        self.cached += other.cached;
        for (r, n) in &other.dropped {
            self.drop(*r, *n);
        }
        self.seconds += other.seconds;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counters_merge_by_reason() {
        let mut a = StageCounters { kept: 2, ..Default::default() };
        a.drop(Reason::PastVideoEnd, 1);
        let mut b = StageCounters { kept: 3, ..Default::default() };
        b.drop(Reason::PastVideoEnd, 2);
        b.drop(Reason::FramesMissing, 1);
        a.merge(&b);
        assert_eq!(a.kept, 5);
        assert_eq!(a.dropped[&Reason::PastVideoEnd], 3);
        assert_eq!(a.dropped_total(), 4);
    }

    #[test]
    fn names_serialise_as_they_print_and_in_order() {
        for s in StageName::ALL {
            assert_eq!(serde_json::to_value(s).unwrap(), serde_json::Value::String(s.as_str().to_owned()));
        }
        assert!(StageName::ALL.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(StageName::Reconstruct.unit().as_str(), "crops");
    }

    #[test]
    fn index_files_name_stages_as_they_print() {
        // Index files name stages as they print.
        let m: std::collections::BTreeMap<StageName, u8> = [(StageName::Detect, 1)].into();
        assert_eq!(serde_json::to_string(&m).unwrap(), r#"{"detect":1}"#);
        assert_eq!(serde_json::from_str::<std::collections::BTreeMap<StageName, u8>>(r#"{"detect":1}"#).unwrap(), m);
    }
}
