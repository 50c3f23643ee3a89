//! `egohafl compare A B`: two datasets clip by clip, to see what a re-annotation changed (a new HaMeR,
//! new intrinsics, new captions).
//!
//! Contract: clips are matched by uid; within a clip, frames by position (0..16) and hands within a
//! frame by side, then by nearest box centre (greedy, in A's order). Every field both hands hold is
//! compared value by value: a value differs when its bits differ, and the report keeps the largest and
//! mean absolute difference per field. A hand whose 3D one side has and the other lacks is counted
//! apart. A side that is not an egohafl dataset but a clip list in the Hub release's layout (Parquet
//! with `uid, video_id, start_second, end_second, caption, fx, fy, cx, cy, vid_w, vid_h`, in `data/` or
//! in the folder itself, the split from each file's name) is compared clip by clip only, and the report
//! says its hands were not compared. Nothing is written.

use crate::dataset::read::{read_dataset, ReadClip, ReadError};
use crate::dataset::schema::{ClipRow, HandRow};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// How many uids of clips in one dataset only are listed by name.
pub const LISTED_UIDS: usize = 10;

/// The differences of one field over every matched hand.
#[derive(Debug, Default, Clone, PartialEq, serde::Serialize)]
pub struct FieldDiff {
    pub values: u64,
    pub differing: u64,
    pub max_abs: f64,
    sum_abs: f64,
}

impl FieldDiff {
    fn add(&mut self, a: &[f32], b: &[f32]) {
        for (x, y) in a.iter().zip(b) {
            self.values += 1;
            if x.to_bits() != y.to_bits() {
                self.differing += 1;
                let d = (*x as f64 - *y as f64).abs();
                if d.is_finite() {
                    self.max_abs = self.max_abs.max(d);
                    self.sum_abs += d;
                }
            }
        }
    }

    pub fn mean_abs(&self) -> f64 {
        if self.values == 0 {
            0.0
        } else {
            self.sum_abs / self.values as f64
        }
    }
}

/// What `compare` found.
#[derive(Debug, Default, Clone, PartialEq, serde::Serialize)]
pub struct Comparison {
    pub clips_a: usize,
    pub clips_b: usize,
    pub clips_both: usize,
    pub only_a: usize,
    pub only_b: usize,
    /// The first [`LISTED_UIDS`] uids of each side's own clips.
    pub only_a_uids: Vec<String>,
    pub only_b_uids: Vec<String>,
    /// Clips in both whose split, video, window, caption or K differ.
    pub clips_meta_differ: usize,
    pub clips_hands_differ: usize,
    pub hands_a: u64,
    pub hands_b: u64,
    pub hands_matched: u64,
    pub hands_only_a: u64,
    pub hands_only_b: u64,
    /// Matched hands with 3D on one side only.
    pub hands_3d_only_a: u64,
    pub hands_3d_only_b: u64,
    pub fields: BTreeMap<&'static str, FieldDiff>,
    /// False when a side is a release clip list without egohafl's annotation: hands were not compared.
    pub hands_compared: bool,
}

impl Comparison {
    /// Whether the two datasets hold the same clips with the same values.
    pub fn identical(&self) -> bool {
        self.only_a == 0
            && self.only_b == 0
            && self.clips_meta_differ == 0
            && self.clips_hands_differ == 0
            && self.fields.values().all(|f| f.differing == 0)
    }
}

/// Reads both datasets and compares them.
pub fn compare_dirs(a: &Path, b: &Path) -> Result<Comparison, ReadError> {
    let (ca, ha) = read_side(a)?;
    let (cb, hb) = read_side(b)?;
    let mut c = compare(&ca, &cb);
    c.hands_compared = ha && hb;
    Ok(c)
}

/// A side's clips, and whether they carry egohafl's annotation (else a release clip list, clips only).
fn read_side(dir: &Path) -> Result<(Vec<ReadClip>, bool), ReadError> {
    match read_dataset(dir) {
        Ok(c) => Ok((c, true)),
        // Not an egohafl dataset: a release clip list, or the dataset's own error.
        Err(e) => match read_release(dir) {
            Some(c) if !c.is_empty() => Ok((c, false)),
            _ => Err(e),
        },
    }
}

