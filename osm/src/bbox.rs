//! The window a city is cut from: a latitude/longitude box, its text form
//! and its checks.

use std::fmt;
use std::str::FromStr;

use crate::projection::Projection;

/// The largest window side, metres. Past a few km the equirectangular
/// projection's error grows (0.14 % at 10 km and 60°, see
/// [`crate::projection`]) and a window holds more than an arena needs.
pub const MAX_WINDOW_SIDE_M: f64 = 10_000.0;

/// A window in WGS 84 degrees: `south <= lat <= north`, `west <= lon <= east`
/// (edges included).
///
/// Its text form is `"south,west,north,east"` (`"LAT,LON,LAT,LON"`: the
/// south-west corner, then the north-east one), parsed by [`FromStr`] and
/// written by [`Display`](fmt::Display). Windows across the antimeridian
/// (`west > east`) are not supported.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bbox {
    /// Southern edge, degrees of latitude.
    pub south: f64,
    /// Western edge, degrees of longitude.
    pub west: f64,
    /// Northern edge, degrees of latitude.
    pub north: f64,
    /// Eastern edge, degrees of longitude.
    pub east: f64,
}

/// Why a window was refused.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum BboxError {
    /// The text is not four comma-separated fields.
    NotFourNumbers {
        /// How many fields it has.
        found: usize,
    },
    /// A field is not a decimal number.
    NotANumber {
        /// The field (`south`, `west`, `north`, `east`).
        field: &'static str,
        /// Its text.
        text: String,
    },
    /// A field is NaN or infinite.
    NonFinite {
        /// The field.
        field: &'static str,
    },
    /// A latitude lies outside ±90°.
    LatitudeOutOfRange {
        /// The field.
        field: &'static str,
        /// Its value, degrees.
        value: f64,
    },
    /// A longitude lies outside ±180°.
    LongitudeOutOfRange {
        /// The field.
        field: &'static str,
        /// Its value, degrees.
        value: f64,
    },
    /// The southern edge is not below the northern one.
    SouthNotBelowNorth {
        /// Southern edge, degrees.
        south: f64,
        /// Northern edge, degrees.
        north: f64,
    },
    /// The western edge is not west of the eastern one.
    WestNotBelowEast {
        /// Western edge, degrees.
        west: f64,
        /// Eastern edge, degrees.
        east: f64,
    },
    /// A side is longer than [`MAX_WINDOW_SIDE_M`].
    TooLarge {
        /// Width, metres.
        width_m: f64,
        /// Height, metres.
        height_m: f64,
        /// The cap, metres.
        max_m: f64,
    },
}

const FIELDS: [&str; 4] = ["south", "west", "north", "east"];

impl Bbox {
    /// The same checks as [`FromStr`], on a window built in code.
    pub fn validate(&self) -> Result<(), BboxError> {
        let values = [self.south, self.west, self.north, self.east];
        for (field, value) in FIELDS.into_iter().zip(values) {
            if !value.is_finite() {
                return Err(BboxError::NonFinite { field });
            }
        }
        for (field, value) in [("south", self.south), ("north", self.north)] {
            if !(-90.0..=90.0).contains(&value) {
                return Err(BboxError::LatitudeOutOfRange { field, value });
            }
        }
        for (field, value) in [("west", self.west), ("east", self.east)] {
            if !(-180.0..=180.0).contains(&value) {
                return Err(BboxError::LongitudeOutOfRange { field, value });
            }
        }
        if self.south >= self.north {
            return Err(BboxError::SouthNotBelowNorth {
                south: self.south,
                north: self.north,
            });
        }
        if self.west >= self.east {
            return Err(BboxError::WestNotBelowEast {
                west: self.west,
                east: self.east,
            });
        }
        let [width_m, height_m] = self.size_m();
        if width_m > MAX_WINDOW_SIDE_M || height_m > MAX_WINDOW_SIDE_M {
            return Err(BboxError::TooLarge {
                width_m,
                height_m,
                max_m: MAX_WINDOW_SIDE_M,
            });
        }
        Ok(())
    }

    /// The window's width and height in its local metres.
    pub fn size_m(&self) -> [f64; 2] {
        Projection::new(self).to_local(self.north, self.east)
    }

    /// Whether `(lat, lon)` lies in the window, edges included.
    pub fn contains(&self, lat: f64, lon: f64) -> bool {
        (self.south..=self.north).contains(&lat) && (self.west..=self.east).contains(&lon)
    }
}

impl FromStr for Bbox {
    type Err = BboxError;

    fn from_str(text: &str) -> Result<Bbox, BboxError> {
        let fields: Vec<&str> = text.split(',').collect();
        if fields.len() != 4 {
            return Err(BboxError::NotFourNumbers {
                found: fields.len(),
            });
        }
        let mut values = [0.0; 4];
        for ((value, field), text) in values.iter_mut().zip(FIELDS).zip(fields) {
            *value = text
                .trim()
                .parse::<f64>()
                .map_err(|_| BboxError::NotANumber {
                    field,
                    text: text.trim().to_owned(),
                })?;
        }
        let [south, west, north, east] = values;
        let bbox = Bbox {
            south,
            west,
            north,
            east,
        };
        bbox.validate()?;
        Ok(bbox)
    }
}

