//! svg: the report's figures as inline SVG, drawn from a [`Dist`]'s bins or the box-versus-depth
//! heatmap: titled, axes with round ticks, shares of the values per bin (so two sides of different sizes
//! overlay), the other side of `--against` as an outline. Pure: numbers in, text out.

use super::summary::{BoxDepth, Dist, HEAT};
use crate::publish::preview::plot::{decimals, round_up};
use std::fmt::Write;

pub const W: f64 = 560.0;
pub const H: f64 = 300.0;
/// The plot's margins: left, right, top, bottom.
const M: (f64, f64, f64, f64) = (58.0, 16.0, 30.0, 46.0);
pub const MAIN: &str = "#2f6db5";
pub const OTHER: &str = "#e07b00";

/// Text safe inside SVG or HTML.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn round_step(span: f64, n: f64) -> f64 {
    round_up((span / n).max(1e-12))
}

fn label(v: f64, step: f64) -> String {
    format!("{:.*}", decimals(step), v + 0.0)
}

struct Frame {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
}

impl Frame {
    fn px(&self, x: f64) -> f64 {
        M.0 + (x - self.x0) / (self.x1 - self.x0) * (W - M.0 - M.1)
    }
    fn py(&self, y: f64) -> f64 {
        H - M.3 - (y - self.y0) / (self.y1 - self.y0) * (H - M.2 - M.3)
    }
}

fn open(s: &mut String, name: &str, title: &str) {
    let _ = write!(
        s,
        r##"<svg width="{W}" height="{H}" viewBox="0 0 {W} {H}" data-figure="{name}" role="img"><title>{t}</title><rect width="{W}" height="{H}" fill="#ffffff"/><text x="{x}" y="19" font-size="14" font-family="sans-serif" fill="#222">{t}</text>"##,
        x = M.0,
        t = esc(title)
    );
}

