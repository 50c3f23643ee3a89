//! write: rows -> the dataset folder. Rows reach it through [`Rows`]: spilled to the work directory
//! as each clip is placed ([`crate::dataset::spill`]), with the card's counts and the clips per video
//! kept as they come, so no stage holds the dataset. The stage lays each split out in stable shards
//! (see `dataset::shard`), reading back one shard's rows at a time in their final order; writes only
//! the shards whose rows changed (a shard's content key, kept in the work directory, is the sha256 of
//! its rows' bytes and the writer settings: nothing else, as a shard holds nothing else); removes shards no longer produced; and writes
//! `failures.jsonl`, `sources.json` and, last, the card. Changed shards are written whole under
//! temporary names first; only then is the existing card removed (a folder with a card is a complete
//! dataset) and the shards renamed into place, so a write that fails on the way (a full disk) leaves
//! the previous dataset as it was.

use crate::cache::WorkDir;
use crate::config::WriteConfig;
use crate::dataset::card::{self, CardInput, Counts, Provenance};
use crate::dataset::schema::{schema, ClipRow};
use crate::dataset::shard::{has_stale, remove_stale, shard_count, shard_name, writer_properties, ShardWriter, Staged, ROWS_PER_BATCH};
use crate::dataset::spill::{RowSpill, SpilledSplit};
use crate::dataset::{ShardInfo, WriteError};
use crate::plan::{Split, VideoHead};
use crate::report::Problem;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The file egohafl keeps in every dataset folder it writes: its claim on `README.md`, `data/`,
/// `failures.jsonl` and `sources.json` there. Without it, those are someone else's and are never replaced.
pub use crate::dataset::DATASET_MARKER;
/// The files and folders a build writes in the output folder (besides the work directory).
const OWNED: [&str; 4] = ["README.md", "data", "failures.jsonl", "sources.json"];

/// Refuses an output folder that holds a `README.md`, `data/`, `failures.jsonl` or `sources.json`
/// egohafl did not write (only the marker says it did: no text in a file is taken as a claim), and an
/// egohafl export folder (a later export there would replace the dataset). A dataset written before the
/// marker existed is claimed by creating the marker file in it.
pub fn check_output_folder(out_dir: &Path) -> Result<(), WriteError> {
    let export = out_dir.join(crate::dataset::EXPORT_MARKER);
    if export.exists() {
        return Err(WriteError::IsExport { path: out_dir.to_path_buf(), marker: crate::dataset::EXPORT_MARKER });
    }
    if out_dir.join(DATASET_MARKER).is_file() {
        return Ok(());
    }
    match OWNED.iter().map(|n| out_dir.join(n)).find(|p| p.exists()) {
        Some(path) => Err(WriteError::Foreign { path, marker: DATASET_MARKER }),
        None => Ok(()),
    }
}

/// What write did.
#[derive(Debug, Default)]
pub struct WriteOutcome {
    pub shards: Vec<(String, Vec<ShardInfo>)>,
    pub written: u64,
    pub unchanged: u64,
    /// Paths (`data/...`) of the shards left as they were.
    pub unchanged_paths: std::collections::BTreeSet<String>,
    pub warnings: Vec<String>,
}

#[derive(serde::Serialize, serde::Deserialize, PartialEq)]
struct ShardRecord {
    content_key: String,
    info: ShardInfo,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> WriteError + '_ {
    move |source| WriteError::Io { path: path.to_path_buf(), source }
}

/// The rows of a build on their way to the write stage. Each placed clip's row is counted (the card's
/// clips, frames and hands; the clips per split and video for the shrink check) and, when the run
/// writes a dataset, spilled to the work directory; an annotate shard only counts.
pub struct Rows {
    spill: Option<RowSpill>,
    /// Where the spill writes past its memory budget.
    dir: PathBuf,
    counts: Counts,
    clips: super::shrink::ClipCounts,
}

/// A build's rows, spilled and finished: each split's rows and the clips per split and video.
pub struct Spilled {
    pub splits: Vec<(Split, SpilledSplit)>,
    pub clips: super::shrink::ClipCounts,
}

