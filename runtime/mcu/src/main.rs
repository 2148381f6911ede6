//! The runtime on a Cortex-M4F, as a flight controller would run it, in
//! QEMU's MPS2-AN386 board (`check.sh`).
//!
//! It prints, over semihosting, one `key=value` line per figure:
//! - `golden`: the golden blob's 64 vectors, each Q-value and move compared
//!   bit for bit with the ones the x86-64 host computed
//!   (`runtime/tests/data/golden_vectors.txt`);
//! - `decide`: the move of the decide path `nostd-check` runs (load, a tick
//!   with the target seen, one with it lost so the sweep flies, one with a
//!   building moving in), which `check.sh` compares with the host's;
//! - `stack_load`, `stack_step`: the peak stack of `Blob::load` and of one
//!   `Agent::step`, measured by painting the free stack with a pattern and
//!   finding the deepest word overwritten;
//! - `belief`: the road-map belief's digest after its script
//!   (`tfdqn_nostd_check::belief_digest`), which `check.sh` compares with
//!   the host's; `belief_bytes`, `belief_particles` and `stack_belief`, its
//!   size, its particles and the peak stack of one update;
//! - `detector`: the shipped detector's golden frames, each heat map's
//!   digest and detections compared bit for bit with the ones the x86-64
//!   host computed (`runtime/tests/data/detector_vectors.txt`);
//!   `detector_scratch`, `stack_detect`, `detector_macs`, `detector_side`:
//!   its scratch, the peak stack of one detection, and the MACs and
//!   network input side of the frame `systick_detect` times;
//! - `systick_detect`: SysTick ticks of [`DETECT_REPEATS`] detections of the
//!   golden frame from the highest altitude (the largest network input);
//! - `systick_convs`, `conv_digest`, `conv_matched`: SysTick ticks of as
//!   many runs of the detector's convolutions alone on that frame's network
//!   input (what `cmsis-nn/bench.sh` sets CMSIS-NN's kernels beside), the
//!   heat map's digest, and whether it is that frame's golden one;
//! - `systick_infer`, `systick_step`, `systick_belief`: SysTick ticks (the
//!   board's 25 MHz core clock) of [`REPEATS`] forward passes over the
//!   golden vectors, of as many `Agent::step` ticks, and of as many belief
//!   updates (the script's ticks, over and over). Under `qemu -icount shift=0` every guest
//!   instruction takes 1 ns of virtual time, so one tick is 40 instructions
//!   and `check.sh` turns these into instructions per decision;
//!
//! and exits through semihosting with status 0 only if every vector matched.
#![no_std]
#![no_main]

use core::hint::black_box;

use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use runtime::{Agent, Arena, Blob, Observation, Obstacle, Perception, OBS_LEN};
use tfdqn_mcu::stack;

/// The golden blob, in flash: a network on observation contract v1.
static GOLDEN: &[u8] = include_bytes!("../../tests/data/golden.tfdqn");
/// What the host computed for it.
static VECTORS: &str = include_str!("../../tests/data/golden_vectors.txt");
/// The golden blob on contract v2 (60 features), and its vectors.
static GOLDEN_V2: &[u8] = include_bytes!("../../tests/data/golden_v2.tfdqn");
static VECTORS_V2: &str = include_str!("../../tests/data/golden_v2_vectors.txt");

/// The shipped car detector, in flash, and its golden frames (96 x 96).
static DETECTOR: &[u8] = include_bytes!("../../../policies/detector.tfdet");
static DETECTOR_FRAMES: &[u8] = include_bytes!("../../tests/data/detector_frames.bin");
static DETECTOR_VECTORS: &str = include_str!("../../tests/data/detector_vectors.txt");
/// The golden frames' side.
const FRAME_SIDE: usize = 96;
/// The detector's scratch, on the stack of `main`: more than it declares.
const DETECTOR_SCRATCH: usize = 48 * 1024;
/// Each buffer of the convolutions' count (network input, and each
/// layer's output): the shipped detector's largest activation is 18 KiB.
const CONV_BUFFER: usize = 24 * 1024;
/// Detections timed (each is millions of instructions: four stay far from
/// SysTick's 671 M-instruction wrap).
const DETECT_REPEATS: u32 = 4;

/// One golden detector line: the footprint, the heat map's digest, and
/// the detections as text (each its row and column as f32 bits, and its
/// level).
fn parse_detections(line: &str) -> Option<(f32, u32, &str)> {
    let mut parts = line.split('|');
    let footprint = f32::from_bits(u32::from_str_radix(parts.next()?.trim(), 16).ok()?);
    let digest = u32::from_str_radix(parts.next()?.trim(), 16).ok()?;
    Some((footprint, digest, parts.next()?))
}

