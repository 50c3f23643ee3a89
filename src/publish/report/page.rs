//! page: `index.html`, one self-contained page (inline SVG figures, embedded preview PNGs, no script,
//! no network). Every number is in an element with `data-stat="NAME"` and `data-value` holding the
//! number exactly (Rust's shortest round-trip form); the text shows it rounded. The names are
//! `summary.json`'s paths: `counts.SPLIT.FIELD`, `dist.NAME.STAT`, `box_depth.FIELD`, `changes.FIELD`,
//! with `against.` before the other side's.

use super::stats::{Counts, VideoRow, WORST};
use super::summary::{Dist, SideSummary, DISTRIBUTIONS};
use super::svg::{esc, heatmap, histogram};
use super::Summary;
use std::fmt::Write;
use std::path::Path;

fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        "nan".into()
    }
}

/// A number for the eye: 4 significant digits (whole numbers as they are).
fn shown(v: f64) -> String {
    if !v.is_finite() {
        return "–".into();
    }
    if v.fract() == 0.0 && v.abs() < 1e15 {
        return format!("{}", v as i64);
    }
    let digits = (3 - v.abs().log10().floor() as i64).clamp(0, 8) as usize;
    format!("{v:.digits$}")
}

fn cell(name: &str, v: f64) -> String {
    format!(r#"<td data-stat="{}" data-value="{}">{}</td>"#, esc(name), num(v), shown(v))
}

const STYLE: &str = "body{font-family:sans-serif;margin:24px;max-width:1240px;color:#222}h1{font-size:22px}h2{font-size:18px;margin-top:32px;border-bottom:1px solid #ccc}\
table{border-collapse:collapse;font-size:13px;margin:8px 0}td,th{border:1px solid #ddd;padding:3px 8px;text-align:right}th{background:#f3f3f3}\
td.t,th.t{text-align:left}.grid{display:flex;flex-wrap:wrap;gap:16px}figure{margin:0;border:1px solid #ddd;padding:6px}figcaption{font-size:12px;color:#555}\
code{font-size:12px;background:#f6f6f6;padding:1px 4px}img.preview{max-width:1150px;border:1px solid #ccc}";

fn counts_table(s: &mut String, side: &SideSummary, prefix: &str) {
    let mut cols: Vec<(&str, &Counts)> = side.counts.iter().map(|(k, v)| (k.as_str(), v)).collect();
    cols.push(("total", &side.total));
    let _ = write!(s, "<table><tr><th class=t></th>");
    for (name, _) in &cols {
        let _ = write!(s, "<th>{}</th>", esc(name));
    }
    s.push_str("</tr>");
    type Field = (&'static str, fn(&Counts) -> u64);
    let fields: [Field; 8] = [
        ("clips", |c| c.clips),
        ("videos", |c| c.videos),
        ("frames", |c| c.frames),
        ("frames_with_hands", |c| c.frames_with_hands),
        ("hands", |c| c.hands),
        ("right", |c| c.right),
        ("left", |c| c.left),
        ("hands_3d", |c| c.hands_3d),
    ];
    for (f, get) in fields {
        let _ = write!(s, "<tr><th class=t>{f}</th>");
        for (name, c) in &cols {
            s.push_str(&cell(&format!("{prefix}counts.{name}.{f}"), get(c) as f64));
        }
        s.push_str("</tr>");
    }
    for reason in crate::dataset::schema::Rejection::ALL.map(|r| r.as_str()) {
        let _ = write!(s, "<tr><th class=t>rejected: {reason}</th>");
        for (name, c) in &cols {
            let n = c.rejections.get(reason).copied().unwrap_or(0);
            s.push_str(&cell(&format!("{prefix}counts.{name}.rejections.{reason}"), n as f64));
        }
        s.push_str("</tr>");
    }
    s.push_str("</table>");
}

const STATS: [&str; 8] = ["count", "mean", "rms", "min", "p05", "median", "p95", "max"];

fn stat(d: &Dist, k: &str) -> f64 {
    match k {
        "count" => d.count as f64,
        "mean" => d.mean,
        "rms" => d.rms,
        "min" => d.min,
        "p05" => d.p05,
        "median" => d.median,
        "p95" => d.p95,
        _ => d.max,
    }
}

fn dist_table(s: &mut String, name: &str, d: &Dist, names: (&str, &str)) {
    s.push_str("<table><tr><th class=t></th>");
    for k in STATS {
        let _ = write!(s, "<th>{k}</th>");
    }
    let _ = write!(s, "</tr><tr><th class=t>{}</th>", esc(names.0));
    for k in STATS {
        s.push_str(&cell(&format!("dist.{name}.{k}"), stat(d, k)));
    }
    s.push_str("</tr>");
    if let Some(o) = &d.other {
        let _ = write!(s, "<tr><th class=t>{}</th>", esc(names.1));
        for k in STATS {
            s.push_str(&cell(&format!("against.dist.{name}.{k}"), stat(o, k)));
        }
        s.push_str("</tr>");
    }
    s.push_str("</table>");
}

/// The `preview` command of a clip (the dataset as it was given).
pub fn preview_command(dataset: &Path, uid: &str) -> String {
    let q = |t: &str| {
        if t.chars().all(|c| c.is_ascii_alphanumeric() || "-_./".contains(c)) {
            t.to_owned()
        } else {
            format!("'{}'", t.replace('\'', r"'\''"))
        }
    };
    format!("egohafl preview {} {} -o {}.png", q(&dataset.display().to_string()), q(uid), q(uid))
}

fn video_table(s: &mut String, rows: &[VideoRow], measure: &str, dataset: &Path) {
    let _ = write!(
        s,
        "<table data-table=\"worst.{measure}\"><tr><th class=t>video</th><th>clips</th><th>hands</th><th>{measure}</th><th class=t>worst clip</th><th>its value</th><th class=t>preview</th></tr>"
    );
    for (i, r) in rows.iter().enumerate() {
        let _ = write!(s, "<tr><td class=t>{}</td><td>{}</td><td>{}</td>", esc(&r.video), r.clips, r.hands);
        s.push_str(&cell(&format!("worst.{measure}.{i}"), r.measure(measure)));
        let _ = write!(
            s,
            "<td class=t>{}</td><td>{}</td><td class=t><code>{}</code></td></tr>",
            esc(&r.worst_clip),
            shown(r.worst_value),
            esc(&preview_command(dataset, &r.worst_clip))
        );
    }
    s.push_str("</table>");
}

fn b64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let n = (c[0] as u32) << 16 | (*c.get(1).unwrap_or(&0) as u32) << 8 | *c.get(2).unwrap_or(&0) as u32;
        for i in 0..4 {
            if i <= c.len() {
                out.push(A[(n >> (18 - 6 * i) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// The preview PNGs of the worst videos' worst clips (the first `n` distinct clips of the tables), as
/// `(uid, base64)`; a clip whose video cannot be read is a warning.
pub fn previews(dataset: &Path, summary: &Summary, n: usize, warnings: &mut Vec<String>) -> Vec<(String, String)> {
    let mut uids: Vec<String> = Vec::new();
    for m in WORST {
        for r in summary.side.worst.get(m).into_iter().flatten() {
            if uids.len() < n && !uids.contains(&r.worst_clip) {
                uids.push(r.worst_clip.clone());
            }
        }
    }
    let mut out = Vec::new();
    for uid in uids {
        let Ok(tmp) = tempfile::Builder::new().suffix(".png").tempfile() else { continue };
        match crate::publish::preview::preview(dataset, &uid, None, tmp.path()).and_then(|()| {
            std::fs::read(tmp.path())
                .map_err(|e| crate::publish::preview::PreviewError::Write { path: tmp.path().into(), source: Box::new(e) })
        }) {
            Ok(png) => out.push((uid, b64(&png))),
            Err(e) => warnings.push(format!("no preview of {uid}: {}", crate::util::error::chain(&e))),
        }
    }
    out
}

/// The line of headline numbers under the title.
fn headline(s: &mut String, side: &SideSummary) {
    let t = &side.total;
    let med = |n: &str| side.distributions.get(n).map_or(f64::NAN, |d| d.median);
    let _ = write!(
        s,
        "<p>{} clips of {} videos; {} annotated frames, {} with a hand; {} hands ({} right, {} left), {} with 3D. Median depth {} m, reprojection error {} px, box-centre jitter {} px, camera_t jitter {} mm.</p>",
        t.clips,
        t.videos,
        t.frames,
        t.frames_with_hands,
        t.hands,
        t.right,
        t.left,
        t.hands_3d,
        shown(med("depth_m")),
        shown(med("reprojection_error_px")),
        shown(med("jitter_box_px")),
        shown(med("jitter_camera_mm"))
    );
}

/// Every distribution's figure and table (depth once in all and once per split).
fn distributions(s: &mut String, side: &SideSummary, names: (&str, &str)) {
    s.push_str("<h2 id=distributions>Distributions</h2><div class=grid>");
    let mut figures: Vec<(String, String)> = Vec::new();
    for (n, _, t) in DISTRIBUTIONS {
        figures.push((n.to_owned(), t.to_owned()));
        if n == "depth_m" {
            figures.extend(side.counts.keys().map(|split| (format!("depth_m.{split}"), format!("depth of the hand, {split} (m)"))));
        }
    }
    for (name, title) in &figures {
        let Some(d) = side.distributions.get(name) else { continue };
        let _ = write!(s, "<figure data-name=\"{}\">", esc(name));
        s.push_str(&histogram(name, title, title, d, names));
        dist_table(s, name, d, names);
        s.push_str("</figure>");
    }
    s.push_str("</div>");
}

/// The box-versus-depth heatmap, its numbers and the outlying videos.
fn box_depth(s: &mut String, side: &SideSummary, dataset: &Path) {
    s.push_str("<h2 id=box-depth>Box size against depth</h2>");
    let Some(bd) = &side.box_depth else {
        s.push_str("<p>No hand has 3D and a K: nothing to check.</p>");
        return;
    };
    s.push_str("<div class=grid><figure data-name=\"box_vs_depth\">");
    s.push_str(&heatmap(bd));
    s.push_str("<table>");
    for (k, v) in [("hands", bd.hands as f64), ("median_size_m", bd.median_size_m), ("outlier_videos", bd.outlier_videos as f64)] {
        let _ = write!(s, "<tr><th class=t>{k}</th>{}</tr>", cell(&format!("box_depth.{k}"), v));
    }
    s.push_str("</table></figure></div>");
    let _ = write!(
        s,
        "<p>Outlying videos: implied hand size (box_size z / fx, geometric mean) more than {}x from the median, or less than 1/{}.</p>",
        bd.outlier_ratio, bd.outlier_ratio
    );
    video_table(s, &bd.outliers, "size_ratio", dataset);
}

/// `--against`: the counts of added, removed and changed clips, their first uids, the videos.
fn changes(s: &mut String, a: &super::Against) {
    let c = &a.changes;
    let _ = write!(s, "<h2 id=changes>Against {}</h2><table>", esc(&a.other));
    for (k, v) in [
        ("added", c.added),
        ("removed", c.removed),
        ("changed", c.changed),
        ("unchanged", c.unchanged),
        ("videos_changed", c.videos_changed),
    ] {
        let _ = write!(s, "<tr><th class=t>{k}</th>{}</tr>", cell(&format!("changes.{k}"), v as f64));
    }
    s.push_str("</table>");
    if !a.hands_compared {
        s.push_str("<p>The other side is a clip list: clips were compared by window, caption and K, not by hands.</p>");
    }
    for (k, uids) in [("added", &c.added_uids), ("removed", &c.removed_uids), ("changed", &c.changed_uids)] {
        let list: Vec<String> = uids.iter().map(|u| format!("<code>{}</code>", esc(u))).collect();
        let _ = write!(s, "<p data-list=\"changes.{k}_uids\">{k}: {}</p>", list.join(" "));
    }
    s.push_str("<table data-table=\"changes.videos\"><tr><th class=t>video</th><th>added</th><th>removed</th><th>changed</th><th class=t>clips</th></tr>");
    for v in &c.videos {
        let uids: Vec<String> = v.uids.iter().map(|u| esc(u)).collect();
        let _ = write!(
            s,
            "<tr><td class=t>{}</td><td>{}</td><td>{}</td><td>{}</td><td class=t>{}</td></tr>",
            esc(&v.video),
            v.added,
            v.removed,
            v.changed,
            uids.join(" ")
        );
    }
    s.push_str("</table>");
}

/// The whole page.
pub fn render(summary: &Summary, dataset: &Path, previews: &[(String, String)]) -> String {
    let side = &summary.side;
    let names = (summary.dataset.as_str(), summary.against.as_ref().map_or("", |a| a.other.as_str()));
    let title = match &summary.against {
        Some(a) => format!("egohafl report: {} against {}", summary.dataset, a.other),
        None => format!("egohafl report: {}", summary.dataset),
    };
    let mut s = format!(
        "<!DOCTYPE html><html lang=en><head><meta charset=utf-8><title>{t}</title><style>{STYLE}</style></head><body><h1>{t}</h1>",
        t = esc(&title)
    );
    headline(&mut s, side);
    s.push_str("<h2 id=counts>Counts</h2>");
    counts_table(&mut s, side, "");
    if let Some(a) = &summary.against {
        let _ = write!(s, "<p>{}:</p>", esc(&a.other));
        counts_table(&mut s, &a.side, "against.");
    }
    distributions(&mut s, side, names);
    box_depth(&mut s, side, dataset);
    s.push_str("<h2 id=worst>Worst videos</h2>");
    for m in WORST {
        let _ = write!(s, "<h3>by {m}</h3>");
        video_table(&mut s, side.worst.get(m).map_or(&[][..], Vec::as_slice), m, dataset);
    }
    for (uid, png) in previews {
        let _ = write!(s, "<figure data-preview=\"{u}\"><img class=preview alt=\"{u}\" src=\"data:image/png;base64,{png}\"><figcaption>{u}</figcaption></figure>", u = esc(uid));
    }
    if let Some(a) = &summary.against {
        changes(&mut s, a);
    }
    s.push_str("<p style=\"color:#777;font-size:12px\">Made by egohafl report; every number is in summary.json beside this page. docs/operations.md says how to read each figure.</p></body></html>\n");
    s
}
