//! The renderers: each generated block's ([`RENDERERS`]), from the JSON files
//! its marker names, and `table.md`'s ([`render_table_md`]), shared with
//! `tfdqn reproduce`.

use std::fmt::Write as _;

use anyhow::Context;
use serde_json::Value;

use super::query::{number, pm, query, Format, Sources};

/// A renderer of a generated block.
pub(super) struct Renderer {
    /// The name in the marker.
    pub(super) name: &'static str,
    /// Where it reads, as the marker must say.
    pub(super) sources: &'static str,
    /// The block's text (without the blank lines around it).
    pub(super) render: fn(&mut Sources) -> anyhow::Result<String>,
}

/// A `tfdqn bench generalise` table from its JSON, named once for the marker
/// and the renderer both.
macro_rules! generalise {
    ($name:literal, $json:literal) => {
        Renderer {
            name: $name,
            sources: $json,
            render: |s| render_generalise(s, $json),
        }
    };
}

/// A flying recipe's table from its two benches, hop and in wind
/// ([`render_flying`]), named once for the marker and the renderer both.
macro_rules! flying {
    ($name:literal, $hop:literal, $windy:literal) => {
        Renderer {
            name: $name,
            sources: concat!($hop, ", ", $windy),
            render: |s| render_flying(s, [$hop, $windy]),
        }
    };
}

/// Every renderer of generated blocks.
pub(super) const RENDERERS: [Renderer; 12] = [
    Renderer {
        name: "in-short",
        sources: "docs/results/table.json, policies/measured/general.json, docs/results/baselines/random-n5-*.json",
        render: render_in_short,
    },
    Renderer {
        name: "table-ii-goals",
        sources: "docs/results/table.json, policies/measured/general.json, policies/measured/general.export.json, docs/results/baselines/random-n5-*.json",
        render: render_goals,
    },
    Renderer {
        name: "policies",
        sources: "policies/measured/*.json, docs/results/baselines/*-greedy.json, docs/results/baselines/*-belief.json, docs/results/baselines/*-oracle.json",
        render: render_policies,
    },
    Renderer {
        name: "baselines",
        sources: "docs/results/baselines/paper-n*.json",
        render: render_baselines,
    },
    generalise!("generalise", "docs/results/generalisation/bench.json"),
    generalise!("generalise-fleet", "docs/results/generalisation/fleet.json"),
    generalise!("generalise-distilled", "docs/results/generalisation/distilled.json"),
    generalise!("generalise-gen2", "docs/results/generalisation/gen2.json"),
    flying!(
        "flying",
        "docs/results/generalisation/flying.json",
        "docs/results/generalisation/flying-windy.json"
    ),
    flying!(
        "flying-distilled",
        "docs/results/generalisation/flying-distilled.json",
        "docs/results/generalisation/flying-distilled-windy.json"
    ),
    Renderer {
        name: "ceiling",
        sources: "docs/results/generalisation/gen2.json, docs/results/generalisation/gen2-seed-2027.json",
        render: render_ceiling,
    },
    Renderer {
        name: "sweep-gap",
        sources: SWEEP_GAP,
        render: render_sweep_gap,
    },
];

/// The causal ceiling's benches: the second-generation fleet recipe's
/// `tfdqn bench generalise` on two evaluation seeds.
const CEILING: [&str; 2] = [
    "docs/results/generalisation/gen2.json",
    "docs/results/generalisation/gen2-seed-2027.json",
];

/// `tfdqn bench sweep`'s figures, as docs/results/make.sh writes them.
const SWEEP_GAP: &str = "docs/results/generalisation/sweep-gap.json";

const TABLE: &str = "docs/results/table.json";

/// The visible-steps goals of the scratch rows and the general policy (the
/// project's goals, not measurements), and the fine-tunes' share of their
/// scratch row.
const GOALS: [(&str, f64); 4] = [
    ("paper-n3", 450.0),
    ("paper-n5", 425.0),
    ("paper-n7", 400.0),
    ("general", 400.0),
];
const FINE_TUNE_GOAL: f64 = 0.95;

