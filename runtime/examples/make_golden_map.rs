//! Writes the golden road map, `runtime/tests/data/lattice.tfdqnmap`: 5 x 5
//! junctions over a 100 m square, as paper-n3's roads are.
//!
//! Run it only when the road-map format changes on purpose:
//! `cargo run -p tfdqn-runtime --features std --example make_golden_map`.
//! `tests/golden.rs` never regenerates it; the Cortex-M4F check
//! (`mcu/check.sh`) flies the belief on it and compares with the host.

fn main() {
    let bytes = runtime::roadmap::lattice_map(100.0, 5);
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/lattice.tfdqnmap");
    std::fs::write(path, &bytes).expect("tests/data is writable");
    println!("wrote {path} ({} bytes)", bytes.len());
}
