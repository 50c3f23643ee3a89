//! What a build tells its operator: typed per-stage counters (kept, dropped by reason, seconds) and
//! the list of problems met (bad rows, broken videos, dropped clips), each naming what it is about
//! and what to do. Problems are data, never panics: one broken input is counted and skipped.

use crate::stage::StageName;
pub use crate::stage::{Reason, StageCounters};
use serde::Serialize;
use std::collections::BTreeMap;

/// Some clips: how many, and the first uids (in the order they were counted, uid order where the
/// counting walks uids) - what `compare` and `status` name of each kind of difference.
#[derive(Debug, Default, Clone, PartialEq, Serialize)]
pub struct Clips {
    pub clips: u64,
    pub uids: Vec<String>,
}

impl Clips {
    /// Counts one clip, naming it while fewer than `listed` are named.
    pub fn add(&mut self, uid: &str, listed: usize) {
        self.clips += 1;
        if self.uids.len() < listed {
            self.uids.push(uid.to_owned());
        }
    }

    /// The named uids as a person reads them: `a, b, c ...` when more were counted than named.
    pub fn named(&self) -> String {
        uid_list(self.clips, &self.uids)
    }
}

/// A list of uids as a person reads it: `a, b, c ...` when there are more than listed (`n` in all).
pub fn uid_list(n: u64, uids: &[String]) -> String {
    let more = if n as usize > uids.len() { " ..." } else { "" };
    format!("{}{more}", uids.join(", "))
}

/// `n` things, in the plural where it is not one: `1 video`, `2 videos`.
pub fn count(n: impl Into<u64>, what: &str) -> String {
    let n = n.into();
    format!("{n} {what}{}", if n == 1 { "" } else { "s" })
}

/// The first five names, and how many more: `a, b, c, d, e and 7 more`.
pub fn first_few(names: &[String]) -> String {
    let first: Vec<&str> = names.iter().take(5).map(String::as_str).collect();
    let more = if names.len() > 5 { format!(" and {} more", names.len() - 5) } else { String::new() };
    format!("{}{more}", first.join(", "))
}

/// One reported problem: which stage met it, about what (a file and row, a video, a clip), and why.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Problem {
    /// Serialised by its stable name (`inputs`, `decode`, ...), as before.
    pub stage: crate::stage::StageName,
    pub reason: Reason,
    /// What it is about: `captions.csv:12`, `video bikes`, `clip bikes_6`.
    pub subject: String,
    pub message: String,
    /// Clips lost because of it.
    pub clips: u64,
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "[{}] {}: {} ({})", self.stage, self.subject, self.message, self.reason.as_str())
    }
}

/// Every stage's counters of one run, keyed (so ordered and serialised) by [`StageName`]: the summary
/// table and `last_build.json` (`{"inputs": {...}, "plan": {...}, ...}`) both come from it, in
/// [`StageName::ALL`] order. A stage that did not run (place in `off` mode) has no entry.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
#[serde(transparent)]
pub struct StageReport(BTreeMap<StageName, StageCounters>);

impl StageReport {
    /// Records a stage's counters (replacing any earlier ones).
    pub fn insert(&mut self, stage: StageName, counters: StageCounters) {
        debug_assert_eq!(counters.unit, stage.unit(), "{stage} counts in its own unit");
        self.0.insert(stage, counters);
    }
    /// Records every stage of another report (a part of the run that drove its own stages).
    pub fn append(&mut self, other: StageReport) {
        self.0.extend(other.0);
    }
    pub fn get(&self, stage: StageName) -> Option<&StageCounters> {
        self.0.get(&stage)
    }
    /// The stages that ran, in pipeline order.
    pub fn iter(&self) -> impl Iterator<Item = (StageName, &StageCounters)> {
        StageName::ALL.into_iter().filter_map(|s| self.0.get(&s).map(|c| (s, c)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_report_runs_in_pipeline_order_and_serialises_by_name() {
        let mut r = StageReport::default();
        for s in StageName::ALL.into_iter().rev() {
            r.insert(s, StageCounters { kept: s as u64, ..StageCounters::of(s) });
        }
        let order: Vec<StageName> = r.iter().map(|(s, _)| s).collect();
        assert_eq!(order, StageName::ALL);
        let j = serde_json::to_value(&r).unwrap();
        assert_eq!(j["reconstruct"]["kept"], StageName::Reconstruct as u64);
        assert_eq!(j["reconstruct"]["unit"], "crops");
        let keys: Vec<&String> = j.as_object().unwrap().keys().collect();
        assert_eq!(keys.len(), StageName::ALL.len());
    }
}
