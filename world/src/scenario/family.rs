//! Scenario families: a scenario whose `[family]` table gives ranges
//! instead of values, so that every episode flies a city of its own.
//!
//! ```toml
//! [family.arena]
//! side_m = [80.0, 160.0]
//! [family.layout]
//! n = [3, 12]
//! ```
//!
//! Each key names a field of the section of the same name that a family may
//! vary ([`FamilyField::ALL`]); the field itself may then be left out of its
//! section. Episode `seed` draws every range from its own stream
//! (`derive_seed(seed, 4)`), uniform in `[lo, hi)` (integers: `lo..=hi`),
//! in the order of [`FamilyField::ALL`] whatever the file's order, and
//! flies the scenario with those values ([`Family::episode`]). The reward
//! and the episode length never vary.
//!
//! The vehicle (`[uav]`, and the camera's `fov_half_angle_deg` and
//! `footprint`) is fixed unless the family lists vehicles instead:
//!
//! ```toml
//! [[family.vehicles]]
//! name = "paper"
//! step_m = 2.0
//! h_min_m = 5.0
//! h_max_m = 40.0
//! n_levels = 8
//! start_level = 3
//! hold_action = false
//! fov_half_angle_deg = 30.0
//! footprint = "square"
//! ```
//!
//! Then `[uav]` and those two camera fields are left out of the file, and
//! each episode flies one of the vehicles, drawn uniformly from the same
//! stream after the ranges (so a family without vehicles draws exactly as
//! before). Every vehicle has the same moves (`hold_action`): one network
//! flies them all, and a blob trained on the family lists every vehicle in
//! its envelope.
//!
//! Validation at load: every corner of the box of ranges (each field at its
//! low or high end, the others likewise) must be a valid scenario, which
//! covers every draw for the checks that are monotone or linear in these
//! fields: all of them but two. Whether the buildings can be placed is
//! probed as a fixed scenario's layout is, on the corner that asks the most
//! room (smallest arena, most buildings, longest tracks, the most of them
//! moving), with both lattice spacings. Each vehicle is checked on every
//! corner; the layout probe, which no vehicle changes, on the first one.
//!
//! The other is the start rule (some junction clear of every building at
//! the vehicle's start altitude). With a random `[layout]` no building
//! stands at load and every junction is clear, and roads that do not vary
//! (explicit ones, or a lattice of fixed side and spacing) give every draw
//! a corner's junctions; but fixed `[[obstacles]]` on a lattice whose side
//! or spacing varies can cover every junction (or the `target.start_node`)
//! of a draw between the corners, and that draw's episode then flies the
//! low corner instead ([`Family::episode`]).
//!
//! Each check runs on the instantiations its inputs need, so that a load
//! costs what it checks, not `2^k` corners times `n` vehicles times a city:
//!
//! - The scalar checks (ranges, orderings, the target's top speed against
//!   the shortest road, the vehicle's fields) depend on everything a
//!   corner and a vehicle set: they run on every corner with every
//!   vehicle, at most `2^11 * 4 = 8192` instantiations of a few hundred
//!   comparisons each, in one working copy of the file, building nothing
//!   (`Family::check`).
//! - The road graph and its shortest road depend on `arena.side_m` and the
//!   roads (the lattice spacing, or the file's nodes and edges): built once
//!   per distinct side and spacing, at most 4 graphs.
//! - The start rule depends on the graph, the buildings, the vehicle's
//!   start altitude and `target.start_node`: run once per graph and
//!   distinct start altitude, at most 16 times.
//! - The layout probes (32 layouts each) run on the crowded corner with
//!   each spacing, at most 2, with the first vehicle.
//!
//! The graphs and start rules are kept by their inputs (`derived.rs`), so
//! each corner and vehicle gets exactly the answer a derivation of its own
//! would give, in the same order of checks, with the same errors. The low
//! corner, which the load returns, is the one scenario it builds. A 100 x 100
//! lattice family with every range and 4 vehicles thus builds 4 graphs, not
//! the 8,195 that one per instantiation took.

use std::sync::Arc;

