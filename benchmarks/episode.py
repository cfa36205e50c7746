"""One benchmark episode: build the agent and the env, roll out, record, compute the metrics.

``run_episode(EpisodeSpec) -> EpisodeResult`` is the unit of work the executors distribute.
Its result depends only on the spec (agent, scenario, seed, horizon): the env is seeded by
``reset(seed=spec.seed)`` and the agent is built fresh for every episode, so the same grid
gives the same numbers on any number of processes or Ray workers. Only the predict timings
differ between runs.

The agent sees the env's observation only. What it exposes for inspection is read after each
``predict`` through ``getattr``, so agents without it still run: ``sigma_hat`` (6 numbers),
``gain`` (F, 4 numbers), ``phase`` (any value; recorded by its ``str``).

Every agent is built from the nominal ``PlantParams()``. The one exception: in an episode whose
plant differs from the nominal one (``EpisodeSpec.tell_truth``, set by the severity families
that change the plant, ``benchmarks.severity``), the agents of ``TRUTH_AGENTS`` (the oracle)
are built from the episode's true parameters (``env.unwrapped.episode_params``, read by this
harness after the reset), and the result says so (``EpisodeResult.told``). No other agent is
given the truth; ``info`` is read for the metrics only.

Excitation cost: for an agent whose ``phase`` is one of ``ESTIMATION_PHASES`` during part of a
balance episode (the self-tuning agent's estimation windows), the ISE of θ2 is split into the
samples inside and outside those windows (``ise_window``, ``ise_outside`` [rad² s], with the
window time ``window_time`` [s]).
"""

from __future__ import annotations

import importlib
import inspect
import math
import time
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import rip_env  # noqa: F401  (registers the env id)
from agents.base import Agent
from agents.registry import AGENTS, make_agent
from benchmarks import metrics
from benchmarks.reference import REFERENCE_AGENT, ReferenceLQR
from benchmarks.scenarios import Scenario, get_scenario
from rip_env import ENV_ID
from rip_env.errors import InvalidActionError, InvalidOptionError
from rip_env.params import PlantParams

OBS_MODES_TRIED: tuple[str, ...] = ("sensors", "state")
"""Observation modes offered to an agent, in order, when it does not say which it needs."""
CONTROL_DTS_TRIED: tuple[float, ...] = (1e-3, 2e-3, 5e-3, 1e-2, 2e-2)
"""Control periods [s] offered to an agent whose factory refuses the default 1 ms."""
CONVERGENCE_TOL = 0.05
"""σ̂ has converged when σ̂2 and σ̂3 stay within 5 % of the truth (``metrics.time_to_converge``)."""
EXTENSION_SETTLED_TOL = 1e-3
"""The extension has stopped moving once it stays within 1 mm of its final value [m]."""

TRUTH_AGENTS: frozenset[str] = frozenset({"oracle-lqr"})
"""Agents told the episode's true plant where it differs from the nominal (module docstring)."""
ESTIMATION_PHASES: frozenset[str] = frozenset({"estimate", "identify"})
"""``phase`` values that mark an estimation window (``agents.self_tuning``)."""
UP_THETA2 = 0.2
"""|θ2| [rad] from upright allowed over the last ``UP_WINDOW`` s of a swing-up episode."""
UP_WINDOW = 1.0
"""Final window of a swing-up episode that must stay up [s]."""

METRIC_NAMES: tuple[str, ...] = (
    "success",
    "time_upright",
    "ise_theta2",
    "rms_theta1",
    "rms_current",
    "peak_current",
    "sigma_error",
    "t_converge",
    "redesigns",
    "window_time",
    "ise_window",
    "ise_outside",
)
"""Per-episode metrics (``EpisodeResult.metrics``), in table order."""


@dataclass(frozen=True)
class AgentSpec:
    """How to build an agent: its name and the env it needs.

    ``name`` is a name of ``agents.registry``, ``reference-lqr``, ``module:factory`` (a
    factory ``f(*, obs_mode, control_dt, params) -> Agent`` as the registry's, imported in each
    worker) or the path of a model (``MODEL.zip``, ``MODEL.json`` or ``MODEL`` without suffix,
    with ``MODEL.json`` and ``MODEL.npz`` or an SB3 ``MODEL.zip`` beside it, as
    ``python -m agents.train`` writes them)."""

    name: str
    obs_mode: str
    control_dt: float
    """Control period [s]."""
    kwargs: tuple[tuple[str, Any], ...] = ()
    """Extra keyword arguments of the agent's factory, as (name, value) pairs (e.g. an agent
    configuration compared in ``benchmarks/mismatch.py``)."""


