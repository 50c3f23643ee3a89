//! `egohafl status` and `egohafl gc`: what the stage cache holds for a config. Status says, per video
//! and expensive stage, whether the cached result is fresh or would re-run, and why (the key parts that
//! changed since the last build, or that it never ran); place and write always re-run from the cache.
//! gc removes the entries no video of the config refers to.

use super::{keys, plan_build, BuildError};
use crate::cache::WorkDir;
use crate::config::{LoadedConfig, ReconstructMode};
use crate::detect::{sha256_hex, ModelFiles};
use std::collections::BTreeSet;
use std::path::Path;

#[derive(Debug, Clone, PartialEq)]
pub struct StageStatus {
    pub video: String,
    pub stage: &'static str,
    pub fresh: bool,
    /// Why it would re-run: the changed key parts, or "never ran".
    pub why: String,
}

#[derive(Debug, Default)]
pub struct StatusReport {
    pub entries: Vec<StageStatus>,
    /// Keys the config refers to (for gc).
    pub keys: BTreeSet<String>,
}

impl StatusReport {
    pub fn fresh(&self, stage: &str) -> usize {
        self.entries.iter().filter(|e| e.stage == stage && e.fresh).count()
    }
    pub fn stale(&self, stage: &str) -> usize {
        self.entries.iter().filter(|e| e.stage == stage && !e.fresh).count()
    }
}

fn file_sha(cfg: &LoadedConfig, p: &Path) -> Result<String, BuildError> {
    let p = cfg.resolve(p);
    std::fs::read(&p)
        .map(|b| sha256_hex(&b))
        .map_err(|e| BuildError::Model(crate::runtime::ModelError::Load { model: p.display().to_string(), message: e.to_string() }))
}

pub fn status(cfg: &LoadedConfig, output: &Path) -> Result<StatusReport, BuildError> {
    let (_, plan) = plan_build(cfg)?;
    let work = WorkDir::open_readonly(&cfg.work_dir(output))?;
    let files = ModelFiles::load(&cfg.config.detect, |p| cfg.resolve(p))?;
    let r = &cfg.config.reconstruct;
    let hamer = if r.effective_mode() == ReconstructMode::Hamer {
        let model = file_sha(cfg, r.model.as_ref().expect("validated"))?;
        let mano = r.mano_model.as_ref().map(|m| file_sha(cfg, m)).transpose()?;
        Some((model, mano))
    } else {
        None
    };
    let mut rep = StatusReport::default();
    for vp in &plan.videos {
        let Ok(parts) = keys::detect_parts(cfg, vp, &files) else { continue };
        let key = parts.key();
        let index = work.index(&vp.entry.uid);
        let why = |stage: &str, fresh: bool, parts: &crate::cache::KeyParts| -> String {
            if fresh {
                return String::new();
            }
            match index.stages.get(stage) {
                Some(old) => format!("changed: {}", parts.changed_from(old).join(", ")),
                None => "never ran".into(),
            }
        };
        let fresh = work.has("detect", &key);
        rep.entries.push(StageStatus { video: vp.entry.uid.clone(), stage: "detect".into(), fresh, why: why("detect", fresh, &parts) });
        rep.keys.insert(key.clone());
        if let Some((model, mano)) = &hamer {
            let rp = keys::recon_parts_of(&key, model, mano.as_deref());
            let rk = rp.key();
            let fresh = work.has("reconstruct", &rk);
            rep.entries.push(StageStatus {
                video: vp.entry.uid.clone(),
                stage: "reconstruct".into(),
                fresh,
                why: why("reconstruct", fresh, &rp),
            });
            rep.keys.insert(rk);
        }
    }
    Ok(rep)
}

/// Removes cache entries the config does not refer to; `(entries, bytes)` freed.
pub fn gc(cfg: &LoadedConfig, output: &Path) -> Result<(u64, u64), BuildError> {
    let rep = status(cfg, output)?;
    let work = WorkDir::open(&cfg.work_dir(output))?;
    Ok(work.gc(&rep.keys)?)
}
