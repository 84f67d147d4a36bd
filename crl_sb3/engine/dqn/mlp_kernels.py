"""Numba kernels of the stacked Q-networks: the forward pass on every observation and the
backward pass of SB3's DQN loss, one run per loop iteration.

A batch of small networks (18 observations, 64 units) is too small for BLAS: in torch, the
dispatch of the ~40 operations of one update cost three times their arithmetic. Here one call
does every run's update, and a run's arithmetic depends on its own parameters only, so its
results do not depend on the batch it is in nor on the thread count.

Layout (``networks.StackedQNetworks``): every layer's parameters of every run in one flat
``float32`` array, layer-major -- layer ``k``'s weights of run ``r`` (``fan_in x fan_out``,
input-major) start at ``w_off[k] + r * fan_in * fan_out``, its bias at ``b_off[k] + r * fan_out``.
Activations are kept the same way: layer ``k``'s outputs on every observation for run ``r``
(``n_obs x fan_out``, after the ReLU for hidden layers, the Q-values for the last) start at
``a_off[k] + r * n_obs * fan_out``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, prange


class Layout(NamedTuple):
    """Where every run's layers and activations are in the flat arrays (see the module's docstring).

    :ivar fan_in: ``(layers,)``, each layer's inputs.
    :ivar fan_out: ``(layers,)``, each layer's outputs.
    :ivar w_off: ``(layers,)``, where each layer's weights start.
    :ivar b_off: ``(layers,)``, where each layer's biases start.
    :ivar a_off: ``(layers,)``, where each layer's activations start.
    :ivar n_obs: the observations (the one-hot input's width).
    """

    fan_in: np.ndarray
    fan_out: np.ndarray
    w_off: np.ndarray
    b_off: np.ndarray
    a_off: np.ndarray
    n_obs: int


class Minibatch(NamedTuple):
    """Every run's minibatch ``(runs, batch)`` and its targets' best values.

    :ivar obs: the observations (``int64``).
    :ivar actions: the actions taken (``int64``).
    :ivar rewards: the rewards (``float32``).
    :ivar next_obs: the next observations (``int64``).
    :ivar dones: 1 where the episode terminated (``float32``).
    :ivar target_max: ``(runs, n_obs)``, the target network's best value per observation.
    """

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_obs: np.ndarray
    dones: np.ndarray
    target_max: np.ndarray


@njit(cache=True, fastmath=True)
def _forward_run(r, flat, acts, layout):
    fan_in, fan_out, w_off, b_off, a_off, n_obs = layout
    n_layers = fan_in.shape[0]
    prev = acts[0:1].reshape((1, 1))
    for k in range(n_layers):
        nin, nout = fan_in[k], fan_out[k]
        w = flat[w_off[k] + r * nin * nout : w_off[k] + (r + 1) * nin * nout].reshape((nin, nout))
        b = flat[b_off[k] + r * nout : b_off[k] + (r + 1) * nout]
        out = acts[a_off[k] + r * n_obs * nout : a_off[k] + (r + 1) * n_obs * nout].reshape((n_obs, nout))
        if k == 0:  # a one-hot input: the layer's row of the observation
            for s in range(n_obs):
                for j in range(nout):
                    out[s, j] = w[s, j] + b[j]
        else:
            np.dot(prev, w, out)  # BLAS, through numba
            for s in range(n_obs):
                for j in range(nout):
                    out[s, j] += b[j]
        if k < n_layers - 1:
            for s in range(n_obs):
                for j in range(nout):
                    if out[s, j] < 0.0:
                        out[s, j] = 0.0
        prev = out


@njit(cache=True, parallel=True)
def forward(n_runs, flat, fan_in, fan_out, w_off, b_off, acts, a_off, n_obs):
    """Every run's layers on every observation into ``acts``."""
    layout = Layout(fan_in, fan_out, w_off, b_off, a_off, n_obs)
    for r in prange(n_runs):
        _forward_run(r, flat, acts, layout)


@njit(cache=True, fastmath=True)
def _sum_squares(x):
    acc = np.float32(0.0)
    for t in range(x.shape[0]):
        acc += x[t] * x[t]
    return np.float64(acc)


@njit(cache=True, fastmath=True)
def _backward_run(r, flat, grad, acts, layout, batch, gamma, max_grad_norm, losses):
    fan_in, fan_out, w_off, b_off, a_off, n_obs = layout
    obs, actions, rewards, next_obs, dones, target_max = batch
    n_layers = fan_in.shape[0]
    last = n_layers - 1
    nq = fan_out[last]
    q = acts[a_off[last] + r * n_obs * nq : a_off[last] + (r + 1) * n_obs * nq].reshape((n_obs, nq))
    batch = obs.shape[1]
    dz = np.zeros((n_obs, nq), dtype=np.float32)
    loss = 0.0
    for j in range(batch):
        s, a = obs[r, j], actions[r, j]
        # SB3's TD target r + (1 - done) * gamma * max_a Q_target(s', a), in float32 as there
        target = rewards[r, j] + (np.float32(1.0) - dones[r, j]) * gamma * target_max[r, next_obs[r, j]]
        d = q[s, a] - target
        # the smooth L1 (Huber, beta 1) loss; its gradient is the error clipped to [-1, 1]
        if abs(d) < 1.0:
            loss += 0.5 * d * d
            g = d
        else:
            loss += abs(d) - 0.5
            g = 1.0 if d > 0 else -1.0
        dz[s, a] += np.float32(g) / np.float32(batch)
    losses[r] = loss / batch
    sumsq = 0.0
    for k in range(last, -1, -1):
        nin, nout = fan_in[k], fan_out[k]
        gw = grad[w_off[k] + r * nin * nout : w_off[k] + (r + 1) * nin * nout].reshape((nin, nout))
        gb = grad[b_off[k] + r * nout : b_off[k] + (r + 1) * nout]
        gb[:] = 0.0
        for s in range(n_obs):
            for j in range(nout):
                gb[j] += dz[s, j]
        sumsq += _sum_squares(gb)
        if k == 0:  # the one-hot layer: its weights' gradient is the rows' gradient
            gw[:, :] = dz
            sumsq += _sum_squares(gw.ravel())
            break
        w = flat[w_off[k] + r * nin * nout : w_off[k] + (r + 1) * nin * nout].reshape((nin, nout))
        prev = acts[a_off[k - 1] + r * n_obs * nin : a_off[k - 1] + (r + 1) * n_obs * nin].reshape((n_obs, nin))
        np.dot(prev.T, dz, gw)
        down = np.dot(dz, w.T)
        for s in range(n_obs):
            for i in range(nin):
                if prev[s, i] == 0.0:  # a ReLU unit that is off passes no gradient back
                    down[s, i] = 0.0
        sumsq += _sum_squares(gw.ravel())
        dz = down
    # torch's clip_grad_norm_: scale the run's gradient to norm max_grad_norm when above it
    coef = max_grad_norm / (np.sqrt(sumsq) + 1e-6)
    if coef < 1.0:
        c = np.float32(coef)
        for k in range(n_layers):
            nin, nout = fan_in[k], fan_out[k]
            start = w_off[k] + r * nin * nout
            for t in range(start, start + nin * nout):
                grad[t] *= c
            start = b_off[k] + r * nout
            for t in range(start, start + nout):
                grad[t] *= c


@njit(cache=True, parallel=True)
def backward(
    flat,
    grad,
    fan_in,
    fan_out,
    w_off,
    b_off,
    acts,
    a_off,
    n_obs,
    obs,
    actions,
    rewards,
    next_obs,
    dones,
    target_max,
    gamma,
    max_grad_norm,
    losses,
):
    """Every run's clipped gradient of its mean Huber loss on its minibatch into ``grad`` (the
    activations ``acts`` are the forward pass of the current parameters, ``target_max`` the
    target networks' best value per observation); the losses into ``losses``."""
    layout = Layout(fan_in, fan_out, w_off, b_off, a_off, n_obs)
    batch = Minibatch(obs, actions, rewards, next_obs, dones, target_max)
    for r in prange(obs.shape[0]):
        _backward_run(r, flat, grad, acts, layout, batch, gamma, max_grad_norm, losses)


@njit(cache=True, parallel=True, fastmath=False)
def adam(param, grad, exp_avg, exp_avg_sq, max_exp_avg_sq, step, lr, beta1, beta2, eps, weight_decay, amsgrad):
    """One step of ``torch.optim.Adam`` (its documented algorithm, as its fused CPU kernel
    computes it: scalars in double, the element-wise update in float32) on flat ``float32`` arrays;
    ``step`` is the step's number (from 1)."""
    bias_correction1 = 1.0 - beta1**step
    bias_correction2_sqrt = np.sqrt(1.0 - beta2**step)
    step_size = np.float32(lr / bias_correction1)
    c1 = np.float32(1.0 - beta1)
    b2, c2 = np.float32(beta2), np.float32(1.0 - beta2)
    root2 = np.float32(bias_correction2_sqrt)
    epsilon, decay = np.float32(eps), np.float32(weight_decay)
    for t in prange(param.shape[0]):
        g = grad[t]
        if decay != 0.0:
            g = g + param[t] * decay
        m = exp_avg[t]
        m = m + c1 * (g - m)  # torch's lerp with a weight below 0.5
        v = exp_avg_sq[t] * b2 + c2 * g * g
        exp_avg[t] = m
        exp_avg_sq[t] = v
        if amsgrad:
            if v > max_exp_avg_sq[t]:
                max_exp_avg_sq[t] = v
            v = max_exp_avg_sq[t]
        param[t] = param[t] - step_size * m / (np.sqrt(v) / root2 + epsilon)
