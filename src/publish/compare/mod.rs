//! `egohafl compare A B`: two datasets clip by clip, to see what a re-annotation changed (a new HaMeR,
//! new intrinsics, new captions).
//!
//! Contract: clips are matched by uid; within a clip, frames by position (0..16) and hands within a
//! frame by side, then by nearest box centre (greedy, in A's order). Every field both hands hold is
//! compared value by value: a value differs when its bits differ, and the report keeps the largest and
//! mean absolute difference per field and the first uids (in uid order) of the clips where it
//! differs. Clip fields (split, video, times, caption, K, frame size) are compared per clip, times at
//! the release's float32 precision. A uid present more than once on a side is a difference, named. A
//! hand whose 3D one side has and the other lacks is counted apart. A side that is not an egohafl
//! dataset but a clip list (the Hub release's Parquet, in `data/` or in the folder itself, or SFHand's
//! `EgoHaFL_{train,test}.csv`, the split from each file's name) is read as the build reads it
//! (`inputs::clip_list`: an export's CSV holds SFHand's window of each clip, egohafl's own Parquet its
//! `clip_start`, `clip_end`) and compared clip by clip only: its window against the other side's
//! annotated window, caption and K; the report says its hands were not compared. A row a side's reader refuses (a clip list's bad row) is counted and named on its
//! side (`refused_a` / `refused_b`), and makes the two differ: a comparison never says `identical`
//! while a side lost a row.
//!
//! Neither side is held: each is streamed into an external sort by uid (`util::extsort`, runs in
//! anonymous files of the system's temporary folder) and the two sorted streams are merged. Memory: the sort
//! budget per side and the clip pair being compared. Nothing is written beside the datasets.

use crate::dataset::read::{ReadClip, ReadError};
use crate::dataset::schema::{ClipRow, HandRow};
use crate::report::uid_list;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

mod side;
use side::{next_group, read_side, Kind, Side};

/// How many uids are listed per difference by default.
pub const LISTED_UIDS: usize = 10;
/// Bytes of clips each side's sort holds in memory before it spills a run.
const SORT_BUDGET: usize = 128 << 20;

#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error(transparent)]
    List(#[from] crate::inputs::InputError),
    #[error(
        "{path} is not something compare reads: an egohafl dataset folder (data/*.parquet with egohafl's schema), a folder of the Hub release's Parquet clip lists, or SFHand's EgoHaFL_train.csv / EgoHaFL_test.csv (a folder holding them, or one CSV){found}"
    )]
    NotASide { path: PathBuf, found: String },
    #[error("compare needs temporary space to sort the clips by uid (under {dir})")]
    Sort { dir: PathBuf, source: std::io::Error },
}

/// The clips of one difference: how many, and the first uids (uid order).
pub use crate::report::Clips;

/// The differences of one field over every matched hand.
#[derive(Debug, Default, Clone, PartialEq, serde::Serialize)]
pub struct FieldDiff {
    pub values: u64,
    pub differing: u64,
    pub max_abs: f64,
    sum_abs: f64,
    /// The clips where a value of this field differs.
    pub differing_clips: Clips,
}

impl FieldDiff {
    /// Adds one hand's values; returns whether any differed.
    fn add(&mut self, a: &[f32], b: &[f32]) -> bool {
        let before = self.differing;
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
        self.differing > before
    }

    pub fn mean_abs(&self) -> f64 {
        if self.values == 0 {
            0.0
        } else {
            self.sum_abs / self.values as f64
        }
    }
}

/// The clip-level fields compared, in report order.
pub const CLIP_FIELDS: [&str; 6] = ["split", "video_id", "times", "caption", "k", "frame_size"];
/// The hand-level differences that are not values of a field, in report order.
pub const HAND_SETS: [&str; 4] = ["hands_only_in_a", "hands_only_in_b", "3d_only_in_a", "3d_only_in_b"];

