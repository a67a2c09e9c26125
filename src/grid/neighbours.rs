//! Verlet neighbour list with a skin (Verlet 1967; the `neighbor ... bin` of LAMMPS/LIGGGHTS):
//! each particle's contact candidates, every j whose surface was within `margin` of its own when
//! the list was built. While no particle has moved more than half the skin since, no pair outside
//! the list can touch (each of the two moved less than skin/2), so the contact pass reads the list
//! instead of searching 27 cells every step, and the binning runs only when the list is rebuilt.
//!
//! Every step the candidates of each particle are put in the order the 27-cell search of the
//! binning grid would visit them at the current positions (cells z, y, x, each in index order),
//! so the contact pass sees exactly the touching pairs, in exactly the order, of the GPU's
//! per-step cell search (`shaders/contacts.wgsl`), however old the list.

use super::{CellLists, GridSpec, counting_sort};
use glam::{Vec3, Vec4};
use rayon::prelude::*;

/// The candidates of every particle in compressed rows: particle i's are
/// `items[offsets[i] as usize..offsets[i + 1] as usize]`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NeighbourList {
    pub offsets: Vec<u32>,
    pub items: Vec<u32>,
}

/// Particles per parallel task of the build (its rows are concatenated in particle order).
const BUILD_CHUNK: usize = 1024;

impl NeighbourList {
    pub fn of(&self, i: usize) -> &[u32] {
        &self.items[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }

    /// Every j ≠ i with |x_j − x_i| < r_i + r_j + `margin`, from the 27 cells around i's cell in
    /// `cells` (binned on `grid`, whose cells must be at least 2 r_max + `margin` wide).
    pub fn build(grid: &GridSpec, cells: &CellLists, position: &[Vec4], margin: f32) -> NeighbourList {
        let dims = grid.dims.map(|d| d as i32);
        let rows: Vec<(Vec<u32>, Vec<u32>)> = position
            .par_chunks(BUILD_CHUNK)
            .enumerate()
            .map(|(chunk, xs)| {
                let mut counts = Vec::with_capacity(xs.len());
                let mut items = Vec::new();
                for (k, pi) in xs.iter().enumerate() {
                    let i = chunk * BUILD_CHUNK + k;
                    let x = pi.truncate();
                    let before = items.len();
                    let home = grid.cell_coords(x);
                    // The three cells of a row in x are consecutive in the sorted order: 9 runs.
                    let (x_lo, x_hi) = ((home[0] - 1).max(0), (home[0] + 1).min(dims[0] - 1));
                    for z in (home[2] - 1).max(0)..=(home[2] + 1).min(dims[2] - 1) {
                        for y in (home[1] - 1).max(0)..=(home[1] + 1).min(dims[1] - 1) {
                            let first = grid.linear_index([x_lo, y, z]) as usize;
                            let last = grid.linear_index([x_hi, y, z]) as usize;
                            let run = &cells.items[cells.offsets[first] as usize..cells.offsets[last + 1] as usize];
                            for &j in run {
                                let pj = position[j as usize];
                                let reach = pi.w + pj.w + margin;
                                if j as usize != i && (pj.truncate() - x).length_squared() < reach * reach {
                                    items.push(j);
                                }
                            }
                        }
                    }
                    counts.push((items.len() - before) as u32);
                }
                (counts, items)
            })
            .collect();
        let mut list = NeighbourList { offsets: Vec::with_capacity(position.len() + 1), items: Vec::new() };
        list.offsets.push(0);
        for (counts, items) in rows {
            for c in counts {
                list.offsets.push(list.offsets.last().unwrap() + c);
            }
            list.items.extend_from_slice(&items);
        }
        list
    }
}

/// A neighbour list kept valid across steps: rebuilt when a particle has moved more than half the
/// skin since the last build, or when the particle arrays changed (insertion, removal, reorder).
pub struct VerletList {
    /// Cells wide enough for the longest candidate distance (2 r_max + margin).
    grid: GridSpec,
    /// Distance beyond contact (and bridge reach) kept in the list [m]; 0 rebuilds every step.
    skin: f32,
    /// The bridge reach (0 when dry) plus the skin.
    margin: f32,
    /// Scratch: each particle's cell in this list's grid at a build.
    cell_of: Vec<u32>,
    /// Each particle's cell in the binning grid at the last build, and the squared distance it
    /// may move from there while certainly staying in that cell (`GridSpec::clearance`): most
    /// particles of a dense bed move less, and their cell need not be computed each step.
    origin_cells: Vec<u32>,
    origin_clearance2: Vec<f32>,
    /// Each particle's cell in the binning grid at the positions of this update.
    current_cells: Vec<u32>,
    /// Each particle's cell in the binning grid when the rows were last ordered; empty when they
    /// have not been since the last build.
    ordered_cells: Vec<u32>,
    /// Scratch: the rows to order again (some partner changed cell).
    stale: Vec<bool>,
    /// The binning of the last build.
    cells: CellLists,
    list: NeighbourList,
    /// Centres and radii at the last build; empty when the list must be rebuilt.
    origin: Vec<Vec4>,
    builds: u64,
}

impl VerletList {
    /// A list for spheres up to `max_radius` in [`domain_min`, `domain_max`], holding pairs up to
    /// `bridge_reach` + `skin` apart.
    pub fn new(domain_min: Vec3, domain_max: Vec3, max_radius: f32, bridge_reach: f32, skin: f32) -> VerletList {
        let margin = bridge_reach + skin;
        VerletList {
            grid: GridSpec::covering(domain_min, domain_max, 2.0 * max_radius + margin),
            skin,
            margin,
            cell_of: Vec::new(),
            origin_cells: Vec::new(),
            origin_clearance2: Vec::new(),
            current_cells: Vec::new(),
            ordered_cells: Vec::new(),
            stale: Vec::new(),
            cells: CellLists::default(),
            list: NeighbourList::default(),
            origin: Vec::new(),
            builds: 0,
        }
    }

