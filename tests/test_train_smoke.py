"""Training smoke runs: a few hundred steps per algorithm through ``agents.train.train``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")
from stable_baselines3 import PPO, SAC  # noqa: E402

import rip_env  # noqa: E402
from agents.numpy_policy import NumpyPolicy  # noqa: E402
from agents.train import evaluate, export_checkpoint, load_config, main, train  # noqa: E402
from agents.wrappers import DomainRandomization, RandomizationConfig  # noqa: E402
from rip_env.errors import InvalidOptionError  # noqa: E402


@pytest.fixture()
def tiny_config(tmp_path: Path) -> Path:
    """The shipped config with tiny buffers, batches and 2 s episodes."""
    cfg = load_config()
    cfg["env"]["episode_seconds"] = 2.0
    cfg["eval"] = {"eval_freq": 200, "n_eval_episodes": 1, "checkpoint_freq": 200}
    cfg["ppo"].update(n_envs=2, n_steps=64, batch_size=64, n_epochs=2)
    cfg["sac"].update(learning_starts=50, buffer_size=1000, batch_size=32)
    cfg["ppo"]["policy_kwargs"]["net_arch"] = [16, 16]
    cfg["sac"]["policy_kwargs"]["net_arch"] = [16, 16]
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump({rip_env.ENV_ID: cfg}), encoding="utf-8")
    return path


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_training_smoke_run_writes_a_loadable_model(tiny_config: Path, tmp_path: Path, algo: str) -> None:
    out = tmp_path / "out"
    meta_path = train(
        algo, 300, 0, config=tiny_config, out=out, logdir=tmp_path / "runs", progress=False,
        eval_episodes=2, command=f"python -m agents.train --algo {algo} --timesteps 300",
    )
    meta = json.loads(meta_path.read_text())
    assert meta["timesteps"] == 300 and meta["seed"] == 0 and meta["algo"] == algo
    assert set(meta["versions"]) >= {"torch", "stable_baselines3", "gymnasium", "numpy"}
    assert meta["evaluation"]["nominal"]["episodes"] == 2
    assert meta["net_arch"] == [16, 16]
    assert (tmp_path / "runs" / f"{algo}-seed0" / "checkpoints").is_dir()
    model = (PPO if algo == "ppo" else SAC).load(out / f"{algo}.zip", device="cpu")
    raw = np.random.default_rng(0).normal(size=(50, 6)).astype(np.float32) * 0.1
    scale = np.asarray(meta["obs_scale"], dtype=np.float32)
    expected, _ = model.predict(raw * scale, deterministic=True)
    np.testing.assert_allclose(NumpyPolicy.load(out / f"{algo}.npz")(raw), expected, rtol=0, atol=2e-5)
    r = evaluate(out / algo, episodes=1, control_dt=1e-3, obs_mode="sensors", config=tiny_config)
    assert r["control_dt"] == 1e-3 and 0.0 <= r["success_rate"] <= 1.0
    args = ["--evaluate", str(out / algo), "--episodes", "1", "--scenario", "nominal,step-0-0.5",
            "--config", str(tiny_config), "--record"]
    assert main(args) == 0
    recorded = json.loads(meta_path.read_text())["evaluation"]
    assert {"nominal", "step-0-0.5"} <= set(recorded)
    assert recorded["step-0-0.5"]["extension"]["profile"] == "step"
    # A checkpoint of the run ships the same way, with its own step count.
    ckpt = tmp_path / "runs" / f"{algo}-seed0" / "checkpoints" / f"{algo}_200_steps.zip"
    exported = export_checkpoint(algo, ckpt, config=tiny_config, out=tmp_path / "exp", eval_episodes=1,
                                 record={"trained_by": "smoke"})
    emeta = json.loads(exported.read_text())
    assert emeta["timesteps"] == 200 and emeta["trained_by"] == "smoke"
    ck_model = (PPO if algo == "ppo" else SAC).load(ckpt, device="cpu")
    expected, _ = ck_model.predict(raw * scale, deterministic=True)
    np.testing.assert_allclose(NumpyPolicy.load(tmp_path / "exp" / f"{algo}.npz")(raw), expected, rtol=0, atol=2e-5)


def test_same_seed_gives_the_same_weights(tiny_config: Path, tmp_path: Path) -> None:
    weights = []
    for run in ("a", "b"):
        train("ppo", 256, 3, config=tiny_config, out=tmp_path / run, logdir=tmp_path / f"runs-{run}",
              progress=False, eval_episodes=0)
        weights.append(NumpyPolicy.load(tmp_path / run / "ppo.npz").weights)
    for wa, wb in zip(*weights):
        np.testing.assert_array_equal(wa, wb)


def test_randomization_draws_from_the_env_generator() -> None:
    import gymnasium as gym

    cfg = RandomizationConfig.from_dict(load_config()["randomization"])
    draws = []
    for _ in range(2):
        env = DomainRandomization(gym.make(rip_env.ENV_ID, control_dt=0.01), cfg)
        env.reset(seed=42)
        draws.append([env.draw_options() for _ in range(20)])
    assert draws[0] == draws[1]
    opts = [o for o in draws[0] if o]
    assert 0 < len(opts) < 20  # some nominal, some randomized
    for o in opts:
        assert set(o) == {"extension", "randomize", "sensors"}
        lo, hi = cfg.sensors["current_noise_std"]
        assert lo <= o["sensors"]["current_noise_std"] <= hi
    # Each drawn profile is accepted by the env and stays within the configured reach.
    env = DomainRandomization(gym.make(rip_env.ENV_ID, control_dt=0.01, max_episode_steps=2000), cfg)
    for seed in range(30):
        env.reset(seed=seed)
        profile = env.unwrapped._profile
        targets = [profile.target(t) for t in np.linspace(0.0, 20.0, 201)]
        assert 0.0 <= min(targets) and max(targets) <= cfg.extension_max + 1e-12


def test_bad_arguments_raise() -> None:
    with pytest.raises(InvalidOptionError, match="algo: expected one of"):
        train("dqn", 10, 0)
    with pytest.raises(InvalidOptionError, match="timesteps: expected a positive integer"):
        train("ppo", 0, 0)
    with pytest.raises(InvalidOptionError, match="nominal_fraction: expected a number in"):
        RandomizationConfig.from_dict({"nominal_fraction": 2})
    with pytest.raises(SystemExit):
        main([])
