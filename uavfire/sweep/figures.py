"""A sweep's figures (``uavfire sweep``, ``uavfire figures sweep DIR``), into ``DIR/figures/``
from ``DIR/summary.csv`` and the baselines' JSON:

- ``fig6_sN.png``: the paper's Figure 6 for scenario N: per configuration, grouped bars of
  fires detected (left axis) and tiles (cells) viewed (right axis), IQM over seeds with
  the 95 % bootstrap interval as error bars, and each seed's value as a dot (from
  ``DIR/results.csv``): a configuration run on one seed has no interval, and its dot
  beside the baseline's dots shows whether it differs by more than the seeds do.
- ``fig6_sheet.png``: the same for every scenario of the sweep, a 2 × 3 sheet.
- ``success_sN.png``: success IQM per configuration with its interval and the seeds as
  dots, and each baseline's success (the heuristics, the untrained network) as a
  horizontal line; ``success_sheet.png`` the 2 × 3 sheet.
- ``distance_sN.png``: the same for the mean distance from the fire surface, with the
  reward's optimal distance d* shaded; ``distance_sheet.png`` the 2 × 3 sheet.
- ``tradeoff_sheet.png``: per scenario, each trial's cells viewed against its distance from
  the fire surface (one marker per configuration, the baseline's seeds grey), the
  baselines as labelled open markers and d* as a vertical line: coverage bought with
  distance shows as a move up and to the right.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uavfire.fileio import save_figure

FIRES_COLOUR = "tab:orange"
CELLS_COLOUR = "tab:blue"
SEEDS = dict[str, list[float]]
"""A configuration's per-seed values: metric → one value per seed."""
BASELINE_STYLES = {
    "random": (":", "tab:gray"),
    "lawnmower": ("--", "tab:purple"),
    "orbit": ("-.", "tab:red"),
    "untrained": ((0, (1, 1)), "tab:blue"),  # the recipe before any gradient step
}


