//! Training the camera's car detector (`tfdqn train-detector`) and judging
//! one (`tfdqn bench detector`).
//!
//! Frames come from the world's own episodes: [`collect_frames`] flies
//! episodes of the given scenarios (greedy or random, with look-alike
//! traffic drawn per episode), renders the camera's picture every few ticks
//! with `world::camera`, and keeps what the world knows about each frame
//! (every car that shows, and whether the world scored the target
//! visible). Training frames come from the training seed stream, the
//! bench's from the evaluation stream, so the two never meet.
//!
//! The network is the runtime's FOMO shape
//! ([`runtime::host::detector::FOMO_LAYERS`]), trained in float with a
//! per-cell logistic loss: the cell nearest each car's centre is 1, its
//! eight neighbours are left out of the loss (a car spans two cells; the
//! heat map's peak picks one), every other cell is 0. A car cut by the
//! frame's edge or a roof to under [`MIN_CAR_SHARE`] of its size is left
//! out too: neither finding it nor missing it is wrong. The forward pass
//! gathers windows (im2col) into matrices that candle multiplies; the
//! backward pass is written by hand, as the Q-network's is ([`crate::net`]).
//!
//! Export quantises per channel over the float network's ranges on the
//! training frames, then picks the threshold on validation frames (their
//! own episodes): the lowest int8 level whose precision on them is at
//! least [`TARGET_PRECISION`], which keeps the recall highest.

use candle_core::{Device, Tensor};
use runtime::detector::format::DetectorMetadata;
use runtime::detector::{self, find_peaks, Detections, Detector, Geometry};
use runtime::format::QuantParams;
use runtime::host::detector::{quantize_detector, FloatConv, FloatDetector, QuantDetector};
use world::camera::{Camera, CameraSpec, CarInView, Frame, Look, CAR_SIZE_M};
use world::policy::{Greedy, Policy, RandomPolicy};
use world::rng::{derive_seed, Rng};
use world::{Scenario, World};

/// A car cut to less than this share of its full size (by the frame's
/// edge or by a roof) is neither a miss nor a false alarm.
pub const MIN_CAR_SHARE: f64 = 0.3;

/// The precision the exported threshold keeps on the validation frames.
pub const TARGET_PRECISION: f64 = 0.995;

/// The altitudes drawn poses take, metres: every shipped vehicle's band
/// (5-40 m for the paper's, up to 60 m for the real-time city's).
pub const DRAWN_ALTITUDE_M: (f64, f64) = (5.0, 60.0);

/// Label of a cell the loss leaves out.
const IGNORE: u8 = 2;

/// One rendered frame and what the world knows about it.
#[derive(Clone, Debug)]
pub struct LabelledFrame {
    /// The picture, with its cars.
    pub frame: Frame,
    /// The footprint's side, metres (the altitude through the camera).
    pub footprint_m: f32,
    /// Whether the world scored the target visible at this tick.
    pub visible: bool,
    /// The scenario's name.
    pub scenario: String,
}

impl LabelledFrame {
    /// Pixels a whole car covers in this frame.
    pub fn full_car_pixels(&self) -> f64 {
        let pitch = f64::from(self.footprint_m) / self.frame.side as f64;
        CAR_SIZE_M[0] * CAR_SIZE_M[1] / (pitch * pitch)
    }

    /// Whether `car` shows enough of itself to be found.
    pub fn findable(&self, car: &CarInView) -> bool {
        f64::from(car.pixels) >= MIN_CAR_SHARE * self.full_car_pixels()
    }
}

/// Which frames [`collect_frames`] takes.
#[derive(Clone, Copy, Debug)]
pub struct FrameOptions {
    /// Ticks between frames.
    pub every: u32,
    /// Look-alike cars, drawn per episode from this range (inclusive).
    pub traffic: (u32, u32),
    /// The share of episodes flown by the random policy (the rest greedy).
    pub random_share: f64,
    /// Whether the episodes are the evaluation stream's (else training's).
    pub eval_stream: bool,
    /// Whether each frame is taken from a pose drawn anew (for training)
    /// instead of the flying vehicle's: an altitude uniform over
    /// [`DRAWN_ALTITUDE_M`], over the target (a third of the frames over the
    /// vehicle instead) with an offset uniform over the footprint. The
    /// policies that fly keep the target near the frame's centre and at
    /// a few altitudes; a detector trained only there learns both.
    pub drawn_poses: bool,
    /// Whether each frame draws its own look ([`Look`]) instead of the
    /// episode's. An episode's hundred-odd frames share one palette, so a
    /// run of episode looks meets only a few hundred palettes, and the
    /// detector trained that way missed held-out cars in plain view for
    /// whole episodes (docs/camera.md, "How it is trained").
    pub look_per_frame: bool,
}

