"""The paper's Figures 2–5 from a run folder, into ``<run>/figures/``.

- ``fig2_losses.png``: actor and critic loss per episode, log scale.  TD3's actor loss is
  −Q(s, π(s)), which changes sign; its magnitude is plotted.
- ``fig3_training.png``: (a) episode length with a 20-episode moving average, (b) success
  rate over a 20-episode window, (c) episode reward (team sum).
- ``fig4_distance.png``: distance to the nearest fire surface: smoothed per-episode mean
  (red), the within-episode spread (shaded, ± one std) and the per-episode values (green).
- ``fig5_trajectories.png``: top view of the sampled episodes' paths (drones that started
  on the left in blue, on the right in red; darker = later in training), fires as discs.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from uavfire.fileio import LIMITS, ZIP_ERRORS, InputFileError, open_input, open_npz, save_figure

WINDOW = 20  # paper: 20-episode moving average and success window


def _moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over up to ``window`` values, NaNs skipped (NaN where all are NaN)."""
    values = np.asarray(values, dtype=np.float64)
    out = np.full(len(values), np.nan)
    for index in range(len(values)):
        chunk = values[max(0, index - window + 1) : index + 1]
        chunk = chunk[np.isfinite(chunk)]
        if len(chunk):
            out[index] = chunk.mean()
    return out


def _load_metrics(run_dir: Path):
    import pandas as pd

    path = run_dir / "metrics.csv"
    if not os.path.lexists(path):  # anything else there is open_input's to refuse, saying what it is
        raise FileNotFoundError(f"no metrics.csv in {run_dir}: not a training run folder")
    try:  # a junk file is a one-line error (pandas' parse errors are ValueErrors)
        with open_input(path, "metrics", limit="csv") as handle:  # a regular file, capped
            frame = pd.read_csv(handle)
        missing = [name for name in FIGURE_COLUMNS if name not in frame.columns]
        if missing:
            raise ValueError(f"no column(s) {missing}")
        frame[list(FIGURE_COLUMNS)] = frame[list(FIGURE_COLUMNS)].apply(pd.to_numeric)
    except InputFileError:
        raise
    except ValueError as error:
        reason = " ".join(str(error).split())[:120]
        raise ValueError(f"{path} is not the metrics.csv of a uavfire run: {reason}") from None
    if frame.empty:
        raise ValueError(f"{path} has no episodes yet")
    return frame


FIGURE_COLUMNS = (
    "episode",
    "actor_loss",
    "critic_loss",
    "length",
    "success",
    "reward",
    "distance_to_fire",
    "distance_to_fire_std",
)
"""The ``metrics.csv`` columns the figures read, all numeric."""


