//! stage: the cached-stage contract. A stage whose results the work directory caches, one entry per
//! tracking unit (detect's track, reconstruct's hands), implements [`CachedStage`] in its own module;
//! the executor lists the cached stages once, and everything that needs their keys or their freshness
//! loops over that list as [`AnyCachedStage`]s: the keys of a video's units ([`unit_keys`], which the
//! build, the annotate markers' fingerprint and gc's keep-set read) and what a unit needs
//! ([`plan_unit`], the one planner: the build acts on its verdicts and the entries it loaded, `status`
//! explains them, [`judge_video`]).
//!
//! Contract: a stage names the stage whose output it consumes ([`CachedStage::READS`]; `None`: it
//! reads the video) and is listed after it. Its key is its parts by name: those every unit of a video
//! shares ([`CachedStage::video_parts`]: the file's identity, the models, the settings) and the unit's
//! own ([`CachedStage::unit_parts`]: the unit, or the key of the stage it reads), so a stage added to
//! the list changes no other stage's key, and a stage re-runs only with the stage it reads. Its
//! verdict on a unit's entry ([`CachedStage::judge`]) is decided from the entry's record where the
//! record can tell, else (and whenever the entries are loaded: the build, `--verify`) by loading it;
//! a missing entry is explained from the video's index the same way for every stage ([`why_missing`]).

use super::{IndexEntry, Indexed, KeyParts, Loaded, WorkDir};
use crate::config::LoadedConfig;
use crate::plan::{TrackUnit, VideoPlan};
use crate::stage::{Cached, StageName};
use std::any::Any;
use std::collections::BTreeMap;

/// The key part that names a unit (a block of the video, the whole video): the index records, per
/// stage, the units stored, so `status` tells a new block from a gone entry.
pub const UNIT_PART: &str = "unit";
/// The key part that holds the video file's identity ([`super::video_identity`]).
pub const VIDEO_PART: &str = "video";

/// Why a stage would run again for a video, as a code (what scripts read: `status --json`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WhyCode {
    /// No build stored this stage for the video.
    NeverRan,
    /// A part of its key changed (`parts` names them: the video, a model, a setting).
    Changed,
    /// `--verify`: the whole file's sha256 is not the one it was tracked with.
    ContentChanged,
    /// `--verify`: the file cannot be read to hash it.
    Unverifiable,
    /// New caption rows reach a block (unit) of the video not tracked yet.
    NewBlock,
    /// The entry of a unit stored before is gone (removed, or its build was killed first).
    EntryGone,
    /// The entry is missing and the cache (of an egohafl before the unit records) cannot say which.
    EntryMissing,
    /// The entry is there but damaged, truncated, swapped or of another frame size.
    EntryDamaged,
    /// The stage it reads re-runs for the unit (reconstruct: its track), so it runs again with it.
    TrackReruns,
    /// The entry holds other items than the unit's targets need (reconstruct: caption rows changed in
    /// tracked blocks): they are computed again together, no upstream stage runs.
    NewRows,
}

/// One reason, as a code and a sentence.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Why {
    pub code: WhyCode,
    pub text: String,
    /// `changed`: the key parts that changed.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub parts: Vec<String>,
}

impl Why {
    pub fn new(code: WhyCode, text: impl Into<String>) -> Self {
        Why { code, text: text.into(), parts: Vec::new() }
    }
}

/// A stage's verdict on one unit's entry.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    Fresh,
    /// No entry under the key: why is read from the video's index ([`why_missing`]).
    Missing,
    /// There but unusable (damaged, truncated, swapped, of another frame size): why, in words.
    Damaged(String),
    /// There, but holding other items than the unit's targets need: all `items` are computed again
    /// together (so an incremental build equals a clean one), `new` of them not held.
    Redo {
        items: usize,
        new: usize,
    },
    /// The stage it reads could not give its input (its entry did not load): it runs again with it.
    InputReruns,
}

/// One unit's entry of one stage: its key and what the key is made of.
#[derive(Debug, Clone, PartialEq)]
pub struct UnitEntry {
    pub stage: StageName,
    pub key: String,
    pub parts: KeyParts,
}

/// A tracking unit with its entry of every cached stage, in the stages' order.
#[derive(Debug, Clone)]
pub struct UnitKeys {
    pub unit: TrackUnit,
    pub entries: Vec<UnitEntry>,
}

