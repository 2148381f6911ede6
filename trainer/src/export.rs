//! Export: the float network to a flash-ready `.tfdqn` blob, and the report
//! of how well the integer network agrees with it.
//!
//! Calibration states are observations from greedy, shielded rollouts of the
//! float network itself on evaluation-stream seeds (a seed of their own, so
//! they are not the episodes `tfdqn eval` reports). The dueling head is
//! folded into one dense layer (`QNet::to_float`); the runtime's quantiser
//! picks per-channel int8 weights (after [`fold_constant_inputs`],
//! [`equalize`], [`center_q`] and [`balance_head`], function-preserving
//! rewrites of the float network), activation ranges and requantisation
//! parameters. Agreement is measured through the runtime's own integer path
//! (`Blob::q_values`), the one that flies.

use anyhow::Context as _;
use runtime::format::{Envelope, Gate, TrainedVehicle};
use runtime::host::{argmax_f32, quantize_with_ranges, BlobMetadata, FloatNetwork, Ranges};
use runtime::limits::MAX_ENVELOPE_VEHICLES;
use runtime::{ActionMask, Blob, Contract, Observation, OBS_LEN};
use serde::Serialize;
use world::Scenario;

use crate::envs::{masked_argmax, Env};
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
    /// Share of states where the int8 network picks the same move as the float
    /// network among the moves the agent may take there (the shield's safe
    /// set): the decision that flies.
    pub agreement: f64,
    /// The same over all moves, unsafe ones included (their Q-values are never
    /// trained: the shield never lets them be taken).
    pub agreement_all_moves: f64,
    /// For a network trained quantisation-aware: the share of states where
    /// the blob picks the move its float parameters would pick unquantised
    /// (how far quantising moved the policy from the float network under
    /// it; `agreement` compares with the network as it trained). `None`
    /// otherwise.
    pub agreement_unquantised: Option<f64>,
    /// Largest |Q_int8 - Q_float| over states and actions, each Q taken
    /// relative to its mean over the moves (the part that picks the move;
    /// a blob may drop the rest, the state value); Q units of the learner.
    pub max_q_error: f64,
    /// Largest |Q_float| seen (relative to the mean over moves), for scale.
    pub max_abs_q: f64,
    /// Blob size, bytes.
    pub blob_bytes: usize,
    /// Whether the agreement meets [`MIN_AGREEMENT`].
    pub passed: bool,
}

/// The envelope a network trained on `scenario` flies in: its vehicle (a
/// family's every vehicle, `[[family.vehicles]]`), and its arena, building
/// count and target speeds as the soft ranges (a family's whole ranges).
/// A family of more vehicles than a blob holds
/// ([`runtime::limits::MAX_ENVELOPE_VEHICLES`]) is an error; the world
/// refuses such a family at load, so it is not expected.
pub fn envelope(scenario: &Scenario) -> anyhow::Result<Envelope> {
    let trained: Vec<TrainedVehicle> = scenario
        .vehicle_scenarios()
        .iter()
        .map(|s| TrainedVehicle {
            step_m: s.uav.step_m as f32,
            h_min_m: s.uav.h_min_m as f32,
            h_max_m: s.uav.h_max_m as f32,
            n_levels: s.uav.n_levels as u8,
            footprint: perception::scenario_footprint(s) as u8,
            fov_half_angle_deg: s.fov.half_angle_rad().to_degrees() as f32,
        })
        .collect();
    anyhow::ensure!(
        (1..=MAX_ENVELOPE_VEHICLES).contains(&trained.len()),
        "scenario {} flies {} vehicles; a blob's envelope holds 1 to {MAX_ENVELOPE_VEHICLES}",
        scenario.name,
        trained.len()
    );
    let mut vehicles = [TrainedVehicle::NONE; MAX_ENVELOPE_VEHICLES];
    vehicles[..trained.len()].copy_from_slice(&trained);
    let buildings = scenario
        .buildings_range()
        .map(|n| n.min(usize::from(u16::MAX)) as u16);
    let [speed_lo, speed_hi] = scenario.target_speed_range();
    Ok(Envelope {
        n_vehicles: trained.len() as u8,
        vehicles,
        side_m: scenario.side_range_m().map(|s| s as f32),
        buildings,
        target_speed: [speed_lo as f32, speed_hi as f32],
    })
}

