"""rl-baselines3-zoo trains from agents/config/*.yml and its model loads in plain SB3 (issue 13,
point 10). Skipped where rl_zoo3 is not installed (it is in the test extra)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rl_zoo3")
pytest.importorskip("stable_baselines3")

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_rl_zoo_train_runs_our_config(algo: str, tmp_path: Path) -> None:
    import gymnasium as gym
    from stable_baselines3 import PPO, SAC

    import rip_env

    small = ["n_envs:2", "n_steps:64", "batch_size:64"] if algo == "ppo" else ["learning_starts:100", "batch_size:32"]
    cmd = [
        sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", rip_env.RL_ENV_ID,
        "--gym-packages", "rip_env", "-conf", str(ROOT / "agents" / "config" / f"{algo}.yml"),
        "-n", "300", "-f", str(tmp_path), "--eval-freq", "-1", "--seed", "0",
        "-params", *small, "env_kwargs:dict(episode_seconds=2.0)",
    ]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    (zip_path,) = (tmp_path / algo).glob(f"{rip_env.RL_ENV_ID}_*/{rip_env.RL_ENV_ID}.zip")
    env = gym.make(rip_env.RL_ENV_ID, episode_seconds=2.0)
    (PPO if algo == "ppo" else SAC).load(zip_path, env=env, device="cpu")  # spaces match
