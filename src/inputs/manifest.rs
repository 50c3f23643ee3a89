//! The video list: Ego4D's `manifest.csv` (`video_uid, path` at least; `canonical_fps` and
//! `duration_sec` used when present; the frame size is always the probed one) or a plain folder of
//! `{video_uid}.mp4`. Manifest paths are relative to the data root and may not leave it. A path that is
//! a remote address (`s3://...`, as in the manifest the Ego4D CLI writes beside its downloads) names no
//! local file: the video is `{video_uid}.mp4` in the data root, where the CLI saved it.

use super::{column, open_csv, require_column, row_subject, InputError};
use crate::report::{Problem, Reason};
use std::collections::BTreeMap;
use std::path::{Component, Path, PathBuf};

/// One video the build may use.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoEntry {
    pub uid: String,
    pub path: PathBuf,
    pub fps: Option<f64>,
    pub duration: Option<f64>,
}

impl VideoEntry {
    fn bare(uid: String, path: PathBuf) -> Self {
        Self { uid, path, fps: None, duration: None }
    }
}

/// Videos by uid, and the problems met reading them.
pub type VideoList = (BTreeMap<String, VideoEntry>, Vec<Problem>);

/// Refuses a path that, once symlinks and `..` are resolved by the file system, is not inside `root`.
/// A path that does not exist passes (it is reported as a missing video later).
pub fn check_resolved(root: &Path, full: &Path, shown: &str) -> Result<(), String> {
    let Ok(real) = std::fs::canonicalize(full) else { return Ok(()) };
    let real_root = std::fs::canonicalize(root).unwrap_or_else(|_| root.to_path_buf());
    if real.starts_with(&real_root) {
        Ok(())
    } else {
        Err(format!(
            "path `{shown}` resolves (through a symlink) to {}, outside the data root {}; copy the video under the data root",
            real.display(),
            root.display()
        ))
    }
}

/// Joins `rel` under `root`, refusing absolute paths, any `..` that would leave the root, and paths
/// that leave it once symlinks are resolved.
pub fn confine(root: &Path, rel: &str) -> Result<PathBuf, String> {
    let p = Path::new(rel);
    if p.is_absolute() {
        return Err(format!("path `{rel}` is absolute; manifest paths must be relative to the data root {}", root.display()));
    }
    let mut depth = 0usize;
    for c in p.components() {
        match c {
            Component::Normal(_) => depth += 1,
            Component::CurDir => {}
            Component::ParentDir if depth > 0 => depth -= 1,
            _ => return Err(format!("path `{rel}` leaves the data root {}", root.display())),
        }
    }
    let full = root.join(p);
    check_resolved(root, &full, rel)?;
    Ok(full)
}

/// The path under the data root of a manifest row: `path` itself, or `{video_uid}.mp4` when `path` is a
/// remote address (`scheme://...`), which is where the Ego4D CLI saves the file it names.
fn local_path(uid: &str, rel: &str) -> Result<String, String> {
    let remote = rel
        .split_once("://")
        .is_some_and(|(scheme, _)| !scheme.is_empty() && scheme.chars().all(|c| c.is_ascii_alphanumeric() || "+-.".contains(c)));
    if !remote {
        return Ok(rel.to_owned());
    }
    // The uid is an id (checked by the caller): one plain file name.
    Ok(format!("{uid}.mp4"))
}

/// Reads an Ego4D manifest.
pub fn read_manifest(path: &Path, data_root: &Path) -> Result<VideoList, InputError> {
    let mut rdr = open_csv(path)?;
    let headers = rdr.headers().map_err(|source| InputError::Csv { path: path.to_path_buf(), source })?.clone();
    let uid_col = require_column(path, &headers, "video_uid")?;
    let path_col = require_column(path, &headers, "path")?;
    let fps_col = column(&headers, "canonical_fps");
    let dur_col = column(&headers, "duration_sec");
    let mut videos = BTreeMap::new();
    let mut problems = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|source| InputError::Csv { path: path.to_path_buf(), source })?;
        let subject = row_subject(path, &rec);
        let bad = |message: String| Problem {
            stage: crate::stage::StageName::Inputs,
            reason: Reason::BadManifestRow,
            subject: subject.clone(),
            message,
            clips: 0,
        };
        let (Some(uid), Some(rel)) = (rec.get(uid_col), rec.get(path_col)) else {
            problems.push(bad(format!("row has {} fields, the header {}", rec.len(), headers.len())));
            continue;
        };
        if rel.is_empty() {
            problems.push(bad("empty path".into()));
            continue;
        }
        if let Err(e) = crate::util::ids::check("video_uid", uid) {
            problems.push(bad(e.to_string()));
            continue;
        }
        let local = match local_path(uid, rel) {
            Ok(l) => l,
            Err(m) => {
                problems.push(bad(m));
                continue;
            }
        };
        let full = match confine(data_root, &local) {
            Ok(p) => p,
            Err(m) => {
                problems.push(bad(m));
                continue;
            }
        };
        let num = |c: Option<usize>| c.and_then(|i| rec.get(i)).and_then(|s| s.parse::<f64>().ok()).filter(|v| v.is_finite() && *v > 0.0);
        let entry = VideoEntry { uid: uid.to_owned(), path: full, fps: num(fps_col), duration: num(dur_col) };
        if videos.insert(uid.to_owned(), entry).is_some() {
            problems.push(bad(format!("video_uid `{uid}` listed again; the later row is used")));
        }
    }
    Ok((videos, problems))
}