def _error(rows: list[dict[str, Any]], metric: str, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(values, 2 × n error bar lengths; 0 where the interval is unknown)."""
    centre = np.array([row[f"{metric}_iqm"] for row in rows], dtype=np.float64) * scale
    low = np.array([row[f"{metric}_ci_low"] for row in rows], dtype=np.float64) * scale
    high = np.array([row[f"{metric}_ci_high"] for row in rows], dtype=np.float64) * scale
    below = np.where(np.isfinite(low), np.maximum(centre - low, 0.0), 0.0)
    above = np.where(np.isfinite(high), np.maximum(high - centre, 0.0), 0.0)
    return np.nan_to_num(centre), np.vstack([below, above])


def _labels(rows: list[dict[str, Any]]) -> list[str]:
    return [row["config"].replace("no_", "−") for row in rows]


def _dots(
    axis,
    x: np.ndarray,
    rows: list[dict[str, Any]],
    seeds: dict[tuple[int, str], SEEDS],
    metric: str,
    scale: float = 1.0,
) -> float:
    """Each seed's value of ``metric`` as a dot over its configuration's bar at ``x``;
    returns the highest (0 with none)."""
    highest = 0.0
    for position, row in zip(x, rows):
        values = np.asarray(seeds.get((row["scenario"], row["config"]), {}).get(metric, ()), dtype=np.float64)
        if values.size:
            spread = np.linspace(-0.08, 0.08, values.size) if values.size > 1 else np.zeros(1)
            axis.scatter(position + spread, values * scale, s=9, color="black", zorder=3, linewidths=0)
            highest = max(highest, float(np.max(values)) * scale)
    return highest


def draw_fig6(
    axis, rows: list[dict[str, Any]], scenario: int, seeds: dict[tuple[int, str], SEEDS] | None = None
) -> None:
    """Grouped bars of fires seen and cells viewed per configuration on ``axis`` (+ a twin),
    with the seeds of ``seeds`` (:func:`uavfire.sweep.results.read_seed_values`) as dots."""
    if not rows:
        _empty(axis, f"scenario {scenario}")
        return
    x = np.arange(len(rows))
    width = 0.38
    fires, fires_err = _error(rows, "fires_seen_mean")
    cells, cells_err = _error(rows, "cells_viewed_mean")
    twin = axis.twinx()
    axis.bar(
        x - width / 2, fires, width, yerr=fires_err, capsize=2, color=FIRES_COLOUR, label="fires detected"
    )
    twin.bar(x + width / 2, cells, width, yerr=cells_err, capsize=2, color=CELLS_COLOUR, label="tiles viewed")
    fires_dot = _dots(axis, x - width / 2, rows, seeds or {}, "fires_seen_mean")
    cells_dot = _dots(twin, x + width / 2, rows, seeds or {}, "cells_viewed_mean")
    axis.set_ylabel("fires detected", color=FIRES_COLOUR)
    twin.set_ylabel("tiles viewed", color=CELLS_COLOUR)
    axis.set_ylim(0, _top(fires, fires_err, fires_dot))  # headroom for the legend
    twin.set_ylim(0, _top(cells, cells_err, cells_dot))
    axis.set_xticks(x, _labels(rows), rotation=45, ha="right", fontsize=8)
    counts = sorted({row["seeds"] for row in rows})
    axis.set_title(f"scenario {scenario} (IQM over {'/'.join(map(str, counts))} seeds, 95 % CI; dots: seeds)")
    handles = axis.get_legend_handles_labels()[0] + twin.get_legend_handles_labels()[0]
    axis.legend(handles, ["fires detected", "tiles viewed"], fontsize=7, loc="upper right", ncol=2)


def _top(values: np.ndarray, error: np.ndarray, dot: float = 0.0) -> float:
    return 1.25 * max(float(np.max(values + error[1])), dot, 1e-9)


def _empty(axis, title: str) -> None:
    axis.set_title(title)
    axis.set_xticks([])
    axis.set_yticks([])
    axis.text(0.5, 0.5, "no trials", ha="center", va="center", transform=axis.transAxes)


@dataclass(frozen=True)
class MetricPlot:
    """What :func:`draw_metric` draws: a ``summary.csv`` metric per configuration, and each
    baseline's value of it (``baseline_value`` of its evaluation summary; None: not drawn)."""

    metric: str
    title: str
    ylabel: str
    baseline_value: Callable[[dict], float | None]
    scale: float = 1.0
    unit: str = ""
    digits: int = 2
    colour: str = "tab:green"
    ylim: tuple[float, float] | None = None
    shade_optimal: bool = False
    """Shade 0..d* (the reward's optimal distance to the fire surface)."""


SUCCESS = MetricPlot(
    metric="success_rate",
    title="success\n(IQM over seeds, 95 % CI; dots: seeds)",
    ylabel="success (%)",
    baseline_value=lambda summary: float(summary["success_rate"]),
    scale=100.0,
    unit=" %",
    digits=1,
    ylim=(-2.0, 105.0),
)
DISTANCE = MetricPlot(
    metric="distance_to_fire_mean",
    title="distance to the fire surface\n(IQM over seeds, 95 % CI)",
    ylabel="mean distance to fire (m)",
    baseline_value=lambda summary: summary["distance_to_fire"]["mean"],
    unit=" m",
    colour="tab:olive",
    shade_optimal=True,
)
"""Where the untrained network already succeeds, the distance is what training moves."""


def draw_metric(
    axis,
    rows: list[dict[str, Any]],
    scenario: int,
    baselines: dict[str, dict],
    seeds: dict[tuple[int, str], SEEDS] | None = None,
    *,
    plot: MetricPlot = SUCCESS,
) -> None:
    """``plot``'s metric: its IQM per configuration with its interval as bars, the seeds as
    dots, and each baseline (the heuristics, the untrained network) as a horizontal line."""
    if not rows and not baselines:
        _empty(axis, f"scenario {scenario}: {plot.title.splitlines()[0]}")
        return
    axis.set_title(f"scenario {scenario}: {plot.title}", fontsize=10)
    axis.set_ylabel(plot.ylabel)
    if rows:
        x = np.arange(len(rows))
        centre, error = _error(rows, plot.metric, plot.scale)
        axis.bar(x, centre, 0.6, yerr=error, capsize=3, color=plot.colour, label="trained")
        _dots(axis, x, rows, seeds or {}, plot.metric, plot.scale)
        axis.set_xticks(x, _labels(rows), rotation=45, ha="right", fontsize=8)
    else:
        axis.set_xticks([])
    for name, summary in sorted(baselines.items()):
        value = plot.baseline_value(summary)
        if value is None:
            continue
        style, colour = BASELINE_STYLES.get(name, ("-", "black"))
        label = f"{name} {plot.scale * value:.{plot.digits}f}{plot.unit}"
        axis.axhline(plot.scale * value, color=colour, ls=style, lw=1.5, label=label)
    if plot.shade_optimal:
        from uavfire.reward import RewardConfig

        optimal = RewardConfig().optimal_distance
        axis.axhspan(0.0, optimal, color="0.9", zorder=0, label=f"d* = {optimal:g} m")
        axis.set_ylim(0.0, max(axis.get_ylim()[1], 2.0 * optimal))
    if plot.ylim is not None:
        axis.set_ylim(*plot.ylim)
    axis.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))


TRADEOFF = ("distance_to_fire_mean", "cells_viewed_mean")
"""The trade-off plot's x and y: a trial's mean distance to the fire and cells viewed."""
MARKERS = "sD^v<>phP*"
"""One marker per ablated configuration, in ``CONFIGS`` order (the baseline's seeds: grey dots)."""


