//! export: a built dataset -> the layout SFHand's own training code reads. `EgoHaFL_train.csv` and
//! `EgoHaFL_test.csv` (`uid, video_id, start_second, end_second, caption, fx, fy, cx, cy, vid_w, vid_h`:
//! the annotated window as SFHand samples it (see [`sfhand_window`]), the caption as SFHand reads it,
//! `fx..cy` in pixels of `vid_w x vid_h`) and an
//! LMDB (`EgoHaFL_lmdb/`) keyed by `uid` whose value is a pickle (protocol 2, written in Rust by
//! [`crate::util::pickle`]) of a list of 16 dicts, one per annotated frame: `{}` without a hand, else numpy
//! arrays `camera_t (N,3)`, `is_right (N,)`, `mano_params {global_orient (N,1,3,3), hand_pose (N,15,3,3),
//! betas (N,10)}`, `keypoints_3d (N,21,3)`, `box_center (N,2)`, `box_size (N,)`, `vertices (N,778,3)`:
//! every key SFHand's loader reads, always. A dataset whose export SFHand could not read (no MANO
//! parameters, no MANO model for the vertices) is refused, before the export replaces anything. Hands
//! without 3D are left out of the dicts. No Python runs at export time.
//!
//! The export streams: the dataset is read a shard and a batch at a time, each clip's CSV row and
//! pickle are written as they come (pickles made [`CHUNK`] clips at a time on the rayon threads, in
//! order), the LMDB commits in bounded batches ([`lmdb`]). Memory does not grow with the dataset.
//! `--videos` re-encodes only the videos whose source or settings changed since the export it replaces
//! ([`reuse`]), with a progress bar; without `--videos`, that export's videos are kept (or dropped on
//! request), never lost silently.
//!
//! The export is written in a temporary sibling folder and swapped into place when complete: one
//! atomic exchange with the old export (`renameat2(RENAME_EXCHANGE)`), then the old one removed; where
//! the file system has no exchange, the old export is renamed aside, the new one renamed in, the old
//! one removed. A crash at any moment leaves a whole export (the next run restores a set-aside one and
//! removes abandoned temporary folders); a failed export removes its temporary folder. An existing `out`
//! is replaced only if it is an earlier egohafl export (it holds [`EXPORT_MARKER`]) or with `force`:
//! egohafl never deletes a folder it did not write.

mod lmdb;
pub mod reuse;
mod target;
pub mod videos;

use target::{prepare_target, refuse_datasets, refuse_inputs, sibling, swap_into_place};

use crate::dataset::read::ReadClip;
use crate::dataset::schema::{ClipRow, HandRow};
use crate::reconstruct::mano::Mano;
use crate::reconstruct::mirror_rotation;
use crate::util::pickle::{dumps, Py};
use crate::util::progress::Bar;
use rayon::prelude::*;
use std::collections::{BTreeMap, BTreeSet};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The file every egohafl export holds, so that a later export may replace the folder.
pub use crate::dataset::EXPORT_MARKER;
/// LMDB's largest key (the uid): `MDB_MAXKEYSIZE`.
const LMDB_MAX_KEY: usize = 511;
/// Clips whose pickles are made side by side (then written in order).
pub const CHUNK: usize = 256;
/// Videos named in a warning that lists videos (the rest are counted).
const NAMED_VIDEOS: usize = 5;
/// What [`sfhand_window`] adds to a window's end (the clip lists take it off again, reading an export).
pub use crate::inputs::clip_list::SFHAND_END_PAD;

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
    #[error("cannot write {path}")]
    Write { path: PathBuf, source: Box<dyn std::error::Error + Send + Sync> },
    #[error(
        "cannot write the LMDB {path} ({free} free there; LMDB reports a full disk as an I/O error, and an export of EgoHaFL's 247K clips takes about 45 GB, a replaced export's room included twice: free room there or export elsewhere; the export it would replace is untouched)"
    )]
    Lmdb { path: PathBuf, source: heed::Error, free: String },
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
    #[error("video `{video}`")]
    Video { video: String, source: videos::VideoExportError },
    #[error("the export target")]
    Place(#[from] crate::util::places::PlaceError),
}

