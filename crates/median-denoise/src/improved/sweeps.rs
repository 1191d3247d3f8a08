//! The refinement sweeps over the flagged pixels (Jacobi, 8 neighbours), image-wide.

use rayon::prelude::*;

use super::estimates::{NEIGHBOURS, pad_row};
use crate::plane::{BAND, LANES, any_set, segments};
use crate::sample::Sample;
use crate::sort::{block_sort8, lanes_sort8_blocks};

/// One refinement sweep (Jacobi) over the whole image, in place: every flagged pixel takes
/// the statistic of its 8 neighbours' current values (border replicated): the median rule
/// the mean of the middle two, rounded up; the smooth rule the mean of the middle four,
/// rounded half up. Bands run in parallel, each row by row with the previous rows' old values
/// kept in padded row buffers; the rows a band reads from its neighbours are copied first.
pub(super) fn sweep<T: Sample>(out: &mut [T], mask: &[u8], (w, h): (usize, usize), smooth: bool) {
    let bands = h.div_ceil(BAND);
    // the old first and last rows of every band, padded
    let edges: Vec<(Vec<T>, Vec<T>)> = (0..bands)
        .into_par_iter()
        .map(|b| {
            let (y0, y1) = (b * BAND, ((b + 1) * BAND).min(h));
            let mut first = vec![T::ZERO; w + 2];
            let mut last = vec![T::ZERO; w + 2];
            pad_row(&out[y0 * w..y0 * w + w], &mut first);
            pad_row(&out[(y1 - 1) * w..y1 * w], &mut last);
            (first, last)
        })
        .collect();
    let edges = &edges;
    out.par_chunks_mut(BAND * w)
        .enumerate()
        .for_each(|(b, chunk)| {
            crate::simd::run(SweepBand {
                chunk,
                b,
                w,
                edges,
                mask,
                smooth,
            })
        });
}

/// One band of [`sweep`] (band `b`, its rows `chunk`), as a kernel for [`crate::simd::run`].
struct SweepBand<'a, T> {
    chunk: &'a mut [T],
    b: usize,
    w: usize,
    /// Every band's old first and last rows, padded.
    edges: &'a [(Vec<T>, Vec<T>)],
    mask: &'a [u8],
    smooth: bool,
}

impl<T: Sample> crate::simd::Kernel for SweepBand<'_, T> {
    type Out = ();
    #[inline(always)]
    fn run<const B: usize>(self) {
        let SweepBand {
            chunk,
            b,
            w,
            edges,
            mask,
            smooth,
        } = self;
        let (rows, bands) = (chunk.len() / w, edges.len());
        let y0 = b * BAND;
        let mut cur = edges[b].0.clone();
        let mut prev = if b == 0 {
            cur.clone()
        } else {
            edges[b - 1].1.clone()
        };
        let mut next = vec![T::ZERO; w + 2];
        for ly in 0..rows {
            if ly + 1 < rows {
                pad_row(&chunk[(ly + 1) * w..(ly + 2) * w], &mut next);
            } else if b + 1 < bands {
                next.copy_from_slice(&edges[b + 1].0);
            } else {
                next.copy_from_slice(&cur);
            }
            let mrow = &mask[(y0 + ly) * w..(y0 + ly + 1) * w];
            let orow = &mut chunk[ly * w..(ly + 1) * w];
            sweep_row::<T, B>([&prev[..], &cur[..], &next[..]], mrow, orow, smooth);
            std::mem::swap(&mut prev, &mut cur);
            std::mem::swap(&mut cur, &mut next);
        }
    }
}

/// One sweep of a row: `orow` (the row's current values) gets every flagged pixel's (`mrow`)
/// statistic of its 8 neighbours, read from the padded rows above, at and below it (`rows3`,
/// old values; border replicated). Segments without a flagged pixel are skipped.
#[inline(always)]
pub(super) fn sweep_row<T: Sample, const B: usize>(
    rows3: [&[T]; 3],
    mrow: &[u8],
    orow: &mut [T],
    smooth: bool,
) {
    for (xs, len, from) in segments(0, orow.len()) {
        let m = &mrow[xs..xs + len];
        if any_set(&m[from..]) {
            let o = &mut orow[xs..xs + len];
            // the rule as a constant in each instance: the sorting network's exchanges that
            // only feed ranks the rule does not read are dropped
            if len == LANES && smooth {
                sweep_segment::<T, LANES, B>(rows3, xs, m, o, true);
            } else if len == LANES {
                sweep_segment::<T, LANES, B>(rows3, xs, m, o, false);
            } else {
                sweep_segment::<T, 0, B>(rows3, xs, m, o, smooth);
            }
        }
    }
}

/// The sweep's row kernel over `o.len()` pixels from column `xs` (`C` as in
/// `first_estimates_segment`): the 8 neighbours from the three padded rows through the
/// sorting network lane by lane; the flagged pixels (`m`) take the statistic.
#[inline(always)]
fn sweep_segment<T: Sample, const C: usize, const B: usize>(
    rows: [&[T]; 3],
    xs: usize,
    m: &[u8],
    o: &mut [T],
    smooth: bool,
) {
    let len = if C == 0 { o.len() } else { C };
    let two = T::one() + T::one();
    if C == LANES && LANES.is_multiple_of(B) {
        // blocks of B columns loaded from the rows into registers, sorted there, and only
        // the statistic stored
        for b0 in (0..LANES).step_by(B) {
            let mut r = [[T::ZERO; B]; 8];
            for (k, (ri, dx)) in NEIGHBOURS.into_iter().enumerate() {
                let at = xs + dx + b0;
                r[k].copy_from_slice(&rows[ri][at..at + B]);
            }
            block_sort8(&mut r);
            let (m, o) = (&m[b0..b0 + B], &mut o[b0..b0 + B]);
            if smooth {
                for j in 0..B {
                    let sum = r[2][j].raw() + r[3][j].raw() + r[4][j].raw() + r[5][j].raw();
                    o[j] = T::select(m[j] != 0, T::from_raw((sum + 2) >> 2), o[j]);
                }
            } else {
                for j in 0..B {
                    let val = r[4][j] - (r[4][j] - r[3][j]) / two;
                    o[j] = T::select(m[j] != 0, val, o[j]);
                }
            }
        }
        return;
    }
    let mut v = [[T::ZERO; LANES]; 8];
    for (k, (r, dx)) in NEIGHBOURS.into_iter().enumerate() {
        v[k][..len].copy_from_slice(&rows[r][xs + dx..xs + dx + len]);
    }
    lanes_sort8_blocks::<T, LANES, B>(&mut v);
    if smooth {
        for j in 0..len {
            let sum = v[2][j].raw() + v[3][j].raw() + v[4][j].raw() + v[5][j].raw();
            o[j] = T::select(m[j] != 0, T::from_raw((sum + 2) >> 2), o[j]);
        }
    } else {
        // ⌈(v₃ + v₄) / 2⌉ = v₄ − ⌊(v₄ − v₃) / 2⌋ (v₄ ≥ v₃), in the sample type
        for j in 0..len {
            let val = v[4][j] - (v[4][j] - v[3][j]) / two;
            o[j] = T::select(m[j] != 0, val, o[j]);
        }
    }
}
