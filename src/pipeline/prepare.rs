//! Preparing a build: the inputs stage ([`crate::inputs::InputsStage`]) and the plan stage
//! ([`crate::plan::PlanStage`]) driven once each (no decoding), and the provenance every output records.

use super::drive::once;
use super::BuildError;
use crate::config::LoadedConfig;
use crate::dataset::card::Provenance;
use crate::detect::ModelFiles;
use crate::inputs::{self, ReadInputs};
use crate::plan::{self, PlanInputs};
use crate::report::StageReport;
use crate::util::fileid::FileMemo;
use std::collections::BTreeMap;

/// The inputs and plan stages (no decoding), their counters filed in `stages`; the videos' probes and
/// identities come from `files` where it remembers them.
pub fn read_and_plan(cfg: &LoadedConfig, files: &FileMemo, stages: &mut StageReport) -> Result<(ReadInputs, plan::Plan), BuildError> {
    let mut inp = once(inputs::InputsStage(cfg), (), stages)?;
    let none = inputs::rows::SortedRows::empty(&std::env::temp_dir()).map_err(|e| BuildError::Plan(e.into()))?;
    let captions = std::mem::replace(&mut inp.captions, none);
    let input = PlanInputs { videos: &inp.videos, captions, intrinsics: &inp.intrinsics, test_list: inp.test_list.as_ref(), files };
    let p = once(plan::PlanStage(&cfg.config.plan), input, stages)?;
    Ok((inp, p))
}

/// Reads the inputs and plans (no decoding).
pub fn plan_build(cfg: &LoadedConfig, files: &FileMemo) -> Result<(ReadInputs, plan::Plan), BuildError> {
    read_and_plan(cfg, files, &mut StageReport::default())
}

pub fn provenance(cfg: &LoadedConfig, models: &ModelFiles, stages: &super::CachedStages) -> Provenance {
    let mut p = Provenance {
        code_version: crate::CODE_VERSION.to_owned(),
        mode: cfg.config.reconstruct.effective_mode().name().into(),
        detector: format!("MediaPipe Hands (ONNX, {})", models.origin),
        models: BTreeMap::from([
            (crate::detect::PALM_MODEL_FILE.to_owned(), models.palm_sha256.clone()),
            (crate::detect::LANDMARK_MODEL_FILE.to_owned(), models.landmark_sha256.clone()),
        ]),
        track_scope: cfg.config.detect.scope.name().into(),
        config_file: cfg.path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
        config_sha256: crate::util::hash::sha256_hex(cfg.text.as_bytes()),
        config: cfg.published_text(),
    };
    if let Some(r) = stages.reconstruct() {
        let (model_sha256, mano_sha256) = (&r.model_sha256, &r.mano_sha256);
        let name =
            cfg.config.reconstruct.model.as_ref().and_then(|m| m.file_name()).map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        p.models.insert(format!("hamer: {name}"), model_sha256.clone());
        if let Some(m) = mano_sha256 {
            p.models.insert("mano".into(), m.clone());
        }
    }
    p
}
