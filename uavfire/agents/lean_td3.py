"""A lean TD3 gradient update: the maths of SB3's ``TD3.train()`` with far fewer operations and
Python calls per gradient step.

The maths is SB3's, step for step (``tests/test_speed.py`` checks losses and parameters against
``stable_baselines3.TD3.train`` on the same buffer, weights and seeds): twin critics regressed on
the clipped double-Q target ``r + γ (1 − d) min_k Q'_k(s', clip(μ'(s') + clip(ε, ±c), ±1))`` with
ε ~ N(0, σ²); the actor, maximising Q_1(s, μ(s)), and the Polyak-averaged targets updated every
``policy_delay`` critic updates.  The randomness is SB3's too: the batch is drawn by the same two
``np.random.randint`` calls as ``ReplayBuffer.sample`` and the smoothing noise by one ``normal_``
of the same shape on torch's default generator, so a lean and a stock model with the same seeds,
weights and buffer take the same steps (to float rounding: the fused Adam kernel rounds
differently from the per-tensor loop).

What is leaner, per gradient step (measured by ``uavfire bench``: about 2.1-2.5x the gradient
steps/s of stock SB3 on the default 64 x 64 nets, batch 256, one CPU thread):

- no autograd: the whole update runs under ``torch.no_grad`` and each MLP's backward pass is
  written out (:class:`LeanMLP`) with the kernels autograd would call, so no graph is built and
  none is walked.  Only the gradients that are used are computed: the actor loss's pass goes
  through Q_1 to the action columns only, where SB3 also fills (and then discards) the critic's
  weight gradients;
- each optimizer step is one call of the fused Adam kernel (``Adam(fused=True)``'s) on the net's
  parameter list, without ``Optimizer.step``'s wrapper (profiler scope, hooks, per-parameter
  state look-up) and without ``zero_grad``;
- the batch is gathered by ``torch.index_select`` from zero-copy views of the replay buffer's
  arrays into preallocated tensors (SB3: numpy fancy indexing, then a copy into a new tensor, for
  each of five arrays);
- the Polyak update is two ``torch._foreach`` ops per net (SB3: a Python loop, two ops per tensor);
- the smoothing noise is drawn into a preallocated tensor and the target path works in place;
- losses stay tensors until the end of ``train()`` (SB3 calls ``.item()`` twice per step), and
  ``set_training_mode`` (a walk over every module) runs only when the mode has changed.

Tried and left out: one batched (``bmm``) forward of both critics, slower on the CPU than two
matrix products of half the size, and ``torch.compile`` of the critic step: about 50 s of
compilation for no measurable gain.

Parameters, optimizer state (``exp_avg``, ``exp_avg_sq``, ``step``) and target nets stay in the
SB3 policy's modules and optimizers, so saving, loading and resuming are unchanged.  Setups the
fast path does not cover (non-flat observations or feature extractors, batch norm, VecNormalize,
n-step or dict replay buffers, optimizers other than Adam, a device other than the CPU) get
:func:`unsupported`'s reason, and the caller runs SB3's own ``train()``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
import torch.nn.functional as F
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.torch_layers import FlattenExtractor
from torch import nn

_threshold_backward = th.ops.aten.threshold_backward
_tanh_backward = th.ops.aten.tanh_backward


class LeanMLP:
    """One of SB3's MLPs (``Linear`` layers with ``ReLU`` between them, and nothing or ``Tanh``
    after the last) run without autograd, with its backward pass written out: the same kernels
    autograd would call (``mm`` for weight gradients, ``sum`` for biases, ``threshold_backward``
    through ReLU, ``tanh_backward`` through Tanh), without building a graph."""

    def __init__(self, layers: list[nn.Linear], tanh: bool) -> None:
        self.weights = [layer.weight for layer in layers]
        self.biases = [layer.bias for layer in layers]
        self.params: list[th.Tensor] = [p for layer in layers for p in (layer.weight, layer.bias)]
        self.tanh = tanh

    @staticmethod
    def parse(sequential: nn.Module) -> LeanMLP | None:
        """The MLP of ``sequential``, or None when it is not one of that form."""
        if not isinstance(sequential, nn.Sequential):
            return None
        modules = list(sequential)
        tanh = bool(modules) and type(modules[-1]) is nn.Tanh
        if tanh:
            modules = modules[:-1]
        linears = modules[0::2]
        if not linears or len(modules) % 2 == 0:
            return None
        if any(type(m) is not nn.Linear or m.bias is None for m in linears):
            return None
        if any(type(m) is not nn.ReLU for m in modules[1::2]):
            return None
        return LeanMLP(linears, tanh)

    def forward(self, x: th.Tensor) -> th.Tensor:
        last = len(self.weights) - 1
        for i, (weight, bias) in enumerate(zip(self.weights, self.biases)):
            x = F.linear(x, weight, bias)
            if i < last:
                x = th.relu_(x)  # in place on the fresh linear output
        return th.tanh(x) if self.tanh else x

    def forward_keep(self, x: th.Tensor) -> tuple[th.Tensor, list[th.Tensor]]:
        """The output and each layer's input (what the backward pass needs)."""
        inputs = [x]
        last = len(self.weights) - 1
        for i, (weight, bias) in enumerate(zip(self.weights, self.biases)):
            x = F.linear(x, weight, bias)
            if i < last:
                x = th.relu_(x)  # in place on the fresh linear output
                inputs.append(x)
        return (th.tanh(x) if self.tanh else x), inputs

    def backward(
        self, inputs: list[th.Tensor], output: th.Tensor, grad: th.Tensor, input_columns: slice | None = None
    ) -> tuple[list[th.Tensor], th.Tensor | None]:
        """Gradients of the parameters (``params`` order) for the output gradient ``grad``, and
        the input gradient's ``input_columns`` (None: not wanted)."""
        if self.tanh:
            grad = _tanh_backward(grad, output)
        grads: list[th.Tensor] = [grad] * len(self.params)
        for i in range(len(self.weights) - 1, -1, -1):
            grads[2 * i] = grad.t().mm(inputs[i])
            grads[2 * i + 1] = grad.sum(0)
            if i > 0:
                grad = _threshold_backward(grad.mm(self.weights[i]), inputs[i], 0)
        if input_columns is None:
            return grads, None
        return grads, grad.mm(self.weights[0][:, input_columns])


