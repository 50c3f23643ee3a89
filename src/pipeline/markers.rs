//! Annotate shards' completion markers (`annotate/{I}-of-{N}.json`, written last by a shard) and what
//! `write` checks before it trusts them: every shard of the run has its marker, and each marker was made
//! for the plan `write` sees now. A marker records a fingerprint of its videos' planned timestamps and
//! cache keys (video files, models, settings); captions, videos or models that changed since make it stale,
//! and `write` names the shards to re-run instead of silently dropping their videos.

use super::executor::CachedStages;
use super::BuildError;
use crate::cache::stage::unit_keys;
use crate::cache::WorkDir;
use crate::config::LoadedConfig;
use crate::dataset::WriteError;
use crate::plan::Plan;
use crate::report::Problem;
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, BTreeSet};

/// What an annotate shard leaves in the work directory when it completes.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
pub struct AnnotateMarker {
    pub shard: usize,
    pub of: usize,
    /// The fingerprint of the plan the shard was run for ([`fingerprint`]).
    pub plan: String,
    pub problems: Vec<Problem>,
}

/// The videos (plan indices) of shard `shard` of `of`: plan order, index mod `of`.
pub fn shard_videos(videos: usize, shard: usize, of: usize) -> Vec<usize> {
    (0..videos).filter(|i| i % of == shard).collect()
}

/// A fingerprint of everything a shard's results depend on: each video's planned timestamps and its
/// units' key of every cached stage (the videos read from the plan one at a time).
pub fn fingerprint(cfg: &LoadedConfig, plan: &Plan, videos: &[usize], stages: &CachedStages) -> Result<String, BuildError> {
    let list = stages.list();
    let mut h = Sha256::new();
    for &i in videos {
        let vp = &plan.video(i)?;
        h.update(vp.entry.uid.as_bytes());
        for t in crate::plan::units::planned_times(vp) {
            h.update(t.to_bits().to_le_bytes());
        }
        // A video that cannot be read is not in the plan (its verdict is the plan's, one for every
        // command): no error text reaches the fingerprint.
        for key in unit_keys(&list, cfg, vp).iter().flat_map(|u| u.keys()) {
            h.update(key.as_bytes());
        }
        h.update(b"\n");
    }
    Ok(hex::encode(h.finalize()))
}

fn read_markers(work: &WorkDir) -> Vec<AnnotateMarker> {
    let dir = work.file(crate::cache::MARKERS_DIR);
    let mut v: Vec<AnnotateMarker> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| crate::util::fs::read_bounded(&e.path(), crate::util::fs::RECORD_MAX).ok())
        .filter_map(|b| serde_json::from_slice(&b).ok())
        .collect();
    v.sort_by_key(|m| (m.of, m.shard));
    v
}

/// The markers of a run of `of` shards (`--of`, else the largest run found); every shard must have one.
pub fn completed(work: &WorkDir, of: Option<usize>) -> Result<(usize, Vec<AnnotateMarker>), BuildError> {
    let markers = read_markers(work);
    let Some(of) = of.or_else(|| markers.iter().map(|m| m.of).max()).filter(|_| !markers.is_empty()) else {
        return Err(BuildError::NoMarkers { of });
    };
    let markers: Vec<AnnotateMarker> = markers.into_iter().filter(|m| m.of == of).collect();
    let done: BTreeSet<usize> = markers.iter().map(|m| m.shard).collect();
    let missing: Vec<usize> = (0..of).filter(|i| !done.contains(i)).collect();
    if !missing.is_empty() {
        return Err(BuildError::ShardsMissing { missing, of });
    }
    Ok((of, markers))
}

/// Refuses markers made for another plan; else the shards' problems, by subject.
pub fn verify(
    markers: Vec<AnnotateMarker>,
    of: usize,
    cfg: &LoadedConfig,
    plan: &Plan,
    stages: &CachedStages,
) -> Result<BTreeMap<String, Problem>, BuildError> {
    let mut stale = Vec::new();
    for m in &markers {
        if m.plan != fingerprint(cfg, plan, &shard_videos(plan.videos.len(), m.shard, of), stages)? {
            stale.push(m.shard);
        }
    }
    if !stale.is_empty() {
        return Err(BuildError::ShardsStale { stale, of });
    }
    Ok(markers.into_iter().flat_map(|m| m.problems).map(|p| (p.subject.clone(), p)).collect())
}

/// Writes a shard's marker (the last thing the shard does).
pub fn write(work: &WorkDir, marker: &AnnotateMarker) -> Result<(), BuildError> {
    let p = work.file(&format!("{}/{}-of-{}.json", crate::cache::MARKERS_DIR, marker.shard, marker.of));
    crate::util::atomic::write_file(&p, &serde_json::to_vec_pretty(marker).expect("marker serialises"))
        .map_err(|source| BuildError::Write(WriteError::Io { path: p, source }))
}
