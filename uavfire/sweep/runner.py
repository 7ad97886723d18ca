"""The sweep's driver: every pending job of a :class:`~uavfire.sweep.spec.SweepSpec` as one
Ray Tune trial, on a local Ray or an existing cluster, then the tables and figures.

- **Skip, resume, retry.**  A job whose results are already whole is not submitted; a
  training interrupted earlier resumes from its run folder's checkpoint
  (``uavfire.sweep.jobs``); a trial that fails is retried ``max_failures`` times (Ray Tune's
  ``FailureConfig``), then reported in ``DIR/failures.json`` and on stderr, and the others
  carry on.
- **One sweep per folder**: an OS lock on ``DIR/.lock``; ``DIR/sweep.json`` keeps the
  settings every result depends on, and a rerun with other settings is refused.
- **On a cluster** (``address``) the trials run unchanged; ``DIR`` must then be on a file
  system every node sees, and every node needs this package installed.
"""

from __future__ import annotations

import heapq
import json
import logging
import os
import shutil
import socket
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from uavfire.errors import UserError
from uavfire.fileio import atomic_write_text, read_json
from uavfire.models.config import with_legacy_fields
from uavfire.sweep.jobs import (
    baselines_payload,
    finished_trial_seconds,
    payload_done,
    run_payload,
    train_payload,
)
from uavfire.sweep.spec import SweepSpec
from uavfire.training.checkpoints import RunLock

OBJECT_STORE_BYTES = 200 * 1024**2
"""A local Ray's object store: the trials pass only small payloads and metrics."""
PROGRESS_EVERY_S = 60.0
CONNECT_TIMEOUT_S = 10.0
"""How long ``--address`` may take to answer a TCP connection before the sweep gives up."""
CLIENT_ATTEMPTS = 3
"""Connections tried through Ray Client (``ray://``): the cluster starts a server process for
each, which at times dies as it starts ("Starting Ray client server failed"); a new
connection gets a new one."""
CLIENT_RETRY_S = 2.0
CLIENT_SERVER_FAILED = (
    "Starting Ray client server failed",
    "Proxy failed to Connect to backend",
    "psutil.ZombieProcess",
)
"""How Ray Client says that the server process it started for this connection died. The last
is Ray 2.61's proxy looking at the new server's command line just after it exited: its
traceback comes back as "Initialization failure from server"."""


class SweepLock(RunLock):
    """``flock`` on ``DIR/.lock``: two sweeps can never share a folder."""

    def busy(self, pid: str) -> Exception:
        return UserError(
            f"{self.path.parent} is in use by another uavfire sweep (pid {pid}); use another --out"
        )


@dataclass
class SweepReport:
    """What one invocation did."""

    out: Path
    ran: list[str] = field(default_factory=list)
    """Jobs that finished in this invocation."""
    skipped: list[str] = field(default_factory=list)
    """Jobs whose results were already whole."""
    failed: dict[str, str] = field(default_factory=dict)
    """Job → one-line error, after its retries."""
    unfinished: list[str] = field(default_factory=list)
    """Jobs stopped before they finished (a rerun resumes them)."""
    written: list[Path] = field(default_factory=list)
    wall_s: float = 0.0


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    address: str | None = None,
    num_cpus: int | None = None,
    runner: Callable[[Mapping[str, Any]], dict[str, Any]] = run_payload,
    progress: bool = True,
    stream: TextIO | None = None,
    figures: bool = True,
) -> SweepReport:
    """Run every pending job of ``spec`` into ``out`` and rewrite the tables and figures.

    ``address``: an existing Ray cluster (``auto``, ``ray://host:port``); None starts a local
    Ray on ``num_cpus`` cores (default: all) unless this process is connected already.
    ``runner(payload) -> metrics`` runs one job in a worker (default
    :func:`uavfire.sweep.jobs.run_payload`, with nothing after a trial's training but the
    model choice; ``uavfire sweep`` gives it ``uavfire train``'s post-run steps, a test one
    that fails on purpose).
    ``progress``: the progress lines, on ``stream`` (default stderr)."""
    stream = (stream or sys.stderr) if progress else None
    out = Path(out).resolve()
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    lock = SweepLock(out)
    try:
        lock.acquire()
    except UserError:
        if created:
            shutil.rmtree(out, ignore_errors=True)
        raise
    started = time.perf_counter()
    report = SweepReport(out)
    trials_started = False
    try:
        _check_settings(spec, out)
        payloads = {}
        for job in spec.jobs():
            build = baselines_payload if job.kind == "baselines" else train_payload
            payloads[job.name] = build(spec, job, out)
        pending = {name: p for name, p in payloads.items() if not payload_done(p)}
        report.skipped = [name for name in payloads if name not in pending]
        if pending:
            started_ray = connect(address, num_cpus)
            trials_started = True
            _say(stream, f"{len(pending)} job(s) to run, {len(report.skipped)} already done")
            earlier = finished_trial_seconds(out)
            _run_trials(spec, out, pending, report, started_ray, runner, stream, earlier)
        else:
            _say(stream, f"all {len(payloads)} job(s) already done; nothing to run")
        failures = [{"job": name, "error": error} for name, error in report.failed.items()]
        atomic_write_text(out / "failures.json", json.dumps(failures, indent=2) + "\n")
        from uavfire.sweep.results import write_tables

        report.written = write_tables(out)
        if figures:
            from uavfire.sweep.figures import make_sweep_figures

            report.written += make_sweep_figures(out)
    except BaseException:
        if created and not trials_started:  # a start that fails leaves no folder behind
            lock.release()
            shutil.rmtree(out, ignore_errors=True)
        raise
    finally:
        lock.release()
    report.wall_s = time.perf_counter() - started
    for name, error in report.failed.items():
        _say(stream, f"FAILED {name}: {error}")
    unfinished = f", {len(report.unfinished)} unfinished (rerun to resume)" if report.unfinished else ""
    _say(
        stream,
        f"done in {_duration(report.wall_s)}: {len(report.ran)} ran, {len(report.skipped)} skipped, "
        f"{len(report.failed)} failed{unfinished}; results in {out}",
    )
    return report


