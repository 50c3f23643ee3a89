//! freshness: the dataset's own freshness, which `status` tells beside the cache's. The last build
//! that wrote the dataset records its planned clips ([`record`]: `planned_clips.tsv` in the work
//! directory, written after the shards and the card, one line a clip in uid order: uid, video, split and
//! a digest of what a caption row gives a clip: its times, window and sentences), with each split's
//! shard count and rows. [`compare`] plans again and merges the two, by uid: the caption rows added,
//! changed and removed since that build, and the shards a build would rewrite for them (a clip's shard
//! is `sha256(video_id) mod n`, so only the shards holding those clips; every shard of a split whose
//! shard count the change moves). Both sides stream (an external sort of the new plan, the record read a
//! line at a time), so memory is the sort's budget whatever the number of clips.

use crate::dataset::shard::{bucket, shard_count, shard_name};
use crate::plan::{ClipPlan, Plan, Split};
use crate::util::extsort::Sorter;
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, Write};
use std::path::Path;

/// The record's file in the work directory.
pub const RECORD: &str = "planned_clips.tsv";
/// Bytes of clips a sort holds in memory before it spills a run.
const SORT_BUDGET: usize = 32 << 20;
/// How many uids are named per kind of change.
pub const NAMED: usize = 10;

/// A kind of change: how many clips, and the first uids (uid order).
pub use crate::report::Clips as Changed;

/// What changed in the plan since the last build that wrote the dataset.
#[derive(Debug, Default, Clone, PartialEq, serde::Serialize)]
pub struct Freshness {
    /// Whether a build recorded its plan (no record: never built, or built by an egohafl before it).
    pub recorded: bool,
    pub added: Changed,
    pub changed: Changed,
    pub removed: Changed,
    /// The shards (`data/...`) a build would rewrite, add or remove for those clips.
    pub shards: BTreeSet<String>,
    /// Splits whose shard count the change (or a new `[write] rows_per_shard`) moves (`train: 16 -> 32
    /// shards`): every shard of it is rewritten.
    pub resharded: Vec<String>,
}

impl Freshness {
    /// Whether the plan is the one the dataset was built from.
    pub fn fresh(&self) -> bool {
        self.recorded && self.added.clips + self.changed.clips + self.removed.clips == 0 && self.resharded.is_empty()
    }
}

/// The record's first line: each split's shard count and rows as the last build wrote them.
#[derive(Debug, Default, serde::Serialize, serde::Deserialize)]
struct Header {
    version: u32,
    /// Split -> (shards, rows) of the dataset the build wrote.
    shards: BTreeMap<String, (usize, u64)>,
    rows_per_shard: usize,
}

/// A clip's record line, without its uid: video, split and the digest of its caption row's part.
fn value(c: &ClipPlan) -> Vec<u8> {
    let mut h = Sha256::new();
    for t in [c.start_second as f32 as f64, c.end_second as f32 as f64, c.window_start, c.window_end] {
        h.update(t.to_bits().to_le_bytes());
    }
    for s in c.sentences.iter() {
        h.update((s.len() as u64).to_le_bytes());
        h.update(s.as_bytes());
    }
    format!("{}\t{}\t{}", c.video_id, c.split.name(), hex::encode(&h.finalize()[..16])).into_bytes()
}

/// The plan's clips sorted by uid, as `(uid, value)` records.
fn sorted(plan: &Plan, tmp: &Path) -> std::io::Result<crate::util::extsort::Merged> {
    let mut s = Sorter::new(tmp, SORT_BUDGET)?;
    for i in 0..plan.videos.len() {
        let vp = plan.video(i).map_err(std::io::Error::other)?;
        for c in &vp.clips {
            s.push(c.uid.as_bytes().to_vec(), value(c))?;
        }
    }
    s.finish()
}

/// Writes the record of a build's plan at `path` ([`RECORD`] in the work directory), after its dataset
/// is written: `shards` is each split's shard count and rows as written.
pub fn record(path: &Path, plan: &Plan, shards: BTreeMap<String, (usize, u64)>, rows_per_shard: usize) -> std::io::Result<()> {
    let mut f = crate::util::atomic::AtomicFile::create(path)?;
    let header = Header { version: 1, shards, rows_per_shard };
    writeln!(f, "{}", serde_json::to_string(&header).expect("a header serialises"))?;
    for r in sorted(plan, &std::env::temp_dir())? {
        let (k, v) = r?;
        f.write_all(&k)?;
        f.write_all(b"\t")?;
        f.write_all(&v)?;
        f.write_all(b"\n")?;
    }
    f.commit()
}

/// A record value: `(video, split, digest)`.
type Fields = (String, String, String);

fn fields(v: &[u8]) -> Option<Fields> {
    let mut it = std::str::from_utf8(v).ok()?.splitn(3, '\t');
    Some((it.next()?.to_owned(), it.next()?.to_owned(), it.next()?.to_owned()))
}