@dataclass(frozen=True)
class EpisodeSpec:
    """One cell of the benchmark grid."""

    index: int
    """Position in the grid; results are put back in this order."""
    agent: AgentSpec
    scenario: str
    seed: int
    duration: float
    """Episode horizon [s]."""
    record: bool = False
    """Return the decimated trajectory (for the time-series plots)."""
    record_period: float = 0.005
    """Sample period of the returned trajectory [s]."""
    scenario_def: Scenario | None = None
    """The scenario itself when it is not one of ``benchmarks.scenarios.SCENARIOS`` (a
    ``--scenario-file`` entry): it travels with the spec to the workers."""
    options: tuple[tuple[str, Any], ...] = ()
    """Reset options that replace the scenario's, as (key, value) pairs: e.g. ``("params",
    {...})`` for a plant that differs from the nominal one (``benchmarks/families.py``), or
    ``("extension", {...})`` for a per-episode profile."""
    task: str = "balance"
    """The env's task (``"balance"`` or ``"swingup"``)."""
    family: str = ""
    """Severity family of the episode (``benchmarks.severity``), ``""`` for a scenario."""
    level: float | None = None
    """Severity level within ``family`` (``None`` for a scenario: a NaN would make two equal
    specs compare unequal)."""
    tell_truth: bool = False
    """Build ``TRUTH_AGENTS`` from the episode's true parameters (a family that changes the plant)."""


@dataclass
class EpisodeResult:
    """What one episode produced."""

    spec: EpisodeSpec
    metrics: dict[str, float]
    """``METRIC_NAMES`` → value (NaN where it does not apply)."""
    latency: NDArray[np.int64]
    """``metrics.latency_histogram`` of the agent's predict times [µs]."""
    n_steps: int
    terminated: bool
    error: str | None = None
    """An action the env refused (``InvalidActionError``), or an exception the agent raised in
    ``predict``, ends the episode as a failure; the reason is kept here and in the run's notes."""
    trajectory: dict[str, NDArray[np.float64]] | None = None
    phases: list[str] = field(default_factory=list)
    """Phase names; the trajectory's ``phase`` column holds indices into this list."""
    final: dict[str, list[float]] = field(default_factory=dict)
    """At the last step: ``sigma`` (true σ, 6), ``extension`` ([d] m), and where the agent has
    them ``sigma_hat`` (6) and ``gain`` (F, 4)."""
    told: str = "nominal"
    """What the agent was built from: ``"nominal"`` or ``"true plant"`` (``TRUTH_AGENTS``)."""


def nominal_params() -> PlantParams:
    """The nominal plant every agent is designed from (Table 1 at d = 0)."""
    return PlantParams()


MODEL_SUFFIXES = (".zip", ".json", ".npz")


def agent_kind(name: str) -> str:
    """``"registry"``, ``"reference"``, ``"model"`` (a model path) or ``"factory"``
    (``module:factory``); raises ``InvalidOptionError`` for anything else."""
    if name == REFERENCE_AGENT:
        return "reference"
    if name in AGENTS:
        return "registry"
    if model_path(name) is not None:
        return "model"
    module, sep, attr = name.partition(":")
    if sep and module and attr.isidentifier() and all(p.isidentifier() for p in module.split(".")):
        return "factory"
    raise InvalidOptionError(
        f"agent: expected one of {known_agents()}, module:factory or a model path "
        f"(MODEL.zip with MODEL.json), found {name!r}"
    )


def model_path(name: str) -> str | None:
    """The model path without suffix if ``name`` names a model whose ``.json`` exists."""
    from pathlib import Path

    p = Path(name)
    base = p.with_suffix("") if p.suffix in MODEL_SUFFIXES else p
    if Path(f"{base}.json").is_file() and (Path(f"{base}.npz").is_file() or Path(f"{base}.zip").is_file()):
        return str(base)
    return None


def _factory(spec: AgentSpec) -> Any:
    kind = agent_kind(spec.name)
    if kind not in ("registry", "factory"):
        return None
    module, _, attr = (AGENTS[spec.name] if kind == "registry" else spec.name).partition(":")
    return getattr(importlib.import_module(module), attr)


def can_run_task(spec: AgentSpec, task: str) -> bool:
    """Whether the agent can run ``task``: every agent balances; only a factory that declares a
    ``task`` parameter (``self-tuning``'s pipeline, ``swingup-fixed-lqr``) is given another."""
    if task == "balance":
        return True
    factory = _factory(spec)
    return factory is not None and "task" in inspect.signature(factory).parameters