/// What `compare` found. Counts keep their names from before the uid lists (`only_a`, `hands_only_a`,
/// ...), so scripts that read the JSON keep working; each list holds the first uids, in uid order.
#[derive(Debug, Default, Clone, PartialEq, serde::Serialize)]
pub struct Comparison {
    pub clips_a: usize,
    pub clips_b: usize,
    pub clips_both: usize,
    pub only_a: usize,
    pub only_b: usize,
    pub only_a_uids: Vec<String>,
    pub only_b_uids: Vec<String>,
    /// Extra copies of a uid on one side (a uid twice is one extra), and those uids.
    pub duplicates_a: usize,
    pub duplicates_b: usize,
    pub duplicates_a_uids: Vec<String>,
    pub duplicates_b_uids: Vec<String>,
    /// Clips in both whose split, video, times, caption, K or frame size differ.
    pub clips_meta_differ: usize,
    /// Per clip field ([`CLIP_FIELDS`]): the clips where it differs.
    pub clip_fields: BTreeMap<&'static str, Clips>,
    pub clips_hands_differ: usize,
    pub clips_hands_differ_uids: Vec<String>,
    pub hands_a: u64,
    pub hands_b: u64,
    pub hands_matched: u64,
    pub hands_only_a: u64,
    pub hands_only_b: u64,
    /// Matched hands with 3D on one side only.
    pub hands_3d_only_a: u64,
    pub hands_3d_only_b: u64,
    /// Per [`HAND_SETS`] entry: the clips holding such hands.
    pub hand_clips: BTreeMap<&'static str, Clips>,
    pub fields: BTreeMap<&'static str, FieldDiff>,
    /// Rows of a side that its reader refused (a clip list's bad rows: no uid, a bad id, a caption that
    /// does not parse, ...): counted, the first named (`subject: message`). Any makes the two differ.
    pub refused_a: usize,
    pub refused_b: usize,
    pub refused_a_rows: Vec<String>,
    pub refused_b_rows: Vec<String>,
    /// False when a side is a clip list without egohafl's annotation: hands were not compared.
    pub hands_compared: bool,
    /// How many uids each list holds at most.
    pub listed: usize,
}

/// Counts a clip into a count and its uid list.
fn note(n: &mut usize, uids: &mut Vec<String>, uid: &str, listed: usize) {
    *n += 1;
    if uids.len() < listed {
        uids.push(uid.to_owned());
    }
}

impl Comparison {
    /// Whether the two datasets hold the same clips with the same values.
    pub fn identical(&self) -> bool {
        self.only_a == 0
            && self.only_b == 0
            && self.refused_a == 0
            && self.refused_b == 0
            && self.duplicates_a == 0
            && self.duplicates_b == 0
            && self.clips_meta_differ == 0
            && self.clips_hands_differ == 0
            && self.fields.values().all(|f| f.differing == 0)
    }
}

/// Compares two datasets (or clip lists), listing up to `listed` uids per difference.
pub fn compare_dirs(a: &Path, b: &Path, listed: usize) -> Result<Comparison, CompareError> {
    let tmp = std::env::temp_dir();
    let sa = read_side(a, &tmp)?;
    let sb = read_side(b, &tmp)?;
    merge(sa, sb, listed).map_err(|source| CompareError::Sort { dir: tmp.clone(), source })
}

/// What [`for_each_pair`] hands each uid to: its copies on each side, and whether they differ.
pub type PairSink<'a> = dyn FnMut(&[ReadClip], &[ReadClip], bool) -> std::io::Result<()> + 'a;

/// Both sides merged by uid, for `report --against`: each uid's copies on either side (empty where a
/// side lacks it), and whether the first copies differ as `compare` judges them (every field; a clip
/// list's window, caption and K). Gives whether hands were compared (both sides datasets).
pub fn for_each_pair(a: &Path, b: &Path, on: &mut PairSink) -> Result<bool, CompareError> {
    let tmp = std::env::temp_dir();
    let (mut sa, mut sb) = (read_side(a, &tmp)?, read_side(b, &tmp)?);
    let times = Times::of(sa.kind, sb.kind);
    uid_pairs(&mut sa, &mut sb, &mut |ca, cb| {
        let (ca, cb) = (ca.unwrap_or_default(), cb.unwrap_or_default());
        let differ = match (ca.first(), cb.first()) {
            (Some(x), Some(y)) => {
                let mut scratch = Comparison { listed: 0, ..Default::default() };
                compare_clip(x, y, times, &mut scratch);
                !scratch.identical()
            }
            _ => false,
        };
        on(&ca, &cb, differ)
    })
    .map_err(|source| CompareError::Sort { dir: tmp.clone(), source })?;
    Ok(sa.kind == Kind::Dataset && sb.kind == Kind::Dataset)
}

