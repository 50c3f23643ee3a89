//! place: the place stage. Puts every picked hand in the camera frame ([`solve`]: `camera_t` under the
//! clip's K scaled to the annotation frame, or the configured fallback K), applies the quality filters,
//! builds the output rows and keeps the stage's counters (hands placed, rejected and dropped, by reason,
//! and the reprojection error). [`picks`] joins a video's tracks and reconstructions into the frames
//! its clips take, which is what this stage reads.
//!
//! Contract ([`PlaceStage`]'s [`Stage`] impl): a clip's plan and picked frames in, its [`ClipRow`] out. Nothing is lost: a
//! hand whose 3D fails a filter (no reconstruction, non-finite output, no placement in front of the
//! camera, outside the depth window) keeps every 2D field; its 3D fields are null and `rejection` names
//! the filter. Only `max_hands_per_frame` removes hands (the least confident). Nothing non-finite is
//! written. Pure and cheap: it re-runs on every build, so new intrinsics never need a model run.

pub mod picks;
pub mod solve;

pub use crate::dataset::schema::Rejection;
pub use solve::{fallback_camera, Camera, K_SHORT_SIDE};

use crate::config::{PlaceConfig, ReconstructMode, WorldFit};
use crate::dataset::card::Counts;
use crate::dataset::schema::{ClipRow, FrameRow, HandRow};
use crate::detect::Hand;
use crate::plan::ClipPlan;
use crate::reconstruct::Reconstruction;
use crate::report::{Reason, StageCounters};
use crate::stage::{Stage, StageName};
use picks::{PickedFrame, VideoPicks};
use solve::{place_hamer, place_world, place_world_translation, Placement};
use std::collections::BTreeMap;

pub use crate::dataset::card::ReprojectionStats;

impl ReprojectionStats {
    /// `None` for no values. Values are rounded to 1e-3 px so that the card does not depend on summation noise.
    pub fn of(values: &[f64]) -> Option<Self> {
        let mut h = ErrorHistogram::default();
        values.iter().for_each(|v| h.add(*v));
        h.stats()
    }
}

/// Errors below this (px) are counted in a dense array of milli-pixels; the rare larger ones in a map.
const DENSE_PX: usize = 100;

/// The distribution of the placed hands' reprojection errors, in memory that does not grow with the
/// hands: a count per milli-pixel (the card's precision). The card's order statistics are exact: the
/// k-th smallest rounded error is the rounded k-th smallest error (rounding is monotone). The mean is
/// a compensated sum (Neumaier's), rounded likewise.
#[derive(Debug)]
pub struct ErrorHistogram {
    dense: Vec<u64>,
    tail: BTreeMap<u64, u64>,
    n: u64,
    sum: f64,
    compensation: f64,
}

impl Default for ErrorHistogram {
    fn default() -> Self {
        Self { dense: Vec::new(), tail: BTreeMap::new(), n: 0, sum: 0.0, compensation: 0.0 }
    }
}

impl ErrorHistogram {
    pub fn add(&mut self, px: f64) {
        let milli = (px.max(0.0) * 1000.0).round() as u64;
        if milli <= (DENSE_PX * 1000) as u64 {
            if self.dense.is_empty() {
                self.dense = vec![0; DENSE_PX * 1000 + 1];
            }
            self.dense[milli as usize] += 1;
        } else {
            *self.tail.entry(milli).or_default() += 1;
        }
        self.n += 1;
        let t = self.sum + px;
        self.compensation += if self.sum.abs() >= px.abs() { (self.sum - t) + px } else { (px - t) + self.sum };
        self.sum = t;
    }

    /// The `k`-th smallest error (0-based), in milli-pixels.
    fn kth(&self, k: u64) -> u64 {
        let mut seen = 0;
        let counts = self.dense.iter().enumerate().map(|(m, c)| (m as u64, *c)).chain(self.tail.iter().map(|(m, c)| (*m, *c)));
        for (m, c) in counts {
            seen += c;
            if seen > k {
                return m;
            }
        }
        0
    }