    /// The particle arrays changed (indices moved, particles came or went): rebuild before use.
    pub fn invalidate(&mut self) {
        self.origin.clear();
    }

    /// How many times the list was built.
    pub fn builds(&self) -> u64 {
        self.builds
    }

    /// The list as last updated.
    pub fn list(&self) -> &NeighbourList {
        &self.list
    }

    /// Each particle's cell in the binning grid at the positions of the last update.
    pub fn cells(&self) -> &[u32] {
        &self.ordered_cells
    }

    /// Makes the list valid at `position`, rebuilding it when some particle has moved more than
    /// half the skin since the last build, and orders each particle's candidates as the 27-cell
    /// search of `order_grid` (the binning grid) at `position` would visit them.
    pub fn update(&mut self, position: &[Vec4], order_grid: &GridSpec) {
        if !self.holds(position, order_grid) {
            self.cell_of.clear();
            self.cell_of.extend(position.iter().map(|x| self.grid.cell_index(x.truncate())));
            counting_sort(&self.cell_of, self.grid.num_cells(), &mut self.cells);
            self.list = NeighbourList::build(&self.grid, &self.cells, position, self.margin);
            self.origin.clear();
            self.origin.extend_from_slice(position);
            (self.origin_cells, self.origin_clearance2) =
                position.par_iter().with_min_len(4096).map(|x| order_grid.clearance(x.truncate())).unzip();
            self.current_cells.clone_from(&self.origin_cells);
            self.ordered_cells.clear();
            self.builds += 1;
        }
        self.order_by_cells();
    }

    /// Whether the list built at `origin` still holds every pair that can touch at `position`;
    /// while it does, puts each particle's cell in `order_grid` at `position` in `current_cells`
    /// (from the same displacement: within its clearance a particle is in its cell of the build).
    fn holds(&mut self, position: &[Vec4], order_grid: &GridSpec) -> bool {
        if self.skin <= 0.0 || position.len() != self.origin.len() {
            return false;
        }
        let limit = (0.5 * self.skin) * (0.5 * self.skin);
        self.current_cells.resize(position.len(), 0);
        let origin = self.origin.par_iter().zip(self.origin_cells.par_iter().zip(self.origin_clearance2.par_iter()));
        self.current_cells.par_iter_mut().zip(position.par_iter().zip(origin)).with_min_len(4096).all(
            |(cell, (x, (x0, (&origin_cell, &clearance2))))| {
                let moved2 = (x.truncate() - x0.truncate()).length_squared();
                *cell = if moved2 < clearance2 { origin_cell } else { order_grid.cell_index(x.truncate()) };
                // Not `>`: a NaN displacement rebuilds too.
                moved2 <= limit && x.w == x0.w
            },
        )
    }

