//! The `.tfdqn` policy blob format, field by field.
//!
//! A blob is the postcard encoding of [`Body`] followed by the CRC-32
//! (ISO-HDLC, the `crc` crate's `CRC_32_ISO_HDLC`, as postcard's `use-crc`
//! feature writes it) of every byte before it, little-endian. postcard adds
//! no framing of its own, so the layout is exactly the fields below in order:
//! integers as varints (zigzag for signed ones wider than a byte), `i8` and
//! `u8` as one byte, `f32` as four little-endian bytes, byte slices and
//! strings as a varint length and the bytes, a sequence as a varint count and
//! its elements.
//!
//! Multi-byte arrays inside a layer (biases, multipliers, scales) are byte
//! slices of fixed-width little-endian values, so the loader can borrow them
//! straight from flash without copying or aligning them.
//!
//! Compatibility: [`FORMAT_VERSION`] changes whenever a field is added,
//! removed or reordered. Byte-valued enums ([`crate::ActionSet`],
//! [`LayerKind`], [`Activation`]) are stored by position: new variants are
//! appended. The golden blob in `runtime/tests/data/` pins the format.

use serde::{Deserialize, Serialize};

use crate::limits::{MAX_ENVELOPE_VEHICLES, MAX_LAYERS};
use crate::perception::VehicleSpec;

/// The first four bytes of every blob.
pub const MAGIC: [u8; 4] = *b"TFDQ";

/// The format version this runtime reads and writes.
///
/// Version 2 added the export gate's verdict ([`Gate`]) and the envelope the
/// network was trained for ([`Envelope`]) to the [`Metadata`]; version 3
/// made the envelope's vehicle a list ([`TrainedVehicle`]), for a network
/// trained on a family of vehicles.
pub const FORMAT_VERSION: u16 = 3;

/// Size of the CRC trailer, bytes.
pub const CRC_LEN: usize = 4;

/// The CRC used for the trailer: CRC-32/ISO-HDLC (zlib's, and postcard's).
pub const CRC32: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// What a blob says about itself before any layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    /// Always [`MAGIC`].
    pub magic: [u8; 4],
    /// Always [`FORMAT_VERSION`] for blobs this runtime reads.
    pub version: u16,
    /// The observation contract the network was trained on ([`crate::Contract::id`]).
    pub spec_id: u32,
    /// Length of the observation vector ([`crate::OBS_LEN`]).
    pub obs_len: u16,
    /// Which actions the network scores ([`crate::ActionSet`] by position).
    pub action_set: u8,
}

/// Scale and zero point of an int8 tensor: `real = scale * (q - zero_point)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct QuantParams {
    /// Real value of one step, positive and finite.
    pub scale: f32,
    /// The int8 value that stands for real zero.
    pub zero_point: i8,
}

/// Per-feature quantisation of the observation, borrowed.
///
/// Feature `i` is quantised as `q_i = clamp(round(x_i / s_i) + zp_i)`. Each
/// feature gets its own scale because the features have very different
/// ranges (a radius over the arena side spans a few hundredths, an edge
/// distance spans one); one shared scale would leave the small ones a handful
/// of levels. The first layer's weights are quantised with the input scales
/// folded in (`W[c, i] s_i`), so its accumulator is `sum W_q[c, i] (q_i - zp_i)`
/// at scale `s_w[c]`, exactly like any other layer with an input scale of 1.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct InputQuant<'a> {
    /// `obs_len` scales, f32 little-endian.
    #[serde(borrow)]
    pub scales: &'a [u8],
    /// `obs_len` zero points, i8.
    #[serde(borrow)]
    pub zero_points: &'a [u8],
}

/// Layer kinds, stored by position.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum LayerKind {
    /// Fully connected: `y = W x + b`.
    Dense = 0,
    /// A 2-D convolution (the detector's, [`crate::detector::format::ConvLayer`]);
    /// a policy blob refuses it.
    Conv2d = 1,
}

impl LayerKind {
    /// The kind stored as `byte`, if this runtime knows it.
    pub fn from_wire(byte: u8) -> Option<LayerKind> {
        match byte {
            0 => Some(LayerKind::Dense),
            1 => Some(LayerKind::Conv2d),
            _ => None,
        }
    }
}