    pub fn stats(&self) -> Option<ReprojectionStats> {
        if self.n == 0 {
            return None;
        }
        let at = |q: f64| self.kth(((self.n - 1) as f64 * q).round() as u64) as f64 / 1000.0;
        let mean = (self.sum + self.compensation) / self.n as f64;
        Some(ReprojectionStats { median_px: at(0.5), p90_px: at(0.9), mean_px: (mean * 1000.0).round() / 1000.0, hands: self.n })
    }
}

/// The card's name for hands removed by `[place] max_hands_per_frame` (`hands_dropped`).
pub const HANDS_OVER_CAP: &str = "max_hands";

/// The place stage of one build: the mode and filters it applies, and what it counted.
pub struct PlaceStage<'a> {
    mode: ReconstructMode,
    place: &'a PlaceConfig,
    /// Hands removed because a frame had more than `max_hands_per_frame` (the only reason a hand is removed).
    hands_over_cap: u64,
    /// Hands kept with their 3D rejected, by reason.
    hands_rejected: BTreeMap<Rejection, u64>,
    hands_placed: u64,
    reprojection: ErrorHistogram,
}

/// What the place stage counted for the card: hands removed over the cap, hands kept with their 3D
/// rejected (by filter), hands placed, and their reprojection error.
#[derive(Debug, Default)]
pub struct PlacedHands {
    over_cap: u64,
    rejected: BTreeMap<Rejection, u64>,
    placed: u64,
    reprojection: Option<ReprojectionStats>,
}

impl PlacedHands {
    /// The card's hand counts.
    pub fn count_into(&self, counts: &mut Counts) {
        counts.hands_dropped = (self.over_cap > 0).then(|| (HANDS_OVER_CAP.to_owned(), self.over_cap)).into_iter().collect();
        counts.hands_rejected = self.rejected.iter().map(|(r, n)| (r.as_str().to_owned(), *n)).collect();
        counts.hands_placed = self.placed;
        counts.reprojection = self.reprojection;
    }
}

/// One clip as the place stage takes it: its plan, its video's picks and its picked frames.
pub struct PlaceClip<'i> {
    pub clip: &'i ClipPlan,
    pub picks: &'i VideoPicks,
    pub frames: Vec<&'i PickedFrame>,
}

/// The place stage's call: one clip's row. Counts hands placed (kept) and hands kept with their 3D
/// rejected (dropped as `hand_3d_rejected`; the card names the filter).
impl Stage for PlaceStage<'_> {
    const NAME: StageName = StageName::Place;
    type Input<'i> = PlaceClip<'i>;
    type Output<'i> = ClipRow;
    type Error = std::convert::Infallible;
    fn run<'i>(&mut self, c: Self::Input<'i>, counters: &mut StageCounters) -> Result<Self::Output<'i>, Self::Error> {
        let (placed, rejected) = (self.hands_placed, self.rejected());
        let row = self.clip_row(c.clip, c.picks, &c.frames);
        counters.kept += self.hands_placed - placed;
        if self.rejected() > rejected {
            counters.drop(Reason::Hand3dRejected, self.rejected() - rejected);
        }
        Ok(row)
    }
}

fn f64s<const N: usize>(v: [f32; N]) -> [f64; N] {
    v.map(|x| x as f64)
}

/// The hand's 2D fields, with every 3D field null.
fn row_2d(h: &Hand) -> HandRow {
    let mut kp = [[0f32; 2]; 21];
    for (o, p) in kp.iter_mut().zip(h.keypoints.iter()) {
        *o = [p[0], p[1]];
    }
    HandRow {
        is_right: h.is_right,
        score: h.score,
        handedness: h.handedness,
        box_center: h.box_center,
        box_size: h.box_size,
        keypoints_2d: kp,
        camera_t: None,
        mano: None,
        keypoints_3d: None,
        reprojection_error: None,
        rejection: None,
    }
}

fn finite32(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite() && x.abs() < f32::MAX as f64)
}

impl<'a> PlaceStage<'a> {
    pub fn new(mode: ReconstructMode, place: &'a PlaceConfig) -> Self {
        Self { mode, place, hands_over_cap: 0, hands_rejected: BTreeMap::new(), hands_placed: 0, reprojection: ErrorHistogram::default() }
    }

