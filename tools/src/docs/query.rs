//! The JSON side of a figure: the files read once each ([`Sources`]), the
//! path to a value in one ([`query`]), and how the value becomes text
//! ([`Format`]).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::rc::Rc;

use anyhow::{bail, Context};
use serde_json::Value;

/// How a figure's value becomes text.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Format {
    /// `.N`: a number with N decimals (`.0` for an integer).
    Fixed(usize),
    /// `pm.N`: a `{mean, ci95}` object as `mean ± ci95`, N decimals each.
    MeanCi(usize),
    /// `pct.N`: a fraction as a percentage (times 100), N decimals, no sign.
    Percent(usize),
    /// `,`: an integer with thousands separators (`9,124`).
    Thousands,
    /// `str`: a string as it is.
    Str,
}

impl Format {
    pub(super) fn parse(s: &str) -> anyhow::Result<Format> {
        let digits = |d: &str| {
            d.parse::<usize>()
                .ok()
                .filter(|&n| n <= 6)
                .with_context(|| format!("format `{s}`: `{d}` is not a number of decimals (0-6)"))
        };
        Ok(if let Some(d) = s.strip_prefix("pm.") {
            Format::MeanCi(digits(d)?)
        } else if let Some(d) = s.strip_prefix("pct.") {
            Format::Percent(digits(d)?)
        } else if let Some(d) = s.strip_prefix('.') {
            Format::Fixed(digits(d)?)
        } else if s == "," {
            Format::Thousands
        } else if s == "str" {
            Format::Str
        } else {
            bail!("unknown format `{s}`: one of `.N`, `pm.N`, `pct.N`, `,`, `str`")
        })
    }

    pub(super) fn name(&self) -> String {
        match self {
            Format::Fixed(d) => format!(".{d}"),
            Format::MeanCi(d) => format!("pm.{d}"),
            Format::Percent(d) => format!("pct.{d}"),
            Format::Thousands => ",".into(),
            Format::Str => "str".into(),
        }
    }

    pub(super) fn apply(&self, v: &Value) -> anyhow::Result<String> {
        Ok(match *self {
            Format::Fixed(d) => format!("{:.d$}", number(v)?),
            Format::MeanCi(d) => pm(v, d)?,
            Format::Percent(d) => format!("{:.d$}", 100.0 * number(v)?),
            Format::Thousands => thousands(
                v.as_u64()
                    .with_context(|| format!("`{v}` is not a non-negative integer"))?,
            ),
            Format::Str => v
                .as_str()
                .with_context(|| format!("`{v}` is not a string"))?
                .into(),
        })
    }
}

pub(super) fn number(v: &Value) -> anyhow::Result<f64> {
    v.as_f64().with_context(|| format!("`{v}` is not a number"))
}

/// `mean ± ci95` of a `{mean, ci95}` object.
pub(super) fn pm(v: &Value, d: usize) -> anyhow::Result<String> {
    let field = |k: &str| {
        v.get(k)
            .and_then(Value::as_f64)
            .with_context(|| format!("`{v}` is not a {{mean, ci95}} object"))
    };
    Ok(format!("{:.d$} ± {:.d$}", field("mean")?, field("ci95")?))
}

fn thousands(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// The value at `q` in `v`: keys separated by `.`, `[n]` indices, and
/// `[key=value]` for the element of an array whose `key` is `value`.
pub(super) fn query<'a>(v: &'a Value, q: &str) -> anyhow::Result<&'a Value> {
    let mut cur = v;
    let mut rest = q;
    let mut at = String::new();
    while !rest.is_empty() {
        if let Some(r) = rest.strip_prefix('[') {
            let end = r
                .find(']')
                .with_context(|| format!("query `{q}`: `[` with no `]` after `{at}`"))?;
            let sel = &r[..end];
            cur = if let Some((key, want)) = sel.split_once('=') {
                cur.as_array()
                    .with_context(|| format!("query `{q}`: `{at}` is not an array"))?
                    .iter()
                    .find(|e| match e.get(key) {
                        Some(Value::String(s)) => s == want,
                        // A number or boolean: `want` read as JSON.
                        Some(other) => {
                            serde_json::from_str::<Value>(want).is_ok_and(|w| &w == other)
                        }
                        None => false,
                    })
                    .with_context(|| {
                        format!("query `{q}`: no element of `{at}` has {key} = {want}")
                    })?
            } else {
                let i: usize = sel.parse().with_context(|| {
                    format!("query `{q}`: `[{sel}]` is neither an index nor key=value")
                })?;
                cur.get(i)
                    .with_context(|| format!("query `{q}`: `{at}` has no element {i}"))?
            };
            at += &format!("[{sel}]");
            rest = &r[end + 1..];
        } else {
            let r = rest.strip_prefix('.').unwrap_or(rest);
            let end = r.find(['.', '[']).unwrap_or(r.len());
            let key = &r[..end];
            if key.is_empty() {
                bail!("query `{q}`: an empty key after `{at}`");
            }
            cur = cur
                .get(key)
                .with_context(|| format!("query `{q}`: `{at}` has no field `{key}`"))?;
            if !at.is_empty() {
                at.push('.');
            }
            at += key;
            rest = &r[end..];
        }
    }
    Ok(cur)
}

