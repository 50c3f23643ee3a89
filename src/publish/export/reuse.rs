//! `v1/videos_224p/` across exports. Beside the videos, a record (`.egohafl-videos.json`) keeps, per
//! video id, the identity of the source it was encoded from ([`crate::cache::video_identity`]: size,
//! mtime, sampled ranges), the encoding settings ([`super::videos::settings`]) and the file's size. A
//! later export decides per video from it:
//!
//! - the earlier export's file, when its source identity and the settings are unchanged and the file is
//!   there at its recorded size: linked into the new export (a hard link, else a copy), not encoded;
//! - a file this export already has for the same source and settings (two ids of one file): linked;
//! - else encoded.
//!
//! An export without `--videos` keeps the earlier export's videos of the dataset's videos as they are
//! (unchecked, said in a warning), unless told to drop them. Pure planning apart from the links.

use super::videos::{settings, VideoExportError};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// The record's file name in the videos folder.
pub const RECORD: &str = ".egohafl-videos.json";

/// What the record keeps of one exported video.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VideoRecord {
    /// The source's identity when it was encoded.
    pub source: String,
    pub settings: String,
    pub bytes: u64,
}

pub type Records = BTreeMap<String, VideoRecord>;

/// An earlier export's record (empty when there is none, or it does not read).
/// Ids that are not plain names (an edited record) are left out: their files are never touched.
pub fn load(videos_dir: &Path) -> Records {
    let read = crate::util::fs::read_bounded(&videos_dir.join(RECORD), crate::util::fs::RECORD_MAX).ok();
    let mut r: Records = read.and_then(|b| serde_json::from_slice(&b).ok()).unwrap_or_default();
    r.retain(|v, _| crate::util::ids::check("video_id", v).is_ok());
    r
}

/// `{dir}/{video}.mp4`, refused (as an I/O error naming it) when the id is not a plain name or the file
/// resolves out of `dir`.
pub fn video_file(dir: &Path, video: &str) -> std::io::Result<PathBuf> {
    crate::util::ids::file_in("video_id", dir, video, ".mp4").map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))
}

pub fn store(videos_dir: &Path, r: &Records) -> std::io::Result<()> {
    crate::util::atomic::write_file(&videos_dir.join(RECORD), &serde_json::to_vec_pretty(r).expect("records serialise"))
}

/// `to` as a hard link to `from`, else a copy.
fn link(from: &Path, to: &Path) -> std::io::Result<()> {
    if std::fs::hard_link(from, to).is_ok() {
        return Ok(());
    }
    let tmp = crate::util::atomic::temp_path(to);
    std::fs::copy(from, &tmp)?;
    crate::util::atomic::sync_and_rename(&tmp, to)
}

/// How a video of this export gets its file.
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    /// Linked from the earlier export's file.
    Link(PathBuf),
    /// Linked to the file this export makes for another id of the same source (encoded before it).
    Same(String),
    /// Encoded from the source video.
    Encode,
}

/// The videos of one export and where each file comes from.
pub struct VideoPlan {
    /// `(video id, source video, identity, how)`, in video id order.
    pub videos: Vec<(String, PathBuf, String, Source)>,
    pub settings: String,
}

/// One video to export: its id, its source file, and the source's identity when the dataset's build
/// tracked it (`sources.json`; `None` from an egohafl before identities were recorded there).
#[derive(Debug, Clone, PartialEq)]
pub struct SourceVideo {
    pub video: String,
    pub path: PathBuf,
    pub tracked: Option<String>,
    /// The whole file's sha256 when it was tracked (`None`: not recorded).
    pub sha256: Option<String>,
}

/// Decides each video's file: `sources` are the dataset's videos with their source files, `earlier`
/// the videos folder of the export being replaced (if any). A source that is not the video its labels
/// were made on (its size or sampled content differ from the identity recorded when it was tracked) is
/// refused, naming it.
/// With `verify`, each source's whole file is hashed too and must be the one hashed when it was tracked.
pub fn plan(sources: &[SourceVideo], earlier: Option<&Path>, verify: bool) -> Result<VideoPlan, (String, VideoExportError)> {
    let settings = settings().map_err(|e| (String::new(), e))?;
    let prev = earlier.map(load).unwrap_or_default();
    // Files by (identity): the earlier export's intact ones first, then those this export encodes.
    let mut by_source: HashMap<String, Source> = HashMap::new();
    for (v, r) in &prev {
        let file = earlier.and_then(|d| video_file(d, v).ok());
        if let Some(f) = file.filter(|f| r.settings == settings && std::fs::metadata(f).is_ok_and(|m| m.len() == r.bytes)) {
            by_source.entry(r.source.clone()).or_insert(Source::Link(f));
        }
    }
    let mut videos = Vec::new();
    for SourceVideo { video: v, path: src, tracked, sha256 } in sources {
        let io = |e| (v.clone(), VideoExportError::Io { path: src.clone(), source: e });
        let identity = crate::cache::video_identity(src).map_err(io)?;
        match tracked {
            Some(t) if crate::cache::same_content(t, &identity) => {}
            Some(t) => {
                return Err((v.clone(), VideoExportError::NotTracked { path: src.clone(), tracked: t.clone(), now: identity }));
            }
            None => return Err((v.clone(), VideoExportError::Unrecorded { path: src.clone() })),
        }
        if verify {
            let now = crate::util::hash::file_sha256(src).map_err(io)?;
            match sha256 {
                Some(t) if *t == now => {}
                Some(t) => {
                    return Err((
                        v.clone(),
                        VideoExportError::NotTracked { path: src.clone(), tracked: format!("sha256 {t}"), now: format!("sha256 {now}") },
                    ))
                }
                None => return Err((v.clone(), VideoExportError::Unhashed { path: src.clone() })),
            }
        }
        let how = by_source.get(&identity).cloned().unwrap_or(Source::Encode);
        if how == Source::Encode {
            // Later ids of the same source link to this one's file, once made.
            by_source.insert(identity.clone(), Source::Same(v.clone()));
        }
        videos.push((v.clone(), src.clone(), identity, how));
    }
    Ok(VideoPlan { videos, settings })
}