/// Observations of greedy shielded rollouts of `net` on `scenario`, in the
/// environment the run `cfg` trained in (its contract, sweep, dropped
/// features and domain), and the moves the agent may take in each: every
/// `stride`-th tick until `n` are collected. A dropped feature is constant,
/// so the export folds it away and the blob gives it no weight.
pub fn calibration_states(
    net: &QNet,
    scenario: &Scenario,
    n: usize,
    cfg: &crate::config::Config,
) -> (Vec<Observation>, Vec<ActionMask>) {
    let w = net.shape[0];
    let mut env = Env::for_run(scenario, cfg);
    let n_actions = scenario.uav.action_set().len();
    let stride = 4;
    let mut out = Vec::with_capacity(n);
    let mut masks = Vec::with_capacity(n);
    let mut k = 0u64;
    while out.len() < n {
        env.reset(world::eval::eval_episode_seed(CALIBRATION_SEED, k), true);
        k += 1;
        while !env.world.done() && out.len() < n {
            if env.world.tick().is_multiple_of(stride) {
                out.push(Observation(env.obs));
                masks.push(env.mask);
            }
            let q = net.q_values(&env.obs[..w], 1);
            let mask = env.mask;
            let a = env.flown(|| masked_argmax(&q[..n_actions], mask));
            env.step(a, true)
                .expect("masked choices are moves of the set");
        }
    }
    (out, masks)
}

/// Fold every input feature that is constant over `calibration` into the
/// first layer's bias and zero its weights (exact on those states).
///
/// The runtime's quantiser gives a feature of zero range the scale 1 (its
/// `choose_quant` fallback), which folded into the first layer makes that
/// column's weights dominate each row's int8 scale and crushes every other
/// weight to a few levels; on `paper-n3` the fourth obstacle slot is always
/// empty and this alone dropped int8 agreement to about 30 %.
pub fn fold_constant_inputs(net: &mut FloatNetwork, calibration: &[Observation]) -> usize {
    if calibration.is_empty() {
        return 0;
    }
    let width = net.layers.first().map_or(0, |l| l.in_len).min(OBS_LEN);
    let inputs = calibration.iter().map(|o| &o.0[..width]);
    let ranges = Ranges::of(width, inputs, std::iter::empty::<&[f32]>(), 0);
    fold_constant_features(net, &ranges)
}

/// Fold every input feature whose range in `ranges` is a single value into
/// the first layer's bias and zero its weights (what quantisation-aware
/// training left unquantised). Returns how many were folded.
pub fn fold_constant_features(net: &mut FloatNetwork, ranges: &Ranges) -> usize {
    let Some(first) = net.layers.first_mut() else {
        return 0;
    };
    let n_in = first.in_len;
    let mut folded = 0;
    for (i, &(lo, hi)) in ranges.input.iter().enumerate().take(n_in) {
        if lo != hi {
            continue;
        }
        for (row, b) in first
            .weights
            .chunks_exact_mut(n_in)
            .zip(first.bias.iter_mut())
        {
            *b += row[i] * lo;
            row[i] = 0.0;
        }
        folded += 1;
    }
    folded
}

/// Subtract from every Q-value its mean over actions, in the last layer's
/// weights and bias. The argmax, the only thing the runtime uses, is
/// unchanged; the shared state value, which dominates the Q-values and so
/// the last layer's single weight scale, is gone, leaving the int8 levels to
/// the differences between moves.
pub fn center_q(net: &mut FloatNetwork) {
    let Some(last) = net.layers.last_mut() else {
        return;
    };
    let (n_in, n_out) = (last.in_len, last.out_len);
    if n_out == 0 {
        return;
    }
    let mut mean_w = vec![0.0f32; n_in];
    for row in last.weights.chunks_exact(n_in) {
        for (m, w) in mean_w.iter_mut().zip(row) {
            *m += w / n_out as f32;
        }
    }
    let mean_b = last.bias.iter().sum::<f32>() / n_out as f32;
    for row in last.weights.chunks_exact_mut(n_in) {
        for (w, m) in row.iter_mut().zip(&mean_w) {
            *w -= m;
        }
    }
    last.bias.iter_mut().for_each(|b| *b -= mean_b);
}