fn werr(path: &Path, e: impl std::error::Error + Send + Sync + 'static) -> ExportError {
    ExportError::Write { path: path.to_path_buf(), source: Box::new(e) }
}

/// An LMDB error, with the free space where it is (a full disk reads as an I/O error there).
fn lmdb_err(path: &Path, source: heed::Error) -> ExportError {
    use std::os::unix::ffi::OsStrExt;
    let free = std::ffi::CString::new(path.as_os_str().as_bytes()).ok().and_then(|c| {
        // SAFETY: statvfs fills the struct it is given from a valid NUL-terminated path.
        let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
        (unsafe { libc::statvfs(c.as_ptr(), &mut s) } == 0).then(|| s.f_bavail as u64 * s.f_frsize as u64)
    });
    let free = free.map_or("unknown space".into(), |b| format!("{:.1} GB", b as f64 / 1e9));
    ExportError::Lmdb { path: path.to_path_buf(), source, free }
}

#[derive(Debug, Default)]
pub struct ExportReport {
    pub clips: u64,
    pub hands: u64,
    pub hands_without_3d: u64,
    /// Videos under `v1/videos_224p/` (`--videos`, or kept from the export replaced).
    pub videos: u64,
    /// Of those, the ones encoded by this export (the rest were unchanged, linked from the export
    /// replaced, or share a source with another id).
    pub videos_encoded: u64,
    pub warnings: Vec<String>,
}

/// What an export is asked to do.
#[derive(Debug, Clone, Default)]
pub struct ExportOptions {
    pub dataset: PathBuf,
    pub out: PathBuf,
    /// MANO `.npz` for the vertices.
    pub mano: Option<PathBuf>,
    /// Replace `out` even when it is not an earlier egohafl export.
    pub force: bool,
    /// Write `v1/videos_224p/` (re-encoding what changed).
    pub videos: bool,
    /// With `videos`: hash each source's whole file and refuse one that is not the file hashed when
    /// it was tracked (the size and sampled ranges are always checked).
    pub verify: bool,
    /// Leave the replaced export's videos out (without `videos`).
    pub drop_videos: bool,
    /// A progress bar for the videos encoded.
    pub progress: bool,
}

/// The first few of a list of videos, and how many more: "a, b, c and 12 more".
fn some(v: &[String]) -> String {
    let mut s = v.iter().take(NAMED_VIDEOS).cloned().collect::<Vec<_>>().join(", ");
    if v.len() > NAMED_VIDEOS {
        s += &format!(" and {} more", v.len() - NAMED_VIDEOS);
    }
    s
}

/// Each exported video's source file and its identity when it was tracked (from the dataset's
/// `sources.json`), in video order.
fn sources(dataset: &Path, vids: &BTreeSet<String>) -> Result<Vec<reuse::SourceVideo>, ExportError> {
    let map = crate::dataset::sources::recorded_sources(dataset);
    vids.iter()
        .map(|v| {
            let no = |why: &str| ExportError::NoSource { dataset: dataset.to_path_buf(), video: v.to_owned(), why: why.to_owned() };
            let map = map.as_ref().ok_or_else(|| no("cannot be read"))?;
            let r = map.get(v).ok_or_else(|| no("does not name it"))?;
            if !r.path().is_file() {
                return Err(no(&format!("names {}, which is not there", r.path().display())));
            }
            Ok(reuse::SourceVideo {
                video: v.to_owned(),
                path: r.path().to_path_buf(),
                tracked: r.identity().map(str::to_owned),
                sha256: r.sha256().map(str::to_owned),
            })
        })
        .collect()
}

