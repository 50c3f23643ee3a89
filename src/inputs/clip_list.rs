//! EgoHaFL's released clip lists as the plan: SFHand's `EgoHaFL_train.csv` / `EgoHaFL_test.csv` (`uid,
//! video_id, start_second, end_second, caption, fx, fy, cx, cy, vid_w, vid_h`, written by pandas) or the
//! Hub release's Parquet (a file, or a folder of `*.parquet`, with the same columns; others are ignored).
//!
//! Contract: each list row becomes a [`CaptionRow`] whose [`Listed`] fixes its window, its split (which
//! list it is in) and, when `fx..cy` and `vid_w, vid_h` are all given, the list's K in that frame. The
//! window is read as the list's writer meant it, so that a list made from egohafl's own output plans the
//! clips that output holds:
//! - SFHand's lists and the Hub release: `start_second .. end_second`, as SFHand decodes them;
//! - egohafl's own shards (or a Parquet list that kept their `clip_start`, `clip_end`): those columns,
//!   with `start_second`, `end_second` the caption row's own times (an EgoHOD end may precede its start),
//!   `sentences` the caption's sentences, and a K that was a fallback (`intrinsics_source` other than
//!   `egovid:*` or `clip_list`) not taken as the list's;
//! - an egohafl export's CSVs (the folder holds [`EXPORT_MARKER`]): `start_second .. end_second -`
//!   [`SFHAND_END_PAD`], undoing what the export added for SFHand's frame sampling.
//!
//! A row that cannot be a clip (no uid, a window that does not run forwards, a caption
//! `ast.literal_eval` refuses) is a bad row naming its line or its Parquet row; a file that cannot be
//! read at all, or lacks a column, is an [`InputError`].

use super::captions::{parse_text, CaptionRow, Interner, Listed, Sentences, MAX_SECONDS};
use super::csv_rows::Item;
use super::{column, open_strict, require_column, InputError, Intrinsics};
use crate::report::{Problem, Reason};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The marker of a folder `egohafl export` wrote: its lists hold SFHand's window of each clip.
pub const EXPORT_MARKER: &str = ".egohafl-export";
/// How much later than the annotated window's end an egohafl export's lists end: one and a half frames at
/// SFHand's 30 fps (docs/format.md, "SFHand export").
pub const SFHAND_END_PAD: f64 = 1.5 / 30.0;
/// The columns of egohafl's own shards a Parquet list may also hold (see the module doc).
const OWN_COLUMNS: [&str; 4] = ["clip_start", "clip_end", "sentences", "intrinsics_source"];

/// The columns SFHand's loader reads from a clip list, in its order.
pub const LIST_COLUMNS: [&str; 11] = ["uid", "video_id", "start_second", "end_second", "caption", "fx", "fy", "cx", "cy", "vid_w", "vid_h"];

/// One list row's values, however the file stores them.
struct ListValues<'a> {
    uid: &'a str,
    video_id: &'a str,
    start: Option<f64>,
    end: Option<f64>,
    caption: &'a str,
    /// `fx, fy, cx, cy, vid_w, vid_h`; absent or empty is `None`.
    k: [Option<f64>; 6],
    /// The annotated window when the list says it apart from the row's times (see the module doc).
    window: Option<(Option<f64>, Option<f64>)>,
    /// The caption's sentences, when the list holds them as such (egohafl's `sentences`).
    sentences: Option<Vec<String>>,
}

/// Reads one list (`test`: it is the test split's).
pub fn read_clip_list(path: &Path, test: bool) -> Result<(Vec<CaptionRow>, Vec<Problem>), InputError> {
    let mut rows = Vec::new();
    let problems = for_each_listed(path, test, &mut |r| rows.push(r))?;
    Ok((rows, problems))
}

