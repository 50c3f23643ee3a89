//! values: the numbers a distribution is drawn from, held in a file rather than in memory, and their
//! exact order statistics. A [`Values`] buffers up to [`BUFFERED`] records and then appends them to an
//! anonymous temporary file (unlinked from the start); [`Values::order_stats`] finds the k-th smallest
//! values exactly by a radix select over the values' ordered bit patterns (four passes over the file,
//! 16 bits each, a 65,536-bucket count per rank asked for). Memory: the buffer and the counts, whatever
//! the number of values; time: a few sequential reads of the file.

use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Seek, Write};
use std::path::{Path, PathBuf};

/// Records held in memory before they move to the file.
const BUFFERED: usize = 1 << 16;

/// Records of `N` numbers each (a value, or a pair that is drawn together), in push order.
pub struct Values<const N: usize> {
    dir: PathBuf,
    buf: Vec<[f64; N]>,
    file: Option<BufWriter<File>>,
    len: u64,
}

/// A value's bits, ordered as the values are (negative values flipped).
fn key(v: f64) -> u64 {
    let b = v.to_bits();
    if b >> 63 == 1 {
        !b
    } else {
        b | (1 << 63)
    }
}

fn from_key(k: u64) -> f64 {
    if k >> 63 == 1 {
        f64::from_bits(k & !(1 << 63))
    } else {
        f64::from_bits(!k)
    }
}

impl<const N: usize> Values<N> {
    /// Values whose file (when they need one) is made in `dir`.
    pub fn new(dir: &Path) -> Self {
        Values { dir: dir.to_path_buf(), buf: Vec::new(), file: None, len: 0 }
    }

