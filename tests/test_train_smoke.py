"""Training smoke runs: a few hundred steps per algorithm through ``agents.train``; run
directories, shipping, the rl-zoo config layout and the command line's errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")
from stable_baselines3 import PPO, SAC  # noqa: E402

import rip_env  # noqa: E402
from agents import train as train_mod  # noqa: E402
from agents.numpy_policy import NumpyPolicy  # noqa: E402
from agents.train import (  # noqa: E402
    MODELS_DIR, evaluate, export_checkpoint, load_config, main, make_env, ship, train, wrapper_specs,
)
from agents.wrappers import DomainRandomization, RandomizationConfig  # noqa: E402
from rip_env.errors import InvalidOptionError  # noqa: E402
from rip_env.rl import RL_ENV_ID  # noqa: E402

TINY_EVAL = {"eval_freq": 200, "n_eval_episodes": 1, "checkpoint_freq": 200}


def _tiny(algo: str, tmp_path: Path) -> Path:
    """The shipped rl-zoo config of ``algo`` with tiny buffers, batches and 2 s episodes."""
    cfg = load_config(algo)
    cfg["env_kwargs"] = {"episode_seconds": 2.0}
    if algo == "ppo":
        cfg.update(n_envs=2, n_steps=64, batch_size=64, n_epochs=2)
    else:
        cfg.update(learning_starts=50, buffer_size=1000, batch_size=32)
    cfg["policy_kwargs"]["net_arch"] = [16, 16]
    path = tmp_path / f"tiny-{algo}.yml"
    path.write_text(yaml.safe_dump({RL_ENV_ID: cfg}), encoding="utf-8")
    return path


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_training_smoke_run_writes_a_loadable_model(tmp_path: Path, algo: str) -> None:
    config = _tiny(algo, tmp_path)
    run = tmp_path / "run"
    meta_path = train(
        algo, 300, 0, config=config, out=run, progress=False, eval_episodes=2,
        command=f"python -m agents.train --algo {algo} --timesteps 300", **TINY_EVAL,
    )
    assert meta_path == run / f"{algo}.json"
    meta = json.loads(meta_path.read_text())
    assert meta["timesteps"] == 300 and meta["seed"] == 0 and meta["algo"] == algo
    assert set(meta["versions"]) >= {"torch", "stable_baselines3", "gymnasium", "numpy"}
    assert meta["evaluation"]["nominal"]["episodes"] == 2
    assert meta["net_arch"] == [16, 16]
    assert meta["sb3_env"]["env_id"] == RL_ENV_ID and meta["sb3_env"]["env_kwargs"] == {"episode_seconds": 2.0}
    assert (run / "checkpoints").is_dir()
    # The metadata's env is the one the zip loads with in plain SB3 (spaces checked by load).
    import gymnasium as gym

    env = gym.make(meta["sb3_env"]["env_id"], **meta["sb3_env"]["env_kwargs"])
    model = (PPO if algo == "ppo" else SAC).load(run / f"{algo}.zip", env=env, device="cpu")
    raw = np.random.default_rng(0).normal(size=(50, 6)).astype(np.float32) * 0.1
    scale = np.asarray(meta["obs_scale"], dtype=np.float32)
    expected, _ = model.predict(raw * scale, deterministic=True)
    np.testing.assert_allclose(NumpyPolicy.load(run / f"{algo}.npz")(raw), expected, rtol=0, atol=2e-5)
    r = evaluate(run / algo, episodes=1, control_dt=1e-3, obs_mode="sensors", episode_seconds=2.0)
    assert r["control_dt"] == 1e-3 and 0.0 <= r["success_rate"] <= 1.0
    args = ["--evaluate", str(run / f"{algo}.zip"), "--episodes", "1", "--scenario", "nominal,step-0-0.5",
            "--record"]
    assert main(args) == 0
    recorded = json.loads(meta_path.read_text())["evaluation"]
    assert {"nominal", "step-0-0.5"} <= set(recorded)
    assert recorded["step-0-0.5"]["extension"]["profile"] == "step"
    # A checkpoint of the run becomes the model of another run directory, with its own step count.
    ckpt = run / "checkpoints" / f"{algo}_200_steps.zip"
    exported = export_checkpoint(algo, ckpt, config=config, out=tmp_path / "exp", eval_episodes=1,
                                 record={"trained_by": "smoke"})
    emeta = json.loads(exported.read_text())
    assert emeta["timesteps"] == 200 and emeta["trained_by"] == "smoke"
    ck_model = (PPO if algo == "ppo" else SAC).load(ckpt, device="cpu")
    expected, _ = ck_model.predict(raw * scale, deterministic=True)
    np.testing.assert_allclose(NumpyPolicy.load(tmp_path / "exp" / f"{algo}.npz")(raw), expected, rtol=0, atol=2e-5)


def test_training_never_writes_into_the_package_and_ship_refuses_to_overwrite(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    shipped = {p.name: p.read_bytes() for p in MODELS_DIR.iterdir() if p.is_file()}
    config = _tiny("ppo", tmp_path)
    monkeypatch.chdir(tmp_path)
    # Default --out: runs/ALGO-seedS under the working directory.
    meta_path = train("ppo", 128, 5, config=config, progress=False, eval_episodes=0, **TINY_EVAL)
    assert meta_path.resolve() == (tmp_path / "runs" / "ppo-seed5" / "ppo.json").resolve()
    assert {p.name: p.read_bytes() for p in MODELS_DIR.iterdir() if p.is_file()} == shipped
    with pytest.raises(InvalidOptionError, match="expected a directory without an ppo model.*--force"):
        train("ppo", 128, 5, config=config, progress=False, eval_episodes=0, **TINY_EVAL)
    with pytest.raises(InvalidOptionError, match="found the shipped models folder"):
        train("ppo", 128, 5, config=config, out=MODELS_DIR, progress=False, eval_episodes=0, **TINY_EVAL)
    # Shipping is explicit and refuses to replace a model without force.
    dest = tmp_path / "models"
    written = ship(tmp_path / "runs" / "ppo-seed5", to=dest)
    assert sorted(p.name for p in written) == ["ppo.json", "ppo.npz", "ppo.zip"]
    assert (dest / "ppo.zip").read_bytes() == (tmp_path / "runs" / "ppo-seed5" / "ppo.zip").read_bytes()
    with pytest.raises(InvalidOptionError, match=r"ship: expected no ppo model in .*pass --force"):
        ship(tmp_path / "runs" / "ppo-seed5", to=dest)
    assert main(["--ship", str(tmp_path / "runs" / "ppo-seed5"), "--ship-to", str(dest), "--force"]) == 0
    # The default destination is the package's models folder, which already has a ppo model.
    with pytest.raises(SystemExit):
        main(["--ship", str(tmp_path / "runs" / "ppo-seed5")])
    assert {p.name: p.read_bytes() for p in MODELS_DIR.iterdir() if p.is_file()} == shipped


def test_same_seed_gives_the_same_weights(tmp_path: Path) -> None:
    config = _tiny("ppo", tmp_path)
    weights = []
    for run in ("a", "b"):
        train("ppo", 256, 3, config=config, out=tmp_path / run, progress=False, eval_episodes=0, **TINY_EVAL)
        weights.append(NumpyPolicy.load(tmp_path / run / "ppo.npz").weights)
    for wa, wb in zip(*weights):
        np.testing.assert_array_equal(wa, wb)


def test_config_files_follow_rl_zoo_layout() -> None:
    for algo in ("ppo", "sac"):
        with open(train_mod.default_config(algo), encoding="utf-8") as f:
            data = yaml.safe_load(f)
        assert list(data) == [RL_ENV_ID]
        block = data[RL_ENV_ID]
        assert isinstance(block["n_timesteps"], int) and block["policy"] == "MlpPolicy"
        assert block["normalize"] is False and isinstance(block["n_envs"], int)
        names = [name for name, _ in wrapper_specs(block["env_wrapper"])]
        assert names[0] == "agents.wrappers.DomainRandomization"
    # The PPO block's SB3 arguments are exactly what PPO accepts.
    n_envs, kw = train_mod._algo_kwargs(load_config("ppo"))
    assert n_envs == 8 and kw["policy_kwargs"]["net_arch"] == [64, 64]
    env = make_env(load_config("sac"), randomize=True, reward_scale=True)
    assert type(env).__name__ == "RewardScale" and type(env.env).__name__ == "DomainRandomization"


def _randomization() -> RandomizationConfig:
    (_, kwargs), *_ = wrapper_specs(load_config("ppo")["env_wrapper"])
    return RandomizationConfig.from_dict(kwargs)


def test_randomization_draws_from_the_env_generator() -> None:
    import gymnasium as gym

    cfg = _randomization()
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
    env = DomainRandomization(gym.make(rip_env.ENV_ID, control_dt=0.01), cfg)
    for seed in range(30):
        env.reset(seed=seed)
        profile = env.unwrapped._profile
        targets = [profile.target(t) for t in np.linspace(0.0, 20.0, 201)]
        assert 0.0 <= min(targets) and max(targets) <= cfg.extension_max + 1e-12
    # The keyword form (rl-zoo's env_wrapper) takes the episode length from the env.
    env = DomainRandomization(gym.make(rip_env.ENV_ID, control_dt=0.01, episode_seconds=5.0), nominal_fraction=0.5)
    assert env.config.episode_seconds == 5.0 and env.config.nominal_fraction == 0.5


def test_bad_arguments_raise() -> None:
    with pytest.raises(InvalidOptionError, match="algo: expected one of"):
        train("dqn", 10, 0)
    with pytest.raises(InvalidOptionError, match="timesteps: expected a positive integer"):
        train("ppo", 0, 0)
    with pytest.raises(InvalidOptionError, match="nominal_fraction: expected a number in"):
        RandomizationConfig.from_dict({"nominal_fraction": 2})
    with pytest.raises(SystemExit):
        main([])


@pytest.mark.parametrize(
    "argv, message",
    [
        ([], "expected --algo ppo|sac"),
        (["--evaluate", "agents/models/nope"], "--evaluate: expected a model path"),
        (["--evaluate", "agents/models/ppo", "--scenario", "windy"], "--scenario: expected names from"),
        (["--evaluate", "agents/models/ppo", "--episodes", "0"], "--episodes: expected a positive integer, found 0"),
        (["--algo", "ppo", "--timesteps", "-5"], "--timesteps: expected a positive integer, found -5"),
        (["--algo", "ppo", "--config", "no/such.yml"], "--config: expected a YAML file, found no file at no/such.yml"),
        (["--algo", "sac", "--export", "no/such.zip", "--out", "x"], "--export: expected an SB3 checkpoint .zip"),
        (["--algo", "sac", "--export", "agents/models/sac.zip"], "--export: expected --out RUN_DIR"),
        (["--ship", "no/such/run"], "run directory: expected a folder written by training"),
        (["--ship", "runs/x", "--evaluate", "agents/models/ppo"], "expected at most one of"),
        (["--algo", "ppo", "--out", str(MODELS_DIR)], "found the shipped models folder"),
        (["--algo", "ppo", "--control-dt", "-1"], "--control-dt: expected a positive number"),
    ],
)
def test_cli_mistakes_are_argparse_errors(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # No training starts: every case fails before (the last ones in the argument checks).
    monkeypatch.setattr(train_mod, "train", lambda *a, **k: pytest.fail("trained"))
    if "--out" in argv and str(MODELS_DIR) in argv:
        monkeypatch.setattr(train_mod, "train", lambda *a, **k: train_mod._check_out(MODELS_DIR, "ppo", False))
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "usage: python -m agents.train" in err and message in err and "Traceback" not in err


def test_missing_torch_and_tensorboard_give_install_hints() -> None:
    # A fresh interpreter where torch (or tensorboard) cannot be imported.
    script = (
        "import sys; sys.modules['{mod}'] = None\n"
        "from agents.train import main\n"
        "main({argv!r})\n"
    )
    for mod, argv, hint in (
        ("torch", ["--algo", "ppo", "--timesteps", "10"], 'pip install -e ".[rl]"'),
        ("tensorboard", ["--algo", "ppo", "--tensorboard", "tb"], 'pip install -e ".[tensorboard]"'),
    ):
        r = subprocess.run([sys.executable, "-c", script.format(mod=mod, argv=argv)],
                           capture_output=True, text=True, cwd=Path(__file__).parents[1])
        assert r.returncode == 2, r.stderr
        assert hint in r.stderr and "Traceback" not in r.stderr, r.stderr
