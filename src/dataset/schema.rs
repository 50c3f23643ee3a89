//! The row schema (one row per clip) and its Arrow encoding. Fixed-size arrays are
//! `FixedSizeList<Float32>`; the 3D columns (`camera_t`, `mano_params`, `keypoints_3d`) are always
//! present, null where a mode does not fill them (`off`: all; `world-landmarks`: `mano_params`) and
//! where a hand's 3D is rejected. See `docs/format.md` for units and frames.

use arrow::array::{
    ArrayRef, BooleanArray, FixedSizeListArray, Float32Array, Float64Array, Int32Array, Int64Array, ListArray, RecordBatch, StringArray,
    StructArray,
};
use arrow::buffer::{NullBuffer, OffsetBuffer};
use arrow::datatypes::{DataType, Field, Fields, Schema, SchemaRef};
use std::sync::Arc;

/// Why a hand's 3D was rejected (its 2D is kept). The names are stable: they are written per hand
/// (`rejection`) and counted in the card.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Rejection {
    /// HaMeR mode, but the hand has no reconstruction (its crop was not run).
    NotReconstructed,
    /// The model's output holds NaN or an infinity.
    NonFinite,
    /// The solve found no finite placement.
    PlacementFailed,
    /// Every placement that fits puts a joint at or behind the camera.
    BehindCamera,
    /// Placed, but outside `[place] min_depth .. max_depth`.
    DepthWindow,
}

impl Rejection {
    pub const ALL: [Rejection; 5] =
        [Rejection::NotReconstructed, Rejection::NonFinite, Rejection::PlacementFailed, Rejection::BehindCamera, Rejection::DepthWindow];

    pub fn as_str(self) -> &'static str {
        match self {
            Rejection::NotReconstructed => "not_reconstructed",
            Rejection::NonFinite => "non_finite",
            Rejection::PlacementFailed => "placement_failed",
            Rejection::BehindCamera => "behind_camera",
            Rejection::DepthWindow => "depth_window",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|r| r.as_str() == s)
    }
}

/// One hand on one frame, as written.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HandRow {
    pub is_right: bool,
    pub score: f32,
    pub handedness: f32,
    pub box_center: [f32; 2],
    pub box_size: f32,
    pub keypoints_2d: [[f32; 2]; 21],
    pub camera_t: Option<[f32; 3]>,
    /// `(global_orient 9, hand_pose 135, betas 10)`.
    pub mano: Option<(Vec<f32>, Vec<f32>, Vec<f32>)>,
    pub keypoints_3d: Option<Vec<f32>>,
    /// Mean reprojection error (px) of the 3D joints placed at `camera_t`.
    pub reprojection_error: Option<f32>,
    /// Why this hand's 3D fields are null although 3D was asked for (`depth_window`, `non_finite`, ...);
    /// `None` when its 3D holds or no 3D was asked for. Its 2D fields are always kept.
    pub rejection: Option<Rejection>,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FrameRow {
    pub frame_index: i64,
    pub timestamp: f64,
    pub hands: Vec<HandRow>,
}

/// One clip: one output row.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ClipRow {
    pub uid: String,
    pub video_id: String,
    pub start_second: f64,
    pub end_second: f64,
    pub clip_start: f64,
    pub clip_end: f64,
    pub caption: String,
    pub sentences: Vec<String>,
    pub k: Option<[f32; 4]>,
    pub vid_w: i32,
    pub vid_h: i32,
    pub intrinsics_source: String,
    /// The EgoVid clip's pose-fit cost (`cost.txt`) when its K was used and the poses tree has one.
    pub intrinsics_cost: Option<f32>,
    pub frames: Vec<FrameRow>,
}

fn fsl_type(n: i32) -> DataType {
    DataType::FixedSizeList(Arc::new(Field::new("item", DataType::Float32, true)), n)
}

fn mano_fields() -> Fields {
    Fields::from(vec![
        Field::new("global_orient", fsl_type(9), true),
        Field::new("hand_pose", fsl_type(135), true),
        Field::new("betas", fsl_type(10), true),
    ])
}

fn hand_fields() -> Fields {
    Fields::from(vec![
        Field::new("is_right", DataType::Boolean, false),
        Field::new("score", DataType::Float32, false),
        Field::new("handedness", DataType::Float32, false),
        Field::new("box_center", fsl_type(2), false),
        Field::new("box_size", DataType::Float32, false),
        Field::new("keypoints_2d", fsl_type(42), false),
        Field::new("camera_t", fsl_type(3), true),
        Field::new("mano_params", DataType::Struct(mano_fields()), true),
        Field::new("keypoints_3d", fsl_type(63), true),
        Field::new("reprojection_error", DataType::Float32, true),
        Field::new("rejection", DataType::Utf8, true),
    ])
}