/// Reads one list, handing each row to `sink` as it is read (a Parquet batch or a CSV record at a
/// time); returns the bad rows. A folder's `train-*` / `test-*` files keep their own split.
pub fn for_each_listed(path: &Path, test: bool, sink: &mut dyn FnMut(CaptionRow)) -> Result<Vec<Problem>, InputError> {
    let parquet = path.is_dir() || path.extension().is_some_and(|e| e.eq_ignore_ascii_case("parquet"));
    let mut problems = Vec::new();
    if parquet {
        let mut videos = Interner::default();
        let folder = path.is_dir();
        for file in parquet_files(path)? {
            // The Hub release's `data/` holds both splits, named as `datasets` reads them: in a
            // folder, a `train-*` or `test-*` file is that split's, whichever list named the folder.
            let split = if folder { split_of_name(&file).unwrap_or(test) } else { test };
            read_parquet_file(&file, split, sink, &mut problems, &mut videos)?;
        }
    } else {
        read_csv(path, test, sink, &mut problems)?;
    }
    Ok(problems)
}

fn problem(subject: String, message: String) -> Problem {
    Problem { stage: crate::stage::StageName::Inputs, reason: Reason::BadCaptionRow, subject, message, clips: 1 }
}

/// Where a list row is, for [`CaptionRow`]: the shared source prefix, the line or row number, and the
/// list's video ids.
struct At<'a> {
    source: &'a Arc<str>,
    line: u32,
    videos: &'a mut Interner,
}

fn row(v: ListValues, test: bool, at: At) -> Result<CaptionRow, String> {
    crate::util::ids::check("uid", v.uid).map_err(|e| e.to_string())?;
    crate::util::ids::check("video_id", v.video_id).map_err(|e| e.to_string())?;
    let (Some(s), Some(e)) = (v.start, v.end) else {
        return Err("start_second and end_second must be numbers".into());
    };
    let forwards = |a: f64, b: f64| a.is_finite() && b.is_finite() && a >= 0.0 && b > a && b <= MAX_SECONDS;
    let (ws, we) = match v.window {
        None if !forwards(s, e) => return Err(format!("window {s}..{e} does not run forwards within 0..{MAX_SECONDS} s")),
        None => (s, e),
        Some((Some(ws), Some(we))) if forwards(ws, we) => {
            // The row's own times, as the captions reader keeps them: an end before the start is kept.
            if !(s.is_finite() && e.is_finite() && s >= 0.0 && e >= 0.0 && s.max(e) <= MAX_SECONDS) {
                return Err(format!("times {s}..{e} are not seconds within 0..{MAX_SECONDS}"));
            }
            (ws, we)
        }
        Some((ws, we)) => return Err(format!("window {ws:?}..{we:?} does not run forwards within 0..{MAX_SECONDS} s")),
    };
    let sentences = match v.sentences {
        Some(list) if !list.is_empty() && list.iter().all(|s| !s.trim().is_empty()) => {
            super::captions::within_text_caps(&list)?;
            list
        }
        Some(_) => return Err("`sentences` is empty or holds an empty sentence".into()),
        None => parse_text(v.caption)?,
    };
    let k = match v.k {
        [Some(fx), Some(fy), Some(cx), Some(cy), Some(w), Some(h)] => {
            let k = Intrinsics { fx, fy, cx, cy };
            k.validate()?;
            if !(w >= 1.0 && h >= 1.0 && w <= 1e5 && h <= 1e5 && w.fract() == 0.0 && h.fract() == 0.0) {
                return Err(format!("vid_w x vid_h = {w} x {h} is not a frame size"));
            }
            Some((k, w as u32, h as u32))
        }
        _ => None,
    };
    Ok(CaptionRow {
        uid: v.uid.into(),
        video_id: at.videos.get(v.video_id),
        start_second: s,
        end_second: e,
        sentences: Sentences::new(&sentences),
        source: at.source.clone(),
        line: at.line,
        listed: Some(Box::new(Listed { window_start: ws, window_end: we, test, k })),
    })
}

