"""What a sweep runs: the grid (scenarios × configurations × seeds), the training schedule
and the evaluation, read from a YAML file (``eval/sweep.yaml``) and overridden by flags.

A *configuration* is ``baseline`` (every reward component on) or ``no_<component>`` (that
one of ``uavfire.reward.COMPONENTS`` switched off through the env override
``disabled_rewards``); ``all`` names the paper's 11.  Every (scenario, configuration, seed)
is one :class:`Job` of kind ``train``; each scenario also gets one job of kind
``baselines`` that evaluates the heuristic policies once.  A trial's *learner* is ``td3``
(``uavfire train``: APE2-TD3 or plain TD3, as the recipe says) or ``ppo`` (the comparison
learner, RLlib's PPO as ``uavfire ppo``, with the ``ppo:`` settings).

Bad input raises ``ValueError`` with a one-line message.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uavfire.baselines import BASELINES, UNTRAINED
from uavfire.fileio import check_input_file, read_yaml_file
from uavfire.reward import COMPONENTS
from uavfire.validation import check_seed

BASELINE_CONFIG = "baseline"
CONFIGS = (BASELINE_CONFIG,) + tuple(f"no_{name}" for name in COMPONENTS)
"""The paper's 11 configurations: all components on, then each of the ten removed."""
SCENARIOS = (1, 2, 3, 4, 5, 6)
"""The default grid: the paper's six (``uavfire.scenarios.PAPER_SCENARIOS``)."""
ALLOWED_SCENARIOS = (1, 2, 3, 4, 5, 6, 7)
"""Every scenario a sweep may name (7: the wind-driven front, ``uavfire.front``)."""

SPEC_KEYS = (
    "scenarios",
    "seeds",
    "configs",
    "train_config",
    "train",
    "train_by_scenario",
    "eval_episodes",
    "eval_seed",
    "baselines",
    "cpus_per_trial",
    "max_failures",
    "learner",
    "ppo",
)
LEARNERS = ("td3", "ppo")
"""``td3``: ``uavfire train`` (the recipe's ``ape2`` picks APE2-TD3 or TD3); ``ppo``: RLlib's
PPO (``uavfire.training.ppo``), the comparison learner."""


def parse_int_list(text: str | int | list, what: str) -> tuple[int, ...]:
    """``"1-6"``, ``"1,3,5"``, ``"2"``, ``4`` or ``[1, 3]`` → sorted distinct integers."""
    if isinstance(text, bool):
        raise ValueError(f"{what}: expected integers, got {text!r}")
    if isinstance(text, int):
        return (text,)
    if isinstance(text, (list, tuple)):
        values: list[int] = []
        for item in text:
            values.extend(parse_int_list(item, what))
        return tuple(sorted(set(values)))
    if not isinstance(text, str) or not text.strip():
        raise ValueError(f"{what}: expected a list or range such as 1-6 or 1,3,5, got {text!r}")
    values = []
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                low, high = part.split("-", 1)
                low_value, high_value = int(low), int(high)
                if high_value < low_value:
                    raise ValueError
                values.extend(range(low_value, high_value + 1))
            else:
                values.append(int(part))
        except ValueError:
            raise ValueError(f"{what}: {part!r} is not an integer or a range a-b") from None
    return tuple(sorted(set(values)))


def parse_seeds(value: str | int | list) -> tuple[int, ...]:
    """A count ``N`` (seeds 0 … N−1), or an explicit list / range (``"3,7"``, ``"0-4"``)."""
    if isinstance(value, bool):
        raise ValueError(f"seeds: expected a count or a list, got {value!r}")
    if isinstance(value, int) or (isinstance(value, str) and value.strip().isdigit()):
        count = int(value)
        if count < 1:
            raise ValueError(f"seeds: a count must be at least 1, got {count}")
        return tuple(range(count))
    seeds = parse_int_list(value, "seeds")
    if any(seed < 0 for seed in seeds):
        raise ValueError(f"seeds must be >= 0, got {list(seeds)}")
    return seeds


