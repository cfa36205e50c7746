"""SelfTuningLQR: closed-loop convergence, the gate, supervision, and the failure paths."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rip_env  # noqa: F401  (registers the env)
from agents.base import InvalidObservationError
from agents.excitation import ExcitationConfig, multisine, supervised_amplitude
from agents.fixed_lqr import design_gain
from agents.gate import EigenvalueGate, model_eigenvalues
from agents.self_tuning import C_PS, C_TH2, N_CH, SelfTuningLQR, build_regressor
from rip_env.errors import InvalidOptionError
from rip_env.linear import linear_matrices
from rip_env.params import TABLE1_SIGMA, PlantParams, sigma

T1 = np.array(TABLE1_SIGMA)


def _run(env: gym.Env, agent: SelfTuningLQR, steps: int, seed: int = 0, **reset: object) -> tuple[bool, dict]:
    obs, info = env.reset(seed=seed, **reset)  # type: ignore[arg-type]
    agent.reset()
    for _ in range(steps):
        action, _ = agent.predict(obs)
        obs, _, terminated, _, info = env.step(action)
        if terminated:
            return False, info
    return True, info


@pytest.mark.parametrize("seed", [0, 3, 11])
def test_model_eigenvalues_match_numpy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    s = T1 * rng.uniform(0.5, 3.0, 6)
    while s[0] * s[1] - s[2] ** 2 * 0.435**2 / 4 <= 0:  # keep the inertia positive definite
        s = T1 * rng.uniform(0.5, 3.0, 6)
    out = np.zeros(6)
    assert model_eigenvalues(s, 0.435, 9.81, out)
    a, _ = linear_matrices(s, 0.435, 9.81)
    ref = np.linalg.eigvals(a)
    ref = ref[np.argsort(np.abs(ref))][1:]  # drop the zero eigenvalue
    ref = ref[np.lexsort((ref.imag, ref.real))]
    got = out[0::2] + 1j * out[1::2]
    np.testing.assert_allclose(got, ref, rtol=1e-8, atol=1e-10)


def test_model_eigenvalues_refuse_singular_inertia() -> None:
    s = T1.copy()
    s[2] = 10.0  # det < 0
    assert not model_eigenvalues(s, 0.435, 9.81, np.zeros(6))


def test_gate_converges_on_constant_estimate_only() -> None:
    gate = EigenvalueGate(0.435, 9.81, window=100, every=10, tol=0.01)
    for _ in range(99):
        assert not gate.update(T1)
    assert gate.update(T1)
    drifting = T1.copy()
    for k in range(200):
        drifting[1] = T1[1] * (1 + 0.01 * k)
        gate.update(drifting)
    assert not gate.converged


def test_regressor_satisfies_dynamics_at_rest_tilted() -> None:
    # static balance at θ2 with no motion: row 2 gives σ3·(−g sin θ2) = 0 only for θ2 = 0
    y = np.zeros(N_CH)
    y[C_TH2] = 0.2
    y[C_PS] = np.sin(0.2)  # the G0-filtered sin θ2 of the "products" regressor, at rest
    phi = np.zeros((6, 2))
    for products in (False, True):
        build_regressor(y, 0.435, 9.81, False, products, phi)
        assert phi[2, 1] == pytest.approx(-9.81 * np.sin(0.2))
        build_regressor(y, 0.435, 9.81, True, products, phi)
        assert phi[2, 1] == pytest.approx(9.81 * np.sin(0.2))  # (21): sign flipped


def test_excitation_supervision() -> None:
    assert multisine(0.0) == 0.0
    args = (0.1, 0.2, 1.0, 2.0)  # th2 soft/hard after th1 soft/hard
    # ramps up at the rate, capped to zero beyond the hard θ2 bound
    a = supervised_amplitude(0.0, 2.0, 2.0, 0.0, 0.0, 1e-3, 4.0, 1.0, 2.0, 0.1, 0.2)
    assert a == pytest.approx(4e-3)
    assert supervised_amplitude(2.0, 2.0, 2.0, 0.0, 0.25, 1e-3, 4.0, 1.0, 2.0, 0.1, 0.2) == 0.0
    half = supervised_amplitude(2.0, 2.0, 2.0, 0.0, 0.15, 1e-3, 4.0, 1.0, 2.0, 0.1, 0.2)
    assert half == pytest.approx(1.0)
    assert supervised_amplitude(2.0, 2.0, 2.0, 2.5, 0.0, 1e-3, 4.0, 1.0, 2.0, 0.1, 0.2) == 0.0
    assert args  # documented order
    with pytest.raises(InvalidOptionError, match="soft < hard"):
        ExcitationConfig(theta2_soft=0.3, theta2_hard=0.2)


def test_closed_loop_estimate_converges_and_redesigns() -> None:
    # ideal sensors, prior at half of Table 1: the first window must find σ and redesign
    env = gym.make("RotaryPendulumExtensible-v0", obs_mode="sensors", sensors="ideal", max_episode_steps=10**6)
    # the excitation bounds and emergency threshold from before issue 11 (0.10/0.25, 0.15 rad): this
    # test is about the estimate's convergence, which the tighter default bounds slow down
    agent = SelfTuningLQR(obs_mode="sensors", tau_f=0.01, fixed=(), prior=0.5 * T1, start_estimation=True,
                          excitation=ExcitationConfig(theta2_soft=0.10, theta2_hard=0.25), emergency_theta2=0.15)
    up, info = _run(env, agent, 8000, options={"state": [0.0, 0.0, 0.02, 0.0]})
    assert up
    redesigns = [e for e in agent.events if e["event"] == "redesign"]
    assert redesigns, agent.events
    assert agent.phase == "balance"
    err = np.abs(agent.sigma_hat - T1) / T1
    assert err[:3].max() < 0.02, err
    f_true = design_gain(T1, 0.435, 9.81)
    assert np.all(np.abs(agent.gain - f_true) <= 0.02 * np.abs(f_true))
    h = agent.history
    assert h["sigma_hat"].shape[1] == 6 and h["eigenvalues"].shape[1] == 3
    assert np.all(np.isfinite(h["u"]))
    assert np.abs(h["excitation"][-10:]).max() == 0.0  # excitation stopped


def test_extension_trigger_then_retune() -> None:
    # a step of the extension while balanced: trigger, settle, estimate, redesign near the oracle
    p = PlantParams()
    env = gym.make(
        "RotaryPendulumExtensible-v0", obs_mode="sensors", sensors="ideal", max_episode_steps=10**6,
        extension={"profile": "step", "start": 0.0, "end": 0.2, "at": 0.5},
    )
    agent = SelfTuningLQR(obs_mode="sensors", tau_f=0.01)
    up, info = _run(env, agent, 9000, seed=2)
    assert up
    kinds = [e["event"] for e in agent.events]
    assert kinds[:3] == ["trigger", "estimate", "redesign"], agent.events
    f_true = design_gain(sigma(p, info["extension"]), p.arm_length, p.gravity)
    assert np.all(np.abs(agent.gain - f_true) <= 0.05 * np.abs(f_true)), (agent.gain, f_true)


def test_implausible_estimate_is_refused() -> None:
    agent = SelfTuningLQR(obs_mode="sensors")
    before = agent.gain.copy()
    for bad, why in (
        (np.array([0.1125, -0.06, 0.156, 0.03, 0.01, 0.1]), "σ1, σ2, σ3 > 0"),
        (np.array([0.1125, 0.0606, 2.0, 0.03, 0.01, 0.1]), "det"),
        (np.array([0.1125, 6.0, 0.156, 0.03, 0.01, 0.1]), "nominal"),
        (np.array([0.1125, np.nan, 0.156, 0.03, 0.01, 0.1]), "not finite"),
    ):
        ok, reason = agent.try_redesign(bad)
        assert not ok and why in reason
        np.testing.assert_array_equal(agent.gain, before)
    ok, _ = agent.try_redesign(T1 * np.array([1, 2, 1.4, 1, 1, 1]))
    assert ok and not np.allclose(agent.gain, before)


def test_non_finite_and_wrong_shape_observations() -> None:
    agent = SelfTuningLQR(obs_mode="sensors")
    with pytest.raises(InvalidObservationError, match=r"expected shape \(4,\)"):
        agent.predict(np.zeros(6, dtype=np.float32))
    with pytest.raises(InvalidObservationError, match="expected finite"):
        agent.predict(np.array([0.0, np.nan, 0.0, 0.0], dtype=np.float32))
    holding = SelfTuningLQR(obs_mode="sensors", nan_policy="hold")
    a1, _ = holding.predict(np.array([0.0, 0.01, 0.0, 0.0], dtype=np.float32))
    a2, _ = holding.predict(np.array([0.0, np.nan, 0.0, 0.0], dtype=np.float32))
    assert np.isfinite(a2).all() and a2.shape == (1,) and a2.dtype == np.float32
    assert np.isfinite(a1).all()


def test_bad_options() -> None:
    with pytest.raises(InvalidOptionError, match="task"):
        SelfTuningLQR(task="swing")
    with pytest.raises(InvalidOptionError, match="fixed"):
        SelfTuningLQR(fixed=(0, 1, 2, 3, 4, 5))
    with pytest.raises(InvalidOptionError, match="obs_mode"):
        SelfTuningLQR(obs_mode="pixels")


def test_paper_benchmark_quick(tmp_path: object) -> None:
    from benchmarks import paper

    path = paper.main(["--quick", "--out", str(tmp_path)])
    text = path.read_text(encoding="utf-8")
    assert "Within 5 % of the paper per entry: **yes**" in text
    assert "| 0.01 | this code |" in text
    assert (path.parent / "fig05_parameters.png").stat().st_size > 1000


def test_episode_starting_extended_retunes_at_once() -> None:
    env = gym.make("RotaryPendulumExtensible-v0", obs_mode="sensors", sensors="ideal",
                   max_episode_steps=10**6, extension=0.3)
    agent = SelfTuningLQR(obs_mode="sensors", tau_f=0.01)
    up, _ = _run(env, agent, 200, seed=4)
    assert up
    assert agent.events and agent.events[0]["event"] == "trigger"
    assert agent.phase == "settle"


def test_fast_extension_waits_then_recovers() -> None:
    # the drive's full speed (0.2 m/s) to 0.6 m on a frictionless arm, where the nominal gain is
    # unstable: no window while the extension moves fast; the window at 0.6 m has to install a
    # new gain before the excitation topples the old loop (emergency rule)
    p = PlantParams(arm_coulomb=0.0)
    env = gym.make(
        "RotaryPendulumExtensible-v0", obs_mode="sensors", params=p, max_episode_steps=10**6,
        extension={"profile": "ramp", "start": 0.0, "end": 0.6, "t0": 1.0, "duration": 3.0},
    )
    agent = SelfTuningLQR(obs_mode="sensors", fixed=(0,))
    up, info = _run(env, agent, 12000, seed=0)
    assert up, agent.events
    opened = [e["t"] for e in agent.events if e["event"] == "estimate"]
    assert opened and opened[0] > 4.0  # only after the ramp (1 s → 4 s)
    f_true = design_gain(info["sigma"], p.arm_length, p.gravity)
    assert np.all(np.abs(agent.gain - f_true) <= 0.05 * np.abs(f_true)), (agent.gain, f_true)


def test_paper_script_refuses_a_negative_seed_count(capsys: pytest.CaptureFixture[str]) -> None:
    from benchmarks import paper

    with pytest.raises(SystemExit):
        paper.main(["--seeds", "-1"])
    assert "--seeds: expected a number of seeds >= 0, found -1" in capsys.readouterr().err
