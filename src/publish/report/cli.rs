//! cli: `egohafl report`'s arguments (clap derive) and what it prints; the binary hands the
//! subcommand here.

use super::{report, ReportError, ReportOptions};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct ReportArgs {
    /// The dataset folder (`egohafl build`'s output: README.md and data/).
    pub dataset: PathBuf,
    /// Folder for index.html and summary.json [default: DATASET/report].
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// A previous build, or the release's clip lists (Parquet or SFHand's CSVs), to overlay and diff.
    #[arg(long)]
    pub against: Option<PathBuf>,
    /// Also draw the summary figure into the dataset folder and show it on its card (README.md), which
    /// `upload` publishes.
    #[arg(long)]
    pub card: bool,
    /// Embed the preview PNGs of this many of the worst videos' worst clips (needs their videos).
    #[arg(long, default_value_t = 0)]
    pub previews: usize,
}

/// Runs the report and says where it went.
pub fn run(a: ReportArgs) -> Result<(), ReportError> {
    let o = ReportOptions { dataset: a.dataset, out: a.output, against: a.against, card: a.card, previews: a.previews };
    let r = report(&o)?;
    for w in &r.warnings {
        eprintln!("warning: {}", crate::util::secrets::redact(w));
    }
    let t = &r.summary.side.total;
    println!(
        "wrote {}: {} clips, {} hands ({} with 3D){}",
        crate::util::fs::shown(&r.dir.join("index.html")).display(),
        t.clips,
        t.hands,
        t.hands_3d,
        if r.previews > 0 { format!(", {} previews", r.previews) } else { String::new() }
    );
    if let Some(c) = &r.summary.against {
        let ch = &c.changes;
        println!("  against {}: {} added, {} removed, {} changed, {} unchanged", c.other, ch.added, ch.removed, ch.changed, ch.unchanged);
    }
    if let Some(f) = &r.card_figure {
        println!("  card: {} (shown in README.md; `egohafl upload` publishes it)", crate::util::fs::shown(f).display());
    }
    Ok(())
}
