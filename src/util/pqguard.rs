//! pqguard: a Parquet file's footer held to per-row caps before any of its pages is decoded. A
//! column chunk's footer says how many values (levels) it holds and how many bytes they take
//! uncompressed; a row group of `R` rows whose leaf holds more than `R` times that leaf's cap a row is
//! refused, naming the row group, its rows and the column. So a file that lies about a row's size (a
//! 22-KB shard whose one clip holds 4,000,000 frames, one 256-MiB caption) is refused from its footer
//! alone, and a row group that passes decodes to at most `R` rows at the caps: what a reader holds for
//! one batch is bounded by the caps, never by what a row claims. The caps of a leaf are the caller's
//! (egohafl's schema in `dataset::read`, a clip list's columns in `inputs::clip_list`).

use parquet::file::metadata::ParquetMetaData;
use parquet::schema::types::ColumnDescriptor;

/// The most one row may hold in one leaf column.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeafCap {
    /// Values (levels, nulls and empty lists included) a row.
    pub values: u64,
    /// Uncompressed bytes a row (values and levels).
    pub bytes: u64,
}

impl LeafCap {
    /// A leaf of `values` fixed-width values a row (levels included).
    pub fn fixed(values: u64) -> Self {
        LeafCap { values, bytes: values * 12 }
    }

    /// A leaf of text: `values` strings a row, `bytes` of text a row in all.
    pub fn text(values: u64, bytes: u64) -> Self {
        LeafCap { values, bytes: bytes + values * 8 }
    }
}

/// Bytes a column chunk may hold past its rows' caps: page headers, statistics, dictionary overhead.
pub const CHUNK_SLACK: u64 = 1 << 20;

/// The most bytes a Parquet footer (or a page index) may declare: egohafl's shards' footers are tens
/// of KB; the format allows 4 GiB.
pub const FOOTER_MAX: u64 = 16 << 20;

/// Checks that a Parquet file's footer declares at most [`FOOTER_MAX`] bytes (its last 8 bytes: the
/// footer's length and `PAR1`), so that reading it is bounded; the message for one that does not.
pub fn footer_within_cap(f: &std::fs::File) -> Result<(), String> {
    use std::os::unix::fs::FileExt;
    let size = f.metadata().map_err(|e| format!("cannot stat it: {e}"))?.len();
    let mut tail = [0u8; 8];
    if size < 12 || f.read_exact_at(&mut tail, size - 8).is_err() {
        return Err(format!("it is {size} bytes: too short for a Parquet file (a partial download?)"));
    }
    if &tail[4..] != b"PAR1" {
        return Err("it does not end as a Parquet file does (`PAR1`): a truncated file, or not Parquet".into());
    }
    let declared = u64::from(u32::from_le_bytes([tail[0], tail[1], tail[2], tail[3]]));
    footer_len_within_cap(declared, size)
}

/// Whether a footer length read from a file's end (or a Hub's range) is within the cap and the file.
pub fn footer_len_within_cap(declared: u64, size: u64) -> Result<(), String> {
    if declared > FOOTER_MAX {
        return Err(format!("its footer declares {declared} bytes, past the {FOOTER_MAX} a Parquet footer may have here (egohafl's are tens of KB): not read"));
    }
    if declared + 8 > size {
        return Err(format!("its footer declares {declared} bytes, more than the file's {size}: a truncated or damaged Parquet file"));
    }
    Ok(())
}

/// The bytes a footer declares for its page index (column and offset indexes, every column chunk).
pub fn page_index_bytes(meta: &ParquetMetaData) -> u64 {
    let len = |l: Option<i32>| l.map_or(0, |l| l.max(0) as u64);
    meta.row_groups().iter().flat_map(|rg| rg.columns()).map(|c| len(c.column_index_length()) + len(c.offset_index_length())).sum()
}

/// A row group past a cap.
#[derive(Debug, Clone, PartialEq)]
pub struct Excess {
    pub row_group: usize,
    /// The row group's first row in the file, and its rows.
    pub first_row: u64,
    pub rows: u64,
    /// The leaf, as its Parquet path (`annotation.list.item.frame_index`).
    pub column: String,
    /// What it holds against what its rows may hold.
    pub what: &'static str,
    pub found: u64,
    pub allowed: u64,
}

