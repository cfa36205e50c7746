"""The public contract of ``RotaryPendulumExtensible-v0``: API checkers, registration, seeding,
spaces against the manual, observations against the true state, reward, termination, info,
reset options, bad input, and a closed-loop check that the extension matters."""

from __future__ import annotations

import math
import re
import subprocess
import sys
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import rip_env
from rip_env import ENV_ID, InvalidActionError, InvalidOptionError, PlantParams, SensorParams
from rip_env.env import RotaryPendulumExtensibleEnv
from rip_env.params import sigma
from rip_env.sensors import wrap_angle

F_NOMINAL = np.array([-1.000, -1.569, 35.92, 6.646])
"""Table 2 gain at l1 = 0.435 m (NOTES.md), u = -F x."""

# Both checkers recommend a [-1, 1] action space; the action here is the physical current in
# amperes (the manual says why). These two recommendations are the only warnings tolerated.
ACTION_SCALE_RECOMMENDATIONS = (
    r".*For Box action spaces, we recommend using a symmetric and normalized space",
    r"We recommend you to use a symmetric and normalized Box action space",
)


def make(**kwargs: Any) -> RotaryPendulumExtensibleEnv:
    return RotaryPendulumExtensibleEnv(**kwargs)


def act(u: float) -> np.ndarray:
    return np.array([u], dtype=np.float32)


def rollout(
    env: RotaryPendulumExtensibleEnv, seed: int, n: int, options: dict[str, Any] | None = None
) -> tuple[list[np.ndarray], list[float], list[dict[str, Any]]]:
    """LQR plus a fixed pseudo-random perturbation (its own generator, not the env's)."""
    obs, info = env.reset(seed=seed, options=options)
    perturb = np.random.default_rng(1234).normal(0.0, 1.0, size=n)
    observations, rewards, infos = [obs], [], [info]
    for k in range(n):
        x = obs[:4] if env.obs_mode == "state" else np.array([obs[0], 0.0, obs[1], 0.0])
        obs, r, terminated, truncated, info = env.step(act(float(-F_NOMINAL @ x) + perturb[k]))
        observations.append(obs)
        rewards.append(float(r))
        infos.append(info)
        if terminated:
            break
    return observations, rewards, infos


def same_infos(a: dict[str, Any], b: dict[str, Any]) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