fn frame_fields() -> Fields {
    Fields::from(vec![
        Field::new("frame_index", DataType::Int64, false),
        Field::new("timestamp", DataType::Float64, false),
        Field::new("hands", DataType::List(Arc::new(Field::new("item", DataType::Struct(hand_fields()), true))), false),
    ])
}

/// The output schema.
pub fn schema() -> SchemaRef {
    let f32n = |n: &str| Field::new(n, DataType::Float32, true);
    Arc::new(Schema::new(vec![
        Field::new("uid", DataType::Utf8, false),
        Field::new("video_id", DataType::Utf8, false),
        // float32 as in the EgoHaFL release (`datasets.concatenate_datasets` needs equal types); the exact
        // window is `clip_start`/`clip_end`.
        Field::new("start_second", DataType::Float32, false),
        Field::new("end_second", DataType::Float32, false),
        Field::new("clip_start", DataType::Float64, false),
        Field::new("clip_end", DataType::Float64, false),
        Field::new("caption", DataType::Utf8, false),
        Field::new("sentences", DataType::List(Arc::new(Field::new("item", DataType::Utf8, true))), false),
        f32n("fx"),
        f32n("fy"),
        f32n("cx"),
        f32n("cy"),
        Field::new("vid_w", DataType::Int32, false),
        Field::new("vid_h", DataType::Int32, false),
        Field::new("intrinsics_source", DataType::Utf8, false),
        f32n("intrinsics_cost"),
        Field::new("annotation", DataType::List(Arc::new(Field::new("item", DataType::Struct(frame_fields()), true))), false),
    ]))
}

/// Type equality up to field nullability and metadata (which readers and writers may add or drop).
fn same_type(a: &DataType, b: &DataType) -> bool {
    match (a, b) {
        (DataType::List(x), DataType::List(y)) | (DataType::LargeList(x), DataType::LargeList(y)) => {
            same_type(x.data_type(), y.data_type())
        }
        (DataType::FixedSizeList(x, n), DataType::FixedSizeList(y, m)) => n == m && same_type(x.data_type(), y.data_type()),
        (DataType::Struct(x), DataType::Struct(y)) => {
            x.len() == y.len() && x.iter().zip(y.iter()).all(|(p, q)| p.name() == q.name() && same_type(p.data_type(), q.data_type()))
        }
        _ => a == b,
    }
}

/// Columns that older shards hold as float64 and that are read as such.
const LEGACY_FLOAT64: [&str; 2] = ["start_second", "end_second"];

/// Checks that a shard read back has egohafl's schema (names and types; nullability and metadata aside).
pub fn check_schema(found: &Schema) -> Result<(), String> {
    let want = schema();
    for f in want.fields() {
        match found.field_with_name(f.name()) {
            Ok(g) if same_type(g.data_type(), f.data_type()) => {}
            // Shards written before egohafl took the release types have the caption row's times as float64.
            Ok(g) if LEGACY_FLOAT64.contains(&f.name().as_str()) && g.data_type() == &DataType::Float64 => {}
            Ok(g) => {
                return Err(format!(
                    "column `{}` is {:?}, not egohafl's {:?}: not an egohafl shard of this version",
                    f.name(),
                    g.data_type(),
                    f.data_type()
                ))
            }
            Err(_) => return Err(format!("column `{}` is missing: not an egohafl dataset shard", f.name())),
        }
    }
    Ok(())
}

fn fsl(n: i32, values: Vec<f32>, valid: Option<Vec<bool>>) -> ArrayRef {
    let item = Arc::new(Field::new("item", DataType::Float32, true));
    Arc::new(FixedSizeListArray::new(item, n, Arc::new(Float32Array::from(values)), valid.map(NullBuffer::from)))
}

fn offsets(lens: impl Iterator<Item = usize>) -> OffsetBuffer<i32> {
    OffsetBuffer::from_lengths(lens)
}

/// A hand whose fixed-size fields have the wrong length: refused by the writer (a null written in their
/// place would read as "no 3D", hiding a bug upstream), naming the clip and the field.
fn wrong_length(uid: &str, field: &str, got: String, want: &str) -> arrow::error::ArrowError {
    arrow::error::ArrowError::InvalidArgumentError(format!(
        "clip {uid}: a hand's `{field}` holds {got} values, not {want}: the reconstruction that made it is malformed (a bug: please report it)"
    ))
}

