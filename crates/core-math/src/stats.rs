//! Descriptive statistics: mean, variance and standard deviation (sample and population),
//! Welford's numerically stable online accumulation, RMS, percentiles.
//!
//! Empty inputs (and a sample variance of one value) return `None` rather than NaN.
//!
//! ```
//! use core_math::stats::{Welford, mean, percentile};
//! let xs = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
//! assert_eq!(mean(&xs), Some(5.0));
//! let w: Welford = xs.iter().copied().collect();
//! assert_eq!(w.population_std(), Some(2.0));
//! assert_eq!(percentile(&xs, 50.0), Some(4.5));
//! ```

/// Which divisor a variance uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ddof {
    /// Divide by n.
    Population,
    /// Divide by n − 1 (Bessel's correction).
    Sample,
}

/// Arithmetic mean; `None` when empty.
pub fn mean(xs: &[f64]) -> Option<f64> {
    if xs.is_empty() {
        None
    } else {
        Some(xs.iter().sum::<f64>() / xs.len() as f64)
    }
}

/// Variance with the given divisor (two-pass, accurate); `None` if too few values.
pub fn variance(xs: &[f64], ddof: Ddof) -> Option<f64> {
    let m = mean(xs)?;
    let n = xs.len() as f64;
    let div = match ddof {
        Ddof::Population => n,
        Ddof::Sample if xs.len() > 1 => n - 1.0,
        Ddof::Sample => return None,
    };
    Some(xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / div)
}

/// Standard deviation (square root of [`variance`]).
pub fn std_dev(xs: &[f64], ddof: Ddof) -> Option<f64> {
    variance(xs, ddof).map(f64::sqrt)
}

/// Root mean square `√(Σx²/n)`; `None` when empty.
pub fn rms(xs: &[f64]) -> Option<f64> {
    if xs.is_empty() {
        None
    } else {
        Some((xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64).sqrt())
    }
}

/// The `p`-th percentile (0 ≤ p ≤ 100) by linear interpolation between order statistics
/// (NumPy's default `method='linear'`, Hyndman & Fan type 7). `None` when empty, when `p` is
/// outside [0, 100], or when a value is NaN.
pub fn percentile(xs: &[f64], p: f64) -> Option<f64> {
    let mut v = xs.to_vec();
    percentile_in_place(&mut v, p)
}

/// [`percentile`] that reorders `xs` instead of copying it.
pub fn percentile_in_place(xs: &mut [f64], p: f64) -> Option<f64> {
    if xs.is_empty() || !(0.0..=100.0).contains(&p) || xs.iter().any(|x| x.is_nan()) {
        return None;
    }
    let pos = p / 100.0 * (xs.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let frac = pos - lo as f64;
    let (_, &mut a, rest) = xs.select_nth_unstable_by(lo, f64::total_cmp);
    if frac == 0.0 || rest.is_empty() {
        return Some(a);
    }
    let b = rest.iter().copied().fold(f64::INFINITY, f64::min);
    Some(a + (b - a) * frac)
}

/// Median (the 50th [`percentile`]).
pub fn median(xs: &[f64]) -> Option<f64> {
    percentile(xs, 50.0)
}

/// Online mean and variance by Welford's algorithm; [`Welford::merge`] combines two
/// accumulators exactly (Chan et al.), so partial sums can run in parallel.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Welford {
    n: u64,
    mean: f64,
    m2: f64,
}

impl Welford {
    /// An empty accumulator.
    pub fn new() -> Self {
        Self::default()
    }
    /// Adds one value.
    pub fn push(&mut self, x: f64) {
        self.n += 1;
        let d = x - self.mean;
        self.mean += d / self.n as f64;
        self.m2 += d * (x - self.mean);
    }
    /// Combines another accumulator into this one.
    pub fn merge(&mut self, other: &Welford) {
        if other.n == 0 {
            return;
        }
        if self.n == 0 {
            *self = *other;
            return;
        }
        let n = self.n + other.n;
        let d = other.mean - self.mean;
        self.mean += d * other.n as f64 / n as f64;
        self.m2 += other.m2 + d * d * (self.n as f64 * other.n as f64) / n as f64;
        self.n = n;
    }
    /// Number of values.
    pub fn count(&self) -> u64 {
        self.n
    }
    /// Mean; `None` when empty.
    pub fn mean(&self) -> Option<f64> {
        (self.n > 0).then_some(self.mean)
    }
    /// Variance with the given divisor.
    pub fn variance(&self, ddof: Ddof) -> Option<f64> {
        match ddof {
            Ddof::Population if self.n > 0 => Some(self.m2 / self.n as f64),
            Ddof::Sample if self.n > 1 => Some(self.m2 / (self.n - 1) as f64),
            _ => None,
        }
    }
    /// Population standard deviation.
    pub fn population_std(&self) -> Option<f64> {
        self.variance(Ddof::Population).map(f64::sqrt)
    }
    /// Sample standard deviation.
    pub fn sample_std(&self) -> Option<f64> {
        self.variance(Ddof::Sample).map(f64::sqrt)
    }
}

