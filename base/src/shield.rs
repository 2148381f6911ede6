//! What the action shield did in one flight, counted: the one counter type
//! the runtime's pilot keeps, the firmware reports to the vehicle, and the
//! world's episode metrics carry (`world::metrics::EpisodeMetrics`).
//!
//! Here, in the crate both the simulator and the flight runtime build on,
//! so that there is one definition and the numbers travel one route: the
//! pilot counts them, a policy hands them to the evaluator, and the
//! firmware sends them with each decision as one MAVLink report
//! (`runtime::link::wire::SHIELD_ARRAY_NAME`), in [`ShieldCounters::to_array`]
//! order.

/// The margin the shield keeps from every static wall and roof, metres: a
/// move is flown only if it ends at least this far outside a building's
/// footprint or above its roof.
///
/// The world judges collision exactly (the paper's `C`: horizontal distance
/// `<= r` and `z <= h`, in `f64`, with the buildings where the scenario put
/// them). The vehicle sees a copy: centres rounded to the fence's 0.1 mm
/// grid (`runtime::fence_grid`) and every number in `f32`. Without a margin
/// a move the shield judged a hair outside a wall can end a hair inside it
/// (3 µm, on a held-out urban-hard episode). The rounding moves a centre by
/// at most 0.05 mm; `f32` at the largest coordinate a scenario allows
/// (20 km: a 10 km arena plus its margin) is off by at most 1 mm per
/// number, and a distance computed from four of them by a few mm. One
/// centimetre covers both with room to spare, and is small beside any
/// vehicle's step (at least 1 m in every shipped vehicle), so it masks
/// almost nothing a policy would fly. `runtime::shield` checks the bound
/// against the grid at compile time.
pub const WALL_CLEARANCE_M: f32 = 0.01;

/// The shield's interventions in one flight, by cause.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ShieldCounters {
    /// Moves the shield replaced, for any cause.
    pub interventions: u32,
    /// Of those, moves into a static obstacle.
    pub static_blocks: u32,
    /// Of those, moves too close to a moving obstacle (now or a tick later).
    pub moving_blocks: u32,
    /// Of those, moves out of the altitude band: mostly `up` at the top
    /// level, which the vehicle would ignore.
    pub altitude_masks: u32,
    /// Of those, moves out of the arena and its margin.
    pub arena_masks: u32,
    /// Ticks with no safe move, where the least bad one was flown.
    pub forced: u32,
}

impl ShieldCounters {
    /// How many counters [`ShieldCounters::to_array`] holds.
    pub const LEN: usize = 6;

    /// Moves into an obstacle, static or moving.
    pub fn collision_blocks(&self) -> u32 {
        self.static_blocks.saturating_add(self.moving_blocks)
    }

    /// The counters in wire order: interventions, static blocks, moving
    /// blocks, altitude masks, arena masks, forced.
    pub fn to_array(&self) -> [u32; Self::LEN] {
        [
            self.interventions,
            self.static_blocks,
            self.moving_blocks,
            self.altitude_masks,
            self.arena_masks,
            self.forced,
        ]
    }

    /// The counters from [`ShieldCounters::to_array`]'s order.
    pub fn from_array(a: [u32; Self::LEN]) -> ShieldCounters {
        let [interventions, static_blocks, moving_blocks, altitude_masks, arena_masks, forced] = a;
        ShieldCounters {
            interventions,
            static_blocks,
            moving_blocks,
            altitude_masks,
            arena_masks,
            forced,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_wire_order_round_trips_and_names_each_counter() {
        let c = ShieldCounters {
            interventions: 9,
            static_blocks: 2,
            moving_blocks: 3,
            altitude_masks: 1,
            arena_masks: 2,
            forced: 1,
        };
        assert_eq!(c.to_array(), [9, 2, 3, 1, 2, 1]);
        assert_eq!(ShieldCounters::from_array(c.to_array()), c);
        assert_eq!(c.collision_blocks(), 5);
        let full = ShieldCounters {
            static_blocks: u32::MAX,
            moving_blocks: 1,
            ..c
        };
        assert_eq!(full.collision_blocks(), u32::MAX);
    }
}