SETTINGS_ADDED_LATER = {"learner": "td3", "ppo": {}}
"""``sweep.json`` keys added after folders were recorded, with the value those folders ran."""


def _check_settings(spec: SweepSpec, out: Path) -> None:
    """Refuse a folder whose earlier results were made with other settings; record ours."""
    path = out / "sweep.json"
    ours = spec.settings()
    if path.is_file():
        try:
            theirs = read_json(path, "sweep settings")
        except ValueError as error:
            raise UserError(f"{error}: not a sweep folder, or a damaged one") from None
        if not isinstance(theirs, dict) or not isinstance(theirs.get("train", {}), dict):
            raise UserError(f"{path} is not a uavfire sweep.json: not a sweep folder, or a damaged one")
        changed = [key for key in ("eval_episodes", "eval_seed") if theirs.get(key) != ours[key]]
        # a record made before sweeps had a learner is of td3 trials
        changed += [
            key for key, legacy in SETTINGS_ADDED_LATER.items() if theirs.get(key, legacy) != ours[key]
        ]
        recorded = theirs.get("train", {})
        for scenario, config in ours["train"].items():
            before = recorded.get(scenario, {})
            if before:
                # a field added after the record was made took its legacy value in those trials
                before = with_legacy_fields(before)
            fields = sorted(k for k in before if k in config and before[k] != config[k])
            if fields:
                changed.append(f"scenario {scenario} training: {', '.join(fields)}")
        if changed:
            raise UserError(
                f"{out} holds a sweep with other settings ({'; '.join(changed)}); "
                "rerun it with its own settings or pick another --out"
            )
        ours["train"] = {**recorded, **ours["train"]}
    atomic_write_text(path, json.dumps(ours, indent=2, sort_keys=True) + "\n")


def _trainable(config: dict[str, Any], table: dict[str, dict[str, Any]], runner: Callable) -> dict:
    """A Ray Tune function trainable: the job named in ``config`` (its final result is the return)."""
    return runner(table[config["job"]])


def connect(address: str | None, num_cpus: int | None) -> bool:
    """Connect this process to Ray; True when it started (and must shut down) a local one."""
    import ray

    if address is not None:
        check_address(address)
    if ray.is_initialized():
        return False
    quiet = {"include_dashboard": False, "log_to_driver": False, "logging_level": logging.WARNING}
    if address is None:
        ray.init(num_cpus=num_cpus or os.cpu_count(), object_store_memory=OBJECT_STORE_BYTES, **quiet)
        return True
    options: dict[str, Any] = {"log_to_driver": False}
    if address.startswith("ray://"):
        # through Ray Client the Tuner runs on the cluster and prints the progress lines there:
        # Ray forwards them, so quieten what else its workers print (Ray's tables, progress bars)
        quiet_env = {"RAY_AIR_NEW_OUTPUT": "0", "TQDM_DISABLE": "1"}
        options = {"log_to_driver": True, "runtime_env": {"env_vars": quiet_env}}
    attempts = CLIENT_ATTEMPTS if address.startswith("ray://") else 1
    attempt = 1
    while True:
        try:
            ray.init(address=address, logging_level=logging.WARNING, **options)
            return True
        except (ConnectionError, RuntimeError, ValueError) as error:
            if not any(sign in str(error) for sign in CLIENT_SERVER_FAILED) or attempt == attempts:
                raise UserError(f"cannot connect to the Ray cluster at {address!r}: {error}") from None
        ray.shutdown()
        attempt += 1
        print(
            f"uavfire sweep: the cluster at {address} failed to start a Ray Client server; "
            f"connecting again ({attempt}/{attempts})",
            file=sys.stderr,
            flush=True,
        )
        time.sleep(CLIENT_RETRY_S)


