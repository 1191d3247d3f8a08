//! Kernels written with AVX-512 intrinsics, for the steps where the instructions that make
//! them fast are ones the compiler does not derive from the safe code: 16-bit products paired
//! into 32-bit sums (`vpmaddwd`) with the results packed back into pixel order, and the
//! compaction of a row's flagged pixels (`vpcompressb`, `vpexpandb`) so that 32-bit work runs
//! on them alone. Each computes exactly what the safe code beside its caller computes (the
//! tests run both, `crate::simd::for_each_level`).
//!
//! They need AVX-512 F, BW, VL, DQ and VBMI2; an [`Avx512`] token, which only
//! [`crate::simd::avx512`] makes after detecting all five, is the proof a caller passes. This
//! file is the paper method's own unsafe code (the tidy test allows it here and in the
//! dispatch, `simd/mod.rs`, only).
#![allow(unsafe_code)]

use std::arch::x86_64::*;

use crate::simd::Avx512;

/// One row of the paper detector's second stage: for each interior pixel `i`, its value and
/// the statistics of the five columns `i .. i + 5` of its 5 × 5 window.
pub(crate) struct StageRow<'a> {
    /// The pixels' values (`out.len()`).
    pub centre: &'a [u8],
    /// Per column over the window's five rows: the minimum and maximum, how many samples
    /// equal each, Σ and Σ² (`out.len() + 4` columns).
    pub col_lo: &'a [u8],
    pub col_hi: &'a [u8],
    pub col_n_lo: &'a [u8],
    pub col_n_hi: &'a [u8],
    pub col: &'a [u16],
    pub col2: &'a [u32],
    /// The samples of a window of five columns (25, or 5 per row inside the image near the
    /// top and bottom).
    pub samples: i16,
    /// Rows to prefetch as the kernel goes (empty for none).
    pub ahead: [&'a [u8]; 2],
}

/// Both stages of the paper's detector on one row's columns 2 ..< w − 2, 255 where noise,
/// else 0: the window's minimum and maximum are the extremes of its five columns', their
/// counts those of the columns whose extreme is the window's (64 pixels per step in byte
/// lanes); then with `k = r.samples − n_lo − n_hi`, `s` and `s2` the window's sums of D's
/// samples and squares, `a = k·v − s`, noise when `k = 0` or `a² + s² > k·s2`, for
/// candidates (`v` is the minimum or the maximum, and they differ), 32 pixels per step in
/// 16-bit lanes; `a² + s²` and the minimum's and maximum's share of `s2` as paired products
/// (`vpmaddwd`), so only `k·s2` is a 32-bit product. (For 8-bit samples every 16-bit value
/// is below 2¹⁵: `|a|`, `s`, `n·l` ≤ 25 · 255.) The same values as the safe row kernel.
///
/// Panics if `centre` is shorter than `out`, a column row than `out.len() + 4`, or
/// `r.samples` is outside 1 ..= 25.
pub(crate) fn second_stage(_: Avx512, r: &StageRow, out: &mut [u8]) {
    let n = out.len();
    let cols = [r.col_lo, r.col_hi, r.col_n_lo, r.col_n_hi];
    let short = cols.iter().any(|s| s.len() < n + 4);
    assert!(!short && r.centre.len() >= n && r.col.len() >= n + 4 && r.col2.len() >= n + 4);
    assert!((1..=25).contains(&r.samples));
    // SAFETY: the token proves the features; every load and store is masked to the lanes
    // below `n` (the column rows' to those below `n + 4`), checked above.
    unsafe { second_stage_impl(r, out) }
}

