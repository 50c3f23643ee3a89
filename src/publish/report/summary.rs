//! summary: every number a report draws, made from the gathered values ([`super::stats`]) and written
//! as `summary.json`; the page ([`super::page`]) and the card's figure draw from this alone. A
//! distribution holds its count, mean, root mean square, extremes, NumPy's 5th/50th/95th percentiles
//! and a histogram; with `--against`, the other side's histogram uses the same bins.

use super::stats::{Counts, Gathered, VideoRow};
use super::values::Values;
use crate::publish::preview::plot::round_up;
use std::collections::BTreeMap;
use std::io;

/// Bins of a real-valued histogram.
const BINS: usize = 30;
/// At most this many bins for whole numbers (larger ones are counted in `above`).
const INT_BINS: usize = 40;
/// Heatmap cells of the box-versus-depth check.
pub const HEAT: (usize, usize) = (40, 30);

/// A histogram: `counts[i]` holds the values in `[lo + i width, lo + (i + 1) width)`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Bins {
    pub lo: f64,
    pub width: f64,
    pub counts: Vec<u64>,
    pub below: u64,
    pub above: u64,
    /// Whole numbers (bins centred on them).
    pub integer: bool,
}

impl Bins {
    fn empty(lo: f64, width: f64, n: usize, integer: bool) -> Bins {
        Bins { lo, width, counts: vec![0; n], below: 0, above: 0, integer }
    }

    pub fn hi(&self) -> f64 {
        self.lo + self.width * self.counts.len() as f64
    }

    fn add(&mut self, v: f64) {
        let i = ((v - self.lo) / self.width).floor();
        if i < 0.0 {
            self.below += 1;
        } else if i >= self.counts.len() as f64 {
            self.above += 1;
        } else {
            self.counts[i as usize] += 1;
        }
    }

    pub fn total(&self) -> u64 {
        self.counts.iter().sum::<u64>() + self.below + self.above
    }
}

/// One distribution.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Dist {
    pub count: u64,
    pub mean: f64,
    pub rms: f64,
    pub min: f64,
    pub p05: f64,
    pub median: f64,
    pub p95: f64,
    pub max: f64,
    pub bins: Bins,
    /// With `--against`: the other side's values in the same bins, and its own numbers.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub other: Option<Box<Dist>>,
}

/// The bins a distribution is drawn in: whole numbers one per bin, others in [`BINS`] bins from 0
/// (or the minimum, when below 0) to a round number at or above the 99th percentile.
fn bins_for(min: f64, p99: f64, max: f64, integer: bool) -> Bins {
    if integer {
        let n = ((max.max(0.0) as usize) + 1).min(INT_BINS);
        return Bins::empty(-0.5, 1.0, n, true);
    }
    // No values (NaN), or all at the bottom: one unit from 0 (or the minimum).
    let lo = if min < 0.0 { -round_up(-min) } else { 0.0 };
    let top = if p99 > lo {
        p99
    } else if max > lo {
        max
    } else {
        lo + 1.0
    };
    let width = round_up((top - lo) / BINS as f64);
    let n = (((top - lo) / width).ceil() as usize).clamp(1, BINS + 1);
    Bins::empty(lo, width, n, false)
}

/// A distribution of `v`'s values: its numbers, and its histogram in `bins` (or its own).
pub fn dist(v: &mut Values<1>, integer: bool, bins: Option<&Bins>) -> io::Result<Dist> {
    let q = v.quantiles(0, &[0.0, 0.05, 0.5, 0.95, 0.99, 1.0])?;
    let n = v.len();
    let mut b = match bins {
        Some(b) => Bins { counts: vec![0; b.counts.len()], below: 0, above: 0, ..b.clone() },
        None => bins_for(q[0], q[4], q[5], integer),
    };
    let (mut sum, mut sq) = (0.0, 0.0);
    v.for_each(&mut |[x]| {
        sum += x;
        sq += x * x;
        b.add(x);
    })?;
    let per = |s: f64| if n == 0 { f64::NAN } else { s / n as f64 };
    Ok(Dist {
        count: n,
        mean: per(sum),
        rms: per(sq).sqrt(),
        min: q[0],
        p05: q[1],
        median: q[2],
        p95: q[3],
        max: q[5],
        bins: b,
        other: None,
    })
}

/// The box-versus-depth check: a heatmap of (`fx / z`, `box_size`) and the line of the median size.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BoxDepth {
    pub hands: u64,
    pub median_size_m: f64,
    pub outlier_ratio: f64,
    pub outlier_videos: u64,
    pub outliers: Vec<VideoRow>,
    /// Cells: `x` (px/m) from 0 by `x_width`, `y` (px) from 0 by `y_width`; `counts[y][x]`.
    pub x_width: f64,
    pub y_width: f64,
    pub counts: Vec<Vec<u64>>,
}

fn box_depth(g: &mut Gathered) -> io::Result<BoxDepth> {
    let (nx, ny) = HEAT;
    let hx = g.box_depth.quantiles(0, &[0.99])?[0];
    let hy = g.box_depth.quantiles(1, &[0.99])?[0];
    let (x_width, y_width) = (round_up(hx / nx as f64), round_up(hy / ny as f64));
    let mut counts = vec![vec![0u64; nx]; ny];
    g.box_depth.for_each(&mut |[x, y]| {
        let (i, j) = ((x / x_width).floor(), (y / y_width).floor());
        if (0.0..nx as f64).contains(&i) && (0.0..ny as f64).contains(&j) {
            counts[j as usize][i as usize] += 1;
        }
    })?;
    Ok(BoxDepth {
        hands: g.box_depth.len(),
        median_size_m: g.median_size_m,
        outlier_ratio: super::stats::OUTLIER_RATIO,
        outlier_videos: g.outlier_videos,
        outliers: g.outliers.clone(),
        x_width,
        y_width,
        counts,
    })
}

