//! Reading a built dataset back (for export, preview, compare and the tests): every row of every shard,
//! decoded through arrow-rs into the writer's own row types ([`ClipRow`], [`FrameRow`], [`HandRow`] of
//! [`crate::dataset::schema`]), so there is one definition of a row and `read(write(rows)) == rows`
//! (a unit test checks it field by field). Shards without egohafl's schema are refused, and so is a row
//! whose data breaks it where the Parquet schema cannot say so (a null where egohafl always writes a
//! value, a null inside a fixed-size array, half a K, a `rejection` egohafl never writes): the error
//! names the shard, the row, its uid and the field, so a shard edited or rewritten by another tool gives
//! a clear error, never a panic. `start_second`/`end_second` are read as float32 (the release's type) or
//! float64 (shards written before the release types).

use crate::dataset::schema::ClipRow;
use arrow::array::Array;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{path} is not a dataset folder: it has no `data/` folder of Parquet shards; give the folder `egohafl build` wrote (the one holding README.md and data/)")]
    NotADataset { path: PathBuf },
    #[error(
        "{path} has no card (README.md): a build is writing it, or one was killed; read it once the build has ended (or run it again)"
    )]
    Incomplete { path: PathBuf },
    #[error(
        "{path} changed while it was read (a build wrote it meanwhile): nothing was kept; run the command again once the build has ended"
    )]
    Changed { path: PathBuf },
    #[error("{path} does not exist: give the dataset folder `egohafl build` wrote (the one holding README.md and data/)")]
    Missing { path: PathBuf },
    #[error("cannot read dataset shard {path}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("cannot read dataset shard {path}")]
    Parquet { path: PathBuf, source: parquet::errors::ParquetError },
    #[error("cannot read dataset shard {path}")]
    Arrow { path: PathBuf, source: arrow::error::ArrowError },
    /// The shard reads, but breaks egohafl's schema.
    #[error("cannot read dataset shard {path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

/// One row read back: the clip as the writer wrote it, and the split its shard's name gives.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ReadClip {
    pub split: String,
    pub row: ClipRow,
}

pub mod caps;
mod columns;
pub mod snapshot;
use columns::Columns;

/// The split a shard's name gives (`train-00000.parquet` -> `train`).
fn split_of(path: &Path) -> String {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    name.split('-').next().unwrap_or("train").to_owned()
}

/// A shard's footer, its schema and its caps checked (see [`caps`]); the file to read its pages from.
/// The footer is read only when it declares at most [`crate::util::pqguard::FOOTER_MAX`] bytes, and the
/// page index (which `find_clip` uses) only when its declared ranges are as small.
fn open_shard(path: &Path, page_index: bool) -> Result<(std::fs::File, parquet::arrow::arrow_reader::ArrowReaderMetadata), ReadError> {
    use parquet::arrow::arrow_reader::{ArrowReaderMetadata, ArrowReaderOptions};
    use parquet::file::metadata::PageIndexPolicy;
    let io = |source| ReadError::Io { path: path.to_path_buf(), source };
    let invalid = |message| ReadError::Invalid { path: path.to_path_buf(), message };
    let parquet = |source| ReadError::Parquet { path: path.to_path_buf(), source };
    let f = crate::util::fs::open_regular(path).map_err(io)?;
    crate::util::pqguard::footer_within_cap(&f).map_err(invalid)?;
    let skip = ArrowReaderOptions::new().with_page_index_policy(PageIndexPolicy::Skip);
    let mut meta = ArrowReaderMetadata::load(&f, skip).map_err(parquet)?;
    // Only shards with egohafl's schema are read (the column accesses below rely on it).
    crate::dataset::schema::check_schema(meta.schema()).map_err(invalid)?;
    crate::util::pqguard::check(meta.metadata(), &caps::leaf_cap).map_err(|e| {
        invalid(format!(
            "{e}: a row past egohafl's caps (docs/format.md), so the shard is not read; was it edited? build it again or get it again"
        ))
    })?;
    if page_index && crate::util::pqguard::page_index_bytes(meta.metadata()) <= crate::util::pqguard::FOOTER_MAX {
        let options = ArrowReaderOptions::new().with_page_index_policy(PageIndexPolicy::Optional);
        meta = ArrowReaderMetadata::load(&f, options).map_err(parquet)?;
    }
    Ok((f, meta))
}

