//! Text on RGB images: DejaVu Sans (vendored in `models/fonts/` with its licence, embedded in the
//! binary) rasterised with `ab_glyph`, alpha-blended. Only what the preview needs: a line at a pixel
//! position and size, its width, and a line cut to fit a width.

use ab_glyph::{Font, FontRef, PxScale, ScaleFont};
use image::{Rgb, RgbImage};
use std::sync::OnceLock;

static FONT_BYTES: &[u8] = include_bytes!("../../../models/fonts/DejaVuSans.ttf");

fn font() -> &'static FontRef<'static> {
    static F: OnceLock<FontRef<'static>> = OnceLock::new();
    F.get_or_init(|| FontRef::try_from_slice(FONT_BYTES).expect("the vendored font parses"))
}

/// The width in pixels of `text` at `size` px.
pub fn width(text: &str, size: f32) -> f32 {
    let f = font().as_scaled(PxScale::from(size));
    let mut w = 0.0;
    let mut prev = None;
    for c in text.chars() {
        let id = f.glyph_id(c);
        if let Some(p) = prev {
            w += f.kern(p, id);
        }
        w += f.h_advance(id);
        prev = Some(id);
    }
    w
}

/// `text`, cut with an ellipsis to at most `max_width` pixels at `size`.
pub fn fit(text: &str, size: f32, max_width: f32) -> String {
    if width(text, size) <= max_width {
        return text.to_owned();
    }
    let mut chars: Vec<char> = text.chars().collect();
    while !chars.is_empty() && width(&format!("{}…", chars.iter().collect::<String>()), size) > max_width {
        chars.pop();
    }
    format!("{}…", chars.iter().collect::<String>())
}

/// Draws one line of `text` with its top-left at `(x, y)`, `size` px high, in `color`.
pub fn draw(img: &mut RgbImage, text: &str, x: f32, y: f32, size: f32, color: Rgb<u8>) {
    let f = font().as_scaled(PxScale::from(size));
    let baseline = y + f.ascent();
    let mut pen = x;
    let mut prev = None;
    for c in text.chars() {
        let id = f.glyph_id(c);
        if let Some(p) = prev {
            pen += f.kern(p, id);
        }
        let glyph = id.with_scale_and_position(PxScale::from(size), ab_glyph::point(pen, baseline));
        pen += f.h_advance(id);
        prev = Some(id);
        let Some(outline) = font().outline_glyph(glyph) else { continue };
        let b = outline.px_bounds();
        outline.draw(|gx, gy, cov| {
            let (px, py) = (b.min.x as i64 + gx as i64, b.min.y as i64 + gy as i64);
            if px < 0 || py < 0 || px >= img.width() as i64 || py >= img.height() as i64 {
                return;
            }
            let p = img.get_pixel_mut(px as u32, py as u32);
            for k in 0..3 {
                p[k] = (p[k] as f32 * (1.0 - cov) + color[k] as f32 * cov).round() as u8;
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_drawn_measured_and_fitted() {
        let mut img = RgbImage::new(200, 30);
        draw(&mut img, "uid 3.0 s", 2.0, 2.0, 16.0, Rgb([255, 255, 255]));
        let lit = img.pixels().filter(|p| p[0] > 128).count();
        assert!(lit > 50, "{lit} lit pixels");
        assert!(width("abc", 16.0) > width("ab", 16.0));
        let cut = fit("a very long caption that does not fit", 12.0, 60.0);
        assert!(cut.ends_with('…') && width(&cut, 12.0) <= 60.0, "{cut}");
    }
}