/// Activations, stored by position.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Activation {
    /// None: the output is the requantised accumulator.
    Identity = 0,
    /// ReLU, done as a clamp at the output zero point.
    Relu = 1,
}

impl Activation {
    /// The activation stored as `byte`, if this runtime knows it.
    pub fn from_wire(byte: u8) -> Option<Activation> {
        match byte {
            0 => Some(Activation::Identity),
            1 => Some(Activation::Relu),
            _ => None,
        }
    }
}

/// One layer: descriptor, weights and requantisation, all borrowed.
///
/// For a layer with `out_len` channels and `in_len` inputs the byte slices
/// hold: `weights` `out_len * in_len` int8 values, row `c` being output
/// channel `c`; `weight_scales` `out_len` f32; `bias` `out_len` i32 at scale
/// `s_in * s_w[c]` (`s_in` is 1 for the first layer, see [`InputQuant`]); `multipliers` `out_len` Q31 i32 and `shifts` `out_len`
/// i8 (both empty for the last layer, whose int32 accumulators are the
/// Q-values). `output` quantises the layer's output; for the last layer its
/// scale dequantises the accumulators (`s_in * s_w`) and its zero point is 0.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Layer<'a> {
    /// [`LayerKind`] by position.
    pub kind: u8,
    /// [`Activation`] by position.
    pub activation: u8,
    /// Number of inputs.
    pub in_len: u16,
    /// Number of outputs (channels).
    pub out_len: u16,
    /// int8 weights, row-major by output channel.
    #[serde(borrow)]
    pub weights: &'a [u8],
    /// Per-channel weight scales, f32 little-endian.
    #[serde(borrow)]
    pub weight_scales: &'a [u8],
    /// Per-channel int32 biases, little-endian.
    #[serde(borrow)]
    pub bias: &'a [u8],
    /// Per-channel Q31 requantisation multipliers, i32 little-endian.
    #[serde(borrow)]
    pub multipliers: &'a [u8],
    /// Per-channel requantisation shifts, i8 (positive is a left shift).
    #[serde(borrow)]
    pub shifts: &'a [u8],
    /// Output quantisation.
    pub output: QuantParams,
}

/// Finest input grid step accepted, `2^-64`. The quantiser never makes a
/// step below about `4e-15` (a feature whose range is under `1e-12` gets a
/// step of 1); on a finer grid every feature value saturates the int8 range,
/// as a crafted scale of `1e-45` did.
pub const MIN_INPUT_SCALE: f32 = 5.421_011e-20;

/// Coarsest input grid step accepted: the whole feature range
/// (`2 * FEATURE_LIMIT`). Coarser, every feature rounds to one or two steps.
pub const MAX_INPUT_SCALE: f32 = 2.0 * crate::observation::FEATURE_LIMIT;

/// Where a blob came from, how its export went and what it was trained
/// for; never used to pick a move.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Metadata<'a> {
    /// Scenario the network was trained on.
    pub scenario: &'a str,
    /// Environment steps of training.
    pub training_steps: u64,
    /// Name and version of the tool that wrote the blob.
    pub tool_version: &'a str,
    /// The export gate's verdict.
    pub gate: Gate,
    /// The vehicle and the worlds the network was trained for.
    pub envelope: Envelope,
}

/// The export gate: how often the int8 network picks the move the network
/// as trained picks (among the moves the shield allows), on the calibration
/// states, against the bar it had to meet.
///
/// `tfdqn export` writes no blob below the bar unless given
/// `--allow-low-agreement`; a blob that failed says so here, so `inspect`
/// and `eval` can warn about it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Gate {
    /// Calibration states compared; 0 for a blob no export measured (the
    /// golden test blob, hand-made test blobs).
    pub states: u32,
    /// Of those, the states where both networks agree.
    pub agreeing: u32,
    /// The bar, parts per million of `states`.
    pub min_agreement_ppm: u32,
}

impl Gate {
    /// The verdict of a blob no export measured.
    pub const UNMEASURED: Gate = Gate {
        states: 0,
        agreeing: 0,
        min_agreement_ppm: 0,
    };

    /// Whether the blob met its bar; `None` when it was never measured.
    pub fn passed(&self) -> Option<bool> {
        (self.states > 0).then(|| {
            u64::from(self.agreeing) * 1_000_000
                >= u64::from(self.min_agreement_ppm) * u64::from(self.states)
        })
    }

