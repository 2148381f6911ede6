//! `tfdqn scenarios`: the shipped scenarios, one line each.

use world::scenario::BUILTIN;
use world::Scenario;

/// Arguments of `tfdqn scenarios` (none).
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Run `tfdqn scenarios`.
pub fn run(_args: &Args) -> anyhow::Result<()> {
    for (name, _) in BUILTIN {
        let s = Scenario::load(name)?;
        let layout = match &s.layout {
            Some(l) => format!("{} random", l.n),
            None => format!("{} fixed", s.obstacles.len()),
        };
        crate::outln!(
            "{name:<12} {:>4} m, {layout:>9} buildings  {}",
            s.side_m,
            s.description
        )?;
    }
    Ok(())
}
