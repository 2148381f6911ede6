//! Experience replay: a ring buffer of n-step transitions, uniform or
//! prioritized (proportional, sum tree), and the n-step accumulator that
//! feeds it.

use std::collections::VecDeque;

use runtime::OBS_LEN;
use world::rng::Rng;

/// One transition as the learner sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct Transition {
    /// Observation the action was taken in.
    pub obs: [f32; OBS_LEN],
    /// The action index.
    pub action: u8,
    /// The (scaled) n-step return `sum_i gamma^i r_i`.
    pub reward: f32,
    /// Observation `n` steps later (or at the episode's end).
    pub next_obs: [f32; OBS_LEN],
    /// `gamma^k` for the bootstrap term, 0 when the episode ended in a terminal state.
    pub discount: f32,
    /// The actions available (shield mask) in `next_obs`, one bit each.
    pub next_mask: u8,
}

/// A binary sum tree over priorities.
#[derive(Clone, Debug, PartialEq)]
pub struct SumTree {
    leaves: usize,
    nodes: Vec<f64>,
}

impl SumTree {
    /// A tree of `capacity` zero priorities.
    pub fn new(capacity: usize) -> SumTree {
        let leaves = capacity.next_power_of_two().max(1);
        SumTree {
            leaves,
            nodes: vec![0.0; 2 * leaves],
        }
    }

    /// Set the priority of slot `i`.
    pub fn set(&mut self, i: usize, p: f64) {
        let mut k = i + self.leaves;
        self.nodes[k] = p;
        while k > 1 {
            k /= 2;
            self.nodes[k] = self.nodes[2 * k] + self.nodes[2 * k + 1];
        }
    }

    /// The priority of slot `i`.
    pub fn get(&self, i: usize) -> f64 {
        self.nodes[i + self.leaves]
    }

    /// Sum of all priorities.
    pub fn total(&self) -> f64 {
        self.nodes[1]
    }

    /// The slot where the prefix sum passes `u` (`0 <= u < total`).
    pub fn find(&self, mut u: f64) -> usize {
        let mut k = 1;
        while k < self.leaves {
            let left = self.nodes[2 * k];
            if u < left || self.nodes[2 * k + 1] <= 0.0 {
                k *= 2;
            } else {
                u -= left;
                k = 2 * k + 1;
            }
        }
        k - self.leaves
    }
}

/// The replay buffer. Columns are kept apart so a minibatch gathers fast.
#[derive(Clone, Debug, PartialEq)]
pub struct Replay {
    /// Capacity, transitions.
    pub capacity: usize,
    /// Transitions held.
    pub len: usize,
    /// Next slot to write.
    pub pos: usize,
    /// Observations, `capacity x OBS_LEN`.
    pub obs: Vec<f32>,
    /// Next observations.
    pub next_obs: Vec<f32>,
    /// Actions.
    pub action: Vec<u8>,
    /// n-step returns.
    pub reward: Vec<f32>,
    /// Bootstrap discounts.
    pub discount: Vec<f32>,
    /// Next-state action masks.
    pub next_mask: Vec<u8>,
    /// Priorities (`priority^alpha`), when prioritized.
    pub tree: Option<SumTree>,
    /// Largest priority seen (new transitions get it).
    pub max_priority: f64,
}

/// A sampled minibatch.
#[derive(Clone, Debug, PartialEq)]
pub struct Batch {
    /// Slots sampled.
    pub idx: Vec<usize>,
    /// Importance-sampling weights (all 1 for uniform replay).
    pub weight: Vec<f32>,
}

impl Replay {
    /// An empty buffer.
    pub fn new(capacity: usize, prioritized: bool) -> Replay {
        Replay {
            capacity,
            len: 0,
            pos: 0,
            obs: vec![0.0; capacity * OBS_LEN],
            next_obs: vec![0.0; capacity * OBS_LEN],
            action: vec![0; capacity],
            reward: vec![0.0; capacity],
            discount: vec![0.0; capacity],
            next_mask: vec![0; capacity],
            tree: prioritized.then(|| SumTree::new(capacity)),
            max_priority: 1.0,
        }
    }

