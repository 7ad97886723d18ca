"""The ``uavfire`` console script.  Each subcommand lives in its own module of this
package (``uavfire.cli.train``, ``.eval``, ``.render``, ``.figures``, ``.bench``,
``.select``, ``.sweep``, ``.ppo``) with ``add_arguments(parser)`` and ``run(args) -> int``; the
library code they call lives in ``uavfire.models``, ``uavfire.training``, ``uavfire.evaluation``,
``uavfire.sweep`` and ``uavfire.viz``, all below this package (``docs/api.md``, "Layers").

Errors a user can cause (a bad flag or scenario, a missing file) end in one line on
stderr and exit status 2, without a traceback; a refusal of the system (a full disk, a
permission) in one line and status 1.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import NoReturn

from uavfire.errors import Interrupted, UserError

__all__ = ["COMMANDS", "UserError", "build_parser", "main"]

# name → (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "bench": ("uavfire.cli.bench", "measure physics, env and learner speed"),
    "train": ("uavfire.cli.train", "train APE2-TD3 (or plain TD3) on a scenario into a run folder"),
    "figures": ("uavfire.cli.figures", "draw figures: 'run DIR' (a training run), 'sweep DIR', 'scenarios'"),
    "render": ("uavfire.cli.render", "render a policy's episodes to an MP4, off-screen"),
    "eval": ("uavfire.cli.eval", "evaluate a checkpoint or a baseline over many deterministic episodes"),
    "select": ("uavfire.cli.select", "choose a run's best kept model on validation episodes"),
    "ppo": (
        "uavfire.cli.ppo",
        "train RLlib's multi-agent PPO on the PettingZoo env (a comparison)",
    ),
    "sweep": ("uavfire.cli.sweep", "train and evaluate a grid of scenarios, configs and seeds on Ray Tune"),
}


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors in one line (the usage block is left to ``--help``)."""

    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)


def one_line(message: object) -> str:
    """A message with its line breaks and runs of spaces collapsed."""
    return " ".join(str(message).split())


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="uavfire", description="Quadrotor teams monitoring wildfires in MuJoCo.")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module, help_text) in COMMANDS.items():
        sub = commands.add_parser(name, help=help_text, description=help_text)
        sub.set_defaults(_module=module)
        importlib.import_module(module).add_arguments(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    module = importlib.import_module(args._module)
    try:
        return int(module.run(args) or 0)
    except (UserError, ValueError, FileNotFoundError) as error:
        print(f"uavfire {args.command}: error: {one_line(error)}", file=sys.stderr)
        return 2
    except OSError as error:  # the system refused: a full disk, a permission, a vanished file
        where = f" ({error.filename})" if error.filename else ""
        print(f"uavfire {args.command}: error: {one_line(error.strerror or error)}{where}", file=sys.stderr)
        return 1
    except MemoryError:
        print(f"uavfire {args.command}: error: out of memory (a smaller buffer_size?)", file=sys.stderr)
        return 1
    except Interrupted as stop:
        print(f"uavfire {args.command}: {one_line(stop)}", file=sys.stderr)
        return stop.exit_code
    except KeyboardInterrupt:
        print(f"uavfire {args.command}: interrupted", file=sys.stderr)
        return 130