#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx512vbmi2")]
unsafe fn second_stage_impl(r: &StageRow, out: &mut [u8]) {
    let n = out.len();
    let zero = _mm512_setzero_si512();
    let mut x = 0;
    while x < n {
        let k: __mmask64 = if n - x >= 64 {
            u64::MAX
        } else {
            (1 << (n - x)) - 1
        };
        for a in r.ahead {
            ahead(a, x);
        }
        // SAFETY: masked to the lanes at `x + j + lane < n + 4` (`j ≤ 4`), inside the column
        // rows (checked by `second_stage`)
        let ld = |s: &[u8], j: usize| unsafe {
            _mm512_maskz_loadu_epi8(k, s.as_ptr().add(x + j).cast())
        };
        // the window's extremes and their counts, from its five columns'
        let (cl, ch) = (
            [0, 1, 2, 3, 4].map(|j| ld(r.col_lo, j)),
            [0, 1, 2, 3, 4].map(|j| ld(r.col_hi, j)),
        );
        let lo8 = cl[1..].iter().fold(cl[0], |a, &b| _mm512_min_epu8(a, b));
        let hi8 = ch[1..].iter().fold(ch[0], |a, &b| _mm512_max_epu8(a, b));
        let (mut nl8, mut nh8) = (zero, zero);
        for j in 0..5 {
            let (el, eh) = (
                _mm512_cmpeq_epi8_mask(cl[j], lo8),
                _mm512_cmpeq_epi8_mask(ch[j], hi8),
            );
            nl8 = _mm512_mask_add_epi8(nl8, el, nl8, ld(r.col_n_lo, j));
            nh8 = _mm512_mask_add_epi8(nh8, eh, nh8, ld(r.col_n_hi, j));
        }
        let v8 = ld(r.centre, 0);
        let mut flags: __mmask64 = 0;
        for half in 0..2 {
            let i = x + 32 * half;
            if i >= n {
                break;
            }
            let m = (k >> (32 * half)) as __mmask32;
            let (m0, m1) = (m as __mmask16, (m >> 16) as __mmask16);
            let wide = |v: __m512i| {
                let part = if half == 0 {
                    _mm512_castsi512_si256(v)
                } else {
                    _mm512_extracti64x4_epi64::<1>(v)
                };
                _mm512_cvtepu8_epi16(part)
            };
            let (v, l, h, nl, nh) = (wide(v8), wide(lo8), wide(hi8), wide(nl8), wide(nh8));
            let (mut s_all, mut s2_a, mut s2_b) = (zero, zero, zero);
            for j in 0..5 {
                // SAFETY: masked to the lanes at `i + j + lane < n + 4`
                unsafe {
                    let c = _mm512_maskz_loadu_epi16(m, r.col.as_ptr().add(i + j).cast());
                    s_all = _mm512_add_epi16(s_all, c);
                    let a = _mm512_maskz_loadu_epi32(m0, r.col2.as_ptr().add(i + j).cast());
                    let b = _mm512_maskz_loadu_epi32(m1, r.col2.as_ptr().add(i + 16 + j).cast());
                    s2_a = _mm512_add_epi32(s2_a, a);
                    s2_b = _mm512_add_epi32(s2_b, b);
                }
            }
            let kk = _mm512_sub_epi16(_mm512_sub_epi16(_mm512_set1_epi16(r.samples), nl), nh);
            let (nll, nhh) = (_mm512_mullo_epi16(nl, l), _mm512_mullo_epi16(nh, h));
            let s = _mm512_sub_epi16(_mm512_sub_epi16(s_all, nll), nhh);
            let a = _mm512_sub_epi16(_mm512_mullo_epi16(kk, v), s);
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
            let k_lo = _mm512_unpacklo_epi16(kk, zero);
            let k_hi = _mm512_unpackhi_epi16(kk, zero);
            let d_lo = _mm512_sub_epi32(q_lo, _mm512_mullo_epi32(k_lo, s2_lo));
            let d_hi = _mm512_sub_epi32(q_hi, _mm512_mullo_epi32(k_hi, s2_hi));
            // the sign survives the saturating pack
            let d = _mm512_packs_epi32(d_lo, d_hi);
            let noise = _mm512_cmpgt_epi16_mask(d, zero) | _mm512_cmpeq_epi16_mask(kk, zero);
            flags |= ((noise & m) as u64) << (32 * half);
        }
        let cand = (_mm512_cmpeq_epi8_mask(v8, lo8) | _mm512_cmpeq_epi8_mask(v8, hi8))
            & _mm512_cmpneq_epi8_mask(lo8, hi8);
        // SAFETY: masked to the lanes at `x + lane < n`
        unsafe {
            _mm512_mask_storeu_epi8(
                out.as_mut_ptr().add(x).cast(),
                k,
                _mm512_movm_epi8(flags & cand),
            );
        }
        x += 64;
    }
}