def check_address(address: str) -> None:
    """A one-line error unless ``address`` is ``auto`` or a HOST:PORT (``ray://`` optional)
    where something accepts connections: Ray itself waits without end for a cluster that
    is not there."""
    if address == "auto":  # Ray finds the cluster this machine runs, or says there is none
        return
    host, colon, port = address.removeprefix("ray://").rpartition(":")
    if not colon or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise UserError(f"--address {address!r}: expected auto, HOST:PORT or ray://HOST:PORT")
    try:
        socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as error:
        reason = error.strerror or type(error).__name__
        where = f"{host}:{port}"
        raise UserError(f"cannot connect to the Ray cluster at {address!r}: {reason} at {where}") from None


def _run_trials(
    spec: SweepSpec,
    out: Path,
    pending: dict[str, dict[str, Any]],
    report: SweepReport,
    started_ray: bool,
    runner: Callable,
    stream: TextIO | None,
    earlier: list[float] | tuple[float, ...] = (),
) -> None:
    """Run ``pending`` as Ray Tune trials; shut Ray down after if this sweep started it.
    ``earlier``: the durations of trials finished before (they pace the first ETA)."""
    import ray
    from ray import tune

    previous_output = os.environ.get("RAY_AIR_NEW_OUTPUT")
    os.environ["RAY_AIR_NEW_OUTPUT"] = "0"  # Ray's own tables off: the progress line says it
    tune_log = logging.getLogger("ray.tune")
    previous_level = tune_log.level
    tune_log.setLevel(logging.CRITICAL)  # each failure is reported once, below, and in failures.json
    try:
        trainable = tune.with_resources(
            tune.with_parameters(_trainable, table=pending, runner=runner), {"cpu": spec.cpus_per_trial}
        )
        tuner = tune.Tuner(
            trainable,
            param_space={"job": tune.grid_search(list(pending))},
            tune_config=tune.TuneConfig(
                trial_name_creator=_trial_name, trial_dirname_creator=_trial_name, reuse_actors=False
            ),
            run_config=tune.RunConfig(
                name=f"sweep-{time.strftime('%Y%m%d-%H%M%S')}",
                storage_path=str(out / "ray"),
                verbose=0,
                failure_config=tune.FailureConfig(max_failures=spec.max_failures),
                callbacks=[
                    _progress(
                        len(pending),
                        len(report.skipped),
                        _callback_stream(stream),
                        training={name for name, payload in pending.items() if payload["kind"] == "train"},
                        earlier=earlier,
                    )
                ],
            ),
        )
        errors = {}
        for result in tuner.fit():
            if result.error is not None:
                errors[result.config["job"]] = _one_line(result.error)
        for name, payload in pending.items():  # what the files say, not what Ray returned
            if payload_done(payload):
                report.ran.append(name)
            elif name in errors:
                report.failed[name] = errors[name]
            else:  # stopped (Ctrl-C) before it finished
                report.unfinished.append(name)
    finally:
        tune_log.setLevel(previous_level)
        if previous_output is None:
            os.environ.pop("RAY_AIR_NEW_OUTPUT", None)
        else:
            os.environ["RAY_AIR_NEW_OUTPUT"] = previous_output
        if started_ray:
            ray.shutdown()


def _trial_name(trial: Any) -> str:
    return str(trial.config["job"])


def _one_line(error: BaseException) -> str:
    """The original exception of a Ray trial error as ``Type: message``."""
    cause = getattr(error, "cause", None) or error
    text = str(cause).strip().splitlines()
    return f"{type(cause).__name__}: {text[-1] if text else ''}".rstrip(": ")


