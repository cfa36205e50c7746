"""Train, ship and evaluate the learned policies.

Train into a run directory (never into the package; default ``runs/ALGO-seedS``)::

    python -m agents.train --algo ppo --timesteps 1500000 --seed 0 --out runs/ppo-seed0

The run directory then holds ``ALGO.zip`` (the SB3 model), ``ALGO.npz`` (its numpy export),
``ALGO.json`` (metadata: the exact env id, ``env_kwargs`` and wrappers, command, versions,
scores), ``checkpoints/``, ``best/`` and ``eval/``. Shipping a run's model into
``agents/models`` (what the benchmarks and ``make_agent("ppo")`` load) is a separate, explicit
step that refuses to overwrite a shipped model without ``--force``::

    python -m agents.train --ship runs/ppo-seed0 [--force]

Train one run per seed, one after another (``--executor local``, the default) or as Ray tasks
of one CPU each (``--executor ray``, on a local Ray or the cluster at ``--ray-address``); every
run directory is the one ``--seed S`` writes (``agents.sweep``)::

    python -m agents.train --algo ppo --seeds 0 1 2 3 --executor ray --out "runs/ppo-seed{seed}"

Export a checkpoint of an earlier run as a model of its own (into ``--out``)::

    python -m agents.train --algo sac --export runs/sac-seed0/checkpoints/sac_200000_steps.zip --out runs/sac-200k

Evaluate a model with the fast numpy agent (success = upright for the whole episode)::

    python -m agents.train --evaluate agents/models/ppo --episodes 100 --scenario nominal
    python -m agents.train --evaluate agents/models/ppo --episodes 100 --control-dt 0.001

Hyperparameters: ``agents/config/ALGO.yml`` in rl-baselines3-zoo's layout, keyed by env id
(``RotaryPendulumExtensibleRL-v0``: 10 ms, ``"state"`` observation, fixed observation scale,
``rip_env.rl``; see ``docs/learning.md``), with domain randomization over extension profiles,
plant parameters and sensor noise as its ``env_wrapper`` (``agents.wrappers``). The same file
runs under ``python -m rl_zoo3.train -conf``. All randomness derives from ``--seed``.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import os
import platform
import shlex
import shutil
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

import rip_env
from rip_env.errors import InvalidOptionError
from rip_env.rl import RL_DEFAULTS, RL_ENV_ID

CONFIG_DIR = Path(__file__).with_name("config")
MODELS_DIR = Path(__file__).with_name("models")
RUNS_DIR = Path("runs")
"""Default parent of the run directories (relative to the working directory)."""
ALGOS = ("ppo", "sac")
RL_INSTALL_HINT = 'pip install -e ".[rl]"  (or pip install "rip-env[rl]")'
MODEL_SUFFIXES = (".zip", ".npz", ".json")

EVAL_FREQ = 20_000
"""EvalCallback period [env steps summed over the training envs]."""
N_EVAL_EPISODES = 5
CHECKPOINT_FREQ = 100_000
"""CheckpointCallback period [env steps summed over the training envs]."""

SCENARIOS: dict[str, float | dict[str, Any]] = {
    "nominal": 0.0,
    "constant-0.45": 0.45,
    "ramp-0-0.55": {"profile": "ramp", "start": 0.0, "end": 0.55, "t0": 2.0, "duration": 10.0},
    "step-0-0.5": {"profile": "step", "start": 0.0, "end": 0.5, "at": 5.0},
    # The full-stroke cases of benchmarks/scenarios.py, for a quick look without the grid.
    "constant-0.58": 0.58,
    "ramp-0-0.6": {"profile": "ramp", "start": 0.0, "end": 0.60, "t0": 2.0, "duration": 12.0},
    "step-0-0.6": {"profile": "step", "start": 0.0, "end": 0.60, "at": 5.0},
    "sinusoid-0.3-0.3": {"profile": "sinusoid", "mean": 0.30, "amplitude": 0.30, "period": 10.0},
}
"""Evaluation scenarios: the extension option of each (metres, seconds)."""

EVAL_SEED0 = 10_000
"""Evaluation episodes use seeds EVAL_SEED0, EVAL_SEED0 + 1, ... (disjoint from training)."""

ZOO_KEYS = ("n_timesteps", "policy", "n_envs", "normalize", "env_kwargs", "env_wrapper")
"""Keys of an rl-zoo block that are not arguments of the SB3 algorithm."""


def require_rl() -> None:
    """Raise ``ModuleNotFoundError`` with the install command unless torch and SB3 import."""
    for name in ("torch", "stable_baselines3"):
        try:
            importlib.import_module(name)
        except ImportError as e:
            raise ModuleNotFoundError(
                f"agents.train needs {name}, which is not installed; install the rl extra: {RL_INSTALL_HINT}",
                name=name,
            ) from e


# ---------------------------------------------------------------------- configuration
def default_config(algo: str) -> Path:
    """``agents/config/ALGO.yml``."""
    return CONFIG_DIR / f"{algo}.yml"


def load_config(algo: str, path: str | Path | None = None, env_id: str = RL_ENV_ID) -> dict[str, Any]:
    """The rl-zoo hyperparameter block of ``env_id`` in the YAML file at ``path``
    (default ``agents/config/ALGO.yml``), checked for the keys training needs."""
    path = default_config(algo) if path is None else Path(path)
    if not path.exists():
        raise InvalidOptionError(f"config: expected a YAML file, found no file at {path}")
    with open(path, encoding="utf-8") as f:
        data = yaml.safe_load(f)
    if not isinstance(data, Mapping) or env_id not in data:
        found = sorted(data) if isinstance(data, Mapping) else type(data).__name__
        raise InvalidOptionError(f"config {path}: expected a mapping with key {env_id!r}, found {found}")
    cfg = dict(data[env_id])
    for key in ("n_timesteps", "policy"):
        if key not in cfg:
            raise InvalidOptionError(f"config {path}: expected key {key!r} under {env_id!r}, found {sorted(cfg)}")
    if cfg.get("normalize"):
        raise InvalidOptionError(
            f"config {path}: expected normalize: false (the observation scale is fixed, rip_env.rl), "
            f"found {cfg['normalize']!r}"
        )
    kwargs = cfg.get("env_kwargs") or {}
    if not isinstance(kwargs, Mapping):
        raise InvalidOptionError(f"config {path}: expected env_kwargs to be a mapping, found {kwargs!r}")
    wrapper_specs(cfg.get("env_wrapper"))
    return cfg


def wrapper_specs(spec: Any) -> list[tuple[str, dict[str, Any]]]:
    """rl-zoo's ``env_wrapper`` value as a list of (``module.Class``, keyword arguments)."""
    if spec is None:
        return []
    items = spec if isinstance(spec, list) else [spec]
    out: list[tuple[str, dict[str, Any]]] = []
    for item in items:
        if isinstance(item, str):
            out.append((item, {}))
        elif isinstance(item, Mapping) and len(item) == 1:
            name, kwargs = next(iter(item.items()))
            out.append((str(name), dict(kwargs or {})))
        else:
            raise InvalidOptionError(
                f"env_wrapper: expected 'module.Class' or {{'module.Class': {{kwargs}}}}, found {item!r}"
            )
    return out