def build_agent(spec: AgentSpec, params: PlantParams | None = None, task: str | None = None) -> Agent:
    """A fresh agent for ``spec`` (``AgentSpec.name``'s four forms), designed from ``params``
    (default the nominal plant) for ``task`` (passed only to factories that declare it)."""
    kind = agent_kind(spec.name)
    params = nominal_params() if params is None else params
    if kind == "reference":
        return ReferenceLQR(obs_mode=spec.obs_mode, control_dt=spec.control_dt, params=params)
    if kind == "registry":
        return make_agent(
            spec.name, obs_mode=spec.obs_mode, control_dt=spec.control_dt, params=params, task=task,
            **dict(spec.kwargs),
        )
    if kind == "model":
        from agents.policy import load_agent

        return load_agent(str(model_path(spec.name)), obs_mode=spec.obs_mode, control_dt=spec.control_dt)
    factory = _factory(spec)
    kw: dict[str, Any] = {"task": task} if task is not None and "task" in inspect.signature(factory).parameters else {}
    return factory(obs_mode=spec.obs_mode, control_dt=spec.control_dt, params=params, **kw)


def known_agents() -> list[str]:
    """Every agent name ``--agents`` accepts besides module:factory and model paths."""
    return [*AGENTS, REFERENCE_AGENT]


def resolve_agent(name: str) -> tuple[AgentSpec | None, str | None]:
    """Find the observation mode and control period agent ``name`` runs with.

    The agent is built once: first with each of ``OBS_MODES_TRIED`` at 1 ms, then at the
    other ``CONTROL_DTS_TRIED``; the first construction that succeeds wins, and the agent's
    own ``obs_mode`` and ``control_dt`` attributes (if it has them) override what was asked.

    Returns
    -------
    (spec, None) when the agent can run, (None, note) with a one-line reason when it cannot
    (its module is not importable yet, its model file is missing, it refuses every setting).
    """
    kind = agent_kind(name)
    if kind in ("registry", "factory"):
        module, _, attr = (AGENTS[name] if kind == "registry" else name).partition(":")
        try:
            mod = importlib.import_module(module)
        except ImportError as e:
            return None, f"skipped {name}: {module} is not importable ({e})"
        if not callable(getattr(mod, attr, None)):
            return None, f"skipped {name}: {module} has no factory {attr!r}"
    last: Exception | None = None
    for dt in CONTROL_DTS_TRIED:
        for obs_mode in OBS_MODES_TRIED:
            try:
                agent = build_agent(AgentSpec(name, obs_mode, dt))
            except (ValueError, OSError, ImportError, AttributeError, TypeError) as e:
                # A factory signals "not this setting" or "not available" by raising; keep
                # the last reason for the note.
                last = e
                continue
            own_dt = getattr(agent, "control_dt", dt)
            own_obs = getattr(agent, "obs_mode", obs_mode)
            return AgentSpec(name, str(own_obs), float(own_dt)), None
    return None, f"skipped {name}: could not be built ({type(last).__name__}: {last})"


def _vector_attr(agent: Any, name: str, size: int) -> NDArray[np.float64] | None:
    v = getattr(agent, name, None)
    if v is None:
        return None
    a = np.asarray(v, dtype=float).reshape(-1)
    return a if a.size == size else None


