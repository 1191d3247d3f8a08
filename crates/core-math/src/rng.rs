//! Small, seeded, dependency-free random numbers for simulations and test data: SplitMix64
//! (Steele, Lea & Flood 2014) and standard normals by Box-Muller. Not cryptographic; chosen so
//! every experiment of the workspace is reproducible bit for bit from its seed on any machine.
//!
//! ```
//! use core_math::rng::{Normal, SplitMix64};
//! let mut u = SplitMix64::new(7);
//! let x = u.uniform();
//! assert!((0.0..1.0).contains(&x));
//! let mut g = Normal::new(7);
//! let _z = g.sample();
//! ```

/// SplitMix64: a 64-bit state advanced by the golden-ratio increment, then mixed.
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// Seeded generator.
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in the open interval (0, 1) (53 bits, never exactly 0 or 1).
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    /// Uniform integer in `0..n` (`n > 0`), by Lemire's multiply-shift (bias < n / 2⁶⁴).
    pub fn below(&mut self, n: u64) -> u64 {
        ((u128::from(self.next_u64()) * u128::from(n)) >> 64) as u64
    }
}

/// Standard normal samples (Box-Muller on [`SplitMix64`], both outputs used).
#[derive(Debug, Clone)]
pub struct Normal {
    u: SplitMix64,
    spare: Option<f64>,
}

impl Normal {
    /// Seeded generator.
    pub fn new(seed: u64) -> Self {
        Self {
            u: SplitMix64::new(seed),
            spare: None,
        }
    }
    /// A standard normal sample.
    pub fn sample(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let (a, b) = (self.u.uniform(), self.u.uniform());
        let r = (-2.0 * a.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * b).sin_cos();
        self.spare = Some(r * s);
        r * c
    }
    /// The underlying uniform generator.
    pub fn uniform_source(&mut self) -> &mut SplitMix64 {
        &mut self.u
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::{Ddof, Welford};

    #[test]
    fn normal_moments_and_tails() {
        let mut g = Normal::new(3);
        let xs: Vec<f64> = (0..200_000).map(|_| g.sample()).collect();
        let w: Welford = xs.iter().copied().collect();
        assert!(w.mean().unwrap().abs() < 0.01);
        assert!((w.variance(Ddof::Sample).unwrap() - 1.0).abs() < 0.01);
        // P(|z| > 2) = 4.55 %
        let tail = xs.iter().filter(|z| z.abs() > 2.0).count() as f64 / xs.len() as f64;
        assert!((tail - 0.0455).abs() < 0.002, "{tail}");
    }

    #[test]
    fn uniform_is_flat_and_seeded() {
        let mut a = SplitMix64::new(11);
        let mut b = SplitMix64::new(11);
        let mut bins = [0u32; 10];
        for _ in 0..100_000 {
            let x = a.uniform();
            assert_eq!(x, b.uniform());
            bins[(x * 10.0) as usize] += 1;
        }
        for c in bins {
            assert!((c as i64 - 10_000).abs() < 500, "{bins:?}");
        }
        let mut counts = [0u32; 3];
        for _ in 0..30_000 {
            counts[a.below(3) as usize] += 1;
        }
        assert!(counts.iter().all(|&c| (c as i64 - 10_000).abs() < 500));
    }
}
