//! libm against micromath for each float function the runtime calls.
//!
//! `mathcost accuracy` prints, per function, the errors of both libraries
//! against an `f64` reference over the input range the runtime's call site
//! sees, and how many of micromath's results differ from libm's in any bit.
//! `mathcost cost FUNCTION IMPL N` calls one implementation N times over the
//! same inputs (`IMPL` = `none` is the loop alone), so that
//! `runtime/bench/mathcost.sh` can count instructions with callgrind and
//! subtract. `mathcost list` names the functions; `mathcost point` prints
//! both libraries' value at the shipped scenarios' 30 degree half angle;
//! `mathcost edges` both libraries' results on non-finite and huge inputs.
//!
//! The call sites (`grep -rn libm runtime/src`):
//!
//! | function | call site | what it computes |
//! |---|---|---|
//! | `tanf` | `VehicleSpec::fov_half_width_m` | half the camera footprint, `alt * tan(fov_half_angle)`: observation features 9, 10, 12, the sweep's grid and reach |
//! | `sqrtf` | `observation::nearest_obstacles` | horizontal clearance to each obstacle: which `K_NEAREST` are encoded and their clearance feature |
//! | `ceilf` | `sweep::Grid::of` | waypoints per axis of the lost-target sweep, `ceil(span / reach)` |
//! | `fabsf` | `sweep` | the sweep's distance tests and axis choice |
//!
//! `libm::round` (f64, `link::wire::fence_from_m`) has no micromath
//! counterpart: micromath is `f32` only. `libm::roundf` in `quant.rs` is in
//! unit tests only.

use std::hint::black_box;

use micromath::F32Ext;

/// Points per function for the accuracy sweep.
const ACCURACY_POINTS: usize = 1_000_000;
/// Distinct inputs cycled through by the cost loop (a power of two).
const COST_POINTS: usize = 4096;

/// One runtime call site: the function under both libraries, the exact
/// reference, and the inputs that call site sees.
struct Site {
    name: &'static str,
    /// The input range, in words, for the table.
    range: &'static str,
    libm: fn(f32) -> f32,
    micromath: fn(f32) -> f32,
    reference: fn(f64) -> f64,
    /// Input `i` of `n`.
    input: fn(usize, usize) -> f32,
}

/// Evenly spaced from `lo` to `hi`.
fn lerp(i: usize, n: usize, lo: f32, hi: f32) -> f32 {
    let t = i as f64 / (n - 1) as f64;
    (f64::from(lo) + t * (f64::from(hi) - f64::from(lo))) as f32
}

/// Evenly spaced in `log(x)` from `lo` to `hi` (both positive).
fn log_lerp(i: usize, n: usize, lo: f32, hi: f32) -> f32 {
    let t = i as f64 / (n - 1) as f64;
    (f64::from(lo).ln() + t * (f64::from(hi).ln() - f64::from(lo).ln())).exp() as f32
}

const SITES: &[Site] = &[
    Site {
        name: "tanf",
        // Half angles of 5 to 60 degrees; the shipped scenarios use 30, the
        // runtime's sample data 30 to 45.
        range: "`fov_half_width_m`: half angle 5..60 deg",
        libm: libm::tanf,
        micromath: F32Ext::tan,
        reference: f64::tan,
        input: |i, n| lerp(i, n, 5.0f32.to_radians(), 60.0f32.to_radians()),
    },
    Site {
        name: "sqrtf",
        // Squared horizontal distances for 0.1 m to 300 m: arenas of 100 to
        // 200 m a side.
        range: "`nearest_obstacles`: dx²+dy², 0.1..300 m",
        libm: libm::sqrtf,
        micromath: F32Ext::sqrt,
        reference: f64::sqrt,
        input: |i, n| {
            let d = log_lerp(i, n, 0.1, 300.0);
            d * d
        },
    },
    Site {
        name: "ceilf",
        // span / reach: up to 200 m over a footprint of a few metres and more.
        range: "`Grid::of`: span/reach 0..64",
        libm: libm::ceilf,
        micromath: F32Ext::ceil,
        reference: f64::ceil,
        input: |i, n| lerp(i, n, 0.0, 64.0),
    },
    Site {
        name: "fabsf",
        range: "sweep: offsets -300..300 m",
        libm: libm::fabsf,
        micromath: F32Ext::abs,
        reference: f64::abs,
        input: |i, n| lerp(i, n, -300.0, 300.0),
    },
];

/// Distance in units in the last place between two finite `f32`s.
fn ulps(a: f32, b: f32) -> u64 {
    // Map the bits to a monotonic integer line (negative floats reversed).
    let key = |x: f32| {
        let bits = x.to_bits() as i32;
        i64::from(if bits < 0 { i32::MIN - bits } else { bits })
    };
    key(a).abs_diff(key(b))
}

/// Largest errors of one implementation against the reference.
#[derive(Default)]
struct Errors {
    abs: f64,
    rel: f64,
    ulps: u64,
}