impl Rows {
    /// Rows spilled under the work directory's `spill/` (abandoned spills of killed builds removed
    /// first), or, with `keep` false, only counted.
    pub fn new(work: &WorkDir, keep: bool, memory: usize) -> Result<Self, WriteError> {
        let mut counts = Counts::default();
        for split in Split::ALL {
            counts.clips.insert(split.name().to_owned(), 0);
        }
        let dir = work.file(crate::cache::SPILL_DIR);
        let spill = match keep {
            true => {
                crate::util::atomic::remove_abandoned_temps_in(&dir).map_err(io(&dir))?;
                Some(RowSpill::try_new(&dir, &Split::ALL.map(Split::name), memory).map_err(io(&dir))?)
            }
            false => None,
        };
        Ok(Self { spill, dir, counts, clips: Default::default() })
    }

    pub fn push(&mut self, split: Split, row: ClipRow) -> Result<(), WriteError> {
        let c = &mut self.counts;
        *c.clips.entry(split.name().to_owned()).or_default() += 1;
        for f in &row.frames {
            c.frames += 1;
            c.frames_with_hands += (!f.hands.is_empty()) as u64;
            c.hands += f.hands.len() as u64;
            c.right_hands += f.hands.iter().filter(|h| h.is_right).count() as u64;
            c.left_hands += f.hands.iter().filter(|h| !h.is_right).count() as u64;
        }
        *self.clips.entry(split.name().to_owned()).or_default().entry(row.video_id.clone()).or_default() += 1;
        if let Some(s) = self.spill.as_mut() {
            let i = Split::ALL.iter().position(|x| *x == split).expect("a split of Split::ALL");
            s.push(i, &row).map_err(|source| WriteError::Spill { dir: self.dir.clone(), source })?;
        }
        Ok(())
    }

    /// Whether no row came.
    pub fn is_empty(&self) -> bool {
        self.clips.is_empty()
    }

    /// Adds the rows' clips, frames and hands to the card's counts.
    pub fn count_into(&self, counts: &mut Counts) {
        let c = &self.counts;
        for (split, n) in &c.clips {
            counts.clips.insert(split.clone(), *n);
        }
        counts.frames += c.frames;
        counts.frames_with_hands += c.frames_with_hands;
        counts.hands += c.hands;
        counts.right_hands += c.right_hands;
        counts.left_hands += c.left_hands;
    }

    /// The spilled rows, ready for the write stage (`None` for a run that only counted).
    pub fn finish(self) -> Result<Option<Spilled>, WriteError> {
        let Some(spill) = self.spill else { return Ok(None) };
        let splits = spill.finish().map_err(|source| WriteError::Spill { dir: self.dir.clone(), source })?;
        Ok(Some(Spilled { splits: Split::ALL.into_iter().zip(splits).collect(), clips: self.clips }))
    }
}

pub struct WriteStage<'a> {
    pub out_dir: &'a Path,
    pub work: &'a WorkDir,
    pub cfg: &'a WriteConfig,
    pub name: &'a str,
    pub about: &'a card::About,
    pub provenance: &'a Provenance,
    pub counts: &'a Counts,
    pub problems: &'a [Problem],
    pub videos: &'a [VideoHead],
    /// The config written into the folder's marker.
    pub built_from: &'a super::origin::BuiltFrom,
    /// Called between shard renames (the fault tests kill the build there).
    pub failpoint: &'a dyn Fn(crate::util::failpoint::Point),
}

/// The write stage: every split's spilled rows in, the dataset folder written; counts shards written
/// (kept) and shards left as they were because their rows and settings did not change (cached).
impl crate::stage::Stage for WriteStage<'_> {
    const NAME: crate::stage::StageName = crate::stage::StageName::Write;
    type Input<'i> = Spilled;
    type Output<'i> = WriteOutcome;
    type Error = WriteError;
    fn run<'i>(&mut self, rows: Self::Input<'i>, counters: &mut crate::report::StageCounters) -> Result<Self::Output<'i>, WriteError> {
        let out = write_dataset(self, rows)?;
        counters.kept += out.written;
        counters.cached += out.unchanged;
        Ok(out)
    }
}

