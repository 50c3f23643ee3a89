//! MediaPipe hand landmarks on a 224x224 crop of a rotated square ROI (border replicate): 21 image
//! landmarks mapped back to pixels, presence, handedness and world landmarks; and the next frame's
//! ROI from the landmarks (MediaPipe's `hand_landmark_landmarks_to_roi`: landmark subset, scale 2.0,
//! shift -0.1), which is what lets the tracker skip the palm detector.

use super::palm::normalize_angle;
use super::Roi;
use crate::util::image_ops::{apply, invert, Affine};

pub const LANDMARK_INPUT: usize = 224;
/// Landmarks used for the tracking ROI: wrist, thumb CMC/MCP, and the MCP/PIP of each finger.
const PARTIAL: [usize; 12] = [0, 1, 2, 3, 5, 6, 9, 10, 13, 14, 17, 18];

/// The affine map from ROI-crop pixels (0..224) to image pixels.
pub fn crop_to_image(roi: &Roi) -> Affine {
    let s = roi.size;
    let (c, sn) = (roi.rot.cos(), roi.rot.sin());
    let (ux, uy) = ([c * s, sn * s], [-sn * s, c * s]);
    let o = [roi.xc - ux[0] / 2.0 - uy[0] / 2.0, roi.yc - ux[1] / 2.0 - uy[1] / 2.0];
    let k = LANDMARK_INPUT as f64;
    [ux[0] / k, uy[0] / k, o[0], ux[1] / k, uy[1] / k, o[1]]
}

/// The affine map from image pixels to ROI-crop pixels.
pub fn image_to_crop(roi: &Roi) -> Affine {
    invert(&crop_to_image(roi))
}

/// Maps the model's 21 (x, y, z) crop-unit landmarks to image pixels (z in the same pixel scale).
pub fn to_image(roi: &Roi, raw: &[f32]) -> [[f32; 3]; 21] {
    let m = crop_to_image(roi);
    let mut out = [[0f32; 3]; 21];
    for (i, p) in out.iter_mut().enumerate() {
        let (x, y) = apply(&m, raw[i * 3] as f64, raw[i * 3 + 1] as f64);
        *p = [x as f32, y as f32, (raw[i * 3 + 2] as f64 / LANDMARK_INPUT as f64 * roi.size) as f32];
    }
    out
}

/// The next frame's ROI from this frame's landmarks (pixels).
pub fn landmarks_to_roi(pts: &[[f32; 3]; 21]) -> Roi {
    let p: Vec<[f64; 2]> = PARTIAL.iter().map(|&i| [pts[i][0] as f64, pts[i][1] as f64]).collect();
    let (x0, y0) = (p[0][0], p[0][1]);
    let x1 = ((p[4][0] + p[8][0]) / 2.0 + p[6][0]) / 2.0;
    let y1 = ((p[4][1] + p[8][1]) / 2.0 + p[6][1]) / 2.0;
    let rot = normalize_angle(std::f64::consts::FRAC_PI_2 - (-(y1 - y0)).atan2(x1 - x0));
    let bounds = |v: &mut dyn Iterator<Item = [f64; 2]>| {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for q in v {
            for k in 0..2 {
                lo[k] = lo[k].min(q[k]);
                hi[k] = hi[k].max(q[k]);
            }
        }
        (lo, hi)
    };
    let (lo, hi) = bounds(&mut p.iter().copied());
    let ac = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
    let (c, s) = ((-rot).cos(), (-rot).sin());
    let proj: Vec<[f64; 2]> = p
        .iter()
        .map(|q| {
            let (dx, dy) = (q[0] - ac[0], q[1] - ac[1]);
            [dx * c - dy * s, dx * s + dy * c]
        })
        .collect();
    let (plo, phi) = bounds(&mut proj.iter().copied());
    let pc = [(plo[0] + phi[0]) / 2.0, (plo[1] + phi[1]) / 2.0];
    let (w, h) = (phi[0] - plo[0], phi[1] - plo[1]);
    let mut cx = pc[0] * rot.cos() - pc[1] * rot.sin() + ac[0];
    let mut cy = pc[0] * rot.sin() + pc[1] * rot.cos() + ac[1];
    let shift_y = -0.1;
    cx += -h * shift_y * rot.sin();
    cy += h * shift_y * rot.cos();
    Roi { xc: cx, yc: cy, size: w.max(h) * 2.0, rot }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crop_maps_corners_to_the_rotated_square() {
        let roi = Roi { xc: 100.0, yc: 50.0, size: 40.0, rot: 0.0 };
        let m = crop_to_image(&roi);
        assert_eq!(apply(&m, 0.0, 0.0), (80.0, 30.0));
        assert_eq!(apply(&m, 224.0, 224.0), (120.0, 70.0));
        let r = Roi { rot: std::f64::consts::FRAC_PI_2, ..roi };
        let (x, y) = apply(&crop_to_image(&r), 112.0, 112.0);
        assert!((x - 100.0).abs() < 1e-9 && (y - 50.0).abs() < 1e-9);
        let (u, v) = apply(&image_to_crop(&r), 100.0, 50.0);
        assert!((u - 112.0).abs() < 1e-9 && (v - 112.0).abs() < 1e-9);
    }

    #[test]
    fn upright_hand_roi_is_centred_and_unrotated() {
        // A hand pointing up: wrist at the bottom, fingers above.
        let mut pts = [[0f32; 3]; 21];
        for (i, p) in pts.iter_mut().enumerate() {
            let col = (i % 5) as f32;
            *p = [90.0 + col * 5.0, 100.0 - (i / 5) as f32 * 10.0, 0.0];
        }
        pts[0] = [100.0, 110.0, 0.0];
        let roi = landmarks_to_roi(&pts);
        assert!(roi.rot.abs() < 0.5, "{}", roi.rot);
        assert!(roi.size > 40.0 && roi.size < 200.0, "{}", roi.size);
    }
}
