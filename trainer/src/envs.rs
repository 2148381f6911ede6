//! Several worlds stepped together, each seen exactly as the flown agent
//! sees it.
//!
//! Each environment drives the runtime's own decide path, a
//! [`runtime::Pilot`]: per tick the world's `Sensed` becomes a runtime
//! `Perception` and [`Pilot::prepare`] updates the tracker, encodes the
//! observation, applies the shield's mask and asks the lost-target sweep
//! whether it flies. Only the forward pass differs from flight: the trainer
//! scores with its float network instead of the blob's integer one. With
//! the sweep off (the trainer's default) the network flies the long-loss
//! ticks itself. On observation contract v2 each environment also keeps
//! the road-map belief a v2 blob flies with (`perception::EpisodeBelief`),
//! updated before each decision as the firmware does.

use runtime::belief::BeliefConfig;
use runtime::{ActionMask, Contract, Pilot, OBS_LEN};
use world::policy::{Oracle, Policy};
use world::{Action, Scenario, World};

use perception::{perceive, EpisodeBelief};

use crate::config::{Config, FeatureGroup};
use crate::domain::Domain;

/// One environment: a world and the agent-side decide path that goes with it.
#[derive(Clone, Debug)]
pub struct Env {
    /// The simulator.
    pub world: World,
    /// The runtime's decide path around the network (reset with the world).
    pub pilot: Pilot,
    /// On contract v2, the road-map belief the network reads.
    pub belief: Option<EpisodeBelief>,
    /// Features zeroed in every observation (`Config::drop_features`).
    pub dropped: Vec<std::ops::Range<usize>>,
    /// The flying world's ranges, if each episode draws its dynamics
    /// (`Config::domain`).
    pub domain: Option<Domain>,
    /// The observation of the current state (every contract's features;
    /// the network reads its contract's first ones).
    pub obs: [f32; OBS_LEN],
    /// The moves the policy may take now (shield applied if on).
    pub mask: ActionMask,
    /// The sweep's move this tick, if it flies instead of the network.
    pub forced: Option<Action>,
    /// The clairvoyant oracle, if it flies this environment instead of the
    /// network (a demonstration environment, `Config::demo_envs`); it plans
    /// each episode at reset.
    pub oracle: Option<Oracle>,
}

/// The road-map belief a contract v2 network on `scenario` flies with:
/// the settings its exported blob's firmware will use, from the envelope
/// this scenario exports.
pub fn belief_for(scenario: &Scenario) -> EpisodeBelief {
    let cfg = crate::export::envelope(scenario).map_or(BeliefConfig::for_speeds(0.5, 1.5), |e| {
        BeliefConfig::for_envelope(&e)
    });
    EpisodeBelief::new(cfg)
}

impl Env {
    /// A world on `scenario` for a network on `contract`, with the sweep on.
    pub fn new(scenario: &Scenario, contract: Contract) -> Env {
        let belief = (contract == Contract::V2).then(|| belief_for(scenario));
        let mut e = Env {
            world: World::new(scenario.clone()),
            pilot: Pilot::new(scenario.uav.action_set()),
            belief,
            dropped: Vec::new(),
            domain: None,
            obs: [0.0; OBS_LEN],
            mask: ActionMask::NONE,
            forced: None,
            oracle: None,
        };
        e.observe(true);
        e
    }

    /// The environment a run on `scenario` with `cfg` trains in: its
    /// contract, its dropped features, its domain and its sweep.
    pub fn for_run(scenario: &Scenario, cfg: &Config) -> Env {
        let mut env = Env::new(scenario, cfg.observation.contract())
            .without(&cfg.drop_features)
            .with_sweep(cfg.sweep);
        env.domain = cfg.domain.clone();
        // `Config::validate` has read the detector already: here it cannot
        // fail, and a run is only built from a validated config.
        let sensor = cfg.camera.as_ref().and_then(|c| c.sensor().ok());
        env.world.set_sensor(sensor);
        env
    }

    /// The same, with `groups` of features zeroed in every observation.
    pub fn without(mut self, groups: &[FeatureGroup]) -> Env {
        self.dropped = groups.iter().map(|g| g.features()).collect();
        self.observe(true);
        self
    }

    /// The same, with the sweep on or off.
    pub fn with_sweep(mut self, on: bool) -> Env {
        self.pilot.set_sweep(on);
        self.observe(true);
        self
    }

    /// The same, flown by the clairvoyant oracle instead of the network.
    pub fn with_oracle(mut self) -> Env {
        self.oracle = Some(Oracle::new(self.world.scenario().clone()));
        self
    }

    /// Start an episode from `seed`.
    pub fn reset(&mut self, seed: u64, shield: bool) {
        if let Some(domain) = &self.domain {
            // The episode's vehicle (a fleet draws it) sets how fast its
            // move may be asked; then the episode flies its own dynamics.
            self.world.reset(seed);
            let step_m = self.world.scenario().uav.step_m;
            self.world.set_dynamics(domain.draw(seed, step_m));
        }
        self.world.reset(seed);
        if let Some(o) = &mut self.oracle {
            o.reset(seed);
        }
        self.pilot.reset();
        if let Some(b) = &mut self.belief {
            b.reset();
        }
        self.observe(shield);
    }