# ---------------------------------------------------------------------------- API checkers
@pytest.mark.parametrize("obs_mode", ["state", "sensors"])
@pytest.mark.parametrize("task", ["balance", "hanging", "swingup"])
def test_gymnasium_and_sb3_checkers_pass_without_warnings(obs_mode: str, task: str) -> None:
    # Through gym.make so that the env has a spec and gymnasium also checks both render modes.
    env = gym.make(ENV_ID, obs_mode=obs_mode, task=task)
    base = env.unwrapped
    normalized = bool(np.all(base.action_space.low == -1) and np.all(base.action_space.high == 1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        if not normalized:
            for pattern in ACTION_SCALE_RECOMMENDATIONS:
                warnings.filterwarnings("ignore", message=pattern)
        gym_check_env(base)
        sb3_check_env(base)
    env.close()


def test_spaces_are_finite_float32_and_hold_the_first_observations() -> None:
    for obs_mode in ("state", "sensors"):
        env = make(obs_mode=obs_mode)
        assert env.observation_space.dtype == np.float32
        assert env.action_space.dtype == np.float32
        assert np.all(np.isfinite(env.observation_space.low))
        assert np.all(np.isfinite(env.observation_space.high))
        obs, _ = env.reset(seed=3)
        for _ in range(50):
            assert env.observation_space.contains(obs)
            obs, *_ = env.step(env.action_space.sample())


# ---------------------------------------------------------------------------- registration
def test_make_after_import_has_time_limit_of_20000_steps() -> None:
    env = gym.make(ENV_ID, task="hanging", sensors="ideal")
    assert env.spec is not None and env.spec.max_episode_steps == rip_env.MAX_EPISODE_STEPS == 20_000
    assert isinstance(env.unwrapped, RotaryPendulumExtensibleEnv)
    env.reset(seed=0)
    zero = act(0.0)
    truncated = False
    steps = 0
    while not truncated:
        _, _, terminated, truncated, _ = env.step(zero)
        steps += 1
        assert not terminated
    assert steps == 20_000
    env.close()


def test_make_with_module_prefix_imports_the_package() -> None:
    code = (
        "import sys, gymnasium as gym\n"
        "assert 'rip_env' not in sys.modules\n"
        "env = gym.make('rip_env:RotaryPendulumExtensible-v0')\n"
        "obs, info = env.reset(seed=0)\n"
        "print(type(env.unwrapped).__name__, env.spec.max_episode_steps, obs.shape)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-3:] == ["RotaryPendulumExtensibleEnv", "20000", "(6,)"]


# ---------------------------------------------------------------------------- seeding
RANDOM_STEPS = {"profile": "random_steps", "low": 0.0, "high": 0.3, "interval": 0.05, "count": 6}


def test_same_seed_same_trajectory_and_different_seed_differs() -> None:
    runs = [rollout(make(extension=RANDOM_STEPS), seed, 300) for seed in (7, 7, 8)]
    (o1, r1, i1), (o2, r2, i2), (o3, r3, i3) = runs
    assert len(o1) == 301
    assert all(np.array_equal(a, b) for a, b in zip(o1, o2, strict=True))
    assert r1 == r2
    assert all(same_infos(a, b) for a, b in zip(i1, i2, strict=True))
    assert not all(np.array_equal(a, b) for a, b in zip(o1, o3, strict=False))
    # The random-steps levels come from the seed too.
    targets1 = [i["extension_target"] for i in i1]
    targets3 = [i["extension_target"] for i in i3]
    assert targets1 != targets3


def test_global_generators_do_not_change_the_trajectory() -> None:
    import random

    np.random.seed(0)
    random.seed(0)
    o1, r1, i1 = rollout(make(extension=RANDOM_STEPS), 11, 200)
    np.random.seed(99)
    random.seed(99)
    np.random.random(17)
    o2, r2, i2 = rollout(make(extension=RANDOM_STEPS), 11, 200)
    assert all(np.array_equal(a, b) for a, b in zip(o1, o2, strict=True))
    assert r1 == r2
    assert all(same_infos(a, b) for a, b in zip(i1, i2, strict=True))


# ---------------------------------------------------------------------------- control period
@pytest.mark.parametrize("control_dt", [1.5e-3, 2.5e-4, 0.0, -1e-3])
def test_control_dt_must_be_an_integer_multiple_of_physics_dt(control_dt: float) -> None:
    with pytest.raises(ValueError, match="control_dt"):
        make(control_dt=control_dt)


def test_control_dt_5ms_is_five_physics_steps() -> None:
    x0 = [0.01, 0.2, 0.05, -0.3]
    slow = make(sensors="ideal", control_dt=5e-3)
    fast = make(sensors="ideal", control_dt=1e-3)
    slow.reset(seed=0, options={"state": x0})
    fast.reset(seed=0, options={"state": x0})
    for u in (1.0, -2.0, 0.5):
        _, r_slow, _, _, info_slow = slow.step(act(u))
        r_fast = 0.0
        for _ in range(5):
            _, r, _, _, info_fast = fast.step(act(u))
            r_fast += float(r)
        np.testing.assert_allclose(info_slow["state"], info_fast["state"], rtol=0, atol=1e-12)
        assert info_slow["time"] == pytest.approx(info_fast["time"], abs=1e-12)
        # Per-second reward: one 5 ms step is worth about five 1 ms steps.
        assert float(r_slow) == pytest.approx(r_fast, rel=0.01)
    assert info_slow["time"] == pytest.approx(0.015)
    assert slow.control_dt == 5e-3


# ---------------------------------------------------------------------------- the manual
def _doc_tables(doc: str) -> list[list[list[str]]]:
    """Markdown tables of the docstring as rows of cells (header and rule dropped)."""
    tables: list[list[list[str]]] = []
    current: list[list[str]] = []
    for line in doc.splitlines():
        line = line.strip()
        if line.startswith("| ") and line.endswith(" |") or line.startswith("|---"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            if cells[0] not in ("index", "---"):
                current.append(cells)
        elif current:
            tables.append(current)
            current = []
    return tables


def _bound(expr: str, names: dict[str, float]) -> tuple[float, float]:
    """Evaluate a bounds cell: '±X' or '[a, b]' with the manual's symbols."""
    py = expr.replace("π", "pi").replace("·", "*")
    scope = {"pi": math.pi, **names}
    if py.startswith("±"):
        v = float(eval(py[1:], {"__builtins__": {}}, scope))  # noqa: S307 (docstring arithmetic)
        return -v, v
    m = re.fullmatch(r"\[(.*), (.*)\]", py)
    assert m, f"unreadable bounds {expr!r}"
    return tuple(float(eval(g, {"__builtins__": {}}, scope)) for g in m.groups())  # type: ignore[return-value]  # noqa: S307


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"sensors": "ideal", "control_dt": 5e-3, "params": PlantParams(arm_travel=2.0, stroke=0.4)},
    ],
)
def test_docstring_tables_match_the_spaces(kwargs: dict[str, Any]) -> None:
    doc = RotaryPendulumExtensibleEnv.__doc__ or ""
    action_table, state_table, sensors_table = _doc_tables(doc)
    for obs_mode, table in (("state", state_table), ("sensors", sensors_table)):
        env = make(obs_mode=obs_mode, **kwargs)
        p, s = env.params, env.sensor_params
        names = {
            "arm_travel": p.arm_travel,
            "stroke": p.stroke,
            "control_dt": env.control_dt,
            "current_range": s.current_range,
            "extension_resolution": s.extension_resolution,
            "i_max": p.current_max,
        }
        assert [int(row[0]) for row in table] == list(range(env.observation_space.shape[0]))
        low, high = zip(*(_bound(row[3], names) for row in table), strict=True)
        np.testing.assert_array_equal(env.observation_space.low, np.array(low, dtype=np.float32))
        np.testing.assert_array_equal(env.observation_space.high, np.array(high, dtype=np.float32))
        assert all(row[2] in ("rad", "rad/s", "m", "A") for row in table)
        a_low, a_high = _bound(action_table[0][3], names)
        assert env.action_space.low[0] == np.float32(a_low) == -np.float32(p.current_max)
        assert env.action_space.high[0] == np.float32(a_high)


# ---------------------------------------------------------------------------- observations
def _measured(obs: np.ndarray, obs_mode: str) -> tuple[float, float, float, float]:
    """(θ1, θ2, i, d) from either layout, as the manual's tables order them."""
    if obs_mode == "state":
        return float(obs[0]), float(obs[2]), float(obs[5]), float(obs[4])
    return float(obs[0]), float(obs[1]), float(obs[2]), float(obs[3])


RAMP = {"profile": "ramp", "start": 0.0, "end": 0.3, "t0": 0.02, "duration": 0.3}


@pytest.mark.parametrize("obs_mode", ["state", "sensors"])
def test_ideal_sensors_report_the_true_state(obs_mode: str) -> None:
    env = make(obs_mode=obs_mode, sensors="ideal", extension=RAMP)
    obs_list, _, infos = rollout(env, 2, 200)
    for obs, info in zip(obs_list, infos, strict=True):
        th1, th2, i, d = _measured(obs, obs_mode)
        x = info["state"]
        assert th1 == pytest.approx(np.float32(x[0]), abs=1e-6)
        assert th2 == pytest.approx(np.float32(wrap_angle(x[2])), abs=1e-6)
        assert i == pytest.approx(np.float32(info["current"]), abs=1e-6)
        assert d == pytest.approx(np.float32(info["extension"]), abs=1e-7)
    assert infos[-1]["extension"] > 0.01  # the ramp moved the extension (1 m/s² for 0.18 s)


@pytest.mark.parametrize("obs_mode", ["state", "sensors"])
def test_realistic_sensors_are_within_their_quantization(obs_mode: str) -> None:
    s = SensorParams()
    q1 = 2 * math.pi / s.arm_counts_per_rev
    q2 = 2 * math.pi / s.pendulum_counts_per_rev
    env = make(extension=RAMP, obs_mode=obs_mode)
    obs_list, _, infos = rollout(env, 5, 300)
    assert len(obs_list) == 301
    err_i = []
    for obs, info in zip(obs_list, infos, strict=True):
        th1, th2, i, d = _measured(obs, obs_mode)
        x = info["state"]
        assert abs(th1 - x[0]) <= q1 / 2 + 1e-6
        assert abs(wrap_angle(th2 - x[2])) <= q2 / 2 + 1e-6
        assert abs(d - info["extension"]) <= s.extension_resolution / 2 + 1e-7
        err_i.append(i - info["current"])
    # Offset 0.01 A plus N(0, 0.02 A) noise: 301 samples bound the mean within ±4 σ/√n.
    assert abs(np.mean(err_i) - s.current_offset) < 4 * s.current_noise_std / math.sqrt(len(err_i))
    assert np.std(err_i) == pytest.approx(s.current_noise_std, rel=0.25)


def test_state_mode_velocities_are_backward_differences_of_the_measured_angles() -> None:
    env = make(extension=RAMP, control_dt=2e-3)
    obs_list, _, _ = rollout(env, 4, 200)
    dt = env.control_dt
    assert obs_list[0][1] == 0.0 and obs_list[0][3] == 0.0
    for prev, obs in zip(obs_list[:-1], obs_list[1:], strict=True):
        w1 = (float(obs[0]) - float(prev[0])) / dt
        w2 = wrap_angle(float(obs[2]) - float(prev[2])) / dt
        assert float(obs[1]) == pytest.approx(w1, abs=1e-3)
        assert float(obs[3]) == pytest.approx(w2, abs=1e-3)


def test_theta2_velocity_is_continuous_across_the_wrap() -> None:
    # Hanging, swinging through θ2 = π where the wrapped reading jumps from +π to -π.
    env = make(task="hanging", sensors="ideal")
    obs, _ = env.reset(seed=0, options={"state": [0.0, 0.0, math.pi - 0.01, 2.0]})
    crossed = False
    for _ in range(20):
        prev = obs
        obs, *_ = env.step(act(0.0))
        crossed |= float(prev[2]) > 3.0 and float(obs[2]) < -3.0
        assert float(obs[3]) == pytest.approx(2.0, abs=0.1)
    assert crossed


def test_both_modes_report_the_same_measurements() -> None:
    o_state, _, _ = rollout(make(obs_mode="state", extension=RAMP), 9, 150)
    o_sens, _, _ = rollout(make(obs_mode="sensors", extension=RAMP), 9, 150)
    # The LQR in `rollout` uses measured velocities only in state mode, so compare the start
    # and one step, where the commands are the same.
    for a, b in zip(o_state[:2], o_sens[:2], strict=True):
        assert _measured(a, "state") == _measured(b, "sensors")


# ---------------------------------------------------------------------------- reward
def test_reward_is_the_documented_formula_and_at_least_control_dt() -> None:
    env = make(extension=RAMP)
    w1, w2, wi = env.reward_weights
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(200):
        u = float(rng.uniform(-14.0, 14.0))
        obs, r, terminated, _, _ = env.step(act(u))
        u_applied = min(max(float(np.float32(u)), -10.0), 10.0)
        th1, th2 = float(obs[0]), float(obs[2])
        cost = w1 * th1**2 + w2 * th2**2 + wi * u_applied**2
        assert float(r) == pytest.approx(1e-3 * (2.0 - min(cost, 1.0)), rel=1e-5)
        assert float(r) >= env.control_dt
        if terminated:
            break


def test_twenty_seconds_exactly_upright_return_40() -> None:
    # The manual's figure: upright equilibrium, no input, ideal sensors, gym.make's horizon.
    env = gym.make(ENV_ID, sensors="ideal")
    env.reset(seed=0, options={"state": [0.0, 0.0, 0.0, 0.0]})
    total, truncated, terminated = 0.0, False, False
    while not (truncated or terminated):
        _, r, terminated, truncated, _ = env.step(act(0.0))
        total += float(r)
    assert truncated and not terminated
    assert total == pytest.approx(40.0, rel=1e-12)


def test_hanging_reward_uses_the_deviation_from_hanging() -> None:
    env = make(task="hanging", sensors="ideal")
    env.reset(seed=0)
    _, r, terminated, _, _ = env.step(act(0.0))
    assert float(r) == pytest.approx(2e-3, abs=1e-12)
    assert not terminated


def test_returns_are_per_second_across_control_periods() -> None:
    # A constant command gives the same motion at both control periods (same physics step,
    # same held input); the returns are Riemann sums of the same cost over 1 s.
    returns = {}
    for dt in (1e-3, 1e-2):
        env = make(task="hanging", sensors="ideal", control_dt=dt, reward_weights=(1.0, 1.0, 0.0))
        env.reset(seed=0)
        total = 0.0
        for _ in range(round(1.0 / dt)):
            _, r, terminated, _, info = env.step(act(0.3))
            total += float(r)
            assert not terminated
        returns[dt] = total
    assert returns[1e-3] < 1.99  # the cost is not negligible
    assert returns[1e-2] == pytest.approx(returns[1e-3], rel=0.01)


# ---------------------------------------------------------------------------- episode end
def test_balance_terminates_when_theta2_passes_the_limit() -> None:
    env = make(sensors="ideal", theta2_limit=0.3)
    obs, _ = env.reset(seed=0, options={"state": [0.0, 0.0, 0.25, 1.0]})
    for k in range(2000):
        obs, _, terminated, truncated, info = env.step(act(0.0))
        assert not truncated
        assert terminated == (abs(float(obs[2])) > 0.3)
        if terminated:
            break
    assert terminated and k > 5
    assert abs(info["state"][2]) == pytest.approx(0.3, abs=0.01)


@pytest.mark.parametrize("task", ["balance", "hanging", "swingup"])
def test_arm_travel_terminates_every_task(task: str) -> None:
    # theta2_limit = π: the wrapped θ2 never passes it, so only the arm can end the episode.
    env = make(task=task, sensors="ideal", params=PlantParams(arm_travel=1.0), theta2_limit=math.pi)
    theta2 = 0.0 if task == "balance" else math.pi
    env.reset(seed=0, options={"state": [0.9, 0.0, theta2, 0.0]})
    for _ in range(2000):
        obs, _, terminated, _, info = env.step(act(10.0))
        assert terminated == (abs(info["state"][0]) > 1.0)
        if terminated:
            break
    assert terminated
    assert env.observation_space.contains(obs)


def test_hanging_starts_at_rest_hanging_down_and_ignores_theta2() -> None:
    env = make(task="hanging", sensors="ideal")
    obs, info = env.reset(seed=123)
    np.testing.assert_array_equal(info["state"], [0.0, 0.0, math.pi, 0.0])
    assert abs(float(obs[2])) == pytest.approx(math.pi, abs=1e-6)
    assert float(obs[1]) == 0.0 and float(obs[3]) == 0.0
    rng = np.random.default_rng(1)
    for _ in range(1000):
        obs, _, terminated, _, _ = env.step(act(float(rng.uniform(-3, 3))))
        assert abs(float(obs[2])) > env.theta2_limit
        assert not terminated


def test_balance_starts_near_upright_from_the_seed() -> None:
    env = make(sensors="ideal")
    _, a = env.reset(seed=5)
    _, b = env.reset(seed=5)
    _, c = env.reset(seed=6)
    np.testing.assert_array_equal(a["state"], b["state"])
    assert not np.array_equal(a["state"], c["state"])
    assert np.all(np.abs(a["state"]) <= env.init_noise)


def test_step_before_reset_raises() -> None:
    with pytest.raises(gym.error.ResetNeeded):
        make().step(act(0.0))


# ---------------------------------------------------------------------------- info
INFO_KEYS = {"time", "extension_target", "sigma", "extension", "extension_rate", "state", "current"}


def test_info_carries_the_truth() -> None:
    env = make(extension=RAMP, params=PlantParams(extension_mass=0.25))
    _, info = env.reset(seed=0)
    assert set(info) == INFO_KEYS
    assert info["time"] == 0.0
    for k in range(1, 301):
        _, _, _, _, info = env.step(act(0.0 if k < 5 else -0.1))
        assert set(info) == INFO_KEYS
        assert info["time"] == pytest.approx(k * 1e-3)
        np.testing.assert_allclose(info["sigma"], sigma(env.params, info["extension"]), rtol=1e-14)
        assert info["state"].shape == (4,)
        # The target is the profile at the start of the period; the drive lags it.
        t0 = (k - 1) * 1e-3
        expected = 0.0 if t0 <= 0.02 else min(0.3, (t0 - 0.02) / 0.3 * 0.3)
        assert info["extension_target"] == pytest.approx(expected, abs=1e-12)
        assert info["extension"] <= expected + 1e-12
    assert info["extension_rate"] > 0.0
    assert info["sigma"][1] > sigma(env.params, 0.0)[1]


# ---------------------------------------------------------------------------- reset options
def test_state_option_sets_the_initial_state_exactly() -> None:
    env = make(sensors="ideal")
    x0 = [0.1, -0.2, 0.3, 0.4]
    obs, info = env.reset(seed=0, options={"state": x0})
    np.testing.assert_array_equal(info["state"], x0)
    assert float(obs[0]) == pytest.approx(0.1, abs=1e-7)
    assert float(obs[2]) == pytest.approx(0.3, abs=1e-7)


@pytest.mark.parametrize(
    ("spec", "t", "expected"),
    [
        (0.2, 1.0, 0.2),
        ({"profile": "constant", "value": 0.4}, 0.0, 0.4),
        ({"profile": "step", "start": 0.1, "end": 0.5, "at": 0.01}, 0.0, 0.1),
        ({"profile": "step", "start": 0.1, "end": 0.5, "at": 0.01}, 0.05, 0.5),
        ({"profile": "ramp", "start": 0.0, "end": 0.4, "t0": 0.0, "duration": 0.1}, 0.05, 0.2),
        ({"profile": "sinusoid", "mean": 0.3, "amplitude": 0.1, "period": 0.2}, 0.05, 0.4),
        ({"profile": "random_steps", "low": 0.2, "high": 0.2, "interval": 0.01, "count": 3}, 0.1, 0.2),
    ],
)
def test_extension_option_profiles(spec: Any, t: float, expected: float) -> None:
    env = make(sensors="ideal")
    _, info = env.reset(seed=0, options={"extension": spec})
    assert info["extension"] == pytest.approx(info["extension_target"])
    n = round(t / 1e-3)
    for _ in range(n + 1):
        _, _, _, _, info = env.step(act(0.0))
    assert info["extension_target"] == pytest.approx(expected, abs=1e-9)


def test_extension_option_is_per_episode_and_default_comes_back() -> None:
    env = make(sensors="ideal", extension=0.1)
    _, info = env.reset(seed=0, options={"extension": 0.5})
    assert info["extension"] == 0.5
    _, info = env.reset(seed=0)
    assert info["extension"] == 0.1


def test_params_override_takes_effect_for_one_episode() -> None:
    env = make(sensors="ideal")
    _, default = env.reset(seed=0)
    _, heavy = env.reset(seed=0, options={"params": {"extension_mass": 0.3, "arm_viscous": 0.02}})
    expected = sigma(PlantParams(extension_mass=0.3, arm_viscous=0.02), 0.0)
    np.testing.assert_allclose(heavy["sigma"], expected, rtol=1e-14)
    assert heavy["sigma"][1] > default["sigma"][1]
    assert env.episode_params.extension_mass == 0.3
    _, again = env.reset(seed=0)
    np.testing.assert_array_equal(again["sigma"], default["sigma"])


def test_randomize_draws_within_range_reproducibly() -> None:
    env = make()
    ranges = {"extension_mass": (0.15, 0.25), "arm_coulomb": (0.0, 0.1)}
    draws = []
    for seed in (1, 1, 2):
        env.reset(seed=seed, options={"randomize": ranges})
        p = env.episode_params
        draws.append((p.extension_mass, p.arm_coulomb))
        assert 0.15 <= p.extension_mass <= 0.25 and 0.0 <= p.arm_coulomb <= 0.1
    assert draws[0] == draws[1]
    assert draws[0] != draws[2]
    # Many draws cover the range (not a constant).
    masses = []
    for seed in range(40):
        env.reset(seed=seed, options={"randomize": ranges})
        masses.append(env.episode_params.extension_mass)
    assert min(masses) < 0.17 and max(masses) > 0.23
    env.reset(seed=0)
    assert env.episode_params == env.params


def test_sensors_override_takes_effect() -> None:
    env = make(sensors="ideal")
    obs, info = env.reset(seed=0, options={"sensors": {"current_offset": 0.5}})
    obs, _, _, _, info = env.step(act(2.0))
    assert float(obs[5]) == pytest.approx(info["current"] + 0.5, abs=1e-6)
    obs, _ = env.reset(seed=0)
    obs, _, _, _, info = env.step(act(2.0))
    assert float(obs[5]) == pytest.approx(info["current"], abs=1e-6)


BAD_OPTIONS = [
    ({"foo": 1}, r"unknown reset option\(s\) \['foo'\]; expected some of"),
    ([("state", 1)], r"options: expected a mapping"),
    ({"state": [0.0, 0.0, math.nan, 0.0]}, r"expected 4 finite numbers"),
    ({"state": [0.0, 0.0, 0.0]}, r"expected 4 finite numbers"),
    ({"state": [[0.0, 0.0], [0.0, 0.0]]}, r"expected 4 finite numbers"),
    ({"state": "abc"}, r"expected 4 numbers"),
    ({"state": None}, r"expected 4 finite numbers"),
    ({"state": [4.0, 0.0, 0.0, 0.0]}, r"expected \|θ1\| <= arm_travel"),
    ({"extension": 0.7}, r"extension.value: expected a value in \[0, 0.6\] m, found 0.7"),
    ({"extension": -0.1}, r"expected a value in \[0, 0.6\] m"),
    ({"extension": "long"}, r"extension: expected a number \[m\] or a mapping"),
    ({"extension": True}, r"extension: expected a number \[m\] or a mapping"),
    ({"extension": {"profile": "zigzag"}}, r"extension.profile: expected one of"),
    ({"extension": {"profile": "step", "start": 0.0, "end": 0.2}}, r"needs key\(s\) \['at'\]"),
    ({"extension": {"profile": "constant", "value": 0.1, "speed": 1}}, r"unknown key\(s\) \['speed'\]"),
    ({"extension": {"profile": "step", "start": 0, "end": 0.2, "at": "soon"}}, r"extension.at: expected a real number"),
    ({"extension": {"profile": "ramp", "start": 0, "end": 0.9, "t0": 0, "duration": 1}}, r"extension.end: expected a value in"),
    ({"extension": {"profile": "ramp", "start": 0, "end": 0.2, "t0": 0, "duration": 0}}, r"duration > 0"),
    ({"extension": {"profile": "sinusoid", "mean": 0.5, "amplitude": 0.2, "period": 1}}, r"expected within \[0, 0.6\] m"),
    ({"extension": {"profile": "random_steps", "low": 0.3, "high": 0.1, "interval": 1, "count": 2}}, r"expected low <= high"),
    ({"extension": {"profile": "random_steps", "low": 0.1, "high": 0.3, "interval": 1, "count": 2.5}}, r"expected an integer >= 1"),
    ({"params": 5}, r"options\['params'\]: expected a mapping"),
    ({"params": {1: 2.0}}, r"expected field names \(str\) as keys"),
    ({"params": {"pendulum_length": 1.0}}, r"unknown PlantParams field\(s\) \['pendulum_length'\]"),
    ({"params": {"base_mass": -1.0}}, r"PlantParams.base_mass: expected > 0, found -1"),
    ({"params": {"base_mass": "heavy"}}, r"PlantParams.base_mass: expected a real number"),
    ({"params": {"torque_constant": 0.0}}, r"PlantParams.torque_constant: expected > 0"),
    ({"params": {"arm_viscous": math.inf}}, r"PlantParams.arm_viscous: expected a finite number"),
    ({"params": {"stroke": 0.8}}, r"no larger than at construction"),
    ({"randomize": [("base_mass", (0.1, 0.2))]}, r"options\['randomize'\]: expected a mapping"),
    ({"randomize": {"base_mass": (0.2, 0.1)}}, r"randomize\['base_mass'\]: expected finite \(low, high\) with low <= high"),
    ({"randomize": {"base_mass": (0.1,)}}, r"expected finite \(low, high\)"),
    ({"randomize": {"base_mass": "ab"}}, r"expected finite \(low, high\)"),
    ({"randomize": {"base_mass": (0.1, math.inf)}}, r"expected finite \(low, high\)"),
    ({"randomize": {"base_mass": (-0.2, -0.1)}}, r"PlantParams.base_mass: expected > 0"),
    ({"randomize": {"mass": (0.1, 0.2)}}, r"unknown PlantParams field\(s\) \['mass'\]"),
    ({"sensors": {"delay_samples": 2}}, r"SensorParams.delay_samples: expected 0 or 1"),
    ({"sensors": {"resolution": 1e-3}}, r"unknown SensorParams field\(s\) \['resolution'\]"),
    ({"sensors": {"current_noise_std": -0.1}}, r"SensorParams.current_noise_std: expected >= 0"),
    ({"sensors": {"arm_counts_per_rev": 10.5}}, r"expected a non-negative integer"),
    ({"sensors": {"current_range": 50.0}}, r"no larger than at construction"),
]


@pytest.mark.parametrize(("options", "match"), BAD_OPTIONS)
def test_bad_reset_options_raise_with_what_was_expected(options: Any, match: str) -> None:
    env = make()
    with pytest.raises(InvalidOptionError, match=match):
        env.reset(seed=0, options=options)
    # A refused reset leaves the env usable.
    env.reset(seed=0)
    env.step(act(0.0))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"task": "swing_up"}, r"task: expected one of"),
        ({"obs_mode": "pixels"}, r"obs_mode: expected one of"),
        ({"sensors": "perfect"}, r"sensors: expected 'realistic', 'ideal' or a SensorParams"),
        ({"params": {"base_mass": 1.0}}, r"params: expected a PlantParams"),
        ({"theta2_limit": 4.0}, r"theta2_limit: expected a number in \(0, π\]"),
        ({"theta2_limit": True}, r"theta2_limit: expected a number"),
        ({"reward_weights": (1.0, -1.0, 0.0)}, r"reward_weights: expected 3 finite non-negative"),
        ({"init_noise": 2.0}, r"init_noise: expected a number in \[0, 1\)"),
        ({"render_mode": "ascii"}, r"render_mode: expected None or one of"),
        ({"backend": "fpga"}, r"backend: expected 'sim' or 'hardware'"),
        ({"port": "/dev/ttyUSB0"}, r"unknown argument\(s\) \['port'\]"),
        ({"extension": 0.9}, r"extension.value: expected a value in \[0, 0.6\] m"),
    ],
)
def test_bad_constructor_arguments_raise(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(InvalidOptionError, match=match):
        make(**kwargs)


# ---------------------------------------------------------------------------- actions
@pytest.mark.parametrize(
    ("action", "match"),
    [
        (np.array([np.nan], dtype=np.float32), r"expected a finite current \[A\], found nan"),
        (np.array([np.inf]), r"expected a finite current \[A\], found inf"),
        (np.array([-np.inf]), r"expected a finite current"),
        (np.zeros(2, dtype=np.float32), r"expected shape \(1,\), found shape \(2,\)"),
        (np.zeros((1, 1), dtype=np.float32), r"expected shape \(1,\), found shape \(1, 1\)"),
        (np.zeros(0), r"expected shape \(1,\), found shape \(0,\)"),
        ("1.0", r"expected a real numeric array of shape \(1,\)"),
        (None, r"expected a real numeric array of shape \(1,\), found None"),
        ([1.0, "x"], r"expected a real numeric array"),
        (np.array([1 + 2j]), r"expected a real numeric array"),
        (np.array([True]), r"expected a real numeric array"),
        ([[1.0], [2.0, 3.0]], r"expected a numeric array of shape \(1,\)"),
    ],
)
def test_bad_actions_raise(action: Any, match: str) -> None:
    env = make()
    env.reset(seed=0)
    with pytest.raises(InvalidActionError, match=match):
        env.step(action)


def test_out_of_range_actions_saturate_at_i_max() -> None:
    finals = {}
    for u in (10.0, 50.0, 5.0, -10.0, -1e6):
        env = make(sensors="ideal")
        env.reset(seed=0, options={"state": [0.0, 0.0, 0.0, 0.0]})
        _, _, _, _, info = env.step(act(u))
        finals[u] = info
    np.testing.assert_array_equal(finals[50.0]["state"], finals[10.0]["state"])
    np.testing.assert_array_equal(finals[-1e6]["state"], finals[-10.0]["state"])
    assert finals[50.0]["current"] == 10.0 and finals[-1e6]["current"] == -10.0
    assert not np.array_equal(finals[5.0]["state"], finals[10.0]["state"])
    # A plain float and a 0-d array are accepted as one current command.
    env = make(sensors="ideal")
    env.reset(seed=0, options={"state": [0.0, 0.0, 0.0, 0.0]})
    _, _, _, _, info = env.step(np.float64(10.0))
    np.testing.assert_array_equal(info["state"], finals[10.0]["state"])


# ---------------------------------------------------------------------------- closed loop
def _lqr_episode(extension: float, steps: int = 5000) -> tuple[int, bool, dict[str, Any]]:
    env = make(sensors="ideal", extension=extension)
    obs, info = env.reset(seed=1, options={"state": [0.0, 0.0, 0.05, 0.0]})
    for k in range(steps):
        obs, _, terminated, _, info = env.step(act(float(-F_NOMINAL @ obs[:4])))
        if terminated:
            return k + 1, True, info
    return steps, False, info


def test_nominal_lqr_balances_at_the_nominal_length() -> None:
    steps, fell, info = _lqr_episode(0.0)
    assert not fell and steps == 5000
    assert abs(info["state"][2]) < 0.01 and abs(info["state"][3]) < 0.05


def test_nominal_lqr_fails_at_the_end_of_the_stroke() -> None:
    # The nominal gain is linearly unstable at d = 0.6 m (docs/geometry.md): the extension matters.
    a, b = rip_env.linearize(PlantParams(), 0.6)
    assert np.max(np.linalg.eigvals(a - b @ F_NOMINAL[None, :]).real) > 0
    steps, fell, info = _lqr_episode(0.6)
    assert fell and steps < 5000
    assert abs(info["state"][2]) > 0.5
