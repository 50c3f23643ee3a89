//! window: a clip's annotated window and its frame times. A caption row's window is `clip_seconds`
//! from its start; a listed window is the list's, and one `clip_seconds` long to within
//! [`SAME_WINDOW_SECONDS`] is the config's window exactly, so a list made from a build plans that
//! build's frame times (lists hold times as text or float32).

/// How far a listed window's length may be from `clip_seconds` and still be that window (1 µs: far
/// below a frame, above float32's rounding of times up to hours).
pub const SAME_WINDOW_SECONDS: f64 = 1e-6;

/// Centres of `n` equal segments of `[start, start + len)`.
pub fn frame_times(start: f64, len: f64, n: usize) -> Vec<f64> {
    (0..n).map(|k| start + (k as f64 + 0.5) * len / n as f64).collect()
}

/// A window `[ws, we)`'s end and length: `ws + clip_seconds` and `clip_seconds` when it is that long to
/// within [`SAME_WINDOW_SECONDS`], else as given.
pub fn window_of(ws: f64, we: f64, clip_seconds: f64) -> (f64, f64) {
    if (we - ws - clip_seconds).abs() <= SAME_WINDOW_SECONDS {
        (ws + clip_seconds, clip_seconds)
    } else {
        (we, we - ws)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_listed_window_of_clip_seconds_is_the_configs_window_exactly() {
        // 12.3 + 3.0 - 12.3 is 3.0000000000000018: the build's window, and its frame times.
        let (we, len) = window_of(12.3, 12.3 + 3.0, 3.0);
        assert_eq!((we, len), (12.3 + 3.0, 3.0));
        assert_eq!(frame_times(12.3, len, 16), frame_times(12.3, 3.0, 16));
        // float32 times of a release list: still the 3-s window.
        assert_eq!(window_of(12.3f32 as f64, 15.3f32 as f64, 3.0).1, 3.0);
        // SFHand's 3.05-s window stays as listed.
        let (we, len) = window_of(3.0, 6.05, 3.0);
        assert_eq!(we, 6.05);
        assert!((len - 3.05).abs() < 1e-12);
    }

    #[test]
    fn sixteen_centres_of_a_three_second_window() {
        let t = frame_times(10.0, 3.0, 16);
        assert_eq!(t.len(), 16);
        assert!((t[0] - 10.09375).abs() < 1e-12);
        assert!((t[15] - 12.90625).abs() < 1e-12);
        assert!(t.windows(2).all(|w| (w[1] - w[0] - 0.1875).abs() < 1e-12));
    }
}
