//! One pass over a tracking unit's frames: the tracker's state, what it records, and the frames held
//! for backward tracking (a hand acquired late is tracked back over them before they are handed on).
//! [`run_unit`] decodes the unit and drives the pass; see the parent module for the contract.

use super::{pick_in, Track, TrackError, TrackFrame, TrackUnit};
use crate::config::TrackScope;
use crate::decode::{sample, Decoder, Event, Flow, Frame, Segment};
use crate::detect::{next_roi, same_hand, DetectCounts, Hand, HandDetector, Tracker};
use crate::runtime::ModelError;
use std::collections::VecDeque;
use std::time::Instant;

/// Where a pass takes its hands from: the tracker, or an earlier pass's track (to cut crops again).
pub enum Hands<'a> {
    Detect(&'a mut HandDetector),
    Replay(&'a Track),
}

/// Where a held frame's hands live: in the recorded track, or (pre-roll and post-roll frames) with
/// the frame.
enum Slot {
    Kept(usize),
    Unrecorded(Vec<Hand>),
}

/// A tracked frame kept for backward tracking: until it leaves the hold, a hand acquired later may
/// still be added to it, so a picked frame is handed to `on_pick` only when it leaves.
struct Held {
    frame: Frame,
    slot: Slot,
    picked: bool,
}

/// One pass over a unit's frames: the tracker's state and what it has recorded.
struct Pass<'u, 'h, 'c> {
    unit: &'u TrackUnit,
    fps: f64,
    hands: Hands<'h>,
    tracker: Tracker,
    frames: Vec<TrackFrame>,
    /// The latest tracked frames, oldest first, at most `hold_frames`.
    held: VecDeque<Held>,
    hold_frames: usize,
    failure: Option<ModelError>,
    detect_seconds: f64,
    /// Seconds in `on_pick` (a later stage's work on the frame: reconstruct's crops), not decode's.
    pick_seconds: f64,
    /// Frames tracked before the unit's kept range (its pre-roll).
    preroll_frames: u32,
    /// A frame at or after the unit's end was recorded: later frames are its post-roll.
    past_end: bool,
    /// The frame last handed to `on_pick` (picks come in frame order, and a frame is picked again
    /// only by the next event: as the previous frame once the next one is seen).
    last_pick: Option<i64>,
    on_pick: &'c mut dyn FnMut(&Frame, &[Hand]),
}

impl Pass<'_, '_, '_> {
    fn hands_of<'a>(frames: &'a mut [TrackFrame], slot: &'a mut Slot) -> &'a mut Vec<Hand> {
        match slot {
            Slot::Kept(i) => &mut frames[*i].hands,
            Slot::Unrecorded(h) => h,
        }
    }

    /// The oldest held frame leaves the hold: its hands are final, so a pick of it is handed on now.
    fn release_oldest(&mut self) {
        let Some(mut h) = self.held.pop_front() else { return };
        if h.picked {
            let t = Instant::now();
            let hands = Self::hands_of(&mut self.frames, &mut h.slot);
            (self.on_pick)(&h.frame, hands);
            self.pick_seconds += t.elapsed().as_secs_f64();
        }
    }

    /// Every held frame leaves (the unit ends, or the current frame holds `max_hands` hands, so no
    /// hand found later can be tracked back past it).
    fn release_all(&mut self) {
        while !self.held.is_empty() {
            self.release_oldest();
        }
    }

    /// Tracks the hand newly acquired on the current frame backwards over the held frames, newest
    /// first, adding it to each until the landmark model loses it, it meets a hand already there (by
    /// ROI overlap, or lying on one of its side), or a frame holds `max_hands` hands.
    fn backtrack(det: &mut HandDetector, held: &mut VecDeque<Held>, frames: &mut [TrackFrame], acquired: &Hand) -> Result<(), ModelError> {
        let mut roi = next_roi(acquired);
        for h in held.iter_mut().rev() {
            let hands = Self::hands_of(frames, &mut h.slot);
            if hands.len() >= det.max_hands() {
                break;
            }
            let Some(hand) = det.hand_in(&h.frame.image, &roi)? else { break };
            let next = next_roi(&hand);
            let there: Vec<_> = hands.iter().map(next_roi).collect();
            if same_hand(&next, &there) {
                break;
            }
            if crate::detect::duplicate_of(&hand, hands) {
                det.counts.duplicates += 1;
                break;
            }
            hands.push(hand);
            det.counts.backtracked += 1;
            roi = next;
        }
        Ok(())
    }

    /// Tracks one frame; records it unless it lies in the pre-roll; tracks hands acquired on it back
    /// over the held frames; holds it.
    fn detect(&mut self, f: &Frame) {
        let Hands::Detect(det) = &mut self.hands else { return };
        let t = Instant::now();
        let kept = !self.past_end && (f.time >= self.unit.keep_from - 1.0 / self.fps || self.unit.scope == TrackScope::Sampled);
        let tracked = det.track(&f.image, &mut self.tracker).and_then(|tracked| {
            for &i in &tracked.acquired {
                Self::backtrack(det, &mut self.held, &mut self.frames, &tracked.hands[i])?;
            }
            Ok((tracked.hands.len() >= det.max_hands(), tracked.hands))
        });
        self.detect_seconds += t.elapsed().as_secs_f64();
        let (full, mut hands) = match tracked {
            Ok(v) => v,
            Err(e) => {
                self.failure = Some(e);
                return;
            }
        };
        hands.shrink_to_fit();
        let slot = if kept {
            self.past_end = f.time >= self.unit.end;
            self.frames.push(TrackFrame { index: f.index, time: f.time, hands });
            Slot::Kept(self.frames.len() - 1)
        } else {
            self.preroll_frames += u32::from(!self.past_end);
            Slot::Unrecorded(hands)
        };
        if self.hold_frames > 0 {
            self.held.push_back(Held { frame: f.clone(), slot, picked: false });
            if full {
                self.release_all();
            } else if self.held.len() > self.hold_frames {
                self.release_oldest();
            }
        }
    }

    /// Whether the post-roll can no longer change what the unit recorded: past the unit's end, no
    /// recorded frame is held any more (each aged out of the backtracking reach, or was released by a
    /// frame holding `max_hands` hands, past which nothing is tracked back), so decoding stops there.
    fn post_roll_done(&self) -> bool {
        self.past_end && self.unit.postroll > 0.0 && !self.held.iter().any(|h| matches!(h.slot, Slot::Kept(_)))
    }

    fn visit(&mut self, ev: Event) -> Flow {
        if self.failure.is_some() {
            return Flow::Stop;
        }
        let sampled = self.unit.scope == TrackScope::Sampled;
        match ev {
            Event::SegmentStart(_) => {
                self.release_all();
                self.tracker.reset()
            }
            Event::Frame(f) if !sampled => {
                self.detect(f);
                if self.post_roll_done() {
                    return Flow::Stop;
                }
            }
            Event::Frame(_) => {}
            Event::Pick { frame, ids } => {
                if self.last_pick == Some(frame.index) {
                    return Flow::Continue;
                }
                self.last_pick = Some(frame.index);
                if sampled {
                    self.detect(frame);
                }
                let source: &[TrackFrame] = match &self.hands {
                    Hands::Replay(t) => &t.frames,
                    Hands::Detect(_) => &self.frames,
                };
                // Only a frame the track's own rule picks (the same frame, decided the same way).
                let Some(tf) = ids.iter().filter_map(|&i| pick_in(source, self.fps, self.unit.targets[i])).find(|f| f.index == frame.index)
                else {
                    return Flow::Continue;
                };
                // A held frame may still gain hands: it is handed on when it leaves the hold.
                if let Some(h) = self.held.iter_mut().find(|h| h.frame.index == frame.index) {
                    h.picked = true;
                    return Flow::Continue;
                }
                let t = Instant::now();
                (self.on_pick)(frame, &tf.hands);
                self.pick_seconds += t.elapsed().as_secs_f64();
            }
        }
        Flow::Continue
    }
}

