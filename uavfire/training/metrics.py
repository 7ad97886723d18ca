"""``metrics.csv``, one row per training episode: its columns, the row of an episode,
the last rows of a file (a resumed run's progress bar) and cutting a file back to an episode.
"""

from __future__ import annotations

import csv
import io
from collections import deque
from pathlib import Path
from typing import Any

from uavfire.agents.ape2 import FAMILIES
from uavfire.fileio import atomic_write_text, open_input
from uavfire.reward import TERMS

SHARE_COLUMNS = tuple(f"share_{name}" for name in FAMILIES)
"""Share of the episode's executed drone actions by APE2 candidate family (empty during the
random warm-up and for plain TD3)."""

METRIC_COLUMNS = (
    "episode",
    "reward",
    "length",
    "success",
    "crash",
    "curriculum_level",
    "distance_to_fire",
    "distance_to_fire_std",
    "fires_seen",
    "tiles_viewed",
    *(f"reward_{name}" for name in TERMS),
    "actor_loss",
    "critic_loss",
    *SHARE_COLUMNS,
    "actor_flown",
    "timesteps",
    "wall_time_s",
)
ADDED_COLUMNS = (*SHARE_COLUMNS, "actor_flown")
"""Columns a ``metrics.csv`` written before them lacks (a resumed run writes them empty)."""


def metrics_row(
    episode: int,
    summary: Any,
    losses: dict[str, float],
    timesteps: int,
    wall: float,
    shares: dict[str, float] | None = None,
    actor_flown: bool | None = None,
) -> dict:
    """The ``metrics.csv`` row of one finished episode (an ``EpisodeSummary``); ``shares``:
    ``uavfire.agents.ape2.family_shares`` of its executed actions; ``actor_flown``: whether the
    actor flew it alone (None: not an APE2 run; empty too where ``shares`` is, in the warm-up)."""
    row = {
        "episode": episode,
        "reward": summary.reward,
        "length": summary.length,
        "success": int(summary.success),
        "crash": summary.crash or "",
        "curriculum_level": summary.curriculum_level,
        "distance_to_fire": summary.distance_mean,
        "distance_to_fire_std": summary.distance_std,
        "fires_seen": summary.fires_seen,
        "tiles_viewed": summary.tiles_viewed,
        "actor_loss": losses["actor_loss"],
        "critic_loss": losses["critic_loss"],
        "timesteps": timesteps,
        "wall_time_s": round(wall, 2),
    }
    for name in TERMS:
        row[f"reward_{name}"] = summary.reward_terms.get(name, 0.0)
    for name in SHARE_COLUMNS:
        row[name] = "" if shares is None else round(shares[name], 6)
    row["actor_flown"] = "" if actor_flown is None or shares is None else int(actor_flown)
    return row


def _open_csv(path: Path) -> io.TextIOWrapper:
    """A run's ``metrics.csv`` for reading: a regular file, capped (``uavfire.fileio``)."""
    return io.TextIOWrapper(
        open_input(path, "metrics", limit="csv"), encoding="utf-8", errors="replace", newline=""
    )


def recent_rows(path: Path, count: int) -> list[dict[str, str]]:
    """The last ``count`` rows of a ``metrics.csv`` (none when it does not exist)."""
    if not path.exists():
        return []
    with _open_csv(path) as handle:
        return list(deque(csv.DictReader(handle), maxlen=count))


def _whole(row: dict) -> bool:
    """A row with every column and an integer episode (not one torn by a kill mid-write);
    a file written before :data:`ADDED_COLUMNS` may lack those in every row."""
    if None in row or any(row.get(name) is None for name in METRIC_COLUMNS if name not in ADDED_COLUMNS):
        return False
    try:
        int(row["episode"])
        float(row["wall_time_s"])
    except ValueError:
        return False
    return True


def truncate_metrics(path: Path, episode: int) -> int:
    """Keep the header and the whole rows of episodes < ``episode`` (written atomically);
    returns how many torn rows were dropped."""
    rows: list[dict[str, str]] = []
    torn = 0
    if path.exists():
        with _open_csv(path) as handle:
            for row in csv.DictReader(handle):
                if not _whole(row):
                    torn += 1
                elif int(row["episode"]) < episode:
                    rows.append(row)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=METRIC_COLUMNS, restval="")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(path, buffer.getvalue())
    return torn
