"""Learned policies behind the common agent interface: ``PolicyAgent``, ``make_ppo``, ``make_sac``.

The shipped policies (``agents/models/{ppo,sac}.npz`` with a ``.json`` of metadata each) were
trained at a control period T_p = 10 ms on the ``"state"`` observation
[θ1, θ̇1, θ2, θ̇2, d, i] whose velocities are backward differences over T_p. ``PolicyAgent``
runs them on an env of any control period T that divides T_p (k = T_p / T steps per decision),
in either observation mode:

- It keeps the measured angles (θ1, θ2) of its last decision. Every k-th call (the first call
  after a reset included) it forms the policy's observation from the current measurement, with
  θ̇ = (θ − θ_last) / T_p (θ2 difference wrapped to (−π, π]; 0 at the first decision, as the
  env's first observation has), evaluates the numpy policy and holds that current command for
  the next k − 1 calls. This is what the env itself does at T = T_p, so at 1 ms the agent sees
  the same kind of observation it was trained on, and the command is a zero-order hold over
  T_p as in training.
- With ``obs_mode="state"`` and k = 1 the env's observation is used as it comes.

``deterministic`` is accepted for SB3's protocol; the exported policy is always the mean action.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agents.base import InvalidObservationError, check_obs_mode
from agents.numpy_policy import NumpyPolicy
from rip_env.errors import InvalidOptionError
from rip_env.params import PlantParams

MODELS_DIR = Path(__file__).with_name("models")
_TWO_PI = 2.0 * math.pi


def decimation(policy_dt: float, control_dt: float) -> int:
    """k = policy_dt / control_dt, the env steps per policy decision; raises unless a positive integer."""
    for name, v in (("control_dt", control_dt), ("policy_dt", policy_dt)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0 or not math.isfinite(v):
            raise InvalidOptionError(f"{name}: expected a positive number of seconds, found {v!r}")
    k = round(policy_dt / control_dt)
    if k < 1 or abs(k * control_dt - policy_dt) > 1e-9 * policy_dt:
        raise InvalidOptionError(
            f"control_dt: expected the policy's period {policy_dt} s divided by a whole number "
            f"(e.g. {policy_dt} or {policy_dt / 10:g} s), found {control_dt} s"
        )
    return int(k)


class PolicyAgent:
    """A numpy MLP policy trained at period ``policy_dt``, run on an env at ``control_dt``.

    Parameters
    ----------
    policy:
        The exported policy, taking [θ1 rad, θ̇1 rad/s, θ2 rad, θ̇2 rad/s, d m, i A] → [i A].
    obs_mode:
        The env's observation mode, ``"state"`` or ``"sensors"`` (``agents.base``).
    control_dt:
        The env's control period [s]; must divide ``policy_dt``.
    policy_dt:
        The period the policy was trained at [s].
    """

    def __init__(self, policy: NumpyPolicy, *, obs_mode: str, control_dt: float, policy_dt: float) -> None:
        self.obs_dim = check_obs_mode(obs_mode)
        if policy.obs_dim != 6 or policy.act_dim != 1:
            raise InvalidOptionError(
                f"policy: expected 6 inputs (the 'state' layout) and 1 output, found {policy.obs_dim} and {policy.act_dim}"
            )
        self.policy = policy
        self.obs_mode = obs_mode
        self.control_dt = float(control_dt)
        self.policy_dt = float(policy_dt)
        self.k = decimation(self.policy_dt, self.control_dt)
        self.passthrough = obs_mode == "state" and self.k == 1
        # Index of the raw measurements in the env's observation: θ1, θ2, i, d.
        self._idx = (0, 2, 5, 4) if obs_mode == "state" else (0, 1, 2, 3)
        self._x = np.zeros(6)
        self.reset()

    def reset(self) -> None:
        """Forget the last decision; the next call is the first of an episode."""
        self._count = np.zeros(0, dtype=np.int64)
        self._th1 = np.zeros(0)
        self._th2 = np.zeros(0)
        self._held = np.zeros((0, 1), dtype=np.float32)
        self._c1, self._p1, self._p2 = 0, 0.0, 0.0
        self._a1 = np.zeros(1, dtype=np.float32)

    def predict(
        self,
        observation: NDArray[np.floating[Any]],
        state: Any = None,
        episode_start: NDArray[np.bool_] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], Any]:
        """Current command(s) [A] for one observation (obs_dim,) → (1,) or a batch (n, obs_dim) → (n, 1)."""
        obs = np.asarray(observation)
        if obs.shape == (self.obs_dim,):
            if episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0]):
                self._c1 = 0
            action = self._predict_one(obs)
            # A NaN or inf observation reaches the action; one scalar test catches it.
            if not math.isfinite(float(action[0])):
                raise InvalidObservationError(f"observation: expected finite values, found {obs!r}")
            return action, None
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise InvalidObservationError(
                f"observation: expected shape ({self.obs_dim},) or (n, {self.obs_dim}) for "
                f"obs_mode={self.obs_mode!r}, found shape {obs.shape}"
            )
        if not np.all(np.isfinite(obs)):
            raise InvalidObservationError(f"observation: expected finite values, found {obs!r}")
        return self._predict_batch(obs, episode_start), None

    def _predict_one(self, obs: NDArray[np.floating[Any]]) -> NDArray[np.float32]:
        if self.passthrough:
            return self.policy(obs).astype(np.float32)
        if self._c1 % self.k == 0:
            i1, i2, ii, idd = self._idx
            th1, th2 = float(obs[i1]), float(obs[i2])
            if self._c1 == 0:
                self._p1, self._p2 = th1, th2
            x = self._x
            x[0] = th1
            x[1] = (th1 - self._p1) / self.policy_dt
            x[2] = th2
            x[3] = _wrap(th2 - self._p2) / self.policy_dt
            x[4] = obs[idd]
            x[5] = obs[ii]
            self._a1[0] = self.policy(x)[0]
            self._p1, self._p2 = th1, th2
        self._c1 += 1
        return self._a1.copy()

    def _predict_batch(
        self, obs: NDArray[np.floating[Any]], episode_start: NDArray[np.bool_] | None
    ) -> NDArray[np.float32]:
        n = obs.shape[0]
        if self.passthrough:
            return self.policy(obs).astype(np.float32)
        if self._count.shape != (n,):
            self._count = np.zeros(n, dtype=np.int64)
            self._th1, self._th2 = np.zeros(n), np.zeros(n)
            self._held = np.zeros((n, 1), dtype=np.float32)
        if episode_start is not None:
            start = np.asarray(episode_start, dtype=bool).reshape(-1)
            if start.shape != (n,):
                raise InvalidObservationError(f"episode_start: expected {n} flags, found shape {start.shape}")
            self._count[start] = 0
        i1, i2, ii, idd = self._idx
        th1 = obs[:, i1].astype(np.float64)
        th2 = obs[:, i2].astype(np.float64)
        first = self._count == 0
        self._th1[first], self._th2[first] = th1[first], th2[first]
        due = self._count % self.k == 0
        if np.any(due):
            x = np.empty((int(due.sum()), 6))
            x[:, 0] = th1[due]
            x[:, 1] = (th1[due] - self._th1[due]) / self.policy_dt
            x[:, 2] = th2[due]
            x[:, 3] = _wrap(th2[due] - self._th2[due]) / self.policy_dt
            x[:, 4] = obs[due, idd]
            x[:, 5] = obs[due, ii]
            self._held[due] = self.policy(x).astype(np.float32)
            self._th1[due], self._th2[due] = th1[due], th2[due]
        self._count += 1
        return self._held.copy()


def _wrap(a: Any) -> Any:
    """Angle(s) wrapped to [−π, π) [rad]."""
    return (a + math.pi) % _TWO_PI - math.pi


def load_metadata(model: str | Path) -> dict[str, Any]:
    """The ``.json`` metadata of a model given as a path without suffix."""
    path = Path(f"{model}.json")
    if not path.exists():
        raise InvalidOptionError(f"model: expected metadata at {path}, found no such file")
    return json.loads(path.read_text(encoding="utf-8"))


def load_agent(model: str | Path, *, obs_mode: str, control_dt: float) -> PolicyAgent:
    """A ``PolicyAgent`` from ``model.json`` and ``model.npz`` (path without suffix), or, without
    the ``.npz``, from the SB3 ``model.zip`` exported on the fly (needs the rl extra)."""
    meta = load_metadata(model)
    if meta.get("obs_mode") != "state":
        raise InvalidOptionError(f"model {model}: expected a policy trained on obs_mode 'state', found {meta.get('obs_mode')!r}")
    weights = Path(f"{model}.npz")
    if weights.exists():
        policy = NumpyPolicy.load(weights)
    elif Path(f"{model}.zip").exists():
        policy = _export_zip(Path(f"{model}.zip"), meta)
    else:
        raise InvalidOptionError(f"model: expected weights at {weights} or an SB3 {model}.zip, found neither")
    return PolicyAgent(policy, obs_mode=obs_mode, control_dt=control_dt, policy_dt=float(meta["control_dt"]))


def _export_zip(path: Path, meta: dict[str, Any]) -> NumpyPolicy:
    """The numpy export of the SB3 model at ``path`` (its algorithm and scale from ``meta``)."""
    algo = meta.get("algo")
    if algo not in ("ppo", "sac"):
        raise InvalidOptionError(f"model {path}: expected metadata 'algo' 'ppo' or 'sac', found {algo!r}")
    try:
        import stable_baselines3 as sb3
    except ImportError as e:
        raise ModuleNotFoundError(
            f"loading {path} needs stable-baselines3; pip install -e \".[rl]\"", name="stable_baselines3"
        ) from e
    model = (sb3.PPO if algo == "ppo" else sb3.SAC).load(path, device="cpu")
    return NumpyPolicy.from_sb3(model, meta["obs_scale"])


def _make(name: str, obs_mode: str, control_dt: float, model: str | Path | None) -> PolicyAgent:
    return load_agent(MODELS_DIR / name if model is None else model, obs_mode=obs_mode, control_dt=control_dt)


def make_ppo(
    *, obs_mode: str, control_dt: float, params: PlantParams, model: str | Path | None = None, **kwargs: Any
) -> PolicyAgent:
    """The shipped PPO policy (or ``model``, a path without suffix) as an agent.

    ``params`` is accepted for the registry's signature and unused: the policy is learned, not
    designed from a model. Unknown keyword arguments raise ``InvalidOptionError``.
    """
    if kwargs:
        raise InvalidOptionError(f"ppo: unknown argument(s) {sorted(kwargs)}; expected only 'model'")
    return _make("ppo", obs_mode, control_dt, model)


def make_sac(
    *, obs_mode: str, control_dt: float, params: PlantParams, model: str | Path | None = None, **kwargs: Any
) -> PolicyAgent:
    """The shipped SAC policy (or ``model``, a path without suffix) as an agent (see ``make_ppo``)."""
    if kwargs:
        raise InvalidOptionError(f"sac: unknown argument(s) {sorted(kwargs)}; expected only 'model'")
    return _make("sac", obs_mode, control_dt, model)
