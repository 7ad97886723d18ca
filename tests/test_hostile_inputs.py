"""Hostile files and paths (issue 31): every class of bad input gives one line on stderr and
exit 2 from each command that reads it, within seconds, with memory bounded, and leaves
nothing behind.

Classes: files that are not regular files (a symbolic-link loop, a named pipe, a device, a
folder); zip entries that would inflate beyond their cap; truncated or deleted checkpoint
parts; YAML with a duplicated key; physical parameters out of range; ``--out`` paths that
are empty, the current folder or a user's folder; a sweep's ``train_config`` template with
other names than ``{scenario}``; and the smaller ones (a torn ``sweep.json``, Ctrl-C on a
sweep, one seed rule, a wrong action shape in the API, a model without its observation spec).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import resource
import shutil
import signal
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

from uavfire.cli import main
from uavfire.training.checkpoints import latest_checkpoint

TINY = {"net_arch": [8, 8], "batch_size": 16, "checkpoint_every": 1, "buffer_size": 2000}
MB = 1 << 20


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A real two-episode run: a model to load, a checkpoint to resume."""
    tmp_path = tmp_path_factory.mktemp("hostile")
    config = tmp_path / "tiny.yaml"
    config.write_text(yaml.safe_dump(TINY))
    out = tmp_path / "run"
    args = ["train", "--scenario", "6", "--max-steps", "8", "--learning-starts", "16", "--episodes", "2"]
    assert main([*args, "--no-video", "--config", str(config), "--out", str(out)]) == 0
    return out


@contextlib.contextmanager
def deadline(seconds: int = 60):
    """Fail (instead of hanging the suite) when the block takes longer than ``seconds``."""

    def expire(signum, frame):
        raise TimeoutError(f"no answer within {seconds} s: it hangs")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def refused(argv: list[str], *expected: str) -> str:
    """Run ``uavfire argv``: it must exit 2 with one line on stderr holding ``expected``."""
    err = io.StringIO()
    with deadline(), contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except SystemExit as stop:  # argparse
            code = stop.code
    lines = [line for line in err.getvalue().splitlines() if line.strip()]
    assert code == 2, (argv, code, err.getvalue())
    assert len(lines) == 1 and "error" in lines[0] and "Traceback" not in lines[0], (argv, lines)
    for text in expected:
        assert text in lines[0], (argv, text, lines[0])
    return lines[0]


def snapshot(folder: Path) -> dict[str, int]:
    return {
        str(p.relative_to(folder)): p.stat().st_size
        for p in folder.rglob("*")
        if p.is_file() and not p.is_symlink() and p.name != ".lock"
    }


# ------------------------------------------------------------------ not a regular file
def _make_hostile(kind: str, where: Path) -> Path:
    where.parent.mkdir(parents=True, exist_ok=True)
    if kind == "loop":
        where.symlink_to(where.name)
    elif kind == "pipe":
        os.mkfifo(where)
    elif kind == "device":
        where.symlink_to("/dev/zero")
    elif kind == "folder":
        where.mkdir()
    return where


IRREGULAR = {"loop": "symbolic link loop", "pipe": "named pipe", "device": "device", "folder": "folder"}


@pytest.mark.parametrize("kind", sorted(IRREGULAR))
@pytest.mark.parametrize("command", ["eval", "render"])
def test_a_checkpoint_that_is_not_a_regular_file_is_refused(command, kind, tmp_path: Path):
    path = _make_hostile(kind, tmp_path / "model.zip")
    argv = [command, "--scenario", "6", "--checkpoint", str(path)]
    argv += ["--episodes", "1"] if command == "eval" else ["--out", str(tmp_path / "v.mp4")]
    refused(argv, str(path), IRREGULAR[kind])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.zip"]


@pytest.mark.parametrize("kind", sorted(IRREGULAR))
def test_a_model_path_that_is_not_a_regular_file_is_refused_by_the_api(kind, tmp_path: Path):
    from uavfire.models.files import load_team_policy

    path = _make_hostile(kind, tmp_path / "model.zip")
    with deadline(), pytest.raises(ValueError, match=IRREGULAR[kind]):
        load_team_policy(path, 6)


@pytest.mark.parametrize("kind", sorted(IRREGULAR))
@pytest.mark.parametrize("command", ["train", "sweep", "eval-recipe"])
def test_a_config_or_spec_that_is_not_a_regular_file_is_refused(command, kind, tmp_path: Path):
    path = _make_hostile(kind, tmp_path / "c.yaml")
    out = tmp_path / "out"
    argv = {
        "train": ["train", "--config", str(path), "--out", str(out)],
        "sweep": ["sweep", "--spec", str(path), "--out", str(out)],
        "eval-recipe": ["eval", "--scenario", "6", "--policy", "untrained", "--recipe", str(path)],
    }[command]
    refused(argv, str(path))
    assert not out.exists()