impl UnitKeys {
    /// The unit's entry of `stage` (`None` where that stage does not run in this mode).
    pub fn entry(&self, stage: StageName) -> Option<&UnitEntry> {
        self.entries.iter().find(|e| e.stage == stage)
    }
    /// The keys of every stage's entry (what gc keeps, what a marker's fingerprint hashes).
    pub fn keys(&self) -> impl Iterator<Item = &str> {
        self.entries.iter().map(|e| e.key.as_str())
    }
}

/// A stage whose results the work directory caches, one [`CachedStage::Entry`] per tracking unit.
/// Implemented by the stage in its own module; [`AnyCachedStage`] is how lists of them are iterated.
pub trait CachedStage: Sync {
    /// What one unit's entry holds; its [`Cached::STAGE`] is the stage's name and cache folder.
    type Entry: Cached + 'static;
    /// The stage whose entry this one consumes (reconstruct: detect's track), listed before it: this
    /// stage's key is built on that stage's key, and it re-runs when that stage does. `None`: it reads
    /// the video itself.
    const READS: Option<StageName>;
    /// The parts every unit's key of this video shares (the video file's identity, the models, the
    /// settings).
    fn video_parts(&self, cfg: &LoadedConfig, vp: &VideoPlan) -> KeyParts;
    /// One unit's parts: `video`'s with the unit's own ([`Cached::OWN_PARTS`]: the unit, or `input`,
    /// the unit's key of the stage it [`CachedStage::READS`]).
    fn unit_parts(&self, video: &KeyParts, cfg: &LoadedConfig, unit: &TrackUnit, input: Option<&str>) -> KeyParts;
    /// Refuses an entry that loads and verifies but is not of this video as it is now, saying why
    /// (a track of another frame size). Every entry that verifies is accepted by default.
    fn check(&self, _entry: &Self::Entry, _cfg: &LoadedConfig, _vp: &VideoPlan, _key: &str) -> Result<(), String> {
        Ok(())
    }
    /// The verdict on one unit's entry (`status`): from its record where that can tell, else (and with
    /// `--verify`) by loading it as the build does.
    fn judge(&self, cx: &mut Judge<'_>) -> Verdict;
    /// Why the unit re-runs when the stage it reads does.
    fn input_reruns(&self) -> Why {
        Why::new(WhyCode::TrackReruns, "the stage it reads re-runs, and it runs again with it")
    }
    /// Why, summed over a video's units, entries holding other items than their targets need re-run.
    fn redo(&self, items: usize, new: usize) -> Why {
        Why::new(WhyCode::NewRows, format!("{items} item(s) to compute again together ({new} new)"))
    }

    /// A unit's entry, loaded, verified and checked: what "fresh" means for the build, `write` and
    /// `status --verify` alike.
    fn load(&self, work: &WorkDir, key: &str, cfg: &LoadedConfig, vp: &VideoPlan) -> Loaded<Self::Entry> {
        match work.load::<Self::Entry>(key) {
            Loaded::Fresh(v) => match self.check(&v, cfg, vp, key) {
                Ok(()) => Loaded::Fresh(v),
                Err(why) => Loaded::Corrupt(why),
            },
            other => other,
        }
    }
}

/// A [`CachedStage`] with its entry type erased, so the executor's list holds them side by side.
pub trait AnyCachedStage: Sync {
    fn name(&self) -> StageName;
    /// [`CachedStage::READS`].
    fn reads(&self) -> Option<StageName>;
    /// The key parts that are the unit's own (left out when units of one video are compared).
    fn own_parts(&self) -> &'static [&'static str];
    fn video_parts(&self, cfg: &LoadedConfig, vp: &VideoPlan) -> KeyParts;
    fn unit_parts(&self, video: &KeyParts, cfg: &LoadedConfig, unit: &TrackUnit, input: Option<&str>) -> KeyParts;
    fn judge(&self, cx: &mut Judge<'_>) -> Verdict;
    fn input_reruns(&self) -> Why;
    fn redo(&self, items: usize, new: usize) -> Why;
}

impl<S: CachedStage> AnyCachedStage for S {
    fn name(&self) -> StageName {
        S::Entry::STAGE
    }
    fn reads(&self) -> Option<StageName> {
        S::READS
    }
    fn own_parts(&self) -> &'static [&'static str] {
        S::Entry::OWN_PARTS
    }
    fn video_parts(&self, cfg: &LoadedConfig, vp: &VideoPlan) -> KeyParts {
        CachedStage::video_parts(self, cfg, vp)
    }
    fn unit_parts(&self, video: &KeyParts, cfg: &LoadedConfig, unit: &TrackUnit, input: Option<&str>) -> KeyParts {
        CachedStage::unit_parts(self, video, cfg, unit, input)
    }
    fn judge(&self, cx: &mut Judge<'_>) -> Verdict {
        CachedStage::judge(self, cx)
    }
    fn input_reruns(&self) -> Why {
        CachedStage::input_reruns(self)
    }
    fn redo(&self, items: usize, new: usize) -> Why {
        CachedStage::redo(self, items, new)
    }
}

