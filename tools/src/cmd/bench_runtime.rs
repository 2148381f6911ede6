//! `tfdqn bench runtime [--json -]`: decisions per second and
//! multiply-accumulates per decision of the default network, on this host.
//!
//! Wall-clock figures are noisy on a shared machine; the repeatable cost
//! figure is instructions per multiply-accumulate, measured with callgrind by
//! `runtime/bench/callgrind.sh`.

use std::hint::black_box;
use std::time::Instant;

use anyhow::Context as _;
use runtime::host::{crowded_perceptions, default_blob, sample_perceptions, DEFAULT_SEED};
use runtime::motion::ObstacleMotion;
use runtime::shield::assess;
use runtime::{ActionMask, ActionSet, Agent, Blob, QValues, MAX_WIDTH};
use serde_json::json;

/// Arguments of `tfdqn bench runtime`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Decisions to time in each loop.
    #[arg(long, default_value_t = 200_000)]
    pub decisions: u64,
    /// Benchmark the seven-action network (with `hold`) instead of the paper's six.
    #[arg(long)]
    pub hold: bool,
    /// Also write the figures as JSON: `-` for standard output (then the text
    /// is left out), or a file path.
    #[arg(long)]
    pub json: Option<String>,
}

/// Runs `tfdqn bench runtime`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let set = ActionSet::for_vehicle(args.hold);
    let (_, _, bytes) = default_blob(set, DEFAULT_SEED);
    let blob = Blob::load(&bytes).context("the default blob")?;
    let samples = sample_perceptions(0xbe7c, 1024);
    let n = args.decisions.max(1);

    // The forward pass alone, on pre-encoded observations.
    let start = Instant::now();
    let mut sink = 0usize;
    for i in 0..n {
        let obs = &samples[i as usize % samples.len()].1;
        sink = sink.wrapping_add(black_box(&blob).q_values(black_box(obs)).argmax());
    }
    let infer_s = start.elapsed().as_secs_f64();

    // The whole tick: tracker, encoder, forward pass, shield.
    let mut agent = Agent::new(blob.clone());
    let start = Instant::now();
    for i in 0..n {
        let p = &samples[i as usize % samples.len()].0;
        sink = sink.wrapping_add(agent.step(black_box(p)).action.index());
    }
    let step_s = start.elapsed().as_secs_f64();

    // The shield's worst case: 16 obstacles near the vehicle, half moving.
    let crowded = crowded_perceptions(0x5e1d, 1024);
    let moves = ActionMask::of_set(set);
    let mut motion = ObstacleMotion::new();
    let start = Instant::now();
    for i in 0..n {
        let p = &crowded[i as usize % crowded.len()];
        motion.update(p);
        sink = sink.wrapping_add(usize::from(
            assess(black_box(p), &motion, moves).safe.bits(),
        ));
    }
    let shield_s = start.elapsed().as_secs_f64();
    let mut agent = Agent::new(blob.clone());
    let start = Instant::now();
    for i in 0..n {
        let p = &crowded[i as usize % crowded.len()];
        sink = sink.wrapping_add(agent.step(black_box(p)).action.index());
    }
    let crowded_s = start.elapsed().as_secs_f64();
    black_box(sink);

    let macs = blob.macs();
    let buffers = std::mem::size_of::<[i8; MAX_WIDTH]>()
        + std::mem::size_of::<[i16; MAX_WIDTH]>()
        + std::mem::size_of::<QValues>();
    let v = json!({
        "network": blob.layers().iter().map(|l| format!("{}x{}", l.in_len(), l.out_len())).collect::<Vec<_>>(),
        "action_set": set.name(),
        "blob_bytes": blob.len_bytes(),
        "params": blob.param_count(),
        "macs_per_decision": macs,
        "decisions": n,
        "inference_decisions_per_s": n as f64 / infer_s,
        "inference_ns_per_decision": infer_s * 1e9 / n as f64,
        "agent_steps_per_s": n as f64 / step_s,
        "agent_ns_per_step": step_s * 1e9 / n as f64,
        "inference_buffer_bytes": buffers,
        "perception_bytes": std::mem::size_of::<runtime::Perception>(),
        "blob_view_bytes": std::mem::size_of::<Blob<'static>>(),
        "agent_bytes": std::mem::size_of::<Agent<'static>>(),
        "crowded_shield_ns": shield_s * 1e9 / n as f64,
        "crowded_agent_ns_per_step": crowded_s * 1e9 / n as f64,
        "crowded_shield_share": shield_s / crowded_s,
        "obstacle_motion_bytes": std::mem::size_of::<ObstacleMotion>(),
    });
    if args.json.as_deref() != Some("-") {
        crate::outln!(
            "default network {} ({}), blob {} bytes, {} parameters",
            v["network"],
            v["action_set"],
            v["blob_bytes"],
            v["params"]
        )?;
        crate::outln!("{macs} multiply-accumulates per decision")?;
        crate::outln!(
            "forward pass: {:.0} decisions/s ({:.0} ns each, {:.2} ns per MAC)",
            n as f64 / infer_s,
            infer_s * 1e9 / n as f64,
            infer_s * 1e9 / n as f64 / macs as f64
        )?;
        crate::outln!(
            "whole tick (tracker, encode, forward, shield): {:.0} steps/s ({:.0} ns each)",
            n as f64 / step_s,
            step_s * 1e9 / n as f64
        )?;
        crate::outln!(
            "inference buffers {buffers} bytes; Perception {} bytes, Blob view {} bytes, Agent {} bytes",
            v["perception_bytes"], v["blob_view_bytes"], v["agent_bytes"]
        )?;
        crate::outln!(
            "shield, worst case (16 obstacles near, half moving): {:.0} ns per decision, {:.0} % of a \
             {:.0} ns tick; obstacle motion state {} bytes",
            shield_s * 1e9 / n as f64,
            100.0 * shield_s / crowded_s,
            crowded_s * 1e9 / n as f64,
            v["obstacle_motion_bytes"]
        )?;
    }
    if let Some(dest) = args.json.as_deref() {
        crate::output::write_json(dest, &v)?;
    }
    Ok(())
}
