"""The training loop: APE2-TD3 (or plain TD3) over the curriculum, into a run folder
(``uavfire train --scenario N``, ``uavfire.cli.train``).

The run folder (``--out``, default ``runs/<scenario>-<timestamp>``) and each file in it are
described once, in the documentation's "Run folders" page (``docs/run-folders.md``); what
the command runs after the training (model choice, figures, video) runs in the run's lock
and log as ``Trainer.train``'s ``then`` (``uavfire train``'s is ``uavfire.cli.train.finish_run``).

A checkpoint is written every ``checkpoint_every`` episodes and at the end, each into a
temporary folder that is then renamed, and ``LATEST`` is replaced atomically after it: a
run killed at any moment loses at most the episodes since its last checkpoint.
``--resume`` loads the latest checkpoint (model, optimisers, replay buffer, reward
normalisers, curriculum, episode counter, RNG states) and cuts ``metrics.csv`` back to it.

Checkpoints are written between episodes, after SB3's rollout and before its update of that
step (the resumed run runs that update first), so that a run resumed from any checkpoint
writes the very rows (rewards, losses, counters; all but ``wall_time_s``) of the run never
interrupted, with ``num_envs`` 1 (with more simulators the episodes under way in the others
are drawn again).  A first SIGINT or SIGTERM finishes the episode under way (at most
``max_steps`` steps), checkpoints and exits 130/143; a second stops after the current step,
checkpointed mid-episode (resumable, but not bit-for-bit).  A failed start removes what it
created: the folders, or the files it added to an existing one.
"""

from __future__ import annotations

import csv
import logging
import math
import os
import shutil
import signal
import sys
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from uavfire.errors import Interrupted, UserError
from uavfire.fileio import atomic_write_text
from uavfire.models.config import TrainConfig, save_yaml
from uavfire.models.files import build_model, load_model, make_vec_env, save_model
from uavfire.reward import TERMS
from uavfire.training.checkpoints import (
    RunLock,
    latest_checkpoint,
    load_replay,
    load_state,
    save_replay,
    save_state,
)
from uavfire.training.metrics import METRIC_COLUMNS, SHARE_COLUMNS, metrics_row, recent_rows, truncate_metrics

log = logging.getLogger("uavfire.train")

ROLLING = 20  # episodes in the progress bar's rolling success rate and reward (paper: 20)


class _TqdmHandler(logging.Handler):
    def emit(self, record: logging.LogRecord) -> None:
        from tqdm import tqdm

        tqdm.write(self.format(record), file=sys.stderr)


