"""Train, export and evaluate the learned policies.

Train (writes ``OUT/ALGO.zip``, ``OUT/ALGO.npz``, ``OUT/ALGO.json``; checkpoints and evaluation
logs under ``--logdir``)::

    python -m agents.train --algo ppo --timesteps 1000000 --seed 0 --out agents/models

Ship a checkpoint of an earlier run instead of its automatic choice::

    python -m agents.train --algo sac --export runs/sac-seed0/checkpoints/sac_200000_steps.zip

Evaluate a shipped model with the fast numpy agent (success = upright for the whole episode)::

    python -m agents.train --evaluate agents/models/ppo --episodes 100 --scenario nominal
    python -m agents.train --evaluate agents/models/ppo --episodes 100 --control-dt 0.001

Training uses ``RotaryPendulumExtensible-v0`` at the control period of ``agents/config/sb3.yaml``
(10 ms: see ``docs/learning.md``), the realistic sensor path (``obs_mode="state"``), a fixed
observation scale and domain randomization over extension profiles, plant parameters and
sensor noise (``agents.wrappers``). All randomness derives from ``--seed``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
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

DEFAULT_CONFIG = Path(__file__).with_name("config") / "sb3.yaml"
MODELS_DIR = Path(__file__).with_name("models")
ALGOS = ("ppo", "sac")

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


# ---------------------------------------------------------------------- configuration
def load_config(path: str | Path = DEFAULT_CONFIG, env_id: str = rip_env.ENV_ID) -> dict[str, Any]:
    """The configuration block of ``env_id`` in the YAML file at ``path``."""
    with open(path, encoding="utf-8") as f:
        data = yaml.safe_load(f)
    if not isinstance(data, Mapping) or env_id not in data:
        found = sorted(data) if isinstance(data, Mapping) else type(data).__name__
        raise InvalidOptionError(f"config {path}: expected a mapping with key {env_id!r}, found {found}")
    cfg = dict(data[env_id])
    for key in ("env", "obs_scale", "ppo", "sac", "eval"):
        if key not in cfg:
            raise InvalidOptionError(f"config {path}: expected key {key!r} under {env_id!r}, found {sorted(cfg)}")
    return cfg


def episode_steps(env_cfg: Mapping[str, Any], control_dt: float | None = None) -> int:
    """Steps of one episode of ``episode_seconds`` at ``control_dt`` [s] (default: the config's)."""
    dt = float(env_cfg["control_dt"] if control_dt is None else control_dt)
    return int(round(float(env_cfg["episode_seconds"]) / dt))


def make_env(
    cfg: Mapping[str, Any],
    *,
    randomize: bool,
    scaled: bool,
    control_dt: float | None = None,
    **overrides: Any,
) -> gym.Env[Any, Any]:
    """One env as training (``randomize``, ``scaled``) or evaluation sees it.

    ``control_dt`` [s] defaults to the config's; ``overrides`` go to ``gym.make``.
    """
    from agents.wrappers import DomainRandomization, RandomizationConfig, ScaledObservation

    e = cfg["env"]
    dt = float(e["control_dt"] if control_dt is None else control_dt)
    kwargs = {
        "obs_mode": e["obs_mode"], "control_dt": dt, "physics_dt": float(e["physics_dt"]),
        "sensors": e.get("sensors", "realistic"), "max_episode_steps": episode_steps(e, dt),
    }
    kwargs.update(overrides)
    env: gym.Env[Any, Any] = gym.make(rip_env.ENV_ID, **kwargs)
    if randomize:
        rc = dict(cfg.get("randomization") or {})
        rc.setdefault("episode_seconds", float(e["episode_seconds"]))
        env = DomainRandomization(env, RandomizationConfig.from_dict(rc))
    if scaled:
        env = ScaledObservation(env, cfg["obs_scale"])
    return env


# ---------------------------------------------------------------------- training
def _algo_kwargs(cfg: Mapping[str, Any], algo: str) -> tuple[int, float, dict[str, Any]]:
    """(training envs, reward scale, SB3 keyword arguments) of ``algo``'s config block."""
    kw = dict(cfg[algo])
    n_envs = int(kw.pop("n_envs", 1))
    reward_scale = float(kw.pop("reward_scale", 1.0))
    if not reward_scale > 0:
        raise InvalidOptionError(f"{algo}.reward_scale: expected a positive number, found {reward_scale!r}")
    pk = dict(kw.pop("policy_kwargs", {}) or {})
    if "net_arch" in pk:
        pk["net_arch"] = list(pk["net_arch"])
    kw["policy_kwargs"] = pk
    return n_envs, reward_scale, kw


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


def train(
    algo: str,
    timesteps: int,
    seed: int,
    *,
    config: str | Path = DEFAULT_CONFIG,
    out: str | Path = MODELS_DIR,
    logdir: str | Path = "runs",
    tensorboard: str | None = None,
    progress: bool = True,
    eval_episodes: int = 100,
    command: str | None = None,
) -> Path:
    """Train ``algo`` for ``timesteps`` env steps and write ``out/algo.{zip,npz,json}``.

    Returns the metadata path. ``eval_episodes`` nominal episodes of the exported agent give
    the score stored in the metadata (0 skips it).
    """
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback, EvalCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.utils import set_random_seed

    if algo not in ALGOS:
        raise InvalidOptionError(f"algo: expected one of {ALGOS}, found {algo!r}")
    if not (isinstance(timesteps, int) and timesteps > 0):
        raise InvalidOptionError(f"timesteps: expected a positive integer, found {timesteps!r}")
    if tensorboard is not None:
        try:
            import tensorboard as _tb  # noqa: F401
        except ImportError as e:
            raise InvalidOptionError(
                "--tensorboard: expected the tensorboard package (pip install tensorboard), found it missing"
            ) from e
    # One thread: the machine is small and shared, and a [64, 64] MLP gains nothing from more.
    torch.set_num_threads(1)
    set_random_seed(seed)
    cfg = load_config(config)
    n_envs, reward_scale, kw = _algo_kwargs(cfg, algo)
    run_dir = Path(logdir) / f"{algo}-seed{seed}"
    run_dir.mkdir(parents=True, exist_ok=True)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)

    def train_env() -> gym.Env[Any, Any]:
        env = make_env(cfg, randomize=True, scaled=True)
        # Training envs only: evaluation and the shipped scores use the env's own reward.
        return env if reward_scale == 1.0 else gym.wrappers.TransformReward(env, lambda r: reward_scale * r)

    venv = make_vec_env(train_env, n_envs=n_envs, seed=seed)
    eval_env = Monitor(make_env(cfg, randomize=False, scaled=True))
    eval_env.reset(seed=seed + 1_000_000)
    ev = cfg["eval"]
    every = max(1, int(ev["eval_freq"]) // n_envs)
    eval_cb = EvalCallback(
        eval_env, n_eval_episodes=int(ev["n_eval_episodes"]), eval_freq=every,
        best_model_save_path=str(run_dir / "best"), log_path=str(run_dir / "eval"),
        deterministic=True, verbose=0,
    )
    ckpt_cb = CheckpointCallback(
        save_freq=max(1, int(ev["checkpoint_freq"]) // n_envs), save_path=str(run_dir / "checkpoints"),
        name_prefix=algo,
    )
    callbacks = [eval_cb, ckpt_cb] + ([_progress_callback()] if progress else [])
    cls = PPO if algo == "ppo" else SAC
    model = cls("MlpPolicy", venv, seed=seed, verbose=0, tensorboard_log=tensorboard, device="cpu", **kw)
    t0 = time.perf_counter()
    model.learn(total_timesteps=timesteps, callback=CallbackList(callbacks), tb_log_name=f"{algo}-seed{seed}")
    wall = time.perf_counter() - t0

    # Ship the final model unless the periodic evaluation saw a better one.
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
    meta_path = ship(
        model, algo, cfg, out, config=config, eval_episodes=eval_episodes,
        record={
            "command": command or "python -m agents.train " + shlex.join(sys.argv[1:]),
            "seed": seed,
            "timesteps": timesteps,
            "wall_time_s": round(wall, 1),
            "shipped": chosen,
            "shipped_timestep": chosen_step,
            "shipped_return_10ep": round(float(chosen_score), 3),
        },
    )
    venv.close()
    eval_env.close()
    return meta_path


def ship(
    model: Any,
    algo: str,
    cfg: Mapping[str, Any],
    out: str | Path,
    *,
    config: str | Path,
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
    policy = NumpyPolicy.from_sb3(model, cfg["obs_scale"])
    policy.save(out / f"{algo}.npz")
    e = cfg["env"]
    meta: dict[str, Any] = {
        "algo": algo,
        "env_id": rip_env.ENV_ID,
        "obs_mode": e["obs_mode"],
        "control_dt": float(e["control_dt"]),
        "physics_dt": float(e["physics_dt"]),
        "obs_scale": [float(s) for s in cfg["obs_scale"]],
        "activation": policy.activation,
        "output": policy.output,
        "net_arch": [int(w.shape[0]) for w in policy.weights[:-1]],
        **record,
        "versions": versions(),
        "config": {"env": e, "randomization": cfg.get("randomization"), algo: cfg[algo]},
        "machine": f"{platform.machine()}, {os.cpu_count()} CPU",
    }
    meta_path = out / f"{algo}.json"
    _write_json(meta_path, meta)
    if eval_episodes > 0:
        meta["evaluation"] = {
            "nominal": evaluate(out / algo, episodes=eval_episodes, scenario="nominal", config=config)
        }
        _write_json(meta_path, meta)
    return meta_path


def export_checkpoint(
    algo: str,
    checkpoint: str | Path,
    *,
    config: str | Path = DEFAULT_CONFIG,
    out: str | Path = MODELS_DIR,
    eval_episodes: int = 100,
    record: Mapping[str, Any] | None = None,
) -> Path:
    """Ship a checkpoint that ``train`` wrote (``LOGDIR/ALGO-seedS/checkpoints/ALGO_N_steps.zip``).

    The metadata records the checkpoint's step count and ``record`` (how it was trained).
    """
    from stable_baselines3 import PPO, SAC

    if algo not in ALGOS:
        raise InvalidOptionError(f"algo: expected one of {ALGOS}, found {algo!r}")
    path = Path(checkpoint)
    if not path.exists():
        raise InvalidOptionError(f"checkpoint: expected an SB3 .zip, found no file at {path}")
    model = (PPO if algo == "ppo" else SAC).load(path, device="cpu")
    cfg = load_config(config)
    info = {
        "command": "python -m agents.train " + shlex.join(sys.argv[1:]),
        "checkpoint": path.name,
        "timesteps": int(model.num_timesteps),
        "shipped": f"checkpoint at {int(model.num_timesteps)} steps",
        "shipped_timestep": int(model.num_timesteps),
    }
    info.update(record or {})
    return ship(model, algo, cfg, out, config=config, eval_episodes=eval_episodes, record=info)


def _write_json(path: Path, data: Mapping[str, Any]) -> None:
    path.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n", encoding="utf-8")


def _sb3_nominal_return(model: Any, cfg: Mapping[str, Any], episodes: int, seed: int) -> float:
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    env = Monitor(make_env(cfg, randomize=False, scaled=True))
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
    config: str | Path = DEFAULT_CONFIG,
    seed0: int = EVAL_SEED0,
) -> dict[str, Any]:
    """Run the exported agent (``model`` = path without suffix) on ``episodes`` seeded episodes.

    Returns ``success_rate`` (fraction upright for the whole episode), ``mean_return`` (per
    second of sim time, 40 at best for 20 s), ``mean_time_up`` [s] and the settings used.
    ``control_dt`` defaults to the model's own period; a shorter one exercises the agent's
    decimation (``agents.policy.PolicyAgent``).
    """
    from agents.policy import load_agent

    if scenario not in SCENARIOS:
        raise InvalidOptionError(f"scenario: expected one of {sorted(SCENARIOS)}, found {scenario!r}")
    cfg = load_config(config)
    meta = json.loads(Path(f"{model}.json").read_text(encoding="utf-8"))
    dt = float(meta["control_dt"] if control_dt is None else control_dt)
    mode = meta["obs_mode"] if obs_mode is None else obs_mode
    agent = load_agent(model, obs_mode=mode, control_dt=dt)
    env = make_env(cfg, randomize=False, scaled=False, control_dt=dt, obs_mode=mode)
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
    p = argparse.ArgumentParser(prog="python -m agents.train", description=__doc__.split("\n\n")[0])
    p.add_argument("--algo", choices=ALGOS, help="algorithm to train")
    p.add_argument("--timesteps", type=int, default=200_000, help="env steps to train (default 200000)")
    p.add_argument("--seed", type=int, default=0, help="seed of everything random (default 0)")
    p.add_argument("--config", default=str(DEFAULT_CONFIG), help="YAML hyperparameters keyed by env id")
    p.add_argument("--tensorboard", default=None, metavar="DIR", help="TensorBoard log folder (needs tensorboard)")
    p.add_argument("--out", default=str(MODELS_DIR), help="where ALGO.zip/.npz/.json go (default agents/models)")
    p.add_argument("--logdir", default="runs", help="checkpoints and evaluation logs (default runs/)")
    p.add_argument("--eval-episodes", type=int, default=100, help="nominal episodes scored into the metadata")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--evaluate", metavar="MODEL", help="evaluate MODEL (path without suffix) instead of training")
    p.add_argument(
        "--export", metavar="CHECKPOINT",
        help="ship a checkpoint .zip of --algo written by an earlier run into --out, instead of training",
    )
    p.add_argument("--episodes", type=int, default=100, help="episodes for --evaluate (default 100)")
    p.add_argument("--scenario", default="nominal", help=f"comma-separated names from {list(SCENARIOS)}, or 'all'")
    p.add_argument("--control-dt", type=float, default=None, help="env control period for --evaluate [s]")
    p.add_argument("--obs-mode", default=None, choices=("state", "sensors"), help="env obs_mode for --evaluate")
    p.add_argument("--record", action="store_true", help="with --evaluate: store the figures in MODEL.json")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m agents.train``."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    args = _parser().parse_args(argv)
    if args.evaluate:
        names = list(SCENARIOS) if args.scenario == "all" else args.scenario.split(",")
        results = []
        for name in names:
            t0 = time.perf_counter()
            r = evaluate(
                args.evaluate, episodes=args.episodes, scenario=name, control_dt=args.control_dt,
                obs_mode=args.obs_mode, config=args.config,
            )
            r["wall_s"] = round(time.perf_counter() - t0, 1)
            results.append(r)
            print(json.dumps(r))
        if args.record:
            path = Path(f"{args.evaluate}.json")
            meta = json.loads(path.read_text(encoding="utf-8"))
            table = meta.setdefault("evaluation", {})
            for r in results:
                key = r["scenario"] if r["control_dt"] == meta["control_dt"] else f"{r['scenario']}@{r['control_dt']}s"
                if r["obs_mode"] != meta["obs_mode"]:
                    key += f"/{r['obs_mode']}"
                table[key] = {k: v for k, v in r.items() if k != "wall_s"}
            _write_json(path, meta)
        return 0
    if args.algo is None:
        _parser().error("expected --algo ppo|sac (or --evaluate MODEL)")
    if args.export:
        path = export_checkpoint(
            args.algo, args.export, config=args.config, out=args.out, eval_episodes=args.eval_episodes
        )
        print(path.read_text(encoding="utf-8"))
        return 0
    path = train(
        args.algo, args.timesteps, args.seed, config=args.config, out=args.out, logdir=args.logdir,
        tensorboard=args.tensorboard, progress=not args.no_progress, eval_episodes=args.eval_episodes,
    )
    print(path.read_text(encoding="utf-8"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
