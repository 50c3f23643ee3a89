//! stages: the executor's list of the stages it runs, the one place outside their own modules where
//! detect and reconstruct are named. [`Models`] holds what a run loads (the detector pool; the
//! reconstructor in hamer mode, never for `write`), and [`CachedStages`] the cached stages, each
//! listed after the stage it reads, which key building, the one planner (the build and `status`),
//! gc's keep-set and the annotate markers' fingerprint iterate ([`CachedStages::list`]). Adding a
//! cached stage is its `StageName` variant, its module (its `Stage` and [`crate::cache::CachedStage`]
//! impls, naming the stage it reads) and its line here; no other stage's key changes.

use super::super::BuildError;
use crate::cache::stage::{plan_unit, unit_keys, AnyCachedStage, Planner, Verdict};
use crate::cache::WorkDir;
use crate::config::LoadedConfig;
use crate::detect::{DetectorPool, ModelFiles};
use crate::plan::Plan;
use crate::reconstruct::batch::UnitRecon;
use crate::reconstruct::{LazyReconstructor, ReconCache};
use crate::runtime::ModelMemo;
use crate::stage::Cached;
use crate::track::TrackCache;

/// The cached stages of a config: detect, then (hamer mode) reconstruct, which reads detect's tracks.
pub struct CachedStages {
    detect: TrackCache,
    reconstruct: Option<ReconCache>,
}

impl CachedStages {
    pub fn new(files: &ModelFiles, reconstruct: Option<ReconCache>) -> Self {
        Self { detect: TrackCache::new(files), reconstruct }
    }

    /// A config's cached stages, their identities read from the model files (no model loaded; the
    /// HaMeR export's hashes from `memo` where they are remembered).
    pub fn of_config(cfg: &LoadedConfig, memo: &ModelMemo) -> Result<Self, BuildError> {
        let files = ModelFiles::load(&cfg.config.detect, |p| cfg.resolve(p))?;
        Ok(Self::new(&files, ReconCache::of_config(cfg, memo)?))
    }

    /// The stages, each after the stage it reads (its key is built on that stage's key).
    pub fn list(&self) -> Vec<&dyn AnyCachedStage> {
        let mut v: Vec<&dyn AnyCachedStage> = vec![&self.detect];
        v.extend(self.reconstruct.as_ref().map(|r| r as &dyn AnyCachedStage));
        v
    }

    /// The detect stage's cache (loads a unit's track, checked against the video).
    pub fn detect(&self) -> &TrackCache {
        &self.detect
    }

    /// The reconstruct stage's identity (hamer mode), for the card's provenance.
    pub fn reconstruct(&self) -> Option<&ReconCache> {
        self.reconstruct.as_ref()
    }

    /// Whether the records of the work directory already say that some unit of `videos` needs its
    /// hands made (the planner, from the records: what `status` says): then the HaMeR export is loaded
    /// before any work. Stops at the first such unit.
    pub fn hands_to_make(&self, work: &WorkDir, cfg: &LoadedConfig, plan: &Plan, videos: &[usize]) -> Result<bool, BuildError> {
        let Some(stage) = self.reconstruct.as_ref().map(|_| UnitRecon::STAGE) else { return Ok(false) };
        let list = self.list();
        for &i in videos {
            let vp = plan.video(i)?;
            let planner = Planner { work, cfg, vp: &vp, load: false };
            if unit_keys(&list, cfg, &vp).iter().any(|u| plan_unit(&list, &planner, u).verdict(stage) != Some(&Verdict::Fresh)) {
                return Ok(true);
            }
        }
        Ok(false)
    }
}

/// What a run loads: the detector pool, the reconstructor (hamer mode), and the cached stages they key.
pub struct Models {
    pub pool: DetectorPool,
    pub rec: Option<LazyReconstructor>,
    pub stages: CachedStages,
}

