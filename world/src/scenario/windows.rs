//! City windows: a scenario whose `[city]` table names a real map, so that
//! every episode flies a window of it of its own.
//!
//! ```toml
//! [city]
//! osm = "builtin:helsinki"        # or an .osm.pbf file's path
//! bbox = "60.1642,24.9352,60.1791,24.9534"   # the region windows come from
//! window_m = [300.0, 450.0]       # the side of an episode's square window
//! min_road_m = 4.0                # roads shorter than this are contracted
//! ```
//!
//! The file has no `[arena] side_m`, `[roads]`, buildings or `[layout]`:
//! the map gives them. At load the region is imported once (the `osm`
//! crate, then [`city_map`]); episode `seed` draws, from its own stream
//! (`derive_seed(seed, 6)`), a side uniform in `window_m` and a south-west
//! corner uniform over the places where the window lies in the region, and
//! flies what the window holds ([`CityWindows::crop`]): the roads clipped
//! to it (a road crossing the edge ends there), their largest connected
//! part with short roads contracted again, and every building whose
//! bounding box meets it, whole. A window whose roads are fewer than
//! [`MIN_WINDOW_ROADS`] or that leaves the UAV no clear start is drawn
//! again, up to [`WINDOW_ATTEMPTS`] times; load checks that
//! [`WINDOW_PROBES`] episodes find one, and an episode that does not flies
//! the first probe's window.
//!
//! A relative `osm` path is read from the folder of the scenario file.

use std::path::Path;
use std::sync::Arc;

use nalgebra::Vector2;

use super::raw::{Pair, RawPolygon, RawScenario};
use super::{error, Scenario, ScenarioError};
use crate::city::{city_map, contract_roads, CityMap, CityOptions};
use crate::rng::{derive_seed, Rng};

/// Fewest roads a window must hold to be flown.
pub const MIN_WINDOW_ROADS: usize = 8;

/// Windows an episode draws before it flies the first probe's.
pub const WINDOW_ATTEMPTS: u32 = 64;

/// Episodes whose windows load draws, to check that windows can be found.
pub const WINDOW_PROBES: u64 = 8;

/// The seed stream of an episode's window (see `crate::rng::stream`).
const WINDOW_STREAM: u64 = 6;

/// A map and the windows its episodes fly.
#[derive(Debug, PartialEq)]
pub struct CityWindows {
    /// The whole region, in metres from its south-west corner.
    pub map: CityMap,
    /// The range of a window's side, metres.
    pub window_m: [f64; 2],
    /// Roads shorter than this are contracted, metres.
    pub min_road_m: f64,
    /// Where the map came from (`osm` as the file gives it).
    pub source: String,
    /// The file's other settings, with a placeholder arena and roads.
    raw: RawScenario,
    file: String,
    /// The first probe's window: `(side, corner)`.
    fallback: (f64, Vector2<f64>),
}

