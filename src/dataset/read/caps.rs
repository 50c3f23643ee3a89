//! caps: the most one row of egohafl's schema may hold, and the reader that holds a shard to them.
//! egohafl writes a clip with exactly its dataset's `frames_per_clip` frames (at most
//! [`FRAMES_MAX`], the config's own bound) and at most `[place] max_hands_per_frame` hands a frame
//! (at most [`HANDS_PER_FRAME_MAX`]); captions are a few sentences. A received shard may claim
//! anything, so it is read in three steps, each bounded by what the one before checked:
//! 1. the footer: every row group's leaves against the caps ([`crate::util::pqguard`]), before a page
//!    is decoded;
//! 2. a batch of [`BATCH_ROWS`] rows' counts alone (uid, frame and hand leaves): frames a row (equal to
//!    the first row's, the dataset's `frames_per_clip`), hands a frame;
//! 3. the same rows whole, each string's length checked as the row is decoded ([`TEXT_MAX`],
//!    [`SENTENCES_MAX`], [`LABEL_MAX`]).
//!
//! A reader so holds one batch of rows at the caps and one page a column, whatever a row claims.

use super::ReadError;
use crate::util::pqguard::LeafCap;
use arrow::array::{Array, AsArray, RecordBatch};
use parquet::arrow::arrow_reader::{ArrowReaderMetadata, ParquetRecordBatchReader, ParquetRecordBatchReaderBuilder, RowSelection};
use parquet::arrow::ProjectionMask;
use parquet::schema::types::ColumnDescriptor;
use std::path::{Path, PathBuf};

/// Frames a clip may hold: the most `[plan] frames_per_clip` may ask.
pub const FRAMES_MAX: usize = crate::config::MAX_FRAMES_PER_CLIP;
/// Hands a frame may hold: the most `[place] max_hands_per_frame` may keep.
pub const HANDS_PER_FRAME_MAX: usize = 16;
/// Bytes of a caption, and sentences a clip may hold: the captions reader's caps.
pub use crate::inputs::captions::{SENTENCES_MAX, TEXT_MAX};
/// Bytes of a label (`intrinsics_source`, a hand's `rejection`).
pub const LABEL_MAX: usize = 64;
/// Rows decoded at a time.
pub const BATCH_ROWS: usize = 16;

/// The widest fixed-size array of a hand (`hand_pose`, 15 3x3 rotations).
const WIDTH_MAX: u64 = 135;

/// A leaf's cap a row, from its Parquet path (`annotation.list.item.hands.list.item.box_size`); none
/// for a column not of egohafl's schema (not read).
pub fn leaf_cap(d: &ColumnDescriptor) -> Option<LeafCap> {
    let names = field_names(d);
    let (f, h) = (FRAMES_MAX as u64, HANDS_PER_FRAME_MAX as u64);
    let id = LeafCap::text(1, crate::util::ids::MAX_ID_BYTES as u64);
    Some(match names.as_slice() {
        ["uid"] | ["video_id"] => id,
        ["caption"] => LeafCap::text(1, TEXT_MAX as u64),
        ["sentences"] => LeafCap::text(SENTENCES_MAX as u64, TEXT_MAX as u64),
        ["intrinsics_source"] => LeafCap::text(1, LABEL_MAX as u64),
        ["annotation", "hands", "rejection"] => LeafCap::text(f * h, f * h * LABEL_MAX as u64),
        ["annotation", "hands", rest @ ..] => LeafCap::fixed(f * h * width(rest.last().copied().unwrap_or_default())),
        ["annotation", ..] => LeafCap::fixed(f),
        [name] if crate::dataset::schema::schema().field_with_name(name).is_ok() => LeafCap::fixed(1),
        _ => return None,
    })
}

