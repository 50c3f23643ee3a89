//! EgoHOD captions: CSV rows `video_id, start_second, end_second, text[, uid]`. `text` may be a Python
//! list literal (`['sentence one', "sentence two"]`, as pandas writes `str(list)`), read with Python's
//! string-literal rules: every sentence is kept. Without a `uid` column the uid is
//! `{video_id}_{start_second}` with `start_second` as EgoHOD's loader formats it (Python's `repr` of the
//! float pandas parsed, or of the integer when every start in the file is one). A row whose end is
//! before its start is kept, as EgoHOD keeps it. The file is read by the strict reader of
//! [`super::csv_rows`]: a stray quote is one bad row, never the rest of the file.

/// No video is longer than this (about 116 days); larger times are typos.
pub const MAX_SECONDS: f64 = 1e7;

use super::csv_rows::Item;
use super::pyliteral::{float_repr, is_pandas_int, parse_str_list};
use super::{column, open_strict, require_column, InputError};
use crate::report::{Problem, Reason};
use std::path::Path;
use std::sync::Arc;

/// One caption row, compact: a plan holds millions (EgoHOD's release is about 4M rows), so the video id
/// is shared by its rows, the sentences are one allocation and the row's origin is a shared file name
/// and a line number.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CaptionRow {
    pub uid: Box<str>,
    pub video_id: Arc<str>,
    pub start_second: f64,
    pub end_second: f64,
    /// Every sentence of the row, in order.
    pub sentences: Sentences,
    /// The file the row came from, as messages name it: `captions.csv:` or `train.parquet row `.
    pub source: Arc<str>,
    /// The row's line (CSV) or row number (Parquet) in `source`.
    pub line: u32,
    /// For a row of a released clip list: its window, split and K.
    pub listed: Option<Box<Listed>>,
}

/// What a released clip list fixes beyond a caption row.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Listed {
    /// The window is `[window_start, window_end)` (SFHand's lists: the row's `start_second ..
    /// end_second`; egohafl's own shards: their `clip_start .. clip_end`).
    pub window_start: f64,
    pub window_end: f64,
    /// In the test list (else the train list).
    pub test: bool,
    /// The list's K and the `vid_w x vid_h` frame it is in.
    pub k: Option<(super::Intrinsics, u32, u32)>,
}

impl CaptionRow {
    /// The caption as one string: the sentences joined by a space.
    pub fn caption(&self) -> String {
        self.sentences.join(" ")
    }

    /// Where the row came from (`captions.csv:12`), for messages.
    pub fn subject(&self) -> String {
        format!("{}{}", self.source, self.line)
    }
}

/// A row's sentences in one allocation: each a little-endian `u32` length and its UTF-8 bytes.
#[derive(Clone, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct Sentences(Box<[u8]>);

impl Sentences {
    pub fn new<S: AsRef<str>>(v: &[S]) -> Self {
        let mut b = Vec::with_capacity(v.iter().map(|s| s.as_ref().len() + 4).sum());
        for s in v {
            b.extend_from_slice(&(s.as_ref().len() as u32).to_le_bytes());
            b.extend_from_slice(s.as_ref().as_bytes());
        }
        Self(b.into_boxed_slice())
    }

    pub fn iter(&self) -> impl Iterator<Item = &str> + '_ {
        let mut rest: &[u8] = &self.0;
        std::iter::from_fn(move || {
            let (len, tail) = rest.split_first_chunk::<4>()?;
            let (s, tail) = tail.split_at(u32::from_le_bytes(*len) as usize);
            rest = tail;
            Some(std::str::from_utf8(s).expect("built from str"))
        })
    }

    pub fn len(&self) -> usize {
        self.iter().count()
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    pub fn join(&self, sep: &str) -> String {
        self.iter().collect::<Vec<_>>().join(sep)
    }

    pub fn to_vec(&self) -> Vec<String> {
        self.iter().map(str::to_owned).collect()
    }
}

