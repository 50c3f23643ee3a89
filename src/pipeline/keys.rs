//! The cache keys of the expensive stages: everything a stage's output depends on, by name, so a
//! changed key can say what changed. Decoder thread counts and worker counts are left out: they never
//! change an output. Caption rows are left out too: a track is keyed by its unit (a block of the video,
//! or the whole video), and a reconstruction by the track it crops, so new rows on a tracked video
//! find their tracks and the reconstructions of the hands already seen.

use crate::cache::{video_identity, KeyParts, CACHE_FORMAT};
use crate::config::LoadedConfig;
use crate::detect::ModelFiles;
use crate::plan::VideoPlan;
use crate::track::TrackUnit;

/// What every track of a video depends on: the video file, the detector models, the decode and detect
/// settings that change the result, the cache format.
pub fn video_parts(cfg: &LoadedConfig, vp: &VideoPlan, models: &ModelFiles) -> std::io::Result<KeyParts> {
    let d = &cfg.config.detect;
    Ok(KeyParts::default()
        .with("format", CACHE_FORMAT.to_string())
        .with("video", video_identity(&vp.entry.path)?)
        .with("detector models", format!("{} {}", models.palm_sha256, models.landmark_sha256))
        .with("tracker", crate::detect::TRACKER_VERSION)
        .with("annotation size", format!("short side {}", cfg.config.decode.short_side))
        .with(
            "detect settings",
            format!(
                "scope {} max_hands {} min_detection {} min_presence {} box_rescale {} palm_stride {} backtrack_seconds {}",
                crate::track::video_scope(vp, d).name(),
                d.max_hands,
                d.min_detection_score,
                d.min_presence,
                d.box_rescale,
                d.palm_stride,
                d.backtrack_seconds
            ),
        ))
}

/// One unit's track key: the video's parts and the unit.
pub fn track_parts(video: &KeyParts, unit: &TrackUnit, cfg: &LoadedConfig) -> KeyParts {
    video.clone().with("unit", unit.identity(&cfg.config.detect))
}

/// reconstruct's key for one unit: its track's key (the hands and frames it crops), the HaMeR export,
/// the MANO file, the crop (a version of its preprocessing), the cache format.
pub fn recon_parts_of(track_key: &str, model_sha256: &str, mano_sha256: Option<&str>, crop: &str) -> KeyParts {
    KeyParts::default()
        .with("format", CACHE_FORMAT.to_string())
        .with("track", track_key.to_owned())
        .with("hamer model", model_sha256.to_owned())
        .with("mano model", mano_sha256.unwrap_or("none").to_owned())
        .with("crop", crop)
}

/// The digest of a unit's targets (its picked timestamps, bit for bit), kept in its reconstruction's
/// record: the same track and the same targets need the same hands, so `status` needs no load to tell.
pub fn targets_digest(unit: &TrackUnit) -> String {
    use sha2::Digest;
    let mut h = sha2::Sha256::new();
    for t in &unit.targets {
        h.update(t.to_bits().to_le_bytes());
    }
    hex::encode(&h.finalize()[..16])
}

/// The reconstructor's identity: `(model sha256, MANO sha256)`.
pub type ReconId = (String, Option<String>);

/// Every unit of a video with its keys: `(unit, track key, track parts, reconstruct key and parts)`.
pub struct UnitKeys {
    pub unit: TrackUnit,
    pub track_key: String,
    pub track_parts: KeyParts,
    pub recon: Option<(String, KeyParts)>,
}

pub fn unit_keys(cfg: &LoadedConfig, vp: &VideoPlan, models: &ModelFiles, rec: Option<&ReconId>) -> std::io::Result<Vec<UnitKeys>> {
    let base = video_parts(cfg, vp, models)?;
    Ok(crate::track::units(vp, &cfg.config.detect)
        .into_iter()
        .map(|unit| {
            let track_parts = track_parts(&base, &unit, cfg);
            let track_key = track_parts.key();
            let recon = rec.map(|(m, mano)| {
                let p = recon_parts_of(&track_key, m, mano.as_deref(), cfg.config.reconstruct.crop.version());
                (p.key(), p)
            });
            UnitKeys { unit, track_key, track_parts, recon }
        })
        .collect())
}
