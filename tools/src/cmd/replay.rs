//! `tfdqn replay`: one self-contained HTML file that plays an episode.

use std::path::{Path, PathBuf};

use anyhow::Context;
use world::Scenario;

use crate::output;
use crate::policies;
use crate::viz;
use crate::viz::episode_log::EpisodeLog;

/// Where an episode comes from: a run in the world model, or a log file.
/// Shared by `tfdqn replay` and `tfdqn plot trajectory`.
#[derive(clap::Args, Debug)]
pub struct EpisodeArgs {
    /// A shipped scenario name (see `tfdqn scenarios`) or a path to a TOML file.
    #[arg(long, required_unless_present = "log")]
    pub scenario: Option<String>,
    /// `random`, `greedy`, `lookahead`, `belief` (the causal ceiling), `oracle` (the clairvoyant ceiling), or a path to a `.tfdqn` policy blob.
    #[arg(long, required_unless_present = "log")]
    pub policy: Option<String>,
    /// Seed: the episode is the first one of `tfdqn eval --seed SEED`.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Draw an episode log instead (JSON, `docs/replay-log.md`), e.g. from SITL.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["scenario", "policy"])]
    pub log: Option<PathBuf>,
}

/// Largest episode log read (`--log`), bytes: a log holds a few hundred
/// bytes a tick, so this is episodes of several hundred thousand ticks.
pub const MAX_EPISODE_LOG_BYTES: u64 = 256 << 20;

impl EpisodeArgs {
    /// Run the episode, or read its log.
    pub fn episode(&self) -> anyhow::Result<EpisodeLog> {
        if let Some(path) = &self.log {
            let text = base::input_file::read_to_string(path, MAX_EPISODE_LOG_BYTES)
                .context("the episode log")?;
            return EpisodeLog::from_json(&text)
                .with_context(|| format!("{} is not a valid episode log", path.display()));
        }
        // clap requires both without --log; say so again rather than panic.
        let (Some(scenario), Some(policy)) = (&self.scenario, &self.policy) else {
            anyhow::bail!("give --scenario and --policy, or --log FILE");
        };
        let scenario = Scenario::load(scenario)?;
        let mut policy = policies::from_arg(policy, &scenario, self.seed)?;
        Ok(EpisodeLog::record(&scenario, policy.as_mut(), self.seed))
    }
}

/// Arguments of `tfdqn replay`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub episode: EpisodeArgs,
    /// The HTML file to write.
    #[arg(long, value_name = "FILE.html")]
    pub out: PathBuf,
}

/// Run `tfdqn replay`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    check_html(&args.out)?;
    viz::check_out_dir(&args.out)?;
    let log = args.episode.episode()?;
    let page = viz::replay_page::html(&log);
    output::write_atomic(&args.out, page.as_bytes())?;
    crate::outln!("{}", viz::wrote_episode(&args.out, &log))?;
    Ok(())
}

fn check_html(path: &Path) -> anyhow::Result<()> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    anyhow::ensure!(
        matches!(ext.as_deref(), Some("html" | "htm")),
        "--out {} must end in .html: the replay is a web page",
        path.display()
    );
    Ok(())
}