/// A Hub-release-shaped folder of Parquet clip lists (`data/*.parquet` or `*.parquet`), clips only.
fn read_release(dir: &Path) -> Option<Vec<ReadClip>> {
    let data = if dir.join("data").is_dir() { dir.join("data") } else { dir.to_path_buf() };
    let mut files: Vec<_> =
        std::fs::read_dir(&data).ok()?.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "parquet")).collect();
    files.sort();
    let mut out = Vec::new();
    for f in files {
        let split = f.file_name()?.to_string_lossy().split(['-', '_', '.']).next().unwrap_or("train").to_owned();
        let (rows, _) = crate::inputs::clip_list::read_clip_list(&f, split == "test").ok()?;
        for r in rows {
            let l = r.listed.as_deref()?;
            let (k, w, h) = match l.k {
                Some((k, w, h)) => (Some([k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32]), w as i32, h as i32),
                None => (None, 0, 0),
            };
            let row = ClipRow {
                uid: r.uid.to_string(),
                video_id: r.video_id.to_string(),
                start_second: r.start_second,
                end_second: r.end_second,
                clip_start: r.start_second,
                clip_end: l.window_end,
                caption: r.caption(),
                sentences: r.sentences.to_vec(),
                k,
                vid_w: w,
                vid_h: h,
                // Not compared: a release clip list says only the K.
                intrinsics_source: "release".into(),
                intrinsics_cost: None,
                frames: Vec::new(),
            };
            out.push(ReadClip { split: split.clone(), row });
        }
    }
    Some(out)
}

pub fn compare(a: &[ReadClip], b: &[ReadClip]) -> Comparison {
    let by_uid: HashMap<&str, &ReadClip> = b.iter().map(|c| (c.row.uid.as_str(), c)).collect();
    let in_a: std::collections::HashSet<&str> = a.iter().map(|c| c.row.uid.as_str()).collect();
    let mut r = Comparison { clips_a: a.len(), clips_b: b.len(), hands_compared: true, ..Default::default() };
    for ca in a {
        let Some(cb) = by_uid.get(ca.row.uid.as_str()) else {
            r.only_a += 1;
            if r.only_a_uids.len() < LISTED_UIDS {
                r.only_a_uids.push(ca.row.uid.clone());
            }
            continue;
        };
        r.clips_both += 1;
        if meta(ca) != meta(cb) {
            r.clips_meta_differ += 1;
        }
        let before = hand_differences(&r);
        compare_hands(&ca.row, &cb.row, &mut r);
        if hand_differences(&r) != before {
            r.clips_hands_differ += 1;
        }
    }
    for cb in b.iter().filter(|c| !in_a.contains(c.row.uid.as_str())) {
        r.only_b += 1;
        if r.only_b_uids.len() < LISTED_UIDS {
            r.only_b_uids.push(cb.row.uid.clone());
        }
    }
    r
}

/// Every hand difference counted so far: unmatched hands, 3D on one side only, differing values.
fn hand_differences(r: &Comparison) -> u64 {
    r.hands_only_a + r.hands_only_b + r.hands_3d_only_a + r.hands_3d_only_b + r.fields.values().map(|f| f.differing).sum::<u64>()
}

type Meta<'a> = (&'a str, &'a str, [u64; 4], &'a [String], Option<[u32; 4]>, i32, i32);

fn meta(c: &ReadClip) -> Meta<'_> {
    let (split, c) = (&c.split, &c.row);
    let t = [c.start_second, c.end_second, c.clip_start, c.clip_end].map(f64::to_bits);
    (split, &c.video_id, t, &c.sentences, c.k.map(|k| k.map(f32::to_bits)), c.vid_w, c.vid_h)
}

fn compare_hands(ca: &ClipRow, cb: &ClipRow, r: &mut Comparison) {
    for (t, fa) in ca.frames.iter().enumerate() {
        let hb: &[HandRow] = cb.frames.get(t).map_or(&[], |f| &f.hands);
        r.hands_a += fa.hands.len() as u64;
        r.hands_b += hb.len() as u64;
        let mut used = vec![false; hb.len()];
        for ha in &fa.hands {
            let best = hb
                .iter()
                .enumerate()
                .filter(|(j, h)| !used[*j] && h.is_right == ha.is_right)
                .min_by(|(_, x), (_, y)| dist(ha, x).total_cmp(&dist(ha, y)));
            let Some((j, hbj)) = best else {
                r.hands_only_a += 1;
                continue;
            };
            used[j] = true;
            r.hands_matched += 1;
            field(r, "box_center", &ha.box_center, &hbj.box_center);
            field(r, "box_size", &[ha.box_size], &[hbj.box_size]);
            field(r, "keypoints_2d", ha.keypoints_2d.as_flattened(), hbj.keypoints_2d.as_flattened());
            match (ha.camera_t.is_some(), hbj.camera_t.is_some()) {
                (true, false) => r.hands_3d_only_a += 1,
                (false, true) => r.hands_3d_only_b += 1,
                _ => {}
            }
            if let (Some(x), Some(y)) = (&ha.camera_t, &hbj.camera_t) {
                field(r, "camera_t", x, y);
            }
            if let (Some(x), Some(y)) = (&ha.keypoints_3d, &hbj.keypoints_3d) {
                field(r, "keypoints_3d", x, y);
            }
            if let (Some(x), Some(y)) = (&ha.mano, &hbj.mano) {
                field(r, "mano.global_orient", &x.0, &y.0);
                field(r, "mano.hand_pose", &x.1, &y.1);
                field(r, "mano.betas", &x.2, &y.2);
            }
        }
        r.hands_only_b += used.iter().filter(|u| !**u).count() as u64;
    }
    for fb in cb.frames.iter().skip(ca.frames.len()) {
        r.hands_b += fb.hands.len() as u64;
        r.hands_only_b += fb.hands.len() as u64;
    }
}