/// The output folder made ready to write: checked as egohafl's, its marker written, abandoned temporary
/// files of killed builds removed, and the card removed first (a folder without it is incomplete).
/// Returns the card's path.
fn prepare_folder(w: &WriteStage) -> Result<PathBuf, WriteError> {
    check_output_folder(w.out_dir)?;
    std::fs::create_dir_all(w.out_dir).map_err(io(w.out_dir))?;
    let marker = w.out_dir.join(DATASET_MARKER);
    let record = w.built_from.to_bytes();
    // Read with a cap: a marker larger than its record can be is not it, and is written anew.
    if crate::util::fs::read_bounded(&marker, record.len() as u64).ok().as_deref() != Some(&record[..]) {
        crate::util::atomic::write_file(&marker, &record).map_err(io(&marker))?;
    }
    let own = ["README.md", "failures.jsonl", "sources.json", DATASET_MARKER];
    crate::util::atomic::remove_abandoned_temps(w.out_dir, &own).map_err(io(w.out_dir))?;
    // Temporaries of killed builds anywhere in the work directory (a write holds its lock).
    w.work.remove_abandoned_temps().map_err(|e| match e {
        crate::cache::CacheError::Io { path, source } => WriteError::Io { path, source },
        other => WriteError::Io { path: w.work.file(""), source: std::io::Error::other(other.to_string()) },
    })?;
    Ok(w.out_dir.join("README.md"))
}

/// Removes the card: from here until the new card is written, the folder reads as incomplete.
fn remove_card(card_path: &Path) -> Result<(), WriteError> {
    match std::fs::remove_file(card_path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(WriteError::Io { path: card_path.to_path_buf(), source: e }),
        _ => Ok(()),
    }
}

/// The content key of one shard's rows: the writer settings and every row's bytes, in order.
fn content_key(settings_key: &str, split: &SpilledSplit, offsets: &[u64]) -> std::io::Result<String> {
    let mut h = Sha256::new();
    h.update(settings_key.as_bytes());
    for &o in offsets {
        let raw = split.raw(o)?;
        h.update((raw.len() as u64).to_le_bytes());
        h.update(&raw);
    }
    Ok(hex::encode(h.finalize()))
}

/// Writes one shard from its spilled rows, a batch at a time, under its temporary name.
fn write_rows(c: &ShardCtx, name: &str, split: &SpilledSplit, offsets: &[u64]) -> Result<Staged, WriteError> {
    let mut w = ShardWriter::try_new(&c.data_dir, name, &c.props)?;
    for chunk in offsets.chunks(ROWS_PER_BATCH) {
        w.write(&split.rows(chunk).map_err(io(&c.w.work.file(crate::cache::SPILL_DIR)))?)?;
    }
    w.finish_staged()
}

/// A shard written under its temporary name, with the record to keep once it is in place.
struct Pending {
    staged: Staged,
    record_path: PathBuf,
    record: ShardRecord,
}

/// What the shards of one write share.
struct ShardCtx<'a> {
    w: &'a WriteStage<'a>,
    data_dir: PathBuf,
    props: parquet::file::properties::WriterProperties,
    settings_key: String,
}

/// One shard: left as it is when its rows, its settings and its file are unchanged, else written under
/// its temporary name (put in place by the caller once every shard is written).
fn one_shard(
    c: &ShardCtx,
    name: &str,
    split: &SpilledSplit,
    offsets: &[u64],
    out: &mut WriteOutcome,
    pending: &mut Vec<Pending>,
) -> Result<ShardInfo, WriteError> {
    let w = c.w;
    let content_key = content_key(&c.settings_key, split, offsets).map_err(io(&c.w.work.file(crate::cache::SPILL_DIR)))?;
    let record_path: PathBuf = w.work.file(&format!("{}/{name}.json", crate::cache::SHARDS_DIR));
    let target = c.data_dir.join(name);
    let previous: Option<ShardRecord> =
        crate::util::fs::read_bounded(&record_path, crate::util::fs::RECORD_MAX).ok().and_then(|b| serde_json::from_slice(&b).ok());
    // "Unchanged" means the same rows and settings, and the file on disk is the one written (its
    // content hash, not just its size: a shard altered in place is rewritten).
    let same = previous.as_ref().is_some_and(|p| {
        p.content_key == content_key
            && std::fs::metadata(&target).is_ok_and(|m| m.len() == p.info.bytes)
            && crate::util::hash::file_sha256(&target).is_ok_and(|h| h == p.info.sha256)
    });
    if same {
        out.unchanged += 1;
        let info = previous.expect("checked above").info;
        out.unchanged_paths.insert(info.path.clone());
        return Ok(info);
    }
    (w.failpoint)(crate::util::failpoint::Point::Rename);
    let staged = write_rows(c, name, split, offsets)?;
    let info = staged.info.clone();
    pending.push(Pending { staged, record_path, record: ShardRecord { content_key, info: info.clone() } });
    out.written += 1;
    Ok(info)
}

