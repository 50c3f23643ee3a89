//! stages: the executor's list of the stages it runs, the one place outside their own modules where
//! detect and reconstruct are named. [`Models`] holds what a run loads (the detector pool; the
//! reconstructor in hamer mode, never for `write`), and [`CachedStages`] the cached stages in pipeline
//! order, which key building, `status`, gc's keep-set and the annotate markers' fingerprint iterate
//! ([`CachedStages::list`]). Adding a cached stage is its `StageName` variant, its module (its
//! `Stage` and [`crate::cache::CachedStage`] impls) and its line here.

use super::super::BuildError;
use crate::cache::stage::AnyCachedStage;
use crate::config::LoadedConfig;
use crate::detect::{DetectorPool, ModelFiles};
use crate::reconstruct::{ReconCache, Reconstructor};
use crate::runtime::ModelMemo;
use crate::track::TrackCache;

/// The cached stages of a config, in pipeline order: detect, then (hamer mode) reconstruct.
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

    /// The stages in pipeline order, each stage's key built on the one before it.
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
}

/// What a run loads: the detector pool, the reconstructor (hamer mode), and the cached stages they key.
pub struct Models {
    pub pool: DetectorPool,
    pub rec: Option<Reconstructor>,
    pub stages: CachedStages,
}

impl Models {
    /// Loads what the run needs up front (so a broken model is refused before any work); with
    /// `cache_only` (`write`, which runs no model) nothing is loaded, the identities read from the files.
    pub fn load(cfg: &LoadedConfig, files: &ModelFiles, cache_only: bool, memo: &ModelMemo) -> Result<Self, BuildError> {
        if cache_only {
            let pool = DetectorPool::lazy(files.clone(), &cfg.config.detect);
            return Ok(Self { pool, rec: None, stages: CachedStages::new(files, ReconCache::of_config(cfg, memo)?) });
        }
        let rec = Reconstructor::from_config(cfg, memo)?;
        let id = rec.as_ref().map(|r| ReconCache::of(r, cfg.config.reconstruct.crop));
        Ok(Self { pool: DetectorPool::new(files.clone(), &cfg.config.detect)?, rec, stages: CachedStages::new(files, id) })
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
}
