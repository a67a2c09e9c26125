//! llvmpipe's loop budget: every loop pass of a shader counts against one budget of 65,535
//! passes, and past it every loop exits at once, silently (Mesa's `LP_MAX_TGSI_LOOP_ITERATIONS`).
//! Measured on lavapipe (Mesa 22.3.6, "llvmpipe (LLVM 15.0.6, 256 bits)", tests/gpu_loop_budget.rs):
//!
//! - the budget is shared by the 8 invocations that llvmpipe runs together in one 256-bit SIMD
//!   vector (invocations 8k..8k+7): a pass counts once while any of the 8 lanes is still looping,
//!   so a lane's loop is cut short by its neighbours' passes too;
//! - a loop of n iterations costs n + 1 passes, and a loop that is skipped (`continue` before it,
//!   an `if` around it, or 0 iterations) still costs 1 pass: an inner loop costs at least one pass
//!   per iteration of the loop around it.
//!
//! `contact_pass_bound` bounds the passes of the contact pass (shaders/contacts.wgsl) for a batch
//! of lanes from what a case allows: the size ratio (how many small particles fit next to a large
//! one, touching or held by a liquid bridge), the history slots and the triangles binned to one
//! cell. The other stages are bounded by
//! constants: binning (`sort_cells` 33,153 passes, `rank_large` `RANK_MAX` + 1), the scan (133) and
//! the recorder (`wall_slots` + 1); integration and cell counting have no loops.
//! `GpuStepper::new` refuses, with what to change, a case whose bound exceeds the adapter's budget.

use super::binning::{RANK_MAX, SORT_MAX};
use crate::stepper::BLOWUP_OVERLAP;
use crate::world::World;

/// Passes llvmpipe allows per batch of lanes before it ends every loop.
pub const LLVMPIPE_LOOP_PASSES: u64 = 65_535;

/// Neighbours the contact pass lists a round (`LISTED_NEIGHBOURS` in contacts.wgsl).
pub const LISTED_NEIGHBOURS: u64 = 64;

/// A software adapter's limit on loop passes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LoopBudget {
    /// Passes allowed for one batch of `lanes` invocations.
    pub passes: u64,
    /// Invocations that share the budget (one SIMD vector of f32 lanes).
    pub lanes: u64,
}

/// llvmpipe's budget for an adapter of this name, `None` for adapters without one (hardware
/// GPUs). The lanes come from the vector width llvmpipe puts in its name
/// ("llvmpipe (LLVM 15.0.6, 256 bits)"); 16 lanes (512 bits) when the name does not say.
pub fn adapter_loop_budget(adapter_name: &str) -> Option<LoopBudget> {
    if !adapter_name.contains("llvmpipe") {
        return None;
    }
    let bits =
        adapter_name.split(['(', ')', ',']).find_map(|part| part.trim().strip_suffix(" bits")?.parse::<u64>().ok());
    let lanes = bits.map_or(16, |b| (b / 32).max(1));
    Some(LoopBudget { passes: LLVMPIPE_LOOP_PASSES, lanes })
}

/// One loop (or group of loops) of a bound, with the passes it can take.
#[derive(Clone, Debug, PartialEq)]
pub struct LoopTerm {
    pub what: String,
    pub passes: u64,
}

/// The most loop passes one batch of lanes can take, term by term.
#[derive(Clone, Debug, PartialEq)]
pub struct LoopBound {
    pub lanes: u64,
    pub terms: Vec<LoopTerm>,
    /// The numbers the terms come from, for messages.
    pub size_ratio: f64,
    pub neighbours_per_row: u64,
    pub touching: u64,
    pub slots: u64,
    pub wall_candidates: u64,
}

impl LoopBound {
    pub fn total(&self) -> u64 {
        self.terms.iter().map(|t| t.passes).sum()
    }

    /// The term with the most passes.
    pub fn largest(&self) -> &LoopTerm {
        self.terms.iter().max_by_key(|t| t.passes).expect("terms")
    }
}

