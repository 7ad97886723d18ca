"""Overlapped training: APE2-TD3's gradient steps in a learner process while this process
collects (``TrainConfig.overlap``, ``uavfire train --overlap``).

SB3's loop stays in the collecting process: the env, the action choice (APE2's candidates
scored by the critics, or Gaussian noise), the replay buffer, the callbacks and the checkpoints.
Where it would run ``train(gradient_steps)`` it hands the steps to :class:`OverlappedLearner`,
which sends them, every :data:`HAND_OVER_STEPS` steps and with the replay rows written
meanwhile, down a pipe to a learner process holding its own copy of the model (networks,
targets, Adam states, replay buffer), and goes on collecting at once.  The learner runs the
steps (the lean update, or SB3's) and publishes the actor's and critics' weights into shared
memory after each hand-over; the collector copies the newest into its networks at its next
hand-over, so it acts and scores with weights a few gradient steps old.  An actor-learner split
in the manner of Ape-X (Horgan et al. 2018) on one machine, with a bounded lag instead of a
queue: the collector waits when the learner is more than :data:`MAX_LAG` gradient steps behind,
so the schedule's ratio of gradient steps to collected steps is kept exactly.

What it gives up: bit-for-bit equality with the synchronous loop (the collector's weights are
a few steps old, the learner's batch draws come from its own generator), so a seeded run is
reproducible only synchronously.  A checkpoint first brings the whole learner state back
(:meth:`OverlappedLearner.sync`), so saving, resuming and the model files are unchanged.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import signal
import time
import traceback
from typing import Any

import numpy as np
import torch as th

MAX_LAG = 300
"""Gradient steps the learner may be behind the collector's requests (one episode's top-up of
``min_updates_per_episode``) before the collector waits."""
HAND_OVER_STEPS = 8
"""Gradient steps the collector gathers before it hands them (and the rows stored meanwhile)
to the learner in one message: one pipe message and one weight copy per this many team steps
instead of per step."""
START_TIMEOUT_S = 300.0
"""How long a request for the learner's state waits for its answer."""
REPLAY_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def _shared_params(model: Any) -> list[th.Tensor]:
    """The parameters the collector acts and scores with: the actor's, then the critics'."""
    return [*model.actor.parameters(), *model.critic.parameters()]


def _learner_state(model: Any) -> dict[str, Any]:
    return {
        "policy": model.policy.state_dict(),
        "actor_optimizer": model.actor.optimizer.state_dict(),
        "critic_optimizer": model.critic.optimizer.state_dict(),
        "n_updates": int(model._n_updates),
    }


def _load_learner_state(model: Any, state: dict[str, Any]) -> None:
    model.policy.load_state_dict(state["policy"])
    model.actor.optimizer.load_state_dict(state["actor_optimizer"])
    model.critic.optimizer.load_state_dict(state["critic_optimizer"])
    model._n_updates = int(state["n_updates"])


