//! batch: the reconstruct stage's crop flow, from the workers that decode a tracking unit to the one
//! reconstructor, and its cached value ([`UnitRecon`], `cache/reconstruct/`). A worker cuts HaMeR crops
//! while a frame is in hand and groups them, in frame order, into batches of `batch_size` within one
//! tracking unit (the last batch of a unit may be short), so a batch's make-up depends only on the unit,
//! never on the thread count. Full batches go through a channel of `queue_batches`; a worker with one
//! more waits. What is held is therefore bounded by the configuration, not by the video:
//! `batch_size x (queue_batches + 1 + workers)` crops of 0.79 MB, whatever the video's length.
//!
//! The stage runs through two [`Stage`] impls, its two steps: [`ReconstructInfer`] (the batches through
//! the model, on the reconstructor's thread) and [`ReconstructStore`] (each unit's entry settled and
//! stored, in plan order). A unit's side of it while its frames are decoded is a [`ReconUnit`].

use super::crop::{hamer_crop_with, CropKernel};
use super::LazyReconstructor;
use crate::cache::{CacheError, UnitEntry, WorkDir};
use crate::decode::Frame;
use crate::detect::Hand;
use crate::report::StageCounters;
use crate::runtime::ModelError;
use crate::stage::{Stage, StageName};
use crate::track::Track;
use std::collections::BTreeMap;
use std::sync::mpsc::{Receiver, SyncSender};

pub use super::cached::UnitRecon;

/// One hand's crop, 3x256x256 CHW.
pub struct CropItem {
    pub frame_index: i64,
    pub hand: usize,
    pub is_right: bool,
    pub pixels: Vec<f32>,
}

/// Crops of one unit (`job`, the caller's number for it).
pub struct CropBatch {
    pub job: usize,
    pub items: Vec<CropItem>,
}

/// Groups one unit's crops into batches and sends each as it fills.
pub struct Batcher<'a> {
    job: usize,
    size: usize,
    tx: &'a SyncSender<CropBatch>,
    buf: Vec<CropItem>,
    /// Crops sent so far.
    sent: u64,
    /// Seconds spent cutting crops (reconstruct's work, on the decoding worker; the waits on a full
    /// queue are not counted: that time is the model's, which the inference thread counts).
    crop_seconds: f64,
}

impl<'a> Batcher<'a> {
    pub fn new(job: usize, size: usize, tx: &'a SyncSender<CropBatch>) -> Self {
        Self { job, size: size.max(1), tx, buf: Vec::new(), sent: 0, crop_seconds: 0.0 }
    }

    /// Cuts the crop of every hand on a decoded frame (HaMeR's crop with `kernel`) and queues it.
    pub fn cut(&mut self, frame: &Frame, hands: &[Hand], kernel: CropKernel) {
        for (j, h) in hands.iter().enumerate() {
            let t = std::time::Instant::now();
            let pixels = hamer_crop_with(&frame.image, h.box_center, h.box_size, h.is_right, kernel);
            self.crop_seconds += t.elapsed().as_secs_f64();
            self.push(CropItem { frame_index: frame.index, hand: j, is_right: h.is_right, pixels });
        }
    }

    pub fn push(&mut self, item: CropItem) {
        self.buf.push(item);
        if self.buf.len() >= self.size {
            self.flush();
        }
    }

    fn flush(&mut self) {
        if self.buf.is_empty() {
            return;
        }
        let items = std::mem::take(&mut self.buf);
        self.sent += items.len() as u64;
        // The receiver lives until every sender is gone; a closed channel means the build is ending.
        let _ = self.tx.send(CropBatch { job: self.job, items });
    }

    /// Sends the last, short batch; returns the crops sent and the seconds spent cutting them.
    pub fn finish(mut self) -> (u64, f64) {
        self.flush();
        (self.sent, self.crop_seconds)
    }
}

