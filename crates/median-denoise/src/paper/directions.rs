//! The four line directions of the paper's directional medians (eq. 9).

/// The four lines of eq. (9) through `(x, y)`, half-length `l`: 0° `(x+i, y)`, 45° `(x+i,
/// y−i)` (up and to the right, `f(m−l, n+l)`), 90° `(x, y+i)`, 135° `(x+i, y+i)`; coordinates
/// clamped into the image.
pub(crate) const DIRECTIONS: [(isize, isize); 4] = [(1, 0), (1, -1), (0, 1), (1, 1)];
