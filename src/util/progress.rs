//! progress: the frame bars of `build`/`annotate` and `export --videos`, whose length is an estimate
//! made before any frame is decoded (from durations and frame rates). Each piece of work (a tracking
//! unit, a video to encode) holds a [`Piece`] of the bar with its own estimate; a piece's ticks move
//! the bar, and when the piece ends (done, cached, failed) it settles what its estimate held and its
//! ticks did not. The bar grows when ticks pass its length, so it ends exactly at its total, never
//! short of it (839/844) or past it (842/841).

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::sync::atomic::{AtomicU64, Ordering};

/// A bar of frames on stderr (indicatif hides it off a terminal), or [`Bar::hidden`].
pub struct Bar {
    pb: ProgressBar,
}

impl Bar {
    /// A bar of `total` estimated frames on stderr, drawn as `template` (indicatif's template language).
    pub fn frames(total: u64, template: &str, prefix: String) -> Self {
        let pb = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
        pb.set_style(ProgressStyle::with_template(template).expect("a static template").progress_chars("=> "));
        pb.set_prefix(prefix);
        Bar { pb }
    }

    /// A bar that draws nothing (and still counts).
    pub fn hidden() -> Self {
        Bar { pb: ProgressBar::hidden() }
    }

    /// A piece of work estimated at `estimate` frames.
    pub fn piece(&self, estimate: u64) -> Piece<'_> {
        Piece { bar: self, estimate, seen: AtomicU64::new(0) }
    }

    pub fn set_message(&self, msg: String) {
        self.pb.set_message(msg);
    }

    /// Where the bar is and how long it is.
    pub fn state(&self) -> (u64, Option<u64>) {
        (self.pb.position(), self.pb.length())
    }

    pub fn finish_and_clear(&self) {
        self.pb.finish_and_clear();
    }

    fn advance(&self, n: u64) {
        self.pb.inc(n);
        if self.pb.length().is_some_and(|l| self.pb.position() > l) {
            self.pb.set_length(self.pb.position());
        }
    }
}

/// One piece of a [`Bar`]'s work: ticks as it goes, settles its estimate when dropped.
pub struct Piece<'a> {
    bar: &'a Bar,
    estimate: u64,
    seen: AtomicU64,
}

impl Piece<'_> {
    /// One frame done.
    pub fn tick(&self) {
        self.seen.fetch_add(1, Ordering::Relaxed);
        self.bar.advance(1);
    }
}

impl Drop for Piece<'_> {
    fn drop(&mut self) {
        let seen = self.seen.load(Ordering::Relaxed);
        if self.estimate > seen {
            self.bar.advance(self.estimate - seen);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bar_ends_at_its_total_whatever_its_pieces_did() {
        let bar = Bar::hidden();
        bar.pb.set_length(100);
        let ticks = |p: &Piece, n| (0..n).for_each(|_| p.tick());
        // Fewer frames than estimated (a replayed unit), none (a cached or failed one), more (an estimate short).
        {
            let p = bar.piece(50);
            ticks(&p, 40);
        }
        assert_eq!(bar.state(), (50, Some(100)));
        drop(bar.piece(20));
        assert_eq!(bar.state(), (70, Some(100)));
        {
            let p = bar.piece(30);
            ticks(&p, 37);
            assert_eq!(bar.state(), (107, Some(107)), "never past its end");
        }
        assert_eq!(bar.state(), (107, Some(107)), "a piece past its estimate settles nothing");
    }
}