impl std::fmt::Display for Excess {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let rows = match self.rows {
            1 => format!("row {}", self.first_row),
            n => format!("rows {}-{}", self.first_row, self.first_row + n - 1),
        };
        write!(
            f,
            "row group {} ({rows}): column `{}` holds {} {} where {} row{} may hold at most {}",
            self.row_group,
            self.column,
            self.found,
            self.what,
            self.rows,
            if self.rows == 1 { "" } else { "s" },
            self.allowed
        )
    }
}

/// Checks every row group's leaves that `cap` names (a leaf it gives no cap is not read by the caller
/// and not checked) against their caps. The first excess found, in row-group then column order.
pub fn check(meta: &ParquetMetaData, cap: &dyn Fn(&ColumnDescriptor) -> Option<LeafCap>) -> Result<(), Excess> {
    let mut first_row = 0u64;
    for (g, rg) in meta.row_groups().iter().enumerate() {
        let rows = rg.num_rows().max(0) as u64;
        for c in rg.columns() {
            let Some(leaf) = cap(c.column_descr()) else { continue };
            let excess = |what, found: i64, allowed: u64| {
                let found = found.max(0) as u64;
                (found > allowed).then(|| Excess { row_group: g, first_row, rows, column: c.column_path().string(), what, found, allowed })
            };
            let values = rows.saturating_mul(leaf.values);
            let bytes = rows.saturating_mul(leaf.bytes).saturating_mul(2).saturating_add(CHUNK_SLACK);
            // A negative size is a footer's lie as well: refused as the largest.
            let size = if c.uncompressed_size() < 0 { i64::MAX } else { c.uncompressed_size() };
            if let Some(e) = excess("values", c.num_values(), values).or_else(|| excess("bytes uncompressed", size, bytes)) {
                return Err(e);
            }
        }
        first_row += rows;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow::array::{ArrayRef, ListArray, RecordBatch, StringArray};
    use arrow::datatypes::Int32Type;
    use std::sync::Arc;

    fn footer(batch: &RecordBatch, rows_per_group: usize) -> ParquetMetaData {
        let file = tempfile::tempfile().unwrap();
        let props = parquet::file::properties::WriterProperties::builder().set_max_row_group_row_count(Some(rows_per_group)).build();
        let mut w = parquet::arrow::ArrowWriter::try_new(file.try_clone().unwrap(), batch.schema(), Some(props)).unwrap();
        w.write(batch).unwrap();
        w.close().unwrap();
        let b = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file).unwrap();
        b.metadata().as_ref().clone()
    }

    fn caps(d: &ColumnDescriptor) -> Option<LeafCap> {
        match d.path().parts()[0].as_str() {
            "text" => Some(LeafCap::text(1, 100)),
            "list" => Some(LeafCap::fixed(4)),
            _ => None,
        }
    }

    #[test]
    fn a_row_group_past_a_cap_is_named_from_its_footer() {
        let lists = |n: usize| -> ArrayRef {
            Arc::new(ListArray::from_iter_primitive::<Int32Type, _, _>((0..6).map(|i| Some(vec![Some(1); if i == 4 { n } else { 2 }]))))
        };
        let text =
            |n: usize| -> ArrayRef { Arc::new(StringArray::from_iter_values((0..6).map(|i| "x".repeat(if i == 1 { n } else { 3 })))) };
        let batch = |l, t| RecordBatch::try_from_iter([("list", l), ("text", t), ("free", text(5_000_000))]).unwrap();
        // Within the caps (an unchecked column of any size aside): passes.
        assert_eq!(check(&footer(&batch(lists(4), text(100)), 2), &caps), Ok(()));
        // One row's list far past its cap, in the third row group of two rows each.
        let e = check(&footer(&batch(lists(1_000_000), text(3)), 2), &caps).unwrap_err();
        assert_eq!((e.row_group, e.first_row, e.rows, e.what), (2, 4, 2, "values"));
        assert_eq!(e.column, "list.list.item");
        assert!(e.found >= 1_000_000 && e.allowed == 8, "{e:?}");
        assert!(e.to_string().starts_with("row group 2 (rows 4-5): column `list.list.item` holds"), "{e}");
        // A string past the bytes a row group's rows may hold, in a group of one row.
        let e = check(&footer(&batch(lists(2), text(3 << 20)), 1), &caps).unwrap_err();
        assert_eq!((e.row_group, e.rows, e.what, e.column.as_str()), (1, 1, "bytes uncompressed", "text"));
        assert!(e.to_string().contains("(row 1)"), "{e}");
    }
}