def unsupported(model: Any) -> str | None:
    """Why ``model`` (an SB3 ``TD3``) cannot take the lean update, or None when it can."""
    from gymnasium import spaces

    if th.device(model.device).type != "cpu":
        return f"device {model.device} (the lean update is built and checked for the CPU)"
    if not isinstance(model.observation_space, spaces.Box) or len(model.observation_space.shape) != 1:
        return "observations are not a flat Box"
    if type(model.replay_buffer) is not ReplayBuffer or model.replay_buffer.optimize_memory_usage:
        return f"replay buffer {type(model.replay_buffer).__name__} (only a plain ReplayBuffer)"
    if getattr(model.replay_buffer, "n_steps", 1) != 1:
        return "n-step replay"
    if not all(array.flags.c_contiguous for array in _arrays(model.replay_buffer)):
        return "replay arrays that are not C-contiguous"
    if any(array.dtype != np.float32 for array in _arrays(model.replay_buffer)):
        return "replay arrays that are not float32 (SB3 would cast them)"
    if model._vec_normalize_env is not None:
        return "VecNormalize"
    if model.actor_batch_norm_stats or model.critic_batch_norm_stats:
        return "batch norm"
    for net in (model.actor, model.critic, model.actor_target, model.critic_target):
        if type(net.features_extractor) is not FlattenExtractor:
            return f"feature extractor {type(net.features_extractor).__name__}"
    nets = {
        "actor": [model.actor.mu],
        "critic": list(model.critic.q_networks),
        "actor_target": [model.actor_target.mu],
        "critic_target": list(model.critic_target.q_networks),
    }
    params: dict[str, list[th.Tensor]] = {}
    for name, sequentials in nets.items():
        mlps = [LeanMLP.parse(seq) for seq in sequentials]
        if any(mlp is None for mlp in mlps):
            return f"{name}: nets other than Linear layers with ReLU between (and Tanh at the end)"
        params[name] = [p for mlp in mlps for p in mlp.params]  # type: ignore[union-attr]
    for name in ("actor", "critic"):
        net = getattr(model, name)
        if [id(p) for p in net.parameters()] != [id(p) for p in params[name]]:
            return f"{name}: parameters beyond its MLPs"
        optimizer = net.optimizer
        if type(optimizer) is not th.optim.Adam or len(optimizer.param_groups) != 1:
            return f"optimizer {type(optimizer).__name__} (only Adam with one parameter group)"
        group = optimizer.param_groups[0]
        if group.get("differentiable") or group.get("capturable") or isinstance(group["lr"], th.Tensor):
            return "a differentiable or capturable Adam, or a tensor learning rate"
        if [id(p) for p in group["params"]] != [id(p) for p in params[name]]:
            return f"{name}: the optimizer's parameters are not the net's, in order"
        if any(p.dtype != th.float32 for p in params[name]):
            return f"{name}: parameters that are not float32"
    return None


