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