use base::rng::{derive_seed, Rng};
use serde::Deserialize;

use super::derived::Derived;
use super::raw::{Pair, RawFootprint, RawScenario, RawUav};
use super::validate::Validator;
use super::{error, Scenario, ScenarioError};

/// The seed stream of an episode's family draw (the world's layout, target
/// and sensor streams are 1, 2 and 3).
const FAMILY_STREAM: u64 = 4;

/// Most fields a family varies: every corner of its box is validated at
/// load, `2^MAX` of them.
const MAX_FIELDS: usize = FamilyField::ALL.len();

/// Most vehicles a family may list: as many as a blob's envelope holds
/// (`runtime::limits::MAX_ENVELOPE_VEHICLES`; the trainer's export test
/// keeps the two equal).
pub const MAX_VEHICLES: usize = 4;

/// One entry of `[[family.vehicles]]`: a name, the whole `[uav]` section
/// and the camera's angle and footprint, in one flat table (read by
/// [`vehicles`], which splits it).
#[derive(Clone, Debug, PartialEq)]
struct RawVehicle {
    name: String,
    uav: RawUav,
    camera: RawCamera,
}

/// The camera fields of `[sensor]` a vehicle brings.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    fov_half_angle_deg: f64,
    footprint: RawFootprint,
}

impl RawCamera {
    /// Its keys in `[sensor]`.
    const KEYS: [&'static str; 2] = ["fov_half_angle_deg", "footprint"];
}

impl RawVehicle {
    /// Puts this vehicle into `raw`.
    fn set(&self, raw: &mut RawScenario) {
        raw.uav = self.uav.clone();
        raw.sensor.fov_half_angle_deg = self.camera.fov_half_angle_deg;
        raw.sensor.footprint = self.camera.footprint.clone();
    }
}

/// A field a family may vary.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum FamilyField {
    /// `arena.side_m`.
    SideM,
    /// `roads.lattice_spacing_m` (lattice roads only).
    LatticeSpacingM,
    /// `layout.n` (a random `[layout]` only), an integer.
    LayoutN,
    /// `layout.dynamic_fraction`.
    DynamicFraction,
    /// `layout.dynamic_speed`.
    DynamicSpeed,
    /// `layout.dynamic_track_m`.
    DynamicTrackM,
    /// `target.speed_min`.
    TargetSpeedMin,
    /// `target.speed_max`.
    TargetSpeedMax,
    /// `target.stop_probability`.
    StopProbability,
    /// `sensor.noise_std_m`.
    NoiseStdM,
    /// `sensor.miss_probability`.
    MissProbability,
}

impl FamilyField {
    /// Every field a family may vary, in draw order.
    pub const ALL: [FamilyField; 11] = [
        FamilyField::SideM,
        FamilyField::LatticeSpacingM,
        FamilyField::LayoutN,
        FamilyField::DynamicFraction,
        FamilyField::DynamicSpeed,
        FamilyField::DynamicTrackM,
        FamilyField::TargetSpeedMin,
        FamilyField::TargetSpeedMax,
        FamilyField::StopProbability,
        FamilyField::NoiseStdM,
        FamilyField::MissProbability,
    ];

    /// `(section, key)`, as in the scenario file.
    pub fn section_key(self) -> (&'static str, &'static str) {
        match self {
            FamilyField::SideM => ("arena", "side_m"),
            FamilyField::LatticeSpacingM => ("roads", "lattice_spacing_m"),
            FamilyField::LayoutN => ("layout", "n"),
            FamilyField::DynamicFraction => ("layout", "dynamic_fraction"),
            FamilyField::DynamicSpeed => ("layout", "dynamic_speed"),
            FamilyField::DynamicTrackM => ("layout", "dynamic_track_m"),
            FamilyField::TargetSpeedMin => ("target", "speed_min"),
            FamilyField::TargetSpeedMax => ("target", "speed_max"),
            FamilyField::StopProbability => ("target", "stop_probability"),
            FamilyField::NoiseStdM => ("sensor", "noise_std_m"),
            FamilyField::MissProbability => ("sensor", "miss_probability"),
        }
    }