/// `n` frames from episodes of `scenarios` in turn, run seed `seed`.
pub fn collect_frames(
    scenarios: &[Scenario],
    n: usize,
    seed: u64,
    options: &FrameOptions,
) -> Vec<LabelledFrame> {
    let mut out = Vec::with_capacity(n);
    let mut draws = Rng::new(derive_seed(seed, 0x00DE_7EC7));
    let mut frame = Frame::default();
    let mut worlds: Vec<World> = scenarios.iter().cloned().map(World::new).collect();
    let mut episode = 0u64;
    while out.len() < n && !worlds.is_empty() {
        let world = &mut worlds[episode as usize % scenarios.len()];
        let k = episode / scenarios.len() as u64;
        let episode_seed = if options.eval_stream {
            world::eval::eval_episode_seed(seed, k)
        } else {
            world::eval::training_episode_seed(seed, k)
        };
        episode += 1;
        let (lo, hi) = options.traffic;
        let traffic = lo + draws.below(u64::from(hi.saturating_sub(lo)) + 1) as u32;
        let mut policy: Box<dyn Policy> = if draws.chance(options.random_share) {
            Box::new(RandomPolicy::new(episode_seed))
        } else {
            Box::new(Greedy::new())
        };
        world.reset(episode_seed);
        policy.reset(episode_seed);
        let spec = CameraSpec {
            traffic,
            ..world.scenario().camera
        };
        let mut camera = Camera::new(spec, world, episode_seed);
        while !world.done() && out.len() < n {
            let action = policy.act(&world.sense());
            let step = world.step(action);
            camera.step(world);
            if !world.tick().is_multiple_of(options.every.max(1)) {
                continue;
            }
            let (eye, visible) = if options.drawn_poses {
                let z = draws.range_f64(DRAWN_ALTITUDE_M.0, DRAWN_ALTITUDE_M.1);
                let half = world.scenario().fov.half_width_m(z);
                let centre = if draws.chance(2.0 / 3.0) {
                    world.target_position()
                } else {
                    world.uav_position()
                };
                let (dx, dy) = (draws.range_f64(-half, half), draws.range_f64(-half, half));
                (
                    nalgebra::Vector3::new(centre.x + dx, centre.y + dy, z),
                    None,
                )
            } else {
                (world.uav_position(), Some(step.visible))
            };
            if options.look_per_frame {
                camera.set_look(Look::draw(&mut draws));
            }
            camera.render_from(world, eye, &mut frame);
            let mut f = LabelledFrame {
                frame: frame.clone(),
                footprint_m: (2.0 * world.scenario().fov.half_width_m(eye.z)) as f32,
                visible: false,
                scenario: world.scenario().name.clone(),
            };
            // From a drawn pose the world scored nothing: the target is in
            // view when it shows whole enough.
            f.visible =
                visible.unwrap_or_else(|| f.frame.cars.iter().any(|c| c.target && f.findable(c)));
            out.push(f);
        }
    }
    out
}

/// A frame as the network takes it: resampled, with one label a cell.
#[derive(Clone, Debug)]
pub struct Sample {
    /// The network's input, `side x side` int8 (`level - 128`).
    pub input: Vec<i8>,
    /// Its side.
    pub side: usize,
    /// One label a heat-map cell: 0 no car, 1 a car's centre, 2 left out.
    pub labels: Vec<u8>,
}

/// The heat map's side for an input of `side` through `layers`.
pub fn cells_of(layers: &[FloatConv], side: usize) -> usize {
    layers.iter().fold(side, |s, l| l.out_side(s))
}

/// A heat-map cell's side, input pixels.
pub fn cell_px_of(layers: &[FloatConv]) -> usize {
    layers.iter().map(|l| l.stride).product()
}

