"""Fuzzing the command line, YAML configs and env overrides with random and hostile values
(hypothesis): NaN, inf, negative and huge numbers, strings for numbers, lists, nested
mappings, unknown keys, empty and binary files, unwritable paths.

Property: ``uavfire ...`` never ends in a traceback; a failure is one line on stderr and a
non-zero exit, and a failed start leaves no folder behind.  To stay fast, every command is
stopped where its real work would begin (``Validated``): ``train`` once its run folder, lock
and config are set up (the folder is then removed, as for any failed start), ``eval`` before
its episodes, ``render`` before its first frame, ``bench`` before its timings, ``figures
scenarios`` before drawing.  ``figures run`` runs for real on junk folders.  Env overrides are
also fed to ``FireTeamEnv`` itself: an accepted set must reset and step.

The examples are derandomised (the same every run); ``UAVFIRE_FUZZ_RANDOM=1`` draws fresh ones
and ``UAVFIRE_FUZZ_EXAMPLES=N`` sets how many per test.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from uavfire.cli import main
from uavfire.models.config import TrainConfig, field_names
from uavfire.reward import COMPONENTS, reward_fields
from uavfire.scenarios import scenario_fields
from uavfire.task import task_fields

FUZZ = settings(
    max_examples=int(os.environ.get("UAVFIRE_FUZZ_EXAMPLES", "60")),
    deadline=None,
    derandomize=not os.environ.get("UAVFIRE_FUZZ_RANDOM"),
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


class Validated(BaseException):
    """The command passed every check; the fuzz stops it where the real work would start."""


def _stop(*args, **kwargs):
    raise Validated


# ------------------------------------------------------------------ values
NUMBERS = st.one_of(
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, 2, -1, -3, 0.5, 1e-300, 1e300, 2**31, 2**63, float("nan"), float("inf")]),
)
WORDS = st.sampled_from(
    ["", "1e-3", "nan", "inf", "-3", "0x10", "yes", "exploration", "random", "f450", "none", "\x00", "é"]
)
SCALARS = st.one_of(st.none(), st.booleans(), NUMBERS, WORDS, st.text(max_size=10))
HOSTILE = st.recursive(
    SCALARS,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=3)
    ),
    max_leaves=6,
)


def mostly(good: st.SearchStrategy, bad: st.SearchStrategy) -> st.SearchStrategy:
    """``good`` three times in four: a command reaches its deeper checks only when every
    earlier value passes."""
    return st.one_of(good, good, good, bad)


def _plausible(default):
    """Values near a field's default, so that many configs pass every check."""
    if isinstance(default, bool):
        return st.booleans()
    if isinstance(default, int):
        return st.integers(1, 3)
    if isinstance(default, float):
        return st.one_of(st.just(default), st.floats(0.0, 1.0), st.floats(default / 2, default * 2 + 0.1))
    if isinstance(default, tuple):
        if default and all(isinstance(v, str) for v in default):
            return st.lists(st.sampled_from(COMPONENTS), max_size=3)
        return st.one_of(
            st.just(list(default)),
            st.lists(st.one_of(st.integers(1, 8), st.floats(0.05, 1.0)), min_size=1, max_size=3),
        )
    if isinstance(default, str):
        return st.sampled_from([default, "cpu", "none", "env", "geofence", "solid", "kinematic", "cf2"])
    if isinstance(default, dict):
        return st.one_of(st.just({}), st.fixed_dictionaries({"max_horizontal_speed": st.floats(0.5, 5.0)}))
    return st.just(default)


def _field_values(defaults: dict) -> st.SearchStrategy:
    """A mapping of some fields (and, now and then, a misspelt one) to plausible or hostile values."""

    def values(names: list[str]) -> st.SearchStrategy:
        return st.fixed_dictionaries({n: mostly(_plausible(defaults.get(n)), HOSTILE) for n in names})

    keys = mostly(st.sampled_from(sorted(defaults)), st.text(max_size=8))
    return st.lists(keys, unique=True, max_size=4).flatmap(values)


def _override_defaults() -> dict:
    from uavfire.reward import RewardConfig
    from uavfire.scenarios import get_scenario
    from uavfire.task import TaskConfig

    scenario = get_scenario(1)
    values = {name: getattr(scenario, name) for name in scenario_fields()}
    values.update({name: getattr(TaskConfig(), name) for name in task_fields()})
    values.update({name: getattr(RewardConfig(), name) for name in reward_fields()})
    values["disabled_rewards"] = ("exploration",)
    return values


