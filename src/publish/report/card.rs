//! card: `report --card`'s summary figure for the Hub page. A small PNG drawn in Rust from the
//! summary alone (counts, and three histograms: depth, hands per frame, box jitter) is written as
//! [`CARD_FIGURE`] in the dataset folder, and the card (`README.md`) gains a section between two
//! markers that shows it (replaced, never repeated, when the report runs again). `upload` publishes the
//! figure with the card while the card references it. A build writes its card afresh, without the
//! section: run `report --card` again after each build. The figure holds no path and no time, so its
//! bytes are a function of the shards.

use super::summary::Dist;
use super::Summary;
use crate::publish::preview::text;
use image::{Rgb, RgbImage};
use std::path::{Path, PathBuf};

/// The figure's name in the dataset folder (and in the Hub repository).
pub const CARD_FIGURE: &str = "egohafl-quality.png";
pub const BEGIN: &str = "<!-- egohafl report: begin -->";
pub const END: &str = "<!-- egohafl report: end -->";
const SIZE: (u32, u32) = (1200, 380);

fn fill(img: &mut RgbImage, x0: i64, y0: i64, x1: i64, y1: i64, c: Rgb<u8>) {
    for y in y0.max(0)..y1.min(img.height() as i64) {
        for x in x0.max(0)..x1.min(img.width() as i64) {
            img.put_pixel(x as u32, y as u32, c);
        }
    }
}

/// One histogram panel at `(x, y)`, `w` x `h` pixels.
fn panel(img: &mut RgbImage, d: &Dist, title: &str, (x, y, w, h): (i64, i64, i64, i64)) {
    text::draw(img, title, x as f32, y as f32, 15.0, Rgb([30, 30, 30]));
    let (top, bottom) = (y + 26, y + h - 22);
    fill(img, x, bottom, x + w, bottom + 1, Rgb([90, 90, 90]));
    let total = d.bins.total().max(1) as f64;
    let max = d.bins.counts.iter().copied().max().unwrap_or(0).max(1) as f64 / total;
    let n = d.bins.counts.len().max(1) as i64;
    for (i, &c) in d.bins.counts.iter().enumerate() {
        let share = c as f64 / total;
        let bh = ((bottom - top) as f64 * share / max).round() as i64;
        let (bx0, bx1) = (x + i as i64 * w / n + 1, x + (i as i64 + 1) * w / n - 1);
        fill(img, bx0, bottom - bh, bx1.max(bx0 + 1), bottom, Rgb([47, 109, 181]));
    }
    // The axis's ends: its edges, or for whole numbers the first and last value.
    let half = if d.bins.integer { d.bins.width / 2.0 } else { 0.0 };
    let label = |v: f64| {
        let t = format!("{:.3}", v + 0.0);
        t.trim_end_matches('0').trim_end_matches('.').to_owned()
    };
    let (lo, hi) = (label(d.bins.lo + half), label(d.bins.hi() - half));
    text::draw(img, &lo, x as f32, (bottom + 4) as f32, 12.0, Rgb([60, 60, 60]));
    text::draw(img, &hi, (x + w) as f32 - text::width(&hi, 12.0), (bottom + 4) as f32, 12.0, Rgb([60, 60, 60]));
    let med = format!("median {:.3}", d.median);
    let mw = text::width(&med, 13.0);
    text::draw(img, &med, (x + w) as f32 - mw, (y + 2) as f32, 13.0, Rgb([224, 123, 0]));
}