class OverlappedLearner:
    """The collector's side of an overlapped run of ``model`` (an ``APE2TD3``): starts the
    learner process with the model's state and replay buffer; :meth:`request` hands it gradient
    steps, :meth:`sync` brings its state back, :meth:`close` stops it."""

    def __init__(self, model: Any, config: Any) -> None:
        context = multiprocessing.get_context("spawn")  # torch's thread pools do not survive a fork
        self.model = model
        self.params = _shared_params(model)
        self.sizes = [p.numel() for p in self.params]
        self.weights = context.RawArray(ctypes.c_float, sum(self.sizes))
        self.losses = context.RawArray(ctypes.c_double, 4)  # actor sum, count, critic sum, count
        self.counters = context.RawArray(ctypes.c_longlong, 2)  # publication version, steps done
        self.conn, child = context.Pipe()
        buffer = model.replay_buffer
        layout = {
            "config": config,
            "observation_size": int(model.observation_space.shape[0]),
            "rows": int(model.n_envs),
            "buffer_size": int(buffer.buffer_size * buffer.n_envs),
            "threads": int(th.get_num_threads()),
        }
        self.process = context.Process(
            target=_learner_main,
            args=(child, self.weights, self.losses, self.counters, layout),
            name="uavfire-learner",
            daemon=True,
        )
        self.process.start()
        child.close()
        self.requested = int(model._n_updates)
        self.owed = 0
        self.counters[1] = self.requested
        self.sent_pos, self.sent_full = 0, False
        self.seen_version = 0
        self.published_losses = np.zeros(4)
        self.taken_losses = np.zeros(4)
        self._send(("start", _learner_state(model), *self._new_rows()))
        self._receive()  # the learner has imported, built the model and taken the state

    # ------------------------------------------------------------ the collector's calls
    def request(self, gradient_steps: int) -> None:
        """Owe the learner ``gradient_steps``; once :data:`HAND_OVER_STEPS` are owed, hand
        them over with the rows stored since the last hand-over and take the newest published
        weights; wait while the learner is too far behind."""
        self.requested += int(gradient_steps)
        self.owed += int(gradient_steps)
        if self.owed < HAND_OVER_STEPS:
            return
        self._hand_over()
        self.pull_weights()
        if self.requested - self.counters[1] > MAX_LAG:
            while self.requested - self.counters[1] > MAX_LAG:
                self._check_alive()
                time.sleep(2e-4)
            self.pull_weights()

    def _hand_over(self) -> None:
        self._send(("steps", self.owed, *self._new_rows()))
        self.owed = 0

    def pull_weights(self) -> bool:
        """Copy the learner's newest published actor and critic weights into the collector's
        networks (a seqlock: a copy torn by a publication under way is dropped); True when new
        weights were taken."""
        version = self.counters[0]
        if version == self.seen_version or version % 2:
            return False
        flat = np.frombuffer(self.weights, dtype=np.float32).copy()
        losses = np.frombuffer(self.losses, dtype=np.float64).copy()
        if self.counters[0] != version:
            return False
        self.seen_version = version
        self.published_losses = losses
        offset = 0
        with th.no_grad():
            for param, size in zip(self.params, self.sizes):
                param.copy_(th.from_numpy(flat[offset : offset + size]).view_as(param))
                offset += size
        return True

    def take_losses(self) -> dict[str, float]:
        """Mean actor and critic loss of the steps published since the last call (NaN: none)."""
        self.pull_weights()
        totals = self.published_losses
        new, self.taken_losses = totals - self.taken_losses, totals.copy()
        return {
            "actor_loss": new[0] / new[1] if new[1] else float("nan"),
            "critic_loss": new[2] / new[3] if new[3] else float("nan"),
        }

    def sync(self) -> None:
        """Wait for every requested step, then load the learner's whole state (networks,
        targets, Adam states, update count) into the collector's model."""
        self._hand_over()
        self._send(("state",))
        kind, payload = self._receive()
        _load_learner_state(self.model, payload)
        self.pull_weights()

    def close(self, *, sync: bool = True) -> None:
        """Stop the learner (after bringing its state back unless ``sync`` is False)."""
        try:
            if sync and self.process.is_alive():
                self.sync()
            if self.process.is_alive():
                try:
                    self._send(("stop",))
                except RuntimeError:  # it is going anyway; do not hide what brought us here
                    pass
        finally:
            self.process.join(timeout=30)
            if self.process.is_alive():
                self.process.terminate()
                self.process.join(timeout=10)
            self.conn.close()

    # ------------------------------------------------------------ plumbing
    def _new_rows(self) -> tuple[np.ndarray, dict[str, np.ndarray], int, bool]:
        """The replay positions written since the last call, their rows (and APE2 labels), and
        the buffer's position and fullness."""
        buffer = self.model.replay_buffer
        pos, full, size = int(buffer.pos), bool(buffer.full), int(buffer.buffer_size)
        if (pos, full) == (self.sent_pos, self.sent_full):
            index = np.zeros(0, dtype=np.int64)
        elif full != self.sent_full or pos < self.sent_pos:  # wrapped past the end
            index = np.arange(self.sent_pos, pos + size) % size
        else:
            index = np.arange(self.sent_pos, pos)
        rows = {name: getattr(buffer, name)[index] for name in REPLAY_ARRAYS}
        labels = getattr(self.model, "label_actions", None)
        if labels is not None:
            rows["labels"] = labels[index]
        self.sent_pos, self.sent_full = pos, full
        return index, rows, pos, full

    def _send(self, message: tuple) -> None:
        try:
            self.conn.send(message)
        except (BrokenPipeError, ConnectionResetError, EOFError):
            self._check_alive()
            raise RuntimeError("the learner process closed its pipe") from None

    def _receive(self) -> tuple[str, Any]:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not self.conn.poll(0.05):
            self._check_alive()
            if time.monotonic() > deadline:
                raise RuntimeError(f"the learner process did not answer in {START_TIMEOUT_S:.0f} s")
        kind, payload = self.conn.recv()
        if kind == "error":
            raise RuntimeError(f"the learner process failed:\n{payload}")
        return kind, payload

    def _check_alive(self) -> None:
        if self.process.is_alive():
            return
        reason = f"exit code {self.process.exitcode}"
        try:
            if self.conn.poll():
                kind, payload = self.conn.recv()
                if kind == "error":
                    reason = payload
        except (EOFError, OSError):
            pass
        raise RuntimeError(f"the learner process stopped ({reason})")