/// Whether `found` is the detections `text` lists, in order.
fn same_detections(found: &runtime::detector::Detections, text: &str) -> bool {
    let mut words = text.split_whitespace();
    for d in found {
        let row = words.next().and_then(|w| u32::from_str_radix(w, 16).ok());
        let col = words.next().and_then(|w| u32::from_str_radix(w, 16).ok());
        let level = words.next().and_then(|w| w.parse::<i8>().ok());
        if (row, col, level)
            != (
                Some(d.row_px.to_bits()),
                Some(d.col_px.to_bits()),
                Some(d.level),
            )
        {
            return false;
        }
    }
    words.next().is_none()
}

/// Bytes of free stack painted below the caller's frame: well past the
/// deepest path (`Blob::load`, about 7.5 KiB of frames on x86-64).
const PAINT_BYTES: usize = 16 * 1024;
/// Decisions timed for each instruction count: enough that SysTick's
/// 40-instruction resolution is under 0.01 %, few enough that its 24-bit
/// counter (671 M instructions) does not wrap.
const REPEATS: u32 = 1024;

/// SysTick ticks taken by `f`, counting down from its 24-bit reload.
fn systick_ticks(syst: &mut cortex_m::peripheral::SYST, f: impl FnOnce()) -> u32 {
    syst.set_reload(0x00FF_FFFF);
    syst.clear_current();
    syst.enable_counter();
    let start = cortex_m::peripheral::SYST::get_current();
    f();
    let end = cortex_m::peripheral::SYST::get_current();
    syst.disable_counter();
    start.wrapping_sub(end) & 0x00FF_FFFF
}

/// One golden line: `width` features as f32 bits in hex, the int32
/// Q-values, the move.
fn parse_vector(line: &str, width: usize) -> Option<(Observation, [i32; 6], usize)> {
    let mut parts = line.split('|');
    let mut obs = [0.0f32; OBS_LEN];
    let mut features = parts.next()?.split_whitespace();
    for v in obs.iter_mut().take(width) {
        *v = f32::from_bits(u32::from_str_radix(features.next()?, 16).ok()?);
    }
    let mut q = [0i32; 6];
    let mut qs = parts.next()?.split_whitespace();
    for v in q.iter_mut() {
        *v = qs.next()?.parse().ok()?;
    }
    let action = parts.next()?.trim().parse().ok()?;
    Some((Observation(obs), q, action))
}

/// The golden vectors in `vectors` that match bit for bit on `blob`, and
/// how many there are.
fn check_golden(blob: &Blob<'_>, vectors: &str) -> (usize, usize) {
    let width = blob.contract().len();
    let (mut matched, mut total) = (0, 0);
    for line in vectors
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
    {
        total += 1;
        let Some((obs, q, action)) = parse_vector(line, width) else {
            continue;
        };
        let got = blob.q_values(&obs);
        let decided = blob.decide(&obs).map(|a| a.index());
        if got.raw() == &q[..] && got.argmax() == action && decided == Some(action) {
            matched += 1;
        }
    }
    (matched, total)
}

