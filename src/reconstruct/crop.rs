//! HaMeR's crop, exactly as its `ViTDetDataset` prepares one: when the box is much larger than the
//! 256-px patch (`d = box_size / 256 / 2 > 1.1`), the frame is first blurred with a Gaussian of
//! `sigma = (d - 1) / 2` (skimage's `gaussian`: truncate 4, edges `nearest`); left hands are mirrored
//! (`c_x = W - c_x - 1`) so the network sees a right hand; then a 256x256 affine patch of side `box_size`
//! centred on the box (OpenCV `warpAffine` conventions: bilinear, 1/32-pixel coordinates, black border);
//! then ImageNet normalisation on 0..255 values, RGB, CHW.

use image::RgbImage;

pub const PATCH: usize = 256;
pub const MEAN: [f32; 3] = [0.485, 0.456, 0.406];
pub const STD: [f32; 3] = [0.229, 0.224, 0.225];
/// Blur only when the box is this many times larger than half the patch.
const BLUR_FROM: f64 = 1.1;

/// The anti-alias blur HaMeR applies for a box of `box_size` pixels, if any.
pub fn blur_sigma(box_size: f64) -> Option<f64> {
    let d = box_size / PATCH as f64 / 2.0;
    (d > BLUR_FROM).then(|| (d - 1.0) / 2.0)
}

/// Normalised 1-D Gaussian weights of radius `int(4 sigma + 0.5)` (scipy's `gaussian_filter1d`).
pub fn gaussian_kernel(sigma: f64) -> Vec<f64> {
    let r = (4.0 * sigma + 0.5) as i64;
    let w: Vec<f64> = (-r..=r).map(|x| (-0.5 * (x * x) as f64 / (sigma * sigma)).exp()).collect();
    let s: f64 = w.iter().sum();
    w.into_iter().map(|v| v / s).collect()
}

/// A float image (HWC, 0..255) restricted to the rows/columns a crop reads, blurred or not.
struct Source {
    x0: i64,
    y0: i64,
    w: i64,
    h: i64,
    full_w: i64,
    full_h: i64,
    data: Vec<f64>,
}

impl Source {
    /// Pixel `(x, y)` of the full image (outside it: None, the black border).
    #[inline]
    fn get(&self, x: i64, y: i64, c: usize) -> f64 {
        if x < 0 || y < 0 || x >= self.full_w || y >= self.full_h {
            return 0.0;
        }
        let (lx, ly) = (x - self.x0, y - self.y0);
        debug_assert!(lx >= 0 && ly >= 0 && lx < self.w && ly < self.h);
        self.data[((ly * self.w + lx) * 3) as usize + c]
    }
}

/// The full-image rectangle `[x0, x1) x [y0, y1)` of `img`, blurred with `kernel` (edges replicate the
/// full image's border, as `mode='nearest'` does on the whole image).
fn region(img: &RgbImage, x0: i64, y0: i64, x1: i64, y1: i64, kernel: Option<&[f64]>) -> Source {
    let (fw, fh) = (img.width() as i64, img.height() as i64);
    let (x0, y0, x1, y1) = (x0.clamp(0, fw), y0.clamp(0, fh), x1.clamp(0, fw), y1.clamp(0, fh));
    let (w, h) = ((x1 - x0).max(0), (y1 - y0).max(0));
    let raw = img.as_raw();
    let px = |x: i64, y: i64, c: usize| raw[((y.clamp(0, fh - 1) * fw + x.clamp(0, fw - 1)) * 3) as usize + c] as f64;
    let mut data = vec![0.0; (w * h * 3) as usize];
    match kernel {
        None => {
            for y in 0..h {
                for x in 0..w {
                    for c in 0..3 {
                        data[((y * w + x) * 3) as usize + c] = px(x0 + x, y0 + y, c);
                    }
                }
            }
        }
        Some(k) => {
            let r = (k.len() / 2) as i64;
            // Rows first (along y, scipy's axis 0), over the columns needed, then along x.
            let (cx0, cx1) = (x0 - r, x1 + r);
            let cw = cx1 - cx0;
            let mut tmp = vec![0.0; (cw * h * 3) as usize];
            for y in 0..h {
                for xi in 0..cw {
                    for c in 0..3 {
                        let mut acc = 0.0;
                        for (j, kv) in k.iter().enumerate() {
                            acc += kv * px(cx0 + xi, y0 + y + j as i64 - r, c);
                        }
                        tmp[((y * cw + xi) * 3) as usize + c] = acc;
                    }
                }
            }
            for y in 0..h {
                for x in 0..w {
                    for c in 0..3 {
                        let mut acc = 0.0;
                        for (j, kv) in k.iter().enumerate() {
                            // Column index in the full image, clamped (nearest), then into tmp.
                            let gx = (x0 + x + j as i64 - r).clamp(0, fw - 1);
                            acc += kv * tmp[((y * cw + (gx - cx0)) * 3) as usize + c];
                        }
                        data[((y * w + x) * 3) as usize + c] = acc;
                    }
                }
            }
        }
    }
    Source { x0, y0, w, h, full_w: fw, full_h: fh, data }
}