def parse_configs(value: str | list) -> tuple[str, ...]:
    """``baseline``, ``all`` or names (``"baseline,no_discovery"`` or a list), in the paper's order."""
    if isinstance(value, str):
        names = [name.strip() for name in value.split(",") if name.strip()]
    elif isinstance(value, (list, tuple)) and all(isinstance(name, str) for name in value):
        names = [name.strip() for name in value]
    else:
        raise ValueError(f"configs: expected 'all', 'baseline' or a list of names, got {value!r}")
    if names == ["all"]:
        return CONFIGS
    unknown = sorted(set(names) - set(CONFIGS))
    if unknown or not names:
        raise ValueError(f"unknown configuration(s) {unknown or names}; valid: all, {', '.join(CONFIGS)}")
    return tuple(name for name in CONFIGS if name in names)


def disabled_component(config: str) -> str | None:
    """The reward component a configuration removes (None for the baseline)."""
    if config not in CONFIGS:
        raise ValueError(f"unknown configuration {config!r}; valid: {', '.join(CONFIGS)}")
    return None if config == BASELINE_CONFIG else config[len("no_") :]


TEMPLATE_NAMES = ("scenario",)
"""The names ``train_config`` may hold in braces (``train/scenario{scenario}.yaml``)."""


def check_template(template: str) -> None:
    """``ValueError`` when ``train_config`` holds a ``{...}`` other than :data:`TEMPLATE_NAMES`:
    the template is filled by plain replacement, never ``str.format`` (which would read
    attributes and items of the values it is given)."""
    rest = template
    for name in TEMPLATE_NAMES:
        rest = rest.replace("{" + name + "}", "")
    if "{" in rest or "}" in rest:
        names = ", ".join("{" + name + "}" for name in TEMPLATE_NAMES)
        raise ValueError(f"train_config {template[:80]!r}: only {names} may stand in braces")


def fill_template(template: str, scenario: int) -> str:
    """``train_config`` with ``{scenario}`` replaced by the scenario's number."""
    return template.replace("{scenario}", str(int(scenario)))


def check_no_grid_fields(fields: dict[str, Any], what: str) -> None:
    """``ValueError`` when ``fields`` (``TrainConfig`` overrides) set what the grid sets."""
    grid = sorted({"scenario", "seed"} & set(fields))
    if grid:
        raise ValueError(f"{what}: {grid} come from the sweep's grid (scenarios, seeds), not {what}")


def check_train_by_scenario(value: Any) -> dict[int, dict[str, Any]]:
    """``train_by_scenario`` validated: scenario number (1…7) → mapping of ``TrainConfig``
    fields other than the grid's; ``ValueError`` with a one-line message otherwise."""
    from uavfire.models.config import from_mapping

    if not isinstance(value, dict):
        raise ValueError(f"train_by_scenario: expected a mapping of scenario → fields, got {value!r}")
    checked = {}
    for key, fields in value.items():
        scenario = int(key) if isinstance(key, str) and key.isdigit() else key
        if isinstance(scenario, bool) or scenario not in ALLOWED_SCENARIOS:
            raise ValueError(f"train_by_scenario: {key!r} is not a scenario (1..7)")
        if not isinstance(fields, dict):
            raise ValueError(f"train_by_scenario {scenario}: expected a mapping of fields, got {fields!r}")
        check_no_grid_fields(fields, f"train_by_scenario {scenario}")
        try:
            from_mapping(dict(fields))
        except (TypeError, ValueError) as error:
            raise ValueError(f"train_by_scenario {scenario}: {error}") from None
        checked[scenario] = dict(fields)
    return checked


