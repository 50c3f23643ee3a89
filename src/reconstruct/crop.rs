//! HaMeR's crop, exactly as its `ViTDetDataset` prepares one: when the box is much larger than the
//! 256-px patch (`d = box_size / 256 / 2 > 1.1`), the frame is first blurred with a Gaussian of
//! `sigma = (d - 1) / 2` (skimage's `gaussian`: truncate 4, edges `nearest`); left hands are mirrored
//! (`c_x = W - c_x - 1`) so the network sees a right hand; then a 256x256 affine patch of side `box_size`
//! centred on the box, warped as `cv2.warpAffine(INTER_LINEAR, BORDER_CONSTANT 0)` does it, bit for bit:
//! the transform from `cv2.getAffineTransform` on float32 points (the same LU solve), inverted as
//! `warpAffine` inverts it, source coordinates in 1/32 px by OpenCV's fixed-point arithmetic (10-bit
//! steps, round-half-even, arithmetic shifts), and on the un-blurred uint8 frame OpenCV's integer
//! bilinear weights (15 bits, `(sum + 2^14) >> 15`), so the patch equals OpenCV's to the gray level; on
//! the blurred float frame, float weights as OpenCV uses them. Then ImageNet normalisation on 0..255
//! values, RGB, CHW.
//!
//! OpenCV 5 warps uint8 frames another way ([`CropKernel::OpenCv5`], `[reconstruct] crop = "opencv5"`):
//! the inverse map narrowed to float32, a row term `y m1 + m2` in float32, source coordinates
//! `fma(m0, x, row)`, the fractions as weights, two horizontal float32 `fma` lerps and a vertical one,
//! rounded half to even: OpenCV's own kernel bit for bit (with `cv2.ipp.setUseIPP(False)`; the PyPI
//! wheel's default IPP path differs from it by 1 gray level on 32 of the test's 1,376,256 values, about
//! 1 in 43,000, a rate that varies with the frames: docs/models.md). Its float path (blurred frames) is
//! unchanged.

use crate::util::image_ops::{bilinear_weights as weights, cv_round, INTER_BITS, INTER_TAB_SIZE, REMAP_COEF_BITS};
use image::RgbImage;

pub const PATCH: usize = 256;
pub const MEAN: [f32; 3] = [0.485, 0.456, 0.406];
pub const STD: [f32; 3] = [0.229, 0.224, 0.225];
pub use crate::config::CropKernel;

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

/// `cv2.getAffineTransform` for three point pairs given as float32, as OpenCV computes it: the 6x6
/// system solved by LU with partial pivoting in double (OpenCV's `LUImpl`), row-major 2x3.
pub fn get_affine_transform(src: [[f32; 2]; 3], dst: [[f32; 2]; 3]) -> [f64; 6] {
    let mut a = [0f64; 36];
    let mut b = [0f64; 6];
    for i in 0..3 {
        let (j, k) = (i * 12, i * 12 + 6);
        a[j] = src[i][0] as f64;
        a[k + 3] = src[i][0] as f64;
        a[j + 1] = src[i][1] as f64;
        a[k + 4] = src[i][1] as f64;
        a[j + 2] = 1.0;
        a[k + 5] = 1.0;
        b[i * 2] = dst[i][0] as f64;
        b[i * 2 + 1] = dst[i][1] as f64;
    }
    let m = 6;
    for i in 0..m {
        let mut k = i;
        for j in i + 1..m {
            if a[j * m + i].abs() > a[k * m + i].abs() {
                k = j;
            }
        }
        if k != i {
            for j in i..m {
                a.swap(i * m + j, k * m + j);
            }
            b.swap(i, k);
        }
        let d = -1.0 / a[i * m + i];
        for j in i + 1..m {
            let alpha = a[j * m + i] * d;
            for k in i + 1..m {
                a[j * m + k] += alpha * a[i * m + k];
            }
            b[j] += alpha * b[i];
        }
    }
    for i in (0..m).rev() {
        let mut s = b[i];
        for k in i + 1..m {
            s -= a[i * m + k] * b[k];
        }
        b[i] = s / a[i * m + i];
    }
    b
}

