"""Which policy a run delivers: the best of its kept models on validation episodes.

A TD3 policy can get worse late in training (on scenario 5 one run succeeded in 61–73 % of
its training episodes until episode 900, then its final policy flew into the firewall in 196
of 200 evaluation episodes).  The trainer keeps every checkpoint's policy as
``RUN/models/ep-N.zip``; this module evaluates those whose episode is a multiple of
``validation_every`` (and the last) over ``validation_episodes`` deterministic episodes at
the last curriculum level, as ``uavfire eval`` does, on validation seeds (episode ``k``
reset with seed ``validation_seed + k``, far from the seeds a test evaluation uses), and
copies the best to ``RUN/models/best.zip``.  Numbers reported for a run come from a separate
``uavfire eval`` of ``best.zip`` on other seeds, so the choice does not flatter them.

The best model is the highest in :data:`RANKING` order: success rate, then the share of
episodes with no avoidable crash, fires seen, cells viewed, and last the later episode.

Only trained models are candidates.  TD3 takes no gradient step before ``learning_starts``
transitions, which on short-episode scenarios is a few hundred episodes: the models kept
before it are the initialised network, flying inside what is not learned (APE2's search
candidates, the controller, the geofence).  That network often survives, so by success alone
it won the choice of some runs and delivered a "trained" policy that had learned nothing.
A model whose file records no gradient step (:func:`uavfire.models.files.gradient_updates`)
is therefore neither measured nor chosen; a run that never trained chooses among all its
models, and its ``best.json`` says so (``"trained": false``).  What the initialised network
does is measured on its own, as the ``untrained`` baseline.

Files (each written atomically, so a run killed mid-way loses nothing already measured)::

    validation.csv     one row per evaluated model (COLUMNS); a rerun keeps the rows whose
                       model file (sha256), episode count and seed are unchanged
    models/best.zip    a copy of the chosen model file
    models/best.json   which one, its validation row, and the rule
"""

from __future__ import annotations

import csv
import functools
import hashlib
import io
import json
import os
import shutil
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from uavfire.fileio import atomic_write_text, open_input, read_json
from uavfire.validation import MAX_SEED

if TYPE_CHECKING:
    from uavfire.models.files import ModelFile

VALIDATION_CSV = "validation.csv"
BEST_MODEL = "best.zip"
BEST_RECORD = "best.json"
METRICS = (
    "success_rate",
    "no_avoidable_crash_rate",
    "fires_seen_mean",
    "cells_viewed_mean",
    "distance_to_fire_mean",
    "episode_length_mean",
)
ACTOR_METRICS = ("actor_success_rate", "actor_no_avoidable_crash_rate")
"""The same model's actor flying alone (``--selection actor``): measured for a run whose actor
learns to fly alone (``actor_distill`` > 0), empty otherwise."""
COLUMNS = ("episode", "model", "sha256", "episodes", "seed", *METRICS, *ACTOR_METRICS)
RANKING = ("success_rate", "no_avoidable_crash_rate", "fires_seen_mean", "cells_viewed_mean", "episode")
"""Columns compared in turn, highest wins; where the actor alone was measured, the first two
are the team's plus the actor's own (an empty actor column counts 0)."""
RULE = (
    "among trained models (at least one gradient step), highest success rate, then "
    "no-avoidable-crash rate (for a learned pilot's run: the team's plus the actor's own), "
    "fires seen, cells viewed, later episode"
)


def kept_models(run_dir: Path, every: int) -> list[tuple[int, Path]]:
    """(episode, path) of the run's ``models/ep-N.zip`` with N a multiple of ``every``, and the
    last one, in episode order."""
    found = []
    for path in (Path(run_dir) / "models").glob("ep-*.zip"):
        try:
            found.append((int(path.stem[3:]), path))
        except ValueError:
            continue
    found.sort()
    return [(n, p) for i, (n, p) in enumerate(found) if n % every == 0 or i == len(found) - 1]


def trained_models(
    models: list[tuple[int, Path]],
) -> tuple[list[tuple[int, Path]], list[str], bool]:
    """The candidates among ``models`` ((episode, path) pairs), the names of the untrained
    ones left out, and whether any model was trained: a model saved before its first
    gradient step is not a candidate (a file that does not say counts as trained), unless
    no model was trained, when all are."""
    from uavfire.models.files import gradient_updates

    untrained = [(n, p) for n, p in models if gradient_updates(p) == 0]
    if len(untrained) == len(models):
        return models, [], False
    return [m for m in models if m not in untrained], [p.name for _, p in untrained], True


def rank_key(row: dict[str, Any]) -> tuple[float, ...]:
    """The sort key of a validation row under :data:`RANKING` (a missing value ranks lowest)."""

    def number(column: str, missing: float) -> float:
        try:
            value = float(row.get(column))  # type: ignore[arg-type]
        except (TypeError, ValueError):
            return missing
        return value if value == value else missing

    key = []
    for column in RANKING:
        value = number(column, float("-inf"))
        if f"actor_{column}" in ACTOR_METRICS:
            value += number(f"actor_{column}", 0.0)
        key.append(value)
    return tuple(key)