impl fmt::Display for Bbox {
    /// `south,west,north,east`, the form [`FromStr`] reads.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{},{},{},{}",
            self.south, self.west, self.north, self.east
        )
    }
}

impl fmt::Display for BboxError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BboxError::NotFourNumbers { found } => write!(
                f,
                "a window is four numbers south,west,north,east (degrees); found {found} fields"
            ),
            BboxError::NotANumber { field, text } => {
                write!(f, "the window's {field} edge {text:?} is not a number")
            }
            BboxError::NonFinite { field } => {
                write!(f, "the window's {field} edge is not a finite number")
            }
            BboxError::LatitudeOutOfRange { field, value } => write!(
                f,
                "the window's {field} edge {value}° is not a latitude (-90 to 90)"
            ),
            BboxError::LongitudeOutOfRange { field, value } => write!(
                f,
                "the window's {field} edge {value}° is not a longitude (-180 to 180)"
            ),
            BboxError::SouthNotBelowNorth { south, north } => write!(
                f,
                "the window's south edge {south}° is not below its north edge {north}°"
            ),
            BboxError::WestNotBelowEast { west, east } => write!(
                f,
                "the window's west edge {west}° is not west of its east edge {east}° \
                 (windows across the antimeridian are not supported)"
            ),
            BboxError::TooLarge {
                width_m,
                height_m,
                max_m,
            } => write!(
                f,
                "the window is {width_m:.0} m x {height_m:.0} m; a side may be {max_m:.0} m at most"
            ),
        }
    }
}

impl std::error::Error for BboxError {}

#[cfg(test)]
mod tests {
    use super::*;

    /// Parses `input` and compares the result (or the error) with `expected`.
    fn check(input: &str, expected: Result<[f64; 4], BboxError>) {
        let parsed = input
            .parse::<Bbox>()
            .map(|b| [b.south, b.west, b.north, b.east]);
        assert_eq!(parsed, expected, "input {input:?}");
    }

    #[test]
    fn parses_four_numbers_south_west_north_east() {
        check("60.16,24.93,60.17,24.95", Ok([60.16, 24.93, 60.17, 24.95]));
        check(
            " 60.16 , 24.93,60.17 ,24.95 ",
            Ok([60.16, 24.93, 60.17, 24.95]),
        );
        check(
            "-33.9,151.2,-33.89,151.21",
            Ok([-33.9, 151.2, -33.89, 151.21]),
        );
    }

    #[test]
    fn refuses_anything_else_with_the_reason() {
        check("", Err(BboxError::NotFourNumbers { found: 1 }));
        check("1,2,3", Err(BboxError::NotFourNumbers { found: 3 }));
        check("1,2,3,4,5", Err(BboxError::NotFourNumbers { found: 5 }));
        check(
            "60.16,24.93,north,24.95",
            Err(BboxError::NotANumber {
                field: "north",
                text: "north".into(),
            }),
        );
        check(
            "60.16,,60.17,24.95",
            Err(BboxError::NotANumber {
                field: "west",
                text: String::new(),
            }),
        );
        check(
            "NaN,24.93,60.17,24.95",
            Err(BboxError::NonFinite { field: "south" }),
        );
        check(
            "60.16,24.93,60.17,inf",
            Err(BboxError::NonFinite { field: "east" }),
        );
        check(
            "60.16,24.93,90.5,24.95",
            Err(BboxError::LatitudeOutOfRange {
                field: "north",
                value: 90.5,
            }),
        );
        check(
            "60.16,-180.01,60.17,24.95",
            Err(BboxError::LongitudeOutOfRange {
                field: "west",
                value: -180.01,
            }),
        );
        check(
            "60.17,24.93,60.17,24.95",
            Err(BboxError::SouthNotBelowNorth {
                south: 60.17,
                north: 60.17,
            }),
        );
        check(
            "60.16,179.9,60.17,-179.9",
            Err(BboxError::WestNotBelowEast {
                west: 179.9,
                east: -179.9,
            }),
        );
        let err = "60.0,24.0,60.2,24.1".parse::<Bbox>().unwrap_err();
        assert!(
            matches!(err, BboxError::TooLarge { height_m, max_m, .. }
                if height_m > 22_000.0 && max_m == MAX_WINDOW_SIDE_M),
            "{err:?}"
        );
        assert!(err.to_string().contains("10000 m at most"), "{err}");
    }

    #[test]
    fn displays_the_form_it_parses() {
        let b: Bbox = "60.16,24.93,60.17,24.95".parse().unwrap();
        assert_eq!(b.to_string(), "60.16,24.93,60.17,24.95");
        assert_eq!(b.to_string().parse::<Bbox>().unwrap(), b);
    }
}
