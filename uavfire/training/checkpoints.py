"""A run's checkpoints: the ``checkpoints/LATEST`` pointer, the replay buffer and the
training state as data, and the run folder's lock.

A checkpoint folder ``ep-NNNNN/`` holds ``model.zip`` (``uavfire.models.files``),
``replay.npz``, ``state.json`` (episode counter, env counters and reward normalisers, step
and update counters, the gradient steps still owed, the generators' states) and ``rng.npz``
(torch's, CUDA's and numpy's global generator states as arrays).  Together they are the
whole learner: a run resumed from a checkpoint taken between episodes (``num_envs`` 1)
continues exactly as the uninterrupted run would (``tests/test_run_safety.py``).

Nothing in a checkpoint is unpickled: ``.npz`` files are read
with ``allow_pickle=False``, JSON is data.  Checkpoints of older uavfire versions kept a
pickled ``state.pkl``; they are refused rather than loaded.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from uavfire.fileio import ZIP_ERRORS, MiB, open_npz, read_input_bytes, read_json


def latest_checkpoint(run_dir: Path) -> Path | None:
    """The checkpoint folder named by ``checkpoints/LATEST``, or None."""
    pointer = Path(run_dir) / "checkpoints" / "LATEST"
    if not pointer.is_file():
        return None
    name = (
        read_input_bytes(pointer, "checkpoint pointer", limit=4096).decode("utf-8", errors="replace").strip()
    )
    if not re.fullmatch(r"ep-\d{5,}", name):
        raise ValueError(f"{pointer} is corrupt: it names {name[:40]!r}, not a checkpoint ep-NNNNN")
    folder = pointer.parent / name
    if (folder / "state.pkl").is_file() and not (folder / STATE).is_file():
        raise ValueError(
            f"{folder} is a checkpoint of an older uavfire (state.pkl): it is not loaded, since "
            "unpickling it could run code; start a new run"
        )
    return folder if (folder / STATE).is_file() else None


class RunLock:
    """An exclusive OS lock (``flock``) on a run folder's ``.lock`` file, which holds the
    owner's pid: two trainings can never write one folder."""

    def __init__(self, run_dir: Path) -> None:
        self.path = Path(run_dir) / ".lock"
        self.handle: Any = None

    def holder(self) -> str | None:
        """The pid holding the lock, or None when it is free."""
        import fcntl

        if not self.path.exists():
            return None
        try:
            probe = open(self.path, "a+", errors="replace")  # noqa: SIM115 - closed below
        except OSError:
            return None  # acquire() then says why the file cannot be used
        with probe:
            try:
                fcntl.flock(probe, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                probe.seek(0)
                return probe.read().strip() or "unknown"
            fcntl.flock(probe, fcntl.LOCK_UN)
        return None

    def acquire(self) -> None:
        """Take the lock, or raise ``UserError`` naming the process that holds it."""
        import fcntl

        from uavfire.errors import UserError

        try:
            handle = open(self.path, "a+", errors="replace")  # noqa: SIM115 - held until release()
        except OSError as error:
            raise UserError(f"cannot write the lock file {self.path}: {error.strerror or error}") from None
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.seek(0)
            pid = handle.read().strip() or "unknown"
            handle.close()
            raise self.busy(pid) from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"{os.getpid()}\n")
        handle.flush()
        self.handle = handle

    def busy(self, pid: str) -> Exception:
        """The ``UserError`` for a folder whose lock ``pid`` holds."""
        from uavfire.errors import UserError

        return UserError(
            f"{self.path.parent} is in use by another uavfire train (pid {pid}); "
            "wait for it to finish or pick another --out"
        )

    def release(self) -> None:
        if self.handle is not None:
            self.handle.close()  # closing drops the flock
            self.handle = None


STATE = "state.json"
RNG = "rng.npz"
CANNOT_RESUME = (
    "the run cannot be resumed from it: start a new run with another --out (the models kept so far "
    "are in models/, for uavfire eval)"
)
"""What to do with a checkpoint whose parts are torn or gone (only the last one is kept)."""


def save_state(
    folder: Path, model: Any, env: Any, episode: int, elapsed: float, *, pending_gradient_steps: int = 0
) -> None:
    """Write ``state.json`` and ``rng.npz`` of a training run into ``folder``.

    ``pending_gradient_steps``: the gradient steps SB3's loop owes at this point (a
    checkpoint written between a rollout and its update); the resumed run runs them first."""
    import random

    import torch as th

    # numpy's global generator: SB3's replay sampling and the Gaussian action noise of --no-ape2
    kind, keys, position, has_gauss, cached = np.random.get_state()  # noqa: NPY002
    version, python_keys, python_gauss = random.getstate()
    state = {
        "episode": int(episode),
        "elapsed_s": float(elapsed),
        "env": env.state_dict(),
        "num_timesteps": int(model.num_timesteps),
        "n_updates": int(model._n_updates),
        "episode_num": int(model._episode_num),
        "pending_gradient_steps": int(pending_gradient_steps),
        "numpy_rng": {"kind": kind, "position": int(position), "has_gauss": int(has_gauss), "cached": cached},
        "python_rng": {"version": version, "gauss": python_gauss},
        "action_space_rng": model.action_space.np_random.bit_generator.state,
        "ape2_rng": model.ape2_rng.bit_generator.state,
    }
    if getattr(model, "dagger_rng", None) is not None:  # APE2TD3's actor-flown episodes
        state["dagger_rng"] = model.dagger_rng.bit_generator.state
        rows = model._actor_rows
        state["actor_rows"] = None if rows is None else [bool(row) for row in rows]
    arrays = {"torch": th.get_rng_state().numpy(), "numpy_keys": keys, "python_keys": np.array(python_keys)}
    if th.cuda.is_available() and th.cuda.is_initialized():
        arrays["cuda"] = np.stack([cuda_state.numpy() for cuda_state in th.cuda.get_rng_state_all()])
    (folder / STATE).write_text(json.dumps(state))
    with open(folder / RNG, "wb") as handle:
        np.savez(handle, **arrays)


