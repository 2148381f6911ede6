//! Two jobs, both about the target:
//! - the `mavlink-bindgen` build-dependency (see Cargo.toml) takes part in
//!   the build, which turns on MAVLink 2 extension fields in rust-mavlink's
//!   generated code;
//! - `cfg(tfdqn_arm_dsp)` on Armv7E-M (`thumbv7em-*`), for the `SMLAD`
//!   kernel in `src/network.rs`: stable Rust does not expose the DSP
//!   extension as a target feature.
fn main() {
    println!("cargo:rustc-check-cfg=cfg(tfdqn_arm_dsp)");
    println!("cargo:rerun-if-changed=build.rs");
    let target = std::env::var("TARGET").unwrap_or_default();
    if target.starts_with("thumbv7em-") {
        println!("cargo:rustc-cfg=tfdqn_arm_dsp");
    }
}