/// Walks two uid-sorted sides together, handing each uid's group on either side (`None` where a side
/// lacks it) to `f`, in uid order.
#[allow(clippy::type_complexity)]
fn uid_pairs(
    a: &mut Side,
    b: &mut Side,
    f: &mut dyn FnMut(Option<Vec<ReadClip>>, Option<Vec<ReadClip>>) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let (mut ga, mut gb) = (next_group(a)?, next_group(b)?);
    loop {
        let order = match (&ga, &gb) {
            (None, None) => return Ok(()),
            (Some(_), None) => std::cmp::Ordering::Less,
            (None, Some(_)) => std::cmp::Ordering::Greater,
            (Some((ka, _)), Some((kb, _))) => ka.cmp(kb),
        };
        let ca = if order != std::cmp::Ordering::Greater { std::mem::replace(&mut ga, next_group(a)?) } else { None };
        let cb = if order != std::cmp::Ordering::Less { std::mem::replace(&mut gb, next_group(b)?) } else { None };
        f(ca.map(|g| g.1), cb.map(|g| g.1))?;
    }
}

/// Merges two uid-sorted sides.
fn merge(mut a: Side, mut b: Side, listed: usize) -> std::io::Result<Comparison> {
    let times = Times::of(a.kind, b.kind);
    let mut r = Comparison {
        clips_a: a.clips,
        clips_b: b.clips,
        refused_a: a.refused.len(),
        refused_b: b.refused.len(),
        refused_a_rows: std::mem::take(&mut a.refused).into_iter().take(listed).collect(),
        refused_b_rows: std::mem::take(&mut b.refused).into_iter().take(listed).collect(),
        hands_compared: a.kind == Kind::Dataset && b.kind == Kind::Dataset,
        listed,
        ..Default::default()
    };
    uid_pairs(&mut a, &mut b, &mut |ca, cb| {
        let uid = ca.as_ref().or(cb.as_ref()).map(|g| g[0].row.uid.clone()).unwrap_or_default();
        for _ in 1..ca.as_ref().map_or(1, Vec::len) {
            note(&mut r.duplicates_a, &mut r.duplicates_a_uids, &uid, listed);
        }
        for _ in 1..cb.as_ref().map_or(1, Vec::len) {
            note(&mut r.duplicates_b, &mut r.duplicates_b_uids, &uid, listed);
        }
        match (ca, cb) {
            (Some(x), Some(y)) => compare_clip(&x[0], &y[0], times, &mut r),
            (Some(_), None) => note(&mut r.only_a, &mut r.only_a_uids, &uid, listed),
            (None, Some(_)) => note(&mut r.only_b, &mut r.only_b_uids, &uid, listed),
            (None, None) => unreachable!("a group was taken"),
        }
        Ok(())
    })?;
    Ok(r)
}

/// Which times two sides are compared on (at float32, the release's precision, or within
/// [`SAME_SECONDS`]: a list holds its times as text or float32).
#[derive(Debug, Clone, Copy)]
enum Times {
    /// Both datasets: the caption's times and the annotated window.
    All,
    /// A clip list: the annotated window, read as the build reads the list.
    Window,
}

/// How far two times may be apart and be the same time (1 µs, as the plan's listed windows).
const SAME_SECONDS: f64 = 1e-6;

impl Times {
    fn of(a: Kind, b: Kind) -> Times {
        match (a, b) {
            (Kind::Dataset, Kind::Dataset) => Times::All,
            _ => Times::Window,
        }
    }

    fn of_clip(self, c: &ClipRow) -> Vec<f64> {
        match self {
            Times::All => vec![c.start_second, c.end_second, c.clip_start, c.clip_end],
            Times::Window => vec![c.clip_start, c.clip_end],
        }
    }

