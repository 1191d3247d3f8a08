//! The directional medians and their weighted combination (eqs. 9-11).

use super::directions::DIRECTIONS;
use crate::plane::{LANES, Plane};
use crate::sample::{Sample, floor_div_f32};
use crate::sort::{med3, med5, med7, sort_lower, sort3, sort5, sort8};

/// The directional median of one line (eq. 10). With `mask`, flagged samples are skipped
/// (`None` when all are flagged).
#[inline]
pub(super) fn line_median<T: Sample>(
    p: &Plane<T>,
    mask: Option<&[u8]>,
    x: usize,
    y: usize,
    (dx, dy): (isize, isize),
    l: usize,
) -> Option<T> {
    let (x, y, l) = (x as isize, y as isize, l as isize);
    let (w, h) = (p.w as isize, p.h as isize);
    let inside = x >= l && y >= l && x + l < w && y + l < h;
    let (c, stride) = (x + y * w, dx + dy * w);
    let at = |i: isize| {
        if inside {
            (c + i * stride) as usize
        } else {
            let xx = (x + i * dx).clamp(0, w - 1);
            let yy = (y + i * dy).clamp(0, h - 1);
            (xx + yy * w) as usize
        }
    };
    match mask {
        None => Some(match l {
            1 => med3(p.d[at(-1)], p.d[at(0)], p.d[at(1)]),
            2 => med5([p.d[at(-2)], p.d[at(-1)], p.d[at(0)], p.d[at(1)], p.d[at(2)]]),
            _ => med7([
                p.d[at(-3)],
                p.d[at(-2)],
                p.d[at(-1)],
                p.d[at(0)],
                p.d[at(1)],
                p.d[at(2)],
                p.d[at(3)],
            ]),
        }),
        Some(m) => {
            // Flagged samples enter as 0 and are skipped by rank: sorted, the z of them come
            // first (ties with clean zeros are equal values), so the clean samples' lower
            // median is at rank z + (n − 1) / 2. A fixed network per length, no branch on n.
            let mut buf = [T::MAX; 8];
            let mut z = 0;
            for (k, i) in (-l..=l).enumerate() {
                let j = at(i);
                let f = m[j] != 0;
                buf[k] = T::select(f, T::ZERO, p.d[j]);
                z += f as usize;
            }
            let len = 2 * l as usize + 1;
            if z == len {
                return None;
            }
            let rank = z + (len - z - 1) / 2;
            Some(match l {
                1 => sort3([buf[0], buf[1], buf[2]])[rank],
                2 => sort5([buf[0], buf[1], buf[2], buf[3], buf[4]])[rank],
                // seven samples and one MAX, which sorts last
                _ => sort8(buf)[rank],
            })
        }
    }
}

/// Eqs. (11)-(12): `g = Σ c_k·M_k` with `c_k = M_k / Σ M_j`, i.e. `Σ M_k² / Σ M_k`, rounded to
/// nearest. Decision for 0/0 (every median is 0): g = 0, the limit of the expression (it lies
/// between the smallest and largest median).
#[inline]
pub(super) fn weighted_median<T: Sample>(m: &[T]) -> T {
    let s: u64 = m.iter().map(|v| v.raw() as u64).sum();
    let s2: u64 = m.iter().map(|v| (v.raw() as u64).pow(2)).sum();
    weighted_from_sums(s, s2)
}

/// [`weighted_median`] from `s = Σ M_k` and `s2 = Σ M_k²`.
#[inline(always)]
fn weighted_from_sums<T: Sample>(s: u64, s2: u64) -> T {
    if s == 0 {
        return T::ZERO;
    }
    let a = s2 + s / 2;
    if T::MAX.raw() <= 255 {
        // 8 bits: s ≤ 4 · 255 and a ≤ 255.5 · s < 2¹⁹, and ⌊a · ⌈2³²/s⌉ / 2³²⌋ = ⌊a/s⌋ for
        // every a < 2³²/s (the multiplier's excess e = ⌈2³²/s⌉·s − 2³² < s adds a·e/(s·2³²) <
        // 1/s, less than the distance from a/s up to the next integer). A multiplication, not
        // `floor_div_f32`: this runs one flagged pixel at a time, where the division's latency
        // showed in the profile.
        return T::from_raw(((a * RECIPROCALS[s as usize]) >> 32) as u32);
    }
    // ⌊a / s⌋ by an f64 division, exact: both operands are integers below 2⁵³
    // (s2 ≤ 4 · 65535²), and a quotient that is not an integer lies at least 1/s ≥ 2⁻¹⁸ below
    // the next one, far more than its rounding error (≤ 2⁻³⁷ at quotients < 2¹⁶).
    T::from_raw(((a as f64) / s as f64) as u32)
}

