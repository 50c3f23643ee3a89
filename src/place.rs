//! place: puts each reconstructed hand in the camera frame, in metres. Pure and cheap, so it re-runs
//! whenever intrinsics change.
//!
//! `camera_t` comes from HaMeR's weak-perspective `pred_cam = [s, tx, ty]`, the hand box and the clip's
//! K scaled to the annotation frame, by HaMeR's crop-to-full formula generalised to `fx, fy, cx, cy`:
//! `tz = 2 fx / (box_size s)`, `x = (u - cx) tz / fx + tx`, `y = (v - cy) tz / fy + ty`. It is then
//! optionally refined by least squares so the 3D joints project onto the detector's 2D keypoints under K
//! (Gauss-Newton on the pixel residuals, from the formula's value); the reprojection error is reported
//! per hand. Without a K, HaMeR's own assumption is used: `f = 5000 / 256 * max(W, H)`, principal point
//! at the image centre. The no-MANO mode places MediaPipe's world landmarks the same way, from a linear
//! least-squares start.

use crate::inputs::Intrinsics;
use nalgebra::{Matrix3, Vector3};

/// HaMeR's training focal length for a 256-px crop.
pub const HAMER_FOCAL: f64 = 5000.0;
pub const HAMER_PATCH: f64 = 256.0;
/// EgoVid's K is given at this short side.
pub const K_SHORT_SIDE: f64 = 540.0;
const GN_ITERATIONS: usize = 20;

/// Pinhole camera of the annotation frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Camera {
    /// The clip's K (given at a 540-px short side) scaled to a `w x h` annotation frame.
    pub fn from_k(k: &Intrinsics, w: u32, h: u32) -> Self {
        let s = w.min(h) as f64 / K_SHORT_SIDE;
        Self { fx: k.fx * s, fy: k.fy * s, cx: k.cx * s, cy: k.cy * s }
    }

    /// HaMeR's assumption when no K is known.
    pub fn hamer_default(w: u32, h: u32) -> Self {
        let f = HAMER_FOCAL / HAMER_PATCH * w.max(h) as f64;
        Self { fx: f, fy: f, cx: w as f64 / 2.0, cy: h as f64 / 2.0 }
    }

    pub fn project(&self, p: &Vector3<f64>) -> (f64, f64) {
        (self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy)
    }
}

/// HaMeR's crop-to-full with real intrinsics.
pub fn crop_to_full(pred_cam: [f64; 3], box_center: [f64; 2], box_size: f64, cam: &Camera) -> [f64; 3] {
    let [s, tx, ty] = pred_cam;
    let tz = 2.0 * cam.fx / (box_size * s + 1e-9);
    [(box_center[0] - cam.cx) * tz / cam.fx + tx, (box_center[1] - cam.cy) * tz / cam.fy + ty, tz]
}

/// Mean distance in pixels between the joints at `t` projected and the 2D keypoints.
pub fn reprojection_error(joints: &[[f64; 3]], t: [f64; 3], kp: &[[f64; 2]], cam: &Camera) -> f64 {
    let n = joints.len().min(kp.len());
    let mut sum = 0.0;
    for i in 0..n {
        let p = Vector3::new(joints[i][0] + t[0], joints[i][1] + t[1], joints[i][2] + t[2]);
        let (u, v) = cam.project(&p);
        sum += ((u - kp[i][0]).powi(2) + (v - kp[i][1]).powi(2)).sqrt();
    }
    sum / n.max(1) as f64
}

/// Linear least squares for `t` from `(u - cx)(Z + tz) = fx (X + tx)` and its `v` twin.
pub fn fit_translation_linear(joints: &[[f64; 3]], kp: &[[f64; 2]], cam: &Camera) -> Option<[f64; 3]> {
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for (j, k) in joints.iter().zip(kp) {
        let (du, dv) = (k[0] - cam.cx, k[1] - cam.cy);
        for (row, rhs) in
            [(Vector3::new(cam.fx, 0.0, -du), du * j[2] - cam.fx * j[0]), (Vector3::new(0.0, cam.fy, -dv), dv * j[2] - cam.fy * j[1])]
        {
            ata += row * row.transpose();
            atb += row * rhs;
        }
    }
    let t = ata.try_inverse()? * atb;
    t.iter().all(|v| v.is_finite()).then(|| [t.x, t.y, t.z])
}

/// Gauss-Newton on the pixel residuals, from `init`; keeps the best point seen.
pub fn refine_translation(joints: &[[f64; 3]], kp: &[[f64; 2]], cam: &Camera, init: [f64; 3]) -> [f64; 3] {
    let mut t = Vector3::new(init[0], init[1], init[2]);
    let mut best = (reprojection_error(joints, init, kp, cam), t);
    for _ in 0..GN_ITERATIONS {
        let mut jtj = Matrix3::zeros();
        let mut jtr = Vector3::zeros();
        for (j, k) in joints.iter().zip(kp) {
            let p = Vector3::new(j[0], j[1], j[2]) + t;
            if p.z <= 1e-6 {
                continue;
            }
            let (u, v) = cam.project(&p);
            let iz = 1.0 / p.z;
            let ju = Vector3::new(cam.fx * iz, 0.0, -cam.fx * p.x * iz * iz);
            let jv = Vector3::new(0.0, cam.fy * iz, -cam.fy * p.y * iz * iz);
            jtj += ju * ju.transpose() + jv * jv.transpose();
            jtr += ju * (u - k[0]) + jv * (v - k[1]);
        }
        let Some(inv) = jtj.try_inverse() else { break };
        let step = inv * jtr;
        t -= step;
        let e = reprojection_error(joints, [t.x, t.y, t.z], kp, cam);
        if e.is_finite() && e < best.0 {
            best = (e, t);
        }
        if step.norm() < 1e-9 {
            break;
        }
    }
    [best.1.x, best.1.y, best.1.z]
}

