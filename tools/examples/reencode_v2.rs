//! The one-time migration of blobs from format version 2 to 3.
//!
//! Version 3 turned the envelope's one vehicle into a list of up to
//! `runtime::limits::MAX_ENVELOPE_VEHICLES` (`format::TrainedVehicle`), for
//! networks trained on a family of vehicles; the header, the input
//! quantisation, every layer and the rest of the metadata are unchanged.
//! The shipped blobs (`policies/*.tfdqn`) and the legacy test blob were
//! exported as version 2 and their run folders are not kept, so they were
//! moved to version 3 by this program instead of by a new export:
//!
//! ```text
//! cargo run --release -p tfdqn-tools --example reencode_v2 -- policies/*.tfdqn runtime/tests/data/legacy_nearest.tfdqn
//! ```
//!
//! A version 2 envelope becomes a version 3 envelope of that one vehicle
//! and the same soft ranges. An export report `NAME.export.json` beside
//! `NAME.tfdqn` gets its `blob_bytes` updated and a `reencoded_v3` note. The
//! program refuses anything that is not a CRC-valid version 2 blob, and
//! checks that the new blob loads and holds the old input quantisation,
//! layers, gate and vehicle unchanged. (Version 1 blobs went through
//! `reencode_v1`, in the history before this file.)
//!
//! It ran when every blob lay in `policies/` with its report beside it; the
//! shipped blobs' reports have since moved to `policies/measured/` and the
//! other blobs to `policies/experiments/` (policies/README.md). No version 2
//! blob is left to run it on, so it keeps the layout it ran on.

use runtime::format::{
    self, Body, Envelope, Gate, Header, InputQuant, Layers, Metadata, TrainedVehicle,
};
use serde::Deserialize;

/// Version 2's envelope: one vehicle, then the soft ranges.
#[derive(Deserialize)]
struct EnvelopeV2 {
    step_m: f32,
    h_min_m: f32,
    h_max_m: f32,
    n_levels: u8,
    footprint: u8,
    fov_half_angle_deg: f32,
    side_m: [f32; 2],
    buildings: [u16; 2],
    target_speed: [f32; 2],
}

/// Version 2's metadata.
#[derive(Deserialize)]
struct MetadataV2<'a> {
    scenario: &'a str,
    training_steps: u64,
    tool_version: &'a str,
    gate: Gate,
    envelope: EnvelopeV2,
}

/// Version 2's body.
#[derive(Deserialize)]
struct BodyV2<'a> {
    header: Header,
    #[serde(borrow)]
    input: InputQuant<'a>,
    #[serde(borrow)]
    layers: Layers<'a>,
    #[serde(borrow)]
    metadata: MetadataV2<'a>,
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
    let old: BodyV2<'_> = postcard::from_bytes(body_bytes)?;
    anyhow::ensure!(
        old.header.magic == format::MAGIC && old.header.version == 2,
        "{} is not a version 2 blob",
        path.display()
    );
    let e = &old.metadata.envelope;
    let vehicle = TrainedVehicle {
        step_m: e.step_m,
        h_min_m: e.h_min_m,
        h_max_m: e.h_max_m,
        n_levels: e.n_levels,
        footprint: e.footprint,
        fov_half_angle_deg: e.fov_half_angle_deg,
    };
    let envelope = Envelope::one(vehicle, e.side_m, e.buildings, e.target_speed);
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
            gate: old.metadata.gate,
            envelope,
        },
    });
    runtime::Blob::load(&new).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let raw = runtime::RawBlob::parse(&new).map_err(|e| anyhow::anyhow!("{e}"))?;
    anyhow::ensure!(
        raw.body.input == old.input
            && raw.body.layers.kept == old.layers.kept
            && raw.body.metadata.gate == old.metadata.gate
            && raw.body.metadata.envelope.vehicles() == [vehicle]
    );
    std::fs::write(path, &new)?;
    let report_path = path.with_extension("export.json");
    if let Ok(text) = std::fs::read_to_string(&report_path) {
        let mut r: serde_json::Value = serde_json::from_str(&text)?;
        r["report"]["blob_bytes"] = serde_json::json!(new.len());
        r["reencoded_v3"] = serde_json::json!(
            "format v2 -> v3 by tools/examples/reencode_v2.rs: the envelope's vehicle became a list of one, layers byte for byte"
        );
        std::fs::write(&report_path, serde_json::to_string_pretty(&r)? + "\n")?;
    }
    println!("{}: {} -> {} bytes", path.display(), bytes.len(), new.len());
    Ok(())
}

fn main() -> anyhow::Result<()> {
    for arg in std::env::args().skip(1) {
        reencode(std::path::Path::new(&arg))?;
    }
    Ok(())
}
