//! From degrees to the window's local metres.
//!
//! An equirectangular projection about the window's centre latitude `φ0`:
//!
//! ```text
//! x = (lon - west)  · N(φ0) · cos φ0 · π/180      (east)
//! y = (lat - south) · M(φ0) · π/180               (north)
//! ```
//!
//! with `M` and `N` the WGS 84 meridional and prime-vertical radii of
//! curvature at `φ0`, so distances are right at the centre to within the
//! ellipsoid's own accuracy. It is linear in degrees, so the window maps to
//! the rectangle `[0, w] × [0, h]` exactly and a point is inside the window
//! in degrees if and only if it is inside the rectangle in metres (both
//! tests round the same way).
//!
//! **Error bound.** The true east-west scale at latitude `φ` is
//! `N(φ) cos φ`; using `φ0`'s everywhere makes east-west distances wrong by
//! a relative `≈ tan|φ0| · |φ - φ0|` (radians), at most
//! `tan|φ0| · h / (2 M)` at the window's north and south edges; the
//! north-south scale's change with latitude is a second-order `≈ 3 e² sin 2φ0
//! · |φ - φ0| / 2`, under 1e-5 for the windows allowed here. For the
//! largest window allowed ([`crate::MAX_WINDOW_SIDE_M`], 10 km) at
//! Helsinki's 60.2° this is `1.75 · 5 km / 6 384 km ≈ 0.14 %`, 14 m across
//! 10 km at the window's top and bottom edges; for the 400 m windows a
//! tracking arena uses, `0.005 %` (2 cm). [`Projection::max_relative_error`]
//! computes it for any window.

use crate::Bbox;

/// WGS 84 semi-major axis, metres.
const WGS84_A_M: f64 = 6_378_137.0;
/// WGS 84 first eccentricity squared, `f (2 - f)` with `f = 1/298.257223563`.
const WGS84_E2: f64 = 6.694_379_990_141_3e-3;

/// The window's local frame: metres east and north of its south-west corner.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Projection {
    south: f64,
    west: f64,
    /// Metres per degree of latitude at the centre latitude.
    m_per_deg_lat: f64,
    /// Metres per degree of longitude at the centre latitude.
    m_per_deg_lon: f64,
    /// Half the window's height in radians of latitude.
    half_height_rad: f64,
    centre_lat_rad: f64,
}

impl Projection {
    /// The projection about `bbox`'s centre latitude. `bbox` need not be
    /// validated, but the numbers mean something only for a valid one.
    pub fn new(bbox: &Bbox) -> Projection {
        let centre_lat_rad = (0.5 * (bbox.south + bbox.north)).to_radians();
        let sin2 = centre_lat_rad.sin().powi(2);
        let w = 1.0 - WGS84_E2 * sin2;
        let meridional_m = WGS84_A_M * (1.0 - WGS84_E2) / (w * w.sqrt());
        let prime_vertical_m = WGS84_A_M / w.sqrt();
        let rad_per_deg = std::f64::consts::PI / 180.0;
        Projection {
            south: bbox.south,
            west: bbox.west,
            m_per_deg_lat: meridional_m * rad_per_deg,
            // Positive: a valid window's centre latitude is strictly inside ±90°.
            m_per_deg_lon: prime_vertical_m * centre_lat_rad.cos() * rad_per_deg,
            half_height_rad: 0.5 * (bbox.north - bbox.south).to_radians(),
            centre_lat_rad,
        }
    }

    /// `[x, y]` in metres east and north of the south-west corner.
    pub fn to_local(&self, lat: f64, lon: f64) -> [f64; 2] {
        [
            (lon - self.west) * self.m_per_deg_lon,
            (lat - self.south) * self.m_per_deg_lat,
        ]
    }

    /// Degrees of latitude and longitude for `metres` (used to widen a
    /// window by a margin).
    pub fn degrees_for(&self, metres: f64) -> (f64, f64) {
        // At a pole a degree of longitude has no length: any longitude is near.
        let dlon = if self.m_per_deg_lon > 0.0 {
            metres / self.m_per_deg_lon
        } else {
            360.0
        };
        (metres / self.m_per_deg_lat, dlon)
    }

    /// The projection's worst relative error on an east-west distance inside
    /// the window, `tan|φ0| · Δφ/2` (see the module docs).
    pub fn max_relative_error(&self) -> f64 {
        self.centre_lat_rad.tan().abs() * self.half_height_rad
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn window(south: f64, west: f64, north: f64, east: f64) -> Bbox {
        Bbox {
            south,
            west,
            north,
            east,
        }
    }

    #[test]
    fn a_degree_has_the_textbook_length_at_the_equator_and_at_sixty_north() {
        // One degree of latitude is 110.574 km at the equator and 111.412 km
        // at 60°; one of longitude 111.320 km and 55.800 km (WGS 84 tables).
        let p = Projection::new(&window(-0.001, 0.0, 0.001, 0.001));
        let [x, y] = p.to_local(0.0, 1.0);
        assert!((x - 111_319.5).abs() < 1.0, "{x}");
        assert!((y - 110_574.3 * 0.001).abs() < 0.01, "{y}");
        let p = Projection::new(&window(59.999, 0.0, 60.001, 0.001));
        let [x, y] = p.to_local(60.999, 1.0);
        assert!((x - 55_800.0).abs() < 5.0, "{x}");
        assert!((y - 111_412.0).abs() < 5.0, "{y}");
    }

    #[test]
    fn the_window_maps_onto_its_rectangle() {
        let b = window(60.16, 24.93, 60.17, 24.95);
        let p = Projection::new(&b);
        assert_eq!(p.to_local(b.south, b.west), [0.0, 0.0]);
        let [w, h] = p.to_local(b.north, b.east);
        assert!(w > 1100.0 && w < 1120.0, "{w}");
        assert!(h > 1110.0 && h < 1116.0, "{h}");
        // 15 cm per km at this size: the bound the module docs derive.
        assert!(
            p.max_relative_error() < 1.6e-4,
            "{}",
            p.max_relative_error()
        );
    }
}
