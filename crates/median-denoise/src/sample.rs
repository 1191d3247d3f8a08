//! The sample types the filters work on: `u8` and `u16`.
use core_math::window::MinMax;
use image::Primitive;

/// A gray-level sample: `u8` (impulses 0 and 255) or `u16` (0 and 65535).
///
/// Salt is [`Sample::MAX`], pepper is zero. Arithmetic inside the filters is done in `u32`
/// (sums of up to 49 samples) or `u64`/`f64` (squares), so it is exact for both types.
pub trait Sample:
    Primitive + Ord + MinMax + core_math::window::Sample + Send + Sync + std::fmt::Debug + 'static
{
    /// The largest value (salt).
    const MAX: Self;
    /// Zero (pepper).
    const ZERO: Self;
    /// The value as `u32`.
    fn raw(self) -> u32;
    /// `v` as a sample; `v` must not exceed [`Sample::MAX`].
    fn from_raw(v: u32) -> Self;
    /// `if c { a } else { b }` by bit masks: branch-free, so loops of it vectorise.
    fn select(c: bool, a: Self, b: Self) -> Self;
    /// `v` rounded to nearest and clamped to `[0, MAX]`.
    fn from_f64(v: f64) -> Self {
        let m = Self::MAX.raw() as f64;
        Self::from_raw(v.round().clamp(0.0, m) as u32)
    }
}

macro_rules! sample {
    ($($t:ty),*) => {$(
        impl Sample for $t {
            const MAX: Self = <$t>::MAX;
            const ZERO: Self = 0;
            #[inline(always)]
            fn raw(self) -> u32 {
                self as u32
            }
            #[inline(always)]
            fn from_raw(v: u32) -> Self {
                v as $t
            }
            #[inline(always)]
            fn select(c: bool, a: Self, b: Self) -> Self {
                let m = (c as $t).wrapping_neg();
                (a & m) | (b & !m)
            }
        }
    )*};
}
sample!(u8, u16);

/// `v` is an impulse value (0 or MAX).
#[inline(always)]
pub(crate) fn is_extreme<T: Sample>(v: T) -> bool {
    v == T::ZERO || v == T::MAX
}

/// `⌊a / b⌋` by an `f32` division, in operations that vectorise (from and to `i32`, the
/// result read from the bits; an `as u32` from `f32` saturates lane by lane), for
/// `a < 2²⁴`, `1 ≤ b` and a quotient below 2²²; exact when the quotient's rounding error
/// (at most `q · 2⁻²⁴`) is smaller than `1/b`, the least distance from a non-integer `a/b`
/// up to the next integer (an integer quotient is exact). Adding 2²³ rounds the quotient to
/// the nearest integer, which then sits in the low bits; one less if that rounded up.
#[inline(always)]
pub(crate) fn floor_div_f32(a: u32, b: u32) -> u32 {
    const M: f32 = 8_388_608.0;
    let q = a as i32 as f32 / b as i32 as f32;
    let big = q + M;
    big.to_bits()
        .wrapping_sub(M.to_bits())
        .wrapping_sub((big - M > q) as u32)
}

#[cfg(test)]
mod tests {
    /// Exact on both sides of quotient steps over the whole allowed range for the divisors of
    /// the improved filter's smooth rule (1 to 12).
    #[test]
    fn floor_div_f32_is_exact() {
        for b in 1..=12u32 {
            let top = ((1 << 24) / b).min(1 << 22);
            for q in (0..top).step_by(37).chain([top - 1]) {
                for a in [q * b, q * b + b - 1, (q * b).saturating_sub(1)] {
                    if a < 1 << 24 {
                        assert_eq!(super::floor_div_f32(a, b), a / b, "{a} / {b}");
                    }
                }
            }
        }
    }
}
