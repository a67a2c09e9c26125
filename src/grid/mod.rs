//! Uniform-grid binning by counting sort: cell index per item, count per cell, exclusive prefix
//! sum, scatter. These are the CPU versions of the GPU stages `bin_count.wgsl`, `scan.wgsl` and
//! `scatter.wgsl`, with the same deterministic result: the items of a cell are in index order
//! (the CPU scatter is stable; the GPU scatters with atomics, then sorts each short cell list).

pub mod neighbours;

use glam::Vec3;

/// A dense axis-aligned grid of cubic cells.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridSpec {
    pub origin: Vec3,
    pub cell_size: f32,
    pub dims: [u32; 3],
}

impl GridSpec {
    /// Smallest grid of cells of at least `min_cell_size` covering [min, max].
    pub fn covering(min: Vec3, max: Vec3, min_cell_size: f32) -> GridSpec {
        let extent = max - min;
        let dims = [0, 1, 2].map(|k| ((extent[k] / min_cell_size).floor() as u32).max(1));
        // Stretch the cells until a whole number of them spans the axis that needs the most
        // stretching (fewer, larger cells are still valid); the other axes round up past max.
        let cell_size = (0..3).map(|k| extent[k] / dims[k] as f32).fold(min_cell_size, f32::max);
        let dims = [0, 1, 2].map(|k| ((extent[k] / cell_size).ceil() as u32).max(1));
        GridSpec { origin: min, cell_size, dims }
    }

    pub fn num_cells(&self) -> usize {
        self.dims.iter().map(|&d| d as usize).product()
    }

    /// Integer cell coordinates of a point, clamped into the grid.
    pub fn cell_coords(&self, p: Vec3) -> [i32; 3] {
        let rel = (p - self.origin) / self.cell_size;
        [0, 1, 2].map(|k| (rel[k].floor() as i32).clamp(0, self.dims[k] as i32 - 1))
    }

    /// Linear index of in-range cell coordinates (x fastest).
    pub fn linear_index(&self, c: [i32; 3]) -> u32 {
        (c[0] as u32) + self.dims[0] * ((c[1] as u32) + self.dims[1] * (c[2] as u32))
    }

    pub fn cell_index(&self, p: Vec3) -> u32 {
        self.linear_index(self.cell_coords(p))
    }

    /// The cell of `p` and the squared distance the point may move while `cell_index` certainly
    /// gives that cell still: the distance to the nearest face between cells, less a margin for
    /// the rounding of (p − origin) / cell_size (two f32 roundings, each within 2^-24 of the
    /// value; the margin doubles their sum), and less 10^-5 of it for the rounding of a squared
    /// displacement computed in f32. Zero for a point within the margin of a face.
    pub fn clearance(&self, p: Vec3) -> (u32, f32) {
        let c = self.cell_coords(p);
        let h = self.cell_size as f64;
        let mut reach = f64::INFINITY;
        let mut extent = h;
        for k in 0..3 {
            let rel = p[k] as f64 - self.origin[k] as f64;
            extent = extent.max(rel.abs() + h);
            let lower_face = c[k] as f64 * h;
            // The outermost cells extend to infinity (clamped).
            if c[k] > 0 {
                reach = reach.min(rel - lower_face);
            }
            if c[k] + 1 < self.dims[k] as i32 {
                reach = reach.min(lower_face + h - rel);
            }
        }
        let margin = 4.0 * f32::EPSILON as f64 * extent;
        let reach = (reach - margin).max(0.0);
        (self.linear_index(c), (reach * reach * (1.0 - 1e-5)) as f32)
    }

    pub fn contains_coords(&self, c: [i32; 3]) -> bool {
        (0..3).all(|k| c[k] >= 0 && c[k] < self.dims[k] as i32)
    }

    pub fn cell_center(&self, linear: u32) -> Vec3 {
        let x = linear % self.dims[0];
        let y = (linear / self.dims[0]) % self.dims[1];
        let z = linear / (self.dims[0] * self.dims[1]);
        self.origin + (Vec3::new(x as f32, y as f32, z as f32) + 0.5) * self.cell_size
    }
}

/// Items grouped by cell in compressed rows: the items of cell c are
/// `items[offsets[c] as usize..offsets[c + 1] as usize]`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CellLists {
    pub offsets: Vec<u32>,
    pub items: Vec<u32>,
}

impl CellLists {
    pub fn cell(&self, c: u32) -> &[u32] {
        &self.items[self.offsets[c as usize] as usize..self.offsets[c as usize + 1] as usize]
    }
}

/// Stage 1: count items per cell.
pub fn count_per_cell(cells: &[u32], num_cells: usize, counts: &mut Vec<u32>) {
    counts.clear();
    counts.resize(num_cells + 1, 0);
    for &c in cells {
        counts[c as usize] += 1;
    }
}

/// Stage 2: exclusive prefix sum in place; the extra last entry receives the total.
pub fn exclusive_scan(values: &mut [u32]) {
    let mut running = 0u32;
    for v in values.iter_mut() {
        let count = *v;
        *v = running;
        running += count;
    }
}