/// `f` resampled for `net`, labelled.
pub fn sample(net: &FloatDetector, f: &LabelledFrame) -> Sample {
    let side = f.frame.side;
    let m = detector::input_side(side, f.footprint_m, net.gsd_m, net.max_side);
    let mut input = vec![0i8; m * m];
    detector::resample(&f.frame.pixels, side, m, &mut input);
    let cells = cells_of(&net.layers, m);
    let cell_px = cell_px_of(&net.layers);
    let mut labels = vec![0u8; cells * cells];
    let scale = m as f64 / side as f64;
    let cell = |v: f64| detector::cell_of(((v + 0.5) * scale) as f32, cell_px, cells);
    let mut centres = Vec::new();
    for car in &f.frame.cars {
        let (r, c) = (cell(car.centroid[0]), cell(car.centroid[1]));
        for dr in -1..=1isize {
            for dc in -1..=1isize {
                let (rr, cc) = (r as isize + dr, c as isize + dc);
                if rr >= 0 && cc >= 0 && (rr as usize) < cells && (cc as usize) < cells {
                    labels[rr as usize * cells + cc as usize] = IGNORE;
                }
            }
        }
        if f.findable(car) {
            centres.push(r * cells + c);
        }
    }
    for i in centres {
        labels[i] = 1;
    }
    Sample {
        input,
        side: m,
        labels,
    }
}

/// Settings of one detector training run.
#[derive(Clone, Copy, Debug)]
pub struct TrainSettings {
    /// Gradient steps.
    pub steps: usize,
    /// Frames a step.
    pub batch: usize,
    /// Adam's learning rate.
    pub lr: f32,
    /// Weight of a car cell in the loss against a background cell's 1.
    pub pos_weight: f32,
    /// Seeds the weights and the batches.
    pub seed: u64,
}

/// A layer's forward values kept for the backward pass.
struct Cache {
    /// The gathered windows, `rows x patch`.
    cols: Vec<f32>,
    /// The output side.
    out_side: usize,
    /// The output, after the ReLU.
    y: Vec<f32>,
}

fn tensor(v: &[f32], rows: usize, cols: usize) -> Tensor {
    Tensor::from_slice(v, (rows, cols), &Device::Cpu).expect("shape matches data")
}

fn to_vec(t: candle_core::Result<Tensor>) -> Vec<f32> {
    t.and_then(|t| t.flatten_all())
        .and_then(|t| t.to_vec1())
        .expect("matmul of matching shapes")
}

/// Every tap of `l`'s windows over a batch of `side`-pixel inputs with
/// `os`-pixel outputs that falls inside the input (padding taps are
/// zeros, so both passes skip them): `f(at_in_cols, at_in_input)`, each
/// the start of `in_ch` values.
fn for_each_tap(
    l: &FloatConv,
    batch: usize,
    side: usize,
    os: usize,
    mut f: impl FnMut(usize, usize),
) {
    let (k, s, pad, ch) = (l.kernel, l.stride, l.kernel / 2, l.in_ch);
    let plen = k * k * ch;
    let inside = |o: usize, t: usize| (o * s + t).checked_sub(pad).filter(|&v| v < side);
    for b in 0..batch {
        for oy in 0..os {
            for ox in 0..os {
                let row = ((b * os + oy) * os + ox) * plen;
                for ky in 0..k {
                    let Some(iy) = inside(oy, ky) else { continue };
                    for kx in 0..k {
                        let Some(ix) = inside(ox, kx) else { continue };
                        f(row + (ky * k + kx) * ch, ((b * side + iy) * side + ix) * ch);
                    }
                }
            }
        }
    }
}

/// The windows of every output pixel of `l` over a batch of `x`.
fn im2col(l: &FloatConv, x: &[f32], batch: usize, side: usize) -> (Vec<f32>, usize) {
    let (os, ch) = (l.out_side(side), l.in_ch);
    let mut cols = vec![0f32; batch * os * os * l.kernel * l.kernel * ch];
    for_each_tap(l, batch, side, os, |col, px| {
        cols[col..col + ch].copy_from_slice(&x[px..px + ch]);
    });
    (cols, os)
}

/// The gradient of the input from that of its windows.
fn col2im(l: &FloatConv, dcols: &[f32], batch: usize, side: usize, os: usize) -> Vec<f32> {
    let ch = l.in_ch;
    let mut dx = vec![0f32; batch * side * side * ch];
    for_each_tap(l, batch, side, os, |col, px| {
        for (d, g) in dx[px..px + ch].iter_mut().zip(&dcols[col..col + ch]) {
            *d += g;
        }
    });
    dx
}

/// `W` of `l` as a `patch x out` matrix (the blob keeps `out x patch`).
fn weight_matrix(l: &FloatConv) -> Vec<f32> {
    let plen = l.kernel * l.kernel * l.in_ch;
    let mut w = vec![0f32; plen * l.out_ch];
    for o in 0..l.out_ch {
        for p in 0..plen {
            w[p * l.out_ch + o] = l.weights[o * plen + p];
        }
    }
    w
}