/// Runs every batch received through the reconstructor, filing results by unit. After a model error
/// the remaining batches are drained unrun (so no worker waits forever) and the error is returned.
pub fn reconstruct_batches(rec: &mut LazyReconstructor, rx: Receiver<CropBatch>) -> Result<BTreeMap<usize, UnitRecon>, ModelError> {
    let mut out: BTreeMap<usize, UnitRecon> = BTreeMap::new();
    let mut failure = None;
    for batch in rx {
        if failure.is_some() {
            continue;
        }
        let jobs: Vec<(&[f32], bool)> = batch.items.iter().map(|c| (c.pixels.as_slice(), c.is_right)).collect();
        // The export is opened by the first batch that needs it.
        match rec.get().and_then(|r| r.run(&jobs)) {
            Ok(results) => {
                let unit = out.entry(batch.job).or_default();
                for (c, r) in batch.items.iter().zip(results) {
                    unit.insert((c.frame_index, c.hand), r);
                }
            }
            Err(e) => failure = Some(e),
        }
    }
    match failure {
        Some(e) => Err(e),
        None => Ok(out),
    }
}

/// The reconstruct stage's inference, on its own thread: a chunk's crop batches in, each unit's new
/// reconstructions out (by job). Its seconds are the model's own time: between batches it waits on the
/// workers that decode, and that wait is theirs.
pub struct ReconstructInfer<'r>(pub &'r mut LazyReconstructor);

impl Stage for ReconstructInfer<'_> {
    const NAME: StageName = StageName::Reconstruct;
    const TIMED_BY_DRIVER: bool = false;
    type Input<'i> = Receiver<CropBatch>;
    type Output<'i> = BTreeMap<usize, UnitRecon>;
    type Error = ModelError;
    fn run<'i>(&mut self, rx: Receiver<CropBatch>, counters: &mut StageCounters) -> Result<Self::Output<'i>, ModelError> {
        let before = self.0.infer_seconds();
        let out = reconstruct_batches(self.0, rx);
        counters.seconds += self.0.infer_seconds() - before;
        out
    }
}

/// One unit's reconstructions while its frames go by: the entry loaded (empty when none loaded), and
/// the crops of the hands on its picked frames cut into batches when the unit's hands are made again.
pub struct ReconUnit<'a> {
    have: UnitRecon,
    loaded: bool,
    batcher: Option<Batcher<'a>>,
    kernel: CropKernel,
}

impl<'a> ReconUnit<'a> {
    /// A unit's entry as loaded (`None`: missing or damaged, so one is stored once the unit is done).
    pub fn new(loaded: Option<UnitRecon>, kernel: CropKernel) -> Self {
        Self { loaded: loaded.is_some(), have: loaded.unwrap_or_default(), batcher: None, kernel }
    }
    /// Whether an entry loaded.
    pub fn loaded(&self) -> bool {
        self.loaded
    }
    /// Whether the entry lacks (or has more than) the hands a cached track's picked frames need: then
    /// all of them are made again, and the frames must be decoded again for their crops.
    pub fn lacks(&self, track: &Track, targets: &[f64]) -> bool {
        super::cached::plan_unit(track, &self.have, targets) != super::cached::ReconPlan::Fresh
    }
    /// Sends the crops of the frames that go by to the reconstructor, in `batcher`'s batches.
    pub fn send_to(&mut self, batcher: Batcher<'a>) {
        self.batcher = Some(batcher);
    }
    /// One picked frame with its hands (the detect stage's `on_pick`): their crops, when sending.
    pub fn cut(&mut self, frame: &Frame, hands: &[Hand]) {
        if let Some(b) = self.batcher.as_mut() {
            b.cut(frame, hands, self.kernel);
        }
    }
    /// The unit's frames have gone by: what it holds and what it sent (the needed hands not sent were
    /// served from the entry).
    pub fn finish(self, track: &Track, targets: &[f64]) -> UnitHands {
        let (crops_sent, crop_seconds) = self.batcher.map(Batcher::finish).unwrap_or_default();
        let needed = super::cached::needed_hands(track, targets).len() as u64;
        UnitHands { hands: self.have, loaded: self.loaded, crops_sent, cached: needed.saturating_sub(crops_sent), crop_seconds }
    }
}

