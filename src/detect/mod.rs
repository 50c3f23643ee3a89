//! detect: hands on RGB frames with MediaPipe Hands in ONNX (palm detector + landmark model), tracked
//! from frame to frame as MediaPipe's video mode does: each tracked hand's landmarks give the next
//! frame's ROI, and the palm detector runs only while fewer than `max_hands` hands are tracked. Both
//! models' inputs are cut as MediaPipe's CPU image-to-tensor cuts them ([`crate::util::image_ops::letterbox`],
//! [`crate::util::image_ops::warp_u8`]).
//!
//! Contract: [`HandDetector::track`] takes one frame and a [`Tracker`] (the state carried between
//! frames; [`Tracker::reset`] starts over) and returns the hands found ([`Tracked`]), each with
//! `is_right`, presence `score`, 21 keypoints in frame pixels, world landmarks, and the HaMeR-style
//! square box, and which of them the palm detector acquired on this frame (the caller may track those
//! backwards with [`HandDetector::hand_in`]). Model calls are counted so each tracking scope's cost can
//! be reported.

pub mod landmark;
pub mod palm;
mod pool;
pub use pool::DetectorPool;

use crate::config::DetectConfig;
use crate::runtime::{check_contract, output_f32, session_from_bytes, ModelError, TensorSpec};
use crate::util::image_ops::{letterbox_into, warp_u8_into, Border};
use image::RgbImage;
use ort::session::Session;
use ort::value::TensorRef;

pub const PALM_MODEL_FILE: &str = "palm_detection_full.onnx";
pub const LANDMARK_MODEL_FILE: &str = "hand_landmark_full.onnx";
static EMBEDDED_PALM: &[u8] = include_bytes!("../../models/mediapipe-hands/palm_detection_full.onnx");
static EMBEDDED_LANDMARK: &[u8] = include_bytes!("../../models/mediapipe-hands/hand_landmark_full.onnx");
/// The tracker's own version in the track key: a change to what it computes from the same models
/// (v2: MediaPipe's letterbox and uint8 crops, palm stride on every frame, backward tracking; v3: a
/// hand lying on another of its side is one hand).
pub const TRACKER_VERSION: &str = "mediapipe-video-v3";
/// Two ROIs whose boxes overlap more than this are the same hand.
const SAME_HAND_IOU: f64 = 0.5;
/// Two hands of one side whose 21 keypoints lie on average within this fraction of the hand's box of
/// each other are one hand seen twice (MediaPipe can hold it twice: two ROIs on one hand whose boxes
/// overlap less than [`SAME_HAND_IOU`]). On the mirrored Pexels clip the pairs found were 0.05-0.08
/// apart; two hands of two people, or crossing hands, are a box or more apart, or of two sides.
pub const DUPLICATE_KEYPOINT_FRACTION: f32 = 0.2;

/// A rotated square region in frame pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Roi {
    pub xc: f64,
    pub yc: f64,
    pub size: f64,
    pub rot: f64,
}

impl Roi {
    fn iou(&self, o: &Roi) -> f64 {
        let (a, b) = (self.size / 2.0, o.size / 2.0);
        let ix = ((self.xc + a).min(o.xc + b) - (self.xc - a).max(o.xc - b)).max(0.0);
        let iy = ((self.yc + a).min(o.yc + b) - (self.yc - a).max(o.yc - b)).max(0.0);
        let inter = ix * iy;
        inter / (self.size * self.size + o.size * o.size - inter).max(1e-12)
    }
}

/// One detected hand on one frame.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Hand {
    /// A physical right hand (MediaPipe's label, which assumes a mirrored image, says "Left").
    pub is_right: bool,
    /// Landmark model's hand presence.
    pub score: f32,
    /// Probability that the hand is a right hand.
    pub handedness: f32,
    /// 21 landmarks (OpenPose order) in frame pixels; z is relative depth in the same pixel scale.
    pub keypoints: [[f32; 3]; 21],
    /// 21 world landmarks in metres, hand-centred (MediaPipe's `Identity_3`).
    pub world: [[f32; 3]; 21],
    pub box_center: [f32; 2],
    pub box_size: f32,
}

