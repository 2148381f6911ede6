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
//! flies the scenario with those values ([`Family::episode`]). The vehicle,
//! the camera, the reward and the episode length never vary: a policy's
//! envelope and its action set hold for the whole family.
//!
//! Validation at load: every corner of the box of ranges (each field at its
//! low or high end, the others likewise) must be a valid scenario, which
//! covers every draw for the checks that are monotone or linear in these
//! fields (all of them but one); the one that is not, whether the buildings
//! can be placed, is probed as a fixed scenario's layout is, on the corner
//! that asks the most room (smallest arena, most buildings, longest tracks,
//! the most of them moving), with both lattice spacings.

use std::sync::Arc;

use base::rng::{derive_seed, Rng};

use super::{Pair, RawScenario, Scenario, ScenarioError, Validator};

/// The seed stream of an episode's family draw (the world's layout, target
/// and sensor streams are 1, 2 and 3).
const FAMILY_STREAM: u64 = 4;

/// Most fields a family varies: every corner of its box is validated at
/// load, `2^MAX` of them.
const MAX_FIELDS: usize = FamilyField::ALL.len();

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
    /// The file's scenario, each varied field at its range's low end.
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

    /// The values episode `seed` draws, in draw order.
    pub fn draw(&self, seed: u64) -> Vec<(FamilyField, f64)> {
        let mut rng = Rng::new(derive_seed(seed, FAMILY_STREAM));
        self.ranges
            .iter()
            .map(|&(f, [lo, hi])| {
                let v = if f.is_integer() {
                    lo + rng.below((hi - lo) as u64 + 1) as f64
                } else {
                    rng.range_f64(lo, hi)
                };
                (f, v)
            })
            .collect()
    }

    /// The scenario episode `seed` flies: the family's own draw, its values
    /// in [`Scenario::drawn`].
    ///
    /// Every draw is valid when the corners are (load checked them) except
    /// through a layout that cannot be placed, which the episode handles as
    /// any random layout's (`env::episode_layout`); so the fallback below,
    /// the family's low corner, which load validated, is never expected to
    /// run, and keeps a reset from failing should it.
    pub fn episode(self: &Arc<Self>, seed: u64) -> Scenario {
        let drawn = self.draw(seed);
        match self.instantiate(&drawn, false) {
            Ok(s) => s,
            Err(_) => {
                let low: Vec<_> = self.ranges.iter().map(|&(f, [lo, _])| (f, lo)).collect();
                self.instantiate(&low, false)
                    .unwrap_or_else(|_| unreachable!("load validated the low corner"))
            }
        }
    }

    /// The scenario with `values`; layouts probed only if `probe`.
    fn instantiate(
        self: &Arc<Self>,
        values: &[(FamilyField, f64)],
        probe: bool,
    ) -> Result<Scenario, ScenarioError> {
        let mut raw = self.raw.clone();
        for &(f, v) in values {
            f.set(&mut raw, v);
        }
        let mut s = validate_raw(raw, &self.file, probe)?;
        s.family = Some(Arc::clone(self));
        s.drawn = values.to_vec();
        Ok(s)
    }
}

fn validate_raw(raw: RawScenario, file: &str, probe: bool) -> Result<Scenario, ScenarioError> {
    let mut v = Validator { file, error: None };
    let s = raw.validate(&mut v, file, probe);
    match (v.error, s) {
        (Some(e), _) => Err(e),
        (None, Some(s)) => Ok(s),
        (None, None) => Err(error(file, "", "invalid scenario".into())),
    }
}

fn error(file: &str, field: &str, reason: String) -> ScenarioError {
    ScenarioError {
        file: file.to_string(),
        field: field.to_string(),
        reason,
    }
}

/// Reads a scenario with a `[family]` table from `table` (the whole file),
/// validates the family, and returns the scenario of its low corner with
/// the family attached.
pub(super) fn load(mut table: toml::Table, file: &str) -> Result<Scenario, ScenarioError> {
    let Some(family) = table.remove("family") else {
        return Err(error(file, "family", "missing".into()));
    };
    let toml::Value::Table(family) = family else {
        return Err(error(file, "family", "must be a table of sections".into()));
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
    if ranges.is_empty() {
        return Err(error(
            file,
            "family",
            "varies nothing: give at least one range".into(),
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
        raw,
        file: file.to_string(),
    });

    // Every corner, without layout probes; then the crowded corners with.
    let k = fam.ranges.len();
    for corner in 0..(1u32 << k) {
        let values: Vec<(FamilyField, f64)> = fam
            .ranges
            .iter()
            .enumerate()
            .map(|(i, &(f, [lo, hi]))| (f, if corner >> i & 1 == 1 { hi } else { lo }))
            .collect();
        fam.instantiate(&values, false)
            .map_err(|e| corner_error(e, &values))?;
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
        fam.instantiate(&values, true)
            .map_err(|e| corner_error(e, &values))?;
    }
    let low: Vec<_> = fam.ranges.iter().map(|&(f, [lo, _])| (f, lo)).collect();
    fam.instantiate(&low, false)
}

/// `e`, said of the family's corner `values`.
fn corner_error(mut e: ScenarioError, values: &[(FamilyField, f64)]) -> ScenarioError {
    let at: Vec<String> = values
        .iter()
        .map(|(f, v)| format!("{} = {v}", f.path()))
        .collect();
    e.reason = format!(
        "{} (at the family's corner {}: every corner of the ranges must be a valid scenario)",
        e.reason,
        at.join(", ")
    );
    e
}

fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Integer(i) => Some(*i as f64),
        toml::Value::Float(f) => Some(*f),
        _ => None,
    }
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