    fn same(self, a: &ClipRow, b: &ClipRow) -> bool {
        let same = |x: f64, y: f64| (x as f32).to_bits() == (y as f32).to_bits() || (x - y).abs() <= SAME_SECONDS;
        self.of_clip(a).into_iter().zip(self.of_clip(b)).all(|(x, y)| same(x, y))
    }
}

/// The clip fields of A and B that differ.
fn clip_fields_differing(a: &ReadClip, b: &ReadClip, times: Times) -> Vec<&'static str> {
    let k = |c: &ClipRow| c.k.map(|k| k.map(f32::to_bits));
    let same = [
        a.split == b.split,
        a.row.video_id == b.row.video_id,
        times.same(&a.row, &b.row),
        // A clip list holds one caption string (the sentences joined): its caption is compared as text.
        match times {
            Times::All => a.row.sentences == b.row.sentences,
            Times::Window => a.row.caption == b.row.caption,
        },
        k(&a.row) == k(&b.row),
        (a.row.vid_w, a.row.vid_h) == (b.row.vid_w, b.row.vid_h),
    ];
    CLIP_FIELDS.iter().zip(same).filter(|(_, s)| !s).map(|(n, _)| *n).collect()
}

fn compare_clip(a: &ReadClip, b: &ReadClip, times: Times, r: &mut Comparison) {
    r.clips_both += 1;
    let uid = a.row.uid.as_str();
    let differing = clip_fields_differing(a, b, times);
    if !differing.is_empty() {
        r.clips_meta_differ += 1;
    }
    for f in differing {
        r.clip_fields.entry(f).or_default().add(uid, r.listed);
    }
    if !r.hands_compared {
        return;
    }
    let mut per_clip = HandTally::default();
    compare_hands(&a.row, &b.row, r, &mut per_clip);
    let listed = r.listed;
    let mut any = false;
    let [a_only, b_only, a3, b3] = per_clip.sets;
    r.hands_only_a += a_only;
    r.hands_only_b += b_only;
    r.hands_3d_only_a += a3;
    r.hands_3d_only_b += b3;
    for (set, n) in HAND_SETS.iter().zip(per_clip.sets) {
        if n > 0 {
            any = true;
            r.hand_clips.entry(set).or_default().add(uid, listed);
        }
    }
    for name in per_clip.fields {
        any = true;
        r.fields.get_mut(name).expect("counted").differing_clips.add(uid, listed);
    }
    if any {
        note(&mut r.clips_hands_differ, &mut r.clips_hands_differ_uids, uid, listed);
    }
}

/// One clip's hand differences: counts per [`HAND_SETS`] entry and the fields with a differing value.
#[derive(Default)]
struct HandTally {
    sets: [u64; 4],
    fields: std::collections::BTreeSet<&'static str>,
}

fn compare_hands(ca: &ClipRow, cb: &ClipRow, r: &mut Comparison, t: &mut HandTally) {
    for (i, fa) in ca.frames.iter().enumerate() {
        let hb: &[HandRow] = cb.frames.get(i).map_or(&[], |f| &f.hands);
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
                t.sets[0] += 1;
                continue;
            };
            used[j] = true;
            r.hands_matched += 1;
            compare_hand(ha, hbj, r, t);
        }
        t.sets[1] += used.iter().filter(|u| !**u).count() as u64;
    }
    for fb in cb.frames.iter().skip(ca.frames.len()) {
        r.hands_b += fb.hands.len() as u64;
        t.sets[1] += fb.hands.len() as u64;
    }
}