/// The figure's PNG bytes.
pub fn figure(s: &Summary) -> Vec<u8> {
    let mut img = RgbImage::from_pixel(SIZE.0, SIZE.1, Rgb([255, 255, 255]));
    let t = &s.side.total;
    let share3d = if t.hands == 0 { 0.0 } else { 100.0 * t.hands_3d as f64 / t.hands as f64 };
    let splits: Vec<String> = s.side.counts.iter().map(|(k, c)| format!("{k} {}", c.clips)).collect();
    let line = format!(
        "{} clips ({}) of {} videos; {} hands on {} frames, {:.1} % with 3D",
        t.clips,
        splits.join(", "),
        t.videos,
        t.hands,
        t.frames,
        share3d
    );
    text::draw(&mut img, &line, 20.0, 14.0, 18.0, Rgb([20, 20, 20]));
    let panels = [
        ("depth_m", "depth of the hand (m)"),
        ("hands_per_frame", "hands per annotated frame"),
        ("jitter_box_px", "box-centre jitter per hand (px)"),
    ];
    for (i, (name, title)) in panels.into_iter().enumerate() {
        if let Some(d) = s.side.distributions.get(name) {
            panel(&mut img, d, title, (20 + i as i64 * 395, 56, 370, 300));
        }
    }
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png)
        .write_image(img.as_raw(), SIZE.0, SIZE.1, image::ExtendedColorType::Rgb8)
        .expect("encoding a PNG into memory");
    png
}

use image::ImageEncoder;

/// The card's section: the figure and one line of numbers.
fn section(s: &Summary) -> String {
    let t = &s.side.total;
    let d = |n: &str| s.side.distributions.get(n).map_or(f64::NAN, |d| d.median);
    format!(
        "{BEGIN}\n## Quality at a glance\n\n![Counts and distributions of this dataset's hands]({CARD_FIGURE})\n\n{} clips, {} hands ({} with 3D); median depth {:.3} m, median reprojection error {:.2} px, median box-centre jitter {:.2} px. Drawn by `egohafl report --card` from this folder's shards.\n{END}\n",
        t.clips,
        t.hands,
        t.hands_3d,
        d("depth_m"),
        d("reprojection_error_px"),
        d("jitter_box_px"),
    )
}

/// `card` with its report section replaced by (or added as) `new`.
pub fn with_section(card: &str, new: &str) -> String {
    match (card.find(BEGIN), card.find(END)) {
        (Some(a), Some(b)) if b > a => {
            let end = card[b + END.len()..].strip_prefix('\n').map_or(b + END.len(), |_| b + END.len() + 1);
            format!("{}{new}{}", &card[..a], &card[end..])
        }
        _ => format!("{}{}\n{new}", card, if card.ends_with('\n') { "" } else { "\n" }),
    }
}

/// Writes the figure and puts its section in the card; gives the figure's path.
pub fn add_to_card(dataset: &Path, s: &Summary) -> std::io::Result<PathBuf> {
    let fig = dataset.join(CARD_FIGURE);
    crate::util::atomic::write_file(&fig, &figure(s))?;
    let card_path = dataset.join("README.md");
    let card = String::from_utf8(crate::util::fs::read_bounded(&card_path, crate::util::fs::RECORD_MAX)?).map_err(std::io::Error::other)?;
    crate::util::atomic::write_file(&card_path, with_section(&card, &section(s)).as_bytes())?;
    Ok(fig)
}

/// Whether a card shows the report's figure (what `upload` publishes with it).
pub fn card_shows_figure(card: &str) -> bool {
    card.find(BEGIN).is_some_and(|a| card[a..].contains(&format!("]({CARD_FIGURE})")))
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_section_is_replaced_never_repeated() {
        let card = "---\nconfigs: []\n---\n# EgoHaFL\n";
        let once = super::with_section(card, "<!-- egohafl report: begin -->\nA\n<!-- egohafl report: end -->\n");
        let twice = super::with_section(&once, "<!-- egohafl report: begin -->\nB\n<!-- egohafl report: end -->\n");
        assert!(once.starts_with(card) && once.contains("\nA\n"));
        assert_eq!(twice.matches(super::BEGIN).count(), 1);
        assert!(twice.contains("\nB\n") && !twice.contains("\nA\n"), "{twice}");
    }
}
