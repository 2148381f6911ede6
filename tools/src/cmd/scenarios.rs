//! `tfdqn scenarios`: the shipped scenarios, one line each.

use world::scenario::BUILTIN;
use world::Scenario;

/// Arguments of `tfdqn scenarios` (none).
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Run `tfdqn scenarios`.
pub fn run(_args: &Args) -> anyhow::Result<()> {
    let width = BUILTIN.iter().map(|(n, _)| n.len()).max().unwrap_or(0);
    for (name, _) in BUILTIN {
        let s = Scenario::load(name)?;
        // A family's ranges, `lo-hi`; a plain scenario's values.
        let span = |[lo, hi]: [f64; 2]| match lo == hi {
            true => format!("{lo}"),
            false => format!("{lo}-{hi}"),
        };
        let [n_lo, n_hi] = s.buildings_range();
        let n = span([n_lo as f64, n_hi as f64]);
        let layout = match &s.layout {
            Some(_) => format!("{n} random"),
            None if !s.prisms.is_empty() => format!("{} polygon", s.prisms.len()),
            None => format!("{n} fixed"),
        };
        crate::outln!(
            "{name:<width$} {:>7} m, {layout:>10} buildings, {:<11}  {}",
            span(s.side_range_m()),
            s.dynamics.name(),
            s.description
        )?;
    }
    Ok(())
}