/// The float network's logits on a batch of real inputs, with what the
/// backward pass needs.
fn forward(net: &FloatDetector, x: &[f32], batch: usize, side: usize) -> Vec<Cache> {
    let mut caches: Vec<Cache> = Vec::with_capacity(net.layers.len());
    let mut s = side;
    for (i, l) in net.layers.iter().enumerate() {
        let input = if i == 0 { x } else { &caches[i - 1].y };
        let (cols, os) = im2col(l, input, batch, s);
        let rows = batch * os * os;
        let plen = l.kernel * l.kernel * l.in_ch;
        let w = tensor(&weight_matrix(l), plen, l.out_ch);
        let mut y = to_vec(tensor(&cols, rows, plen).matmul(&w));
        for (v, b) in y.iter_mut().zip(l.bias.iter().cycle()) {
            *v += b;
            if l.relu {
                *v = v.max(0.0);
            }
        }
        caches.push(Cache {
            cols,
            out_side: os,
            y,
        });
        s = os;
    }
    caches
}

/// The loss and its gradient of the logits: logistic per cell, car cells
/// weighted by `pos_weight`, left-out cells skipped, averaged over the
/// cells counted.
fn loss(logits: &[f32], labels: &[u8], pos_weight: f32) -> (f64, Vec<f32>) {
    let counted = labels.iter().filter(|&&l| l != IGNORE).count().max(1) as f32;
    let mut total = 0f64;
    let grad = logits
        .iter()
        .zip(labels)
        .map(|(&z, &y)| {
            if y == IGNORE {
                return 0.0;
            }
            let p = 1.0 / (1.0 + (-z).exp());
            let (w, t) = if y == 1 {
                (pos_weight, 1.0)
            } else {
                (1.0, 0.0)
            };
            // log(1 + e^-|z|) + max(z, 0) - t z, stable for large |z|.
            let l = (1.0 + (-z.abs()).exp()).ln() + z.max(0.0) - t * z;
            total += f64::from(w * l / counted);
            w * (p - t) / counted
        })
        .collect();
    (total, grad)
}

/// Gradients of every layer's weights (as `out x patch`) and biases.
fn backward(
    net: &FloatDetector,
    batch: usize,
    caches: &[Cache],
    dlogits: Vec<f32>,
) -> Vec<(Vec<f32>, Vec<f32>)> {
    let n = net.layers.len();
    let mut grads = vec![(Vec::new(), Vec::new()); n];
    let mut dy = dlogits;
    for i in (0..n).rev() {
        let l = &net.layers[i];
        let c = &caches[i];
        if l.relu {
            for (d, &y) in dy.iter_mut().zip(&c.y) {
                if y <= 0.0 {
                    *d = 0.0;
                }
            }
        }
        let rows = batch * c.out_side * c.out_side;
        let plen = l.kernel * l.kernel * l.in_ch;
        let mut db = vec![0f32; l.out_ch];
        for (j, d) in dy.iter().enumerate() {
            db[j % l.out_ch] += d;
        }
        // dW (patch x out) = cols^T dY.
        let dw_t = to_vec(
            tensor(&c.cols, rows, plen)
                .t()
                .and_then(|t| t.matmul(&tensor(&dy, rows, l.out_ch))),
        );
        let mut dw = vec![0f32; l.out_ch * plen];
        for p in 0..plen {
            for o in 0..l.out_ch {
                dw[o * plen + p] = dw_t[p * l.out_ch + o];
            }
        }
        grads[i] = (dw, db);
        if i > 0 {
            // dCols (rows x patch) = dY W^T, with W^T the blob's `out x patch`.
            let dcols =
                to_vec(tensor(&dy, rows, l.out_ch).matmul(&tensor(&l.weights, l.out_ch, plen)));
            dy = col2im(l, &dcols, batch, caches[i - 1].out_side, c.out_side);
        }
    }
    grads
}

/// Adam's moments, one pair per weight and bias array.
struct Adam {
    m: Vec<(Vec<f32>, Vec<f32>)>,
    v: Vec<(Vec<f32>, Vec<f32>)>,
    t: i32,
}

impl Adam {
    fn new(net: &FloatDetector) -> Adam {
        let zeros = || {
            net.layers
                .iter()
                .map(|l| (vec![0f32; l.weights.len()], vec![0f32; l.bias.len()]))
                .collect::<Vec<_>>()
        };
        Adam {
            m: zeros(),
            v: zeros(),
            t: 0,
        }
    }