def _wrapper_class(name: str) -> Any:
    module, _, cls = name.rpartition(".")
    try:
        return getattr(importlib.import_module(module), cls)
    except (ImportError, AttributeError, ValueError) as e:
        raise InvalidOptionError(f"env_wrapper: expected an importable module.Class, found {name!r} ({e})") from e


def obs_scale(env_kwargs: Mapping[str, Any]) -> list[float]:
    """The observation factors of ``RL_ENV_ID`` built with ``env_kwargs``."""
    from rip_env.rl import OBS_SCALE

    return [float(s) for s in env_kwargs.get("obs_scale", OBS_SCALE)]


def make_env(
    cfg: Mapping[str, Any], *, randomize: bool, reward_scale: bool = False, **overrides: Any
) -> gym.Env[Any, Any]:
    """One env as training (``randomize``, ``reward_scale``) or evaluation sees it:
    ``gym.make(RL_ENV_ID, **env_kwargs, **overrides)`` plus the config's wrappers
    (``DomainRandomization`` only with ``randomize``, ``RewardScale`` only with ``reward_scale``).
    """
    env: gym.Env[Any, Any] = gym.make(RL_ENV_ID, **{**dict(cfg.get("env_kwargs") or {}), **overrides})
    for name, kwargs in wrapper_specs(cfg.get("env_wrapper")):
        kind = name.rsplit(".", 1)[-1]
        if (kind == "DomainRandomization" and not randomize) or (kind == "RewardScale" and not reward_scale):
            continue
        env = _wrapper_class(name)(env, **kwargs)
    return env


def _algo_kwargs(cfg: Mapping[str, Any]) -> tuple[int, dict[str, Any]]:
    """(training envs, SB3 keyword arguments) of an rl-zoo block."""
    kw = {k: v for k, v in cfg.items() if k not in ZOO_KEYS}
    n_envs = int(cfg.get("n_envs", 1))
    if n_envs < 1:
        raise InvalidOptionError(f"n_envs: expected an integer >= 1, found {cfg.get('n_envs')!r}")
    pk = dict(kw.pop("policy_kwargs", {}) or {})
    if "net_arch" in pk:
        pk["net_arch"] = list(pk["net_arch"])
    kw["policy_kwargs"] = pk
    return n_envs, kw


