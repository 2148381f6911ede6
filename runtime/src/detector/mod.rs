//! The car detector: a FOMO-style int8 network over the camera's frame.
//!
//! Edge Impulse's FOMO finds objects as centroids on a coarse heat map: a
//! small fully convolutional network gives each cell of the picture (here
//! 8 x 8 pixels) one logit, "a car's centre is in this cell". Here:
//!
//! 1. [`input_side`]: the frame is resampled (box averages, integers only)
//!    to the blob's ground sampling distance `gsd_m` where the camera
//!    allows it, so a car is about the same size in pixels from 5 m as
//!    from 40 m; above the altitude where the camera's own pixels are
//!    coarser than `gsd_m`, the frame is used as it is.
//! 2. [`conv::Conv::run`], layer by layer: int8 convolutions in the
//!    TFLM / CMSIS-NN scheme, ping-ponging between two halves of a scratch
//!    buffer the caller provides ([`Detector::scratch_len`] bytes, which
//!    the blob declares and the loader checks), so nothing is allocated.
//! 3. The heat map's peaks: a cell at or above the blob's threshold and
//!    the largest of its 3 x 3 neighbourhood is a car, placed at the
//!    weighted centre of the neighbourhood's cells above the threshold.
//!
//! [`Detection`] gives each car in the frame's pixels and as a ground
//! offset from the point below the camera (the altitude is known, so the
//! footprint's side is too). The detector finds cars, every car alike:
//! which one is the target is the tracker's question, not the detector's.
//!
//! [`Detector::load`] checks a blob completely first (framing, CRC,
//! shapes, scales, requantisation, the declared scratch), so a loaded
//! detector cannot index out of bounds; neither loading nor detecting
//! panics, whatever the bytes.

pub mod conv;
pub mod error;
pub mod format;

use crate::format::{Activation, LayerKind, CRC32, CRC_LEN};
use crate::limits::{
    DETECTOR_SIDE_RANGE, MAX_CELL_PX, MAX_CONV_CHANNELS, MAX_CONV_LAYERS, MAX_DETECTIONS,
};
use crate::quant::requant_params_valid;
pub use conv::Conv;
pub use error::{DetectError, DetectorLoadError};
use format::{
    ConvLayers, DetectorBody, DetectorHeader, DetectorMetadata, DETECTOR_FORMAT_VERSION,
    DETECTOR_MAGIC, INPUT_ZERO_POINT,
};

use crate::error::LayerField;

/// One car the detector found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Detection {
    /// Its centre in the frame, pixels from the northern edge (continuous:
    /// pixel `r` spans `r..r + 1`).
    pub row_px: f32,
    /// Its centre in the frame, pixels from the western edge.
    pub col_px: f32,
    /// Its centre on the ground east of the point below the camera, metres.
    pub east_m: f32,
    /// Its centre on the ground north of the point below the camera, metres.
    pub north_m: f32,
    /// The head's int8 level at the peak cell: higher is surer.
    pub level: i8,
}

/// What one frame's detection found, strongest first.
pub type Detections = heapless::Vec<Detection, MAX_DETECTIONS>;

/// A validated detector, borrowing its weights from the blob's bytes.
#[derive(Clone, Debug, PartialEq)]
pub struct Detector<'a> {
    layers: heapless::Vec<Conv<'a>, MAX_CONV_LAYERS>,
    max_side: usize,
    gsd_m: f32,
    threshold: i8,
    /// Bytes of the first half of the scratch (the input and every other
    /// layer's output); the rest is the second half.
    half_a: usize,
    scratch_len: usize,
    cell_px: usize,
    metadata: DetectorMetadata<'a>,
}

/// The side the network runs on for a `frame_side` frame whose footprint
/// is `footprint_m` on a side: the footprint at `gsd_m` a pixel, rounded,
/// within [`DETECTOR_SIDE_RANGE`], the frame's own side and `max_side`.
/// The trainer resamples its frames with the same rule.
pub fn input_side(frame_side: usize, footprint_m: f32, gsd_m: f32, max_side: usize) -> usize {
    let wanted = libm::roundf(footprint_m / gsd_m);
    let cap = frame_side.min(max_side).min(*DETECTOR_SIDE_RANGE.end());
    // A NaN compares false and falls to the floor; `as` saturates.
    let wanted = if wanted >= 0.0 { wanted as usize } else { 0 };
    wanted.max(*DETECTOR_SIDE_RANGE.start()).min(cap)
}

