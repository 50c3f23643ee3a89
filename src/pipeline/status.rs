//! `egohafl status` and `egohafl gc`: what the stage cache holds for a config. Both loop over the
//! executor's list of cached stages ([`CachedStages`]) and never name one: status gives, per video and
//! cached stage, the verdict of [`crate::cache::stage::judge_video`] (fresh, or why it would re-run: a
//! key part that changed, that it never ran, an entry that does not load, how many hands of new caption
//! rows would be reconstructed with no detector run), each stage judging its own entries from their
//! records (a few hundred bytes an entry) and loading one only where the record cannot tell and with
//! `--verify`; place and write always re-run from the cache. An entry damaged in place at its
//! recorded size reads as fresh until `--verify` (or the build) loads it. Status creates and writes
//! nothing. gc removes the entries no unit of the config's videos has a key for (its keep-set is
//! those keys, made by the same loop, and the keys the index names for each listed video that cannot
//! be read now); it reads no entry. Status also tells the dataset's own freshness
//! ([`super::freshness`]): the caption rows added, changed and removed since the last build and the
//! shards a build would rewrite.

use super::executor::CachedStages;
use super::{plan_build, BuildError};
use crate::cache::stage::{judge_video, unit_keys, JudgeVideo};
use crate::cache::{IndexEntry, WorkDir};
use crate::config::LoadedConfig;
use crate::stage::StageName;
use std::collections::BTreeSet;
use std::path::Path;

pub use crate::cache::stage::{Why, WhyCode};

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StageStatus {
    pub video: String,
    pub stage: StageName,
    pub fresh: bool,
    /// Why it would re-run (empty when fresh).
    pub why: Vec<Why>,
}

impl StageStatus {
    /// The reasons in one sentence.
    pub fn sentence(&self) -> String {
        self.why.iter().map(|w| w.text.as_str()).collect::<Vec<_>>().join("; ")
    }
}

#[derive(Debug, Default)]
pub struct StatusReport {
    /// Whether any build used the work directory.
    pub built: bool,
    pub entries: Vec<StageStatus>,
    /// Keys the config refers to (for gc).
    pub keys: BTreeSet<String>,
    /// With `verify`: the videos whose whole file is not the one their cache was built from.
    pub changed: Vec<String>,
    /// Their cache entries (what `build --verify` removes).
    pub changed_keys: Vec<(StageName, String)>,
    /// With `verify`: videos with no whole-file sha256 recorded (tracked by an older egohafl, or never).
    pub unverified: usize,
    /// What status read of the cache: records (and the per-video index) and the entries it loaded.
    pub reads: crate::cache::CacheReads,
    /// The dataset's own freshness: the caption rows changed since the last build, the shards they touch.
    pub dataset: super::freshness::Freshness,
    /// The videos the config lists that cannot be read now (missing, unreadable): not judged (their
    /// keys need the file), and their cache entries are kept (`gc`).
    pub unreadable: Vec<String>,
    /// Bytes of model files status hashed (none where their hashes are remembered: `models.json`).
    pub models_hashed_bytes: u64,
}

impl StatusReport {
    /// What `status --json` prints: every video's verdict per cached stage (each reason a code and a
    /// sentence), the counts per stage, what `--verify` found and what status read.
    pub fn to_json(&self, work_dir: &Path, verify: bool) -> serde_json::Value {
        let stages: serde_json::Map<String, serde_json::Value> = StageName::CACHED
            .iter()
            .filter(|&&s| self.fresh(s) + self.stale(s) > 0)
            .map(|&s| (s.as_str().to_owned(), serde_json::json!({ "fresh": self.fresh(s), "rerun": self.stale(s) })))
            .collect();
        serde_json::json!({
            "work_dir": work_dir,
            "built": self.built,
            "stages": stages,
            "videos": self.entries,
            "verified": verify.then(|| serde_json::json!({ "changed": self.changed, "unverified": self.unverified })),
            "cache_read": { "bytes": self.reads.bytes, "records": self.reads.records, "entries": self.reads.entries, "keys": self.keys.len() },
            "dataset": self.dataset,
            "unreadable": self.unreadable,
            "models_hashed_bytes": self.models_hashed_bytes,
        })
    }

    /// The report as a person reads it (`all`: every video, not only those that would re-run).
    pub fn render(&self, work_dir: &Path, all: bool, verify: bool) -> String {
        use crate::report::{count, first_few};
        let mut s = String::new();
        if verify {
            s += &format!(
                "verified: {} video(s) changed unseen, {} without a whole-file record to compare\n",
                self.changed.len(),
                self.unverified
            );
        }
        if !self.built {
            s += &format!("no build has used {} yet: every stage would run\n", work_dir.display());
        }
        for stage in StageName::CACHED {
            let (f, r) = (self.fresh(stage), self.stale(stage));
            if f + r > 0 {
                s += &format!("{stage}: {f} video(s) fresh, {r} would re-run\n");
            }
        }
        for e in self.entries.iter().filter(|e| all || !e.fresh) {
            let why = if e.fresh { String::new() } else { format!(" ({})", e.sentence()) };
            s += &format!("  {:<11} {:<7} {}{why}\n", e.stage, if e.fresh { "fresh" } else { "re-run" }, e.video);
        }
        if !self.unreadable.is_empty() {
            s += &format!(
                "{} cannot be read now ({}): not judged; their cache entries are kept (`gc` keeps them too)\n",
                count(self.unreadable.len() as u64, "video"),
                first_few(&self.unreadable)
            );
        }
        s += "place, write: re-run from the cache on every build (cheap)\n";
        s += &super::freshness::render(&self.dataset);
        s
    }

