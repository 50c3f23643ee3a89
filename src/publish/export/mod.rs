//! export: a built dataset -> the layout SFHand's own training code reads. `EgoHaFL_train.csv` and
//! `EgoHaFL_test.csv` (`uid, video_id, start_second, end_second, caption, fx, fy, cx, cy, vid_w, vid_h`:
//! the annotated window as SFHand samples it (see [`sfhand_window`]), the caption as SFHand reads it,
//! `fx..cy` in pixels of `vid_w x vid_h`) and an
//! LMDB (`EgoHaFL_lmdb/`) keyed by `uid` whose value is a pickle (protocol 2, written in Rust by
//! [`crate::util::pickle`]) of a list of 16 dicts, one per annotated frame: `{}` without a hand, else numpy
//! arrays `camera_t (N,3)`, `is_right (N,)`, `mano_params {global_orient (N,1,3,3), hand_pose (N,15,3,3),
//! betas (N,10)}`, `keypoints_3d (N,21,3)`, `box_center (N,2)`, `box_size (N,)`, `vertices (N,778,3)`:
//! every key SFHand's loader reads, always. A dataset whose export SFHand could not read (no MANO
//! parameters, no MANO model for the vertices) is refused before anything is written. Hands without 3D
//! are left out of the dicts. No Python runs at export time.
//! The export is written in a temporary sibling folder and swapped into place when complete: one
//! atomic exchange with the old export (`renameat2(RENAME_EXCHANGE)`), then the old one removed; where
//! the file system has no exchange, the old export is renamed aside, the new one renamed in, the old
//! one removed. A crash at any moment leaves a whole export (the next run restores a set-aside one and
//! removes abandoned temporary folders). An existing `out` is replaced only if it is an earlier egohafl export (it holds
//! [`EXPORT_MARKER`]) or with `force`: egohafl never deletes a folder it did not write.

pub mod videos;

use crate::dataset::read::{read_dataset, ReadClip};
use crate::dataset::schema::{ClipRow, HandRow};
use crate::reconstruct::mano::Mano;
use crate::reconstruct::mirror_rotation;
use crate::util::pickle::{dumps, Py};
use std::path::{Path, PathBuf};

/// The file every egohafl export holds, so that a later export may replace the folder.
pub const EXPORT_MARKER: &str = ".egohafl-export";
/// LMDB's largest key (the uid): `MDB_MAXKEYSIZE`.
const LMDB_MAX_KEY: usize = 511;