/// Load a scenario with a `[city]` table.
pub(super) fn load(mut table: toml::Table, file: &str) -> Result<Scenario, ScenarioError> {
    let Some(toml::Value::Table(city)) = table.remove("city") else {
        return Err(error(file, "city", "must be a table".into()));
    };
    let get_str = |key: &str| -> Result<String, ScenarioError> {
        match city.get(key) {
            Some(toml::Value::String(s)) => Ok(s.clone()),
            _ => Err(error(
                file,
                &format!("city.{key}"),
                "must be a string".into(),
            )),
        }
    };
    for key in city.keys() {
        if !["osm", "bbox", "window_m", "min_road_m"].contains(&key.as_str()) {
            return Err(error(
                file,
                &format!("city.{key}"),
                "unknown key (a [city] table has osm, bbox, window_m, min_road_m)".into(),
            ));
        }
    }
    let source = get_str("osm")?;
    let bbox: osm::Bbox = get_str("bbox")?
        .parse()
        .map_err(|e: osm::BboxError| error(file, "city.bbox", e.to_string()))?;
    let window_m = match city.get("window_m") {
        Some(toml::Value::Array(a)) if a.len() == 2 => {
            let f = |v: &toml::Value| v.as_float().or_else(|| v.as_integer().map(|i| i as f64));
            match (f(&a[0]), f(&a[1])) {
                (Some(lo), Some(hi)) => [lo, hi],
                _ => return Err(error(file, "city.window_m", "must be two numbers".into())),
            }
        }
        _ => {
            return Err(error(
                file,
                "city.window_m",
                "must be [min, max], the side of a window in metres".into(),
            ))
        }
    };
    let min_road_m = match city.get("min_road_m") {
        None => CityOptions::default().min_road_m,
        Some(v) => v
            .as_float()
            .or_else(|| v.as_integer().map(|i| i as f64))
            .ok_or_else(|| error(file, "city.min_road_m", "must be a number".into()))?,
    };
    for key in ["roads", "obstacles", "polygons", "layout", "family"] {
        if table.contains_key(key) {
            return Err(error(
                file,
                key,
                "a [city] scenario takes its roads and buildings from the map".into(),
            ));
        }
    }
    let base = Path::new(file).parent().unwrap_or(Path::new(""));
    let imported = crate::city::import(&source, base, &bbox)
        .map_err(|e| error(file, "city.osm", e.to_string()))?;
    let map = city_map(&imported, &CityOptions { min_road_m })
        .map_err(|e| error(file, "city", e.to_string()))?;
    let [w, h] = map.size_m;
    let ok = window_m[0].is_finite()
        && window_m[0] >= 50.0
        && window_m[0] <= window_m[1]
        && window_m[1] <= w.min(h);
    if !ok {
        return Err(error(
            file,
            "city.window_m",
            format!(
                "{window_m:?} must be [min, max] with 50 <= min <= max <= {:.0} (the region is {w:.0} x {h:.0} m)",
                w.min(h)
            ),
        ));
    }
    // The other settings, checked as a scenario over the first window
    // (placeholder arena and roads until then).
    table
        .entry("arena")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()))
        .as_table_mut()
        .ok_or_else(|| error(file, "arena", "must be a table".into()))?
        .insert("side_m".into(), window_m[0].into());
    table.insert("roads".into(), toml::Value::Table(toml::Table::new()));
    let raw: RawScenario = toml::Value::Table(table)
        .try_into()
        .map_err(|e: toml::de::Error| error(file, "", e.to_string().trim_end().to_string()))?;
    // Every window's roads are at least `min_road_m` long (the contraction),
    // and no longer: so the target's top speed must stay below it, not
    // below whatever roads one window happens to hold.
    if raw.target.speed_max.partial_cmp(&min_road_m) != Some(std::cmp::Ordering::Less) {
        return Err(error(
            file,
            "target.speed_max",
            format!(
                "{} is not below the shortest road's length a window may have, city.min_road_m = {min_road_m}",
                raw.target.speed_max
            ),
        ));
    }
    let mut windows = CityWindows {
        map,
        window_m,
        min_road_m,
        source,
        raw,
        file: file.to_string(),
        fallback: (0.0, Vector2::zeros()),
    };
    let mut first_error = None;
    let found = (0..WINDOW_PROBES).find_map(|probe| {
        let mut rng = Rng::new(derive_seed(probe, WINDOW_STREAM));
        (0..WINDOW_ATTEMPTS).find_map(|_| {
            let window = windows.draw(&mut rng);
            match windows.crop(window) {
                Ok(s) => Some((window, s)),
                Err(e) => {
                    first_error.get_or_insert(e);
                    None
                }
            }
        })
    });
    let Some((window, mut s)) = found else {
        let why = first_error.map_or_else(String::new, |e| format!(": {e}"));
        return Err(error(
            file,
            "city",
            format!("no window of the map could be flown in {WINDOW_PROBES} x {WINDOW_ATTEMPTS} draws{why}"),
        ));
    };
    windows.fallback = window;
    s.windows = Some(Arc::new(windows));
    Ok(s)
}

impl CityWindows {
    /// A window's side and south-west corner from `rng`.
    fn draw(&self, rng: &mut Rng) -> (f64, Vector2<f64>) {
        let [lo, hi] = self.window_m;
        let side = rng.range_f64(lo, hi);
        let [w, h] = self.map.size_m;
        let corner = Vector2::new(rng.range_f64(0.0, w - side), rng.range_f64(0.0, h - side));
        (side, corner)
    }

    /// Episode `seed`'s scenario: its window of the map.
    pub fn episode(self: &Arc<Self>, seed: u64) -> Scenario {
        let mut rng = Rng::new(derive_seed(seed, WINDOW_STREAM));
        let s = (0..WINDOW_ATTEMPTS)
            .find_map(|_| self.crop(self.draw(&mut rng)).ok())
            .or_else(|| self.crop(self.fallback).ok())
            .unwrap_or_else(|| unreachable!("load flew the fallback window"));
        Scenario {
            windows: Some(Arc::clone(self)),
            ..s
        }
    }