/// The units of a video with their keys, each stage's key built on the key of the stage it reads.
pub fn unit_keys(stages: &[&dyn AnyCachedStage], cfg: &LoadedConfig, vp: &VideoPlan) -> Vec<UnitKeys> {
    keys_of(stages, cfg, vp, crate::plan::units::units(vp, &cfg.config.detect))
}

/// Whether every stage of a list is listed after the stage it reads (what [`keys_of`] needs).
pub fn in_reading_order(stages: &[&dyn AnyCachedStage]) -> bool {
    stages.iter().enumerate().all(|(i, s)| s.reads().is_none_or(|r| stages[..i].iter().any(|e| e.name() == r)))
}

/// [`unit_keys`] for given units. Each stage is listed after the stage it reads ([`in_reading_order`]:
/// the executor's one list is, and a unit test says so).
pub fn keys_of(stages: &[&dyn AnyCachedStage], cfg: &LoadedConfig, vp: &VideoPlan, units: Vec<TrackUnit>) -> Vec<UnitKeys> {
    debug_assert!(in_reading_order(stages), "a cached stage listed before the stage it reads");
    let video: Vec<KeyParts> = stages.iter().map(|s| s.video_parts(cfg, vp)).collect();
    units
        .into_iter()
        .map(|unit| {
            let mut entries: Vec<UnitEntry> = Vec::with_capacity(stages.len());
            for (s, v) in stages.iter().zip(&video) {
                let input = s.reads().and_then(|r| entries.iter().find(|e| e.stage == r)).map(|e| e.key.as_str());
                let parts = s.unit_parts(v, cfg, &unit, input);
                entries.push(UnitEntry { stage: s.name(), key: parts.key(), parts });
            }
            UnitKeys { unit, entries }
        })
        .collect()
}

/// What a stage's [`CachedStage::judge`] sees of one unit: the work directory, the video, the unit's
/// keys and this stage's entry, and the entries the stages before it loaded (so each loads once).
pub struct Judge<'a> {
    pub work: &'a WorkDir,
    pub cfg: &'a LoadedConfig,
    pub vp: &'a VideoPlan,
    pub unit: &'a UnitKeys,
    pub entry: &'a UnitEntry,
    /// Load the entry (and [`Judge::keep`] it) rather than trust its record: the build, which uses
    /// the entries, and `--verify`.
    pub load: bool,
    loaded: &'a mut BTreeMap<StageName, Box<dyn Any>>,
}

impl Judge<'_> {
    /// What this stage's entry's record says (never reading the entry).
    pub fn indexed<T: Cached>(&self) -> Indexed {
        self.work.indexed::<T>(&self.entry.key)
    }
    /// Keeps an entry this stage loaded, for the stages after it.
    pub fn keep<T: Cached + 'static>(&mut self, value: T) {
        self.loaded.insert(T::STAGE, Box::new(value));
    }
    /// The unit's entry of the earlier stage `T` is of: the one it kept, else loaded now (`None` when
    /// it does not load).
    pub fn input<T: Cached + 'static>(&mut self) -> Option<&T> {
        if !self.loaded.contains_key(&T::STAGE) {
            let key = &self.unit.entry(T::STAGE)?.key;
            let v = self.work.load::<T>(key).into_fresh()?;
            self.loaded.insert(T::STAGE, Box::new(v));
        }
        self.loaded.get(&T::STAGE)?.downcast_ref::<T>()
    }
}

