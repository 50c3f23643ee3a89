//! stats: what one dataset's clips say, gathered a clip at a time. [`Gather::add`] counts each clip
//! per split, pushes the values each distribution is drawn from into [`Values`] files, and sends one
//! small record per clip to an external sort by video ([`crate::util::extsort`]); [`Gather::finish`]
//! merges those records a video at a time into the per-video numbers (clips per video, the box-versus-
//! depth outliers, the worst videos), keeping only the few it names. Memory: the counters, the values'
//! buffers and the sort's budget, whatever the number of clips or videos.
//!
//! Definitions (docs/operations.md, "Reading a report", says what each figure shows):
//! - depth: `camera_t[2]` (m) of every hand with 3D; box size: `box_size` (px) of every hand;
//!   reprojection error: `reprojection_error` (px) of every hand with 3D; caption words: Python's
//!   `len(caption.split())`; hands per frame: the hands of each annotated frame.
//! - box versus depth: each hand with 3D and a K is a point (`fx / z`, `box_size`); a hand of apparent
//!   size S metres lies on the line `box_size = S fx / z`. Its implied size is `box_size z / fx` (m).
//!   A video whose geometric-mean implied size is more than [`OUTLIER_RATIO`] times the dataset's median
//!   (or less than its inverse) is an outlier, named when it has at least [`OUTLIER_MIN_HANDS`] such hands.
//! - jitter: a hand is followed over a clip's frames while each consecutive frame holds exactly one
//!   hand of its side; over each run of at least 3 frames, the high-pass residual of a series is
//!   `h_t = x_t - (x_{t-1} + x_{t+1}) / 2` and the run's jitter is `sqrt(mean_t |h_t|^2)`: of the box
//!   centre (px, 2D) and, over runs whose hands all have 3D, of `camera_t` (mm, 3D). Per video, the same
//!   root mean square pooled over every residual of its runs.

use super::values::Values;
use crate::dataset::read::ReadClip;
use crate::util::extsort::Sorter;
use std::collections::BTreeMap;
use std::io;
use std::path::Path;

/// How far a video's implied hand size may be from the dataset's median before it is an outlier.
pub const OUTLIER_RATIO: f64 = 1.5;
/// The hands with 3D an outlier video needs to be named.
pub const OUTLIER_MIN_HANDS: u64 = 5;
/// Videos named per table (worst videos, outliers).
pub const NAMED: usize = 10;
/// Bytes of per-clip records the sort by video holds in memory.
const SORT_BUDGET: usize = 8 << 20;

/// A split's counts.
#[derive(Debug, Default, Clone, PartialEq, serde::Serialize)]
pub struct Counts {
    pub clips: u64,
    pub videos: u64,
    pub frames: u64,
    pub frames_with_hands: u64,
    pub hands: u64,
    pub right: u64,
    pub left: u64,
    pub hands_3d: u64,
    /// Hands whose 3D was rejected, by reason (`rejection`).
    pub rejections: BTreeMap<String, u64>,
}

impl Counts {
    fn add(&mut self, o: &Counts) {
        self.clips += o.clips;
        self.videos += o.videos;
        self.frames += o.frames;
        self.frames_with_hands += o.frames_with_hands;
        self.hands += o.hands;
        self.right += o.right;
        self.left += o.left;
        self.hands_3d += o.hands_3d;
        for (r, n) in &o.rejections {
            *self.rejections.entry(r.clone()).or_default() += n;
        }
    }
}

/// One clip's share of its video's numbers (the sort's value).
#[derive(Debug, Default, Clone, serde::Serialize, serde::Deserialize)]
struct ClipAgg {
    split: String,
    uid: String,
    hands: u64,
    rejected: u64,
    reproj_sum: f64,
    reproj_n: u64,
    jitter_box: (f64, u64),
    jitter_cam: (f64, u64),
    log_size: (f64, u64),
}

/// A video's numbers, merged from its clips.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct VideoRow {
    pub video: String,
    pub clips: u64,
    pub hands: u64,
    pub rejected: u64,
    pub rejection_rate: f64,
    pub reprojection_error_px: f64,
    pub jitter_box_px: f64,
    pub jitter_camera_mm: f64,
    /// Geometric mean of its hands' implied size (m), and its ratio to the dataset's median.
    pub implied_size_m: f64,
    pub size_ratio: f64,
    /// The clip where this table's number is worst, and that number.
    pub worst_clip: String,
    pub worst_value: f64,
}