/// The JSON files figures come from, read once each.
pub(super) struct Sources {
    root: PathBuf,
    cache: HashMap<String, Rc<Value>>,
}

impl Sources {
    /// Sources relative to the repository root `root`.
    pub(super) fn new(root: &Path) -> Sources {
        Sources {
            root: root.into(),
            cache: HashMap::new(),
        }
    }

    /// The JSON file `rel` (relative to the root).
    pub(super) fn json(&mut self, rel: &str) -> anyhow::Result<Rc<Value>> {
        if let Some(v) = self.cache.get(rel) {
            return Ok(v.clone());
        }
        let path = self.root.join(rel);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let v: Value = serde_json::from_str(&text)
            .with_context(|| format!("{} is not JSON", path.display()))?;
        let v = Rc::new(v);
        self.cache.insert(rel.into(), v.clone());
        Ok(v)
    }

    /// The number at `q` in the JSON file `rel`.
    pub(super) fn num(&mut self, rel: &str, q: &str) -> anyhow::Result<f64> {
        let data = self.json(rel)?;
        number(query(&data, q).with_context(|| format!("in {rel}"))?)
            .with_context(|| format!("{q} in {rel}"))
    }

    /// The value at `q` in `rel`, formatted.
    pub(super) fn fmt(&mut self, rel: &str, q: &str, f: Format) -> anyhow::Result<String> {
        let data = self.json(rel)?;
        let v = query(&data, q).with_context(|| format!("in {rel}"))?;
        f.apply(v).with_context(|| format!("{q} in {rel}"))
    }

    /// Hold `data` as the JSON file `rel`, so that tests read nothing from disk.
    #[cfg(test)]
    pub(super) fn insert(&mut self, rel: &str, data: Value) {
        self.cache.insert(rel.into(), Rc::new(data));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn queries() {
        let v = serde_json::json!({ "rows": [{ "row": "a", "v": 1 }, { "row": "b", "v": { "w": [5, 6] } }] });
        assert_eq!(
            query(&v, "rows[row=b].v.w[1]").unwrap(),
            &serde_json::json!(6)
        );
        assert_eq!(query(&v, "rows[0].v").unwrap(), &serde_json::json!(1));
        assert_eq!(
            query(&v, "rows[1].v.w").unwrap(),
            &serde_json::json!([5, 6])
        );
        for (q, err) in [
            ("rows[row=c]", "no element of `rows` has row = c"),
            ("rows[2]", "`rows` has no element 2"),
            ("rows[x", "`[` with no `]`"),
            ("rows[0].z", "`rows[0]` has no field `z`"),
            ("rows..v", "an empty key"),
        ] {
            let e = query(&v, q).unwrap_err().to_string();
            assert!(e.contains(err), "{q}: {e}");
        }
    }

    #[test]
    fn formats() {
        let f = |fmt: &str, v: Value| Format::parse(fmt).unwrap().apply(&v).unwrap();
        assert_eq!(f(".1", serde_json::json!(451.66)), "451.7");
        assert_eq!(f(".0", serde_json::json!(100)), "100");
        assert_eq!(
            f(
                "pm.1",
                serde_json::json!({ "mean": 451.66, "ci95": 7.4015 })
            ),
            "451.7 ± 7.4"
        );
        assert_eq!(f("pct.2", serde_json::json!(0.9965)), "99.65");
        assert_eq!(f(",", serde_json::json!(9124)), "9,124");
        assert_eq!(f(",", serde_json::json!(1234567)), "1,234,567");
        assert_eq!(f(",", serde_json::json!(912)), "912");
        assert_eq!(f("str", serde_json::json!("paper-n3")), "paper-n3");
    }
}
