//! A borrowed row-major plane and the row-band parallel driver every filter uses.
use rayon::prelude::*;

use crate::error::Result;

/// Rows per parallel task: enough work to amortise the task, small enough that the two cores
/// stay busy to the end of the image.
pub(crate) const BAND: usize = 32;

/// A `w × h` row-major plane.
#[derive(Clone, Copy)]
pub(crate) struct Plane<'a, T> {
    pub d: &'a [T],
    pub w: usize,
    pub h: usize,
}

impl<'a, T: Copy> Plane<'a, T> {
    pub fn new(d: &'a [T], w: usize, h: usize) -> Self {
        debug_assert_eq!(d.len(), w * h);
        Plane { d, w, h }
    }

    /// The sample at `(x, y)` with coordinates clamped into the image (replicated border).
    #[inline(always)]
    pub fn clamped(&self, x: isize, y: isize) -> T {
        let xx = x.clamp(0, self.w as isize - 1) as usize;
        let yy = y.clamp(0, self.h as isize - 1) as usize;
        self.d[yy * self.w + xx]
    }

    /// The window `[x−r, x+r] × [y−r, y+r]` clipped to the image: `(x0, x1, y0, y1)`, ends
    /// inclusive.
    #[inline(always)]
    pub fn window(&self, x: usize, y: usize, r: usize) -> (usize, usize, usize, usize) {
        (
            x.saturating_sub(r),
            (x + r).min(self.w - 1),
            y.saturating_sub(r),
            (y + r).min(self.h - 1),
        )
    }
}

/// Runs `f(first_row, rows)` on bands of [`BAND`] rows of `out` (a `w`-wide plane) in
/// parallel.
pub(crate) fn par_bands<T: Send>(
    out: &mut [T],
    w: usize,
    f: impl Fn(usize, &mut [T]) -> Result<()> + Sync,
) -> Result<()> {
    out.par_chunks_mut(BAND * w)
        .enumerate()
        .try_for_each(|(i, chunk)| f(i * BAND, chunk))
}