/// The normalised CHW patch (3 x 256 x 256) HaMeR sees for a hand box on `img`.
pub fn hamer_crop(img: &RgbImage, center: [f32; 2], box_size: f32, is_right: bool) -> Vec<f32> {
    let (fw, fh) = (img.width() as i64, img.height() as i64);
    let b = box_size as f64;
    let (cx, cy) = (center[0] as f64, center[1] as f64);
    // After mirroring (left hands) the centre is W - cx - 1; sampling the mirrored image at x reads the
    // original at W - 1 - x.
    let mcx = if is_right { cx } else { fw as f64 - cx - 1.0 };
    let scale = b / PATCH as f64;
    let kernel = blur_sigma(b).map(gaussian_kernel);
    // The rectangle of the original image the patch can read (+2 for the bilinear neighbours).
    let half = b / 2.0 + 2.0;
    let (lo_x, hi_x) = if is_right { (cx - half, cx + half) } else { (fw as f64 - 1.0 - (mcx + half), fw as f64 - 1.0 - (mcx - half)) };
    let src = region(
        img,
        lo_x.floor() as i64 - 1,
        (cy - half).floor() as i64 - 1,
        hi_x.ceil() as i64 + 2,
        (cy + half).ceil() as i64 + 2,
        kernel.as_deref(),
    );
    let mut out = vec![0f32; 3 * PATCH * PATCH];
    let plane = PATCH * PATCH;
    for y in 0..PATCH {
        for x in 0..PATCH {
            // gen_trans_from_patch_cv: patch centre (128, 128) <- box centre, 256 px <- box_size.
            let sx = mcx + (x as f64 - PATCH as f64 * 0.5) * scale;
            let sy = cy + (y as f64 - PATCH as f64 * 0.5) * scale;
            let (sx, sy) = ((sx * 32.0).round() / 32.0, (sy * 32.0).round() / 32.0);
            let (x0, y0) = (sx.floor(), sy.floor());
            let (ax, ay) = (sx - x0, sy - y0);
            let (x0, y0) = (x0 as i64, y0 as i64);
            for c in 0..3 {
                let g = |xm: i64, y: i64| {
                    // xm is a column of the (possibly mirrored) image.
                    let xo = if is_right { xm } else { fw - 1 - xm };
                    if xm < 0 || xm >= fw {
                        0.0
                    } else {
                        src.get(xo, y, c)
                    }
                };
                let v =
                    (g(x0, y0) * (1.0 - ax) + g(x0 + 1, y0) * ax) * (1.0 - ay) + (g(x0, y0 + 1) * (1.0 - ax) + g(x0 + 1, y0 + 1) * ax) * ay;
                out[c * plane + y * PATCH + x] = ((v - 255.0 * MEAN[c] as f64) / (255.0 * STD[c] as f64)) as f32;
            }
        }
    }
    let _ = fh;
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blur_only_for_large_boxes() {
        assert_eq!(blur_sigma(500.0), None);
        let s = blur_sigma(1024.0).unwrap();
        assert!((s - 0.5).abs() < 1e-12);
        let k = gaussian_kernel(0.5);
        assert_eq!(k.len(), 5);
        assert!((k.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_box_covering_the_image_centre_reads_its_centre_pixel() {
        let img = RgbImage::from_fn(64, 64, |x, y| image::Rgb([(x * 4) as u8, (y * 4) as u8, 128]));
        // A 256-px box centred at (32, 32): scale 1, patch (128, 128) <- image (32, 32).
        let p = hamer_crop(&img, [32.0, 32.0], 256.0, true);
        let r = p[128 * PATCH + 128] * 255.0 * STD[0] + 255.0 * MEAN[0];
        assert!((r - 128.0).abs() < 1e-3, "{r}");
        // Outside the image: black, i.e. -mean/std after normalisation.
        assert!((p[0] - (-MEAN[0] / STD[0])).abs() < 1e-5);
    }

    #[test]
    fn a_left_hand_crop_is_the_mirror_of_the_mirrored_right_hand() {
        let img = RgbImage::from_fn(80, 60, |x, y| image::Rgb([(x * 3) as u8, (y * 4) as u8, ((x * y) % 251) as u8]));
        let mirrored = RgbImage::from_fn(80, 60, |x, y| *img.get_pixel(79 - x, y));
        let left = hamer_crop(&img, [30.0, 25.0], 100.0, false);
        let right_of_mirror = hamer_crop(&mirrored, [80.0 - 30.0 - 1.0, 25.0], 100.0, true);
        assert_eq!(left, right_of_mirror);
    }
}