OVERRIDE_DEFAULTS = _override_defaults()
ENV_OVERRIDES = st.one_of(
    _field_values(OVERRIDE_DEFAULTS),
    _field_values(OVERRIDE_DEFAULTS),
    st.fixed_dictionaries(
        {
            "disabled_rewards": st.one_of(
                st.just("exploration"), st.lists(st.sampled_from([*COMPONENTS, "x", 3]))
            )
        }
    ),
    HOSTILE,
)
TRAIN_DEFAULTS = {name: getattr(TrainConfig(), name) for name in field_names() if name != "env_overrides"}
TRAIN_VALUES = _field_values(TRAIN_DEFAULTS)
CONFIGS = st.one_of(
    TRAIN_VALUES,
    st.builds(lambda data, env: {**data, "env_overrides": env}, TRAIN_VALUES, ENV_OVERRIDES),
    HOSTILE,
)
RAW_FILES = st.one_of(
    st.binary(max_size=40),
    st.sampled_from(
        [
            b"",
            b"\x00\xff\xfe\x89PNG",
            b"episodes: [1, 2\n",
            b"- a\n- b\n",
            b"episodes: !!python/object/apply:os.system ['touch pwned']\n",
            b"a: &a [*a]\n",
            b"{" * 3000,
            b"scenario: 5\nscenario: 6\n",
            b"\xef\xbb\xbfepisodes: 2\n",
            b"env_overrides: !!binary aGVsbG8=\n",
        ]
    ),
)
INTEGER_ARGS = mostly(
    st.integers(1, 3).map(str),
    st.one_of(
        st.integers(-3, 9).map(str),
        st.sampled_from(["-1", "0", "nan", "inf", "1e3", "x", "", "99999999999999999999", "3.5", "-0"]),
    ),
)
SCENARIO_ARG = mostly(st.integers(1, 6).map(str), INTEGER_ARGS)


# ------------------------------------------------------------------ running a command
@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """A real two-episode run (a checkpoint to load, a folder to resume)."""
    tmp_path = tmp_path_factory.mktemp("fuzzrun")
    config = tmp_path / "tiny.yaml"
    config.write_text(yaml.safe_dump({"net_arch": [8, 8], "batch_size": 16, "buffer_size": 2000}))
    out = tmp_path / "run"
    args = ["train", "--scenario", "6", "--max-steps", "4", "--learning-starts", "8", "--episodes", "2"]
    assert main([*args, "--no-video", "--config", str(config), "--out", str(out)]) == 0
    return out


@pytest.fixture
def stopped(monkeypatch, tmp_path):
    """Every command stopped where its work would start, in a scratch working folder; the
    process-wide state commands touch (torch threads, logging) restored afterwards."""
    import torch as th

    import uavfire.benchmark
    import uavfire.cli.eval
    import uavfire.viz.scenario_figures
    import uavfire.viz.video
    from uavfire.training.trainer import Trainer

    monkeypatch.setattr(Trainer, "_make_env", _stop)
    monkeypatch.setattr(uavfire.cli.eval, "evaluate_in_workers", _stop)
    monkeypatch.setattr(uavfire.viz.video, "record_episodes", _stop)
    monkeypatch.setattr(uavfire.viz.scenario_figures, "write_scenario_figures", _stop)
    monkeypatch.setattr(uavfire.benchmark, "run_bench", _stop)
    monkeypatch.chdir(tmp_path)
    threads = th.get_num_threads()
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    yield
    th.set_num_threads(threads)
    root.handlers[:] = handlers
    root.setLevel(level)