impl Errors {
    fn add(&mut self, got: f32, want: f64) {
        let abs = (f64::from(got) - want).abs();
        self.abs = self.abs.max(abs);
        if want != 0.0 {
            self.rel = self.rel.max(abs / want.abs());
        }
        self.ulps = self.ulps.max(ulps(got, want as f32));
    }
}

fn accuracy() {
    println!(
        "function\trange\tlibm_abs\tlibm_rel\tlibm_ulps\tmm_abs\tmm_rel\tmm_ulps\tmm_differing"
    );
    for s in SITES {
        let (mut l, mut m, mut differing) = (Errors::default(), Errors::default(), 0usize);
        for i in 0..ACCURACY_POINTS {
            let x = (s.input)(i, ACCURACY_POINTS);
            let want = (s.reference)(f64::from(x));
            let (got_l, got_m) = ((s.libm)(x), (s.micromath)(x));
            l.add(got_l, want);
            m.add(got_m, want);
            differing += usize::from(got_l.to_bits() != got_m.to_bits());
        }
        println!(
            "{}\t{}\t{:.2e}\t{:.2e}\t{}\t{:.2e}\t{:.2e}\t{}\t{}",
            s.name, s.range, l.abs, l.rel, l.ulps, m.abs, m.rel, m.ulps, differing
        );
    }
}

/// The shipped scenarios' footprint: `tan(30 deg)` under both libraries.
fn point() {
    let x = 30.0f32.to_radians();
    let want = f64::from(x).tan();
    let (l, m) = (libm::tanf(x), x.tan());
    println!(
        "tan(30 deg): f64 reference {want:.9}, libm {l:.9} ({:+.2e} relative), micromath {m:.9} ({:+.2e} relative)",
        (f64::from(l) - want) / want,
        (f64::from(m) - want) / want
    );
}

/// Inputs the bad-input tests feed the runtime (`tests/bad_input.rs`: NaN,
/// infinities, huge positions), where the two libraries also differ.
fn edges() {
    let xs = [f32::NAN, f32::INFINITY, -1.0, 0.0, 3.0e9];
    for s in SITES.iter().filter(|s| matches!(s.name, "sqrtf" | "ceilf")) {
        let row: Vec<String> = xs
            .iter()
            .map(|&x| format!("{x:e}: {:e} / {:e}", (s.libm)(x), (s.micromath)(x)))
            .collect();
        println!("- `{}` (libm / micromath) at {}", s.name, row.join(", "));
    }
}

/// `n` calls of `f`, summed so that none can be dropped.
#[inline(never)]
fn calls(f: impl Fn(f32) -> f32, inputs: &[f32; COST_POINTS], n: usize) -> f32 {
    let mut sum = 0.0f32;
    for i in 0..n {
        sum += f(black_box(inputs[i % COST_POINTS]));
    }
    sum
}

fn cost(name: &str, which: &str, n: usize) {
    let s = SITES
        .iter()
        .find(|s| s.name == name)
        .unwrap_or_else(|| panic!("unknown function {name}: see `mathcost list`"));
    let mut inputs = [0.0f32; COST_POINTS];
    for (i, x) in inputs.iter_mut().enumerate() {
        *x = (s.input)(i, COST_POINTS);
    }
    // Each arm passes a function item, so that `calls` is compiled once per
    // function and each call inlines as far as it would at a call site in
    // the runtime (through the `Site` table's function pointers it would not).
    let sum = match (name, which) {
        (_, "none") => calls(|x| x, &inputs, n),
        ("tanf", "libm") => calls(libm::tanf, &inputs, n),
        ("tanf", "micromath") => calls(F32Ext::tan, &inputs, n),
        ("sqrtf", "libm") => calls(libm::sqrtf, &inputs, n),
        ("sqrtf", "micromath") => calls(F32Ext::sqrt, &inputs, n),
        ("ceilf", "libm") => calls(libm::ceilf, &inputs, n),
        ("ceilf", "micromath") => calls(F32Ext::ceil, &inputs, n),
        ("fabsf", "libm") => calls(libm::fabsf, &inputs, n),
        ("fabsf", "micromath") => calls(F32Ext::abs, &inputs, n),
        _ => panic!("unknown implementation {which}: use none, libm or micromath"),
    };
    println!("{name} {which} {n} sum={sum}");
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args
        .iter()
        .map(String::as_str)
        .collect::<Vec<_>>()
        .as_slice()
    {
        ["accuracy"] => accuracy(),
        ["point"] => point(),
        ["edges"] => edges(),
        ["list"] => SITES.iter().for_each(|s| println!("{}", s.name)),
        ["cost", name, which, n] => cost(name, which, n.parse().expect("N is a count")),
        _ => {
            eprintln!("usage: mathcost accuracy | point | edges | list | cost FUNCTION none|libm|micromath N");
            std::process::exit(2);
        }
    }
}
