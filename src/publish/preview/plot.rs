//! The preview's trajectory panels: each hand's `camera_t` over the clip's 16 frames, seen from the top
//! (x right, depth up) and from the side (depth right, y down), on one scale per view (undistorted),
//! with titled axes, ticks labelled in metres, a start and an end mark, and gaps where a hand is
//! missing (points are joined only between consecutive annotated frames).

use super::text;
use super::{ClipView, LEFT, RIGHT};
use crate::util::image_ops::{draw_line, draw_rect, fill_square};
use image::{Rgb, RgbImage};

pub const PANEL_WIDTH: u32 = 360;
const AXIS: Rgb<u8> = Rgb([150, 150, 150]);
const LABEL: Rgb<u8> = Rgb([220, 220, 220]);
const FONT: f32 = 12.0;
/// Margins of a plot inside its view: left (tick labels), right, top (title), bottom (ticks, axis name).
const MARGIN: (f32, f32, f32, f32) = (46.0, 12.0, 22.0, 34.0);

/// One hand side's positions, per annotated frame (`None`: not there, or no 3D).
pub struct Track {
    pub right: bool,
    pub points: Vec<Option<[f32; 3]>>,
}

/// The tracks of a clip: one per side that has a placed hand (the first such hand of a frame).
pub fn tracks(view: &ClipView) -> Vec<Track> {
    [true, false]
        .into_iter()
        .map(|right| Track {
            right,
            points: view.frames.iter().map(|f| f.2.iter().filter(|h| h.is_right == right).find_map(|h| h.camera_t)).collect(),
        })
        .filter(|t| t.points.iter().any(Option::is_some))
        .collect()
}

/// The smallest round number (1, 2 or 5 times a power of ten) at or above `x`, as the nearest float
/// to the decimal (0.1, not 0.099999994); 1 for a number that is not finite and positive. The preview's
/// ticks and the report's ticks and bin widths.
pub(crate) fn round_up(x: f64) -> f64 {
    if !(x.is_finite() && x > 0.0) {
        return 1.0;
    }
    let e = x.log10().floor() as i32;
    let step = |m: f64| if e < 0 { m / 10f64.powi(-e) } else { m * 10f64.powi(e) };
    [1.0, 2.0, 5.0, 10.0].into_iter().map(step).find(|s| *s >= x * (1.0 - 1e-9)).unwrap_or(step(10.0))
}

/// A tick step of 1, 2 or 5 times a power of ten giving about `n` ticks over `span`.
fn tick_step(span: f32, n: f32) -> f32 {
    round_up((span as f64 / n as f64).max(1e-6)) as f32
}

/// The most ticks an axis gets (a damaged row's values cannot make the loop run long).
const MAX_TICKS: usize = 64;

/// The multiples of `step` in `lo..=hi`, at most [`MAX_TICKS`]; none when the numbers are not usable.
fn ticks(lo: f32, hi: f32, step: f32) -> impl Iterator<Item = f32> {
    let first = (lo / step).ceil() * step;
    let n = if first.is_finite() && hi.is_finite() && step > 0.0 && first <= hi { ((hi - first) / step) as usize + 1 } else { 0 };
    (0..n.min(MAX_TICKS)).map(move |i| first + i as f32 * step)
}

/// The decimals a tick label of a `step` grid needs.
pub(crate) fn decimals(step: f64) -> usize {
    (-step.log10().floor() + 1e-9).max(0.0) as usize
}

pub struct View<'a> {
    pub title: &'a str,
    /// (horizontal, vertical) coordinates of `camera_t`, with their axis names.
    pub axes: (usize, usize),
    pub names: (&'a str, &'a str),
    /// Draw the vertical coordinate upwards.
    pub up: bool,
}