/// Why an entry that is missing would be computed again, from the parts last stored for the video
/// (its other units' keys differ only in their own parts) and the units stored under them.
pub fn why_missing(index: &IndexEntry, stage: StageName, own: &[&str], parts: &KeyParts) -> Why {
    let Some(old) = index.stages.get(&stage) else { return Why::new(WhyCode::NeverRan, "never ran") };
    let changed = parts.without(own).changed_from(&old.without(own));
    if !changed.is_empty() {
        return Why { code: WhyCode::Changed, text: format!("changed: {}", changed.join(", ")), parts: changed };
    }
    let stored = index.units.get(&stage).filter(|u| !u.is_empty());
    match (parts.0.get(UNIT_PART), stored) {
        (Some(u), Some(stored)) if !stored.contains(u) => {
            Why::new(WhyCode::NewBlock, format!("new caption rows reach a part of the video not tracked yet ({u})"))
        }
        (Some(_), None) => {
            Why::new(WhyCode::EntryMissing, "not tracked yet (new caption rows reach a new block), or its cache entry is gone")
        }
        _ => Why::new(WhyCode::EntryGone, "its cache entry is gone (removed, or its build was stopped before storing it): computed again"),
    }
}

/// What the planner sees of a video: the work directory, the config, the video, and whether entries
/// are loaded ([`Judge::load`]).
pub struct Planner<'a> {
    pub work: &'a WorkDir,
    pub cfg: &'a LoadedConfig,
    pub vp: &'a VideoPlan,
    pub load: bool,
}

/// What a unit needs, as [`plan_unit`] found it: each stage's verdict (list order) and the entries it
/// loaded.
pub struct UnitPlan {
    pub verdicts: Vec<(StageName, Verdict)>,
    loaded: BTreeMap<StageName, Box<dyn Any>>,
}

impl UnitPlan {
    /// The verdict on the unit's entry of `stage` (`None`: not a stage of the list).
    pub fn verdict(&self, stage: StageName) -> Option<&Verdict> {
        self.verdicts.iter().find(|(s, _)| *s == stage).map(|(_, v)| v)
    }
    /// The entry of `T`'s stage the planner loaded (a fresh one, or one that holds other items than
    /// the unit needs), taken out.
    pub fn take<T: Cached + 'static>(&mut self) -> Option<T> {
        self.loaded.remove(&T::STAGE)?.downcast::<T>().ok().map(|b| *b)
    }
    /// The entries that are there but unusable, in words (the build reports them, and computes them again).
    pub fn damaged(&self) -> Vec<String> {
        self.verdicts.iter().filter_map(|(_, v)| if let Verdict::Damaged(why) = v { Some(why.clone()) } else { None }).collect()
    }
}

/// The one planner: what each cached stage needs for one unit, which the build acts on and `status`
/// explains. Stages are judged in list order; a stage whose [`CachedStage::READS`] stage is not fresh
/// re-runs with it ([`Verdict::InputReruns`]; when loading, its entry is still loaded, for the build).
pub fn plan_unit(stages: &[&dyn AnyCachedStage], p: &Planner<'_>, unit: &UnitKeys) -> UnitPlan {
    let mut loaded = BTreeMap::new();
    let mut verdicts: Vec<(StageName, Verdict)> = Vec::with_capacity(stages.len());
    for (s, entry) in stages.iter().zip(&unit.entries) {
        let input_reruns = s.reads().is_some_and(|r| verdicts.iter().any(|(n, v)| *n == r && *v != Verdict::Fresh));
        let verdict = if input_reruns && !p.load {
            Verdict::InputReruns
        } else {
            let v = s.judge(&mut Judge { work: p.work, cfg: p.cfg, vp: p.vp, unit, entry, load: p.load, loaded: &mut loaded });
            if input_reruns {
                Verdict::InputReruns
            } else {
                v
            }
        };
        verdicts.push((s.name(), verdict));
    }
    UnitPlan { verdicts, loaded }
}

/// What [`judge_video`] judges a video's units with.
pub struct JudgeVideo<'a> {
    pub work: &'a WorkDir,
    pub cfg: &'a LoadedConfig,
    /// `--verify`: every entry loaded.
    pub verify: bool,
}