/// The shipped policies in the order the docs list them: the six rows of
/// Table II, then the general policies (the flying recipe's distilled, the
/// family's, the fleet's, the fleet's distilled and its second
/// generation). These are the
/// blobs at the top of `policies/`, their evaluations and export reports in
/// `policies/measured/`; every other blob is an experiment, in
/// `policies/experiments/` (policies/README.md).
const POLICIES: [&str; 11] = [
    "paper-n3",
    "paper-n5",
    "paper-n7",
    "paper-n3-to-n5",
    "paper-n5-to-n7",
    "paper-n3-to-n7",
    "general",
    "city-family",
    "city-fleet",
    "city-fleet-distilled",
    "city-fleet-gen2",
];

fn goal(name: &str) -> anyhow::Result<f64> {
    GOALS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, g)| *g)
        .with_context(|| format!("no goal for {name}"))
}

/// `paper-n3-to-n5` as `3 -> 5`.
fn short_row(name: &str) -> String {
    name.strip_prefix("paper-n")
        .unwrap_or(name)
        .replace("-to-n", " -> ")
}

/// The Table II rows of `docs/results/table.json`, in order.
fn table_rows(s: &mut Sources) -> anyhow::Result<Vec<(String, bool)>> {
    let data = s.json(TABLE)?;
    query(&data, "rows")?
        .as_array()
        .with_context(|| format!("rows in {TABLE} is not an array"))?
        .iter()
        .map(|r| {
            let name = r["row"]
                .as_str()
                .with_context(|| format!("a row of {TABLE} has no name"))?;
            Ok((name.to_string(), !r["init"].is_null()))
        })
        .collect()
}

fn baseline(scenario: &str, policy: &str) -> String {
    format!("docs/results/baselines/{scenario}-{policy}.json")
}

/// README, "In short": every shipped policy against its goal, the paper and the baselines.
fn render_in_short(s: &mut Sources) -> anyhow::Result<String> {
    let mut t = String::from(
        "| policy | visible steps of 500 | goal | paper | greedy | belief (causal ceiling) | oracle (ceiling) |\n|---|---|---|---|---|---|---|\n",
    );
    let rows = table_rows(s)?;
    let mut fine = (Vec::new(), Vec::new(), Vec::new());
    for (name, fine_tuned) in &rows {
        let r = format!("rows[row={name}]");
        let paper = s.fmt(
            TABLE,
            &format!("{r}.paper.avg_visible_steps"),
            Format::Fixed(1),
        )?;
        if *fine_tuned {
            fine.0.push(s.fmt(
                TABLE,
                &format!("{r}.ours.visible_steps.mean"),
                Format::Fixed(1),
            )?);
            fine.1
                .push(s.fmt(TABLE, &format!("{r}.fine_tune_ratio"), Format::Percent(1))?);
            fine.2.push(paper);
            continue;
        }
        writeln!(
            t,
            "| {name} | {} | {:.0} | {paper} | {} | {} | {} |",
            s.fmt(TABLE, &format!("{r}.ours.visible_steps"), Format::MeanCi(1))?,
            goal(name)?,
            s.fmt(
                TABLE,
                &format!("{r}.greedy.visible_steps.mean"),
                Format::Fixed(1)
            )?,
            s.fmt(
                TABLE,
                &format!("{r}.belief.visible_steps.mean"),
                Format::Fixed(1)
            )?,
            s.fmt(
                TABLE,
                &format!("{r}.oracle.visible_steps.mean"),
                Format::Fixed(1)
            )?,
        )?;
    }
    let labels: Vec<String> = rows
        .iter()
        .filter(|r| r.1)
        .map(|r| short_row(&r.0))
        .collect();
    writeln!(
        t,
        "| {} (a fifth of the steps) | {} ({} % of direct) | {:.0} % of direct | {} | | | |",
        labels.join(", "),
        fine.0.join(", "),
        fine.1.join(", "),
        100.0 * FINE_TUNE_GOAL,
        fine.2.join(", "),
    )?;
    let scenario = s.fmt("policies/measured/general.json", "scenario", Format::Str)?;
    write!(
        t,
        "| general, on {scenario} layouts never seen | {} | {:.0} | | {} | {} | {} |",
        s.fmt(
            "policies/measured/general.json",
            "stats.visible_steps",
            Format::MeanCi(1)
        )?,
        goal("general")?,
        s.fmt(
            &baseline(&scenario, "greedy"),
            "avg_visible_steps",
            Format::Fixed(1)
        )?,
        s.fmt(
            &baseline(&scenario, "belief"),
            "avg_visible_steps",
            Format::Fixed(1)
        )?,
        s.fmt(
            &baseline(&scenario, "oracle"),
            "avg_visible_steps",
            Format::Fixed(1)
        )?,
    )?;
    Ok(t)
}