    /// The share of agreeing states; `None` when never measured.
    pub fn agreement(&self) -> Option<f64> {
        (self.states > 0).then(|| f64::from(self.agreeing) / f64::from(self.states))
    }
}

/// Footprint shapes, stored by position.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Footprint {
    /// Axis-aligned square of side `2 z tan(theta)`.
    Square = 0,
    /// Disk of diameter `2 z tan(theta)`.
    Disk = 1,
}

impl Footprint {
    /// The shape stored as `byte`, if this runtime knows it.
    pub fn from_wire(byte: u8) -> Option<Footprint> {
        match byte {
            0 => Some(Footprint::Square),
            1 => Some(Footprint::Disk),
            _ => None,
        }
    }
}

impl TrainedVehicle {
    /// The paper's vehicle (its Table I): 2 m moves, 8 levels over 5-40 m,
    /// a square footprint of half-angle 30 degrees.
    pub const PAPER: TrainedVehicle = TrainedVehicle {
        step_m: 2.0,
        h_min_m: 5.0,
        h_max_m: 40.0,
        n_levels: 8,
        footprint: Footprint::Square as u8,
        fov_half_angle_deg: 30.0,
    };

    /// An unused slot of [`Envelope::vehicles`]: every field zero.
    pub const NONE: TrainedVehicle = TrainedVehicle {
        step_m: 0.0,
        h_min_m: 0.0,
        h_max_m: 0.0,
        n_levels: 0,
        footprint: 0,
        fov_half_angle_deg: 0.0,
    };

    /// Every hard field where `vehicle` differs from this one: move length,
    /// height range, number of levels and camera angle to f32 precision
    /// (a relative [`ENVELOPE_TOLERANCE`]), and the footprint shape where
    /// the caller knows it (`footprint`; the firmware does not: no
    /// parameter carries it). The one rule that decides whether a blob fits
    /// a vehicle, for the firmware and the host tools alike.
    pub fn mismatches(
        &self,
        vehicle: &VehicleSpec,
        footprint: Option<Footprint>,
    ) -> heapless::Vec<EnvelopeMismatch, HARD_FIELDS> {
        let fov_deg = vehicle.fov_half_angle_rad * (180.0 / core::f32::consts::PI);
        let numbers = [
            ("step_m", self.step_m, vehicle.step_m),
            ("h_min_m", self.h_min_m, vehicle.h_min_m),
            ("h_max_m", self.h_max_m, vehicle.h_max_m),
            (
                "n_levels",
                f32::from(self.n_levels),
                f32::from(vehicle.n_levels),
            ),
        ];
        let mut out = heapless::Vec::new();
        let mut differ = |field, trained, vehicle| {
            // Cannot fail: there are HARD_FIELDS fields.
            let _ = out.push(EnvelopeMismatch {
                field,
                trained,
                vehicle,
            });
        };
        // Also different for NaN: a vehicle that sent a broken value differs.
        let same = |trained: f32, vehicle: f32| {
            (trained - vehicle).abs() <= ENVELOPE_TOLERANCE * trained.abs().max(1.0)
        };
        for (field, trained, vehicle) in numbers {
            if !same(trained, vehicle) {
                differ(field, trained, vehicle);
            }
        }
        if let Some(shape) = footprint {
            if self.footprint != shape as u8 {
                differ(
                    "footprint",
                    f32::from(self.footprint),
                    f32::from(shape as u8),
                );
            }
        }
        if !same(self.fov_half_angle_deg, fov_deg) {
            differ("fov_half_angle_deg", self.fov_half_angle_deg, fov_deg);
        }
        out
    }
}

/// Longest length an envelope may state, metres: a move, an arena side,
/// a target's move per tick. The world's scenario validation stops arenas
/// at the same 10 km (`world::scenario`, `arena.side_m`), so no blob it
/// trained states more; a larger one is a broken or forged blob.
pub const MAX_ENVELOPE_LENGTH_M: f32 = 10_000.0;

/// Highest flight level an envelope may state, metres (the world's
/// `uav.h_max_m` bound).
pub const MAX_ENVELOPE_HEIGHT_M: f32 = 10_000.0;

/// Most height levels an envelope may state (the world's `uav.n_levels`
/// bound).
pub const MAX_ENVELOPE_LEVELS: u8 = 64;

/// How many hard fields [`TrainedVehicle::mismatches`] compares.
pub const HARD_FIELDS: usize = 6;