    fn step(&mut self, net: &mut FloatDetector, grads: &[(Vec<f32>, Vec<f32>)], lr: f32) {
        const B1: f32 = 0.9;
        const B2: f32 = 0.999;
        self.t += 1;
        let (bc1, bc2) = (1.0 - B1.powi(self.t), 1.0 - B2.powi(self.t));
        let step = lr * bc2.sqrt() / bc1;
        let update = |p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]| {
            for (((p, g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
                *m = B1 * *m + (1.0 - B1) * g;
                *v = B2 * *v + (1.0 - B2) * g * g;
                *p -= step * *m / (v.sqrt() + 1e-8);
            }
        };
        for (k, l) in net.layers.iter_mut().enumerate() {
            let (gw, gb) = &grads[k];
            let (mw, mb) = &mut self.m[k];
            let (vw, vb) = &mut self.v[k];
            update(&mut l.weights, gw, mw, vw);
            update(&mut l.bias, gb, mb, vb);
        }
    }
}

/// What training printed along the way: the mean loss of each tenth.
#[derive(Clone, Debug, Default)]
pub struct TrainLog {
    /// `(step, mean loss over the steps since the last row)`.
    pub loss: Vec<(usize, f64)>,
}

/// Trains `net` on `samples` (grouped by input side: a batch holds frames
/// of one side).
pub fn train(net: &mut FloatDetector, samples: &[Sample], settings: &TrainSettings) -> TrainLog {
    let mut by_side: std::collections::BTreeMap<usize, Vec<usize>> = Default::default();
    for (i, s) in samples.iter().enumerate() {
        by_side.entry(s.side).or_default().push(i);
    }
    let mut rng = Rng::new(derive_seed(settings.seed, 0xBA7C));
    let mut adam = Adam::new(net);
    let mut log = TrainLog::default();
    let (mut sum, mut count) = (0f64, 0usize);
    let report_every = (settings.steps / 10).max(1);
    for step in 0..settings.steps {
        let first = &samples[rng.below(samples.len() as u64) as usize];
        let group = &by_side[&first.side];
        let side = first.side;
        let batch = settings.batch.max(1);
        let mut x = Vec::with_capacity(batch * side * side);
        let mut labels = Vec::new();
        for _ in 0..batch {
            let s = &samples[group[rng.below(group.len() as u64) as usize]];
            x.extend(FloatDetector::real_input(&s.input));
            labels.extend_from_slice(&s.labels);
        }
        let caches = forward(net, &x, batch, side);
        let logits = &caches.last().expect("a detector has layers").y;
        let (l, dlogits) = loss(logits, &labels, settings.pos_weight);
        let grads = backward(net, batch, &caches, dlogits);
        // The rate falls linearly to a tenth over the run.
        let decay = 1.0 - 0.9 * step as f32 / settings.steps as f32;
        adam.step(net, &grads, settings.lr * decay);
        sum += l;
        count += 1;
        if (step + 1) % report_every == 0 {
            log.loss.push((step + 1, sum / count as f64));
            tracing::info!(
                step = step + 1,
                loss = sum / count as f64,
                "detector training"
            );
            (sum, count) = (0.0, 0);
        }
    }
    log
}

/// A new FOMO-shaped float detector, its head's bias set so that a cell
/// starts at about 2 % car (a prior, as for focal-loss detectors).
pub fn new_detector(gsd_m: f32, max_side: usize, seed: u64) -> FloatDetector {
    let mut net =
        FloatDetector::random(&runtime::host::detector::FOMO_LAYERS, gsd_m, max_side, seed);
    if let Some(head) = net.layers.last_mut() {
        head.bias.fill(-4.0);
    }
    net
}

/// How one detection run went, by whether the target was in view.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct DetectorScore {
    /// Frames judged.
    pub frames: usize,
    /// Of those, frames the world scored the target visible in.
    pub frames_in_view: usize,
    /// Of those, frames where a detection found the target.
    pub target_found: usize,
    /// Frames in view where the target shows at least [`MIN_CAR_SHARE`]
    /// of itself (not cut by the frame's edge or a roof).
    pub in_view_whole: usize,
    /// Of those, frames where a detection found the target.
    pub whole_found: usize,
    /// Detections in all frames.
    pub detections: usize,
    /// Detections on a car (the target or traffic).
    pub on_a_car: usize,
    /// Detections on traffic.
    pub on_traffic: usize,
    /// Detections on no car, in frames where the target was not in view.
    pub false_alarms_out_of_view: usize,
    /// Detections on no car, in all frames.
    pub false_alarms: usize,
}