    /// The scenario of the window with side `side` and south-west corner
    /// `corner` (metres in the region), or why it cannot be flown.
    pub fn crop(&self, (side, corner): (f64, Vector2<f64>)) -> Result<Scenario, ScenarioError> {
        let map = &self.map;
        let inside = |p: Vector2<f64>| {
            let q = p - corner;
            q.x >= 0.0 && q.y >= 0.0 && q.x <= side && q.y <= side
        };
        let mut nodes: Vec<Vector2<f64>> = Vec::new();
        let mut index = vec![usize::MAX; map.nodes.len()];
        let mut edges = Vec::new();
        let mut node_of = |i: usize, nodes: &mut Vec<Vector2<f64>>| {
            if index[i] == usize::MAX {
                index[i] = nodes.len();
                nodes.push(map.nodes[i] - corner);
            }
            index[i]
        };
        for e in &map.edges {
            let (p, q) = (map.nodes[e.a], map.nodes[e.b]);
            let Some((t0, t1)) = clip(p - corner, q - corner, side) else {
                continue;
            };
            let at = |t: f64| {
                let v = (p - corner) + (q - p) * t;
                Vector2::new(v.x.clamp(0.0, side), v.y.clamp(0.0, side))
            };
            let a = match t0 == 0.0 && inside(p) {
                true => node_of(e.a, &mut nodes),
                false => {
                    nodes.push(at(t0));
                    nodes.len() - 1
                }
            };
            let b = match t1 == 1.0 && inside(q) {
                true => node_of(e.b, &mut nodes),
                false => {
                    nodes.push(at(t1));
                    nodes.len() - 1
                }
            };
            edges.push((a, b));
        }
        let (nodes, edges) = largest_part(nodes, edges);
        let (nodes, edges) = contract_roads(nodes, edges, self.min_road_m);
        if edges.len() < MIN_WINDOW_ROADS {
            return Err(error(
                &self.file,
                "city",
                format!(
                    "the window holds {} roads, fewer than {MIN_WINDOW_ROADS}",
                    edges.len()
                ),
            ));
        }
        let polygons = map
            .prisms
            .iter()
            .filter(|p| {
                let (lo, hi) = p.bounds();
                let (lo, hi) = (lo - corner, hi - corner);
                hi.x >= 0.0 && hi.y >= 0.0 && lo.x <= side && lo.y <= side
                    // Validation keeps outlines within one side of the arena.
                    && lo.x >= -side && lo.y >= -side && hi.x <= 2.0 * side && hi.y <= 2.0 * side
            })
            .map(|p| RawPolygon {
                outline: p
                    .outline()
                    .iter()
                    .map(|v| Pair([v.x - corner.x, v.y - corner.y]))
                    .collect(),
                height_m: p.height_m(),
            })
            .collect();
        let mut raw = self.raw.clone();
        raw.arena.side_m = side;
        raw.roads.nodes = Some(nodes.iter().map(|v| Pair([v.x, v.y])).collect());
        raw.roads.edges = Some(edges.iter().map(|&(a, b)| Pair([a, b])).collect());
        raw.polygons = polygons;
        let mut v = super::validate::Validator {
            file: &self.file,
            error: None,
        };
        let s = raw.validate(&mut v, &self.file, false);
        match (v.error, s) {
            (Some(e), _) => Err(e),
            (None, Some(s)) => Ok(s),
            (None, None) => Err(error(&self.file, "city", "invalid window".into())),
        }
    }
}

/// The part `[t0, t1]` of the segment `p -> q` inside `[0, side]^2`
/// (Liang-Barsky), or `None` when none is, or only a point.
fn clip(p: Vector2<f64>, q: Vector2<f64>, side: f64) -> Option<(f64, f64)> {
    let d = q - p;
    let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
    // Each edge of the square as `dir * t <= room`.
    for (dir, room) in [
        (-d.x, p.x),
        (d.x, side - p.x),
        (-d.y, p.y),
        (d.y, side - p.y),
    ] {
        if dir == 0.0 {
            if room < 0.0 {
                return None;
            }
        } else if dir < 0.0 {
            t0 = t0.max(room / dir);
        } else {
            t1 = t1.min(room / dir);
        }
    }
    (t0 < t1).then_some((t0, t1))
}

/// The largest connected part of a road graph (by nodes; the first on a
/// tie), renumbered.
fn largest_part(
    nodes: Vec<Vector2<f64>>,
    edges: Vec<(usize, usize)>,
) -> (Vec<Vector2<f64>>, Vec<(usize, usize)>) {
    let n = nodes.len();
    let mut adjacency = vec![Vec::new(); n];
    for &(a, b) in &edges {
        adjacency[a].push(b);
        adjacency[b].push(a);
    }
    let mut part = vec![usize::MAX; n];
    let mut sizes = Vec::new();
    for start in 0..n {
        if part[start] != usize::MAX || adjacency[start].is_empty() {
            continue;
        }
        let id = sizes.len();
        let mut stack = vec![start];
        part[start] = id;
        let mut size = 0;
        while let Some(x) = stack.pop() {
            size += 1;
            for &y in &adjacency[x] {
                if part[y] == usize::MAX {
                    part[y] = id;
                    stack.push(y);
                }
            }
        }
        sizes.push(size);
    }
    let Some(best) = (0..sizes.len()).max_by(|&i, &j| sizes[i].cmp(&sizes[j]).then(j.cmp(&i)))
    else {
        return (Vec::new(), Vec::new());
    };
    let mut index = vec![usize::MAX; n];
    let mut kept = Vec::new();
    let mut out = Vec::new();
    for &(a, b) in &edges {
        if part[a] != best {
            continue;
        }
        let mut id = |x: usize| {
            if index[x] == usize::MAX {
                index[x] = kept.len();
                kept.push(nodes[x]);
            }
            index[x]
        };
        let (a, b) = (id(a), id(b));
        out.push((a, b));
    }
    (kept, out)
}
