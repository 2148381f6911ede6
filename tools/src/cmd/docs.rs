//! `tfdqn docs`: the figures in the docs, rendered from the JSON files of
//! the commands that measured them.
//!
//! A figure is written once, by the command that measured it (`tfdqn eval
//! --json`, `tfdqn reproduce`, `tfdqn export`); the markdown marks where it
//! appears, and `tfdqn docs --check` fails when the text there is not what
//! the data gives. `--write` puts the data's text in place. Three forms,
//! described for readers in `docs/figures.md`:
//!
//! - an inline figure, on one line:
//!   `<!-- fig SOURCE QUERY FORMAT -->TEXT<!-- /fig -->`, where SOURCE is a
//!   JSON file relative to the repository root, QUERY a path into it
//!   (`rows[row=paper-n3].ours.visible_steps`: keys, `[n]` indices, and
//!   `[key=value]` to pick the element of an array whose `key` is `value`),
//!   and FORMAT one of [`Format`];
//! - a generated block: the lines between
//!   `<!-- generated: tfdqn docs NAME (from SOURCES) -->` and
//!   `<!-- end generated -->`, rendered by the renderer NAME of [`RENDERERS`]
//!   (SOURCES must be the renderer's own list, so the marker says truly where
//!   the block comes from);
//! - a generated file: `docs/results/table.md`, rendered whole from
//!   `docs/results/table.json` by [`render_table_md`], the renderer
//!   `tfdqn reproduce` writes its own `table.md` with.
//!
//! Markers inside fenced code blocks are text, not markers.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::rc::Rc;

use anyhow::{bail, Context};
use serde_json::Value;

use crate::output;

/// Arguments of `tfdqn docs`.
#[derive(clap::Args, Debug)]
#[command(group(clap::ArgGroup::new("mode").required(true).args(["check", "write"])))]
pub struct Args {
    /// Exit non-zero, naming file, line and both values, where a doc's figure is not its data's.
    #[arg(long)]
    pub check: bool,
    /// Rewrite the generated parts of the docs from their data, in place (atomically).
    #[arg(long)]
    pub write: bool,
    /// The repository root.
    #[arg(long, default_value = ".")]
    pub root: PathBuf,
}

/// Run `tfdqn docs`.
pub fn run(a: &Args) -> anyhow::Result<()> {
    if !a.root.join("Cargo.toml").is_file() || !a.root.join("README.md").is_file() {
        bail!(
            "{} is not the repository root (no Cargo.toml and README.md): run from the root or give --root",
            a.root.display()
        );
    }
    let report = process_repo(&a.root)?;
    if a.write {
        for (rel, text) in &report.rewritten {
            output::write_atomic(&a.root.join(rel), text.as_bytes())
                .with_context(|| format!("writing {rel}"))?;
            crate::outln!("rewrote {rel}")?;
        }
        crate::outln!(
            "{} docs, {} figures and blocks, {} rewritten",
            report.docs,
            report.figures,
            report.rewritten.len()
        )?;
        return Ok(());
    }
    if report.mismatches.is_empty() {
        crate::outln!(
            "{} docs, {} figures and blocks: all agree with their data",
            report.docs,
            report.figures
        )?;
        return Ok(());
    }
    for m in &report.mismatches {
        eprintln!("{m}");
    }
    bail!(
        "{} figures in the docs disagree with their data; `tfdqn docs --write` rewrites them from it",
        report.mismatches.len()
    )
}

/// The markdown files that may hold markers, relative to the root: these
/// files, and every `.md` file under these folders.
const DOC_ROOTS: [&str; 4] = [
    "README.md",
    "policies/README.md",
    "runtime/README.md",
    "docs",
];

/// Files rendered whole from a JSON file: (the markdown, its JSON source).
const WHOLE_FILES: [(&str, &str); 1] = [("docs/results/table.md", "docs/results/table.json")];

/// One place where a doc's text is not its data's.
#[derive(Debug, Clone, PartialEq)]
pub struct Mismatch {
    /// The doc, relative to the root.
    pub file: String,
    /// The line, from 1.
    pub line: usize,
    /// Where the data's value comes from.
    pub what: String,
    /// The doc's text.
    pub doc: String,
    /// The data's text.
    pub data: String,
}

impl std::fmt::Display for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}:{}: the doc says `{}`, {} gives `{}`",
            self.file, self.line, self.doc, self.what, self.data
        )
    }
}

/// What one pass over the docs found.
#[derive(Debug, Default)]
pub struct Report {
    /// Docs read.
    pub docs: usize,
    /// Inline figures, blocks and whole files checked.
    pub figures: usize,
    /// Every disagreement.
    pub mismatches: Vec<Mismatch>,
    /// The docs whose text changes, with their new text.
    pub rewritten: Vec<(String, String)>,
}