/// `240000` as `240 k`, `2400000` as `2.4 M`.
fn steps_text(n: f64) -> String {
    // A run stops at the end of the round that passes its budget, so its
    // count is rounded: to 0.1 M, or to 1 k.
    if n >= 1e6 {
        format!("{} M", (n / 1e5).round() / 10.0)
    } else {
        format!("{} k", (n / 1e3).round())
    }
}

/// docs/experiments.md, "Table II": each row against its goal.
fn render_goals(s: &mut Sources) -> anyhow::Result<String> {
    let mut t = String::from(
        "| row | visible steps (of 500) | greedy | belief | oracle | goal | met | int8 agreement |\n|---|---|---|---|---|---|---|---|\n",
    );
    let rows = table_rows(s)?;
    let scratch_steps = s.num(TABLE, &format!("rows[row={}].train_steps", rows[0].0))?;
    for (name, fine_tuned) in &rows {
        let r = format!("rows[row={name}]");
        let ours = s.fmt(TABLE, &format!("{r}.ours.visible_steps"), Format::MeanCi(1))?;
        let mean = s.num(TABLE, &format!("{r}.ours.visible_steps.mean"))?;
        let oracle = s.fmt(
            TABLE,
            &format!("{r}.oracle.visible_steps.mean"),
            Format::Fixed(1),
        )?;
        let belief = s.fmt(
            TABLE,
            &format!("{r}.belief.visible_steps.mean"),
            Format::Fixed(1),
        )?;
        let agreement = s.fmt(TABLE, &format!("{r}.int8_agreement"), Format::Percent(2))?;
        if *fine_tuned {
            let steps = s.num(TABLE, &format!("{r}.train_steps"))?;
            let direct = s.num(TABLE, &format!("{r}.direct_visible_steps"))?;
            let ratio = s.num(TABLE, &format!("{r}.fine_tune_ratio"))?;
            let met = if ratio >= FINE_TUNE_GOAL {
                format!("yes ({:.1} %)", 100.0 * ratio)
            } else {
                format!(
                    "no: {:.1} %, {:.1} steps short",
                    100.0 * ratio,
                    FINE_TUNE_GOAL * direct - mean
                )
            };
            writeln!(
                t,
                "| {} ({} steps, 1/{:.0}) | {ours} | | {belief} | {oracle} | within {:.0} % of {direct:.1} | {met} | {agreement} % |",
                short_row(name),
                steps_text(steps),
                scratch_steps / steps,
                100.0 * (1.0 - FINE_TUNE_GOAL),
            )?;
        } else {
            let g = goal(name)?;
            writeln!(
                t,
                "| {name} | {ours} | {} | {belief} | {oracle} | >= {g:.0} | {} | {agreement} % |",
                s.fmt(
                    TABLE,
                    &format!("{r}.greedy.visible_steps"),
                    Format::MeanCi(1)
                )?,
                met_text(mean, g),
            )?;
        }
    }
    let general = "policies/measured/general.json";
    let scenario = s.fmt(general, "scenario", Format::Str)?;
    let mean = s.num(general, "stats.visible_steps.mean")?;
    let greedy = baseline(&scenario, "greedy");
    let g = goal("general")?;
    let mut met = met_text(mean, g);
    if mean > s.num(&greedy, "stats.visible_steps.mean")? {
        met += ", and above greedy";
    }
    write!(
        t,
        "| general on {scenario} (unseen layouts, {} steps) | {} | {} | {} | {} | >= {g:.0} | {met} | {} % |",
        steps_text(s.num("policies/measured/general.export.json", "env_steps")?),
        s.fmt(general, "stats.visible_steps", Format::MeanCi(1))?,
        s.fmt(&greedy, "stats.visible_steps", Format::MeanCi(1))?,
        s.fmt(&baseline(&scenario, "belief"), "avg_visible_steps", Format::Fixed(1))?,
        s.fmt(&baseline(&scenario, "oracle"), "avg_visible_steps", Format::Fixed(1))?,
        s.fmt("policies/measured/general.export.json", "report.agreement", Format::Percent(2))?,
    )?;
    Ok(t)
}