    /// `section.key`.
    pub fn path(self) -> String {
        let (section, key) = self.section_key();
        format!("{section}.{key}")
    }

    /// Whether the field takes whole numbers (`layout.n`).
    pub fn is_integer(self) -> bool {
        self == FamilyField::LayoutN
    }

    /// The end of the range that asks the layout for the most room.
    fn crowded_end(self, [lo, hi]: [f64; 2]) -> f64 {
        match self {
            FamilyField::SideM => lo,
            FamilyField::LayoutN | FamilyField::DynamicFraction | FamilyField::DynamicTrackM => hi,
            _ => lo,
        }
    }

    /// Puts `value` into `raw`. `parse` checked that the section exists.
    fn set(self, raw: &mut RawScenario, value: f64) {
        match self {
            FamilyField::SideM => raw.arena.side_m = value,
            FamilyField::LatticeSpacingM => raw.roads.lattice_spacing_m = Some(value),
            FamilyField::TargetSpeedMin => raw.target.speed_min = value,
            FamilyField::TargetSpeedMax => raw.target.speed_max = value,
            FamilyField::StopProbability => raw.target.stop_probability = value,
            FamilyField::NoiseStdM => raw.sensor.noise_std_m = value,
            FamilyField::MissProbability => raw.sensor.miss_probability = value,
            layout => {
                if let Some(l) = raw.layout.as_mut() {
                    match layout {
                        FamilyField::LayoutN => l.n = value as usize,
                        FamilyField::DynamicFraction => l.dynamic_fraction = value,
                        FamilyField::DynamicSpeed => l.dynamic_speed = value,
                        _ => l.dynamic_track_m = value,
                    }
                }
            }
        }
    }

    fn from_section_key(section: &str, key: &str) -> Option<FamilyField> {
        FamilyField::ALL
            .into_iter()
            .find(|f| f.section_key() == (section, key))
    }
}

/// A family: the scenario's fixed fields and the ranges of the others.
#[derive(Clone, Debug, PartialEq)]
pub struct Family {
    /// The ranges, in [`FamilyField::ALL`] order.
    ranges: Vec<(FamilyField, [f64; 2])>,
    /// The vehicles episodes draw from; empty when the file's `[uav]` flies
    /// every episode.
    vehicles: Vec<RawVehicle>,
    /// The file's scenario, each varied field at its range's low end (and
    /// the first vehicle, if it lists them).
    raw: RawScenario,
    /// Where it came from, for errors.
    file: String,
}

impl Family {
    /// The ranges, in draw order.
    pub fn ranges(&self) -> &[(FamilyField, [f64; 2])] {
        &self.ranges
    }

    /// The range of `field`, if the family varies it.
    pub fn range(&self, field: FamilyField) -> Option<[f64; 2]> {
        self.ranges
            .iter()
            .find(|(f, _)| *f == field)
            .map(|&(_, r)| r)
    }

    /// The names of the vehicles episodes draw from (`[[family.vehicles]]`),
    /// in the file's order; empty when the scenario's `[uav]` flies every
    /// episode.
    pub fn vehicle_names(&self) -> Vec<&str> {
        self.vehicles.iter().map(|v| v.name.as_str()).collect()
    }

    /// The values episode `seed` draws, in draw order.
    pub fn draw(&self, seed: u64) -> Vec<(FamilyField, f64)> {
        self.draw_all(seed).0
    }

    /// The vehicle episode `seed` flies, by position in
    /// [`Family::vehicle_names`]; `None` for a family without vehicles.
    pub fn draw_vehicle(&self, seed: u64) -> Option<usize> {
        self.draw_all(seed).1
    }

    /// Both at once: the ranges' values and then the vehicle, from one
    /// stream.
    pub fn draw_all(&self, seed: u64) -> (Vec<(FamilyField, f64)>, Option<usize>) {
        let mut rng = Rng::new(derive_seed(seed, FAMILY_STREAM));
        let values = self
            .ranges
            .iter()
            .map(|&(f, [lo, hi])| {
                let v = if f.is_integer() {
                    lo + rng.below((hi - lo) as u64 + 1) as f64
                } else {
                    rng.range_f64(lo, hi)
                };
                (f, v)
            })
            .collect();
        let vehicle =
            (!self.vehicles.is_empty()).then(|| rng.below(self.vehicles.len() as u64) as usize);
        (values, vehicle)
    }