/// Without `--videos`: a warning for the source videos SFHand's shipped config would read at the wrong
/// rate (it reads `{video_id}.mp4` at `EgoHaFL_fps: 30`, whatever the file's rate), as a count and the
/// first few.
fn fps_warnings(dataset: &Path, vids: &BTreeSet<String>) -> Vec<String> {
    let Ok(srcs) = sources(dataset, vids) else {
        return vec![
            "the source videos' frame rates could not be checked (no sources.json); SFHand reads every video at `EgoHaFL_fps: 30`".into(),
        ];
    };
    let mut off = Vec::new();
    for reuse::SourceVideo { video: v, path: p, .. } in srcs {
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
        some(&off)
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
    (clip_start, clip_end + SFHAND_END_PAD)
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

/// The hands of a clip SFHand's loader reads: those with `camera_t` and 3D joints.
fn placed(c: &ClipRow) -> impl Iterator<Item = &HandRow> {
    c.frames.iter().flat_map(|f| &f.hands).filter(|h| h.camera_t.is_some() && h.keypoints_3d.is_some())
}

fn not_sfhand(dataset: &Path, why: &str) -> ExportError {
    ExportError::NotSfhand { dataset: dataset.to_path_buf(), why: why.to_owned() }
}

const NO_3D: &str = "no hand has 3D (a detect-only dataset, or every 3D rejected): build it with `[reconstruct] model` (HaMeR)";
const NO_MANO: &str = "its hands have no MANO parameters (a world-landmarks dataset): build it in hamer mode with `[reconstruct] model`";

/// Without `--mano`: the reason SFHand could not read the export (found at the first hand with 3D, or
/// after every clip when none has it).
fn why_not_without_mano(dataset: &Path) -> ExportError {
    let r = crate::dataset::read::for_each_clip::<ExportError>(dataset, &mut |c| match placed(&c.row).next() {
        Some(h) if h.mano.is_none() => Err(not_sfhand(dataset, NO_MANO)),
        Some(_) => Err(not_sfhand(dataset, "vertices (N,778,3) need the MANO model: pass `--mano MANO_RIGHT.npz` (docs/models.md)")),
        None => Ok(()),
    });
    match r {
        Err(e) => e,
        Ok(()) => not_sfhand(dataset, NO_3D),
    }
}

/// One clip's CSV row in SFHand's columns.
fn csv_row(c: &ClipRow) -> String {
    let (start, end) = sfhand_window(c.clip_start, c.clip_end);
    format!(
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
    )
}

/// The lists and the LMDB being written, clip by clip.
struct Writing<'a> {
    dataset: &'a Path,
    mano: &'a Mano,
    /// Each split's list rows, sorted on disk by video, start and uid (the shards' order is a hash's).
    lists: Vec<(&'static str, crate::util::extsort::Sorter)>,
    lmdb: lmdb::LmdbWriter,
    chunk: Vec<ReadClip>,
    report: ExportReport,
}

impl Writing<'_> {
    /// Takes one clip, refusing what SFHand could not read; every [`CHUNK`] clips, writes them.
    fn take(&mut self, c: ReadClip) -> Result<(), ExportError> {
        let row = &c.row;
        if row.uid.len() > LMDB_MAX_KEY {
            let cut = (0..=64).rev().find(|&i| row.uid.is_char_boundary(i)).unwrap_or(0);
            return Err(ExportError::UidTooLong { uid: row.uid[..cut].to_owned(), len: row.uid.len() });
        }
        if placed(row).any(|h| h.mano.is_none()) {
            return Err(not_sfhand(self.dataset, NO_MANO));
        }
        self.chunk.push(c);
        if self.chunk.len() >= CHUNK {
            self.flush()?;
        }
        Ok(())
    }

    /// The chunk's pickles made side by side, then its rows and values written in order.
    fn flush(&mut self) -> Result<(), ExportError> {
        let mano = self.mano;
        let made: Vec<(Vec<u8>, ExportReport)> = self
            .chunk
            .par_iter()
            .map(|c| {
                let mut r = ExportReport::default();
                (dumps(&clip_value(&c.row, Some(mano), &mut r)), r)
            })
            .collect();
        for (c, (value, r)) in std::mem::take(&mut self.chunk).into_iter().zip(made) {
            let list = self.lists.iter_mut().find(|(s, _)| *s == c.split).map(|(_, f)| f);
            if let Some(f) = list {
                f.push(list_order(&c.row), csv_row(&c.row).into_bytes())
                    .map_err(|e| werr(Path::new(&format!("EgoHaFL_{}.csv", c.split)), e))?;
            }
            self.report.clips += 1;
            self.report.hands += r.hands;
            self.report.hands_without_3d += r.hands_without_3d;
            let dir = self.lmdb.dir().to_path_buf();
            self.lmdb.put(c.row.uid.into_bytes(), value).map_err(|e| lmdb_err(&dir, e))?;
        }
        Ok(())
    }
}

/// Bytes of list rows an export holds in memory while sorting them (past it: runs on disk).
const LIST_SORT_MEMORY: usize = 32 << 20;

/// A list row's place: by video, then start (as sortable bits), then uid; so the lists come out in
/// the order of the video and its clips, whatever the shards' (hashed) order.
fn list_order(c: &ClipRow) -> Vec<u8> {
    let bits = c.start_second.to_bits();
    let sortable = if bits >> 63 == 1 { !bits } else { bits ^ (1 << 63) };
    let mut k = Vec::with_capacity(c.video_id.len() + c.uid.len() + 9);
    k.extend_from_slice(c.video_id.as_bytes());
    k.push(0);
    k.extend_from_slice(&sortable.to_be_bytes());
    k.extend_from_slice(c.uid.as_bytes());
    k
}

/// Writes the lists and the LMDB into `tmp`, streaming the dataset.
fn write_clips(dataset: &Path, tmp: &Path, mano: &Mano) -> Result<ExportReport, ExportError> {
    let lmdb_dir = tmp.join("EgoHaFL_lmdb");
    let mut lists = Vec::new();
    for split in ["train", "test"] {
        let sorter = crate::util::extsort::Sorter::new(tmp, LIST_SORT_MEMORY).map_err(|e| werr(tmp, e))?;
        lists.push((split, sorter));
    }
    let lmdb = lmdb::LmdbWriter::try_new(&lmdb_dir).map_err(|e| lmdb_err(&lmdb_dir, e))?;
    let mut w = Writing { dataset, mano, lists, lmdb, chunk: Vec::with_capacity(CHUNK), report: ExportReport::default() };
    crate::dataset::read::for_each_clip::<ExportError>(dataset, &mut |c| w.take(c))?;
    w.flush()?;
    if w.report.hands == 0 {
        return Err(not_sfhand(dataset, NO_3D));
    }
    w.lmdb.finish().map_err(|e| lmdb_err(&lmdb_dir, e))?;
    for (split, sorter) in w.lists {
        let p = tmp.join(format!("EgoHaFL_{split}.csv"));
        let mut f = crate::util::atomic::AtomicFile::create(&p).map_err(|e| werr(&p, e))?;
        f.write_all(b"uid,video_id,start_second,end_second,caption,fx,fy,cx,cy,vid_w,vid_h\n").map_err(|e| werr(&p, e))?;
        for rec in sorter.finish().map_err(|e| werr(&p, e))? {
            f.write_all(&rec.map_err(|e| werr(&p, e))?.1).map_err(|e| werr(&p, e))?;
        }
        f.commit().map_err(|e| werr(&p, e))?;
    }
    Ok(w.report)
}

/// A bar over the frames of the videos to encode (hidden off a terminal), and each one's estimate:
/// its duration at 30 fps, settled when its encoding ends (see `util::progress`).
fn video_progress(plan: &reuse::VideoPlan, enabled: bool) -> (Bar, BTreeMap<PathBuf, u64>) {
    let mut estimates = BTreeMap::new();
    if enabled {
        for v in plan.videos.iter().filter(|v| v.3 == reuse::Source::Encode) {
            let frames = crate::decode::probe(&v.1).map_or(0.0, |i| i.duration.max(0.0) * videos::SFHAND_FPS as f64);
            estimates.insert(v.1.clone(), frames as u64);
        }
    }
    if estimates.is_empty() {
        return (Bar::hidden(), estimates);
    }
    let template = "{prefix} [{bar:30}] {human_pos}/{human_len} frames {per_sec} ETA {eta} ({elapsed}) {msg}";
    let bar = Bar::frames(estimates.values().sum(), template, format!("videos ({} to encode)", estimates.len()));
    (bar, estimates)
}

/// `--videos`: each video's file in `tmp/v1/videos_224p/`, encoded or linked as [`reuse::plan`] says,
/// and their record.
fn write_videos(o: &ExportOptions, tmp: &Path, srcs: &[reuse::SourceVideo], report: &mut ExportReport) -> Result<(), ExportError> {
    let dir = tmp.join(videos::VIDEOS_DIR);
    std::fs::create_dir_all(&dir).map_err(|e| werr(&dir, e))?;
    let earlier = o.out.join(videos::VIDEOS_DIR);
    let earlier = (o.out.join(EXPORT_MARKER).is_file() && earlier.is_dir()).then_some(earlier);
    let plan = reuse::plan(srcs, earlier.as_deref(), o.verify).map_err(|(video, source)| ExportError::Video { video, source })?;
    let (pb, estimates) = video_progress(&plan, o.progress);
    let mut records = reuse::Records::new();
    let todo = plan.videos.iter().filter(|v| v.3 == reuse::Source::Encode).count();
    for (v, src, identity, how) in &plan.videos {
        let dest = reuse::video_file(&dir, v).map_err(|e| werr(&dir, e))?;
        let bytes = match how {
            reuse::Source::Link(from) => reuse::link_to(from, &dest).map_err(|e| werr(&dest, e))?,
            reuse::Source::Same(first) => {
                let first = reuse::video_file(&dir, first).map_err(|e| werr(&dir, e))?;
                reuse::link_to(&first, &dest).map_err(|e| werr(&dest, e))?
            }
            reuse::Source::Encode => {
                report.videos_encoded += 1;
                pb.set_message(format!("{}/{todo} {v}", report.videos_encoded));
                let piece = pb.piece(estimates.get(src).copied().unwrap_or(0));
                videos::export_video(src, &dest, &|| piece.tick()).map_err(|source| ExportError::Video { video: v.clone(), source })?;
                std::fs::metadata(&dest).map_err(|e| werr(&dest, e))?.len()
            }
        };
        records.insert(v.clone(), reuse::VideoRecord { source: identity.clone(), settings: plan.settings.clone(), bytes });
        report.videos += 1;
    }
    pb.finish_and_clear();
    reuse::store(&dir, &records).map_err(|e| werr(&dir, e))
}

/// Without `--videos`: the replaced export's videos kept (said), or dropped when asked (said too).
/// Keeps the earlier export's 30-fps copies of the dataset's videos (unless `--drop-videos`); returns
/// the ids kept.
fn keep_videos(o: &ExportOptions, tmp: &Path, vids: &BTreeSet<String>, report: &mut ExportReport) -> Result<BTreeSet<String>, ExportError> {
    let earlier = o.out.join(videos::VIDEOS_DIR);
    if !o.out.join(EXPORT_MARKER).is_file() || !earlier.is_dir() {
        return Ok(BTreeSet::new());
    }
    let had = reuse::load(&earlier).len();
    if had == 0 {
        return Ok(BTreeSet::new());
    }
    if o.drop_videos {
        report.warnings.push(format!("--drop-videos: the {had} video(s) of the export replaced are not in the new one"));
        return Ok(BTreeSet::new());
    }
    let dir = tmp.join(videos::VIDEOS_DIR);
    let (kept, gone) = reuse::keep_earlier(&earlier, &dir, vids).map_err(|e| werr(&dir, e))?;
    if !kept.is_empty() {
        reuse::store(&dir, &kept).map_err(|e| werr(&dir, e))?;
    }
    report.videos = kept.len() as u64;
    let gone = if gone > 0 { format!(" ({gone} belong to no clip now and were left out)") } else { String::new() };
    report.warnings.push(format!(
        "kept {} video(s) of the export replaced in {}{gone}, unchecked: export with --videos to bring them up to date (only changed ones are encoded), or --drop-videos to leave them out",
        kept.len(),
        videos::VIDEOS_DIR
    ));
    Ok(kept.into_keys().collect())
}

pub fn export_sfhand(o: &ExportOptions) -> Result<ExportReport, ExportError> {
    let (dataset, out) = (o.dataset.as_path(), o.out.as_path());
    let Some(mano_path) = o.mano.as_deref() else { return Err(why_not_without_mano(dataset)) };
    // One build's rows: the card and shards now, checked again before the export is swapped in.
    let snapshot = crate::dataset::read::snapshot::Snapshot::take(dataset)?;
    let vids = crate::dataset::read::video_ids(dataset)?;
    let srcs = if o.videos { sources(dataset, &vids)? } else { Vec::new() };
    let mano = Mano::load(mano_path)?;
    refuse_datasets(dataset, out)?;
    refuse_inputs(dataset, out, mano_path)?;
    let parent = crate::util::atomic::parent_dir(out);
    std::fs::create_dir_all(parent).map_err(|e| werr(parent, e))?;
    prepare_target(out, o.force)?;
    let tmp = sibling(out, "tmp", std::process::id());
    let _ = std::fs::remove_dir_all(&tmp);
    let written = (|| {
        let mut report = write_clips(dataset, &tmp, &mano)?;
        match o.videos {
            true => write_videos(o, &tmp, &srcs, &mut report)?,
            false => {
                // Only the videos SFHand would read from their sources: those with a kept 30-fps copy
                // are read from it.
                let kept = keep_videos(o, &tmp, &vids, &mut report)?;
                let from_sources: BTreeSet<String> = vids.difference(&kept).cloned().collect();
                let mut warnings = fps_warnings(dataset, &from_sources);
                warnings.append(&mut report.warnings);
                report.warnings = warnings;
            }
        }
        let marker = tmp.join(EXPORT_MARKER);
        crate::util::atomic::write_file(&marker, b"written by egohafl export; a later export may replace this folder\n")
            .map_err(|e| werr(&marker, e))?;
        snapshot.still_holds()?;
        swap_into_place(&tmp, out)?;
        Ok(report)
    })();
    if written.is_err() {
        // Nothing half-done is left behind: the temporary folder goes, whatever failed.
        let _ = std::fs::remove_dir_all(&tmp);
    }
    written
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::schema::tests::sample_row;

    #[test]
    fn list_rows_go_by_video_then_start_then_uid() {
        let row = |uid: &str, video: &str, start: f64| ClipRow { video_id: video.into(), start_second: start, ..sample_row(uid, 0) };
        let mut rows =
            [row("b_12", "b", 12.0), row("a_9.5", "a", 9.5), row("a_10", "a", 10.0), row("a_0", "a", 0.0), row("ab_1", "ab", 1.0)];
        rows.sort_by_key(list_order);
        let uids: Vec<&str> = rows.iter().map(|r| r.uid.as_str()).collect();
        assert_eq!(uids, ["a_0", "a_9.5", "a_10", "ab_1", "b_12"], "numeric, not text, order of starts; `a` before `ab`");
    }
}
