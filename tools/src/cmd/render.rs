//! `tfdqn render`: the downward camera's frames of one episode, as PNG
//! files a person can look at, with what each frame shows in `labels.csv`.

use std::path::PathBuf;

use anyhow::Context as _;
use world::camera::{Camera, Frame};
use world::Scenario;

use crate::output;
use crate::policies;

/// Most frames one run writes.
pub const MAX_FRAMES: u32 = 10_000;

/// Most frames a contact sheet (`--sheet`) holds.
pub const MAX_SHEET_FRAMES: u32 = 64;

/// Frames a row of the contact sheet.
const SHEET_COLUMNS: usize = 4;

/// Pixels between the sheet's frames.
const SHEET_GAP: usize = 4;

/// Arguments of `tfdqn render`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A shipped scenario name (see `tfdqn scenarios`) or a path to a TOML file.
    #[arg(long)]
    pub scenario: String,
    /// Who flies the episode: `random`, `greedy`, `lookahead`, `belief`,
    /// `oracle`, or a path to a `.tfdqn` policy blob.
    #[arg(long, default_value = "greedy")]
    pub policy: String,
    /// Seed: the episode is the first one of `tfdqn eval --seed SEED`.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Frames to write (the episode's first ones, one every `--every` ticks).
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u32).range(1..=MAX_FRAMES as i64))]
    pub frames: u32,
    /// Ticks between frames.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub every: u32,
    /// Look-alike cars on the roads (default: the scenario's `[camera] traffic`).
    #[arg(long, value_parser = clap::value_parser!(u32).range(0..=world::camera::MAX_TRAFFIC as i64))]
    pub traffic: Option<u32>,
    /// The folder to write into: it must not exist yet, or be empty.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Also write the frames side by side, four a row, as one PNG (at most
    /// 64 frames).
    #[arg(long, value_name = "FILE.png")]
    pub sheet: Option<PathBuf>,
}

/// Run `tfdqn render`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.scenario)?;
    if let Some(sheet) = &args.sheet {
        anyhow::ensure!(
            args.frames <= MAX_SHEET_FRAMES,
            "--sheet holds at most {MAX_SHEET_FRAMES} frames, not --frames {}",
            args.frames
        );
        crate::viz::check_out_dir(sheet)?;
    }
    output::fresh_dir(&args.out)?;
    let mut spec = scenario.camera;
    if let Some(n) = args.traffic {
        spec.traffic = n;
    }
    let mut policy = policies::from_arg(&args.policy, &scenario, args.seed)?;
    let mut world = world::World::new(scenario);
    let seed = world::eval::eval_episode_seed(args.seed, 0);
    world.reset(seed);
    policy.reset(seed);
    let mut camera = Camera::new(spec, &world, seed);
    let mut labels = csv::Writer::from_writer(Vec::new());
    labels.write_record([
        "file",
        "tick",
        "uav_x_m",
        "uav_y_m",
        "uav_z_m",
        "target_x_m",
        "target_y_m",
        "visible",
        "target_pixels",
        "target_row",
        "target_col",
        "traffic_pixels",
    ])?;
    let (mut frame, mut written) = (Frame::default(), 0u32);
    let mut shown: Vec<Frame> = Vec::new();
    while !world.done() && written < args.frames {
        let action = policy.act(&world.sense());
        let out = world.step(action);
        camera.step(&world);
        if !world.tick().is_multiple_of(args.every) {
            continue;
        }
        camera.render(&world, &mut frame);
        let name = format!("frame-{:05}.png", world.tick());
        let png = encode_gray(&frame.pixels, frame.side, frame.side)?;
        output::write_atomic(&args.out.join(&name), &png)?;
        let (u, t) = (world.uav_position(), world.target_position());
        let [row, col] = frame
            .target_centroid
            .map_or([String::new(), String::new()], |[r, c]| {
                [format!("{r:.2}"), format!("{c:.2}")]
            });
        labels.write_record([
            name,
            world.tick().to_string(),
            format!("{:.3}", u.x),
            format!("{:.3}", u.y),
            format!("{:.3}", u.z),
            format!("{:.3}", t.x),
            format!("{:.3}", t.y),
            u8::from(out.visible).to_string(),
            frame.target_pixels.to_string(),
            row,
            col,
            frame.traffic_pixels.to_string(),
        ])?;
        written += 1;
        if args.sheet.is_some() {
            shown.push(frame.clone());
        }
    }
    let csv = labels.into_inner().context("cannot write labels.csv")?;
    output::write_atomic(&args.out.join("labels.csv"), &csv)?;
    if let Some(sheet) = &args.sheet {
        let (pixels, w, h) = contact_sheet(&shown);
        output::write_atomic(sheet, &encode_gray(&pixels, w, h)?)?;
    }
    crate::outln!(
        "wrote {written} frames of {n} x {n} pixels ({} on {}, episode seed {seed}, traffic {}) and labels.csv to {}",
        args.policy,
        world.scenario().name,
        spec.traffic,
        args.out.display(),
        n = spec.pixels,
    )?;
    Ok(())
}

/// `frames` side by side, [`SHEET_COLUMNS`] a row, on white: the pixels,
/// the width and the height.
fn contact_sheet(frames: &[Frame]) -> (Vec<u8>, usize, usize) {
    let n = frames.first().map_or(0, |f| f.side);
    let cols = frames.len().clamp(1, SHEET_COLUMNS);
    let rows = frames.len().div_ceil(SHEET_COLUMNS).max(1);
    let (w, h) = (
        cols * (n + SHEET_GAP) - SHEET_GAP,
        rows * (n + SHEET_GAP) - SHEET_GAP,
    );
    let mut pixels = vec![255u8; w * h];
    for (k, f) in frames.iter().enumerate() {
        let (r0, c0) = (
            (k / SHEET_COLUMNS) * (n + SHEET_GAP),
            (k % SHEET_COLUMNS) * (n + SHEET_GAP),
        );
        for r in 0..n {
            let at = (r0 + r) * w + c0;
            pixels[at..at + n].copy_from_slice(&f.pixels[r * n..(r + 1) * n]);
        }
    }
    (pixels, w, h)
}

/// `w x h` grayscale levels, row by row, as an 8-bit PNG.
fn encode_gray(pixels: &[u8], w: usize, h: usize) -> anyhow::Result<Vec<u8>> {
    let size = |n: usize| u32::try_from(n).context("picture too large");
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, size(w)?, size(h)?);
    encoder.set_color(png::ColorType::Grayscale);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().context("cannot encode PNG")?;
    writer
        .write_image_data(pixels)
        .context("cannot encode PNG")?;
    writer.finish().context("cannot encode PNG")?;
    Ok(out)
}