    /// Whether this mode places anything (with `reconstruct` off, the stage only copies the 2D and
    /// reports no counters).
    pub fn places(&self) -> bool {
        self.mode != ReconstructMode::Off
    }

    fn rejected(&self) -> u64 {
        self.hands_rejected.values().sum()
    }

    /// The stage done: what it counted for the card, handed on, and a warning when every hand's 3D was
    /// rejected by the depth window (no hand can pass it).
    pub fn finish(self) -> (PlacedHands, Option<String>) {
        let window = self.hands_rejected.get(&Rejection::DepthWindow).copied().unwrap_or(0);
        let p = self.place;
        let warning = (self.hands_placed == 0 && window > 0).then(|| {
            format!(
                "every hand's 3D ({window} hands) lies outside [place] min_depth .. max_depth ({} .. {} m): no hand can pass that window; widen it (the defaults are {} .. {} m)",
                p.min_depth,
                p.max_depth,
                crate::config::DEFAULT_MIN_DEPTH_M,
                crate::config::DEFAULT_MAX_DEPTH_M
            )
        });
        let placed = PlacedHands {
            over_cap: self.hands_over_cap,
            rejected: self.hands_rejected,
            placed: self.hands_placed,
            reprojection: self.reprojection.stats(),
        };
        (placed, warning)
    }

    /// Places one hand: its 3D fields, or why they are rejected.
    fn place_hand(&self, h: &Hand, recon: Option<&Reconstruction>, cam: &Camera, kp: &[[f64; 2]]) -> Result<Placement, Rejection> {
        match self.mode {
            ReconstructMode::Off => Err(Rejection::NotReconstructed),
            ReconstructMode::Hamer => {
                let r = recon.ok_or(Rejection::NotReconstructed)?;
                if !r.is_finite() {
                    return Err(Rejection::NonFinite);
                }
                let joints: Option<Vec<[f64; 3]>> = r.joints.map(|j| j.iter().map(|p| f64s(*p)).collect());
                place_hamer(f64s(r.pred_cam), f64s(h.box_center), h.box_size as f64, joints.as_deref(), kp, cam, self.place.refine)
            }
            ReconstructMode::WorldLandmarks => {
                let joints: Vec<[f64; 3]> = h.world.iter().map(|p| f64s(*p)).collect();
                if !finite32(&joints.concat()) {
                    return Err(Rejection::NonFinite);
                }
                match self.place.world_fit {
                    WorldFit::RotationTranslation => place_world(&joints, kp, cam),
                    WorldFit::Translation => place_world_translation(&joints, kp, cam),
                }
            }
        }
    }

    /// One hand through place and the filters. Always a row: a rejected 3D leaves the 2D in place.
    fn hand(&mut self, h: &Hand, recon: Option<&Reconstruction>, cam: &Camera) -> HandRow {
        let mut row = row_2d(h);
        if self.mode == ReconstructMode::Off {
            return row;
        }
        let kp: Vec<[f64; 2]> = row.keypoints_2d.iter().map(|p| [p[0] as f64, p[1] as f64]).collect();
        let checked = self.place_hand(h, recon, cam, &kp).and_then(|p| {
            let finite = finite32(&p.camera_t) && p.reprojection_error.is_none_or(|e| finite32(&[e]));
            if !finite {
                return Err(Rejection::NonFinite);
            }
            if !(p.camera_t[2] > self.place.min_depth && p.camera_t[2] < self.place.max_depth) {
                return Err(Rejection::DepthWindow);
            }
            Ok(p)
        });
        match checked {
            Ok(p) => {
                row.camera_t = Some(p.camera_t.map(|v| v as f32));
                row.reprojection_error = p.reprojection_error.map(|e| e as f32);
                if let Some(e) = p.reprojection_error {
                    self.reprojection.add(e);
                }
                match self.mode {
                    ReconstructMode::Hamer => {
                        let r = recon.expect("placed in HaMeR mode only with a reconstruction");
                        row.mano = Some((r.global_orient.to_vec(), r.hand_pose.clone(), r.betas.to_vec()));
                        row.keypoints_3d = r.joints.map(|j| j.iter().flatten().copied().collect());
                    }
                    _ => row.keypoints_3d = p.joints.map(|j| j.iter().flatten().map(|v| *v as f32).collect()),
                }
                self.hands_placed += 1;
            }
            Err(reason) => {
                row.rejection = Some(reason);
                *self.hands_rejected.entry(reason).or_default() += 1;
            }
        }
        row
    }

