"""Many Q-networks as one: stacked parameters with a leading run axis, trained in lockstep.

Run ``i``'s network is SB3's ``QNetwork`` on a ``Discrete(n_obs)`` observation (one-hot, then
``Linear -> ReLU -> ... -> Linear``), stored input-major: layer ``k``'s weight of run ``i`` is
the transpose of the ``k``-th ``nn.Linear.weight``. A one-hot input makes the first layer a row
lookup, so the network has only ``n_obs`` distinct inputs: one forward pass over them gives every
Q-value a minibatch can ask for, and the minibatch gathers from it.

Each layer's parameters are one block with a leading run axis, all in one flat tensor. The
forward and backward passes are numba kernels over the runs (``mlp_kernels``); the update is
``torch.optim.Adam`` on the flat tensor -- Adam is element-wise, so one Adam gives every run its
own Adam state. The gradient-norm clip is computed per run, and no run's gradient depends on
another's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from torch import nn

#: Adam's implementations: the engine's numba kernel, torch's fused and foreach kernels.
ADAM_IMPLEMENTATIONS: tuple[str, ...] = ("numba", "fused", "foreach")
#: The TD target's value of the next state: SB3's max over every action, the max over the robot
#: actions (the paper's Algorithm 1), or through the forced GiveChoice (``QLearning``'s default).
BOOTSTRAPS: tuple[str, ...] = ("all", "max", "forced")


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
    :param adam: the Adam implementation: ``"numba"`` (the engine's kernel, fastest), or
        ``torch.optim.Adam`` with its ``"fused"`` or ``"foreach"`` (SB3's) kernel; the three agree
        to rounding (``tests/engine/test_dqn_engine.py``).
    :param optimizer_kwargs: more ``torch.optim.Adam`` arguments (``betas``, ``eps``, ...).
    :param bootstrap: the TD target's value of s': ``"all"`` (default, SB3's: the max over every
        action), ``"max"`` (the max over the first ``n_free`` actions -- the robot actions: the
        paper's Algorithm 1 read literally, as ``QLearning(bootstrap="max")``) or ``"forced"``
        (``Q_target(s', n_free)`` -- GiveChoice -- where the rule fires at s', else as ``"max"``:
        ``QLearning``'s default). With ``"forced"`` the minibatch's next observations are rows of a
        ``2 * n_obs`` target table (``s' + n_obs`` where the rule fires: ``LockstepEnvs.sample(forced_rows=True)``).
    :param n_free: the actions the learner chooses among (6 robot actions on the RT env).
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
        adam: str = "numba",
        optimizer_kwargs: dict[str, Any] | None = None,
        bootstrap: str = "all",
        n_free: int | None = None,
    ) -> None:
        if bootstrap not in BOOTSTRAPS:
            raise ValueError(f"bootstrap must be one of {list(BOOTSTRAPS)}, got {bootstrap!r}")
        self.bootstrap = bootstrap
        self.n_free = int(n_actions - 1 if n_free is None else n_free)
        if bootstrap != "all" and not 1 <= self.n_free < n_actions:
            raise ValueError(f"n_free must be in 1..{n_actions - 1} for bootstrap {bootstrap!r}, got {n_free}")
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
        for i, seed in enumerate(seeds):
            g = th.Generator().manual_seed(int(seed))
            for w, b, (fan_in, fan_out) in zip(self.params[0::2], self.params[1::2], self._true_shapes):
                bound = 1.0 / math.sqrt(fan_in)
                # nn.Linear draws its (out, in) weight, then its bias
                w[i, :fan_in, :fan_out] = th.empty(fan_out, fan_in).uniform_(-bound, bound, generator=g).T
                b[i, :fan_out].uniform_(-bound, bound, generator=g)
        self._target_flat.copy_(self._flat)
        if adam not in ADAM_IMPLEMENTATIONS:
            raise ValueError(f"adam must be one of {list(ADAM_IMPLEMENTATIONS)}, got {adam!r}")
        self.adam = adam
        given = {"betas": (0.9, 0.999), "eps": 1e-8, "weight_decay": 0.0, "amsgrad": False, **(optimizer_kwargs or {})}
        #: torch.optim.Adam's arguments (its defaults, then ``optimizer_kwargs``)
        self.adam_kwargs: dict[str, Any] = {
            "betas": tuple(float(b) for b in given["betas"]),
            "eps": float(given["eps"]),
            "weight_decay": float(given["weight_decay"]),
            "amsgrad": bool(given["amsgrad"]),
        }
        self.learning_rate = float(learning_rate)
        self._adam_steps = 0
        self._adam_state = [
            np.zeros(self._flat.numel(), dtype=np.float32) for _ in range(3 if self.adam_kwargs["amsgrad"] else 2)
        ]
        self.optimizer: th.optim.Adam | None = None
        if adam != "numba":
            self._flat.grad = self._flat_grad  # torch's Adam reads the flat gradient the backward pass writes
            self.optimizer = th.optim.Adam(
                [self._flat],
                lr=self.learning_rate,
                fused=adam == "fused",
                foreach=adam == "foreach",
                **(optimizer_kwargs or {}),
            )
        # the kernels' view of the same memory (mlp_kernels' layout)
        self._np = {"online": self._flat.numpy(), "target": self._target_flat.numpy(), "grad": self._flat_grad.numpy()}
        widths = np.array(self._shapes, dtype=np.int64)
        self._fan_in, self._fan_out = widths[:, 0].copy(), widths[:, 1].copy()
        blocks = np.array([n for i, o in self._shapes for n in (i * o, o)], dtype=np.int64) * self.n_runs
        starts = np.concatenate([[0], np.cumsum(blocks)[:-1]])
        self._w_off, self._b_off = starts[0::2].copy(), starts[1::2].copy()
        acts = self.n_runs * self.n_obs * self._fan_out
        self._a_off = np.concatenate([[0], np.cumsum(acts)[:-1]]).astype(np.int64)
        self._acts = {name: np.zeros(int(acts.sum()), dtype=np.float32) for name in ("online", "target")}
        self._fresh = False  # the online activations are those of the current weights
        self._losses = np.zeros(self.n_runs, dtype=np.float64)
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

    def _forward(self, which: str) -> th.Tensor:
        """The ``online`` or ``target`` networks on every observation, into their activations;
        returns the Q-values ``(runs, n_obs, padded width)`` (a view of the activations)."""
        from crl_sb3.engine.dqn import mlp_kernels

        acts = self._acts[which]
        mlp_kernels.forward(self.n_runs, self._np[which], self._fan_in, self._fan_out, self._w_off, self._b_off,
                            acts, self._a_off, self.n_obs)  # fmt: skip
        q = acts[self._a_off[-1] :].reshape(self.n_runs, self.n_obs, int(self._fan_out[-1]))
        return th.from_numpy(q)

    def forward(self) -> th.Tensor:
        """The online networks on every observation: ``(runs, n_obs, padded width)`` (the pad
        columns are zero). [`train_step`][] and [`greedy`][] take it, so that one forward pass
        serves both. It is a view of the activations the next update overwrites: copy it to keep it."""
        q = self._forward("online")
        self._fresh = True
        return q

    def q_table(self, target: bool = False) -> th.Tensor:
        """``(runs, n_obs, n_actions)``: Q of every observation (a copy)."""
        if target:
            return self._forward("target")[:, :, : self.n_actions].clone()
        return self.forward()[:, :, : self.n_actions].clone()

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

        The backward pass is written out in ``mlp_kernels`` (autograd's graph for these small
        products cost more than the products); ``tests/engine/test_dqn_engine.py`` compares the
        steps with SB3's ``DQN.train``.

        :param table: the [`forward`][] of the current weights, if already computed.
        """
        from crl_sb3.engine.dqn import mlp_kernels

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
        if table is None or not self._fresh:
            self.forward()
        o, a, r, o2, d = (np.ascontiguousarray(t.numpy(), dtype=dt) for t, dt in zip(
            (obs, actions, rewards, next_obs, dones), (np.int64, np.int64, np.float32, np.int64, np.float32)
        ))  # fmt: skip
        mlp_kernels.backward(
            self._np["online"], self._np["grad"], self._fan_in, self._fan_out, self._w_off, self._b_off,
            self._acts["online"], self._a_off, self.n_obs, o, a, r, o2, d, self._target_max,
            np.float32(self.gamma), self.max_grad_norm, self._losses,
        )  # fmt: skip
        self._fresh = False
        self._adam_step()
        return th.from_numpy(self._losses.astype(np.float32))

    def _adam_step(self) -> None:
        if self.optimizer is not None:
            self.optimizer.step()
            return
        from crl_sb3.engine.dqn import mlp_kernels

        self._adam_steps += 1
        beta1, beta2 = self.adam_kwargs["betas"]
        m, v, *vmax = self._adam_state
        kw = self.adam_kwargs
        mlp_kernels.adam(
            self._np["online"], self._np["grad"], m, v, vmax[0] if vmax else m, float(self._adam_steps),
            self.learning_rate, beta1, beta2, kw["eps"], kw["weight_decay"], kw["amsgrad"],
        )  # fmt: skip

    def sync_target(self, tau: float = 1.0) -> None:
        """The target networks move to the online ones (SB3's ``polyak_update``; 1: a copy)."""
        with th.no_grad():
            self._target_flat.mul_(1 - tau)
            self._target_flat.add_(self._flat, alpha=tau)
        self._refresh_target()

    def _refresh_target(self) -> None:
        # the target changes only in sync_target: its best value per observation is kept, not
        # recomputed for every minibatch
        q = self.q_table(target=True)
        if self.bootstrap == "all":
            self._target_max = np.ascontiguousarray(q.max(dim=2).values.numpy())  # real actions
            return
        free = q[:, :, : self.n_free].max(dim=2).values
        if self.bootstrap == "forced":  # rows n_obs.. : the value of the action the rule forces
            free = th.cat([free, q[:, :, self.n_free]], dim=1)
        self._target_max = np.ascontiguousarray(free.numpy())

    # -- interop: one run's networks as torch modules -----------------------------------------
    def load_sequential(self, run: int, q_net: nn.Module, target: nn.Module | None = None) -> None:
        """Copy the ``nn.Linear`` layers of ``q_net`` (and ``target``, default the same) into run ``run``.

        :raises ValueError: when the layers' shapes are not this stack's.
        """
        with th.no_grad():
            self._copy_layers(run, q_net, self.params)
            self._copy_layers(run, target if target is not None else q_net, self.target_params)
        self._fresh = False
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
