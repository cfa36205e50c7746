"""Seed sweeps of ``python -m agents.train`` (``agents.sweep``): a Ray sweep trains the same
runs as a local one, seed for seed, and bad sweep arguments are specific errors before any
training starts."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")
from stable_baselines3 import PPO  # noqa: E402

from agents import sweep as sweep_mod  # noqa: E402
from agents import train as train_mod  # noqa: E402
from agents.sweep import check_seeds, run_dirs, sweep  # noqa: E402
from agents.train import load_config, main  # noqa: E402
from rip_env.errors import InvalidOptionError  # noqa: E402
from rip_env.rl import RL_ENV_ID  # noqa: E402

SEEDS = ("0", "1")
TINY = ["--timesteps", "256", "--eval-freq", "256", "--checkpoint-freq", "128", "--eval-episodes", "1",
        "--no-progress"]
NONDETERMINISTIC = {"wall_time_s"}
"""Metadata that differs between two trainings of one run (the sweep's executor and command
are compared apart)."""


def _tiny_config(tmp_path: Path) -> Path:
    """The shipped PPO config with two envs, 64-step rollouts, a [16, 16] net and 2 s episodes."""
    cfg = load_config("ppo")
    cfg["env_kwargs"] = {"episode_seconds": 2.0}
    cfg.update(n_envs=2, n_steps=64, batch_size=64, n_epochs=2)
    cfg["policy_kwargs"]["net_arch"] = [16, 16]
    path = tmp_path / "tiny-ppo.yml"
    path.write_text(yaml.safe_dump({RL_ENV_ID: cfg}), encoding="utf-8")
    return path


def _files(run: Path) -> list[str]:
    return sorted(p.relative_to(run).as_posix() for p in run.rglob("*") if p.is_file())


def _params(zip_path: Path) -> dict[str, Any]:
    return {k: v.numpy() for k, v in PPO.load(zip_path, device="cpu").policy.state_dict().items()}


def test_ray_sweep_equals_local_sweep(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("ray", reason="Ray is an optional extra (pip install 'rip-env[ray]'); not installed here")
    config = str(_tiny_config(tmp_path))
    common = ["--algo", "ppo", "--seeds", *SEEDS, "--config", config, *TINY]
    assert main([*common, "--out", str(tmp_path / "local" / "ppo-seed{seed}")]) == 0
    assert main([*common, "--out", str(tmp_path / "ray" / "ppo-seed{seed}"), "--executor", "ray",
                 "--workers", "2"]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines() if line.startswith("{")]
    assert [line["seed"] for line in lines] == [0, 1, 0, 1]

    for seed in SEEDS:
        local, ray = tmp_path / "local" / f"ppo-seed{seed}", tmp_path / "ray" / f"ppo-seed{seed}"
        # The same run directory: model, numpy export, metadata, checkpoints, best/, eval/.
        assert _files(local) == _files(ray)
        assert {"ppo.zip", "ppo.npz", "ppo.json", "checkpoints/ppo_128_steps.zip", "eval/evaluations.npz"} <= set(
            _files(local)
        )
        # The same final parameters, bit for bit (SB3 zip and numpy export).
        for name, value in _params(local / "ppo.zip").items():
            np.testing.assert_array_equal(value, _params(ray / "ppo.zip")[name], err_msg=name)
        for name in ("ppo.npz", "eval/evaluations.npz", "checkpoints/ppo_128_steps.zip"):
            if name.endswith(".npz"):
                a, b = np.load(local / name), np.load(ray / name)
                assert sorted(a.files) == sorted(b.files)
                for key in a.files:
                    np.testing.assert_array_equal(a[key], b[key], err_msg=f"{name}:{key}")
            else:
                for key, value in _params(local / name).items():
                    np.testing.assert_array_equal(value, _params(ray / name)[key], err_msg=f"{name}:{key}")
        # The same metadata (scores, evaluation numbers, the single-seed command) but for the
        # wall time and the sweep's executor.
        ma, mb = (json.loads((d / "ppo.json").read_text()) for d in (local, ray))
        assert ma["seed"] == int(seed) and ma["timesteps"] == 256
        assert ma["evaluation"]["nominal"]["episodes"] == 1
        assert (ma["sweep"]["executor"], mb["sweep"]["executor"]) == ("local", "ray")
        assert ma["sweep"]["seeds"] == mb["sweep"]["seeds"] == [0, 1]
        assert ma["sweep"]["command"].startswith("python -m agents.train --algo ppo --seeds 0 1 ")
        assert ma["command"].startswith(f"python -m agents.train --algo ppo --seed {seed} ")
        assert ma["command"].replace("/local/", "/ray/") == mb["command"]
        for m in (ma, mb):
            for key in (*NONDETERMINISTIC, "sweep", "command"):
                m.pop(key)
        assert ma == mb
    # Seeds give different runs, so the equalities above can fail.
    w0, w1 = (np.load(tmp_path / "local" / f"ppo-seed{s}" / "ppo.npz") for s in SEEDS)
    assert any(not np.array_equal(w0[k], w1[k]) for k in w0.files)


def test_a_local_sweep_run_is_the_single_seed_run(tmp_path: Path) -> None:
    config = _tiny_config(tmp_path)
    kw: dict[str, Any] = {"timesteps": 128, "config": config, "progress": False, "eval_episodes": 0,
                          "eval_freq": 128, "checkpoint_freq": 128}
    (meta,) = sweep("ppo", [3], out=tmp_path / "sweep" / "s{seed}", **kw)
    assert meta == (tmp_path / "sweep" / "s3" / "ppo.json").resolve()
    single = train_mod.train("ppo", seed=3, out=tmp_path / "single", **kw)
    a, b = np.load(meta.parent / "ppo.npz"), np.load(single.parent / "ppo.npz")
    for key in a.files:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert _files(meta.parent) == _files(single.parent)


def test_run_dirs_and_seeds() -> None:
    assert run_dirs("sac", [0, 2]) == [Path("runs/sac-seed0"), Path("runs/sac-seed2")]
    assert run_dirs("ppo", [4, 7], "x/p{seed}") == [Path("x/p4"), Path("x/p7")]
    assert run_dirs("ppo", [4], "x/one") == [Path("x/one")]
    assert check_seeds([3, 0, 12]) == (3, 0, 12)
    with pytest.raises(InvalidOptionError, match=r"--out: expected a \{seed\} placeholder with 2 seeds"):
        run_dirs("ppo", [0, 1], "runs/same")
    with pytest.raises(InvalidOptionError, match=r"only placeholder is \{seed\}, found \['algo'\]"):
        run_dirs("ppo", [0, 1], "runs/{algo}-{seed}")
    with pytest.raises(InvalidOptionError, match=r"only placeholder is \{seed\}"):
        run_dirs("ppo", [0, 1], "runs/{seed")
    with pytest.raises(InvalidOptionError, match=r"seeds: expected distinct seeds.*found \[1\] more than once"):
        check_seeds([1, 2, 1])
    with pytest.raises(InvalidOptionError, match=r"seeds: expected integers >= 0, found \[-1\]"):
        check_seeds([0, -1])
    with pytest.raises(InvalidOptionError, match="seeds: expected a non-empty list"):
        check_seeds([])
    with pytest.raises(InvalidOptionError, match=r"seeds: expected integers >= 0, found \[True\]"):
        check_seeds([True])


def test_sweep_checks_everything_before_training(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sweep_mod, "train", lambda *a, **k: pytest.fail("trained"))
    with pytest.raises(InvalidOptionError, match=r"executor: expected one of \('local', 'ray'\), found 'dask'"):
        sweep("ppo", [0], executor="dask")
    with pytest.raises(InvalidOptionError, match="ray_address: expected executor 'ray' with it"):
        sweep("ppo", [0], ray_address="auto")
    with pytest.raises(InvalidOptionError, match="algo: expected one of"):
        sweep("dqn", [0])
    with pytest.raises(InvalidOptionError, match="timesteps: expected a positive integer, found 0"):
        sweep("ppo", [0], timesteps=0)
    # The second seed's run directory holds a model: refused before the first seed trains.
    taken = tmp_path / "ppo-seed1"
    taken.mkdir()
    (taken / "ppo.zip").write_bytes(b"")
    with pytest.raises(InvalidOptionError, match="expected a directory without an ppo model.*--force"):
        sweep("ppo", [0, 1], out=tmp_path / "ppo-seed{seed}", timesteps=64)
    assert not (tmp_path / "ppo-seed0").exists()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--algo", "ppo", "--seeds", "0", "1", "1"], "--seeds: expected distinct seeds"),
        (["--algo", "ppo", "--seeds", "0", "-2"], "--seeds: expected integers >= 0, found [-2]"),
        (["--algo", "ppo", "--seed", "-1"], "--seed: expected an integer >= 0, found -1"),
        (["--algo", "ppo", "--seeds", "0", "1", "--executor", "dask"], "invalid choice: 'dask'"),
        (["--algo", "ppo", "--seed", "1", "--seeds", "2"], "not allowed with argument --seed"),
        (["--algo", "ppo", "--seeds", "0", "1", "--out", "runs/one"], "expected a {seed} placeholder with 2 seeds"),
        (["--algo", "ppo", "--seeds", "0", "--ray-address", "auto"], "--ray-address: expected --executor ray"),
        (["--algo", "ppo", "--seeds", "0", "--workers", "2"], "--workers: expected --executor ray"),
        (["--algo", "ppo", "--executor", "ray", "--workers", "0"], "--workers: expected an integer >= 1, found 0"),
        (["--evaluate", "agents/models/ppo", "--seeds", "0"], "--seeds: expected training (--algo without --evaluate)"),
        (["--ship", "runs/x", "--executor", "ray"], "--executor: expected training"),
        (["--algo", "ppo", "--executor", "ray", "--tensorboard", "tb"], "--tensorboard: expected --executor local"),
    ],
)
def test_sweep_cli_mistakes_are_argparse_errors(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(sweep_mod, "train", lambda *a, **k: pytest.fail("trained"))
    monkeypatch.setattr(train_mod, "train", lambda *a, **k: pytest.fail("trained"))
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "usage: python -m agents.train" in err and message in err and "Traceback" not in err


def test_ray_missing_gives_the_install_hint() -> None:
    # A fresh interpreter where ray cannot be imported, whether or not it is installed here.
    script = (
        "import sys; sys.modules['ray'] = None\n"
        "from agents.train import main\n"
        "main(['--algo', 'ppo', '--seeds', '0', '1', '--executor', 'ray', '--timesteps', '64'])\n"
    )
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                       cwd=Path(__file__).parents[1])
    assert r.returncode == 2, r.stderr
    assert "--executor ray: expected the optional Ray extra (pip install 'rip-env[ray]')" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr, r.stderr