impl std::ops::AddAssign for DetectorScore {
    /// The counts of two sets of frames together.
    fn add_assign(&mut self, o: DetectorScore) {
        self.frames += o.frames;
        self.frames_in_view += o.frames_in_view;
        self.target_found += o.target_found;
        self.in_view_whole += o.in_view_whole;
        self.whole_found += o.whole_found;
        self.detections += o.detections;
        self.on_a_car += o.on_a_car;
        self.on_traffic += o.on_traffic;
        self.false_alarms_out_of_view += o.false_alarms_out_of_view;
        self.false_alarms += o.false_alarms;
    }
}

impl DetectorScore {
    /// Frames in view with the target found, over frames in view.
    pub fn recall(&self) -> f64 {
        self.target_found as f64 / self.frames_in_view.max(1) as f64
    }

    /// Recall over the frames in view where the target shows whole
    /// enough ([`DetectorScore::in_view_whole`]).
    pub fn recall_whole(&self) -> f64 {
        self.whole_found as f64 / self.in_view_whole.max(1) as f64
    }

    /// Detections on a car over all detections (1 with none).
    pub fn precision(&self) -> f64 {
        if self.detections == 0 {
            1.0
        } else {
            self.on_a_car as f64 / self.detections as f64
        }
    }

    /// False alarms a frame where the target was not in view.
    pub fn false_alarms_per_frame(&self) -> f64 {
        self.false_alarms_out_of_view as f64 / (self.frames - self.frames_in_view).max(1) as f64
    }
}

/// Adds one frame's detections to `score`: each detection, strongest
/// first, takes the nearest car not yet taken within one heat-map cell of
/// it (on a car cut below [`MIN_CAR_SHARE`] too); one that takes none is a
/// false alarm.
pub fn judge(f: &LabelledFrame, found: &Detections, cell_frame_px: f32, score: &mut DetectorScore) {
    score.frames += 1;
    score.frames_in_view += usize::from(f.visible);
    let mut taken = vec![false; f.frame.cars.len()];
    let mut target = false;
    for d in found {
        score.detections += 1;
        let nearest = f
            .frame
            .cars
            .iter()
            .enumerate()
            .filter(|(i, _)| !taken[*i])
            .map(|(i, car)| {
                let dr = car.centroid[0] as f32 + 0.5 - d.row_px;
                let dc = car.centroid[1] as f32 + 0.5 - d.col_px;
                (i, (dr * dr + dc * dc).sqrt())
            })
            .filter(|&(_, dist)| dist <= cell_frame_px)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match nearest {
            Some((i, _)) => {
                taken[i] = true;
                score.on_a_car += 1;
                if f.frame.cars[i].target {
                    target = true;
                } else {
                    score.on_traffic += 1;
                }
            }
            None => {
                score.false_alarms += 1;
                score.false_alarms_out_of_view += usize::from(!f.visible);
            }
        }
    }
    score.target_found += usize::from(target && f.visible);
    let whole = f.visible && f.frame.cars.iter().any(|c| c.target && f.findable(c));
    score.in_view_whole += usize::from(whole);
    score.whole_found += usize::from(whole && target);
}

/// One heat-map cell of `cell_px` network pixels in a frame of
/// `frame_side` pixels whose network input is `input_side` a side: the
/// radius within which a detection takes a car.
pub fn cell_frame_px(cell_px: usize, frame_side: usize, input_side: usize) -> f32 {
    (cell_px * frame_side) as f32 / input_side.max(1) as f32
}

/// `det` on each frame, each judged alone (sum them for a set).
pub fn score_each(
    det: &Detector<'_>,
    frames: &[LabelledFrame],
) -> anyhow::Result<Vec<DetectorScore>> {
    let mut scratch = vec![0i8; det.scratch_len()];
    let mut found = Detections::new();
    frames
        .iter()
        .map(|f| {
            let side = f.frame.side;
            det.detect(
                &f.frame.pixels,
                side,
                f.footprint_m,
                &mut scratch,
                &mut found,
            )?;
            let m = detector::input_side(side, f.footprint_m, det.gsd_m(), det.max_side());
            let mut s = DetectorScore::default();
            judge(f, &found, cell_frame_px(det.cell_px(), side, m), &mut s);
            Ok(s)
        })
        .collect()
}

