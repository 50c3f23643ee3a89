//! `egohafl ls`: a dataset's clips, so a user can find what to preview or export. One summary per clip
//! (uid, split, video, the annotated window, frames with hands, hands, hands with 3D, rejected 3D by reason),
//! streamed shard by shard in the dataset's order (memory: one batch), optionally of one video only.

use crate::dataset::read::{for_each_clip, ReadClip, ReadError};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ListError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error("no clip of video `{video}` in {path}; `egohafl ls {}` lists every clip with its video", path.display())]
    NoSuchVideo { video: String, path: PathBuf },
    #[error("cannot print")]
    Print(#[from] std::io::Error),
}

/// One clip, summarised.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ClipLine {
    pub uid: String,
    pub split: String,
    pub video_id: String,
    /// The caption row's own times (an EgoHOD row's end may precede its start).
    pub start_second: f64,
    pub end_second: f64,
    /// The annotated window, what `seconds` shows.
    pub clip_start: f64,
    pub clip_end: f64,
    pub frames: usize,
    pub frames_with_hands: usize,
    pub hands: usize,
    pub hands_3d: usize,
    /// Hands whose 3D was rejected, by reason.
    pub rejected: BTreeMap<&'static str, usize>,
    pub caption: String,
}

impl ClipLine {
    pub fn of(c: &ReadClip) -> Self {
        let r = &c.row;
        let hands = r.frames.iter().flat_map(|f| &f.hands);
        let mut rejected = BTreeMap::new();
        for h in hands.clone() {
            if let Some(why) = h.rejection {
                *rejected.entry(why.as_str()).or_default() += 1;
            }
        }
        ClipLine {
            uid: r.uid.clone(),
            split: c.split.clone(),
            video_id: r.video_id.clone(),
            start_second: r.start_second,
            end_second: r.end_second,
            clip_start: r.clip_start,
            clip_end: r.clip_end,
            frames: r.frames.len(),
            frames_with_hands: r.frames.iter().filter(|f| !f.hands.is_empty()).count(),
            hands: hands.clone().count(),
            hands_3d: hands.filter(|h| h.camera_t.is_some()).count(),
            rejected,
            caption: r.caption.clone(),
        }
    }

    /// One line of the table [`HEADER`] heads (tab-separated: `cut` and `awk` read it).
    pub fn text(&self) -> String {
        let rejected: Vec<String> = self.rejected.iter().map(|(k, v)| format!("{k}:{v}")).collect();
        format!(
            "{}\t{}\t{}\t{:.3}-{:.3}\t{}/{}\t{}\t{}\t{}\t{}",
            self.uid,
            self.split,
            self.video_id,
            self.clip_start,
            self.clip_end,
            self.frames_with_hands,
            self.frames,
            self.hands,
            self.hands_3d,
            if rejected.is_empty() { "-".into() } else { rejected.join(",") },
            self.caption.replace(['\t', '\n', '\r'], " ")
        )
    }
}

/// The table's header; `seconds` is the annotated window (`clip_start-clip_end`), not the caption row's times.
pub const HEADER: &str = "uid\tsplit\tvideo\tseconds\tframes with hands\thands\t3D\trejected 3D\tcaption";

/// Hands every clip (of `video`, when given) to `sink` in the dataset's order; returns how many. A
/// video with no clip is an error naming it.
pub fn list(dataset: &Path, video: Option<&str>, sink: &mut dyn FnMut(ClipLine) -> Result<(), ListError>) -> Result<u64, ListError> {
    let mut n = 0u64;
    for_each_clip(dataset, &mut |c: ReadClip| {
        if video.is_some_and(|v| v != c.row.video_id) {
            return Ok(());
        }
        n += 1;
        sink(ClipLine::of(&c))
    })?;
    match video {
        Some(v) if n == 0 => Err(ListError::NoSuchVideo { video: v.to_owned(), path: dataset.to_path_buf() }),
        _ => Ok(n),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::schema::tests::sample_row;

    #[test]
    fn a_line_counts_hands_3d_and_rejections() {
        let mut row = sample_row("a", 2);
        row.frames[0].hands[0].rejection = Some(crate::dataset::schema::Rejection::DepthWindow);
        row.frames[0].hands[0].camera_t = None;
        let l = ClipLine::of(&ReadClip { split: "test".into(), row: row.clone() });
        let hands: usize = row.frames.iter().map(|f| f.hands.len()).sum();
        assert_eq!(l.hands, hands);
        assert_eq!(l.rejected.get("depth_window"), Some(&1));
        assert_eq!(l.hands_3d, row.frames.iter().flat_map(|f| &f.hands).filter(|h| h.camera_t.is_some()).count());
        let t = l.text();
        assert!(t.starts_with("a\ttest\t") && t.contains("depth_window:1"), "{t}");
        assert!(t.contains("\t0.000-3.000\t"), "the annotated window, not the caption row's 0-2.5: {t}");
        assert_eq!(t.split('\t').count(), HEADER.split('\t').count());
    }
}