fn hands_array(hands: &[(&str, &HandRow)]) -> Result<StructArray, arrow::error::ArrowError> {
    let n = hands.len();
    let mut center = Vec::with_capacity(n * 2);
    let mut kp = Vec::with_capacity(n * 42);
    let (mut cam, mut cam_ok) = (Vec::with_capacity(n * 3), Vec::with_capacity(n));
    let (mut go, mut hp, mut be, mut mano_ok) = (Vec::new(), Vec::new(), Vec::new(), Vec::with_capacity(n));
    let (mut k3, mut k3_ok) = (Vec::new(), Vec::with_capacity(n));
    for &(uid, h) in hands {
        center.extend_from_slice(&h.box_center);
        kp.extend(h.keypoints_2d.iter().flatten());
        cam.extend_from_slice(&h.camera_t.unwrap_or_default());
        cam_ok.push(h.camera_t.is_some());
        match &h.mano {
            Some((g, p, b)) if g.len() == 9 && p.len() == 135 && b.len() == 10 => {
                go.extend_from_slice(g);
                hp.extend_from_slice(p);
                be.extend_from_slice(b);
                mano_ok.push(true);
            }
            Some((g, p, b)) => return Err(wrong_length(uid, "mano_params", format!("{}/{}/{}", g.len(), p.len(), b.len()), "9/135/10")),
            None => {
                go.extend([0.0; 9]);
                hp.extend([0.0; 135]);
                be.extend([0.0; 10]);
                mano_ok.push(false);
            }
        }
        match &h.keypoints_3d {
            Some(k) if k.len() == 63 => {
                k3.extend_from_slice(k);
                k3_ok.push(true);
            }
            Some(k) => return Err(wrong_length(uid, "keypoints_3d", k.len().to_string(), "63 (21 joints x 3)")),
            None => {
                k3.extend([0.0; 63]);
                k3_ok.push(false);
            }
        }
    }
    let mano_null = NullBuffer::from(mano_ok.clone());
    let mano = StructArray::try_new(
        mano_fields(),
        vec![fsl(9, go, Some(mano_ok.clone())), fsl(135, hp, Some(mano_ok.clone())), fsl(10, be, Some(mano_ok))],
        Some(mano_null),
    )?;
    StructArray::try_new(
        hand_fields(),
        vec![
            Arc::new(BooleanArray::from(hands.iter().map(|h| h.1.is_right).collect::<Vec<_>>())),
            Arc::new(Float32Array::from(hands.iter().map(|h| h.1.score).collect::<Vec<_>>())),
            Arc::new(Float32Array::from(hands.iter().map(|h| h.1.handedness).collect::<Vec<_>>())),
            fsl(2, center, None),
            Arc::new(Float32Array::from(hands.iter().map(|h| h.1.box_size).collect::<Vec<_>>())),
            fsl(42, kp, None),
            fsl(3, cam, Some(cam_ok)),
            Arc::new(mano),
            fsl(63, k3, Some(k3_ok)),
            Arc::new(Float32Array::from(hands.iter().map(|h| h.1.reprojection_error).collect::<Vec<_>>())),
            Arc::new(StringArray::from(hands.iter().map(|h| h.1.rejection.map(Rejection::as_str)).collect::<Vec<_>>())),
        ],
        None,
    )
}

