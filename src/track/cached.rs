//! cached: the detect stage's cache contract ([`TrackCache`]): a unit's [`Track`] is keyed by the
//! video file's identity, the detector models, the tracker's version, the annotation size, the detect
//! settings that change a track (never the thread counts) and the unit; an entry is fresh when it
//! loads, verifies and is a track of this video's annotation frame size (its record says so without
//! loading it).

use super::Track;
use crate::cache::stage::{Judge, Verdict, UNIT_PART, VIDEO_PART};
use crate::cache::{CachedStage, Indexed, KeyParts, Loaded, CACHE_FORMAT};
use crate::config::LoadedConfig;
use crate::detect::ModelFiles;
use crate::plan::{TrackUnit, VideoPlan};
use crate::stage::StageName;

/// The detect stage as the cache sees it: the detector's identity (its two models' sha256s); each
/// video file's identity is the plan's ([`VideoPlan::identity`], read once per file version).
pub struct TrackCache {
    models: String,
}

impl TrackCache {
    pub fn new(files: &ModelFiles) -> Self {
        Self { models: format!("{} {}", files.palm_sha256, files.landmark_sha256) }
    }
}

/// The frame size a track of this video is made at.
fn annotation_size(cfg: &LoadedConfig, vp: &VideoPlan) -> (u32, u32) {
    crate::decode::annotation_size(vp.info.width, vp.info.height, cfg.config.decode.short_side)
}

fn wrong_size(key: &str, have: (u32, u32), want: (u32, u32)) -> String {
    format!("cache entry {key} (detect) is a track of a {}x{} frame, not of this video's {}x{}", have.0, have.1, want.0, want.1)
}

impl CachedStage for TrackCache {
    type Entry = Track;
    /// A unit's track is made from the video's frames.
    const READS: Option<StageName> = None;

    fn video_parts(&self, cfg: &LoadedConfig, vp: &VideoPlan) -> KeyParts {
        let d = &cfg.config.detect;
        KeyParts::default()
            .with("format", CACHE_FORMAT.to_string())
            .with(VIDEO_PART, vp.identity.as_str())
            .with("detector models", self.models.as_str())
            .with("tracker", crate::detect::TRACKER_VERSION)
            .with("annotation size", format!("short side {}", cfg.config.decode.short_side))
            .with(
                "detect settings",
                format!(
                    "scope {} max_hands {} min_detection {} min_presence {} box_rescale {} palm_stride {} backtrack_seconds {}",
                    crate::plan::units::video_scope(vp, d).name(),
                    d.max_hands,
                    d.min_detection_score,
                    d.min_presence,
                    d.box_rescale,
                    d.palm_stride,
                    d.backtrack_seconds
                ),
            )
    }

    fn unit_parts(&self, video: &KeyParts, cfg: &LoadedConfig, unit: &TrackUnit, _input: Option<&str>) -> KeyParts {
        video.clone().with(UNIT_PART, unit.identity(&cfg.config.detect))
    }

    /// A track of another frame size (an entry of another video, or of this one before it changed).
    fn check(&self, t: &Track, cfg: &LoadedConfig, vp: &VideoPlan, key: &str) -> Result<(), String> {
        let want = annotation_size(cfg, vp);
        if (t.width, t.height) == want {
            Ok(())
        } else {
            Err(wrong_size(key, (t.width, t.height), want))
        }
    }

    fn judge(&self, cx: &mut Judge<'_>) -> Verdict {
        let want = annotation_size(cx.cfg, cx.vp);
        match cx.indexed::<Track>() {
            Indexed::Present(r) if !cx.load => match r.frame {
                Some(f) if f == want => return Verdict::Fresh,
                Some(f) => return Verdict::Damaged(wrong_size(&cx.entry.key, f, want)),
                None => {}
            },
            Indexed::Missing => return Verdict::Missing,
            Indexed::Altered(why) if !cx.load => return Verdict::Damaged(why),
            _ => {}
        }
        match self.load(cx.work, &cx.entry.key, cx.cfg, cx.vp) {
            Loaded::Fresh(t) => {
                cx.keep(t);
                Verdict::Fresh
            }
            Loaded::Corrupt(why) => Verdict::Damaged(why),
            Loaded::Missing => Verdict::Missing,
        }
    }
}