def make_figures(run_dir: str | Path) -> list[Path]:
    """Draw Figures 2–5 of the run in ``run_dir``; returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    frame = _load_metrics(run_dir)
    out = run_dir / "figures"
    out.mkdir(exist_ok=True)
    episode = frame["episode"].to_numpy()
    written = []

    # Figure 2: losses.
    figure, axes = plt.subplots(1, 2, figsize=(10, 3.5))
    for axis, column, title in (
        (axes[0], "actor_loss", "(a) actor loss |−Q(s, π(s))|"),
        (axes[1], "critic_loss", "(b) critic loss"),
    ):
        values = np.abs(frame[column].to_numpy(dtype=np.float64))
        values = np.where(values > 0, values, np.nan)
        axis.plot(episode, values, lw=0.8)
        if np.isfinite(values).any():
            axis.set_yscale("log")
        axis.set_xlabel("episode")
        axis.set_title(title)
    written.append(save_figure(figure, out / "fig2_losses.png"))

    # Figure 3: length, success, reward.
    figure, axes = plt.subplots(1, 3, figsize=(15, 3.5))
    length = frame["length"].to_numpy(dtype=np.float64)
    axes[0].plot(episode, length, lw=0.5, alpha=0.4, label="episode")
    axes[0].plot(episode, _moving_average(length, WINDOW), lw=1.5, label=f"{WINDOW}-episode mean")
    axes[0].set_title("(a) episode length (steps)")
    axes[0].legend(loc="lower right")
    success = frame["success"].to_numpy(dtype=np.float64)
    axes[1].plot(episode, 100 * _moving_average(success, WINDOW), lw=1.5)
    axes[1].set_ylim(-5, 105)
    axes[1].set_title(f"(b) success rate, {WINDOW}-episode window (%)")
    axes[2].plot(episode, frame["reward"].to_numpy(dtype=np.float64), lw=0.8)
    axes[2].set_title("(c) episode reward (team)")
    for axis in axes:
        axis.set_xlabel("episode")
    written.append(save_figure(figure, out / "fig3_training.png"))

    # Figure 4: distance to fire.
    figure, axis = plt.subplots(figsize=(8, 4))
    mean = frame["distance_to_fire"].to_numpy(dtype=np.float64)
    spread = frame["distance_to_fire_std"].to_numpy(dtype=np.float64)
    smooth = _moving_average(mean, WINDOW)
    smooth_spread = _moving_average(spread, WINDOW)
    axis.vlines(episode, 0.0, mean, color="green", lw=0.4, alpha=0.35, label="episode mean")
    axis.fill_between(
        episode,
        smooth - smooth_spread,
        smooth + smooth_spread,
        color="red",
        alpha=0.2,
        label="within-episode ± std",
    )
    axis.plot(episode, smooth, color="red", lw=1.5, label=f"{WINDOW}-episode mean")
    axis.set_xlabel("episode")
    axis.set_ylabel("distance to nearest fire surface (m)")
    axis.set_ylim(bottom=0)
    axis.legend(loc="upper right")
    written.append(save_figure(figure, out / "fig4_distance.png"))

    written.append(plot_trajectories(run_dir, out / "fig5_trajectories.png"))
    return written


def plot_trajectories(run_dir: Path, path: Path) -> Path:
    """Figure 5 from ``<run>/trajectories/*.npz``."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    files = sorted((run_dir / "trajectories").glob("episode_*.npz"))
    figure, axis = plt.subplots(figsize=(10, 5.4))
    blues, reds = plt.get_cmap("Blues"), plt.get_cmap("Reds")
    arena = np.array([20.0, 10.0])
    for order, file in enumerate(files):
        try:
            with open_npz(file, "trajectory", limit="npz", entry_limit=LIMITS["npz"]) as data:
                positions = data["positions"]
                arena = data["arena_size"][:2]
                shade = 0.35 + 0.6 * (order + 1) / len(files)
                if order == len(files) - 1:
                    for centre in data["fire_centers"]:
                        axis.add_patch(Circle(centre, float(data["fire_radius"]), color="orange", alpha=0.6))
                for drone in range(positions.shape[1]):
                    left = positions[0, drone, 0] < arena[0] / 2
                    colour = (blues if left else reds)(shade)
                    label = f"episode {int(data['episode'])}" if drone == 0 else None
                    axis.plot(
                        positions[:, drone, 0], positions[:, drone, 1], color=colour, lw=1.0, label=label
                    )
                    axis.plot(*positions[0, drone, :2], "o", color=colour, ms=3)
        except InputFileError:
            raise
        except (*ZIP_ERRORS, KeyError, IndexError, TypeError, ValueError) as error:
            plt.close(figure)
            raise InputFileError(
                f"trajectory {str(file)!r} is damaged: {type(error).__name__}: {error}"
            ) from None
    axis.set_xlim(0, arena[0])
    axis.set_ylim(0, arena[1])
    axis.set_aspect("equal")
    axis.set_xlabel("x (m)")
    axis.set_ylabel("y (m)")
    axis.set_title("trajectories (blue: started left, red: started right; darker = later)")
    if files:
        axis.legend(fontsize=7, loc="upper right", ncol=2)
    return save_figure(figure, path)
