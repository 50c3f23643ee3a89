//! edits: `bench release`'s re-annotation loop, run after the uploads: one caption edited, one video's
//! clips removed, one new video's clips added, each applied to the captions as the last left them,
//! rebuilt from the cache and uploaded, with the shards each rebuild wrote and the files each upload sent.

use super::{clip_start, link_videos, number_after, ReleaseOptions, Runs, SizeReport};
use crate::bench::BenchError;
use std::path::Path;

/// One edit of the re-annotation loop: what its rebuild wrote and its upload sent.
#[derive(Debug, Default, serde::Serialize)]
pub struct EditReport {
    pub edit: String,
    pub shards_written: u64,
    pub shards_unchanged: u64,
    /// The files the upload committed (`data/...` and `README.md`).
    pub uploaded: Vec<String>,
    pub build_wall_s: f64,
    pub upload_wall_s: f64,
}

/// What the re-annotation loop edits: a size's captions, over its videos.
pub(super) struct Edits<'a> {
    pub(super) o: &'a ReleaseOptions,
    pub(super) video: &'a Path,
    pub(super) ids: &'a [String],
    pub(super) per: usize,
    pub(super) cfg: &'a str,
    pub(super) captions: &'a Path,
}

/// One edit of the loop, applied to the captions as the last one left them.
#[derive(Debug, Clone, Copy)]
enum Edit {
    /// The first caption of the middle video gets another text.
    Caption,
    /// Every clip of the video a third of the way through the list goes.
    RemoveVideo,
    /// A new video (one more hard link) gets `per` clips.
    AddVideo,
}

impl Edit {
    const ALL: [Edit; 3] = [Edit::Caption, Edit::RemoveVideo, Edit::AddVideo];

    fn name(self) -> &'static str {
        match self {
            Edit::Caption => "1 caption edited",
            Edit::RemoveVideo => "1 video's clips removed",
            Edit::AddVideo => "1 video's clips added",
        }
    }

    fn apply(self, e: &Edits, csv: &str) -> Result<String, BenchError> {
        match self {
            Edit::Caption => {
                let mid = &e.ids[e.ids.len() / 2];
                let at = csv.find(&format!("\n{mid},")).ok_or_else(|| BenchError::Setup(format!("no caption of {mid}")))?;
                let end = at + 1 + csv[at + 1..].find('\n').unwrap_or(csv.len() - at - 1);
                let line = csv[at + 1..end].replace("moves the hands over", "lifts the hands off");
                Ok(format!("{}{line}{}", &csv[..=at], &csv[end..]))
            }
            Edit::RemoveVideo => {
                let gone = format!("{},", e.ids[e.ids.len() / 3]);
                Ok(csv.lines().filter(|l| !l.starts_with(&gone)).map(|l| format!("{l}\n")).collect())
            }
            Edit::AddVideo => {
                let new_id = crate::bench::plan::video_id(e.ids.len());
                link_videos(e.video, &e.o.work.join("videos"), std::slice::from_ref(&new_id))?;
                let mut out = csv.to_owned();
                for j in 0..e.per {
                    let start = clip_start(j, e.per);
                    out += &format!("{new_id},{start:.1},{:.1},\"['#C C moves the hands over the table.']\"\n", start + 3.0);
                }
                Ok(out)
            }
        }
    }
}

/// Each edit in turn: applied, rebuilt into `out`, uploaded with `args` and `env` (the Hub is running).
pub(super) fn run(e: &Edits, r: &mut Runs, out: &str, args: &[&str], env: &[(&str, String)]) -> Result<Vec<EditReport>, BenchError> {
    let mut reports = Vec::new();
    for edit in Edit::ALL {
        let what = edit.name();
        let csv = std::fs::read_to_string(e.captions)?;
        std::fs::write(e.captions, edit.apply(e, &csv)?)?;
        let th = e.o.threads.to_string();
        let b = r.run(&format!("build ({what})"), &["build", e.cfg, "-o", out, "--threads", &th], &[], &[0])?;
        // Clips removed on purpose: the upload says the Hub would lose rows and needs to be told.
        let mut up = args.to_vec();
        if matches!(edit, Edit::RemoveVideo) {
            up.push("--allow-shrink");
        }
        let u = r.run(&format!("upload ({what})"), &up, env, &[0])?;
        // `  shards: 1 written, 15 unchanged`
        let shards = |key: &str| number_after(&b.stdout, key).unwrap_or(0.0) as u64;
        reports.push(EditReport {
            edit: what.to_owned(),
            shards_written: shards("shards:"),
            shards_unchanged: shards("written,"),
            uploaded: u.stdout.lines().filter_map(|l| l.trim().strip_prefix("upload ").map(|f| f.trim().to_owned())).collect(),
            build_wall_s: b.wall_s,
            upload_wall_s: u.wall_s,
        });
    }
    Ok(reports)
}

/// The loop's table, when a size ran it.
pub(super) fn print_table(sizes: &[SizeReport]) {
    if sizes.iter().all(|r| r.edits.is_empty()) {
        return;
    }
    println!("\n| clips | edit | shards written / unchanged | files uploaded | build wall s | upload wall s |\n|---|---|---|---|---|---|");
    for r in sizes {
        for e in &r.edits {
            println!(
                "| {} | {} | {} / {} | {} ({}) | {:.1} | {:.1} |",
                r.clips,
                e.edit,
                e.shards_written,
                e.shards_unchanged,
                e.uploaded.len(),
                e.uploaded.join(", "),
                e.build_wall_s,
                e.upload_wall_s
            );
        }
    }
}