    pub fn fresh(&self, stage: StageName) -> usize {
        self.entries.iter().filter(|e| e.stage == stage && e.fresh).count()
    }
    pub fn stale(&self, stage: StageName) -> usize {
        self.entries.iter().filter(|e| e.stage == stage && !e.fresh).count()
    }
}

/// Why a video's cached results are of another file, when `verify` and its whole file's sha256 is not the
/// one recorded when it was tracked under the same identity (size, mtime and sampled ranges).
fn content_changed(index: &IndexEntry, vp: &crate::plan::VideoPlan) -> Option<Why> {
    let rec = index.content.as_ref()?;
    if rec.identity != vp.identity {
        return None; // a changed identity already changes the keys
    }
    match crate::util::hash::file_sha256(&vp.entry.path) {
        Ok(sha) if sha == rec.sha256 => None,
        Ok(_) => Some(Why::new(WhyCode::ContentChanged, "changed: video content (the whole file's sha256 is not the one it was tracked with, though its size, mtime and sampled ranges are): `egohafl build --verify` re-runs it")),
        Err(e) => Some(Why::new(WhyCode::Unverifiable, format!("its file cannot be read to verify: {e}"))),
    }
}

pub fn status(cfg: &LoadedConfig, output: &Path) -> Result<StatusReport, BuildError> {
    status_of(cfg, output, false)
}

/// `status`, with every video's whole file hashed and compared with the build's record when `verify`.
pub fn status_of(cfg: &LoadedConfig, output: &Path, verify: bool) -> Result<StatusReport, BuildError> {
    let work = WorkDir::open_readonly(&cfg.work_dir(output));
    let (_, plan) = plan_build(cfg, &work.file_memo(verify))?;
    // Read only: status writes nothing; `--verify` hashes every model file again.
    let memo = crate::runtime::ModelMemo::open(&work.file(crate::runtime::MODEL_MEMO), verify);
    let stages = CachedStages::of_config(cfg, &memo)?;
    let list = stages.list();
    let mut rep = StatusReport { built: work.exists(), unreadable: plan.unreadable.clone(), ..Default::default() };
    let with = JudgeVideo { work: &work, cfg, verify };
    let before = crate::cache::cache_reads();
    for i in 0..plan.videos.len() {
        let vp = &plan.video(i)?;
        let units = unit_keys(&list, cfg, vp);
        let index = work.index(&vp.entry.uid);
        let mut first = None;
        if verify {
            match content_changed(&index, vp) {
                Some(why) => {
                    first = Some(why);
                    rep.changed.push(vp.entry.uid.clone());
                    rep.changed_keys.extend(units.iter().flat_map(|u| u.entries.iter().map(|e| (e.stage, e.key.clone()))));
                }
                None if index.content.is_none() && work.exists() => rep.unverified += 1,
                None => {}
            }
        }
        rep.keys.extend(units.iter().flat_map(|u| u.keys().map(str::to_owned)));
        for (stage, why) in judge_video(&list, &with, vp, &index, &units, first) {
            rep.entries.push(StageStatus { video: vp.entry.uid.clone(), stage, fresh: why.is_empty(), why });
        }
    }
    let after = crate::cache::cache_reads();
    rep.reads = crate::cache::CacheReads {
        bytes: after.bytes - before.bytes,
        records: after.records - before.records,
        entries: after.entries - before.entries,
    };
    rep.models_hashed_bytes = crate::runtime::model_bytes_hashed();
    let record = work.file(super::freshness::RECORD);
    rep.dataset = super::freshness::compare(&record, &plan, cfg.config.write.rows_per_shard)
        .map_err(|source| BuildError::Freshness { path: record, source })?;
    Ok(rep)
}

/// Every cache key the config's videos refer to (their units' track and reconstruct keys), computed
/// from the inputs and the models; no entry is read. Also the videos whose keys cannot be made now
/// (missing, or unreadable: the plan drops them, or their identity cannot be read).
pub fn config_keys(
    cfg: &LoadedConfig,
    files: &crate::util::fileid::FileMemo,
    memo: &crate::runtime::ModelMemo,
) -> Result<(BTreeSet<String>, Vec<String>), BuildError> {
    let (_, plan) = plan_build(cfg, files)?;
    let stages = CachedStages::of_config(cfg, memo)?;
    let list = stages.list();
    let mut keys = BTreeSet::new();
    for i in 0..plan.videos.len() {
        keys.extend(unit_keys(&list, cfg, &plan.video(i)?).iter().flat_map(|u| u.keys().map(str::to_owned)));
    }
    Ok((keys, plan.unreadable))
}