/// HaMeR's `gen_trans_from_patch_cv` (no rotation, scale 1) for a square box: the float32 points it
/// hands to `getAffineTransform`.
fn patch_transform(cx: f64, cy: f64, size: f64) -> [f64; 6] {
    let half = (size * 0.5) as f32 as f64;
    let (cx32, cy32) = (cx as f32, cy as f32);
    let src = [[cx32, cy32], [cx32, (cy + half) as f32], [(cx + half) as f32, cy32]];
    let p = PATCH as f32 * 0.5;
    let dst = [[p, p], [p, p + p], [p + p, p]];
    get_affine_transform(src, dst)
}

/// `warpAffine`'s inverse of a forward 2x3 map (destination -> source).
fn invert_affine(m: [f64; 6]) -> [f64; 6] {
    let mut m = m;
    let d = m[0] * m[4] - m[1] * m[3];
    let d = if d != 0.0 { 1.0 / d } else { 0.0 };
    let (a11, a22) = (m[4] * d, m[0] * d);
    m[0] = a11;
    m[1] *= -d;
    m[3] *= -d;
    m[4] = a22;
    let b1 = -m[0] * m[2] - m[1] * m[5];
    let b2 = -m[3] * m[2] - m[4] * m[5];
    m[2] = b1;
    m[5] = b2;
    m
}

const AB_BITS: i32 = 10;
const AB_SCALE: f64 = (1 << AB_BITS) as f64;

/// For every patch pixel, OpenCV's source coordinates: integer `(sx, sy)` and the 1/32 fractions
/// `(fx, fy)`, from the inverse map `m` (`WarpAffineInvoker`'s fixed-point arithmetic).
fn source_grid(m: [f64; 6]) -> Vec<(i32, i32, i32, i32)> {
    let round_delta = (AB_SCALE as i32) / INTER_TAB_SIZE / 2;
    let adelta: Vec<i32> = (0..PATCH).map(|x| cv_round(m[0] * x as f64 * AB_SCALE)).collect();
    let bdelta: Vec<i32> = (0..PATCH).map(|x| cv_round(m[3] * x as f64 * AB_SCALE)).collect();
    let mut out = Vec::with_capacity(PATCH * PATCH);
    for y in 0..PATCH {
        let x0 = cv_round((m[1] * y as f64 + m[2]) * AB_SCALE) + round_delta;
        let y0 = cv_round((m[4] * y as f64 + m[5]) * AB_SCALE) + round_delta;
        for x in 0..PATCH {
            let xx = x0.wrapping_add(adelta[x]) >> (AB_BITS - INTER_BITS);
            let yy = y0.wrapping_add(bdelta[x]) >> (AB_BITS - INTER_BITS);
            out.push((xx >> INTER_BITS, yy >> INTER_BITS, xx & (INTER_TAB_SIZE - 1), yy & (INTER_TAB_SIZE - 1)));
        }
    }
    out
}

/// OpenCV 5's source position for patch pixel `(x, y)` of the inverse map `m` (narrowed to f32): the
/// top-left tap `(ix, iy)` and the fractions `(a, b)` that weight the taps.
fn opencv5_position(m: &[f32; 6], x: usize, y: usize) -> (i32, i32, f32, f32) {
    let (rx, ry) = (y as f32 * m[1] + m[2], y as f32 * m[4] + m[5]);
    let (sx, sy) = (m[0].mul_add(x as f32, rx), m[3].mul_add(x as f32, ry));
    let (fx, fy) = (sx.floor(), sy.floor());
    (fx as i32, fy as i32, sx - fx, sy - fy)
}

/// OpenCV 5's uint8 bilinear value of taps `[p00, p01, p10, p11]` at fractions `(a, b)`.
fn opencv5_lerp([p00, p01, p10, p11]: [f32; 4], a: f32, b: f32) -> f32 {
    let top = a.mul_add(p01 - p00, p00);
    let bottom = a.mul_add(p11 - p10, p10);
    b.mul_add(bottom - top, top).round_ties_even().clamp(0.0, 255.0)
}

