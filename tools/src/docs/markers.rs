//! The marker grammar: inline figures (`<!-- fig SOURCE QUERY FORMAT -->`)
//! and generated blocks (`<!-- generated: tfdqn docs NAME (from SOURCES) -->`
//! to `<!-- end generated -->`), read line by line, outside fenced code.

use anyhow::{bail, Context};

use super::query::{query, Format, Sources};
use super::renderers::{Renderer, RENDERERS};
use super::{compare_lines, Mismatch, Report};

const FIG_OPEN: &str = "<!-- fig ";
const FIG_CLOSE: &str = "<!-- /fig -->";
const BLOCK_OPEN: &str = "<!-- generated:";
const BLOCK_CLOSE: &str = "<!-- end generated -->";

/// Check one doc's markers; returns the doc's text with every generated part
/// as its data gives it.
pub(super) fn process_doc(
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

#[cfg(test)]
mod tests {
    use std::path::Path;

    use serde_json::Value;

    use super::*;
    use crate::docs::tests::repo_root;

    /// Sources holding `d.json` = `data`, nothing read from disk.
    fn sources(data: Value) -> Sources {
        let mut s = Sources::new(Path::new("/nonexistent"));
        s.insert("d.json", data);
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
        // The page that holds the baselines table.
        const DOC: &str = "docs/results.md";
        let good = std::fs::read_to_string(repo_root().join(DOC)).unwrap();
        let bad = good.replacen(
            "| paper-n5 | greedy | 376.7 ± 19.6 |",
            "| paper-n5 | greedy | 376.8 ± 19.6 |",
            1,
        );
        assert_ne!(good, bad, "{DOC} has the baselines table");
        let line = 1 + bad[..bad.find("376.8").unwrap()].matches('\n').count();
        let mut report = Report::default();
        let text = process_doc(DOC, &bad, &mut Sources::new(&repo_root()), &mut report).unwrap();
        assert_eq!(text, good);
        assert_eq!(report.mismatches.len(), 1);
        let m = &report.mismatches[0];
        assert_eq!((m.file.as_str(), m.line), (DOC, line));
        assert!(m.doc.contains("376.8") && m.data.contains("376.7"), "{m}");
    }
}