/// Densest packing of equal balls (Kepler): π / √18.
const KEPLER: f64 = 0.740_480_489_693_061;

/// Particle centres that fit in a box `a` × `b` × `b` when no two are closer than `2 rho`:
/// disjoint balls of radius `rho` in the box widened by `rho`, at most at the densest packing.
fn centres_in_box(a: f64, b: f64, rho: f64) -> u64 {
    let ball = 4.0 / 3.0 * std::f64::consts::PI * rho.powi(3);
    (KEPLER * (a + 2.0 * rho) * (b + 2.0 * rho).powi(2) / ball).floor() as u64
}

/// The most particles of radius `r` that can touch one of radius `big` when overlaps stay within
/// `BLOWUP_OVERLAP` of the smaller radius (`max_near` with no reach).
pub fn max_touching(big: f64, r: f64) -> u64 {
    max_near(big, r, 0.0)
}

/// The most particles of radius `r` whose centres lie within `reach` beyond contact with one of
/// radius `big`, for a reach well below r: the centres lie in the shell from
/// `big + r - overlap r` to `big + r + reach` (width w = overlap r + reach) and at least
/// `s = (2 - overlap) r` apart, so seen from the large centre two of them are at least
/// 2 asin(rho' / (big + r + reach)) apart, rho'² = (s / 2)² - (w / 2)², and the caps of that
/// angular radius they subtend are disjoint: N ≤ 2 / (1 - cos θ).
pub fn max_near(big: f64, r: f64, reach: f64) -> u64 {
    let overlap = BLOWUP_OVERLAP as f64;
    let rho = ((1.0 - overlap / 2.0) * r).powi(2) - ((overlap * r + reach) / 2.0).powi(2);
    let sin = rho.sqrt() / (big + r + reach);
    let cos = (1.0 - sin * sin).sqrt();
    (2.0 / (1.0 - cos)).floor() as u64
}

/// The most particles of radius `r` a liquid bridge or a contact can hold next to one of radius
/// `big`: touching ones (`max_touching`), or with bridges reaching `reach` beyond contact, every
/// centre in the shell from `big + r - overlap` to `big + r + reach`, at most at the densest
/// packing of balls of radius rho = (1 - overlap / 2) r in that shell widened by rho.
pub fn max_interacting(big: f64, r: f64, reach: f64) -> u64 {
    let touching = max_touching(big, r);
    if reach <= 0.0 {
        return touching;
    }
    let overlap = BLOWUP_OVERLAP as f64 * r;
    let rho = (1.0 - BLOWUP_OVERLAP as f64 / 2.0) * r;
    let (inner, outer) = ((big + r - overlap - rho).max(0.0), big + r + reach + rho);
    let shell = 4.0 / 3.0 * std::f64::consts::PI * (outer.powi(3) - inner.powi(3));
    let ball = 4.0 / 3.0 * std::f64::consts::PI * rho.powi(3);
    touching.max((KEPLER * shell / ball).floor() as u64)
}

/// Most particle centres in one row of three cells (one run of the neighbour loop).
pub fn max_per_row(world: &World) -> u64 {
    let r = world.min_radius as f64;
    let rho = (1.0 - BLOWUP_OVERLAP as f64 / 2.0) * r;
    let c = world.grid.cell_size as f64;
    centres_in_box(3.0 * c, c, rho)
}

/// The most wall primitives binned to one cell.
pub fn max_wall_candidates(world: &World) -> u64 {
    let cells = &world.walls.wall_cells;
    cells.offsets.windows(2).map(|w| (w[1] - w[0]) as u64).max().unwrap_or(0)
}