/// One video's reasons to re-run, per stage of `stages` (empty: fresh), from [`plan_unit`]'s verdicts
/// on each unit; `first` (what `--verify` found of the whole file) applies to every stage. `index` is
/// the video's index entry ([`WorkDir::index`]).
pub fn judge_video(
    stages: &[&dyn AnyCachedStage],
    with: &JudgeVideo<'_>,
    vp: &VideoPlan,
    index: &IndexEntry,
    units: &[UnitKeys],
    first: Option<Why>,
) -> Vec<(StageName, Vec<Why>)> {
    let planner = Planner { work: with.work, cfg: with.cfg, vp, load: with.verify };
    let mut whys: Vec<Vec<Why>> = stages.iter().map(|_| first.iter().cloned().collect()).collect();
    let mut redo = vec![(0, 0); stages.len()];
    for u in units {
        let plan = plan_unit(stages, &planner, u);
        for (i, ((s, entry), (_, verdict))) in stages.iter().zip(&u.entries).zip(plan.verdicts).enumerate() {
            match verdict {
                Verdict::Fresh => {}
                Verdict::Missing => whys[i].push(why_missing(index, s.name(), s.own_parts(), &entry.parts)),
                Verdict::Damaged(why) => whys[i].push(Why::new(WhyCode::EntryDamaged, why)),
                Verdict::Redo { items, new } => {
                    redo[i].0 += items;
                    redo[i].1 += new;
                }
                Verdict::InputReruns => whys[i].push(s.input_reruns()),
            }
        }
    }
    stages
        .iter()
        .zip(whys)
        .zip(redo)
        .map(|((s, mut w), (items, new))| {
            if items > 0 {
                w.push(s.redo(items, new));
            }
            w.dedup_by(|a, b| a.text == b.text);
            (s.name(), w)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::{Deserialize, Serialize};

    /// A test stage: each unit's entry is its targets' count, keyed by a "model" and the unit.
    #[derive(Serialize, Deserialize)]
    struct Count(usize);
    impl Cached for Count {
        const STAGE: StageName = StageName::Detect;
        const OWN_PARTS: &'static [&'static str] = &[UNIT_PART];
    }
    struct Counting(&'static str);
    impl CachedStage for Counting {
        type Entry = Count;
        const READS: Option<StageName> = None;
        fn video_parts(&self, _: &LoadedConfig, vp: &VideoPlan) -> KeyParts {
            KeyParts::default().with(VIDEO_PART, vp.entry.uid.as_str()).with("model", self.0)
        }
        fn unit_parts(&self, video: &KeyParts, _: &LoadedConfig, unit: &TrackUnit, _: Option<&str>) -> KeyParts {
            video.clone().with(UNIT_PART, format!("block {}", unit.index))
        }
        fn judge(&self, cx: &mut Judge<'_>) -> Verdict {
            match (cx.indexed::<Count>(), cx.load) {
                (Indexed::Present(_), false) => Verdict::Fresh,
                (Indexed::Missing, _) => Verdict::Missing,
                _ => match self.load(cx.work, &cx.entry.key, cx.cfg, cx.vp) {
                    Loaded::Fresh(c) if c.0 == cx.unit.unit.targets.len() => Verdict::Fresh,
                    Loaded::Fresh(c) => Verdict::Redo { items: cx.unit.unit.targets.len(), new: cx.unit.unit.targets.len() - c.0 },
                    Loaded::Corrupt(why) => Verdict::Damaged(why),
                    Loaded::Missing => Verdict::Missing,
                },
            }
        }
    }

    fn unit(index: u32, targets: usize) -> TrackUnit {
        let t0 = index as f64 * 5.0;
        TrackUnit {
            index,
            start: t0,
            keep_from: t0,
            end: t0 + 5.0,
            postroll: 0.0,
            targets: (0..targets).map(|k| t0 + 0.1 * k as f64).collect(),
            scope: crate::config::TrackScope::Window,
        }
    }

    #[test]
    fn status_and_gc_go_through_the_trait() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.toml");
        std::fs::write(&p, "[inputs]\nvideos_dir = 'v'\ncaptions = 'c.csv'\n").unwrap();
        let cfg = LoadedConfig::load(&p).unwrap();
        let vp = VideoPlan {
            entry: crate::inputs::VideoEntry { uid: "v1".into(), path: dir.path().join("v1.mp4"), fps: None, duration: None },
            info: crate::decode::VideoInfo { width: 64, height: 48, fps: 30.0, duration: 20.0, frames: None, codec: "h264".into() },
            identity: "v1's identity".into(),
            clips: Vec::new(),
        };
        let work = WorkDir::open(&dir.path().join("work")).unwrap();
        let stage = Counting("m1");
        let stages: [&dyn AnyCachedStage; 1] = [&stage];
        let judge = |units: &[UnitKeys], verify| {
            judge_video(&stages, &JudgeVideo { work: &work, cfg: &cfg, verify }, &vp, &work.index("v1"), units, None).remove(0)
        };
        let codes = |w: &[Why]| w.iter().map(|w| w.code).collect::<Vec<_>>();

        let built = keys_of(&stages, &cfg, &vp, vec![unit(0, 2), unit(1, 3)]);
        assert_eq!(judge(&built, false), (StageName::Detect, vec![Why::new(WhyCode::NeverRan, "never ran")]));
        for u in &built {
            let e = &u.entries[0];
            work.store(&e.key, &e.parts, "v1", &Count(u.unit.targets.len()), None).unwrap();
        }
        assert!(judge(&built, false).1.is_empty(), "stored: fresh");
        assert!(judge(&built, true).1.is_empty(), "loaded and checked: fresh");

        // A new block, a unit with new targets, a changed model: each said through the trait.
        let grown = keys_of(&stages, &cfg, &vp, vec![unit(0, 4), unit(1, 3), unit(2, 1)]);
        assert_eq!(codes(&judge(&grown, true).1), vec![WhyCode::NewBlock, WhyCode::NewRows]);
        assert_eq!(judge(&grown, true).1[1].text, "4 item(s) to compute again together (2 new)");
        let other = Counting("m2");
        let changed = keys_of(&[&other], &cfg, &vp, vec![unit(0, 2)]);
        let with = JudgeVideo { work: &work, cfg: &cfg, verify: false };
        let why = judge_video(&[&other], &with, &vp, &work.index("v1"), &changed, None).remove(0).1;
        assert_eq!((why[0].code, why[0].parts.clone()), (WhyCode::Changed, vec!["model".to_owned()]));

        // gc's keep-set is the keys of the units the config has: block 1's entry goes, block 0's stays.
        let keep: std::collections::BTreeSet<String> =
            keys_of(&stages, &cfg, &vp, vec![unit(0, 2)]).iter().flat_map(|u| u.keys().map(str::to_owned).collect::<Vec<_>>()).collect();
        assert_eq!(work.gc(&keep, true).unwrap().0, 1);
        assert_eq!(work.gc(&keep, false).unwrap().0, 1);
        assert_eq!(codes(&judge(&built, false).1), vec![WhyCode::EntryGone], "block 1 was stored, then removed");
        assert!(judge(&built[..1], false).1.is_empty());
    }

    #[test]
    fn a_missing_entry_is_new_gone_changed_or_never_ran() {
        let parts = |unit: &str, scope: &str| KeyParts::default().with("detect settings", scope).with(UNIT_PART, unit);
        let own = [UNIT_PART];
        let mut index = IndexEntry::default();
        let code = |i: &IndexEntry, p: &KeyParts| why_missing(i, StageName::Detect, &own, p).code;
        assert_eq!(code(&index, &parts("block 0", "auto")), WhyCode::NeverRan);
        index.stages.insert(StageName::Detect, parts("block 0", "auto"));
        assert_eq!(code(&index, &parts("block 0", "auto")), WhyCode::EntryMissing, "no unit record: cannot tell");
        index.units.insert(StageName::Detect, ["block 0".to_owned()].into());
        assert_eq!(code(&index, &parts("block 0", "auto")), WhyCode::EntryGone);
        assert_eq!(code(&index, &parts("block 3", "auto")), WhyCode::NewBlock);
        let changed = why_missing(&index, StageName::Detect, &own, &parts("block 0", "video"));
        let j = serde_json::to_value(&changed).unwrap();
        assert_eq!((changed.code, changed.parts), (WhyCode::Changed, vec!["detect settings".to_owned()]));
        assert_eq!(j["code"], "changed", "{j}");
    }
}