@dataclass(frozen=True)
class SweepSpec:
    """One sweep: the grid, the training schedule and the evaluation."""

    scenarios: tuple[int, ...] = SCENARIOS
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    configs: tuple[str, ...] = (BASELINE_CONFIG,)
    train_config: str | None = None
    """A ``TrainConfig`` YAML per scenario, ``{scenario}`` filled in (e.g.
    ``train/scenario{scenario}.yaml``); None: the ``TrainConfig`` defaults."""
    train: dict[str, Any] = field(default_factory=dict)
    """``TrainConfig`` overrides applied to every trial (``episodes``, ``max_steps``, …)."""
    train_by_scenario: dict[int, dict[str, Any]] = field(default_factory=dict)
    """``TrainConfig`` overrides of one scenario's trials, over ``train`` (a scenario whose
    random warm-up crashes early needs fewer ``learning_starts`` rows to start learning
    within a short schedule); scenarios outside the grid are ignored."""
    eval_episodes: int = 500
    eval_seed: int = 1000
    """Evaluation episode k is reset with seed ``eval_seed + k`` (as ``uavfire eval --seed``)."""
    baselines: tuple[str, ...] = BASELINES
    """Policies evaluated once per scenario: heuristics (``uavfire.baselines``) and
    ``untrained``, the scenario's recipe at seed 0 before any gradient step; () for none."""
    cpus_per_trial: float = 1.0
    max_failures: int = 1
    """Retries of a failed trial before it is reported as failed."""
    learner: str = "td3"
    """Who trains each trial: one of :data:`LEARNERS`."""
    ppo: dict[str, Any] = field(default_factory=dict)
    """``PPOSettings`` fields of a ``ppo`` sweep (``minutes``, ``iterations``, …); {} for ``td3``."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "scenarios", parse_int_list(list(self.scenarios), "scenarios"))
        bad = [s for s in self.scenarios if s not in ALLOWED_SCENARIOS]
        if bad or not self.scenarios:
            raise ValueError(f"scenarios must be among 1..7, got {list(self.scenarios)}")
        object.__setattr__(self, "seeds", parse_seeds(list(self.seeds)))
        object.__setattr__(self, "configs", parse_configs(list(self.configs)))
        if not isinstance(self.train, dict):
            raise ValueError(f"train: expected a mapping of TrainConfig fields, got {self.train!r}")
        check_no_grid_fields(self.train, "train")
        object.__setattr__(self, "train", dict(self.train))
        object.__setattr__(self, "train_by_scenario", check_train_by_scenario(self.train_by_scenario))
        for name in ("eval_episodes", "max_failures", "eval_seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"{name} must be an integer, got {value!r}")
        if self.eval_episodes < 1 or self.max_failures < 0 or self.eval_seed < 0:
            raise ValueError("eval_episodes must be >= 1, max_failures and eval_seed >= 0")
        check_seed("eval_seed", self.eval_seed)
        baselines = (self.baselines,) if isinstance(self.baselines, str) else tuple(self.baselines)
        unknown = sorted(set(baselines) - {*BASELINES, UNTRAINED})
        if unknown:
            raise ValueError(f"unknown baseline(s) {unknown}; valid: {[*BASELINES, UNTRAINED]}")
        object.__setattr__(self, "baselines", baselines)
        if isinstance(self.cpus_per_trial, bool) or not isinstance(self.cpus_per_trial, (int, float)):
            raise ValueError(f"cpus_per_trial must be a number, got {self.cpus_per_trial!r}")
        if not self.cpus_per_trial > 0:
            raise ValueError(f"cpus_per_trial must be > 0, got {self.cpus_per_trial}")
        object.__setattr__(self, "cpus_per_trial", float(self.cpus_per_trial))
        if self.train_config is not None and not isinstance(self.train_config, str):
            raise ValueError(f"train_config must be a path template, got {self.train_config!r}")
        if self.train_config is not None:
            check_template(self.train_config)
        if self.learner not in LEARNERS:
            raise ValueError(f"learner: expected one of {', '.join(LEARNERS)}, got {self.learner!r}")
        if not isinstance(self.ppo, dict):
            raise ValueError(f"ppo: expected a mapping of PPOSettings fields, got {self.ppo!r}")
        if self.ppo and self.learner != "ppo":
            raise ValueError("ppo: settings are for learner: ppo only")
        object.__setattr__(self, "ppo", dict(self.ppo))
        if self.learner == "ppo":
            self.ppo_settings()  # validated before Ray starts

    def ppo_settings(self):
        """The ``uavfire.training.ppo.PPOSettings`` of a ``ppo`` sweep's trials."""
        from uavfire.training.ppo import PPOSettings

        try:
            return PPOSettings(**self.ppo)
        except TypeError:
            allowed = [f.name for f in dataclasses.fields(PPOSettings)]
            unknown = sorted(set(self.ppo) - set(allowed))
            raise ValueError(f"ppo: unknown setting(s) {unknown}; allowed: {allowed}") from None
        except ValueError as error:
            raise ValueError(f"ppo: {error}") from None

    def replace(self, **changes: Any) -> SweepSpec:
        return dataclasses.replace(self, **changes)

    def train_config_path(self, scenario: int) -> Path | None:
        return None if self.train_config is None else Path(fill_template(self.train_config, scenario))

    def trial_config(self, scenario: int, config: str, seed: int):
        """The ``TrainConfig`` of one trial: the scenario's file (if any) < ``train`` <
        ``train_by_scenario`` < the grid."""
        from uavfire.models.config import TrainConfig, from_mapping, load_yaml

        path = self.train_config_path(scenario)
        base = load_yaml(path) if path is not None else TrainConfig()
        own = self.train_by_scenario.get(int(scenario), {})
        overrides = {"video": False, **self.train, **own, "scenario": scenario, "seed": seed}
        try:
            merged = from_mapping(overrides, base)
        except (TypeError, ValueError) as error:
            raise ValueError(f"sweep train settings: {error}") from None
        component = disabled_component(config)
        if component is not None:
            env = dict(merged.env_overrides)
            disabled = list(env.get("disabled_rewards", ()))
            env["disabled_rewards"] = sorted(set(disabled) | {component})
            merged = merged.replace(env_overrides=env)
        return merged

    def settings(self) -> dict[str, Any]:
        """What every trial's result depends on besides its grid cell, kept in
        ``DIR/sweep.json``: the evaluation, the learner (and a ``ppo`` sweep's settings), and
        per scenario the trials' ``TrainConfig`` (seed aside).  The grid may grow between
        runs; these may not change."""
        train = {}
        for scenario in self.scenarios:
            config = self.trial_config(scenario, BASELINE_CONFIG, 0).to_dict()
            config.pop("seed")
            train[str(scenario)] = json.loads(json.dumps(config, default=str))
        ppo = self.ppo_settings().to_dict() if self.learner == "ppo" else {}
        return {
            "eval_episodes": self.eval_episodes,
            "eval_seed": self.eval_seed,
            "learner": self.learner,
            "ppo": ppo,
            "train": train,
        }

    def jobs(self) -> list[Job]:
        """Every job of the grid: per scenario its baselines job (if any), then the trials."""
        jobs = []
        for scenario in self.scenarios:
            if self.baselines:
                jobs.append(Job("baselines", scenario))
            for config in self.configs:
                for seed in self.seeds:
                    jobs.append(Job("train", scenario, config, seed))
        return jobs