fn met_text(mean: f64, goal: f64) -> String {
    if mean >= goal {
        format!("yes, by {:.1}", mean - goal)
    } else {
        format!("no, {:.1} short", goal - mean)
    }
}

/// policies/README.md: each shipped blob's evaluation and export report.
fn render_policies(s: &mut Sources) -> anyhow::Result<String> {
    let mut t = String::from(
        "| blob | scenario | visible steps (of 500) | collisions | shield blocks into a building, per episode | greedy on the same seeds | belief (causal ceiling) | oracle (ceiling) | int8 agreement | unquantised |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
    );
    for (i, name) in POLICIES.iter().enumerate() {
        let eval = format!("policies/measured/{name}.json");
        let export = format!("policies/measured/{name}.export.json");
        let scenario = s.fmt(&eval, "scenario", Format::Str)?;
        let label = if scenario.starts_with("random-") {
            format!("{scenario} (layouts never seen)")
        } else if scenario.ends_with("-family") {
            format!("{scenario} (cities never seen)")
        } else if scenario.ends_with("-fleet") {
            format!("{scenario} (cities never seen, three vehicles)")
        } else {
            scenario.clone()
        };
        if i > 0 {
            t.push('\n');
        }
        write!(
            t,
            "| `{name}.tfdqn` | {label} | {} | {}/{} | {} | {} | {} | {} | {} % | {} % |",
            s.fmt(&eval, "stats.visible_steps", Format::MeanCi(1))?,
            s.fmt(&eval, "collision_episodes", Format::Fixed(0))?,
            s.fmt(&eval, "episodes", Format::Fixed(0))?,
            s.fmt(&eval, "avg_shield_collision_blocks", Format::Fixed(2))?,
            s.fmt(
                &baseline(&scenario, "greedy"),
                "stats.visible_steps",
                Format::MeanCi(1)
            )?,
            s.fmt(
                &baseline(&scenario, "belief"),
                "avg_visible_steps",
                Format::Fixed(1)
            )?,
            s.fmt(
                &baseline(&scenario, "oracle"),
                "avg_visible_steps",
                Format::Fixed(1)
            )?,
            s.fmt(&export, "report.agreement", Format::Percent(2))?,
            s.fmt(&export, "report.agreement_unquantised", Format::Percent(1))?,
        )?;
    }
    Ok(t)
}

/// README, "Baselines": every baseline on the three paper scenarios.
fn render_baselines(s: &mut Sources) -> anyhow::Result<String> {
    let mut t = String::from(
        "| scenario | policy | visible steps of 500 | avg distance m | reward | reward per tick | avg altitude m | collision episodes | occluded steps | longest loss |\n\
         |---|---|---|---|---|---|---|---|---|---|",
    );
    for scenario in ["paper-n3", "paper-n5", "paper-n7"] {
        for policy in ["random", "greedy", "lookahead", "belief", "oracle"] {
            let f = baseline(scenario, policy);
            write!(
                t,
                "\n| {scenario} | {policy} | {} | {} | {} | {} | {} | {} | {} | {} |",
                s.fmt(&f, "stats.visible_steps", Format::MeanCi(1))?,
                s.fmt(&f, "stats.avg_distance", Format::MeanCi(1))?,
                s.fmt(&f, "avg_reward", Format::Fixed(0))?,
                s.fmt(&f, "avg_reward_per_tick", Format::Fixed(0))?,
                s.fmt(&f, "avg_altitude", Format::Fixed(1))?,
                s.fmt(&f, "collision_episodes", Format::Fixed(0))?,
                s.fmt(&f, "avg_occluded_steps", Format::Fixed(1))?,
                s.fmt(&f, "avg_longest_loss", Format::Fixed(1))?,
            )?;
        }
    }
    Ok(t)
}