/// Equalise the activation ranges of every hidden layer on `calibration`,
/// keeping the network's function exactly (up to float rounding).
///
/// The runtime quantises each activation tensor with one scale, so a unit
/// whose range is a hundredth of its layer's widest would keep barely two
/// bits. ReLU is positively homogeneous: scaling a unit's incoming weights
/// and bias by `c > 0` and its outgoing weights by `1 / c` changes nothing,
/// so every live unit is scaled to the same calibration maximum (Nagel et
/// al., 2019, "Data-Free Quantization", cross-layer equalisation). The next
/// layer's per-channel weight scales then follow each input's real
/// contribution, as the folded input scales of the first layer already do.
pub fn equalize(net: &mut FloatNetwork, calibration: &[Observation]) {
    for l in 0..net.layers.len().saturating_sub(1) {
        if !net.layers[l].relu {
            continue;
        }
        let out = net.layers[l].out_len;
        let mut max = vec![0.0f32; out];
        for o in calibration {
            let acts = net.activations(&o.0);
            for (m, v) in max.iter_mut().zip(&acts[l]) {
                *m = m.max(*v);
            }
        }
        let target = max.iter().cloned().fold(0.0f32, f32::max);
        if target <= 0.0 {
            continue;
        }
        for (j, &m) in max.iter().enumerate() {
            if m <= target * 1e-4 {
                continue;
            }
            let c = target / m;
            let (this, next) = net.layers.split_at_mut(l + 1);
            let layer = &mut this[l];
            let n_in = layer.in_len;
            layer.weights[j * n_in..(j + 1) * n_in]
                .iter_mut()
                .for_each(|w| *w *= c);
            layer.bias[j] *= c;
            let nl = &mut next[0];
            let k = nl.in_len;
            for row in nl.weights.chunks_exact_mut(k) {
                row[j] /= c;
            }
        }
    }
}