/// Reads one shard, handing each clip to `sink` as it is read (memory: one batch, see [`caps`]).
fn read_shard(path: &Path, rules: &mut caps::Rules, sink: &mut dyn FnMut(ReadClip)) -> Result<(), ReadError> {
    let bad = |m: String| ReadError::Invalid { path: path.to_path_buf(), message: m };
    let split = split_of(path);
    let (f, meta) = open_shard(path, false)?;
    let mut reader = caps::Guarded::open(path, &f, &meta, None, None)?;
    loop {
        let row = reader.row;
        let Some(batch) = reader.next_batch(rules) else { break };
        let b = batch?;
        let cols = Columns::new(&b, path)?;
        for i in 0..b.num_rows() {
            let clip = cols.row(i).map_err(|m| {
                let uid = cols.uid.is_valid(i).then(|| format!(" (uid `{}`)", cols.uid.value(i))).unwrap_or_default();
                bad(format!("row {}{uid}: {m}; this row breaks egohafl's schema (was the shard edited?): build it again", row + i))
            })?;
            sink(ReadClip { split: split.clone(), row: clip });
        }
    }
    Ok(())
}

/// The shards of a dataset folder (`data/*.parquet`, hidden temporaries aside), in name order.
fn shard_paths(dir: &Path) -> Result<Vec<PathBuf>, ReadError> {
    let data = dir.join("data");
    if !dir.exists() {
        return Err(ReadError::Missing { path: dir.to_path_buf() });
    }
    if !data.is_dir() {
        return Err(ReadError::NotADataset { path: dir.to_path_buf() });
    }
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&data)
        .map_err(|source| ReadError::Io { path: data.clone(), source })?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "parquet") && !p.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.')))
        .collect();
    paths.sort();
    Ok(paths)
}

/// Every clip of a dataset folder, in shard-name order (the split from the shard's name). Holds them
/// all: for tests and small datasets; the commands stream with [`for_each_clip`].
pub fn read_dataset(dir: &Path) -> Result<Vec<ReadClip>, ReadError> {
    let mut out = Vec::new();
    for_each_clip(dir, &mut |c| {
        out.push(c);
        Ok(())
    })?;
    Ok(out)
}

/// Hands every clip of a dataset folder to `sink` as it is read, in shard-name order; memory: one
/// batch. The sink's error stops the read.
pub fn for_each_clip<E: From<ReadError>>(dir: &Path, sink: &mut dyn FnMut(ReadClip) -> Result<(), E>) -> Result<(), E> {
    let mut rules = caps::Rules::default();
    for path in shard_paths(dir)? {
        let mut failed = None;
        read_shard(&path, &mut rules, &mut |c| {
            if failed.is_none() {
                failed = sink(c).err();
            }
        })?;
        if let Some(e) = failed {
            return Err(e);
        }
    }
    Ok(())
}

/// The shard files of a dataset folder with their splits (from their names), in name order: what the
/// commands that work shard by shard iterate.
pub fn shards(dir: &Path) -> Result<Vec<(String, PathBuf)>, ReadError> {
    Ok(shard_paths(dir)?.into_iter().map(|p| (split_of(&p), p)).collect())
}

/// Reads one shard of a dataset, a clip at a time (see [`for_each_clip`]).
pub fn for_each_in_shard(path: &Path, sink: &mut dyn FnMut(ReadClip)) -> Result<(), ReadError> {
    read_shard(path, &mut caps::Rules::default(), sink)
}

