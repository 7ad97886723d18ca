"""A sweep folder's tables: ``results.csv`` (one row per finished trial), ``summary.csv``
(per scenario and configuration: IQM over seeds, its 95 % stratified bootstrap interval
and the probability of improvement over ``baseline``) and ``results.md`` (the results
tables that ``results/README.md`` shows: ``summary.csv`` beside the baselines' JSON, then
one line per trial).

Every trial's evaluation JSON (``DIR/evals/sN/CONFIG/seedS.json``) is the source: the
tables are rebuilt from them each time, atomically.
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path
from typing import Any

from uavfire.baselines import UNTRAINED
from uavfire.fileio import InputFileError, atomic_write_text, open_input, read_json
from uavfire.sweep import stats
from uavfire.sweep.jobs import flatten, read_complete
from uavfire.sweep.spec import BASELINE_CONFIG, CONFIGS

KEY_COLUMNS = ("scenario", "config", "seed")
SUMMARY_METRICS = (
    "success_rate",
    "fires_seen_mean",
    "cells_viewed_mean",
    "success_rate_without_random_crash",
    "distance_to_fire_mean",
    "actor_alone_success_rate",
    "actor_alone_no_avoidable_crash_rate",
    "actor_alone_distance_to_fire",
    "watched_fraction_mean",
    "nearest_distance_to_fire_mean",
)
"""Per (scenario, config): ``<metric>_iqm``, ``_ci_low``, ``_ci_high`` and ``_poi`` (the
probability that a seed of this configuration beats a seed of ``baseline``).  The fourth is
success among the episodes that no random crash (scenario 5) ended; the last the mean
distance from the fire surface, which the reward's proximity and optimal-distance terms pull
to d* = 1 m: where the untrained network already succeeds, it is what training changes.
The ``actor_alone_`` metrics are the same model's actor flying without APE2's selection
(``uavfire.sweep.jobs.ACTOR_ALONE``; empty for plain TD3, whose actor is what it evaluates).
The last two are the team metrics (``uavfire.evaluation.team_metrics``): the share of steps
after the first sighting with a drone within d* + 0.5 m of a known fire, and the nearest
drone's mean distance; evaluations from before them lack them (:data:`TEAM_METRICS`)."""
LOWER_IS_BETTER = frozenset(
    {"distance_to_fire_mean", "actor_alone_distance_to_fire", "nearest_distance_to_fire_mean"}
)
"""Metrics whose ``_poi`` is the probability of a lower value than the baseline's."""
TEAM_METRICS = ("watched_fraction_mean", "nearest_distance_to_fire_mean")
OPTIONAL_METRICS = frozenset({*TEAM_METRICS, *(m for m in SUMMARY_METRICS if m.startswith("actor_alone_"))})
"""Metrics whose ``summary.csv`` columns (and table columns) appear only where a trial has them:
the team metrics, and the actor-alone evaluation (APE2 trials only)."""


def _settings(out: Path) -> dict[str, Any]:
    path = out / "sweep.json"
    if not os.path.lexists(path):  # anything else there is read_json's to refuse, saying what it is
        raise FileNotFoundError(f"no sweep.json in {out}: not a sweep folder")
    settings = read_json(path, "sweep settings")  # a torn file is refused, naming it
    keys = ("eval_episodes", "eval_seed")
    if not isinstance(settings, dict) or any(type(settings.get(key)) is not int for key in keys):
        raise InputFileError(f"sweep settings {str(path)!r}: not a uavfire sweep.json (no {list(keys)})")
    return settings


def collect(out: str | Path) -> list[dict[str, Any]]:
    """One row per whole evaluation JSON under ``DIR/evals``, in (scenario, paper's
    configuration order, seed) order."""
    out = Path(out)
    settings = _settings(out)
    rows = []
    for path in sorted((out / "evals").glob("s*/*/seed*.json")):
        try:
            scenario = int(path.parent.parent.name[1:])
            seed = int(path.stem[len("seed") :])
        except ValueError:
            continue
        config = path.parent.name
        summary = read_complete(
            path, scenario=scenario, episodes=settings["eval_episodes"], seed=settings["eval_seed"]
        )
        if summary is None or config not in CONFIGS:
            continue
        row: dict[str, Any] = {"scenario": scenario, "config": config, "seed": seed, **flatten(summary)}
        episodes, random = summary["episodes"], summary["crash_causes"]["random"]
        row["success_rate_without_random_crash"] = (
            summary["success_rate"] * episodes / (episodes - random) if episodes > random else float("nan")
        )
        extra = summary.get("sweep", {})
        for key in ("train_episodes", "selected_episode", "train_wall_s", "eval_wall_s"):
            row[key] = extra.get(key)
        if extra.get("trained") is False:  # recorded since sweeps check it; absent: not known
            row["never_trained"] = 1
        rows.append(row)
    rows.sort(key=lambda r: (r["scenario"], CONFIGS.index(r["config"]), r["seed"]))
    return rows