fn write_dataset(w: &WriteStage, rows: Spilled) -> Result<WriteOutcome, WriteError> {
    let card_path = prepare_folder(w)?;
    let shrink = super::shrink::load(w.work).map(|prev| super::shrink::warnings(&prev, &rows.clips)).unwrap_or_default();
    // A shard's bytes are a function of its rows and of the writer's settings alone: the provenance
    // (config text, its sha256, the code version, the models) is the card's, so a comment in the
    // config, another output folder or a newer egohafl with the same rows rewrites no shard.
    let props = writer_properties(w.cfg)?;
    let settings_key = format!("{}|{}", w.cfg.shard_settings(), parquet::file::properties::DEFAULT_CREATED_BY);
    let c = ShardCtx { w, data_dir: w.out_dir.join("data"), props, settings_key };
    let mut out = WriteOutcome { warnings: shrink, ..Default::default() };
    // Every changed shard is written whole before anything in the folder changes: a write that fails
    // (a full disk) leaves the previous dataset, card included, as it was.
    let mut pending = Vec::new();
    for (split, rows_of) in &rows.splits {
        let mut infos = Vec::new();
        if !rows_of.is_empty() {
            let n = shard_count(rows_of.len(), w.cfg.rows_per_shard);
            // A bucket no video hashed to is no shard (never a 0-row file).
            for (i, offsets) in rows_of.shards(n).map_err(io(&w.work.file(crate::cache::SPILL_DIR)))? {
                let info = one_shard(&c, &shard_name(split.name(), i, n), rows_of, &offsets, &mut out, &mut pending)?;
                if info.bytes > w.cfg.max_shard_bytes {
                    out.warnings.push(format!(
                        "{} is {} bytes, over max_shard_bytes {}: lower [write] rows_per_shard",
                        info.path, info.bytes, w.cfg.max_shard_bytes
                    ));
                }
                infos.push(info);
            }
        }
        out.shards.push((split.name().to_owned(), infos));
    }
    if !pending.is_empty() || out.shards.iter().any(|(s, infos)| has_stale(&c.data_dir, s, infos)) {
        remove_card(&card_path)?;
    }
    for p in pending {
        p.staged.commit()?;
        crate::util::atomic::write_file(&p.record_path, &serde_json::to_vec_pretty(&p.record).expect("record serialises"))
            .map_err(io(&p.record_path))?;
    }
    for (split, infos) in &out.shards {
        remove_stale(&c.data_dir, split, infos)?;
    }
    drop(c);
    let text = card::render(
        &CardInput { name: w.name, about: w.about, splits: &out.shards, counts: w.counts, provenance: w.provenance },
        &schema(),
    );
    write_failures(w.out_dir, w.problems)?;
    write_sources(w.out_dir, w.work, w.videos, w.built_from.videos_root.as_deref())?;
    crate::util::atomic::write_file(&card_path, text.as_bytes()).map_err(io(&card_path))?;
    // After the card: the next build compares with what this one wrote.
    super::shrink::store(w.work, &rows.clips).map_err(io(&w.work.file("clips.json")))?;
    Ok(out)
}

/// `sources.json`: where each annotated video was read from (its path under the videos' root, which
/// the marker keeps), and its identity when it was tracked (from the work directory's index), for
/// `preview` and `export --videos` (which refuses a source that is no longer that video). Not part of
/// the data, and holds no local path.
fn write_sources(out_dir: &Path, work: &WorkDir, videos: &[VideoHead], root: Option<&Path>) -> Result<(), WriteError> {
    let path = out_dir.join("sources.json");
    let map: BTreeMap<&str, crate::dataset::sources::Recorded> = videos
        .iter()
        .map(|v| {
            let index = work.index(&v.entry.uid);
            // A video whose tracks all came from entries stored for another id (an identical file
            // under two ids: the keys hold the content's identity, not the id) has no index entry of
            // its own: its identity is the one its keys were made with in this run, the plan's.
            let identity =
                index.stages.values().find_map(|k| k.0.get(crate::cache::stage::VIDEO_PART).cloned()).or_else(|| Some(v.identity.clone()));
            // The whole-file hash taken when it was tracked, if it is of that same content.
            let sha256 =
                index.content.filter(|c| identity.as_deref().is_some_and(|i| crate::cache::same_content(&c.identity, i))).map(|c| c.sha256);
            let path = crate::dataset::sources::published_path(root, &v.entry.path);
            (v.entry.uid.as_str(), crate::dataset::sources::Recorded::With { path, identity, sha256 })
        })
        .collect();
    let text = serde_json::to_string_pretty(&map).expect("paths serialise");
    crate::util::atomic::write_file(&path, text.as_bytes()).map_err(|source| WriteError::Io { path, source })
}

