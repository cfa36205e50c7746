"""The ``disturbances`` reset option against independent references.

References: the mass matrix of the symbolic Lagrangian derivation (``tests/test_sympy_derivation``)
for the taps and the torque-noise impulses; the same env driven with the equivalent action
offset for the current pulses; an undisturbed twin (same seed, same actions) for the sensor
dropouts and delays, which change what is reported and nothing else; an env reset with the
drifted friction for the drift; the single env for the vector env (bit for bit); the package
run as Python (``NUMBA_DISABLE_JIT=1``) for the compiled path.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import rip_env  # noqa: F401  (registers the env)
from rip_env.errors import InvalidOptionError
from rip_env.params import PlantParams
from rip_env.vector import RotaryPendulumExtensibleVectorEnv
from tests.test_sympy_derivation import _param_values, numeric_model

ENV_ID = "RotaryPendulumExtensible-v0"
DT = 1e-3


def _make(**kwargs: Any) -> gym.Env:
    kwargs.setdefault("episode_seconds", None)
    return gym.make(ENV_ID, **kwargs)


def _mass_matrix_si(p: PlantParams, theta2: float, d: float) -> np.ndarray:
    """M(θ2, d) [kg m²] of the symbolic derivation (current units times kτ)."""
    m_fn, _ = numeric_model()
    m = np.asarray(m_fn(0.0, theta2, 0.0, 0.0, 0.0, d, 0.0, 0.0, *_param_values(p)), dtype=float)
    return m * p.torque_constant


def _rollout(env: gym.Env, actions: np.ndarray, **reset: Any) -> list[tuple[Any, ...]]:
    obs, info = env.reset(**reset)
    rows = [(obs, 0.0, False, False, info)]
    for a in actions:
        rows.append(env.step(a))
    return rows


# ---------------------------------------------------------------------------------- tap
@pytest.mark.parametrize("extension", [0.0, 0.45])
@pytest.mark.parametrize("impulse", [0.004, -0.01])
def test_tap_at_reset_is_the_velocity_jump_of_the_symbolic_mass_matrix(
    extension: float, impulse: float
) -> None:
    # A tap at t = 0 acts at the start of the first period: the same as starting with the
    # joint velocities jumped by M⁻¹·[0, J], computed here from the symbolic M.
    x0 = np.array([0.1, 0.3, 0.25, -0.2])
    p = PlantParams()
    jump = np.linalg.solve(_mass_matrix_si(p, x0[2], extension), [0.0, impulse])
    acts = np.full((30, 1), 0.5, dtype=np.float32)
    a = _rollout(_make(extension=extension), acts, seed=1, options={
        "state": x0, "disturbances": [{"kind": "tap", "time": 0.0, "impulse": impulse}]})
    x_ref = x0 + np.array([0.0, jump[0], 0.0, jump[1]])
    b = _rollout(_make(extension=extension), acts, seed=1, options={"state": x_ref})
    np.testing.assert_allclose(a[1][4]["disturbance"]["velocity_jump"], jump, rtol=1e-9)
    assert a[1][4]["disturbance"]["tap"] == impulse
    assert a[2][4]["disturbance"]["tap"] == 0.0
    for k in range(1, len(acts) + 1):
        np.testing.assert_allclose(a[k][4]["state"], b[k][4]["state"], rtol=1e-9, atol=1e-12)


def test_tap_mid_episode_jumps_the_velocities_then_the_plant_goes_on() -> None:
    from rip_env.dynamics import advance
    from rip_env.params import kernel_coefficients

    impulse, t_tap = 0.006, 0.050
    acts = np.random.default_rng(3).uniform(-1, 1, size=(60, 1))
    a = _rollout(_make(), acts, seed=5, options={
        "disturbances": [{"kind": "tap", "time": t_tap, "impulse": impulse}]})
    b = _rollout(_make(), acts, seed=5)
    k = round(t_tap / DT)  # the tap acts at the start of period k (0-based), step k + 1
    for j in range(k + 1):
        np.testing.assert_array_equal(a[j][0], b[j][0])
        np.testing.assert_array_equal(a[j][4]["state"], b[j][4]["state"])
    x = b[k][4]["state"].copy()
    jump = np.linalg.solve(_mass_matrix_si(PlantParams(), x[2], 0.0), [0.0, impulse])
    x[1] += jump[0]
    x[3] += jump[1]
    advance(kernel_coefficients(PlantParams()), x, np.zeros(3), 0.0, float(acts[k, 0]), 0.0, DT, 1)
    np.testing.assert_allclose(a[k + 1][4]["state"], x, rtol=1e-9, atol=1e-12)
    assert not np.allclose(a[k + 1][4]["state"], b[k + 1][4]["state"])
    assert [j for j, row in enumerate(a[1:]) if row[4]["disturbance"]["tap"]] == [k]


# ---------------------------------------------------------------------------------- current pulse
def test_current_pulse_equals_the_same_env_with_the_action_offset() -> None:
    pulses = [
        {"kind": "current_pulse", "time": 0.010, "duration": 0.005, "current": 1.5},
        {"kind": "current_pulse", "time": 0.013, "duration": 0.010, "current": -0.75},
    ]
    acts = np.random.default_rng(0).uniform(-2, 2, size=(40, 1))
    acts[11] = 9.5  # 9.5 + 1.5 A saturates at i_max = 10 A in both envs
    offset = np.zeros(40)
    offset[10:15] += 1.5
    offset[13:23] -= 0.75
    a = _rollout(_make(), acts, seed=2, options={"disturbances": pulses})
    b = _rollout(_make(), acts + offset[:, None], seed=2)
    for k, (ra, rb) in enumerate(zip(a, b)):
        np.testing.assert_array_equal(ra[0], rb[0], err_msg=f"step {k}")
        assert ra[1:4] == rb[1:4], f"step {k}"
        info = dict(ra[4])
        dist = info.pop("disturbance")
        assert set(info) == set(rb[4])
        for key, value in info.items():
            np.testing.assert_array_equal(value, rb[4][key], err_msg=f"step {k} {key}")
        assert dist["current"] == (offset[k - 1] if k else 0.0)
    assert a[12][4]["current"] == 10.0  # the saturated command of period 11


def test_step_push_scenario_applies_its_pushes_through_the_env() -> None:
    from benchmarks.scenarios import Scenario

    s = Scenario("x", "", {"profile": "constant", "value": 0.0},
                 pushes=((0.002, 0.003, 2.0), (0.004, 0.002, -0.5)))
    env = _make()
    env.reset(seed=0, options=s.reset_options())
    got = [env.step(np.zeros(1))[4]["disturbance"]["current"] for _ in range(8)]
    assert got == [0, 0, 2.0, 2.0, 1.5, -0.5, 0, 0]


# ---------------------------------------------------------------------------------- torque noise
@pytest.mark.parametrize("joint", ["arm", "pendulum"])
def test_torque_noise_is_reproducible_zero_mean_and_acts_as_impulses(joint: str) -> None:
    std, n = 0.2, 3000
    spec = [{"kind": "torque_noise", "std": std, "joint": joint}]
    acts = np.zeros((n, 1))

    def torques(seed: int) -> tuple[np.ndarray, list[tuple[Any, ...]]]:
        rows = _rollout(_make(task="hanging"), acts, seed=seed, options={"disturbances": spec})
        return np.array([r[4]["disturbance"]["torque"] for r in rows[1:]]), rows

    tau, rows = torques(7)
    tau_again, rows_again = torques(7)
    np.testing.assert_array_equal(tau, tau_again)
    np.testing.assert_array_equal(rows[-1][4]["state"], rows_again[-1][4]["state"])
    assert not np.array_equal(tau, torques(8)[0])
    j = 0 if joint == "arm" else 1
    assert np.all(tau[:, 1 - j] == 0.0)
    # Mean within 4 standard errors of 0, standard deviation within 5 % of std.
    assert abs(tau[:, j].mean()) < 4 * std / np.sqrt(n)
    assert tau[:, j].std() == pytest.approx(std, rel=0.05)
    # Each period's draw is the impulse τ·control_dt: the jump of the symbolic M⁻¹ at the
    # state the period started from.
    p = PlantParams()
    for k in (0, 500, 2999):
        x = rows[k][4]["state"]
        impulse = np.zeros(2)
        impulse[j] = tau[k, j] * DT
        jump = np.linalg.solve(_mass_matrix_si(p, x[2], 0.0), impulse)
        np.testing.assert_allclose(
            rows[k + 1][4]["disturbance"]["velocity_jump"], jump, rtol=1e-9, atol=1e-15
        )


def test_torque_noise_window() -> None:
    spec = [{"kind": "torque_noise", "std": 0.1, "time": 0.005, "duration": 0.003}]
    rows = _rollout(_make(), np.zeros((12, 1)), seed=0, options={"disturbances": spec})
    on = [bool(r[4]["disturbance"]["torque"][0]) for r in rows[1:]]
    assert on == [k in (5, 6, 7) for k in range(12)]


# ---------------------------------------------------------------------------------- sensors
@pytest.mark.parametrize("obs_mode", ["state", "sensors"])
def test_dropout_holds_the_encoder_readings_and_nothing_else(obs_mode: str) -> None:
    acts = np.random.default_rng(1).uniform(-3, 3, size=(60, 1))
    spec = [{"kind": "sensor_dropout", "time": 0.020, "duration": 0.010}]
    x0 = [0.0, 3.0, 0.0, 1.0]  # moving, so that the encoders count during the window
    a = _rollout(_make(obs_mode=obs_mode), acts, seed=4, options={"state": x0, "disturbances": spec})
    b = _rollout(_make(obs_mode=obs_mode), acts, seed=4, options={"state": x0})
    angles = [0, 2] if obs_mode == "state" else [0, 1]
    others = [4, 5] if obs_mode == "state" else [2, 3]
    window = range(20, 30)  # measurements taken at m·dt in [0.020, 0.030)
    for m in range(len(a)):
        np.testing.assert_array_equal(a[m][4]["state"], b[m][4]["state"])  # physics untouched
        np.testing.assert_array_equal(a[m][0][others], b[m][0][others])
        held = m in window
        assert a[m][4]["disturbance"]["dropout"] == held
        np.testing.assert_array_equal(a[m][0][angles], b[19 if held else m][0][angles])
        if held and obs_mode == "state":
            assert a[m][0][1] == 0.0 and a[m][0][3] == 0.0  # the rates of held readings
    assert any(not np.array_equal(b[m][0][angles], b[19][0][angles]) for m in window)


def test_delay_reports_the_readings_of_tau_earlier() -> None:
    acts = np.random.default_rng(2).uniform(-3, 3, size=(60, 1))
    spec = [{"kind": "sensor_delay", "time": 0.020, "duration": 0.015, "delay": 0.003}]
    a = _rollout(_make(obs_mode="sensors"), acts, seed=6, options={"disturbances": spec})
    b = _rollout(_make(obs_mode="sensors"), acts, seed=6)
    for m in range(len(a)):
        late = 20 <= m < 35
        np.testing.assert_array_equal(a[m][0], b[m - 3 if late else m][0], err_msg=f"m={m}")
        assert a[m][4]["disturbance"]["delay"] == (0.003 if late else 0.0)
        np.testing.assert_array_equal(a[m][4]["state"], b[m][4]["state"])


def test_delay_before_the_first_readings_reports_the_reset_reading() -> None:
    spec = [{"kind": "sensor_delay", "time": 0.0, "duration": 0.01, "delay": 0.005}]
    a = _rollout(_make(obs_mode="sensors"), np.ones((8, 1)), seed=0, options={"disturbances": spec})
    for m in range(1, 6):
        np.testing.assert_array_equal(a[m][0], a[0][0])
    assert not np.array_equal(a[7][0], a[0][0])


# ---------------------------------------------------------------------------------- drift
@pytest.mark.parametrize(("param", "rate"), [("arm_viscous", 40.0), ("arm_coulomb", -30.0),
                                             ("pendulum_viscous", 25.0)])
def test_drift_equals_an_env_reset_with_the_drifted_friction(param: str, rate: float) -> None:
    # Ideal sensors: the true state does not depend on the noise draws, so one step of an env
    # reset at a drifting episode's state with the drifted value must give its next state.
    t0 = 0.010
    spec = [{"kind": "drift", "param": param, "rate": rate, "time": t0}]
    x0 = np.array([0.0, 2.0, 0.05, 1.0])
    acts = np.full((60, 1), 0.3)
    a = _rollout(_make(sensors="ideal"), acts, seed=0, options={"state": x0, "disturbances": spec})
    base = getattr(PlantParams(), param)
    slot = ["arm_viscous", "pendulum_viscous", "arm_coulomb"].index(param)
    for k in (5, 10, 30, 59):
        factor = max(0.0, 1.0 + rate * (k * DT - t0)) if k >= 10 else 1.0
        value = base * factor
        assert a[k + 1][4]["disturbance"]["friction"][slot] == value
        assert a[k + 1][4]["sigma"][3 + slot] == pytest.approx(value / 0.5, rel=1e-15)
        b = _make(sensors="ideal")
        b.reset(seed=0, options={"state": a[k][4]["state"], "params": {param: value}})
        got = b.step(acts[k])[4]["state"]
        np.testing.assert_array_equal(a[k + 1][4]["state"], got, err_msg=f"k={k}")
    if rate < 0:
        assert a[60][4]["disturbance"]["friction"][slot] == 0.0  # clipped at 0


# ---------------------------------------------------------------------------------- episodes
def test_disturbances_last_one_episode_and_none_means_none() -> None:
    acts = np.random.default_rng(4).uniform(-1, 1, size=(30, 1))
    plain = _rollout(_make(), acts, seed=3)
    env = _make()
    _rollout(env, acts, seed=3, options={"disturbances": [
        {"kind": "tap", "time": 0.0, "impulse": 0.01},
        {"kind": "torque_noise", "std": 0.3}]})
    for options in ({}, {"disturbances": []}, {"disturbances": None}):
        again = _rollout(env, acts, seed=3, options=options)
        for ra, rb in zip(again, plain):
            assert "disturbance" not in ra[4]
            np.testing.assert_array_equal(ra[0], rb[0])
            np.testing.assert_array_equal(ra[4]["state"], rb[4]["state"])


BAD: list[tuple[Any, str]] = [
    ("tap", r"options\['disturbances'\]: expected a list of disturbance mappings, found 'tap'"),
    ({"kind": "tap"}, r"expected a list of disturbance mappings"),
    ([3], r"disturbances\[0\]: expected a mapping with a 'kind', found 3"),
    ([{"kind": "push"}], r"disturbances\[0\]: kind: expected one of \['tap', .*found 'push'"),
    ([{"time": 1.0}], r"kind: expected one of .* found None"),
    ([{"kind": "tap", "time": 1.0, "impulse": 0.1, "joint": "arm"}],
     r"disturbances\[0\] \(tap\): unknown key\(s\) \['joint'\]; expected some of \['kind', 'time', 'impulse'\]"),
    ([{"kind": "tap", "time": 1.0}], r"\(tap\): expected the key\(s\) \['time', 'impulse'\], missing \['impulse'\]"),
    ([{"kind": "tap", "time": float("nan"), "impulse": 0.1}], r"\(tap\): time: expected a finite number >= 0, found nan"),
    ([{"kind": "tap", "time": "1", "impulse": 0.1}], r"time: expected a finite number >= 0, found '1'"),
    ([{"kind": "tap", "time": True, "impulse": 0.1}], r"time: expected a finite number >= 0, found True"),
    ([{"kind": "tap", "time": -0.5, "impulse": 0.1}], r"time: expected a finite number >= 0, found -0.5"),
    ([{"kind": "tap", "time": 1.0, "impulse": float("inf")}], r"impulse: expected a finite number, found inf"),
    ([{"kind": "current_pulse", "time": 1.0, "duration": -0.1, "current": 1.0}],
     r"\(current_pulse\): duration: expected a finite number > 0, found -0.1"),
    ([{"kind": "current_pulse", "time": 1.0, "duration": 0.0, "current": 1.0}], r"duration: expected a finite number > 0, found 0.0"),
    ([{"kind": "current_pulse", "time": 1.0, "duration": 0.1, "current": float("nan")}], r"current: expected a finite number, found nan"),
    ([{"kind": "torque_noise", "std": -1.0}], r"\(torque_noise\): std: expected a finite number >= 0, found -1.0"),
    ([{"kind": "torque_noise", "std": 0.1, "joint": "motor"}], r"joint: expected one of \['arm', 'pendulum'\], found 'motor'"),
    ([{"kind": "torque_noise", "std": 0.1, "duration": float("nan")}], r"duration: expected a finite number > 0, found nan"),
    ([{"kind": "sensor_dropout", "time": 1.0}], r"missing \['duration'\]"),
    ([{"kind": "sensor_delay", "time": 1.0, "duration": 1.0, "delay": 0.0025}],
     r"\(sensor_delay\): delay: expected a whole number of control periods \(0.001 s\), found 0.0025 s \(2.5 periods\)"),
    ([{"kind": "sensor_delay", "time": 1.0, "duration": 1.0, "delay": 0.0}], r"delay: expected a finite number > 0, found 0.0"),
    ([{"kind": "drift", "param": "torque_constant", "rate": 0.1}],
     r"\(drift\): param: expected one of \['arm_viscous', 'pendulum_viscous', 'arm_coulomb'\], found 'torque_constant'"),
    ([{"kind": "drift", "param": "arm_viscous", "rate": float("nan")}], r"rate: expected a finite number, found nan"),
    ([{"kind": "drift", "param": "arm_viscous", "rate": 0.1},
      {"kind": "drift", "param": "arm_viscous", "rate": 0.2}],
     r"disturbances\[1\] \(drift\): param: expected each param to drift under one spec, found 'arm_viscous' already in disturbances\[0\]"),
    ([{"kind": "tap", "time": 0.0, "impulse": 0.1}, {"kind": "tap", "time": 0.0}], r"disturbances\[1\] \(tap\)"),
]


@pytest.mark.parametrize(("spec", "match"), BAD)
def test_bad_specs_raise_specific_errors(spec: Any, match: str) -> None:
    env = _make()
    with pytest.raises(InvalidOptionError, match=match):
        env.reset(seed=0, options={"disturbances": spec})
    vec = RotaryPendulumExtensibleVectorEnv(num_envs=2)
    with pytest.raises(InvalidOptionError, match=match):
        vec.reset(seed=0, options={"disturbances": spec})


def test_vector_per_env_list_must_have_one_entry_per_env() -> None:
    vec = RotaryPendulumExtensibleVectorEnv(num_envs=3)
    with pytest.raises(InvalidOptionError, match=r"expected one value for all envs or a list of 3, found a list of 2"):
        vec.reset(seed=0, options={"disturbances": [[], None]})


# ---------------------------------------------------------------------------------- vector env
ALL_KINDS = [
    {"kind": "tap", "time": 0.010, "impulse": 0.01},
    {"kind": "current_pulse", "time": 0.020, "duration": 0.003, "current": 1.0},
    {"kind": "torque_noise", "std": 0.1, "joint": "pendulum"},
    {"kind": "sensor_dropout", "time": 0.030, "duration": 0.005},
    {"kind": "sensor_delay", "time": 0.050, "duration": 0.005, "delay": 0.002},
    {"kind": "drift", "param": "arm_viscous", "rate": 1.0},
]


def _compare_vector(per_env: Any, singles_options: list[Any], steps: int, seconds: float,
                    **kwargs: Any) -> int:
    """Step a vector env and single envs with the same actions; everything bitwise equal.
    Returns the number of autoresets seen."""
    n = len(singles_options)
    vec = RotaryPendulumExtensibleVectorEnv(num_envs=n, episode_seconds=seconds, **kwargs)
    singles = [gym.make(ENV_ID, episode_seconds=seconds, **kwargs) for _ in range(n)]
    obs, info = vec.reset(seed=3, options={"disturbances": per_env})
    rows = []
    for k, env in enumerate(singles):
        o, i = env.reset(seed=3 + k, options={"disturbances": singles_options[k]})
        rows.append((o, 0.0, False, False, i))
    rng = np.random.default_rng(0)
    done = [False] * n
    resets = 0
    for t in range(steps + 1):
        if t:
            a = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
            obs, rew, term, trunc, info = vec.step(a)
            rows = []
            for k, env in enumerate(singles):
                if done[k]:
                    o, i = env.reset()
                    rows.append((o, 0.0, False, False, i))
                    resets += 1
                else:
                    rows.append(env.step(a[k]))
                done[k] = rows[k][2] or rows[k][3]
        for k, (o, r, te, tr, i) in enumerate(rows):
            np.testing.assert_array_equal(obs[k], o, err_msg=f"step {t}, env {k}")
            if t:
                assert (rew[k], term[k], trunc[k]) == (r, te, tr), f"step {t}, env {k}"
            for key in ("state", "current", "extension", "time"):
                np.testing.assert_array_equal(info[key][k], i[key])
            np.testing.assert_allclose(info["sigma"][k], i["sigma"], rtol=1e-12, atol=0)
            if "disturbance" in i:
                assert info["_disturbance"][k]
                for key, value in i["disturbance"].items():
                    got = info["disturbance"][key][k]
                    assert info["disturbance"]["_" + key][k]
                    if key == "active":
                        assert not got[len(value):].any()
                        got = got[: len(value)]
                    np.testing.assert_array_equal(got, value, err_msg=f"step {t}, env {k}, {key}")
            else:
                assert "disturbance" not in info or not info["_disturbance"][k]
    return resets


def test_vector_env_equals_single_envs_with_per_env_disturbances() -> None:
    per = [
        ALL_KINDS,
        None,
        [{"kind": "sensor_delay", "time": 0.0, "duration": 1.0, "delay": 0.003},
         {"kind": "sensor_dropout", "time": 0.01, "duration": 0.004}],
        [{"kind": "tap", "time": 0.0, "impulse": 0.5}],  # falls: terminates, autoresets
    ]
    assert _compare_vector(per, per, 250, 0.1) >= 4


@pytest.mark.parametrize("obs_mode", ["state", "sensors"])
def test_vector_env_equals_single_envs_with_the_same_list_for_all(obs_mode: str) -> None:
    _compare_vector(ALL_KINDS, [ALL_KINDS] * 3, 80, 1.0, obs_mode=obs_mode,
                    sensors={"delay_samples": 1})


def test_vector_bad_action_with_disturbances_changes_nothing() -> None:
    vec = RotaryPendulumExtensibleVectorEnv(num_envs=2)
    vec.reset(seed=0, options={"disturbances": [{"kind": "torque_noise", "std": 1.0}]})
    x, pcg, state = vec._x.copy(), vec._pcg.copy(), [r.bit_generator.state for r in vec._rngs]
    with pytest.raises(ValueError, match=r"actions\[1\]: expected a finite current"):
        vec.step(np.array([[0.0], [np.nan]]))
    np.testing.assert_array_equal(vec._x, x)
    np.testing.assert_array_equal(vec._pcg, pcg)
    assert [r.bit_generator.state for r in vec._rngs] == state


# ---------------------------------------------------------------------------------- JIT off
_ROLLOUT = textwrap.dedent(
    """
    import sys
    import numpy as np
    import gymnasium as gym
    import rip_env

    ALL_KINDS = {all_kinds}
    env = gym.make("RotaryPendulumExtensible-v0", episode_seconds=None)
    obs, info = env.reset(seed=1, options={"disturbances": ALL_KINDS})
    rows = []
    for k in range(70):
        o, r, te, tr, info = env.step(np.array([0.2], dtype=np.float32))
        rows.append(np.concatenate([o, [r, te], info["state"], info["disturbance"]["torque"]]))
    vec = gym.make_vec("RotaryPendulumExtensible-v0", num_envs=2,
                       vectorization_mode="vector_entry_point")
    vec.reset(seed=2, options={"disturbances": [ALL_KINDS, None]})
    for k in range(70):
        o, r, te, tr, info = vec.step(np.full((2, 1), -0.2))
        rows.append(np.concatenate([o.ravel(), r, info["state"].ravel()]))
    np.savez(sys.argv[1], rows=np.concatenate(rows))
    """
).replace("{all_kinds}", repr(ALL_KINDS))


def test_compiled_equals_pure_python_with_disturbances(tmp_path: Path) -> None:
    out = {}
    for disable in (False, True):
        env = dict(os.environ, NUMBA_DISABLE_JIT="1" if disable else "0")
        env.setdefault("OPENBLAS_NUM_THREADS", "1")
        path = tmp_path / f"{disable}.npz"
        subprocess.run([sys.executable, "-c", _ROLLOUT, str(path)], check=True, env=env,
                       timeout=600, cwd=Path(__file__).resolve().parents[1])
        with np.load(path) as data:
            out[disable] = data["rows"]
    np.testing.assert_array_equal(out[False], out[True])