#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error(
        "{path} exists and is not an egohafl export (it has no {EXPORT_MARKER}); choose another folder, or pass --force to replace it"
    )]
    Foreign { path: PathBuf },
    #[error(
        "clip uid `{uid}...` is {len} bytes; LMDB (SFHand's store) keys are at most {LMDB_MAX_KEY} bytes: shorten it in the captions file"
    )]
    UidTooLong { uid: String, len: usize },
    #[error("{dataset} cannot be loaded by SFHand's loader, which reads `mano_params` and `vertices` on every frame with a hand: {why}")]
    NotSfhand { dataset: PathBuf, why: String },
    #[error(transparent)]
    Read(#[from] crate::dataset::read::ReadError),
    #[error("cannot write {path}: {source}")]
    Write { path: PathBuf, source: Box<dyn std::error::Error + Send + Sync> },
    #[error(transparent)]
    Mano(#[from] crate::reconstruct::mano::ManoError),
    #[error(
        "--videos needs the source of video `{video}`, but {dataset}/sources.json {why}; build the dataset again where its videos are"
    )]
    NoSource { dataset: PathBuf, video: String, why: String },
    #[error(
        "{out} is an egohafl dataset folder, or holds or lies in one (its {marker}, its .egohafl/ cache): an export never replaces a dataset, even with --force; export to a folder of its own"
    )]
    IsDataset { out: PathBuf, marker: &'static str },
    #[error("{out} {why}: an export is a folder of its own, replaced whole by the next export; choose another")]
    BadTarget { out: PathBuf, why: &'static str },
    #[error("video `{video}`: {source}")]
    Video { video: String, source: videos::VideoExportError },
}

fn werr(path: &Path, e: impl std::error::Error + Send + Sync + 'static) -> ExportError {
    ExportError::Write { path: path.to_path_buf(), source: Box::new(e) }
}

#[derive(Debug, Default)]
pub struct ExportReport {
    pub clips: u64,
    pub hands: u64,
    pub hands_without_3d: u64,
    /// Videos written under `v1/videos_224p/` (`--videos`).
    pub videos: u64,
    pub warnings: Vec<String>,
}

/// Each exported video's source file (from the dataset's `sources.json`), in video order.
fn sources(dataset: &Path, clips: &[ReadClip]) -> Result<Vec<(String, PathBuf)>, ExportError> {
    let vids: std::collections::BTreeSet<&str> = clips.iter().map(|c| c.row.video_id.as_str()).collect();
    let map = crate::publish::preview::recorded_videos(dataset);
    vids.into_iter()
        .map(|v| {
            let no = |why: &str| ExportError::NoSource { dataset: dataset.to_path_buf(), video: v.to_owned(), why: why.to_owned() };
            let map = map.as_ref().ok_or_else(|| no("cannot be read"))?;
            let p = map.get(v).ok_or_else(|| no("does not name it"))?;
            if !p.is_file() {
                return Err(no(&format!("names {}, which is not there", p.display())));
            }
            Ok((v.to_owned(), p.clone()))
        })
        .collect()
}

/// Without `--videos`: a warning for each source video SFHand's shipped config would read at the wrong
/// rate (it reads `{video_id}.mp4` at `EgoHaFL_fps: 30`, whatever the file's rate).
fn fps_warnings(dataset: &Path, clips: &[ReadClip]) -> Vec<String> {
    let Ok(srcs) = sources(dataset, clips) else {
        return vec![
            "the source videos' frame rates could not be checked (no sources.json); SFHand reads every video at `EgoHaFL_fps: 30`".into(),
        ];
    };
    let mut off = Vec::new();
    for (v, p) in srcs {
        if let Ok(info) = crate::decode::probe(&p) {
            if (info.fps - videos::SFHAND_FPS as f64).abs() > 0.01 {
                off.push(format!("{v} ({:.3} fps)", info.fps));
            }
        }
    }
    if off.is_empty() {
        return Vec::new();
    }
    vec![format!(
        "{} source video(s) are not 30 fps: {}. SFHand's shipped config reads frames at `EgoHaFL_fps: 30`, so its frames would not be the labelled ones: export with --videos (30-fps copies in v1/videos_224p/, then `EgoHaFL_root: <export>/v1/videos_224p`), or set `EgoHaFL_fps` to the videos' rate when they all share one",
        off.len(),
        off.join(", ")
    )]
}

/// Vertices of a stored (un-mirrored) hand with the right-hand MANO model: left hands are mirrored back
/// into the frame the network saw, posed, and mirrored again, as HaMeR does.
fn vertices(mano: &Mano, h: &HandRow) -> Option<Vec<f32>> {
    let (go, hp, betas) = h.mano.as_ref()?;
    let mut rots = [[0f32; 9]; 16];
    rots[0].copy_from_slice(&go[..9]);
    for k in 0..15 {
        rots[k + 1].copy_from_slice(&hp[k * 9..k * 9 + 9]);
    }
    if !h.is_right {
        for r in rots.iter_mut() {
            mirror_rotation(r);
        }
    }
    let out = mano.forward(betas, &rots);
    Some(out.vertices.iter().flat_map(|v| [if h.is_right { v[0] } else { -v[0] } as f32, v[1] as f32, v[2] as f32]).collect())
}

/// The per-frame dicts of one clip.
pub fn clip_value(c: &ClipRow, mano: Option<&Mano>, report: &mut ExportReport) -> Py {
    let frames = c
        .frames
        .iter()
        .map(|frame| {
            let hands = &frame.hands;
            let placed: Vec<&HandRow> = hands.iter().filter(|h| h.camera_t.is_some() && h.keypoints_3d.is_some()).collect();
            report.hands_without_3d += (hands.len() - placed.len()) as u64;
            report.hands += placed.len() as u64;
            if placed.is_empty() {
                return Py::Dict(vec![]);
            }
            let n = placed.len();
            let cat = |f: &dyn Fn(&HandRow) -> Vec<f32>| placed.iter().flat_map(|h| f(h)).collect::<Vec<f32>>();
            let mut d = vec![
                ("camera_t".to_owned(), Py::F32(vec![n, 3], cat(&|h| h.camera_t.unwrap().to_vec()))),
                ("is_right".to_owned(), Py::Bool(vec![n], placed.iter().map(|h| h.is_right).collect())),
            ];
            if placed.iter().all(|h| h.mano.is_some()) {
                d.push((
                    "mano_params".to_owned(),
                    Py::Dict(vec![
                        ("global_orient".to_owned(), Py::F32(vec![n, 1, 3, 3], cat(&|h| h.mano.as_ref().unwrap().0.clone()))),
                        ("hand_pose".to_owned(), Py::F32(vec![n, 15, 3, 3], cat(&|h| h.mano.as_ref().unwrap().1.clone()))),
                        ("betas".to_owned(), Py::F32(vec![n, 10], cat(&|h| h.mano.as_ref().unwrap().2.clone()))),
                    ]),
                ));
            }
            d.push(("keypoints_3d".to_owned(), Py::F32(vec![n, 21, 3], cat(&|h| h.keypoints_3d.clone().unwrap()))));
            d.push(("box_center".to_owned(), Py::F32(vec![n, 2], cat(&|h| h.box_center.to_vec()))));
            d.push(("box_size".to_owned(), Py::F32(vec![n], cat(&|h| vec![h.box_size]))));
            if let Some(m) = mano {
                if let Some(v) = placed.iter().map(|h| vertices(m, h)).collect::<Option<Vec<_>>>() {
                    d.push(("vertices".to_owned(), Py::F32(vec![n, 778, 3], v.concat())));
                }
            }
            Py::Dict(d)
        })
        .collect();
    Py::List(frames)
}

/// The `start_second, end_second` SFHand is given for a window, so that the 16 frames it decodes are the
/// labelled ones. SFHand reads frame `round(start * 30)` on and spreads its 16 frames over `N - 1` frames
/// of the `N = int((end - start) * 30)` it takes (`get_frame_ids`), flooring each: given the window
/// itself, its last frames land 1.2 frames early. One frame and a half more of `end` (`int()` then gives
/// exactly one frame more, whatever the float rounding) puts every frame within one frame of its label.
pub fn sfhand_window(clip_start: f64, clip_end: f64) -> (f64, f64) {
    (clip_start, clip_end + 1.5 / videos::SFHAND_FPS as f64)
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

fn opt(v: Option<f32>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

/// `.{name}.{tag}-{pid}`: a sibling of `out` used while exporting.
fn sibling(out: &Path, tag: &str, pid: u32) -> PathBuf {
    let name = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    out.with_file_name(format!(".{name}.{tag}-{pid}"))
}

/// Siblings of `out` left by killed exports: `(path, tag)` for `.{name}.tmp-PID` and `.{name}.old-PID`
/// whose process is gone.
fn abandoned(out: &Path) -> Vec<(PathBuf, &'static str)> {
    let name = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let mut found = Vec::new();
    for e in std::fs::read_dir(crate::util::atomic::parent_dir(out)).into_iter().flatten().flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        for tag in ["tmp", "old"] {
            if crate::util::atomic::left_by(&n, &format!(".{name}.{tag}-"))
                .is_some_and(|pid| pid == std::process::id() || crate::util::atomic::process_gone(pid))
            {
                found.push((e.path(), tag));
            }
        }
    }
    found.sort();
    found
}

/// Before an export: puts back an export a killed run had set aside, removes abandoned temporary
/// folders, and refuses to replace a folder egohafl did not write.
/// Refuses an export target that is a dataset, holds one, or lies inside one: `--force` replaces an old
/// export or a user's folder, never a dataset and its cache.
fn refuse_datasets(dataset: &Path, out: &Path) -> Result<(), ExportError> {
    use crate::pipeline::DATASET_MARKER;
    let refuse = || Err(ExportError::IsDataset { out: out.to_path_buf(), marker: DATASET_MARKER });
    let real = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let (ds, target) = (real(dataset), real(out));
    if ds.starts_with(&target) || target.starts_with(&ds) {
        return refuse();
    }
    if out.join(DATASET_MARKER).exists() || out.join(".egohafl").exists() {
        return refuse();
    }
    // A target below some dataset folder (its `data/`, say).
    if target.ancestors().skip(1).any(|a| a.join(DATASET_MARKER).is_file()) {
        return refuse();
    }
    Ok(())
}

/// Refuses a target that cannot be replaced whole: a file (even with `--force`: it is the user's), or the
/// current folder or one that holds it (a rename cannot move it; the process works there).
fn refuse_target(out: &Path) -> Result<(), ExportError> {
    let bad = |why| Err(ExportError::BadTarget { out: out.to_path_buf(), why });
    if out.exists() && !out.is_dir() {
        return bad("is a file, not a folder");
    }
    let real = std::fs::canonicalize(out).unwrap_or_else(|_| out.to_path_buf());
    if real.parent().is_none() || std::env::current_dir().is_ok_and(|cwd| cwd.starts_with(&real)) {
        return bad("is the current folder, or holds it");
    }
    Ok(())
}

fn prepare_target(out: &Path, force: bool) -> Result<(), ExportError> {
    refuse_target(out)?;
    for (p, tag) in abandoned(out) {
        if tag == "old" && !out.exists() {
            std::fs::rename(&p, out).map_err(|e| werr(&p, e))?;
        } else if p.join(EXPORT_MARKER).is_file() || tag == "tmp" {
            std::fs::remove_dir_all(&p).map_err(|e| werr(&p, e))?;
        }
    }
    if out.exists() && !force && !out.join(EXPORT_MARKER).is_file() {
        return Err(ExportError::Foreign { path: out.to_path_buf() });
    }
    Ok(())
}

/// Exchanges two paths atomically (Linux `renameat2(RENAME_EXCHANGE)`).
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    use std::os::unix::ffi::OsStrExt;
    let ca = std::ffi::CString::new(a.as_os_str().as_bytes())?;
    let cb = std::ffi::CString::new(b.as_os_str().as_bytes())?;
    // SAFETY: two valid NUL-terminated paths; the call reads them and touches no memory of ours.
    let r = unsafe { libc::renameat2(libc::AT_FDCWD, ca.as_ptr(), libc::AT_FDCWD, cb.as_ptr(), libc::RENAME_EXCHANGE) };
    if r == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Swaps the finished `tmp` into `out`: one atomic exchange where the file system has it (at every
/// moment `out` is one whole export), else rename aside, rename in, remove (see the module doc).
fn swap_into_place(tmp: &Path, out: &Path) -> Result<(), ExportError> {
    if !out.exists() {
        return crate::util::atomic::rename(tmp, out).map_err(|e| werr(out, e));
    }
    if exchange(tmp, out).is_ok() {
        crate::util::failpoint::hit(crate::util::failpoint::Point::ExportSwap);
        return std::fs::remove_dir_all(tmp).map_err(|e| werr(tmp, e));
    }
    let old = sibling(out, "old", std::process::id());
    crate::util::atomic::rename(out, &old).map_err(|e| werr(out, e))?;
    crate::util::failpoint::hit(crate::util::failpoint::Point::ExportSwap);
    crate::util::atomic::rename(tmp, out).map_err(|e| werr(out, e))?;
    std::fs::remove_dir_all(&old).map_err(|e| werr(&old, e))
}

/// A Python `repr` of a string (what `ast.literal_eval` reads back).
fn py_repr(s: &str) -> String {
    let q = if s.contains('\'') && !s.contains('"') { '"' } else { '\'' };
    let mut out = String::from(q);
    for c in s.chars() {
        match c {
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if c == q => {
                out.push('\\');
                out.push(c);
            }
            c if (c as u32) < 0x20 || c as u32 == 0x7f => out.push_str(&format!("\\x{:02x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push(q);
    out
}

/// The caption as SFHand reads it: the sentence, or the list literal it picks one from at random.
pub fn sfhand_caption(sentences: &[String], caption: &str) -> String {
    match sentences {
        [_, _, ..] => format!("[{}]", sentences.iter().map(|s| py_repr(s)).collect::<Vec<_>>().join(", ")),
        _ => caption.to_owned(),
    }
}

/// Refuses, before anything is written, a dataset whose export SFHand's loader could not read.
fn check_sfhand(dataset: &Path, clips: &[ReadClip], mano: bool) -> Result<(), ExportError> {
    let placed =
        || clips.iter().flat_map(|c| &c.row.frames).flat_map(|f| &f.hands).filter(|h| h.camera_t.is_some() && h.keypoints_3d.is_some());
    let not = |why: String| Err(ExportError::NotSfhand { dataset: dataset.to_path_buf(), why });
    if placed().next().is_none() {
        return not("no hand has 3D (a detect-only dataset, or every 3D rejected): build it with `[reconstruct] model` (HaMeR)".into());
    }
    if placed().any(|h| h.mano.is_none()) {
        return not(
            "its hands have no MANO parameters (a world-landmarks dataset): build it in hamer mode with `[reconstruct] model`".into()
        );
    }
    if !mano {
        return not("vertices (N,778,3) need the MANO model: pass `--mano MANO_RIGHT.npz` (docs/models.md)".into());
    }
    Ok(())
}

/// `EgoHaFL_train.csv` and `EgoHaFL_test.csv` in SFHand's columns.
fn write_lists(tmp: &Path, clips: &[ReadClip]) -> Result<(), ExportError> {
    for split in ["train", "test"] {
        let mut s = String::from("uid,video_id,start_second,end_second,caption,fx,fy,cx,cy,vid_w,vid_h\n");
        for c in clips.iter().filter(|c| c.split == split).map(|c| &c.row) {
            let (start, end) = sfhand_window(c.clip_start, c.clip_end);
            s.push_str(&format!(
                "{},{},{},{},{},{},{},{},{},{},{}\n",
                csv_field(&c.uid),
                csv_field(&c.video_id),
                start,
                end,
                csv_field(&sfhand_caption(&c.sentences, &c.caption)),
                opt(c.k.map(|k| k[0])),
                opt(c.k.map(|k| k[1])),
                opt(c.k.map(|k| k[2])),
                opt(c.k.map(|k| k[3])),
                c.vid_w,
                c.vid_h
            ));
        }
        let p = tmp.join(format!("EgoHaFL_{split}.csv"));
        crate::util::atomic::write_file(&p, s.as_bytes()).map_err(|e| werr(&p, e))?;
    }
    Ok(())
}

pub fn export_sfhand(
    dataset: &Path,
    out: &Path,
    mano_model: Option<&Path>,
    force: bool,
    with_videos: bool,
) -> Result<ExportReport, ExportError> {
    let clips = read_dataset(dataset)?;
    check_sfhand(dataset, &clips, mano_model.is_some())?;
    let srcs = if with_videos { sources(dataset, &clips)? } else { Vec::new() };
    if let Some(c) = clips.iter().map(|c| &c.row).find(|c| c.uid.len() > LMDB_MAX_KEY) {
        let cut = (0..=64).rev().find(|&i| c.uid.is_char_boundary(i)).unwrap_or(0);
        return Err(ExportError::UidTooLong { uid: c.uid[..cut].to_owned(), len: c.uid.len() });
    }
    let mano = mano_model.map(Mano::load).transpose()?;
    refuse_datasets(dataset, out)?;
    let parent = crate::util::atomic::parent_dir(out);
    std::fs::create_dir_all(parent).map_err(|e| werr(parent, e))?;
    prepare_target(out, force)?;
    let tmp = sibling(out, "tmp", std::process::id());
    let _ = std::fs::remove_dir_all(&tmp);
    let lmdb_dir = tmp.join("EgoHaFL_lmdb");
    std::fs::create_dir_all(&lmdb_dir).map_err(|e| werr(&lmdb_dir, e))?;
    let mut report = ExportReport::default();
    if !with_videos {
        report.warnings = fps_warnings(dataset, &clips);
    }
    write_lists(&tmp, &clips)?;
    // LMDB.
    let values: Vec<(Vec<u8>, Vec<u8>)> = clips
        .iter()
        .map(|c| {
            report.clips += 1;
            (c.row.uid.as_bytes().to_vec(), dumps(&clip_value(&c.row, mano.as_ref(), &mut report)))
        })
        .collect();
    let total: usize = values.iter().map(|(k, v)| k.len() + v.len() + 64).sum();
    let map_size = ((total * 2 + (16 << 20)) / 4096 + 1) * 4096;
    {
        let env = unsafe { heed::EnvOpenOptions::new().map_size(map_size).max_dbs(1).open(&lmdb_dir) }.map_err(|e| werr(&lmdb_dir, e))?;
        let mut wtxn = env.write_txn().map_err(|e| werr(&lmdb_dir, e))?;
        let db: heed::Database<heed::types::Bytes, heed::types::Bytes> =
            env.create_database(&mut wtxn, None).map_err(|e| werr(&lmdb_dir, e))?;
        for (k, v) in &values {
            db.put(&mut wtxn, k, v).map_err(|e| werr(&lmdb_dir, e))?;
        }
        wtxn.commit().map_err(|e| werr(&lmdb_dir, e))?;
        env.force_sync().map_err(|e| werr(&lmdb_dir, e))?;
    }
    if !srcs.is_empty() {
        let dir = tmp.join(videos::VIDEOS_DIR);
        std::fs::create_dir_all(&dir).map_err(|e| werr(&dir, e))?;
        for (v, src) in &srcs {
            videos::export_video(src, &dir.join(format!("{v}.mp4"))).map_err(|source| ExportError::Video { video: v.clone(), source })?;
            report.videos += 1;
        }
    }
    let marker = tmp.join(EXPORT_MARKER);
    crate::util::atomic::write_file(&marker, b"written by egohafl export; a later export may replace this folder\n")
        .map_err(|e| werr(&marker, e))?;
    if let Err(e) = swap_into_place(&tmp, out) {
        // Nothing half-done is left behind: the finished export in its temporary folder goes too.
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    Ok(report)
}