/// Resamples a `side x side` frame to `m x m` int8 input values
/// (`level - 128`): each output pixel the rounded mean of the frame pixels
/// whose indices fall in its share (`i * side / m` up to `(i + 1) * side / m`),
/// integers only, the same on every target. `m` must be at most `side`;
/// short buffers leave the rest unwritten.
pub fn resample(frame: &[u8], side: usize, m: usize, out: &mut [i8]) {
    if m == 0 || m > side {
        return;
    }
    for (i, row) in out.chunks_exact_mut(m).take(m).enumerate() {
        let (r0, r1) = (i * side / m, (i + 1) * side / m);
        for (j, dst) in row.iter_mut().enumerate() {
            let (c0, c1) = (j * side / m, (j + 1) * side / m);
            let mut sum = 0u32;
            for r in r0..r1 {
                let px = frame.get(r * side + c0..r * side + c1).unwrap_or(&[]);
                sum += px.iter().map(|&p| u32::from(p)).sum::<u32>();
            }
            let n = ((r1 - r0) * (c1 - c0)).max(1) as u32;
            let mean = (sum + n / 2) / n;
            // A mean of bytes is at most 255.
            *dst = (mean.min(255) as i32 + i32::from(INPUT_ZERO_POINT)) as i8;
        }
    }
}

/// The heat-map cell whose centre is nearest a point `u` pixels (continuous)
/// into an input of `cells` cells of `cell_px`: cell `i` is centred at
/// input pixel `cell_px * i` (the windows of "same"-padded strided layers
/// are centred there), continuous `cell_px * i + 0.5`. The trainer labels
/// with it, the detector places with its inverse.
pub fn cell_of(u: f32, cell_px: usize, cells: usize) -> usize {
    let i = libm::roundf((u - 0.5) / cell_px as f32);
    let i = if i >= 0.0 { i as usize } else { 0 };
    i.min(cells.saturating_sub(1))
}

fn postcard_error(err: postcard::Error, len: usize) -> DetectorLoadError {
    match err {
        postcard::Error::DeserializeUnexpectedEnd => DetectorLoadError::Truncated { len },
        _ => DetectorLoadError::Malformed,
    }
}

fn scale_ok(s: f32) -> bool {
    s.is_finite() && s > 0.0
}

fn check_len(
    layer: usize,
    field: LayerField,
    found: usize,
    expected: usize,
) -> Result<(), DetectorLoadError> {
    if found == expected {
        Ok(())
    } else {
        Err(DetectorLoadError::BufferLength {
            layer,
            field,
            expected,
            found,
        })
    }
}

