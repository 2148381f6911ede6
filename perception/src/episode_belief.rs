//! A road-map belief of the target over one episode, on the host: what the
//! firmware keeps on its flashed map (`runtime::link::firmware`), built
//! from the episode's own roads.

use runtime::belief::{Belief, BeliefConfig};
use runtime::roadmap::RoadMap;
use runtime::{Arena, BeliefSummary, Perception};
use world::Sensed;

use crate::road_map_of;

/// The episode's road map and the belief on it. The map is built at the
/// first tick after each reset (a family draws its roads per episode), and
/// the belief starts from its fixed seed there, as the firmware's does at
/// each flight: a flight controller never learns the simulator's episode
/// seed.
#[derive(Clone, Debug)]
pub struct EpisodeBelief {
    cfg: BeliefConfig,
    state: Option<(Vec<u8>, Belief)>,
}

impl EpisodeBelief {
    /// A belief set up by `cfg` (`BeliefConfig::for_envelope` of the blob
    /// that flies with it), built at the first update.
    pub fn new(cfg: BeliefConfig) -> EpisodeBelief {
        EpisodeBelief { cfg, state: None }
    }

    /// Forgets the episode: the next update builds the map again.
    pub fn reset(&mut self) {
        self.state = None;
    }

    /// The belief updated with `p` (the perception of `sensed`), and what
    /// it says this tick: with `summary`, all that contract v2 encodes
    /// (`Belief::summary`), else only the search goal, as the firmware
    /// computes it. `None` for roads the runtime's map cannot hold.
    pub fn update(
        &mut self,
        sensed: &Sensed<'_>,
        p: &Perception,
        summary: bool,
    ) -> Option<BeliefSummary> {
        let arena = Arena::square(sensed.side_m as f32);
        if self.state.is_none() {
            let bytes = road_map_of(sensed.roads);
            let map = RoadMap::load(&bytes, &arena).ok()?;
            let belief = Belief::new(&map, self.cfg);
            self.state = Some((bytes, belief));
        }
        let (bytes, belief) = self.state.as_mut()?;
        // Checked when it was built; checking the same bytes again costs less
        // than the belief's update.
        let map = RoadMap::load(bytes, &arena).ok()?;
        belief.update(&map, p);
        Some(if summary {
            belief.summary(&map, p)
        } else {
            BeliefSummary {
                goal_m: belief.search_goal(&map, p),
                ..BeliefSummary::default()
            }
        })
    }
}
