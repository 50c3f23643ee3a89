//! Reading a built dataset back (for export, preview and compare): every row of every shard, with the
//! fields downstream formats need, through arrow-rs. Shards without egohafl's schema are refused, and so
//! is a row whose data breaks it where the Parquet schema cannot say so (a null where egohafl always
//! writes a value, a null inside a fixed-size array, half a K): the error names the shard, the row, its
//! uid and the field, so a shard edited or rewritten by another tool gives a clear error, never a panic.
//! `start_second`/`end_second` are read as float32 (the release's type) or float64 (shards written before the release types).

use arrow::array::{
    Array, ArrayRef, AsArray, FixedSizeListArray, Float32Array, Float64Array, Int32Array, ListArray, RecordBatch, StringArray, StructArray,
};
use arrow::datatypes::{DataType, Float32Type, Float64Type, Int32Type, Int64Type};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("cannot read dataset shard {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("cannot read dataset shard {path}: {source}")]
    Parquet { path: PathBuf, source: parquet::errors::ParquetError },
    #[error("cannot read dataset shard {path}: {source}")]
    Arrow { path: PathBuf, source: arrow::error::ArrowError },
    /// The shard reads, but breaks egohafl's schema.
    #[error("cannot read dataset shard {path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

#[derive(Debug, Clone)]
pub struct ReadHand {
    pub is_right: bool,
    pub box_center: [f32; 2],
    pub box_size: f32,
    pub camera_t: Option<[f32; 3]>,
    /// `(global_orient 9, hand_pose 135, betas 10)`.
    pub mano: Option<(Vec<f32>, Vec<f32>, Vec<f32>)>,
    pub keypoints_3d: Option<Vec<f32>>,
    /// 21 x (x, y) in annotation-frame pixels.
    pub keypoints_2d: Vec<f32>,
}

/// One annotated frame.
#[derive(Debug, Clone)]
pub struct ReadFrame {
    pub frame_index: i64,
    pub timestamp: f64,
    pub hands: Vec<ReadHand>,
}

#[derive(Debug, Clone)]
pub struct ReadClip {
    pub split: String,
    pub uid: String,
    pub video_id: String,
    pub start_second: f64,
    pub end_second: f64,
    /// The annotated window.
    pub clip_start: f64,
    pub clip_end: f64,
    pub caption: String,
    pub sentences: Vec<String>,
    /// `fx, fy, cx, cy` in pixels of the annotation frame.
    pub k: Option<[f32; 4]>,
    pub vid_w: i32,
    pub vid_h: i32,
    pub frames: Vec<ReadFrame>,
}

/// What is wrong with one row, as the message's tail ("`box_center` of hand 1 on frame 3 is null").
type Bad = String;

fn child<'a>(s: &'a StructArray, name: &str) -> Result<&'a ArrayRef, Bad> {
    s.column_by_name(name).ok_or_else(|| format!("has no field `{name}`"))
}

fn present(a: &dyn Array, i: usize, what: &dyn Fn() -> String) -> Result<(), Bad> {
    if a.is_null(i) {
        return Err(format!("{} is null", what()));
    }
    Ok(())
}

/// A fixed-size float array at `i`: `None` when the slot is null; an error when it holds a null.
fn floats(a: &FixedSizeListArray, i: usize, what: &dyn Fn() -> String) -> Result<Option<Vec<f32>>, Bad> {
    if a.is_null(i) {
        return Ok(None);
    }
    let v = a.value(i);
    if v.null_count() > 0 {
        return Err(format!("{} holds a null value", what()));
    }
    Ok(Some(v.as_primitive::<Float32Type>().values().to_vec()))
}

fn required(a: &FixedSizeListArray, i: usize, what: &dyn Fn() -> String) -> Result<Vec<f32>, Bad> {
    floats(a, i, what)?.ok_or_else(|| format!("{} is null", what()))
}

