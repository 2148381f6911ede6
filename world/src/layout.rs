//! The layout an episode flies: its start junction and its buildings, drawn
//! from the episode's seed, and the probes a scenario's `[layout]` must pass
//! at load so that an episode's draw rarely runs out of candidates.
//!
//! Its own module so that loading a scenario (which draws the probes) and
//! the world (which draws each episode's layout) share one definition
//! without depending on each other.

use crate::obstacles::{random_layout_within, LayoutError, LayoutSpec, Obstacle, LAYOUT_ATTEMPTS};
use crate::rng::{derive_seed, stream, Rng};
use crate::roads::RoadGraph;

/// Random layouts drawn while validating a `[layout]`, each from its own
/// seed and start junction, as episodes draw them: constraints that cannot
/// be met are refused at load instead of flying emptier arenas.
pub const LAYOUT_PROBES: u64 = 32;

/// Candidates each probe may draw: a quarter of the [`LAYOUT_ATTEMPTS`] an
/// episode may spend, so that a layout accepted at load has a fourfold
/// margin at reset. Measured over 3,000 episode seeds of random-n5's
/// `[layout]` with more buildings (radius 2.5-10 m, 2 m gaps, 100 m side;
/// `world::obstacles::random_layout`): at `n = 40` the 32 probes need at
/// most 2,203 candidates and no episode needs more than 3,498 (accepted);
/// at `n = 48` the probes need up to 6,458, which the old full-budget probe
/// accepted, and 3 episodes in 3,000 ran out of attempts (refused now).
/// The shipped layouts need at most 14 (random-n5) and 24 (urban-hard).
pub const LAYOUT_PROBE_ATTEMPTS: u32 = LAYOUT_ATTEMPTS / 4;

/// The random layout of the episode started from `seed`: its start junction,
/// drawn first, and the buildings placed around it into `out`.
pub(crate) fn draw_layout(
    spec: &LayoutSpec,
    side_m: f64,
    roads: &RoadGraph,
    seed: u64,
    out: &mut Vec<Obstacle>,
) -> (usize, Result<u32, LayoutError>) {
    draw_layout_within(spec, side_m, roads, seed, out, LAYOUT_ATTEMPTS)
}

/// [`draw_layout`] with at most `budget` candidate buildings.
pub(crate) fn draw_layout_within(
    spec: &LayoutSpec,
    side_m: f64,
    roads: &RoadGraph,
    seed: u64,
    out: &mut Vec<Obstacle>,
    budget: u32,
) -> (usize, Result<u32, LayoutError>) {
    let mut rng = Rng::new(derive_seed(seed, stream::LAYOUT));
    let start = rng.below(roads.nodes().len() as u64) as usize;
    let placed = random_layout_within(spec, side_m, roads.nodes()[start], &mut rng, out, budget);
    (start, placed)
}

/// The layout an episode flies: its own draw within `budget` candidates
/// ([`LAYOUT_ATTEMPTS`] for every episode), and its start junction.
///
/// Loading the scenario drew [`LAYOUT_PROBES`] layouts, each within a
/// quarter of an episode's attempts, and refused it if one failed, so an
/// episode rarely runs out (none in 3,000 seeds of the measured layouts that
/// pass, `LAYOUT_PROBE_ATTEMPTS`). Should one still fail, it flies the
/// layout of probe `seed % LAYOUT_PROBES` instead, which load placed in
/// full: never fewer buildings, never a panic, still deterministic. (A
/// scenario whose `layout` was edited after loading may defeat the probes;
/// it then keeps what was placed.)
pub(crate) fn episode_layout(
    spec: &LayoutSpec,
    side_m: f64,
    roads: &RoadGraph,
    seed: u64,
    out: &mut Vec<Obstacle>,
    budget: u32,
) -> usize {
    match draw_layout_within(spec, side_m, roads, seed, out, budget) {
        (start, Ok(_)) => start,
        (_, Err(_)) => draw_layout(spec, side_m, roads, seed % LAYOUT_PROBES, out).0,
    }
}
