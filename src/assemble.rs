//! assemble: annotated clips -> output rows. Runs the place stage on every hand (the clip's K scaled to
//! the annotation frame, or HaMeR's fallback focal), applies the quality filters (non-finite outputs,
//! the depth window, hands per frame) and counts every dropped hand by reason: nothing is dropped
//! silently, and nothing non-finite is written.

use crate::annotate::{FrameAnnotation, VideoAnnotation};
use crate::config::{PlaceConfig, ReconstructMode};
use crate::dataset::schema::{ClipRow, FrameRow, HandRow};
use crate::detect::Hand;
use crate::place::{place_hamer, place_world, Camera, Placement};
use crate::plan::ClipPlan;
use std::collections::BTreeMap;

/// `intrinsics_source` of a clip placed with HaMeR's default focal length for lack of a K.
pub const FALLBACK_SOURCE: &str = "fallback:hamer-focal";

pub struct Assembler<'a> {
    pub mode: ReconstructMode,
    pub place: &'a PlaceConfig,
    /// Hands dropped by the filters, by reason.
    pub hands_dropped: BTreeMap<String, u64>,
    pub hands_placed: u64,
    reprojection_sum: f64,
    reprojection_n: u64,
}

fn f64s<const N: usize>(v: [f32; N]) -> [f64; N] {
    v.map(|x| x as f64)
}

impl<'a> Assembler<'a> {
    pub fn new(mode: ReconstructMode, place: &'a PlaceConfig) -> Self {
        Self { mode, place, hands_dropped: BTreeMap::new(), hands_placed: 0, reprojection_sum: 0.0, reprojection_n: 0 }
    }

    /// Mean reprojection error over every placed hand with 3D joints.
    pub fn mean_reprojection_error(&self) -> Option<f64> {
        (self.reprojection_n > 0).then(|| self.reprojection_sum / self.reprojection_n as f64)
    }

    fn drop(&mut self, reason: &str, n: u64) {
        *self.hands_dropped.entry(reason.to_owned()).or_default() += n;
    }

    /// One hand through place and the filters; `None` when a filter drops it.
    fn hand(&mut self, h: &Hand, recon: Option<&crate::reconstruct::Reconstruction>, cam: &Camera) -> Option<HandRow> {
        let mut kp = [[0f32; 2]; 21];
        for (o, p) in kp.iter_mut().zip(h.keypoints.iter()) {
            *o = [p[0], p[1]];
        }
        let mut row = HandRow {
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
        };
        let kp64: Vec<[f64; 2]> = kp.iter().map(|p| [p[0] as f64, p[1] as f64]).collect();
        let placement: Placement = match self.mode {
            ReconstructMode::Off => return Some(row),
            ReconstructMode::Hamer => {
                let Some(r) = recon else {
                    self.drop("not_reconstructed", 1);
                    return None;
                };
                if !r.is_finite() {
                    self.drop("non_finite", 1);
                    return None;
                }
                let joints: Option<Vec<[f64; 3]>> = r.joints.map(|j| j.iter().map(|p| f64s(*p)).collect());
                row.mano = Some((r.global_orient.to_vec(), r.hand_pose.clone(), r.betas.to_vec()));
                row.keypoints_3d = r.joints.map(|j| j.iter().flatten().copied().collect());
                place_hamer(f64s(r.pred_cam), f64s(h.box_center), h.box_size as f64, joints.as_deref(), &kp64, cam, self.place.refine)
            }
            ReconstructMode::WorldLandmarks => {
                let joints: Vec<[f64; 3]> = h.world.iter().map(|p| f64s(*p)).collect();
                row.keypoints_3d = Some(h.world.iter().flatten().copied().collect());
                match place_world(&joints, &kp64, cam) {
                    Some(p) => p,
                    None => {
                        self.drop("placement_failed", 1);
                        return None;
                    }
                }
            }
        };
        let t = placement.camera_t;
        if !t.iter().all(|v| v.is_finite()) || placement.reprojection_error.is_some_and(|e| !e.is_finite()) {
            self.drop("non_finite", 1);
            return None;
        }
        if !(t[2] > self.place.min_depth && t[2] < self.place.max_depth) {
            self.drop("depth_window", 1);
            return None;
        }
        row.camera_t = Some(t.map(|v| v as f32));
        row.reprojection_error = placement.reprojection_error.map(|e| e as f32);
        if let Some(e) = placement.reprojection_error {
            self.reprojection_sum += e;
            self.reprojection_n += 1;
        }
        self.hands_placed += 1;
        Some(row)
    }

    pub fn clip_row(&mut self, c: &ClipPlan, ann: &VideoAnnotation, frames: &[FrameAnnotation]) -> ClipRow {
        let cam = match &c.intrinsics {
            Some(k) => Camera::from_k(k, ann.width, ann.height),
            None => Camera::hamer_default(ann.width, ann.height),
        };
        let source = match (&c.intrinsics, self.mode) {
            (None, ReconstructMode::Hamer | ReconstructMode::WorldLandmarks) => FALLBACK_SOURCE.to_owned(),
            _ => c.intrinsics_match.source(),
        };
        let frames = frames
            .iter()
            .map(|f| {
                let mut hands: Vec<HandRow> =
                    f.hands.iter().enumerate().filter_map(|(j, h)| self.hand(h, ann.recon.get(&(f.frame_index, j)), &cam)).collect();
                if hands.len() > self.place.max_hands_per_frame {
                    // Keep the most confident; the order among kept hands is left as detected.
                    let mut order: Vec<usize> = (0..hands.len()).collect();
                    order.sort_by(|&a, &b| hands[b].score.total_cmp(&hands[a].score).then(a.cmp(&b)));
                    let keep: std::collections::BTreeSet<usize> = order.into_iter().take(self.place.max_hands_per_frame).collect();
                    let n = hands.len() - keep.len();
                    hands = hands.into_iter().enumerate().filter(|(i, _)| keep.contains(i)).map(|(_, h)| h).collect();
                    self.drop("max_hands", n as u64);
                }
                FrameRow { frame_index: f.frame_index, timestamp: f.timestamp, hands }
            })
            .collect();
        ClipRow {
            uid: c.uid.clone(),
            video_id: c.video_id.clone(),
            start_second: c.start_second,
            end_second: c.end_second,
            clip_start: c.window_start,
            clip_end: c.window_end,
            caption: c.sentences.join(" "),
            sentences: c.sentences.clone(),
            k: c.intrinsics.map(|k| [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32]),
            vid_w: ann.width as i32,
            vid_h: ann.height as i32,
            intrinsics_source: source,
            frames,
        }
    }
}