/// Check every doc under `root` against its data.
pub fn process_repo(root: &Path) -> anyhow::Result<Report> {
    let mut sources = Sources::new(root);
    let mut report = Report::default();
    let mut files = Vec::new();
    for r in DOC_ROOTS {
        collect_markdown(root, Path::new(r), &mut files)?;
    }
    for rel in files {
        let path = root.join(&rel);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let whole = WHOLE_FILES.iter().find(|(md, _)| *md == rel);
        let new = match whole {
            Some((_, json)) => {
                let data = sources.json(json)?;
                let rendered = render_table_md(&data)
                    .with_context(|| format!("rendering {rel} from {json}"))?;
                report.figures += 1;
                compare_lines(&rel, 0, &text, &rendered, json, &mut report.mismatches);
                rendered
            }
            None => process_doc(&rel, &text, &mut sources, &mut report)?,
        };
        report.docs += 1;
        if new != text {
            report.rewritten.push((rel, new));
        }
    }
    Ok(report)
}

/// The markdown files of `rel` (a file, or a folder searched recursively), sorted.
fn collect_markdown(root: &Path, rel: &Path, out: &mut Vec<String>) -> anyhow::Result<()> {
    let path = root.join(rel);
    if path.is_file() {
        if rel.extension().is_some_and(|e| e == "md") {
            out.push(rel.to_string_lossy().replace('\\', "/"));
        }
        return Ok(());
    }
    if !path.is_dir() {
        return Ok(());
    }
    let mut entries: Vec<PathBuf> = std::fs::read_dir(&path)
        .with_context(|| format!("listing {}", path.display()))?
        .map(|e| e.map(|e| rel.join(e.file_name())))
        .collect::<Result<_, _>>()
        .with_context(|| format!("listing {}", path.display()))?;
    entries.sort();
    for e in entries {
        collect_markdown(root, &e, out)?;
    }
    Ok(())
}

/// Compare a generated part line by line; `first_line` is the doc line
/// (from 1) before the part's first line.
fn compare_lines(
    file: &str,
    first_line: usize,
    doc: &str,
    data: &str,
    what: &str,
    out: &mut Vec<Mismatch>,
) {
    let doc_lines: Vec<&str> = doc.lines().collect();
    let data_lines: Vec<&str> = data.lines().collect();
    for i in 0..doc_lines.len().max(data_lines.len()) {
        let (d, g) = (doc_lines.get(i), data_lines.get(i));
        if d != g {
            out.push(Mismatch {
                file: file.into(),
                line: first_line + i + 1,
                what: what.into(),
                doc: d.copied().unwrap_or("(no line)").into(),
                data: g.copied().unwrap_or("(no line)").into(),
            });
        }
    }
}

const FIG_OPEN: &str = "<!-- fig ";
const FIG_CLOSE: &str = "<!-- /fig -->";
const BLOCK_OPEN: &str = "<!-- generated:";
const BLOCK_CLOSE: &str = "<!-- end generated -->";

/// Check one doc's markers; returns the doc's text with every generated part
/// as its data gives it.
pub fn process_doc(
    file: &str,
    text: &str,
    sources: &mut Sources,
    report: &mut Report,
) -> anyhow::Result<String> {
    let mut out = String::with_capacity(text.len());
    let mut fenced = false;
    // An open block: its renderer, marker line, and the lines inside it.
    let mut block: Option<(&Renderer, usize, String)> = None;
    for (idx, line) in text.split_inclusive('\n').enumerate() {
        let n = idx + 1;
        let trimmed = line.trim();
        if let Some((renderer, open_line, inner)) = block.as_mut() {
            if trimmed == BLOCK_CLOSE {
                let rendered = format!(
                    "\n{}\n\n",
                    (renderer.render)(sources).with_context(|| format!(
                        "{file}:{open_line}: rendering {}",
                        renderer.name
                    ))?
                );
                let what = format!("tfdqn docs {}", renderer.name);
                compare_lines(
                    file,
                    *open_line,
                    inner,
                    &rendered,
                    &what,
                    &mut report.mismatches,
                );
                report.figures += 1;
                out += &rendered;
                out += line;
                block = None;
            } else if trimmed.starts_with(BLOCK_OPEN) {
                bail!(
                    "{file}:{n}: a generated block opens inside the one opened on line {open_line}"
                );
            } else {
                *inner += line;
            }
            continue;
        }
        if trimmed.starts_with("```") {
            fenced = !fenced;
        }
        if fenced || trimmed.starts_with("```") {
            out += line;
            continue;
        }
        if trimmed.starts_with(BLOCK_OPEN) {
            block = Some((
                parse_block_marker(trimmed).with_context(|| format!("{file}:{n}"))?,
                n,
                String::new(),
            ));
            out += line;
            continue;
        }
        if trimmed == BLOCK_CLOSE {
            bail!("{file}:{n}: `{BLOCK_CLOSE}` with no generated block open");
        }
        out += &process_line(file, n, line, sources, report)?;
    }
    if let Some((r, open_line, _)) = block {
        bail!(
            "{file}:{open_line}: the generated block `{}` has no `{BLOCK_CLOSE}`",
            r.name
        );
    }
    Ok(out)
}

