"""A stable-baselines3 actor's deterministic path, exported to numpy and run by one numba kernel.

SB3's ``model.predict`` costs a few hundred microseconds (tensor conversion, torch dispatch);
a 1 kHz loop needs a few. The exported policy is a plain MLP::

    h₀ = x,  hₖ = act(Wₖ hₖ₋₁ + bₖ)  (hidden layers),  z = W_L h_{L−1} + b_L
    PPO ("clip"):   a = clip(z, low, high)                     (SB3 clips a Box action in predict)
    SAC ("squash"): a = low + (tanh(z) + 1)·(high − low)/2     (SB3 squashes, then unscales)

with act = tanh (PPO's default) or ReLU (SAC's default). A fixed observation scale s
(``agents.wrappers.ScaledObservation``) is folded into the first layer, W₀ ← W₀·diag(s), so the
exported policy takes the raw observation. Weights are stored in an ``.npz`` (``save``/``load``)
and evaluated in float64.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from agents.base import InvalidObservationError
from rip_env.errors import InvalidOptionError

ACTIVATIONS = ("tanh", "relu")
OUTPUTS = ("clip", "squash")


@numba.njit(cache=True, nogil=True)
def _forward(
    flat: NDArray[np.float64],
    sizes: NDArray[np.int64],
    modes: NDArray[np.int64],
    bounds: NDArray[np.float64],
    x: NDArray[np.float64],
    out: NDArray[np.float64],
    h0: NDArray[np.float64],
    h1: NDArray[np.float64],
) -> None:
    """MLP forward pass for a batch x (n, sizes[0]) into out (n, sizes[-1]).

    ``flat`` holds, layer after layer, W (sizes[k+1] × sizes[k], row-major) then b;
    ``modes`` = (hidden activation: 0 tanh / 1 relu, output: 0 clip / 1 squash);
    ``bounds`` = (low..., high...) of the action; h0, h1 are scratch of length max(sizes).
    """
    n_layers = sizes.shape[0] - 1
    n_out = sizes[n_layers]
    for r in range(x.shape[0]):
        for j in range(sizes[0]):
            h0[j] = x[r, j]
        src, dst = h0, h1
        off = 0
        for k in range(n_layers):
            n_in, n_o = sizes[k], sizes[k + 1]
            b_off = off + n_in * n_o
            last = k == n_layers - 1
            for j in range(n_o):
                acc = flat[b_off + j]
                row = off + j * n_in
                for m in range(n_in):
                    acc += flat[row + m] * src[m]
                if not last:
                    if modes[0] == 0:
                        acc = np.tanh(acc)
                    elif acc < 0.0:
                        acc = 0.0
                dst[j] = acc
            off = b_off + n_o
            src, dst = dst, src
        for j in range(n_out):
            lo, hi = bounds[j], bounds[n_out + j]
            z = src[j]
            if modes[1] == 0:
                out[r, j] = min(max(z, lo), hi)
            else:
                out[r, j] = lo + 0.5 * (np.tanh(z) + 1.0) * (hi - lo)


class NumpyPolicy:
    """A deterministic MLP policy: observation (n, obs_dim) or (obs_dim,) → action (n, 1) or (1,).

    Parameters
    ----------
    weights:
        Per layer, W of shape (out, in), first layer first (torch ``Linear.weight`` order).
    biases:
        Per layer, b of shape (out,).
    activation:
        Hidden activation, ``"tanh"`` or ``"relu"``.
    output:
        ``"clip"`` (PPO: clip the mean to the bounds) or ``"squash"`` (SAC: tanh, then scale).
    low, high:
        Action bounds, shape (act_dim,) [A].
    """

    def __init__(
        self,
        weights: Sequence[NDArray[np.floating[Any]]],
        biases: Sequence[NDArray[np.floating[Any]]],
        activation: str,
        output: str,
        low: NDArray[np.floating[Any]],
        high: NDArray[np.floating[Any]],
    ) -> None:
        if activation not in ACTIVATIONS:
            raise InvalidOptionError(f"activation: expected one of {ACTIVATIONS}, found {activation!r}")
        if output not in OUTPUTS:
            raise InvalidOptionError(f"output: expected one of {OUTPUTS}, found {output!r}")
        if len(weights) != len(biases) or not weights:
            raise InvalidOptionError(
                f"weights/biases: expected the same non-zero number of layers, found {len(weights)} and {len(biases)}"
            )
        ws = [np.ascontiguousarray(w, dtype=np.float64) for w in weights]
        bs = [np.ascontiguousarray(b, dtype=np.float64) for b in biases]
        sizes = [ws[0].shape[1] if ws[0].ndim == 2 else -1]
        for k, (w, b) in enumerate(zip(ws, bs)):
            if w.ndim != 2 or w.shape[1] != sizes[-1] or b.shape != (w.shape[0],):
                raise InvalidOptionError(
                    f"layer {k}: expected W of shape (out, {sizes[-1]}) and b of shape (out,), "
                    f"found W {w.shape} and b {b.shape}"
                )
            sizes.append(w.shape[0])
        lo = np.asarray(low, dtype=np.float64).reshape(-1)
        hi = np.asarray(high, dtype=np.float64).reshape(-1)
        if lo.shape != (sizes[-1],) or hi.shape != lo.shape or np.any(~(lo < hi)):
            raise InvalidOptionError(
                f"action bounds: expected low < high of shape ({sizes[-1]},), found {lo} and {hi}"
            )
        self.weights = tuple(ws)
        self.biases = tuple(bs)
        self.activation = activation
        self.output = output
        self.low, self.high = lo, hi
        self.obs_dim, self.act_dim = sizes[0], sizes[-1]
        self._flat = np.concatenate([np.concatenate([w.ravel(), b]) for w, b in zip(ws, bs)])
        self._sizes = np.asarray(sizes, dtype=np.int64)
        self._modes = np.array([ACTIVATIONS.index(activation), OUTPUTS.index(output)], dtype=np.int64)
        self._bounds = np.concatenate([lo, hi])
        width = int(max(sizes))
        self._h0, self._h1 = np.zeros(width), np.zeros(width)
        self._x1 = np.zeros((1, self.obs_dim))
        self._y1 = np.zeros((1, self.act_dim))

    # ------------------------------------------------------------------ inference
    def __call__(self, observation: NDArray[np.floating[Any]]) -> NDArray[np.float64]:
        """Actions for one observation (obs_dim,) → (act_dim,) or a batch (n, obs_dim) → (n, act_dim)."""
        x = np.asarray(observation)
        if x.shape == (self.obs_dim,):
            self._x1[0] = x
            _forward(self._flat, self._sizes, self._modes, self._bounds, self._x1, self._y1, self._h0, self._h1)
            return self._y1[0].copy()
        if x.ndim != 2 or x.shape[1] != self.obs_dim:
            raise InvalidObservationError(
                f"observation: expected shape ({self.obs_dim},) or (n, {self.obs_dim}), found {x.shape}"
            )
        xb = np.ascontiguousarray(x, dtype=np.float64)
        out = np.empty((x.shape[0], self.act_dim))
        _forward(self._flat, self._sizes, self._modes, self._bounds, xb, out, self._h0, self._h1)
        return out

    # ------------------------------------------------------------------ export / io
    @classmethod
    def from_sb3(cls, model: Any, obs_scale: Sequence[float] | None = None) -> NumpyPolicy:
        """Export the deterministic actor of an SB3 ``PPO`` or ``SAC`` model (MLP policy, Box actions).

        ``obs_scale`` (obs_dim,) is the fixed factor the model's inputs were multiplied by; it is
        folded into the first layer so the result takes unscaled observations.
        """
        import torch as th
        from stable_baselines3 import PPO, SAC

        policy = model.policy
        if isinstance(model, PPO):
            if getattr(policy, "use_sde", False):
                raise InvalidOptionError("PPO export: expected use_sde=False, found a gSDE policy")
            layers = list(policy.mlp_extractor.policy_net) + [policy.action_net]
            output = "clip"
        elif isinstance(model, SAC):
            actor = policy.actor
            if getattr(actor, "use_sde", False):
                raise InvalidOptionError("SAC export: expected use_sde=False, found a gSDE actor")
            layers = list(actor.latent_pi) + [actor.mu]
            output = "squash"
        else:
            raise InvalidOptionError(f"model: expected a stable_baselines3 PPO or SAC, found {type(model).__name__}")
        weights, biases, acts = [], [], set()
        for layer in layers:
            if isinstance(layer, th.nn.Linear):
                weights.append(layer.weight.detach().cpu().double().numpy().copy())
                biases.append(layer.bias.detach().cpu().double().numpy().copy())
            elif isinstance(layer, th.nn.Tanh):
                acts.add("tanh")
            elif isinstance(layer, th.nn.ReLU):
                acts.add("relu")
            else:
                raise InvalidOptionError(
                    f"export: expected Linear, Tanh or ReLU layers, found {type(layer).__name__}"
                )
        if len(acts) > 1:
            raise InvalidOptionError(f"export: expected one hidden activation, found {sorted(acts)}")
        activation = acts.pop() if acts else "tanh"
        if obs_scale is not None:
            s = np.asarray(obs_scale, dtype=np.float64)
            if s.shape != (weights[0].shape[1],):
                raise InvalidOptionError(
                    f"obs_scale: expected shape ({weights[0].shape[1]},), found {s.shape}"
                )
            weights[0] = weights[0] * s[None, :]
        space = model.action_space
        return cls(weights, biases, activation, output, space.low, space.high)

    def save(self, path: str | Path) -> None:
        """Write the weights to an ``.npz`` (``load`` reads it back)."""
        arrays: dict[str, NDArray[Any]] = {
            "activation": np.array(self.activation),
            "output": np.array(self.output),
            "low": self.low,
            "high": self.high,
            "n_layers": np.array(len(self.weights)),
        }
        for k, (w, b) in enumerate(zip(self.weights, self.biases)):
            arrays[f"W{k}"] = w
            arrays[f"b{k}"] = b
        np.savez(path, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> NumpyPolicy:
        """Read a policy written by ``save``."""
        with np.load(path, allow_pickle=False) as z:
            n = int(z["n_layers"])
            return cls(
                [z[f"W{k}"] for k in range(n)],
                [z[f"b{k}"] for k in range(n)],
                str(z["activation"]),
                str(z["output"]),
                z["low"],
                z["high"],
            )