class Trainer:
    """One training run in one folder."""

    def __init__(self, config: TrainConfig, run_dir: Path, *, resume: bool = False) -> None:
        self.config = config
        self.run_dir = Path(run_dir)
        self.resume = resume
        self.checkpoint_dir = self.run_dir / "checkpoints"
        self.trajectory_dir = self.run_dir / "trajectories"
        self.pending_gradient_steps = 0

    # -------------------------------------------------------------- setup
    def _setup_logging(self) -> None:
        formatter = logging.Formatter("%(asctime)s %(levelname)s %(message)s", "%Y-%m-%d %H:%M:%S")
        self._handlers = [logging.FileHandler(self.run_dir / "train.log"), _TqdmHandler()]
        self._handlers[0].setFormatter(formatter)
        self._handlers[1].setLevel(logging.WARNING)
        self._handlers[1].setFormatter(logging.Formatter("uavfire train: %(levelname)s: %(message)s"))
        for handler in self._handlers:
            log.addHandler(handler)
        log.setLevel(logging.INFO)
        log.propagate = False

    def _teardown_logging(self) -> None:
        for handler in self._handlers:
            log.removeHandler(handler)
            handler.close()

    def _make_env(self) -> Any:
        return make_vec_env(self.config, curriculum=self.config.level)

    def _make_model(self, env: Any) -> Any:
        return build_model(self.config, env)

    # -------------------------------------------------------------- main
    def train(self, then: Callable[[Any], None] | None = None) -> Path:
        """Run (or continue) the schedule, then ``then(model)`` (what the command does after the
        training: the choice of the best model, the figures, the video), still in the run
        folder's lock and with its log; returns the run folder."""
        import torch as th
        from stable_baselines3.common.logger import configure

        c = self.config
        # the outermost folder this start creates (``--out a/b/run`` may create ``a``)
        created = next((p for p in reversed((self.run_dir, *self.run_dir.parents)) if not p.exists()), None)
        try:
            self.run_dir.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            if created is not None:
                shutil.rmtree(created, ignore_errors=True)
            reason = error.strerror or error
            raise UserError(f"cannot create the run folder {self.run_dir}: {reason}") from None
        before = set() if created is not None else {p.name for p in self.run_dir.iterdir()}
        lock = RunLock(self.run_dir)
        try:
            lock.acquire()
        except UserError:
            self._remove_new(created, before)
            raise
        self._setup_logging()
        started = False
        try:
            th.set_num_threads(c.torch_threads)
            if c.device == "cuda" and not th.cuda.is_available():
                raise UserError("--device cuda, but torch sees no CUDA device")
            env = self._make_env()
            if self.resume:
                model, start_episode, elapsed = self._load(env)
            else:
                model, start_episode, elapsed = self._make_model(env), 0, 0.0
                self._truncate_metrics(0)
            save_yaml(c, self.run_dir / "config.yaml")  # once the run is sure to start
            model.set_logger(configure(str(self.run_dir / "tensorboard"), ["tensorboard"]))
            self.model, self.env = model, env
            log.info(
                "%s scenario %d from episode %d to %d (%s, %s)",
                "resuming" if self.resume else "training",
                c.scenario,
                start_episode,
                c.episodes,
                "APE2" if c.ape2 else "Gaussian TD3",
                model.device,
            )
            started = True
            if start_episode < c.episodes:
                self._learn(model, env, start_episode, elapsed)
            else:
                log.info("nothing to do: %d episodes already trained", start_episode)
            if then is not None:
                then(model)
        except BaseException:
            if not started:  # a failed start leaves nothing behind
                self._teardown_logging()
                lock.release()
                self._remove_new(created, before)
            raise
        finally:
            self._teardown_logging()
            lock.release()
        return self.run_dir

    def _remove_new(self, created: Path | None, before: set[str]) -> None:
        """Undo a failed start: the folders it created, or what it added to an existing one."""
        if created is not None:
            shutil.rmtree(created, ignore_errors=True)
            return
        for path in self.run_dir.iterdir():
            if path.name not in before:
                if path.is_dir() and not path.is_symlink():
                    shutil.rmtree(path, ignore_errors=True)
                else:
                    path.unlink(missing_ok=True)

    def _learn(self, model: Any, env: Any, start_episode: int, elapsed: float) -> None:
        from tqdm import tqdm

        c = self.config
        metrics = open(self.run_dir / "metrics.csv", "a", newline="")  # noqa: SIM115 - closed below
        started = time.perf_counter() - elapsed
        rows = recent_rows(self.run_dir / "metrics.csv", ROLLING)
        bar = tqdm(total=c.episodes, initial=start_episode, unit="ep", dynamic_ncols=True, file=sys.stderr)
        signalled: list[int] = [0, 0]  # the last signal's number, signals received
        callback = EpisodeCallback(self, model, env, start_episode, started, metrics, rows, bar, signalled)
        budget = (c.episodes - start_episode + 1) * c.max_steps * env.num_envs * 2
        previous = _catch_stop_signals(signalled)
        try:
            if c.overlap:
                from uavfire.training.overlap import OverlappedLearner

                if model.device.type != "cpu":
                    raise UserError(f"--overlap runs its learner on the CPU; this run is on {model.device}")
                model.overlap = OverlappedLearner(model, c)
            if self.resume and self.pending_gradient_steps:
                # the update SB3's loop was about to run when the checkpoint was written
                model.train(gradient_steps=self.pending_gradient_steps, batch_size=model.batch_size)
            model.learn(budget, callback=callback, log_interval=None, reset_num_timesteps=not self.resume)
        finally:
            try:
                if getattr(model, "overlap", None) is not None:
                    model.overlap.close(sync=sys.exc_info()[0] is None)
                    model.overlap = None
            finally:
                for number, handler in previous.items():
                    signal.signal(number, handler)
                bar.close()
                metrics.close()
        if signalled[1]:
            name = signal.Signals(signalled[0]).name
            log.info("stopped by %s; checkpoint %s", name, callback.saved)
            raise Interrupted(
                f"stopped by {name}: checkpoint {callback.saved}; continue with "
                f"uavfire train --out {self.run_dir} --resume",
                signalled[0],
            )
        if not callback.stop:
            raise RuntimeError(f"training stopped early after {env.episodes_completed} episodes")
        self.wall_time_s = time.perf_counter() - started
        log.info("trained %d episodes in %.0f s", c.episodes, self.wall_time_s)
        if getattr(model, "_n_updates", None) == 0:
            log.warning(
                "no gradient step: the random warm-up never ended (%d rows collected < learning_starts "
                "%d in %d episodes); the models are the initialised network — lower learning_starts "
                "or train more episodes",
                model.num_timesteps,
                model.learning_starts,
                c.episodes,
            )

    # -------------------------------------------------------------- per episode
    def _log_tensorboard(self, model: Any, row: dict[str, Any]) -> None:
        for name in ("reward", "length", "success", "distance_to_fire", "fires_seen", "tiles_viewed"):
            model.logger.record(f"episode/{name}", float(row[name]))
        model.logger.record("episode/curriculum_level", row["curriculum_level"])
        for name in TERMS:
            model.logger.record(f"reward/{name}", row[f"reward_{name}"])
        for name in ("actor_loss", "critic_loss"):
            if not math.isnan(row[name]):
                model.logger.record(f"losses/{name}", row[name])
        for name in SHARE_COLUMNS:
            if row[name] != "":
                model.logger.record(f"selection/{name}", row[name])
        model.logger.dump(step=row["episode"])

    def _save_trajectory(self, episode: int, summary: Any) -> None:
        self.trajectory_dir.mkdir(exist_ok=True)
        np.savez(
            self.trajectory_dir / f"episode_{episode:05d}.npz",
            episode=episode,
            positions=summary.positions,
            fire_centers=summary.fire_centers,
            fire_radius=summary.fire_radius,
            arena_size=np.asarray(self.env.sims[0].physics.arena_size, dtype=np.float64),
            success=summary.success,
            crash=str(summary.crash or ""),
        )

    # -------------------------------------------------------------- checkpoints
    def _checkpoint(self, model: Any, env: Any, episode: int, elapsed: float) -> Path:
        self.checkpoint_dir.mkdir(exist_ok=True)
        name = f"ep-{episode:05d}"
        final = self.checkpoint_dir / name
        temporary = self.checkpoint_dir / f".{name}.tmp"
        shutil.rmtree(temporary, ignore_errors=True)
        temporary.mkdir()
        if getattr(model, "overlap", None) is not None:
            model.overlap.sync()  # the learner process's networks, targets and optimizers
        save_model(model, temporary / "model.zip", self.config)
        save_replay(model.replay_buffer, temporary / "replay.npz", getattr(model, "label_actions", None))
        pending = model.gradient_steps if model.num_timesteps > model.learning_starts else 0
        save_state(temporary, model, env, episode, elapsed, pending_gradient_steps=pending)
        shutil.rmtree(final, ignore_errors=True)
        os.replace(temporary, final)
        atomic_write_text(self.checkpoint_dir / "LATEST", name + "\n")
        self._keep_model(final / "model.zip", name)
        for old in self.checkpoint_dir.glob("ep-*"):
            if old.name != name:
                shutil.rmtree(old, ignore_errors=True)
        log.info("checkpoint %s (%.0f s)", final, elapsed)
        return final

    def _keep_model(self, model_zip: Path, name: str) -> None:
        """Keep every checkpoint's policy as ``RUN/models/ep-N.zip`` (a self-contained model
        file, ~450 kB with 64 × 64 nets): only the last checkpoint keeps its replay buffer and
        state, and a late collapse of the policy must not take the earlier ones with it."""
        models = self.run_dir / "models"
        models.mkdir(exist_ok=True)
        temporary = models / f".{name}.zip.tmp"
        shutil.copyfile(model_zip, temporary)
        os.replace(temporary, models / f"{name}.zip")

    def _load(self, env: Any) -> tuple[Any, int, float]:
        folder = latest_checkpoint(self.run_dir)
        if folder is None:
            raise UserError(f"no checkpoint to resume from in {self.checkpoint_dir}")
        model = load_model(folder / "model.zip", self.config, env, device=self.config.device)
        load_replay(model.replay_buffer, folder / "replay.npz", getattr(model, "label_actions", None))
        state = load_state(folder, model, env)
        self.pending_gradient_steps = int(state.get("pending_gradient_steps", 0))
        episode = int(state["episode"])
        self._truncate_metrics(episode)
        for path in self.trajectory_dir.glob("episode_*.npz"):
            if int(path.stem.split("_")[1]) >= episode:
                path.unlink()
        log.info("resumed from %s at episode %d", folder, episode)
        return model, episode, float(state["elapsed_s"])

    def _truncate_metrics(self, episode: int) -> None:
        """Keep the header and the rows of episodes < ``episode`` (written atomically)."""
        torn = truncate_metrics(self.run_dir / "metrics.csv", episode)
        if torn:
            log.warning("metrics.csv: dropped %d torn row(s) (a kill mid-write); those episodes rerun", torn)