@pytest.mark.parametrize("kind", sorted(IRREGULAR))
@pytest.mark.parametrize("what", ["run", "sweep"])
def test_figures_refuse_a_table_that_is_not_a_regular_file(what, kind, tmp_path: Path):
    folder = tmp_path / "d"
    folder.mkdir()
    name = "metrics.csv" if what == "run" else "sweep.json"
    path = _make_hostile(kind, folder / name)
    refused(["figures", what, str(folder)], str(path), IRREGULAR[kind])


# ------------------------------------------------------------------ zip entries beyond their cap
def _bomb(path: Path, name: str, size: int = 400 * MB, base: Path | None = None) -> None:
    """``path``: ``base``'s entries (if any) and ``name`` inflating to ``size`` bytes of zeros
    (a few hundred kB on disk), written in chunks so that this test never holds it."""
    entries = {}
    if base is not None:
        with zipfile.ZipFile(base) as archive:
            entries = {n: archive.read(n) for n in archive.namelist() if n != name}
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        for entry, content in entries.items():
            archive.writestr(entry, content)
        with archive.open(name, "w", force_zip64=True) as sink:
            chunk = b"0" * MB
            for _ in range(size // MB):
                sink.write(chunk)


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


@pytest.mark.parametrize("entry", ["uavfire.json", "data", "policy.pth"])
@pytest.mark.parametrize("command", ["eval", "render"])
def test_a_zip_entry_that_inflates_beyond_its_cap_is_refused_unread(
    command, entry, run_dir: Path, tmp_path: Path
):
    bomb = tmp_path / "model.zip"
    _bomb(bomb, entry, base=latest_checkpoint(run_dir) / "model.zip")
    assert bomb.stat().st_size < 2 * MB
    before = _peak_mb()
    argv = [command, "--scenario", "6", "--checkpoint", str(bomb)]
    argv += ["--episodes", "1"] if command == "eval" else ["--out", str(tmp_path / "v.mp4")]
    refused(argv, str(bomb), entry, "inflates")
    assert _peak_mb() - before < 150, "the entry was inflated"


@pytest.mark.parametrize("part, entry", [("rng.npz", "torch.npy"), ("replay.npz", "actions.npy")])
def test_a_checkpoint_part_that_inflates_beyond_its_cap_is_refused_on_resume(
    part, entry, run_dir: Path, tmp_path: Path
):
    run = tmp_path / "run"
    shutil.copytree(run_dir, run, ignore=shutil.ignore_patterns(".lock"))
    target = latest_checkpoint(run) / part
    original = tmp_path / part
    shutil.copy(target, original)
    _bomb(target, entry, base=original)
    before = _peak_mb()
    kept = snapshot(run)
    refused(["train", "--out", str(run), "--resume"], part, "inflates")
    assert _peak_mb() - before < 150
    assert snapshot(run) == kept


# ------------------------------------------------------------------ torn or deleted checkpoint parts
@pytest.mark.parametrize(
    "part, damage",
    [
        ("rng.npz", "truncate"),
        ("replay.npz", "truncate"),
        ("replay.npz", "delete"),
        ("state.json", "truncate"),
        ("rng.npz", "delete"),
        ("model.zip", "truncate"),
    ],
)
def test_a_torn_or_deleted_checkpoint_part_says_what_to_do(part, damage, run_dir: Path, tmp_path: Path):
    run = tmp_path / "run"
    shutil.copytree(run_dir, run, ignore=shutil.ignore_patterns(".lock"))
    target = latest_checkpoint(run) / part
    if damage == "delete":
        target.unlink()
    else:
        target.write_bytes(target.read_bytes()[: target.stat().st_size // 2])
    kept = snapshot(run)
    message = refused(["train", "--out", str(run), "--resume"], part)
    if part != "model.zip":
        assert "start a new run with another --out" in message
    assert snapshot(run) == kept


# ------------------------------------------------------------------ YAML that means two things
DUPLICATES = {
    "top": "batch_size: 32\nbatch_size: 64\n",
    "nested": "env_overrides:\n  crash_probability: 0.0\n  crash_probability: 0.5\n",
}


@pytest.mark.parametrize("where", sorted(DUPLICATES))
@pytest.mark.parametrize("command", ["train", "eval-recipe", "render-recipe"])
def test_a_duplicated_yaml_key_is_refused_naming_the_line(command, where, tmp_path: Path):
    path = tmp_path / "c.yaml"
    path.write_text("scenario: 6\n" + DUPLICATES[where])
    line = "line 3" if where == "top" else "line 4"
    argv = {
        "train": ["train", "--config", str(path), "--out", str(tmp_path / "out")],
        "eval-recipe": ["eval", "--scenario", "6", "--policy", "untrained", "--recipe", str(path)],
        "render-recipe": [
            "render", "--scenario", "6", "--policy", "untrained", "--recipe", str(path),
            "--out", str(tmp_path / "v.mp4"),
        ],
    }[command]  # fmt: skip
    refused(argv, str(path), "appears twice", line)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.yaml"]


@pytest.mark.parametrize("where", ["top", "nested"])
def test_a_duplicated_key_in_a_sweep_spec_is_refused(where, tmp_path: Path):
    path = tmp_path / "s.yaml"
    text = "scenarios: [6]\nscenarios: [5]\n" if where == "top" else "train:\n  episodes: 2\n  episodes: 3\n"
    path.write_text(text)
    refused(["sweep", "--spec", str(path), "--out", str(tmp_path / "out")], str(path), "appears twice")
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------ physical parameters out of range
OUT_OF_RANGE = {
    "max_horizontal_speed": (1.0e300, "max_horizontal_speed must be > 0 and <= 50"),
    "wind": ([0.0, 1.0e9, 0.0], "wind[y] must be >= -50 and <= 50"),
    "velocity_gain": (1.0e300, "velocity_gain must be > 0 and <= 100"),
    "gust_intensity": ("1e3", "write 1.0e-3"),
    "motor_time_constant": (1.0e9, "motor_time_constant must be >= 0 and <= 10"),
}


@pytest.mark.parametrize("name", sorted(OUT_OF_RANGE))
@pytest.mark.parametrize("command", ["train", "eval-recipe", "sweep"])
def test_a_physical_parameter_out_of_range_names_the_range(command, name, tmp_path: Path):
    value, expected = OUT_OF_RANGE[name]
    env = {"dynamics_params": {name: value}}
    path = tmp_path / "c.yaml"
    if command == "sweep":
        path.write_text(yaml.safe_dump({"scenarios": [6], "seeds": 1, "train": {"env_overrides": env}}))
        argv = ["sweep", "--spec", str(path), "--out", str(tmp_path / "out")]
    else:
        path.write_text(yaml.safe_dump({"scenario": 6, "env_overrides": env}))
        argv = {
            "train": ["train", "--config", str(path), "--out", str(tmp_path / "out")],
            "eval-recipe": ["eval", "--scenario", "6", "--policy", "untrained", "--recipe", str(path)],
        }[command]
    refused(argv, expected)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.yaml"]


@pytest.mark.parametrize(
    "overrides, expected",
    [
        ({"sensor_range": 1e300}, "sensor_range must be a finite number >= 0 and <= 1000"),
        ({"position_noise": 1e300}, "position_noise must be a finite number >= 0 and <= 100"),
        ({"velocity_noise": "1e3"}, "write 1.0e-3"),
    ],
)
def test_task_noise_and_ranges_are_bounded(overrides, expected):
    from uavfire.env import FireTeamEnv

    with pytest.raises(ValueError, match=expected.replace("(", r"\(").replace(".", r"\.")):
        FireTeamEnv(1, **overrides)


# ------------------------------------------------------------------ --out
@pytest.mark.parametrize("out", ["", ".", "./", "user"])
@pytest.mark.parametrize("command", ["train", "sweep"])
def test_an_out_folder_that_is_not_the_commands_is_refused(command, out, tmp_path: Path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "user").mkdir()
    (tmp_path / "user" / "thesis.tex").write_text("mine")
    (tmp_path / "notes.txt").write_text("mine")
    before = snapshot(tmp_path)
    argv = ["train", "--scenario", "6"] if command == "train" else ["sweep", "--scenarios", "6"]
    message = refused([*argv, "--out", out])
    assert "--out" in message
    assert snapshot(tmp_path) == before and sorted(p.name for p in tmp_path.iterdir()) == [
        "notes.txt",
        "user",
    ]


def test_an_existing_empty_folder_is_still_taken(tmp_path: Path):
    from uavfire.cli import build_parser
    from uavfire.cli.train import resolve

    (tmp_path / "empty").mkdir()
    args = build_parser().parse_args(["train", "--scenario", "6", "--out", str(tmp_path / "empty")])
    assert resolve(args)[1] == tmp_path / "empty"


# ------------------------------------------------------------------ the sweep's train_config template
@pytest.mark.parametrize(
    "template", ["{scenario.__class__.__mro__}", "{0}", "{}", "s{scenario}{x}.yaml", "}"]
)
def test_a_train_config_template_fills_only_scenario(template, tmp_path: Path):
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"scenarios": [6], "seeds": 1, "train_config": template}))
    refused(["sweep", "--spec", str(path), "--out", str(tmp_path / "out")], "only {scenario}")
    assert not (tmp_path / "out").exists()