/// `table.md` from the `table.json` beside it: the text `tfdqn reproduce`
/// writes and `docs/results/table.md` must be.
pub(crate) fn render_table_md(t: &Value) -> anyhow::Result<String> {
    let n =
        |v: &Value, q: &str| -> anyhow::Result<f64> { number(query(v, q)?).context(q.to_string()) };
    let budget = query(t, "budget")?
        .as_str()
        .context("budget is not a string")?;
    let rows = query(t, "rows")?
        .as_array()
        .context("rows is not an array")?;
    let episodes = rows
        .first()
        .map(|r| n(r, "ours.episodes"))
        .transpose()?
        .unwrap_or(0.0);
    let mut md = format!(
        "# Table II, reproduced (`tfdqn reproduce --budget {budget}`)\n\n\
         Every figure of ours is the exported int8 blob flown through the runtime's integer path (shield on), greedy, \
         on {episodes} held-out evaluation episodes (seed {}); mean ± 95 % interval. Paper: Bhagat & Sujit, Table II. \
         Visible steps are out of 500.\n\n",
        n(t, "eval_seed")?
    );
    md += "| row | scenario | paper visible | ours visible | greedy visible | lookahead visible | belief visible (causal ceiling) | oracle visible (ceiling) | paper distance | ours distance | paper reward | ours reward | ours collisions | int8 agreement | train steps | train s |\n";
    md += "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for r in rows {
        let text = |q: &str| -> anyhow::Result<&str> {
            query(r, q)?
                .as_str()
                .with_context(|| format!("{q} is not a string"))
        };
        writeln!(
            md,
            "| {} | {} | {:.1} | {} | {} | {} | {} | {} | {:.1} | {} | {:.1} | {} | {}/{} | {} | {} | {:.0} |",
            text("row")?,
            text("scenario")?,
            n(r, "paper.avg_visible_steps")?,
            pm(query(r, "ours.visible_steps")?, 1)?,
            pm(query(r, "greedy.visible_steps")?, 1)?,
            pm(query(r, "lookahead.visible_steps")?, 1)?,
            pm(query(r, "belief.visible_steps")?, 1)?,
            pm(query(r, "oracle.visible_steps")?, 1)?,
            n(r, "paper.avg_distance")?,
            pm(query(r, "ours.avg_distance")?, 1)?,
            n(r, "paper.avg_reward")?,
            pm(query(r, "ours.reward")?, 1)?,
            n(r, "ours.collision_episodes")?,
            n(r, "ours.episodes")?,
            // A run whose export report could not be read has no agreement (null).
            match query(r, "int8_agreement")?.as_f64() {
                Some(a) => format!("{:.2} %", 100.0 * a),
                None => "unknown".into(),
            },
            n(r, "train_steps")?,
            n(r, "train_seconds")?,
        )?;
    }
    // Both objectives, where the table has them (tables written before
    // they existed have not).
    if rows.iter().all(|r| query(r, "ours.objectives").is_ok()) {
        md += "\nThe same episodes on both objectives: visible steps, and the paper's reward (Algorithm 1) per tick of the episode, \
               with the mean 3D distance, the mean altitude and the share of steps in the top quarter of the altitude band.\n\n";
        md += "| row | policy | visible steps | reward per tick | 3D distance m | altitude m | top quarter |\n";
        md += "|---|---|---|---|---|---|---|\n";
        for r in rows {
            let row = query(r, "row")?.as_str().context("row is not a string")?;
            for who in ["ours", "greedy", "lookahead", "belief"] {
                let q = |field: &str| format!("{who}.{field}");
                writeln!(
                    md,
                    "| {row} | {who} | {} | {} | {} | {} | {:.0} % |",
                    pm(query(r, &q("visible_steps"))?, 1)?,
                    pm(query(r, &q("objectives.reward_per_tick"))?, 0)?,
                    pm(query(r, &q("objectives.avg_distance_3d"))?, 1)?,
                    pm(query(r, &q("objectives.avg_altitude"))?, 1)?,
                    100.0 * n(r, &q("objectives.altitude_quarters[3]"))?,
                )?;
            }
        }
    }
    write!(
        md,
        "\nFine-tuned rows train a fifth of the steps of a scratch row, starting from the earlier row's weights with exploration 0.1.\n\
         The oracle is no controller but a ceiling: it reads each episode's future (the target's whole path) \
         and flies the best plan, so no policy can score more on the same episodes. \
         The belief planner (`--policy belief`) is the causal ceiling: the strongest flyer we have that knows only what the vehicle knows.\n\
         Whole reproduction: {:.0} s on this machine.\n",
        n(t, "seconds")?
    )?;
    Ok(md)
}