/// The normalised CHW patch (3 x 256 x 256) HaMeR sees for a hand box on `img`, with OpenCV 4's warp.
pub fn hamer_crop(img: &RgbImage, center: [f32; 2], box_size: f32, is_right: bool) -> Vec<f32> {
    hamer_crop_with(img, center, box_size, is_right, CropKernel::OpenCv4)
}

/// The normalised CHW patch HaMeR sees for a hand box, with the OpenCV `kernel` chooses.
pub fn hamer_crop_with(img: &RgbImage, center: [f32; 2], box_size: f32, is_right: bool, kernel_kind: CropKernel) -> Vec<f32> {
    let (fw, fh) = (img.width() as i64, img.height() as i64);
    let b = box_size as f64;
    let (cx, cy) = (center[0] as f64, center[1] as f64);
    // After mirroring (left hands) the centre is W - cx - 1; sampling the mirrored image at x reads the
    // original at W - 1 - x.
    let mcx = if is_right { cx } else { fw as f64 - cx - 1.0 };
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
    let m = invert_affine(patch_transform(mcx, cy, b));
    let blurred = kernel.is_some();
    let raw = img.as_raw();
    // A tap of the (possibly mirrored) frame, as OpenCV reads it: outside the frame, the black border.
    let tap_u8 = |xm: i32, y: i32, c: usize| -> i32 {
        if xm < 0 || y < 0 || xm as i64 >= fw || y as i64 >= fh {
            return 0;
        }
        let xo = if is_right { xm as i64 } else { fw - 1 - xm as i64 };
        raw[((y as i64 * fw + xo) * 3) as usize + c] as i32
    };
    let tap_f = |xm: i32, y: i32, c: usize| -> f64 {
        if xm < 0 || y < 0 || xm as i64 >= fw || y as i64 >= fh {
            return 0.0;
        }
        let xo = if is_right { xm as i64 } else { fw - 1 - xm as i64 };
        src.get(xo, y as i64, c)
    };
    let mut out = vec![0f32; 3 * PATCH * PATCH];
    let plane = PATCH * PATCH;
    let norm = |v: f64, c: usize| ((v - 255.0 * MEAN[c] as f64) / (255.0 * STD[c] as f64)) as f32;
    if kernel_kind == CropKernel::OpenCv5 && !blurred {
        let m32 = m.map(|v| v as f32);
        for i in 0..plane {
            let (ix, iy, a, b) = opencv5_position(&m32, i % PATCH, i / PATCH);
            for c in 0..3 {
                let t = |x: i32, y: i32| tap_u8(x, y, c) as f32;
                let v = opencv5_lerp([t(ix, iy), t(ix + 1, iy), t(ix, iy + 1), t(ix + 1, iy + 1)], a, b);
                out[c * plane + i] = norm(v as f64, c);
            }
        }
        return out;
    }
    for (i, &(sx, sy, fx, fy)) in source_grid(m).iter().enumerate() {
        let (wf, wi) = weights(fx, fy);
        for c in 0..3 {
            let v = if blurred {
                tap_f(sx, sy, c) * wf[0] as f64
                    + tap_f(sx + 1, sy, c) * wf[1] as f64
                    + tap_f(sx, sy + 1, c) * wf[2] as f64
                    + tap_f(sx + 1, sy + 1, c) * wf[3] as f64
            } else {
                let acc = tap_u8(sx, sy, c) * wi[0]
                    + tap_u8(sx + 1, sy, c) * wi[1]
                    + tap_u8(sx, sy + 1, c) * wi[2]
                    + tap_u8(sx + 1, sy + 1, c) * wi[3];
                ((acc + (1 << (REMAP_COEF_BITS - 1))) >> REMAP_COEF_BITS).clamp(0, 255) as f64
            };
            out[c * plane + i] = norm(v, c);
        }
    }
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
