//! MediaPipe palm detection on a 192x192 letterbox: 2016 SSD anchors, sigmoid scores, weighted NMS,
//! and the rotated square hand ROI derived from a palm (wrist to middle-finger MCP, shift -0.5,
//! scale 2.6), as in MediaPipe's `palm_detection_cpu` and `palm_detection_detection_to_roi` graphs.

use super::Roi;

pub const PALM_INPUT: usize = 192;
pub const NUM_ANCHORS: usize = 2016;
const NMS_IOU: f64 = 0.3;

/// A palm in normalised image coordinates: box `[x0, y0, x1, y1]` and 7 keypoints.
#[derive(Debug, Clone)]
pub struct Palm {
    pub score: f32,
    pub bbox: [f64; 4],
    pub keypoints: [[f64; 2]; 7],
}

/// SSD anchor centres: strides 8, 16, 16, 16 with 2 anchors per layer; layers of equal stride merge
/// into 24x24x2 + 12x12x6 = 2016.
pub fn anchors() -> Vec<[f64; 2]> {
    let strides = [8usize, 16, 16, 16];
    let mut out = Vec::with_capacity(NUM_ANCHORS);
    let mut i = 0;
    while i < strides.len() {
        let mut j = i;
        while j < strides.len() && strides[j] == strides[i] {
            j += 1;
        }
        let per_cell = 2 * (j - i);
        let fm = PALM_INPUT.div_ceil(strides[i]);
        for y in 0..fm {
            for x in 0..fm {
                for _ in 0..per_cell {
                    out.push([(x as f64 + 0.5) / fm as f64, (y as f64 + 0.5) / fm as f64]);
                }
            }
        }
        i = j;
    }
    out
}

fn iou(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let ix = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let iy = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = ix * iy;
    let u = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter;
    if u > 0.0 {
        inter / u
    } else {
        0.0
    }
}

/// Decodes the raw model outputs (`raw [2016 x 18]`, `logits [2016]`) into palms in normalised image
/// coordinates, removing the letterbox padding `pad` (left, top, right, bottom).
pub fn decode(anchors: &[[f64; 2]], raw: &[f32], logits: &[f32], threshold: f32, pad: [f64; 4]) -> Vec<Palm> {
    let n = anchors.len().min(logits.len()).min(raw.len() / 18);
    let s = PALM_INPUT as f64;
    let score = |i: usize| 1.0 / (1.0 + (-(logits[i].clamp(-100.0, 100.0))).exp());
    let boxes: Vec<[f64; 4]> = (0..n)
        .map(|i| {
            let r = &raw[i * 18..i * 18 + 4];
            let (cx, cy) = (r[0] as f64 / s + anchors[i][0], r[1] as f64 / s + anchors[i][1]);
            let (w, h) = (r[2] as f64 / s, r[3] as f64 / s);
            [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0]
        })
        .collect();
    let kp = |i: usize, k: usize| -> [f64; 2] {
        [raw[i * 18 + 4 + 2 * k] as f64 / s + anchors[i][0], raw[i * 18 + 5 + 2 * k] as f64 / s + anchors[i][1]]
    };
    // Only detections with a box of positive, finite size and finite keypoints take part: a degenerate
    // box has no overlap with anything, itself included, and a NaN poisons every average it joins.
    let sound = |i: usize| {
        let b = &boxes[i];
        b.iter().all(|v| v.is_finite()) && b[2] > b[0] && b[3] > b[1] && (0..7).all(|k| kp(i, k).iter().all(|v| v.is_finite()))
    };
    let mut idx: Vec<usize> = (0..n).filter(|&i| score(i) >= threshold && sound(i)).collect();
    idx.sort_by(|&a, &b| score(b).total_cmp(&score(a)).then(a.cmp(&b)));
    // Weighted NMS: each group around the best remaining box is averaged by score. The best box is in
    // its own group, so every round removes at least one detection and the loop ends.
    let mut remaining = idx;
    let mut out = Vec::new();
    while let Some(&top) = remaining.first() {
        let (group, rest): (Vec<usize>, Vec<usize>) = remaining.iter().partition(|&&k| k == top || iou(&boxes[top], &boxes[k]) > NMS_IOU);
        remaining = rest;
        let wsum: f64 = group.iter().map(|&k| score(k) as f64).sum();
        let mut b = [0.0; 4];
        let mut kps = [[0.0; 2]; 7];
        for &k in &group {
            // Scores under f32's range (a logit clamped at -100) all weigh the same.
            let w = if wsum > 0.0 { score(k) as f64 / wsum } else { 1.0 / group.len() as f64 };
            for (j, v) in b.iter_mut().enumerate() {
                *v += boxes[k][j] * w;
            }
            for (j, p) in kps.iter_mut().enumerate() {
                let q = kp(k, j);
                p[0] += q[0] * w;
                p[1] += q[1] * w;
            }
        }
        let (l, t, r, bt) = (pad[0], pad[1], pad[2], pad[3]);
        let (sx, sy) = (1.0 - l - r, 1.0 - t - bt);
        let bbox = [(b[0] - l) / sx, (b[1] - t) / sy, (b[2] - l) / sx, (b[3] - t) / sy];
        for p in kps.iter_mut() {
            *p = [(p[0] - l) / sx, (p[1] - t) / sy];
        }
        out.push(Palm { score: score(top), bbox, keypoints: kps });
    }
    out
}

