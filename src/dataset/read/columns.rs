//! columns: one record batch's columns, typed, and each row decoded from them into the writer's row
//! types. A value the Parquet schema allows but egohafl never writes (a null where a value always is,
//! a null inside a fixed-size array, half a K, an unknown `rejection`, an id that is not a plain name)
//! is a [`Bad`] naming the field, the frame and the hand; the caller adds the shard, row and uid.

use super::ReadError;
use crate::dataset::schema::Rejection;
use crate::dataset::schema::{ClipRow, FrameRow, HandRow};
use arrow::array::{
    Array, ArrayRef, AsArray, FixedSizeListArray, Float32Array, Float64Array, Int32Array, ListArray, RecordBatch, StringArray, StructArray,
};
use arrow::datatypes::{DataType, Float32Type, Float64Type, Int32Type, Int64Type};
use std::path::Path;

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

/// A nullable float32 at `i`.
fn opt_f32(a: &Float32Array, i: usize) -> Option<f32> {
    a.is_valid(i).then(|| a.value(i))
}

/// The fixed-size array `v` as `N` values (the schema check fixed its length).
fn array<const N: usize>(v: &[f32]) -> [f32; N] {
    std::array::from_fn(|i| v[i])
}

/// The columns of a hands struct array.
struct HandColumns<'a> {
    right: &'a arrow::array::BooleanArray,
    score: &'a Float32Array,
    handedness: &'a Float32Array,
    center: &'a FixedSizeListArray,
    size: &'a Float32Array,
    k2: &'a FixedSizeListArray,
    cam: &'a FixedSizeListArray,
    mano: &'a StructArray,
    mano_parts: [&'a FixedSizeListArray; 3],
    k3: &'a FixedSizeListArray,
    reprojection: &'a Float32Array,
    rejection: &'a StringArray,
}

impl<'a> HandColumns<'a> {
    fn new(h: &'a StructArray) -> Result<Self, Bad> {
        let mano = child(h, "mano_params")?.as_struct();
        Ok(Self {
            right: child(h, "is_right")?.as_boolean(),
            score: child(h, "score")?.as_primitive::<Float32Type>(),
            handedness: child(h, "handedness")?.as_primitive::<Float32Type>(),
            center: child(h, "box_center")?.as_fixed_size_list(),
            size: child(h, "box_size")?.as_primitive::<Float32Type>(),
            k2: child(h, "keypoints_2d")?.as_fixed_size_list(),
            cam: child(h, "camera_t")?.as_fixed_size_list(),
            mano,
            mano_parts: [
                child(mano, "global_orient")?.as_fixed_size_list(),
                child(mano, "hand_pose")?.as_fixed_size_list(),
                child(mano, "betas")?.as_fixed_size_list(),
            ],
            k3: child(h, "keypoints_3d")?.as_fixed_size_list(),
            reprojection: child(h, "reprojection_error")?.as_primitive::<Float32Type>(),
            rejection: child(h, "rejection")?.as_string::<i32>(),
        })
    }

    /// Hand `j` (on frame `frame`, for the messages).
    fn hand(&self, j: usize, frame: usize) -> Result<HandRow, Bad> {
        let at = |f: &'static str| move || format!("`{f}` of hand {j} on frame {frame}");
        for (a, n) in
            [(self.right as &dyn Array, "is_right"), (self.score, "score"), (self.handedness, "handedness"), (self.size, "box_size")]
        {
            present(a, j, &at(n))?;
        }
        let mano = match self.mano.is_valid(j) {
            false => None,
            true => {
                let [go, hp, be] = self.mano_parts;
                Some((
                    required(go, j, &at("mano_params.global_orient"))?,
                    required(hp, j, &at("mano_params.hand_pose"))?,
                    required(be, j, &at("mano_params.betas"))?,
                ))
            }
        };
        let rejection = match self.rejection.is_valid(j) {
            false => None,
            true => {
                let r = self.rejection.value(j);
                Some(Rejection::parse(r).ok_or_else(|| format!("{} is `{r}`, not a reason egohafl writes", at("rejection")()))?)
            }
        };
        let k2 = required(self.k2, j, &at("keypoints_2d"))?;
        Ok(HandRow {
            is_right: self.right.value(j),
            score: self.score.value(j),
            handedness: self.handedness.value(j),
            box_center: array(&required(self.center, j, &at("box_center"))?),
            box_size: self.size.value(j),
            keypoints_2d: std::array::from_fn(|p| [k2[2 * p], k2[2 * p + 1]]),
            camera_t: floats(self.cam, j, &at("camera_t"))?.map(|v| array(&v)),
            mano,
            keypoints_3d: floats(self.k3, j, &at("keypoints_3d"))?,
            reprojection_error: opt_f32(self.reprojection, j),
            rejection,
        })
    }
}

