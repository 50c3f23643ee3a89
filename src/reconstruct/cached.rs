//! cached: the reconstruct stage's cache contract ([`ReconCache`]) and its freshness rule. A unit's
//! entry ([`UnitRecon`]) is keyed by its track's key (the hands and frames it crops), the HaMeR
//! export's identity, the MANO file's sha256 and the crop's version. It holds exactly the hands the
//! unit's picked frames need, made in the batches a clean build forms ([`plan_unit`]: any other set is
//! made again whole, because ONNX Runtime's result for a crop can depend, by an ulp, on its place in
//! its batch), and its record keeps the digest of the targets it was made for, so `status` needs no
//! load to tell the same targets.

use super::Reconstruction;
use crate::cache::stage::{Judge, Verdict, Why, WhyCode};
use crate::cache::{CachedStage, Indexed, KeyParts, Loaded, CACHE_FORMAT};
use crate::config::{CropKernel, LoadedConfig, ReconstructMode};
use crate::plan::{TrackUnit, VideoPlan};
use crate::runtime::ModelError;
use crate::stage::StageName;
use crate::track::Track;
use std::collections::{BTreeMap, BTreeSet};

/// The key part of a unit's reconstructions that is its own: the key of the track it crops.
pub const TRACK_PART: &str = "track";

/// Reconstructions of one unit's hands by `(frame_index, hand)`: the reconstruct stage's cache entry.
pub type UnitRecon = BTreeMap<(i64, usize), Reconstruction>;

impl crate::stage::Cached for UnitRecon {
    const STAGE: StageName = StageName::Reconstruct;
    const OWN_PARTS: &'static [&'static str] = &[TRACK_PART];
}

/// The reconstruct stage as the cache sees it: the reconstructor's identity and the crop.
#[derive(Debug, Clone, PartialEq)]
pub struct ReconCache {
    /// The HaMeR export's identity ([`crate::runtime::model_identity`]).
    pub model_sha256: String,
    pub mano_sha256: Option<String>,
    pub crop: CropKernel,
}

impl ReconCache {
    /// The identity in a config's hamer mode, read from the files without loading the model (every
    /// command: the export itself is loaded only when a hand must be made, [`super::LazyReconstructor`]),
    /// each file's hash from `memo` where it is remembered; `None` in a mode that reconstructs nothing.
    pub fn of_config(cfg: &LoadedConfig, memo: &crate::runtime::ModelMemo) -> Result<Option<Self>, ModelError> {
        let r = &cfg.config.reconstruct;
        if r.effective_mode() != ReconstructMode::Hamer {
            return Ok(None);
        }
        let model = crate::runtime::model_identity_with(&cfg.resolve(r.model.as_ref().expect("validated: hamer mode has a model")), memo)?;
        let mano = match &r.mano_model {
            Some(m) => Some(crate::runtime::model_identity_with(&cfg.resolve(m), memo)?),
            None => None,
        };
        Ok(Some(Self { model_sha256: model, mano_sha256: mano, crop: r.crop }))
    }
}

/// The hands on a unit's picked frames: `(frame_index, hand)`.
pub fn needed_hands(track: &Track, targets: &[f64]) -> BTreeSet<(i64, usize)> {
    targets.iter().filter_map(|&t| track.pick(t)).flat_map(|f| (0..f.hands.len()).map(move |j| (f.index, j))).collect()
}

/// What a unit's reconstructions need, given its track and the entry held.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReconPlan {
    /// The entry holds exactly the hands the picked frames need.
    Fresh,
    /// It holds others: all `items` needed hands are reconstructed again together, `new` of them not held.
    Redo { items: usize, new: usize },
}

/// The freshness rule of a unit's reconstructions (pure).
pub fn plan_unit(track: &Track, have: &UnitRecon, targets: &[f64]) -> ReconPlan {
    let needed = needed_hands(track, targets);
    if needed.iter().copied().eq(have.keys().copied()) {
        ReconPlan::Fresh
    } else {
        ReconPlan::Redo { items: needed.len(), new: needed.iter().filter(|h| !have.contains_key(h)).count() }
    }
}