/// A leaf's path as its fields' names, the lists' own levels left out (arrow-rs names a list's element
/// `item`, pyarrow `element`): `annotation.list.element.frame_index` is `[annotation, frame_index]`.
fn field_names(d: &ColumnDescriptor) -> Vec<&str> {
    d.path().parts().iter().map(String::as_str).filter(|p| !matches!(*p, "list" | "item" | "element")).collect()
}

/// The values a hand holds in a leaf.
fn width(leaf: &str) -> u64 {
    match leaf {
        "box_center" => 2,
        "camera_t" => 3,
        "global_orient" => 9,
        "betas" => 10,
        "keypoints_2d" => 42,
        "keypoints_3d" => 63,
        "hand_pose" => WIDTH_MAX,
        _ => 1,
    }
}

/// What a read has learnt of the dataset's rows: the frames a clip has (the first row's).
#[derive(Debug, Default)]
pub struct Rules {
    frames: Option<usize>,
}

/// One shard read in bounded batches: the counts of each batch checked before the batch is decoded.
pub(super) struct Guarded {
    path: PathBuf,
    counts: ParquetRecordBatchReader,
    full: ParquetRecordBatchReader,
    /// The next batch's first row (in the selection's numbering).
    pub(super) row: usize,
}

impl Guarded {
    /// Opens a shard's footer, checks it against the caps and egohafl's schema, and readies the row
    /// groups `groups` (all: `None`) with an optional row selection.
    pub(super) fn open(
        path: &Path,
        file: &std::fs::File,
        meta: &ArrowReaderMetadata,
        groups: Option<Vec<usize>>,
        selection: Option<RowSelection>,
    ) -> Result<Self, ReadError> {
        let parquet = |source| ReadError::Parquet { path: path.to_path_buf(), source };
        let io = |source| ReadError::Io { path: path.to_path_buf(), source };
        let pq = meta.metadata().file_metadata().schema_descr_ptr();
        let leaf = |want: &[&str]| pq.columns().iter().position(|c| field_names(c) == want);
        let count_leaves: [&[&str]; 3] = [&["uid"], &["annotation", "frame_index"], &["annotation", "hands", "is_right"]];
        let Some(counted) = count_leaves.iter().map(|l| leaf(l)).collect::<Option<Vec<usize>>>() else {
            let message =
                "its columns are not laid out as egohafl writes them (uid, annotation's frame_index or a hand's is_right is missing)"
                    .to_owned();
            return Err(ReadError::Invalid { path: path.to_path_buf(), message });
        };
        let own: Vec<usize> = (0..pq.num_columns()).filter(|&i| leaf_cap(pq.column(i).as_ref()).is_some()).collect();
        let reader = |mask: ProjectionMask| -> Result<ParquetRecordBatchReader, ReadError> {
            let mut b = ParquetRecordBatchReaderBuilder::new_with_metadata(file.try_clone().map_err(io)?, meta.clone())
                .with_projection(mask)
                .with_batch_size(BATCH_ROWS);
            if let Some(g) = &groups {
                b = b.with_row_groups(g.clone());
            }
            if let Some(s) = &selection {
                b = b.with_row_selection(s.clone());
            }
            b.build().map_err(parquet)
        };
        Ok(Guarded {
            path: path.to_path_buf(),
            counts: reader(ProjectionMask::leaves(&pq, counted))?,
            full: reader(ProjectionMask::leaves(&pq, own))?,
            row: 0,
        })
    }

    /// Rules that know the shard's frames a clip from its first row's counts (what a read of one row,
    /// `find_clip`, holds that row to).
    pub(super) fn rules_of_shard(path: &Path, file: &std::fs::File, meta: &ArrowReaderMetadata) -> Result<Rules, ReadError> {
        let mut rules = Rules::default();
        if meta.metadata().num_row_groups() == 0 {
            return Ok(rules);
        }
        let first = RowSelection::from(vec![parquet::arrow::arrow_reader::RowSelector::select(1)]);
        let mut g = Guarded::open(path, file, meta, Some(vec![0]), Some(first))?;
        if let Some(c) = g.counts.next() {
            let c = c.map_err(|source| ReadError::Arrow { path: path.to_path_buf(), source })?;
            check_counts(&c, 0, &mut rules).map_err(|message| ReadError::Invalid { path: path.to_path_buf(), message })?;
        }
        Ok(rules)
    }