/// `<!-- generated: tfdqn docs NAME (from SOURCES) -->` to its renderer.
fn parse_block_marker(marker: &str) -> anyhow::Result<&'static Renderer> {
    let usage = "expected `<!-- generated: tfdqn docs NAME (from SOURCES) -->`";
    let inner = marker
        .strip_prefix(BLOCK_OPEN)
        .and_then(|m| m.strip_suffix("-->"))
        .map(str::trim)
        .with_context(|| format!("malformed marker `{marker}`: {usage}"))?;
    let (name, from) = inner
        .strip_prefix("tfdqn docs ")
        .and_then(|r| r.split_once(" (from "))
        .and_then(|(n, s)| Some((n.trim(), s.strip_suffix(')')?)))
        .with_context(|| format!("malformed marker `{marker}`: {usage}"))?;
    let renderer = RENDERERS.iter().find(|r| r.name == name).with_context(|| {
        let names: Vec<&str> = RENDERERS.iter().map(|r| r.name).collect();
        format!("no renderer `{name}`; there are: {}", names.join(", "))
    })?;
    if from != renderer.sources {
        bail!(
            "the marker says `(from {from})`, but `{name}` renders from `{}`",
            renderer.sources
        );
    }
    Ok(renderer)
}

/// One line outside blocks: each inline figure checked and rendered.
fn process_line(
    file: &str,
    n: usize,
    line: &str,
    sources: &mut Sources,
    report: &mut Report,
) -> anyhow::Result<String> {
    if line.trim_start().starts_with(FIG_OPEN) {
        // CommonMark: a line that starts with `<!--` is an HTML block, which
        // breaks the paragraph around it.
        bail!("{file}:{n}: a fig marker starts the line, which ends the paragraph in markdown: put a word before it");
    }
    let mut out = String::with_capacity(line.len());
    let mut rest = line;
    while let Some(start) = rest.find(FIG_OPEN) {
        if let Some(close) = rest[..start].find(FIG_CLOSE) {
            bail!(
                "{file}:{n}: `{FIG_CLOSE}` at column {} closes no figure",
                close + 1
            );
        }
        out += &rest[..start];
        let after = &rest[start..];
        let spec_end = after
            .find("-->")
            .with_context(|| format!("{file}:{n}: a fig marker with no `-->`"))?;
        let spec = &after[FIG_OPEN.len()..spec_end];
        let fig = Figure::parse(spec).with_context(|| format!("{file}:{n}"))?;
        let body = &after[spec_end + 3..];
        let body_end = body.find(FIG_CLOSE).with_context(|| {
            format!(
                "{file}:{n}: the figure `{}` has no `{FIG_CLOSE}` on its line",
                spec.trim()
            )
        })?;
        let doc_text = &body[..body_end];
        if doc_text.contains("<!--") {
            bail!(
                "{file}:{n}: the figure `{}` holds another marker before its `{FIG_CLOSE}`",
                spec.trim()
            );
        }
        let data_text = fig.render(sources).with_context(|| format!("{file}:{n}"))?;
        report.figures += 1;
        if doc_text != data_text {
            report.mismatches.push(Mismatch {
                file: file.into(),
                line: n,
                what: format!("{} {}", fig.source, fig.query),
                doc: doc_text.into(),
                data: data_text.clone(),
            });
        }
        out += &after[..spec_end + 3];
        out += &data_text;
        out += FIG_CLOSE;
        rest = &body[body_end + FIG_CLOSE.len()..];
    }
    if let Some(close) = rest.find(FIG_CLOSE) {
        bail!(
            "{file}:{n}: `{FIG_CLOSE}` at column {} closes no figure",
            line.len() - rest.len() + close + 1
        );
    }
    out += rest;
    Ok(out)
}

/// An inline figure: `SOURCE QUERY FORMAT`.
struct Figure {
    source: String,
    query: String,
    format: Format,
}

impl Figure {
    fn parse(spec: &str) -> anyhow::Result<Figure> {
        let parts: Vec<&str> = spec.split_whitespace().collect();
        let [source, query, format] = parts[..] else {
            bail!(
                "malformed fig marker `<!-- fig {} -->`: expected `<!-- fig SOURCE QUERY FORMAT -->`",
                spec.trim()
            );
        };
        Ok(Figure {
            source: source.into(),
            query: query.into(),
            format: Format::parse(format)?,
        })
    }

    fn render(&self, sources: &mut Sources) -> anyhow::Result<String> {
        let data = sources.json(&self.source)?;
        let v = query(&data, &self.query).with_context(|| format!("in {}", self.source))?;
        self.format
            .apply(v)
            .with_context(|| format!("{} {} in {}", self.query, self.format.name(), self.source))
    }
}