/// `failures.jsonl`: one JSON object a line per problem (stage, reason, subject, message, clips).
fn write_failures(out_dir: &Path, problems: &[Problem]) -> Result<(), WriteError> {
    let path = out_dir.join("failures.jsonl");
    let mut s = String::new();
    for p in problems {
        s.push_str(&serde_json::to_string(p).expect("problem serialises"));
        s.push('\n');
    }
    crate::util::atomic::write_file(&path, s.as_bytes()).map_err(|source| WriteError::Io { path, source })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::schema::tests::sample_row;

    fn provenance(code_version: &str, config: &str) -> Provenance {
        Provenance {
            code_version: code_version.into(),
            mode: "hamer".into(),
            detector: "MediaPipe Hands".into(),
            models: BTreeMap::new(),
            track_scope: "auto".into(),
            config_file: "build.toml".into(),
            config_sha256: crate::util::hash::sha256_hex(config.as_bytes()),
            config: config.into(),
        }
    }

    /// Writes two rows with this provenance; returns the outcome and every shard's bytes.
    fn write_with(dir: &Path, prov: &Provenance) -> (WriteOutcome, Vec<(String, Vec<u8>)>) {
        let work = WorkDir::open(&dir.join("work")).unwrap();
        let mut rows = Rows::new(&work, true, 1 << 20).unwrap();
        rows.push(Split::Train, sample_row("a", 1)).unwrap();
        rows.push(Split::Test, sample_row("b", 2)).unwrap();
        let out = dir.join("out");
        let built_from = super::super::origin::BuiltFrom {
            written_by: "test".into(),
            config: dir.join("build.toml"),
            config_from_output: "../build.toml".into(),
            config_sha256: prov.config_sha256.clone(),
            videos_root: None,
        };
        let cfg = WriteConfig::default();
        let about = card::About::new(&Default::default(), std::iter::empty());
        let stage = WriteStage {
            out_dir: &out,
            work: &work,
            cfg: &cfg,
            name: "t",
            about: &about,
            provenance: prov,
            counts: &Counts::default(),
            problems: &[],
            videos: &[],
            built_from: &built_from,
            failpoint: &|_| {},
        };
        let o = write_dataset(&stage, rows.finish().unwrap().unwrap()).unwrap();
        let mut shards: Vec<(String, Vec<u8>)> = std::fs::read_dir(out.join("data"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read(&p).unwrap()))
            .collect();
        shards.sort();
        (o, shards)
    }

    #[test]
    fn a_shard_holds_its_rows_and_no_provenance() {
        let dir = tempfile::tempdir().unwrap();
        let (first, a) = write_with(dir.path(), &provenance("0.1.0", "[inputs]\n"));
        assert_eq!((first.written, first.unchanged), (2, 0));
        // A newer egohafl, another config text (a comment, another output folder): the same rows.
        let (second, b) = write_with(dir.path(), &provenance("9.9.9", "# a comment\n[inputs]\n[output]\ndir = \"x\"\n"));
        assert_eq!((second.written, second.unchanged), (0, 2), "no shard is rewritten for provenance alone");
        assert_eq!(a, b, "the same bytes");
        let card = std::fs::read_to_string(dir.path().join("out/README.md")).unwrap();
        assert!(card.contains("9.9.9"), "the card carries the provenance");
        for (name, bytes) in &a {
            let file = std::fs::File::open(dir.path().join("out/data").join(name)).unwrap();
            let f = parquet::file::reader::SerializedFileReader::new(file).unwrap();
            let kv = parquet::file::reader::FileReader::metadata(&f).file_metadata().key_value_metadata().cloned().unwrap_or_default();
            assert!(kv.iter().all(|k| k.key == "ARROW:schema"), "{name}: only the Arrow schema in the footer: {kv:?}");
            assert!(!bytes.windows(5).any(|w| w == b"0.1.0"), "{name}: no code version in the shard");
        }
    }
}