/// `⌈2³² / s⌉` for the sums `s` of up to four 8-bit medians (index 0 unused).
static RECIPROCALS: [u64; 4 * 255 + 1] = {
    let mut t = [0u64; 4 * 255 + 1];
    let mut s = 1;
    while s < t.len() {
        t[s] = (1u64 << 32).div_ceil(s as u64);
        s += 1;
    }
    t
};

/// Eq. (11) over the four 3-sample lines through a flagged interior pixel `(x, y)` (`1 ≤ x <
/// w − 1`, `1 ≤ y < h − 1`) with flagged samples skipped: the same value as the general path
/// ([`line_median`] with the mask, then [`weighted_median`]), computed without its clamping and
/// sorting. The centre is flagged, so each line keeps its two ends: both clean, the lower
/// median is their minimum; one clean, that one (a flagged end enters as MAX, so the minimum
/// is still right); none, the line is left out. `None` when every line is left out (the
/// caller falls back to the literal medians).
#[inline(always)]
pub(super) fn clean_lines3<T: Sample>(p: &Plane<T>, m: &[u8], x: usize, y: usize) -> Option<T> {
    // the 3 × 3 neighbourhood's rows, samples and flags (one bounds check per row)
    let at = |yy: usize| yy * p.w + x - 1..yy * p.w + x + 2;
    let (d, f) = (
        [&p.d[at(y - 1)], &p.d[at(y)], &p.d[at(y + 1)]],
        [&m[at(y - 1)], &m[at(y)], &m[at(y + 1)]],
    );
    let (mut s, mut s2, mut lines) = (0u64, 0u64, 0u32);
    for (dx, dy) in DIRECTIONS {
        // the line's ends in the window: row 1 ∓ dy, column 1 ∓ dx
        let (ya, xa) = ((1 - dy) as usize, (1 - dx) as usize);
        let (yb, xb) = ((1 + dy) as usize, (1 + dx) as usize);
        let (fa, fb) = (f[ya][xa] != 0, f[yb][xb] != 0);
        let va = T::select(fa, T::MAX, d[ya][xa]);
        let vb = T::select(fb, T::MAX, d[yb][xb]);
        let keep = !(fa & fb) as u64;
        let med = va.min(vb).raw() as u64 * keep;
        s += med;
        s2 += med * med;
        lines += keep as u32;
    }
    (lines > 0).then(|| weighted_from_sums(s, s2))
}

