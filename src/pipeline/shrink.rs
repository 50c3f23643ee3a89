//! Shrinking is never silent: a build records its clips per split and video (`clips.json` in the work
//! directory, written after the card), and the next build compares: a split or video with fewer clips
//! than before is named in a warning (a missing video, say, would otherwise shrink the dataset, and the
//! next upload would delete its rows on the Hub). `upload` refuses a shrink on the Hub separately
//! (`publish`).

use crate::cache::WorkDir;
use std::collections::BTreeMap;

/// Clips by split, then by video (the write stage's [`super::write::Rows`] counts them as they come).
pub type ClipCounts = BTreeMap<String, BTreeMap<String, u64>>;

/// The work directory file that keeps the last written build's [`ClipCounts`].
const FILE: &str = "clips.json";
/// Videos named in a shrink warning, at most (the rest are counted).
const NAMED: usize = 10;

pub fn load(work: &WorkDir) -> Option<ClipCounts> {
    serde_json::from_slice(&crate::util::fs::read_bounded(&work.file(FILE), crate::util::fs::RECORD_MAX).ok()?).ok()
}

pub fn store(work: &WorkDir, c: &ClipCounts) -> std::io::Result<()> {
    crate::util::atomic::write_file(&work.file(FILE), &serde_json::to_vec_pretty(c).expect("counts serialise"))
}

/// The warnings for `now` against `prev`: one per split that lost clips, naming the videos that did.
pub fn warnings(prev: &ClipCounts, now: &ClipCounts) -> Vec<String> {
    let mut out = Vec::new();
    for (split, before) in prev {
        let empty = BTreeMap::new();
        let after = now.get(split).unwrap_or(&empty);
        let (b, a): (u64, u64) = (before.values().sum(), after.values().sum());
        let lost: Vec<(&String, u64, u64)> =
            before.iter().map(|(v, n)| (v, *n, after.get(v).copied().unwrap_or(0))).filter(|(_, n, m)| m < n).collect();
        if lost.is_empty() {
            continue;
        }
        let mut named: Vec<String> = lost.iter().take(NAMED).map(|(v, n, m)| format!("{v} {n} -> {m}")).collect();
        if lost.len() > NAMED {
            named.push(format!("and {} more", lost.len() - NAMED));
        }
        let gone = if a == 0 { " (the split is gone)" } else { "" };
        out.push(format!(
            "split {split} has {a} clip{}, the previous build {b}{gone}: {} video(s) lost clips ({}); if videos are missing (see the problems), restore them and build again; `upload` will not publish the loss without --allow-shrink",
            if a == 1 { "" } else { "s" },
            lost.len(),
            named.join(", ")
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(rows: &[(&str, &str, u64)]) -> ClipCounts {
        let mut c = ClipCounts::new();
        for (s, v, n) in rows {
            c.entry(s.to_string()).or_default().insert(v.to_string(), *n);
        }
        c
    }

    #[test]
    fn lost_clips_are_named_by_split_and_video() {
        let prev = c(&[("train", "a", 3), ("train", "b", 2), ("test", "c", 1)]);
        assert!(warnings(&prev, &prev).is_empty());
        assert!(warnings(&prev, &c(&[("train", "a", 4), ("train", "b", 2), ("test", "c", 1)])).is_empty(), "growth is not a shrink");
        let w = warnings(&prev, &c(&[("train", "a", 3)]));
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(
            w[0].starts_with("split test has 0 clips, the previous build 1 (the split is gone): 1 video(s) lost clips (c 1 -> 0)"),
            "{w:?}"
        );
        assert!(w[1].contains("split train has 3 clips, the previous build 5: 1 video(s) lost clips (b 2 -> 0)"), "{w:?}");
    }
}