def summarize(rows: list[dict[str, Any]], *, seed: int = stats.SEED) -> list[dict[str, Any]]:
    """Per (scenario, config) of ``rows``: ``seeds`` and each metric's IQM, CI and PoI."""
    cells: dict[tuple[int, str], list[dict[str, Any]]] = {}
    for row in rows:
        cells.setdefault((row["scenario"], row["config"]), []).append(row)
    summary = []
    for (scenario, config), members in sorted(cells.items(), key=lambda c: (c[0][0], CONFIGS.index(c[0][1]))):
        baseline = cells.get((scenario, BASELINE_CONFIG))
        entry: dict[str, Any] = {"scenario": scenario, "config": config, "seeds": len(members)}
        for metric in SUMMARY_METRICS:
            values = [float(r[metric]) for r in members if _finite(r.get(metric))]
            if values:
                centre, low, high = stats.iqm_ci(values, seed=seed)
            else:
                centre = low = high = float("nan")
            entry[f"{metric}_iqm"], entry[f"{metric}_ci_low"], entry[f"{metric}_ci_high"] = centre, low, high
            reference = [float(r[metric]) for r in baseline or () if _finite(r.get(metric))]
            if metric in LOWER_IS_BETTER:
                values, reference = [-v for v in values], [-v for v in reference]
            poi = (
                stats.probability_of_improvement(values, reference) if values and reference else float("nan")
            )
            entry[f"{metric}_poi"] = poi
        summary.append(entry)
    return summary


def _finite(value: Any) -> bool:
    try:
        return value is not None and value != "" and math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


def measured_metrics(rows: list[dict[str, Any]]) -> tuple[str, ...]:
    """``SUMMARY_METRICS`` but the :data:`OPTIONAL_METRICS` that no row of ``rows`` has."""
    return tuple(
        m for m in SUMMARY_METRICS if m not in OPTIONAL_METRICS or any(_finite(r.get(m)) for r in rows)
    )


def summary_columns(metrics: tuple[str, ...] = SUMMARY_METRICS) -> list[str]:
    columns = ["scenario", "config", "seeds"]
    for metric in metrics:
        columns += [f"{metric}_{suffix}" for suffix in ("iqm", "ci_low", "ci_high", "poi")]
    return columns