/// `det` on every frame, judged.
pub fn score(det: &Detector<'_>, frames: &[LabelledFrame]) -> anyhow::Result<DetectorScore> {
    let mut total = DetectorScore::default();
    for s in score_each(det, frames)? {
        total += s;
    }
    Ok(total)
}

/// A heat map with its side and the network input's side.
pub type HeatMap = (Vec<i8>, usize, usize);

/// `det`'s heat maps of `frames`.
pub fn heat_maps(det: &Detector<'_>, frames: &[LabelledFrame]) -> anyhow::Result<Vec<HeatMap>> {
    let mut scratch = vec![0i8; det.scratch_len()];
    let mut maps = Vec::with_capacity(frames.len());
    for f in frames {
        let (heat, cells, m) =
            det.heat_map(&f.frame.pixels, f.frame.side, f.footprint_m, &mut scratch)?;
        maps.push((heat.to_vec(), cells, m));
    }
    Ok(maps)
}

/// The float network's heat maps of `frames`, its logits put on the int8
/// head's grid: what the int8 detector would give if only its head were
/// quantised (the quantisation's cost, measured).
pub fn float_heat_maps(
    net: &FloatDetector,
    head: QuantParams,
    frames: &[LabelledFrame],
) -> Vec<HeatMap> {
    frames
        .iter()
        .map(|f| {
            let s = sample(net, f);
            let x = FloatDetector::real_input(&s.input);
            let acts = net.activations(&x, s.side);
            let (logits, cells) = acts.last().cloned().unwrap_or_default();
            let q = logits
                .iter()
                .map(|&z| runtime::host::reference::quantize(z, head.scale, head.zero_point))
                .collect();
            (q, cells, s.side)
        })
        .collect()
}

/// The lowest threshold level whose precision on `frames` (with their
/// heat maps `maps`, each found again for each level) reaches
/// [`TARGET_PRECISION`], with its score.
pub fn choose_threshold(
    cell_px: usize,
    frames: &[LabelledFrame],
    maps: &[HeatMap],
) -> anyhow::Result<(i8, DetectorScore)> {
    let mut found = Detections::new();
    let mut best: Option<(i8, DetectorScore)> = None;
    for level in (-100i8..=120).rev().step_by(2) {
        let mut s = DetectorScore::default();
        for (f, (heat, cells, m)) in frames.iter().zip(maps) {
            let geometry = Geometry {
                cell_px,
                input_side: *m,
                frame_side: f.frame.side,
                footprint_m: f.footprint_m,
            };
            find_peaks(heat, *cells, level, &geometry, &mut found);
            judge(f, &found, cell_frame_px(cell_px, f.frame.side, *m), &mut s);
        }
        if s.precision() >= TARGET_PRECISION {
            best = Some((level, s));
        } else if best.is_some() {
            break;
        }
    }
    best.ok_or_else(|| {
        anyhow::anyhow!(
            "no threshold reaches a precision of {TARGET_PRECISION} on the validation frames"
        )
    })
}

/// What [`export`] measured on the validation frames.
#[derive(Clone, Copy, Debug)]
pub struct Exported {
    /// The int8 threshold it chose.
    pub threshold: i8,
    /// The int8 detector's score there.
    pub score: DetectorScore,
    /// The float network's score, its own threshold chosen the same way.
    pub float_score: DetectorScore,
}

