"""``uavfire figures``: ``run DIR`` redraws a training run's figures
(``uavfire.viz.figures``); ``sweep DIR`` rebuilds a sweep's tables from its evaluation
files (``results.csv``, ``summary.csv``, ``results.md``: a folder an older uavfire wrote
gets this one's columns) and redraws its figures (``uavfire.sweep.figures``);
``scenarios`` (when ``uavfire.viz.scenario_figures`` exists) draws the scenario overview."""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path


def _scenario_module():
    try:
        return importlib.import_module("uavfire.viz.scenario_figures")
    except ModuleNotFoundError as error:
        if error.name in ("uavfire.viz.scenario_figures",):
            return None
        raise


def add_arguments(parser: argparse.ArgumentParser) -> None:
    subcommands = parser.add_subparsers(dest="figures_command", required=True, metavar="WHAT")
    run_parser = subcommands.add_parser("run", help="the paper's Figures 2-5 of a training run folder")
    run_parser.add_argument("run_dir", type=Path, metavar="DIR", help="run folder (holds metrics.csv)")
    run_parser.set_defaults(_figures=_run_figures)
    sweep_parser = subcommands.add_parser(
        "sweep",
        help="a sweep's tables (results.csv, summary.csv, results.md), Figure 6, success, distance "
        "and trade-off plots",
    )
    sweep_parser.add_argument("sweep_dir", type=Path, metavar="DIR", help="sweep folder (holds sweep.json)")
    sweep_parser.set_defaults(_figures=_sweep_figures)
    scenarios = _scenario_module()
    if scenarios is not None:
        scenario_parser = subcommands.add_parser("scenarios", help="the scenarios at reset, 7's front")
        scenarios.add_arguments(scenario_parser)
        scenario_parser.set_defaults(_figures=scenarios.run)


def _run_figures(args: argparse.Namespace) -> int:
    from uavfire.viz.figures import make_figures

    if not args.run_dir.is_dir():
        raise FileNotFoundError(f"run folder not found: {args.run_dir}")
    for path in make_figures(args.run_dir):
        print(path)
    return 0


def _sweep_figures(args: argparse.Namespace) -> int:
    from uavfire.sweep.figures import make_sweep_figures
    from uavfire.sweep.results import write_tables

    if not args.sweep_dir.is_dir():
        raise FileNotFoundError(f"sweep folder not found: {args.sweep_dir}")
    for path in [*write_tables(args.sweep_dir), *make_sweep_figures(args.sweep_dir)]:
        print(path)
    return 0


def run(args: argparse.Namespace) -> int:
    return int(args._figures(args) or 0)
