"""Evaluation: a team policy (a baseline or a trained one) over many deterministic episodes,
summarised (rates, crash causes, mean and sd of each statistic) and written as JSON / CSV.
``uavfire eval`` (``uavfire.cli.eval``) is its command line.

Every episode runs at the last curriculum level (5, ``LAST_CURRICULUM_LEVEL``); episode ``k``
is reset with seed ``S + k`` (``seed=S``), and the random baseline draws from a generator seeded with
``S``, so the same arguments give the same numbers.

An episode succeeds when it reaches the step limit without a crash and the team saw a
fire (``uavfire.task.episode_success``).  ``no_avoidable_crash_rate``
is the share of episodes that end without a "fire" or "boundary" crash (random crashes
and truncations count as no avoidable crash).

The team metrics (:func:`team_metrics`, from each step's state): ``nearest_distance_to_fire``,
the smallest horizontal surface distance from any drone to any fire the team knows, averaged
over the steps after its first sighting; ``watched_fraction``, the share of those steps with
that distance ≤ d* + :data:`WATCH_TOLERANCE` (d*: the reward's ``optimal_distance``); and
``coverage_curve``, the cells viewed after each :data:`COVERAGE_EVERY` steps.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from uavfire.fileio import atomic_write_text
from uavfire.observation import LAST_CURRICULUM_LEVEL

if TYPE_CHECKING:
    from uavfire.models.files import ModelFile

CRASH_CAUSES = ("fire", "boundary", "random", "none")
ROW_FIELDS = (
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
)
STATISTICS = {  # summary key → row column
    "fires_seen": "fires_seen",
    "cells_visited": "cells_visited",
    "cells_viewed": "cells_viewed",
    "distance_to_fire": "distance_to_fire",
    "episode_length": "length",
    "nearest_distance_to_fire": "nearest_distance_to_fire",
    "watched_fraction": "watched_fraction",
}
TEAM_STATISTICS = ("nearest_distance_to_fire", "watched_fraction")
"""The statistics of :func:`team_metrics`: summaries written before them lack them."""
FRONT_STATISTICS = ("front_seen_share", "front_distance", "spots", "spots_found", "spot_find_steps")
"""Summarised where the rows have them: a fire front's (``uavfire.front.FrontWatch``)."""
WATCH_TOLERANCE = 0.5
"""m beyond d* within which the nearest drone still counts as watching the fire."""
COVERAGE_EVERY = 50
"""Steps between the points of ``coverage_curve``."""


def team_metrics(
    known_distances: Any, cells_viewed: Any, optimal_distance: float, *, every: int = COVERAGE_EVERY
) -> dict[str, Any]:
    """One episode's team metrics from its per-step arrays: ``known_distances`` (T, N), each
    drone's horizontal surface distance to the nearest fire the team knows after each step
    (``inf`` while it knows none; known fires stay known and lit, so the finite steps are
    those after the first sighting), and ``cells_viewed`` (T,), the team's cells viewed after
    each step.  Returns ``nearest_distance_to_fire`` (mean over those steps of the nearest
    drone's distance; None without a sighting), ``watched_fraction`` (share of those steps
    with it ≤ ``optimal_distance`` + :data:`WATCH_TOLERANCE`; None without one) and
    ``coverage_curve`` (cells viewed after steps ``every``, 2·``every``, … reached)."""
    import numpy as np

    distances = np.asarray(known_distances, dtype=np.float64)
    nearest = distances.min(axis=1, initial=np.inf) if distances.ndim == 2 else distances
    nearest = nearest[np.isfinite(nearest)]
    viewed = np.asarray(cells_viewed)
    watched = nearest <= optimal_distance + WATCH_TOLERANCE
    return {
        "nearest_distance_to_fire": float(nearest.mean()) if len(nearest) else None,
        "watched_fraction": float(watched.mean()) if len(nearest) else None,
        "coverage_curve": [int(v) for v in viewed[every - 1 :: every]],
    }


def checkpoint_policy(
    path: str | Path | ModelFile,
    scenario: int,
    *,
    num_drones: int = 2,
    max_steps: int | None = None,
    trust_pickle: bool = False,
    selection: str | None = None,
) -> tuple[Callable, dict[str, Any]]:
    """What ``uavfire eval --checkpoint PATH`` evaluates: a policy factory for :func:`evaluate`
    (the model's deterministic team policy, ``uavfire.models.files.load_team_policy``
    with its ``selection``, at the last curriculum level) and the env overrides of the env it
    was trained in (its ``env_overrides``; ``max_steps`` when given).  ``path`` may also be
    the file's ``uavfire.models.files.ModelFile``, already read."""
    from uavfire.models.files import ModelFile, load_team_policy

    model = path if isinstance(path, ModelFile) else ModelFile.read(path)
    overrides = model.env_overrides
    if max_steps is not None:
        overrides["max_steps"] = max_steps
    team = load_team_policy(
        model,
        scenario,
        num_drones=num_drones,
        env_overrides={"curriculum_level": LAST_CURRICULUM_LEVEL, **overrides},
        trust_pickle=trust_pickle,
        selection=selection,
    )
    return _always(team), overrides


