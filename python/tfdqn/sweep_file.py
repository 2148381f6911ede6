"""A sweep file: recipes x seeds, and the held-out evaluation every trial gets.

::

    seeds = [0, 1]                    # every recipe trains once per seed

    [eval]                            # the held-out evaluation of every trial
    scenarios = ["paper-n3"]          # shipped names or TOML paths
    episodes = 30
    seed = 2026                       # tfdqn eval --seed: disjoint from training

    [[recipe]]
    name = "default"                  # the trial folders are <name>__<seed>
    scenario = "paper-n3"             # tfdqn train --scenario
    steps = 50000                     # tfdqn train --steps
    config = "my-config.toml"         # optional: tfdqn train --config
    set = ["double=false"]            # optional: tfdqn train --set, in order
    allow_low_agreement = false       # optional: tfdqn train --allow-low-agreement

Paths (a recipe's ``config``, a scenario given as a ``.toml`` file) are
relative to the sweep file. Their text is read here, on the machine that
starts the sweep, and travels with the trial, so a Ray worker needs only
the ``tfdqn`` binary, not the files. Anything wrong (an unknown field, a
wrong type, a duplicate name, a missing file) raises :class:`SweepFileError`
naming the file and the field, before any trial starts.
"""

import hashlib
import json
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
TOP_FIELDS = {"seeds", "eval", "recipe", "description"}
EVAL_FIELDS = {"scenarios", "episodes", "seed"}
RECIPE_FIELDS = {"name", "scenario", "steps", "config", "set", "allow_low_agreement"}
# The trainer's own limits (trainer::config::MAX_TOTAL_STEPS, MAX_EPISODES),
# checked here too so that a typo fails before a cluster is started.
MAX_STEPS = 10_000_000_000
MAX_EPISODES = 1_000_000
MAX_SEED = 2**64 - 1


class SweepFileError(ValueError):
    """A sweep file that cannot be run: the message names the file and the field."""


@dataclass(frozen=True)
class Scenario:
    """A scenario a trial trains or is evaluated on: a shipped name, or a
    TOML file whose text travels with the trial."""

    label: str  # the shipped name, or the file's stem: names eval-<label>.json
    name: str | None = None
    file_name: str | None = None
    text: str | None = None


@dataclass(frozen=True)
class Recipe:
    """One ``tfdqn train`` recipe: everything but the seed."""

    name: str
    scenario: Scenario
    steps: int
    config_name: str | None
    config_text: str | None
    overrides: tuple[str, ...]
    allow_low_agreement: bool


@dataclass(frozen=True)
class HeldOut:
    """The held-out evaluation: ``tfdqn eval --episodes N --seed K`` on each scenario."""

    scenarios: tuple[Scenario, ...]
    episodes: int
    seed: int