/// The distributions' values of one side.
pub struct Gathered {
    pub counts: BTreeMap<String, Counts>,
    /// Each annotated frame's number of hands.
    pub hands_per_frame: Values<1>,
    /// Depths per split, and of every split.
    pub depth: BTreeMap<String, Values<1>>,
    pub depth_all: Values<1>,
    pub box_size: Values<1>,
    pub reprojection: Values<1>,
    pub caption_words: Values<1>,
    pub jitter_box: Values<1>,
    pub jitter_camera: Values<1>,
    pub implied_size: Values<1>,
    /// `(fx / z, box_size)` of every hand with 3D and a K.
    pub box_depth: Values<2>,
    pub clips_per_video: Values<1>,
    /// Per-video jitter (box px, camera mm), pooled over its runs.
    pub video_jitter_box: Values<1>,
    pub video_jitter_camera: Values<1>,
    /// The worst videos by each measure ([`WORST`]), and the outliers of the box-versus-depth check.
    pub worst: BTreeMap<&'static str, Vec<VideoRow>>,
    pub outliers: Vec<VideoRow>,
    pub outlier_videos: u64,
    pub median_size_m: f64,
    /// Videos of the side (a video in both splits is one).
    pub videos: u64,
}

/// The measures videos are ranked by, worst first.
pub const WORST: [&str; 4] = ["rejection_rate", "reprojection_error_px", "jitter_box_px", "jitter_camera_mm"];

/// A side being gathered.
pub struct Gather {
    g: Gathered,
    videos: Sorter,
    /// Where the value files go.
    tmp: std::path::PathBuf,
}

/// One series' high-pass residuals over runs of consecutive present frames: per run, the run's
/// `(sum |h|^2, count)` (runs of fewer than 3 frames have none).
fn residuals<const D: usize>(series: &[Option<[f64; D]>]) -> Vec<(f64, u64)> {
    let mut runs = Vec::new();
    let mut i = 0;
    while i < series.len() {
        if series[i].is_none() {
            i += 1;
            continue;
        }
        let start = i;
        while i < series.len() && series[i].is_some() {
            i += 1;
        }
        let run: Vec<[f64; D]> = series[start..i].iter().map(|p| p.expect("in the run")).collect();
        if run.len() >= 3 {
            let (mut sq, mut n) = (0.0, 0);
            for t in 1..run.len() - 1 {
                sq += (0..D).map(|d| (run[t][d] - (run[t - 1][d] + run[t + 1][d]) / 2.0).powi(2)).sum::<f64>();
                n += 1;
            }
            runs.push((sq, n));
        }
    }
    runs
}

impl Gather {
    pub fn new(tmp: &Path) -> io::Result<Gather> {
        let v1 = || Values::new(tmp);
        Ok(Gather {
            g: Gathered {
                counts: BTreeMap::new(),
                hands_per_frame: v1(),
                depth: BTreeMap::new(),
                depth_all: v1(),
                box_size: v1(),
                reprojection: v1(),
                caption_words: v1(),
                jitter_box: v1(),
                jitter_camera: v1(),
                implied_size: v1(),
                box_depth: Values::new(tmp),
                clips_per_video: v1(),
                video_jitter_box: v1(),
                video_jitter_camera: v1(),
                worst: BTreeMap::new(),
                outliers: Vec::new(),
                outlier_videos: 0,
                median_size_m: f64::NAN,
                videos: 0,
            },
            videos: Sorter::new(tmp, SORT_BUDGET)?,
            tmp: tmp.to_path_buf(),
        })
    }