impl std::fmt::Debug for Sentences {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

impl<S: AsRef<str>> PartialEq<Vec<S>> for Sentences {
    fn eq(&self, other: &Vec<S>) -> bool {
        self.iter().eq(other.iter().map(|s| s.as_ref()))
    }
}

/// Video ids shared by their rows.
#[derive(Default)]
pub struct Interner(std::collections::HashMap<Box<str>, Arc<str>>);

impl Interner {
    pub fn get(&mut self, s: &str) -> Arc<str> {
        if let Some(a) = self.0.get(s) {
            return a.clone();
        }
        let a: Arc<str> = Arc::from(s);
        self.0.insert(s.into(), a.clone());
        a
    }
}

/// Reads a captions file whole (tests and small inputs; builds stream it with [`for_each_caption`]).
pub fn read_captions(path: &Path) -> Result<(Vec<CaptionRow>, Vec<Problem>), InputError> {
    let mut rows = Vec::new();
    let problems = for_each_caption(path, &mut |r| rows.push(r))?;
    Ok((rows, problems))
}

/// The columns of a captions file, from its header.
fn columns(path: &Path, headers: &csv::StringRecord) -> Result<Columns, InputError> {
    Ok(Columns {
        vid: require_column(path, headers, "video_id")?,
        start: require_column(path, headers, "start_second")?,
        end: require_column(path, headers, "end_second")?,
        text: require_column(path, headers, "text")?,
        uid: column(headers, "uid"),
    })
}

const HEADER: &str = "`video_id,start_second,end_second,text`";

/// Whether every readable row's `start_second` is an integer: pandas then reads the column as int64,
/// and a row without a uid gets `{video_id}_{start}` with the integer (else Python's float repr).
fn integer_starts(path: &Path) -> Result<bool, InputError> {
    let io = |source| InputError::Io { path: path.to_path_buf(), source };
    let (mut rdr, headers) = open_strict(path, HEADER)?;
    let cols = columns(path, &headers)?;
    while let Some(item) = rdr.next_item().map_err(io)? {
        if let Item::Record(r) = item {
            if parse_row(&r.fields, &cols).is_ok_and(|p| !is_pandas_int(p.start_raw)) {
                return Ok(false);
            }
        }
    }
    Ok(true)
}

/// Reads a captions file row by row, handing each row to `sink` (memory: one row); returns the bad
/// rows. The file is read twice: a row without a uid takes its start as pandas typed the whole
/// column, which is known only once every row is seen.
pub fn for_each_caption(path: &Path, sink: &mut dyn FnMut(CaptionRow)) -> Result<Vec<Problem>, InputError> {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let source: Arc<str> = Arc::from(format!("{name}:"));
    let io = |source| InputError::Io { path: path.to_path_buf(), source };
    let int_starts = integer_starts(path)?;
    let (mut rdr, headers) = open_strict(path, HEADER)?;
    let cols = columns(path, &headers)?;
    let mut problems = Vec::new();
    let mut videos = Interner::default();
    while let Some(item) = rdr.next_item().map_err(io)? {
        let record;
        let (line, result) = match item {
            Item::Bad { line, message } => (line, Err(message)),
            Item::Record(r) => {
                record = r;
                (record.line, parse_row(&record.fields, &cols))
            }
        };
        // A uid made from the row (no `uid` column) is held to the id rule where it is made: a long
        // video id would otherwise build uids every reader refuses.
        let result = result.and_then(|p| {
            let uid: Box<str> = match p.uid {
                Some(u) => u.into(),
                None => {
                    let start = if int_starts {
                        let raw = p.start_raw.trim_start_matches('+');
                        raw.parse::<i64>().map(|v| v.to_string()).unwrap_or_else(|_| p.start_raw.to_owned())
                    } else {
                        float_repr(p.start)
                    };
                    let uid = format!("{}_{start}", p.video_id);
                    crate::util::ids::check("uid", &uid).map_err(|e| {
                        format!(
                            "the uid made from video_id and start_second ({e}); give the file a `uid` column, or the video a shorter id"
                        )
                    })?;
                    uid.into()
                }
            };
            Ok((p, uid))
        });
        match result {
            Ok((p, uid)) => {
                sink(CaptionRow {
                    uid,
                    video_id: videos.get(p.video_id),
                    start_second: p.start,
                    end_second: p.end,
                    sentences: Sentences::new(&p.sentences),
                    source: source.clone(),
                    line: line as u32,
                    listed: None,
                });
            }
            Err(message) => {
                let subject = format!("{name}:{line}");
                problems.push(Problem { stage: crate::stage::StageName::Inputs, reason: Reason::BadCaptionRow, subject, message, clips: 1 })
            }
        }
    }
    Ok(problems)
}

struct Columns {
    vid: usize,
    start: usize,
    end: usize,
    text: usize,
    uid: Option<usize>,
}

struct Parsed<'a> {
    uid: Option<&'a str>,
    video_id: &'a str,
    start_raw: &'a str,
    start: f64,
    end: f64,
    sentences: Vec<String>,
}