def run_cli(argv: list[str]) -> tuple[str, int, str]:
    """``main(argv)`` in this process: ("validated" | "exit", exit code, stderr)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except Validated:
            return "validated", 0, err.getvalue()
        except SystemExit as stop:  # argparse
            code = stop.code if isinstance(stop.code, int) else 1
    return "exit", code, err.getvalue()


def assert_clean(outcome: tuple[str, int, str], argv: list[str]) -> None:
    kind, code, err = outcome
    event(kind if kind == "validated" or code == 0 else f"refused: {err.split(': error: ')[-1][:30]}")
    assert "Traceback" not in err, (argv, err)
    if kind == "validated" or code == 0:
        return
    lines = [line for line in err.splitlines() if line.strip()]
    assert code != 0, (argv, err)
    assert len(lines) == 1 and lines[0].startswith("uavfire") and "error" in lines[0], (argv, err)


class Paths:
    """Paths a user (or an attacker) might pass, made afresh in a scratch folder."""

    NAMES = ("fresh", "fresh.mp4", "nested/deep/x.mp4", "afile", "afile/under", "adir", "adir.mp4")
    NAMES += ("junk.zip", "empty.zip", "bare.zip", "empty", "refused", "missing.zip", "run", "model")

    def __init__(self, root: Path, trained: Path) -> None:
        self.root = root
        (root / "afile").write_text("x")
        (root / "adir").mkdir()
        (root / "adir.mp4").mkdir()
        (root / "junk.zip").write_bytes(b"\x89PNG\x00\xff" * 10)
        (root / "empty").write_bytes(b"")
        with zipfile.ZipFile(root / "empty.zip", "w"):
            pass
        with zipfile.ZipFile(root / "bare.zip", "w") as archive:
            archive.writestr("data", "{not json")
            archive.writestr("uavfire.json", '{"format": 1, "config": {"scenario": "six"}}')
        shutil.copytree(trained, root / "run", ignore=shutil.ignore_patterns(".lock"))
        self.model = next((root / "run" / "checkpoints").glob("ep-*/model.zip"))

    def __call__(self, name: str) -> str:
        if name == "refused":
            return "/sys/uavfire-fuzz"
        if name == "model":
            return str(self.model)
        return str(self.root / name)

    def snapshot(self) -> set[str]:
        return {str(p.relative_to(self.root)) for p in self.root.rglob("*") if ".lock" not in p.name}


PATHS = st.sampled_from(Paths.NAMES)


def _flags(options: dict[str, st.SearchStrategy]) -> st.SearchStrategy:
    """Some of ``options`` (flag → value strategy; None value: a bare switch) in any order."""

    def argv(names: list[str]) -> st.SearchStrategy:
        values = st.tuples(*(st.just(None) if options[n] is None else options[n] for n in names))
        return values.map(
            lambda drawn: [item for n, v in zip(names, drawn) for item in ([n] if v is None else [n, v])]
        )

    return st.lists(st.sampled_from(sorted(options)), unique=True, max_size=len(options)).flatmap(argv)


def _with_paths(flags: list, paths: Paths) -> list[str]:
    return [paths(item[5:]) if isinstance(item, str) and item.startswith("path:") else item for item in flags]


PATH_ARG = PATHS.map(lambda name: f"path:{name}")
FRESH_DIR = mostly(st.sampled_from(["path:fresh", "path:nested/deep", "path:adir"]), PATH_ARG)
FRESH_FILE = mostly(st.sampled_from(["path:fresh.mp4", "path:nested/deep/x.mp4"]), PATH_ARG)
JUNK_FOLDERS = st.sampled_from([n for n in Paths.NAMES if n not in ("run", "model")]).map(
    lambda n: f"path:{n}"
)


# ------------------------------------------------------------------ the tests
TRAIN_FLAGS = {
    "--scenario": SCENARIO_ARG,
    "--episodes": INTEGER_ARGS,
    "--episodes-per-level": INTEGER_ARGS,
    "--max-steps": INTEGER_ARGS,
    "--learning-starts": INTEGER_ARGS,
    "--seed": INTEGER_ARGS,
    "--num-envs": INTEGER_ARGS,
    "--checkpoint-every": INTEGER_ARGS,
    "--device": mostly(st.sampled_from(["cpu", "auto"]), st.sampled_from(["tpu", "", "cuda"])),
    "--out": FRESH_DIR,
    "--resume": None,
    "--no-ape2": None,
    "--no-video": None,
}


@FUZZ
@given(flags=_flags(TRAIN_FLAGS), config=st.one_of(st.none(), CONFIGS, RAW_FILES))
def test_train_flags_and_configs(stopped, trained, flags, config):
    with tempfile.TemporaryDirectory() as scratch:
        paths = Paths(Path(scratch), trained)
        argv = ["train", *_with_paths(flags, paths)]
        if config is not None:
            text = config if isinstance(config, bytes) else yaml.safe_dump(config).encode()
            (Path(scratch) / "c.yaml").write_bytes(text)
            argv += ["--config", str(Path(scratch) / "c.yaml")]
        before = paths.snapshot()
        assert_clean(run_cli(argv), argv)
        assert not (Path(scratch) / "pwned").exists()
        assert paths.snapshot() <= before | {"run/config.yaml"}, (argv, paths.snapshot() - before)
        assert not Path("runs").exists() or not any(Path("runs").iterdir()), argv


SOURCES = st.one_of(
    st.tuples(
        st.just("--policy"),
        mostly(st.sampled_from(["random", "orbit", "lawnmower"]), st.sampled_from(["spiral", "", "-1"])),
    ),
    st.tuples(st.just("--checkpoint"), mostly(st.just("path:model"), PATH_ARG)),
    st.just(()),
    st.tuples(st.just("--policy"), st.just("orbit"), st.just("--checkpoint"), PATH_ARG),
).flatmap(lambda source: SCENARIO_ARG.map(lambda scenario: ["--scenario", scenario, *source]))


@FUZZ
@given(
    source=SOURCES,
    flags=_flags(
        {
            "--episodes": INTEGER_ARGS,
            "--seed": INTEGER_ARGS,
            "--num-drones": INTEGER_ARGS,
            "--max-steps": INTEGER_ARGS,
            "--json": FRESH_FILE,
            "--csv": FRESH_FILE,
            "--trust-pickle": None,
        }
    ),
)
def test_eval_flags(stopped, trained, source, flags):
    with tempfile.TemporaryDirectory() as scratch:
        paths = Paths(Path(scratch), trained)
        argv = ["eval", *_with_paths([*source, *flags], paths)]
        before = paths.snapshot()
        assert_clean(run_cli(argv), argv)
        assert paths.snapshot() == before, argv


@FUZZ
@given(
    source=SOURCES,
    out=FRESH_FILE,
    flags=_flags(
        {
            "--steps": INTEGER_ARGS,
            "--episodes": INTEGER_ARGS,
            "--seed": INTEGER_ARGS,
            "--num-drones": INTEGER_ARGS,
            "--width": mostly(st.sampled_from(["64", "1920"]), st.sampled_from(["4096", "63", "0", "x"])),
            "--height": mostly(st.sampled_from(["48", "1080"]), st.sampled_from(["2000", "47", "-2"])),
            "--fps": INTEGER_ARGS,
            "--camera": mostly(st.sampled_from(["overview", "top", "chase"]), st.sampled_from(["nope", ""])),
            "--shadows": None,
            "--stop-at-episode-end": None,
        }
    ),
)
def test_render_flags(stopped, trained, source, out, flags):
    with tempfile.TemporaryDirectory() as scratch:
        paths = Paths(Path(scratch), trained)
        argv = ["render", *_with_paths([*source, "--out", out, *flags], paths)]
        before = paths.snapshot()
        assert_clean(run_cli(argv), argv)
        assert paths.snapshot() == before, argv


@FUZZ
@given(
    argv=st.one_of(
        st.tuples(st.just("run"), JUNK_FOLDERS).map(list),  # drawing a real run's figures takes seconds
        st.builds(
            lambda out, flags: ["scenarios", "--out", out, *flags],
            PATH_ARG,
            _flags({"--width": INTEGER_ARGS, "--height": INTEGER_ARGS, "--seed": INTEGER_ARGS}),
        ),
        st.lists(st.text(max_size=6), max_size=3),
    ),
    metrics=st.one_of(st.none(), st.binary(max_size=80), st.sampled_from([b"", b"episode,reward\n1,x\n"])),
)
def test_figures_arguments(stopped, trained, argv, metrics):
    argv = [a for a in argv if not a.lstrip().startswith(("-h", "--h"))]
    with tempfile.TemporaryDirectory() as scratch:
        paths = Paths(Path(scratch), trained)
        if metrics is not None:
            (Path(scratch) / "adir" / "metrics.csv").write_bytes(metrics)
        argv = ["figures", *_with_paths(argv, paths)]
        assert_clean(run_cli(argv), argv)


@FUZZ
@given(
    flags=_flags(
        {
            "--quick": None,
            "--scenario": SCENARIO_ARG,
            "--threads": INTEGER_ARGS,
            "--json": FRESH_FILE,
            "--env-steps": INTEGER_ARGS,
            "--updates": INTEGER_ARGS,
            "--repeats": INTEGER_ARGS,
        }
    )
)
def test_bench_flags(stopped, trained, flags):
    with tempfile.TemporaryDirectory() as scratch:
        argv = ["bench", *_with_paths(flags, Paths(Path(scratch), trained))]
        assert_clean(run_cli(argv), argv)


WORDS_ARGV = st.lists(
    st.one_of(st.text(max_size=8), st.sampled_from(["train", "eval", "render", "--out", "--x", "-"])),
    max_size=4,
)


@FUZZ
@given(argv=WORDS_ARGV)
def test_any_words_at_all(stopped, argv):
    argv = [a for a in argv if not a.lstrip().startswith(("-h", "--h"))]
    if argv[:1] == ["bench"] or "--resume" in argv:
        return  # a real benchmark, or a folder of this machine resumed: not for a fuzz
    assert_clean(run_cli(argv), argv)


@settings(FUZZ, max_examples=FUZZ.max_examples)
@given(scenario=mostly(st.integers(1, 6), SCALARS), overrides=ENV_OVERRIDES)
def test_env_overrides_are_refused_in_one_line_or_work(scenario, overrides):
    from uavfire.env import FireTeamEnv

    kwargs = overrides if isinstance(overrides, dict) else {"fire_radius": overrides}
    kwargs = {str(k): v for k, v in kwargs.items() if str(k) not in ("num_drones", "seed", "render_mode")}
    try:
        env = FireTeamEnv(scenario, seed=0, **kwargs)
    except (ValueError, TypeError) as error:
        assert "\n" not in str(error) and str(error), (scenario, kwargs, error)
        event(f"refused: {str(error)[:30]}")
        return
    event("built")
    try:
        obs, _ = env.reset()
        assert np.all(np.isfinite(obs))
        obs, rewards, *_ = env.step(np.zeros((env.num_drones, 3)))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rewards))
    finally:
        env.close()


SPEC_VALUES = {
    "scenarios": mostly(st.sampled_from([[6], "6", "1-6", 6]), HOSTILE),
    "seeds": mostly(st.sampled_from([1, 2, "0-1", [3]]), HOSTILE),
    "configs": mostly(st.sampled_from(["baseline", ["baseline", "no_discovery"]]), HOSTILE),
    "train_config": mostly(
        st.sampled_from(["c.yaml", "c{scenario}.yaml"]),
        st.sampled_from(["{0}", "{scenario.__class__}", "{}", "}", "missing{scenario}.yaml", "/dev/zero"]),
    ),
    "train": mostly(st.fixed_dictionaries({"episodes": st.integers(1, 3)}), CONFIGS),
    "eval_episodes": mostly(st.integers(1, 3), HOSTILE),
    "eval_seed": mostly(st.integers(0, 3), NUMBERS),
    "baselines": mostly(st.sampled_from([[], ["random"], ["orbit", "untrained"]]), HOSTILE),
    "cpus_per_trial": mostly(st.sampled_from([1, 0.5]), NUMBERS),
    "max_failures": mostly(st.integers(0, 2), NUMBERS),
}
SPECS = st.one_of(
    st.lists(
        mostly(st.sampled_from(sorted(SPEC_VALUES)), st.text(max_size=8)), unique=True, max_size=5
    ).flatmap(lambda names: st.fixed_dictionaries({n: SPEC_VALUES.get(n, HOSTILE) for n in names})),
    HOSTILE,
)
SWEEP_FLAGS = {
    "--scenarios": mostly(st.sampled_from(["6", "5-6"]), st.sampled_from(["0", "7", "x", "", "6-1"])),
    "--seeds": mostly(st.sampled_from(["1", "0-1"]), st.sampled_from(["0", "-1", "x", ""])),
    "--configs": mostly(st.just("baseline"), st.sampled_from(["all", "no_wind", ""])),
    "--episodes": INTEGER_ARGS,
    "--max-steps": INTEGER_ARGS,
    "--eval-episodes": INTEGER_ARGS,
    "--eval-seed": INTEGER_ARGS,
    "--num-cpus": INTEGER_ARGS,
    "--cpus-per-trial": mostly(st.sampled_from(["1", "0.5"]), st.sampled_from(["0", "-1", "nan", "x"])),
    "--out": mostly(
        st.sampled_from(["path:fresh", "path:adir"]), st.one_of(PATH_ARG, st.sampled_from(["", "."]))
    ),
    "--no-baselines": None,
}


@FUZZ
@given(flags=_flags(SWEEP_FLAGS), spec=st.one_of(st.none(), SPECS, RAW_FILES))
def test_sweep_flags_and_specs(stopped, trained, monkeypatch, flags, spec):
    """``uavfire sweep`` stopped where Ray would start: every spec and flag is refused in one
    line or validated, and nothing is left behind."""
    import uavfire.sweep.runner

    monkeypatch.setattr(uavfire.sweep.runner, "run_sweep", _stop)
    with tempfile.TemporaryDirectory() as scratch:
        paths = Paths(Path(scratch), trained)
        (Path(scratch) / "c.yaml").write_text("episodes: 2\n")
        (Path(scratch) / "c6.yaml").write_text("episodes: 2\n")
        argv = ["sweep", *_with_paths(flags, paths)]
        if "--out" not in argv:
            argv += ["--out", paths("fresh")]
        if spec is not None:
            text = spec if isinstance(spec, bytes) else yaml.safe_dump(spec).encode()
            (Path(scratch) / "s.yaml").write_bytes(text)
            argv += ["--spec", str(Path(scratch) / "s.yaml")]
        before = paths.snapshot()
        assert_clean(run_cli(argv), argv)
        assert paths.snapshot() == before, (argv, paths.snapshot() ^ before)
