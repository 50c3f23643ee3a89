//! side: one side of a comparison, read into a sort by uid. A side is a dataset (its shards, every
//! field) or a clip list (the Hub release's Parquet, in `data/` or in the folder itself, or SFHand's
//! `EgoHaFL_{train,test}.csv`, the split from each file's name), whose rows become clips without
//! annotation; [`next_group`] gives the sorted clips back a uid at a time.

use super::{CompareError, SORT_BUDGET};
use crate::dataset::read::ReadClip;
use crate::dataset::schema::ClipRow;
use crate::util::extsort::{Merged, Sorter};
use std::path::{Path, PathBuf};

/// What a side is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Kind {
    Dataset,
    /// A clip list (the Hub release's Parquet, SFHand's CSVs, an egohafl export's CSVs), read as the
    /// build reads it: its window of each clip is the build's (`inputs::clip_list`).
    List,
}

/// One side's clips, sorted by uid.
pub(super) struct Side {
    pub(super) kind: Kind,
    pub(super) clips: usize,
    /// The rows its reader refused (a clip list's bad rows), each `subject: message`, in file order.
    pub(super) refused: Vec<String>,
    pub(super) sorted: Merged,
}

pub(super) fn pushed(sorter: &mut Sorter, c: &ReadClip) -> std::io::Result<()> {
    let value = postcard::to_stdvec(c).map_err(std::io::Error::other)?;
    sorter.push(c.row.uid.as_bytes().to_vec(), value)
}

/// Streams a side into a sort by uid.
pub(super) fn read_side(path: &Path, tmp: &Path) -> Result<Side, CompareError> {
    let sort_err = |source| CompareError::Sort { dir: tmp.to_path_buf(), source };
    let mut sorter = Sorter::new(tmp, SORT_BUDGET).map_err(sort_err)?;
    let mut clips = 0usize;
    let mut refused = Vec::new();
    let kind = side_kind(path)?;
    match &kind {
        (Kind::Dataset, _) => {
            crate::dataset::read::for_each_clip::<CompareError>(path, &mut |c| {
                clips += 1;
                pushed(&mut sorter, &c).map_err(sort_err)
            })?;
        }
        (Kind::List, files) => {
            for (split, f) in files {
                let mut failed = None;
                let bad = crate::inputs::clip_list::for_each_listed(f, split == "test", &mut |r| {
                    clips += 1;
                    let c = ReadClip { split: split.clone(), row: listed_row(&r) };
                    if failed.is_none() {
                        failed = pushed(&mut sorter, &c).err();
                    }
                })?;
                // A row the reader refuses is a row of this side all the same: counted and named, so
                // that a comparison never calls two sides identical while one lost a row.
                refused.extend(bad.into_iter().map(|p| format!("{}: {}", p.subject, p.message)));
                if let Some(e) = failed {
                    return Err(sort_err(e));
                }
            }
        }
    }
    Ok(Side { kind: kind.0, clips, refused, sorted: sorter.finish().map_err(sort_err)? })
}

/// Parquet or CSV files directly in `dir`, sorted.
fn files_with(dir: &Path, ext: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_file() && p.extension().is_some_and(|x| x.eq_ignore_ascii_case(ext)))
        .filter(|p| !p.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.')))
        .collect();
    v.sort();
    v
}

/// The split a list file's name gives (`test-00000-of-00001.parquet`, `EgoHaFL_test.csv`: test).
fn split_of_name(f: &Path) -> String {
    let name = f.file_name().map(|n| n.to_string_lossy().to_lowercase()).unwrap_or_default();
    let stem = name.strip_prefix("egohafl_").unwrap_or(&name);
    if stem.starts_with("test") {
        "test".into()
    } else {
        "train".into()
    }
}

/// What a side is, and for a list its files with their splits.
fn side_kind(path: &Path) -> Result<(Kind, Vec<(String, PathBuf)>), CompareError> {
    let not = |found: String| CompareError::NotASide { path: path.to_path_buf(), found };
    if path.is_file() {
        let csv = path.extension().is_some_and(|x| x.eq_ignore_ascii_case("csv"));
        let pq = path.extension().is_some_and(|x| x.eq_ignore_ascii_case("parquet"));
        if csv || pq {
            return Ok((Kind::List, vec![(split_of_name(path), path.to_path_buf())]));
        }
        return Err(not(" (it is a file, neither .csv nor .parquet)".into()));
    }
    if !path.is_dir() {
        return Err(not(" (it does not exist)".into()));
    }
    let data = path.join("data");
    let parquet = if data.is_dir() { files_with(&data, "parquet") } else { files_with(path, "parquet") };
    if let Some(first) = parquet.first() {
        if is_dataset_shard(first) {
            return Ok((Kind::Dataset, Vec::new()));
        }
        return Ok((Kind::List, parquet.into_iter().map(|f| (split_of_name(&f), f)).collect()));
    }
    let csvs: Vec<PathBuf> = files_with(path, "csv")
        .into_iter()
        .filter(|f| f.file_name().is_some_and(|n| n.to_string_lossy().to_lowercase().starts_with("egohafl_")))
        .collect();
    if !csvs.is_empty() {
        return Ok((Kind::List, csvs.into_iter().map(|f| (split_of_name(&f), f)).collect()));
    }
    let entries: Vec<String> =
        std::fs::read_dir(path).into_iter().flatten().flatten().take(8).map(|e| e.file_name().to_string_lossy().into_owned()).collect();
    Err(not(if entries.is_empty() { " (the folder is empty)".into() } else { format!(" (it holds: {})", entries.join(", ")) }))
}

/// Whether a Parquet file has egohafl's schema (its footer only is read).
fn is_dataset_shard(f: &Path) -> bool {
    let Ok(file) = crate::util::fs::open_regular(f) else { return false };
    parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .is_ok_and(|b| crate::dataset::schema::check_schema(b.schema()).is_ok())
}

/// A list row as a clip without annotation, its window the one the build would plan.
fn listed_row(r: &crate::inputs::CaptionRow) -> ClipRow {
    let l = r.listed.as_deref();
    let (k, w, h) = match l.and_then(|l| l.k) {
        Some((k, w, h)) => (Some([k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32]), w as i32, h as i32),
        None => (None, 0, 0),
    };
    let window = l.map_or((r.start_second, r.end_second), |l| (l.window_start, l.window_end));
    ClipRow {
        uid: r.uid.to_string(),
        video_id: r.video_id.to_string(),
        start_second: r.start_second,
        end_second: r.end_second,
        clip_start: window.0,
        clip_end: window.1,
        caption: r.caption(),
        sentences: r.sentences.to_vec(),
        k,
        vid_w: w,
        vid_h: h,
        // Not compared: a clip list says only the K.
        intrinsics_source: "list".into(),
        intrinsics_cost: None,
        frames: Vec::new(),
    }
}

/// The next uid's clips of a side (more than one: a duplicated uid).
pub(super) fn next_group(side: &mut Side) -> std::io::Result<Option<(Vec<u8>, Vec<ReadClip>)>> {
    let Some((key, values)) = side.sorted.next_group()? else { return Ok(None) };
    let group = values.iter().map(|v| postcard::from_bytes::<ReadClip>(v).map_err(std::io::Error::other)).collect::<Result<_, _>>()?;
    Ok(Some((key, group)))
}