/// Every value of one string column of a dataset, shard by shard, with its shard and row there
/// (`None` for a null): what the commands that need one column read (memory: one column batch).
fn for_each_value(
    dir: &Path,
    column: &str,
    sink: &mut dyn FnMut(&Path, usize, Option<&str>) -> Result<(), ReadError>,
) -> Result<(), ReadError> {
    use arrow::array::AsArray;
    use parquet::arrow::ProjectionMask;
    for path in shard_paths(dir)? {
        let parquet = |source| ReadError::Parquet { path: path.clone(), source };
        let (f, meta) = open_shard(&path, false)?;
        let b = ParquetRecordBatchReaderBuilder::new_with_metadata(f, meta).with_batch_size(1024);
        let mask = ProjectionMask::columns(b.parquet_schema(), [column]);
        let mut first = 0usize;
        for batch in b.with_projection(mask).build().map_err(parquet)? {
            let batch = batch.map_err(|source| ReadError::Arrow { path: path.clone(), source })?;
            let col = batch.column(0).as_string::<i32>();
            for (i, v) in col.iter().enumerate() {
                sink(&path, first + i, v)?;
            }
            first += col.len();
        }
    }
    Ok(())
}

/// The distinct video ids of a dataset, from its `video_id` column alone (memory: the ids and one
/// column batch).
pub fn video_ids(dir: &Path) -> Result<std::collections::BTreeSet<String>, ReadError> {
    let mut ids = std::collections::BTreeSet::new();
    for_each_value(dir, "video_id", &mut |path, row, v| {
        let Some(v) = v.filter(|v| !ids.contains(*v)) else { return Ok(()) };
        crate::util::ids::check("video_id", v).map_err(|e| ReadError::Invalid {
            path: path.to_path_buf(),
            message: format!("row {row}: {e}; this row breaks egohafl's schema (was the shard edited?): build it again"),
        })?;
        ids.insert(v.to_owned());
        Ok(())
    })?;
    Ok(ids)
}

/// The `n` uids of a dataset nearest `uid` (edit distance, then name order), from its `uid` column
/// alone (memory: `n` uids and one column batch): what a message suggests for an unknown uid.
pub fn nearest_uids(dir: &Path, uid: &str, n: usize) -> Result<Vec<String>, ReadError> {
    let mut best: Vec<(usize, String)> = Vec::new();
    for_each_value(dir, "uid", &mut |_, _, u| {
        let Some(u) = u else { return Ok(()) };
        let d = edit_distance(uid.as_bytes(), u.as_bytes());
        if best.len() < n || best.last().is_some_and(|(bd, bu)| (d, u) < (*bd, bu.as_str())) {
            let at = best.partition_point(|(bd, bu)| (*bd, bu.as_str()) < (d, u));
            best.insert(at, (d, u.to_owned()));
            best.truncate(n);
        }
        Ok(())
    })?;
    Ok(best.into_iter().map(|(_, u)| u).collect())
}