/// How far apart, relative to the trained value (or absolutely below 1),
/// a vehicle's field may be and still be the trained one: the blob stores
/// f32, a scenario f64 and a vehicle's parameters f32 after a decimal
/// round trip through a ground station, so equality to the last bit would
/// refuse the same vehicle.
pub const ENVELOPE_TOLERANCE: f32 = 1e-4;

impl Envelope {
    /// The paper's vehicle and arenas (its Table I and the `paper-n3` to
    /// `paper-n7` scenarios): [`TrainedVehicle::PAPER`], a 100 m arena with
    /// 3-7 buildings, targets at 0.5-1.5 m per tick. The golden blob's.
    pub const PAPER: Envelope =
        Envelope::one(TrainedVehicle::PAPER, [100.0, 100.0], [3, 7], [0.5, 1.5]);

    /// The envelope of a network trained for one vehicle.
    pub const fn one(
        vehicle: TrainedVehicle,
        side_m: [f32; 2],
        buildings: [u16; 2],
        target_speed: [f32; 2],
    ) -> Envelope {
        let mut vehicles = [TrainedVehicle::NONE; MAX_ENVELOPE_VEHICLES];
        vehicles[0] = vehicle;
        Envelope {
            n_vehicles: 1,
            vehicles,
            side_m,
            buildings,
            target_speed,
        }
    }

    /// The vehicles the network was trained for (the used slots).
    pub fn vehicles(&self) -> &[TrainedVehicle] {
        let n = usize::from(self.n_vehicles).min(MAX_ENVELOPE_VEHICLES);
        &self.vehicles[..n]
    }

    /// The first vehicle: the one the firmware assumes for parameters an
    /// autopilot does not send. A loaded blob has at least one; an
    /// envelope with none (built by hand, never loaded) gives
    /// [`TrainedVehicle::NONE`].
    pub fn first_vehicle(&self) -> TrainedVehicle {
        self.vehicles()
            .first()
            .copied()
            .unwrap_or(TrainedVehicle::NONE)
    }
}

/// A vehicle that is not the one a network was trained for: the first
/// field of [`Envelope`] that differs, with both values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnvelopeMismatch {
    /// The field, as named in [`Envelope`].
    pub field: &'static str,
    /// Its value in the blob.
    pub trained: f32,
    /// The vehicle's.
    pub vehicle: f32,
}

impl EnvelopeMismatch {
    /// The blob's value as a person reads it: a number, or the footprint's
    /// shape by name.
    pub fn trained_text(&self) -> MismatchValue {
        MismatchValue(self.field, self.trained)
    }

    /// The vehicle's value, as [`EnvelopeMismatch::trained_text`].
    pub fn vehicle_text(&self) -> MismatchValue {
        MismatchValue(self.field, self.vehicle)
    }
}

/// One side of an [`EnvelopeMismatch`], displayed: the number, or for the
/// `footprint` field the shape's name.
#[derive(Clone, Copy, Debug)]
pub struct MismatchValue(&'static str, f32);

impl core::fmt::Display for MismatchValue {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let shape = (self.1 >= 0.0 && self.1 <= 255.0)
            .then(|| Footprint::from_wire(self.1 as u8))
            .flatten();
        match (self.0, shape) {
            ("footprint", Some(Footprint::Square)) => f.write_str("square"),
            ("footprint", Some(Footprint::Disk)) => f.write_str("disk"),
            ("footprint", None) => f.write_str("unknown"),
            _ => write!(f, "{}", self.1),
        }
    }
}

impl core::fmt::Display for EnvelopeMismatch {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "{}: the blob was trained for {}, the vehicle has {}",
            self.field,
            self.trained_text(),
            self.vehicle_text()
        )
    }
}

impl Envelope {
    /// `Ok` when `vehicle` is one of the envelope's vehicles in every hard
    /// field (move length, height range, number of levels, camera angle),
    /// to f32 precision; otherwise the first field where it differs from
    /// the closest of them (fewest differing fields, the first on a tie).
    /// The footprint shape is not part of a [`VehicleSpec`]; the host tools
    /// check it against the scenario.
    pub fn check_vehicle(&self, vehicle: &VehicleSpec) -> Result<(), EnvelopeMismatch> {
        match self.closest(vehicle, None) {
            None => Err(EnvelopeMismatch {
                field: "n_vehicles",
                trained: 0.0,
                vehicle: 1.0,
            }),
            Some(m) => m.first().map_or(Ok(()), |first| Err(*first)),
        }
    }