/// Links a video's file `to` (its [`video_file`]) from `from` (the earlier export's file, or one
/// already in the folder); returns its size.
pub fn link_to(from: &Path, to: &Path) -> std::io::Result<u64> {
    link(from, to)?;
    Ok(std::fs::metadata(to)?.len())
}

/// Without `--videos`: the earlier export's videos of these video ids, linked into `dir` with their
/// records. Returns the records kept and how many of the earlier videos belong to no clip now.
pub fn keep_earlier(earlier: &Path, dir: &Path, videos: &std::collections::BTreeSet<String>) -> std::io::Result<(Records, usize)> {
    let prev = load(earlier);
    let mut kept = Records::new();
    let mut gone = 0;
    for (v, r) in prev {
        let f = video_file(earlier, &v);
        let Some(f) = f.ok().filter(|f| videos.contains(&v) && f.is_file()) else {
            gone += 1;
            continue;
        };
        std::fs::create_dir_all(dir)?;
        link(&f, &video_file(dir, &v)?)?;
        kept.insert(v, r);
    }
    Ok((kept, gone))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unchanged_source_links_the_earlier_file_and_one_source_is_encoded_once() {
        let dir = tempfile::tempdir().unwrap();
        let src = dir.path().join("a.mp4");
        std::fs::write(&src, b"video a").unwrap();
        let other = dir.path().join("b.mp4");
        std::fs::write(&other, b"video b").unwrap();
        let earlier = dir.path().join("earlier");
        std::fs::create_dir_all(&earlier).unwrap();
        std::fs::write(earlier.join("a.mp4"), b"encoded a").unwrap();
        let rec = VideoRecord { source: crate::cache::video_identity(&src).unwrap(), settings: settings().unwrap(), bytes: 9 };
        store(&earlier, &[("a".to_owned(), rec.clone())].into()).unwrap();
        let sv = |v: &str, p: &Path| SourceVideo {
            video: v.to_owned(),
            path: p.to_path_buf(),
            tracked: crate::cache::video_identity(p).ok(),
            sha256: crate::util::hash::file_sha256(p).ok(),
        };
        let sources = vec![sv("a", &src), sv("a2", &src), sv("b", &other)];
        let p = plan(&sources, Some(&earlier), true).unwrap();
        let how: Vec<&Source> = p.videos.iter().map(|v| &v.3).collect();
        assert_eq!(how, [&Source::Link(earlier.join("a.mp4")), &Source::Link(earlier.join("a.mp4")), &Source::Encode]);
        // A changed source, or an earlier file of another size, is encoded again.
        std::fs::write(earlier.join("a.mp4"), b"encoded a, truncated?").unwrap();
        assert_eq!(plan(&sources[..1], Some(&earlier), false).unwrap().videos[0].3, Source::Encode);
        // Two ids of one new source: the second links to the first's file.
        let p = plan(&[sv("x", &other), sv("y", &other)], None, false).unwrap();
        assert_eq!(p.videos[1].3, Source::Same("x".to_owned()));
        // A source that is not the tracked video, or one with no identity recorded, is refused.
        let swapped = SourceVideo { tracked: crate::cache::video_identity(&src).ok(), ..sv("b", &other) };
        assert!(matches!(plan(&[swapped], None, false), Err((v, VideoExportError::NotTracked { .. })) if v == "b"));
        assert!(matches!(
            plan(&[SourceVideo { tracked: None, ..sv("b", &other) }], None, false),
            Err((_, VideoExportError::Unrecorded { .. }))
        ));
        // --verify: a whole-file hash that differs (a change the sampled ranges missed), or none recorded.
        let edited = SourceVideo { sha256: Some("00".repeat(32)), ..sv("b", &other) };
        assert!(plan(std::slice::from_ref(&edited), None, false).is_ok());
        assert!(
            matches!(plan(&[edited], None, true), Err((_, VideoExportError::NotTracked { tracked, .. })) if tracked.starts_with("sha256 "))
        );
        assert!(matches!(
            plan(&[SourceVideo { sha256: None, ..sv("b", &other) }], None, true),
            Err((_, VideoExportError::Unhashed { .. }))
        ));
    }
}
