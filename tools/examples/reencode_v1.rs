//! The one-time migration of blobs from format version 1 to 2.
//!
//! Version 2 added the export gate's verdict and the training envelope to
//! the metadata; the header, the input quantisation and every layer are
//! unchanged. The shipped blobs (`policies/*.tfdqn`) and the legacy test
//! blob were trained and exported as version 1 and their checkpoints are
//! not in the repository, so they were moved to version 2 by this program
//! instead of by a new export:
//!
//! ```text
//! cargo run --release -p tfdqn-tools --example reencode_v1 -- policies/*.tfdqn runtime/tests/data/legacy_nearest.tfdqn
//! ```
//!
//! For `NAME.tfdqn` with an export report `NAME.export.json` beside it, the
//! gate comes from that report (`report.states`, `report.agreement`,
//! `min_agreement`) and the envelope from its `scenario`; the report's
//! `blob_bytes` is updated and a `reencoded` note added. Without a report
//! the gate is unmeasured and the envelope the paper's. The program refuses
//! anything that is not a CRC-valid version 1 blob, and checks that the new
//! blob loads and holds the old input quantisation and layers byte for byte.

use runtime::format::{self, Body, Envelope, Gate, Header, InputQuant, Layers, Metadata};
use serde::Deserialize;

/// Version 1's metadata: provenance only.
#[derive(Deserialize)]
struct MetadataV1<'a> {
    scenario: &'a str,
    training_steps: u64,
    tool_version: &'a str,
}

/// Version 1's body.
#[derive(Deserialize)]
struct BodyV1<'a> {
    header: Header,
    #[serde(borrow)]
    input: InputQuant<'a>,
    #[serde(borrow)]
    layers: Layers<'a>,
    #[serde(borrow)]
    metadata: MetadataV1<'a>,
}

fn reencode(path: &std::path::Path) -> anyhow::Result<()> {
    let bytes = std::fs::read(path)?;
    let (body_bytes, trailer) = bytes
        .split_last_chunk::<{ format::CRC_LEN }>()
        .ok_or_else(|| anyhow::anyhow!("{} is too short", path.display()))?;
    anyhow::ensure!(
        format::CRC32.checksum(body_bytes) == u32::from_le_bytes(*trailer),
        "{}: CRC does not verify",
        path.display()
    );
    let old: BodyV1<'_> = postcard::from_bytes(body_bytes)?;
    anyhow::ensure!(
        old.header.magic == format::MAGIC && old.header.version == 1,
        "{} is not a version 1 blob",
        path.display()
    );
    let report_path = path.with_extension("export.json");
    let mut report: Option<serde_json::Value> = std::fs::read_to_string(&report_path)
        .ok()
        .map(|t| serde_json::from_str(&t))
        .transpose()?;
    let (gate, envelope) = match &report {
        Some(r) => {
            let states = r["report"]["states"].as_u64().unwrap_or(0);
            let agreement = r["report"]["agreement"].as_f64().unwrap_or(0.0);
            let gate = Gate {
                states: states as u32,
                agreeing: (agreement * states as f64).round() as u32,
                min_agreement_ppm: (r["min_agreement"].as_f64().unwrap_or(0.98) * 1e6).round()
                    as u32,
            };
            let scenario = world::Scenario::load(r["scenario"].as_str().unwrap_or(""))?;
            (gate, trainer::export::envelope(&scenario))
        }
        None => (Gate::UNMEASURED, Envelope::PAPER),
    };
    let new = runtime::host::write_blob(&Body {
        header: Header {
            version: format::FORMAT_VERSION,
            ..old.header
        },
        input: old.input,
        layers: &old.layers.kept[..],
        metadata: Metadata {
            scenario: old.metadata.scenario,
            training_steps: old.metadata.training_steps,
            tool_version: old.metadata.tool_version,
            gate,
            envelope,
        },
    });
    runtime::Blob::load(&new).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let raw = runtime::RawBlob::parse(&new).map_err(|e| anyhow::anyhow!("{e}"))?;
    anyhow::ensure!(raw.body.input == old.input && raw.body.layers.kept == old.layers.kept);
    std::fs::write(path, &new)?;
    if let Some(r) = &mut report {
        r["report"]["blob_bytes"] = serde_json::json!(new.len());
        r["reencoded"] = serde_json::json!(
            "format v1 -> v2 by tools/examples/reencode_v1.rs: gate and envelope added to the metadata, layers byte for byte"
        );
        std::fs::write(&report_path, serde_json::to_string_pretty(r)? + "\n")?;
    }
    println!(
        "{}: {} -> {} bytes, gate {:?}",
        path.display(),
        bytes.len(),
        new.len(),
        gate.passed()
    );
    Ok(())
}

fn main() -> anyhow::Result<()> {
    for arg in std::env::args().skip(1) {
        reencode(std::path::Path::new(&arg))?;
    }
    Ok(())
}