/// The two halves of the scratch an input of side `m` needs: the input
/// and the odd layers' outputs in the first, the even layers' in the
/// second (layer 0 writes the second half).
fn halves(layers: &[Conv<'_>], m: usize) -> (usize, usize) {
    let (mut a, mut b) = (m * m, 0);
    let mut side = m;
    for (i, l) in layers.iter().enumerate() {
        side = l.out_side(side);
        let size = side * side * l.out_ch;
        if i % 2 == 0 {
            b = b.max(size);
        } else {
            a = a.max(size);
        }
    }
    (a, b)
}

/// The bytes of scratch a detector with `layers` needs at its largest
/// input side: what a blob must declare.
pub fn scratch_needed(layers: &[Conv<'_>], max_side: usize) -> usize {
    let (a, b) = halves(layers, max_side);
    a + b
}

impl<'a> Detector<'a> {
    /// Loads and validates a detector blob completely (see the module docs).
    pub fn load(bytes: &'a [u8]) -> Result<Detector<'a>, DetectorLoadError> {
        let len = bytes.len();
        let prefix = &bytes[..len.min(DETECTOR_MAGIC.len())];
        if prefix != &DETECTOR_MAGIC[..prefix.len()] {
            let mut found = [0u8; 4];
            found[..prefix.len()].copy_from_slice(prefix);
            return Err(DetectorLoadError::BadMagic { found });
        }
        let (header, _) = postcard::take_from_bytes::<DetectorHeader>(bytes)
            .map_err(|e| postcard_error(e, len))?;
        if header.version != DETECTOR_FORMAT_VERSION {
            return Err(DetectorLoadError::UnsupportedVersion {
                found: header.version,
                supported: DETECTOR_FORMAT_VERSION,
            });
        }
        let (body, rest) = postcard::take_from_bytes::<DetectorBody<'a, ConvLayers<'a>>>(bytes)
            .map_err(|e| postcard_error(e, len))?;
        let body_len = len - rest.len();
        let Some((trailer, after)) = rest.split_first_chunk::<CRC_LEN>() else {
            return Err(DetectorLoadError::Truncated { len });
        };
        let (stored, computed) = (
            u32::from_le_bytes(*trailer),
            CRC32.checksum(&bytes[..body_len]),
        );
        if stored != computed {
            return Err(DetectorLoadError::BadCrc { stored, computed });
        }
        if !after.is_empty() {
            return Err(DetectorLoadError::TrailingBytes { count: after.len() });
        }
        Detector::validate(body)
    }

    fn validate(body: DetectorBody<'a, ConvLayers<'a>>) -> Result<Detector<'a>, DetectorLoadError> {
        let max_side = usize::from(body.max_side);
        if !DETECTOR_SIDE_RANGE.contains(&max_side) {
            return Err(DetectorLoadError::BadMaxSide {
                found: body.max_side,
            });
        }
        if !(scale_ok(body.gsd_m) && body.gsd_m < 100.0) {
            return Err(DetectorLoadError::BadGsd { found: body.gsd_m });
        }
        let m = &body.metadata;
        if m.scenario.len() > 255 || m.tool_version.len() > 255 {
            return Err(DetectorLoadError::BadMetadata);
        }
        let found = body.layers.found;
        if found == 0 {
            return Err(DetectorLoadError::NoLayers);
        }
        if found > MAX_CONV_LAYERS {
            return Err(DetectorLoadError::TooManyLayers {
                found,
                max: MAX_CONV_LAYERS,
            });
        }
        let mut layers = heapless::Vec::<Conv<'a>, MAX_CONV_LAYERS>::new();
        let (mut fed, mut zp_in, mut cell_px) = (1usize, INPUT_ZERO_POINT, 1usize);
        for (idx, l) in body.layers.kept.iter().enumerate() {
            let last = idx + 1 == found;
            if LayerKind::from_wire(l.kind) != Some(LayerKind::Conv2d) {
                return Err(DetectorLoadError::UnsupportedLayer {
                    layer: idx,
                    kind: l.kind,
                });
            }
            let activation = Activation::from_wire(l.activation).ok_or(
                DetectorLoadError::UnsupportedActivation {
                    layer: idx,
                    activation: l.activation,
                },
            )?;
            if last && activation != Activation::Identity {
                return Err(DetectorLoadError::FinalActivation {
                    activation: l.activation,
                });
            }
            if !matches!(l.kernel, 1 | 3) {
                return Err(DetectorLoadError::BadKernel {
                    layer: idx,
                    kernel: l.kernel,
                });
            }
            if !matches!(l.stride, 1 | 2) {
                return Err(DetectorLoadError::BadStride {
                    layer: idx,
                    stride: l.stride,
                });
            }
            let (in_ch, out_ch) = (usize::from(l.in_ch), usize::from(l.out_ch));
            if in_ch != fed {
                return Err(DetectorLoadError::ChannelMismatch {
                    layer: idx,
                    expected: fed,
                    found: in_ch,
                });
            }
            if out_ch == 0 || out_ch > MAX_CONV_CHANNELS {
                return Err(DetectorLoadError::BadChannels {
                    layer: idx,
                    found: out_ch,
                });
            }
            if last && out_ch != 1 {
                return Err(DetectorLoadError::HeadChannels { found: out_ch });
            }
            let k = usize::from(l.kernel);
            check_len(
                idx,
                LayerField::Weights,
                l.weights.len(),
                out_ch * k * k * in_ch,
            )?;
            check_len(
                idx,
                LayerField::WeightScales,
                l.weight_scales.len(),
                4 * out_ch,
            )?;
            check_len(idx, LayerField::Bias, l.bias.len(), 4 * out_ch)?;
            check_len(
                idx,
                LayerField::Multipliers,
                l.multipliers.len(),
                4 * out_ch,
            )?;
            check_len(idx, LayerField::Shifts, l.shifts.len(), out_ch)?;
            for (channel, s) in l.weight_scales.as_chunks::<4>().0.iter().enumerate() {
                if !scale_ok(f32::from_le_bytes(*s)) {
                    return Err(DetectorLoadError::BadWeightScale {
                        layer: idx,
                        channel,
                    });
                }
            }
            let pairs = l.multipliers.as_chunks::<4>().0.iter().zip(l.shifts);
            for (channel, (m, &s)) in pairs.enumerate() {
                if !requant_params_valid(i32::from_le_bytes(*m), i8::from_le_bytes([s])) {
                    return Err(DetectorLoadError::BadRequant {
                        layer: idx,
                        channel,
                    });
                }
            }
            if !scale_ok(l.output.scale) {
                return Err(DetectorLoadError::BadOutputScale { layer: idx });
            }
            cell_px *= usize::from(l.stride);
            if cell_px > MAX_CELL_PX {
                return Err(DetectorLoadError::CellTooLarge { cell_px });
            }
            let conv = Conv {
                in_ch,
                out_ch,
                kernel: k,
                stride: usize::from(l.stride),
                relu: activation == Activation::Relu,
                zp_in,
                zp_out: l.output.zero_point,
                weights: l.weights,
                bias: l.bias,
                multipliers: l.multipliers,
                shifts: l.shifts,
            };
            // Cannot fail: at most MAX_CONV_LAYERS were kept.
            let _ = layers.push(conv);
            fed = out_ch;
            zp_in = l.output.zero_point;
        }
        let (half_a, half_b) = halves(&layers, max_side);
        let needed = half_a + half_b;
        if usize::try_from(body.scratch_len).ok() != Some(needed) {
            return Err(DetectorLoadError::ScratchMismatch {
                declared: body.scratch_len,
                needed,
            });
        }
        Ok(Detector {
            layers,
            max_side,
            gsd_m: body.gsd_m,
            threshold: body.threshold,
            half_a,
            scratch_len: needed,
            cell_px,
            metadata: body.metadata,
        })
    }

    /// Bytes of scratch [`Detector::detect`] needs.
    pub fn scratch_len(&self) -> usize {
        self.scratch_len
    }

    /// The largest input side, pixels.
    pub fn max_side(&self) -> usize {
        self.max_side
    }

    /// The ground sampling distance it was trained at, metres a pixel.
    pub fn gsd_m(&self) -> f32 {
        self.gsd_m
    }

    /// The head level at and above which a cell is a car.
    pub fn threshold(&self) -> i8 {
        self.threshold
    }

    /// A heat-map cell's side, input pixels.
    pub fn cell_px(&self) -> usize {
        self.cell_px
    }

    /// The layers, input first.
    pub fn layers(&self) -> &[Conv<'a>] {
        &self.layers
    }

    /// Where it came from.
    pub fn metadata(&self) -> &DetectorMetadata<'a> {
        &self.metadata
    }

    /// Multiply-accumulates of one frame whose network input is `m` a side.
    pub fn macs(&self, m: usize) -> usize {
        let mut side = m;
        self.layers
            .iter()
            .map(|l| {
                side = l.out_side(side);
                side * side * l.out_ch * l.patch_len()
            })
            .sum()
    }

    /// Runs the network on a frame and leaves the heat map (one int8 logit
    /// a cell, row by row) at the front of the returned slice of `scratch`,
    /// with its side: the part of [`Detector::detect`] before the peaks.
    pub fn heat_map<'s>(
        &self,
        frame: &[u8],
        side: usize,
        footprint_m: f32,
        scratch: &'s mut [i8],
    ) -> Result<(&'s [i8], usize, usize), DetectError> {
        if !DETECTOR_SIDE_RANGE.contains(&side) || frame.len() != side * side {
            return Err(DetectError::BadFrame {
                side,
                len: frame.len(),
            });
        }
        if !(footprint_m.is_finite() && footprint_m > 0.0) {
            return Err(DetectError::BadFootprint);
        }
        let given = scratch.len();
        let Some(scratch) = scratch.get_mut(..self.scratch_len) else {
            return Err(DetectError::ScratchTooSmall {
                needed: self.scratch_len,
                given,
            });
        };
        let m = input_side(side, footprint_m, self.gsd_m, self.max_side);
        let (a, b) = scratch.split_at_mut(self.half_a.min(scratch.len()));
        resample(frame, side, m, a);
        let mut cur = m;
        for (i, l) in self.layers.iter().enumerate() {
            cur = if i % 2 == 0 {
                l.run(a, cur, b)
            } else {
                l.run(b, cur, a)
            };
        }
        let heat: &'s [i8] = if self.layers.len() % 2 == 1 { b } else { a };
        Ok((heat.get(..cur * cur).unwrap_or(&[]), cur, m))
    }

    /// The cars in a `side x side` frame (row 0 north) whose footprint is
    /// `footprint_m` a side, into `out` (cleared first), strongest first.
    pub fn detect(
        &self,
        frame: &[u8],
        side: usize,
        footprint_m: f32,
        scratch: &mut [i8],
        out: &mut Detections,
    ) -> Result<(), DetectError> {
        out.clear();
        let (heat, cells, m) = self.heat_map(frame, side, footprint_m, scratch)?;
        let geometry = Geometry {
            cell_px: self.cell_px,
            input_side: m,
            frame_side: side,
            footprint_m,
        };
        find_peaks(heat, cells, self.threshold, &geometry, out);
        Ok(())
    }
}