/// `a - 2π floor((a + π) / 2π)`: an angle in [-π, π).
pub fn normalize_angle(a: f64) -> f64 {
    a - 2.0 * std::f64::consts::PI * ((a + std::f64::consts::PI) / (2.0 * std::f64::consts::PI)).floor()
}

/// The hand ROI (pixels) for a palm in a `w x h` image.
pub fn palm_to_roi(p: &Palm, w: f64, h: f64) -> Roi {
    let (x0, y0) = (p.keypoints[0][0] * w, p.keypoints[0][1] * h);
    let (x1, y1) = (p.keypoints[2][0] * w, p.keypoints[2][1] * h);
    let rot = normalize_angle(std::f64::consts::FRAC_PI_2 - (-(y1 - y0)).atan2(x1 - x0));
    let b = p.bbox;
    let (mut xc, mut yc) = ((b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0);
    let (bw, bh) = (b[2] - b[0], b[3] - b[1]);
    let shift_y = -0.5;
    xc += -(h * bh * shift_y * rot.sin()) / w;
    yc += (h * bh * shift_y * rot.cos()) / h;
    let side = (bw * w).max(bh * h) * 2.6;
    Roi { xc: xc * w, yc: yc * h, size: side, rot }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn there_are_2016_anchors_on_two_grids() {
        let a = anchors();
        assert_eq!(a.len(), NUM_ANCHORS);
        assert_eq!(a[0], [0.5 / 24.0, 0.5 / 24.0]);
        assert_eq!(a[1], a[0]);
        assert_eq!(a[24 * 24 * 2], [0.5 / 12.0, 0.5 / 12.0]);
    }

    #[test]
    fn weighted_nms_merges_overlaps_and_keeps_apart() {
        let a = vec![[0.5, 0.5]; 3];
        let mut raw = vec![0f32; 3 * 18];
        for (i, dx) in [0.0f32, 2.0, 120.0].iter().enumerate() {
            raw[i * 18] = *dx - if i == 2 { 80.0 } else { 0.0 };
            raw[i * 18 + 2] = 40.0;
            raw[i * 18 + 3] = 40.0;
        }
        let logits = [3.0f32, 1.0, 2.0];
        let p = decode(&a, &raw, &logits, 0.5, [0.0; 4]);
        assert_eq!(p.len(), 2);
        assert!((p[0].score - 1.0 / (1.0 + (-3.0f32).exp())).abs() < 1e-6);
        // The merged box sits between the two overlapping ones, nearer the stronger.
        let cx = (p[0].bbox[0] + p[0].bbox[2]) / 2.0;
        assert!(cx > 0.5 && cx < 0.5 + 1.0 / 192.0, "{cx}");
        assert!(decode(&a, &raw, &[-5.0, -5.0, -5.0], 0.5, [0.0; 4]).is_empty());
    }

    #[test]
    fn upright_palm_gives_zero_rotation() {
        let mut kp = [[0.5, 0.6]; 7];
        kp[2] = [0.5, 0.4]; // middle MCP straight above the wrist
        let p = Palm { score: 0.9, bbox: [0.4, 0.4, 0.6, 0.6], keypoints: kp };
        let r = palm_to_roi(&p, 100.0, 100.0);
        assert!(r.rot.abs() < 1e-12);
        assert!((r.size - 52.0).abs() < 1e-9);
        assert!((r.yc - 40.0).abs() < 1e-9, "shifted up by half the box: {}", r.yc);
    }

    /// Any raw output (degenerate, NaN and infinite boxes and keypoints among them) at any threshold in
    /// range, 0.0 included, decodes in at most one round per detection, to finite palms.
    #[test]
    fn nms_ends_for_any_boxes_and_any_threshold() {
        let anchors = anchors();
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (x >> 33) as f32 / (1u64 << 31) as f32
        };
        for round in 0..10 {
            let special = [0.0, -0.0, -5.0, f32::NAN, f32::INFINITY, f32::NEG_INFINITY];
            let raw: Vec<f32> = (0..anchors.len() * 18)
                .map(|i| match (next() * 10.0) as u32 {
                    0 => special[(i + round) % special.len()],
                    1 => 0.0,
                    _ => (next() - 0.5) * 400.0,
                })
                .collect();
            let logits: Vec<f32> = (0..anchors.len()).map(|_| (next() - 0.5) * 400.0).collect();
            for threshold in [0.0, 1e-9, 0.25, 0.5, 0.999, 1.0] {
                let palms = decode(&anchors, &raw, &logits, threshold, [0.0; 4]);
                assert!(palms.len() <= anchors.len());
                assert!(palms.iter().all(|p| p.bbox.iter().chain(p.keypoints.iter().flatten()).all(|v| v.is_finite())));
                assert!(palms.iter().all(|p| p.score >= threshold));
            }
        }
    }
}