def _progress_callback() -> Any:
    """A tqdm progress bar over timesteps (SB3's own bar needs ``rich``, not a dependency here)."""
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm.auto import tqdm

    class TqdmCallback(BaseCallback):
        def _on_training_start(self) -> None:
            self.bar = tqdm(total=self.locals["total_timesteps"], unit="step", smoothing=0.05, mininterval=2.0)

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            if self.n_calls % 500 == 0 and self.model.ep_info_buffer:
                r = np.mean([ep["r"] for ep in self.model.ep_info_buffer])
                length = np.mean([ep["l"] for ep in self.model.ep_info_buffer])
                self.bar.set_postfix(ep_return=f"{r:.2f}", ep_len=f"{length:.0f}", refresh=False)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return TqdmCallback()


def versions() -> dict[str, str]:
    """Library versions recorded in the model metadata."""
    import stable_baselines3
    import torch

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "torch": torch.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "gymnasium": gym.__version__,
    }


def check_seed(seed: Any, name: str = "seed") -> int:
    """``seed`` as an int >= 0 (what numpy, torch and SB3 accept), else ``InvalidOptionError``."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidOptionError(f"{name}: expected an integer >= 0, found {seed!r}")
    return int(seed)


def resolve_timesteps(cfg: Mapping[str, Any], timesteps: int | None) -> int:
    """``timesteps``, or the config's ``n_timesteps`` when ``None``; a positive integer."""
    if timesteps is None:
        timesteps = int(cfg["n_timesteps"])
    if isinstance(timesteps, bool) or not (isinstance(timesteps, int) and timesteps > 0):
        raise InvalidOptionError(f"timesteps: expected a positive integer, found {timesteps!r}")
    return timesteps


def _check_out(out: Path, algo: str, force: bool) -> None:
    """Refuse to write into the package's models folder, or over a model without ``force``."""
    if out.resolve() == MODELS_DIR.resolve():
        raise InvalidOptionError(
            f"--out: expected a run directory, found the shipped models folder {MODELS_DIR}; "
            "train into runs/ and ship with --ship RUN_DIR"
        )
    existing = [str(out / f"{algo}{s}") for s in MODEL_SUFFIXES if (out / f"{algo}{s}").exists()]
    if existing and not force:
        raise InvalidOptionError(
            f"--out: expected a directory without an {algo} model, found {existing}; "
            "pass --force to overwrite or choose another --out"
        )