/// docs/experiments.md, "Families": `tfdqn bench generalise`'s table from
/// `path`, a row per scenario, refusals said as such.
fn render_generalise(s: &mut Sources, path: &str) -> anyhow::Result<String> {
    let data = s.json(path)?;
    let rows = query(&data, "rows")?
        .as_array()
        .context("rows is not an array")?;
    let seeds = query(&data, "policies")?
        .as_array()
        .context("policies is not an array")?
        .len();
    let mut t = format!(
        "| scenario | recipe ({seeds} training seeds) | of the oracle | of the better baseline | greedy | lookahead | belief (causal ceiling) | oracle | collision episodes |\n\
         |---|---|---|---|---|---|---|---|---|",
    );
    let stat = |v: &Value| -> anyhow::Result<String> {
        match v.get("ci95").map(Value::is_null) {
            Some(false) => pm(v, 1),
            _ => Ok(format!("{:.1}", number(query(v, "mean")?)?)),
        }
    };
    let share = |v: &Value| match v.as_f64() {
        Some(x) => format!("{:.1} %", 100.0 * x),
        None => "-".into(),
    };
    for r in rows {
        let name = query(r, "scenario")?
            .as_str()
            .context("scenario is not a string")?;
        let recipe = match query(r, "recipe")? {
            Value::Null => {
                let why = query(r, "blobs[0].refused")?.as_str().unwrap_or_default();
                match why.contains("another vehicle") {
                    true => "refused: another vehicle".to_string(),
                    false => "refused".to_string(),
                }
            }
            v => stat(v)?,
        };
        let ceiling = |key: &str| -> anyhow::Result<String> {
            Ok(match query(r, key) {
                Ok(Value::Null) => "- (not for this dynamics)".to_string(),
                Ok(v) => format!("{:.1}", number(query(v, "mean")?)?),
                // A bench run before the belief planner existed.
                Err(_) => "not measured".to_string(),
            })
        };
        let (belief, mut oracle) = (ceiling("belief")?, ceiling("oracle")?);
        if let Ok(Value::String(d)) = query(r, "oracle_dynamics") {
            oracle += &format!(" ({d})");
        }
        write!(
            t,
            "\n| {name} | {recipe} | {} | {} | {} | {} | {belief} | {oracle} | {} |",
            share(query(r, "of_oracle")?),
            share(query(r, "of_best_baseline")?),
            pm(query(r, "greedy")?, 1)?,
            pm(query(r, "lookahead")?, 1)?,
            number(query(r, "collision_episodes")?)?,
        )?;
    }
    Ok(t)
}

