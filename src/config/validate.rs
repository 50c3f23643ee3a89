//! Validation of a loaded config: every value's range and every combination a build cannot read,
//! checked at load so that nothing fails (or hangs) later; each message names the key and what to write.

use super::*;

impl LoadedConfig {
    /// Whether the config's text sets `key` in `[table]` (not the default).
    fn sets(&self, table: &str, key: &str) -> bool {
        self.text.parse::<toml::Table>().ok().and_then(|t| t.get(table)?.as_table()?.get(key).cloned()).is_some()
    }

    fn invalid(&self, message: impl Into<String>) -> ConfigError {
        ConfigError::Invalid { path: self.path.clone(), message: message.into() }
    }

    /// Every value's range, checked at load so that nothing fails (or hangs) later: each message names
    /// the key and the allowed range.
    pub(super) fn validate(&self) -> Result<(), ConfigError> {
        let c = &self.config;
        c.inputs.check().map_err(|m| self.invalid(m))?;
        if c.inputs.clips.is_some() && self.sets("plan", "test_fraction") {
            return Err(self.invalid(
                "[plan] test_fraction has no effect with [inputs] clips: a clip's split is the list it is in (`clips = { train = ..., test = ... }`, or a Hub `data/` folder's train-*/test-* files); drop it",
            ));
        }
        let r = &c.reconstruct;
        if r.effective_mode() == ReconstructMode::Hamer && r.model.is_none() {
            return Err(self.invalid("[reconstruct] mode = \"hamer\" needs `model`, the path of a HaMeR ONNX export"));
        }
        let p = &c.place;
        let w = &c.write;
        let d = &c.detect;
        let float_ranges: [(&str, f64, f64, f64); 12] = [
            ("[plan] clip_seconds", c.plan.clip_seconds, 0.1, 600.0),
            ("[plan] test_fraction", c.plan.test_fraction, 0.0, 1.0),
            ("[detect] min_detection_score", as_written(d.min_detection_score), 0.0, 1.0),
            ("[detect] min_presence", as_written(d.min_presence), 0.0, 1.0),
            ("[detect] box_rescale", as_written(d.box_rescale), 0.1, 10.0),
            ("[detect] block_seconds", d.block_seconds, 1.0, 3600.0),
            ("[detect] preroll_seconds", d.preroll_seconds, 0.0, 600.0),
            ("[detect] backtrack_seconds", d.backtrack_seconds, 0.0, 60.0),
            ("[detect] video_block_seconds", d.video_block_seconds, 0.0, 1e6),
            ("[place] min_depth", p.min_depth, 0.0, 100.0),
            ("[place] max_depth", p.max_depth, 0.0, 100.0),
            ("[place] fallback_hfov_deg", p.fallback_hfov_deg, 1.0, 179.0),
        ];
        for (key, v, lo, hi) in float_ranges {
            if !(v >= lo && v <= hi) {
                return Err(self.invalid(format!("{key} = {v} is outside the allowed range {lo} ..= {hi}")));
            }
        }
        let int_ranges: [(&str, i64, i64, i64); 15] = [
            ("[plan] frames_per_clip", c.plan.frames_per_clip as i64, 1, MAX_FRAMES_PER_CLIP as i64),
            ("[decode] short_side", c.decode.short_side as i64, 16, 4320),
            ("[decode] decoder_threads", c.decode.decoder_threads as i64, 1, 64),
            ("[detect] max_hands", d.max_hands as i64, 1, 16),
            ("[detect] palm_stride", d.palm_stride as i64, 1, 1000),
            ("[reconstruct] batch_size", r.batch_size as i64, 1, 4096),
            ("[reconstruct] chunk_videos", r.chunk_videos as i64, 1, 4096),
            ("[reconstruct] queue_batches", r.queue_batches as i64, 1, 1024),
            ("[reconstruct] threads", r.threads as i64, 0, MAX_THREADS as i64),
            ("[place] max_hands_per_frame", p.max_hands_per_frame as i64, 1, 16),
            ("[write] rows_per_shard", w.rows_per_shard as i64, 1, 1 << 24),
            ("[write] max_shard_bytes", w.max_shard_bytes as i64, 1 << 20, 1 << 40),
            ("[write] max_row_group_bytes", w.max_row_group_bytes as i64, 1 << 10, 1 << 34),
            ("[write] max_row_group_rows", w.max_row_group_rows as i64, 1, 1 << 24),
            ("[write] zstd_level", w.zstd_level as i64, 1, 22),
        ];
        for (key, v, lo, hi) in int_ranges {
            if !(lo..=hi).contains(&v) {
                return Err(self.invalid(format!("{key} = {v} is outside the allowed range {lo} ..= {hi}")));
            }
        }
        if d.video_block_seconds > 0.0 && d.video_block_seconds < MIN_VIDEO_BLOCK_SECONDS {
            return Err(self.invalid(format!(
                "[detect] video_block_seconds = {} is too short: use 0 (one unit per video) or at least {MIN_VIDEO_BLOCK_SECONDS}",
                d.video_block_seconds
            )));
        }
        self.check_license()?;
        if !(p.min_depth < p.max_depth) {
            return Err(self.invalid(format!("[place] min_depth ({}) must be below max_depth ({})", p.min_depth, p.max_depth)));
        }
        Ok(())
    }

    /// `[output] license`: a Hub licence id (a guess offered for a name), and `other` with its name.
    fn check_license(&self) -> Result<(), ConfigError> {
        let c = &self.config;
        if let Some(l) = &c.output.license {
            let id = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b"-.+".contains(&b));
            if !id(l) {
                let guess: String = l
                    .trim()
                    .to_ascii_lowercase()
                    .split(|ch: char| ch.is_whitespace() || ch == '_')
                    .filter(|w| !w.is_empty())
                    .collect::<Vec<_>>()
                    .join("-");
                return Err(self.invalid(format!(
                    "[output] license = {l:?} is not a Hub licence id (lowercase letters, digits, `-`, `.`, `+`: `cc-by-4.0`, `mit`, `other`); did you mean {guess:?}? For a licence without an id, set `license = \"other\"` with `license_name` and `license_link`"
                )));
            }
            if l == "other" && c.output.license_name.is_none() {
                return Err(self.invalid("[output] license = \"other\" needs `license_name` (a short id of the licence) and, best, `license_link`: the Hub shows them in place of a licence id"));
            }
        }
        Ok(())
    }
}
