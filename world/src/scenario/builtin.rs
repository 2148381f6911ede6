//! The shipped scenarios, compiled in from `scenarios/`, so that
//! `--scenario NAME` finds one by name wherever the binary runs;
//! [`Scenario::load`](super::Scenario::load) looks here before it reads a path.

macro_rules! builtin {
    ($($name:literal),* $(,)?) => {
        /// The scenarios shipped in `scenarios/`, compiled in: `(name, TOML text)`.
        pub const BUILTIN: &[(&str, &str)] = &[
            $(($name, include_str!(concat!("../../../scenarios/", $name, ".toml")))),*
        ];
    };
}

builtin!(
    "paper-n3",
    "paper-n5",
    "paper-n7",
    "authors-sim",
    "random-n5",
    "urban-hard",
    "city-family",
    "paper-n5-multicopter",
    "city-fleet",
    "helsinki-south",
    "helsinki-windows"
);
