//! Kernels written with AVX-512 intrinsics, for the steps where the instructions that make
//! them fast are ones the compiler does not derive from the safe code: 16-bit products paired
//! into 32-bit sums (`vpmaddwd`) with the results packed back into pixel order, and the
//! compaction of a row's flagged pixels (`vpcompressb`, `vpexpandb`) so that 32-bit work runs
//! on them alone. Each computes exactly what the safe code beside its caller computes (the
//! tests run both, [`super::for_each_level`]).
//!
//! They need AVX-512 F, BW, VL, DQ and VBMI2; a [`Avx512`] token, which only
//! [`super::avx512`] makes after detecting all five, is the proof a caller passes.
use std::arch::x86_64::*;

/// Proof that the CPU runs AVX-512 F, BW, VL, DQ and VBMI2 (made by [`super::avx512`] only).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Avx512(pub(super) ());

/// One row of the paper detector's second stage, every input per interior pixel `i` (the
/// window sums per column `i .. i + 5`).
pub(crate) struct StageRow<'a> {
    /// The pixel's value.
    pub centre: &'a [u8],
    /// Its 5 × 5 window's minimum and maximum.
    pub lo: &'a [u8],
    pub hi: &'a [u8],
    /// How many of the window's samples equal the minimum, the maximum.
    pub n_lo: &'a [u8],
    pub n_hi: &'a [u8],
    /// Σ and Σ² per column over the window's five rows (`out.len() + 4` columns).
    pub col: &'a [u16],
    pub col2: &'a [u32],
}

/// The exact second-stage test of the paper's detector on one row, 255 where noise, else 0:
/// with `k = 25 − n_lo − n_hi`, `s` and `s2` the window's sums of D's samples and squares,
/// `a = k·v − s`, noise when `k = 0` or `a² + s² > k·s2`, for candidates (`v` is the
/// minimum or the maximum, and they differ). 32 pixels per step in 16-bit lanes; `a² + s²`
/// and the minimum's and maximum's share of `s2` as paired products (`vpmaddwd`), so only
/// `k·s2` is a 32-bit product. (For 8-bit samples every 16-bit value is below 2¹⁵: `|a|`,
/// `s`, `n·l` ≤ 25 · 255.)
///
/// Panics if an input is shorter than `out` (the sums: than `out.len() + 4`).
pub(crate) fn second_stage(_: Avx512, r: &StageRow, out: &mut [u8]) {
    let n = out.len();
    let short = [r.centre, r.lo, r.hi, r.n_lo, r.n_hi]
        .iter()
        .any(|s| s.len() < n);
    assert!(!short && r.col.len() >= n + 4 && r.col2.len() >= n + 4);
    // SAFETY: the token proves the features; every load and store is masked to the lanes
    // below `n` (the sums' to those below `n + 4`), checked above.
    unsafe { second_stage_impl(r, out) }
}

#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx512vbmi2")]
unsafe fn second_stage_impl(r: &StageRow, out: &mut [u8]) {
    let n = out.len();
    let zero = _mm512_setzero_si512();
    let mut i = 0;
    while i < n {
        let m: __mmask32 = if n - i >= 32 {
            u32::MAX
        } else {
            (1 << (n - i)) - 1
        };
        let (m0, m1) = (m as __mmask16, (m >> 16) as __mmask16);
        // SAFETY: every load and the store is masked to the lanes at `i + lane < n` (the
        // sums' loads to `i + j + lane < n + 4`, `j ≤ 4`), inside the slices (checked by
        // `second_stage`)
        unsafe {
            let bytes = |s: &[u8]| {
                _mm512_cvtepu8_epi16(_mm256_maskz_loadu_epi8(m, s.as_ptr().add(i).cast()))
            };
            let (v, l, h) = (bytes(r.centre), bytes(r.lo), bytes(r.hi));
            let (nl, nh) = (bytes(r.n_lo), bytes(r.n_hi));
            let (mut s_all, mut s2_a, mut s2_b) = (zero, zero, zero);
            for j in 0..5 {
                let c = _mm512_maskz_loadu_epi16(m, r.col.as_ptr().add(i + j).cast());
                s_all = _mm512_add_epi16(s_all, c);
                let a = _mm512_maskz_loadu_epi32(m0, r.col2.as_ptr().add(i + j).cast());
                let b = _mm512_maskz_loadu_epi32(m1, r.col2.as_ptr().add(i + 16 + j).cast());
                s2_a = _mm512_add_epi32(s2_a, a);
                s2_b = _mm512_add_epi32(s2_b, b);
            }
            let k = _mm512_sub_epi16(_mm512_sub_epi16(_mm512_set1_epi16(25), nl), nh);
            let (nll, nhh) = (_mm512_mullo_epi16(nl, l), _mm512_mullo_epi16(nh, h));
            let s = _mm512_sub_epi16(_mm512_sub_epi16(s_all, nll), nhh);
            let a = _mm512_sub_epi16(_mm512_mullo_epi16(k, v), s);
            // 32-bit lanes in the order of the 16-bit unpacks: per 128-bit lane, pixels 0-3
            // of its eight (`lo`) and 4-7 (`hi`); the column sums of squares are permuted
            // into it by 128-bit lanes, and the pack at the end restores pixel order
            let (as_lo, as_hi) = (_mm512_unpacklo_epi16(a, s), _mm512_unpackhi_epi16(a, s));
            let q_lo = _mm512_madd_epi16(as_lo, as_lo);
            let q_hi = _mm512_madd_epi16(as_hi, as_hi);
            let lh_lo = _mm512_unpacklo_epi16(l, h);
            let lh_hi = _mm512_unpackhi_epi16(l, h);
            let c_lo = _mm512_madd_epi16(_mm512_unpacklo_epi16(nll, nhh), lh_lo);
            let c_hi = _mm512_madd_epi16(_mm512_unpackhi_epi16(nll, nhh), lh_hi);
            let s2_lo = _mm512_sub_epi32(_mm512_shuffle_i32x4::<0b10_00_10_00>(s2_a, s2_b), c_lo);
            let s2_hi = _mm512_sub_epi32(_mm512_shuffle_i32x4::<0b11_01_11_01>(s2_a, s2_b), c_hi);
            let k_lo = _mm512_unpacklo_epi16(k, zero);
            let k_hi = _mm512_unpackhi_epi16(k, zero);
            let d_lo = _mm512_sub_epi32(q_lo, _mm512_mullo_epi32(k_lo, s2_lo));
            let d_hi = _mm512_sub_epi32(q_hi, _mm512_mullo_epi32(k_hi, s2_hi));
            // the sign survives the saturating pack
            let d = _mm512_packs_epi32(d_lo, d_hi);
            let noise = _mm512_cmpgt_epi16_mask(d, zero) | _mm512_cmpeq_epi16_mask(k, zero);
            let cand = (_mm512_cmpeq_epi16_mask(v, l) | _mm512_cmpeq_epi16_mask(v, h))
                & _mm512_cmpneq_epi16_mask(l, h);
            let f = _mm256_movm_epi8(noise & cand);
            _mm256_mask_storeu_epi8(out.as_mut_ptr().add(i).cast(), m, f);
        }
        i += 32;
    }
}
