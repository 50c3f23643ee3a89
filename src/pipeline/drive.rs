//! drive: how the executor runs a [`Stage`]. A [`Driven`] stage holds the stage and the counters its
//! calls count into (made in the stage's unit), times each call unless the stage measures its own
//! ([`Stage::TIMED_BY_DRIVER`]), takes in the counters of copies that ran on worker threads (merged by
//! the caller in unit order), and files the total under [`Stage::NAME`] in the run's
//! [`StageReport`] when the stage is done. This is the one place a stage's counters are made, timed
//! and recorded.

use crate::report::{StageCounters, StageReport};
use crate::stage::Stage;
use std::time::Instant;

/// A stage and what its calls have counted so far.
pub struct Driven<S: Stage> {
    stage: S,
    tally: Tally<S>,
}

impl<S: Stage> Driven<S> {
    pub fn new(stage: S) -> Self {
        Self { stage, tally: Tally::default() }
    }

    /// One call of the stage.
    pub fn run<'i>(&mut self, input: S::Input<'i>) -> Result<S::Output<'i>, S::Error> {
        let t = Instant::now();
        let out = self.stage.run(input, &mut self.tally.counters);
        if S::TIMED_BY_DRIVER {
            self.tally.counters.seconds += t.elapsed().as_secs_f64();
        }
        out
    }

    /// Adds the counters of a copy of this stage that ran elsewhere (a unit on a worker thread).
    pub fn absorb(&mut self, other: &StageCounters) {
        self.tally.absorb(other);
    }

    pub fn stage(&self) -> &S {
        &self.stage
    }

    /// The stage done: its counters, filed under its name.
    pub fn record(self, report: &mut StageReport) -> S {
        self.tally.record(report);
        self.stage
    }

    /// The stage done, its counters left unrecorded (a stage that did not run in this mode).
    pub fn into_stage(self) -> S {
        self.stage
    }

    /// The stage done, its counters handed back (a copy that ran on a worker thread).
    pub fn into_counters(self) -> StageCounters {
        self.tally.counters
    }
}

/// A stage's counters, made in its unit, with no stage in hand: what [`Driven`] counts into, and alone
/// the tally of a stage whose calls all run elsewhere (detect, one copy per unit on the worker
/// threads). Each copy's counters are absorbed in plan order; the total is filed under the stage's name.
pub struct Tally<S: Stage> {
    counters: StageCounters,
    stage: std::marker::PhantomData<fn() -> S>,
}

impl<S: Stage> Default for Tally<S> {
    fn default() -> Self {
        Self { counters: StageCounters::of(S::NAME), stage: std::marker::PhantomData }
    }
}

impl<S: Stage> Tally<S> {
    pub fn absorb(&mut self, other: &StageCounters) {
        debug_assert_eq!(other.unit, self.counters.unit, "{} absorbs its own counters", S::NAME);
        self.counters.merge(other);
    }

    pub fn record(self, report: &mut StageReport) {
        report.insert(S::NAME, self.counters);
    }
}

/// Runs a stage that is called once per build (inputs, plan, write) and files its counters.
pub fn once<'i, S: Stage>(stage: S, input: S::Input<'i>, report: &mut StageReport) -> Result<S::Output<'i>, S::Error> {
    let mut d = Driven::new(stage);
    let out = d.run(input)?;
    d.record(report);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::Reason;
    use crate::stage::StageName;

    /// Keeps the even numbers, drops the odd ones; measures no time of its own.
    struct Evens;
    impl Stage for Evens {
        const NAME: StageName = StageName::Detect;
        const TIMED_BY_DRIVER: bool = false;
        type Input<'i> = &'i [u64];
        type Output<'i> = Vec<&'i u64>;
        type Error = ();
        fn run<'i>(&mut self, input: Self::Input<'i>, c: &mut StageCounters) -> Result<Self::Output<'i>, ()> {
            let kept: Vec<&u64> = input.iter().filter(|x| *x % 2 == 0).collect();
            c.kept += kept.len() as u64;
            c.drop(Reason::FramesMissing, (input.len() - kept.len()) as u64);
            Ok(kept)
        }
    }

    #[test]
    fn calls_and_worker_copies_add_up_under_the_stages_name_in_its_unit() {
        let mut d = Driven::new(Evens);
        assert_eq!(d.run(&[1, 2, 4]).unwrap(), vec![&2, &4]);
        let mut worker = Driven::new(Evens);
        worker.run(&[3, 6]).unwrap();
        d.absorb(&worker.into_counters());
        let mut report = StageReport::default();
        d.record(&mut report);
        let mut tally = Tally::<Evens>::default();
        let mut elsewhere = Driven::new(Evens);
        elsewhere.run(&[8]).unwrap();
        tally.absorb(&elsewhere.into_counters());
        let mut other = StageReport::default();
        tally.record(&mut other);
        assert_eq!(other.get(StageName::Detect).map(|c| c.kept), Some(1));
        let c = report.get(StageName::Detect).expect("filed under its name");
        assert_eq!((c.kept, c.dropped_total(), c.unit), (3, 2, StageName::Detect.unit()));
        assert_eq!(c.seconds, 0.0, "a stage that times itself is not timed by the driver");
        assert!(report.get(StageName::Decode).is_none());
    }
}