def train(
    algo: str,
    timesteps: int | None = None,
    seed: int = 0,
    *,
    config: str | Path | None = None,
    out: str | Path | None = None,
    tensorboard: str | None = None,
    progress: bool = True,
    eval_episodes: int = 100,
    eval_freq: int = EVAL_FREQ,
    n_eval_episodes: int = N_EVAL_EPISODES,
    checkpoint_freq: int = CHECKPOINT_FREQ,
    force: bool = False,
    command: str | None = None,
    sweep: Mapping[str, Any] | None = None,
) -> Path:
    """Train ``algo`` for ``timesteps`` env steps (default: the config's ``n_timesteps``) into
    the run directory ``out`` (default ``runs/ALGO-seedS``) and write ``out/ALGO.{zip,npz,json}``.

    Returns the metadata path. ``eval_episodes`` nominal episodes of the exported agent give
    the score stored in the metadata (0 skips it). Nothing is written into ``agents/models``:
    ``ship`` does that. ``sweep`` (the seeds, executor and command of a seed sweep this run
    belongs to, ``agents.sweep``) is recorded in the metadata as given.
    """
    require_rl()
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback, EvalCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.utils import set_random_seed

    if algo not in ALGOS:
        raise InvalidOptionError(f"algo: expected one of {ALGOS}, found {algo!r}")
    seed = check_seed(seed)
    cfg = load_config(algo, config)
    timesteps = resolve_timesteps(cfg, timesteps)
    if tensorboard is not None:
        try:
            import tensorboard as _tb  # noqa: F401
        except ImportError as e:
            raise ModuleNotFoundError(
                "--tensorboard needs the tensorboard package, which is not installed; "
                'install the tensorboard extra: pip install -e ".[tensorboard]"',
                name="tensorboard",
            ) from e
    run_dir = RUNS_DIR / f"{algo}-seed{seed}" if out is None else Path(out)
    _check_out(run_dir, algo, force)
    run_dir.mkdir(parents=True, exist_ok=True)
    # One thread: the machine is small and shared, and a [64, 64] MLP gains nothing from more.
    torch.set_num_threads(1)
    set_random_seed(seed)
    n_envs, kw = _algo_kwargs(cfg)

    venv = make_vec_env(lambda: make_env(cfg, randomize=True, reward_scale=True), n_envs=n_envs, seed=seed)
    eval_env = Monitor(make_env(cfg, randomize=False))
    eval_env.reset(seed=seed + 1_000_000)
    eval_cb = EvalCallback(
        eval_env, n_eval_episodes=n_eval_episodes, eval_freq=max(1, eval_freq // n_envs),
        best_model_save_path=str(run_dir / "best"), log_path=str(run_dir / "eval"),
        deterministic=True, verbose=0,
    )
    ckpt_cb = CheckpointCallback(
        save_freq=max(1, checkpoint_freq // n_envs), save_path=str(run_dir / "checkpoints"), name_prefix=algo,
    )
    callbacks = [eval_cb, ckpt_cb] + ([_progress_callback()] if progress else [])
    cls = PPO if algo == "ppo" else SAC
    model = cls(cfg["policy"], venv, seed=seed, verbose=0, tensorboard_log=tensorboard, device="cpu", **kw)
    t0 = time.perf_counter()
    model.learn(total_timesteps=timesteps, callback=CallbackList(callbacks), tb_log_name=f"{algo}-seed{seed}")
    wall = time.perf_counter() - t0

    # Keep the final model unless the periodic evaluation saw a better one.
    final_score = _sb3_nominal_return(model, cfg, episodes=10, seed=seed + 2_000_000)
    chosen, chosen_score, chosen_step = "final", final_score, int(model.num_timesteps)
    best_zip = run_dir / "best" / "best_model.zip"
    if best_zip.exists():
        best = cls.load(best_zip, device="cpu")
        best_score = _sb3_nominal_return(best, cfg, episodes=10, seed=seed + 2_000_000)
        if best_score > final_score:
            means = [float(np.mean(r)) for r in eval_cb.evaluations_results]
            # EvalCallback keeps the first evaluation that reached the best mean.
            step = int(eval_cb.evaluations_timesteps[int(np.argmax(means))])
            model, chosen, chosen_score, chosen_step = best, "best-eval", best_score, step
    meta_path = write_model(
        model, algo, cfg, run_dir, config=config, eval_episodes=eval_episodes,
        record={
            "command": command or "python -m agents.train " + shlex.join(sys.argv[1:]),
            "seed": seed,
            "timesteps": timesteps,
            "wall_time_s": round(wall, 1),
            "shipped": chosen,
            "shipped_timestep": chosen_step,
            "shipped_return_10ep": round(float(chosen_score), 3),
            **({"sweep": dict(sweep)} if sweep is not None else {}),
        },
    )
    venv.close()
    eval_env.close()
    return meta_path


def sb3_env_record(env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """How to build the env an SB3 model of this project loads with: the id, the exact
    ``env_kwargs`` and wrappers, the same as plain ``RotaryPendulumExtensible-v0`` arguments,
    and the one-liner."""
    kwargs = {k: v for k, v in env_kwargs.items() if k != "obs_scale"}
    base = {**RL_DEFAULTS, **kwargs}
    return {
        "env_id": RL_ENV_ID,
        "env_kwargs": dict(env_kwargs),
        "wrappers": [],
        "equivalent": {
            "env_id": rip_env.ENV_ID,
            "env_kwargs": base,
            "wrappers": [{"rip_env.rl.ScaledObservation": {"scale": obs_scale(env_kwargs)}}],
        },
        "load": (
            f"PPO.load(ZIP, env=gym.make({RL_ENV_ID!r}"
            + "".join(f", {k}={v!r}" for k, v in env_kwargs.items()) + "))  # SAC likewise; import rip_env first"
        ),
    }


def write_model(
    model: Any,
    algo: str,
    cfg: Mapping[str, Any],
    out: str | Path,
    *,
    config: str | Path | None,
    eval_episodes: int,
    record: Mapping[str, Any],
) -> Path:
    """Write ``out/algo.zip``, the numpy export ``out/algo.npz`` and the metadata ``out/algo.json``.

    ``record`` (command, seed, timesteps, wall time, ...) goes into the metadata after the
    model's own settings; ``eval_episodes`` nominal episodes of the exported agent are scored.
    """
    from agents.numpy_policy import NumpyPolicy

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / f"{algo}.zip")
    env_kwargs = dict(cfg.get("env_kwargs") or {})
    scale = obs_scale(env_kwargs)
    policy = NumpyPolicy.from_sb3(model, scale)
    policy.save(out / f"{algo}.npz")
    base = {**RL_DEFAULTS, **{k: v for k, v in env_kwargs.items() if k != "obs_scale"}}
    meta: dict[str, Any] = {
        "algo": algo,
        "env_id": rip_env.ENV_ID,
        "obs_mode": base["obs_mode"],
        "control_dt": float(base["control_dt"]),
        "physics_dt": float(base["physics_dt"]),
        "obs_scale": scale,
        "activation": policy.activation,
        "output": policy.output,
        "net_arch": [int(w.shape[0]) for w in policy.weights[:-1]],
        "sb3_env": sb3_env_record(env_kwargs),
        **record,
        "versions": versions(),
        "config": {"file": str(config or default_config(algo)), algo: dict(cfg)},
        "machine": f"{platform.machine()}, {os.cpu_count()} CPU",
    }
    meta_path = out / f"{algo}.json"
    _write_json(meta_path, meta)
    if eval_episodes > 0:
        meta["evaluation"] = {"nominal": evaluate(out / algo, episodes=eval_episodes, scenario="nominal")}
        _write_json(meta_path, meta)
    return meta_path


def export_checkpoint(
    algo: str,
    checkpoint: str | Path,
    *,
    config: str | Path | None = None,
    out: str | Path,
    eval_episodes: int = 100,
    force: bool = False,
    record: Mapping[str, Any] | None = None,
) -> Path:
    """Write a checkpoint that ``train`` saved (``RUN/checkpoints/ALGO_N_steps.zip``) as the
    model of the run directory ``out``. The metadata records the checkpoint's step count and
    ``record`` (how it was trained)."""
    require_rl()
    from stable_baselines3 import PPO, SAC

    if algo not in ALGOS:
        raise InvalidOptionError(f"algo: expected one of {ALGOS}, found {algo!r}")
    path = Path(checkpoint)
    if not path.is_file():
        raise InvalidOptionError(f"checkpoint: expected an SB3 .zip, found no file at {path}")
    out = Path(out)
    _check_out(out, algo, force)
    model = (PPO if algo == "ppo" else SAC).load(path, device="cpu")
    cfg = load_config(algo, config)
    info = {
        "command": "python -m agents.train " + shlex.join(sys.argv[1:]),
        "checkpoint": path.name,
        "timesteps": int(model.num_timesteps),
        "shipped": f"checkpoint at {int(model.num_timesteps)} steps",
        "shipped_timestep": int(model.num_timesteps),
    }
    info.update(record or {})
    return write_model(model, algo, cfg, out, config=config, eval_episodes=eval_episodes, record=info)


def run_model(run_dir: str | Path) -> tuple[str, Path]:
    """(algo, path without suffix) of the one model in ``run_dir``; raises unless there is exactly one."""
    run = Path(run_dir)
    if not run.is_dir():
        raise InvalidOptionError(f"run directory: expected a folder written by training, found no folder at {run}")
    found = [a for a in ALGOS if all((run / f"{a}{s}").exists() for s in MODEL_SUFFIXES)]
    if len(found) != 1:
        raise InvalidOptionError(
            f"run directory {run}: expected exactly one model ALGO.zip/.npz/.json with ALGO in {ALGOS}, "
            f"found {found or sorted(p.name for p in run.iterdir())}"
        )
    return found[0], run / found[0]


def ship(run_dir: str | Path, *, to: str | Path = MODELS_DIR, force: bool = False) -> list[Path]:
    """Copy the model of ``run_dir`` (``ALGO.zip``, ``.npz``, ``.json``) into ``to`` (default
    ``agents/models``, what ``make_agent`` and the benchmarks load). Refuses to replace an
    existing model there unless ``force``. Returns the written paths."""
    algo, model = run_model(run_dir)
    dest = Path(to)
    targets = [dest / f"{algo}{s}" for s in MODEL_SUFFIXES]
    existing = [str(t) for t in targets if t.exists()]
    if existing and not force:
        raise InvalidOptionError(
            f"ship: expected no {algo} model in {dest}, found {existing}; pass --force to replace it"
        )
    dest.mkdir(parents=True, exist_ok=True)
    for suffix, target in zip(MODEL_SUFFIXES, targets):
        shutil.copyfile(f"{model}{suffix}", target)
    return targets


def _write_json(path: Path, data: Mapping[str, Any]) -> None:
    path.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n", encoding="utf-8")


def _sb3_nominal_return(model: Any, cfg: Mapping[str, Any], episodes: int, seed: int) -> float:
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    env = Monitor(make_env(cfg, randomize=False))
    env.reset(seed=seed)
    mean, _ = evaluate_policy(model, env, n_eval_episodes=episodes, deterministic=True)
    env.close()
    return float(mean)


# ---------------------------------------------------------------------- evaluation
def evaluate(
    model: str | Path,
    *,
    episodes: int = 100,
    scenario: str = "nominal",
    control_dt: float | None = None,
    obs_mode: str | None = None,
    seed0: int = EVAL_SEED0,
    episode_seconds: float = 20.0,
) -> dict[str, Any]:
    """Run the exported agent (``model`` = path without suffix) on ``episodes`` seeded episodes.

    Returns ``success_rate`` (fraction upright for the whole episode), ``mean_return`` (per
    second of sim time, 40 at best for 20 s), ``mean_time_up`` [s] and the settings used.
    ``control_dt`` defaults to the model's own period; a shorter one exercises the agent's
    decimation (``agents.policy.PolicyAgent``). The env is the model's own
    (``sb3_env.equivalent`` of its metadata) without the observation scale, which the exported
    policy folds in.
    """
    from agents.policy import load_agent, load_metadata

    if scenario not in SCENARIOS:
        raise InvalidOptionError(f"scenario: expected one of {sorted(SCENARIOS)}, found {scenario!r}")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise InvalidOptionError(f"episodes: expected a positive integer, found {episodes!r}")
    meta = load_metadata(model)
    dt = float(meta["control_dt"] if control_dt is None else control_dt)
    mode = meta["obs_mode"] if obs_mode is None else obs_mode
    agent = load_agent(model, obs_mode=mode, control_dt=dt)
    kwargs = dict(meta.get("sb3_env", {}).get("equivalent", {}).get("env_kwargs") or RL_DEFAULTS)
    kwargs.update(control_dt=dt, obs_mode=mode, episode_seconds=episode_seconds)
    env = gym.make(rip_env.ENV_ID, **kwargs)
    options = {"extension": SCENARIOS[scenario]}
    upright = 0
    returns, times = [], []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed0 + k, options=options)
        agent.reset()
        ret, terminated, truncated, t = 0.0, False, False, 0.0
        while not (terminated or truncated):
            action, _ = agent.predict(obs)
            obs, r, terminated, truncated, info = env.step(action)
            ret += float(r)
            t = float(info["time"])
        upright += int(not terminated)
        returns.append(ret)
        times.append(t)
    env.close()
    return {
        "scenario": scenario,
        "extension": SCENARIOS[scenario],
        "episodes": episodes,
        "seeds": f"{seed0}..{seed0 + episodes - 1}",
        "control_dt": dt,
        "obs_mode": mode,
        "success_rate": upright / episodes,
        "mean_return": float(np.mean(returns)),
        "mean_time_up_s": float(np.mean(times)),
    }


# ---------------------------------------------------------------------- command line
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m agents.train", description=__doc__.split("\n\n")[0],
        epilog="Training needs the rl extra: " + RL_INSTALL_HINT,
    )
    p.add_argument("--algo", choices=ALGOS, help="algorithm to train (or of --export)")
    p.add_argument("--timesteps", type=int, default=None, help="env steps to train (default: the config's n_timesteps)")
    seeds = p.add_mutually_exclusive_group()
    seeds.add_argument("--seed", type=int, default=None, help="seed of everything random (default 0)")
    seeds.add_argument("--seeds", type=int, nargs="+", default=None, metavar="S",
                       help="a seed sweep: one run per seed, into --out with its {seed} placeholder "
                            "(default runs/ALGO-seed{seed})")
    p.add_argument("--executor", default="local", choices=("local", "ray"),
                   help="where the --seeds runs train: one after another here (local, default) or as "
                        "Ray tasks of one CPU each (ray, pip install 'rip-env[ray]')")
    p.add_argument("--ray-address", default=None, metavar="ADDR",
                   help="with --executor ray: a running cluster (default: start a local ray.init())")
    p.add_argument("--workers", type=int, default=None,
                   help="with --executor ray and no --ray-address: CPUs of the local Ray (default: all)")
    p.add_argument("--config", default=None, help="rl-zoo YAML keyed by env id (default agents/config/ALGO.yml)")
    p.add_argument("--tensorboard", default=None, metavar="DIR", help='TensorBoard log folder (pip install -e ".[tensorboard]")')
    p.add_argument("--out", default=None, metavar="RUN_DIR",
                   help="run directory for the model, checkpoints and logs (default runs/ALGO-seedSEED); "
                        "with --seeds, {seed} in it is replaced by each seed")
    p.add_argument("--force", action="store_true", help="overwrite a model in --out, or a shipped one with --ship")
    p.add_argument("--eval-episodes", type=int, default=100, help="nominal episodes scored into the metadata")
    p.add_argument("--eval-freq", type=int, default=EVAL_FREQ, help=f"EvalCallback period in env steps (default {EVAL_FREQ})")
    p.add_argument("--checkpoint-freq", type=int, default=CHECKPOINT_FREQ,
                   help=f"checkpoint period in env steps (default {CHECKPOINT_FREQ})")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--ship", metavar="RUN_DIR",
                   help="copy RUN_DIR's model into agents/models (refuses to replace one without --force)")
    p.add_argument("--ship-to", default=str(MODELS_DIR), metavar="DIR", help="where --ship copies to (default agents/models)")
    p.add_argument("--evaluate", metavar="MODEL", help="evaluate MODEL (path without suffix) instead of training")
    p.add_argument("--export", metavar="CHECKPOINT",
                   help="write a checkpoint .zip of --algo from an earlier run as the model of --out")
    p.add_argument("--episodes", type=int, default=100, help="episodes for --evaluate (default 100)")
    p.add_argument("--scenario", default="nominal", help=f"comma-separated names from {list(SCENARIOS)}, or 'all'")
    p.add_argument("--control-dt", type=float, default=None, help="env control period for --evaluate [s]")
    p.add_argument("--obs-mode", default=None, choices=("state", "sensors"), help="env obs_mode for --evaluate")
    p.add_argument("--record", action="store_true", help="with --evaluate: store the figures in MODEL.json")
    return p