/// One side's numbers.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SideSummary {
    pub counts: BTreeMap<String, Counts>,
    pub total: Counts,
    /// Every distribution, by name ([`DISTRIBUTIONS`]; `depth_m.SPLIT` per split).
    pub distributions: BTreeMap<String, Dist>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub box_depth: Option<BoxDepth>,
    /// The worst videos per measure ([`super::stats::WORST`]).
    pub worst: BTreeMap<&'static str, Vec<VideoRow>>,
}

/// The distributions every report has, with their unit, whether they are whole numbers, and a title.
pub const DISTRIBUTIONS: [(&str, bool, &str); 11] = [
    ("hands_per_frame", true, "hands per annotated frame"),
    ("depth_m", false, "depth of the hand (camera_t z, m)"),
    ("box_size_px", false, "box size (px)"),
    ("reprojection_error_px", false, "reprojection error of the 3D joints (px)"),
    ("clips_per_video", true, "clips per video"),
    ("caption_words", true, "caption length (words)"),
    ("implied_size_m", false, "implied hand size: box_size z / fx (m)"),
    ("jitter_box_px", false, "jitter of the box centre, per followed hand (px)"),
    ("jitter_camera_mm", false, "jitter of camera_t, per followed hand (mm)"),
    ("video_jitter_box_px", false, "jitter of the box centre, per video (px)"),
    ("video_jitter_camera_mm", false, "jitter of camera_t, per video (mm)"),
];

/// A side's numbers; with `like`, its histograms in `like`'s bins (for an overlay).
pub fn summarise(g: &mut Gathered, like: Option<&SideSummary>) -> io::Result<SideSummary> {
    let mut d = BTreeMap::new();
    let bins_of = |name: &str| like.and_then(|l| l.distributions.get(name)).map(|x| x.bins.clone());
    for (name, integer, _) in DISTRIBUTIONS {
        let b = bins_of(name);
        let v = match name {
            "hands_per_frame" => &mut g.hands_per_frame,
            "depth_m" => &mut g.depth_all,
            "box_size_px" => &mut g.box_size,
            "reprojection_error_px" => &mut g.reprojection,
            "clips_per_video" => &mut g.clips_per_video,
            "caption_words" => &mut g.caption_words,
            "implied_size_m" => &mut g.implied_size,
            "jitter_box_px" => &mut g.jitter_box,
            "jitter_camera_mm" => &mut g.jitter_camera,
            "video_jitter_box_px" => &mut g.video_jitter_box,
            _ => &mut g.video_jitter_camera,
        };
        d.insert(name.to_owned(), dist(v, integer, b.as_ref())?);
    }
    let depth_bins = d["depth_m"].bins.clone();
    for (split, v) in g.depth.iter_mut() {
        let name = format!("depth_m.{split}");
        let b = bins_of(&name).unwrap_or_else(|| depth_bins.clone());
        d.insert(name, dist(v, false, Some(&b))?);
    }
    let box_depth = (!g.box_depth.is_empty()).then(|| box_depth(g)).transpose()?;
    Ok(SideSummary { counts: g.counts.clone(), total: super::stats::total(g), distributions: d, box_depth, worst: g.worst.clone() })
}

/// Puts `other`'s distributions beside `main`'s (same names, same bins).
pub fn overlay(main: &mut SideSummary, other: &SideSummary) {
    for (name, d) in main.distributions.iter_mut() {
        if let Some(o) = other.distributions.get(name) {
            d.other = Some(Box::new(o.clone()));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_hold_every_value_once() {
        let dir = tempfile::tempdir().unwrap();
        let mut v = Values::<1>::new(dir.path());
        for i in 0..1000 {
            v.push([i as f64 / 10.0]).unwrap();
        }
        let d = dist(&mut v, false, None).unwrap();
        assert_eq!(d.bins.total(), 1000);
        assert_eq!(d.bins.lo, 0.0);
        assert!(d.bins.hi() >= 98.9 && d.bins.above <= 11, "{:?}", d.bins);
        assert_eq!(d.median, 49.95);
        assert!((d.rms - (v_sq(1000) / 1000.0).sqrt()).abs() < 1e-9);
        // No values, or all zero: bins of a unit from 0, not of a nanometre.
        let none = dist(&mut Values::<1>::new(dir.path()), false, None).unwrap();
        assert_eq!((none.count, none.bins.lo, none.bins.hi()), (0, 0.0, 1.0));
        let mut zeros = Values::<1>::new(dir.path());
        zeros.push([0.0]).unwrap();
        let z = dist(&mut zeros, false, None).unwrap();
        assert_eq!((z.bins.lo, z.bins.counts[0], z.bins.hi()), (0.0, 1, 1.0));
    }

    fn v_sq(n: usize) -> f64 {
        (0..n).map(|i| (i as f64 / 10.0).powi(2)).sum()
    }
}
