//! dataset: the published form. [`schema`] is the one row-per-clip Arrow schema and the conversion of
//! annotated clips into record batches; [`shard`] lays clips out in stable shards and writes each
//! atomically; [`spill`] holds a build's rows on disk on their way to the shards; [`card`] writes the dataset card (`README.md`) that `datasets` and the Hub read; [`sources`] is the
//! record of where its videos were read from.

pub mod card;
pub mod read;
pub mod schema;
pub mod shard;
pub mod sources;
pub mod spill;

pub use schema::{ClipRow, HandRow};

/// The marker of a dataset folder egohafl wrote (the claim; it records the config it was built from).
pub const DATASET_MARKER: &str = ".egohafl-dataset";
/// The marker of a folder `egohafl export` wrote (defined with the clip lists, which read an export's
/// lists as the export wrote them).
pub use crate::inputs::clip_list::EXPORT_MARKER;
pub use shard::{ShardInfo, ShardWriter};

#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("cannot write {path}")]
    Io { path: std::path::PathBuf, source: std::io::Error },
    #[error("cannot write Parquet shard {path} (disk full or a file-size limit? the shard it would replace is untouched; run the build again once there is room)")]
    Parquet { path: std::path::PathBuf, source: parquet::errors::ParquetError },
    #[error(
        "{path} was not written by egohafl (the folder has no {marker}); refusing to replace it: choose another --output, or move it away (a dataset egohafl wrote before the marker existed: create the empty file {marker} in it)"
    )]
    Foreign { path: std::path::PathBuf, marker: &'static str },
    #[error(
        "{path} is an egohafl export (it holds {marker}), not a dataset folder: a build there would be replaced by the next export; choose another --output"
    )]
    IsExport { path: std::path::PathBuf, marker: &'static str },
    #[error("cannot spill the build's rows into {dir} (past [write] spill_memory_bytes they wait there for the write stage: free room there, about the dataset's size uncompressed, or point [output] work_dir at a disk with room; nothing of the dataset was changed)")]
    Spill { dir: std::path::PathBuf, source: std::io::Error },
    #[error("cannot build the Arrow batch")]
    Arrow(#[from] arrow::error::ArrowError),
}
