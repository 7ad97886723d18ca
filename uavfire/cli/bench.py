"""``uavfire bench [--quick] [--peer] [--json OUT.json]``: physics, env, learner and render speed,
the scaling with drones, fires and simulators, and each drone model's speed and response;
``--peer``: and uavfire's real-time factor against gym-pybullet-drones' with 2 and 8 drones,
where that package imports.  What each key means: ``uavfire.benchmark``.  Timings on a shared
machine drift: compare within one run."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from uavfire.errors import UserError

COUNTS = {
    "physics_steps": "bare mj_step / controller physics steps to time",
    "env_steps": "env steps to time (2 drones)",
    "resets": "env resets to time",
    "updates": "learner gradient steps per repeat and learner",
    "learn_steps": "team steps of learn() per repeat and learner",
    "repeats": "timed chunks per measurement (the median is reported)",
    "frames": "640 x 480 frames to render",
    "scaling_steps": "env steps per row of the scaling table",
    "dynamics_steps": "env steps per drone model",
    "peer_ms": "wall-clock ms of each timed chunk of --peer, per side",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true", help="small counts: done in well under a minute")
    parser.add_argument(
        "--json", type=Path, metavar="OUT.json", help="also write the report as JSON ('-': stdout)"
    )
    parser.add_argument("--scenario", type=int, default=6, help="scenario timed (default 6)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads for the learner (default 1)")
    parser.add_argument(
        "--peer",
        action="store_true",
        help="also time gym-pybullet-drones' VelocityAviary against uavfire, in turn, with 2 and 8 drones "
        "(where it imports in this Python; otherwise one line says why)",
    )
    parser.add_argument(
        "--peer-ctrl-hz",
        type=int,
        default=None,
        help="the peer's control rate in Hz (default: its class default, 240; its velocity example: 48)",
    )
    for name, text in COUNTS.items():
        parser.add_argument(f"--{name.replace('_', '-')}", type=int, help=f"{text} (overrides the mode)")


def run(args: argparse.Namespace) -> int:
    from uavfire.benchmark import FULL, QUICK, format_report, run_bench

    overrides = {name: getattr(args, name) for name in COUNTS if getattr(args, name) is not None}
    for name, value in overrides.items():
        if value < 1:
            raise UserError(f"--{name.replace('_', '-')} must be >= 1, got {value}")
    from uavfire.scenarios import SCENARIOS

    if args.scenario not in SCENARIOS:
        raise UserError(f"--scenario must be one of {sorted(SCENARIOS)}, got {args.scenario}")
    if args.threads < 1:
        raise UserError(f"--threads must be >= 1, got {args.threads}")
    sizes = dataclasses.replace(QUICK if args.quick else FULL, **overrides)
    to_stdout = args.json is not None and str(args.json) == "-"
    log = (lambda message: print(message, file=sys.stderr)) if to_stdout else print
    if args.peer_ctrl_hz is not None and not 1 <= args.peer_ctrl_hz <= 100_000:
        raise UserError(f"--peer-ctrl-hz must be in 1..100000, got {args.peer_ctrl_hz}")
    peer = {"peer": args.peer, "peer_ctrl_hz": args.peer_ctrl_hz}
    report = run_bench(sizes, scenario=args.scenario, threads=args.threads, log=log, **peer)
    text = json.dumps(report, indent=2)
    if to_stdout:
        print(text)
        return 0
    print(format_report(report))
    if args.json is not None:
        from uavfire.fileio import atomic_write_text

        try:
            atomic_write_text(args.json, text + "\n")
        except OSError as error:
            raise UserError(f"cannot write {str(args.json)!r}: {error}") from None
        print(f"wrote {args.json}")
    return 0