/// Eq. (11) over the four lines of half-length `L` through each of the [`LANES`] pixels of
/// row `y` from column `xs`, flagged samples skipped, for flagged pixels (the centre is not
/// read: it is flagged), every pixel at once and branch-free: the estimate into `g`, whether
/// any line is left into `ok` (1, else 0). The same value as the general path ([`line_median`]
/// with the mask, then [`weighted_median`]): a line's `2L` other samples with the flagged
/// ones as MAX are sorted, so the `n` clean ones come first and their lower median is the
/// one of rank `(n − 1) / 2`; a line with none is left out (its median enters the sums as 0).
/// The window must lie inside the image (`L ≤ xs`, `xs + LANES + L ≤ w`, `L ≤ y < h − L`).
///
/// For 8-bit samples only, where the rounded quotient `⌊(Σ M² + ⌊Σ M / 2⌋) / Σ M⌋` is exact in
/// f32 ([`floor_div_f32`]: dividend below 2¹⁹, divisor at most 1020, quotient at most 255.5,
/// so `q · 2⁻²⁴ < 1/1020`).
#[inline(always)]
pub(super) fn clean_lines_segment<T: Sample, const L: usize>(
    p: &Plane<T>,
    m: &[u8],
    xs: usize,
    y: usize,
    g: &mut [T; LANES],
    ok: &mut [u8; LANES],
) {
    let w = p.w;
    // byte lanes first (a loop with u32 results would run them at eight lanes)
    let mut meds = [[T::ZERO; LANES]; 4];
    let mut lines = [0u8; LANES];
    for ((dx, dy), med) in DIRECTIONS.into_iter().zip(&mut meds) {
        // the line's samples at offsets −L ..= −1, 1 ..= L, as rows of LANES pixels
        let at = |k: usize| {
            let i = if k < L {
                k as isize - L as isize
            } else {
                k as isize - L as isize + 1
            };
            let c = ((y as isize + i * dy) * w as isize + xs as isize + i * dx) as usize;
            let d: &[T; LANES] = p.d[c..c + LANES].try_into().expect("LANES samples");
            let f: &[u8; LANES] = m[c..c + LANES].try_into().expect("LANES flags");
            (d, f)
        };
        let rows: [_; 6] = std::array::from_fn(|k| at(k.min(2 * L - 1)));
        for j in 0..LANES {
            let mut v = [T::MAX; 6];
            let mut n = 0u8;
            for k in 0..2 * L {
                let f = rows[k].1[j] != 0;
                v[k] = T::select(f, T::MAX, rows[k].0[j]);
                n += !f as u8;
            }
            let v = sort_lower::<T, L>(v);
            let mut lm = v[0];
            for (r, &vr) in v.iter().enumerate().take(L).skip(1) {
                lm = T::select(n > 2 * r as u8, vr, lm);
            }
            med[j] = T::select(n > 0, lm, T::ZERO);
            lines[j] += (n > 0) as u8;
        }
    }
    for j in 0..LANES {
        let m = [0, 1, 2, 3].map(|k| meds[k][j].raw());
        let s = m[0] + m[1] + m[2] + m[3];
        let s2 = m[0] * m[0] + m[1] * m[1] + m[2] * m[2] + m[3] * m[3];
        g[j] = T::from_raw(floor_div_f32(s2 + s / 2, s.max(1)));
    }
    for j in 0..LANES {
        ok[j] = (lines[j] > 0) as u8;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The 8-bit reciprocal multiplication equals the integer division at every sum of four
    /// medians and on both sides of every quotient step up to 256 (the product is monotone
    /// in the dividend, so the steps are where it could go wrong).
    #[test]
    fn reciprocals_divide_exactly() {
        for s in 1..RECIPROCALS.len() as u64 {
            for q in 0..=256u64 {
                for a in [q * s, q * s + s - 1, (q * s).saturating_sub(1)] {
                    assert_eq!((a * RECIPROCALS[s as usize]) >> 32, a / s, "{a} / {s}");
                }
            }
        }
    }

    /// The f64 division (16 bits) and the reciprocal (8 bits) equal the integer division on
    /// extreme and random medians.
    #[test]
    fn weighted_median_equals_integer_division() {
        let exact = |m: &[u16]| {
            let s: u64 = m.iter().map(|&v| v as u64).sum();
            let s2: u64 = m.iter().map(|&v| (v as u64).pow(2)).sum();
            (s2 + s / 2).checked_div(s).unwrap_or(0) as u16
        };
        let mut rng = core_math::rng::SplitMix64::new(21);
        let picks = [0u16, 1, 2, 254, 255, 256, 32767, 65534, 65535];
        for n in 1..=4 {
            for _ in 0..20_000 {
                let m: Vec<u16> = (0..n)
                    .map(|_| {
                        if rng.uniform() < 0.5 {
                            picks[rng.below(picks.len() as u64) as usize]
                        } else {
                            rng.below(65536) as u16
                        }
                    })
                    .collect();
                assert_eq!(weighted_median(&m), exact(&m), "{m:?}");
                // the same medians scaled to 8 bits take the reciprocal path
                let m8: Vec<u8> = m.iter().map(|&v| (v >> 8) as u8).collect();
                let m16: Vec<u16> = m8.iter().map(|&v| v as u16).collect();
                assert_eq!(weighted_median(&m8) as u16, exact(&m16), "{m8:?}");
            }
        }
    }
}