/// The rows around row `y` that [`lines_row`] reads.
pub(crate) struct LinesRow<'a> {
    /// Rows `y − 2 ..= y + 2` of the image and of the detector's mask (whole rows).
    pub d: [&'a [u8]; 5],
    pub m: [&'a [u8]; 5],
    /// The flagged pixels in each pixel's density window (row `y`).
    pub count: &'a [u8],
    /// Eq. (8) by the count: below `below[0]` the 3 × 3 window, below `below[1]` the 5 × 5.
    pub below: [u8; 2],
    /// Rows to prefetch as the kernel goes (empty for none).
    pub ahead: [&'a [u8]; 3],
}

/// The paper filter's 3 × 3 and 5 × 5 cases on the columns `span` of a row (eqs. 10-12,
/// flagged samples skipped), the whole output row into `orow` and the flags still to do into
/// `rest`: each flagged pixel whose count chooses one of them gets the weighted median of
/// its four lines' lower medians of their clean samples (a line with none is left out), and
/// a 0 in `rest`; every other pixel gets its input value (`r.d[2]`) and its flag (`r.m[2]`),
/// as does a pixel whose lines are all left out. Returns whether a flagged pixel of the span
/// has a count that chooses the 7 × 7 window (left to the caller), and whether any flag of
/// the span is left in `rest`.
///
/// The same values as the safe row kernel (`clean_lines_segment` and its selects), 64
/// pixels per step in byte lanes: a 3 × 3 line's lower median is the minimum of its two
/// ends with flagged ones as 255, a 5 × 5 line's the smallest or second smallest of its
/// four (two flagged or more: the smallest); the weighted medians only for the pixels done,
/// compacted (`vpcompressb`) into 16 per 32-bit step and expanded back (`vpexpandb`).
///
/// Panics unless `2 ≤ span.start`, `span.end + 2 ≤ w` (the rows' length) and `orow`,
/// `rest`, `r.count` and every row hold `w` bytes.
pub(crate) fn lines_row(
    _: Avx512,
    r: &LinesRow,
    span: std::ops::Range<usize>,
    orow: &mut [u8],
    rest: &mut [u8],
) -> (bool, bool) {
    let w = orow.len();
    let rows_ok = r.d.iter().chain(&r.m).all(|s| s.len() == w);
    assert!(rows_ok && rest.len() == w && r.count.len() == w);
    assert!(span.start >= 2 && span.end + 2 <= w);
    for (to, from) in [(&mut *orow, r.d[2]), (&mut *rest, r.m[2])] {
        to[..span.start].copy_from_slice(&from[..span.start]);
        to[span.end..].copy_from_slice(&from[span.end..]);
    }
    // SAFETY: the token proves the features; every access is masked to the columns
    // `span.start − 2 .. span.end + 2`, inside the rows (checked above).
    unsafe { lines_row_impl(r, span, orow, rest) }
}

#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx512vbmi2")]
unsafe fn lines_row_impl(
    r: &LinesRow,
    span: std::ops::Range<usize>,
    orow: &mut [u8],
    rest: &mut [u8],
) -> (bool, bool) {
    let (zero, max) = (_mm512_setzero_si512(), _mm512_set1_epi8(-1));
    let below = r.below.map(|b| _mm512_set1_epi8(b as i8));
    // each line's samples but the centre, (row − y + 2, column offset), in the order of
    // `DIRECTIONS`: for the 3 × 3 window the two at ±1, for the 5 × 5 the four at ±1, ±2
    const DIRS: [(isize, isize); 4] = super::directions::DIRECTIONS;
    let at = |(dx, dy): (isize, isize), i: isize| ((2 + i * dy) as usize, i * dx);
    let (mut longer, mut kept) = (false, false);
    let (out, left) = (orow.as_mut_ptr(), rest.as_mut_ptr());
    let mut x = span.start;
    while x < span.end {
        let k: __mmask64 = if span.end - x >= 64 {
            u64::MAX
        } else {
            (1 << (span.end - x)) - 1
        };
        // SAFETY: lanes below `span.end − x`, at columns `x + off + lane` inside
        // `span.start − 2 .. span.end + 2`
        let ld = |s: &[u8], off: isize| unsafe {
            _mm512_maskz_loadu_epi8(k, s.as_ptr().offset(x as isize + off).cast())
        };
        // a sample with flagged ones as 255, and the flags
        let sample = |(row, off): (usize, isize)| {
            let (v, f) = (ld(r.d[row], off), ld(r.m[row], off));
            let fm = _mm512_test_epi8_mask(f, f);
            (_mm512_mask_mov_epi8(v, fm, max), fm)
        };
        for a in r.ahead {
            ahead(a, x);
        }
        let f = ld(r.m[2], 0);
        let flagged = _mm512_test_epi8_mask(f, f);
        let c = ld(r.count, 0);
        let short = _mm512_cmplt_epu8_mask(c, below[0]);
        let mid = _mm512_cmplt_epu8_mask(c, below[1]) & !short;
        longer |= flagged & !(short | mid) != 0;
        let (want3, want5) = (flagged & short, flagged & mid);
        let input = ld(r.d[2], 0);
        let store = |v: __m512i, flags: __m512i| {
            // SAFETY: the output rows' stores are masked to the columns of the span
            unsafe {
                _mm512_mask_storeu_epi8(out.add(x).cast(), k, v);
                _mm512_mask_storeu_epi8(left.add(x).cast(), k, flags);
            }
        };
        if want3 | want5 == 0 {
            kept |= flagged != 0;
            store(input, f);
            x += 64;
            continue;
        }
        // the four lines one by one (a loop over them kept the medians in memory and
        // indexed the rows at run time)
        let line3 = |d: (isize, isize)| {
            let ((a, fa), (b, fb)) = (sample(at(d, -1)), sample(at(d, 1)));
            let none = fa & fb;
            (_mm512_maskz_mov_epi8(!none, _mm512_min_epu8(a, b)), none)
        };
        let line5 = |d: (isize, isize)| {
            let ((a, fa), (b, fb)) = (sample(at(d, -2)), sample(at(d, -1)));
            let ((c, fc), (e, fe)) = (sample(at(d, 1)), sample(at(d, 2)));
            // the smallest and second smallest of four
            let (ab, ab_hi) = (_mm512_min_epu8(a, b), _mm512_max_epu8(a, b));
            let (ce, ce_hi) = (_mm512_min_epu8(c, e), _mm512_max_epu8(c, e));
            let first = _mm512_min_epu8(ab, ce);
            let second = _mm512_min_epu8(_mm512_max_epu8(ab, ce), _mm512_min_epu8(ab_hi, ce_hi));
            // two flagged or more leave at most two clean: their lower median is the
            // smallest
            let two = (fa & (fb | fc | fe)) | (fb & (fc | fe)) | (fc & fe);
            let none = fa & fb & fc & fe;
            (
                _mm512_maskz_mov_epi8(!none, _mm512_mask_mov_epi8(second, two, first)),
                none,
            )
        };
        let (mut meds, mut done) = ([zero; 4], 0);
        if want3 != 0 {
            let (m0, n0) = line3(DIRS[0]);
            let (m1, n1) = line3(DIRS[1]);
            let (m2, n2) = line3(DIRS[2]);
            let (m3, n3) = line3(DIRS[3]);
            meds = [m0, m1, m2, m3];
            done |= want3 & !(n0 & n1 & n2 & n3);
        }
        if want5 != 0 {
            let (m0, n0) = line5(DIRS[0]);
            let (m1, n1) = line5(DIRS[1]);
            let (m2, n2) = line5(DIRS[2]);
            let (m3, n3) = line5(DIRS[3]);
            let m5 = [m0, m1, m2, m3];
            meds = std::array::from_fn(|q| _mm512_mask_mov_epi8(meds[q], want5, m5[q]));
            done |= want5 & !(n0 & n1 & n2 & n3);
        }
        let cm = meds.map(|v| _mm512_maskz_compress_epi8(done, v));
        let mut est = zero;
        for chunk in 0..done.count_ones().div_ceil(16) {
            // the chunk's 16 bytes moved to the bottom of each register
            let part = |v: __m512i| match chunk {
                0 => v,
                1 => _mm512_alignr_epi32::<4>(v, v),
                2 => _mm512_alignr_epi32::<8>(v, v),
                _ => _mm512_alignr_epi32::<12>(v, v),
            };
            let m = cm.map(|v| _mm512_cvtepu8_epi32(_mm512_castsi512_si128(part(v))));
            let g = _mm512_cvtepi32_epi8(weighted16(m));
            est = match chunk {
                0 => _mm512_inserti32x4::<0>(est, g),
                1 => _mm512_inserti32x4::<1>(est, g),
                2 => _mm512_inserti32x4::<2>(est, g),
                _ => _mm512_inserti32x4::<3>(est, g),
            };
        }
        kept |= flagged & !done != 0;
        store(
            _mm512_mask_expand_epi8(input, done, est),
            _mm512_maskz_mov_epi8(!done, f),
        );
        x += 64;
    }
    (longer, kept)
}

/// Eqs. (11)-(12) on 16 pixels from their four medians `m` (32-bit lanes, a line left out as
/// 0): `⌊(Σ M² + ⌊Σ M / 2⌋) / max(Σ M, 1)⌋` by the operations of
/// [`crate::sample::floor_div_f32`], lane by lane (exact for 8-bit medians).
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx512vbmi2")]
#[inline]
fn weighted16(m: [__m512i; 4]) -> __m512i {
    let m_bits = _mm512_set1_epi32(8_388_608.0f32.to_bits() as i32);
    let (big_m, one) = (_mm512_castsi512_ps(m_bits), _mm512_set1_epi32(1));
    let s = _mm512_add_epi32(_mm512_add_epi32(m[0], m[1]), _mm512_add_epi32(m[2], m[3]));
    // a median's square as a paired product with the zero upper half of its lane
    let sq = m.map(|v| _mm512_madd_epi16(v, v));
    let s2 = _mm512_add_epi32(
        _mm512_add_epi32(sq[0], sq[1]),
        _mm512_add_epi32(sq[2], sq[3]),
    );
    let a = _mm512_add_epi32(s2, _mm512_srli_epi32::<1>(s));
    let q = _mm512_div_ps(
        _mm512_cvtepi32_ps(a),
        _mm512_cvtepi32_ps(_mm512_max_epi32(s, one)),
    );
    let big = _mm512_add_ps(q, big_m);
    let r = _mm512_sub_epi32(_mm512_castps_si512(big), m_bits);
    let up = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(_mm512_sub_ps(big, big_m), q);
    _mm512_mask_sub_epi32(r, up, r, one)
}

/// A cache hint for the line of `row` at `x`, if inside: the kernels spread their prefetches
/// of the rows they read next over their steps (a whole row's hints at once filled the line
/// fill buffers and stalled there, measured).
#[inline(always)]
fn ahead(row: &[u8], x: usize) {
    if let Some(line) = row.get(x..x + 1) {
        crate::simd::prefetch(line);
    }
}