impl FromIterator<f64> for Welford {
    fn from_iter<I: IntoIterator<Item = f64>>(iter: I) -> Self {
        let mut w = Welford::new();
        for x in iter {
            w.push(x);
        }
        w
    }
}

impl Extend<f64> for Welford {
    fn extend<I: IntoIterator<Item = f64>>(&mut self, iter: I) {
        for x in iter {
            self.push(x);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn empty_and_single() {
        assert_eq!(mean(&[]), None);
        assert_eq!(variance(&[1.0], Ddof::Sample), None);
        assert_eq!(variance(&[1.0], Ddof::Population), Some(0.0));
        assert_eq!(percentile(&[], 10.0), None);
        assert_eq!(percentile(&[1.0], 101.0), None);
        assert_eq!(percentile(&[1.0, f64::NAN], 50.0), None);
        assert_eq!(Welford::new().mean(), None);
    }

    #[test]
    fn percentiles_like_numpy() {
        // numpy.percentile([1, 2, 3, 4, 10], [0, 10, 25, 50, 90, 100])
        //   = [1.0, 1.4, 2.0, 3.0, 7.6, 10.0]
        let xs = [10.0, 1.0, 3.0, 2.0, 4.0];
        for (p, want) in [
            (0.0, 1.0),
            (10.0, 1.4),
            (25.0, 2.0),
            (50.0, 3.0),
            (90.0, 7.6),
            (100.0, 10.0),
        ] {
            let got = percentile(&xs, p).unwrap();
            assert!((got - want).abs() < 1e-12, "p{p}: {got} vs {want}");
        }
    }

    #[test]
    fn welford_is_stable_with_a_large_offset() {
        // Naïve Σx² − n·mean² loses everything here; Welford keeps the variance of 1, 2, 3.
        let xs = [1e9 + 1.0, 1e9 + 2.0, 1e9 + 3.0];
        let w: Welford = xs.iter().copied().collect();
        assert!((w.variance(Ddof::Sample).unwrap() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn rms_of_a_square_wave() {
        assert_eq!(rms(&[3.0, -3.0, 3.0, -3.0]), Some(3.0));
    }

    proptest! {
        #[test]
        fn welford_matches_two_pass(xs in prop::collection::vec(-1e3f64..1e3, 2..200), split in 0usize..200) {
            let w: Welford = xs.iter().copied().collect();
            let two = variance(&xs, Ddof::Sample).unwrap();
            prop_assert!((w.variance(Ddof::Sample).unwrap() - two).abs() < 1e-9 * (1.0 + two));
            prop_assert!((w.mean().unwrap() - mean(&xs).unwrap()).abs() < 1e-9);
            let k = split.min(xs.len());
            let mut a: Welford = xs[..k].iter().copied().collect();
            let b: Welford = xs[k..].iter().copied().collect();
            a.merge(&b);
            prop_assert_eq!(a.count(), xs.len() as u64);
            prop_assert!((a.variance(Ddof::Population).unwrap() - variance(&xs, Ddof::Population).unwrap()).abs() < 1e-9 * (1.0 + two));
        }

        #[test]
        fn percentile_matches_sorted_reference(xs in prop::collection::vec(-1e3f64..1e3, 1..100), p in 0.0f64..=100.0) {
            let mut s = xs.clone();
            s.sort_by(f64::total_cmp);
            let pos = p / 100.0 * (s.len() - 1) as f64;
            let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
            let want = s[lo] + (s[hi] - s[lo]) * (pos - lo as f64);
            prop_assert!((percentile(&xs, p).unwrap() - want).abs() < 1e-9);
        }
    }
}