    /// Store a transition, overwriting the oldest when full.
    pub fn push(&mut self, t: &Transition, alpha: f64) {
        let i = self.pos;
        self.obs[i * OBS_LEN..(i + 1) * OBS_LEN].copy_from_slice(&t.obs);
        self.next_obs[i * OBS_LEN..(i + 1) * OBS_LEN].copy_from_slice(&t.next_obs);
        self.action[i] = t.action;
        self.reward[i] = t.reward;
        self.discount[i] = t.discount;
        self.next_mask[i] = t.next_mask;
        let p = self.max_priority.powf(alpha);
        if let Some(tree) = &mut self.tree {
            tree.set(i, p);
        }
        self.pos = (self.pos + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Sample `n` slots: uniformly, or proportionally to priority with
    /// importance weights `(N P(i))^-beta` normalised by their maximum.
    pub fn sample(&self, n: usize, beta: f64, rng: &mut Rng) -> Batch {
        match &self.tree {
            None => Batch {
                idx: (0..n)
                    .map(|_| rng.below(self.len as u64) as usize)
                    .collect(),
                weight: vec![1.0; n],
            },
            Some(tree) => {
                // Stratified: one draw from each of n equal slices of the total.
                let total = tree.total();
                let seg = total / n as f64;
                let idx: Vec<usize> = (0..n)
                    .map(|k| {
                        let u = (k as f64 + rng.next_f64()) * seg;
                        tree.find(u.min(total * (1.0 - 1e-12))).min(self.len - 1)
                    })
                    .collect();
                let w: Vec<f64> = idx
                    .iter()
                    .map(|&i| (self.len as f64 * tree.get(i).max(1e-12) / total).powf(-beta))
                    .collect();
                let max = w.iter().cloned().fold(f64::MIN_POSITIVE, f64::max);
                Batch {
                    weight: w.iter().map(|x| (x / max) as f32).collect(),
                    idx,
                }
            }
        }
    }

    /// New priorities `|td| + eps` for sampled slots.
    pub fn update_priorities(&mut self, idx: &[usize], td: &[f32], alpha: f64) {
        if let Some(tree) = &mut self.tree {
            for (&i, &d) in idx.iter().zip(td) {
                let p = f64::from(d.abs()) + 1e-6;
                self.max_priority = self.max_priority.max(p);
                tree.set(i, p.powf(alpha));
            }
        }
    }
}

/// Turns one environment's steps into n-step transitions.
#[derive(Clone, Debug, Default)]
pub struct NStep {
    pending: VecDeque<([f32; OBS_LEN], u8, f32)>,
}

impl NStep {
    /// Nothing pending.
    pub fn new() -> NStep {
        NStep::default()
    }

    /// Steps waiting for their n-th successor.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// Record one step `(obs, action, reward) -> next_obs`; pushes into `out`
    /// every transition that is now complete. `terminal`: the episode ended
    /// in a state with no future (a crash); `end`: the episode ended for any
    /// reason (a time limit bootstraps, a terminal does not).
    #[allow(clippy::too_many_arguments)] // One call per environment step; a struct would only rename these.
    pub fn push(
        &mut self,
        n: usize,
        gamma: f32,
        step: ([f32; OBS_LEN], u8, f32),
        next_obs: &[f32; OBS_LEN],
        next_mask: u8,
        terminal: bool,
        end: bool,
        out: &mut Vec<Transition>,
    ) {
        self.pending.push_back(step);
        let emit = |pending: &VecDeque<([f32; OBS_LEN], u8, f32)>, out: &mut Vec<Transition>| {
            let mut ret = 0.0f32;
            let mut g = 1.0f32;
            for (_, _, r) in pending {
                ret += g * r;
                g *= gamma;
            }
            let (obs, action, _) = pending[0];
            out.push(Transition {
                obs,
                action,
                reward: ret,
                next_obs: *next_obs,
                discount: if terminal { 0.0 } else { g },
                next_mask,
            });
        };
        if end {
            while !self.pending.is_empty() {
                emit(&self.pending, out);
                self.pending.pop_front();
            }
        } else if self.pending.len() >= n {
            emit(&self.pending, out);
            self.pending.pop_front();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(v: f32) -> [f32; OBS_LEN] {
        [v; OBS_LEN]
    }

    /// n = 3, gamma 0.5, rewards 1, 2, 4, 8 then a time-limit end: the
    /// returns and discounts by hand.
    #[test]
    fn n_step_returns_by_hand() {
        let mut ns = NStep::new();
        let mut out = Vec::new();
        let rewards = [1.0, 2.0, 4.0, 8.0];
        for (t, r) in rewards.iter().enumerate() {
            let end = t == 3;
            ns.push(
                3,
                0.5,
                (obs(t as f32), t as u8, *r),
                &obs(t as f32 + 1.0),
                0b11,
                false,
                end,
                &mut out,
            );
        }
        let got: Vec<(u8, f32, f32, f32)> = out
            .iter()
            .map(|t| (t.action, t.reward, t.discount, t.next_obs[0]))
            .collect();
        assert_eq!(
            got,
            vec![
                (0, 1.0 + 1.0 + 1.0, 0.125, 3.0), // 1 + 0.5*2 + 0.25*4, next = s3
                (1, 2.0 + 2.0 + 2.0, 0.125, 4.0), // 2 + 0.5*4 + 0.25*8, next = s4 (end)
                (2, 4.0 + 4.0, 0.25, 4.0),
                (3, 8.0, 0.5, 4.0),
            ]
        );
        assert_eq!(ns.pending(), 0);
        // A terminal end never bootstraps.
        let mut out = Vec::new();
        ns.push(
            3,
            0.5,
            (obs(0.0), 0, 1.0),
            &obs(1.0),
            0,
            true,
            true,
            &mut out,
        );
        assert_eq!(out[0].discount, 0.0);
    }

    #[test]
    fn sum_tree_finds_prefix_sums() {
        let mut t = SumTree::new(5);
        for (i, p) in [1.0, 0.0, 3.0, 2.0, 4.0].iter().enumerate() {
            t.set(i, *p);
        }
        assert_eq!(t.total(), 10.0);
        let check = |u: f64, want: usize| assert_eq!(t.find(u), want, "u = {u}");
        check(0.0, 0);
        check(0.99, 0);
        check(1.0, 2);
        check(3.99, 2);
        check(4.0, 3);
        check(6.0, 4);
        check(9.99, 4);
    }

    /// Prioritized sampling follows the priorities; the weights favour the rare.
    #[test]
    fn prioritized_sampling_follows_priorities() {
        let mut r = Replay::new(4, true);
        for k in 0..4 {
            r.push(
                &Transition {
                    obs: obs(0.0),
                    action: k,
                    reward: 0.0,
                    next_obs: obs(0.0),
                    discount: 1.0,
                    next_mask: 0,
                },
                1.0,
            );
        }
        r.update_priorities(&[0, 1, 2, 3], &[1.0, 1.0, 1.0, 7.0], 1.0);
        let mut rng = Rng::new(1);
        let mut counts = [0usize; 4];
        let mut w3 = 1.0;
        for _ in 0..1000 {
            let b = r.sample(10, 1.0, &mut rng);
            for (i, w) in b.idx.iter().zip(&b.weight) {
                counts[*i] += 1;
                if *i == 3 {
                    w3 = *w;
                }
            }
        }
        let share = counts[3] as f64 / 10_000.0;
        assert!(
            (share - 0.7).abs() < 0.03,
            "share {share}, counts {counts:?}"
        );
        assert!(
            (w3 - 1.0 / 7.0).abs() < 1e-3,
            "weight of the likely slot {w3}"
        );
        // Uniform replay: equal shares, unit weights.
        let mut u = r.clone();
        u.tree = None;
        let b = u.sample(8, 1.0, &mut rng);
        assert!(b.weight.iter().all(|w| *w == 1.0));
    }
}
