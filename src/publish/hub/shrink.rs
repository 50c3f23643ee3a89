//! Whether an upload deletes rows on the Hub, proven from the Hub's own files and nothing local.
//!
//! After the commit the repo's `data/` holds exactly this dataset's shards, so a split loses rows
//! when it will hold fewer than the Hub's `data/` shards of that split hold now. A Hub shard with the
//! same content as one of ours (size, and sha256 or git blob id) holds that file's rows, read from our
//! own footer; every other one (those the commit replaces or deletes) is counted from its own Parquet
//! footer, fetched by ranged reads ([`FOOTER_PROBE`] bytes from its end, then the rest of a longer
//! footer). No record kept beside the dataset is trusted for this: a copied folder, another machine
//! or an edited record would prove nothing. A Hub shard whose rows cannot be read is a possible
//! shrink: the upload is refused, naming it, unless `--allow-shrink`.

use super::{same, LocalFile};
use hf_hub::repository::RepoTreeEntry;
use std::collections::BTreeMap;
use std::path::Path;

/// How many bytes the first read of a Hub shard's end asks for: egohafl's footers are a few KiB, so
/// one request almost always holds the whole footer.
pub const FOOTER_PROBE: u64 = 64 * 1024;

/// The split a shard belongs to, from its name as `datasets` reads it (`data/train-00000-of-00002.parquet`
/// -> `train`); a name without `-` is its own split.
pub fn split_of(path_in_repo: &str) -> &str {
    let name = path_in_repo.rsplit('/').next().unwrap_or(path_in_repo);
    let stem = name.strip_suffix(".parquet").unwrap_or(name);
    stem.split('-').next().unwrap_or(stem)
}

/// What a file's last bytes say of its rows.
#[derive(Debug, PartialEq)]
pub enum Tail {
    /// The footer was whole in them: the rows it declares.
    Rows(u64),
    /// The footer is longer: the last this many bytes hold it.
    Needs(u64),
}

/// The rows a Parquet file declares, from its footer (`tail` is the file's last bytes, `size` its
/// length); `Err` says why the bytes are no Parquet footer.
pub fn footer_rows(tail: &[u8], size: u64) -> Result<Tail, String> {
    if tail.len() < 8 || &tail[tail.len() - 4..] != b"PAR1" {
        return Err("it does not end as a Parquet file does (`PAR1`)".into());
    }
    let len = u32::from_le_bytes(tail[tail.len() - 8..tail.len() - 4].try_into().expect("4 bytes")) as u64;
    if len + 8 > size {
        return Err(format!("its footer claims {len} bytes of a {size}-byte file"));
    }
    crate::util::pqguard::footer_len_within_cap(len, size)?;
    if (len + 8) as usize > tail.len() {
        return Ok(Tail::Needs(len + 8));
    }
    let start = tail.len() - 8 - len as usize;
    let meta = parquet::file::metadata::ParquetMetaDataReader::decode_metadata(&tail[start..tail.len() - 8])
        .map_err(|e| format!("its footer does not decode: {e}"))?;
    declared_rows(&meta).map(Tail::Rows)
}

/// The rows a footer declares, held to its row groups' rows (a footer declaring 0 rows over row groups
/// holding 7 is no count).
fn declared_rows(meta: &parquet::file::metadata::ParquetMetaData) -> Result<u64, String> {
    let declared = meta.file_metadata().num_rows();
    let groups: i64 = meta.row_groups().iter().map(|g| g.num_rows()).sum();
    if declared != groups || declared < 0 {
        return Err(format!("its footer declares {declared} rows where its row groups hold {groups}"));
    }
    Ok(declared as u64)
}

/// The rows of one of our shards, from its footer.
fn local_rows(path: &Path) -> Result<u64, String> {
    let f = crate::util::fs::open_regular(path).map_err(|e| format!("{}: {e}", path.display()))?;
    crate::util::pqguard::footer_within_cap(&f).map_err(|e| format!("{}: {e}", path.display()))?;
    let meta =
        parquet::file::metadata::ParquetMetaDataReader::new().parse_and_finish(&f).map_err(|e| format!("{}: {e}", path.display()))?;
    declared_rows(&meta).map_err(|e| format!("{}: {e}", path.display()))
}

/// Where the Hub's shards are read: the requests' client, the repo and its revision.
pub struct At<'a> {
    pub hub: super::http::Hub<'a>,
    pub repo: &'a str,
    pub revision: &'a str,
}