/// `net` quantised over `calibration`, at the threshold `choose_threshold`
/// picks on `validation`: the blob's bytes, its threshold and its
/// validation score.
pub fn export(
    net: &FloatDetector,
    calibration: &[Sample],
    validation: &[LabelledFrame],
    metadata: DetectorMetadata<'_>,
) -> anyhow::Result<(Vec<u8>, Exported)> {
    let cal: Vec<(Vec<i8>, usize)> = calibration
        .iter()
        .map(|s| (s.input.clone(), s.side))
        .collect();
    let mut q: QuantDetector = quantize_detector(net, &cal, 0.0);
    let bytes = q.to_blob(metadata);
    let det = Detector::load(&bytes)
        .map_err(|e| anyhow::anyhow!("the quantised detector does not load: {e}"))?;
    let (threshold, score) =
        choose_threshold(det.cell_px(), validation, &heat_maps(&det, validation)?)?;
    let head = q.layers.last().map(|l| l.output).unwrap_or(QuantParams {
        scale: 1.0,
        zero_point: 0,
    });
    let float_maps = float_heat_maps(net, head, validation);
    let (_, float_score) = choose_threshold(det.cell_px(), validation, &float_maps)?;
    q.threshold = threshold;
    Ok((
        q.to_blob(metadata),
        Exported {
            threshold,
            score,
            float_score,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The hand-written backward pass against finite differences, on a
    /// small detector and a small batch.
    #[test]
    fn backward_matches_finite_differences() {
        let shape = [(1, 3, 3, 2, true), (3, 4, 3, 1, true), (4, 1, 1, 2, false)];
        let mut net = FloatDetector::random(&shape, 0.5, 16, 3);
        for l in &mut net.layers {
            l.bias
                .iter_mut()
                .enumerate()
                .for_each(|(i, b)| *b = 0.1 * i as f32);
        }
        let (batch, side) = (2, 9);
        let mut rng = Rng::new(5);
        let x: Vec<f32> = (0..batch * side * side)
            .map(|_| rng.range_f64(0.0, 1.0) as f32)
            .collect();
        let cells = cells_of(&net.layers, side);
        let labels: Vec<u8> = (0..batch * cells * cells)
            .map(|i| [0, 1, 2][i % 3])
            .collect();
        let caches = forward(&net, &x, batch, side);
        let (_, d) = loss(&caches.last().unwrap().y, &labels, 3.0);
        let grads = backward(&net, batch, &caches, d);
        let value = |net: &FloatDetector| {
            let c = forward(net, &x, batch, side);
            loss(&c.last().unwrap().y, &labels, 3.0).0
        };
        for (layer, (dw, _)) in grads.iter().enumerate() {
            for idx in [0, dw.len() / 2] {
                let h = 1e-3;
                let mut plus = net.clone();
                plus.layers[layer].weights[idx] += h;
                let mut minus = net.clone();
                minus.layers[layer].weights[idx] -= h;
                let numeric = (value(&plus) - value(&minus)) / (2.0 * f64::from(h));
                let analytic = f64::from(dw[idx]);
                assert!(
                    (numeric - analytic).abs() <= 2e-3 + 0.05 * numeric.abs(),
                    "layer {layer} weight {idx}: numeric {numeric}, analytic {analytic}"
                );
            }
        }
    }

    /// The float network's heat map equals the runtime's reference float
    /// forward pass (one definition of the layers' geometry).
    #[test]
    fn im2col_forward_is_the_host_forward() {
        let net = FloatDetector::random(&runtime::host::detector::FOMO_LAYERS, 0.5, 32, 9);
        let side = 21;
        let mut rng = Rng::new(1);
        let x: Vec<f32> = (0..side * side)
            .map(|_| rng.range_f64(0.0, 1.0) as f32)
            .collect();
        let ours = forward(&net, &x, 1, side);
        let host = net.activations(&x, side);
        for (a, (b, _)) in ours.iter().zip(&host) {
            for (u, v) in a.y.iter().zip(b) {
                assert!((u - v).abs() < 1e-4, "{u} vs {v}");
            }
        }
    }

    /// Training frames of one episode each wear a look of their own; the
    /// frames a flight (or `bench detector`) takes share the episode's.
    #[test]
    fn training_frames_draw_a_look_each_and_flights_keep_the_episode_s() {
        let scenario = Scenario::load("paper-n3").unwrap();
        let options = FrameOptions {
            every: 1,
            traffic: (0, 0),
            random_share: 0.0,
            eval_stream: false,
            drawn_poses: false,
            look_per_frame: false,
        };
        // How much the frames' median level (the road's or the ground's,
        // mostly) typically changes from one frame to the next.
        let change = |options: &FrameOptions| {
            let frames = collect_frames(std::slice::from_ref(&scenario), 40, 3, options);
            assert_eq!(frames.len(), 40);
            let medians: Vec<i32> = frames
                .iter()
                .map(|f| {
                    let mut levels = f.frame.pixels.clone();
                    levels.sort_unstable();
                    i32::from(levels[levels.len() / 2])
                })
                .collect();
            let mut steps: Vec<i32> = medians.windows(2).map(|w| (w[1] - w[0]).abs()).collect();
            steps.sort_unstable();
            steps[steps.len() / 2]
        };
        let episode = change(&options);
        let each = change(&FrameOptions {
            look_per_frame: true,
            ..options
        });
        assert!(episode <= 2 && each >= 8, "{each} vs {episode}");
    }
}