def test_a_train_config_template_is_filled_by_plain_replacement(tmp_path: Path):
    from uavfire.sweep.spec import load_spec, make_spec

    (tmp_path / "s6.yaml").write_text("episodes: 3\n")
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"scenarios": [6], "seeds": 1, "train_config": "s{scenario}.yaml"}))
    spec = make_spec(load_spec(path))
    assert spec.train_config_path(6) == (tmp_path / "s6.yaml").resolve()
    assert spec.trial_config(6, "baseline", 0).episodes == 3


# ------------------------------------------------------------------ the smaller ones
def test_figures_sweep_on_a_torn_sweep_json_names_the_file(tmp_path: Path):
    (tmp_path / "sweep.json").write_text('{"eval_episodes": 5, "eval_se')
    refused(["figures", "sweep", str(tmp_path)], str(tmp_path / "sweep.json"), "not valid JSON")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep.json"]


def test_ctrl_c_on_a_sweep_exits_130(tmp_path: Path, monkeypatch, capsys):
    import uavfire.sweep.runner
    from uavfire.sweep.runner import SweepReport

    def stopped(spec, out, **kwargs):
        report = SweepReport(Path(out))
        report.unfinished = ["s6-baseline-seed0"]
        return report

    monkeypatch.setattr(uavfire.sweep.runner, "run_sweep", stopped)
    code = main(["sweep", "--scenarios", "6", "--seeds", "1", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 130 and len(err) == 1 and "interrupted" in err[0] and "rerun" in err[0]


@pytest.mark.parametrize("seed, ok", [(2**32 - 1, True), (2**32, False), (2**70, False), (-1, False)])
@pytest.mark.parametrize("command", ["train", "eval", "render"])
def test_one_seed_rule_for_every_command(command, seed, ok, tmp_path: Path, monkeypatch):
    import uavfire.cli.eval
    import uavfire.viz.video
    from uavfire.training.trainer import Trainer

    class Validated(Exception):
        pass

    def stop(*args, **kwargs):
        raise Validated

    monkeypatch.setattr(Trainer, "train", stop)
    monkeypatch.setattr(uavfire.cli.eval, "evaluate_in_workers", stop)
    monkeypatch.setattr(uavfire.viz.video, "record_episodes", stop)
    argv = {
        "train": ["train", "--scenario", "6", "--out", str(tmp_path / "out")],
        "eval": ["eval", "--scenario", "6", "--policy", "orbit"],
        "render": ["render", "--scenario", "6", "--policy", "orbit", "--out", str(tmp_path / "v.mp4")],
    }[command]
    if ok:
        with pytest.raises(Validated):
            main([*argv, "--seed", str(seed)])
    else:
        refused([*argv, "--seed", str(seed)], "4294967295")


def test_a_wrong_action_shape_names_the_agent_and_the_shape():
    from uavfire.env import TeamEnv, parallel_env

    env = parallel_env(6, seed=0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"agent 'drone_1' must have shape \(3,\).*got shape \(2,\)"):
        env.step({"drone_0": np.zeros(3), "drone_1": np.zeros(2)})
    team = TeamEnv(6)
    team.reset(seed=0)
    with pytest.raises(ValueError, match=r"TeamEnv's action .* must have shape \(6,\).*got shape \(5,\)"):
        team.step(np.zeros(5))
    env.close()
    team.close()


def test_a_model_without_an_observation_spec_is_held_to_its_configs(run_dir: Path, tmp_path: Path):
    from uavfire.models.files import METADATA, load_team_policy

    model = tmp_path / "model.zip"
    with zipfile.ZipFile(latest_checkpoint(run_dir) / "model.zip") as source:
        entries = {name: source.read(name) for name in source.namelist()}
    metadata = json.loads(entries[METADATA])
    del metadata["observation_spec"]
    entries[METADATA] = json.dumps(metadata).encode()
    with zipfile.ZipFile(model, "w") as archive:
        for name, content in entries.items():
            archive.writestr(name, content)
    assert load_team_policy(model, 6) is not None  # its own env: the spec its config builds matches
    with pytest.raises(ValueError, match="trained on other observations"):
        load_team_policy(model, 6, env_overrides={"fire_radius": 0.9})