/// Where a heat map lies on its frame and on the ground.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Geometry {
    /// A cell's side, network input pixels.
    pub cell_px: usize,
    /// The network input's side, pixels.
    pub input_side: usize,
    /// The frame's side, pixels.
    pub frame_side: usize,
    /// The footprint's side, metres.
    pub footprint_m: f32,
}

/// The cars on a heat map (`cells x cells` int8 logits): each cell at or
/// above `threshold` that is the largest of its 3 x 3 neighbourhood (ties
/// go to the first in raster order), placed at the weighted centre of the
/// neighbourhood's cells above the threshold (weight `level - threshold +
/// 1`), into `out`, strongest first. [`Detector::detect`]'s last step,
/// public so a trainer can choose the threshold on heat maps it computed
/// once.
pub fn find_peaks(
    heat: &[i8],
    cells: usize,
    threshold: i8,
    geometry: &Geometry,
    out: &mut Detections,
) {
    out.clear();
    let at = |r: isize, c: isize| -> Option<i8> {
        let n = cells as isize;
        (r >= 0 && c >= 0 && r < n && c < n)
            .then(|| heat.get(r as usize * cells + c as usize).copied())
            .flatten()
    };
    let side = geometry.frame_side as f32;
    // Frame pixels per network pixel, and ground metres per frame pixel.
    let to_frame = side / geometry.input_side.max(1) as f32;
    let pitch_m = geometry.footprint_m / side;
    let cell = geometry.cell_px as f32;
    for r in 0..cells as isize {
        for c in 0..cells as isize {
            let Some(v) = at(r, c).filter(|&v| v >= threshold) else {
                continue;
            };
            let mut peak = true;
            let (mut w_sum, mut r_sum, mut c_sum) = (0f32, 0f32, 0f32);
            for dr in -1..=1isize {
                for dc in -1..=1isize {
                    let Some(u) = at(r + dr, c + dc) else {
                        continue;
                    };
                    let before = dr < 0 || (dr == 0 && dc < 0);
                    if u > v || (before && u == v) {
                        peak = false;
                    }
                    if u >= threshold {
                        let w = f32::from(i16::from(u) - i16::from(threshold) + 1);
                        w_sum += w;
                        r_sum += w * (r + dr) as f32;
                        c_sum += w * (c + dc) as f32;
                    }
                }
            }
            if !peak {
                continue;
            }
            let row_px = (cell * r_sum / w_sum + 0.5) * to_frame;
            let col_px = (cell * c_sum / w_sum + 0.5) * to_frame;
            let d = Detection {
                row_px,
                col_px,
                east_m: (col_px - side / 2.0) * pitch_m,
                north_m: (side / 2.0 - row_px) * pitch_m,
                level: v,
            };
            insert_strongest(out, d);
        }
    }
}

