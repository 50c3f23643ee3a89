//! lazy: the HaMeR export opened when the first batch of crops needs it ([`LazyReconstructor`]). A run
//! whose hands are all cached (an annotate task of a rebuild after a caption edit elsewhere, every task
//! of a re-run) never reads the export, which is 2.7 GB for the paper's model and would be read by each
//! of a cluster's tasks. The identity the cache keys hold is taken from the files without loading them
//! ([`ReconCache::of_config`], its hashes remembered by their stat data), and the export loaded is
//! checked against it, so the keys and the model that made the hands never disagree.
//!
//! Contract: [`LazyReconstructor::get`] loads once, checks the export's contract, and takes its
//! identity again (from the remembered hashes while the files' stat data holds, else by hashing), so
//! an export replaced since the run started is refused, never mixed with the keys of the one before;
//! a failed load is not tried again. The build loads it up front when the cache's records already say
//! some hand needs it (a broken export is then refused before any work); later, only when an entry
//! the records called fresh does not load.

use super::{ReconCache, Reconstructor};
use crate::config::{LoadedConfig, ReconstructConfig};
use crate::runtime::{model_identity_with, ModelError, ModelMemo};
use std::path::{Path, PathBuf};

/// A HaMeR export and MANO file, loaded at the first use.
pub struct LazyReconstructor {
    cfg: ReconstructConfig,
    model: PathBuf,
    mano: Option<PathBuf>,
    /// What the cache keys were made with.
    identity: ReconCache,
    /// The work directory's memo of model hashes (`None`: hash the files).
    memo: Option<PathBuf>,
    state: State,
}

enum State {
    Pending,
    Loaded(Box<Reconstructor>),
    Failed(ModelError),
}

impl LazyReconstructor {
    /// The config's export (hamer mode), of `identity` (its [`ReconCache::of_config`]); nothing read.
    /// `memo`: the models memo's file ([`crate::runtime::MODEL_MEMO`]), read again at the load.
    pub fn of_config(cfg: &LoadedConfig, identity: ReconCache, memo: Option<PathBuf>) -> Self {
        let r = &cfg.config.reconstruct;
        Self {
            cfg: r.clone(),
            model: cfg.resolve(r.model.as_ref().expect("validated: hamer mode has a model")),
            mano: r.mano_model.as_ref().map(|m| cfg.resolve(m)),
            identity,
            memo,
            state: State::Pending,
        }
    }

    /// The reconstructor, loaded (and checked against the identity the keys hold) at the first call.
    pub fn get(&mut self) -> Result<&mut Reconstructor, ModelError> {
        if let State::Pending = self.state {
            self.state = match self.load() {
                Ok(r) => State::Loaded(Box::new(r)),
                Err(e) => State::Failed(e),
            };
        }
        match &mut self.state {
            State::Loaded(r) => Ok(r),
            State::Failed(e) => Err(e.clone()),
            State::Pending => unreachable!("set above"),
        }
    }

    fn load(&self) -> Result<Reconstructor, ModelError> {
        let memo = self.memo.as_deref().map_or_else(ModelMemo::none, |p| ModelMemo::open(p, false));
        let changed = |path: &Path| ModelError::Refused {
            model: path.display().to_string(),
            message: "it changed while the run went on (it is not the file the cache keys were made with): run again".into(),
        };
        let identity = model_identity_with(&self.model, &memo)?;
        if identity != self.identity.model_sha256 {
            return Err(changed(&self.model));
        }
        let rec = Reconstructor::open(&self.cfg, &self.model, self.mano.as_deref(), identity)?;
        if rec.mano_sha256().map(str::to_owned) != self.identity.mano_sha256 {
            return Err(changed(self.mano.as_deref().unwrap_or(&self.model)));
        }
        Ok(rec)
    }

    /// Whether the export was loaded (some hand needed it).
    pub fn loaded(&self) -> bool {
        matches!(self.state, State::Loaded(_))
    }

    /// The model's own seconds so far (0 before it is loaded).
    pub fn infer_seconds(&self) -> f64 {
        match &self.state {
            State::Loaded(r) => r.infer_seconds,
            _ => 0.0,
        }
    }
}