#[entry]
fn main() -> ! {
    // SAFETY: taken once, at boot, by the only thread there is.
    let mut core = unsafe { cortex_m::Peripherals::steal() };
    core.SYST
        .set_clock_source(cortex_m::peripheral::syst::SystClkSource::Core);
    let painted = stack::paint(PAINT_BYTES);
    let loaded = black_box(Blob::load(black_box(GOLDEN)));
    let stack_load = painted.used_below();
    let Ok(blob) = loaded else {
        hprintln!("error=the golden blob is refused");
        debug::exit(debug::EXIT_FAILURE);
        tfdqn_mcu::halt()
    };

    let (mut matched, mut total) = check_golden(&blob, VECTORS);
    // Both contracts' widths: a v2 blob's first layer reads 60 features.
    match Blob::load(GOLDEN_V2) {
        Ok(v2) => {
            let (m, t) = check_golden(&v2, VECTORS_V2);
            matched += m;
            total += t;
        }
        Err(_) => {
            hprintln!("error=the v2 golden blob is refused");
            debug::exit(debug::EXIT_FAILURE);
            tfdqn_mcu::halt()
        }
    }
    hprintln!("golden={}/{}", matched, total);

    // The detector on its golden frames.
    let Ok(detector) = runtime::detector::Detector::load(DETECTOR) else {
        hprintln!("error=the shipped detector is refused");
        debug::exit(debug::EXIT_FAILURE);
        tfdqn_mcu::halt()
    };
    let mut scratch = [0i8; DETECTOR_SCRATCH];
    let mut found = runtime::detector::Detections::new();
    let (mut det_matched, mut det_total, mut highest) = (0, 0, (0.0f32, 0usize, 0u32));
    let lines = DETECTOR_VECTORS
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty());
    let frames = DETECTOR_FRAMES.chunks_exact(FRAME_SIDE * FRAME_SIDE);
    let mut stack_detect = 0;
    for (k, (line, frame)) in lines.zip(frames).enumerate() {
        det_total += 1;
        let Some((footprint, digest, want)) = parse_detections(line) else {
            continue;
        };
        if footprint > highest.0 {
            highest = (footprint, k, digest);
        }
        let same_heat = detector
            .heat_map(frame, FRAME_SIDE, footprint, &mut scratch)
            .is_ok_and(|(heat, _, _)| {
                runtime::detector::fnv1a(heat.iter().map(|&v| v as u8)) == digest
            });
        let painted = stack::paint(PAINT_BYTES);
        let ran = detector.detect(frame, FRAME_SIDE, footprint, &mut scratch, &mut found);
        stack_detect = stack_detect.max(painted.used_below());
        if ran.is_ok() && same_heat && same_detections(&found, want) {
            det_matched += 1;
        }
    }
    hprintln!("detector={}/{}", det_matched, det_total);
    hprintln!("detector_scratch={}", detector.scratch_len());
    hprintln!("stack_detect={}", stack_detect);
    let timed = DETECTOR_FRAMES
        .chunks_exact(FRAME_SIDE * FRAME_SIDE)
        .nth(highest.1)
        .unwrap_or(&[]);
    let side =
        runtime::detector::input_side(FRAME_SIDE, highest.0, detector.gsd_m(), detector.max_side());
    hprintln!("detector_side={}", side);
    hprintln!("detector_macs={}", detector.macs(side));

    // One tick of the paper's vehicle with a building near, measured alone.
    let vehicle = tfdqn_nostd_check::PAPER_VEHICLE;
    let mut p = Perception::new(1, [50.0, 50.0, 20.0], Arena::square(100.0), vehicle);
    p.target_from_uav_m = Some([4.0, -3.0, -20.0]);
    let _ = p.push_obstacle(Obstacle::new(56.0, 50.0, 3.0, 30.0));
    let mut agent = Agent::new(blob.clone());
    let painted = stack::paint(PAINT_BYTES);
    let step = black_box(agent.step(black_box(&p)));
    let stack_step = painted.used_below();
    hprintln!("step_action={}", step.action.index());
    hprintln!("stack_load={}", stack_load);
    hprintln!("stack_step={}", stack_step);
    hprintln!("agent_bytes={}", core::mem::size_of::<Agent<'static>>());
    hprintln!("perception_bytes={}", core::mem::size_of::<Perception>());

    let decide = tfdqn_nostd_check::decide(
        black_box(50.0),
        black_box(50.0),
        black_box(30.0),
        black_box(4.0),
        black_box(-3.0),
    );
    hprintln!("decide={}", decide);

    hprintln!("belief={:08x}", tfdqn_nostd_check::belief_digest());
    let Some(map) = tfdqn_nostd_check::map() else {
        hprintln!("error=the golden road map is refused");
        debug::exit(debug::EXIT_FAILURE);
        tfdqn_mcu::halt()
    };
    let mut belief = tfdqn_nostd_check::belief(&map);
    // The peak over the whole script: sightings, losses, resampling.
    let painted = stack::paint(PAINT_BYTES);
    for i in 0..tfdqn_nostd_check::BELIEF_TICKS {
        tfdqn_nostd_check::belief_tick(&map, black_box(&mut belief), i);
    }
    hprintln!("stack_belief={}", painted.used_below());
    hprintln!(
        "belief_bytes={}",
        core::mem::size_of::<runtime::belief::Belief>()
    );
    hprintln!("belief_particles={}", belief.particles().len());

    // Instruction counts (see the module docs): the forward pass over the
    // golden observations, and whole ticks of the agent.
    let observations: [Observation; 8] = core::array::from_fn(|i| {
        VECTORS
            .lines()
            .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
            .nth(i)
            .and_then(|l| parse_vector(l, blob.contract().len()))
            .map_or(Observation([0.0; OBS_LEN]), |v| v.0)
    });
    let infer = systick_ticks(&mut core.SYST, || {
        let mut sink = 0usize;
        for i in 0..REPEATS as usize {
            sink += black_box(&blob)
                .q_values(black_box(&observations[i % 8]))
                .argmax();
        }
        black_box(sink);
    });
    let mut agent = Agent::new(blob.clone());
    let step = systick_ticks(&mut core.SYST, || {
        let mut sink = 0usize;
        for i in 0..REPEATS {
            p.tick = 2 + i;
            p.uav_m[0] = 50.0 + (i % 7) as f32;
            sink += agent.step(black_box(&p)).action.index();
        }
        black_box(sink);
    });
    let belief_ticks = systick_ticks(&mut core.SYST, || {
        for i in 0..REPEATS {
            let tick = tfdqn_nostd_check::BELIEF_TICKS + i;
            tfdqn_nostd_check::belief_tick(&map, black_box(&mut belief), tick);
        }
        black_box(belief.particles().len());
    });
    let detect_ticks = systick_ticks(&mut core.SYST, || {
        for _ in 0..DETECT_REPEATS {
            let _ = black_box(&detector).detect(
                black_box(timed),
                FRAME_SIDE,
                highest.0,
                &mut scratch,
                &mut found,
            );
        }
        black_box(found.len());
    });
    // The convolutions alone (no resampling, no peaks) on the timed
    // frame's network input, which stays in its own buffer while the
    // layers ping-pong between two others: what
    // runtime/mcu/cmsis-nn/bench.sh runs CMSIS-NN's kernels on.
    let mut conv_in = [0i8; CONV_BUFFER];
    let mut ping = [0i8; CONV_BUFFER];
    let mut pong = [0i8; CONV_BUFFER];
    let fits = side * side <= CONV_BUFFER
        && detector
            .layers()
            .iter()
            .scan(side, |s, l| {
                *s = l.out_side(*s);
                Some(*s * *s * l.out_ch)
            })
            .all(|n| n <= CONV_BUFFER);
    if fits {
        runtime::detector::resample(timed, FRAME_SIDE, side, &mut conv_in[..side * side]);
    }
    let mut conv_digest = 0;
    let conv_ticks = systick_ticks(&mut core.SYST, || {
        for _ in 0..DETECT_REPEATS {
            if !fits {
                break;
            }
            let mut cur = side;
            let mut into_ping = true;
            for (i, l) in black_box(&detector).layers().iter().enumerate() {
                cur = match (i, into_ping) {
                    (0, _) => l.run(&conv_in, cur, &mut ping),
                    (_, true) => l.run(&pong, cur, &mut ping),
                    (_, false) => l.run(&ping, cur, &mut pong),
                };
                into_ping = !into_ping;
            }
            // The last layer wrote the buffer before the flip.
            let heat = if into_ping { &pong } else { &ping };
            conv_digest = runtime::detector::fnv1a(heat[..cur * cur].iter().map(|&v| v as u8));
        }
    });
    // The calibration: a loop of exactly two instructions per iteration.
    let calibration = systick_ticks(&mut core.SYST, || {
        let n: u32 = 1_000_000;
        // SAFETY: a register countdown; touches no memory, and the
        // condition flags it changes are declared clobbered by default.
        unsafe {
            core::arch::asm!("2:", "subs {0}, {0}, #1", "bne 2b", inout(reg) black_box(n) => _);
        }
    });
    hprintln!("systick_2m_instructions={}", calibration);
    hprintln!("repeats={}", REPEATS);
    hprintln!("macs={}", blob.macs());
    hprintln!("systick_infer={}", infer);
    hprintln!("systick_step={}", step);
    hprintln!("systick_belief={}", belief_ticks);
    hprintln!("detect_repeats={}", DETECT_REPEATS);
    hprintln!("systick_detect={}", detect_ticks);
    hprintln!("systick_convs={}", conv_ticks);
    hprintln!("conv_digest={:08x}", conv_digest);
    // The convolutions alone must give that frame's golden heat map.
    let conv_matched = conv_digest == highest.2;
    hprintln!("conv_matched={}", u8::from(conv_matched));
    debug::exit(
        if matched == total
            && total > 0
            && det_matched == det_total
            && det_total > 0
            && conv_matched
        {
            debug::EXIT_SUCCESS
        } else {
            debug::EXIT_FAILURE
        },
    );
    tfdqn_mcu::halt()
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    hprintln!("error=panic");
    debug::exit(debug::EXIT_FAILURE);
    tfdqn_mcu::halt()
}