def draw_tradeoff(
    axis,
    rows: list[dict[str, Any]],
    scenario: int,
    baselines: dict[str, dict],
    pairs: dict[tuple[int, str], SEEDS],
) -> None:
    """Cells viewed against distance to the fire surface: each trial of ``rows``'
    configurations a marker (``pairs``: :func:`uavfire.sweep.results.read_seed_values`
    with ``paired=True``), each baseline an open marker with its name."""
    import matplotlib.pyplot as plt

    from uavfire.sweep.spec import BASELINE_CONFIG, CONFIGS

    x_metric, y_metric = TRADEOFF
    axis.set_title(f"scenario {scenario}: coverage against distance (one point a trial)", fontsize=10)
    axis.set_xlabel("mean distance to fire surface (m)")
    axis.set_ylabel("cells viewed")
    colours = plt.get_cmap("tab10").colors
    drawn = False
    for row in rows:
        values = pairs.get((row["scenario"], row["config"]), {})
        x, y = values.get(x_metric, []), values.get(y_metric, [])
        if not x:
            continue
        colour, marker = "0.45", "o"
        if row["config"] != BASELINE_CONFIG:  # the same look on every scenario
            index = CONFIGS.index(row["config"]) - 1 if row["config"] in CONFIGS else 0
            colour, marker = colours[index % len(colours)], MARKERS[index % len(MARKERS)]
        label = f"{_labels([row])[0]} ({len(x)})"
        axis.scatter(x, y, s=28, color=colour, marker=marker, label=label, zorder=3, linewidths=0)
        drawn = True
    for name, summary in sorted(baselines.items()):
        distance = summary["distance_to_fire"]["mean"]
        if distance is None or not np.isfinite(distance):
            continue
        _, colour = BASELINE_STYLES.get(name, ("-", "black"))
        cells = summary["cells_viewed"]["mean"]
        axis.scatter([distance], [cells], s=40, facecolors="none", edgecolors=colour, zorder=2)
        axis.annotate(
            name, (distance, cells), xytext=(4, 3), textcoords="offset points", fontsize=7, color=colour
        )
        drawn = True
    if not drawn:
        _empty(axis, f"scenario {scenario}")
        return
    from uavfire.reward import RewardConfig

    optimal = RewardConfig().optimal_distance
    axis.axvline(optimal, color="0.6", lw=1.0, ls="--", label=f"d* = {optimal:g} m", zorder=1)
    axis.margins(0.08)  # room for the baselines' names
    axis.set_xlim(left=0.0)
    axis.set_ylim(bottom=0.0)
    axis.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))


def make_sweep_figures(out: str | Path) -> list[Path]:
    """Draw every figure of the sweep in ``out``; returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from uavfire.sweep.results import read_baselines, read_seed_values, read_summary

    out = Path(out)
    summary = read_summary(out)
    baselines = read_baselines(out)
    seeds = read_seed_values(
        out, ("success_rate", "fires_seen_mean", "cells_viewed_mean", "distance_to_fire_mean")
    )
    folder = out / "figures"
    folder.mkdir(exist_ok=True)
    scenarios = sorted({row["scenario"] for row in summary} | set(baselines))
    by_scenario = {s: [row for row in summary if row["scenario"] == s] for s in scenarios}
    pairs = read_seed_values(out, TRADEOFF, paired=True)
    draws: dict[str, Callable] = {
        "fig6": lambda axis, s, rows: draw_fig6(axis, rows, s, seeds),
        "success": lambda axis, s, rows: draw_metric(
            axis, rows, s, baselines.get(s, {}), seeds, plot=SUCCESS
        ),
        "distance": lambda axis, s, rows: draw_metric(
            axis, rows, s, baselines.get(s, {}), seeds, plot=DISTANCE
        ),
        "tradeoff": lambda axis, s, rows: draw_tradeoff(axis, rows, s, baselines.get(s, {}), pairs),
    }
    # The per-scenario figures, inches per configuration (Figure 6 needs trials to draw).
    widths = {"fig6": 0.55, "success": 0.45, "distance": 0.45}
    written = []
    for scenario in scenarios:
        rows = by_scenario[scenario]
        for name, inches in widths.items():
            if name == "fig6" and not rows:
                continue
            figure, axis = plt.subplots(figsize=(max(5.0, inches * len(rows) + 3.0), 4.0))
            draws[name](axis, scenario, rows)
            written.append(save_figure(figure, folder / f"{name}_s{scenario}.png"))
    if scenarios:
        for name, draw in draws.items():
            figure, axes = plt.subplots(2, 3, figsize=(18, 9))
            for index, axis in enumerate(axes.ravel()):
                draw(axis, index + 1, by_scenario.get(index + 1, []))
            written.append(save_figure(figure, folder / f"{name}_sheet.png"))
    return written