def read_rows(run_dir: Path) -> list[dict[str, Any]]:
    """The rows of ``RUN/validation.csv`` (none if it is missing or not ours)."""
    path = Path(run_dir) / VALIDATION_CSV
    try:
        with open_input(path, "validation table", limit="csv") as handle:
            rows = list(csv.DictReader(io.TextIOWrapper(handle, encoding="utf-8", newline="")))
    except (OSError, ValueError, csv.Error):  # missing, not a regular file, too large, not UTF-8
        return []
    typed = []
    for row in rows:
        if not set(COLUMNS) - set(ACTOR_METRICS) <= set(row):  # files before ACTOR_METRICS lack them
            continue
        try:
            typed.append(
                {
                    **{key: row[key] for key in ("model", "sha256")},
                    **{key: int(row[key]) for key in ("episode", "episodes", "seed")},
                    **{
                        key: float(row[key]) if row.get(key, "") != "" else ""
                        for key in (*METRICS, *ACTOR_METRICS)
                    },
                }
            )
        except ValueError:
            continue  # a damaged row: that model is measured again
    return typed


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open_input(path, "model", limit="model") as handle:  # streamed: a regular file, capped
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _write_rows(run_dir: Path, rows: list[dict[str, Any]]) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, lineterminator="\n", extrasaction="ignore")
    writer.writeheader()
    writer.writerows(sorted(rows, key=lambda row: int(row["episode"])))
    atomic_write_text(Path(run_dir) / VALIDATION_CSV, buffer.getvalue())


def validation_row(
    summary: dict[str, Any], episode: int, path: Path, sha256: str, actor: dict[str, Any] | None = None
) -> dict[str, Any]:
    """A row of ``validation.csv`` from an evaluation summary (``uavfire.evaluation``) and, when
    measured, the summary of the same model's actor alone on the same episodes."""
    row: dict[str, Any] = {
        "episode": episode,
        "model": Path(path).name,
        "sha256": sha256,
        "episodes": summary["episodes"],
        "seed": summary["seed"],
        "success_rate": summary["success_rate"],
        "no_avoidable_crash_rate": summary["no_avoidable_crash_rate"],
    }
    for name in ("fires_seen", "cells_viewed", "distance_to_fire", "episode_length"):
        mean = summary[name]["mean"]
        row[f"{name}_mean"] = "" if mean is None else mean
    for column in ACTOR_METRICS:
        row[column] = "" if actor is None else actor[column.removeprefix("actor_")]
    return row


