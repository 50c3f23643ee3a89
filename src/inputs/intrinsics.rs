//! EgoVid camera intrinsics: a 3x3 K per EgoVid clip, at 540-px short side. Read from a `poses/` tree
//! (`<video_uid>_<StartFrame>_<EndFrame>/intri.npy`) or a flat CSV
//! (`video_uid,start_frame,end_frame,fx,fy,cx,cy`). A clip whose K is unreadable or implausible is a
//! problem naming its file, and is left out of the index (clips that would have used it fall back).

use super::npy::read_npy;
use super::{require_column, row_subject, InputError};
use crate::report::{Problem, Reason};
use std::collections::BTreeMap;
use std::path::Path;

/// EgoVid's K is given at this short side (Ego4D's `video_540ss`): the K of every intrinsics input.
pub const K_SHORT_SIDE: f64 = 540.0;

/// Pinhole intrinsics in pixels of a frame whose short side is 540.
/// No entry of a K at a 540-px short side comes near this (and it keeps every value exact in float32).
pub const MAX_K_ENTRY: f64 = 1e6;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    /// Checks that the numbers can be a camera: finite, positive focal lengths.
    pub fn validate(&self) -> Result<(), String> {
        let all = [self.fx, self.fy, self.cx, self.cy];
        if all.iter().any(|v| !v.is_finite()) {
            return Err(format!("K has non-finite entries {all:?}"));
        }
        if all.iter().any(|v| v.abs() >= MAX_K_ENTRY) {
            return Err(format!("K entries {all:?} are implausible (each must be below {MAX_K_ENTRY} px at a 540-px short side)"));
        }
        if self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(format!("focal lengths fx={} fy={} must be positive", self.fx, self.fy));
        }
        Ok(())
    }

    fn from_k(k: &[f64]) -> Result<Self, String> {
        if k.len() != 9 {
            return Err(format!("K has {} values, expected a 3x3 matrix", k.len()));
        }
        if (k[8] - 1.0).abs() > 1e-6 || k[6].abs() > 1e-6 || k[7].abs() > 1e-6 {
            return Err(format!("K's last row is {:?}, expected [0, 0, 1]", &k[6..]));
        }
        let i = Self { fx: k[0], fy: k[4], cx: k[2], cy: k[5] };
        i.validate()?;
        Ok(i)
    }
}

/// One EgoVid clip of a video with its K.
#[derive(Debug, Clone, PartialEq)]
pub struct EgoVidClip {
    /// `<video_uid>_<StartFrame>_<EndFrame>` (shared by the clips planned with its K).
    pub name: std::sync::Arc<str>,
    pub start_frame: u64,
    pub end_frame: u64,
    pub k: Intrinsics,
    /// The clip's own frame rate, from EgoVid's metadata CSV (else the video's is used).
    pub fps: Option<f64>,
    /// The pose-fit cost from `cost.txt` (lower is better), when the poses tree has one.
    pub cost: Option<f64>,
}

/// EgoVid clips by video uid, sorted by start frame.
#[derive(Debug, Clone, Default)]
pub struct IntrinsicsIndex {
    pub by_video: BTreeMap<String, Vec<EgoVidClip>>,
}

