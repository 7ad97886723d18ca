"""The paper's Figure 1: each scenario at reset, drones at their spawn points, in 3-D.

``uavfire figures scenarios --out DIR`` (dispatched by ``uavfire/cli/figures.py``) writes
``scenario_<n>.png`` for every scenario and ``scenarios.png``, a sheet of them (2 × 3 for the
paper's six, 2 × 4 with scenario 7); with scenario 7, ``front_growth.png``: its front (the
seeded wind, ignition and spots, drones left out) every 60 steps of an episode, unburnt, burning
and burnt cells (:func:`write_front_growth`).
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from uavfire.rendering import RenderOptions

log = logging.getLogger(__name__)

SHEET_NAME = "scenarios.png"
FRONT_NAME = "front_growth.png"
FRONT_SCENARIO = 7
FRONT_STEPS = (0, 60, 120, 180, 240, 300)
SHEET_LAYOUT = (2, 3)  # rows, columns: the paper's six
MAX_SHEET_LAYOUT = (2, 4)  # the widest sheet: seven or eight scenarios
PICTURE = RenderOptions(width=800, height=600, antialias=True)
"""How a scenario's picture is drawn by default."""


def sheet_layout(count: int) -> tuple[int, int]:
    """Rows and columns of a sheet of ``count`` pictures: 2 × 3 up to six, then 2 × 4."""
    return SHEET_LAYOUT if count <= SHEET_LAYOUT[0] * SHEET_LAYOUT[1] else MAX_SHEET_LAYOUT


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, required=True, help="folder for the PNGs")
    parser.add_argument(
        "--scenarios", type=int, nargs="+", default=None, help="which scenarios (default: all seven)"
    )
    parser.add_argument(
        "--width", type=int, default=PICTURE.width, help=f"picture width in pixels (default {PICTURE.width})"
    )
    parser.add_argument(
        "--height",
        type=int,
        default=PICTURE.height,
        help=f"picture height in pixels (default {PICTURE.height})",
    )
    parser.add_argument("--seed", type=int, default=0, help="reset seed: spawn jitter, random fires")
    parser.add_argument(
        "--camera", default=PICTURE.camera, help=f"overview, top or chase (default {PICTURE.camera})"
    )
    parser.add_argument("--num-drones", type=int, default=2, help="drones in the team (default 2)")
    parser.add_argument("--shadows", action="store_true", help="cast shadows (slower on a CPU)")
    parser.add_argument("--no-antialias", action="store_true", help="skip 4x multisampling (faster)")


def render_scenario(
    scenario: int, *, options: RenderOptions = PICTURE, seed: int = 0, num_drones: int = 2
) -> np.ndarray:
    """One scenario at reset as an (height, width, 3) uint8 picture drawn with ``options``,
    without overlay."""
    from uavfire.env import FireTeamEnv

    env = FireTeamEnv(scenario, num_drones=num_drones, seed=seed)
    env.reset(seed=seed)
    renderer = options.renderer(env.physics)
    try:
        return renderer.render(options.camera, replace(env.overlay(), lines=()))
    finally:
        renderer.close()
        env.close()


def scenario_title(scenario: int) -> str:
    from uavfire.scenarios import get_scenario

    return f"Scenario {scenario}: {get_scenario(scenario).name}"


