//! The `[inputs]` section: where the videos, captions (or released clip lists) and intrinsics come
//! from, and the checks that make a set of inputs one build can read (one video source, one plan source).

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Where the videos, captions and intrinsics come from.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputsConfig {
    /// Ego4D `manifest.csv` (`video_uid, path` at least). Paths in it are relative to `data_root`.
    pub manifest: Option<PathBuf>,
    /// A folder of `{video_uid}.mp4`, used when there is no manifest.
    pub videos_dir: Option<PathBuf>,
    /// The folder that manifest paths are relative to and may not leave (default: the manifest's folder).
    pub data_root: Option<PathBuf>,
    /// EgoHOD captions CSV: `video_id, start_second, end_second, text[, uid]`. Not with `clips`.
    pub captions: Option<PathBuf>,
    /// Released clip lists as the plan (EgoHaFL's `EgoHaFL_train.csv` / `EgoHaFL_test.csv`, or Parquet in
    /// the Hub release's layout): exactly those clips, their uids, windows, captions and split.
    pub clips: Option<ClipListsConfig>,
    /// EgoVid intrinsics: a `poses/` tree of `<uid>_<start>_<end>/intri.npy`, or a flat CSV.
    pub intrinsics: Option<PathBuf>,
    /// A file of test-split video ids, one a line (`#` comments allowed), or a CSV with a `video_id` column.
    pub test_list: Option<PathBuf>,
    /// EgoVid's metadata CSV (`egovid-kinematic.csv`, `egovid-val.csv`: `video_id` = the clip name,
    /// `fps`): each EgoVid clip's frame numbers are converted to seconds at its own fps.
    pub egovid_metadata: Option<PathBuf>,
    /// Leave out EgoVid clips whose `cost.txt` (pose-fit cost; EgoVid's own pipeline drops > 50) is above this.
    pub egovid_max_cost: Option<f64>,
    /// With `clips`: keep a video whose clips are in both lists (default: refused, naming the videos,
    /// since its clips would be in both splits and the test split would leak into train).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub allow_split_overlap: bool,
}

/// One list per split: a CSV in SFHand's layout (`uid, video_id, start_second, end_second, caption, fx,
/// fy, cx, cy, vid_w, vid_h`) or a Parquet file or folder of files with those columns.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClipListsConfig {
    pub train: Option<PathBuf>,
    pub test: Option<PathBuf>,
}

impl InputsConfig {
    /// The combinations a build cannot read, each refused with what to keep.
    pub(super) fn check(&self) -> Result<(), String> {
        let refuse = |m: &str| Err(format!("[inputs] {m}"));
        if self.manifest.is_none() && self.videos_dir.is_none() {
            return refuse("needs `manifest` (Ego4D manifest.csv) or `videos_dir`");
        }
        match (&self.captions, &self.clips) {
            (None, None) => return refuse("needs `captions` (EgoHOD's CSV) or `clips` (EgoHaFL's released clip lists)"),
            (Some(_), Some(_)) => {
                return refuse("sets both `captions` and `clips`: `clips` is the whole plan (uids, windows, captions); keep one")
            }
            (None, Some(l)) if l.train.is_none() && l.test.is_none() => {
                return refuse("clips names no list: give `train = \"EgoHaFL_train.csv\"` and/or `test = \"EgoHaFL_test.csv\"`")
            }
            (None, Some(_)) if self.test_list.is_some() => {
                return refuse("sets both `clips` and `test_list`: with `clips` the split is the list a clip is in; drop `test_list`")
            }
            _ => {}
        }
        if self.manifest.is_some() && self.videos_dir.is_some() {
            return refuse(
                "sets both `manifest` and `videos_dir`: keep one (the Ego4D CLI's folder works as either: `manifest` = its manifest.csv, or `videos_dir` = the folder)",
            );
        }
        if let Some(c) = self.egovid_max_cost.filter(|c| !(c.is_finite() && *c >= 0.0)) {
            return refuse(&format!("egovid_max_cost = {c} must be a finite cost >= 0 (EgoVid's own pipeline uses 50)"));
        }
        Ok(())
    }
}