impl IntrinsicsIndex {
    pub fn len(&self) -> usize {
        self.by_video.values().map(Vec::len).sum()
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    fn push(&mut self, video: String, clip: EgoVidClip) {
        self.by_video.entry(video).or_default().push(clip);
    }
    fn finish(mut self) -> Self {
        for v in self.by_video.values_mut() {
            v.sort_by(|a, b| (a.start_frame, a.end_frame, &a.name).cmp(&(b.start_frame, b.end_frame, &b.name)));
        }
        self
    }
}

/// Splits `<video_uid>_<StartFrame>_<EndFrame>` from the right (uids may hold `_`).
pub fn parse_clip_name(name: &str) -> Option<(String, u64, u64)> {
    let mut parts = name.rsplitn(3, '_');
    let end = parts.next()?.parse().ok()?;
    let start = parts.next()?.parse().ok()?;
    let video = parts.next()?;
    (!video.is_empty() && end >= start).then(|| (video.to_owned(), start, end))
}

/// Reads either form, chosen by what `path` is (a folder: a poses tree; a file: the flat CSV). With
/// `max_cost`, a clip whose `cost.txt` is above it (or unreadable) is left out and reported.
pub fn read_intrinsics(path: &Path, max_cost: Option<f64>) -> Result<(IntrinsicsIndex, Vec<Problem>), InputError> {
    let (mut index, mut problems) = if path.is_dir() { read_poses_tree(path)? } else { read_intrinsics_csv(path)? };
    if let Some(max) = max_cost {
        for clips in index.by_video.values_mut() {
            clips.retain(|c| {
                let keep = c.cost.is_some_and(|x| x <= max);
                if !keep {
                    let why = match c.cost {
                        Some(x) => format!("pose cost {x} is above [inputs] egovid_max_cost = {max}; the clip's K is left out"),
                        None => {
                            format!("no readable cost.txt, so [inputs] egovid_max_cost = {max} cannot be checked; the clip's K is left out")
                        }
                    };
                    problems.push(bad(format!("{}/cost.txt", c.name), why));
                }
                keep
            });
        }
        index.by_video.retain(|_, v| !v.is_empty());
    }
    Ok((index, problems))
}

/// Sets each EgoVid clip's fps from EgoVid's metadata CSV (`video_id` = clip name, `fps`); rows for
/// clips not in the index are skipped, and a bad fps is a problem naming its line.
pub fn apply_metadata(index: &mut IntrinsicsIndex, path: &Path) -> Result<Vec<Problem>, InputError> {
    use super::csv_rows::Item;
    let io = |source| InputError::Io { path: path.to_path_buf(), source };
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let (mut rdr, headers) = super::open_strict(path, "holding `video_id` and `fps` (EgoVid's metadata CSV)")?;
    let (vc, fc) = (require_column(path, &headers, "video_id")?, require_column(path, &headers, "fps")?);
    let mut at: std::collections::HashMap<std::sync::Arc<str>, (String, usize)> = std::collections::HashMap::new();
    for (video, clips) in &index.by_video {
        for (i, c) in clips.iter().enumerate() {
            at.insert(c.name.clone(), (video.clone(), i));
        }
    }
    let mut problems = Vec::new();
    while let Some(item) = rdr.next_item().map_err(io)? {
        let Item::Record(r) = item else { continue };
        let Some((video, i)) = r.fields.get(vc).and_then(|n| at.get(n.as_str())) else { continue };
        let raw = r.fields.get(fc).map(String::as_str).unwrap_or("");
        match raw.parse::<f64>() {
            Ok(f) if f.is_finite() && f > 0.0 && f <= 1000.0 => index.by_video.get_mut(video).expect("indexed")[*i].fps = Some(f),
            _ => problems.push(bad(format!("{name}:{}", r.line), format!("fps `{raw}` is not a frame rate (0 < fps <= 1000)"))),
        }
    }
    Ok(problems)
}

fn bad(subject: String, message: String) -> Problem {
    Problem { stage: crate::stage::StageName::Inputs, reason: Reason::BadIntrinsics, subject, message, clips: 0 }
}

fn read_poses_tree(dir: &Path) -> Result<(IntrinsicsIndex, Vec<Problem>), InputError> {
    let mut names: Vec<_> = std::fs::read_dir(dir)
        .map_err(|source| InputError::Io { path: dir.to_path_buf(), source })?
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_dir())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    let mut index = IntrinsicsIndex::default();
    let mut problems = Vec::new();
    for name in names {
        let file = dir.join(&name).join("intri.npy");
        let subject = format!("{}/{name}/intri.npy", dir.file_name().map(|n| n.to_string_lossy()).unwrap_or_default());
        let Some((video, s, e)) = parse_clip_name(&name) else {
            problems.push(bad(subject, format!("folder name `{name}` is not <video_uid>_<StartFrame>_<EndFrame>")));
            continue;
        };
        if !file.exists() {
            problems.push(bad(subject, "intri.npy is missing".into()));
            continue;
        }
        let cost = std::fs::read_to_string(dir.join(&name).join("cost.txt"))
            .ok()
            .and_then(|t| t.trim().parse::<f64>().ok())
            .filter(|c| c.is_finite());
        // The problem report is where the cause becomes text.
        let k = match read_npy(&file) {
            Ok(a) => Intrinsics::from_k(&a.data),
            Err(e) => Err(crate::util::error::chain(&e)),
        };
        match k {
            Ok(k) => index.push(video, EgoVidClip { name: name.into(), start_frame: s, end_frame: e, k, fps: None, cost }),
            Err(m) => problems.push(bad(subject, format!("{m}; re-export this K as a 3x3 float array"))),
        }
    }
    Ok((index.finish(), problems))
}

fn read_intrinsics_csv(path: &Path) -> Result<(IntrinsicsIndex, Vec<Problem>), InputError> {
    let file = std::fs::File::open(path).map_err(|source| InputError::Io { path: path.to_path_buf(), source })?;
    // Lines starting with `#` are comments (where a K came from, say).
    let mut rdr = csv::ReaderBuilder::new().flexible(true).trim(csv::Trim::All).comment(Some(b'#')).from_reader(file);
    let headers = rdr.headers().map_err(|source| InputError::Csv { path: path.to_path_buf(), source })?.clone();
    let cols: Vec<usize> = ["video_uid", "start_frame", "end_frame", "fx", "fy", "cx", "cy"]
        .into_iter()
        .map(|c| require_column(path, &headers, c))
        .collect::<Result<_, _>>()?;
    let mut index = IntrinsicsIndex::default();
    let mut problems = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|source| InputError::Csv { path: path.to_path_buf(), source })?;
        let subject = row_subject(path, &rec);
        let get = |i: usize| rec.get(cols[i]).unwrap_or("");
        let video = get(0);
        let frames = (get(1).parse::<u64>(), get(2).parse::<u64>());
        let nums: Result<Vec<f64>, _> = (3..7).map(|i| get(i).parse::<f64>()).collect();
        let (Ok(s), Ok(e)) = frames else {
            problems.push(bad(subject, format!("start_frame `{}` / end_frame `{}` are not whole numbers", get(1), get(2))));
            continue;
        };
        let Ok(n) = nums else {
            problems.push(bad(subject, "fx, fy, cx, cy must be numbers".into()));
            continue;
        };
        let k = Intrinsics { fx: n[0], fy: n[1], cx: n[2], cy: n[3] };
        if video.is_empty() || e < s {
            problems.push(bad(subject, "empty video_uid or end_frame before start_frame".into()));
            continue;
        }
        if let Err(m) = k.validate() {
            problems.push(bad(subject, m));
            continue;
        }
        index.push(
            video.to_owned(),
            EgoVidClip { name: format!("{video}_{s}_{e}").into(), start_frame: s, end_frame: e, k, fps: None, cost: None },
        );
    }
    Ok((index.finish(), problems))
}