class _Adam:
    """One Adam step over a net's parameters with the fused kernel (``Adam(fused=True)``'s), on
    the ``torch.optim.Adam``'s own state (created as ``Adam`` creates it when the optimizer has
    not stepped yet)."""

    def __init__(self, optimizer: th.optim.Adam) -> None:
        self.optimizer = optimizer
        self.state = optimizer.state
        self.group = group = optimizer.param_groups[0]
        self.params: list[th.Tensor] = list(group["params"])
        amsgrad = bool(group["amsgrad"])
        for p in self.params:
            state = optimizer.state[p]
            if len(state) == 0:
                state["step"] = th.tensor(0.0, dtype=th.float32)
                state["exp_avg"] = th.zeros_like(p, memory_format=th.preserve_format)
                state["exp_avg_sq"] = th.zeros_like(p, memory_format=th.preserve_format)
                if amsgrad:
                    state["max_exp_avg_sq"] = th.zeros_like(p, memory_format=th.preserve_format)
        states = [optimizer.state[p] for p in self.params]
        self.exp_avgs = [s["exp_avg"] for s in states]
        self.exp_avg_sqs = [s["exp_avg_sq"] for s in states]
        self.max_exp_avg_sqs = [s["max_exp_avg_sq"] for s in states] if amsgrad else []
        self.steps = [s["step"] for s in states]
        self.kernel = th._fused_adamw_ if group.get("decoupled_weight_decay", False) else th._fused_adam_

    def valid(self) -> bool:
        """Still the optimizer's live state (``load_state_dict`` replaces it)."""
        optimizer = self.optimizer
        return optimizer.state is self.state and optimizer.param_groups[0] is self.group

    def step(self, grads: list[th.Tensor]) -> None:
        group = self.group
        beta1, beta2 = group["betas"]
        th._foreach_add_(self.steps, 1)
        self.kernel(
            self.params,
            grads,
            self.exp_avgs,
            self.exp_avg_sqs,
            self.max_exp_avg_sqs,
            self.steps,
            amsgrad=bool(group["amsgrad"]),
            lr=float(group["lr"]),
            beta1=float(beta1),
            beta2=float(beta2),
            weight_decay=float(group["weight_decay"]),
            eps=float(group["eps"]),
            maximize=bool(group["maximize"]),
        )


def _arrays(buffer: ReplayBuffer) -> tuple[np.ndarray, ...]:
    return (
        buffer.observations,
        buffer.next_observations,
        buffer.actions,
        buffer.rewards,
        buffer.dones,
        buffer.timeouts,
    )


class _Batch:
    """Replay samples drawn as SB3's ``ReplayBuffer.sample`` draws them, gathered into
    preallocated tensors from zero-copy views of the buffer's arrays (and of ``labels``, an
    array shaped as the buffer's actions, when given: APE2's choice at each state)."""

    def __init__(self, buffer: ReplayBuffer, batch_size: int, labels: np.ndarray | None = None) -> None:
        self.buffer = buffer
        self.arrays = _arrays(buffer)
        self.labels = labels
        self.batch_size = batch_size
        self.n_envs = buffer.n_envs
        rows = buffer.buffer_size * buffer.n_envs
        self.sources = [th.from_numpy(a.reshape(rows, -1)) for a in self.arrays[:3]]
        self.sources += [th.from_numpy(a.reshape(rows)) for a in self.arrays[3:]]
        if labels is not None:
            self.sources.append(th.from_numpy(labels.reshape(rows, -1)))
        self.outputs = [th.empty((batch_size, *s.shape[1:]), dtype=s.dtype) for s in self.sources]

    def valid(self, buffer: ReplayBuffer, batch_size: int, labels: np.ndarray | None = None) -> bool:
        """Still the model's buffer, with the arrays the views were made of."""
        if buffer is not self.buffer or batch_size != self.batch_size or labels is not self.labels:
            return False
        mine = self.arrays
        return (
            buffer.observations is mine[0]
            and buffer.next_observations is mine[1]
            and buffer.actions is mine[2]
            and buffer.rewards is mine[3]
            and buffer.dones is mine[4]
            and buffer.timeouts is mine[5]
        )

    def draw(self) -> tuple[th.Tensor, th.Tensor, th.Tensor, th.Tensor, th.Tensor]:
        """(observations, actions, next observations, rewards (B, 1), dones (B, 1)); dones that
        are time-outs are 0, as SB3's."""
        buffer = self.buffer
        upper_bound = buffer.buffer_size if buffer.full else buffer.pos
        # SB3's draws, on numpy's global generator (which SB3's seeding sets), in SB3's order.
        batch_inds = np.random.randint(0, upper_bound, size=self.batch_size)  # noqa: NPY002
        env_indices = np.random.randint(0, high=self.n_envs, size=(self.batch_size,))  # noqa: NPY002
        index = th.from_numpy(batch_inds * self.n_envs + env_indices)
        for source, out in zip(self.sources, self.outputs):
            th.index_select(source, 0, index, out=out)
        obs, next_obs, actions, rewards, dones, timeouts = self.outputs[:6]
        batch = self.batch_size
        return obs, actions, next_obs, rewards.view(batch, 1), (dones * (1 - timeouts)).view(batch, 1)

    def drawn_labels(self) -> th.Tensor:
        """The labels of the rows the last :meth:`draw` gathered."""
        return self.outputs[6]