    /// Counts one clip.
    pub fn add(&mut self, c: &ReadClip) -> io::Result<()> {
        let tmp = &self.tmp;
        let g = &mut self.g;
        let row = &c.row;
        let counts = g.counts.entry(c.split.clone()).or_default();
        counts.clips += 1;
        g.caption_words.push([row.caption.split_whitespace().count() as f64])?;
        let depth = g.depth.entry(c.split.clone()).or_insert_with(|| Values::new(tmp));
        let fx = row.k.map(|k| k[0] as f64).filter(|f| *f > 0.0);
        let mut agg = ClipAgg { split: c.split.clone(), uid: row.uid.clone(), ..Default::default() };
        for f in &row.frames {
            counts.frames += 1;
            let n = f.hands.len();
            g.hands_per_frame.push([n as f64])?;
            counts.frames_with_hands += u64::from(n > 0);
            for h in &f.hands {
                counts.hands += 1;
                agg.hands += 1;
                if h.is_right {
                    counts.right += 1;
                } else {
                    counts.left += 1;
                }
                g.box_size.push([h.box_size as f64])?;
                if let Some(r) = h.rejection {
                    *counts.rejections.entry(r.as_str().to_owned()).or_default() += 1;
                    agg.rejected += 1;
                }
                let Some(t) = h.camera_t else { continue };
                counts.hands_3d += 1;
                let z = t[2] as f64;
                depth.push([z])?;
                g.depth_all.push([z])?;
                if let Some(e) = h.reprojection_error {
                    g.reprojection.push([e as f64])?;
                    agg.reproj_sum += e as f64;
                    agg.reproj_n += 1;
                }
                if let Some(fx) = fx.filter(|_| z > 0.0) {
                    g.box_depth.push([fx / z, h.box_size as f64])?;
                    let size = h.box_size as f64 * z / fx;
                    if size > 0.0 && size.is_finite() {
                        g.implied_size.push([size])?;
                        agg.log_size.0 += size.ln();
                        agg.log_size.1 += 1;
                    }
                }
            }
        }
        for right in [true, false] {
            fn one(f: &crate::dataset::schema::FrameRow, right: bool) -> Option<&crate::dataset::schema::HandRow> {
                let mut of_side = f.hands.iter().filter(|h| h.is_right == right);
                match (of_side.next(), of_side.next()) {
                    (Some(h), None) => Some(h),
                    _ => None,
                }
            }
            let followed: Vec<Option<&crate::dataset::schema::HandRow>> = row.frames.iter().map(|f| one(f, right)).collect();
            let boxes: Vec<Option<[f64; 2]>> =
                followed.iter().map(|h| h.map(|h| [h.box_center[0] as f64, h.box_center[1] as f64])).collect();
            let cams: Vec<Option<[f64; 3]>> = followed
                .iter()
                .map(|h| h.and_then(|h| h.camera_t).map(|t| [t[0] as f64 * 1e3, t[1] as f64 * 1e3, t[2] as f64 * 1e3]))
                .collect();
            for (sq, n) in residuals(&boxes) {
                g.jitter_box.push([(sq / n as f64).sqrt()])?;
                agg.jitter_box.0 += sq;
                agg.jitter_box.1 += n;
            }
            for (sq, n) in residuals(&cams) {
                g.jitter_camera.push([(sq / n as f64).sqrt()])?;
                agg.jitter_cam.0 += sq;
                agg.jitter_cam.1 += n;
            }
        }
        let value = postcard::to_stdvec(&agg).map_err(io::Error::other)?;
        self.videos.push(row.video_id.as_bytes().to_vec(), value)
    }

    /// Merges the per-clip records a video at a time; gives every number of this side.
    pub fn finish(self) -> io::Result<Gathered> {
        let Gather { mut g, videos, .. } = self;
        g.median_size_m = g.implied_size.quantiles(0, &[0.5])?[0];
        let mut sorted = videos.finish()?;
        while let Some((video, values)) = sorted.next_group()? {
            let clips: Vec<ClipAgg> = values.iter().map(|v| postcard::from_bytes(v).map_err(io::Error::other)).collect::<Result<_, _>>()?;
            g.videos += 1;
            let mut splits: Vec<&str> = clips.iter().map(|c| c.split.as_str()).collect();
            splits.sort_unstable();
            splits.dedup();
            for s in splits {
                g.counts.entry(s.to_owned()).or_default().videos += 1;
            }
            g.clips_per_video.push([clips.len() as f64])?;
            let total = clips.iter().fold(ClipAgg::default(), |t, c| t.plus(c));
            let implied = mean(total.log_size).exp();
            let base = VideoRow {
                video: String::from_utf8_lossy(&video).into_owned(),
                clips: clips.len() as u64,
                hands: total.hands,
                rejected: total.rejected,
                rejection_rate: total.measure("rejection_rate"),
                reprojection_error_px: total.measure("reprojection_error_px"),
                jitter_box_px: total.measure("jitter_box_px"),
                jitter_camera_mm: total.measure("jitter_camera_mm"),
                implied_size_m: implied,
                size_ratio: implied / g.median_size_m,
                worst_clip: String::new(),
                worst_value: f64::NAN,
            };
            g.video_jitter_box.push([base.jitter_box_px])?;
            g.video_jitter_camera.push([base.jitter_camera_mm])?;
            for measure in WORST {
                // Its worst clip: the highest value, the smallest uid among equals.
                let of = |c: &ClipAgg| c.measure(measure);
                let worst_clip =
                    clips.iter().filter(|c| of(c).is_finite()).max_by(|a, b| of(a).total_cmp(&of(b)).then_with(|| b.uid.cmp(&a.uid)));
                match worst_clip {
                    Some(c) if base.measure(measure) > 0.0 => {
                        let row = VideoRow { worst_clip: c.uid.clone(), worst_value: of(c), ..base.clone() };
                        keep_top(g.worst.entry(measure).or_default(), row, |r| r.measure(measure));
                    }
                    _ => {}
                }
            }
            if total.log_size.1 >= OUTLIER_MIN_HANDS && (base.size_ratio > OUTLIER_RATIO || base.size_ratio < 1.0 / OUTLIER_RATIO) {
                g.outlier_videos += 1;
                keep_top(&mut g.outliers, base, |r| r.size_ratio.ln().abs());
            }
        }
        Ok(g)
    }
}

