"""The sweeps kept under ``results/`` (``results/sweep`` and every other folder there with a
``sweep.json``): their tables are what their evaluation files give, every trial keeps the
record of its training, and the findings (``results/README.md``) show the main sweep's tables
as written."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from uavfire.sweep.jobs import read_complete
from uavfire.sweep.results import write_tables

REPO = Path(__file__).resolve().parent.parent
KEPT = REPO / "results" / "sweep"
TABLES = ("results.csv", "summary.csv", "results.md")
FINDINGS = REPO / "results" / "README.md"  # the findings read from the kept sweep
SWEEPS = sorted(path.parent for path in (REPO / "results").glob("*/sweep.json"))
"""Every sweep folder kept under results/ (the main one, issue 26's and issue 29's)."""


def _evaluations(folder: Path = KEPT) -> list[Path]:
    return sorted((folder / "evals").glob("s*/*/seed*.json"))


def test_the_kept_sweeps_are_found():
    assert KEPT in SWEEPS and len(SWEEPS) > 1


@pytest.mark.parametrize("folder", SWEEPS, ids=lambda path: path.name)
def test_the_kept_tables_rebuild_from_the_kept_evaluations(tmp_path: Path, folder: Path):
    copy = tmp_path / "sweep"
    copy.mkdir()
    shutil.copy(folder / "sweep.json", copy)
    for part in ("evals", "baselines"):
        if (folder / part).is_dir():
            shutil.copytree(folder / part, copy / part)
    write_tables(copy)
    for name in TABLES:
        assert (copy / name).read_text() == (folder / name).read_text(), (
            f"{folder.name}/{name} is not what evals/ give"
        )


@pytest.mark.parametrize("folder", SWEEPS, ids=lambda path: path.name)
def test_every_kept_trial_is_whole_and_keeps_its_training_record(folder: Path):
    settings = json.loads((folder / "sweep.json").read_text())
    evaluations = _evaluations(folder)
    assert evaluations, f"{folder} holds no finished trial"
    for path in evaluations:
        scenario = int(path.parent.parent.name[1:])
        summary = read_complete(
            path, scenario=scenario, episodes=settings["eval_episodes"], seed=settings["eval_seed"]
        )
        assert summary is not None, f"{path} is not a whole evaluation of this sweep's settings"
        run = folder / "runs" / path.parent.parent.name / path.parent.name / path.stem
        if settings.get("learner") == "ppo":  # uavfire ppo's run folder: its progress and its policy
            for name in ("config.yaml", "progress.csv", "models/policy.pt"):
                assert (run / name).is_file(), f"{run / name} is missing"
            rows = (run / "progress.csv").read_text().splitlines()
            assert rows[-1].split(",")[3] == str(summary["sweep"]["train_episodes"])
            continue
        for name in ("config.yaml", "metrics.csv", "validation.csv", "models/best.json"):
            assert (run / name).is_file(), f"{run / name} is missing"
        best = json.loads((run / "models" / "best.json").read_text())
        assert best["episode"] == summary["sweep"]["selected_episode"]
        assert len((run / "metrics.csv").read_text().splitlines()) == summary["sweep"]["train_episodes"] + 1


def test_every_kept_trial_delivers_a_model_saved_after_its_first_gradient_step():
    """The model choice takes no untrained model: the chosen ep-N.zip was saved after
    episodes 0..N-1, and one of those logged a critic loss (a gradient step)."""
    import csv
    import math

    for path in _evaluations():
        run = KEPT / "runs" / path.parent.parent.name / path.parent.name / path.stem
        chosen = json.loads(path.read_text())["sweep"]["selected_episode"]
        with open(run / "metrics.csv", newline="") as handle:
            losses = [row["critic_loss"] for row in csv.DictReader(handle)]
        first = next(
            i for i, loss in enumerate(losses) if loss not in ("", "nan") and math.isfinite(float(loss))
        )
        assert first < chosen, f"{run}: episode {chosen}'s model was saved before the first update ({first})"


def test_the_findings_show_the_kept_table_as_written():
    table = (KEPT / "results.md").read_text()
    assert table in FINDINGS.read_text()


def test_each_kept_reselection_is_its_validation_tables_best_and_evaluated_where_it_changed():
    from uavfire.training.selection import rank_key, read_rows

    settings = json.loads((KEPT / "sweep.json").read_text())
    copies = sorted((KEPT / "reselect").glob("s*/*/seed*"))
    assert copies, "results/sweep/reselect holds no reselected trial"
    for copy in copies:
        scenario, config, seed = copy.relative_to(KEPT / "reselect").parts
        rows = read_rows(copy)
        assert len(rows) == 10 and {row["episodes"] for row in rows} == {100}, copy
        chosen = json.loads((copy / "models" / "best.json").read_text())
        assert chosen["model"] == max(rows, key=rank_key)["model"], copy
        swept = json.loads((KEPT / "evals" / scenario / config / f"{seed}.json").read_text())
        changed = chosen["episode"] != swept["sweep"]["selected_episode"]
        assert (copy / "eval.json").is_file() == changed, copy
        if changed:
            evaluation = read_complete(
                copy / "eval.json",
                scenario=int(scenario[1:]),
                episodes=settings["eval_episodes"],
                seed=settings["eval_seed"],
            )
            assert evaluation is not None, f"{copy}/eval.json is not the sweep's test evaluation"


def _findings_trial_tables() -> list[tuple[int, dict[str, str]]]:
    """(scenario, row) of each table of the findings that lists kept trials one per row: a
    table headed ``| configuration | success |`` under a heading (or a bold line) that names
    ``on scenario N``."""
    import re

    tables, scenario, header = [], None, None
    for line in FINDINGS.read_text().splitlines():
        named = re.search(r"on scenario (\d)\b", line) if line.startswith(("#", "**")) else None
        if named:
            scenario, header = int(named.group(1)), None
        elif line.startswith("| configuration | success |") and scenario is not None:
            header = [cell.strip() for cell in line.strip("|").split("|")]
        elif line.startswith("|") and header and not line.startswith("| ---"):
            tables.append((scenario, dict(zip(header, (c.strip() for c in line.strip("|").split("|"))))))
        elif not line.startswith("|"):
            header = None
    return tables


def test_the_findings_trial_tables_are_what_the_kept_evaluations_give():
    """The findings' per-scenario ablation tables are written by hand: each row of a kept trial
    must give that trial's success, crashes, fires, cells, distance and delivered model."""
    import csv
    import re

    with open(KEPT / "results.csv", newline="") as handle:
        kept = {(int(r["scenario"]), r["config"], int(r["seed"])): r for r in csv.DictReader(handle)}
    names = {"optimal distance": "optimal"}
    rows = _findings_trial_tables()
    assert len(rows) >= 40, f"found {len(rows)} trial rows in the ablation tables of {FINDINGS}"
    for scenario, row in rows:
        label = row["configuration"]
        trial = re.fullmatch(r"(?:without (?P<term>[a-z ]+?)|baseline)(?:,? seed (?P<seed>\d))?", label)
        if trial is None:  # a span over seeds, not one trial
            assert "seeds" in label, label
            continue
        term = trial["term"]
        config = "baseline" if term is None else "no_" + names.get(term, term)
        record = kept[(scenario, config, int(trial["seed"] or 0))]
        where = f"scenario {scenario}, {label}"
        percent = re.match(r"([\d.]+) %", row["success"])
        assert float(percent.group(1)) == round(100 * float(record["success_rate"]), 1), where
        for cause in ("fire", "boundary") if "(" in row["success"] else ():  # crashes, where listed
            count = re.search(rf"(\d+) {cause}", row["success"])
            assert int(count.group(1) if count else 0) == int(record[f"crash_causes_{cause}"]), where
        fires = next((k for k in row if k.startswith("fires seen")), None)  # not every table has it
        for column, key in (
            ("cells viewed", "cells_viewed_mean"),
            ("distance to fire (m)", "distance_to_fire_mean"),
            *([(fires, "fires_seen_mean")] if fires else []),
        ):
            shown = row[column]  # compared at the precision the findings print
            places = len(shown.split(".")[1]) if "." in shown else 0
            assert float(shown) == round(float(record[key]), places), f"{where}: {column}"
        assert row["delivered model"] == f"episode {record['selected_episode']}", where