/// Draws one view into `panel` between rows `top` and `top + height`.
pub fn draw_view(panel: &mut RgbImage, top: u32, height: u32, tracks: &[Track], v: &View) {
    let w = panel.width() as f32;
    let (x0, y0) = (MARGIN.0, top as f32 + MARGIN.2);
    let (x1, y1) = (w - MARGIN.1, (top + height) as f32 - MARGIN.3);
    text::draw(panel, v.title, 6.0, top as f32 + 4.0, FONT + 1.0, LABEL);
    draw_rect(panel, x0, y0, x1, y1, AXIS, 0);
    let pts: Vec<[f32; 3]> = tracks.iter().flat_map(|t| t.points.iter().flatten().copied()).collect();
    if pts.is_empty() {
        text::draw(panel, "no hand with 3D in this clip", x0 + 8.0, y0 + 8.0, FONT, LABEL);
        return;
    }
    let (ha, va) = v.axes;
    let range = |k: usize| {
        let lo = pts.iter().map(|p| p[k]).fold(f32::INFINITY, f32::min);
        let hi = pts.iter().map(|p| p[k]).fold(f32::NEG_INFINITY, f32::max);
        let pad = ((hi - lo) * 0.15).max(0.02);
        (lo - pad, hi + pad)
    };
    let ((mut hlo, mut hhi), (mut vlo, mut vhi)) = (range(ha), range(va));
    // One scale for both axes; the shorter range grows to fill its side.
    let s = ((x1 - x0) / (hhi - hlo)).min((y1 - y0) / (vhi - vlo));
    let grow = |lo: &mut f32, hi: &mut f32, px: f32| {
        let extra = (px / s - (*hi - *lo)) / 2.0;
        *lo -= extra;
        *hi += extra;
    };
    grow(&mut hlo, &mut hhi, x1 - x0);
    grow(&mut vlo, &mut vhi, y1 - y0);
    let to_px = |t: &[f32; 3]| (x0 + (t[ha] - hlo) * s, if v.up { y1 - (t[va] - vlo) * s } else { y0 + (t[va] - vlo) * s });
    // Ticks, labelled in metres.
    let step = tick_step((hhi - hlo).max(vhi - vlo), 4.0);
    let d = decimals(step as f64);
    for t in ticks(hlo, hhi, step) {
        let x = x0 + (t - hlo) * s;
        draw_line(panel, (x, y1), (x, y1 + 4.0), AXIS, 0);
        let label = format!("{t:.d$}");
        text::draw(panel, &label, x - text::width(&label, FONT) / 2.0, y1 + 5.0, FONT, LABEL);
    }
    for t in ticks(vlo, vhi, step) {
        let y = if v.up { y1 - (t - vlo) * s } else { y0 + (t - vlo) * s };
        draw_line(panel, (x0 - 4.0, y), (x0, y), AXIS, 0);
        let label = format!("{t:.d$}");
        text::draw(panel, &label, x0 - 6.0 - text::width(&label, FONT), y - FONT / 2.0, FONT, LABEL);
    }
    let hname = format!("{} (m) →", v.names.0);
    text::draw(panel, &hname, (x0 + x1 - text::width(&hname, FONT)) / 2.0, y1 + 19.0, FONT, LABEL);
    let vname = format!("{} (m) {}", v.names.1, if v.up { "↑" } else { "↓" });
    text::draw(panel, &vname, x0 + 4.0, y0 + 3.0, FONT, LABEL);
    for track in tracks {
        let color = if track.right { RIGHT } else { LEFT };
        let px: Vec<Option<(f32, f32)>> = track.points.iter().map(|p| p.as_ref().map(to_px)).collect();
        for pair in px.windows(2) {
            if let (Some(a), Some(b)) = (pair[0], pair[1]) {
                draw_line(panel, a, b, color, 0);
            }
        }
        for p in px.iter().flatten() {
            fill_square(panel, p.0.round() as i64, p.1.round() as i64, 2, color);
        }
        // The ends are the first and last frames with 3D, named by their tile number (`#03`), which
        // need not be the clip's first and last frames.
        let placed: Vec<(usize, (f32, f32))> = px.iter().enumerate().filter_map(|(i, p)| p.map(|p| (i, p))).collect();
        if let (Some(&(i, a)), Some(&(j, b))) = (placed.first(), placed.last()) {
            draw_rect(panel, a.0 - 5.0, a.1 - 5.0, a.0 + 5.0, a.1 + 5.0, color, 0);
            text::draw(panel, &format!("first #{:02}", i + 1), a.0 + 7.0, a.1 - 6.0, FONT, color);
            fill_square(panel, b.0.round() as i64, b.1.round() as i64, 4, color);
            text::draw(panel, &format!("last #{:02}", j + 1), b.0 + 7.0, b.1 - 6.0, FONT, color);
        }
    }
}

/// The trajectory panel: top view (x, depth) over side view (depth, y).
pub fn trajectory_panel(view: &ClipView, height: u32) -> RgbImage {
    let mut panel = RgbImage::from_pixel(PANEL_WIDTH, height, Rgb([16, 16, 16]));
    let half = height / 2;
    let tr = tracks(view);
    draw_view(&mut panel, 0, half, &tr, &View { title: "Trajectory, top view", axes: (0, 2), names: ("x", "z (depth)"), up: true });
    draw_view(
        &mut panel,
        half,
        height - half,
        &tr,
        &View { title: "Trajectory, side view", axes: (2, 1), names: ("z (depth)", "y"), up: false },
    );
    panel
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_stay_few_whatever_the_numbers() {
        assert_eq!(ticks(-0.05, 0.31, 0.1).collect::<Vec<_>>().len(), 4);
        // A step lost in the magnitude of the values (1e30 + 1 == 1e30) must not loop forever.
        assert!(ticks(1e30, 2e30, 1.0).count() <= MAX_TICKS);
        assert_eq!(ticks(f32::NAN, 1.0, 0.1).count(), 0);
        assert_eq!(ticks(0.0, 1.0, 0.0).count(), 0);
    }

    #[test]
    fn ticks_are_round_numbers() {
        assert_eq!(tick_step(0.37, 4.0), 0.1);
        assert_eq!(tick_step(1.0, 4.0), 0.5);
        assert_eq!(tick_step(0.079, 4.0), 0.02);
        assert_eq!(round_up(0.37), 0.5);
        assert_eq!(round_up(3.0), 5.0);
        assert_eq!(round_up(f64::NAN), 1.0);
        assert_eq!(decimals(0.02), 2);
        assert_eq!(decimals(0.5), 1);
    }
}