/// docs/training.md, "Training in the flying world": a flying recipe's two
/// benches (`benches`: hop first, then in wind, on the same episodes), per
/// scenario: the recipe under the hop and in wind, what it keeps, and the
/// baselines and ceilings in wind, for the scenarios both flew.
fn render_flying(s: &mut Sources, benches: [&str; 2]) -> anyhow::Result<String> {
    let hop = s.json(benches[0])?;
    let windy = s.json(benches[1])?;
    let seeds = query(&windy, "policies")?
        .as_array()
        .context("policies is not an array")?
        .len();
    let mut t = format!(
        "| scenario | in wind, decisions every | recipe ({seeds} training seeds), hop | in wind | kept in wind | of the belief planner in wind | greedy in wind | lookahead in wind | belief planner in wind | hop bound | collision episodes, both |\n\
         |---|---|---|---|---|---|---|---|---|---|---|",
    );
    let mean = |v: &Value| -> anyhow::Result<f64> { number(query(v, "mean")?) };
    let stat = |v: &Value| -> anyhow::Result<String> {
        match v.get("ci95").map(Value::is_null) {
            Some(false) => pm(v, 1),
            _ => Ok(format!("{:.1}", mean(v)?)),
        }
    };
    let rows = |v: &Value| -> anyhow::Result<Vec<Value>> {
        Ok(query(v, "rows")?
            .as_array()
            .context("rows is not an array")?
            .clone())
    };
    let hop_rows = rows(&hop)?;
    // The scenarios both benches flew, paired by name (a bench made before
    // a scenario shipped lacks its row).
    for w in &rows(&windy)? {
        let name = query(w, "scenario")?
            .as_str()
            .context("scenario is not a string")?;
        let Some(h) = hop_rows
            .iter()
            .find(|h| h.get("scenario").and_then(Value::as_str) == Some(name))
        else {
            continue;
        };
        let (rh, rw) = (query(h, "recipe")?, query(w, "recipe")?);
        let (kept, of_belief) = match (rh, rw) {
            (Value::Null, _) | (_, Value::Null) => ("-".to_string(), "-".to_string()),
            _ => (
                format!("{:.1} %", 100.0 * mean(rw)? / mean(rh)?),
                format!("{:.1} %", 100.0 * mean(rw)? / mean(query(w, "belief")?)?),
            ),
        };
        let or_refused = |v: &Value| match v {
            Value::Null => Ok("refused".to_string()),
            v => stat(v),
        };
        write!(
            t,
            "\n| {name} | {} ms | {} | {} | {kept} | {of_belief} | {} | {} | {:.1} | {:.1} | {} |",
            number(query(w, "tick_ms")?)?,
            or_refused(rh)?,
            or_refused(rw)?,
            pm(query(w, "greedy")?, 1)?,
            pm(query(w, "lookahead")?, 1)?,
            mean(query(w, "belief")?)?,
            mean(query(w, "oracle")?)?,
            number(query(h, "collision_episodes")?)? + number(query(w, "collision_episodes")?)?,
        )?;
    }
    Ok(t)
}

/// docs/experiments.md, "The causal ceiling": per scenario and evaluation
/// seed, the oracle, the belief planner and its share of the oracle, the
/// recipe with its sweep on the grid and steered by the belief (and the
/// recipe's share of the planner), lookahead and greedy, from [`CEILING`].
fn render_ceiling(s: &mut Sources) -> anyhow::Result<String> {
    let mut t = String::from(
        "| scenario | seed | oracle | belief planner | of the oracle | recipe, grid sweep | belief sweep | recipe of the planner | lookahead | greedy |\n\
         |---|---|---|---|---|---|---|---|---|---|",
    );
    let mean = |v: &Value| -> anyhow::Result<String> {
        Ok(match v {
            Value::Null => "-".to_string(),
            v => format!("{:.1}", number(query(v, "mean")?)?),
        })
    };
    let share = |v: &Value| match v.as_f64() {
        Some(x) => format!("{:.1} %", 100.0 * x),
        None => "-".into(),
    };
    let benches = CEILING
        .iter()
        .map(|path| s.json(path))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let n_rows = query(&benches[0], "rows")?
        .as_array()
        .context("rows is not an array")?
        .len();
    for i in 0..n_rows {
        for bench in benches.iter().map(|b| b.as_ref()) {
            let r = query(bench, &format!("rows[{i}]"))?;
            let name = query(r, "scenario")?
                .as_str()
                .context("scenario is not a string")?;
            let mut oracle = mean(query(r, "oracle")?)?;
            if let Ok(Value::String(d)) = query(r, "oracle_dynamics") {
                oracle += &format!(" ({d})");
            }
            write!(
                t,
                "\n| {name} | {} | {oracle} | {} | {} | {} | {} | {} | {} | {} |",
                number(query(bench, "seed")?)?,
                mean(query(r, "belief")?)?,
                share(query(r, "belief_of_oracle")?),
                mean(query(r, "recipe")?)?,
                mean(query(r, "recipe_belief_sweep")?)?,
                share(query(r, "of_belief")?),
                mean(query(r, "lookahead")?)?,
                mean(query(r, "greedy")?)?,
            )?;
        }
    }
    Ok(t)
}