/// A CSV number as pandas reads it: empty (NaN) is absent.
fn number(s: Option<&String>) -> Option<f64> {
    s.map(|s| s.trim()).filter(|s| !s.is_empty()).and_then(|s| s.parse::<f64>().ok()).filter(|v| !v.is_nan())
}

fn read_csv(path: &Path, test: bool, sink: &mut dyn FnMut(CaptionRow), problems: &mut Vec<Problem>) -> Result<(), InputError> {
    let io = |source| InputError::Io { path: path.to_path_buf(), source };
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let (mut rdr, headers) = open_strict(path, &format!("`{}`", LIST_COLUMNS.join(",")))?;
    let req: Vec<usize> = LIST_COLUMNS[..5].iter().map(|c| require_column(path, &headers, c)).collect::<Result<_, _>>()?;
    let opt: Vec<Option<usize>> = LIST_COLUMNS[5..].iter().map(|c| column(&headers, c)).collect();
    let source: Arc<str> = Arc::from(format!("{name}:"));
    let mut videos = Interner::default();
    // An egohafl export's list: its end is the window's plus SFHand's pad.
    let export = path.parent().is_some_and(|d| d.join(EXPORT_MARKER).is_file());
    while let Some(item) = rdr.next_item().map_err(io)? {
        let r = match item {
            Item::Bad { line, message } => {
                problems.push(problem(format!("{name}:{line}"), message));
                continue;
            }
            Item::Record(r) => r,
        };
        let f = |i: usize| r.fields.get(req[i]).map(String::as_str).unwrap_or("");
        let mut k = [None; 6];
        for (j, c) in opt.iter().enumerate() {
            k[j] = c.and_then(|c| number(r.fields.get(c)));
        }
        // An export's end is the window's plus SFHand's pad: the window is both its times and its
        // window (the export keeps no other times).
        let end = number(r.fields.get(req[3])).map(|e| if export { e - SFHAND_END_PAD } else { e });
        let v = ListValues {
            uid: f(0),
            video_id: f(1),
            start: number(r.fields.get(req[2])),
            end,
            caption: f(4),
            k,
            window: None,
            sentences: None,
        };
        match row(v, test, At { source: &source, line: r.line as u32, videos: &mut videos }) {
            Ok(c) => sink(c),
            Err(m) => problems.push(problem(format!("{source}{}", r.line), m)),
        }
    }
    Ok(())
}

/// `Some(test)` for a file named as a split's shard (`test-00000-of-00001.parquet`, `train-...`).
fn split_of_name(file: &Path) -> Option<bool> {
    let name = file.file_name()?.to_str()?;
    if name.starts_with("test-") {
        Some(true)
    } else if name.starts_with("train-") {
        Some(false)
    } else {
        None
    }
}

/// The Parquet files of a list: the file itself, or every `*.parquet` in the folder, sorted.
fn parquet_files(path: &Path) -> Result<Vec<PathBuf>, InputError> {
    if !path.is_dir() {
        return Ok(vec![path.to_path_buf()]);
    }
    let rd = std::fs::read_dir(path).map_err(|source| InputError::Io { path: path.to_path_buf(), source })?;
    let mut files: Vec<PathBuf> =
        rd.filter_map(|e| e.ok()).map(|e| e.path()).filter(|p| p.extension().is_some_and(|e| e == "parquet")).collect();
    files.sort();
    if files.is_empty() {
        return Err(InputError::Invalid { path: path.to_path_buf(), message: "holds no *.parquet file".into() });
    }
    Ok(files)
}