@dataclass(frozen=True)
class Job:
    """One Ray Tune trial: a training run and its evaluation, or a scenario's baselines."""

    kind: str
    scenario: int
    config: str = ""
    seed: int = -1

    @property
    def name(self) -> str:
        if self.kind == "baselines":
            return f"s{self.scenario}-baselines"
        return f"s{self.scenario}-{self.config}-seed{self.seed}"


def load_spec(path: str | Path) -> dict[str, Any]:
    """Read a sweep YAML into a mapping of :class:`SweepSpec` fields (validated later with
    the flags on top); ``train_config`` is resolved relative to the file's folder."""
    path = Path(path)
    data = read_yaml_file(path, "sweep spec", limit="spec") or {}  # a regular file, no duplicate keys
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping of sweep settings, got {type(data).__name__}")
    unknown = sorted(set(data) - set(SPEC_KEYS))
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {unknown}; allowed: {list(SPEC_KEYS)}")
    if data.get("train_config") is not None:
        template = str(data["train_config"])
        if not Path(template).is_absolute():
            try:
                template = str((path.parent / template).resolve())
            except (OSError, RuntimeError) as error:  # a symbolic-link loop
                raise ValueError(
                    f"{path}: train_config {template[:80]!r} cannot be resolved: {error}"
                ) from None
        data["train_config"] = template
    for key in ("scenarios", "seeds", "configs", "baselines"):
        if key in data and data[key] is None:
            data[key] = []
    return data


def make_spec(data: dict[str, Any]) -> SweepSpec:
    """A validated :class:`SweepSpec` from a mapping (YAML and flags merged)."""
    values = dict(data)
    if "scenarios" in values:
        values["scenarios"] = parse_int_list(values["scenarios"], "scenarios")
    if "seeds" in values:
        values["seeds"] = parse_seeds(values["seeds"])
    if "configs" in values:
        values["configs"] = parse_configs(values["configs"])
    try:
        spec = SweepSpec(**values)
    except TypeError as error:
        raise ValueError(f"sweep spec: {error}") from None
    for scenario in spec.scenarios:  # every trial's TrainConfig must build before Ray starts
        path = spec.train_config_path(scenario)
        if path is not None:
            check_input_file(path, f"train_config for scenario {scenario}", limit="config")
        spec.trial_config(scenario, spec.configs[0], spec.seeds[0])
    return spec