fn axes(s: &mut String, f: &Frame, x_name: &str, y_name: &str, whole_x: bool) {
    let (l, r, t, b) = (f.px(f.x0), f.px(f.x1), f.py(f.y1), f.py(f.y0));
    let _ = write!(s, r##"<path d="M{l} {t}V{b}H{r}" fill="none" stroke="#555"/>"##);
    let xs = if whole_x { round_step(f.x1 - f.x0, 6.0).max(1.0) } else { round_step(f.x1 - f.x0, 6.0) };
    let mut x = (f.x0 / xs).ceil() * xs;
    for _ in 0..32 {
        if x > f.x1 + xs * 1e-9 {
            break;
        }
        let p = f.px(x);
        let _ = write!(
            s,
            r##"<path d="M{p} {b}v4" stroke="#555"/><text x="{p}" y="{y}" font-size="11" text-anchor="middle" font-family="sans-serif" fill="#333">{}</text>"##,
            label(x, xs),
            y = b + 16.0
        );
        x += xs;
    }
    let ys = round_step(f.y1 - f.y0, 5.0);
    let mut y = (f.y0 / ys).ceil() * ys;
    for _ in 0..32 {
        if y > f.y1 + ys * 1e-9 {
            break;
        }
        let p = f.py(y);
        let _ = write!(
            s,
            r##"<path d="M{l} {p}h-4" stroke="#555"/><text x="{x}" y="{yy}" font-size="11" text-anchor="end" font-family="sans-serif" fill="#333">{}</text>"##,
            label(y, ys),
            x = l - 6.0,
            yy = p + 4.0
        );
        y += ys;
    }
    let _ = write!(
        s,
        r##"<text x="{cx}" y="{yb}" font-size="12" text-anchor="middle" font-family="sans-serif" fill="#222">{}</text><text transform="translate(14 {cy}) rotate(-90)" font-size="12" text-anchor="middle" font-family="sans-serif" fill="#222">{}</text>"##,
        esc(x_name),
        esc(y_name),
        cx = (l + r) / 2.0,
        yb = H - 8.0,
        cy = (t + b) / 2.0
    );
}

/// A histogram of `d` (shares of its values per bin), with `d.other` as an outline; `names` label the
/// two sides when there are two.
pub fn histogram(name: &str, title: &str, x_name: &str, d: &Dist, names: (&str, &str)) -> String {
    let mut s = String::new();
    open(&mut s, name, title);
    let share = |b: &super::summary::Bins, i: usize| {
        let t = b.total();
        if t == 0 {
            0.0
        } else {
            b.counts[i] as f64 / t as f64
        }
    };
    let n = d.bins.counts.len();
    let mut top = (0..n).map(|i| share(&d.bins, i)).fold(0.0, f64::max);
    if let Some(o) = &d.other {
        top = (0..o.bins.counts.len()).map(|i| share(&o.bins, i)).fold(top, f64::max);
    }
    let f = Frame { x0: d.bins.lo, x1: d.bins.hi(), y0: 0.0, y1: if top > 0.0 { top * 1.1 } else { 1.0 } };
    axes(&mut s, &f, x_name, "share", d.bins.integer);
    for i in 0..n {
        let (a, b) = (d.bins.lo + i as f64 * d.bins.width, d.bins.lo + (i + 1) as f64 * d.bins.width);
        let h = share(&d.bins, i);
        if h > 0.0 {
            let (x, w) = (f.px(a) + 0.5, (f.px(b) - f.px(a) - 1.0).max(0.5));
            let _ = write!(
                s,
                r##"<rect x="{x:.2}" y="{y:.2}" width="{w:.2}" height="{hh:.2}" fill="{MAIN}"/>"##,
                y = f.py(h),
                hh = f.py(0.0) - f.py(h)
            );
        }
    }
    if let Some(o) = &d.other {
        let mut p = format!("M{:.2} {:.2}", f.px(o.bins.lo), f.py(0.0));
        for i in 0..o.bins.counts.len() {
            let (a, b) = (o.bins.lo + i as f64 * o.bins.width, o.bins.lo + (i + 1) as f64 * o.bins.width);
            let y = f.py(share(&o.bins, i));
            let _ = write!(p, "L{:.2} {y:.2}L{:.2} {y:.2}", f.px(a), f.px(b));
        }
        let _ = write!(p, "L{:.2} {:.2}", f.px(o.bins.hi()), f.py(0.0));
        let _ = write!(s, r##"<path d="{p}" fill="none" stroke="{OTHER}" stroke-width="2"/>"##);
        let _ = write!(
            s,
            r##"<rect x="{x}" y="32" width="10" height="10" fill="{MAIN}"/><text x="{tx}" y="41" font-size="11" font-family="sans-serif">{}</text><rect x="{x}" y="48" width="10" height="3" fill="{OTHER}"/><text x="{tx}" y="55" font-size="11" font-family="sans-serif">{}</text>"##,
            esc(names.0),
            esc(names.1),
            x = W - 190.0,
            tx = W - 176.0
        );
    }
    if d.bins.above > 0 {
        let _ = write!(
            s,
            r##"<text x="{x}" y="{y}" font-size="10" text-anchor="end" font-family="sans-serif" fill="#666">+{} above</text>"##,
            d.bins.above,
            x = W - M.1,
            y = M.2 + 10.0
        );
    }
    s.push_str("</svg>");
    s
}

/// The box-versus-depth heatmap (log-shaded counts) with the line of the median implied size.
pub fn heatmap(bd: &BoxDepth) -> String {
    let mut s = String::new();
    open(&mut s, "box_vs_depth", "box size against focal / depth");
    let (nx, ny) = HEAT;
    let f = Frame { x0: 0.0, x1: bd.x_width * nx as f64, y0: 0.0, y1: bd.y_width * ny as f64 };
    axes(&mut s, &f, "fx / z (px per m)", "box_size (px)", false);
    let top = bd.counts.iter().flatten().copied().max().unwrap_or(0).max(1) as f64;
    for (j, row) in bd.counts.iter().enumerate() {
        for (i, &c) in row.iter().enumerate() {
            if c == 0 {
                continue;
            }
            let t = ((c as f64).ln_1p() / top.ln_1p()).clamp(0.0, 1.0);
            let shade = (235.0 - 200.0 * t) as u8;
            let (x, y) = (f.px(i as f64 * bd.x_width), f.py((j + 1) as f64 * bd.y_width));
            let (w, h) = (f.px((i + 1) as f64 * bd.x_width) - x, f.py(j as f64 * bd.y_width) - y);
            let _ = write!(s, r##"<rect x="{x:.2}" y="{y:.2}" width="{w:.2}" height="{h:.2}" fill="rgb({shade},{shade},255)"/>"##);
        }
    }
    if bd.median_size_m.is_finite() && bd.median_size_m > 0.0 {
        // box = S fx / z: from the origin to where it leaves the frame.
        let x_end = f.x1.min(f.y1 / bd.median_size_m);
        let _ = write!(
            s,
            r##"<path d="M{:.2} {:.2}L{:.2} {:.2}" stroke="{OTHER}" stroke-width="2"/><text x="{:.2}" y="{:.2}" font-size="11" font-family="sans-serif" fill="{OTHER}">median size {:.3} m</text>"##,
            f.px(0.0),
            f.py(0.0),
            f.px(x_end),
            f.py(x_end * bd.median_size_m),
            M.0 + 8.0,
            M.2 + 14.0,
            bd.median_size_m
        );
    }
    s.push_str("</svg>");
    s
}