fn read_parquet_file(
    path: &Path,
    test: bool,
    sink: &mut dyn FnMut(CaptionRow),
    problems: &mut Vec<Problem>,
    videos: &mut Interner,
) -> Result<(), InputError> {
    use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
    use parquet::arrow::ProjectionMask;
    let invalid = |message: String| InputError::Invalid { path: path.to_path_buf(), message };
    let file = crate::util::fs::open_regular(path).map_err(|source| InputError::Io { path: path.to_path_buf(), source })?;
    crate::util::pqguard::footer_within_cap(&file).map_err(invalid)?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(|source| InputError::Parquet {
        path: path.to_path_buf(),
        what: "is not a readable Parquet file",
        source,
    })?;
    let schema = builder.schema().clone();
    let present: Vec<&str> = LIST_COLUMNS.iter().chain(&OWN_COLUMNS).copied().filter(|c| schema.index_of(c).is_ok()).collect();
    if let Some(missing) = LIST_COLUMNS[..5].iter().find(|c| !present.contains(c)) {
        let found: Vec<&str> = schema.fields().iter().map(|f| f.name().as_str()).collect();
        return Err(invalid(format!(
            "lacks the column `{missing}` (it has: {}); a clip list has {}",
            found.join(", "),
            LIST_COLUMNS.join(", ")
        )));
    }
    // The columns read are held to per-row caps from the footer, before a page is decoded.
    let read_root = |d: &parquet::schema::types::ColumnDescriptor| present.contains(&d.path().parts()[0].as_str());
    crate::util::pqguard::check(builder.metadata(), &|d| read_root(d).then(|| list_leaf_cap(d))).map_err(|e| {
        invalid(format!(
            "{e}: past a clip list's caps (docs/format.md: a caption of at most {} bytes), so the file is not read",
            super::captions::TEXT_MAX
        ))
    })?;
    let mask = ProjectionMask::columns(builder.parquet_schema(), present.iter().copied());
    let reader = builder.with_projection(mask).with_batch_size(BATCH_ROWS).build().map_err(|source| InputError::Parquet {
        path: path.to_path_buf(),
        what: "cannot be read",
        source,
    })?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let source: Arc<str> = Arc::from(format!("{name} row "));
    let mut at = 0usize;
    for batch in reader {
        let batch = batch.map_err(|source| InputError::Arrow { path: path.to_path_buf(), what: "cannot be read".into(), source })?;
        let cols = ListBatch::of(&batch, path)?;
        for i in 0..batch.num_rows() {
            let row = cols.values(i).and_then(|v| row(v, test, At { source: &source, line: (at + i) as u32, videos: &mut *videos }));
            match row {
                Ok(c) => sink(c),
                Err(m) => problems.push(problem(format!("{source}{}", at + i), m)),
            }
        }
        at += batch.num_rows();
    }
    Ok(())
}

/// Rows of a Parquet list decoded at a time.
const BATCH_ROWS: usize = 1024;

/// The cap a row of a list's read leaf: text of at most a caption's cap (ids, captions, labels), a
/// caption's sentences, one number.
fn list_leaf_cap(d: &parquet::schema::types::ColumnDescriptor) -> crate::util::pqguard::LeafCap {
    use crate::util::pqguard::LeafCap;
    let text = super::captions::TEXT_MAX as u64;
    match (d.path().parts()[0].as_str(), d.physical_type()) {
        ("sentences", _) => LeafCap::text(super::captions::SENTENCES_MAX as u64, text),
        (_, parquet::basic::Type::BYTE_ARRAY | parquet::basic::Type::FIXED_LEN_BYTE_ARRAY) => LeafCap::text(1, 4 * text),
        _ => LeafCap::fixed(1),
    }
}

/// One record batch of a Parquet list, its columns typed (text as strings, numbers as float64).
struct ListBatch {
    uid: arrow::array::StringArray,
    video_id: arrow::array::StringArray,
    caption: arrow::array::StringArray,
    start: arrow::array::Float64Array,
    end: arrow::array::Float64Array,
    /// `fx, fy, cx, cy, vid_w, vid_h`, where present.
    k: Vec<Option<arrow::array::Float64Array>>,
    /// egohafl's own columns, where present (see the module doc).
    window: Option<(arrow::array::Float64Array, arrow::array::Float64Array)>,
    k_source: Option<arrow::array::StringArray>,
    sentences: Option<arrow::array::ListArray>,
}