def select_best(
    run_dir: str | Path,
    config: Any,
    *,
    episodes: int | None = None,
    seed: int | None = None,
    every: int | None = None,
    progress: bool = True,
    log: Callable[[str], None] | None = None,
    workers: int | None = None,
) -> dict[str, Any]:
    """Evaluate the run's kept models (those not yet measured with these settings), write
    ``validation.csv``, ``models/best.zip`` and ``models/best.json``; return the best row.
    ``config`` is the run's ``TrainConfig``; ``episodes``, ``seed`` and ``every`` default to
    its ``validation_*`` fields.  ``workers``: processes the models are measured in, each
    model's evaluations whole in one (the same numbers as one process); None: the cores, at
    most one per ``EPISODES_PER_WORKER`` validation episodes (``uavfire.evaluation``)."""
    from tqdm import tqdm

    from uavfire.errors import UserError
    from uavfire.evaluation import default_workers

    run_dir = Path(run_dir)
    episodes = config.validation_episodes if episodes is None else episodes
    seed = config.validation_seed if seed is None else seed
    every = config.validation_every if every is None else every
    if isinstance(seed, int) and seed > MAX_SEED:
        raise UserError(f"validation seed must be <= {MAX_SEED}, got {seed}")
    for name, value, low in (("episodes", episodes, 1), ("seed", seed, 0), ("every", every, 1)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise UserError(f"validation {name} must be an integer of at least {low}, got {value!r}")
    models = kept_models(run_dir, every)
    if not models:
        raise UserError(f"no kept models (models/ep-N.zip) in {run_dir} to choose from")
    models, untrained, trained = trained_models(models)
    done = {row["model"]: row for row in read_rows(run_dir)}
    rows: list[dict[str, Any]] = []
    todo = []
    alone = bool(getattr(config, "actor_distill", 0.0)) and config.ape2
    for episode, path in models:
        digest = _sha256(path)
        row = done.get(path.name)
        measured = row and (not alone or row.get("actor_success_rate", "") != "")
        if measured and (row["sha256"], row["episodes"], row["seed"]) == (digest, episodes, seed):
            rows.append(row)
        else:
            todo.append((episode, path, digest))
    # with progress on, tqdm's own settings apply (TQDM_DISABLE=1 hides the bar, as a sweep on
    # a Ray Client cluster sets)
    quiet = {} if progress else {"disable": True}
    bar = tqdm(total=len(models), initial=len(rows), unit="model", file=sys.stderr, **quiet)
    bar.set_description("validating")
    selections = (None, "actor") if alone else (None,)
    if workers is None:
        workers = default_workers(len(todo) * len(selections) * episodes)
    task = functools.partial(
        _validate,
        scenario=config.scenario,
        num_drones=config.num_drones,
        max_steps=config.max_steps,
        episodes=episodes,
        seed=seed,
    )
    try:
        for (episode, path, digest), summaries in _measured(todo, selections, task, workers):
            rows.append(validation_row(summaries[0], episode, path, digest, *summaries[1:]))
            _write_rows(run_dir, rows)  # after each model: a kill loses at most the one under way
            bar.update(1)
            bar.set_postfix(best=max(rows, key=rank_key)["model"], refresh=False)
    finally:
        bar.close()
    if not todo:
        _write_rows(run_dir, rows)  # drop rows of models no longer kept or measured otherwise
    best = max(rows, key=rank_key)
    _publish(run_dir, best, episodes=episodes, seed=seed, every=every, untrained=untrained, trained=trained)
    if log is not None:
        left_out = f"; {len(untrained)} untrained left out" if untrained else ""
        never = "; the run never trained: its initialised network" if not trained else ""
        log(
            f"best model: models/{best['model']} (validation success {float(best['success_rate']):.0%} "
            f"over {episodes} episodes from seed {seed}, {len(rows)} models compared{left_out}{never})"
        )
    return best


def _validate(
    model: Path | ModelFile,
    selection: str | None,
    *,
    scenario: int,
    num_drones: int,
    max_steps: int,
    episodes: int,
    seed: int,
) -> dict[str, Any]:
    """The evaluation summary of one kept model (its path, or its file already read) under
    ``selection`` (None: its default)."""
    from uavfire.evaluation import checkpoint_policy, evaluate
    from uavfire.models.files import ModelFile

    path = model.path if isinstance(model, ModelFile) else Path(model)
    factory, overrides = checkpoint_policy(
        model, scenario, num_drones=num_drones, max_steps=max_steps, selection=selection
    )
    summary, _ = evaluate(
        scenario,
        factory,
        episodes=episodes,
        seed=seed,
        num_drones=num_drones,
        overrides=overrides,
        progress=False,
        label=path.name,
    )
    return summary


def _measured(todo: list, selections: tuple, task: Callable, workers: int) -> Iterator[tuple[Any, list]]:
    """(model entry, its summaries in ``selections`` order) for each entry ``(episode, path,
    digest)`` of ``todo``: in this process, in order, each model file read once; or over
    ``workers`` spawned processes (one thread each; each task reads its file), as each model's
    evaluations finish."""
    if workers <= 1 or len(todo) * len(selections) <= 1:
        from uavfire.models.files import ModelFile

        for entry in todo:
            model = ModelFile.read(entry[1])
            yield entry, [task(model, selection) for selection in selections]
        return
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    from uavfire.evaluation import single_thread

    context = multiprocessing.get_context("spawn")  # torch's thread pools do not survive a fork
    with ProcessPoolExecutor(workers, mp_context=context, initializer=single_thread) as pool:
        futures = {
            pool.submit(task, entry[1], selection): (number, index)
            for number, entry in enumerate(todo)
            for index, selection in enumerate(selections)
        }
        results: dict[int, dict[int, Any]] = {}
        pending = set(futures)
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                number, index = futures[future]
                try:
                    results.setdefault(number, {})[index] = future.result()
                except BrokenProcessPool:
                    raise ChildProcessError(
                        "a model-choice worker process died (out of memory, or killed); "
                        "rerun uavfire select with --workers 1"
                    ) from None
                if len(results[number]) == len(selections):
                    yield todo[number], [results[number][i] for i in range(len(selections))]


def _publish(
    run_dir: Path,
    best: dict[str, Any],
    *,
    episodes: int,
    seed: int,
    every: int,
    untrained: list[str],
    trained: bool,
) -> None:
    models = run_dir / "models"
    source = models / best["model"]
    temporary = models / f".{BEST_MODEL}.tmp"
    shutil.copyfile(source, temporary)
    os.replace(temporary, models / BEST_MODEL)
    record = {
        "model": best["model"],
        "episode": int(best["episode"]),
        "validation": {key: best[key] for key in COLUMNS},
        "validation_episodes": episodes,
        "validation_seed": seed,
        "validation_every": every,
        "rule": RULE,
        "trained": trained,
        "untrained_left_out": untrained,
    }
    atomic_write_text(models / BEST_RECORD, json.dumps(record, indent=2) + "\n")


def read_best(run_dir: str | Path) -> dict[str, Any] | None:
    """``models/best.json`` of a run, if it is there and names a model that is there."""
    models = Path(run_dir) / "models"
    try:
        record = read_json(models / BEST_RECORD, "model choice")
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or not (models / BEST_MODEL).is_file():
        return None
    return record