def _learner_main(conn: Any, weights: Any, losses: Any, counters: Any, layout: dict[str, Any]) -> None:
    """The learner process: a model of ``layout["config"]`` on the collector's spaces, fed by
    the collector's messages (``start``, ``steps``, ``state``, ``replay``, ``stop``) in order; it ends on
    ``stop`` or when the collector's end of the pipe closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the collector decides when the run stops
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        _serve(conn, weights, losses, counters, layout)
    except (EOFError, BrokenPipeError, ConnectionResetError):
        return  # the collector is gone
    except BaseException:
        try:
            conn.send(("error", traceback.format_exc()))
        except (BrokenPipeError, OSError):
            pass
        raise SystemExit(1) from None


def _serve(conn: Any, weights: Any, losses: Any, counters: Any, layout: dict[str, Any]) -> None:
    from stable_baselines3.common.logger import configure

    from uavfire.agents.vec_env import SpacesVecEnv
    from uavfire.models.files import build_model

    th.set_num_threads(layout["threads"])
    config = layout["config"]
    env = SpacesVecEnv(layout["observation_size"], layout["rows"])
    model = build_model(config.replace(device="cpu"), env, buffer_size=layout["buffer_size"])
    model.set_logger(configure(None, []))
    params = _shared_params(model)
    flat_weights = np.frombuffer(weights, dtype=np.float32)
    flat_losses = np.frombuffer(losses, dtype=np.float64)
    totals = np.zeros(4)
    buffer = model.replay_buffer

    def store(index: np.ndarray, rows: dict[str, np.ndarray], pos: int, full: bool) -> None:
        for name in REPLAY_ARRAYS:
            getattr(buffer, name)[index] = rows[name]
        if "labels" in rows:
            model.label_actions[index] = rows["labels"]
        buffer.pos, buffer.full = pos, full

    def publish() -> None:
        counters[0] += 1  # odd: a publication under way
        offset = 0
        for param in params:
            size = param.numel()
            flat_weights[offset : offset + size] = param.detach().reshape(-1).numpy()
            offset += size
        flat_losses[:] = totals
        counters[0] += 1

    kind, state, *rows = conn.recv()
    assert kind == "start", kind
    _load_learner_state(model, state)
    store(*rows)
    # the learner's batch draws: its own stream, fixed by the run's seed and where it starts
    np.random.seed((int(config.seed) * 1_000_003 + model._n_updates) % 2**32)  # noqa: NPY002
    th.manual_seed(int(config.seed) * 1_000_003 + model._n_updates + 1)
    publish()
    conn.send(("ready", None))
    while True:
        message = conn.recv()
        kind = message[0]
        if kind == "steps":
            steps = message[1]
            store(*message[2:])
            if steps:
                model.train(gradient_steps=steps, batch_size=model.batch_size)
                taken = model.take_loss_totals()
                for i, name in enumerate(("actor_loss", "critic_loss")):
                    total, count = taken[name]
                    totals[2 * i] += total
                    totals[2 * i + 1] += count
                counters[1] += steps
            if not conn.poll():
                publish()
        elif kind == "state":
            publish()
            conn.send(("state", _learner_state(model)))
        elif kind == "replay":  # for checks: the learner's replay arrays and position
            replay = {name: getattr(buffer, name).copy() for name in REPLAY_ARRAYS}
            conn.send(("replay", {**replay, "pos": int(buffer.pos), "full": bool(buffer.full)}))
        elif kind == "stop":
            return
        else:
            raise ValueError(f"unknown message {kind!r}")