/// A unit's reconstructions once its frames went by, until the reconstruct stage closes it.
#[derive(Debug, Default)]
pub struct UnitHands {
    /// The entry's hands; once closed, exactly the unit's reconstructions.
    pub hands: UnitRecon,
    /// Whether an entry loaded (else one is stored, even empty).
    pub loaded: bool,
    /// Crops the unit sent to inference, and needed hands whose reconstruction was cached.
    pub crops_sent: u64,
    pub cached: u64,
    /// Seconds its crops took to cut (on the decoding worker).
    pub crop_seconds: f64,
}

/// One finished unit, as the reconstruct stage closes it.
pub struct UnitDone<'i> {
    pub video: &'i str,
    /// The unit's reconstruct entry (its key and parts).
    pub entry: &'i UnitEntry,
    /// The digest of the unit's targets, kept in the entry's record (so `status` needs no load).
    pub targets: &'i str,
    pub unit: &'i mut UnitHands,
    /// This run's reconstructions of the unit when it was decoded: then they are the entry, whole.
    pub fresh: Option<Option<UnitRecon>>,
}

/// The reconstruct stage's close of each unit, in plan order once a chunk's inference is done: a decoded
/// unit's entry becomes exactly the hands just reconstructed (never a mix of two builds' batches), and
/// an entry that changed or did not load is stored. Counts crops reconstructed and hands served from
/// cache, and the seconds the unit's crops took to cut.
pub struct ReconstructStore<'w>(pub &'w WorkDir);

impl Stage for ReconstructStore<'_> {
    const NAME: StageName = StageName::Reconstruct;
    /// Storing is small beside inference, whose seconds [`ReconstructInfer`] counts.
    const TIMED_BY_DRIVER: bool = false;
    type Input<'i> = UnitDone<'i>;
    type Output<'i> = ();
    type Error = CacheError;
    fn run<'i>(&mut self, u: Self::Input<'i>, counters: &mut StageCounters) -> Result<Self::Output<'i>, CacheError> {
        let decoded = u.fresh.is_some();
        if let Some(fresh) = u.fresh {
            u.unit.hands = fresh.unwrap_or_default();
        }
        if decoded || !u.unit.loaded {
            self.0.store(&u.entry.key, &u.entry.parts, u.video, &u.unit.hands, Some(u.targets))?;
        } else {
            // The same hands serve these targets too: the record says so, for the next `status`.
            self.0.note_targets::<UnitRecon>(&u.entry.key, u.targets)?;
        }
        counters.kept += u.unit.crops_sent;
        counters.cached += u.unit.cached;
        counters.seconds += u.unit.crop_seconds;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn item(i: i64) -> CropItem {
        CropItem { frame_index: i, hand: 0, is_right: true, pixels: vec![i as f32] }
    }

    #[test]
    fn batches_are_cut_in_frame_order_at_the_batch_size_with_a_short_last_one() {
        let (tx, rx) = std::sync::mpsc::sync_channel::<CropBatch>(1);
        let worker = std::thread::spawn(move || {
            let mut b = Batcher::new(7, 3, &tx);
            for i in 0..8 {
                b.push(item(i));
            }
            b.finish()
        });
        // A queue of one: the worker waits on each further batch until this side takes one.
        let got: Vec<(usize, Vec<i64>)> = rx.iter().map(|b| (b.job, b.items.iter().map(|c| c.frame_index).collect())).collect();
        assert_eq!(worker.join().unwrap().0, 8);
        assert_eq!(got, vec![(7, vec![0, 1, 2]), (7, vec![3, 4, 5]), (7, vec![6, 7])]);
    }
}
