//! Writes the detector's golden frames and vectors
//! (`runtime/tests/data/detector_frames.bin`, `detector_vectors.txt`):
//! frames the world renders, and what the shipped detector
//! (`policies/detector.tfdet`) makes of them on this host. The runtime's
//! tests and the Cortex-M4F check (`runtime/mcu/check.sh`) hold the
//! detector to them bit for bit. Run from the repository root after the
//! shipped detector changes:
//!
//!     cargo run --release -p tfdqn-tools --example make_detector_golden

use runtime::detector::{Detections, Detector};
use trainer::detector::{collect_frames, FrameOptions};

/// Frames in the golden set: four altitudes' worth, traffic included.
const FRAMES: usize = 4;

fn main() -> anyhow::Result<()> {
    let bytes = std::fs::read("policies/detector.tfdet")?;
    let det = Detector::load(&bytes).map_err(|e| anyhow::anyhow!("{e}"))?;
    let scenario = world::Scenario::load("city-family")?;
    let options = FrameOptions {
        every: 7,
        traffic: (6, 6),
        random_share: 0.0,
        eval_stream: false,
        drawn_poses: true,
        look_per_frame: false,
    };
    let frames = collect_frames(std::slice::from_ref(&scenario), 40, 0x601D, &options);
    // Frames that show the target, at spread altitudes.
    let mut picked: Vec<_> = frames
        .iter()
        .filter(|f| f.visible && f.frame.side == 96)
        .collect();
    picked.sort_by(|a, b| a.footprint_m.total_cmp(&b.footprint_m));
    let step = (picked.len() / FRAMES).max(1);
    let picked: Vec<_> = picked.into_iter().step_by(step).take(FRAMES).collect();
    anyhow::ensure!(picked.len() == FRAMES, "too few frames show the target");
    let mut raw = Vec::new();
    let mut text = String::from(
        "# footprint_m (f32 bits) | FNV-1a of the heat map | detections: row_px col_px (f32 bits) level\n",
    );
    let mut scratch = vec![0i8; det.scratch_len()];
    let mut found = Detections::new();
    for f in &picked {
        raw.extend_from_slice(&f.frame.pixels);
        let (heat, _, _) = det
            .heat_map(&f.frame.pixels, 96, f.footprint_m, &mut scratch)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let digest = runtime::detector::fnv1a(heat.iter().map(|&v| v as u8));
        det.detect(&f.frame.pixels, 96, f.footprint_m, &mut scratch, &mut found)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let dets: Vec<String> = found
            .iter()
            .map(|d| {
                format!(
                    "{:08x} {:08x} {}",
                    d.row_px.to_bits(),
                    d.col_px.to_bits(),
                    d.level
                )
            })
            .collect();
        text += &format!(
            "{:08x} | {digest:08x} | {}\n",
            f.footprint_m.to_bits(),
            dets.join(" ")
        );
    }
    std::fs::write("runtime/tests/data/detector_frames.bin", raw)?;
    std::fs::write("runtime/tests/data/detector_vectors.txt", text)?;
    println!("wrote {FRAMES} golden frames and their vectors");
    Ok(())
}