/// Stage 3: scatter item indices into their cell's range, in index order (a stable counting sort).
/// The offsets serve as the write cursors and are shifted back afterwards, so no scratch buffer
/// is allocated per step.
pub fn scatter(cells: &[u32], offsets: &mut [u32], items: &mut Vec<u32>) {
    items.clear();
    items.resize(cells.len(), 0);
    for (i, &c) in cells.iter().enumerate() {
        items[offsets[c as usize] as usize] = i as u32;
        offsets[c as usize] += 1;
    }
    // Each cursor now points at the next cell's start.
    offsets.copy_within(0..offsets.len() - 1, 1);
    offsets[0] = 0;
}

/// Counting sort of items by cell: count, scan, scatter.
pub fn counting_sort(cells: &[u32], num_cells: usize, lists: &mut CellLists) {
    count_per_cell(cells, num_cells, &mut lists.offsets);
    exclusive_scan(&mut lists.offsets);
    scatter(cells, &mut lists.offsets, &mut lists.items);
}

/// Bins items that may cover many cells (wall triangles): `pairs` are (cell, item).
pub fn bin_pairs(pairs: &[(u32, u32)], num_cells: usize) -> CellLists {
    let cells: Vec<u32> = pairs.iter().map(|p| p.0).collect();
    let mut lists = CellLists::default();
    counting_sort(&cells, num_cells, &mut lists);
    for item in lists.items.iter_mut() {
        *item = pairs[*item as usize].1;
    }
    lists
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_point_within_its_clearance_stays_in_its_cell() {
        // Points anywhere in and around a grid, many of them a few ulps from a face, moved by
        // up to 0.999999 of their clearance, mostly straight at the nearest face: `cell_index`
        // gives the same cell every time. With the rounding margin left out this fails.
        let grid = GridSpec { origin: Vec3::new(-0.37, 0.011, 2.5), cell_size: 0.0048, dims: [300, 7, 41] };
        let mut rng = crate::world::sizes::Rng::new(17);
        let mut moved_far = 0;
        for n in 0..400_000 {
            let mut p = grid.origin
                + Vec3::new(rng.uniform() as f32, rng.uniform() as f32, rng.uniform() as f32)
                    * Vec3::new(310.0, 9.0, 43.0)
                    * grid.cell_size
                - grid.cell_size;
            if n % 2 == 0 {
                // Onto a face of the cell along one axis, then a few ulps off it.
                let k = n / 2 % 3;
                let face = ((p[k] - grid.origin[k]) / grid.cell_size).round() * grid.cell_size + grid.origin[k];
                p[k] = f32::from_bits((face.to_bits() as i64 + (n as i64 / 6 % 41) - 20) as u32);
            }
            let (cell, clearance2) = grid.clearance(p);
            assert_eq!(cell, grid.cell_index(p));
            if clearance2 == 0.0 || !clearance2.is_finite() {
                continue;
            }
            let fraction = [0.999999, 0.99, 0.5][n % 3];
            let direction = if n % 4 == 0 {
                Vec3::new(rng.normal() as f32, rng.normal() as f32, rng.normal() as f32).normalize()
            } else {
                // Towards the nearest face.
                let rel = (p - grid.origin) / grid.cell_size;
                let k = (0..3)
                    .min_by(|&a, &b| {
                        let d = |k: usize| (rel[k] - rel[k].round()).abs();
                        d(a).total_cmp(&d(b))
                    })
                    .unwrap();
                let mut d = Vec3::ZERO;
                d[k] = if rel[k] > rel[k].round() { -1.0 } else { 1.0 };
                d
            };
            let q = p + direction * (clearance2.sqrt() * fraction);
            if (q - p).length_squared() < clearance2 {
                assert_eq!(grid.cell_index(q), cell, "{p} moved to {q} within its clearance {clearance2}");
                moved_far += 1;
            }
        }
        assert!(moved_far > 100_000, "{moved_far} points moved within their clearance");
    }

    #[test]
    fn scan_is_exclusive() {
        let mut v = vec![3, 0, 2, 5, 0];
        exclusive_scan(&mut v);
        assert_eq!(v, vec![0, 3, 3, 5, 10]);
    }

    #[test]
    fn counting_sort_groups_in_index_order() {
        let cells = vec![2, 0, 2, 1, 0, 2];
        let mut lists = CellLists::default();
        counting_sort(&cells, 3, &mut lists);
        assert_eq!(lists.offsets, vec![0, 2, 3, 6]);
        assert_eq!(lists.cell(0), &[1, 4]);
        assert_eq!(lists.cell(1), &[3]);
        assert_eq!(lists.cell(2), &[0, 2, 5]);
    }

    #[test]
    fn grid_covers_domain() {
        let g = GridSpec::covering(Vec3::ZERO, Vec3::new(1.0, 0.5, 0.25), 0.1);
        assert_eq!(g.dims, [8, 4, 2]);
        assert!(g.cell_size >= 0.1);
        assert_eq!(g.cell_index(Vec3::new(0.999, 0.499, 0.249)), g.num_cells() as u32 - 1);
    }
}
