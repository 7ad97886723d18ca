"""Choosing a run's delivered model: the ranking rule, the files, reruns that measure
nothing twice, and ``uavfire select`` on a real tiny run."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest
import yaml

from tests.test_train import TINY as TRAIN_TINY
from uavfire.cli import main
from uavfire.models.config import TrainConfig, load_yaml, save_yaml
from uavfire.training import selection

TINY = {**TRAIN_TINY, "validation_every": 2, "validation_episodes": 2}


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("select")
    (tmp / "c.yaml").write_text(yaml.safe_dump(TINY))
    argv = ["train", "--scenario", "6", "--max-steps", "12", "--learning-starts", "30", "--no-video"]
    assert main([*argv, "--episodes", "5", "--config", str(tmp / "c.yaml"), "--out", str(tmp / "run")]) == 0
    return tmp / "run"


def read(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def row(episode: int, success: float, crash_free: float = 1.0, fires: float = 1.0, cells: float = 10.0):
    return {
        "episode": episode,
        "success_rate": success,
        "no_avoidable_crash_rate": crash_free,
        "fires_seen_mean": fires,
        "cells_viewed_mean": cells,
    }


def test_ranking_is_success_then_safety_fires_cells_and_the_later_episode():
    rows = [row(100, 0.9, cells=500), row(200, 0.95, cells=20), row(300, 0.95, cells=20)]
    assert max(rows, key=selection.rank_key)["episode"] == 300  # tie on all but the episode
    rows.append(row(400, 0.95, crash_free=0.9, cells=999))
    assert max(rows, key=selection.rank_key)["episode"] == 300  # safety before coverage
    rows.append(row(150, 0.95, fires=2.0))
    assert max(rows, key=selection.rank_key)["episode"] == 150  # fires before cells
    assert selection.rank_key({**row(1, 1.0), "cells_viewed_mean": ""})[3] == float("-inf")


def test_a_learned_pilots_run_ranks_by_the_team_plus_the_actor_alone():
    # the numbers of a 400-episode scenario-5 run (issue 26): the last model's team crashed once
    # more on validation, but its actor alone flew without an avoidable crash
    early = {**row(100, 0.75, fires=17.5), "actor_success_rate": 0.0, "actor_no_avoidable_crash_rate": 0.25}
    late = {**row(400, 0.65, crash_free=0.9), "actor_success_rate": 0.7, "actor_no_avoidable_crash_rate": 1.0}
    assert max([early, late], key=selection.rank_key)["episode"] == 400
    assert selection.rank_key(late)[:2] == pytest.approx((1.35, 1.9))
    # without the actor's columns (a plain TD3 or paper-recipe run) the team's alone decide
    plain = [row(100, 0.75, fires=17.5), row(400, 0.65, crash_free=0.9)]
    assert max(plain, key=selection.rank_key)["episode"] == 100


def test_kept_models_are_every_nth_and_the_last(tmp_path: Path):
    (tmp_path / "models").mkdir()
    for n in (50, 100, 150, 200, 250):
        (tmp_path / "models" / f"ep-{n:05d}.zip").write_bytes(b"x")
    (tmp_path / "models" / "best.zip").write_bytes(b"x")
    assert [n for n, _ in selection.kept_models(tmp_path, 100)] == [100, 200, 250]
    assert [n for n, _ in selection.kept_models(tmp_path, 50)] == [50, 100, 150, 200, 250]


def test_training_ends_with_the_best_model_chosen(run: Path):
    rows = read(run / "validation.csv")
    assert [r["model"] for r in rows] == ["ep-00002.zip", "ep-00004.zip", "ep-00005.zip"]
    assert all(r["episodes"] == "2" and r["seed"] == "1000000" for r in rows)
    record = json.loads((run / "models" / "best.json").read_text())
    best = max(rows, key=selection.rank_key)
    assert record["model"] == best["model"] and record["episode"] == int(best["episode"])
    chosen = (run / "models" / record["model"]).read_bytes()
    assert (run / "models" / "best.zip").read_bytes() == chosen
    assert "best model: models/" in (run / "train.log").read_text()


def test_select_reruns_only_what_changed(run: Path, monkeypatch, capsys):
    import uavfire.evaluation

    calls = []
    real = uavfire.evaluation.evaluate

    def counting(*args, **kwargs):
        calls.append(kwargs["label"])
        return real(*args, **kwargs)

    monkeypatch.setattr(uavfire.evaluation, "evaluate", counting)
    assert main(["select", str(run), "--every", "2", "--episodes", "2"]) == 0
    assert calls == []  # all three measured at the end of training with these settings
    model = run / "models" / "ep-00004.zip"
    model.write_bytes(model.read_bytes())  # same bytes: still not measured again
    assert main(["select", str(run), "--every", "2", "--episodes", "2"]) == 0
    assert calls == []
    assert main(["select", str(run), "--every", "4", "--episodes", "3"]) == 0
    # each model twice: under APE2 selection, then its actor alone (the run distils APE2's choice)
    assert calls == ["ep-00004.zip", "ep-00004.zip", "ep-00005.zip", "ep-00005.zip"]
    rows = read(run / "validation.csv")
    assert [r["model"] for r in rows] == ["ep-00004.zip", "ep-00005.zip"]
    assert all(0.0 <= float(r["actor_success_rate"]) <= 1.0 for r in rows)
    assert "uavfire eval --scenario 6 --checkpoint" in capsys.readouterr().out
    # the chosen file is a model uavfire eval takes as it is
    out = run / "eval.json"
    argv = ["eval", "--scenario", "6", "--checkpoint", str(run / "models" / "best.zip"), "--episodes", "2"]
    assert main([*argv, "--max-steps", "5", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["episodes"] == 2


@pytest.mark.parametrize(
    "argv, message",
    [
        (["select", "{tmp}"], "is not a run folder with kept models"),
        (["select", "{run}", "--episodes", "0"], "validation episodes must be an integer of at least 1"),
        (["select", "{run}", "--every", "-3"], "validation every must be an integer of at least 1"),
        (["select", "{run}", "--workers", "0"], "--workers must be in 1..64, got 0"),
    ],
)
def test_bad_select_input_is_one_line(run: Path, tmp_path: Path, capsys, argv, message):
    argv = [a.replace("{tmp}", str(tmp_path)).replace("{run}", str(run)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_validation_fields_are_checked_and_older_runs_still_load(tmp_path: Path):
    with pytest.raises(ValueError, match="validation_episodes"):
        TrainConfig(validation_episodes=0)
    assert TrainConfig(validation_every=0).validation_every == 0
    path = tmp_path / "config.yaml"
    save_yaml(TrainConfig(episodes=7), path)
    data = yaml.safe_load(path.read_text())
    for name in ("validation_every", "validation_episodes", "validation_seed", "ape2_search"):
        del data[name]  # a run folder written before these fields: it did neither
    path.write_text(yaml.safe_dump(data))
    loaded = load_yaml(path, complete=True)
    assert loaded.episodes == 7 and loaded.validation_every == 0 and loaded.ape2_search is False
    assert TrainConfig().validation_every == 100 and TrainConfig().ape2_search is True
    del data["gamma"]
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ValueError, match="gamma"):
        load_yaml(path, complete=True)


def test_a_failed_choice_keeps_the_run(tmp_path: Path, monkeypatch, capsys):
    def broken(*args, **kwargs):
        raise RuntimeError("disk trouble")

    monkeypatch.setattr(selection, "select_best", broken)
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(TINY))
    argv = ["train", "--scenario", "6", "--max-steps", "8", "--learning-starts", "10", "--no-video"]
    out = tmp_path / "run"
    assert main([*argv, "--episodes", "2", "--config", str(tmp_path / "c.yaml"), "--out", str(out)]) == 0
    assert "choosing the best model failed (RuntimeError: disk trouble)" in (out / "train.log").read_text()
    assert not (out / "models" / "best.zip").exists()
    assert "checkpoints/ep-00002/model.zip" in capsys.readouterr().err


def _train(tmp: Path, name: str, learning_starts: int) -> Path:
    (tmp / "c.yaml").write_text(yaml.safe_dump(TINY))
    argv = ["train", "--scenario", "6", "--max-steps", "12", "--learning-starts", str(learning_starts)]
    out = tmp / name
    assert (
        main([*argv, "--no-video", "--episodes", "5", "--config", str(tmp / "c.yaml"), "--out", str(out)])
        == 0
    )
    return out


def test_models_saved_before_the_first_gradient_step_are_not_candidates(tmp_path: Path):
    from uavfire.models.files import gradient_updates

    run = _train(tmp_path, "late", learning_starts=60)  # 24 rows an episode: no update by episode 2
    updates = {p.name: gradient_updates(p) for p in sorted((run / "models").glob("ep-*.zip"))}
    assert updates["ep-00002.zip"] == 0 and updates["ep-00004.zip"] > 0 and updates["ep-00005.zip"] > 0
    assert [r["model"] for r in read(run / "validation.csv")] == ["ep-00004.zip", "ep-00005.zip"]
    record = json.loads((run / "models" / "best.json").read_text())
    assert record["model"] in ("ep-00004.zip", "ep-00005.zip")
    assert record["trained"] is True and record["untrained_left_out"] == ["ep-00002.zip"]
    assert "2 models compared; 1 untrained left out)" in (run / "train.log").read_text()


def test_a_run_that_never_trained_chooses_among_all_and_says_so(tmp_path: Path):
    from uavfire.models.files import gradient_updates

    run = _train(tmp_path, "never", learning_starts=10_000)
    assert {gradient_updates(p) for p in (run / "models").glob("ep-*.zip")} == {0}
    assert [r["model"] for r in read(run / "validation.csv")] == [
        "ep-00002.zip",
        "ep-00004.zip",
        "ep-00005.zip",
    ]
    record = json.loads((run / "models" / "best.json").read_text())
    assert record["trained"] is False and record["untrained_left_out"] == []
    assert "the run never trained: its initialised network" in (run / "train.log").read_text()


def test_the_untrained_baseline_is_the_network_a_run_starts_from(tmp_path: Path):
    from uavfire.evaluation import checkpoint_policy, evaluate, untrained_policy

    run = _train(tmp_path, "never", learning_starts=10_000)  # its models are all the initialised one
    config = load_yaml(run / "config.yaml", complete=True)
    summaries = []
    for factory, overrides in (
        checkpoint_policy(run / "models" / "ep-00005.zip", 6, max_steps=12),
        untrained_policy(config, max_steps=12),
    ):
        summary, rows = evaluate(
            6, factory, episodes=3, seed=5, overrides=overrides, progress=False, label="x"
        )
        summaries.append(rows)
    assert summaries[0] == summaries[1]  # the same actions, episode by episode
    trained = _train(tmp_path, "trained", learning_starts=30)
    factory, overrides = checkpoint_policy(trained / "models" / "ep-00005.zip", 6, max_steps=12)
    summary, rows = evaluate(6, factory, episodes=3, seed=5, overrides=overrides, progress=False, label="x")
    assert rows != summaries[1]  # a trained network flies otherwise: the check can fail


def test_a_model_file_that_does_not_say_counts_as_trained(tmp_path: Path):
    import zipfile

    from uavfire.models.files import gradient_updates

    models = []
    for n, data in (
        (1, '{"_n_updates": 0}'),
        (2, '{"_n_updates": 7}'),
        (3, "not json"),
        (4, '{"_n_updates": true}'),
    ):
        path = tmp_path / f"ep-{n:05d}.zip"
        with zipfile.ZipFile(path, "w") as archive:
            archive.writestr("data", data)
        models.append((n, path))
    (tmp_path / "plain.zip").write_bytes(b"not a zip")
    assert [gradient_updates(p) for _, p in models] == [0, 7, None, None]
    assert gradient_updates(tmp_path / "plain.zip") is None
    assert selection.trained_models(models) == (models[1:], ["ep-00001.zip"], True)
    assert selection.trained_models(models[:1]) == (models[:1], [], False)  # none trained: all are candidates


def test_model_choice_in_workers_gives_the_numbers_of_one_process(run: Path, tmp_path: Path):
    config = load_yaml(run / "config.yaml", complete=True)
    chosen = {}
    for workers in (1, 2):
        folder = tmp_path / f"w{workers}"
        shutil.copytree(run, folder)
        (folder / "validation.csv").unlink()
        chosen[workers] = selection.select_best(
            folder, config, episodes=2, seed=77, workers=workers, progress=False
        )
        chosen[workers]["csv"] = (folder / "validation.csv").read_text()
    assert chosen[1]["csv"] == chosen[2]["csv"]
    assert chosen[1]["csv"].count("\n") == 4  # a header and three models, each measured twice
    assert chosen[1]["model"] == chosen[2]["model"]
