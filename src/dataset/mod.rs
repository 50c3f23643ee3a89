//! dataset: the published form. [`schema`] is the one row-per-clip Arrow schema and the conversion of
//! annotated clips into record batches; [`shard`] lays clips out in stable shards and writes each
//! atomically; [`card`] writes the dataset card (`README.md`) that `datasets` and the Hub read.

pub mod card;
pub mod schema;
pub mod shard;

pub use schema::{ClipRow, HandRow};
pub use shard::ShardInfo;

#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("cannot write {path}: {source}")]
    Io { path: std::path::PathBuf, source: std::io::Error },
    #[error("cannot encode Parquet shard {path}: {source}")]
    Parquet { path: std::path::PathBuf, source: parquet::errors::ParquetError },
    #[error("cannot build the Arrow batch: {0}")]
    Arrow(#[from] arrow::error::ArrowError),
}