/// The hands of frame `frame` of a row.
fn hands(h: &StructArray, frame: usize) -> Result<Vec<ReadHand>, Bad> {
    let right = child(h, "is_right")?.as_boolean();
    let center = child(h, "box_center")?.as_fixed_size_list();
    let size = child(h, "box_size")?.as_primitive::<Float32Type>();
    let cam = child(h, "camera_t")?.as_fixed_size_list();
    let k3 = child(h, "keypoints_3d")?.as_fixed_size_list();
    let k2 = child(h, "keypoints_2d")?.as_fixed_size_list();
    let mano = child(h, "mano_params")?.as_struct();
    let (go, hp, be) = (
        child(mano, "global_orient")?.as_fixed_size_list(),
        child(mano, "hand_pose")?.as_fixed_size_list(),
        child(mano, "betas")?.as_fixed_size_list(),
    );
    (0..h.len())
        .map(|j| {
            let at = |f: &'static str| move || format!("`{f}` of hand {j} on frame {frame}");
            present(h, j, &|| format!("hand {j} on frame {frame}"))?;
            present(right, j, &at("is_right"))?;
            present(size, j, &at("box_size"))?;
            let c = required(center, j, &at("box_center"))?;
            let mano = match mano.is_valid(j) {
                false => None,
                true => Some((
                    required(go, j, &at("mano_params.global_orient"))?,
                    required(hp, j, &at("mano_params.hand_pose"))?,
                    required(be, j, &at("mano_params.betas"))?,
                )),
            };
            Ok(ReadHand {
                is_right: right.value(j),
                box_center: [c[0], c[1]],
                box_size: size.value(j),
                camera_t: floats(cam, j, &at("camera_t"))?.map(|v| [v[0], v[1], v[2]]),
                mano,
                keypoints_3d: floats(k3, j, &at("keypoints_3d"))?,
                keypoints_2d: required(k2, j, &at("keypoints_2d"))?,
            })
        })
        .collect()
}

/// The annotated frames of one row.
fn frames(ann: &ListArray, i: usize) -> Result<Vec<ReadFrame>, Bad> {
    let fr = ann.value(i);
    let fr = fr.as_struct();
    let hl = child(fr, "hands")?.as_list::<i32>();
    let fi = child(fr, "frame_index")?.as_primitive::<Int64Type>();
    let ts = child(fr, "timestamp")?.as_primitive::<Float64Type>();
    (0..fr.len())
        .map(|j| {
            let at = |f: &'static str| move || format!("`{f}` of frame {j}");
            present(fr, j, &|| format!("frame {j}"))?;
            present(fi, j, &at("frame_index"))?;
            present(ts, j, &at("timestamp"))?;
            present(hl, j, &at("hands"))?;
            if !ts.value(j).is_finite() {
                return Err(format!("`timestamp` of frame {j} is {}", ts.value(j)));
            }
            Ok(ReadFrame { frame_index: fi.value(j), timestamp: ts.value(j), hands: hands(hl.value(j).as_struct(), j)? })
        })
        .collect()
}

/// One batch's columns, typed (the schema was checked before).
struct Columns {
    uid: StringArray,
    video_id: StringArray,
    caption: StringArray,
    /// `start_second, end_second, clip_start, clip_end`, as float64.
    times: [Float64Array; 4],
    sentences: ListArray,
    k: [Float32Array; 4],
    size: [Int32Array; 2],
    annotation: ListArray,
}

impl Columns {
    /// The columns of one batch of the shard at `path` (its schema already checked).
    fn new(b: &RecordBatch, path: &Path) -> Result<Columns, ReadError> {
        let col = |n: &str| {
            b.column_by_name(n).ok_or_else(|| ReadError::Invalid { path: path.to_path_buf(), message: format!("no column `{n}`") })
        };
        let s = |n: &str| col(n).map(|c| c.as_string::<i32>().clone());
        let d = |n: &str| -> Result<Float64Array, ReadError> {
            let c = arrow::compute::cast(col(n)?, &DataType::Float64)
                .map_err(|source| ReadError::Arrow { path: path.to_path_buf(), source })?;
            Ok(c.as_primitive::<Float64Type>().clone())
        };
        let f = |n: &str| col(n).map(|c| c.as_primitive::<Float32Type>().clone());
        let i = |n: &str| col(n).map(|c| c.as_primitive::<Int32Type>().clone());
        Ok(Columns {
            uid: s("uid")?,
            video_id: s("video_id")?,
            caption: s("caption")?,
            times: [d("start_second")?, d("end_second")?, d("clip_start")?, d("clip_end")?],
            sentences: col("sentences")?.as_list::<i32>().clone(),
            k: [f("fx")?, f("fy")?, f("cx")?, f("cy")?],
            size: [i("vid_w")?, i("vid_h")?],
            annotation: col("annotation")?.as_list::<i32>().clone(),
        })
    }