/// What gc did (or, with `dry_run`, would do).
#[derive(Debug, Default)]
pub struct GcReport {
    pub removed: u64,
    pub bytes: u64,
    /// Other configs whose last run's entries in this work directory were kept.
    pub kept_for: Vec<String>,
    /// Videos the config lists that cannot be read now (missing, unreadable), whose entries were kept,
    /// and how many entries those are.
    pub unreadable: Vec<String>,
    pub unreadable_entries: u64,
    /// Of those, the videos whose entries cannot be told apart (stored by an egohafl before the index
    /// named its keys): gc then removed nothing at all.
    pub unknown: Vec<String>,
}

impl GcReport {
    /// What gc did, as a person reads it (`dry_run`: what it would do).
    pub fn render(&self, dry_run: bool) -> String {
        use crate::report::{count, first_few};
        if !self.unknown.is_empty() {
            return format!(
                "{} cannot be read now, and the cache does not say which entries are theirs (an earlier egohafl stored them): nothing removed; make them readable and build once, or pass --forget-unreadable\n  {}\n",
                count(self.unknown.len() as u64, "video"),
                first_few(&self.unknown)
            );
        }
        let mut s = String::new();
        if !self.unreadable.is_empty() {
            s += &format!(
                "{} not readable now ({}): their {} entries are kept; `gc --forget-unreadable` removes them\n",
                count(self.unreadable.len() as u64, "video"),
                first_few(&self.unreadable),
                self.unreadable_entries
            );
        }
        let (n, bytes) = (self.removed, self.bytes);
        s += &match dry_run {
            true => format!("would remove {n} cache entries ({bytes} bytes); nothing removed\n"),
            false => format!("removed {n} cache entries ({bytes} bytes)\n"),
        };
        if !self.kept_for.is_empty() {
            s += &format!("kept the entries the last runs of these configs on the same work directory use: {}\n", self.kept_for.join(", "));
        }
        s
    }
}

/// Removes cache entries neither the config nor the last run of another config sharing the work
/// directory refers to (with `dry_run`, only counts them); `None` (and nothing created) where no build
/// ran. The entries of a video the config lists but cannot read now (an unmounted disk, a permissions
/// change) are kept, from the keys its index names, unless `forget_unreadable`: they cost hours to make
/// again, and the video may be back tomorrow. Where a video's index names no keys, nothing is removed.
pub fn gc(cfg: &LoadedConfig, output: &Path, dry_run: bool, forget_unreadable: bool) -> Result<Option<GcReport>, BuildError> {
    let read = WorkDir::open_readonly(&cfg.work_dir(output));
    if !read.exists() {
        return Ok(None);
    }
    let (mut keep, kept_for) = read.other_configs(&super::config_id(cfg));
    let (mine, unreadable) =
        config_keys(cfg, &read.file_memo(false), &crate::runtime::ModelMemo::open(&read.file(crate::runtime::MODEL_MEMO), false))?;
    keep.extend(mine);
    let mut rep = GcReport { kept_for, ..Default::default() };
    if !forget_unreadable {
        for v in &unreadable {
            match read.index(v).kept_keys() {
                Some(k) => {
                    rep.unreadable_entries += k.len() as u64;
                    keep.extend(k);
                }
                None => rep.unknown.push(v.clone()),
            }
        }
        rep.unreadable = unreadable;
        if !rep.unknown.is_empty() {
            return Ok(Some(rep));
        }
    }
    let (removed, bytes) = read.gc(&keep, true)?;
    // Nothing to remove: done without the lock, so gc works on a read-only output.
    if dry_run || removed == 0 {
        return Ok(Some(GcReport { removed, bytes, ..rep }));
    }
    // No task writes while gc holds the work directory alone; one that finished since the keys above
    // were read has noted its keys by now.
    let work = WorkDir::open_alone(&cfg.work_dir(output))?;
    keep.extend(work.other_configs(&super::config_id(cfg)).0);
    let (removed, bytes) = work.gc(&keep, false)?;
    work.remove_abandoned_temps()?;
    Ok(Some(GcReport { removed, bytes, ..rep }))
}

/// `build --verify`'s first step: hashes every video's whole file and removes the cache entries of those
/// whose content is not the one they were tracked from, so the build computes them again. Returns them.
pub fn forget_changed(cfg: &LoadedConfig, output: &Path) -> Result<Vec<String>, BuildError> {
    let rep = status_of(cfg, output, true)?;
    if rep.changed.is_empty() {
        return Ok(Vec::new());
    }
    let work = WorkDir::open(&cfg.work_dir(output))?;
    for (stage, key) in &rep.changed_keys {
        work.forget(*stage, key)?;
    }
    Ok(rep.changed)
}
