"""The swing-up task, the energy swing-up stage, its catch region and the swingup-fixed-lqr agent.

References: the pendulum energy written out here from NOTES.md (not the stage's code), the
bridge's own hanging/upright criterion, the env's manual (reward formula), scripted estimator
states for the catch region, and short closed loops on the frictionless plant.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import rip_env  # noqa: F401  (registers the env)
from agents.balance_stage import BalanceConfig, BalanceStage
from agents.registry import make_agent
from agents.swingup import (
    EV_IN_CATCH_REGION, EV_NONE, N_STATE, S_EVENT, SwingUpConfig, SwingUpStage,
    model_coefficients, swingup_law, swingup_step,
)
from agents.supervisor import PhaseGraph
from agents.swingup_agent import PHASES, TRANSITIONS, SwingUpFixedLQR
from rip_env.core import sigma_values
from rip_env.dynamics import coefficients
from rip_env.errors import InvalidOptionError, InvalidParameterError
from rip_env.params import PlantParams, kernel_coefficients, sigma

ENV_ID = "RotaryPendulumExtensible-v0"
FRICTIONLESS = PlantParams(arm_viscous=0.0, pendulum_viscous=0.0, arm_coulomb=0.0)


def energy(p: PlantParams, theta2: float, rate2: float, d: float) -> float:
    """E2 = ½σ2θ̇2² + σ3 g (cos θ2 − 1) from rip_env.params.sigma (NOTES.md)."""
    s = sigma(p, d)
    return 0.5 * s[1] * rate2**2 + s[2] * p.gravity * (math.cos(theta2) - 1.0)


# ---------------------------------------------------------------------------- the env task
def test_swingup_starts_hanging_with_the_balance_draws_plus_pi() -> None:
    sw = gym.make(ENV_ID, task="swingup", sensors="ideal")
    bal = gym.make(ENV_ID, task="balance", sensors="ideal")
    _, a = sw.reset(seed=5)
    _, b = bal.reset(seed=5)
    np.testing.assert_array_equal(a["state"], b["state"] + np.array([0.0, 0.0, math.pi, 0.0]))
    assert abs(a["state"][2] - math.pi) <= 0.05 and np.all(np.abs(a["state"][[0, 1, 3]]) <= 0.05)
    _, c = sw.reset(seed=6)
    assert not np.array_equal(a["state"], c["state"])


def test_swingup_never_terminates_on_theta2_and_rewards_upright_over_hanging() -> None:
    env = gym.make(ENV_ID, task="swingup", sensors="ideal", max_episode_steps=None)
    base = env.unwrapped
    dt = base.control_dt
    env.reset(seed=0, options={"state": [0.0, 0.0, 0.0, 0.0]})
    _, r_up, term, _, _ = env.step(np.zeros(1, dtype=np.float32))
    assert r_up == pytest.approx(2.0 * dt, abs=1e-9) and not term
    env.reset(seed=0, options={"state": [0.0, 0.0, math.pi, 0.0]})
    _, r_down, term, _, _ = env.step(np.zeros(1, dtype=np.float32))
    assert r_down == pytest.approx(dt) and not term  # min(π², 1) = 1
    # A pendulum spinning over the top (no θ2 termination) earns less than one held upright
    # (a long arm travel: the spinning pendulum drags the arm round).
    env = gym.make(ENV_ID, task="swingup", sensors="ideal", max_episode_steps=None,
                   params=PlantParams(arm_travel=100.0))
    env.reset(seed=0, options={"state": [0.0, 0.0, 0.0, 12.0]})
    total, wraps, prev = 0.0, 0, 0.0
    for _ in range(3000):
        obs, r, term, _, info = env.step(np.zeros(1, dtype=np.float32))
        assert not term
        total += r
        wraps += abs(float(obs[2]) - prev) > math.pi
        prev = float(obs[2])
    assert wraps >= 4  # it went round several times
    assert total / 3000 < 1.5 * dt < r_up


def test_swingup_hardware_reset_waits_for_a_hanging_pendulum() -> None:
    # The bridge waits for an upright placement iff |wrap(θ2)| < π/2 of the initial state it
    # is given (rip_env.hardware.bridge.HardwareBackend._reset); the env must give a hanging one.
    env = gym.make(ENV_ID, task="swingup")
    base = env.unwrapped
    seen: list[np.ndarray] = []
    reset = base._backend.reset

    def recording(rng: Any, x0: np.ndarray, *args: Any) -> Any:
        seen.append(np.array(x0))
        return reset(rng, x0, *args)

    base._backend.reset = recording
    for seed in range(20):
        env.reset(seed=seed)
    for x0 in seen:
        upright = abs((x0[2] + math.pi) % (2.0 * math.pi) - math.pi) < math.pi / 2
        assert not upright


def test_swingup_hardware_reset_needs_no_operator(tmp_path: Any) -> None:
    # Against an emulator without test commands (nobody can place the pendulum): the reset
    # of the swing-up task waits for the hanging pendulum to be still, and steps go on.
    from rip_env.hardware.faults import emulator_process

    with emulator_process("--tcp", "0", "--seed", "8", "--watchdog-ms", "500") as e:
        env = gym.make(ENV_ID, backend="hardware", port=e.url, log_path=str(tmp_path / "log.csv"),
                       place="operator", settle_time=0.02, timeout=1.0, task="swingup",
                       obs_mode="sensors")
        try:
            obs, _ = env.reset(seed=0)
            assert abs(abs(float(obs[1])) - math.pi) < 0.05
            for _ in range(20):
                obs, _, terminated, _, _ = env.step(np.zeros(1, dtype=np.float32))
            assert not terminated
        finally:
            env.close()


# ---------------------------------------------------------------------------- the model
def test_model_coefficients_nominal_and_shifted_to_an_identified_sigma() -> None:
    p = PlantParams()
    np.testing.assert_array_equal(model_coefficients(p), kernel_coefficients(p))
    d0 = 0.3
    s_hat = sigma(p, d0) * np.array([1.1, 0.9, 1.2, 2.0, 0.5, 1.5])
    c = model_coefficients(p, s_hat, d0)
    np.testing.assert_allclose(sigma_values(coefficients(c), d0), s_hat, rtol=1e-13)
    # The d-dependence is the nominal one: σ2, σ3 move by the nominal amounts.
    for d in (0.0, 0.6):
        got = np.array(sigma_values(coefficients(c), d))
        want = s_hat + sigma(p, d) - sigma(p, d0)
        np.testing.assert_allclose(got[1:3], want[1:3], rtol=1e-12)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (([1.0, 2.0],), r"expected 6 finite σ"),
        (([0.1, -0.06, 0.156, 0.03, 0.01, 0.1],), r"σ1, σ2, σ3 > 0"),
        (([0.1, 0.06, 0.156, 0.03, 0.01, 0.1], 0.7), r"extension: expected a number in \[0, 0.6\]"),
        (([0.1, 0.02, 0.156, 0.03, 0.01, 0.1], 0.6), r"expected σ2\(d\), σ3\(d\)"),
    ],
)
def test_model_coefficients_refuse_bad_sigma(args: tuple, match: str) -> None:
    with pytest.raises(InvalidParameterError, match=match):
        model_coefficients(PlantParams(), *args)


# ---------------------------------------------------------------------------- the law
def test_frictionless_energy_rises_monotonically_to_the_target() -> None:
    # Frictionless plant, ideal sensors: E2 (true state, energy written out above) may only
    # rise until the catch. Tolerance 1 % of E_gap = 2σ3g: the arm-centring term and the
    # centrifugal term σ2·sin θ2·cos θ2·θ̇1²·θ̇2 of dE2/dt are not sign-definite; with the arm
    # held by the PD and the guard, the largest dip measured was 0.03 % of E_gap at d = 0 and
    # 0.26 % at d = 0.6 m, against ~10 % gained per swing.
    for d in (0.0, 0.6):
        env = gym.make(ENV_ID, task="swingup", sensors="ideal", params=FRICTIONLESS, extension=d,
                       max_episode_steps=None)
        agent = SwingUpFixedLQR(obs_mode="state", params=FRICTIONLESS, design_extension=d)
        obs, info = env.reset(seed=0)
        gap = 2.0 * sigma(FRICTIONLESS, d)[2] * FRICTIONLESS.gravity
        e = [energy(FRICTIONLESS, info["state"][2], info["state"][3], d)]
        while agent.phase == "swing_up":
            assert len(e) < 20000, "no catch within 20 s"
            a, _ = agent.predict(obs)
            obs, _, term, _, info = env.step(a)
            assert not term
            e.append(energy(FRICTIONLESS, info["state"][2], info["state"][3], d))
        ev = np.array(e)
        assert ev[0] == pytest.approx(-gap, rel=1e-3)
        assert np.max(np.maximum.accumulate(ev) - ev) <= 0.01 * gap
        assert abs(ev[-1]) <= SwingUpConfig().catch_energy * gap


def _law(cfg_model: np.ndarray, x: list[float], d: float = 0.0, **kw: Any) -> tuple[float, np.ndarray]:
    stage = SwingUpStage(cfg_model, 10.0, SwingUpConfig(**kw))
    st = np.zeros(N_STATE)
    u = swingup_law(stage.cfg, st, np.array(x, dtype=float), d)
    return u, st


def test_pumping_adds_energy_and_respects_the_current_limit() -> None:
    # With the arm terms off, the commanded acceleration has the sign of θ̇2·cos θ2 below the
    # target (dE2/dt = σ3·R·cos θ2·θ̇2·θ̈1 + ...) and the opposite one above it.
    m = model_coefficients(PlantParams())
    off = {"arm_kp": 0.0, "arm_kd": 0.0, "arm_soft": 50.0, "arm_hard": 60.0}
    rng = np.random.default_rng(0)
    for _ in range(200):
        th2 = rng.uniform(-math.pi, math.pi)
        w2 = rng.uniform(-8, 8)
        u, st = _law(m, [0.0, 0.0, th2, w2], **off)
        e = energy(PlantParams(), th2, w2, 0.0)
        assert st[1] == pytest.approx(e, rel=1e-12, abs=1e-12)
        target = SwingUpConfig().energy_target * st[2]
        if abs(w2 * math.cos(th2)) > 1e-6 and abs(e - target) > 1e-6:
            assert st[3] * w2 * math.cos(th2) * (target - e) > 0.0
        assert abs(u) <= 10.0
    u, _ = _law(m, [0.0, 0.0, math.pi, 0.0], current_limit=0.5, pump_min=1.0)
    assert abs(u) == 0.5  # saturated at the swing-up's own limit


@pytest.mark.parametrize(
    ("x", "inside"),
    [
        ([0.0, 0.0, 0.0, 0.0], True),  # upright at rest: E2 = 0
        ([0.5, -1.0, 0.2, 0.5], True),
        ([0.0, 0.0, -0.24, 0.0], True),
        ([0.0, 0.0, 0.26, 0.0], False),  # outside the angle window
        ([0.0, 0.0, 0.1, 8.0], False),  # inside the angle window, energy far above
        ([0.0, 0.0, math.pi, 0.0], False),  # hanging
        ([0.0, 0.0, -math.pi + 0.1, 0.0], False),
    ],
)
def test_catch_region_event_inside_and_not_outside(x: list[float], inside: bool) -> None:
    _, st = _law(model_coefficients(PlantParams()), x)
    assert st[S_EVENT] == (EV_IN_CATCH_REGION if inside else EV_NONE)


def test_energy_window_uses_sigma_at_the_measured_extension() -> None:
    # θ̇2 whose energy is 0.1·E_gap at d = 0 but about 0.23·E_gap at d = 0.6 m (σ2/σ3 grows
    # with d): inside the window (0.15) only at the measured d = 0.
    p = PlantParams()
    s6, s0 = sigma(p, 0.6), sigma(p, 0.0)
    w2 = math.sqrt(2.0 * 0.1 * 2.0 * s0[2] * p.gravity / s0[1])
    assert 0.5 * s6[1] * w2**2 / (2.0 * s6[2] * p.gravity) > 0.15
    m = model_coefficients(p)
    assert _law(m, [0.0, 0.0, 0.0, w2], d=0.0)[1][S_EVENT] == EV_IN_CATCH_REGION
    assert _law(m, [0.0, 0.0, 0.0, w2], d=0.6)[1][S_EVENT] == EV_NONE


def test_compiled_kernel_equals_python_and_is_stamped() -> None:
    from agents import filters, state_estimator
    from agents.state_estimator import StateEstimator
    from rip_env import params as params_module
    from rip_env.jitcache import source_stamp

    stage = SwingUpStage(model_coefficients(PlantParams()), 10.0)
    e1, e2 = StateEstimator(), StateEstimator()
    st1, st2 = np.zeros(N_STATE), np.zeros(N_STATE)
    rng = np.random.default_rng(1)
    th1, th2 = 0.0, math.pi
    for _ in range(300):
        th1 += rng.normal(0, 0.01)
        th2 += rng.normal(0, 0.05)
        th2w = (th2 + math.pi) % (2 * math.pi) - math.pi
        a = swingup_step(stage.cfg, st1, e1.fb, e1.es, e1.io, e1.xhat, th1, th2w, 0.2)
        b = swingup_step.py_func(stage.cfg, st2, e2.fb, e2.es, e2.io, e2.xhat, th1, th2w, 0.2)
        assert a == b
        np.testing.assert_array_equal(st1, st2)
    closure = [c.cell_contents for c in swingup_step.py_func.__closure__ or ()]
    assert source_stamp(filters, state_estimator, params_module) in closure


# ---------------------------------------------------------------------------- the agent
def _obs(th1: float, th2: float, d: float = 0.0) -> np.ndarray:
    return np.array([th1, th2, 0.0, d], dtype=np.float32)  # "sensors" layout


def test_agent_catches_inside_the_region_and_falls_back_after_a_miss() -> None:
    agent = SwingUpFixedLQR()
    assert agent.phase == "swing_up"
    for _ in range(50):  # hanging still: outside the region
        agent.predict(_obs(0.0, math.pi))
    assert agent.phase == "swing_up" and agent.events == []
    agent.reset()
    agent.predict(_obs(0.0, 0.1))  # upright: inside at the first sample
    assert agent.phase == "balance" and agent.events == [(1, "in_catch_region", "balance")]
    for _ in range(30):  # between the catch window and the miss limit: hysteresis holds
        agent.predict(_obs(0.0, 0.5))
    assert agent.phase == "balance"
    agent.predict(_obs(0.0, 0.85))  # beyond miss_theta2 = 0.8
    assert agent.phase == "swing_up"
    assert agent.events[-1] == (32, "missed", "swing_up")
    agent.reset()
    assert agent.phase == "swing_up" and agent.events == []


def test_phase_table_is_checked() -> None:
    raised = {"swing_up": ("in_catch_region",), "balance": ("missed",)}
    PhaseGraph("swing_up", raised, TRANSITIONS)
    assert set(PHASES) == {p for p, _ in TRANSITIONS}
    with pytest.raises(InvalidOptionError, match=r"stage 'balance' raises only"):
        PhaseGraph("swing_up", raised, {**TRANSITIONS, ("balance", "in_catch_region"): "swing_up"})
    with pytest.raises(InvalidOptionError, match=r"expected one of"):
        PhaseGraph("swing_up", raised, {("swing_up", "in_catch_region"): "hold"})
    with pytest.raises(InvalidOptionError, match=r"\['balance'\] cannot be reached from 'swing_up'"):
        PhaseGraph("swing_up", raised, {("balance", "missed"): "swing_up"})


@pytest.mark.parametrize("task", ["swingup", "hanging"])
def test_agent_swings_up_and_balances_on_the_swingup_and_hanging_tasks(task: str) -> None:
    env = gym.make(ENV_ID, task=task, obs_mode="sensors", max_episode_steps=None)
    agent = make_agent("swingup-fixed-lqr", obs_mode="sensors")
    obs, _ = env.reset(seed=3)
    max_arm = 0.0
    for _ in range(8000):
        a, _ = agent.predict(obs)
        obs, _, term, _, info = env.step(a)
        assert not term
        if agent.phase == "swing_up":
            max_arm = max(max_arm, abs(float(info["state"][0])))
    assert agent.phase == "balance"
    assert abs(math.remainder(float(info["state"][2]), 2 * math.pi)) < 0.05
    assert max_arm < 0.5 * math.pi  # well inside the arm travel π


def test_agent_batches_keep_one_state_per_env() -> None:
    agent = SwingUpFixedLQR()
    batch = np.stack([_obs(0.0, math.pi), _obs(0.0, 0.05)])
    out, _ = agent.predict(batch)
    assert out.shape == (2, 1) and np.all(np.abs(out) <= 10.0)
    assert agent.phase == "swing_up" and agent._peer(1).phase == "balance"
    agent.predict(batch, episode_start=np.array([False, True]))
    assert agent._peer(1).events == [(1, "in_catch_region", "balance")]


# ---------------------------------------------------------------------------- configuration
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"pump_swing": -1.0}, r"pump_swing: expected a finite number in \(0, 3.14159\], found -1.0"),
        ({"pump_swing": "0.8"}, r"pump_swing: expected a finite number in \(0, 3.14159\], found '0.8'"),
        ({"energy_gain": math.nan}, r"energy_gain: expected a finite number > 0, found nan"),
        ({"energy_target": 0.9}, r"energy_target: expected a finite number in \[-0.5, 0.5\], found 0.9"),
        ({"arm_kp": -1.0}, r"arm_kp: expected a finite number >= 0, found -1.0"),
        ({"arm_soft": 2.0, "arm_hard": 1.0}, r"expected arm_soft < arm_hard"),
        ({"current_limit": 0.0}, r"current_limit: expected a finite number > 0, found 0.0"),
        ({"catch_theta2": 2.0}, r"catch_theta2: expected a finite number in \(0, 1.5708\], found 2.0"),
        ({"catch_energy": True}, r"catch_energy: expected a finite number in \(0, 1\], found True"),
        ({"pump_min": 1.5}, r"pump_min: expected a finite number in \(0, 1\], found 1.5"),
    ],
)
def test_bad_swingup_config_raises(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(InvalidOptionError, match=match):
        SwingUpConfig(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"balance": BalanceConfig(miss_theta2=0.2)}, r"hysteresis: expected balance.miss_theta2 > swing.catch_theta2"),
        ({"design_extension": 0.7}, r"design_extension: expected a number in \[0, 0.6\]"),
        ({"nan_policy": "skip"}, r"nan_policy: expected 'raise' or 'hold'"),
        ({"task": "upright"}, r"task: expected 'swingup', 'hanging' or 'balance'"),
        ({"obs_mode": "pixels"}, r"obs_mode: expected one of"),
        ({"control_dt": "1e-3"}, r"control_dt: expected a positive number"),
        ({"gain": [1.0, 2.0]}, r"gain: expected 4 finite numbers"),
        ({"model": np.zeros(3)}, r"model: expected 16 finite coefficients"),
        ({"swing": {"pump_swing": 1.0}}, r"config: expected a SwingUpConfig"),
    ],
)
def test_bad_agent_arguments_raise(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(InvalidOptionError, match=match):
        SwingUpFixedLQR(**kwargs)


def test_bad_balance_config_raises() -> None:
    with pytest.raises(InvalidOptionError, match=r"miss_theta2: expected a finite number in \(0, 3.14159\], found 0.0"):
        BalanceConfig(miss_theta2=0.0)
    with pytest.raises(InvalidOptionError, match=r"config: expected a BalanceConfig"):
        BalanceStage(np.zeros(4), 10.0, config=0.8)  # type: ignore[arg-type]


@pytest.mark.parametrize("obs_mode", ["state", "sensors"])
def test_protocol_and_bad_observations(obs_mode: str) -> None:
    from agents.base import Agent, InvalidObservationError

    agent = make_agent("swingup-fixed-lqr", obs_mode=obs_mode)
    assert isinstance(agent, Agent)
    dim = 6 if obs_mode == "state" else 4
    a, state = agent.predict(np.zeros(dim, dtype=np.float32))
    assert a.shape == (1,) and a.dtype == np.float32 and state is None
    with pytest.raises(InvalidObservationError, match=rf"expected shape \({dim},\)"):
        agent.predict(np.zeros(dim + 1))
    with pytest.raises(InvalidObservationError, match="expected finite"):
        agent.predict(np.full(dim, np.nan))


def test_sb3_evaluate_policy_on_a_swingup_vec_env() -> None:
    # Two envs through SB3's VecEnv: one agent copy per env (PerEnvAgent), episode starts reset
    # them. Swinging up in ~4 s and balancing earns well above a hanging pendulum's 1/s.
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    venv = make_vec_env(ENV_ID, n_envs=2, seed=0,
                        env_kwargs={"obs_mode": "sensors", "task": "swingup", "max_episode_steps": 7000})
    agent = make_agent("swingup-fixed-lqr", obs_mode="sensors")
    rewards, lengths = evaluate_policy(agent, venv, n_eval_episodes=2, deterministic=True,
                                       return_episode_rewards=True)
    assert lengths == [7000, 7000]
    assert min(rewards) > 7.0 * 1.35


@pytest.mark.parametrize("which", ["swing_up", "balance"])
def test_stage_contract(which: str) -> None:
    # Every stage: compiled equals py_func, a finite command within ±i_max, only its declared
    # events, over a scripted random walk of the measured angles.
    from agents.balance_stage import balance_step
    from agents.fixed_lqr import design_gain
    from agents.state_estimator import StateEstimator

    p = PlantParams()
    if which == "swing_up":
        stage: Any = SwingUpStage(model_coefficients(p), p.current_max)
        kernel, extra = swingup_step, (0.3,)
    else:
        stage = BalanceStage(design_gain(sigma(p, 0.0), p.arm_length, p.gravity), p.current_max)
        kernel, extra = balance_step, ()
    e1, e2 = StateEstimator(), StateEstimator()
    st2 = stage.st.copy()
    rng = np.random.default_rng(2)
    th1, th2 = 0.0, rng.uniform(-math.pi, math.pi)
    seen = set()
    for _ in range(400):
        th1 += rng.normal(0, 0.02)
        th2 = (th2 + rng.normal(0, 0.05) + math.pi) % (2 * math.pi) - math.pi
        a = kernel(stage.cfg, stage.st, e1.fb, e1.es, e1.io, e1.xhat, th1, th2, *extra)
        b = kernel.py_func(stage.cfg, st2, e2.fb, e2.es, e2.io, e2.xhat, th1, th2, *extra)
        assert a == b and math.isfinite(a) and abs(a) <= p.current_max
        seen.add(int(stage.st[0]))
    assert seen <= {EV_NONE, *stage.events}


def test_phase_table_matches_the_docs() -> None:
    from tests.docs_tables import phase_table

    assert phase_table("Swing-up and catch") == TRANSITIONS


def test_stages_warm_their_kernels_only_once(monkeypatch: pytest.MonkeyPatch) -> None:
    # a stage built inside a running loop (the pipeline's swing-up, from the hanging estimate)
    # must not build a scratch estimator again: its filter design costs milliseconds
    import agents.balance_stage as bs
    import agents.swingup as su

    su.SwingUpStage(model_coefficients(PlantParams()), 10.0)
    bs.BalanceStage(np.array([-1.0, -1.5, 36.0, 6.6]), 10.0)

    def fail(*args: Any, **kwargs: Any) -> None:
        pytest.fail("a scratch StateEstimator was built for a kernel already in memory")

    monkeypatch.setattr(su, "StateEstimator", fail)
    monkeypatch.setattr(bs, "StateEstimator", fail)
    stage = su.SwingUpStage(model_coefficients(PlantParams()), 10.0)
    bs.BalanceStage(np.array([-1.0, -1.5, 36.0, 6.6]), 10.0)
    assert stage.event == 0 and stage.energy == 0.0