impl ListBatch {
    fn of(batch: &arrow::array::RecordBatch, path: &Path) -> Result<Self, InputError> {
        use arrow::array::{Array, AsArray};
        use arrow::datatypes::{DataType, Float64Type};
        let arrow_err = |what: String| move |source: arrow::error::ArrowError| InputError::Arrow { path: path.to_path_buf(), what, source };
        let text = |c: &str| -> Result<Option<arrow::array::StringArray>, InputError> {
            let Some(a) = batch.column_by_name(c) else { return Ok(None) };
            let a = arrow::compute::cast(a, &DataType::Utf8).map_err(arrow_err(format!("column `{c}`")))?;
            Ok(Some(a.as_string::<i32>().clone()))
        };
        let num = |c: &str| -> Result<Option<arrow::array::Float64Array>, InputError> {
            let Some(a) = batch.column_by_name(c) else { return Ok(None) };
            let a = arrow::compute::cast(a, &DataType::Float64).map_err(arrow_err(format!("column `{c}` is not numeric")))?;
            Ok(Some(a.as_primitive::<Float64Type>().clone()))
        };
        // The five required columns were checked against the schema before reading.
        fn required<T>(c: Option<T>, path: &Path, name: &str) -> Result<T, InputError> {
            c.ok_or_else(|| InputError::Invalid { path: path.to_path_buf(), message: format!("lacks the column `{name}`") })
        }
        let sentences = match batch.column_by_name("sentences") {
            Some(a) => Some(
                a.as_list_opt::<i32>()
                    .ok_or_else(|| InputError::Invalid {
                        path: path.to_path_buf(),
                        message: format!("column `sentences` is {}, not a list of strings", a.data_type()),
                    })?
                    .clone(),
            ),
            None => None,
        };
        // The window from egohafl's columns only when both are there.
        let window = num("clip_start")?.zip(num("clip_end")?);
        Ok(ListBatch {
            uid: required(text("uid")?, path, "uid")?,
            video_id: required(text("video_id")?, path, "video_id")?,
            caption: required(text("caption")?, path, "caption")?,
            start: required(num("start_second")?, path, "start_second")?,
            end: required(num("end_second")?, path, "end_second")?,
            k: LIST_COLUMNS[5..].iter().map(|c| num(c)).collect::<Result<_, _>>()?,
            window,
            k_source: text("intrinsics_source")?,
            sentences,
        })
    }

    /// Row `i`'s values, or why they cannot be a row's (a `sentences` cell that is not strings).
    fn values(&self, i: usize) -> Result<ListValues<'_>, String> {
        use arrow::array::Array;
        fn cell(a: &arrow::array::StringArray, i: usize) -> &str {
            if a.is_valid(i) {
                a.value(i)
            } else {
                ""
            }
        }
        let s = |a| cell(a, i);
        let f = |a: &arrow::array::Float64Array| (a.is_valid(i) && !a.value(i).is_nan()).then(|| a.value(i));
        // A fallback K (egohafl's, not the clip's) is no K of the list's.
        let fallback = self.k_source.as_ref().is_some_and(|a| !(s(a).starts_with("egovid:") || s(a) == "clip_list"));
        let mut k = [None; 6];
        if !fallback {
            for (j, a) in self.k.iter().enumerate() {
                k[j] = a.as_ref().and_then(f);
            }
        }
        Ok(ListValues {
            uid: s(&self.uid),
            video_id: s(&self.video_id),
            start: f(&self.start),
            end: f(&self.end),
            caption: s(&self.caption),
            k,
            window: self.window.as_ref().map(|(a, b)| (f(a), f(b))),
            sentences: self.sentences.as_ref().map(|l| list_strings(l, i)).transpose()?,
        })
    }
}

