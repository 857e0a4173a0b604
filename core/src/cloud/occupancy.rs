//! [`OccupancyGrid`]: which cells of a regular grid lie near a point set, as a dense bit set,
//! for O(1) "is there a target point about here" tests.
//!
//! Why not the k-d tree: global registration scores thousands of pose hypotheses by the share of
//! the source they put on the target (`registration::consistency`), and a tree query per point
//! costs ~1 µs where a bit lookup costs a few ns. The grid is coarse by design (a point up to
//! about 1–2 cells from the set counts as near); exact distances come later, on the few
//! hypotheses that survive.

use nalgebra::Point3;

/// At most this many cells (bits): 32 MiB. A larger extent gets coarser cells.
const MAX_CELLS: usize = 1 << 28;

/// The cells within one cell (26-neighbourhood included) of any point of a set.
#[derive(Debug, Clone)]
pub struct OccupancyGrid {
    origin: Point3<f64>,
    inv_cell: f64,
    cell_m: f64,
    dims: [usize; 3],
    bits: Vec<u64>,
}

impl OccupancyGrid {
    /// The grid of `points` with cells `cell_m` wide (coarser, by doublings, where the set's extent
    /// would need more than 2²⁸ cells). `None` for an empty set or a cell that is not a positive
    /// finite length.
    pub fn build(points: &[Point3<f64>], cell_m: f64) -> Option<Self> {
        if !(cell_m.is_finite() && cell_m > 0.0) {
            return None;
        }
        let first = *points.first()?;
        let (lo, hi) = points
            .iter()
            .fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p)));
        let mut cell = cell_m;
        let dims = loop {
            // Two cells of margin each side hold the dilation, whatever the rounding.
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // finite, ≥ 0
            let dims = [0, 1, 2].map(|a| ((hi[a] - lo[a]) / cell).floor() as usize + 5);
            let cells = dims.iter().try_fold(1usize, |acc, &d| acc.checked_mul(d));
            match cells {
                Some(c) if c <= MAX_CELLS => break dims,
                _ => cell *= 2.0,
            }
        };
        let origin = lo - nalgebra::Vector3::repeat(2.0 * cell);
        let mut grid = Self {
            origin,
            inv_cell: 1.0 / cell,
            cell_m: cell,
            dims,
            bits: vec![0; (dims[0] * dims[1] * dims[2]).div_ceil(64)],
        };
        for p in points {
            // Inside by construction (≥ 1 cell from every face), so the dilation stays inside.
            let Some([x, y, z]) = grid
                .cell_of(p)
                .filter(|c| (0..3).all(|a| c[a] >= 1 && c[a] + 1 < grid.dims[a]))
            else {
                continue;
            };
            for dz in 0..3 {
                for dy in 0..3 {
                    for dx in 0..3 {
                        let i = grid.linear([x + dx - 1, y + dy - 1, z + dz - 1]);
                        grid.bits[i / 64] |= 1 << (i % 64);
                    }
                }
            }
        }
        Some(grid)
    }

    /// The cell edge in use (m): the one asked for unless the extent forced a coarser one.
    pub fn cell_m(&self) -> f64 {
        self.cell_m
    }

    fn cell_of(&self, p: &Point3<f64>) -> Option<[usize; 3]> {
        let mut out = [0usize; 3];
        for a in 0..3 {
            let c = ((p[a] - self.origin[a]) * self.inv_cell).floor();
            // Also rejects NaN (every comparison false).
            #[allow(clippy::cast_precision_loss)]
            if !(c >= 0.0 && c < self.dims[a] as f64) {
                return None;
            }
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // in range
            {
                out[a] = c as usize;
            }
        }
        Some(out)
    }

    fn linear(&self, [x, y, z]: [usize; 3]) -> usize {
        (z * self.dims[1] + y) * self.dims[0] + x
    }

    /// True when `p` falls in a cell next to (or holding) a point of the set; false outside the
    /// grid and for non-finite `p`.
    pub fn is_near(&self, p: &Point3<f64>) -> bool {
        self.cell_of(p).is_some_and(|c| {
            let i = self.linear(c);
            self.bits[i / 64] & (1 << (i % 64)) != 0
        })
    }
}