fn compare_hand(ha: &HandRow, hb: &HandRow, r: &mut Comparison, t: &mut HandTally) {
    let mut field = |name: &'static str, a: &[f32], b: &[f32]| {
        if r.fields.entry(name).or_default().add(a, b) {
            t.fields.insert(name);
        }
    };
    field("box_center", &ha.box_center, &hb.box_center);
    field("box_size", &[ha.box_size], &[hb.box_size]);
    field("keypoints_2d", ha.keypoints_2d.as_flattened(), hb.keypoints_2d.as_flattened());
    match (ha.camera_t.is_some(), hb.camera_t.is_some()) {
        (true, false) => t.sets[2] += 1,
        (false, true) => t.sets[3] += 1,
        _ => {}
    }
    if let (Some(x), Some(y)) = (&ha.camera_t, &hb.camera_t) {
        field("camera_t", x, y);
    }
    if let (Some(x), Some(y)) = (&ha.keypoints_3d, &hb.keypoints_3d) {
        field("keypoints_3d", x, y);
    }
    if let (Some(x), Some(y)) = (&ha.mano, &hb.mano) {
        field("mano.global_orient", &x.0, &y.0);
        field("mano.hand_pose", &x.1, &y.1);
        field("mano.betas", &x.2, &y.2);
    }
}

fn dist(a: &HandRow, b: &HandRow) -> f64 {
    let (dx, dy) = ((a.box_center[0] - b.box_center[0]) as f64, (a.box_center[1] - b.box_center[1]) as f64);
    dx * dx + dy * dy
}

/// The comparison as a person reads it.
pub fn render(c: &Comparison) -> String {
    let mut s = String::new();
    let line = |s: &mut String, what: &str, n: u64, uids: &[String]| {
        if n > 0 {
            *s += &format!("  {what} ({n}): {}\n", uid_list(n, uids));
        }
    };
    s += &format!(
        "clips: A {}  B {}  both {}  only A {}  only B {}  refused rows A {}  B {}\n",
        c.clips_a, c.clips_b, c.clips_both, c.only_a, c.only_b, c.refused_a, c.refused_b
    );
    line(&mut s, "rows of A its reader refused (not compared)", c.refused_a as u64, &c.refused_a_rows);
    line(&mut s, "rows of B its reader refused (not compared)", c.refused_b as u64, &c.refused_b_rows);
    line(&mut s, "only in A", c.only_a as u64, &c.only_a_uids);
    line(&mut s, "only in B", c.only_b as u64, &c.only_b_uids);
    line(&mut s, "uids more than once in A", c.duplicates_a as u64, &c.duplicates_a_uids);
    line(&mut s, "uids more than once in B", c.duplicates_b as u64, &c.duplicates_b_uids);
    s += &format!("clips in both whose split, video, times, caption, K or frame size differ: {}\n", c.clips_meta_differ);
    for f in CLIP_FIELDS {
        if let Some(x) = c.clip_fields.get(f) {
            line(&mut s, f, x.clips, &x.uids);
        }
    }
    s += &format!("clips in both whose hands differ: {}\n", c.clips_hands_differ);
    line(&mut s, "hands differ", c.clips_hands_differ as u64, &c.clips_hands_differ_uids);
    if !c.hands_compared {
        s += "hands: not compared (a side is a clip list without egohafl's annotation; its times, captions and K are compared)\n";
    }
    s += &format!(
        "hands: A {}  B {}  matched {}  only A {}  only B {}  3D only in A {}  3D only in B {}\n",
        c.hands_a, c.hands_b, c.hands_matched, c.hands_only_a, c.hands_only_b, c.hands_3d_only_a, c.hands_3d_only_b
    );
    for set in HAND_SETS {
        if let Some(x) = c.hand_clips.get(set) {
            line(&mut s, &format!("clips with {set}"), x.clips, &x.uids);
        }
    }
    s += "| field | values | differing | max abs | mean abs | clips | first clips |\n|---|---|---|---|---|---|---|\n";
    for (name, f) in &c.fields {
        s += &format!(
            "| {name} | {} | {} | {:.3e} | {:.3e} | {} | {} |\n",
            f.values,
            f.differing,
            f.max_abs,
            f.mean_abs(),
            f.differing_clips.clips,
            f.differing_clips.named()
        );
    }
    s += if c.identical() { "identical\n" } else { "different\n" };
    s
}

#[cfg(test)]
mod tests {
    use super::side::pushed;
    use super::*;
    use crate::dataset::schema::FrameRow;
    use crate::util::extsort::Sorter;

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