impl Models {
    /// What the run needs. The identities (what the keys hold) are read from the files, never by
    /// loading a model. The detectors (a few MB) are loaded up front, so a broken one is refused
    /// before any work; the HaMeR export at the first crop that needs it (a run whose hands are all
    /// cached never reads it). With `cache_only` (`write`, which runs no model) nothing is loaded.
    pub fn load(cfg: &LoadedConfig, files: &ModelFiles, cache_only: bool, memo: &ModelMemo) -> Result<Self, BuildError> {
        let id = ReconCache::of_config(cfg, memo)?;
        let stages = CachedStages::new(files, id.clone());
        if cache_only {
            return Ok(Self { pool: DetectorPool::lazy(files.clone(), &cfg.config.detect), rec: None, stages });
        }
        let rec = id.map(|id| LazyReconstructor::of_config(cfg, id, memo.path().map(std::path::Path::to_path_buf)));
        Ok(Self { pool: DetectorPool::new(files.clone(), &cfg.config.detect)?, rec, stages })
    }
}

#[cfg(test)]
mod tests {
    use crate::stage::{Cached, StageName};

    #[test]
    fn the_list_is_the_cached_stages_in_order_each_with_one_entry_type() {
        let files = crate::detect::ModelFiles::load(&Default::default(), |p| p.to_path_buf()).unwrap();
        let id = crate::reconstruct::ReconCache { model_sha256: "m".into(), mano_sha256: None, crop: Default::default() };
        let stages = super::CachedStages::new(&files, Some(id));
        let names: Vec<StageName> = stages.list().iter().map(|s| s.name()).collect();
        assert_eq!(names, StageName::CACHED);
        assert_eq!([crate::track::Track::STAGE, crate::reconstruct::batch::UnitRecon::STAGE], StageName::CACHED);
        assert!(StageName::CACHED.iter().all(|s| StageName::ALL.contains(s)));
        assert_eq!(super::CachedStages::new(&files, None).list().len(), 1, "no reconstruct stage outside hamer mode");
    }