/// HaMeR's demo crop from keypoints: the tight box, scaled by `rescale`, expanded to a 192:256
/// (w:h) aspect, then squared: `size = rescale * max(h, w * 256 / 192)`.
pub fn box_from_keypoints(kp: &[[f32; 3]; 21], rescale: f32) -> ([f32; 2], f32) {
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for p in kp {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let (w, h) = (hi[0] - lo[0], hi[1] - lo[1]);
    ([(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0], rescale * h.max(w * 256.0 / 192.0))
}

/// The two model files, by bytes, with their sha256 for provenance.
#[derive(Clone)]
pub struct ModelFiles {
    pub palm: std::sync::Arc<Vec<u8>>,
    pub landmark: std::sync::Arc<Vec<u8>>,
    pub palm_sha256: String,
    pub landmark_sha256: String,
    /// Where they came from: `embedded` or a folder.
    pub origin: String,
}

pub use crate::util::hash::sha256_hex;

impl ModelFiles {
    pub fn load(cfg: &DetectConfig, resolve: impl Fn(&std::path::Path) -> std::path::PathBuf) -> Result<Self, ModelError> {
        let (palm, landmark, origin) = match &cfg.models_dir {
            None => (EMBEDDED_PALM.to_vec(), EMBEDDED_LANDMARK.to_vec(), "embedded (models/mediapipe-hands)".to_string()),
            Some(dir) => {
                let dir = resolve(dir);
                let read = |f: &str| {
                    let p = dir.join(f);
                    std::fs::read(&p).map_err(|e| ModelError::load(p.display(), e))
                };
                // Named by the folder's last component only: the origin is published in the card.
                let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                (read(PALM_MODEL_FILE)?, read(LANDMARK_MODEL_FILE)?, format!("models_dir .../{name}"))
            }
        };
        Ok(Self {
            palm_sha256: sha256_hex(&palm),
            landmark_sha256: sha256_hex(&landmark),
            palm: palm.into(),
            landmark: landmark.into(),
            origin,
        })
    }
}

/// Model calls made, for cost reports.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DetectCounts {
    pub frames: u64,
    pub palm_runs: u64,
    pub landmark_runs: u64,
    /// Hands found by tracking a newly acquired hand backwards over the frames before it.
    #[serde(default)]
    pub backtracked: u64,
    /// Hands dropped as another hand of the frame seen twice ([`duplicate_of`]).
    #[serde(default)]
    pub duplicates: u64,
}

impl DetectCounts {
    /// The calls made since `before` (an earlier reading of the same counters).
    pub fn since(&self, before: &DetectCounts) -> DetectCounts {
        DetectCounts {
            frames: self.frames - before.frames,
            palm_runs: self.palm_runs - before.palm_runs,
            landmark_runs: self.landmark_runs - before.landmark_runs,
            backtracked: self.backtracked - before.backtracked,
            duplicates: self.duplicates - before.duplicates,
        }
    }

    pub fn add(&mut self, o: &DetectCounts) {
        self.frames += o.frames;
        self.palm_runs += o.palm_runs;
        self.landmark_runs += o.landmark_runs;
        self.backtracked += o.backtracked;
        self.duplicates += o.duplicates;
    }
}

/// What the tracker carries from one frame to the next: the ROIs of the hands it holds.
#[derive(Debug, Clone, Default)]
pub struct Tracker {
    rois: Vec<Roi>,
    /// Frames since the palm detector last ran (`None`: it has not run since the last reset).
    since_palm: Option<usize>,
}

impl Tracker {
    pub fn reset(&mut self) {
        self.rois.clear();
        self.since_palm = None;
    }
}

/// One frame's tracking result: its hands, and which of them the palm detector acquired on this
/// frame (indices into `hands`): the hands a caller may track backwards.
#[derive(Debug, Clone, Default)]
pub struct Tracked {
    pub hands: Vec<Hand>,
    pub acquired: Vec<usize>,
}

/// The next frame's ROI for a hand (MediaPipe's landmarks-to-ROI).
pub fn next_roi(hand: &Hand) -> Roi {
    landmark::landmarks_to_roi(&hand.keypoints)
}

/// Whether `hand` is one of `others` seen again: the same side, its keypoints on average within
/// [`DUPLICATE_KEYPOINT_FRACTION`] of the larger box's side.
pub fn duplicate_of(hand: &Hand, others: &[Hand]) -> bool {
    others.iter().any(|o| {
        let mean =
            hand.keypoints.iter().zip(&o.keypoints).map(|(a, b)| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()).sum::<f32>()
                / 21.0;
        o.is_right == hand.is_right && mean < DUPLICATE_KEYPOINT_FRACTION * hand.box_size.max(o.box_size)
    })
}

/// Whether `roi` is a hand already held by one of `rois`.
pub fn same_hand(roi: &Roi, rois: &[Roi]) -> bool {
    rois.iter().any(|t| t.iou(roi) >= SAME_HAND_IOU)
}

/// One worker's palm and landmark sessions.
pub struct HandDetector {
    palm: Session,
    landmark: Session,
    anchors: Vec<[f64; 2]>,
    cfg: DetectConfig,
    pub counts: DetectCounts,
    /// The models' input buffers, reused from call to call (0.4 and 0.6 MB).
    palm_input: Vec<f32>,
    landmark_input: Vec<f32>,
}

const PALM: &str = "palm detector";
const LANDMARK: &str = "hand landmark model";

impl HandDetector {
    pub fn new(files: &ModelFiles, cfg: &DetectConfig) -> Result<Self, ModelError> {
        crate::util::failpoint::hit(crate::util::failpoint::Point::ModelLoad);
        let palm = session_from_bytes(PALM, &files.palm, 1)?;
        check_contract(
            PALM,
            &palm,
            &[TensorSpec { name: "input_1", shape: &[-1, 192, 192, 3] }],
            &[TensorSpec { name: "Identity", shape: &[-1, 2016, 18] }, TensorSpec { name: "Identity_1", shape: &[-1, 2016, 1] }],
        )?;
        let landmark = session_from_bytes(LANDMARK, &files.landmark, 1)?;
        check_contract(
            LANDMARK,
            &landmark,
            &[TensorSpec { name: "input_1", shape: &[-1, 224, 224, 3] }],
            &[
                TensorSpec { name: "Identity", shape: &[-1, 63] },
                TensorSpec { name: "Identity_1", shape: &[-1, 1] },
                TensorSpec { name: "Identity_2", shape: &[-1, 1] },
                TensorSpec { name: "Identity_3", shape: &[-1, 63] },
            ],
        )?;
        Ok(Self {
            palm,
            landmark,
            anchors: palm::anchors(),
            cfg: cfg.clone(),
            counts: DetectCounts::default(),
            palm_input: Vec::new(),
            landmark_input: Vec::new(),
        })
    }

    /// Palm detections on a frame, best first.
    pub fn palms(&mut self, frame: &RgbImage) -> Result<Vec<palm::Palm>, ModelError> {
        self.counts.palm_runs += 1;
        let pad = letterbox_into(frame, palm::PALM_INPUT, 1.0 / 255.0, &mut self.palm_input);
        let t = TensorRef::from_array_view(([1usize, 192, 192, 3], self.palm_input.as_slice())).map_err(|e| ModelError::run(PALM, e))?;
        let out = self.palm.run(ort::inputs!["input_1" => t]).map_err(|e| ModelError::run(PALM, e))?;
        let raw = output_f32(PALM, &out, "Identity")?;
        let logits = output_f32(PALM, &out, "Identity_1")?;
        Ok(palm::decode(&self.anchors, raw, logits, self.cfg.min_detection_score, pad))
    }

    /// Landmarks in an ROI: `(keypoints px, presence, handedness, world)`.
    pub fn landmarks(&mut self, frame: &RgbImage, roi: &Roi) -> Result<([[f32; 3]; 21], f32, f32, [[f32; 3]; 21]), ModelError> {
        self.counts.landmark_runs += 1;
        let inv = landmark::crop_to_image(roi);
        let n = landmark::LANDMARK_INPUT;
        warp_u8_into(frame, &inv, (n, n), Border::Replicate, 1.0 / 255.0, &mut self.landmark_input);
        let t =
            TensorRef::from_array_view(([1usize, n, n, 3], self.landmark_input.as_slice())).map_err(|e| ModelError::run(LANDMARK, e))?;
        let out = self.landmark.run(ort::inputs!["input_1" => t]).map_err(|e| ModelError::run(LANDMARK, e))?;
        let pts = output_f32(LANDMARK, &out, "Identity")?;
        let presence = output_f32(LANDMARK, &out, "Identity_1")?.first().copied().unwrap_or(0.0);
        let handed = output_f32(LANDMARK, &out, "Identity_2")?.first().copied().unwrap_or(0.0);
        let w = output_f32(LANDMARK, &out, "Identity_3")?;
        if pts.len() < 63 || w.len() < 63 {
            return Err(ModelError::Output { model: LANDMARK.to_owned(), message: "landmark outputs are shorter than 63 values".into() });
        }
        let mut world = [[0f32; 3]; 21];
        for (i, p) in world.iter_mut().enumerate() {
            *p = [w[i * 3], w[i * 3 + 1], w[i * 3 + 2]];
        }
        Ok((landmark::to_image(roi, pts), presence, handed, world))
    }

    /// The hand in `roi` on `frame`, if the landmark model finds one (presence at least
    /// `min_presence`, finite landmarks).
    pub fn hand_in(&mut self, frame: &RgbImage, roi: &Roi) -> Result<Option<Hand>, ModelError> {
        let (kp, presence, handed, world) = self.landmarks(frame, roi)?;
        if !(presence >= self.cfg.min_presence) || kp.iter().flatten().any(|v| !v.is_finite()) {
            return Ok(None);
        }
        let (box_center, box_size) = box_from_keypoints(&kp, self.cfg.box_rescale);
        Ok(Some(Hand { is_right: handed > 0.5, score: presence, handedness: handed, keypoints: kp, world, box_center, box_size }))
    }

    /// One frame of tracking. The palm detector runs on the first frame after a reset and then on every
    /// `palm_stride`-th frame, while fewer than `max_hands` hands are held.
    pub fn track(&mut self, frame: &RgbImage, tracker: &mut Tracker) -> Result<Tracked, ModelError> {
        self.counts.frames += 1;
        let max = self.cfg.max_hands;
        let mut rois = std::mem::take(&mut tracker.rois);
        let held = rois.len();
        let since = tracker.since_palm.map_or(usize::MAX, |n| n + 1);
        tracker.since_palm = Some(since);
        if rois.len() < max && since >= self.cfg.palm_stride {
            tracker.since_palm = Some(0);
            let (w, h) = (frame.width() as f64, frame.height() as f64);
            for p in self.palms(frame)? {
                if rois.len() >= max {
                    break;
                }
                let r = palm::palm_to_roi(&p, w, h);
                if !same_hand(&r, &rois) {
                    rois.push(r);
                }
            }
        }
        let mut out = Tracked::default();
        for (i, roi) in rois.into_iter().enumerate() {
            let Some(hand) = self.hand_in(frame, &roi)? else { continue };
            let next = next_roi(&hand);
            if same_hand(&next, &tracker.rois) {
                continue; // two ROIs converged on one hand
            }
            if duplicate_of(&hand, &out.hands) {
                // Two ROIs on one hand that overlap too little to have converged: the one held
                // longer (first in order) stays, this track ends.
                self.counts.duplicates += 1;
                continue;
            }
            tracker.rois.push(next);
            if i >= held {
                out.acquired.push(out.hands.len());
            }
            out.hands.push(hand);
        }
        Ok(out)
    }

    pub fn max_hands(&self) -> usize {
        self.cfg.max_hands
    }

    /// How many of the latest frames a newly acquired hand is tracked back over, at `fps`.
    pub fn backtrack_frames(&self, fps: f64) -> usize {
        let n = self.cfg.backtrack_seconds * fps;
        if n.is_finite() && n > 0.0 {
            n.round() as usize
        } else {
            0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hamer_box_expands_to_aspect_then_squares() {
        let mut kp = [[0f32; 3]; 21];
        kp[1] = [30.0, 10.0, 0.0]; // tight box 30 wide, 10 tall at (15, 5)
        let (c, s) = box_from_keypoints(&kp, 2.0);
        assert_eq!(c, [15.0, 5.0]);
        assert!((s - 2.0 * 30.0 * 256.0 / 192.0).abs() < 1e-4);
        kp[1] = [10.0, 30.0, 0.0]; // tall: height wins
        assert!((box_from_keypoints(&kp, 2.0).1 - 60.0).abs() < 1e-4);
    }

    #[test]
    fn roi_iou_is_one_for_itself_and_zero_apart() {
        let a = Roi { xc: 0.0, yc: 0.0, size: 10.0, rot: 0.0 };
        assert!((a.iou(&a) - 1.0).abs() < 1e-12);
        assert_eq!(a.iou(&Roi { xc: 20.0, ..a }), 0.0);
    }
}
