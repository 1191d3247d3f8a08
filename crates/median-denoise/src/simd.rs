//! Runtime selection of the AVX2 build of the row kernels (x86-64).
//!
//! The kernels are plain safe Rust written so that the compiler vectorises them; with AVX2
//! (32-byte registers) the sorting network's register blocks hold 32 columns instead of 16 and
//! the first estimates and sweeps run about 1.5× faster (`cargo xtask bench --native
//! median-denoise` against the default build, docs/median-denoise.md). A default build
//! targets baseline x86-64 (SSE2), so the AVX2 instance is compiled separately
//! (`#[target_feature(enable = "avx2")]`) and chosen at run time when the CPU has AVX2.
//!
//! This module holds the crate's only `unsafe`: the call of that instance, which is sound
//! because it is made only after `is_x86_feature_detected!("avx2")` returned true, and
//! [`prefetch`], a cache hint that reads no value. Both
//! instances compute the same function of the same safe code, only the column block width
//! differs; the tests compare each against the naive references (`force_baseline`).
#![allow(unsafe_code)]

use crate::sort::BLOCK;

/// A row kernel instantiated for a column block width `B` of the sorting network: the same
/// safe code for every width. `run` must be `#[inline(always)]` so that its body is compiled
/// inside the AVX2 instance.
pub(crate) trait Kernel {
    /// What the kernel returns.
    type Out;
    /// The kernel with register blocks of `B` columns.
    fn run<const B: usize>(self) -> Self::Out;
}

/// A closure as a [`Kernel`], for code without a column block: called from the AVX2 instance,
/// its body (and whatever it inlines) is compiled for AVX2 too.
pub(crate) struct Plain<F>(pub F);

impl<R, F: FnOnce() -> R> Kernel for Plain<F> {
    type Out = R;
    #[inline(always)]
    fn run<const B: usize>(self) -> R {
        (self.0)()
    }
}

/// Tests set this to run the baseline instance on a CPU with AVX2 (both must agree with
/// the references; which one runs never changes a result, so concurrent tests may race on it).
#[cfg(test)]
pub(crate) static FORCE_BASELINE: std::sync::atomic::AtomicBool =
    std::sync::atomic::AtomicBool::new(false);

/// Whether the AVX2 instance may run on this CPU.
#[inline]
pub(crate) fn avx2() -> bool {
    #[cfg(test)]
    if FORCE_BASELINE.load(std::sync::atomic::Ordering::Relaxed) {
        return false;
    }
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn run_avx2<K: Kernel>(k: K) -> K::Out {
    k.run::<32>()
}

/// Runs `k` with AVX2 where the CPU has it (32-column blocks), else as this build targets
/// ([`BLOCK`] columns).
#[inline]
pub(crate) fn run<K: Kernel>(k: K) -> K::Out {
    #[cfg(target_arch = "x86_64")]
    if avx2() {
        // SAFETY: `run_avx2` only needs AVX2, and the CPU has it (detected just above).
        return unsafe { run_avx2(k) };
    }
    k.run::<BLOCK>()
}

/// Asks the CPU to bring `s` into its caches (one hint per 64-byte line), for rows a kernel
/// reads next that are not in cache (a row pass finds every line of a fresh row missing, and
/// the hardware prefetcher, which stays within a page and ramps up per stream, does not
/// cover rows read a few at a time). A hint only: it changes no value.
#[inline(always)]
pub(crate) fn prefetch<T>(s: &[T]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let bytes = std::mem::size_of_val(s);
        let p = s.as_ptr().cast::<i8>();
        for off in (0..bytes).step_by(64) {
            // SAFETY: `_mm_prefetch` needs SSE, part of every x86-64 CPU; a prefetch never
            // faults or reads memory into a value, and `p + off` stays inside `s`.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(p.add(off)) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = s;
}