/// The rows of a Hub shard of `size` bytes, read from its footer by one or two ranged downloads.
async fn remote_rows(at: &At<'_>, path: &str, size: u64) -> Result<u64, String> {
    let fetch = |n: u64| async move { at.hub.tail(at.repo, at.revision, path, size, n).await.map_err(|e| super::redact(&e.to_string())) };
    if size == 0 {
        return Err("it is empty".into());
    }
    let tail = fetch(FOOTER_PROBE.min(size)).await?;
    let tail = match footer_rows(&tail, size)? {
        Tail::Rows(n) => return Ok(n),
        Tail::Needs(longer) => footer_rows(&fetch(longer).await?, size)?,
    };
    match tail {
        Tail::Rows(n) => Ok(n),
        Tail::Needs(_) => Err("its footer did not arrive whole".into()),
    }
}

/// Why an upload is held back: it would delete rows, or the Hub's rows cannot be counted.
#[derive(Debug, PartialEq)]
pub enum Held {
    /// A split would hold fewer rows than the Hub's shards hold.
    Fewer(String),
    /// A Hub shard's rows cannot be read, so whether rows are deleted is unknown (not "smaller").
    Unknown(String),
}

/// Why this upload leaves a split with fewer rows than the Hub's `data/` holds, if it does, or cannot
/// tell: `remote` is the Hub's listing of `data/`, `rows` this dataset's rows per split.
pub async fn check(at: &At<'_>, remote: &[RepoTreeEntry], files: &[LocalFile], rows: &BTreeMap<String, u64>) -> Option<Held> {
    let mut hub: BTreeMap<String, u64> = BTreeMap::new();
    for e in remote {
        let RepoTreeEntry::File { path, size, .. } = e else { continue };
        if !path.ends_with(".parquet") {
            continue;
        }
        let n = match files.iter().find(|f| f.path_in_repo.ends_with(".parquet") && same(e, f)) {
            Some(f) => local_rows(&f.local),
            None => remote_rows(at, path, *size).await,
        };
        match n {
            Ok(n) => *hub.entry(split_of(path).to_owned()).or_default() += n,
            Err(why) => return Some(Held::Unknown(format!("the rows of the Hub's {path} cannot be read ({why})"))),
        }
    }
    let lost: Vec<String> = hub
        .iter()
        .filter(|(s, n)| rows.get(*s).copied().unwrap_or(0) < **n)
        .map(|(s, n)| format!("{s} {n} -> {}", rows.get(s).copied().unwrap_or(0)))
        .collect();
    (!lost.is_empty()).then(|| {
        Held::Fewer(format!("it would leave fewer rows than the Hub has ({}, counted from the Hub's own shards)", lost.join(", ")))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_come_from_the_shard_name() {
        assert_eq!(split_of("data/train-00000-of-00002.parquet"), "train");
        assert_eq!(split_of("data/sub/test-00001-of-00002.parquet"), "test");
        assert_eq!(split_of("data/validation.parquet"), "validation");
    }

    #[test]
    fn a_footer_is_read_from_the_tail_and_a_short_tail_asks_for_more() {
        use arrow::array::Int32Array;
        use arrow::record_batch::RecordBatch;
        let batch = RecordBatch::try_from_iter([("x", std::sync::Arc::new(Int32Array::from(vec![1, 2, 3])) as _)]).unwrap();
        let mut buf = Vec::new();
        let mut w = parquet::arrow::ArrowWriter::try_new(&mut buf, batch.schema(), None).unwrap();
        w.write(&batch).unwrap();
        w.close().unwrap();
        let size = buf.len() as u64;
        assert_eq!(footer_rows(&buf, size), Ok(Tail::Rows(3)));
        let needed = match footer_rows(&buf[buf.len() - 12..], size) {
            Ok(Tail::Needs(n)) => n,
            other => panic!("a short tail must ask for more: {other:?}"),
        };
        assert_eq!(footer_rows(&buf[buf.len() - needed as usize..], size), Ok(Tail::Rows(3)));
        assert!(footer_rows(b"not parquet at all", 18).is_err());
        let mut lying = buf.clone();
        let n = lying.len();
        lying[n - 8..n - 4].copy_from_slice(&(u32::MAX).to_le_bytes());
        assert!(matches!(footer_rows(&lying, size), Err(m) if m.contains("claims")));
    }
}