    /// A side of these clips, sorted as `read_side` sorts (a tiny budget: several runs).
    fn side(clips: &[ReadClip], dir: &Path) -> Side {
        let mut s = Sorter::new(dir, 200).unwrap();
        for c in clips {
            pushed(&mut s, c).unwrap();
        }
        Side { kind: Kind::Dataset, clips: clips.len(), refused: Vec::new(), sorted: s.finish().unwrap() }
    }

    fn compare(a: &[ReadClip], b: &[ReadClip]) -> Comparison {
        let dir = tempfile::tempdir().unwrap();
        merge(side(a, &dir.path().join("a")), side(b, &dir.path().join("b")), LISTED_UIDS).unwrap()
    }

    #[test]
    fn a_row_a_reader_refused_makes_the_sides_differ_and_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let a = vec![clip("x", vec![])];
        let mut b = side(&a, &dir.path().join("b"));
        b.refused.push("list.csv:3: window 15.2..14.2 does not run forwards".into());
        let c = merge(side(&a, &dir.path().join("a")), b, LISTED_UIDS).unwrap();
        assert_eq!((c.clips_both, c.only_a, c.only_b), (1, 0, 0), "every row read is in both");
        assert_eq!((c.refused_a, c.refused_b), (0, 1));
        assert!(!c.identical(), "a refused row is a difference");
        let text = render(&c);
        assert!(text.contains("rows of B its reader refused (not compared) (1): list.csv:3: window"), "{text}");
        assert!(text.ends_with("different\n"), "{text}");
    }

    #[test]
    fn a_dataset_equals_itself() {
        let a = vec![clip("x", vec![hand(true, 5.0, Some(0.5)), hand(false, 9.0, None)]), clip("w", vec![])];
        let c = compare(&a, &a);
        assert!(c.identical(), "{c:?}");
        assert_eq!((c.clips_both, c.hands_matched), (2, 2));
    }

    #[test]
    fn differences_are_counted_where_they_are_and_named() {
        let a = vec![clip("x", vec![hand(true, 5.0, Some(0.5)), hand(false, 9.0, None)]), clip("only-a", vec![])];
        let b =
            vec![clip("x", vec![hand(true, 5.0, Some(0.75)), hand(false, 9.0, Some(1.0)), hand(true, 90.0, None)]), clip("only-b", vec![])];
        let c = compare(&a, &b);
        assert_eq!((c.only_a, c.only_b, c.clips_both), (1, 1, 1));
        assert_eq!((c.hands_matched, c.hands_only_b, c.hands_3d_only_b), (2, 1, 1));
        assert_eq!(c.hand_clips["3d_only_in_b"].uids, ["x"]);
        assert_eq!(c.fields["camera_t"].differing, 1);
        assert_eq!(c.fields["camera_t"].differing_clips.uids, ["x"]);
        assert!((c.fields["camera_t"].max_abs - 0.25).abs() < 1e-9);
        assert_eq!(c.fields["keypoints_2d"].differing, 0);
        assert!(c.fields["keypoints_2d"].differing_clips.uids.is_empty());
        assert_eq!(c.clips_hands_differ_uids, ["x"]);
        assert!(!c.identical());
        let text = render(&c);
        assert!(text.contains("only in A (1): only-a") && text.contains("| camera_t | 3 | 1 |"), "{text}");
    }

    #[test]
    fn a_uid_twice_is_a_difference_and_times_compare_at_float32() {
        let mut dup = clip("x", vec![]);
        dup.row.caption = "other".into();
        dup.row.sentences = vec!["other".into()];
        let a = vec![clip("x", vec![]), clip("y", vec![])];
        let c = compare(&a, &[clip("x", vec![]), dup, clip("y", vec![])]);
        assert_eq!((c.duplicates_b, c.duplicates_b_uids.as_slice()), (1, &["x".to_owned()][..]));
        assert!(!c.identical());
        // A window a float32 cannot tell apart is the same window.
        let mut near = clip("y", vec![]);
        near.row.clip_end = 3.0 + 1e-9;
        let c = compare(&a, &[clip("x", vec![]), near.clone()]);
        assert!(c.identical(), "{c:?}");
        near.row.clip_end = 3.01;
        let c = compare(&a, &[clip("x", vec![]), near]);
        assert_eq!(c.clip_fields["times"].uids, ["y"]);
    }
}