    fn clip(&self, i: usize, split: &str) -> Result<ReadClip, Bad> {
        let named = |n: &'static str| move || format!("`{n}`");
        for (a, n) in [(&self.uid as &dyn Array, "uid"), (&self.video_id, "video_id"), (&self.caption, "caption")] {
            present(a, i, &named(n))?;
        }
        for (a, n) in self.times.iter().zip(["start_second", "end_second", "clip_start", "clip_end"]) {
            present(a, i, &named(n))?;
        }
        for (a, n) in self.size.iter().zip(["vid_w", "vid_h"]) {
            present(a, i, &named(n))?;
        }
        present(&self.sentences, i, &named("sentences"))?;
        present(&self.annotation, i, &named("annotation"))?;
        let sentences = self.sentences.value(i);
        if sentences.null_count() > 0 {
            return Err("`sentences` holds a null".into());
        }
        let k = match self.k.iter().filter(|a| a.is_valid(i)).count() {
            0 => None,
            4 => Some(self.k.each_ref().map(|a| a.value(i))),
            _ => return Err("`fx, fy, cx, cy` are partly null (a K is all four or none)".into()),
        };
        let t = self.times.each_ref().map(|a| a.value(i));
        if let Some(x) = t.iter().find(|x| !x.is_finite()) {
            return Err(format!("a time of the clip (`start_second`, `end_second`, `clip_start`, `clip_end`) is {x}"));
        }
        Ok(ReadClip {
            split: split.to_owned(),
            uid: self.uid.value(i).to_owned(),
            video_id: self.video_id.value(i).to_owned(),
            start_second: t[0],
            end_second: t[1],
            clip_start: t[2],
            clip_end: t[3],
            caption: self.caption.value(i).to_owned(),
            sentences: sentences.as_string::<i32>().iter().map(|s| s.unwrap_or_default().to_owned()).collect(),
            k,
            vid_w: self.size[0].value(i),
            vid_h: self.size[1].value(i),
            frames: frames(&self.annotation, i)?,
        })
    }
}

/// The split a shard's name gives (`train-00000.parquet` -> `train`).
fn split_of(path: &Path) -> String {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    name.split('-').next().unwrap_or("train").to_owned()
}

/// Reads one shard, handing each clip to `sink` as it is read.
fn read_shard(path: &Path, sink: &mut dyn FnMut(ReadClip)) -> Result<(), ReadError> {
    let bad = |m: String| ReadError::Invalid { path: path.to_path_buf(), message: m };
    let parquet = |source| ReadError::Parquet { path: path.to_path_buf(), source };
    let split = split_of(path);
    let f = std::fs::File::open(path).map_err(|source| ReadError::Io { path: path.to_path_buf(), source })?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(f).map_err(parquet)?;
    // Only shards with egohafl's schema are read (the column accesses below rely on it).
    crate::dataset::schema::check_schema(builder.schema()).map_err(bad)?;
    let mut row = 0;
    for batch in builder.build().map_err(parquet)? {
        let b = batch.map_err(|source| ReadError::Arrow { path: path.to_path_buf(), source })?;
        let cols = Columns::new(&b, path)?;
        for i in 0..b.num_rows() {
            let clip = cols.clip(i, &split).map_err(|m| {
                let uid = cols.uid.is_valid(i).then(|| format!(" (uid `{}`)", cols.uid.value(i))).unwrap_or_default();
                bad(format!("row {row}{uid}: {m}; this row breaks egohafl's schema (was the shard edited?): build it again"))
            })?;
            sink(clip);
            row += 1;
        }
    }
    Ok(())
}

/// The shards of a dataset folder (`data/*.parquet`, hidden temporaries aside), in name order.
fn shard_paths(dir: &Path) -> Result<Vec<PathBuf>, ReadError> {
    let data = dir.join("data");
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&data)
        .map_err(|source| ReadError::Io { path: data.clone(), source })?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "parquet") && !p.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.')))
        .collect();
    paths.sort();
    Ok(paths)
}

/// Every clip of a dataset folder, in shard-name order (the split from the shard's name).
pub fn read_dataset(dir: &Path) -> Result<Vec<ReadClip>, ReadError> {
    let mut out = Vec::new();
    for path in shard_paths(dir)? {
        read_shard(&path, &mut |c| out.push(c))?;
    }
    Ok(out)
}

/// Reads every row of every shard and keeps none (memory: one batch): the check `upload` runs before
/// it sends anything. Returns the rows read, by split.
pub fn check_dataset(dir: &Path) -> Result<std::collections::BTreeMap<String, u64>, ReadError> {
    let mut rows = std::collections::BTreeMap::new();
    for path in shard_paths(dir)? {
        read_shard(&path, &mut |c| *rows.entry(c.split).or_insert(0) += 1)?;
    }
    Ok(rows)
}