fn parse_row<'a>(rec: &'a [String], c: &Columns) -> Result<Parsed<'a>, String> {
    let field =
        |i: usize, name: &str| rec.get(i).map(String::as_str).ok_or_else(|| format!("row has {} fields; `{name}` is missing", rec.len()));
    let video_id = field(c.vid, "video_id")?;
    crate::util::ids::check("video_id", video_id).map_err(|e| e.to_string())?;
    let start_raw = field(c.start, "start_second")?;
    let s: f64 = start_raw.parse().map_err(|_| format!("start_second `{start_raw}` is not a number"))?;
    let end_raw = field(c.end, "end_second")?;
    let e: f64 = end_raw.parse().map_err(|_| format!("end_second `{end_raw}` is not a number"))?;
    // The window needs only the start; an end before it is kept as EgoHOD's loader keeps it (it reads
    // `max(end, start + 1)`), and the row's own end is recorded as written.
    if !s.is_finite() || !e.is_finite() || s < 0.0 || s > MAX_SECONDS || e > MAX_SECONDS {
        return Err(format!("times {start_raw}..{end_raw} are out of range (need 0 <= start_second <= {MAX_SECONDS} and a finite end_second <= {MAX_SECONDS})"));
    }
    let sentences = parse_text(field(c.text, "text")?)?;
    let uid = c.uid.and_then(|i| rec.get(i)).map(String::as_str).filter(|u| !u.is_empty());
    if let Some(u) = uid {
        crate::util::ids::check("uid", u).map_err(|e| e.to_string())?;
    }
    Ok(Parsed { uid, video_id, start_raw, start: s, end: e, sentences })
}

/// A caption cell: plain text, or a Python list literal of strings, read as `ast.literal_eval` reads it.
pub fn parse_text(raw: &str) -> Result<Vec<String>, String> {
    // A caption's text as written (quotes, escapes) is refused well before parsing when it cannot
    // hold a caption within the caps.
    if raw.len() > 4 * TEXT_MAX {
        return Err(format!("caption text is {} bytes; a caption is at most {TEXT_MAX} (egohafl's cap, docs/format.md)", raw.len()));
    }
    let t = raw.trim();
    let sentences = if t.starts_with('[') && t.ends_with(']') {
        parse_str_list(t).map_err(|m| format!("text looks like a Python list but ast.literal_eval would refuse it: {m}"))?
    } else {
        vec![t.to_owned()]
    };
    let sentences: Vec<String> = sentences.into_iter().map(|s| s.trim().to_owned()).filter(|s| !s.is_empty()).collect();
    if sentences.is_empty() {
        return Err("empty caption text".into());
    }
    within_text_caps(&sentences)?;
    Ok(sentences)
}

/// Bytes of a caption (its sentences joined with spaces): EgoHOD's are a few hundred.
pub const TEXT_MAX: usize = 16 << 10;
/// Sentences a caption may hold.
pub const SENTENCES_MAX: usize = 256;