    /// The clip's camera (in the annotation frame) and `intrinsics_source`: its K scaled to the frame,
    /// else the configured fallback. The row stores this camera (`fx..cy` in pixels of `vid_w x vid_h`),
    /// so `keypoints_3d + camera_t` project onto `keypoints_2d` with the row's own K.
    fn camera(&self, c: &ClipPlan, w: u32, h: u32) -> (Camera, String, Option<[f32; 4]>) {
        let row_k = |cam: &Camera| Some([cam.fx as f32, cam.fy as f32, cam.cx as f32, cam.cy as f32]);
        match (&c.k, self.mode) {
            (Some(k), _) => {
                let cam = match k.frame {
                    None => Camera::from_k(&k.k, w, h),
                    Some(from) => Camera::from_k_in(&k.k, from, (w, h)),
                };
                (cam, c.intrinsics_source(), row_k(&cam))
            }
            (None, ReconstructMode::Off) => (fallback_camera(self.place, w, h).0, c.intrinsics_source(), None),
            (None, _) => {
                let (cam, source) = fallback_camera(self.place, w, h);
                (cam, source, row_k(&cam))
            }
        }
    }

    /// The indices of the `max_hands_per_frame` most confident hands of a frame (in detected order),
    /// counting the rest. Applied before placement, so a removed hand is never counted as placed.
    fn cap_hands(&mut self, hands: &[Hand]) -> Vec<usize> {
        let max = self.place.max_hands_per_frame;
        if hands.len() <= max {
            return (0..hands.len()).collect();
        }
        let mut order: Vec<usize> = (0..hands.len()).collect();
        order.sort_by(|&a, &b| hands[b].score.total_cmp(&hands[a].score).then(a.cmp(&b)));
        let mut keep: Vec<usize> = order.into_iter().take(max).collect();
        keep.sort_unstable();
        self.hands_over_cap += (hands.len() - keep.len()) as u64;
        keep
    }

