//! A building's height from its tags.
//!
//! 1. `height`: metres, written `12`, `12.5`, `12 m` or `12m` (OSM's
//!    `Key:height` default unit). Anything else (feet, `12,5`, `~12`,
//!    `NaN`, `1e3`, a sign) is unparsable and counted; the next rule applies.
//! 2. `building:levels`: a plain number, fractional allowed (`2.5`: a
//!    mansard), times [`ImportOptions::level_height_m`].
//! 3. Otherwise [`ImportOptions::default_height_m`].
//!
//! A number that parses but gives a height outside `(0, MAX_HEIGHT_M]`
//! (`0`, `0 m`, levels `0`, `99999`) is counted as out of range and falls
//! through too. The grammar is written out (digits, optionally a point and
//! digits) rather than left to `f64::from_str`, which also takes `inf`,
//! `NaN`, exponents and signs.

use crate::elements::tag;
use crate::{HeightSource, ImportOptions, Report, MAX_HEIGHT_M};

/// `text` as a plain decimal number: one or more digits, optionally a point
/// and one or more digits, nothing else.
fn plain_number(text: &str) -> Option<f64> {
    let (whole, fraction) = match text.split_once('.') {
        Some((w, f)) => (w, Some(f)),
        None => (text, None),
    };
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    if !digits(whole) || fraction.is_some_and(|f| !digits(f)) {
        return None;
    }
    // The grammar is a subset of what `f64::from_str` reads; a very long
    // digit string gives infinity, which the range check refuses.
    text.parse().ok()
}

/// A `height` tag's value in metres, if it is written in metres.
pub fn parse_height_m(text: &str) -> Option<f64> {
    let text = text.trim();
    let number = text.strip_suffix('m').map_or(text, str::trim_end);
    plain_number(number)
}

/// A `building:levels` tag's value.
pub fn parse_levels(text: &str) -> Option<f64> {
    plain_number(text.trim())
}

fn in_range(height_m: f64) -> bool {
    height_m > 0.0 && height_m <= MAX_HEIGHT_M
}

/// The height a building with `tags` has and where it came from, counting
/// each tag that was present but unusable.
pub(crate) fn height_of(
    tags: &[(String, String)],
    opts: &ImportOptions,
    report: &mut Report,
) -> (f64, HeightSource) {
    if let Some(text) = tag(tags, "height") {
        match parse_height_m(text) {
            Some(h) if in_range(h) => return (h, HeightSource::Tag),
            Some(_) => report.height_tags_out_of_range += 1,
            None => report.height_tags_unparsable += 1,
        }
    }
    if let Some(text) = tag(tags, "building:levels") {
        match parse_levels(text).map(|levels| levels * opts.level_height_m) {
            Some(h) if in_range(h) => return (h, HeightSource::Levels),
            Some(_) => report.levels_tags_out_of_range += 1,
            None => report.levels_tags_unparsable += 1,
        }
    }
    (opts.default_height_m, HeightSource::Default)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_metres_in_the_forms_osm_uses() {
        let check = |text: &str, expected: Option<f64>| {
            assert_eq!(parse_height_m(text), expected, "{text:?}");
        };
        check("12", Some(12.0));
        check("12.5", Some(12.5));
        check("12 m", Some(12.0));
        check("12m", Some(12.0));
        check(" 7.25 m ", Some(7.25));
        check("0", Some(0.0));
        for garbage in [
            "", "m", "12 ft", "40'", "12,5", "~12", "12.", ".5", "-3", "+3", "NaN", "nan", "inf",
            "1e3", "12 mm", "twelve", "12 m m", "1 2",
        ] {
            check(garbage, None);
        }
        assert_eq!(parse_levels("2.5"), Some(2.5));
        assert_eq!(parse_levels("3 m"), None);
    }

    #[test]
    fn falls_back_tag_then_levels_then_default_and_counts_each_miss() {
        let opts = ImportOptions::default();
        let owned = |tags: &[(&str, &str)]| -> Vec<(String, String)> {
            tags.iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect()
        };
        let mut report = Report::default();
        let huge = "9".repeat(400);
        type Tags<'a> = &'a [(&'a str, &'a str)];
        let cases: [(Tags, (f64, HeightSource)); 8] = [
            (&[("height", "21.5")], (21.5, HeightSource::Tag)),
            (
                &[("height", "NaN"), ("building:levels", "4")],
                (12.0, HeightSource::Levels),
            ),
            (&[("height", "0")], (9.0, HeightSource::Default)),
            (&[("height", &huge)], (9.0, HeightSource::Default)),
            (&[("building:levels", "2.5")], (7.5, HeightSource::Levels)),
            (&[("building:levels", "0")], (9.0, HeightSource::Default)),
            (&[("building:levels", "many")], (9.0, HeightSource::Default)),
            (&[], (9.0, HeightSource::Default)),
        ];
        for (tags, expected) in cases {
            assert_eq!(
                height_of(&owned(tags), &opts, &mut report),
                expected,
                "{tags:?}"
            );
        }
        assert_eq!(report.height_tags_unparsable, 1);
        assert_eq!(report.height_tags_out_of_range, 2);
        assert_eq!(report.levels_tags_unparsable, 1);
        assert_eq!(report.levels_tags_out_of_range, 1);
    }
}