/// One line of the record: its uid and fields (a line that is not one is skipped).
fn parse(line: &[u8]) -> Option<(Vec<u8>, Fields)> {
    let tab = line.iter().position(|&b| b == b'\t')?;
    Some((line[..tab].to_vec(), fields(&line[tab + 1..])?))
}

/// The plan now against the last build's record at `path` (see the module doc), with the shard size
/// the next build uses (`[write] rows_per_shard`). A record that cannot be read is no record:
/// `recorded` false.
pub fn compare(path: &Path, plan: &Plan, rows_per_shard: usize) -> std::io::Result<Freshness> {
    let mut out = Freshness::default();
    let Ok(file) = std::fs::File::open(path) else { return Ok(out) };
    let mut lines = std::io::BufReader::new(file).split(b'\n');
    let Some(Ok(head)) = lines.next() else { return Ok(out) };
    let Ok(header) = serde_json::from_slice::<Header>(&head) else { return Ok(out) };
    out.recorded = true;
    let mut new = sorted(plan, &std::env::temp_dir())?;
    let n_of = |split: &str| header.shards.get(split).map_or(1, |s| s.0);
    let shard = |video: &str, split: &str| {
        let n = n_of(split);
        format!("data/{}", shard_name(split, bucket(video, n), n))
    };
    let mut rows: BTreeMap<String, i64> = header.shards.iter().map(|(s, (_, r))| (s.clone(), *r as i64)).collect();
    let mut next_old = || -> std::io::Result<Option<(Vec<u8>, Fields)>> {
        for l in lines.by_ref() {
            if let Some(r) = parse(&l?) {
                return Ok(Some(r));
            }
        }
        Ok(None)
    };
    let mut next_new =
        || -> std::io::Result<Option<(Vec<u8>, Fields)>> { Ok(new.next().transpose()?.map(|(k, v)| (k, fields(&v).unwrap_or_default()))) };
    let (mut o, mut n) = (next_old()?, next_new()?);
    loop {
        use std::cmp::Ordering::{Equal, Greater, Less};
        let order = match (&o, &n) {
            (None, None) => break,
            (Some(_), None) => Less,
            (None, Some(_)) => Greater,
            (Some(a), Some(b)) => a.0.cmp(&b.0),
        };
        // The clip as the last build planned it, and as the plan has it now.
        let was = if order != Greater { o.take() } else { None };
        let now = if order != Less { n.take() } else { None };
        let differs = match (&was, &now) {
            (Some((_, a)), Some((_, b))) => a != b,
            _ => true,
        };
        if differs {
            let uid = &String::from_utf8_lossy(&was.as_ref().or(now.as_ref()).expect("one side").0).into_owned();
            match order {
                Less => out.removed.add(uid, NAMED),
                Greater => out.added.add(uid, NAMED),
                Equal => out.changed.add(uid, NAMED),
            }
            for (sign, (_, (video, split, _))) in [(-1, &was), (1, &now)].into_iter().filter_map(|(s, c)| c.as_ref().map(|c| (s, c))) {
                out.shards.insert(shard(video, split));
                *rows.entry(split.clone()).or_default() += sign;
            }
        }
        if was.is_some() {
            o = next_old()?;
        }
        if now.is_some() {
            n = next_new()?;
        }
    }
    // Where the rows planned now move a split's shard count, every shard of it is rewritten. The
    // planned rows stand for the written ones (a clip the build drops still counts).
    for split in Split::ALL.map(Split::name) {
        let was = header.shards.get(split).map_or(0, |s| s.0);
        let planned = rows.get(split).copied().unwrap_or(0).max(0) as usize;
        let now = if planned == 0 { 0 } else { shard_count(planned, rows_per_shard) };
        if was != now {
            out.resharded.push(format!("{split}: {was} -> {now} shards"));
        }
    }
    Ok(out)
}

/// The freshness in one paragraph, as `status` prints it.
pub fn render(f: &Freshness) -> String {
    if !f.recorded {
        return "dataset: no record of the last build's plan (build once with this egohafl to have one)\n".into();
    }
    if f.fresh() {
        return "dataset: fresh (the plan's clips are the ones the dataset was built from)\n".into();
    }
    let mut s = format!(
        "dataset: {} caption row(s) added, {} changed, {} removed since the last build: a build rewrites {} shard(s)\n",
        f.added.clips,
        f.changed.clips,
        f.removed.clips,
        f.shards.len()
    );
    for (what, c) in [("added", &f.added), ("changed", &f.changed), ("removed", &f.removed)] {
        if c.clips > 0 {
            s += &format!("  {what} ({}): {}\n", c.clips, c.named());
        }
    }
    for sh in &f.shards {
        s += &format!("  would rewrite {sh}\n");
    }
    for r in &f.resharded {
        s += &format!("  {r}: every shard of it is rewritten\n");
    }
    s
}
