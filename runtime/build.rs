//! Nothing to build: the script exists so that the `mavlink-bindgen`
//! build-dependency (see Cargo.toml) takes part in the build, which turns on
//! MAVLink 2 extension fields in rust-mavlink's generated code.
fn main() {}