def _distill_weights(model: Any) -> tuple[float, float]:
    """β and α of the model's distilling actor loss (``APE2TD3``'s ``distill`` and
    ``distill_q_weight``; 0 and 0 for a model without them)."""
    return float(getattr(model, "distill", 0.0)), float(getattr(model, "distill_q_weight", 0.0))


def _labels(model: Any) -> np.ndarray | None:
    """The model's APE2 labels beside its replay buffer, where its actor distils them."""
    return getattr(model, "label_actions", None) if _distill_weights(model)[0] else None


class LeanUpdate:
    """The lean update of one SB3 ``TD3`` model (rebuilt by :func:`lean_train` when the model's
    policy, optimizer state or replay buffer is replaced)."""

    def __init__(self, model: Any, batch_size: int) -> None:
        reason = unsupported(model)
        if reason is not None:
            raise ValueError(f"the lean TD3 update does not support this model: {reason}")
        self.model = model
        self.policy = model.policy
        self.actor = LeanMLP.parse(model.actor.mu)
        self.actor_target = LeanMLP.parse(model.actor_target.mu)
        self.critics = [LeanMLP.parse(q) for q in model.critic.q_networks]
        self.critic_targets = [LeanMLP.parse(q) for q in model.critic_target.q_networks]
        self.polyak = [
            (list(model.critic_target.parameters()), list(model.critic.parameters())),
            (list(model.actor_target.parameters()), list(model.actor.parameters())),
        ]
        self.actor_adam = _Adam(model.actor.optimizer)
        self.critic_adam = _Adam(model.critic.optimizer)
        self.labels = _labels(model)
        self.batch = _Batch(model.replay_buffer, batch_size, self.labels)
        self.distill, self.distill_q_weight = _distill_weights(model)
        if self.distill and self.labels is None:
            raise ValueError("distillation needs the model's label_actions beside the replay buffer")
        self.obs_dim = int(model.observation_space.shape[0])
        action_dim = int(np.prod(model.action_space.shape))
        self.noise = th.empty((batch_size, action_dim))
        self.actor_grad = th.full((batch_size, 1), -1.0 / batch_size)
        """d(actor loss)/dQ_1 = d(−mean Q_1)/dQ_1, the same for every row."""

    def valid(self, model: Any, batch_size: int) -> bool:
        return (
            model is self.model
            and model.policy is self.policy
            and self.actor_adam.valid()
            and self.critic_adam.valid()
            and self.batch.valid(model.replay_buffer, batch_size, _labels(model))
            and (self.distill, self.distill_q_weight) == _distill_weights(model)
        )

    def run(self, gradient_steps: int) -> tuple[list[th.Tensor], list[th.Tensor]]:
        """``gradient_steps`` updates; the actor and critic losses of each."""
        model = self.model
        draw = self.batch.draw
        actor, actor_target = self.actor, self.actor_target
        critics, critic_targets = self.critics, self.critic_targets
        q1 = critics[0]
        noise, actor_grad = self.noise, self.actor_grad
        action_columns = slice(self.obs_dim, None)
        sigma, clip = float(model.target_policy_noise), float(model.target_noise_clip)
        gamma, tau, delay = model.gamma, float(model.tau), int(model.policy_delay)
        actor_losses: list[th.Tensor] = []
        critic_losses: list[th.Tensor] = []
        with th.no_grad():
            for _ in range(gradient_steps):
                model._n_updates += 1
                obs, actions, next_obs, rewards, dones = draw()
                # Clipped double-Q target with target policy smoothing.
                noise.normal_(0, sigma).clamp_(-clip, clip)
                next_actions = actor_target.forward(next_obs).add_(noise).clamp_(-1, 1)
                target_input = th.cat([next_obs, next_actions], dim=1)
                next_q = critic_targets[0].forward(target_input)
                for critic in critic_targets[1:]:
                    next_q = th.minimum(next_q, critic.forward(target_input))
                target_q = rewards + (1 - dones) * gamma * next_q
                # Critics: sum over critics of the mean squared error, one Adam step.
                critic_input = th.cat([obs, actions], dim=1)
                grads: list[th.Tensor] = []
                critic_loss = None
                for critic in critics:
                    q, inputs = critic.forward_keep(critic_input)
                    loss = F.mse_loss(q, target_q)
                    critic_loss = loss if critic_loss is None else critic_loss + loss
                    grads += critic.backward(inputs, q, th.sub(q, target_q).mul_(2.0 / q.numel()))[0]
                self.critic_adam.step(grads)
                critic_losses.append(critic_loss)
                if model._n_updates % delay:
                    continue
                # Delayed actor: maximise Q_1(s, mu(s)) through the just-updated critic.
                chosen, actor_inputs = actor.forward_keep(obs)
                if self.distill:
                    loss, action_grad = self._distill_loss(obs, chosen)
                    actor_losses.append(loss)
                else:
                    q, q_inputs = q1.forward_keep(th.cat([obs, chosen], dim=1))
                    actor_losses.append(-q.mean())
                    _, action_grad = q1.backward(q_inputs, q, actor_grad, action_columns)
                self.actor_adam.step(actor.backward(actor_inputs, chosen, action_grad)[0])
                for targets, sources in self.polyak:
                    th._foreach_mul_(targets, 1 - tau)
                    th._foreach_add_(targets, sources, alpha=tau)
        return actor_losses, critic_losses

    def _distill_loss(self, obs: th.Tensor, chosen: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """The distilling actor loss ``−α·mean Q_1 / mean|Q_1| + β·mean (μ(s) − a*)²`` (the
        normaliser held constant, as TD3+BC's λ) of the batch just drawn, and its gradient
        with respect to the actor's actions ``chosen``."""
        target = self.batch.drawn_labels()
        difference = chosen - target
        loss = difference.pow(2).mean().mul_(self.distill)
        action_grad = difference.mul(2.0 * self.distill / difference.numel())
        if self.distill_q_weight:
            q1 = self.critics[0]
            q, q_inputs = q1.forward_keep(th.cat([obs, chosen], dim=1))
            scale = self.distill_q_weight / q.abs().mean().clamp_min(1e-6)
            loss = loss - scale * q.mean()
            grad = th.full_like(q, -float(scale) / q.numel())
            action_grad = action_grad + q1.backward(q_inputs, q, grad, slice(self.obs_dim, None))[1]
        return loss, action_grad


def lean_train(model: Any, gradient_steps: int, batch_size: int = 100) -> bool:
    """SB3 ``TD3.train(gradient_steps, batch_size)`` by :class:`LeanUpdate`, with the same
    logger records (``train/n_updates``, ``train/actor_loss`` when the actor stepped,
    ``train/critic_loss``: means over this call's steps) and learning-rate schedule.

    False, having done nothing, when :func:`unsupported` has a reason (run SB3's ``train()``).
    The update is cached on the model as ``_lean_update``: leave that attribute out of what
    the model saves (``APE2TD3`` does)."""
    update = getattr(model, "_lean_update", None)
    if update is None or not update.valid(model, batch_size):
        if unsupported(model) is not None:
            return False
        update = model._lean_update = LeanUpdate(model, batch_size)
    policy = model.policy
    if not (policy.training and policy.actor.training and policy.critic.training):
        # SB3 sets this every call; it walks every module, and our nets (Linear, ReLU, Tanh) do
        # not depend on it, so it is only kept in step.
        policy.set_training_mode(True)
    model._update_learning_rate([model.actor.optimizer, model.critic.optimizer])
    actor_losses, critic_losses = update.run(gradient_steps)
    model.logger.record("train/n_updates", model._n_updates, exclude="tensorboard")
    for name, losses in (("train/actor_loss", actor_losses), ("train/critic_loss", critic_losses)):
        if len(losses) == 1:
            model.logger.record(name, losses[0].item())
        elif losses:
            model.logger.record(name, th.stack(losses).double().mean().item())
    return True