/// Bound on the loop passes of one batch of `lanes` contact-pass invocations (contacts.wgsl), loop
/// by loop, from the case's limits (particles inside the domain; those that left wait in the
/// parking cell, which no search visits).
pub fn contact_pass_bound(world: &World, lanes: u64) -> LoopBound {
    let slots = world.contact_slots() as u64;
    let wall_slots = world.wall_slots() as u64;
    let row = max_per_row(world);
    // Liquid bridges hold partners beyond contact, up to `bridge_reach`.
    let wet = world.bridge_reach > 0.0;
    // The scan lists the neighbours within `listing_reach` beyond contact: dry, a rounding's
    // slack; wet, the longest bridge.
    let (big, small, listing) = (world.max_radius as f64, world.min_radius as f64, world.params.listing_reach as f64);
    let touching = if wet { max_interacting(big, small, listing) } else { max_near(big, small, listing) };
    // A history row holds the last step's contacts: at most `slots`, at most `touching`.
    let history = slots.min(touching);
    let candidates = 9 * row;
    let walls = max_wall_candidates(world);
    let w = crate::layout::MAX_WALL_CANDIDATES as u64;
    // The neighbour scan lists up to `LISTED_NEIGHBOURS` a round, so a lane takes up to
    // `rounds` rounds; a pass counts while any lane is in the loop, and lanes in different
    // rounds add their scans up, at most `lanes` of them.
    let listed = LISTED_NEIGHBOURS;
    let rounds = touching / listed + 1;
    let scans = rounds.min(lanes);
    let laws = rounds + (rounds * listed).min(lanes * touching);
    let terms = vec![
        LoopTerm { what: format!("length of the history row (up to {history} slots)"), passes: history + 1 },
        LoopTerm { what: "length of the wall history row".into(), passes: wall_slots + 1 },
        LoopTerm {
            what: format!("rounds of listing neighbours (up to {touching} listed, {listed} a round)"),
            passes: rounds + 1,
        },
        LoopTerm {
            what: format!(
                "neighbour scan (9 rows of 3 cells, up to {row} particles each; {scans} rounds apart in the batch)"
            ),
            passes: scans * (candidates + 9) + rounds,
        },
        LoopTerm { what: format!("contact laws of the listed neighbours (up to {touching} a lane)"), passes: laws },
        LoopTerm {
            what: format!("history search: {laws} listed neighbours x {} slots", history + 1),
            passes: laws * (history + 1),
        },
        // A particle reads a partner's share only for bridges its own history row holds.
        LoopTerm {
            what: if wet {
                format!(
                    "partner's share of each held bridge: entered once per listed neighbour, up to {} in the batch x {} slots",
                    laws.min(lanes * history),
                    history
                )
            } else {
                "partner's share of each held bridge (dry: entered once per listed neighbour)".into()
            },
            passes: laws + if wet { laws.min(lanes * history) * history } else { 0 },
        },
        LoopTerm {
            what: "liquid bookkeeping: bridge reach, shares of new bridges, liquid of ruptured ones".into(),
            passes: (wall_slots + 1) + (history + 1) + (history + 1) + (wall_slots + 1),
        },
        LoopTerm { what: format!("wall candidates (up to {walls} primitives binned to one cell)"), passes: walls + 1 },
        LoopTerm { what: format!("sorting wall candidates ({w} kept)"), passes: walls * (w + 1) },
        LoopTerm {
            what: "wall de-duplication: against the other candidates' triangles and the accepted contacts".into(),
            passes: (w + 1) + w * (w + 1) + w * (wall_slots + 1),
        },
        LoopTerm {
            what: format!("wedges shared with nearer wall contacts, each checked against the {w} candidates"),
            passes: wall_slots * (wall_slots + 1) + wall_slots * wall_slots * (w + 1),
        },
        LoopTerm {
            what: "normal laws of the kept wall contacts, before the friction a fold's contacts share".into(),
            passes: wall_slots + 1,
        },
        LoopTerm { what: "the pressing of each fold's contacts, summed over the fold".into(), passes: wall_slots + 1 },
        LoopTerm {
            what: "bridges of wall contacts that ended or touch no longer passed on".into(),
            passes: (wall_slots + 1) + wall_slots * 2 * (wall_slots + 1),
        },
        LoopTerm {
            what: "wall history matching".into(),
            passes: (wall_slots + 1)
                + wall_slots * (wall_slots + 1)
                + (wall_slots + 1)
                + wall_slots * ((wall_slots + 1) + wall_slots * (wall_slots + 1))
                + (wall_slots + 1)
                + (wall_slots + 1),
        },
    ];
    LoopBound {
        lanes,
        terms,
        size_ratio: (world.max_radius / world.min_radius) as f64,
        neighbours_per_row: row,
        touching,
        slots,
        wall_candidates: walls,
    }
}