def load_state(folder: Path, model: Any, env: Any) -> dict:
    """Restore what :func:`save_state` wrote onto ``model`` and ``env``; returns the state."""
    import random

    import torch as th

    try:
        state = read_json(folder / STATE, "checkpoint state")
        with open_npz(folder / RNG, "checkpoint generators", limit="npz", entry_limit=16 * MiB) as arrays:
            saved = {name: arrays[name] for name in arrays.files}
        torch_state, keys = saved["torch"], saved["numpy_keys"]
        python = state.get("python_rng")
        python_state = None
        if python is not None and "python_keys" in saved:
            python_keys = tuple(int(k) for k in saved["python_keys"])
            python_state = (int(python["version"]), python_keys, python["gauss"])
        cuda = saved.get("cuda")
        rng = state["numpy_rng"]
        numpy_state = (rng["kind"], keys, int(rng["position"]), int(rng["has_gauss"]), float(rng["cached"]))
        counters = {name: int(state[name]) for name in ("episode", "num_timesteps", "n_updates")}
    except (OSError, ValueError, KeyError, TypeError, AttributeError, *ZIP_ERRORS) as error:
        reason = f"{type(error).__name__}: {error}"
        raise ValueError(f"checkpoint {folder} is unreadable: {reason}; {CANNOT_RESUME}") from None
    env.load_state_dict(state["env"])
    model.num_timesteps = counters["num_timesteps"]
    model._n_updates = counters["n_updates"]
    model._episode_num = int(state.get("episode_num", 0))
    model._last_obs = None  # the sims restart the interrupted episodes
    th.set_rng_state(th.from_numpy(np.ascontiguousarray(torch_state, dtype=np.uint8)))
    if cuda is not None and th.cuda.is_available() and len(cuda) == th.cuda.device_count():
        th.cuda.set_rng_state_all([th.from_numpy(np.ascontiguousarray(c, dtype=np.uint8)) for c in cuda])
    np.random.set_state(numpy_state)  # noqa: NPY002
    if python_state is not None:
        random.setstate(python_state)
    model.action_space.np_random.bit_generator.state = state["action_space_rng"]
    model.ape2_rng.bit_generator.state = state["ape2_rng"]
    if "dagger_rng" in state and getattr(model, "dagger_rng", None) is not None:
        model.dagger_rng.bit_generator.state = state["dagger_rng"]
        rows = state.get("actor_rows")
        model._actor_rows = None if rows is None else np.array(rows, dtype=bool)
        model.family_counts = None  # the interrupted episodes restart
    return state


def save_replay(buffer: Any, path: Path, labels: np.ndarray | None = None) -> None:
    """The filled part of an SB3 ``ReplayBuffer`` as ``.npz`` (the allocation is not written),
    with ``labels`` (APE2's choice per transition, shaped as the actions) when given."""
    filled = buffer.buffer_size if buffer.full else buffer.pos
    arrays = {
        name: getattr(buffer, name)[:filled]
        for name in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
    }
    if labels is not None:
        arrays["labels"] = labels[:filled]
    with open(path, "wb") as handle:
        np.savez(handle, pos=buffer.pos, full=buffer.full, **arrays)


def load_replay(buffer: Any, path: Path, labels: np.ndarray | None = None) -> None:
    """Fill an SB3 ``ReplayBuffer`` of the same shape from :func:`save_replay`'s file, and
    ``labels`` (in place) from the file's labels when given.  Each array of the file may
    declare at most the size of the buffer's (checked before any is inflated); a missing,
    torn or misfit file is one ``ValueError`` that says what to do."""
    path = Path(path)
    if not os.path.lexists(path):
        raise ValueError(f"checkpoint {path.parent} has no {path.name} (deleted?): {CANNOT_RESUME}")
    names = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
    caps = {name: getattr(buffer, name).nbytes + 4096 for name in names}
    if labels is not None:
        caps["labels"] = labels.nbytes + 4096
    try:
        with open_npz(path, "replay buffer", limit="replay", entry_limit=4096, entry_limits=caps) as data:
            filled = len(data["actions"])
            if filled > buffer.buffer_size or data["actions"].shape[1:] != buffer.actions.shape[1:]:
                raise ValueError(f"replay file {path} does not fit the model's buffer")
            missing_labels = labels is not None and "labels" not in data.files
            if not missing_labels:
                for name in names:
                    getattr(buffer, name)[:filled] = data[name]
                if labels is not None:
                    labels[:filled] = data["labels"]
                buffer.pos = int(data["pos"])
                buffer.full = bool(data["full"])
    except (OSError, ValueError, KeyError, TypeError, *ZIP_ERRORS) as error:
        raise ValueError(f"replay buffer {path} is unreadable: {error}; {CANNOT_RESUME}") from None
    if missing_labels:
        raise ValueError(
            f"replay file {path} holds no APE2 labels, which this run's actor_distill needs "
            "(it was written by a run without it): resume with the config it was started with"
        )
