"""APE2-TD3: SB3's TD3 with Augmented Policy Exploration and Evaluation.

Paper, "Policy and Candidate Selection": per drone row the actor proposes an action;
candidates are that action, copies with Gaussian noise at several fixed (never
annealed) levels, and fire-directed heuristic actions (toward the nearest known fire
when farther than the optimal distance, away from it when nearer or inside the safety
margin, with a patrol component around it).
Each candidate's score is

    predicted immediate reward + mean over the critics of Q(s, a) − energy_coef · ‖a − a_prev‖²

and the best is executed; the executed action is what the replay buffer stores.

Only two hooks change: ``APE2TD3._sample_action`` (training) and
``APE2Policy._predict`` (evaluation with ``selection="ape2"``).  The gradient update is SB3's
``train()`` maths — twin critics, clipped double-Q targets, delayed actor, target smoothing —
run by the lean update of ``uavfire.agents.lean_td3`` (``lean=False``: SB3's own ``train()``);
``train`` also keeps its losses so the trainer can log them per episode.

The immediate-reward predictor is a candidate scorer
``(observations (B, D), candidates (B, C, 3)) → (B, C)``; ``FireTeamVecEnv`` provides one
(``predict_immediate_reward``) and :func:`candidate_predictor` adapts a per-row predictor
such as ``FireTeamEnv.reward_predictor``.  The heuristic and search candidates read the fire
geometry (arena size, fire radius, box half-extent, optimal distance, safety margin) from a
``geometry`` object given beside the scorer (an ``ImmediateRewardPredictor``), so the agent
never reaches into a simulator; without one, settings that ask for those candidates are an
error.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import TD3
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.td3.policies import TD3Policy

from uavfire.agents.lean_td3 import LeanMLP, lean_train
from uavfire.observation import COVERAGE_SECTORS, decode
from uavfire.reward import scouts

CandidateScorer = Callable[[np.ndarray, np.ndarray], np.ndarray]
SELECTIONS = ("actor", "ape2")
FAMILIES = ("actor", "scaled", "noisy", "heuristic", "search")
"""Candidate families, in candidate order: the actor's action, its scaled copies, its noisy
copies, the fire heuristics, the search candidates (``build_candidates``)."""

# Heuristic candidates: a proportional approach to the optimal distance d* plus a patrol
# (tangential) component.  The drone tracks its velocity setpoint with a ~0.5 s lag and
# brakes at under 7 m/s², so a full-speed dash at the fire overshoots by metres: the
# radial command closes only a fraction of the gap per step (measured in
# scenarios 5 and 6: closing 5–15 % per step settles at d* without a crash, 50 % hits the
# fire).  Each entry: (fraction of the gap closed per step, tangential command).
HEURISTIC_APPROACH = ((0.10, 0.0), (0.15, 0.3), (0.15, -0.3), (0.05, 0.0))
RETREAT_COMMAND = 0.5
"""Radial command away from the fire inside the safety margin (normalised units)."""
NUM_HEURISTICS = 4
SEARCH_COMMAND = 0.8
"""Speed of the search candidates (normalised): 0.8 m a step at the default timescale, past
the movement bonus's 0.75 m, and a stopping distance (~1.5 m) inside the 3 m sensor range,
so a fire found while searching can still be stopped short of."""
SEARCH_ALTITUDE_BAND = 2.0
"""m: a search candidate flying this close to the floor or the ceiling also climbs or sinks
back out of that band (the edge penalty's margin is 1 m)."""
NUM_SEARCH = 4
NUM_FRONTIER = 2
"""Search candidates added with the coverage input: toward the freshest and next freshest
sector of its nearest ring, and one toward the freshest of a second ring
(:func:`search_candidates`)."""


def search_count(spec: Any) -> int:
    """How many search candidates :func:`search_candidates` builds for observations of ``spec``."""
    if not spec.observe_coverage:
        return NUM_SEARCH
    return NUM_SEARCH + NUM_FRONTIER + (spec.coverage_rings - 1)


@dataclass(frozen=True)
class APE2Settings:
    """Candidate generation and scoring (the paper gives no numbers; these are choices)."""

    noise_sigmas: tuple[float, ...] = (0.1, 0.2, 0.4)
    """Fixed Gaussian noise levels on the actor's action (normalised action units)."""
    draws_per_sigma: int = 2
    """Noisy candidates drawn per level."""
    action_scales: tuple[float, ...] = (0.5, 0.25)
    """Beyond the paper: the actor's action shrunk by these factors.  Noise around a
    saturated actor (±1, clipped) never proposes a slow approach, and a quadrotor needs
    one to stop at the fire instead of in it."""
    energy_coef: float = 0.05
    """Weight of ‖a − a_prev‖² in the score (a_prev: the row's last executed action)."""
    heuristics: bool = True
    """Include the fire-directed heuristic candidates."""
    search: bool = True
    """Beyond the paper: while the team knows no fire, search candidates (toward the arena's
    centre, round it either way, away from the teammate; :func:`search_candidates`).  Without
    them a small unseen fire (scenarios 1, 2, 4) is never found: the actor saturates at a
    constant full command, the team flies into a corner and stays there, and the noisy copies
    of that command never leave it."""

    @property
    def num_candidates(self) -> int:
        return len(self.families(noisy=True))

    def families(self, *, noisy: bool, geometry: bool = True, search: int = NUM_SEARCH) -> np.ndarray:
        """The family index (into :data:`FAMILIES`) of each candidate ``build_candidates``
        builds, in its order; ``noisy``: with the noisy copies (a generator was given);
        ``geometry``: with the heuristic and search candidates (a geometry was given);
        ``search``: how many search candidates (:func:`search_count`)."""
        counts = [
            1,
            len(self.action_scales),
            len(self.noise_sigmas) * self.draws_per_sigma if noisy else 0,
            NUM_HEURISTICS if self.heuristics and geometry else 0,
            search if self.search and geometry else 0,
        ]
        return np.repeat(np.arange(len(FAMILIES)), counts)


def candidate_predictor(predictor: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> CandidateScorer:
    """Adapt a row predictor ``(obs (B, D), actions (B, 3)) → (B,)`` to a candidate scorer."""

    def score(observations: np.ndarray, candidates: np.ndarray) -> np.ndarray:
        count = candidates.shape[1]
        flat = predictor(np.repeat(observations, count, axis=0), candidates.reshape(-1, 3))
        return np.asarray(flat, dtype=np.float64).reshape(-1, count)

    return score


def heuristic_candidates(
    observations: np.ndarray, geometry: Any, seen: Any = None
) -> tuple[np.ndarray, np.ndarray]:
    """Fire-directed candidates (B, 4, 3) and their validity (B,) (False: no fire known).

    ``geometry`` is an ``ImmediateRewardPredictor``: its ``spec`` (the observation spec) decodes
    the observations, and it carries ``step_length`` (3,) (m per step at full command),
    ``fire_radius``, ``box_half_extent``, ``safety_margin`` (m, at the current level) and
    ``config.optimal_distance`` (m).  Radially each
    candidate closes a fraction of the gap to d* per step — toward the fire when farther,
    away when nearer — and retreats at ``RETREAT_COMMAND`` inside the safety margin;
    tangentially it patrols around the fire.  Altitude is held.  ``seen``: the observations
    already decoded, if they are.
    """
    seen = decode(geometry.spec, observations) if seen is None else seen
    step_length = float(np.asarray(geometry.step_length, dtype=np.float64)[0])
    position = seen.position[:, :2]
    fire = seen.nearest_fire[:, :2]
    known = seen.fire_known
    offset = fire - position
    centre_distance = np.linalg.norm(offset, axis=1)
    toward = offset / np.maximum(centre_distance, 1e-9)[:, None]
    around = np.stack([-toward[:, 1], toward[:, 0]], axis=1)
    gap = centre_distance - geometry.fire_radius - geometry.box_half_extent - geometry.config.optimal_distance
    inside = (centre_distance - geometry.fire_radius - geometry.box_half_extent) < geometry.safety_margin
    table = np.asarray(HEURISTIC_APPROACH)
    radial = np.clip(table[None, :, 0] * gap[:, None] / step_length, -1.0, 1.0)  # (B, 4)
    radial = np.where(inside[:, None], -RETREAT_COMMAND, radial)
    planar = radial[..., None] * toward[:, None, :] + table[None, :, 1, None] * around[:, None, :]
    planar /= np.maximum(np.linalg.norm(planar, axis=2, keepdims=True), 1.0)
    candidates = np.concatenate([planar, np.zeros(planar.shape[:2] + (1,))], axis=2)
    return candidates, known


def search_candidates(
    observations: np.ndarray, geometry: Any, seen: Any = None
) -> tuple[np.ndarray, np.ndarray]:
    """Search candidates (B, :func:`search_count`, 3) and their validity (B,) (True while no
    fire is known, and always for a scout of ``team_roles``).

    At ``SEARCH_COMMAND`` horizontally: toward the arena's centre, round it counter-clockwise
    and clockwise (an orbit of the centre at the drone's distance), and straight away from the
    nearest teammate (round the centre when alone).  Altitude is held, except within
    ``SEARCH_ALTITUDE_BAND`` of the floor or the ceiling, out of which it climbs or sinks.
    With the coverage input more follow: toward the middle of the freshest sector of its
    nearest ring and of the next freshest (the lower sector on a tie), and with two rings
    toward the middle of the far ring's freshest.
    ``geometry`` is the ``ImmediateRewardPredictor`` (its ``spec``, ``step_length`` and reward
    ``config``); ``seen``
    the observations already decoded, if they are."""
    seen = decode(geometry.spec, observations) if seen is None else seen
    arena = np.asarray(geometry.spec.arena_size, dtype=np.float64)
    position = seen.position
    offset = arena[None, :2] / 2 - position[:, :2]
    distance = np.linalg.norm(offset, axis=1, keepdims=True)
    toward = np.where(distance > 1e-6, offset / np.maximum(distance, 1e-9), np.array([[1.0, 0.0]]))
    around = np.stack([-toward[:, 1], toward[:, 0]], axis=1)
    apart = position[:, :2] - seen.teammate[:, :2]
    spread = np.linalg.norm(apart, axis=1, keepdims=True)
    away = np.where(spread > 1e-6, apart / np.maximum(spread, 1e-9), around)
    directions = [toward, around, -around, away]
    if seen.coverage is not None:
        rings = seen.coverage.reshape(len(position), -1, COVERAGE_SECTORS)
        picks = [np.argsort(-rings[:, 0], axis=1, kind="stable")[:, :NUM_FRONTIER]]
        picks += [np.argmax(rings[:, k], axis=1)[:, None] for k in range(1, rings.shape[1])]
        angle = (np.concatenate(picks, axis=1) + 0.5) * (2 * np.pi / COVERAGE_SECTORS)
        directions += [np.stack([np.cos(a), np.sin(a)], axis=1) for a in angle.T]
    planar = SEARCH_COMMAND * np.stack(directions, axis=1)  # (B, S, 2)
    band = min(SEARCH_ALTITUDE_BAND, arena[2] / 2)
    target = np.clip(position[:, 2], band, arena[2] - band)
    step_z = float(np.asarray(geometry.step_length, dtype=np.float64)[2])
    vertical = np.clip((target - position[:, 2]) / step_z, -1.0, 1.0)
    candidates = np.concatenate([planar, np.repeat(vertical[:, None, None], len(directions), axis=1)], axis=2)
    searching = ~seen.fire_known
    if geometry.config.team_roles:
        searching |= scouts(seen)  # a scout searches on while the watcher holds the fire
    return candidates, searching


def build_candidates(
    actor_actions: np.ndarray,
    observations: np.ndarray,
    settings: APE2Settings,
    rng: np.random.Generator | None,
    geometry: Any | None,
) -> tuple[np.ndarray, np.ndarray]:
    """All candidates (B, C, 3), clipped to [−1, 1], and their validity mask (B, C).

    Order: actor action, its scaled copies, noisy copies (sigma-major), fire heuristics, search.
    With ``rng=None`` the noisy copies are left out (deterministic selection)."""
    batch = len(actor_actions)
    parts = [actor_actions[:, None, :]]
    masks = [np.ones((batch, 1), dtype=bool)]
    if settings.action_scales:
        scales = np.asarray(settings.action_scales, dtype=np.float64)
        parts.append(actor_actions[:, None, :] * scales[None, :, None])
        masks.append(np.ones((batch, len(scales)), dtype=bool))
    if rng is not None and settings.noise_sigmas and settings.draws_per_sigma > 0:
        sigmas = np.repeat(np.asarray(settings.noise_sigmas, dtype=np.float64), settings.draws_per_sigma)
        noise = rng.standard_normal((batch, len(sigmas), 3)) * sigmas[None, :, None]
        parts.append(actor_actions[:, None, :] + noise)
        masks.append(np.ones((batch, len(sigmas)), dtype=bool))
    fire_directed = geometry is not None and (settings.heuristics or settings.search)
    seen = decode(geometry.spec, observations) if fire_directed else None
    if settings.heuristics and geometry is not None:
        heuristic, known = heuristic_candidates(observations, geometry, seen)
        parts.append(heuristic)
        masks.append(np.repeat(known[:, None], NUM_HEURISTICS, axis=1))
    if settings.search and geometry is not None:
        search, searching = search_candidates(observations, geometry, seen)
        parts.append(search)
        masks.append(np.repeat(searching[:, None], search.shape[1], axis=1))
    return np.clip(np.concatenate(parts, axis=1), -1.0, 1.0), np.concatenate(masks, axis=1)


def lean_nets(module: Any, nets: list[Any]) -> list[LeanMLP] | None:
    """``nets`` (SB3 ``Sequential`` MLPs of ``module``, an SB3 ``Actor`` or ``ContinuousCritic``
    on flat observations) as :class:`LeanMLP` s, which run the same kernels on the same inputs
    without the module calls; None when ``module`` is another kind (call it instead).  Cached
    on the module while its first layer is the one parsed."""
    from stable_baselines3.common.policies import ContinuousCritic
    from stable_baselines3.common.torch_layers import FlattenExtractor
    from stable_baselines3.td3.policies import Actor

    cached = module.__dict__.get("_lean_nets")
    if cached is not None and cached[0] is nets[0][0].weight:
        return cached[1]
    parsed = None
    if type(module) in (Actor, ContinuousCritic) and type(module.features_extractor) is FlattenExtractor:
        mlps = [LeanMLP.parse(net) for net in nets]
        parsed = None if any(mlp is None for mlp in mlps) else mlps
    module.__dict__["_lean_nets"] = (nets[0][0].weight, parsed)
    return parsed


def actor_forward(actor: Any, observations: th.Tensor) -> th.Tensor:
    """``actor(observations)`` without gradients (the same kernels, fewer calls where
    :func:`lean_nets` can)."""
    with th.no_grad():
        mlps = lean_nets(actor, [actor.mu]) if hasattr(actor, "mu") else None
        return mlps[0].forward(observations.float()) if mlps else actor(observations)


def critic_values(critic: Any, observations: th.Tensor, actions: th.Tensor) -> th.Tensor:
    """The mean over the critics of Q(s, a), (B,), without gradients (the same kernels, fewer
    calls where :func:`lean_nets` can)."""
    with th.no_grad():
        mlps = lean_nets(critic, list(critic.q_networks)) if hasattr(critic, "q_networks") else None
        if mlps:
            rows = th.cat([observations.float(), actions], dim=1)
            values = [mlp.forward(rows) for mlp in mlps]
        else:
            values = critic(observations, actions)
        return th.cat(values, dim=1).mean(dim=1)


def score_candidates(
    critic: Any,
    observations: th.Tensor,
    candidates: np.ndarray,
    valid: np.ndarray,
    immediate: np.ndarray | None,
    previous: np.ndarray | None,
    energy_coef: float,
) -> np.ndarray:
    """Scores (B, C): immediate + mean_k Q_k(s, a) − energy_coef·‖a − a_prev‖²; invalid → −inf."""
    batch, count, _ = candidates.shape
    obs = observations[:, None, :].expand(-1, count, -1).reshape(batch * count, -1)  # each row C times
    acts = th.as_tensor(candidates.reshape(-1, 3), dtype=obs.dtype, device=obs.device)
    q_values = critic_values(critic, obs, acts)
    scores = q_values.cpu().numpy().astype(np.float64).reshape(batch, count)
    if immediate is not None:
        scores = scores + immediate
    if previous is not None and energy_coef:
        scores = scores - energy_coef * np.sum((candidates - previous[:, None, :]) ** 2, axis=2)
    return np.where(valid, scores, -np.inf)


def _mode_free_modules() -> tuple[type, ...]:
    from stable_baselines3.common.policies import ContinuousCritic
    from stable_baselines3.common.torch_layers import FlattenExtractor
    from stable_baselines3.td3.policies import Actor

    layers = (th.nn.Linear, th.nn.ReLU, th.nn.Tanh, th.nn.Sequential, th.nn.ModuleList, th.nn.Flatten)
    return (*layers, th.nn.Identity, FlattenExtractor, Actor, ContinuousCritic)


MODE_FREE = _mode_free_modules()
"""Module types whose forward pass is the same in training and evaluation mode (no dropout,
no batch statistics): those of SB3's TD3 MLP policy (exact types; a subclass may differ)."""


class APE2Policy(TD3Policy):
    """TD3's policy with an evaluation-time APE2 selection.

    ``selection="actor"`` (default) is stock TD3.  ``selection="ape2"`` scores the
    actor's action and the heuristics (and, when not deterministic, the noisy copies)
    with ``candidate_scorer`` and the critics; the energy term is left out (no previous
    action at evaluation).  Set ``selection``, ``candidate_scorer`` and ``geometry`` (what the
    heuristic and search candidates read) as attributes.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.selection = "actor"
        self.candidate_scorer: CandidateScorer | None = None
        self.geometry: Any = None
        self.ape2_settings = APE2Settings()
        self.eval_rng = np.random.default_rng(0)
        self.family_counts = np.zeros(len(FAMILIES), dtype=np.int64)
        """Executed actions per candidate family since the last reset (``selection="ape2"``)."""

    def set_training_mode(self, mode: bool) -> None:
        """SB3's train/eval switch.  SB3 calls it every collected step and the update sets it
        back, a walk over every module each time; where no module behaves differently in the
        two modes (only layers of :data:`MODE_FREE`), only the policy's flag is kept."""
        mode_free = getattr(self, "_mode_free", None)
        if mode_free is None:
            mode_free = self._mode_free = all(type(m) in MODE_FREE for m in self.modules() if m is not self)
        if mode_free:
            self.training = mode
        else:
            super().set_training_mode(mode)

    def _predict(self, observation: th.Tensor, deterministic: bool = False) -> th.Tensor:
        actions = self.actor(observation)
        if self.selection == "actor":
            return actions
        if self.selection != "ape2":
            raise ValueError(f"selection must be one of {SELECTIONS}, got {self.selection!r}")
        obs_np = observation.detach().cpu().numpy()
        chosen, families = choose_candidates(
            self.critic,
            observation,
            obs_np,
            actions.detach().cpu().numpy(),
            self.ape2_settings,
            None if deterministic else self.eval_rng,
            self.candidate_scorer,
            self.geometry,
            None,
        )
        self.family_counts += np.bincount(families, minlength=len(FAMILIES))
        return th.as_tensor(chosen, dtype=actions.dtype, device=actions.device)


def choose_candidates(
    critic: Any,
    observations: th.Tensor,
    obs_np: np.ndarray,
    actor_actions: np.ndarray,
    settings: APE2Settings,
    rng: np.random.Generator | None,
    candidate_scorer: CandidateScorer | None,
    geometry: Any | None,
    previous: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """The argmax candidate per row (B, 3), in [−1, 1], and its family (B,) (an index into
    :data:`FAMILIES`).  ``geometry`` (an ``ImmediateRewardPredictor``) is what the heuristic
    and search candidates read; settings that ask for either need it (``ValueError``)."""
    if geometry is None and (settings.heuristics or settings.search):
        raise ValueError(
            "APE2's heuristic and search candidates need the fire geometry (an "
            "ImmediateRewardPredictor); give one beside the candidate scorer, or turn heuristics "
            "and search off"
        )
    candidates, valid = build_candidates(actor_actions, obs_np, settings, rng, geometry)
    immediate = candidate_scorer(obs_np, candidates) if candidate_scorer is not None else None
    scores = score_candidates(
        critic, observations, candidates, valid, immediate, previous, settings.energy_coef
    )
    best = np.argmax(scores, axis=1)
    search = search_count(geometry.spec) if geometry is not None else NUM_SEARCH
    families = settings.families(noisy=rng is not None, geometry=geometry is not None, search=search)
    return candidates[np.arange(len(best)), best], families[best]


def family_shares(counts: np.ndarray) -> dict[str, float] | None:
    """``{"share_<family>": share}`` of executed actions from per-family counts (5,), or None
    when no action was counted."""
    total = float(np.sum(counts))
    if total <= 0:
        return None
    return {f"share_{name}": float(count) / total for name, count in zip(FAMILIES, counts)}


class APE2TD3(TD3):
    """TD3 whose exploration is APE2 (``exploration="ape2"``) or Gaussian noise
    (``exploration="gaussian"``, stock TD3 with ``action_noise``).

    :param candidate_scorer: candidate scorer ``(obs (B, D), cand (B, C, 3)) → (B, C)``;
        default: the env's ``predict_immediate_reward`` when it has one.
    :param geometry: what the heuristic and search candidates read (an
        ``ImmediateRewardPredictor``); default, with the env's scorer, the env's
        ``reward_predictor``.  Settings with heuristics or search need one.
    :param ape2: candidate settings (:class:`APE2Settings`).
    :param exploration: "ape2" or "gaussian".
    :param ape2_seed: seed of the noise generator of the candidates; default ``seed + 1``
        when SB3's ``seed`` is given (so a seeded run is reproducible), else unseeded.
    :param lean: run gradient steps by the lean update (``uavfire.agents.lean_td3``: SB3's
        maths, about twice as fast); False, or a setup it does not cover, runs SB3's ``train()``.
    :param distill: weight β of the actor's distillation term (APE2 only).  0: TD3's actor
        loss, −mean Q_1(s, μ(s)).  Above 0 the actor learns what APE2 finds, in TD3+BC's form
        (Fujimoto & Gu 2021) with APE2's choice as the target:
        ``−α·mean Q_1(s, μ(s)) / mean|Q_1(s, μ(s))| + β·mean (μ(s) − a*(s))²``, where a*(s) is
        the candidate APE2 chose at s (stored beside each transition, also where the actor's
        own action was executed) and α is ``distill_q_weight``.  The lean update only.
    :param distill_q_weight: α above (0: pure distillation of APE2's choice).
    :param actor_episode_share: share of episodes (drawn per simulator at each episode start)
        in which, after the warm-up, the actor's own action is executed for every drone of the
        simulator while APE2's choice is still computed and stored as the target: the states
        the actor reaches on its own are labelled by APE2 (DAgger, Ross et al. 2011), and the
        critics learn what the actor's own actions lead to.
    :param dagger_seed: seed of the generator of those draws; default ``seed + 2`` when SB3's
        ``seed`` is given.

    Everything else is SB3 ``TD3``'s.  ``learning_starts`` transitions (rows) are uniform
    random actions, as SB3.
    """

    policy_aliases = {"MlpPolicy": APE2Policy}  # noqa: RUF012 - SB3's class attribute

    def __init__(
        self,
        policy: Any,
        env: Any,
        *args: Any,
        candidate_scorer: CandidateScorer | None = None,
        geometry: Any | None = None,
        ape2: APE2Settings | None = None,
        exploration: str = "ape2",
        ape2_seed: int | None = None,
        lean: bool = True,
        distill: float = 0.0,
        distill_q_weight: float = 0.0,
        actor_episode_share: float = 0.0,
        dagger_seed: int | None = None,
        **kwargs: Any,
    ) -> None:
        if exploration not in ("ape2", "gaussian"):
            raise ValueError(f"exploration must be 'ape2' or 'gaussian', got {exploration!r}")
        if exploration != "ape2" and (distill or actor_episode_share):
            raise ValueError(
                "distill and actor_episode_share need exploration='ape2' (APE2's choice is the target)"
            )
        if not 0.0 <= actor_episode_share <= 1.0:
            raise ValueError(f"actor_episode_share must be in [0, 1], got {actor_episode_share!r}")
        self.exploration = exploration
        self.ape2 = ape2 or APE2Settings()
        if ape2_seed is None and kwargs.get("seed") is not None:
            ape2_seed = int(kwargs["seed"]) + 1
        if dagger_seed is None and kwargs.get("seed") is not None:
            dagger_seed = int(kwargs["seed"]) + 2
        self.ape2_rng = np.random.default_rng(ape2_seed)
        self.distill = float(distill)
        self.distill_q_weight = float(distill_q_weight)
        self.actor_episode_share = float(actor_episode_share)
        self.dagger_rng = np.random.default_rng(dagger_seed)
        self.label_actions: np.ndarray | None = None
        """APE2's choice at each stored transition's state, shaped as the replay's actions
        (only with ``distill``)."""
        self._pending_labels: np.ndarray | None = None
        self._actor_rows: np.ndarray | None = None
        self.family_counts: np.ndarray | None = None
        """(rows, 5) executed actions per candidate family in each row's current episode."""
        self.candidate_scorer = candidate_scorer
        self.geometry = geometry
        self._previous_actions: np.ndarray | None = None
        self.loss_totals = self._no_losses()
        self.lean = bool(lean)
        self._lean_update = None
        self.overlap: Any = None
        """While an overlapped run collects: its ``uavfire.training.overlap.OverlappedLearner``,
        to which ``train`` hands the gradient steps."""
        super().__init__(policy, env, *args, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        self._attach_predictor(self.env)
        if self.distill and self.replay_buffer is not None:
            self.label_actions = np.zeros_like(self.replay_buffer.actions)

    def _attach_predictor(self, env: Any) -> None:
        if self.candidate_scorer is None and env is not None and hasattr(env, "predict_immediate_reward"):
            self.candidate_scorer = env.predict_immediate_reward
            self.geometry = env.reward_predictor
        if isinstance(self.policy, APE2Policy):
            self.policy.candidate_scorer = self.candidate_scorer
            self.policy.geometry = self.geometry
            self.policy.ape2_settings = self.ape2

    def set_env(self, env: Any, force_reset: bool = True) -> None:
        super().set_env(env, force_reset)
        self.candidate_scorer = None
        self.geometry = None
        self._attach_predictor(env)

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "candidate_scorer",
            "geometry",
            "_previous_actions",
            "ape2_rng",
            "_lean_update",
            "dagger_rng",
            "label_actions",
            "_pending_labels",
            "_actor_rows",
            "family_counts",
            "overlap",
        ]

    # ------------------------------------------------------------ the hook
    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        warming_up = self.num_timesteps < learning_starts
        self._pending_labels = None
        if self.exploration == "gaussian" or (warming_up and not self.distill):
            action, buffer_action = super()._sample_action(learning_starts, action_noise, n_envs)
        else:
            assert self._last_obs is not None, "self._last_obs was not set"
            last = self._last_obs
            if isinstance(last, np.ndarray) and last.dtype == np.float32 and self.device.type == "cpu":
                obs_tensor = th.as_tensor(last)  # what obs_to_tensor makes of it, without its checks
            else:
                obs_tensor, _ = self.policy.obs_to_tensor(last)
            actor_actions = actor_forward(self.actor, obs_tensor).cpu().numpy()
            previous = self._previous(n_envs)
            chosen, families = choose_candidates(
                self.critic,
                obs_tensor,
                np.asarray(self._last_obs, dtype=np.float32),
                actor_actions,
                self.ape2,
                self.ape2_rng,
                self.candidate_scorer,
                self.geometry,
                previous,
            )
            chosen = chosen.astype(np.float32)
            self._pending_labels = chosen
            if warming_up:  # the random warm-up acts; APE2's choice is only the target
                action, buffer_action = super()._sample_action(learning_starts, action_noise, n_envs)
                self._previous(n_envs)[:] = buffer_action
                return action, buffer_action
            buffer_action = chosen
            flown = self._actor_flown(n_envs)
            if flown.any():
                buffer_action = np.where(flown[:, None], actor_actions.astype(np.float32), chosen)
                families = np.where(flown, 0, families)
            self._family_counts(n_envs)[np.arange(n_envs), families] += 1
            space = self.action_space
            if np.all(space.low == -1.0) and np.all(space.high == 1.0):
                action = buffer_action  # executed exactly as stored (no unscale round-off)
            else:
                action = self.policy.unscale_action(buffer_action)
        self._previous(n_envs)[:] = buffer_action
        return action, buffer_action

    def _actor_flown(self, n_envs: int) -> np.ndarray:
        if self._actor_rows is None or len(self._actor_rows) != n_envs:
            self._actor_rows = np.zeros(n_envs, dtype=bool)
        return self._actor_rows

    def _family_counts(self, n_envs: int) -> np.ndarray:
        if self.family_counts is None or len(self.family_counts) != n_envs:
            self.family_counts = np.zeros((n_envs, len(FAMILIES)), dtype=np.int64)
        return self.family_counts

    def _drones_per_sim(self) -> int:
        drones = int(getattr(self.env, "num_drones", 1) or 1)
        return drones if self.n_envs % drones == 0 else 1

    def take_episode_shares(self, sim: int) -> tuple[dict[str, float] | None, bool]:
        """The candidate-family shares of the executed actions in simulator ``sim``'s finished
        episode (None during the random warm-up) and whether the actor flew it alone
        (``actor_episode_share``); its counts are reset."""
        drones = self._drones_per_sim()
        rows = slice(sim * drones, (sim + 1) * drones)
        counts = self._family_counts(self.n_envs)
        shares = family_shares(counts[rows].sum(axis=0))
        counts[rows] = 0
        # SB3 calls the callback before _store_transition, which draws the next episode's mode
        return shares, shares is not None and bool(self._actor_flown(self.n_envs)[rows].all())

    def _previous(self, n_envs: int) -> np.ndarray:
        if self._previous_actions is None or len(self._previous_actions) != n_envs:
            self._previous_actions = np.zeros((n_envs, 3), dtype=np.float32)
        return self._previous_actions

    def _store_transition(
        self,
        replay_buffer: ReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: Any,
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        if self.label_actions is not None:
            labels = buffer_action if self._pending_labels is None else self._pending_labels
            self.label_actions[replay_buffer.pos] = labels
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        done = np.asarray(dones, dtype=bool)
        if self._previous_actions is not None and len(self._previous_actions) == len(dones):
            self._previous_actions[done] = 0.0  # a new episode has no a_prev
        if self.actor_episode_share and done.any():
            drones = self._drones_per_sim()
            flown = self._actor_flown(len(dones)).reshape(-1, drones)
            for sim in np.flatnonzero(done.reshape(-1, drones).any(axis=1)):
                flown[sim] = self.dagger_rng.random() < self.actor_episode_share

    # ------------------------------------------------------------ losses
    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """SB3's TD3 update (the lean one when ``lean`` and the setup allows, else SB3's own);
        its mean losses are added to ``loss_totals``.  While ``overlap`` is set the steps are
        handed to the learner process instead (counted in ``_n_updates`` at once)."""
        if self.overlap is not None:
            self.overlap.request(gradient_steps)
            self._n_updates += gradient_steps
            return
        values = self.logger.name_to_value
        values.pop("train/actor_loss", None)  # TD3 records it only in steps with an actor update
        self.logger.name_to_excluded.pop("train/actor_loss", None)
        if not (getattr(self, "lean", True) and lean_train(self, gradient_steps, batch_size)):
            if self.distill:
                from uavfire.agents.lean_td3 import unsupported

                reason = unsupported(self) or "lean=False"
                raise ValueError(
                    f"actor distillation runs in the lean update only, which this model cannot take: {reason}"
                )
            super().train(gradient_steps, batch_size)
        for name in ("actor_loss", "critic_loss"):
            if f"train/{name}" in values:
                self.loss_totals[name][0] += float(values[f"train/{name}"]) * gradient_steps
                self.loss_totals[name][1] += gradient_steps

    def pop_losses(self) -> dict[str, float]:
        """Mean actor and critic loss since the last call (NaN when no update ran)."""
        if self.overlap is not None:
            return self.overlap.take_losses()
        return {
            name: (total / count if count else float("nan"))
            for name, (total, count) in self.take_loss_totals().items()
        }

    def take_loss_totals(self) -> dict[str, list]:
        """``loss_totals`` (each loss's [sum, gradient steps]) since the last call, then zero."""
        totals, self.loss_totals = self.loss_totals, self._no_losses()
        return totals

    @staticmethod
    def _no_losses() -> dict[str, list]:
        return {"actor_loss": [0.0, 0], "critic_loss": [0.0, 0]}