/// Row `i` of a list<string> column as strings (a null row: none).
fn list_strings(a: &arrow::array::ListArray, i: usize) -> Result<Vec<String>, String> {
    use arrow::array::{Array, AsArray};
    if a.is_null(i) {
        return Ok(Vec::new());
    }
    let v = a.value(i);
    let v = v.as_string_opt::<i32>().ok_or_else(|| format!("column `sentences` holds {}, not strings", v.data_type()))?;
    Ok((0..v.len()).map(|j| if v.is_valid(j) { v.value(j).to_owned() } else { String::new() }).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sfhands_csv_as_pandas_writes_it() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("EgoHaFL_test.csv");
        std::fs::write(
            &p,
            "uid,video_id,start_second,end_second,caption,fx,fy,cx,cy,vid_w,vid_h\n\
             a1,v,3.0,6.0,\"['C lifts, then drops', 'C\\xa0waves']\",500.0,500.0,480.0,270.0,960,540\n\
             a2,v,6.0,9.0,C waves.,,,,,,\n\
             a3,v,9.0,8.0,backwards,,,,,,\n",
        )
        .unwrap();
        let (rows, probs) = read_clip_list(&p, true).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].sentences, vec!["C lifts, then drops", "C\u{a0}waves"]);
        let l = rows[0].listed.as_ref().unwrap();
        assert!(l.test && l.window_end == 6.0);
        assert_eq!(l.k.unwrap().1, 960);
        assert!(rows[1].listed.as_ref().unwrap().k.is_none());
        assert_eq!(probs.len(), 1);
        assert_eq!(probs[0].subject, "EgoHaFL_test.csv:4");
    }

    #[test]
    fn a_list_without_uid_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("l.csv");
        std::fs::write(&p, "video_id,start_second,end_second,caption\nv,0,3,x\n").unwrap();
        assert!(read_clip_list(&p, false).unwrap_err().to_string().contains("`uid`"));
    }

    /// A caption past the cap: a row problem in a CSV list; in a Parquet list of one row, refused
    /// from the footer before the column is decoded.
    #[test]
    fn a_caption_past_the_cap_is_refused() {
        use arrow::array::{ArrayRef, Float64Array, StringArray};
        let dir = tempfile::tempdir().unwrap();
        let big = "w".repeat(super::super::captions::TEXT_MAX + 1);
        let p = dir.path().join("EgoHaFL_train.csv");
        std::fs::write(&p, format!("uid,video_id,start_second,end_second,caption\na,v,0,3,ok\nb,v,3,6,{big}\n")).unwrap();
        let (rows, probs) = read_clip_list(&p, false).unwrap();
        assert_eq!((rows.len(), probs.len()), (1, 1));
        assert!(probs[0].message.contains("at most 16384"), "{}", probs[0].message);
        let col = |v: Vec<&str>| Arc::new(StringArray::from(v)) as ArrayRef;
        let num = |v: f64| Arc::new(Float64Array::from(vec![v])) as ArrayRef;
        let huge = "w".repeat(8 << 20);
        let batch = arrow::array::RecordBatch::try_from_iter([
            ("uid", col(vec!["a"])),
            ("video_id", col(vec!["v"])),
            ("start_second", num(0.0)),
            ("end_second", num(3.0)),
            ("caption", col(vec![huge.as_str()])),
        ])
        .unwrap();
        let q = dir.path().join("list.parquet");
        let mut w = parquet::arrow::ArrowWriter::try_new(std::fs::File::create(&q).unwrap(), batch.schema(), None).unwrap();
        w.write(&batch).unwrap();
        w.close().unwrap();
        let e = read_clip_list(&q, false).unwrap_err().to_string();
        assert!(e.contains("row group 0 (row 0): column `caption`") && e.contains("bytes uncompressed"), "{e}");
    }
}
