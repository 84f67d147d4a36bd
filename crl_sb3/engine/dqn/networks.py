"""Many Q-networks as one: stacked parameters with a leading run axis, trained in lockstep.

Run ``i``'s network is SB3's ``QNetwork`` on a ``Discrete(n_obs)`` observation (one-hot, then
``Linear -> ReLU -> ... -> Linear``), stored input-major: layer ``k``'s weight of run ``i`` is
the transpose of the ``k``-th ``nn.Linear.weight``. A one-hot input makes the first layer a row
lookup, so the network has only ``n_obs`` distinct inputs: one forward pass over them (batched
matrix products) gives every Q-value a minibatch can ask for, and the minibatch gathers from it.

Each layer's parameters are one tensor with a leading run axis. Adam is element-wise, so one
Adam over the stacks gives every run its own Adam state; the gradient-norm clip is computed per
run. The loss is the sum of the runs' mean Huber losses, so no
run's gradient depends on another's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from torch import nn
from torch.nn import functional as F  # noqa: N812  (torch's own spelling)


def _pad(width: int, multiple: int = 8) -> int:
    return -(-int(width) // multiple) * multiple


class StackedQNetworks:
    """``n_runs`` MLP Q-networks with their target networks and one Adam over all of them.

    :param n_runs: networks in the stack.
    :param n_obs: the ``Discrete`` observation count (18 on the RT env).
    :param n_actions: Q-values per observation (7 on the RT env).
    :param net_arch: hidden layer sizes (``[64, 64]``: ``DQN_DEFAULTS``).
    :param seeds: one seed per run for its initial weights (PyTorch's default ``nn.Linear``
        initialisation: weights and biases uniform in +-1/sqrt(fan_in)); the target starts equal.
    :param learning_rate: Adam's step size.
    :param gamma: the discount of the TD target.
    :param max_grad_norm: the gradient-norm clip, per run.
    :param fused: use Adam's fused kernel (faster on CPU; rounding may differ in the last bits).
    :param optimizer_kwargs: more ``torch.optim.Adam`` arguments (``betas``, ``eps``, ...).
    """

    def __init__(
        self,
        n_runs: int,
        n_obs: int,
        n_actions: int,
        net_arch: Sequence[int],
        seeds: Sequence[int],
        learning_rate: float,
        gamma: float,
        max_grad_norm: float,
        fused: bool = True,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        if len(seeds) != n_runs:
            raise ValueError(f"need one seed per run: {n_runs} runs, {len(seeds)} seeds")
        self.n_runs, self.n_obs, self.n_actions = int(n_runs), int(n_obs), int(n_actions)
        self.sizes = [self.n_obs, *(int(h) for h in net_arch), self.n_actions]
        self.gamma = float(gamma)
        self.max_grad_norm = float(max_grad_norm)
        self._true_shapes = list(zip(self.sizes[:-1], self.sizes[1:]))
        # every layer's width padded to a multiple of 8 with units that stay zero: a batched
        # product of odd widths (the 7 actions) rounds differently by the run's position in the
        # stack, which would make a run's result depend on the batch it is in
        padded = [self.n_obs, *(_pad(h) for h in self.sizes[1:])]
        self._shapes = list(zip(padded[:-1], padded[1:]))
        sizes = [n for i, o in self._shapes for n in (i * o, o)]
        # every layer of every run in one tensor, layer-major so that each layer's (runs, ...)
        # block is contiguous: one Adam tensor, one zeroing, one target copy
        self._flat = th.zeros(self.n_runs * sum(sizes))
        self._flat_grad = th.zeros_like(self._flat)
        self._target_flat = th.zeros_like(self._flat)
        self.params = self._views(self._flat)
        self.target_params = self._views(self._target_flat)
        grads = self._views(self._flat_grad)
        for i, seed in enumerate(seeds):
            g = th.Generator().manual_seed(int(seed))
            for w, b, (fan_in, fan_out) in zip(self.params[0::2], self.params[1::2], self._true_shapes):
                bound = 1.0 / math.sqrt(fan_in)
                # nn.Linear draws its (out, in) weight, then its bias
                w[i, :fan_in, :fan_out] = th.empty(fan_out, fan_in).uniform_(-bound, bound, generator=g).T
                b[i, :fan_out].uniform_(-bound, bound, generator=g)
        self._target_flat.copy_(self._flat)
        for param, grad in zip(self.params, grads):
            param.requires_grad_(True)
            param.grad = grad  # backward accumulates into the flat gradient
        self._flat.grad = self._flat_grad
        self.optimizer = th.optim.Adam([self._flat], lr=float(learning_rate), fused=fused, **(optimizer_kwargs or {}))
        self._refresh_target()

    def _views(self, flat: th.Tensor) -> list[th.Tensor]:
        """The layers in ``flat``: weight ``(runs, in, out)``, bias ``(runs, out)``, weight, ..."""
        out, at = [], 0
        for fan_in, fan_out in self._shapes:
            for shape in ((fan_in, fan_out), (fan_out,)):
                n = self.n_runs * math.prod(shape)
                out.append(flat[at : at + n].view(self.n_runs, *shape))
                at += n
        return out

    @staticmethod
    def _layers(params: list[th.Tensor]) -> tuple[list[th.Tensor], list[th.Tensor]]:
        return params[0::2], params[1::2]

    @staticmethod
    def _all_states(weights: list[th.Tensor], biases: list[th.Tensor]) -> th.Tensor:
        h = weights[0] + biases[0][:, None, :]  # the one-hot layer on every observation: its rows
        for w, b in zip(weights[1:], biases[1:]):
            h = th.baddbmm(b[:, None, :], F.relu(h), w)
        return h

    def forward(self) -> th.Tensor:
        """The online networks on every observation, with the autograd graph: ``(runs, n_obs,
        padded width)`` (the pad columns are zero). [`train_step`][] and [`greedy`][] take it, so
        that one forward pass serves both."""
        return self._all_states(*self._layers(self.params))

    def q_table(self, target: bool = False) -> th.Tensor:
        """``(runs, n_obs, n_actions)``: Q of every observation, without a graph."""
        with th.no_grad():
            full = self._all_states(*self._layers(self.target_params if target else self.params))
        return full[:, :, : self.n_actions]

    def q_values(self, obs: th.Tensor, target: bool = False) -> th.Tensor:
        """``(runs, batch, n_actions)`` Q-values of observation indices ``obs`` ``(runs, batch)``."""
        return self.q_table(target).gather(1, obs[:, :, None].expand(-1, -1, self.n_actions))

    def greedy(self, n_free: int, table: th.Tensor | None = None) -> np.ndarray:
        """``(runs, n_obs)``: each run's best action among ``0 .. n_free - 1`` in every observation
        (from ``table``, a [`forward`][] of the current weights, when given)."""
        if not 1 <= n_free <= self.n_actions:
            raise ValueError(f"n_free must be in 1..{self.n_actions}, got {n_free}")
        q = self.q_table() if table is None else table.detach()
        return q[:, :, :n_free].argmax(dim=2).numpy()

    def train_step(
        self,
        obs: th.Tensor,
        actions: th.Tensor,
        rewards: th.Tensor,
        next_obs: th.Tensor,
        dones: th.Tensor,
        table: th.Tensor | None = None,
    ) -> th.Tensor:
        """One gradient step of every run on its minibatch ``(runs, batch)``, as SB3's ``DQN.train``:
        the target ``r + (1 - done) * gamma * max_a Q_target(s', a)``, the Huber loss, the gradient
        clipped to ``max_grad_norm`` per run, then Adam. Returns the runs' losses ``(runs,)``.

        :param table: the [`forward`][] of the current weights, if already computed.
        """
        want = (self.n_runs, obs.shape[-1])
        for name, t in (
            ("obs", obs),
            ("actions", actions),
            ("rewards", rewards),
            ("next_obs", next_obs),
            ("dones", dones),
        ):
            if tuple(t.shape) != want:
                raise ValueError(
                    f"minibatch {name} has shape {tuple(t.shape)}; every column needs (runs, batch) = {want}"
                )
        with th.no_grad():
            next_q = self._target_max.gather(1, next_obs)
            target = rewards + (1 - dones) * self.gamma * next_q
        q = self.forward() if table is None else table
        current = q.reshape(self.n_runs, -1).gather(1, obs * q.shape[2] + actions)
        losses = F.smooth_l1_loss(current, target, reduction="none").mean(dim=1)
        self._flat_grad.zero_()
        losses.sum().backward()  # type: ignore[no-untyped-call]
        for param, grad in zip(self.params, self._views(self._flat_grad)):
            # backward accumulates in place into the flat gradient; should torch ever replace it, copy it back
            if param.grad is None or param.grad.data_ptr() != grad.data_ptr():  # pragma: no cover
                grad.copy_(param.grad if param.grad is not None else th.zeros_like(grad))
                param.grad = grad
        with th.no_grad():  # torch's clip_grad_norm_ (the norm of the layers' norms), per run
            norms = th.stack([g.flatten(1).norm(dim=1) for g in self._views(self._flat_grad)])
            coef = (self.max_grad_norm / (norms.norm(dim=0) + 1e-6)).clamp(max=1.0)
            for g in self._views(self._flat_grad):
                g.mul_(coef.view(-1, *([1] * (g.dim() - 1))))
        self.optimizer.step()
        return losses.detach()

    def sync_target(self, tau: float = 1.0) -> None:
        """The target networks move to the online ones (SB3's ``polyak_update``; 1: a copy)."""
        with th.no_grad():
            self._target_flat.mul_(1 - tau)
            self._target_flat.add_(self._flat, alpha=tau)
        self._refresh_target()

    def _refresh_target(self) -> None:
        # the target changes only in sync_target: its best value per observation is kept, not
        # recomputed for every minibatch
        self._target_max = self.q_table(target=True).max(dim=2).values  # over the real actions only

    # -- interop: one run's networks as torch modules -----------------------------------------
    def load_sequential(self, run: int, q_net: nn.Module, target: nn.Module | None = None) -> None:
        """Copy the ``nn.Linear`` layers of ``q_net`` (and ``target``, default the same) into run ``run``.

        :raises ValueError: when the layers' shapes are not this stack's.
        """
        with th.no_grad():
            self._copy_layers(run, q_net, self.params)
            self._copy_layers(run, target if target is not None else q_net, self.target_params)
        self._refresh_target()

    def _copy_layers(self, run: int, module: nn.Module, params: list[th.Tensor]) -> None:
        layers = [m for m in module.modules() if isinstance(m, nn.Linear)]
        shapes = [(layer.in_features, layer.out_features) for layer in layers]
        if shapes != self._true_shapes:
            raise ValueError(f"layers {shapes} do not match the stack's {self._true_shapes}")
        for w, b, layer in zip(*self._layers(params), layers):
            w[run, : layer.in_features, : layer.out_features] = layer.weight.detach().T
            b[run, : layer.out_features] = layer.bias.detach()

    def run_state(self, run: int, target: bool = False) -> list[tuple[np.ndarray, np.ndarray]]:
        """Run ``run``'s layers as ``(weight (out, in), bias)`` arrays, ``nn.Linear``'s layout."""
        ws, bs = self._layers([p.detach() for p in (self.target_params if target else self.params)])
        return [
            (w[run, :fan_in, :fan_out].T.numpy().copy(), b[run, :fan_out].numpy().copy())
            for w, b, (fan_in, fan_out) in zip(ws, bs, self._true_shapes)
        ]