def _csv_text(rows: list[dict[str, Any]], columns: list[str]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n", extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if _is_nan(v) else v) for k, v in row.items()})
    return buffer.getvalue()


def _is_nan(value: Any) -> bool:
    return isinstance(value, float) and math.isnan(value)


def write_tables(out: str | Path) -> list[Path]:
    """(Re)write ``results.csv``, ``summary.csv`` and ``results.md`` of the sweep in ``out``."""
    out = Path(out)
    rows = collect(out)
    columns = list(KEY_COLUMNS)
    for row in rows:
        columns += [key for key in row if key not in columns]
    atomic_write_text(out / "results.csv", _csv_text(rows, columns))
    columns = summary_columns(measured_metrics(rows))
    atomic_write_text(out / "summary.csv", _csv_text(summarize(rows), columns))
    return [out / "results.csv", out / "summary.csv", write_markdown(out, rows)]


# ---------------------------------------------------------------- reading back
def read_summary(out: str | Path) -> list[dict[str, Any]]:
    """``DIR/summary.csv`` as rows of numbers (blank cells: nan)."""
    path = Path(out) / "summary.csv"
    if not path.is_file():
        raise FileNotFoundError(f"no summary.csv in {out}: run uavfire sweep first")
    rows = _csv_rows(path, "summary table")
    parsed = []
    for row in rows:
        entry: dict[str, Any] = {"scenario": int(row["scenario"]), "config": row["config"]}
        entry["seeds"] = int(row["seeds"])
        for key, value in row.items():
            if key not in entry:
                entry[key] = float(value) if value != "" else float("nan")
        parsed.append(entry)
    return parsed


def read_seed_values(
    out: str | Path, metrics: tuple[str, ...], *, paired: bool = False
) -> dict[tuple[int, str], dict[str, list[float]]]:
    """(scenario, config) → metric → its value on each seed, from ``DIR/results.csv`` (empty
    without one; a blank or unreadable value is left out).  ``paired``: a trial is kept only
    with every metric readable, so the lists line up seed by seed."""
    path = Path(out) / "results.csv"
    if not path.is_file():
        return {}
    rows = _csv_rows(path, "results table")
    found: dict[tuple[int, str], dict[str, list[float]]] = {}
    for row in rows:
        try:
            key = (int(row["scenario"]), row["config"])
        except (KeyError, TypeError, ValueError):
            continue
        cell = found.setdefault(key, {metric: [] for metric in metrics})
        values = {metric: _number(row.get(metric)) for metric in metrics}
        if paired and None in values.values():
            continue
        for metric, value in values.items():
            if value is not None:
                cell[metric].append(value)
    return found


def _csv_rows(path: Path, what: str) -> list[dict[str, str]]:
    """The rows of a CSV file the sweep wrote (a regular file, capped in size)."""
    with open_input(path, what, limit="csv") as handle:
        try:
            return list(csv.DictReader(io.TextIOWrapper(handle, encoding="utf-8", newline="")))
        except (csv.Error, UnicodeDecodeError) as error:
            raise InputFileError(f"{what} {str(path)!r} is not a readable CSV file: {error}") from None


def _number(text: str | None) -> float | None:
    """A CSV cell as a finite float, or None when blank, unreadable or not finite."""
    try:
        value = float(text or "nan")
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def read_baselines(out: str | Path) -> dict[int, dict[str, dict[str, Any]]]:
    """Scenario → baseline name → its evaluation summary (``DIR/baselines/sN/NAME.json``)."""
    found: dict[int, dict[str, dict[str, Any]]] = {}
    for path in sorted(Path(out).glob("baselines/s*/*.json")):
        try:
            scenario = int(path.parent.name[1:])
            summary = read_json(path, "baseline evaluation")
        except (ValueError, OSError):
            continue
        if isinstance(summary, dict) and "success_rate" in summary:
            found.setdefault(scenario, {})[path.stem] = summary
    return found


# ---------------------------------------------------------------- the findings' table
def _interval(row: dict[str, Any], metric: str, scale: float, digits: int, unit: str = "") -> str:
    centre = row[f"{metric}_iqm"]
    if math.isnan(centre):
        return "–"
    low, high = row[f"{metric}_ci_low"], row[f"{metric}_ci_high"]
    text = f"{centre * scale:.{digits}f}{unit}"
    if math.isnan(low):
        return text
    return f"{text} [{low * scale:.{digits}f}, {high * scale:.{digits}f}]"


def markdown_table(summary: list[dict[str, Any]], baselines: dict[int, dict[str, dict[str, Any]]]) -> str:
    """The findings' results table: per scenario and configuration the IQM over seeds with
    its 95 % CI in brackets, the probability of improvement over ``baseline``, the best
    heuristic baseline (by success, then cells viewed) and, where the sweep measured it, the
    untrained network (``uavfire.baselines.UNTRAINED``)."""
    untrained = any(UNTRAINED in found for found in baselines.values())
    alone = any(not math.isnan(row.get("actor_alone_success_rate_iqm", math.nan)) for row in summary)
    team = any(not math.isnan(row.get("watched_fraction_mean_iqm", math.nan)) for row in summary)
    width = 10 + untrained + alone + team
    lines = [
        "| scenario | configuration | seeds | success, IQM [95 % CI] | success without random crash "
        "| fires seen | cells viewed | distance to fire (m) | P(beats baseline), success "
        "| best heuristic: success, fires, cells, m |"
        + (" untrained network: success, fires, cells, m |" if untrained else "")
        + (" actor alone: success, no avoidable crash, m (IQM) |" if alone else "")
        + (" watched fraction, nearest distance (m) (IQM) |" if team else ""),
        "| --- " * width + "|",
    ]
    columns = "| {} " * width + "|"
    for row in summary:
        found = baselines.get(row["scenario"], {})
        heuristics = {name: value for name, value in found.items() if name != UNTRAINED}
        best = "–"
        if heuristics:
            name, top = max(
                heuristics.items(),
                key=lambda item: (item[1]["success_rate"], item[1]["cells_viewed"]["mean"] or 0.0),
            )
            best = f"{name}: {_outcome(top)}"
        poi = row["success_rate_poi"]
        lines.append(
            columns.format(
                row["scenario"],
                row["config"],
                row["seeds"],
                _interval(row, "success_rate", 100, 1, " %"),
                _interval(row, "success_rate_without_random_crash", 100, 1, " %"),
                _interval(row, "fires_seen_mean", 1, 1),
                _interval(row, "cells_viewed_mean", 1, 0),
                _interval(row, "distance_to_fire_mean", 1, 2),
                "–" if math.isnan(poi) else f"{poi:.2f}",
                best,
                *([_outcome(found[UNTRAINED]) if UNTRAINED in found else "–"] if untrained else []),
                *([_alone(row)] if alone else []),
                *([_team(row)] if team else []),
            )
        )
    return "\n".join(lines) + "\n"


def _alone(row: dict[str, Any]) -> str:
    """A summary row's actor-alone IQMs as "success, no avoidable crash, m" (– for plain TD3)."""
    success = row.get("actor_alone_success_rate_iqm", math.nan)
    if math.isnan(success):
        return "–"
    safe = row["actor_alone_no_avoidable_crash_rate_iqm"]
    distance = row["actor_alone_distance_to_fire_iqm"]
    return f"{100 * success:.1f} %, {100 * safe:.1f} %, " + (
        "–" if math.isnan(distance) else f"{distance:.2f}"
    )


def _team(row: dict[str, Any]) -> str:
    """A summary row's team-metric IQMs as "watched fraction, nearest distance (m)"."""
    values = [row.get(f"{m}_iqm", math.nan) for m in TEAM_METRICS]
    return ", ".join("–" if math.isnan(v) else f"{v:.2f}" for v in values)


def _outcome(summary: dict[str, Any]) -> str:
    """An evaluation summary as the table's "success, fires, cells, m" (m: the mean distance
    to the fire surface; – when no fire was ever seen)."""
    distance = summary["distance_to_fire"]["mean"]
    watched = summary.get("watched_fraction", {}).get("mean")  # None before the team metrics
    return (
        f"{100 * summary['success_rate']:.1f} %, {summary['fires_seen']['mean']:.1f}, "
        f"{summary['cells_viewed']['mean']:.0f}, "
        + ("–" if distance is None else f"{distance:.2f}")
        + ("" if watched is None else f", watched {watched:.2f}")
    )


def trials_table(rows: list[dict[str, Any]]) -> str:
    """One line per trial of ``rows`` (:func:`collect`'s, or ``results.csv`` read back): the
    model the run delivered, then its evaluation."""
    lines = [
        "| scenario | configuration | seed | model chosen (episode) | success | crashes fire/boundary/random "
        "| fires seen | cells viewed | distance to fire (m) | train time |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    alone = any(_finite(row.get("actor_alone_success_rate")) for row in rows)
    if alone:
        lines = [lines[0] + " actor alone: success, no avoidable crash, m |", lines[1] + " --- |"]
    for row in rows:
        crashes = "/".join(str(int(float(row[f"crash_causes_{c}"]))) for c in ("fire", "boundary", "random"))
        wall = row.get("train_wall_s")
        lines.append(
            "| {} | {} | {} | {} | {:.1f} % | {} | {:.2f} | {:.0f} | {:.2f} | {} |".format(
                row["scenario"],
                row["config"],
                row["seed"],
                _chosen(row),
                100 * float(row["success_rate"]),
                crashes,
                float(row["fires_seen_mean"]),
                float(row["cells_viewed_mean"]),
                float(row["distance_to_fire_mean"]),
                f"{float(wall) / 60:.1f} min" if _finite(wall) else "–",
            )
            + (f" {_trial_alone(row)} |" if alone else "")
        )
    return "\n".join(lines) + "\n"


def _chosen(row: dict[str, Any]) -> str:
    """The episode of a trial's delivered model, flagged when it took no gradient step."""
    episode = row.get("selected_episode")
    text = str(int(float(episode))) if _finite(episode) else "–"
    never = _finite(row.get("never_trained")) and float(row["never_trained"]) > 0
    return text + (" (never trained)" if never else "")


def _trial_alone(row: dict[str, Any]) -> str:
    """A trial's actor-alone evaluation as "success, no avoidable crash, m" (– when absent)."""
    if not _finite(row.get("actor_alone_success_rate")):
        return "–"
    distance = row.get("actor_alone_distance_to_fire")
    return (
        f"{100 * float(row['actor_alone_success_rate']):.1f} %, "
        f"{100 * float(row['actor_alone_no_avoidable_crash_rate']):.1f} %, "
        + (f"{float(distance):.2f}" if _finite(distance) else "–")
    )


def write_markdown(out: str | Path, rows: list[dict[str, Any]] | None = None) -> Path:
    """``DIR/results.md``: :func:`markdown_table` of ``DIR/summary.csv``, then
    :func:`trials_table` of the finished trials (``rows``, when already collected)."""
    out = Path(out)
    path = out / "results.md"
    text = markdown_table(read_summary(out), read_baselines(out))
    if _settings(out).get("learner") == "ppo":
        text = (
            "Learner: RLlib's PPO (`uavfire ppo`, its settings under `ppo` in sweep.json); "
            "each trial's policy flies alone.\n\n" + text
        )
    text += "\nPer trial:\n\n" + trials_table(collect(out) if rows is None else rows)
    atomic_write_text(path, text)
    return path