fn mean((s, n): (f64, u64)) -> f64 {
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

fn rms((sq, n): (f64, u64)) -> f64 {
    mean((sq, n)).sqrt()
}

fn add((a, n): (f64, u64), (b, m): (f64, u64)) -> (f64, u64) {
    (a + b, n + m)
}

impl ClipAgg {
    /// This record and `o` together (a video's records summed).
    fn plus(self, o: &ClipAgg) -> ClipAgg {
        ClipAgg {
            split: self.split,
            uid: self.uid,
            hands: self.hands + o.hands,
            rejected: self.rejected + o.rejected,
            reproj_sum: self.reproj_sum + o.reproj_sum,
            reproj_n: self.reproj_n + o.reproj_n,
            jitter_box: add(self.jitter_box, o.jitter_box),
            jitter_cam: add(self.jitter_cam, o.jitter_cam),
            log_size: add(self.log_size, o.log_size),
        }
    }

    /// One of [`WORST`]'s measures of these clips (NaN where they have no such value).
    fn measure(&self, m: &str) -> f64 {
        match m {
            "rejection_rate" if self.hands > 0 => self.rejected as f64 / self.hands as f64,
            "rejection_rate" => 0.0,
            "reprojection_error_px" => mean((self.reproj_sum, self.reproj_n)),
            "jitter_box_px" => rms(self.jitter_box),
            _ => rms(self.jitter_cam),
        }
    }
}

impl VideoRow {
    /// One of [`WORST`]'s measures (any other name: the box-versus-depth ratio).
    pub fn measure(&self, m: &str) -> f64 {
        match m {
            "rejection_rate" => self.rejection_rate,
            "reprojection_error_px" => self.reprojection_error_px,
            "jitter_box_px" => self.jitter_box_px,
            "jitter_camera_mm" => self.jitter_camera_mm,
            _ => self.size_ratio,
        }
    }
}

/// Keeps `row` among the [`NAMED`] highest by `by` (ties: the smaller video id first).
fn keep_top(rows: &mut Vec<VideoRow>, row: VideoRow, by: impl Fn(&VideoRow) -> f64) {
    rows.push(row);
    rows.sort_by(|a, b| by(b).total_cmp(&by(a)).then_with(|| a.video.cmp(&b.video)));
    rows.truncate(NAMED);
}

/// The side's counts over every split (its videos: the side's distinct videos).
pub fn total(g: &Gathered) -> Counts {
    let mut all = Counts::default();
    g.counts.values().for_each(|c| all.add(c));
    all.videos = g.videos;
    all
}

#[cfg(test)]
mod tests {
    #[test]
    fn jitter_is_the_high_pass_residual_over_runs_of_three_or_more() {
        // A straight line has none; a zig-zag of amplitude a has |h| = a on every interior frame.
        let line: Vec<Option<[f64; 1]>> = (0..16).map(|t| Some([t as f64 * 3.0])).collect();
        assert_eq!(super::residuals(&line), vec![(0.0, 14)]);
        let zig: Vec<Option<[f64; 1]>> = (0..5).map(|t| Some([if t % 2 == 0 { 0.0 } else { 2.0 }])).collect();
        assert_eq!(super::residuals(&zig), vec![(12.0, 3)]);
        // A gap cuts the run; runs of two frames give nothing.
        let gap = vec![Some([0.0]), Some([1.0]), None, Some([0.0]), Some([4.0]), Some([0.0])];
        assert_eq!(super::residuals(&gap), vec![(16.0, 1)]);
    }
}
