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
//!   and FORMAT one of [`Format`](query::Format);
//! - a generated block: the lines between
//!   `<!-- generated: tfdqn docs NAME (from SOURCES) -->` and
//!   `<!-- end generated -->`, rendered by the renderer NAME of [`RENDERERS`](renderers::RENDERERS)
//!   (SOURCES must be the renderer's own list, so the marker says truly where
//!   the block comes from);
//! - a generated file: `docs/results/table.md`, rendered whole from
//!   `docs/results/table.json` by [`render_table_md`], the renderer
//!   `tfdqn reproduce` writes its own `table.md` with.
//!
//! Markers inside fenced code blocks are text, not markers.
//!
//! The parts, one file each:
//!
//! - this file: one pass over the repository's docs ([`process_repo`]) and
//!   what it found ([`Report`], [`Mismatch`]);
//! - [`markers`]: the marker grammar, read and checked line by line;
//! - [`query`]: the JSON side: the files read once each, the query path into
//!   them, and the formats that turn a value into text;
//! - [`renderers`]: the generated blocks' renderers and `table.md`'s.

mod markers;
mod query;
mod renderers;

use std::path::{Path, PathBuf};

use anyhow::Context;

pub(crate) use renderers::render_table_md;

use markers::process_doc;
use query::Sources;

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
pub(crate) struct Mismatch {
    /// The doc, relative to the root.
    file: String,
    /// The line, from 1.
    line: usize,
    /// Where the data's value comes from.
    what: String,
    /// The doc's text.
    doc: String,
    /// The data's text.
    data: String,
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
pub(crate) struct Report {
    /// Docs read.
    pub(crate) docs: usize,
    /// Inline figures, blocks and whole files checked.
    pub(crate) figures: usize,
    /// Every disagreement.
    pub(crate) mismatches: Vec<Mismatch>,
    /// The docs whose text changes, with their new text.
    pub(crate) rewritten: Vec<(String, String)>,
}

/// Check every doc under `root` against its data.
pub(crate) fn process_repo(root: &Path) -> anyhow::Result<Report> {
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The repository this crate sits in.
    pub(super) fn repo_root() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .expect("tools/ sits in the repository")
            .to_path_buf()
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
}