/// Levenshtein distance between two byte strings.
fn edit_distance(a: &[u8], b: &[u8]) -> usize {
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    let mut cur = vec![0; b.len() + 1];
    for (i, &x) in a.iter().enumerate() {
        cur[0] = i + 1;
        for (j, &y) in b.iter().enumerate() {
            cur[j + 1] = (prev[j] + usize::from(x != y)).min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[b.len()]
}

/// Finds one clip by uid without reading the dataset: per shard, only the row groups whose `uid`
/// statistics can hold it are looked at, their `uid` column first, then the one row (through the page
/// index where the shard has one). Memory: one row group's uids and the row's pages.
pub fn find_clip(dir: &Path, uid: &str) -> Result<Option<ReadClip>, ReadError> {
    for path in shard_paths(dir)? {
        if let Some(c) = find_in_shard(&path, uid)? {
            return Ok(Some(c));
        }
    }
    Ok(None)
}

/// Whether a row group's `uid` statistics allow `uid` in it (no statistics: they do; a null uid, which
/// egohafl never writes, makes it a row group to look at, so the broken row is reported).
fn may_hold(rg: &parquet::file::metadata::RowGroupMetaData, col: usize, uid: &[u8]) -> bool {
    let Some(s) = rg.column(col).statistics() else { return true };
    if s.null_count_opt().is_none_or(|n| n > 0) {
        return true;
    }
    let below = s.min_bytes_opt().is_some_and(|min| uid < min);
    let above = s.max_bytes_opt().is_some_and(|max| uid > max);
    !(below || above)
}

fn find_in_shard(path: &Path, uid: &str) -> Result<Option<ReadClip>, ReadError> {
    use arrow::array::AsArray;
    use parquet::arrow::arrow_reader::{RowSelection, RowSelector};
    use parquet::arrow::ProjectionMask;
    let parquet = |source| ReadError::Parquet { path: path.to_path_buf(), source };
    let io = |source| ReadError::Io { path: path.to_path_buf(), source };
    let arrow_err = |source| ReadError::Arrow { path: path.to_path_buf(), source };
    let (file, meta) = open_shard(path, true)?;
    let pq = meta.metadata().file_metadata().schema_descr_ptr();
    let Some(col) = pq.columns().iter().position(|c| c.path().string() == "uid") else { return Ok(None) };
    for rg in 0..meta.metadata().num_row_groups() {
        if !may_hold(meta.metadata().row_group(rg), col, uid.as_bytes()) {
            continue;
        }
        let mut at = None;
        let mut seen = 0usize;
        let uids = ParquetRecordBatchReaderBuilder::new_with_metadata(file.try_clone().map_err(io)?, meta.clone())
            .with_row_groups(vec![rg])
            .with_projection(ProjectionMask::leaves(&pq, [col]))
            .with_batch_size(1024);
        for b in uids.build().map_err(parquet)? {
            let b = b.map_err(arrow_err)?;
            let uids = b.column(0).as_string::<i32>();
            if let Some(i) = (0..uids.len()).find(|&i| uids.is_null(i)) {
                return Err(ReadError::Invalid {
                    path: path.to_path_buf(),
                    message: format!(
                        "row {} of row group {rg}: `uid` is null; this row breaks egohafl's schema (was the shard edited?): build it again",
                        seen + i
                    ),
                });
            }
            if let Some(i) = (0..uids.len()).find(|&i| uids.value(i) == uid) {
                at = Some(seen + i);
                break;
            }
            seen += b.num_rows();
        }
        let Some(i) = at else { continue };
        let selection = RowSelection::from(vec![RowSelector::skip(i), RowSelector::select(1)]);
        let mut one = caps::Guarded::open(path, &file, &meta, Some(vec![rg]), Some(selection))?;
        if let Some(b) = one.next_batch(&mut caps::Guarded::rules_of_shard(path, &file, &meta)?) {
            let b = b?;
            let cols = Columns::new(&b, path)?;
            let row = cols.row(0).map_err(|m| ReadError::Invalid {
                path: path.to_path_buf(),
                message: format!("clip `{uid}`: {m}; this row breaks egohafl's schema (was the shard edited?): build it again"),
            })?;
            return Ok(Some(ReadClip { split: split_of(path), row }));
        }
    }
    Ok(None)
}

/// Reads every row of every shard and keeps none (memory: one batch): the check `upload` runs before
/// it sends anything. Returns the rows read, by split.
pub fn check_dataset(dir: &Path) -> Result<std::collections::BTreeMap<String, u64>, ReadError> {
    let mut rows = std::collections::BTreeMap::new();
    let mut rules = caps::Rules::default();
    for path in shard_paths(dir)? {
        read_shard(&path, &mut rules, &mut |c| *rows.entry(c.split).or_insert(0) += 1)?;
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::schema::Rejection;
    use arrow::array::{ArrayRef, AsArray, ListArray, RecordBatch, StringArray, StructArray};

    #[test]
    fn edit_distance_counts_single_byte_edits() {
        assert_eq!(edit_distance(b"pexels_3.0", b"pexels_3.0"), 0);
        assert_eq!(edit_distance(b"pexels_3.0", b"pexels_6.0"), 1);
        assert_eq!(edit_distance(b"abc", b""), 3);
        assert_eq!(edit_distance(b"kitten", b"sitting"), 3);
    }
    use crate::dataset::schema::tests::sample_row;
    use crate::dataset::shard::{write_shard, writer_properties};

    /// Rows that use every field of the schema, null and not: a hand with HaMeR's 3D, one with its 3D
    /// rejected, a clip without K; times that float32 holds exactly (the release's type).
    fn rows() -> Vec<ClipRow> {
        let mut a = sample_row("a", 2);
        a.intrinsics_source = "egovid".into();
        a.intrinsics_cost = Some(0.25);
        let h = &mut a.frames[3].hands[0];
        h.is_right = false;
        h.camera_t = Some([0.1, -0.2, 0.45]);
        h.mano = Some(((0..9).map(|i| i as f32).collect(), (0..135).map(|i| i as f32 / 7.0).collect(), vec![0.5; 10]));
        h.keypoints_3d = Some((0..63).map(|i| i as f32 * 1e-3).collect());
        h.reprojection_error = Some(1.5);
        h.keypoints_2d[20] = [3.0, 4.0];
        a.frames[3].hands[1].rejection = Some(Rejection::DepthWindow);
        let mut b = sample_row("b", 0);
        b.k = None;
        b.start_second = 12.5;
        b.end_second = 15.25;
        b.sentences = vec!["one".into()];
        vec![a, b]
    }

    fn write(dir: &Path, rows: &[ClipRow]) {
        let data = dir.join("data");
        std::fs::create_dir_all(&data).unwrap();
        let props = writer_properties(&Default::default()).unwrap();
        write_shard(&data, "train-00000-of-00001.parquet", rows, &props).unwrap();
    }

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("egohafl-read-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn one_clip_is_found_by_uid_in_its_row_group() {
        let dir = scratch("find");
        let data = dir.join("data");
        std::fs::create_dir_all(&data).unwrap();
        let mut rows: Vec<ClipRow> = (0..50).map(|i| sample_row(&format!("u{i:03}"), i % 3)).collect();
        rows[37].caption = "the one".into();
        let cfg = crate::config::WriteConfig { max_row_group_rows: 8, ..Default::default() };
        let props = writer_properties(&cfg).unwrap();
        write_shard(&data, "test-00000-of-00001.parquet", &rows, &props).unwrap();
        let f = std::fs::File::open(data.join("test-00000-of-00001.parquet")).unwrap();
        assert_eq!(ParquetRecordBatchReaderBuilder::try_new(f).unwrap().metadata().num_row_groups(), 7);
        let c = find_clip(&dir, "u037").unwrap().expect("found");
        assert_eq!((c.split.as_str(), &c.row), ("test", &rows[37]));
        assert_eq!(find_clip(&dir, "u000").unwrap().unwrap().row, rows[0]);
        assert!(find_clip(&dir, "u0375").unwrap().is_none());
        assert!(find_clip(&dir, "zzz").unwrap().is_none());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_reader_gives_back_every_field_the_writer_wrote() {
        let dir = scratch("roundtrip");
        let want = rows();
        write(&dir, &want);
        let got = read_dataset(&dir).unwrap();
        assert_eq!(got.iter().map(|c| c.split.as_str()).collect::<Vec<_>>(), ["train", "train"]);
        let got: Vec<ClipRow> = got.into_iter().map(|c| c.row).collect();
        assert_eq!(got, want);
        assert_eq!(check_dataset(&dir).unwrap(), [("train".to_owned(), 2)].into());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn with_child(s: &StructArray, name: &str, new: ArrayRef) -> StructArray {
        let (fields, mut cols, nulls) = s.clone().into_parts();
        cols[fields.iter().position(|f| f.name() == name).unwrap()] = new;
        StructArray::new(fields, cols, nulls)
    }

    fn with_values(l: &ListArray, values: StructArray) -> ArrayRef {
        let (field, offsets, _, nulls) = l.clone().into_parts();
        std::sync::Arc::new(ListArray::new(field, offsets, std::sync::Arc::new(values), nulls))
    }

    /// Rows past a cap that the footer lets through (the row group's other rows leave room): each
    /// refused as its batch is counted or decoded, naming the row, its uid and the field.
    #[test]
    fn a_row_past_a_cap_is_refused_by_row_and_field() {
        use crate::dataset::read::caps::{HANDS_PER_FRAME_MAX, TEXT_MAX};
        let case = |name: &str, edit: &dyn Fn(&mut ClipRow)| -> String {
            let dir = scratch(name);
            let mut rows: Vec<ClipRow> = (0..40).map(|i| sample_row(&format!("u{i:02}"), 1)).collect();
            edit(&mut rows[37]);
            write(&dir, &rows);
            let e = read_dataset(&dir).unwrap_err().to_string();
            assert!(find_clip(&dir, "u37").is_err(), "{name}: find_clip reads the row through the same caps");
            std::fs::remove_dir_all(&dir).unwrap();
            e
        };
        let e = case("frames", &|r| r.frames.push(r.frames[0].clone()));
        assert!(e.contains("row 37 (uid `u37`): `annotation` holds 17 frames where the dataset's clips hold 16"), "{e}");
        let e = case("hands", &|r| r.frames[5].hands = vec![r.frames[5].hands[0].clone(); HANDS_PER_FRAME_MAX + 1]);
        assert!(e.contains("row 37 (uid `u37`): frame 5 of `annotation` holds 17 hands; a frame holds at most 16"), "{e}");
        let e = case("caption", &|r| r.caption = "x".repeat(TEXT_MAX + 1));
        assert!(e.contains("row 37 (uid `u37`): `caption` is 16385 bytes; at most 16384"), "{e}");
        let e = case("sentences", &|r| r.sentences = vec!["y".into(); 300]);
        assert!(e.contains("row 37 (uid `u37`): `sentences`: the caption holds 300 sentences; at most 256"), "{e}");
        // Within the caps, the same rows read.
        let dir = scratch("caps-ok");
        let rows: Vec<ClipRow> = (0..40).map(|i| sample_row(&format!("u{i:02}"), HANDS_PER_FRAME_MAX)).collect();
        write(&dir, &rows);
        assert_eq!(read_dataset(&dir).unwrap().len(), 40);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_rejection_egohafl_never_writes_is_refused_by_name() {
        // egohafl's schema and rows, with one `rejection` renamed: a value the writer never writes.
        let b = crate::dataset::schema::to_batch(&rows()).unwrap();
        let ann = b.column_by_name("annotation").unwrap().as_list::<i32>();
        let frames = ann.values().as_struct();
        let hands = frames.column_by_name("hands").unwrap().as_list::<i32>();
        let hs = hands.values().as_struct();
        let renamed: StringArray =
            hs.column_by_name("rejection").unwrap().as_string::<i32>().iter().map(|r| r.map(|r| r.replace("window", "wind0w"))).collect();
        let hs = with_child(hs, "rejection", std::sync::Arc::new(renamed));
        let frames = with_child(frames, "hands", with_values(hands, hs));
        let mut cols = b.columns().to_vec();
        cols[b.schema().index_of("annotation").unwrap()] = with_values(ann, frames);
        let b = RecordBatch::try_new(b.schema(), cols).unwrap();
        let dir = scratch("rejection");
        std::fs::create_dir_all(dir.join("data")).unwrap();
        let f = std::fs::File::create(dir.join("data/train-00000-of-00001.parquet")).unwrap();
        let mut w = parquet::arrow::ArrowWriter::try_new(f, b.schema(), None).unwrap();
        w.write(&b).unwrap();
        w.close().unwrap();
        let e = read_dataset(&dir).unwrap_err().to_string();
        assert!(e.contains("row 0 (uid `a`)") && e.contains("`rejection` of hand 1 on frame 3 is `depth_wind0w`"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