def write_sheet(
    pictures: Sequence[np.ndarray], titles: Sequence[str], path: Path, layout: tuple[int, int] = SHEET_LAYOUT
) -> Path:
    """A ``layout`` grid of ``pictures`` with ``titles`` above them, saved to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows, columns = layout
    if len(pictures) > rows * columns:
        raise ValueError(f"{len(pictures)} pictures do not fit a {rows} x {columns} sheet")
    height, width = pictures[0].shape[:2]
    panel_width = 4.0  # inches
    figure, axes = plt.subplots(
        rows,
        columns,
        figsize=(panel_width * columns, panel_width * height / width * rows * 1.12),
        squeeze=False,
    )
    for index, axis in enumerate(axes.ravel()):
        axis.set_axis_off()
        if index < len(pictures):
            axis.imshow(pictures[index])
            axis.set_title(titles[index], fontsize=11)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=150)
    plt.close(figure)
    return path


def write_scenario_figures(
    out_dir: Path,
    scenarios: Sequence[int] | None = None,
    *,
    options: RenderOptions = PICTURE,
    seed: int = 0,
    num_drones: int = 2,
) -> list[Path]:
    """``scenario_<n>.png`` for each scenario and the sheet ``scenarios.png``; returns the paths
    (pictures first, the sheet last)."""
    import imageio.v2 as imageio

    from uavfire.scenarios import SCENARIOS

    scenarios = list(SCENARIOS) if scenarios is None else list(scenarios)
    out_dir = Path(out_dir)
    pictures = [  # all rendered before the folder is made: a bad camera name leaves nothing
        render_scenario(scenario, options=options, seed=seed, num_drones=num_drones) for scenario in scenarios
    ]
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for scenario, picture in zip(scenarios, pictures):
        path = out_dir / f"scenario_{scenario}.png"
        imageio.imwrite(path, picture)
        log.info("wrote %s", path)
        paths.append(path)
    titles = [scenario_title(s) for s in scenarios]
    sheet = write_sheet(pictures, titles, out_dir / SHEET_NAME, sheet_layout(len(pictures)))
    log.info("wrote %s", sheet)
    paths.append(sheet)
    if FRONT_SCENARIO in scenarios:
        paths.append(write_front_growth(out_dir / FRONT_NAME, seed=seed))
        log.info("wrote %s", paths[-1])
    return paths


def write_front_growth(path: Path, seed: int = 0, steps: Sequence[int] = FRONT_STEPS) -> Path:
    """Scenario 7's front at ``steps`` of an episode reset with ``seed``: its wind, ignition and
    spots as the env draws them (the spots' drone clearance aside), one panel per step."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    from uavfire.front import FireFront, spread_rules
    from uavfire.scenarios import ARENA_SIZE, get_scenario
    from uavfire.task import TaskConfig, front_grid_shape

    scenario = get_scenario(FRONT_SCENARIO)
    rng = np.random.default_rng(seed)
    scenario.draw_spawns(2, rng)  # the env's draws, in the env's order
    speed, direction = scenario.draw_wind(rng)
    front = FireFront(front_grid_shape(ARENA_SIZE))
    front.reset(spread_rules(scenario, speed, direction), scenario.initial_fires(2, rng, direction))
    period = TaskConfig().control_period
    states = {}
    for step in range(max(steps) + 1):
        if step:
            rng.uniform(size=2)  # the env's per-step random-crash draw, two drones
            front.spot(step * period, period, rng, np.zeros((0, 2)), 0.0)
        if step in steps:
            time = step * period
            state = front.burning(time).astype(int) + 2 * front.burnt(time)
            states[step] = state.reshape(front.shape).T  # rows y, columns x
    colours = ListedColormap([(0.42, 0.55, 0.3), (1.0, 0.35, 0.05), (0.25, 0.12, 0.08)])
    columns = 3
    rows = -(-len(steps) // columns)
    figure, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 2.4 * rows), squeeze=False)
    width, depth, _ = ARENA_SIZE
    angle = np.radians(direction)
    for axis in axes.ravel():
        axis.set_axis_off()
    for axis, step in zip(axes.ravel(), steps):
        axis.set_axis_on()
        axis.imshow(states[step], origin="lower", extent=(0, width, 0, depth), cmap=colours, vmin=0, vmax=2)
        spots = [(x, y) for x, y, t in front.ignitions[1:] if t <= step * period]
        if spots:
            axis.plot(*np.array(spots).T, "w+", markersize=6)
        axis.annotate(
            "",
            xy=(10 + 2 * np.cos(angle), 5 + 2 * np.sin(angle)),
            xytext=(10, 5),
            arrowprops={"arrowstyle": "->", "color": "white", "lw": 1.5},
        )
        axis.set_title(f"step {step} ({step * period:.0f} s)", fontsize=10)
        axis.set_xticks([0, 5, 10, 15, 20])
        axis.set_yticks([0, 5, 10])
    figure.suptitle(
        f"Scenario 7 front, seed {seed}: wind {speed:.1f} m/s toward {direction % 360:.0f}° (arrow), "
        "GR2; green unburnt, orange burning, dark burnt, + spots",
        fontsize=10,
    )
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path


def check_arguments(args: argparse.Namespace) -> None:
    """Every argument checked before anything is written (``UserError``, one line)."""
    from uavfire.errors import UserError
    from uavfire.outputs import check_output_dir
    from uavfire.scenarios import get_scenario
    from uavfire.validation import check_seed

    rows, columns = MAX_SHEET_LAYOUT
    for scenario in args.scenarios or ():
        try:
            get_scenario(scenario)
        except ValueError as error:
            raise UserError(f"--scenarios: {error}") from None
    if args.scenarios is not None and len(args.scenarios) > rows * columns:
        raise UserError(f"--scenarios: at most {rows * columns} fit the sheet, got {len(args.scenarios)}")
    for flag, value in (("--width", args.width), ("--height", args.height)):
        if not 16 <= value <= 8192:
            raise UserError(f"{flag} must be 16..8192 pixels, got {value}")
    if not 1 <= args.num_drones <= 16:
        raise UserError(f"--num-drones must be 1..16, got {args.num_drones}")
    check_seed("--seed", args.seed)  # 0..2**32-1, as train's (uavfire.validation.SEED)
    try:
        check_output_dir(args.out, "--out")
    except ValueError as error:
        raise UserError(str(error)) from None


def run(args: argparse.Namespace) -> int:
    from uavfire.rendering import GLBackendError

    check_arguments(args)
    logging.basicConfig(level=logging.INFO, format="%(message)s", force=True)  # absl installs its own
    options = RenderOptions(args.width, args.height, args.camera, args.shadows, not args.no_antialias)
    try:
        write_scenario_figures(
            args.out, args.scenarios, options=options, seed=args.seed, num_drones=args.num_drones
        )
    except GLBackendError as error:
        from uavfire.errors import UserError

        raise UserError(str(error)) from error
    return 0