    pub fn len(&self) -> u64 {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Adds one record; records holding a number that is not finite are not kept (none is written).
    pub fn push(&mut self, r: [f64; N]) -> io::Result<()> {
        if r.iter().any(|v| !v.is_finite()) {
            return Ok(());
        }
        self.buf.push(r);
        self.len += 1;
        if self.buf.len() >= BUFFERED {
            self.spill()?;
        }
        Ok(())
    }

    fn spill(&mut self) -> io::Result<()> {
        if self.file.is_none() {
            self.file = Some(BufWriter::with_capacity(1 << 20, tempfile::tempfile_in(&self.dir)?));
        }
        let w = self.file.as_mut().expect("made above");
        for r in self.buf.drain(..) {
            for v in r {
                w.write_all(&v.to_le_bytes())?;
            }
        }
        Ok(())
    }

    /// Every record, in push order.
    pub fn for_each(&mut self, f: &mut dyn FnMut([f64; N])) -> io::Result<()> {
        if let Some(w) = self.file.as_mut() {
            w.flush()?;
            let mut file = w.get_ref().try_clone()?;
            file.rewind()?;
            let mut r = BufReader::with_capacity(1 << 20, file);
            let mut bytes = vec![0u8; 8 * N];
            let in_file = self.len - self.buf.len() as u64;
            for _ in 0..in_file {
                r.read_exact(&mut bytes)?;
                let mut rec = [0.0; N];
                for (i, v) in rec.iter_mut().enumerate() {
                    *v = f64::from_le_bytes(bytes[8 * i..8 * i + 8].try_into().expect("8 bytes"));
                }
                f(rec);
            }
        }
        self.buf.iter().for_each(|r| f(*r));
        Ok(())
    }

    /// The `ranks`-th smallest values of field `field` (0-based ranks below [`Values::len`]), exactly.
    pub fn order_stats(&mut self, field: usize, ranks: &[u64]) -> io::Result<Vec<f64>> {
        let mut want: Vec<(u64, u64)> = ranks.iter().map(|&r| (0, r.min(self.len.saturating_sub(1)))).collect();
        if self.len == 0 {
            return Ok(vec![f64::NAN; ranks.len()]);
        }
        for pass in 0..4u32 {
            let shift = 48 - 16 * pass;
            let mut counts = vec![vec![0u64; 1 << 16]; want.len()];
            self.for_each(&mut |r| {
                let k = key(r[field]);
                for (i, (prefix, _)) in want.iter().enumerate() {
                    if pass == 0 || k >> (shift + 16) == *prefix {
                        counts[i][((k >> shift) & 0xffff) as usize] += 1;
                    }
                }
            })?;
            for (i, (prefix, rank)) in want.iter_mut().enumerate() {
                let mut below = 0;
                let digit = counts[i]
                    .iter()
                    .position(|&c| {
                        if *rank < below + c {
                            true
                        } else {
                            below += c;
                            false
                        }
                    })
                    .expect("the rank is below the count");
                *rank -= below;
                *prefix = (*prefix << 16) | digit as u64;
            }
        }
        Ok(want.into_iter().map(|(k, _)| from_key(k)).collect())
    }

    /// NumPy's linear-interpolation quantiles (`numpy.quantile(x, q)`, the default method) of `field`.
    pub fn quantiles(&mut self, field: usize, qs: &[f64]) -> io::Result<Vec<f64>> {
        let n = self.len;
        if n == 0 {
            return Ok(vec![f64::NAN; qs.len()]);
        }
        let at: Vec<(u64, f64)> = qs
            .iter()
            .map(|q| {
                let h = q.clamp(0.0, 1.0) * (n - 1) as f64;
                (h.floor() as u64, h - h.floor())
            })
            .collect();
        let mut ranks: Vec<u64> = at.iter().flat_map(|&(lo, _)| [lo, (lo + 1).min(n - 1)]).collect();
        ranks.sort_unstable();
        ranks.dedup();
        let got = self.order_stats(field, &ranks)?;
        let value = |r: u64| got[ranks.binary_search(&r).expect("asked for")];
        Ok(at
            .into_iter()
            .map(|(lo, t)| {
                let (a, b) = (value(lo), value((lo + 1).min(n - 1)));
                if t == 0.0 {
                    a
                } else if t >= 0.5 {
                    b - (b - a) * (1.0 - t)
                } else {
                    a + (b - a) * t
                }
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn order_statistics_are_exact_past_the_buffer() {
        let dir = tempfile::tempdir().unwrap();
        let mut v = Values::<1>::new(dir.path());
        // Negative, zero, repeated and tiny values; more than one buffer, so most of them are in the file.
        let mut all: Vec<f64> = (0..200_003u64).map(|i| ((i * 7919) % 100_003) as f64 / 37.0 - 1000.0).collect();
        all.extend([0.0, -0.0, 1e-300, -1e-300, 5.0, 5.0, 5.0]);
        for &x in &all {
            v.push([x]).unwrap();
        }
        v.push([f64::NAN]).unwrap();
        assert_eq!(v.len(), all.len() as u64, "a value that is not finite is not kept");
        let mut sorted = all.clone();
        sorted.sort_by(f64::total_cmp);
        let ranks = [0, 1, 100_000, 100_001, 200_009, all.len() as u64 - 1];
        let got = v.order_stats(0, &ranks).unwrap();
        for (r, g) in ranks.iter().zip(got) {
            assert_eq!(g, sorted[*r as usize], "rank {r}");
        }
        // NumPy's median of an even count: the mean of the two middle values.
        let q = v.quantiles(0, &[0.5, 0.05]).unwrap();
        let n = sorted.len();
        let mid = (sorted[(n - 1) / 2] + sorted[n / 2]) / 2.0;
        assert!((q[0] - mid).abs() <= 1e-12 * mid.abs().max(1.0), "{} vs {mid}", q[0]);
        let h = 0.05 * (n - 1) as f64;
        let p5 = sorted[h.floor() as usize] + (sorted[h.floor() as usize + 1] - sorted[h.floor() as usize]) * (h - h.floor());
        assert!((q[1] - p5).abs() <= 1e-9, "{} vs {p5}", q[1]);
    }
}