/// Where a hand ends up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    pub camera_t: [f64; 3],
    /// Mean reprojection error (px) of the 3D joints at `camera_t`, when joints are known.
    pub reprojection_error: Option<f64>,
}

/// HaMeR mode: formula, then (with joints and `refine`) least squares.
pub fn place_hamer(
    pred_cam: [f64; 3],
    box_center: [f64; 2],
    box_size: f64,
    joints: Option<&[[f64; 3]]>,
    kp: &[[f64; 2]],
    cam: &Camera,
    refine: bool,
) -> Placement {
    let t0 = crop_to_full(pred_cam, box_center, box_size, cam);
    match joints {
        Some(j) => {
            let t = if refine { refine_translation(j, kp, cam, t0) } else { t0 };
            Placement { camera_t: t, reprojection_error: Some(reprojection_error(j, t, kp, cam)) }
        }
        None => Placement { camera_t: t0, reprojection_error: None },
    }
}

/// No-MANO mode: world landmarks placed by linear least squares, then Gauss-Newton.
pub fn place_world(joints: &[[f64; 3]], kp: &[[f64; 2]], cam: &Camera) -> Option<Placement> {
    let t0 = fit_translation_linear(joints, kp, cam)?;
    let t = refine_translation(joints, kp, cam, t0);
    Some(Placement { camera_t: t, reprojection_error: Some(reprojection_error(joints, t, kp, cam)) })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// HaMeR's `cam_crop_to_full`, as published (image-centre principal point, one focal length).
    fn hamer_published(cam_bbox: [f64; 3], center: [f64; 2], b: f64, img: [f64; 2], focal: f64) -> [f64; 3] {
        let (w2, h2) = (img[0] / 2.0, img[1] / 2.0);
        let bs = b * cam_bbox[0] + 1e-9;
        let tz = 2.0 * focal / bs;
        [2.0 * (center[0] - w2) / bs + cam_bbox[1], 2.0 * (center[1] - h2) / bs + cam_bbox[2], tz]
    }

    #[test]
    fn formula_with_hamer_assumptions_equals_hamer() {
        for (w, h) in [(960u32, 540u32), (640, 360), (720, 540)] {
            let cam = Camera::hamer_default(w, h);
            let f = 5000.0 / 256.0 * w.max(h) as f64;
            for (pc, c, b) in [([9.5, 0.02, -0.03], [400.0, 200.0], 180.0), ([4.0, -0.1, 0.2], [10.0, 500.0], 333.3)] {
                let ours = crop_to_full(pc, c, b, &cam);
                let theirs = hamer_published(pc, c, b, [w as f64, h as f64], f);
                for k in 0..3 {
                    assert!((ours[k] - theirs[k]).abs() < 1e-6, "{ours:?} vs {theirs:?}");
                }
            }
        }
    }

    fn hand() -> Vec<[f64; 3]> {
        (0..21).map(|i| [0.01 * (i % 5) as f64 - 0.02, -0.008 * (i / 5) as f64 * 2.0, 0.004 * ((i * 7) % 5) as f64]).collect()
    }

    #[test]
    fn synthetic_hand_translation_is_recovered() {
        let cam = Camera { fx: 513.3, fy: 510.0, cx: 320.5, cy: 181.0 };
        let t_true = [0.08, 0.05, 0.45];
        let joints = hand();
        let kp: Vec<[f64; 2]> = joints
            .iter()
            .map(|j| {
                let (u, v) = cam.project(&Vector3::new(j[0] + t_true[0], j[1] + t_true[1], j[2] + t_true[2]));
                [u, v]
            })
            .collect();
        // From a weak-perspective start 10 cm off in depth.
        let t = refine_translation(&joints, &kp, &cam, [0.1, 0.03, 0.55]);
        let err_mm = ((t[0] - t_true[0]).powi(2) + (t[1] - t_true[1]).powi(2) + (t[2] - t_true[2]).powi(2)).sqrt() * 1000.0;
        assert!(err_mm < 1.0, "{err_mm} mm");
        assert!(reprojection_error(&joints, t, &kp, &cam) < 0.5);
        let p = place_world(&joints, &kp, &cam).unwrap();
        assert!((p.camera_t[2] - 0.45).abs() < 1e-3);
        assert!(p.reprojection_error.unwrap() < 0.5);
    }

    #[test]
    fn k_scales_with_the_annotation_frame() {
        let k = Intrinsics { fx: 770.0, fy: 760.0, cx: 480.0, cy: 270.0 };
        let c = Camera::from_k(&k, 640, 360);
        assert!((c.fx - 770.0 * 2.0 / 3.0).abs() < 1e-9);
        assert!((c.cx - 320.0).abs() < 1e-9 && (c.cy - 180.0).abs() < 1e-9);
    }
}