/// Lists `{video_uid}.mp4` files in a folder.
pub fn read_videos_dir(dir: &Path) -> Result<VideoList, InputError> {
    let rd = std::fs::read_dir(dir).map_err(|source| InputError::Io { path: dir.to_path_buf(), source })?;
    let mut videos = BTreeMap::new();
    let mut problems = Vec::new();
    for entry in rd {
        let entry = entry.map_err(|source| InputError::Io { path: dir.to_path_buf(), source })?;
        let p = entry.path();
        if p.extension().and_then(|e| e.to_str()).map(|e| e.eq_ignore_ascii_case("mp4")) != Some(true) {
            continue;
        }
        let name = entry.file_name().to_string_lossy().into_owned();
        if let Err(message) = check_resolved(dir, &p, &name) {
            problems.push(Problem {
                stage: crate::stage::StageName::Inputs,
                reason: Reason::BadManifestRow,
                subject: p.display().to_string(),
                message,
                clips: 0,
            });
            continue;
        }
        let problem = |message: String| Problem {
            stage: crate::stage::StageName::Inputs,
            reason: Reason::BadManifestRow,
            subject: p.display().to_string(),
            message,
            clips: 0,
        };
        let Some(stem) = p.file_stem().and_then(|s| s.to_str()) else {
            problems.push(problem("the file name is not UTF-8, so it is no video uid; rename it".into()));
            continue;
        };
        if let Err(e) = crate::util::ids::check("video uid", stem) {
            problems.push(problem(format!("{e}; rename the file")));
            continue;
        }
        videos.insert(stem.to_owned(), VideoEntry::bare(stem.to_owned(), p.clone()));
    }
    Ok((videos, problems))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symlinks_out_of_the_data_root_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("root");
        std::fs::create_dir_all(root.join("sub")).unwrap();
        std::fs::write(dir.path().join("secret.mp4"), b"x").unwrap();
        std::fs::write(root.join("ok.mp4"), b"x").unwrap();
        std::os::unix::fs::symlink(dir.path().join("secret.mp4"), root.join("x.mp4")).unwrap();
        std::os::unix::fs::symlink(root.join("sub"), root.join("lnk")).unwrap();
        std::os::unix::fs::symlink(dir.path(), root.join("out")).unwrap();
        std::fs::create_dir_all(dir.path().join("deep")).unwrap();
        std::os::unix::fs::symlink(dir.path().join("deep"), root.join("lnk2")).unwrap();
        assert!(confine(&root, "ok.mp4").is_ok());
        assert!(confine(&root, "x.mp4").unwrap_err().contains("outside the data root"));
        assert!(confine(&root, "out/secret.mp4").unwrap_err().contains("outside the data root"));
        // `lnk2/..` is lexically the root, but the file system resolves it through the link's target
        // (`deep/..`), outside the root; through `lnk` (-> `sub`) it stays inside.
        assert!(confine(&root, "lnk2/../secret.mp4").unwrap_err().contains("outside the data root"));
        assert!(confine(&root, "lnk/../ok.mp4").is_ok());
        let (videos, problems) = read_videos_dir(&root).unwrap();
        assert!(videos.contains_key("ok") && !videos.contains_key("x"), "{videos:?}");
        assert!(problems.iter().any(|p| p.message.contains("outside the data root")));
    }

    #[test]
    fn confine_refuses_escapes() {
        let root = Path::new("/data");
        assert_eq!(confine(root, "a/b.mp4").unwrap(), PathBuf::from("/data/a/b.mp4"));
        assert_eq!(confine(root, "a/../b.mp4").unwrap(), PathBuf::from("/data/a/../b.mp4"));
        assert!(confine(root, "../b.mp4").unwrap_err().contains("leaves the data root"));
        assert!(confine(root, "a/../../b.mp4").is_err());
        assert!(confine(root, "/etc/passwd").unwrap_err().contains("absolute"));
    }

    #[test]
    fn manifest_rows_with_problems_are_reported() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("manifest.csv");
        std::fs::write(&p, "video_uid,path,canonical_fps,duration_sec\nv1,v1.mp4,30,12.5\nv2,../x.mp4,30,1\n,v3.mp4,,\nv4\n").unwrap();
        let (v, probs) = read_manifest(&p, dir.path()).unwrap();
        assert_eq!(v.len(), 1);
        assert_eq!(v["v1"].fps, Some(30.0));
        assert_eq!(v["v1"].duration, Some(12.5));
        assert_eq!(probs.len(), 3);
        assert!(probs[0].subject.ends_with(":3"), "{:?}", probs[0]);
        assert!(probs.iter().all(|p| p.reason == Reason::BadManifestRow));
    }

    #[test]
    fn remote_paths_are_the_cli_download_beside_the_manifest() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("manifest.csv");
        std::fs::write(
            &p,
            "video_uid,path\nab-12,s3://ego4d-consortium-sharing/public/v1/full_scale/ab-12.mp4\nx/y,s3://b/k.mp4\nc,local/c.mp4\n",
        )
        .unwrap();
        let (v, probs) = read_manifest(&p, dir.path()).unwrap();
        assert_eq!(v["ab-12"].path, dir.path().join("ab-12.mp4"));
        assert_eq!(v["c"].path, dir.path().join("local/c.mp4"));
        assert_eq!(probs.len(), 1, "{probs:?}");
        assert!(probs[0].message.contains("x/y"), "{probs:?}");
    }

    #[test]
    fn manifest_without_path_column_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("manifest.csv");
        std::fs::write(&p, "video_uid,file\nv1,a.mp4\n").unwrap();
        let e = read_manifest(&p, dir.path()).unwrap_err();
        assert!(e.to_string().contains("`path`"), "{e}");
    }
}