def _catch_stop_signals(signalled: list) -> dict:
    """Record SIGINT/SIGTERM in ``signalled`` (the last number, and a count) instead of dying
    (the training loop then checkpoints and stops); returns the handlers to restore.  Outside the main thread
    signals cannot be caught, and nothing is installed."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}

    def record(number: int, frame: Any) -> None:
        signalled[0] = number
        signalled[1] += 1

    previous = {}
    for number in (signal.SIGINT, signal.SIGTERM):
        previous[number] = signal.signal(number, record)
    return previous


class EpisodeCallback(BaseCallback):
    """The SB3 callback of a :class:`Trainer`'s run: each finished episode's ``metrics.csv``
    row, TensorBoard scalars, trajectory and progress bar; the gradient steps an episode is
    still owed (``min_updates_per_episode``); the checkpoints, written between a rollout and
    SB3's update of it; the stop after a SIGINT / SIGTERM.

    ``started`` is the run's start on ``time.perf_counter``'s clock (earlier sessions'
    training time included), ``metrics`` the open ``metrics.csv``, ``rows`` its last
    :data:`ROLLING` rows (the progress bar's rolling rates start from them), ``signalled`` the
    list ``_catch_stop_signals`` fills (the last signal's number, signals received)."""

    def __init__(
        self,
        trainer: Trainer,
        model: Any,
        env: Any,
        start_episode: int,
        started: float,
        metrics: TextIO,
        rows: list[dict[str, str]],
        bar: Any,
        signalled: list[int],
    ) -> None:
        super().__init__()
        self.trainer = trainer
        self.config = trainer.config
        self.learner = model
        self.vec_env = env
        self.started = started
        self.metrics = metrics
        self.writer = csv.DictWriter(metrics, fieldnames=METRIC_COLUMNS)
        if metrics.tell() == 0:
            self.writer.writeheader()
        self.recent_success = deque((row["success"] == "1" for row in rows), maxlen=ROLLING)
        self.recent_reward = deque((float(row["reward"]) for row in rows), maxlen=ROLLING)
        self.bar = bar
        self.signalled = signalled
        self.stop = False
        self.saved: Path | None = None
        self.last_checkpoint = start_episode
        self.updates_mark = model._n_updates
        self.signals_seen = 0
        self.episodes_at_signal = 0

    def _on_step(self) -> bool:
        if self.stop:
            return False
        finished = self.vec_env.pop_episode_summaries()
        if finished:
            self._write(finished)
        return self._carry_on()

    def _write(self, finished: list) -> None:
        model, env, c = self.learner, self.vec_env, self.config
        self._top_up_updates(len(finished))
        losses = model.pop_losses()
        base = env.episodes_completed - len(finished)
        for offset, summary in enumerate(finished):
            episode = base + offset
            if episode >= c.episodes:
                break
            shares, flown = (None, None)
            if hasattr(model, "take_episode_shares"):
                shares, flown = model.take_episode_shares(summary.sim)
            row = metrics_row(
                episode,
                summary,
                losses,
                model.num_timesteps,
                time.perf_counter() - self.started,
                shares,
                flown,
            )
            self.writer.writerow(row)
            self.trainer._log_tensorboard(model, row)
            if episode % c.trajectory_every == 0 or episode == c.episodes - 1:
                self.trainer._save_trajectory(episode, summary)
            self.recent_success.append(summary.success)
            self.recent_reward.append(summary.reward)
            self.bar.update(1)
            self.bar.set_postfix(
                level=summary.curriculum_level,
                success=f"{np.mean(self.recent_success):.0%}",
                reward=f"{np.mean(self.recent_reward):.1f}",
                refresh=False,
            )
        self.metrics.flush()

    def _carry_on(self) -> bool:
        """After a first SIGINT/SIGTERM the episode under way is finished (the checkpoint
        is then written between episodes, in ``_on_rollout_end``); after a second the run
        stops after this step, checkpointed mid-episode."""
        env, c, signalled = self.vec_env, self.config, self.signalled
        if signalled[1] == self.signals_seen:
            return True
        if self.signals_seen == 0:
            self.episodes_at_signal = env.episodes_completed
            log.warning(
                "%s: finishing the episode under way (at most %d steps), then checkpointing; "
                "send it again to stop after this step",
                signal.Signals(signalled[0]).name,
                c.max_steps,
            )
        self.signals_seen = signalled[1]
        if self.signals_seen < 2:
            return True
        done = min(env.episodes_completed, c.episodes)
        log.warning(
            "second %s: stopping mid-episode; the resumed run redraws episode %d "
            "(it will not match an uninterrupted run exactly)",
            signal.Signals(signalled[0]).name,
            done,
        )
        self.saved = self.trainer._checkpoint(self.learner, env, done, time.perf_counter() - self.started)
        self.stop = True
        return False

    def _top_up_updates(self, episodes: int) -> None:
        """Run the gradient steps these episodes are still owed (``min_updates_per_episode``)."""
        model, c = self.learner, self.config
        if model.num_timesteps <= model.learning_starts or c.min_updates_per_episode == 0:
            self.updates_mark = model._n_updates
            return
        owed = episodes * c.min_updates_per_episode - (model._n_updates - self.updates_mark)
        if owed > 0:
            model.train(gradient_steps=owed, batch_size=model.batch_size)
            model.policy.set_training_mode(False)
        self.updates_mark = model._n_updates

    def _on_rollout_end(self) -> None:
        """Checkpoints are written here, between a rollout and SB3's update of it."""
        env, c = self.vec_env, self.config
        done = min(env.episodes_completed, c.episodes)
        if self.stop or done == self.last_checkpoint:
            return
        finishing = self.signals_seen > 0 and env.episodes_completed > self.episodes_at_signal
        if done >= c.episodes or done - self.last_checkpoint >= c.checkpoint_every or finishing:
            elapsed = time.perf_counter() - self.started
            self.saved = self.trainer._checkpoint(self.learner, env, done, elapsed)
            self.last_checkpoint = done
            self.stop = done >= c.episodes or finishing