    /// A test stage listed among the real ones: it reads reconstruct's hands (`HANDS`) or detect's
    /// track, and its entry is always fresh where it is stored.
    struct Segment<const HANDS: bool>;
    #[derive(serde::Serialize, serde::Deserialize)]
    struct Segments;
    impl Cached for Segments {
        const STAGE: StageName = StageName::Place;
        const OWN_PARTS: &'static [&'static str] = &["input"];
    }
    impl<const HANDS: bool> crate::cache::CachedStage for Segment<HANDS> {
        type Entry = Segments;
        const READS: Option<StageName> = Some(if HANDS { StageName::Reconstruct } else { StageName::Detect });
        fn video_parts(&self, _: &crate::config::LoadedConfig, _: &crate::plan::VideoPlan) -> crate::cache::KeyParts {
            crate::cache::KeyParts::default().with("segmenter", "s1")
        }
        fn unit_parts(
            &self,
            video: &crate::cache::KeyParts,
            _: &crate::config::LoadedConfig,
            _: &crate::plan::TrackUnit,
            input: Option<&str>,
        ) -> crate::cache::KeyParts {
            video.clone().with("input", input.unwrap_or_default())
        }
        fn judge(&self, _: &mut crate::cache::stage::Judge<'_>) -> crate::cache::stage::Verdict {
            crate::cache::stage::Verdict::Fresh
        }
    }

    /// docs/design.md's worked example: a stage added after detect that reads only detect leaves every
    /// reconstruct key byte-identical and does not re-run with reconstruct; one that reads reconstruct
    /// re-keys only itself, and re-runs with it.
    #[test]
    fn a_stage_is_keyed_on_the_stage_it_reads_not_on_its_place_in_the_list() {
        use crate::cache::stage::{in_reading_order, keys_of, plan_unit, AnyCachedStage, Planner, Verdict};
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("c.toml"), "[inputs]\nvideos_dir = 'v'\ncaptions = 'c.csv'\n").unwrap();
        let cfg = crate::config::LoadedConfig::load(&dir.path().join("c.toml")).unwrap();
        let vp = crate::plan::VideoPlan {
            entry: crate::inputs::VideoEntry { uid: "v1".into(), path: dir.path().join("v1.mp4"), fps: None, duration: None },
            info: crate::decode::VideoInfo { width: 64, height: 48, fps: 30.0, duration: 20.0, frames: None, codec: "h264".into() },
            identity: "v1's identity".into(),
            clips: Vec::new(),
        };
        let unit = |index: u32| crate::plan::TrackUnit {
            index,
            start: 5.0 * index as f64,
            keep_from: 5.0 * index as f64,
            end: 5.0 * (index + 1) as f64,
            postroll: 0.0,
            targets: vec![5.0 * index as f64 + 1.0],
            scope: crate::config::TrackScope::Window,
        };
        let files = crate::detect::ModelFiles::load(&Default::default(), |p| p.to_path_buf()).unwrap();
        let recon = |m: &str| crate::reconstruct::ReconCache { model_sha256: m.into(), mano_sha256: None, crop: Default::default() };
        let stages = super::CachedStages::new(&files, Some(recon("m1")));
        let (detect, rec, other_model) = (stages.detect(), stages.reconstruct().unwrap(), recon("m2"));
        let (of_tracks, of_hands) = (Segment::<false>, Segment::<true>);
        let keys = |list: &[&dyn AnyCachedStage], stage: StageName| -> Vec<String> {
            keys_of(list, &cfg, &vp, vec![unit(0), unit(3)]).iter().map(|u| u.entry(stage).unwrap().key.clone()).collect()
        };
        assert!(in_reading_order(&stages.list()));
        assert!(!in_reading_order(&[&of_hands, detect, rec]), "a stage before the stage it reads");

        let base: [&dyn AnyCachedStage; 2] = [detect, rec];
        let after_detect: [&dyn AnyCachedStage; 3] = [detect, &of_tracks, rec];
        let after_recon: [&dyn AnyCachedStage; 3] = [detect, rec, &of_hands];
        for (stage, list) in
            [(StageName::Detect, &after_detect), (StageName::Reconstruct, &after_detect), (StageName::Detect, &after_recon)]
        {
            assert_eq!(keys(list, stage), keys(&base, stage), "{stage:?} keys unchanged by a stage added to the list");
        }
        assert_eq!(keys(&after_recon, StageName::Reconstruct), keys(&base, StageName::Reconstruct));
        assert_ne!(keys(&after_detect, StageName::Place), keys(&after_recon, StageName::Place), "each keyed on what it reads");
        // Another HaMeR export re-keys reconstruct and the stage reading it, never the one reading detect.
        let changed: [&dyn AnyCachedStage; 4] = [detect, &of_tracks, &other_model, &of_hands];
        let (before, after) = ([detect, &of_tracks as &dyn AnyCachedStage, rec, &of_hands], changed);
        let ks = |list: &[&dyn AnyCachedStage]| keys_of(list, &cfg, &vp, vec![unit(0)]).remove(0).entries;
        let (b, a) = (ks(&before), ks(&after));
        let same: Vec<bool> = b.iter().zip(&a).map(|(b, a)| b.key == a.key).collect();
        assert_eq!(same, vec![true, true, false, false], "detect, segment of tracks, reconstruct, segment of hands");

        // The one planner: a fresh track and no reconstruction; the stage of tracks is fresh, the stage
        // of hands re-runs with reconstruct.
        let work = crate::cache::WorkDir::open(&dir.path().join("work")).unwrap();
        let u = keys_of(&before, &cfg, &vp, vec![unit(0)]).remove(0);
        let track = crate::track::Track { width: 64, height: 48, fps: 30.0, ..Default::default() };
        let e = u.entry(StageName::Detect).unwrap();
        work.store(&e.key, &e.parts, "v1", &track, None).unwrap();
        for load in [false, true] {
            let plan = plan_unit(&before, &Planner { work: &work, cfg: &cfg, vp: &vp, load }, &u);
            let verdicts: Vec<Verdict> = plan.verdicts.iter().map(|(_, v)| v.clone()).collect();
            assert_eq!(verdicts, vec![Verdict::Fresh, Verdict::Fresh, Verdict::Missing, Verdict::InputReruns], "load {load}");
        }
    }
}