    /// `scenario` (one of this family's) flown by each of the family's
    /// vehicles in turn, or `scenario` alone for a family without them.
    pub fn with_each_vehicle(self: &Arc<Self>, scenario: &Scenario) -> Vec<Scenario> {
        if self.vehicles.is_empty() {
            return vec![scenario.clone()];
        }
        (0..self.vehicles.len())
            .map(|i| {
                let mut s = self
                    .instantiate(&scenario.drawn, Some(i), false)
                    .unwrap_or_else(|_| {
                        unreachable!("load validated every vehicle on every corner")
                    });
                s.dynamics = scenario.dynamics.clone();
                s
            })
            .collect()
    }

    /// The scenario episode `seed` flies: the family's own draw, its values
    /// in [`Scenario::drawn`].
    ///
    /// Every draw is valid when the corners are (load checked them) except
    /// through a layout that cannot be placed, which the episode handles as
    /// any random layout's (`layout::episode_layout`), and through fixed
    /// buildings that leave a draw's lattice no start junction (the module
    /// docs); so the fallback below, the family's low corner, which load
    /// validated, runs only for the latter, and keeps a reset from failing.
    pub fn episode(self: &Arc<Self>, seed: u64) -> Scenario {
        let (drawn, vehicle) = self.draw_all(seed);
        match self.instantiate(&drawn, vehicle, false) {
            Ok(s) => s,
            Err(_) => {
                let low: Vec<_> = self.ranges.iter().map(|&(f, [lo, _])| (f, lo)).collect();
                self.instantiate(&low, vehicle, false)
                    .unwrap_or_else(|_| unreachable!("load validated the low corner"))
            }
        }
    }

    /// The scenario with `values` and vehicle `vehicle` (a position in
    /// `vehicles`, `None` for a family without them); layouts probed only
    /// if `probe`.
    fn instantiate(
        self: &Arc<Self>,
        values: &[(FamilyField, f64)],
        vehicle: Option<usize>,
        probe: bool,
    ) -> Result<Scenario, ScenarioError> {
        self.build(values, vehicle, |raw, v| raw.validate(v, &self.file, probe))
    }

    /// [`Family::instantiate`] without layout probes, the road graph and the
    /// start rule from `derived` (the load's last instantiation, after its
    /// checks).
    fn instantiate_with(
        self: &Arc<Self>,
        values: &[(FamilyField, f64)],
        vehicle: Option<usize>,
        derived: &mut Derived,
    ) -> Result<Scenario, ScenarioError> {
        self.build(values, vehicle, |raw, v| {
            raw.validate_with(v, &self.file, false, derived)
        })
    }