    /// The next batch, decoded only once its rows' counts are within the caps.
    pub(super) fn next_batch(&mut self, rules: &mut Rules) -> Option<Result<RecordBatch, ReadError>> {
        let arrow = |source| ReadError::Arrow { path: self.path.clone(), source };
        let counts = match self.counts.next()? {
            Ok(c) => c,
            Err(e) => return Some(Err(arrow(e))),
        };
        if let Err(message) = check_counts(&counts, self.row, rules) {
            return Some(Err(ReadError::Invalid { path: self.path.clone(), message }));
        }
        let b = self.full.next().map(|b| b.map_err(arrow));
        self.row += counts.num_rows();
        b
    }
}

/// Each row's frames and hands a frame, from a batch of the count leaves, against the caps.
fn check_counts(b: &RecordBatch, first: usize, rules: &mut Rules) -> Result<(), String> {
    let uids = b.column(0).as_string::<i32>();
    let ann = b.column(1).as_list::<i32>();
    let Some(hands) = ann.values().as_struct().column_by_name("hands").map(|h| h.as_list::<i32>()) else {
        return Err("`annotation` has no field `hands`".into());
    };
    let (frames_at, hands_at) = (ann.value_offsets(), hands.value_offsets());
    for i in 0..b.num_rows() {
        let named = || {
            let uid = uids.is_valid(i).then(|| format!(" (uid `{}`)", uids.value(i))).unwrap_or_default();
            format!("row {}{uid}", first + i)
        };
        let (a, z) = (frames_at[i].max(0) as usize, frames_at[i + 1].max(0) as usize);
        let n = z.saturating_sub(a);
        if n > FRAMES_MAX {
            return Err(format!("{}: `annotation` holds {n} frames; a clip holds at most {FRAMES_MAX} (egohafl's cap, docs/format.md): the shard is not egohafl's as written, build it again or get it again", named()));
        }
        if ann.is_valid(i) && n == 0 {
            return Err(format!("{}: `annotation` holds no frames; a clip holds its dataset's frames_per_clip (at least 1): the shard is not egohafl's as written, build it again or get it again", named()));
        }
        if ann.is_valid(i) {
            match rules.frames {
                None => rules.frames = Some(n),
                Some(want) if want != n => {
                    return Err(format!("{}: `annotation` holds {n} frames where the dataset's clips hold {want} (its frames_per_clip): the shard is not egohafl's as written, build it again or get it again", named()));
                }
                Some(_) => {}
            }
        }
        for f in a..z {
            let h = (hands_at[f + 1] - hands_at[f]).max(0) as usize;
            if h > HANDS_PER_FRAME_MAX {
                return Err(format!("{}: frame {} of `annotation` holds {h} hands; a frame holds at most {HANDS_PER_FRAME_MAX} (egohafl's cap, docs/format.md): the shard is not egohafl's as written, build it again or get it again", named(), f - a));
            }
        }
    }
    Ok(())
}

/// A row's strings against the caps: the message's tail, as [`super::columns`] words it.
pub(super) fn check_text(caption: &str, sentences: &[&str], source: &str) -> Result<(), String> {
    let over = |what: &str, n: usize, max: usize| format!("{what} is {n} bytes; at most {max} (egohafl's cap, docs/format.md)");
    if caption.len() > TEXT_MAX {
        return Err(over("`caption`", caption.len(), TEXT_MAX));
    }
    crate::inputs::captions::within_text_caps(sentences).map_err(|m| format!("`sentences`: {m}"))?;
    if source.len() > LABEL_MAX {
        return Err(over("`intrinsics_source`", source.len(), LABEL_MAX));
    }
    Ok(())
}