/// `tfdqn bench sweep`'s table: each blob with and without its sweep on the
/// same held-out episodes, the gap from the per-episode differences.
fn render_sweep_gap(s: &mut Sources) -> anyhow::Result<String> {
    let data = s.json(SWEEP_GAP)?;
    let rows = query(&data, "rows")?
        .as_array()
        .with_context(|| format!("rows in {SWEEP_GAP} is not an array"))?;
    let mut t = format!(
        "| policy | family ({} episodes) | with the sweep | network alone | gap (95 % interval) | episodes the sweep changes (wins, losses) |\n\
         |---|---|---|---|---|---|",
        number(query(&data, "episodes")?)?
    );
    for r in rows {
        let text = |q: &str| -> anyhow::Result<&str> {
            query(r, q)?
                .as_str()
                .with_context(|| format!("{q} in {SWEEP_GAP} is not a string"))
        };
        let policy = text("policy")?;
        let policy = policy.rsplit('/').next().unwrap_or(policy);
        write!(
            t,
            "\n| `{policy}` | {} | {} | {} | {:.1} ± {:.1} % | {} ({}, {}) |",
            text("scenario")?,
            pm(query(r, "with_sweep")?, 1)?,
            pm(query(r, "alone")?, 1)?,
            100.0 * number(query(r, "gap")?)?,
            100.0 * number(query(r, "gap_ci95")?)?,
            number(query(r, "changed")?)?,
            number(query(r, "sweep_wins")?)?,
            number(query(r, "sweep_losses")?)?,
        )?;
    }
    Ok(t)
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use serde_json::json;

    use super::*;

    /// The names of the files in `dir` of the repository that end in `ext`,
    /// without it, sorted.
    fn names_in(dir: &str, ext: &str) -> Vec<String> {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(dir);
        let mut names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("listing {}: {e}", dir.display()))
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter_map(|f| f.strip_suffix(ext).map(str::to_owned))
            .collect();
        names.sort();
        names
    }

    /// The top of `policies/` holds the blobs of the table and no other, so
    /// a newcomer sees which to fly, and `policies/measured/` holds exactly
    /// their evaluations and export reports (issue 33).
    #[test]
    fn the_top_of_policies_holds_exactly_the_tables_blobs() {
        let mut shipped: Vec<String> = POLICIES.iter().map(|p| p.to_string()).collect();
        shipped.sort();
        assert_eq!(names_in("policies", ".tfdqn"), shipped);
        assert_eq!(names_in("policies/measured", ".export.json"), shipped);
        let evals: Vec<String> = names_in("policies/measured", ".json")
            .into_iter()
            .filter(|n| !n.ends_with(".export"))
            .collect();
        assert_eq!(evals, shipped);
        // Every experiment keeps its evaluation and export report beside it.
        let experiments = names_in("policies/experiments", ".tfdqn");
        assert!(!experiments.is_empty());
        assert_eq!(
            names_in("policies/experiments", ".export.json"),
            experiments
        );
    }

    /// A row per blob and family, the gap as a percentage of the mean with
    /// the sweep; a row with a figure missing is an error naming it.
    #[test]
    fn the_sweep_gap_table_has_a_row_per_blob_and_family() {
        let stat = |m: f64| json!({ "mean": m, "ci95": 2.5 });
        let row = json!({
            "scenario": "city-fleet", "policy": "policies/a.tfdqn",
            "with_sweep": stat(450.0), "alone": stat(441.0),
            "gap": 0.02, "gap_ci95": 0.00456, "changed": 30, "sweep_wins": 24, "sweep_losses": 6,
        });
        let mut s = Sources::new(Path::new("/nonexistent"));
        s.insert(
            SWEEP_GAP,
            json!({ "episodes": 2000, "rows": [row.clone(), row] }),
        );
        let t = render_sweep_gap(&mut s).unwrap();
        assert_eq!(t.lines().count(), 4, "{t}");
        assert!(t.starts_with("| policy | family (2000 episodes) |"), "{t}");
        assert_eq!(
            t.lines().nth(2).unwrap(),
            "| `a.tfdqn` | city-fleet | 450.0 ± 2.5 | 441.0 ± 2.5 | 2.0 ± 0.5 % | 30 (24, 6) |"
        );
        let mut s = Sources::new(Path::new("/nonexistent"));
        s.insert(
            SWEEP_GAP,
            json!({ "episodes": 2000, "rows": [{ "policy": "a", "scenario": "b" }] }),
        );
        let e = format!("{:#}", render_sweep_gap(&mut s).unwrap_err());
        assert!(e.contains("with_sweep"), "{e}");
    }
}