/// The digest of a unit's targets (its picked timestamps, bit for bit), kept in its entry's record.
pub fn targets_digest(unit: &TrackUnit) -> String {
    use sha2::Digest;
    let mut h = sha2::Sha256::new();
    for t in &unit.targets {
        h.update(t.to_bits().to_le_bytes());
    }
    hex::encode(&h.finalize()[..16])
}

impl CachedStage for ReconCache {
    type Entry = UnitRecon;
    /// A unit's hands are cropped from its track's picked frames.
    const READS: Option<StageName> = Some(StageName::Detect);

    fn video_parts(&self, _cfg: &LoadedConfig, _vp: &VideoPlan) -> KeyParts {
        KeyParts::default()
            .with("format", CACHE_FORMAT.to_string())
            .with("hamer model", self.model_sha256.as_str())
            .with("mano model", self.mano_sha256.as_deref().unwrap_or("none"))
            .with("crop", self.crop.version())
    }

    /// The unit's own part is its track's key (the stage it reads).
    fn unit_parts(&self, video: &KeyParts, _cfg: &LoadedConfig, _unit: &TrackUnit, input: Option<&str>) -> KeyParts {
        video.clone().with(TRACK_PART, input.unwrap_or_default())
    }

    fn judge(&self, cx: &mut Judge<'_>) -> Verdict {
        // The record says which targets the entry's hands were made for: the same track and targets
        // need the same hands. Anything else (new targets, `--verify`, no record) is decided by loading.
        let loaded = match cx.indexed::<UnitRecon>() {
            Indexed::Present(r) if !cx.load && r.targets.as_deref() == Some(&*targets_digest(&cx.unit.unit)) => return Verdict::Fresh,
            Indexed::Missing => return Verdict::Missing,
            Indexed::Altered(why) if !cx.load => return Verdict::Damaged(why),
            _ => self.load(cx.work, &cx.entry.key, cx.cfg, cx.vp),
        };
        let have = match loaded {
            Loaded::Fresh(have) => have,
            Loaded::Corrupt(why) => return Verdict::Damaged(why),
            Loaded::Missing => return Verdict::Missing,
        };
        let targets = cx.unit.unit.targets.clone();
        let plan = cx.input::<Track>().map(|t| plan_unit(t, &have, &targets));
        // Kept for the build, which serves the hands it holds (or, lacking some, makes them all again).
        cx.keep(have);
        match plan {
            None => Verdict::InputReruns,
            Some(ReconPlan::Fresh) => Verdict::Fresh,
            Some(ReconPlan::Redo { items, new }) => Verdict::Redo { items, new },
        }
    }

    fn input_reruns(&self) -> Why {
        Why::new(WhyCode::TrackReruns, "its track re-runs, and its hands are reconstructed with it")
    }

    fn redo(&self, items: usize, new: usize) -> Why {
        Why::new(
            WhyCode::NewRows,
            format!("caption rows changed in tracked blocks: {items} hand(s) to reconstruct together ({new} new), no detector"),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::TrackFrame;

    #[test]
    fn a_unit_needs_exactly_the_hands_of_its_picked_frames() {
        let hand = crate::detect::Hand::default();
        let frame = |index: i64, hands: usize| TrackFrame { index, time: index as f64 / 10.0, hands: vec![hand.clone(); hands] };
        let track = Track { fps: 10.0, frames: vec![frame(0, 2), frame(1, 0), frame(2, 1)], ..Default::default() };
        let have: UnitRecon = [((0, 0), Default::default()), ((0, 1), Default::default())].into_iter().collect();
        assert_eq!(plan_unit(&track, &have, &[0.0, 0.1]), ReconPlan::Fresh, "frame 1 has no hand");
        assert_eq!(plan_unit(&track, &have, &[0.0, 0.2]), ReconPlan::Redo { items: 3, new: 1 });
        assert_eq!(plan_unit(&track, &have, &[0.2]), ReconPlan::Redo { items: 1, new: 1 }, "a hand no longer needed: redone too");
    }
}
