//! Reading the three inputs of a build: the video list (Ego4D `manifest.csv` or a folder of
//! `{video_uid}.mp4`), EgoHOD captions and EgoVid intrinsics, plus an optional test-split list.
//!
//! Contract: a file that cannot be read at all is an [`InputError`] (the build cannot start); a bad
//! row inside a readable file is a [`Problem`](crate::report::Problem) naming the file and line, and
//! the row is skipped.

pub mod captions;
pub mod clip_list;
pub mod csv_rows;
pub mod intrinsics;
pub mod manifest;
pub mod npy;
pub mod pyliteral;
mod read;
pub mod rows;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

pub use captions::{CaptionRow, Listed, Sentences};
pub use intrinsics::{EgoVidClip, Intrinsics, IntrinsicsIndex};
pub use manifest::VideoEntry;
pub use read::{read_inputs, InputsStage, ReadInputs};

#[derive(Debug, thiserror::Error)]
pub enum InputError {
    #[error("cannot read {path}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path} is not a readable CSV")]
    Csv { path: PathBuf, source: csv::Error },
    #[error("{path} lacks the column `{column}` (it has: {found}); see docs/format.md for the input formats")]
    MissingColumn { path: PathBuf, column: &'static str, found: String },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error("{path} {what}")]
    Parquet { path: PathBuf, what: &'static str, source: parquet::errors::ParquetError },
    #[error("{path} {what}")]
    Arrow { path: PathBuf, what: String, source: arrow::error::ArrowError },
}

/// Finds a column by name (trimmed, case-sensitive) in a CSV header.
pub(crate) fn column(headers: &csv::StringRecord, name: &str) -> Option<usize> {
    headers.iter().position(|h| h.trim() == name)
}

pub(crate) fn require_column(path: &Path, headers: &csv::StringRecord, name: &'static str) -> Result<usize, InputError> {
    column(headers, name).ok_or_else(|| InputError::MissingColumn {
        path: path.to_path_buf(),
        column: name,
        found: headers.iter().collect::<Vec<_>>().join(", "),
    })
}

pub(crate) fn open_csv(path: &Path) -> Result<csv::Reader<std::fs::File>, InputError> {
    let file = std::fs::File::open(path).map_err(|source| InputError::Io { path: path.to_path_buf(), source })?;
    Ok(csv::ReaderBuilder::new().flexible(true).trim(csv::Trim::All).from_reader(file))
}

/// Opens a CSV with the strict reader ([`csv_rows`]) and reads its header line. An empty file, or a
/// header that is not valid CSV, is an error saying what the header should hold (`header`).
pub(crate) fn open_strict(
    path: &Path,
    header: &str,
) -> Result<(csv_rows::CsvRows<std::io::BufReader<std::fs::File>>, csv::StringRecord), InputError> {
    let file = std::fs::File::open(path).map_err(|source| InputError::Io { path: path.to_path_buf(), source })?;
    let mut rdr = csv_rows::CsvRows::new(std::io::BufReader::new(file));
    let invalid = |message: String| InputError::Invalid { path: path.to_path_buf(), message };
    match rdr.next_item().map_err(|source| InputError::Io { path: path.to_path_buf(), source })? {
        Some(csv_rows::Item::Record(r)) => Ok((rdr, csv::StringRecord::from(r.fields))),
        None => Err(invalid(format!("is empty: it needs a header line {header}"))),
        Some(csv_rows::Item::Bad { message, .. }) => {
            Err(invalid(format!("its header line is not valid CSV ({message}); it should be {header}")))
        }
    }
}

/// `file:line` for a CSV record.
pub(crate) fn row_subject(path: &Path, rec: &csv::StringRecord) -> String {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    match rec.position() {
        Some(p) => format!("{name}:{}", p.line()),
        None => name,
    }
}

/// Reads a test list: one video id a line (blank lines and `#` comments ignored), or a CSV with a
/// `video_id` column (SFHand's `EgoHaFL_test.csv`, say), whose ids are taken from that column.
pub fn read_test_list(path: &Path) -> Result<BTreeSet<String>, InputError> {
    let text = std::fs::read_to_string(path).map_err(|source| InputError::Io { path: path.to_path_buf(), source })?;
    let first = text.lines().map(|l| l.trim_start_matches('\u{feff}').trim()).find(|l| !l.is_empty() && !l.starts_with('#'));
    let header: Vec<String> = first.map(|l| l.split(',').map(|h| h.trim().trim_matches('"').to_owned()).collect()).unwrap_or_default();
    let is_csv = header.iter().any(|h| h == "video_id");
    // A CSV without the column (a `.csv`, or a first line of several columns) is refused: read as
    // plain lines, its header and rows would become ids that match no video.
    let csv_like = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv"))
        || first.is_some_and(|l| l.split('#').next().unwrap_or("").contains(','));
    if !is_csv && csv_like && first.is_some() {
        return Err(InputError::MissingColumn { path: path.to_path_buf(), column: "video_id", found: header.join(", ") });
    }
    if !is_csv {
        return Ok(text.lines().map(|l| l.split('#').next().unwrap_or("").trim()).filter(|l| !l.is_empty()).map(str::to_owned).collect());
    }
    let mut rdr = csv_rows::CsvRows::new(text.as_bytes());
    let mut ids = BTreeSet::new();
    let mut col = None;
    for item in rdr.by_ref() {
        let item = item.map_err(|source| InputError::Io { path: path.to_path_buf(), source })?;
        let csv_rows::Item::Record(r) = item else { continue };
        match col {
            None => col = r.fields.iter().position(|h| h == "video_id"),
            Some(c) => {
                if let Some(v) = r.fields.get(c).filter(|v| !v.is_empty()) {
                    ids.insert(v.clone());
                }
            }
        }
    }
    Ok(ids)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_list_ignores_comments_and_blanks() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.txt");
        std::fs::write(&p, "# test videos, two\nbikes # the first, of two\n\n carphone  # the phone one\n").unwrap();
        let s = read_test_list(&p).unwrap();
        assert_eq!(s.into_iter().collect::<Vec<_>>(), vec!["bikes", "carphone"]);
    }

    #[test]
    fn a_test_list_csv_without_video_id_is_refused_naming_its_columns() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("test.csv");
        std::fs::write(&p, "video_uid,split\nbikes,test\n").unwrap();
        let e = read_test_list(&p).unwrap_err().to_string();
        assert!(e.contains("lacks the column `video_id`") && e.contains("video_uid, split"), "{e}");
        let q = dir.path().join("ids.txt");
        std::fs::write(&q, "uid,clip\nbikes\n").unwrap();
        assert!(read_test_list(&q).is_err(), "a first line of several columns is a CSV header");
    }

    #[test]
    fn test_list_as_sfhands_csv() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("EgoHaFL_test.csv");
        std::fs::write(
            &p,
            "uid,video_id,start_second,end_second,caption\nu1,bikes,0.0,3.0,\"['a, b']\"\nu2,bikes,3.0,6.0,c\nu3,carphone,0,3,d\n",
        )
        .unwrap();
        let s = read_test_list(&p).unwrap();
        assert_eq!(s.into_iter().collect::<Vec<_>>(), vec!["bikes", "carphone"]);
    }
}
