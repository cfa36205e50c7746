"""Agents by name, for the benchmarks and the deployment script.

Each entry is a factory ``f(*, obs_mode, control_dt, params, **kwargs) -> Agent`` imported
lazily, so that naming "ppo" does not import torch for an LQR run.

- ``obs_mode``: the env's observation mode, ``"state"`` or ``"sensors"``.
- ``control_dt``: the env's control period [s].
- ``params``: the nominal ``PlantParams`` the agent may be designed from (an agent never sees
  the true parameters of a randomized or extended episode, except the oracle, which recomputes
  σ from ``params`` at the measured extension).
"""

from __future__ import annotations

import importlib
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


def make_agent(
    name: str,
    *,
    obs_mode: str = "sensors",
    control_dt: float = 1e-3,
    params: PlantParams | None = None,
    **kwargs: Any,
) -> Agent:
    """Build the agent called ``name`` (one of ``AGENTS``)."""
    if name not in AGENTS:
        raise InvalidOptionError(f"agent: expected one of {sorted(AGENTS)}, found {name!r}")
    module, attr = AGENTS[name].split(":")
    factory = getattr(importlib.import_module(module), attr)
    return factory(obs_mode=obs_mode, control_dt=control_dt, params=params or PlantParams(), **kwargs)