/// How a figure's value becomes text.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Format {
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
    fn parse(s: &str) -> anyhow::Result<Format> {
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

    fn name(&self) -> String {
        match self {
            Format::Fixed(d) => format!(".{d}"),
            Format::MeanCi(d) => format!("pm.{d}"),
            Format::Percent(d) => format!("pct.{d}"),
            Format::Thousands => ",".into(),
            Format::Str => "str".into(),
        }
    }

    fn apply(&self, v: &Value) -> anyhow::Result<String> {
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

fn number(v: &Value) -> anyhow::Result<f64> {
    v.as_f64().with_context(|| format!("`{v}` is not a number"))
}

/// `mean ± ci95` of a `{mean, ci95}` object.
fn pm(v: &Value, d: usize) -> anyhow::Result<String> {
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
pub fn query<'a>(v: &'a Value, q: &str) -> anyhow::Result<&'a Value> {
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
pub struct Sources {
    root: PathBuf,
    cache: HashMap<String, Rc<Value>>,
}

impl Sources {
    /// Sources relative to the repository root `root`.
    pub fn new(root: &Path) -> Sources {
        Sources {
            root: root.into(),
            cache: HashMap::new(),
        }
    }

    /// The JSON file `rel` (relative to the root).
    fn json(&mut self, rel: &str) -> anyhow::Result<Rc<Value>> {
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
    fn num(&mut self, rel: &str, q: &str) -> anyhow::Result<f64> {
        let data = self.json(rel)?;
        number(query(&data, q).with_context(|| format!("in {rel}"))?)
            .with_context(|| format!("{q} in {rel}"))
    }

    /// The value at `q` in `rel`, formatted.
    fn fmt(&mut self, rel: &str, q: &str, f: Format) -> anyhow::Result<String> {
        let data = self.json(rel)?;
        let v = query(&data, q).with_context(|| format!("in {rel}"))?;
        f.apply(v).with_context(|| format!("{q} in {rel}"))
    }
}

/// A renderer of a generated block.
pub struct Renderer {
    /// The name in the marker.
    pub name: &'static str,
    /// Where it reads, as the marker must say.
    pub sources: &'static str,
    /// The block's text (without the blank lines around it).
    pub render: fn(&mut Sources) -> anyhow::Result<String>,
}

/// Every renderer of generated blocks.
pub const RENDERERS: [Renderer; 4] = [
    Renderer {
        name: "in-short",
        sources: "docs/results/table.json, policies/general.json, docs/results/baselines/random-n5-*.json",
        render: render_in_short,
    },
    Renderer {
        name: "table-ii-goals",
        sources: "docs/results/table.json, policies/general.json, policies/general.export.json, docs/results/baselines/random-n5-*.json",
        render: render_goals,
    },
    Renderer {
        name: "policies",
        sources: "policies/*.json, docs/results/baselines/*-greedy.json, docs/results/baselines/*-oracle.json",
        render: render_policies,
    },
    Renderer {
        name: "baselines",
        sources: "docs/results/baselines/paper-n*.json",
        render: render_baselines,
    },
];

const TABLE: &str = "docs/results/table.json";

/// The visible-steps goals of the scratch rows and the general policy (the
/// project's goals, not measurements), and the fine-tunes' share of their
/// scratch row.
const GOALS: [(&str, f64); 4] = [
    ("paper-n3", 450.0),
    ("paper-n5", 425.0),
    ("paper-n7", 400.0),
    ("general", 400.0),
];
const FINE_TUNE_GOAL: f64 = 0.95;

/// The shipped policies in the order the docs list them: the six rows of
/// Table II, then the general policy.
const POLICIES: [&str; 7] = [
    "paper-n3",
    "paper-n5",
    "paper-n7",
    "paper-n3-to-n5",
    "paper-n5-to-n7",
    "paper-n3-to-n7",
    "general",
];

fn goal(name: &str) -> anyhow::Result<f64> {
    GOALS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, g)| *g)
        .with_context(|| format!("no goal for {name}"))
}

/// `paper-n3-to-n5` as `3 -> 5`.
fn short_row(name: &str) -> String {
    name.strip_prefix("paper-n")
        .unwrap_or(name)
        .replace("-to-n", " -> ")
}

/// The Table II rows of `docs/results/table.json`, in order.
fn table_rows(s: &mut Sources) -> anyhow::Result<Vec<(String, bool)>> {
    let data = s.json(TABLE)?;
    query(&data, "rows")?
        .as_array()
        .with_context(|| format!("rows in {TABLE} is not an array"))?
        .iter()
        .map(|r| {
            let name = r["row"]
                .as_str()
                .with_context(|| format!("a row of {TABLE} has no name"))?;
            Ok((name.to_string(), !r["init"].is_null()))
        })
        .collect()
}

fn baseline(scenario: &str, policy: &str) -> String {
    format!("docs/results/baselines/{scenario}-{policy}.json")
}

/// README, "In short": every shipped policy against its goal, the paper and the baselines.
fn render_in_short(s: &mut Sources) -> anyhow::Result<String> {
    let mut t = String::from(
        "| policy | visible steps of 500 | goal | paper | greedy | oracle (ceiling) |\n|---|---|---|---|---|---|\n",
    );
    let rows = table_rows(s)?;
    let mut fine = (Vec::new(), Vec::new(), Vec::new());
    for (name, fine_tuned) in &rows {
        let r = format!("rows[row={name}]");
        let paper = s.fmt(
            TABLE,
            &format!("{r}.paper.avg_visible_steps"),
            Format::Fixed(1),
        )?;
        if *fine_tuned {
            fine.0.push(s.fmt(
                TABLE,
                &format!("{r}.ours.visible_steps.mean"),
                Format::Fixed(1),
            )?);
            fine.1
                .push(s.fmt(TABLE, &format!("{r}.fine_tune_ratio"), Format::Percent(1))?);
            fine.2.push(paper);
            continue;
        }
        writeln!(
            t,
            "| {name} | {} | {:.0} | {paper} | {} | {} |",
            s.fmt(TABLE, &format!("{r}.ours.visible_steps"), Format::MeanCi(1))?,
            goal(name)?,
            s.fmt(
                TABLE,
                &format!("{r}.greedy.visible_steps.mean"),
                Format::Fixed(1)
            )?,
            s.fmt(
                TABLE,
                &format!("{r}.oracle.visible_steps.mean"),
                Format::Fixed(1)
            )?,
        )?;
    }
    let labels: Vec<String> = rows
        .iter()
        .filter(|r| r.1)
        .map(|r| short_row(&r.0))
        .collect();
    writeln!(
        t,
        "| {} (a fifth of the steps) | {} ({} % of direct) | {:.0} % of direct | {} | | |",
        labels.join(", "),
        fine.0.join(", "),
        fine.1.join(", "),
        100.0 * FINE_TUNE_GOAL,
        fine.2.join(", "),
    )?;
    let scenario = s.fmt("policies/general.json", "scenario", Format::Str)?;
    write!(
        t,
        "| general, on {scenario} layouts never seen | {} | {:.0} | | {} | {} |",
        s.fmt(
            "policies/general.json",
            "stats.visible_steps",
            Format::MeanCi(1)
        )?,
        goal("general")?,
        s.fmt(
            &baseline(&scenario, "greedy"),
            "avg_visible_steps",
            Format::Fixed(1)
        )?,
        s.fmt(
            &baseline(&scenario, "oracle"),
            "avg_visible_steps",
            Format::Fixed(1)
        )?,
    )?;
    Ok(t)
}

/// `240000` as `240 k`, `2400000` as `2.4 M`.
fn steps_text(n: f64) -> String {
    if n >= 1e6 {
        format!("{} M", n / 1e6)
    } else {
        format!("{} k", n / 1e3)
    }
}

/// docs/training.md, "Table II": each row against its goal.
fn render_goals(s: &mut Sources) -> anyhow::Result<String> {
    let mut t = String::from(
        "| row | visible steps (of 500) | greedy | oracle | goal | met | int8 agreement |\n|---|---|---|---|---|---|---|\n",
    );
    let rows = table_rows(s)?;
    let scratch_steps = s.num(TABLE, &format!("rows[row={}].train_steps", rows[0].0))?;
    for (name, fine_tuned) in &rows {
        let r = format!("rows[row={name}]");
        let ours = s.fmt(TABLE, &format!("{r}.ours.visible_steps"), Format::MeanCi(1))?;
        let mean = s.num(TABLE, &format!("{r}.ours.visible_steps.mean"))?;
        let oracle = s.fmt(
            TABLE,
            &format!("{r}.oracle.visible_steps.mean"),
            Format::Fixed(1),
        )?;
        let agreement = s.fmt(TABLE, &format!("{r}.int8_agreement"), Format::Percent(2))?;
        if *fine_tuned {
            let steps = s.num(TABLE, &format!("{r}.train_steps"))?;
            let direct = s.num(TABLE, &format!("{r}.direct_visible_steps"))?;
            let ratio = s.num(TABLE, &format!("{r}.fine_tune_ratio"))?;
            let met = if ratio >= FINE_TUNE_GOAL {
                format!("yes ({:.1} %)", 100.0 * ratio)
            } else {
                format!(
                    "no: {:.1} %, {:.1} steps short",
                    100.0 * ratio,
                    FINE_TUNE_GOAL * direct - mean
                )
            };
            writeln!(
                t,
                "| {} ({} steps, 1/{:.0}) | {ours} | | {oracle} | within {:.0} % of {direct:.1} | {met} | {agreement} % |",
                short_row(name),
                steps_text(steps),
                scratch_steps / steps,
                100.0 * (1.0 - FINE_TUNE_GOAL),
            )?;
        } else {
            let g = goal(name)?;
            writeln!(
                t,
                "| {name} | {ours} | {} | {oracle} | >= {g:.0} | {} | {agreement} % |",
                s.fmt(
                    TABLE,
                    &format!("{r}.greedy.visible_steps"),
                    Format::MeanCi(1)
                )?,
                met_text(mean, g),
            )?;
        }
    }
    let general = "policies/general.json";
    let scenario = s.fmt(general, "scenario", Format::Str)?;
    let mean = s.num(general, "stats.visible_steps.mean")?;
    let greedy = baseline(&scenario, "greedy");
    let g = goal("general")?;
    let mut met = met_text(mean, g);
    if mean > s.num(&greedy, "stats.visible_steps.mean")? {
        met += ", and above greedy";
    }
    write!(
        t,
        "| general on {scenario} (unseen layouts, {} steps) | {} | {} | {} | >= {g:.0} | {met} | {} % |",
        steps_text(s.num("policies/general.export.json", "env_steps")?),
        s.fmt(general, "stats.visible_steps", Format::MeanCi(1))?,
        s.fmt(&greedy, "stats.visible_steps", Format::MeanCi(1))?,
        s.fmt(&baseline(&scenario, "oracle"), "avg_visible_steps", Format::Fixed(1))?,
        s.fmt("policies/general.export.json", "report.agreement", Format::Percent(2))?,
    )?;
    Ok(t)
}

fn met_text(mean: f64, goal: f64) -> String {
    if mean >= goal {
        format!("yes, by {:.1}", mean - goal)
    } else {
        format!("no, {:.1} short", goal - mean)
    }
}

/// policies/README.md: each shipped blob's evaluation and export report.
fn render_policies(s: &mut Sources) -> anyhow::Result<String> {
    let mut t = String::from(
        "| blob | scenario | visible steps (of 500) | collisions | shield blocks into a building, per episode | greedy on the same seeds | oracle (ceiling) | int8 agreement | unquantised |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    for (i, name) in POLICIES.iter().enumerate() {
        let eval = format!("policies/{name}.json");
        let export = format!("policies/{name}.export.json");
        let scenario = s.fmt(&eval, "scenario", Format::Str)?;
        let label = if scenario.starts_with("random-") {
            format!("{scenario} (layouts never seen)")
        } else {
            scenario.clone()
        };
        if i > 0 {
            t.push('\n');
        }
        write!(
            t,
            "| `{name}.tfdqn` | {label} | {} | {}/{} | {} | {} | {} | {} % | {} % |",
            s.fmt(&eval, "stats.visible_steps", Format::MeanCi(1))?,
            s.fmt(&eval, "collision_episodes", Format::Fixed(0))?,
            s.fmt(&eval, "episodes", Format::Fixed(0))?,
            s.fmt(&eval, "avg_shield_collision_blocks", Format::Fixed(2))?,
            s.fmt(
                &baseline(&scenario, "greedy"),
                "stats.visible_steps",
                Format::MeanCi(1)
            )?,
            s.fmt(
                &baseline(&scenario, "oracle"),
                "avg_visible_steps",
                Format::Fixed(1)
            )?,
            s.fmt(&export, "report.agreement", Format::Percent(2))?,
            s.fmt(&export, "report.agreement_unquantised", Format::Percent(1))?,
        )?;
    }
    Ok(t)
}

/// README, "Baselines": every baseline on the three paper scenarios.
fn render_baselines(s: &mut Sources) -> anyhow::Result<String> {
    let mut t = String::from(
        "| scenario | policy | visible steps of 500 | avg distance m | reward | collision episodes | occluded steps | longest loss |\n\
         |---|---|---|---|---|---|---|---|",
    );
    for scenario in ["paper-n3", "paper-n5", "paper-n7"] {
        for policy in ["random", "greedy", "lookahead", "oracle"] {
            let f = baseline(scenario, policy);
            write!(
                t,
                "\n| {scenario} | {policy} | {} | {} | {} | {} | {} | {} |",
                s.fmt(&f, "stats.visible_steps", Format::MeanCi(1))?,
                s.fmt(&f, "stats.avg_distance", Format::MeanCi(1))?,
                s.fmt(&f, "avg_reward", Format::Fixed(0))?,
                s.fmt(&f, "collision_episodes", Format::Fixed(0))?,
                s.fmt(&f, "avg_occluded_steps", Format::Fixed(1))?,
                s.fmt(&f, "avg_longest_loss", Format::Fixed(1))?,
            )?;
        }
    }
    Ok(t)
}

/// `table.md` from the `table.json` beside it: the text `tfdqn reproduce`
/// writes and `docs/results/table.md` must be.
pub fn render_table_md(t: &Value) -> anyhow::Result<String> {
    let n =
        |v: &Value, q: &str| -> anyhow::Result<f64> { number(query(v, q)?).context(q.to_string()) };
    let budget = query(t, "budget")?
        .as_str()
        .context("budget is not a string")?;
    let rows = query(t, "rows")?
        .as_array()
        .context("rows is not an array")?;
    let episodes = rows
        .first()
        .map(|r| n(r, "ours.episodes"))
        .transpose()?
        .unwrap_or(0.0);
    let mut md = format!(
        "# Table II, reproduced (`tfdqn reproduce --budget {budget}`)\n\n\
         Every figure of ours is the exported int8 blob flown through the runtime's integer path (shield on), greedy, \
         on {episodes} held-out evaluation episodes (seed {}); mean ± 95 % interval. Paper: Bhagat & Sujit, Table II. \
         Visible steps are out of 500.\n\n",
        n(t, "eval_seed")?
    );
    md += "| row | scenario | paper visible | ours visible | greedy visible | lookahead visible | oracle visible (ceiling) | paper distance | ours distance | paper reward | ours reward | ours collisions | int8 agreement | train steps | train s |\n";
    md += "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for r in rows {
        let text = |q: &str| -> anyhow::Result<&str> {
            query(r, q)?
                .as_str()
                .with_context(|| format!("{q} is not a string"))
        };
        writeln!(
            md,
            "| {} | {} | {:.1} | {} | {} | {} | {} | {:.1} | {} | {:.1} | {} | {}/{} | {} | {} | {:.0} |",
            text("row")?,
            text("scenario")?,
            n(r, "paper.avg_visible_steps")?,
            pm(query(r, "ours.visible_steps")?, 1)?,
            pm(query(r, "greedy.visible_steps")?, 1)?,
            pm(query(r, "lookahead.visible_steps")?, 1)?,
            pm(query(r, "oracle.visible_steps")?, 1)?,
            n(r, "paper.avg_distance")?,
            pm(query(r, "ours.avg_distance")?, 1)?,
            n(r, "paper.avg_reward")?,
            pm(query(r, "ours.reward")?, 1)?,
            n(r, "ours.collision_episodes")?,
            n(r, "ours.episodes")?,
            // A run whose export report could not be read has no agreement (null).
            match query(r, "int8_agreement")?.as_f64() {
                Some(a) => format!("{:.2} %", 100.0 * a),
                None => "unknown".into(),
            },
            n(r, "train_steps")?,
            n(r, "train_seconds")?,
        )?;
    }
    write!(
        md,
        "\nFine-tuned rows train a fifth of the steps of a scratch row, starting from the earlier row's weights with exploration 0.1.\n\
         The oracle is no controller but a ceiling: it reads each episode's future (the target's whole path) \
         and flies the best plan, so no policy can score more on the same episodes.\n\
         Whole reproduction: {:.0} s on this machine.\n",
        n(t, "seconds")?
    )?;
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The repository this crate sits in.
    fn repo_root() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .expect("tools/ sits in the repository")
            .to_path_buf()
    }

    /// Sources holding `d.json` = `data`, nothing read from disk.
    fn sources(data: Value) -> Sources {
        let mut s = Sources::new(Path::new("/nonexistent"));
        s.cache.insert("d.json".into(), Rc::new(data));
        s
    }

    /// Process `doc` as `doc.md` over `d.json` = `data`.
    fn check(doc: &str, data: Value) -> anyhow::Result<(String, Report)> {
        let mut report = Report::default();
        let text = process_doc("doc.md", doc, &mut sources(data), &mut report)?;
        Ok((text, report))
    }

    /// The error processing `doc` gives, which must contain `expected`.
    fn check_error(doc: &str, expected: &str) {
        match check(
            doc,
            serde_json::json!({ "x": 1.26, "s": { "mean": 2.0, "ci95": 0.5 } }),
        ) {
            Ok(_) => panic!("`{doc}` was accepted"),
            Err(e) => {
                let msg = format!("{e:#}");
                assert!(
                    msg.contains(expected),
                    "`{doc}`: `{msg}` does not say `{expected}`"
                );
            }
        }
    }

    #[test]
    fn the_docs_agree_with_their_data() {
        let report =
            process_repo(&repo_root()).expect("every marker parses and every source reads");
        let found: Vec<String> = report.mismatches.iter().map(|m| m.to_string()).collect();
        assert!(
            found.is_empty(),
            "the docs disagree with their data (`tfdqn docs --write` rewrites them):\n{}",
            found.join("\n")
        );
        assert!(report.rewritten.is_empty());
        // Each generated table, table.md and the inline figures were all seen.
        assert!(
            report.figures >= 4 + 1 + 40,
            "only {} figures",
            report.figures
        );
    }

    #[test]
    fn a_figure_that_agrees_is_kept() {
        let doc = "a\nsays <!-- fig d.json x .1 -->1.3<!-- /fig --> and <!-- fig d.json s pm.1 -->2.0 ± 0.5<!-- /fig -->.\n";
        let (text, report) = check(
            doc,
            serde_json::json!({ "x": 1.26, "s": { "mean": 2.0, "ci95": 0.5 } }),
        )
        .unwrap();
        assert_eq!(text, doc);
        assert_eq!(report.figures, 2);
        assert!(report.mismatches.is_empty());
    }

    #[test]
    fn a_figure_that_disagrees_names_file_line_and_both_values() {
        let doc = "a\nsays <!-- fig d.json x .1 -->1.5<!-- /fig --> here\n";
        let (text, report) = check(doc, serde_json::json!({ "x": 1.26 })).unwrap();
        assert_eq!(
            report.mismatches,
            vec![Mismatch {
                file: "doc.md".into(),
                line: 2,
                what: "d.json x".into(),
                doc: "1.5".into(),
                data: "1.3".into(),
            }]
        );
        assert_eq!(
            report.mismatches[0].to_string(),
            "doc.md:2: the doc says `1.5`, d.json x gives `1.3`"
        );
        // What --write puts in place.
        assert_eq!(
            text,
            "a\nsays <!-- fig d.json x .1 -->1.3<!-- /fig --> here\n"
        );
    }

    #[test]
    fn malformed_markers_are_clear_errors() {
        check_error(
            "a <!-- fig d.json x -->1.3<!-- /fig -->\n",
            "doc.md:1: malformed fig marker",
        );
        check_error(
            "a\nb <!-- fig d.json x .1 -->1.3\n",
            "doc.md:2: the figure `d.json x .1` has no `<!-- /fig -->`",
        );
        check_error(
            "a <!-- fig d.json x .1 1.3<!-- /fig -->\n",
            "malformed fig marker",
        );
        check_error(
            "a <!-- fig d.json x %.1 -->1.3<!-- /fig -->\n",
            "unknown format `%.1`",
        );
        check_error(
            "a <!-- fig d.json x pm.x -->1.3<!-- /fig -->\n",
            "`x` is not a number of decimals",
        );
        check_error(
            "a 1.3<!-- /fig -->\n",
            "doc.md:1: `<!-- /fig -->` at column 6 closes no figure",
        );
        check_error(
            "<!-- fig d.json x .1 -->1.3<!-- /fig -->\n",
            "starts the line",
        );
        check_error(
            "a <!-- fig d.json y .1 -->1.3<!-- /fig -->\n",
            "has no field `y`",
        );
        check_error(
            "a <!-- fig d.json x pm.1 -->1.3<!-- /fig -->\n",
            "is not a {mean, ci95} object",
        );
        check_error(
            "a <!-- fig e.json x .1 -->1.3<!-- /fig -->\n",
            "reading /nonexistent/e.json",
        );
        check_error(
            "<!-- generated: tfdqn docs nothing (from x) -->\n<!-- end generated -->\n",
            "doc.md:1: no renderer `nothing`",
        );
        check_error(
            "<!-- generated: tfdqn docs baselines -->\n<!-- end generated -->\n",
            "malformed marker",
        );
        check_error(
            "<!-- generated: tfdqn docs baselines (from x.json) -->\n<!-- end generated -->\n",
            "renders from `docs/results/baselines/paper-n*.json`",
        );
        check_error(
            "x\n<!-- generated: tfdqn docs baselines (from docs/results/baselines/paper-n*.json) -->\n| a |\n",
            "doc.md:2: the generated block `baselines` has no `<!-- end generated -->`",
        );
        check_error(
            "a\n<!-- end generated -->\n",
            "doc.md:2: `<!-- end generated -->` with no generated block open",
        );
    }

    #[test]
    fn markers_in_fenced_code_are_text() {
        let doc = "```markdown\n<!-- fig d.json nothing %% -->9<!-- /fig -->\n<!-- end generated -->\n```\n";
        let (text, report) = check(doc, serde_json::json!({})).unwrap();
        assert_eq!(text, doc);
        assert_eq!(report.figures, 0);
    }

    #[test]
    fn a_block_that_disagrees_names_its_lines() {
        let good = std::fs::read_to_string(repo_root().join("README.md")).unwrap();
        let bad = good.replacen(
            "| paper-n5 | greedy | 376.7 ± 19.6 |",
            "| paper-n5 | greedy | 376.8 ± 19.6 |",
            1,
        );
        assert_ne!(good, bad, "README has the baselines table");
        let line = 1 + bad[..bad.find("376.8").unwrap()].matches('\n').count();
        let mut report = Report::default();
        let text = process_doc(
            "README.md",
            &bad,
            &mut Sources::new(&repo_root()),
            &mut report,
        )
        .unwrap();
        assert_eq!(text, good);
        assert_eq!(report.mismatches.len(), 1);
        let m = &report.mismatches[0];
        assert_eq!((m.file.as_str(), m.line), ("README.md", line));
        assert!(m.doc.contains("376.8") && m.data.contains("376.7"), "{m}");
    }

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
