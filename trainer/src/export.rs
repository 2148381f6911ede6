//! Export: the float network to a flash-ready `.tfdqn` blob, and the report
//! of how well the integer network agrees with it.
//!
//! Calibration states are observations from greedy, shielded rollouts of the
//! float network itself on evaluation-stream seeds (a seed of their own, so
//! they are not the episodes `tfdqn eval` reports). The dueling head is
//! folded into one dense layer (`QNet::to_float`); the runtime's quantiser
//! picks per-channel int8 weights, activation ranges and requantisation
//! parameters. Agreement is measured through the runtime's own integer path
//! (`Blob::q_values`), the one that flies.

use runtime::build::{argmax_f32, quantize, BlobMetadata};
use runtime::{Blob, Observation, OBS_LEN};
use serde::Serialize;
use world::Scenario;

use crate::envs::{action_set, masked_argmax, Env};
use crate::net::QNet;

/// Below this share of agreeing argmaxes an export fails unless allowed.
pub const MIN_AGREEMENT: f64 = 0.98;

/// The runtime's flash budget for one blob, bytes.
pub const BLOB_BUDGET: usize = 32 * 1024;

/// Master seed of the calibration rollouts (evaluation stream, never the reported seeds 0..).
pub const CALIBRATION_SEED: u64 = 0xCA1B_0000_0000;

/// How the int8 network compares with the float one.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct AgreementReport {
    /// Calibration states compared.
    pub states: usize,
    /// Share of states whose int8 argmax equals the float argmax.
    pub agreement: f64,
    /// Largest |Q_int8 - Q_float| over states and actions (Q units of the learner).
    pub max_q_error: f64,
    /// Largest |Q_float| seen, for scale.
    pub max_abs_q: f64,
    /// Blob size, bytes.
    pub blob_bytes: usize,
    /// Whether the agreement meets [`MIN_AGREEMENT`].
    pub passed: bool,
}

/// Observations of greedy shielded rollouts of `net` on `scenario`: every
/// `stride`-th tick until `n` are collected.
pub fn calibration_states(net: &QNet, scenario: &Scenario, n: usize) -> Vec<Observation> {
    let mut env = Env::new(scenario);
    let n_actions = action_set(scenario).len();
    let stride = 4;
    let mut out = Vec::with_capacity(n);
    let mut k = 0u64;
    while out.len() < n {
        env.reset(world::eval::eval_episode_seed(CALIBRATION_SEED, k), true);
        k += 1;
        while !env.world.done() && out.len() < n {
            if env.world.tick() % stride == 0 {
                out.push(Observation(env.obs));
            }
            let q = net.q_values(&env.obs, 1);
            let a = masked_argmax(&q[..n_actions], env.mask);
            env.step(a, true);
        }
    }
    out
}

/// Quantise `net` with `calibration` and compare the blob with the float network.
pub fn export(net: &QNet, scenario: &Scenario, calibration: &[Observation], meta: &BlobMetadata) -> anyhow::Result<(Vec<u8>, AgreementReport)> {
    anyhow::ensure!(net.shape[0] == OBS_LEN, "the network reads {} features, the observation has {OBS_LEN}", net.shape[0]);
    let float = net.to_float();
    let set = action_set(scenario);
    let qnet = quantize(&float, set, calibration).map_err(|e| anyhow::anyhow!("cannot quantise the network: {e}"))?;
    let bytes = qnet.to_blob(meta);
    let blob = Blob::load(&bytes).map_err(|e| anyhow::anyhow!("the exported blob does not load: {e}"))?;
    let (mut agree, mut max_err, mut max_q) = (0usize, 0.0f64, 0.0f64);
    for o in calibration {
        let f = float.forward(&o.0);
        let q = blob.q_values(o);
        let scale = f64::from(q.scale());
        for (qi, fi) in q.raw().iter().zip(&f) {
            max_err = max_err.max((f64::from(*qi) * scale - f64::from(*fi)).abs());
            max_q = max_q.max(f64::from(fi.abs()));
        }
        if q.argmax() == argmax_f32(&f) {
            agree += 1;
        }
    }
    drop(blob);
    let agreement = agree as f64 / calibration.len().max(1) as f64;
    let report = AgreementReport {
        states: calibration.len(),
        agreement,
        max_q_error: max_err,
        max_abs_q: max_q,
        blob_bytes: bytes.len(),
        passed: agreement >= MIN_AGREEMENT,
    };
    anyhow::ensure!(bytes.len() <= BLOB_BUDGET, "the blob is {} bytes, over the runtime's {BLOB_BUDGET}-byte budget", bytes.len());
    Ok((bytes, report))
}