/// The hands of frame `frame` of a row.
fn hands(h: &StructArray, frame: usize) -> Result<Vec<HandRow>, Bad> {
    let cols = HandColumns::new(h)?;
    (0..h.len())
        .map(|j| {
            present(h, j, &|| format!("hand {j} on frame {frame}"))?;
            cols.hand(j, frame)
        })
        .collect()
}

/// The annotated frames of one row.
fn frames(ann: &ListArray, i: usize) -> Result<Vec<FrameRow>, Bad> {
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
            Ok(FrameRow { frame_index: fi.value(j), timestamp: ts.value(j), hands: hands(hl.value(j).as_struct(), j)? })
        })
        .collect()
}

/// One batch's columns, typed (the schema was checked before).
pub(super) struct Columns {
    pub(super) uid: StringArray,
    video_id: StringArray,
    caption: StringArray,
    intrinsics_source: StringArray,
    /// `start_second, end_second, clip_start, clip_end`, as float64.
    times: [Float64Array; 4],
    sentences: ListArray,
    k: [Float32Array; 4],
    intrinsics_cost: Float32Array,
    size: [Int32Array; 2],
    annotation: ListArray,
}

impl Columns {
    /// The columns of one batch of the shard at `path` (its schema already checked).
    pub(super) fn new(b: &RecordBatch, path: &Path) -> Result<Columns, ReadError> {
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
            intrinsics_source: s("intrinsics_source")?,
            times: [d("start_second")?, d("end_second")?, d("clip_start")?, d("clip_end")?],
            sentences: col("sentences")?.as_list::<i32>().clone(),
            k: [f("fx")?, f("fy")?, f("cx")?, f("cy")?],
            intrinsics_cost: f("intrinsics_cost")?,
            size: [i("vid_w")?, i("vid_h")?],
            annotation: col("annotation")?.as_list::<i32>().clone(),
        })
    }

    pub(super) fn row(&self, i: usize) -> Result<ClipRow, Bad> {
        let named = |n: &'static str| move || format!("`{n}`");
        let strings =
            [(&self.uid, "uid"), (&self.video_id, "video_id"), (&self.caption, "caption"), (&self.intrinsics_source, "intrinsics_source")];
        for (a, n) in strings {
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
        let texts: Vec<&str> = sentences.as_string::<i32>().iter().map(Option::unwrap_or_default).collect();
        super::caps::check_text(self.caption.value(i), &texts, self.intrinsics_source.value(i))?;
        let k = match self.k.iter().filter(|a| a.is_valid(i)).count() {
            0 => None,
            4 => Some(self.k.each_ref().map(|a| a.value(i))),
            _ => return Err("`fx, fy, cx, cy` are partly null (a K is all four or none)".into()),
        };
        // Ids name files downstream (an export's videos): an edited row cannot smuggle a path in.
        crate::util::ids::check("video_id", self.video_id.value(i)).map_err(|e| e.to_string())?;
        crate::util::ids::check("uid", self.uid.value(i)).map_err(|e| e.to_string())?;
        let t = self.times.each_ref().map(|a| a.value(i));
        if let Some(x) = t.iter().find(|x| !x.is_finite()) {
            return Err(format!("a time of the clip (`start_second`, `end_second`, `clip_start`, `clip_end`) is {x}"));
        }
        Ok(ClipRow {
            uid: self.uid.value(i).to_owned(),
            video_id: self.video_id.value(i).to_owned(),
            start_second: t[0],
            end_second: t[1],
            clip_start: t[2],
            clip_end: t[3],
            caption: self.caption.value(i).to_owned(),
            sentences: texts.iter().map(|s| (*s).to_owned()).collect(),
            k,
            vid_w: self.size[0].value(i),
            vid_h: self.size[1].value(i),
            intrinsics_source: self.intrinsics_source.value(i).to_owned(),
            intrinsics_cost: opt_f32(&self.intrinsics_cost, i),
            frames: frames(&self.annotation, i)?,
        })
    }
}