@dataclass(frozen=True)
class Trial:
    """One recipe trained on one seed, then evaluated on the held-out scenarios."""

    recipe: Recipe
    seed: int
    held_out: HeldOut

    @property
    def name(self) -> str:
        """The trial's folder name, ``<recipe>__<seed>`` (the trainer's run names' form)."""
        return f"{self.recipe.name}__{self.seed}"

    def spec(self) -> dict:
        """Everything a worker needs to run the trial, as plain data (it is
        sent to Ray workers and fingerprinted in ``done.json``)."""
        inputs = {}
        train = ["train", "--scenario", _scenario_arg(self.recipe.scenario, inputs)]
        if self.recipe.config_name is not None:
            _add_input(inputs, self.recipe.config_name, self.recipe.config_text)
            train += ["--config", "@input:" + self.recipe.config_name]
        for override in self.recipe.overrides:
            train += ["--set", override]
        train += ["--steps", str(self.recipe.steps), "--seed", str(self.seed)]
        if self.recipe.allow_low_agreement:
            train.append("--allow-low-agreement")
        evals = [
            {"label": s.label, "scenario": _scenario_arg(s, inputs)} for s in self.held_out.scenarios
        ]
        return {
            "trial": self.name,
            "recipe": self.recipe.name,
            "seed": self.seed,
            "train": train,
            "eval": evals,
            "episodes": self.held_out.episodes,
            "eval_seed": self.held_out.seed,
            "inputs": inputs,
        }

    def fingerprint(self) -> str:
        """A hash of :meth:`spec`: a finished trial whose recipe has changed since is not taken as done."""
        return hashlib.sha256(json.dumps(self.spec(), sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file."""

    path: Path
    recipes: tuple[Recipe, ...]
    seeds: tuple[int, ...]
    held_out: HeldOut

    def trials(self) -> list[Trial]:
        """Every recipe x seed, recipe-major, in the file's order."""
        return [Trial(r, s, self.held_out) for r in self.recipes for s in self.seeds]


def _scenario_arg(scenario: Scenario, inputs: dict) -> str:
    if scenario.name is not None:
        return scenario.name
    _add_input(inputs, scenario.file_name, scenario.text)
    return "@input:" + scenario.file_name


def _add_input(inputs: dict, name: str, text: str) -> None:
    """A file for the worker's scratch folder, under its own name (so that
    the trainer's errors name it); two different files of one name cannot
    both travel."""
    if inputs.get(name, text) != text:
        raise SweepFileError(f"two different files named {name} in one trial: rename one")
    inputs[name] = text


def load_sweep(path) -> Sweep:
    """Read and check a sweep file; :class:`SweepFileError` names what is wrong."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as e:
        raise SweepFileError(f"{path}: cannot read the sweep file: {e.strerror or e}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise SweepFileError(f"{path}: not valid TOML: {e}") from None
    fail = _failer(path)
    _known(fail, data, TOP_FIELDS, "")
    seeds = _int_list(fail, data, "seeds", 0, MAX_SEED)
    if len(set(seeds)) != len(seeds):
        fail("seeds", "a seed is listed twice")
    held_out = _held_out(fail, path, _table(fail, data, "eval"))
    recipes_data = data.get("recipe")
    if not isinstance(recipes_data, list) or not recipes_data:
        fail("recipe", "at least one [[recipe]] table is needed")
    recipes = tuple(_recipe(fail, path, i, r) for i, r in enumerate(recipes_data))
    names = [r.name for r in recipes]
    for name in names:
        if names.count(name) > 1:
            fail("recipe.name", f"{name!r} names two recipes")
    sweep = Sweep(path=path, recipes=recipes, seeds=tuple(seeds), held_out=held_out)
    for trial in sweep.trials():
        try:
            trial.spec()
        except SweepFileError as e:
            fail(f"recipe {trial.recipe.name!r}", str(e))
    return sweep


def _failer(path: Path):
    def fail(field: str, problem: str):
        raise SweepFileError(f"{path}: {field}: {problem}")

    return fail


def _known(fail, table: dict, fields: set, prefix: str) -> None:
    for key in table:
        if key not in fields:
            fail(prefix + key, f"unknown field (known: {', '.join(sorted(fields))})")


def _table(fail, data: dict, key: str) -> dict:
    value = data.get(key)
    if not isinstance(value, dict):
        fail(key, f"a [{key}] table is needed")
    return value


def _int(fail, table: dict, key: str, field: str, low: int, high: int) -> int:
    value = table.get(key)
    if value is None:
        fail(field, "missing")
    if not isinstance(value, int) or isinstance(value, bool) or not low <= value <= high:
        fail(field, f"{value!r} is not an integer in {low}..={high}")
    return value


def _int_list(fail, table: dict, key: str, low: int, high: int) -> list[int]:
    value = table.get(key)
    if not isinstance(value, list) or not value:
        fail(key, "a non-empty list of integers is needed")
    return [_int(fail, {key: v}, key, f"{key}[{i}]", low, high) for i, v in enumerate(value)]


def _str(fail, table: dict, key: str, field: str) -> str:
    value = table.get(key)
    if not isinstance(value, str) or not value:
        fail(field, "a non-empty string is needed" if value is None else f"{value!r} is not a non-empty string")
    return value


def _scenario(fail, sweep_path: Path, value: str, field: str) -> Scenario:
    """A shipped name stays a name; a ``.toml`` path is read, relative to the sweep file."""
    if not value.endswith(".toml"):
        return Scenario(label=value, name=value)
    file = sweep_path.parent / value
    return Scenario(label=file.stem, file_name=file.name, text=_read(fail, file, field))


def _read(fail, file: Path, field: str) -> str:
    try:
        return file.read_text()
    except OSError as e:
        fail(field, f"cannot read {file}: {e.strerror or e}")


def _held_out(fail, sweep_path: Path, table: dict) -> HeldOut:
    _known(fail, table, EVAL_FIELDS, "eval.")
    names = table.get("scenarios")
    if not isinstance(names, list) or not names:
        fail("eval.scenarios", "a non-empty list of scenario names or TOML paths is needed")
    scenarios = tuple(
        _scenario(fail, sweep_path, _str(fail, {"s": n}, "s", f"eval.scenarios[{i}]"), f"eval.scenarios[{i}]")
        for i, n in enumerate(names)
    )
    labels = [s.label for s in scenarios]
    for label in labels:
        if labels.count(label) > 1:
            fail("eval.scenarios", f"two scenarios would both write eval-{label}.json")
    episodes = _int(fail, table, "episodes", "eval.episodes", 1, MAX_EPISODES)
    seed = _int(fail, table, "seed", "eval.seed", 0, MAX_SEED)
    return HeldOut(scenarios=scenarios, episodes=episodes, seed=seed)


def _recipe(fail, sweep_path: Path, index: int, table) -> Recipe:
    prefix = f"recipe[{index}]."
    if not isinstance(table, dict):
        fail(prefix[:-1], "a [[recipe]] table is needed")
    _known(fail, table, RECIPE_FIELDS, prefix)
    name = _str(fail, table, "name", prefix + "name")
    if not NAME_PATTERN.match(name) or "__" in name:
        fail(prefix + "name", f"{name!r} must be letters, digits, '.', '_' or '-' (no '__'): it names folders")
    scenario = _scenario(fail, sweep_path, _str(fail, table, "scenario", prefix + "scenario"), prefix + "scenario")
    steps = _int(fail, table, "steps", prefix + "steps", 1, MAX_STEPS)
    config_name = config_text = None
    if "config" in table:
        file = sweep_path.parent / _str(fail, table, "config", prefix + "config")
        config_name, config_text = file.name, _read(fail, file, prefix + "config")
    overrides = table.get("set", [])
    if not isinstance(overrides, list):
        fail(prefix + "set", 'a list of "FIELD=VALUE" strings is needed')
    for i, override in enumerate(overrides):
        if not isinstance(override, str) or "=" not in override:
            fail(f"{prefix}set[{i}]", f'{override!r} is not a "FIELD=VALUE" string')
    allow = table.get("allow_low_agreement", False)
    if not isinstance(allow, bool):
        fail(prefix + "allow_low_agreement", f"{allow!r} is not true or false")
    return Recipe(
        name=name,
        scenario=scenario,
        steps=steps,
        config_name=config_name,
        config_text=config_text,
        overrides=tuple(overrides),
        allow_low_agreement=allow,
    )