    /// The differences ([`TrainedVehicle::mismatches`]) from the closest of
    /// the envelope's vehicles (fewest differing fields, the first on a
    /// tie): empty when `vehicle` is one of them, `None` for an envelope
    /// with no vehicle (built by hand, never loaded).
    pub fn closest(
        &self,
        vehicle: &VehicleSpec,
        footprint: Option<Footprint>,
    ) -> Option<heapless::Vec<EnvelopeMismatch, HARD_FIELDS>> {
        let mut closest: Option<heapless::Vec<EnvelopeMismatch, HARD_FIELDS>> = None;
        for trained in self.vehicles() {
            let m = trained.mismatches(vehicle, footprint);
            if closest.as_ref().is_none_or(|c| m.len() < c.len()) {
                closest = Some(m);
            }
        }
        closest
    }
}

/// What a network was trained for: the vehicles (hard limits: another
/// vehicle makes its moves mean something else) and the worlds it saw
/// (soft: outside them it flies untested). Ranges are `[min, max]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    /// How many slots of `vehicles` are used: 1 to
    /// [`MAX_ENVELOPE_VEHICLES`].
    pub n_vehicles: u8,
    /// The vehicles, the first `n_vehicles` slots; the others are
    /// [`TrainedVehicle::NONE`].
    pub vehicles: [TrainedVehicle; MAX_ENVELOPE_VEHICLES],
    /// Arena sides seen in training, metres.
    pub side_m: [f32; 2],
    /// Building counts seen in training.
    pub buildings: [u16; 2],
    /// Target speeds seen in training, metres per tick.
    pub target_speed: [f32; 2],
}

/// One vehicle a network was trained for: its moves, its height levels and
/// its camera.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainedVehicle {
    /// Length of one horizontal move, metres.
    pub step_m: f32,
    /// Lowest height level, metres.
    pub h_min_m: f32,
    /// Highest height level, metres.
    pub h_max_m: f32,
    /// Number of height levels (evenly spaced).
    pub n_levels: u8,
    /// [`Footprint`] by position.
    pub footprint: u8,
    /// Camera half-angle, degrees.
    pub fov_half_angle_deg: f32,
}

/// The whole blob before its CRC. `L` is the layer sequence: a slice when
/// writing, [`Layers`] when reading.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Body<'a, L> {
    /// Magic, version, contract and action set.
    pub header: Header,
    /// Quantisation of the observation vector.
    #[serde(borrow)]
    pub input: InputQuant<'a>,
    /// The layers, input first.
    pub layers: L,
    /// Provenance.
    #[serde(borrow)]
    pub metadata: Metadata<'a>,
}

/// The layers read from a blob: the first [`MAX_LAYERS`] of them kept, the
/// rest parsed (so the blob stays in step) and counted.
///
/// Counting instead of failing inside the deserializer lets the loader say
/// `TooManyLayers { found, max }` with the real number.
pub type Layers<'a> = Counted<Layer<'a>, MAX_LAYERS>;

/// A sequence read from a blob: its first `N` items kept, every item
/// parsed and counted (a policy's [`Layers`], a detector's
/// [`crate::detector::format::ConvLayers`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Counted<T, const N: usize> {
    /// The first `N` items.
    pub kept: heapless::Vec<T, N>,
    /// How many items the blob holds.
    pub found: usize,
}

impl<T, const N: usize> Default for Counted<T, N> {
    fn default() -> Self {
        Counted {
            kept: heapless::Vec::new(),
            found: 0,
        }
    }
}