/// Which of `found` is the target: the detection nearest `expected` (the
/// target's predicted ground offset from the camera, metres east and
/// north) within `gate_m` of it, or with no prediction the strongest.
/// `None` when nothing is close enough: a car far from where the target
/// can be is another car. The gate is the caller's: how far the target
/// can have driven since it was last seen, and the prediction's error.
pub fn associate(found: &Detections, expected: Option<[f32; 2]>, gate_m: f32) -> Option<Detection> {
    let Some([east, north]) = expected else {
        return found.first().copied();
    };
    let dist2 = |d: &Detection| {
        (d.east_m - east) * (d.east_m - east) + (d.north_m - north) * (d.north_m - north)
    };
    found
        .iter()
        .filter(|d| dist2(d) <= gate_m * gate_m)
        .min_by(|a, b| dist2(a).total_cmp(&dist2(b)))
        .copied()
}

/// FNV-1a (32 bits) of `bytes`: the digest the golden detector vectors
/// (`runtime/tests/data/detector_vectors.txt`) keep of each heat map, so
/// that the host and the Cortex-M4F compare them in a line.
pub fn fnv1a(bytes: impl IntoIterator<Item = u8>) -> u32 {
    bytes.into_iter().fold(0x811c_9dc5u32, |h, b| {
        (h ^ u32::from(b)).wrapping_mul(0x0100_0193)
    })
}

/// Puts `d` into `out` by level, strongest first (ties keep the earlier),
/// dropping the weakest when full.
fn insert_strongest(out: &mut Detections, d: Detection) {
    let at = out
        .iter()
        .position(|o| o.level < d.level)
        .unwrap_or(out.len());
    if out.is_full() {
        if at >= out.len() {
            return;
        }
        out.pop();
    }
    // Cannot fail: there is room now.
    let _ = out.insert(at, d);
}