/// Decodes one unit; with [`Hands::Detect`] tracks it and returns its track, with [`Hands::Replay`]
/// decodes only around its picked frames and returns a track with no frames (the pass's figures). `on_pick(frame, hands)` is
/// called once per picked frame, with the hands [`Track::pick`] gives it; `tick` once per decoded frame
/// (for progress).
pub fn run_unit(
    path: &std::path::Path,
    unit: &TrackUnit,
    (short_side, decoder_threads): (u32, usize),
    hands: Hands,
    on_pick: &mut dyn FnMut(&Frame, &[Hand]),
    tick: &dyn Fn(),
) -> Result<Track, TrackError> {
    let t0 = Instant::now();
    let mut dec = Decoder::open(path, short_side, decoder_threads)?;
    let (width, height) = dec.out_size();
    let fps = dec.fps();
    let seg = match (&hands, unit.targets.first(), unit.targets.last()) {
        // Around the picked frames only: half a second ahead is well before any frame a pick could use.
        (Hands::Replay(_), Some(&a), Some(&b)) => Segment { start: (a - 0.5).max(unit.start), end: b, ..unit.segment() },
        _ => unit.segment(),
    };
    let (before, hold_frames) = match &hands {
        Hands::Detect(det) => (det.counts, if unit.scope == TrackScope::Sampled { 0 } else { det.backtrack_frames(fps) }),
        Hands::Replay(_) => (DetectCounts::default(), 0),
    };
    let mut pass = Pass {
        unit,
        fps,
        hands,
        tracker: Tracker::default(),
        frames: Vec::new(),
        held: VecDeque::new(),
        hold_frames,
        failure: None,
        detect_seconds: 0.0,
        pick_seconds: 0.0,
        preroll_frames: 0,
        past_end: false,
        last_pick: None,
        on_pick,
    };
    sample(&mut dec, std::slice::from_ref(&seg), &mut |ev| {
        if let Event::Frame(_) = ev {
            tick();
        }
        pass.visit(ev)
    })?;
    if pass.failure.is_none() {
        pass.release_all();
    }
    if let Some(e) = pass.failure {
        return Err(e.into());
    }
    let (decoded_frames, corrupt_packets) = (dec.decoded_frames, dec.corrupt_packets);
    // Decode's own seconds: the pass's, less the detector's and the picks' (a later stage's work).
    let detect_seconds = pass.detect_seconds;
    let decode_seconds = (t0.elapsed().as_secs_f64() - detect_seconds - pass.pick_seconds).max(0.0);
    let det = match pass.hands {
        // A replay records nothing: its frames are the cached track's; its figures are the pass's.
        Hands::Replay(_) => return Ok(Track { width, height, fps, decoded_frames, corrupt_packets, decode_seconds, ..Track::default() }),
        Hands::Detect(det) => det,
    };
    let mut frames = pass.frames;
    frames.sort_by(|a, b| a.time.total_cmp(&b.time));
    let counts = det.counts.since(&before);
    let preroll_frames = (unit.scope == TrackScope::Window && unit.start < unit.keep_from).then_some(pass.preroll_frames);
    Ok(Track { width, height, fps, frames, counts, decoded_frames, corrupt_packets, preroll_frames, decode_seconds, detect_seconds })
}
