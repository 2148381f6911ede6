//! A fixed amount of decision work for `runtime/bench/callgrind.sh`:
//! `decide_loop MODE N` runs N forward passes (`infer`), N whole ticks
//! (`step`) of the default network, N shield judgements of the shield's
//! worst case (`shield`: 16 obstacles, half moving, all near) or N whole
//! ticks of it (`crowded`), or only the setup (`N = 0`), so the script can
//! subtract the setup and divide by N.

use std::hint::black_box;

use runtime::host::{crowded_perceptions, default_blob, sample_perceptions, DEFAULT_SEED};
use runtime::motion::ObstacleMotion;
use runtime::{ActionMask, ActionSet, Agent, Blob};

fn main() {
    let mut args = std::env::args().skip(1);
    let mode = args.next().unwrap_or_else(|| "infer".to_string());
    let n: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(1000);
    let (_, _, bytes) = default_blob(ActionSet::Paper, DEFAULT_SEED);
    let blob = Blob::load(&bytes).expect("default blob loads");
    let samples = sample_perceptions(0xbe7c, 256);
    let mut sink = 0usize;
    match mode.as_str() {
        "infer" => {
            for i in 0..n {
                let obs = &samples[i % samples.len()].1;
                sink += black_box(&blob).q_values(black_box(obs)).argmax();
            }
        }
        "step" => {
            let mut agent = Agent::new(blob.clone());
            for i in 0..n {
                sink += agent
                    .step(black_box(&samples[i % samples.len()].0))
                    .action
                    .index();
            }
        }
        "shield" => {
            let crowded = crowded_perceptions(0x5e1d_u64, 256);
            let mut motion = ObstacleMotion::new();
            let moves = ActionMask::of_set(ActionSet::Paper);
            for i in 0..n {
                let p = &crowded[i % crowded.len()];
                motion.update(p);
                let v = runtime::shield::assess(black_box(p), &motion, moves);
                sink += usize::from(v.safe.bits());
            }
        }
        "crowded" => {
            let crowded = crowded_perceptions(0x5e1d_u64, 256);
            let mut agent = Agent::new(blob.clone());
            for i in 0..n {
                sink += agent
                    .step(black_box(&crowded[i % crowded.len()]))
                    .action
                    .index();
            }
        }
        other => panic!("unknown mode {other}: use infer, step, shield or crowded"),
    }
    println!("{mode} {n} macs={} sink={sink}", blob.macs());
}