/// Whether a caption's sentences are within [`SENTENCES_MAX`] and, joined, [`TEXT_MAX`].
pub fn within_text_caps<S: AsRef<str>>(sentences: &[S]) -> Result<(), String> {
    if sentences.len() > SENTENCES_MAX {
        return Err(format!("the caption holds {} sentences; at most {SENTENCES_MAX} (egohafl's cap, docs/format.md)", sentences.len()));
    }
    let joined = sentences.iter().map(|s| s.as_ref().len()).sum::<usize>() + sentences.len().saturating_sub(1);
    if joined > TEXT_MAX {
        return Err(format!("the caption is {joined} bytes; at most {TEXT_MAX} (egohafl's cap, docs/format.md)"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn python_list_keeps_every_sentence() {
        let v = parse_text(r#"['C picks up a cup.', "C's hand \"moves\" left.", 'x, y']"#).unwrap();
        assert_eq!(v, vec!["C picks up a cup.", "C's hand \"moves\" left.", "x, y"]);
        assert_eq!(parse_text("plain text").unwrap(), vec!["plain text"]);
        assert!(parse_text("['unclosed]").is_err());
        assert!(parse_text("[]").is_err());
        assert!(parse_text("  ").is_err());
    }

    #[test]
    fn rows_parse_and_bad_rows_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("captions.csv");
        std::fs::write(
            &p,
            "video_id,start_second,end_second,text\nv1,3.0,6.0,C opens the door.\nv1,abc,6,x\nv1,5,4,x\nv2,1,2\nv3,0,3,\"['a','b']\"\n",
        )
        .unwrap();
        let (rows, probs) = read_captions(&p).unwrap();
        assert_eq!(rows.len(), 3);
        assert_eq!(&*rows[0].uid, "v1_3.0");
        // An end before the start is kept as written (EgoHOD keeps the row).
        assert_eq!((rows[1].start_second, rows[1].end_second), (5.0, 4.0));
        assert_eq!(rows[2].sentences, vec!["a", "b"]);
        assert_eq!(rows[2].caption(), "a b");
        let subjects: Vec<_> = probs.iter().map(|p| p.subject.as_str()).collect();
        assert_eq!(subjects, vec!["captions.csv:3", "captions.csv:5"]);
        assert!(probs[0].message.contains("abc"));
    }

    /// Without a `uid` column a 199-byte video id makes a 201-byte uid: the row is a bad row, named.
    #[test]
    fn a_derived_uid_is_held_to_the_id_rule() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("c.csv");
        let long = "v".repeat(199);
        std::fs::write(&p, format!("video_id,start_second,end_second,text\nv1,0,3,t\n{long},3,6,t\n")).unwrap();
        let (rows, problems) = read_captions(&p).unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(problems.len(), 1);
        assert_eq!(problems[0].subject, "c.csv:3");
        assert!(
            problems[0].message.contains("the uid made from video_id and start_second") && problems[0].message.contains("201 bytes"),
            "{}",
            problems[0].message
        );
    }

    #[test]
    fn uid_column_wins() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.csv");
        std::fs::write(&p, "uid,video_id,start_second,end_second,text\nX1,v1,0,3,t\n,v1,3,6,t\n").unwrap();
        let (rows, _) = read_captions(&p).unwrap();
        assert_eq!(&*rows[0].uid, "X1");
        // Every start in the file is an integer: pandas reads an int64 column.
        assert_eq!(&*rows[1].uid, "v1_3");
    }

    #[test]
    fn fallback_uids_as_egohod_formats_them() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.csv");
        std::fs::write(&p, "video_id,start_second,end_second,text\nv,0.50,3,t\nv,1,4,t\nv,1e-1,3,t\nv,+2,5,t\nv,0.00001,3,t\n").unwrap();
        let (rows, _) = read_captions(&p).unwrap();
        let uids: Vec<_> = rows.iter().map(|r| &*r.uid).collect();
        assert_eq!(uids, vec!["v_0.5", "v_1.0", "v_0.1", "v_2.0", "v_1e-05"]);
    }

    #[test]
    fn a_stray_quote_loses_only_its_row() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.csv");
        std::fs::write(&p, "video_id,start_second,end_second,text\nv,0,3,\"C holds\nv,3,6,C puts\nv,6,9,\"['C, a', 'b\\xa0c']\"\n")
            .unwrap();
        let (rows, probs) = read_captions(&p).unwrap();
        assert_eq!(probs.len(), 1);
        assert_eq!(probs[0].subject, "c.csv:2");
        assert!(probs[0].message.contains("line 2"), "{}", probs[0].message);
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].caption(), "C puts");
        assert_eq!(rows[1].sentences, vec!["C, a", "b\u{a0}c"]);
    }

    #[test]
    fn an_empty_file_says_so() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.csv");
        std::fs::write(&p, "").unwrap();
        let e = read_captions(&p).unwrap_err().to_string();
        assert!(e.contains("is empty"), "{e}");
    }
}