/// Encodes clips as one record batch of [`schema`].
pub fn to_batch(rows: &[ClipRow]) -> Result<RecordBatch, arrow::error::ArrowError> {
    let frames: Vec<&FrameRow> = rows.iter().flat_map(|r| r.frames.iter()).collect();
    let hands: Vec<(&str, &HandRow)> =
        rows.iter().flat_map(|r| r.frames.iter().flat_map(move |f| f.hands.iter().map(move |h| (r.uid.as_str(), h)))).collect();
    let hand_field = Arc::new(Field::new("item", DataType::Struct(hand_fields()), true));
    let hands_list = ListArray::try_new(hand_field, offsets(frames.iter().map(|f| f.hands.len())), Arc::new(hands_array(&hands)?), None)?;
    let frames_struct = StructArray::try_new(
        frame_fields(),
        vec![
            Arc::new(Int64Array::from(frames.iter().map(|f| f.frame_index).collect::<Vec<_>>())),
            Arc::new(Float64Array::from(frames.iter().map(|f| f.timestamp).collect::<Vec<_>>())),
            Arc::new(hands_list),
        ],
        None,
    )?;
    let frame_field = Arc::new(Field::new("item", DataType::Struct(frame_fields()), true));
    let annotation = ListArray::try_new(frame_field, offsets(rows.iter().map(|r| r.frames.len())), Arc::new(frames_struct), None)?;
    let sentences = ListArray::try_new(
        Arc::new(Field::new("item", DataType::Utf8, true)),
        offsets(rows.iter().map(|r| r.sentences.len())),
        Arc::new(StringArray::from_iter_values(rows.iter().flat_map(|r| r.sentences.iter()))),
        None,
    )?;
    let s = |f: fn(&ClipRow) -> &str| -> ArrayRef { Arc::new(StringArray::from_iter_values(rows.iter().map(f))) };
    let d = |f: fn(&ClipRow) -> f64| -> ArrayRef { Arc::new(Float64Array::from(rows.iter().map(f).collect::<Vec<_>>())) };
    let k = |i: usize| -> ArrayRef { Arc::new(Float32Array::from(rows.iter().map(|r| r.k.map(|k| k[i])).collect::<Vec<_>>())) };
    RecordBatch::try_new(
        schema(),
        vec![
            s(|r| &r.uid),
            s(|r| &r.video_id),
            Arc::new(Float32Array::from(rows.iter().map(|r| r.start_second as f32).collect::<Vec<_>>())),
            Arc::new(Float32Array::from(rows.iter().map(|r| r.end_second as f32).collect::<Vec<_>>())),
            d(|r| r.clip_start),
            d(|r| r.clip_end),
            s(|r| &r.caption),
            Arc::new(sentences),
            k(0),
            k(1),
            k(2),
            k(3),
            Arc::new(Int32Array::from(rows.iter().map(|r| r.vid_w).collect::<Vec<_>>())),
            Arc::new(Int32Array::from(rows.iter().map(|r| r.vid_h).collect::<Vec<_>>())),
            s(|r| &r.intrinsics_source),
            Arc::new(Float32Array::from(rows.iter().map(|r| r.intrinsics_cost).collect::<Vec<_>>())),
            Arc::new(annotation),
        ],
    )
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use arrow::array::Array;

    pub fn sample_row(uid: &str, hands_per_frame: usize) -> ClipRow {
        let hand = HandRow {
            is_right: true,
            score: 0.9,
            handedness: 0.8,
            box_center: [10.0, 20.0],
            box_size: 50.0,
            keypoints_2d: [[1.0, 2.0]; 21],
            camera_t: None,
            mano: None,
            keypoints_3d: None,
            reprojection_error: None,
            rejection: None,
        };
        ClipRow {
            uid: uid.into(),
            video_id: "v".into(),
            start_second: 0.0,
            end_second: 2.5,
            clip_start: 0.0,
            clip_end: 3.0,
            caption: "a b".into(),
            sentences: vec!["a".into(), "b".into()],
            k: Some([1.0, 2.0, 3.0, 4.0]),
            vid_w: 640,
            vid_h: 360,
            intrinsics_source: "none".into(),
            intrinsics_cost: None,
            frames: (0..16)
                .map(|i| FrameRow { frame_index: i, timestamp: i as f64 / 30.0, hands: vec![hand.clone(); hands_per_frame] })
                .collect(),
        }
    }

    #[test]
    fn foreign_schemas_are_refused() {
        assert!(check_schema(&schema()).is_ok());
        let other = Schema::new(vec![Field::new("uid", DataType::Int32, false)]);
        assert!(check_schema(&other).unwrap_err().contains("uid"));
    }

    #[test]
    fn batch_has_the_schema_and_nulls_for_hamer_columns() {
        let b = to_batch(&[sample_row("a", 2), sample_row("b", 0)]).unwrap();
        assert_eq!(b.num_rows(), 2);
        assert_eq!(b.schema(), schema());
        let ann = b.column_by_name("annotation").unwrap().as_any().downcast_ref::<ListArray>().unwrap();
        assert_eq!(ann.value_length(0), 16);
        let frames = ann.values().as_any().downcast_ref::<StructArray>().unwrap();
        let hands = frames.column_by_name("hands").unwrap().as_any().downcast_ref::<ListArray>().unwrap();
        assert_eq!(hands.values().len(), 32);
        let hs = hands.values().as_any().downcast_ref::<StructArray>().unwrap();
        assert_eq!(hs.column_by_name("camera_t").unwrap().null_count(), 32);
        assert_eq!(hs.column_by_name("mano_params").unwrap().null_count(), 32);
    }

    #[test]
    fn a_fixed_size_field_of_the_wrong_length_is_refused_not_written_as_null() {
        let mut bad = sample_row("c", 2);
        bad.frames[1].hands[0].keypoints_3d = Some(vec![0.0; 60]);
        let e = to_batch(&[sample_row("a", 2), bad]).unwrap_err().to_string();
        assert!(e.contains("clip c") && e.contains("keypoints_3d") && e.contains("60"), "{e}");
        let mut bad = sample_row("d", 1);
        bad.frames[0].hands[0].mano = Some((vec![0.0; 9], vec![0.0; 134], vec![0.0; 10]));
        let e = to_batch(&[bad]).unwrap_err().to_string();
        assert!(e.contains("clip d") && e.contains("mano_params") && e.contains("9/134/10"), "{e}");
    }
}
