//! Verlet neighbour list with a skin (Verlet 1967; the `neighbor ... bin` of LAMMPS/LIGGGHTS):
//! each particle's contact candidates, every j whose surface was within `margin` of its own when
//! the list was built. While no particle has moved more than half the skin since, no pair outside
//! the list can touch (each of the two moved less than skin/2), so the contact pass reads the list
//! instead of searching 27 cells every step, and the binning runs only when the list is rebuilt.
//!
//! The candidates of a particle are in the order the 27-cell search finds them (cells z, y, x,
//! each in index order), so a list built at the current positions gives the contact pass exactly
//! the pairs, in exactly the order, of the GPU's per-step cell search (`shaders/contacts.wgsl`).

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
/// The centres at the last build (the origin) live in the simulation state, so a run resumed from
/// a checkpoint rebuilds the very same list and continues bit for bit.
pub struct VerletList {
    /// Cells wide enough for the longest candidate distance (2 r_max + margin).
    grid: GridSpec,
    /// Distance beyond contact (and bridge reach) kept in the list [m]; 0 rebuilds every step.
    skin: f32,
    /// The bridge reach (0 when dry) plus the skin.
    margin: f32,
    cell_of: Vec<u32>,
    cells: CellLists,
    list: NeighbourList,
    /// Whether `list` was built from the current origin.
    built: bool,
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
            cells: CellLists::default(),
            list: NeighbourList::default(),
            built: false,
            builds: 0,
        }
    }

    /// How many times the list was built.
    pub fn builds(&self) -> u64 {
        self.builds
    }

    /// The list as last updated.
    pub fn list(&self) -> &NeighbourList {
        &self.list
    }

    /// Makes the list valid at `position`. `origin` holds the centres it was built from (empty:
    /// none, or the particle arrays changed since); when a particle has moved more than half the
    /// skin from its origin, the origin becomes `position` and the list is rebuilt.
    pub fn update(&mut self, position: &[Vec4], origin: &mut Vec<Vec4>) {
        if !self.holds(position, origin) {
            origin.clear();
            origin.extend_from_slice(position);
            self.built = false;
        }
        if !self.built {
            self.cell_of.clear();
            self.cell_of.extend(origin.iter().map(|x| self.grid.cell_index(x.truncate())));
            counting_sort(&self.cell_of, self.grid.num_cells(), &mut self.cells);
            self.list = NeighbourList::build(&self.grid, &self.cells, origin, self.margin);
            self.built = true;
            self.builds += 1;
        }
    }

    /// Whether a list built at `origin` still holds every pair that can touch at `position`.
    fn holds(&self, position: &[Vec4], origin: &[Vec4]) -> bool {
        if self.skin <= 0.0 || position.len() != origin.len() {
            return false;
        }
        let limit = (0.5 * self.skin) * (0.5 * self.skin);
        position.par_iter().zip(origin.par_iter()).with_min_len(4096).all(|(x, x0)| {
            // Not `>`: a NaN displacement rebuilds too.
            (x.truncate() - x0.truncate()).length_squared() <= limit && x.w == x0.w
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::sizes::Rng;

    #[test]
    fn list_holds_exactly_the_pairs_within_the_margin_in_cell_order() {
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
        let mut origin = Vec::new();
        list.update(&position, &mut origin);
        let cell = |x: Vec4| list.grid.cell_index(x.truncate());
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