def run_episode(spec: EpisodeSpec) -> EpisodeResult:
    """Roll out one episode of ``spec`` and compute its metrics (module docstring)."""
    scenario = spec.scenario_def if spec.scenario_def is not None else get_scenario(spec.scenario)
    dt = spec.agent.control_dt
    n_max = int(round(spec.duration / dt))
    if n_max < 1:
        raise InvalidOptionError(
            f"duration: expected at least one control period ({dt} s), found {spec.duration!r} s"
        )
    env = gym.make(ENV_ID, obs_mode=spec.agent.obs_mode, control_dt=dt, max_episode_steps=n_max,
                   episode_seconds=None, task=spec.task)
    options = scenario.reset_options()
    options.update(dict(spec.options))
    obs, info = env.reset(seed=spec.seed, options=options)
    told = "true plant" if spec.tell_truth and spec.agent.name in TRUTH_AGENTS else "nominal"
    # the truth is read here, by the harness, and handed only to TRUTH_AGENTS
    agent = build_agent(spec.agent, env.unwrapped.episode_params if told != "nominal" else None, spec.task)
    agent.reset()

    t = np.full(n_max, np.nan)
    theta1 = np.full(n_max, np.nan)
    theta2 = np.full(n_max, np.nan)
    current = np.full(n_max, np.nan)
    extension = np.full(n_max, np.nan)
    target = np.full(n_max, np.nan)
    sigma = np.full((n_max, 6), np.nan)
    latency_ns = np.zeros(n_max, dtype=np.int64)
    has_sigma_hat = _vector_attr(agent, "sigma_hat", 6) is not None
    has_gain = _vector_attr(agent, "gain", 4) is not None
    has_phase = getattr(agent, "phase", None) is not None
    sigma_hat = np.full((n_max, 6), np.nan) if has_sigma_hat else None
    gain = np.full((n_max, 4), np.nan) if has_gain else None
    phase = np.zeros(n_max, dtype=np.int64) if has_phase else None
    phase_names: list[str] = []
    phase_codes: dict[str, int] = {}

    episode_start = np.ones(1, dtype=bool)
    not_start = np.zeros(1, dtype=bool)
    state: Any = None
    terminated = False
    error: str | None = None
    n = 0
    clock = time.perf_counter_ns
    for k in range(n_max):
        t0 = clock()
        try:
            action, state = agent.predict(obs, state, episode_start, True)
        except Exception as e:  # noqa: BLE001 — an agent that raises fails its episode, with the reason kept
            error = f"agent raised {type(e).__name__}: {e}"
            terminated = True
            break
        latency_ns[k] = clock() - t0
        episode_start = not_start
        if sigma_hat is not None:
            sh = _vector_attr(agent, "sigma_hat", 6)
            if sh is not None:
                sigma_hat[k] = sh
        if gain is not None:
            g = _vector_attr(agent, "gain", 4)
            if g is not None:
                gain[k] = g
        if phase is not None:
            p = str(getattr(agent, "phase", None))
            code = phase_codes.get(p)
            if code is None:
                code = phase_codes[p] = len(phase_names)
                phase_names.append(p)
            phase[k] = code
        a = np.asarray(action, dtype=np.float32).reshape(1)
        try:
            obs, _, terminated, _, info = env.step(a)
        except InvalidActionError as e:
            error = f"{type(e).__name__}: {e}"
            terminated = True
            break
        x = info["state"]
        t[k] = info["time"]
        theta1[k] = x[0]
        theta2[k] = x[2]
        current[k] = info["current"]
        extension[k] = info["extension"]
        target[k] = info["extension_target"]
        sigma[k] = info["sigma"]
        n = k + 1
        if terminated:
            break
    env.close()

    success = not terminated
    if spec.task == "swingup":
        tail = theta2[max(0, n - int(round(UP_WINDOW / dt))):n]
        wrapped = np.abs(np.remainder(tail + np.pi, 2 * np.pi) - np.pi)
        success = success and n == n_max and bool(np.all(wrapped < UP_THETA2))
    m: dict[str, float] = {
        "success": 1.0 if success else 0.0,
        "time_upright": metrics.time_upright(n, dt),
        "ise_theta2": metrics.integral_square(theta2[:n], dt),
        "rms_theta1": metrics.rms(theta1[:n]),
        "rms_current": metrics.rms(current[:n]),
        "peak_current": metrics.peak_abs(current[:n]),
        "sigma_error": math.nan,
        "t_converge": math.nan,
        "redesigns": math.nan,
        "window_time": math.nan,
        "ise_window": math.nan,
        "ise_outside": math.nan,
    }
    window_codes = [i for i, p in enumerate(phase_names) if p in ESTIMATION_PHASES]
    if phase is not None and spec.task == "balance" and window_codes and n:
        inside = np.isin(phase[:n], window_codes)
        m["window_time"] = float(np.count_nonzero(inside) * dt)
        m["ise_window"] = metrics.integral_square(theta2[:n][inside], dt)
        m["ise_outside"] = metrics.integral_square(theta2[:n][~inside], dt)
    if sigma_hat is not None and n:
        err = metrics.relative_error(sigma_hat[:n], sigma[:n])
        m["sigma_error"] = float(err[-1])
        settled = metrics.settle_time(t[:n], extension[:n], EXTENSION_SETTLED_TOL)
        m["t_converge"] = metrics.time_to_converge(t[:n], err, CONVERGENCE_TOL, settled)
    if gain is not None:
        m["redesigns"] = float(metrics.count_redesigns(gain[:n]))

    final: dict[str, list[float]] = {}
    if n:
        final["sigma"] = sigma[n - 1].tolist()
        final["extension"] = [float(extension[n - 1])]
        if sigma_hat is not None:
            final["sigma_hat"] = sigma_hat[n - 1].tolist()
        if gain is not None:
            final["gain"] = gain[n - 1].tolist()
    trajectory = None
    if spec.record:
        every = max(1, int(round(spec.record_period / dt)))
        sl = slice(0, n, every)
        trajectory = {
            "t": t[sl], "theta1": theta1[sl], "theta2": theta2[sl], "current": current[sl],
            "extension": extension[sl], "extension_target": target[sl], "sigma": sigma[sl],
        }
        if sigma_hat is not None:
            trajectory["sigma_hat"] = sigma_hat[sl]
        if phase is not None:
            trajectory["phase"] = phase[sl].astype(float)
    return EpisodeResult(
        spec=spec,
        metrics=m,
        latency=metrics.latency_histogram(latency_ns[: max(n, 1)] / 1e3),
        n_steps=n,
        terminated=bool(terminated),
        error=error,
        trajectory=trajectory,
        phases=phase_names,
        final=final,
        told=told,
    )