#[cfg(test)]
mod tests {
    use super::super::npy::to_npy_f64;
    use super::*;

    #[test]
    fn a_k_entry_must_be_below_the_bound_it_names() {
        let k = |fx: f64| Intrinsics { fx, fy: 500.0, cx: 320.0, cy: 240.0 }.validate();
        assert!(k(999_999.0).is_ok());
        assert!(k(MAX_K_ENTRY).unwrap_err().contains("below 1000000"), "{:?}", k(MAX_K_ENTRY));
    }

    #[test]
    fn clip_names_split_from_the_right() {
        assert_eq!(parse_clip_name("a_b-c_10_99"), Some(("a_b-c".into(), 10, 99)));
        assert_eq!(parse_clip_name("abc_10"), None);
        assert_eq!(parse_clip_name("abc_99_10"), None);
    }

    #[test]
    fn poses_tree_reads_good_and_reports_bad() {
        let dir = tempfile::tempdir().unwrap();
        let poses = dir.path().join("poses");
        let good = poses.join("vid1_0_90");
        std::fs::create_dir_all(&good).unwrap();
        std::fs::write(good.join("intri.npy"), to_npy_f64(&[3, 3], &[400., 0., 360., 0., 410., 270., 0., 0., 1.])).unwrap();
        let broken = poses.join("vid1_90_180");
        std::fs::create_dir_all(&broken).unwrap();
        std::fs::write(broken.join("intri.npy"), b"not numpy").unwrap();
        std::fs::create_dir_all(poses.join("vid2_5_1")).unwrap();
        let (idx, probs) = read_intrinsics(&poses, None).unwrap();
        assert_eq!(idx.len(), 1);
        assert_eq!(idx.by_video["vid1"][0].k.fx, 400.0);
        assert_eq!(probs.len(), 2);
        assert!(probs.iter().any(|p| p.subject.contains("vid1_90_180/intri.npy") && p.message.contains("magic")));
    }

    #[test]
    fn cost_and_metadata_fps() {
        let dir = tempfile::tempdir().unwrap();
        let poses = dir.path().join("poses");
        let k = to_npy_f64(&[3, 3], &[400., 0., 360., 0., 410., 270., 0., 0., 1.]);
        for (name, cost) in [("v_0_90", Some("12.5\n")), ("v_90_180", Some("63.0")), ("v_180_270", None)] {
            std::fs::create_dir_all(poses.join(name)).unwrap();
            std::fs::write(poses.join(name).join("intri.npy"), &k).unwrap();
            if let Some(c) = cost {
                std::fs::write(poses.join(name).join("cost.txt"), c).unwrap();
            }
        }
        let (idx, probs) = read_intrinsics(&poses, None).unwrap();
        assert_eq!((idx.len(), probs.len()), (3, 0));
        let (mut idx, probs) = read_intrinsics(&poses, Some(50.0)).unwrap();
        assert_eq!(idx.by_video["v"].iter().map(|c| &*c.name).collect::<Vec<_>>(), vec!["v_0_90"]);
        assert_eq!(idx.by_video["v"][0].cost, Some(12.5));
        assert_eq!(probs.len(), 2, "{probs:?}");
        let meta = dir.path().join("egovid-kinematic.csv");
        std::fs::write(&meta, "video_id,frame_num,fps,name\nv_0_90,90,24.0,\"walks, then stops\"\nw_0_10,10,30,x\n").unwrap();
        assert!(apply_metadata(&mut idx, &meta).unwrap().is_empty());
        assert_eq!(idx.by_video["v"][0].fps, Some(24.0));
    }

    #[test]
    fn flat_csv_rows() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("k.csv");
        std::fs::write(&p, "video_uid,start_frame,end_frame,fx,fy,cx,cy\nv,0,90,400,400,360,270\nv,90,x,1,1,1,1\nv,0,9,-1,1,1,1\n")
            .unwrap();
        let (idx, probs) = read_intrinsics(&p, None).unwrap();
        assert_eq!(idx.len(), 1);
        assert_eq!(probs.len(), 2);
        assert!(probs[1].message.contains("positive"));
    }
}