    /// Sense and prepare the decision, as the agent does.
    pub fn observe(&mut self, shield: bool) {
        let sensed = self.world.sense();
        let p = perceive(&sensed);
        if let Some(b) = &mut self.belief {
            // As `perception::BlobPolicy` flies a v2 blob.
            let summary = b.update(&sensed, &p, true);
            self.pilot.set_search_goal(summary.and_then(|s| s.goal_m));
            self.pilot.set_belief(summary);
        }
        self.pilot.set_shield(shield);
        let prepared = self.pilot.prepare(&p);
        self.obs = prepared.obs.0;
        for r in &self.dropped {
            self.obs[r.clone()].fill(0.0);
        }
        self.mask = prepared.allowed;
        self.forced = prepared.forced;
    }

    /// The move flown now: the oracle's in a demonstration environment,
    /// else the sweep's if it flies, else `choose()`, the policy's pick (an
    /// action index).
    pub fn flown(&mut self, choose: impl FnOnce() -> usize) -> usize {
        if let Some(o) = &mut self.oracle {
            return o.act(&self.world.sense()).index();
        }
        self.forced.map_or_else(choose, Action::index)
    }

    /// Take the move with index `action` and observe the result; returns
    /// the world's outcome, or `None` for an index that names no move of
    /// this world's action set.
    pub fn step(&mut self, action: usize, shield: bool) -> Option<world::StepOutcome> {
        let action = *self.pilot.action_set().actions().get(action)?;
        self.pilot.flown(action);
        let out = self.world.step(action);
        self.observe(shield);
        Some(out)
    }
}

/// The best action of `q` among `mask` (ties to the lowest index, as the runtime).
pub fn masked_argmax(q: &[f32], mask: ActionMask) -> usize {
    let mut best: Option<usize> = None;
    for (i, v) in q.iter().enumerate() {
        if mask.contains(i) && best.is_none_or(|b| *v > q[b]) {
            best = Some(i);
        }
    }
    best.unwrap_or(0)
}

/// A uniformly random action of `mask` drawn with `u` in `[0, 1)`.
pub fn random_in(mask: ActionMask, n_actions: usize, r: u64) -> usize {
    let allowed: Vec<usize> = (0..n_actions).filter(|&i| mask.contains(i)).collect();
    if allowed.is_empty() {
        return (r % n_actions.max(1) as u64) as usize;
    }
    allowed[(r % allowed.len() as u64) as usize]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_move_outside_the_action_set_is_refused() {
        let mut env = Env::new(&Scenario::load("paper-n3").unwrap(), Contract::V1);
        env.reset(0, true);
        assert!(
            env.step(Action::Hold.index(), true).is_none(),
            "paper-n3 has no hold"
        );
        assert!(env.step(Action::Up.index(), true).is_some());
        assert_eq!(env.world.tick(), 1);
    }

    #[test]
    fn without_the_sweep_nothing_is_forced() {
        let mut env =
            Env::new(&Scenario::load("paper-n3").unwrap(), Contract::V1).with_sweep(false);
        env.reset(0, true);
        while !env.world.done() {
            assert_eq!(env.forced, None);
            env.step(0, true).unwrap();
        }
    }

    /// A v2 network flown through the trainer's environment (its own
    /// belief, its own motion memory) flies exactly the episodes `eval`
    /// flies with the blob (`perception::BlobPolicy`), under the
    /// multicopter: the network learns on what it will see.
    #[test]
    fn a_v2_environment_sees_what_the_flown_blob_sees() {
        use runtime::host::{quantize, sample_observations, BlobMetadata, FloatNetwork};
        use runtime::{Blob, Observation, PolicyBlob};

        let scenario = Scenario::load("paper-n5-multicopter").unwrap();
        let set = scenario.uav.action_set();
        let net = FloatNetwork::random(&[Contract::V2.len(), 32, 32, set.len()], 3);
        let qnet = quantize(&net, set, &sample_observations(4, 500)).unwrap();
        let envelope = crate::export::envelope(&scenario).unwrap();
        let bytes = qnet.to_blob(&BlobMetadata::new("v2-random", 0, "test", envelope));
        let policy = PolicyBlob::from_vec("v2-random.tfdqn", bytes.clone()).unwrap();
        let blob = Blob::load(&bytes).unwrap();
        assert_eq!(blob.contract(), Contract::V2);

        let mut flown = perception::BlobPolicy::new(&policy);
        let mut world = World::new(scenario.clone());
        let mut env = Env::new(&scenario, Contract::V2);
        for seed in [3, 8] {
            let m = world::eval::run_episode(&mut world, &mut flown, seed, None);
            env.reset(seed, true);
            let mut path = Vec::new();
            while !env.world.done() {
                let q = blob.q_values(&Observation(env.obs));
                let mask = env.mask;
                let a = env.flown(|| q.best_in(mask).unwrap_or(0));
                env.step(a, true).unwrap();
                path.push(env.world.uav_position());
            }
            let mine = env.world.tally().metrics(flown.counters());
            assert_eq!(format!("{mine:?}"), format!("{m:?}"), "seed {seed}");
            assert!(
                env.obs[runtime::observation::BELIEF_BASE] == 1.0,
                "the belief is read"
            );
            assert!(path.windows(2).any(|w| w[0] != w[1]), "it flew");
        }
    }
}