impl<'de, T: Deserialize<'de>, const N: usize> Deserialize<'de> for Counted<T, N> {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Visit<T, const N: usize>(core::marker::PhantomData<T>);
        impl<'de, T: Deserialize<'de>, const N: usize> serde::de::Visitor<'de> for Visit<T, N> {
            type Value = Counted<T, N>;
            fn expecting(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                f.write_str("a sequence of layers")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<Counted<T, N>, A::Error> {
                let mut items = Counted::default();
                while let Some(item) = seq.next_element::<T>()? {
                    // A full buffer drops the item; `found` still counts it.
                    let _ = items.kept.push(item);
                    items.found += 1;
                }
                Ok(items)
            }
        }
        deserializer.deserialize_seq(Visit::<T, N>(core::marker::PhantomData))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(v: &TrainedVehicle) -> VehicleSpec {
        VehicleSpec {
            step_m: v.step_m,
            h_min_m: v.h_min_m,
            h_max_m: v.h_max_m,
            n_levels: u16::from(v.n_levels),
            fov_half_angle_rad: v.fov_half_angle_deg.to_radians(),
            margin_m: 0.0,
            hold_enabled: false,
        }
    }

    /// urban-hard's vehicle: the paper's but for its ceiling and levels.
    const TALL: TrainedVehicle = TrainedVehicle {
        h_max_m: 50.0,
        n_levels: 10,
        footprint: Footprint::Disk as u8,
        ..TrainedVehicle::PAPER
    };

    #[test]
    fn a_vehicle_fits_when_it_is_any_one_of_the_envelopes() {
        let mut e = Envelope::PAPER;
        assert_eq!(e.vehicles(), &[TrainedVehicle::PAPER]);
        assert_eq!(e.check_vehicle(&spec(&TrainedVehicle::PAPER)), Ok(()));
        let m = e.check_vehicle(&spec(&TALL)).unwrap_err();
        assert_eq!((m.field, m.trained, m.vehicle), ("h_max_m", 40.0, 50.0));

        e.n_vehicles = 2;
        e.vehicles[1] = TALL;
        assert_eq!(e.check_vehicle(&spec(&TALL)), Ok(()));
        assert_eq!(e.check_vehicle(&spec(&TrainedVehicle::PAPER)), Ok(()));
        // Both ceilings are known, not their mix: 10 levels up to 40 m is
        // neither vehicle.
        let mix = TrainedVehicle {
            n_levels: 10,
            ..TrainedVehicle::PAPER
        };
        let m = e.check_vehicle(&spec(&mix)).unwrap_err();
        // The paper's vehicle differs in one field, the tall one in one too
        // (h_max_m): the first on a tie names the level count.
        assert_eq!((m.field, m.trained, m.vehicle), ("n_levels", 8.0, 10.0));
        // The closest vehicle names the difference: 1 m moves to 50 m
        // differ from the tall one in the move alone.
        let slow = TrainedVehicle {
            step_m: 1.0,
            ..TALL
        };
        let m = e.check_vehicle(&spec(&slow)).unwrap_err();
        assert_eq!((m.field, m.trained, m.vehicle), ("step_m", 2.0, 1.0));
        // The first vehicle is the firmware's default.
        assert_eq!(e.first_vehicle(), TrainedVehicle::PAPER);
    }

    #[test]
    fn the_host_rule_lists_every_difference_and_the_footprint() {
        let e = Envelope::PAPER;
        let fields = |footprint| {
            let m = e.closest(&spec(&TALL), footprint).unwrap();
            m.iter().map(|m| m.field).collect::<Vec<_>>()
        };
        assert_eq!(fields(None), ["h_max_m", "n_levels"]);
        assert_eq!(
            fields(Some(Footprint::Disk)),
            ["h_max_m", "n_levels", "footprint"]
        );
        assert_eq!(fields(Some(Footprint::Square)), ["h_max_m", "n_levels"]);
        let m = e.closest(&spec(&TALL), Some(Footprint::Disk)).unwrap()[2];
        assert_eq!(
            m.to_string(),
            "footprint: the blob was trained for square, the vehicle has disk"
        );
        // A relative tolerance: a decimal round trip of 40 m is still 40 m,
        // a millimetre more is not.
        let near = |h_max_m| TrainedVehicle {
            h_max_m,
            ..TrainedVehicle::PAPER
        };
        assert_eq!(e.check_vehicle(&spec(&near(40.000_5))), Ok(()));
        assert!(e.check_vehicle(&spec(&near(40.01))).is_err());
        assert!(e.check_vehicle(&spec(&near(f32::NAN))).is_err());
        // An envelope with no vehicle matches none.
        let none = Envelope {
            n_vehicles: 0,
            ..Envelope::PAPER
        };
        assert_eq!(none.closest(&spec(&TALL), None), None);
        assert_eq!(
            none.check_vehicle(&spec(&TALL)).unwrap_err().field,
            "n_vehicles"
        );
    }
}
