//! `egohafl report DATASET [-o DIR] [--against OTHER] [--card] [--previews N]`: a dataset's quality at a
//! glance. Reads every clip once (one build's shards: a [`Snapshot`] taken before and checked after),
//! gathers counts and distributions ([`stats`], values held in files: [`values`]), summarises them
//! ([`summary`]) and writes `DIR/summary.json` (every number) and `DIR/index.html` (one self-contained
//! page: inline SVG figures from [`svg`], tables, no script, no network; [`page`]). With `--against`,
//! both sides are merged by uid (`compare`'s reader: a previous build or the release's clip lists) and
//! the page overlays the other side's histograms and lists the clips added, removed and changed per
//! video ([`changes`]). With `--card`, a summary figure is drawn ([`card`]) under the dataset folder
//! and referenced from its card (`README.md`), so `upload` publishes it. Memory: bounded by the sorts'
//! budgets and buffers, whatever the dataset's size.

use crate::dataset::read::snapshot::Snapshot;
use crate::dataset::read::{ReadClip, ReadError};
use std::path::{Path, PathBuf};

pub mod card;
pub mod cli;
mod changes;
mod page;
pub mod stats;
pub mod summary;
mod svg;
pub mod values;

pub use changes::Changes;
use stats::Gather;
use summary::SideSummary;

/// The file that marks a report folder as egohafl's (so a rerun replaces it and nothing else).
pub const REPORT_MARKER: &str = ".egohafl-report";

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error(transparent)]
    Compare(#[from] crate::publish::compare::CompareError),
    #[error("report needs temporary space for its values (under {dir})")]
    Temp { dir: PathBuf, source: std::io::Error },
    #[error("cannot write the report into {path}")]
    Write { path: PathBuf, source: std::io::Error },
    #[error("{path} holds files egohafl did not write (no {REPORT_MARKER}): give an empty or new folder with -o")]
    NotOurs { path: PathBuf },
}

pub struct ReportOptions {
    pub dataset: PathBuf,
    /// The folder for `index.html` and `summary.json` (default `DATASET/report`).
    pub out: Option<PathBuf>,
    pub against: Option<PathBuf>,
    pub card: bool,
    /// Preview PNGs of the worst videos' worst clips to embed.
    pub previews: usize,
}

/// Everything a report says (`summary.json`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Summary {
    /// The dataset folder's name (never its path: a summary may be shared).
    pub dataset: String,
    #[serde(flatten)]
    pub side: SideSummary,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub against: Option<Against>,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct Against {
    pub other: String,
    /// Whether hands were compared (both sides egohafl datasets).
    pub hands_compared: bool,
    #[serde(flatten)]
    pub side: SideSummary,
    pub changes: Changes,
}

pub struct ReportOutcome {
    pub dir: PathBuf,
    pub summary: Summary,
    pub card_figure: Option<PathBuf>,
    pub previews: usize,
    pub warnings: Vec<String>,
}

fn name_of(p: &Path) -> String {
    let p = crate::util::fs::shown(p);
    p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned())
}

/// Runs a report.
pub fn report(o: &ReportOptions) -> Result<ReportOutcome, ReportError> {
    let snap = Snapshot::take(&o.dataset)?;
    let tmp = std::env::temp_dir();
    let temp = |source| ReportError::Temp { dir: tmp.clone(), source };
    let mut main = Gather::new(&tmp).map_err(temp)?;
    let mut against = None;
    match &o.against {
        None => crate::dataset::read::for_each_clip::<ReportError>(&o.dataset, &mut |c: ReadClip| main.add(&c).map_err(temp))?,
        Some(other) => {
            let mut og = Gather::new(&tmp).map_err(temp)?;
            let mut ch = changes::Tally::new(&tmp).map_err(temp)?;
            let hands = crate::publish::compare::for_each_pair(&o.dataset, other, &mut |a, b, differ| {
                a.iter().try_for_each(|c| main.add(c))?;
                b.iter().try_for_each(|c| og.add(c))?;
                ch.add(a.first(), b.first(), differ)
            })?;
            against = Some((other.clone(), hands, og, ch));
        }
    }
    snap.still_holds()?;
    let mut gm = main.finish().map_err(temp)?;
    let mut side = summary::summarise(&mut gm, None).map_err(temp)?;
    let against = match against {
        None => None,
        Some((other, hands_compared, og, ch)) => {
            let mut g = og.finish().map_err(temp)?;
            let other_side = summary::summarise(&mut g, Some(&side)).map_err(temp)?;
            summary::overlay(&mut side, &other_side);
            Some(Against { other: name_of(&other), hands_compared, side: other_side, changes: ch.finish().map_err(temp)? })
        }
    };
    let summary = Summary { dataset: name_of(&o.dataset), side, against };
    let dir = o.out.clone().unwrap_or_else(|| o.dataset.join("report"));
    let mut warnings = Vec::new();
    prepare_dir(&dir)?;
    let previews = page::previews(&o.dataset, &summary, o.previews, &mut warnings);
    let html = page::render(&summary, &o.dataset, &previews);
    let werr = |path: &Path| {
        let path = path.to_path_buf();
        move |source| ReportError::Write { path, source }
    };
    let json = serde_json::to_vec_pretty(&summary).map_err(|e| ReportError::Write { path: dir.join("summary.json"), source: e.into() })?;
    crate::util::atomic::write_file(&dir.join("summary.json"), &json).map_err(werr(&dir.join("summary.json")))?;
    crate::util::atomic::write_file(&dir.join("index.html"), html.as_bytes()).map_err(werr(&dir.join("index.html")))?;
    let card_figure = if o.card {
        snap.still_holds()?;
        Some(card::add_to_card(&o.dataset, &summary).map_err(werr(&o.dataset.join("README.md")))?)
    } else {
        None
    };
    Ok(ReportOutcome { dir, summary, card_figure, previews: previews.len(), warnings })
}

/// Makes the report folder, or takes one of egohafl's reports over; refuses a folder of other files.
fn prepare_dir(dir: &Path) -> Result<(), ReportError> {
    let werr = |source| ReportError::Write { path: dir.to_path_buf(), source };
    if dir.exists() {
        let marker = dir.join(REPORT_MARKER);
        let empty = std::fs::read_dir(dir).map_err(werr)?.next().is_none();
        if !empty && !marker.is_file() {
            return Err(ReportError::NotOurs { path: dir.to_path_buf() });
        }
    }
    std::fs::create_dir_all(dir).map_err(werr)?;
    crate::util::atomic::write_file(&dir.join(REPORT_MARKER), b"egohafl report: index.html and summary.json here are egohafl's\n")
        .map_err(werr)
}