/// Passes of the binning's insertion sort for one batch of cells of up to `SORT_MAX` items (its
/// worst, reversed, order): t + 1 passes for item t, plus the outer loop.
pub fn insertion_sort_passes() -> u64 {
    (SORT_MAX as u64 + 1) + (0..SORT_MAX as u64).map(|t| t + 1).sum::<u64>()
}

/// Passes of the binning's rank sort for one batch in cells of up to `RANK_MAX` items.
pub fn rank_sort_passes() -> u64 {
    RANK_MAX as u64 + 1
}

/// The most passes of any binning stage for one batch, whatever the case.
pub fn binning_bound() -> u64 {
    insertion_sort_passes().max(rank_sort_passes())
}

/// Refuses a case whose contact pass could run past the adapter's loop budget, saying which loop
/// and what to change; `Ok` on adapters without a budget.
pub fn check(adapter_name: &str, world: &World) -> anyhow::Result<()> {
    let Some(budget) = adapter_loop_budget(adapter_name) else { return Ok(()) };
    assert!(binning_bound() < budget.passes && world.wall_slots() < 64, "fixed loops fit any budget");
    let bound = contact_pass_bound(world, budget.lanes);
    if bound.total() <= budget.passes {
        return Ok(());
    }
    let terms: Vec<String> = bound.terms.iter().map(|t| format!("{}: {}", t.what, t.passes)).collect();
    anyhow::bail!(
        "this case can need {} loop passes in the contact pass of one batch of {} particles on {}, which ends every \
         loop silently after {} and would give wrong forces (largest: {}). Run it on a hardware GPU or with --backend \
         cpu, or make the worst case smaller: a narrower size distribution (the largest radius is {:.2} x the \
         smallest; up to {} particles fit in a row of 3 cells and {} can touch a large one), fewer \
         numerics.contact_slots (now {}), or a coarser wall mesh (up to {} wall candidates in one cell). \
         All terms: {}",
        bound.total(),
        bound.lanes,
        adapter_name,
        budget.passes,
        bound.largest().what,
        bound.size_ratio,
        bound.neighbours_per_row,
        bound.touching,
        bound.slots,
        bound.wall_candidates,
        terms.join("; ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn touching_bound_covers_the_kissing_number() {
        // Equal spheres: 12 touch one (kissing number); the cap bound gives 15.
        assert_eq!(max_touching(1.0, 1.0), 15);
        // Grows as (1 + R/r)², like the default slots (3.63 (1 + R/r)²).
        let big = max_touching(10.0, 1.0) as f64;
        assert!(big > 3.63 * 121.0 && big < 4.0 * 121.0 * 1.1, "{big}");
    }

    #[test]
    fn packing_bound_is_kepler_in_the_widened_box() {
        // A 10 x 10 x 10 box of radius-1 balls: 0.7405 × 12³ / (4/3 π) = 305.
        assert_eq!(centres_in_box(10.0, 10.0, 1.0), 305);
    }

    #[test]
    fn budget_from_the_adapter_name() {
        assert_eq!(
            adapter_loop_budget("llvmpipe (LLVM 15.0.6, 256 bits)"),
            Some(LoopBudget { passes: 65_535, lanes: 8 })
        );
        assert_eq!(adapter_loop_budget("llvmpipe (LLVM 17.0.1, 512 bits)").unwrap().lanes, 16);
        assert_eq!(adapter_loop_budget("llvmpipe").unwrap().lanes, 16);
        assert_eq!(adapter_loop_budget("NVIDIA H100 80GB HBM3"), None);
    }
}