def _model_path(parser: argparse.ArgumentParser, text: str) -> Path:
    """MODEL as the path without suffix; ``MODEL.zip``/``.npz``/``.json`` are accepted too."""
    path = Path(text)
    if path.suffix in MODEL_SUFFIXES:
        path = path.with_suffix("")
    missing = [f"{path}{s}" for s in (".npz", ".json") if not Path(f"{path}{s}").exists()]
    if missing:
        parser.error(f"--evaluate: expected a model path (without suffix) with .npz and .json, found no {missing}")
    return path


def _check_args(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    modes = [name for name in ("evaluate", "export", "ship") if getattr(args, name)]
    if len(modes) > 1:
        parser.error(f"expected at most one of --evaluate, --export, --ship, found {['--' + m for m in modes]}")
    for name in ("timesteps", "episodes", "eval_freq", "checkpoint_freq"):
        v = getattr(args, name)
        if v is not None and v < 1:
            parser.error(f"--{name.replace('_', '-')}: expected a positive integer, found {v}")
    if args.eval_episodes < 0:
        parser.error(f"--eval-episodes: expected an integer >= 0, found {args.eval_episodes}")
    if args.control_dt is not None and not (args.control_dt > 0 and np.isfinite(args.control_dt)):
        parser.error(f"--control-dt: expected a positive number of seconds, found {args.control_dt}")
    if args.executor == "ray" and args.tensorboard is not None:
        parser.error("--tensorboard: expected --executor local with it (Ray workers' TensorBoard files would "
                     "stay on the workers), found --executor ray")
    if args.tensorboard is not None and importlib.util.find_spec("tensorboard") is None:
        parser.error('--tensorboard: expected the tensorboard package, found it missing; pip install -e ".[tensorboard]"')
    if args.config is not None and not Path(args.config).is_file():
        parser.error(f"--config: expected a YAML file, found no file at {args.config}")
    if args.seed is not None and args.seed < 0:
        parser.error(f"--seed: expected an integer >= 0, found {args.seed}")
    sweep_flags = [flag for flag, given in (
        ("--seeds", args.seeds is not None), ("--executor", args.executor != "local"),
        ("--ray-address", args.ray_address is not None), ("--workers", args.workers is not None),
    ) if given]
    if sweep_flags and modes:
        parser.error(f"{sweep_flags[0]}: expected training (--algo without {', '.join('--' + m for m in modes)}), "
                     f"found --{modes[0]}")
    if args.executor != "ray" and (args.ray_address is not None or args.workers is not None):
        flag = "--ray-address" if args.ray_address is not None else "--workers"
        parser.error(f"{flag}: expected --executor ray with it, found --executor {args.executor}")
    if args.workers is not None and args.workers < 1:
        parser.error(f"--workers: expected an integer >= 1, found {args.workers}")
    if args.seeds is not None:
        from agents.sweep import check_seeds

        try:
            check_seeds(args.seeds)
        except InvalidOptionError as e:
            parser.error(f"--{e}")
    if args.evaluate:
        names = list(SCENARIOS) if args.scenario == "all" else args.scenario.split(",")
        bad = [n for n in names if n not in SCENARIOS]
        if bad:
            parser.error(f"--scenario: expected names from {list(SCENARIOS)} or 'all', found {bad}")
        return
    if args.ship:
        return
    if args.algo is None:
        parser.error("expected --algo ppo|sac (or --evaluate MODEL, or --ship RUN_DIR)")
    if args.export and not Path(args.export).is_file():
        parser.error(f"--export: expected an SB3 checkpoint .zip, found no file at {args.export}")
    if args.export and args.out is None:
        parser.error("--export: expected --out RUN_DIR for the exported model")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m agents.train``."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    parser = _parser()
    args = parser.parse_args(argv)
    args.command = "python -m agents.train " + shlex.join(sys.argv[1:] if argv is None else argv)
    _check_args(parser, args)
    try:
        return _run(parser, args)
    except InvalidOptionError as e:
        parser.error(str(e))
    except ModuleNotFoundError as e:
        if e.name in ("torch", "stable_baselines3", "tensorboard"):
            parser.exit(2, f"{parser.prog}: error: {e}\n")
        raise
    return 2  # pragma: no cover - parser.error exits


def _run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    if args.ship:
        for path in ship(args.ship, to=args.ship_to, force=args.force):
            print(f"wrote {path}")
        return 0
    if args.evaluate:
        model = _model_path(parser, args.evaluate)
        names = list(SCENARIOS) if args.scenario == "all" else args.scenario.split(",")
        results = []
        for name in names:
            t0 = time.perf_counter()
            r = evaluate(model, episodes=args.episodes, scenario=name, control_dt=args.control_dt, obs_mode=args.obs_mode)
            r["wall_s"] = round(time.perf_counter() - t0, 1)
            results.append(r)
            print(json.dumps(r))
        if args.record:
            path = Path(f"{model}.json")
            meta = json.loads(path.read_text(encoding="utf-8"))
            table = meta.setdefault("evaluation", {})
            for r in results:
                key = r["scenario"] if r["control_dt"] == meta["control_dt"] else f"{r['scenario']}@{r['control_dt']}s"
                if r["obs_mode"] != meta["obs_mode"]:
                    key += f"/{r['obs_mode']}"
                table[key] = {k: v for k, v in r.items() if k != "wall_s"}
            _write_json(path, meta)
        return 0
    require_rl()
    if args.seeds is not None or args.executor == "ray":
        return _run_sweep(args)
    if args.export:
        path = export_checkpoint(
            args.algo, args.export, config=args.config, out=args.out, eval_episodes=args.eval_episodes,
            force=args.force,
        )
    else:
        path = train(
            args.algo, args.timesteps, 0 if args.seed is None else args.seed, config=args.config, out=args.out,
            tensorboard=args.tensorboard,
            progress=not args.no_progress, eval_episodes=args.eval_episodes, eval_freq=args.eval_freq,
            checkpoint_freq=args.checkpoint_freq, force=args.force, command=args.command,
        )
    print(path.read_text(encoding="utf-8"))
    print(f"model written to {path.parent}; ship it with: python -m agents.train --ship {path.parent}")
    return 0


def _run_sweep(args: argparse.Namespace) -> int:
    """``--seeds`` (or ``--executor ray``): train every seed and print one summary line per run."""
    from agents.sweep import sweep

    seeds = args.seeds if args.seeds is not None else [0 if args.seed is None else args.seed]
    t0 = time.perf_counter()
    paths = sweep(
        args.algo, seeds, executor=args.executor, ray_address=args.ray_address, workers=args.workers,
        out=args.out, timesteps=args.timesteps, config=args.config, progress=not args.no_progress,
        eval_episodes=args.eval_episodes, eval_freq=args.eval_freq, checkpoint_freq=args.checkpoint_freq,
        force=args.force, command=args.command,
    )
    wall = time.perf_counter() - t0
    for path in paths:
        meta = json.loads(path.read_text(encoding="utf-8"))
        nominal = meta.get("evaluation", {}).get("nominal", {})
        print(json.dumps({
            "seed": meta["seed"], "run_dir": str(path.parent), "shipped": meta["shipped"],
            "shipped_return_10ep": meta["shipped_return_10ep"], "wall_time_s": meta["wall_time_s"],
            "nominal_success_rate": nominal.get("success_rate"),
        }))
    print(f"{len(paths)} runs on {args.executor} in {wall:.1f} s; ship one with: "
          f"python -m agents.train --ship {paths[0].parent}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