/// Balance the last hidden layer's units against the head's weights,
/// keeping the network's function exactly (up to float rounding).
///
/// The head shares one weight scale over all its weights (its accumulators
/// are compared directly), so one input column whose weights are twenty
/// times the others' (two such units on `paper-n3`) leaves every other
/// column a few int8 levels. Scaling unit `j`'s incoming weights and bias by
/// `c_j` and its outgoing column by `1 / c_j` moves range from the weights
/// to the activation tensor, whose single scale then grows instead. With
/// [`equalize`] run first every activation range is the same, so Nagel et
/// al.'s (2019) balance of the two ranges is `c_j = sqrt(r_j / r)`, `r_j`
/// the column's largest |weight| and `r` (a free overall factor) the median
/// of those: both tensors then see ranges proportional to `sqrt(r_j)`.
/// Measured on the shipped `paper-n3` checkpoint: agreement 84.4 % -> 92.9 %.
/// Returns how many units were rescaled.
pub fn balance_head(net: &mut FloatNetwork) -> usize {
    let n = net.layers.len();
    if n < 2 || !net.layers[n - 2].relu {
        return 0;
    }
    let (front, back) = net.layers.split_at_mut(n - 1);
    let (hidden, head) = (&mut front[n - 2], &mut back[0]);
    let k = head.in_len;
    if k == 0 || hidden.out_len != k {
        return 0;
    }
    let col_max: Vec<f32> = (0..k)
        .map(|j| {
            head.weights
                .chunks_exact(k)
                .fold(0.0f32, |m, row| m.max(row[j].abs()))
        })
        .collect();
    let mut sorted = col_max.clone();
    sorted.sort_by(f32::total_cmp);
    let median = sorted[k / 2];
    if median <= 0.0 {
        return 0;
    }
    let n_in = hidden.in_len;
    let mut rescaled = 0;
    for (j, &r) in col_max.iter().enumerate() {
        if r <= 0.0 {
            continue;
        }
        let c = (r / median).sqrt();
        hidden.weights[j * n_in..(j + 1) * n_in]
            .iter_mut()
            .for_each(|w| *w *= c);
        hidden.bias[j] *= c;
        for row in head.weights.chunks_exact_mut(k) {
            row[j] /= c;
        }
        rescaled += 1;
    }
    rescaled
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Quantise `net` with `calibration` and compare the blob with the float network.
///
/// A network trained quantisation-aware ([`QNet::fake_quant`] set) is
/// exported as it trained: its weights already on the int8 grid, its
/// activation ranges the ones it trained with, no rewrites (they would move
/// it off that grid), and compared with its own quantisation-aware forward
/// pass. Any other network goes through the function-preserving rewrites
/// above, its ranges calibrated on `calibration`.
pub fn export(
    net: &QNet,
    scenario: &Scenario,
    calibration: &[Observation],
    masks: &[ActionMask],
    meta: &BlobMetadata,
) -> anyhow::Result<(Vec<u8>, AgreementReport)> {
    anyhow::ensure!(
        masks.len() == calibration.len(),
        "one action mask per calibration state"
    );
    anyhow::ensure!(
        Contract::of_len(net.shape[0]).is_some(),
        "the network reads {} features; an observation contract has {} (v1) or {} (v2)",
        net.shape[0],
        Contract::V1.len(),
        Contract::V2.len()
    );
    let (float, ranges) = match &net.fake_quant {
        Some(ranges) => {
            let mut float = net.to_float_quantised();
            fold_constant_features(&mut float, ranges);
            (float, ranges.clone())
        }
        None => {
            let mut float = net.to_float();
            fold_constant_inputs(&mut float, calibration);
            equalize(&mut float, calibration);
            center_q(&mut float);
            balance_head(&mut float);
            let ranges = Ranges::calibrate(&float, calibration);
            (float, ranges)
        }
    };
    // What the int8 network is compared with: the network as trained.
    let w = net.shape[0];
    let reference = |o: &Observation| match net.fake_quant {
        Some(_) => net.q_values(&o.0[..w], 1),
        None => float.forward(&o.0),
    };
    let unquantised = net.fake_quant.is_some().then(|| {
        let mut n = net.clone();
        n.fake_quant = None;
        n.sync();
        n
    });
    let mut agree_unquantised = 0usize;
    let set = scenario.uav.action_set();
    let qnet = quantize_with_ranges(&float, set, calibration, &ranges)
        .context("cannot quantise the network")?;
    // Measured on a blob without the verdict, then written again with it:
    // the metadata never changes a Q-value.
    let bytes = qnet.to_blob(meta);
    let blob = Blob::load(&bytes).context("the exported blob does not load")?;
    let (mut agree, mut agree_all, mut max_err, mut max_q) = (0usize, 0usize, 0.0f64, 0.0f64);
    for (o, &mask) in calibration.iter().zip(masks) {
        let f = reference(o);
        let q = blob.q_values(o);
        let scale = f64::from(q.scale());
        let qf: Vec<f64> = q.raw().iter().map(|&v| f64::from(v) * scale).collect();
        let ff: Vec<f64> = f.iter().map(|&v| f64::from(v)).collect();
        let (mq, mf) = (mean(&qf), mean(&ff));
        for (qi, fi) in qf.iter().zip(&ff) {
            max_err = max_err.max(((qi - mq) - (fi - mf)).abs());
            max_q = max_q.max((fi - mf).abs());
        }
        if q.argmax() == argmax_f32(&f) {
            agree_all += 1;
        }
        if q.best_in(mask) == Some(masked_argmax(&f, mask)) {
            agree += 1;
        }
        if let Some(u) = &unquantised {
            if q.best_in(mask) == Some(masked_argmax(&u.q_values(&o.0[..w], 1), mask)) {
                agree_unquantised += 1;
            }
        }
    }
    drop(blob);
    let gate = Gate {
        states: calibration.len() as u32,
        agreeing: agree as u32,
        min_agreement_ppm: (MIN_AGREEMENT * 1e6).round() as u32,
    };
    let bytes = qnet.to_blob(&meta.clone().with_gate(gate));
    let agreement = agree as f64 / calibration.len().max(1) as f64;
    let report = AgreementReport {
        states: calibration.len(),
        agreement,
        agreement_all_moves: agree_all as f64 / calibration.len().max(1) as f64,
        agreement_unquantised: unquantised
            .is_some()
            .then(|| agree_unquantised as f64 / calibration.len().max(1) as f64),
        max_q_error: max_err,
        max_abs_q: max_q,
        blob_bytes: bytes.len(),
        passed: gate.passed() == Some(true),
    };
    anyhow::ensure!(
        bytes.len() <= BLOB_BUDGET,
        "the blob is {} bytes, over the runtime's {BLOB_BUDGET}-byte budget",
        bytes.len()
    );
    Ok((bytes, report))
}

/// The export gate's verdict on `rep`, as `tfdqn export` and
/// `tfdqn.export_torch` apply it: below [`MIN_AGREEMENT`] a loud warning on
/// standard error, and an error (nothing to be written) unless `allow_low`.
pub fn check_gate(
    rep: &AgreementReport,
    allow_low: bool,
    override_flag: &str,
) -> anyhow::Result<()> {
    if rep.passed {
        return Ok(());
    }
    eprintln!(
        "!!! LOW AGREEMENT: the int8 network picks another move than the float network on {:.2} % of states (limit {:.0} %) !!!",
        100.0 * (1.0 - rep.agreement),
        100.0 * (1.0 - MIN_AGREEMENT)
    );
    anyhow::ensure!(
        allow_low,
        "int8 agreement {:.2} % is below {:.0} %: no blob written (pass {override_flag} to write it anyway)",
        100.0 * rep.agreement,
        100.0 * MIN_AGREEMENT
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Equalisation keeps the function and gives every live unit the same range.
    #[test]
    fn a_fleets_envelope_lists_every_vehicle_and_flies_each_shipped_scenario() {
        // The world caps a family's vehicles at what an envelope holds.
        assert_eq!(world::scenario::MAX_VEHICLES, MAX_ENVELOPE_VEHICLES);
        let fleet = envelope(&Scenario::load("city-fleet").unwrap()).unwrap();
        assert_eq!(fleet.n_vehicles, 3);
        assert_eq!(fleet.vehicles()[0], TrainedVehicle::PAPER);
        let city = envelope(&Scenario::load("city-family").unwrap()).unwrap();
        assert_eq!(city.vehicles(), [TrainedVehicle::PAPER]);
        assert_eq!(
            (fleet.side_m, fleet.buildings),
            (city.side_m, city.buildings)
        );
        // Every shipped scenario's vehicle is one of the fleet's.
        for (name, _) in world::scenario::BUILTIN {
            let s = Scenario::load(name).unwrap();
            let own = envelope(&s).unwrap();
            for v in own.vehicles() {
                assert!(fleet.vehicles().contains(v), "{name}: {v:?}");
            }
        }
    }

    #[test]
    fn equalize_keeps_q_and_evens_ranges() {
        let mut net = QNet::new(&[runtime::V1_LEN, 16, 16, 6], false, 5);
        // Make one unit's range a hundred times the others'.
        net.params[0]
            .iter_mut()
            .skip(3)
            .step_by(16)
            .for_each(|w| *w *= 100.0);
        net.sync();
        let float = net.to_float();
        let obs = runtime::host::sample_observations(3, 200);
        let mut eq = float.clone();
        equalize(&mut eq, &obs);
        for o in &obs {
            for (a, b) in float.forward(&o.0).iter().zip(eq.forward(&o.0)) {
                assert!((a - b).abs() <= 1e-3 * a.abs().max(1.0), "{a} vs {b}");
            }
        }
        let max0: Vec<f32> = (0..16)
            .map(|j| {
                obs.iter()
                    .map(|o| eq.activations(&o.0)[0][j])
                    .fold(0.0, f32::max)
            })
            .collect();
        let top = max0.iter().cloned().fold(0.0, f32::max);
        assert!(
            max0.iter()
                .all(|m| *m == 0.0 || (m - top).abs() <= 1e-3 * top),
            "{max0:?}"
        );
    }

    /// Balancing the head keeps the function and shrinks an outlier column.
    #[test]
    fn balance_head_keeps_q_and_shrinks_outlier_columns() {
        let net = QNet::new(&[runtime::V1_LEN, 16, 16, 6], false, 7);
        let obs = runtime::host::sample_observations(5, 200);
        let mut float = net.to_float();
        equalize(&mut float, &obs);
        // Make one head column twenty times the others.
        let head = float.layers.last_mut().unwrap();
        head.weights
            .iter_mut()
            .skip(2)
            .step_by(16)
            .for_each(|w| *w *= 20.0);
        let col_max = |f: &FloatNetwork, j: usize| {
            let h = f.layers.last().unwrap();
            h.weights
                .chunks_exact(h.in_len)
                .fold(0.0f32, |m, r| m.max(r[j].abs()))
        };
        let before = col_max(&float, 2);
        let mut bal = float.clone();
        assert_eq!(balance_head(&mut bal), 16);
        for o in &obs {
            for (a, b) in float.forward(&o.0).iter().zip(bal.forward(&o.0)) {
                assert!((a - b).abs() <= 1e-3 * a.abs().max(1.0), "{a} vs {b}");
            }
        }
        assert!(col_max(&bal, 2) < 0.5 * before);
    }

    /// Folding constant inputs and centring Q keep every argmax; an export of
    /// a network with an always-empty feature still agrees and fits the budget.
    #[test]
    fn rewrites_keep_the_argmax_and_export_agrees() {
        let net = QNet::new(&[runtime::V1_LEN, 32, 32, 6], false, 11);
        let mut obs = runtime::host::sample_observations(4, 300);
        for o in &mut obs {
            o.0[40] = 0.0; // an empty obstacle slot, as on paper-n3
            o.0[39] = 0.25;
        }
        let float = net.to_float();
        let mut rw = float.clone();
        assert!(fold_constant_inputs(&mut rw, &obs) >= 2);
        let l0 = &rw.layers[0];
        assert!(l0
            .weights
            .chunks_exact(l0.in_len)
            .all(|row| row[39] == 0.0 && row[40] == 0.0));
        center_q(&mut rw);
        for o in &obs {
            assert_eq!(
                argmax_f32(&float.forward(&o.0)),
                argmax_f32(&rw.forward(&o.0))
            );
            let c: f32 = rw.forward(&o.0).iter().sum();
            assert!(c.abs() < 1e-4, "centred Q sums to zero: {c}");
        }
        let masks = vec![ActionMask::first(6); obs.len()];
        let scenario = Scenario::load("paper-n3").unwrap();
        let (bytes, rep) = export(
            &net,
            &scenario,
            &obs,
            &masks,
            &BlobMetadata::new("paper-n3", 0, "test", Envelope::PAPER),
        )
        .unwrap();
        assert!(bytes.len() <= BLOB_BUDGET);
        assert!(rep.agreement > 0.9, "{rep:?}");
        assert_eq!(rep.agreement, rep.agreement_all_moves);
        assert!(export(
            &net,
            &scenario,
            &obs,
            &masks[1..],
            &BlobMetadata::new("x", 0, "t", Envelope::PAPER)
        )
        .is_err());
    }

    /// A network trained quantisation-aware is exported onto the grid it
    /// trained on (every int8 weight times its scale is the weight its
    /// forward pass used) and its blob picks the moves its forward pass picks.
    #[test]
    fn quantisation_aware_network_exports_as_it_trained() {
        let mut net = QNet::new(&[runtime::V1_LEN, 32, 32, 6], true, 13);
        let mut obs = runtime::host::sample_observations(6, 400);
        for o in &mut obs {
            o.0[40] = 0.0; // a constant feature, left out of the grid and folded
        }
        let x: Vec<f32> = obs
            .iter()
            .flat_map(|o| o.0[..runtime::V1_LEN].to_vec())
            .collect();
        net.start_qat(&x, obs.len());
        let ranges = net.fake_quant.clone().unwrap();
        assert_eq!(ranges.input[40], (0.0, 0.0));

        let mut float = net.to_float_quantised();
        assert!(fold_constant_features(&mut float, &ranges) >= 1);
        let set = Scenario::load("paper-n3").unwrap().uav.action_set();
        let q = quantize_with_ranges(&float, set, &obs, &ranges).unwrap();
        for (l, (fl, ql)) in float.layers.iter().zip(&q.layers).enumerate() {
            for (c, (frow, qrow)) in fl
                .weights
                .chunks_exact(fl.in_len)
                .zip(ql.weights.chunks_exact(ql.in_len))
                .enumerate()
            {
                for (i, (&w, &qw)) in frow.iter().zip(qrow).enumerate() {
                    let fold = if l == 0 { q.input[i].scale } else { 1.0 };
                    let back = f32::from(qw) * ql.weight_scales[c];
                    assert!(
                        (back - w * fold).abs() <= 1e-5 * ql.weight_scales[c] * 127.0,
                        "layer {l} channel {c} input {i}: {back} vs {}",
                        w * fold
                    );
                }
            }
        }

        let masks = vec![ActionMask::first(6); obs.len()];
        let meta = BlobMetadata::new("paper-n3", 0, "test", Envelope::PAPER);
        let scenario = Scenario::load("paper-n3").unwrap();
        let (_, rep) = export(&net, &scenario, &obs, &masks, &meta).unwrap();
        assert!(rep.agreement >= 0.99, "{rep:?}");
        assert!(rep.max_q_error <= 0.05 * rep.max_abs_q, "{rep:?}");
    }
}