    /// The scenario with `values` and vehicle `vehicle`, put into a copy of
    /// the file and validated by `validate`, as one of this family's.
    fn build(
        self: &Arc<Self>,
        values: &[(FamilyField, f64)],
        vehicle: Option<usize>,
        validate: impl FnOnce(RawScenario, &mut Validator<'_>) -> Option<Scenario>,
    ) -> Result<Scenario, ScenarioError> {
        let mut raw = self.raw.clone();
        self.put(&mut raw, values, vehicle);
        let mut v = Validator {
            file: &self.file,
            error: None,
        };
        let s = validate(raw, &mut v);
        let mut s = outcome(v.error, s, &self.file)?;
        s.family = Some(Arc::clone(self));
        s.drawn = values.to_vec();
        s.vehicle = self.vehicle_name(vehicle).map(str::to_string);
        Ok(s)
    }

    /// Whether the scenario with `values` (one for each range) and vehicle
    /// `vehicle` passes every check, layouts probed only if `probe`, as
    /// [`Family::instantiate`] would find it, without building it. `work`
    /// is the family's scenario with any such values and vehicle, which
    /// [`Family::put`] overwrites: a load checks thousands of instantiations
    /// this way and copies none of them. `derived` gives the road graph and
    /// the start rule.
    fn check(
        &self,
        work: &mut RawScenario,
        values: &[(FamilyField, f64)],
        vehicle: Option<usize>,
        probe: bool,
        derived: &mut Derived,
    ) -> Result<(), ScenarioError> {
        self.put(work, values, vehicle);
        let mut v = Validator {
            file: &self.file,
            error: None,
        };
        let checked = work.check(&mut v, probe, derived).map(drop);
        outcome(v.error, checked, &self.file)
    }

    /// Puts `values` and vehicle `vehicle` (a position in `vehicles`) into
    /// `raw`, one of this family's scenarios. With a value for every range
    /// and a vehicle (for a family that lists them), everything that can
    /// differ between its scenarios is set, so `raw` is then the same
    /// whichever of them it was.
    fn put(&self, raw: &mut RawScenario, values: &[(FamilyField, f64)], vehicle: Option<usize>) {
        for &(f, v) in values {
            f.set(raw, v);
        }
        if let Some(v) = vehicle.and_then(|i| self.vehicles.get(i)) {
            v.set(raw);
        }
    }
}

/// What a validation that recorded `failure` and returned `s` amounts to.
fn outcome<T>(
    failure: Option<ScenarioError>,
    s: Option<T>,
    file: &str,
) -> Result<T, ScenarioError> {
    match (failure, s) {
        (Some(e), _) => Err(e),
        (None, Some(s)) => Ok(s),
        (None, None) => Err(error(file, "", "invalid scenario".into())),
    }
}

/// Reads a scenario with a `[family]` table from `table` (the whole file),
/// validates the family, and returns the scenario of its low corner with
/// the family attached.
pub(super) fn load(table: toml::Table, file: &str) -> Result<Scenario, ScenarioError> {
    load_with(table, file, &mut Derived::default())
}

/// [`load`], deriving road graphs and start rules into `derived` (which
/// then says how many it derived).
fn load_with(
    mut table: toml::Table,
    file: &str,
    derived: &mut Derived,
) -> Result<Scenario, ScenarioError> {
    let Some(family) = table.remove("family") else {
        return Err(error(file, "family", "missing".into()));
    };
    let toml::Value::Table(mut family) = family else {
        return Err(error(file, "family", "must be a table of sections".into()));
    };
    let vehicles = match family.remove("vehicles") {
        Some(list) => vehicles(list, &mut table, file)?,
        None => Vec::new(),
    };
    let mut ranges = Vec::new();
    for (section, keys) in &family {
        let toml::Value::Table(keys) = keys else {
            return Err(error(
                file,
                &format!("family.{section}"),
                "must be a table of ranges, like `[family.arena]` with `side_m = [80.0, 160.0]`"
                    .into(),
            ));
        };
        for (key, value) in keys {
            let at = format!("family.{section}.{key}");
            let Some(field) = FamilyField::from_section_key(section, key) else {
                let can: Vec<String> = FamilyField::ALL.iter().map(|f| f.path()).collect();
                return Err(error(
                    file,
                    &at,
                    format!(
                        "a family cannot vary `{section}.{key}` (it can vary {})",
                        can.join(", ")
                    ),
                ));
            };
            let range = parse_range(value, field.is_integer())
                .map_err(|reason| error(file, &at, reason))?;
            ranges.push((field, range));
        }
    }
    ranges.sort_by_key(|&(f, _)| f);
    if ranges.is_empty() && vehicles.is_empty() {
        return Err(error(
            file,
            "family",
            "varies nothing: give at least one range, or `[[family.vehicles]]`".into(),
        ));
    }
    debug_assert!(ranges.len() <= MAX_FIELDS);

    // The sections a field needs, and each varied field at its low end.
    for &(field, [lo, hi]) in &ranges {
        let (section, key) = field.section_key();
        let at = format!("family.{section}.{key}");
        let needs = match field {
            FamilyField::LatticeSpacingM => table
                .get("roads")
                .and_then(toml::Value::as_table)
                .is_some_and(|r| r.contains_key("nodes") || r.contains_key("edges"))
                .then_some(
                    "lattice roads (`roads.lattice_spacing_m`), not explicit nodes and edges",
                ),
            FamilyField::LayoutN
            | FamilyField::DynamicFraction
            | FamilyField::DynamicSpeed
            | FamilyField::DynamicTrackM => {
                (!table.contains_key("layout")).then_some("a random `[layout]`")
            }
            _ => None,
        };
        if let Some(needs) = needs {
            return Err(error(
                file,
                &at,
                format!("varying `{section}.{key}` needs {needs}"),
            ));
        }
        let Some(toml::Value::Table(s)) = table.get_mut(section) else {
            return Err(error(
                file,
                section,
                format!("missing section `[{section}]`"),
            ));
        };
        if let Some(given) = s.get(key).and_then(number) {
            if !(lo..=hi).contains(&given) {
                return Err(error(
                    file,
                    &at,
                    format!(
                        "the range [{lo}, {hi}] leaves out `{section}.{key} = {given}`; leave \
                         the field out of `[{section}]`, or give a value inside its range"
                    ),
                ));
            }
        }
        let low = if field.is_integer() {
            toml::Value::Integer(lo as i64)
        } else {
            toml::Value::Float(lo)
        };
        s.insert(key.to_string(), low);
    }
    let raw: RawScenario = toml::Value::Table(table)
        .try_into()
        .map_err(|e: toml::de::Error| error(file, "", e.to_string().trim_end().to_string()))?;
    let fam = Arc::new(Family {
        ranges,
        vehicles,
        raw,
        file: file.to_string(),
    });

    // Every corner with every vehicle, without layout probes; then the
    // crowded corners with, for the first vehicle (a layout does not
    // depend on the vehicle). Each is checked in one working copy of the
    // file, the road graphs and start rules shared through `derived`.
    let k = fam.ranges.len();
    let choices: Vec<Option<usize>> = match fam.vehicles.len() {
        0 => vec![None],
        n => (0..n).map(Some).collect(),
    };
    let mut work = fam.raw.clone();
    for &vehicle in &choices {
        for corner in 0..(1u32 << k) {
            let values: Vec<(FamilyField, f64)> = fam
                .ranges
                .iter()
                .enumerate()
                .map(|(i, &(f, [lo, hi]))| (f, if corner >> i & 1 == 1 { hi } else { lo }))
                .collect();
            fam.check(&mut work, &values, vehicle, false, derived)
                .map_err(|e| corner_error(e, &values, fam.vehicle_name(vehicle)))?;
        }
    }
    let spacings: Vec<f64> = fam
        .range(FamilyField::LatticeSpacingM)
        .map_or(vec![f64::NAN], |[lo, hi]| vec![lo, hi]);
    for spacing in spacings {
        let values: Vec<(FamilyField, f64)> = fam
            .ranges
            .iter()
            .map(|&(f, r)| match f {
                FamilyField::LatticeSpacingM => (f, spacing),
                _ => (f, f.crowded_end(r)),
            })
            .collect();
        fam.check(&mut work, &values, choices[0], true, derived)
            .map_err(|e| corner_error(e, &values, fam.vehicle_name(choices[0])))?;
    }
    let low: Vec<_> = fam.ranges.iter().map(|&(f, [lo, _])| (f, lo)).collect();
    fam.instantiate_with(&low, choices[0], derived)
}

impl Family {
    /// The name of vehicle `i`, if there is one.
    fn vehicle_name(&self, i: Option<usize>) -> Option<&str> {
        i.and_then(|i| self.vehicles.get(i))
            .map(|v| v.name.as_str())
    }
}

/// `e`, said of the family's corner `values` (flown by `vehicle`).
fn corner_error(
    mut e: ScenarioError,
    values: &[(FamilyField, f64)],
    vehicle: Option<&str>,
) -> ScenarioError {
    let mut at: Vec<String> = values
        .iter()
        .map(|(f, v)| format!("{} = {v}", f.path()))
        .collect();
    if let Some(name) = vehicle {
        at.push(format!("vehicle {name:?}"));
    }
    e.reason = format!(
        "{} (at the family's corner {}: every corner of the ranges must be a valid scenario)",
        e.reason,
        at.join(", ")
    );
    e
}

/// Reads `[[family.vehicles]]` and puts the first vehicle into `table`, so
/// that the file parses as one scenario; refuses a file that also gives
/// `[uav]` or the camera's fields, a list longer than [`MAX_VEHICLES`], two
/// vehicles with one name, and vehicles with different moves.
fn vehicles(
    list: toml::Value,
    table: &mut toml::Table,
    file: &str,
) -> Result<Vec<RawVehicle>, ScenarioError> {
    let at = "family.vehicles";
    let toml::Value::Array(items) = list else {
        return Err(error(
            file,
            at,
            "must be a list of vehicles, `[[family.vehicles]]` tables".into(),
        ));
    };
    if items.is_empty() || items.len() > MAX_VEHICLES {
        return Err(error(
            file,
            at,
            format!(
                "lists {} vehicles; a family flies 1 to {MAX_VEHICLES} (a blob's envelope holds \
                 {MAX_VEHICLES})",
                items.len()
            ),
        ));
    }
    let mut out: Vec<RawVehicle> = Vec::with_capacity(items.len());
    // The first vehicle's `[uav]` and camera tables, as the file would say them.
    let mut first_tables = None;
    for (i, item) in items.iter().enumerate() {
        let at = format!("{at}[{i}]");
        let bad = |reason: String| error(file, &at, reason);
        let toml::Value::Table(mut uav) = item.clone() else {
            return Err(bad("must be a table, `[[family.vehicles]]`".into()));
        };
        let name = match uav.remove("name") {
            Some(toml::Value::String(n)) => n,
            Some(other) => return Err(bad(format!("name must be a string, not {other}"))),
            None => return Err(bad("missing field `name`".into())),
        };
        let camera: toml::Table = RawCamera::KEYS
            .iter()
            .filter_map(|&k| uav.remove(k).map(|v| (k.to_string(), v)))
            .collect();
        let v = RawVehicle {
            name,
            uav: from_table(&uav).map_err(|e| bad(e.message().to_string()))?,
            camera: from_table(&camera).map_err(|e| bad(e.message().to_string()))?,
        };
        if v.name.trim().is_empty() {
            return Err(error(
                file,
                &format!("{at}.name"),
                "must not be empty".into(),
            ));
        }
        if v.name.chars().any(char::is_control) {
            return Err(error(
                file,
                &format!("{at}.name"),
                format!(
                    "{:?} holds a control character: a name is printed in tables and logs",
                    v.name
                ),
            ));
        }
        if out.iter().any(|o| o.name == v.name) {
            return Err(error(
                file,
                &format!("{at}.name"),
                format!("{:?} names two vehicles", v.name),
            ));
        }
        if let Some(first) = out.first() {
            if first.uav.hold_action != v.uav.hold_action {
                return Err(error(
                    file,
                    &format!("{at}.hold_action"),
                    format!(
                        "{} differs from vehicle {:?}'s {}: every vehicle of a family has the \
                         same moves, so that one network flies them all",
                        v.uav.hold_action, first.name, first.uav.hold_action
                    ),
                ));
            }
        }
        first_tables.get_or_insert((uav, camera));
        out.push(v);
    }
    if table.contains_key("uav") {
        return Err(error(
            file,
            "uav",
            "a family that lists `[[family.vehicles]]` gives each vehicle there; leave `[uav]` out"
                .into(),
        ));
    }
    let Some(toml::Value::Table(sensor)) = table.get_mut("sensor") else {
        return Err(error(file, "sensor", "missing section `[sensor]`".into()));
    };
    for key in RawCamera::KEYS {
        if sensor.contains_key(key) {
            return Err(error(
                file,
                &format!("sensor.{key}"),
                "a family that lists `[[family.vehicles]]` gives the camera with each vehicle; \
                 leave it out of `[sensor]`"
                    .into(),
            ));
        }
    }
    let Some((uav, camera)) = first_tables else {
        unreachable!("the list was checked not to be empty");
    };
    sensor.extend(camera);
    table.insert("uav".to_string(), toml::Value::Table(uav));
    Ok(out)
}

fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Integer(i) => Some(*i as f64),
        toml::Value::Float(f) => Some(*f),
        _ => None,
    }
}