def _progress(
    total: int,
    skipped: int,
    stream: TextIO | str | None,
    training: set[str] = frozenset(),
    earlier: list[float] | tuple[float, ...] = (),
):
    """The progress callback.  ``training``: the jobs that train; once one has finished,
    the ETA is paced by them alone (a baselines job takes a minute, a trial twenty), as
    many side by side as have been seen running at once.  ``earlier``: how long the
    trials finished before in this sweep's folder took; they pace the ETA of a resumed or
    grown sweep until one of this run's own trials has finished."""
    from ray import tune

    class Progress(tune.Callback):
        """One line per event (and every minute): done, running, failed, ETA."""

        def __init__(self) -> None:
            self.started = time.perf_counter()
            self.last = 0.0
            self.running: set[str] = set()
            self.done = 0
            self.failed = 0
            self.retried = 0
            self.ended: set[str] = set()  # done or failed
            self.began: dict[str, float] = {}  # when each running job started
            self.took: list[float] = []  # how long each finished training trial ran
            self.earlier = list(earlier)  # finished_trial_seconds: each > 0
            self.slots = 1  # the most training trials seen running at once

        def line(self) -> str:
            now = time.perf_counter()
            left = total - self.done - self.failed
            if not left:
                eta = "0s"
            elif (self.took or self.earlier) and training - self.ended:
                eta = _duration(self.training_left(now))
            else:
                eta = _duration((now - self.started) / self.done * left) if self.done else "–"
            retried = f", {self.retried} retried" if self.retried else ""
            return (
                f"{self.done + skipped}/{total + skipped} done ({skipped} before), "
                f"{len(self.running)} running, {self.failed} failed{retried}, ETA {eta}"
            )

        def training_left(self, now: float) -> float:
            """The training trials left, laid out on as many slots as have run side by side:
            a running one needs a mean trial's time less its age, a waiting one a whole mean
            trial on the slot that frees first."""
            paces = self.took or self.earlier  # this run's own trials, once there are any
            mean = sum(paces) / len(paces)
            running = self.running & training
            free = [max(mean - (now - self.began.get(job, self.started)), 0.0) for job in running]
            free += [0.0] * max(self.slots - len(free), 0)
            heapq.heapify(free)
            for _ in range(len(training - self.ended) - len(running)):
                heapq.heapreplace(free, free[0] + mean)
            return max(free)

        def end(self, job: str, *, finished: bool) -> None:
            self.running.discard(job)
            self.ended.add(job)
            began = self.began.pop(job, self.started)
            if finished and job in training:  # a failed trial's time is not a trial's
                self.took.append(time.perf_counter() - began)

        def show(self) -> None:
            self.last = time.perf_counter()
            _say(stream, self.line())

        def on_trial_start(self, iteration, trials, trial, **info):
            job = trial.config["job"]
            self.running.add(job)
            self.began[job] = time.perf_counter()
            self.slots = max(self.slots, len(self.running & training))
            self.show()

        def on_trial_complete(self, iteration, trials, trial, **info):
            self.end(trial.config["job"], finished=True)
            self.done += 1
            self.show()

        def on_trial_recover(self, iteration, trials, trial, **info):
            self.running.discard(trial.config["job"])
            self.retried += 1
            _say(stream, f"{trial.config['job']} failed; retrying")

        def on_trial_error(self, iteration, trials, trial, **info):
            self.end(trial.config["job"], finished=False)
            self.failed += 1
            self.show()

        def on_step_end(self, iteration, trials, **info):
            if time.perf_counter() - self.last >= PROGRESS_EVERY_S:
                self.show()

    return Progress()


STDERR = "stderr"
"""A stream named, not held: the standard error of whichever process prints."""


def _callback_stream(stream: TextIO | None) -> TextIO | str | None:
    """Where the progress callback prints.  Through Ray Client (``ray://``) the Tuner and
    its callbacks run in an actor on the cluster, so they cannot carry this process's
    stream (open files do not pickle): they print to that actor's standard error, which
    Ray forwards to this terminal."""
    from ray.util.client import ray as client

    return STDERR if stream is not None and client.is_connected() else stream


def _say(stream: TextIO | str | None, text: str) -> None:
    if stream is not None:
        print(f"uavfire sweep: {text}", file=sys.stderr if stream == STDERR else stream, flush=True)


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    hours, rest = divmod(seconds, 3600)
    minutes, secs = divmod(rest, 60)
    if hours:
        return f"{hours}h{minutes:02d}m"
    return f"{minutes}m{secs:02d}s" if minutes else f"{secs}s"
