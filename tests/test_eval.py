"""``uavfire eval``: baselines give full, repeatable summaries; the CLI writes JSON and CSV;
bad input ends in one line on stderr and exit status 2.  Short episodes, no training."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from uavfire.cli import main
from uavfire.evaluation import evaluate, summarize, write_json

SHORT = {"max_steps": 20}
RECIPES = Path(__file__).resolve().parents[1] / "train"
SUMMARY_KEYS = {
    "scenario",
    "policy",
    "episodes",
    "seed",
    "success_rate",
    "no_avoidable_crash_rate",
    "crash_causes",
    "fires_seen",
    "cells_visited",
    "cells_viewed",
    "distance_to_fire",
    "episode_length",
    "nearest_distance_to_fire",
    "watched_fraction",
    "coverage_curve",
}
STATISTICS = (
    "fires_seen",
    "cells_visited",
    "cells_viewed",
    "distance_to_fire",
    "episode_length",
    "nearest_distance_to_fire",
    "watched_fraction",
)
ROW_KEYS = [
    "episode",
    "seed",
    "length",
    "success",
    "crash",
    "fires_seen",
    "cells_visited",
    "cells_viewed",
    "distance_to_fire",
    "reward",
    "nearest_distance_to_fire",
    "watched_fraction",
    "coverage_curve",
]


@pytest.mark.parametrize("name", ["random", "lawnmower", "orbit"])
def test_baseline_summary_has_every_key_and_repeats(tmp_path, name):
    first, rows = evaluate(5, name, episodes=2, seed=3, num_drones=2, overrides=SHORT, progress=False)
    write_json(tmp_path / "out" / "summary.json", first)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert set(summary) == SUMMARY_KEYS
    assert summary["scenario"] == 5 and summary["policy"] == name
    assert summary["episodes"] == 2 and summary["seed"] == 3
    assert set(summary["crash_causes"]) == {"fire", "boundary", "random", "none"}
    assert sum(summary["crash_causes"].values()) == 2
    for key in STATISTICS:
        assert set(summary[key]) == {"mean", "sd"}
    assert 0.0 <= summary["success_rate"] <= summary["no_avoidable_crash_rate"] <= 1.0
    assert [row["seed"] for row in rows] == [3, 4]
    assert all(list(row) == ROW_KEYS for row in rows)
    assert all(1 <= row["length"] <= SHORT["max_steps"] for row in rows)

    again, rows_again = evaluate(5, name, episodes=2, seed=3, num_drones=2, overrides=SHORT, progress=False)
    assert again == first
    assert rows_again == rows


def test_statistics_follow_the_rows():
    _, rows = evaluate(1, "orbit", episodes=3, seed=0, overrides=SHORT, progress=False)
    summary = summarize(rows, scenario=1, policy="orbit", seed=0)
    lengths = [row["length"] for row in rows]
    assert summary["episode_length"]["mean"] == pytest.approx(np.mean(lengths))
    assert summary["episode_length"]["sd"] == pytest.approx(np.std(lengths))
    for row in rows:
        expected = row["length"] == SHORT["max_steps"] and row["crash"] == "" and row["fires_seen"] > 0
        assert row["success"] == expected


def test_rates_and_crash_causes_from_rows():
    def row(crash: str, success: bool) -> dict:
        return {
            "episode": 0,
            "seed": 0,
            "length": 5,
            "success": success,
            "crash": crash,
            "fires_seen": 1,
            "cells_visited": 2,
            "cells_viewed": 3,
            "distance_to_fire": float("nan"),
            "reward": 0.0,
        }

    rows = [row("", True), row("random", False), row("fire", False), row("boundary", False)]
    summary = summarize(rows, scenario=5, policy="x", seed=0)
    assert summary["success_rate"] == 0.25
    assert summary["no_avoidable_crash_rate"] == 0.5
    assert summary["crash_causes"] == {"fire": 1, "boundary": 1, "random": 1, "none": 1}
    assert summary["distance_to_fire"] == {"mean": None, "sd": None}  # no finite distance


def test_policy_factory_is_reset_each_episode():
    class Hover:
        resets = 0

        def reset(self) -> None:
            Hover.resets += 1

        def __call__(self, obs: np.ndarray) -> np.ndarray:
            return np.zeros((len(obs), 3))

    summary, rows = evaluate(
        2, lambda env, seed: Hover(), episodes=3, seed=0, overrides=SHORT, progress=False, label="hover"
    )
    assert Hover.resets == 3
    assert summary["policy"] == "hover" and len(rows) == 3


def test_cli_writes_json_and_csv(tmp_path, capsys):
    out_json = tmp_path / "a" / "b" / "s5.json"
    out_csv = tmp_path / "c" / "s5.csv"
    argv = ["eval", "--scenario", "5", "--policy", "lawnmower", "--episodes", "3", "--seed", "1"]
    argv += ["--max-steps", "20", "--json", str(out_json), "--csv", str(out_csv)]
    assert main(argv) == 0
    summary = json.loads(out_json.read_text())
    assert set(summary) == SUMMARY_KEYS and summary["episodes"] == 3
    with out_csv.open(newline="") as file:
        rows = list(csv.DictReader(file))
    assert len(rows) == 3
    assert list(rows[0]) == ROW_KEYS
    assert [int(row["seed"]) for row in rows] == [1, 2, 3]
    assert "success rate" in capsys.readouterr().out
    assert not list(tmp_path.rglob("*.tmp"))  # atomic writes leave no temporary files


def run_error(argv: list[str], capsys) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("uavfire eval: error: ")
    return err[0]


def test_missing_checkpoint(tmp_path, capsys):
    message = run_error(["eval", "--scenario", "5", "--checkpoint", str(tmp_path / "none.zip")], capsys)
    assert "does not exist" in message


def test_unreadable_checkpoint(tmp_path, capsys):
    model = tmp_path / "run" / "checkpoints" / "ep-00001" / "model.zip"
    model.parent.mkdir(parents=True)
    model.write_bytes(b"\x00junk, not a zip\xff" * 8)
    message = run_error(["eval", "--scenario", "5", "--checkpoint", str(model)], capsys)
    assert "cannot read model" in message


def test_checkpoint_from_another_scenario(tmp_path, capsys):
    model = tmp_path / "run" / "checkpoints" / "ep-00001" / "model.zip"
    model.parent.mkdir(parents=True)
    model.write_bytes(b"junk")  # the scenario check comes before loading
    (tmp_path / "run" / "config.yaml").write_text("scenario: 6\n")
    message = run_error(["eval", "--scenario", "5", "--checkpoint", str(model)], capsys)
    assert "trained on scenario 6, not 5" in message


def test_zero_episodes(capsys):
    message = run_error(["eval", "--scenario", "5", "--policy", "random", "--episodes", "0"], capsys)
    assert "--episodes" in message


def test_unknown_scenario(capsys):
    message = run_error(["eval", "--scenario", "9", "--policy", "random"], capsys)
    assert "scenario" in message


def test_cli_untrained_flies_the_network_a_run_starts_from(tmp_path, capsys):
    from uavfire.evaluation import untrained_policy
    from uavfire.models.config import TrainConfig

    out = tmp_path / "s6.json"
    argv = ["eval", "--scenario", "6", "--policy", "untrained", "--episodes", "2", "--seed", "4"]
    assert main([*argv, "--max-steps", "12", "--json", str(out)]) == 0
    summary = json.loads(out.read_text())
    factory, overrides = untrained_policy(TrainConfig(scenario=6), max_steps=12)
    expected, _ = evaluate(6, factory, episodes=2, seed=4, overrides=overrides, progress=False, label="x")
    assert summary["policy"] == "untrained (seed 0)"
    assert {**summary, "policy": "x"} == json.loads(json.dumps(expected))
    recipe = tmp_path / "recipe.yaml"
    recipe.write_text("scenario: 6\nseed: 3\n")
    assert main([*argv, "--max-steps", "12", "--recipe", str(recipe), "--json", str(out)]) == 0
    assert json.loads(out.read_text())["policy"] == "untrained (seed 3)"


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--policy", "orbit", "--recipe", str(RECIPES / "scenario5.yaml")], "goes with --policy untrained"),
        (["--policy", "untrained", "--recipe", "no/such.yaml"], "is not a file"),
        (["--policy", "untrained", "--recipe", str(RECIPES / "scenario3.yaml")], "is scenario 3's, not 5's"),
    ],
)
def test_cli_recipe_errors(extra, message, capsys):
    assert message in run_error(["eval", "--scenario", "5", *extra, "--episodes", "1"], capsys)


def test_this_process_and_a_worker_share_the_episodes_with_the_numbers_of_one(monkeypatch):
    """With two workers this process runs blocks while the other starts up, and each block
    goes to whichever is free; the summary and rows are those of one process.  This process is
    slowed here (a second a block) so that the worker surely takes some."""
    import time
    from functools import partial

    import uavfire.evaluation as evaluation

    build = partial(evaluation.baseline_source, "orbit", {"max_steps": 12})
    alone = evaluation.evaluate_in_workers(6, build, workers=1, episodes=9, seed=5, progress=False)
    here: list[int] = []
    original = evaluation._run_block

    def slow(env, team, episodes, seed, progress):
        here.append(episodes.start)
        time.sleep(1.0)
        return original(env, team, episodes, seed, progress)

    monkeypatch.setattr(evaluation, "_run_block", slow)
    shared = evaluation.evaluate_in_workers(6, build, workers=2, episodes=9, seed=5, progress=False)
    assert shared == alone
    assert 1 <= len(here) < 9  # both processes ran blocks (of one episode each)
