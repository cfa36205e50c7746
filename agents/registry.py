"""Agents by name, for the benchmarks and the deployment script.

Each entry is a factory ``f(*, obs_mode, control_dt, params, **kwargs) -> Agent`` imported
lazily, so that naming "ppo" does not import torch for an LQR run.

- ``obs_mode``: the env's observation mode, ``"state"`` or ``"sensors"``.
- ``control_dt``: the env's control period [s].
- ``params``: the nominal ``PlantParams`` the agent may be designed from (an agent never sees
  the true parameters of a randomized or extended episode, except the oracle, which recomputes
  σ from ``params`` at the measured extension).
- ``task`` (only for factories that declare it): the env's task.

``make_agent(name, env=env)`` reads all of them from the env.
"""

from __future__ import annotations

import importlib
import inspect
import math
import os
from typing import Any

from agents.base import Agent
from rip_env.errors import InvalidOptionError
from rip_env.params import PlantParams

AGENTS: dict[str, str] = {
    "fixed-lqr": "agents.fixed_lqr:make",
    "self-tuning": "agents.self_tuning:make",
    "oracle-lqr": "agents.oracle:make",
    "swingup-fixed-lqr": "agents.swingup_agent:make",
    "ppo": "agents.policy:make_ppo",
    "sac": "agents.policy:make_sac",
}


class AgentEnvMismatchError(InvalidOptionError):
    """An agent setting passed to ``make_agent`` disagrees with the env it was given."""


def _env_settings(env: Any) -> dict[str, Any]:
    """obs_mode, control_dt [s], task and nominal params of ``env`` (any wrapper of
    ``RotaryPendulumExtensible-v0``, or its vector env), read from the base env."""
    base = getattr(env, "unwrapped", env)
    single = base._envs[0] if hasattr(base, "_envs") else base  # the vector env's first slot
    missing = [a for a in ("obs_mode", "control_dt", "task", "params") if not hasattr(single, a)]
    if missing:
        raise InvalidOptionError(
            f"env: expected a RotaryPendulumExtensible-v0 env (or a wrapper of one), found "
            f"{type(base).__name__} without {missing}"
        )
    outer = getattr(env, "single_observation_space", getattr(env, "observation_space", None))
    inner = getattr(base, "single_observation_space", getattr(base, "observation_space", None))
    if outer is not None and inner is not None and outer != inner:
        raise InvalidOptionError(
            "env: expected the env's own observation (agents take the raw measurements), found a "
            f"wrapper that changes it ({env}); pass env.unwrapped"
        )
    return {"obs_mode": single.obs_mode, "control_dt": float(single.control_dt), "task": single.task,
            "params": single.params}


def _same(name: str, given: Any, from_env: Any) -> bool:
    if name == "control_dt":
        return math.isclose(float(given), float(from_env), rel_tol=1e-9, abs_tol=0.0)
    return bool(given == from_env)


def make_agent(
    name: str,
    env: Any = None,
    *,
    obs_mode: str | None = None,
    control_dt: float | None = None,
    params: PlantParams | None = None,
    task: str | None = None,
    rig_file: str | os.PathLike[str] | None = None,
    **kwargs: Any,
) -> Agent:
    """Build the agent called ``name`` (one of ``AGENTS``).

    With ``env`` (a ``gym.make``/``gym.make_vec`` env of ``RotaryPendulumExtensible-v0``, any
    wrappers that keep its observation), the agent takes the env's ``obs_mode``,
    ``control_dt`` [s], ``task`` and nominal ``params`` (its constructor's plant, not an
    episode's randomized one); any of them also passed here must equal the env's, else
    ``AgentEnvMismatchError`` names both. Without ``env``: ``obs_mode="sensors"``,
    ``control_dt=1e-3``, ``params=PlantParams()``, as before. ``task`` (the env's or the one
    passed) goes to factories that declare a ``task`` parameter.

    ``rig_file``: a rig file written by ``python -m agents.commission`` (``agents.rig``); the
    parameters it identified replace the nominal ones (``params`` and the env's), so the agent
    is designed from *this* rig. A bad file raises ``agents.rig.RigFileError`` naming the field.
    """
    if name not in AGENTS:
        raise InvalidOptionError(f"agent: expected one of {sorted(AGENTS)}, found {name!r}")
    given = {"obs_mode": obs_mode, "control_dt": control_dt, "params": params, "task": task}
    if env is not None:
        from_env = _env_settings(env)
        for key, value in given.items():
            if value is not None and not _same(key, value, from_env[key]):
                raise AgentEnvMismatchError(
                    f"{key}: expected the env's {from_env[key]!r}, found {value!r} passed to make_agent "
                    f"({name!r}); leave it out to take the env's, or leave out env"
                )
        settings = from_env
    else:
        settings = {
            "obs_mode": "sensors" if obs_mode is None else obs_mode,
            "control_dt": 1e-3 if control_dt is None else control_dt,
            "params": PlantParams() if params is None else params,
            "task": task,
        }
    if rig_file is not None:
        if params is not None:
            raise InvalidOptionError("params, rig_file: expected at most one model of the plant, found both")
        from agents.rig import load_rig

        settings["params"] = load_rig(rig_file).params()
    module, attr = AGENTS[name].split(":")
    factory = getattr(importlib.import_module(module), attr)
    call = {k: settings[k] for k in ("obs_mode", "control_dt", "params")}
    # Only a factory that declares ``task`` gets it (the others do not say which tasks they
    # serve, so they are not refused one).
    if settings["task"] is not None and "task" in inspect.signature(factory).parameters:
        call["task"] = settings["task"]
    return factory(**call, **kwargs)