def rllib_policy(
    path: str | Path, scenario: int, *, max_steps: int | None = None
) -> tuple[Callable, dict[str, Any]]:
    """:func:`checkpoint_policy` of an RLlib PPO policy file (``uavfire ppo``'s
    ``models/policy.pt``, ``uavfire.models.rllib``): its deterministic team policy and the env
    overrides of the env it was trained in."""
    from uavfire.models.files import config_env_overrides
    from uavfire.models.rllib import load_policy

    team, policy_file = load_policy(path, scenario)
    overrides = config_env_overrides(policy_file.recipe)
    if max_steps is not None:
        overrides["max_steps"] = max_steps
    return _always(team), overrides


def baseline_source(name: str, overrides: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """A baseline as :func:`evaluate_in_workers`'s ``build`` gives it: (its name, the env
    overrides)."""
    return name, dict(overrides)


def _always(team: Callable) -> Callable:
    """A policy factory for :func:`evaluate` that gives ``team`` whatever the env and seed."""

    def factory(env, seed: int) -> Callable:
        return team

    return factory


def untrained_policy(
    config: Any, *, max_steps: int | None = None, selection: str | None = None
) -> tuple[Callable, dict[str, Any]]:
    """:func:`checkpoint_policy` of the network ``config`` (a ``TrainConfig``) starts from,
    before any gradient step: what is not learned (APE2's search and heuristic candidates,
    the controller, the geofence) flying with a critic that has learned nothing.  Returns
    the policy factory and the env overrides of the env it trains in."""
    from uavfire.agents.policy import team_policy
    from uavfire.models.files import build_model, config_env_overrides, network_env

    model = build_model(config, network_env(config), buffer_size=1)
    overrides = config_env_overrides(config)
    if max_steps is not None:
        overrides["max_steps"] = max_steps
    team = team_policy(
        model,
        config.scenario,
        num_drones=config.num_drones,
        env_overrides={"curriculum_level": LAST_CURRICULUM_LEVEL, **overrides},
        selection=selection,
    )
    return _always(team), overrides


def untrained_label(config: Any) -> str:
    """How a summary names the untrained network of ``config`` (a ``TrainConfig``)."""
    return f"untrained (seed {config.seed})"


def evaluate(
    scenario: int,
    policy: str | Callable,
    *,
    episodes: int = 500,
    seed: int = 0,
    num_drones: int = 2,
    overrides: dict[str, Any] | None = None,
    progress: bool = True,
    label: str | None = None,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Run ``episodes`` episodes of ``policy`` in ``scenario``; return (summary, rows).

    ``policy`` is a baseline name (``uavfire.baselines.BASELINES``) or a factory
    ``(env, seed) -> team policy`` (observations (N, D) → actions (N, 3)), called once
    with the env and ``seed``.  A policy with a ``reset()`` method is reset at each episode start.
    ``overrides`` go to ``FireTeamEnv`` on top of the last curriculum level.  ``label``
    names the policy in the summary (default: the baseline name)."""
    from uavfire.scenarios import get_scenario

    get_scenario(scenario)
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an int of at least 1, got {episodes!r}")
    if label is None:
        label = policy if isinstance(policy, str) else getattr(policy, "__name__", "policy")
    env, team = _env_and_team(scenario, policy, overrides, num_drones, seed)
    try:
        rows, counts, selection = _run_block(env, team, range(episodes), seed, progress)
    finally:
        env.close()
    return _summary(rows, scenario, label, seed, counts, selection), rows


def _env_and_team(
    scenario: int, policy: str | Callable, overrides: dict[str, Any] | None, num_drones: int, seed: int
) -> tuple[Any, Callable]:
    """The evaluation env (last curriculum level, ``overrides`` on top) and the team policy of
    ``policy`` (a baseline name or a factory) in it."""
    from uavfire.env import FireTeamEnv

    env_overrides = {"curriculum_level": LAST_CURRICULUM_LEVEL, **(overrides or {})}
    env = FireTeamEnv(scenario, num_drones=num_drones, seed=seed, **env_overrides)
    if isinstance(policy, str):
        from uavfire.baselines import make_baseline

        return env, make_baseline(policy, env, seed=seed)
    return env, policy(env, seed)


def _run_block(
    env, team: Callable, episodes: range, seed: int, progress: bool
) -> tuple[list[dict[str, Any]], Any, str | None]:
    """The rows of ``episodes``, the candidate-family counts of their executed actions (None
    unless a trained model acts by APE2 selection) and the trained model's selection (None
    for a baseline)."""
    from uavfire.agents.policy import TeamPolicy

    trained = isinstance(team, TeamPolicy)
    before = team.family_counts() if trained else None
    rows = _run_episodes(env, team, episodes, seed, progress)
    counts = None if before is None else team.family_counts() - before
    return rows, counts, team.selection if trained else None


def _summary(
    rows: list[dict[str, Any]], scenario: int, label: str, seed: int, counts: Any, selection: str | None
) -> dict[str, Any]:
    """:func:`summarize`, with a trained model's ``selection`` and, under APE2 selection, its
    ``candidate_shares``."""
    summary = summarize(rows, scenario=scenario, policy=label, seed=seed)
    if selection is not None:
        summary["selection"] = selection
        if counts is not None:
            from uavfire.agents.ape2 import family_shares

            summary["candidate_shares"] = family_shares(counts)
    return summary


def default_workers(episodes: int) -> int:
    """``uavfire eval``'s default worker count: the cores this process may use, at most one
    per :data:`EPISODES_PER_WORKER` episodes."""
    import os

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(cores, episodes // EPISODES_PER_WORKER))


EPISODES_PER_WORKER = 20
"""Fewest episodes worth a worker process of their own (a worker loads the policy anew)."""
SERIAL_BASELINES = frozenset({"random"})
"""Baselines whose draws run on across episodes (one generator seeded once): they run in
one process, so that their numbers do not depend on the worker count."""

MAX_WORKERS = 64
"""The most worker processes ``--workers`` may ask for."""


def evaluate_in_workers(
    scenario: int,
    build: Callable[[], tuple[str | Callable, dict[str, Any]]],
    *,
    workers: int,
    episodes: int = 500,
    seed: int = 0,
    num_drones: int = 2,
    progress: bool = True,
    label: str | None = None,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """:func:`evaluate` of the policy ``build()`` gives (a baseline name or a policy factory,
    and the env overrides), its episodes split over ``workers`` processes, this one and
    ``workers − 1`` started for it: each builds the policy once and runs blocks of contiguous
    episodes, handed out as it finishes the last, with the same per-episode seeds, so the
    summary and rows are those of ``workers=1`` (which runs here alone).  This process starts
    on its blocks at once, while the others are still starting up.
    ``build`` must pickle (a module-level function, or a ``functools.partial`` of one)."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an int of at least 1, got {workers!r}")
    policy, overrides = build()
    if workers == 1 or episodes < 2 or (isinstance(policy, str) and policy in SERIAL_BASELINES):
        return evaluate(
            scenario,
            policy,
            episodes=episodes,
            seed=seed,
            num_drones=num_drones,
            overrides=overrides,
            progress=progress,
            label=label,
        )
    import multiprocessing
    import threading
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    from tqdm import tqdm

    if label is None:
        label = policy if isinstance(policy, str) else getattr(policy, "__name__", "policy")
    workers = min(workers, episodes)
    block = max(1, min(EPISODES_PER_WORKER // 2, -(-episodes // (BLOCKS_PER_WORKER * workers))))
    starts = list(range(0, episodes, block))
    blocks = iter(starts)
    lock = threading.Lock()
    results: dict[int, tuple] = {}
    failures: list[BaseException] = []
    bar = tqdm(total=episodes, unit="ep", file=sys.stderr, disable=not progress, dynamic_ncols=True)

    def take() -> int | None:
        with lock:
            return None if failures else next(blocks, None)

    context = multiprocessing.get_context("spawn")  # torch's thread pools do not survive a fork
    try:
        with ProcessPoolExecutor(
            workers - 1,
            mp_context=context,
            initializer=_start_worker,
            initargs=(scenario, build, num_drones, seed),
        ) as pool:

            def submit() -> None:
                start = take()
                if start is not None:
                    future = pool.submit(_worker_block, start, min(start + block, episodes))
                    future.add_done_callback(lambda done, start=start: collect(start, done))

            def collect(start: int, future: Any) -> None:
                try:
                    results[start] = future.result()
                except BaseException as error:  # noqa: BLE001 - raised below, in this thread
                    with lock:
                        failures.append(error)
                    return
                bar.update(len(results[start][0]))
                submit()  # this worker's next block

            for _ in range(workers - 1):  # a worker gets its first block once it is up
                pool.submit(_ready).add_done_callback(lambda _: submit())
            # this process is the last worker: it runs blocks while the others start up
            with _one_torch_thread():
                env, team = _env_and_team(scenario, policy, overrides, num_drones, seed)
                while (start := take()) is not None:
                    results[start] = _run_block(
                        env, team, range(start, min(start + block, episodes)), seed, False
                    )
                    bar.update(len(results[start][0]))
    finally:
        bar.close()
    if failures:
        if isinstance(failures[0], BrokenProcessPool):
            raise ChildProcessError(
                "an evaluation worker process died (out of memory, or killed); "
                "rerun with fewer --workers, or --workers 1"
            ) from None
        raise failures[0]
    rows: list[dict[str, Any]] = []
    counts = None
    for start in starts:  # episode order, whichever process ran each block
        block_rows, block_counts, selection = results[start]
        rows.extend(block_rows)
        if block_counts is not None:
            counts = block_counts if counts is None else counts + block_counts
    return _summary(rows, scenario, label, seed, counts, selection), rows


BLOCKS_PER_WORKER = 4
"""Blocks of episodes per worker (at most ``EPISODES_PER_WORKER // 2`` episodes each): small
enough that this process, which starts at once, takes the blocks the others are not yet up
for, and that the last blocks end close together."""


@contextlib.contextmanager
def _one_torch_thread() -> Iterator[None]:
    """One torch thread in this process while it runs beside the workers (each runs one);
    nothing to do where torch is not loaded (a baseline)."""
    th = sys.modules.get("torch")
    if th is None:
        yield
        return
    previous = th.get_num_threads()
    th.set_num_threads(1)
    try:
        yield
    finally:
        th.set_num_threads(previous)


_WORKER: dict[str, Any] = {}
"""A worker process's env and team policy (:func:`_start_worker`)."""


def single_thread() -> None:
    """A worker process's start: one torch thread.  torch's default (a thread a core) in every
    worker oversubscribes the cores, and its spinning threads made 2 workers 3 × slower than
    one process."""
    import torch as th

    th.set_num_threads(1)


def _start_worker(scenario: int, build: Callable, num_drones: int, seed: int) -> None:
    single_thread()
    policy, overrides = build()
    env, team = _env_and_team(scenario, policy, overrides, num_drones, seed)
    _WORKER.update(env=env, team=team, seed=seed)


def _ready() -> None:
    """A worker's first task: it returns once the worker has started and built its policy."""


def _worker_block(start: int, stop: int) -> tuple[list[dict[str, Any]], Any, str | None]:
    """:func:`_run_block` of episodes ``start``..``stop`` − 1 in this worker."""
    return _run_block(_WORKER["env"], _WORKER["team"], range(start, stop), _WORKER["seed"], False)


def _run_episodes(env, team: Callable, episodes: range, seed: int, progress: bool) -> list[dict[str, Any]]:
    import numpy as np
    from tqdm import tqdm

    from uavfire.task import episode_success

    rows: list[dict[str, Any]] = []
    successes = 0
    bar = tqdm(total=len(episodes), unit="ep", file=sys.stderr, disable=not progress, dynamic_ncols=True)
    try:
        for done, episode in enumerate(episodes):
            episode_seed = seed + episode
            obs, infos = env.reset(seed=episode_seed)
            if callable(getattr(team, "reset", None)):
                team.reset()
            reward = 0.0
            distances: list[float] = []
            known: list[np.ndarray] = []
            viewed: list[int] = []
            length = 0
            truncated = False
            while True:
                actions = np.asarray(team(obs), dtype=np.float64).reshape(env.num_drones, 3)
                obs, rewards, terminated, truncated, infos = env.step(actions)
                length += 1
                reward += float(np.sum(rewards))
                distances.extend(info["distance_to_fire"] for info in infos)
                known.append(env.known_fire_distances())
                viewed.append(infos[0]["tiles_viewed"])
                if terminated or truncated:
                    break
            first = infos[0]
            crash = first["crash"]
            finite = [d for d in distances if math.isfinite(d)]
            success = episode_success(truncated, crash, first["fires_seen"])
            successes += success
            rows.append(
                {
                    "episode": episode,
                    "seed": episode_seed,
                    "length": length,
                    "success": success,
                    "crash": crash or "",
                    "fires_seen": int(first["fires_seen"]),
                    "cells_visited": int(first["cells_visited"]),
                    "cells_viewed": int(first["tiles_viewed"]),
                    "distance_to_fire": float(np.mean(finite)) if finite else float("nan"),
                    "reward": reward,
                    **team_metrics(known, viewed, env.reward_config.optimal_distance),
                    **env.front_metrics(),  # spread="front": uavfire.front.FrontWatch's keys
                }
            )
            bar.set_postfix(success=f"{successes / (done + 1):.2f}", refresh=False)
            bar.update(1)
    finally:
        bar.close()
    return rows


def summarize(rows: list[dict[str, Any]], *, scenario: int, policy: str, seed: int) -> dict[str, Any]:
    """The summary of per-episode ``rows``: rates, crash counts, and the mean and
    population sd of each statistic over the episodes where it is finite (None if none)."""
    import numpy as np

    count = len(rows)
    causes = {cause: 0 for cause in CRASH_CAUSES}
    for row in rows:
        causes[row["crash"] or "none"] += 1
    summary: dict[str, Any] = {
        "scenario": scenario,
        "policy": policy,
        "episodes": count,
        "seed": seed,
        "success_rate": sum(row["success"] for row in rows) / count,
        "no_avoidable_crash_rate": sum(row["crash"] not in ("fire", "boundary") for row in rows) / count,
        "crash_causes": causes,
    }
    front = {key: key for key in FRONT_STATISTICS if rows and key in rows[0]}
    for key, column in {**STATISTICS, **front}.items():
        values = np.array([row.get(column, math.nan) for row in rows], dtype=np.float64)
        values = values[np.isfinite(values)]
        if len(values):
            summary[key] = {"mean": float(values.mean()), "sd": float(values.std())}
        else:
            summary[key] = {"mean": None, "sd": None}
    summary["coverage_curve"] = coverage_summary(rows)
    return summary


def coverage_summary(rows: list[dict[str, Any]], every: int = COVERAGE_EVERY) -> dict[str, float]:
    """Step → mean cells viewed after it (JSON keys: the step as text), up to the longest
    episode's last point; an episode that ended before a point counts its final cells viewed
    there (its team views no more).  Rows without a ``coverage_curve`` are left out."""
    curves = [(row["coverage_curve"], row["cells_viewed"]) for row in rows if "coverage_curve" in row]
    points = max((len(curve) for curve, _ in curves), default=0)
    return {
        str(every * (k + 1)): sum(curve[k] if k < len(curve) else final for curve, final in curves)
        / len(curves)
        for k in range(points)
    }


def format_table(summary: dict[str, Any]) -> str:
    """A few lines for a person: rates, crash causes, then mean ± sd of each statistic."""
    lines = [
        f"scenario {summary['scenario']}  policy {summary['policy']}  "
        f"episodes {summary['episodes']}  seed {summary['seed']}",
        f"  {'success rate':<24} {summary['success_rate']:.3f}",
        f"  {'no avoidable crash rate':<24} {summary['no_avoidable_crash_rate']:.3f}",
        "  {:<24} {}".format(
            "crash causes", "  ".join(f"{cause} {n}" for cause, n in summary["crash_causes"].items())
        ),
    ]
    for key in [key for key in (*STATISTICS, *FRONT_STATISTICS) if key in summary]:
        stat = summary[key]
        if stat["mean"] is None:
            value = "n/a"
        else:
            value = f"{stat['mean']:.2f} ± {stat['sd']:.2f}"
        lines.append(f"  {key.replace('_', ' '):<24} {value}")
    if summary.get("coverage_curve"):
        curve = "  ".join(f"{step}: {value:.0f}" for step, value in summary["coverage_curve"].items())
        lines.append(f"  {'cells viewed by step':<24} {curve}")
    if "selection" in summary:
        lines.append(f"  {'selection':<24} {summary['selection']}")
    if summary.get("candidate_shares"):
        shares = summary["candidate_shares"]
        shares = "  ".join(f"{name.removeprefix('share_')} {value:.3f}" for name, value in shares.items())
        lines.append(f"  {'executed candidates':<24} {shares}")
    return "\n".join(lines)


def write_json(path: Path, summary: dict[str, Any]) -> None:
    atomic_write_text(path, json.dumps(summary, indent=2) + "\n")


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    buffer = io.StringIO()
    extra = tuple(key for key in (rows[0] if rows else ()) if key not in ROW_FIELDS)  # a front's
    writer = csv.DictWriter(buffer, fieldnames=ROW_FIELDS + extra, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        curve = row.get("coverage_curve")
        writer.writerow(row if curve is None else {**row, "coverage_curve": " ".join(map(str, curve))})
    atomic_write_text(path, buffer.getvalue())