    /// Sorts each row by (cell of the partner in `current_cells`, partner index): the order
    /// in which a 27-cell search visits them (cells z, y, x ascending, each in index order). The
    /// contact pass sums forces and packs history rows in this order, so the CPU stepper gives
    /// the GPU's search order at every step, however old the list, and a resumed run continues bit
    /// for bit. The rows change little from step to step: insertion sort, and between builds
    /// only of the rows holding a particle that changed cell since the last ordering (the list is
    /// symmetric: those are the rows of its partners).
    fn order_by_cells(&mut self) {
        let n = self.current_cells.len();
        let all_stale = self.ordered_cells.len() != n;
        self.stale.clear();
        self.stale.resize(n, all_stale);
        if !all_stale {
            for (c, (now, before)) in self.current_cells.iter().zip(&self.ordered_cells).enumerate() {
                if now != before {
                    for &j in self.list.of(c) {
                        self.stale[j as usize] = true;
                    }
                }
            }
        }
        std::mem::swap(&mut self.ordered_cells, &mut self.current_cells);
        let key = |j: u32| (self.ordered_cells[j as usize], j);
        let stale = &self.stale;
        // Rows of BUILD_CHUNK particles at a time, in parallel.
        let mut chunks = Vec::with_capacity(n.div_ceil(BUILD_CHUNK));
        let mut rest = self.list.items.as_mut_slice();
        for first in (0..n).step_by(BUILD_CHUNK) {
            let last = (first + BUILD_CHUNK).min(n);
            let rows = &self.list.offsets[first..=last];
            let (chunk, tail) = rest.split_at_mut((rows[rows.len() - 1] - rows[0]) as usize);
            chunks.push((rows, chunk));
            rest = tail;
        }
        chunks.into_par_iter().enumerate().for_each(|(chunk, (rows, items))| {
            for (k, w) in rows.windows(2).enumerate() {
                if !stale[chunk * BUILD_CHUNK + k] {
                    continue;
                }
                let row = &mut items[(w[0] - rows[0]) as usize..(w[1] - rows[0]) as usize];
                for n in 1..row.len() {
                    let mut m = n;
                    while m > 0 && key(row[m - 1]) > key(row[m]) {
                        row.swap(m - 1, m);
                        m -= 1;
                    }
                }
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::sizes::Rng;

    #[test]
    fn list_holds_exactly_the_pairs_within_the_margin_in_search_order() {
        let mut rng = Rng::new(3);
        let position: Vec<Vec4> = (0..2000)
            .map(|_| {
                let r = (0.001 * 4f64.powf(rng.uniform().powi(2))) as f32;
                (Vec3::new(rng.uniform() as f32, rng.uniform() as f32, rng.uniform() as f32) * 0.04).extend(r)
            })
            .collect();
        let margin = 0.0005;
        let max_radius = position.iter().map(|x| x.w).fold(0.0, f32::max);
        let mut list = VerletList::new(Vec3::ZERO, Vec3::splat(0.04), max_radius, 0.0, margin);
        let binning = GridSpec::covering(Vec3::ZERO, Vec3::splat(0.04), 2.0 * max_radius);
        list.update(&position, &binning);
        let cell = |x: Vec4| binning.cell_index(x.truncate());
        let mut pairs = 0;
        for (i, xi) in position.iter().enumerate() {
            let row = list.list().of(i);
            let mut expected: Vec<u32> = (0..position.len() as u32)
                .filter(|&j| {
                    let xj = position[j as usize];
                    let reach = xi.w + xj.w + margin;
                    j as usize != i && (xj.truncate() - xi.truncate()).length_squared() < reach * reach
                })
                .collect();
            // The search's order: by cell, then by index.
            expected.sort_by_key(|&j| (cell(position[j as usize]), j));
            assert_eq!(row, expected.as_slice(), "particle {i}");
            pairs += row.len();
        }
        assert!(pairs > 2000, "{pairs} listed pairs");
    }
}