/// `t` read as a `T`.
fn from_table<T: serde::de::DeserializeOwned>(t: &toml::Table) -> Result<T, toml::de::Error> {
    toml::Value::Table(t.clone()).try_into()
}

/// `[lo, hi]` with finite `lo <= hi` (whole numbers for an integer field).
fn parse_range(value: &toml::Value, integer: bool) -> Result<[f64; 2], String> {
    let pair: Pair<toml::Value> = value
        .clone()
        .try_into()
        .map_err(|e: toml::de::Error| format!("must be a range `[low, high]`: {}", e.message()))?;
    let [lo, hi] = [&pair[0], &pair[1]].map(number);
    let (Some(lo), Some(hi)) = (lo, hi) else {
        return Err(format!("must be a range of two numbers, not {value}"));
    };
    if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
        return Err(format!("[{lo}, {hi}] must be finite with low <= high"));
    }
    if integer && (lo.fract() != 0.0 || hi.fract() != 0.0 || lo < 0.0 || hi > 1e6) {
        return Err(format!("[{lo}, {hi}] must be two whole numbers from 0"));
    }
    Ok([lo, hi])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::BUILTIN;

    /// A vehicle of `[[family.vehicles]]` that starts at `start_level` of
    /// 8 levels over 5-40 m (level 3 is 20 m, level 4 is 25 m).
    fn vehicle(name: &str, start_level: u32) -> String {
        format!(
            "\n[[family.vehicles]]\nname = \"{name}\"\nstep_m = 2.0\nh_min_m = 5.0\n\
             h_max_m = 40.0\nn_levels = 8\nstart_level = {start_level}\nhold_action = false\n\
             fov_half_angle_deg = 30.0\nfootprint = \"disk\"\n"
        )
    }

    /// city-fleet varying every field a family can, flown by its three
    /// vehicles and `extra`; loaded, with what its load derived.
    fn load_fleet(extra: &str) -> (Scenario, Derived) {
        let fleet = BUILTIN.iter().find(|(n, _)| *n == "city-fleet").unwrap().1;
        let text = fleet
            .replace(
                "[family.target]\n",
                "[family.target]\nspeed_min = [0.0, 0.5]\n",
            )
            .replace(
                "[family.layout]\n",
                "[family.layout]\ndynamic_speed = [0.0, 0.2]\n",
            )
            + extra;
        let table: toml::Table = toml::from_str(&text).unwrap();
        let mut derived = Derived::default();
        let s = load_with(table, "fleet.toml", &mut derived).unwrap();
        (s, derived)
    }

    #[test]
    fn a_family_load_derives_each_road_graph_and_start_rule_once_not_per_corner() {
        // 2^11 corners times 4 vehicles are checked, and the layouts probed
        // on 2 crowded corners; the corners hold 2 sides times 2 spacings,
        // and the vehicles start at 20 m (the paper's, authors-sim's, and
        // "low") or 25 m (urban-hard's).
        let (s, derived) = load_fleet(&vehicle("low", 3));
        let family = s.family.as_ref().unwrap();
        assert_eq!(family.ranges().len(), FamilyField::ALL.len());
        assert_eq!(family.vehicle_names().len(), MAX_VEHICLES);
        assert_eq!(derived.road_graphs_built(), 2 * 2);
        assert_eq!(derived.start_rules_run(), 2 * 2 * 2);

        // A fourth start altitude costs one start rule per graph, and no
        // graph.
        let (_, derived) = load_fleet(&vehicle("high", 7));
        assert_eq!(derived.road_graphs_built(), 2 * 2);
        assert_eq!(derived.start_rules_run(), 2 * 2 * 3);
    }
}