    /// One clip's row from its picked frames.
    fn clip_row(&mut self, c: &ClipPlan, picks: &VideoPicks, frames: &[&PickedFrame]) -> ClipRow {
        let (cam, source, k) = self.camera(c, picks.width, picks.height);
        let frames = frames
            .iter()
            .map(|f| {
                let kept = self.cap_hands(&f.hands);
                let hands: Vec<HandRow> =
                    kept.into_iter().map(|j| self.hand(&f.hands[j], f.recon.get(j).and_then(Option::as_ref), &cam)).collect();
                FrameRow { frame_index: f.frame_index, timestamp: f.timestamp, hands }
            })
            .collect();
        ClipRow {
            uid: c.uid.to_string(),
            video_id: c.video_id.to_string(),
            start_second: c.start_second,
            end_second: c.end_second,
            clip_start: c.window_start,
            clip_end: c.window_end,
            caption: c.sentences.join(" "),
            sentences: c.sentences.to_vec(),
            k,
            vid_w: picks.width as i32,
            vid_h: picks.height as i32,
            intrinsics_source: source,
            intrinsics_cost: c.k.as_ref().and_then(|k| k.cost).map(|x| x as f32),
            frames,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reprojection_stats_are_order_statistics() {
        let v: Vec<f64> = (1..=10).map(|i| i as f64).collect();
        let s = ReprojectionStats::of(&v).unwrap();
        assert_eq!((s.median_px, s.p90_px, s.mean_px, s.hands), (6.0, 9.0, 5.5, 10));
        assert!(ReprojectionStats::of(&[]).is_none());
    }

    #[test]
    fn the_histogram_gives_the_sorted_values_order_statistics() {
        // The reference: sort every value, pick, round (what the card held before the histogram).
        let mut x = 7u64;
        let v: Vec<f64> = (0..20_001)
            .map(|i| {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let u = (x >> 11) as f64 / (1u64 << 53) as f64;
                if i % 97 == 0 {
                    150.0 + 900.0 * u
                } else {
                    40.0 * u * u
                }
            })
            .collect();
        let mut sorted = v.clone();
        sorted.sort_by(f64::total_cmp);
        let r = |x: f64| (x * 1000.0).round() / 1000.0;
        let at = |q: f64| r(sorted[((sorted.len() - 1) as f64 * q).round() as usize]);
        let s = ReprojectionStats::of(&v).unwrap();
        assert_eq!((s.median_px, s.p90_px, s.hands), (at(0.5), at(0.9), 20_001));
        assert_eq!(s.mean_px, r(sorted.iter().sum::<f64>() / sorted.len() as f64));
    }

    fn hand_at(world_scale: f32) -> Hand {
        let mut h = Hand {
            is_right: true,
            score: 0.9,
            handedness: 0.9,
            keypoints: [[0.0; 3]; 21],
            world: [[0.0; 3]; 21],
            box_center: [300.0, 200.0],
            box_size: 120.0,
        };
        for i in 0..21 {
            let (x, y) = ((i % 5) as f32 - 2.0, (i / 5) as f32 - 2.0);
            h.world[i] = [0.02 * x * world_scale, 0.02 * y * world_scale, 0.0];
            h.keypoints[i] = [300.0 + 12.0 * x, 200.0 + 12.0 * y, 0.0];
        }
        h
    }

    #[test]
    fn hands_over_the_cap_are_the_least_confident_and_counted_for_the_card() {
        let place = PlaceConfig { max_hands_per_frame: 2, ..Default::default() };
        let mut a = PlaceStage::new(ReconstructMode::Off, &place);
        let hands: Vec<Hand> = [0.5, 0.9, 0.2, 0.7].iter().map(|&score| Hand { score, ..hand_at(1.0) }).collect();
        assert_eq!(a.cap_hands(&hands), vec![1, 3], "the two most confident, in detected order");
        assert_eq!(a.cap_hands(&hands[..2]), vec![0, 1]);
        assert!(!a.places(), "off mode places nothing");
        let mut counts = Counts::default();
        a.finish().0.count_into(&mut counts);
        assert_eq!(counts.hands_dropped, [(HANDS_OVER_CAP.to_owned(), 2)].into());
    }

    #[test]
    fn a_rejected_3d_keeps_the_2d_and_says_why() {
        let place = PlaceConfig { max_depth: 0.1, ..Default::default() };
        let mut a = PlaceStage::new(ReconstructMode::WorldLandmarks, &place);
        let cam = Camera::from_hfov(640, 360, 90.0);
        let h = hand_at(1.0);
        let row = a.hand(&h, None, &cam);
        assert_eq!(row.rejection, Some(Rejection::DepthWindow));
        assert!(row.camera_t.is_none() && row.keypoints_3d.is_none());
        assert_eq!(row.keypoints_2d[7], [h.keypoints[7][0], h.keypoints[7][1]]);
        let mut nan = h.clone();
        nan.world[3][1] = f32::NAN;
        assert_eq!(a.hand(&nan, None, &cam).rejection, Some(Rejection::NonFinite));
        assert_eq!(a.hands_rejected.get(&Rejection::DepthWindow), Some(&1));
        assert_eq!(a.hands_rejected.get(&Rejection::NonFinite), Some(&1));
        assert_eq!((a.hands_placed, a.rejected()), (0, 2));
        assert!(a.finish().1.is_some_and(|w| w.contains("1 hands")), "no hand placed, one outside the window");
        // With the default window the same hand is placed, in front of the camera.
        let place = PlaceConfig::default();
        let mut a = PlaceStage::new(ReconstructMode::WorldLandmarks, &place);
        let row = a.hand(&h, None, &cam);
        assert_eq!(row.rejection, None);
        assert!(row.camera_t.unwrap()[2] > 0.0);
        assert!(a.finish().1.is_none());
        let mut hamer = PlaceStage::new(ReconstructMode::Hamer, &place);
        assert_eq!(hamer.hand(&h, None, &cam).rejection, Some(Rejection::NotReconstructed));
    }
}