fn dist(a: &HandRow, b: &HandRow) -> f64 {
    let (dx, dy) = ((a.box_center[0] - b.box_center[0]) as f64, (a.box_center[1] - b.box_center[1]) as f64);
    dx * dx + dy * dy
}

fn field(r: &mut Comparison, name: &'static str, a: &[f32], b: &[f32]) {
    r.fields.entry(name).or_default().add(a, b);
}

/// The comparison as a person reads it.
pub fn render(c: &Comparison) -> String {
    let mut s = String::new();
    let list = |v: &[String], n: usize| if n > v.len() { format!("{} ...", v.join(", ")) } else { v.join(", ") };
    s += &format!("clips: A {}  B {}  both {}  only A {}  only B {}\n", c.clips_a, c.clips_b, c.clips_both, c.only_a, c.only_b);
    if c.only_a > 0 {
        s += &format!("  only in A: {}\n", list(&c.only_a_uids, c.only_a));
    }
    if c.only_b > 0 {
        s += &format!("  only in B: {}\n", list(&c.only_b_uids, c.only_b));
    }
    s += &format!("clips in both whose split, video, times, caption or K differ: {}\n", c.clips_meta_differ);
    s += &format!("clips in both whose hands differ: {}\n", c.clips_hands_differ);
    if !c.hands_compared {
        s += "hands: not compared (a side is a release clip list without egohafl's annotation; its times, captions and K are compared)\n";
    }
    s += &format!(
        "hands: A {}  B {}  matched {}  only A {}  only B {}  3D only in A {}  3D only in B {}\n",
        c.hands_a, c.hands_b, c.hands_matched, c.hands_only_a, c.hands_only_b, c.hands_3d_only_a, c.hands_3d_only_b
    );
    s += "| field | values | differing | max abs | mean abs |\n|---|---|---|---|---|\n";
    for (name, f) in &c.fields {
        s += &format!("| {name} | {} | {} | {:.3e} | {:.3e} |\n", f.values, f.differing, f.max_abs, f.mean_abs());
    }
    s += if c.identical() { "identical\n" } else { "different\n" };
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::schema::FrameRow;

    fn hand(right: bool, x: f32, t: Option<f32>) -> HandRow {
        HandRow {
            is_right: right,
            score: 0.9,
            handedness: 0.9,
            box_center: [x, 10.0],
            box_size: 50.0,
            camera_t: t.map(|z| [0.0, 0.0, z]),
            mano: None,
            keypoints_3d: None,
            keypoints_2d: [[x; 2]; 21],
            reprojection_error: None,
            rejection: None,
        }
    }

    fn clip(uid: &str, hands: Vec<HandRow>) -> ReadClip {
        let row = ClipRow {
            uid: uid.into(),
            video_id: "v".into(),
            start_second: 0.0,
            end_second: 3.0,
            clip_start: 0.0,
            clip_end: 3.0,
            caption: "c".into(),
            sentences: vec!["c".into()],
            k: None,
            vid_w: 960,
            vid_h: 540,
            intrinsics_source: "none".into(),
            intrinsics_cost: None,
            frames: vec![FrameRow { frame_index: 0, timestamp: 0.1, hands }],
        };
        ReadClip { split: "train".into(), row }
    }

    #[test]
    fn a_dataset_equals_itself() {
        let a = vec![clip("x", vec![hand(true, 5.0, Some(0.5)), hand(false, 9.0, None)])];
        let c = compare(&a, &a);
        assert!(c.identical(), "{c:?}");
        assert_eq!((c.clips_both, c.hands_matched), (1, 2));
    }

    #[test]
    fn differences_are_counted_where_they_are() {
        let a = vec![clip("x", vec![hand(true, 5.0, Some(0.5)), hand(false, 9.0, None)]), clip("only-a", vec![])];
        let b =
            vec![clip("x", vec![hand(true, 5.0, Some(0.75)), hand(false, 9.0, Some(1.0)), hand(true, 90.0, None)]), clip("only-b", vec![])];
        let c = compare(&a, &b);
        assert_eq!((c.only_a, c.only_b, c.clips_both), (1, 1, 1));
        assert_eq!((c.hands_matched, c.hands_only_b, c.hands_3d_only_b), (2, 1, 1));
        assert_eq!(c.fields["camera_t"].differing, 1);
        assert!((c.fields["camera_t"].max_abs - 0.25).abs() < 1e-9);
        assert_eq!(c.fields["keypoints_2d"].differing, 0);
        assert_eq!(c.clips_hands_differ, 1);
        assert!(!c.identical());
        assert!(render(&c).contains("only in A: only-a"));
    }
}
