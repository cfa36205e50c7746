"""Self-tuning on a plant it does not know: configuration checks, supervised excitation,
identified values for the fixed entries, credibility of a redesign, and the hand-over API."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rip_env  # noqa: F401  (registers the env)
from agents.credibility import N_STAT, CredibilityConfig, accumulate, assess, closed_loop_margin
from agents.excitation import ExcitationConfig
from agents.fixed_lqr import design_gain
from agents.self_tuning import S_EXC, S_STOPPED, SelfTuningLQR
from agents.self_tuning_config import SelfTuningConfig
from agents.state_estimator import StateEstimator
from rip_env.errors import InvalidOptionError
from rip_env.params import TABLE1_SIGMA, PlantParams

T1 = np.array(TABLE1_SIGMA)


# ---------------------------------------------------------------------------- configuration
def test_issue_example_fails_at_construction() -> None:
    # issue 11: this constructed, then raised a bare TypeError at sample 9
    with pytest.raises(InvalidOptionError, match=r"retune_period: expected None or a finite number > 0 s, found '5'"):
        SelfTuningLQR(obs_mode="sensors", retune_period="5")
    with pytest.raises(InvalidOptionError, match=r"emergency_theta2: expected a finite number > 0, found -1.0"):
        SelfTuningLQR(obs_mode="sensors", retune_period="5", emergency_theta2=-1.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"tau_f": 0}, r"tau_f: expected a finite number > 0, found 0"),
        ({"tau_f": True}, r"tau_f: expected a finite number > 0, found True"),
        ({"gate_every": 2.5}, r"gate_every: expected an integer >= 1, found 2.5"),
        ({"gate_window": 5}, r"gate_window: expected an integer >= 20, found 5"),
        ({"lambda0": 1.5}, r"lambda0: expected a finite number in \(0, 1\], found 1.5"),
        ({"start_estimation": 1}, r"start_estimation: expected True or False, found 1"),
        ({"emergency_backoff": 1}, r"emergency_backoff: expected True or False, found 1"),
        ({"history_every": 0}, r"history_every: expected an integer >= 1, found 0"),
        ({"hold": "nominal"}, r"hold: expected one of \['model', 'first-window', 'best-window'\], found 'nominal'"),
        ({"fixed": (0, 0)}, r"fixed: expected distinct indices"),
        ({"fixed": 3}, r"fixed: expected a tuple of indices"),
        ({"arm_pd": (1.0,)}, r"arm_pd: expected \(kp, kd\)"),
        ({"min_estimate_time": 30.0}, r"min_estimate_time: expected <= max_estimate_time = 20.0 s, found 30.0"),
        ({"error_threshold": float("nan")}, r"error_threshold: expected None or a finite number > 0, found nan"),
        ({"excitation": {"amplitude": 1}}, r"excitation: expected a ExcitationConfig"),
        ({"nominal_extension": 0.7}, r"nominal_extension: expected a value in \[0, 0.6\] m, found 0.7"),
        ({"plausible_ratio": 0.5}, r"credibility.plausible_ratio: expected a finite number in \(1, inf\], found 0.5"),
        ({"tau": 0.01}, r"unknown option\(s\) \['tau'\]"),
        ({"sigma0": [1.0, 2.0]}, r"sigma0: expected 6 finite numbers"),
        ({"control_dt": -1e-3}, r"control_dt: expected a finite number > 0 s, found -0.001"),
    ],
)
def test_every_setting_is_checked_when_the_agent_is_built(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(InvalidOptionError, match=match):
        SelfTuningLQR(obs_mode="sensors", **kwargs)  # type: ignore[arg-type]


def test_keyword_constructor_equals_config() -> None:
    a = SelfTuningLQR(obs_mode="sensors", tau_f=0.02, fixed=(5, 0), plausible_ratio=4.0)
    cfg = SelfTuningConfig(tau_f=0.02, fixed=(0, 5), credibility=CredibilityConfig(plausible_ratio=4.0))
    b = SelfTuningLQR(obs_mode="sensors", config=cfg)
    assert a.config == b.config
    assert a.config.fixed == (0, 5) and a.plausible_ratio == 4.0
    # a keyword replaces the config's field
    c = SelfTuningLQR(obs_mode="sensors", config=cfg, tau_f=0.01)
    assert c.config.tau_f == 0.01 and c.config.credibility.plausible_ratio == 4.0
    with pytest.raises(InvalidOptionError, match="config: expected a SelfTuningConfig"):
        SelfTuningLQR(config={"tau_f": 0.01})  # type: ignore[arg-type]


# ---------------------------------------------------------------------------- excitation safety
class _Refusing(SelfTuningLQR):
    """Refuses every redesign from the window's estimate (a model that is never credible)."""

    def _redesign_from_window(self, emergency: bool) -> tuple[bool, str]:
        return False, "refused for the test"


def _balance_env(**kw: object) -> gym.Env:
    return gym.make("RotaryPendulumExtensible-v0", obs_mode="sensors", sensors="ideal",
                    max_episode_steps=10**6, **kw)


def test_refused_emergency_redesign_stops_the_excitation_within_one_sample() -> None:
    env = _balance_env()
    agent = _Refusing(obs_mode="sensors", start_estimation=True, emergency_theta2=1e-4,
                      emergency_min_time=0.3, retries=0)
    obs, _ = env.reset(seed=0, options={"state": [0.0, 0.0, 0.01, 0.0]})
    agent.reset()
    exc = []
    refused_at = None
    for k in range(1500):
        a, _ = agent.predict(obs)
        exc.append(agent.sc[S_EXC])
        if refused_at is None and any(e["event"] == "emergency redesign refused" for e in agent.events):
            refused_at = k
        obs, _, terminated, _, _ = env.step(a)
        assert not terminated
    assert refused_at is not None, agent.events
    assert abs(exc[refused_at]) > 0.0  # excitation was running at the refusing sample ...
    assert np.all(np.asarray(exc[refused_at + 1:]) == 0.0)  # ... and is off from the next one
    assert agent.phase == "balance"
    np.testing.assert_array_equal(agent.gain, agent.nominal_gain)  # the last stabilizing gain stays


def test_a_refused_window_is_retried_at_half_the_excitation() -> None:
    env = _balance_env()
    agent = _Refusing(obs_mode="sensors", start_estimation=True, emergency_theta2=1e-4,
                      emergency_min_time=0.3, retries=1)
    obs, _ = env.reset(seed=0, options={"state": [0.0, 0.0, 0.01, 0.0]})
    agent.reset()
    for _ in range(4000):
        a, _ = agent.predict(obs)
        obs, _, terminated, _, _ = env.step(a)
        assert not terminated
    opened = [e for e in agent.events if e["event"] == "estimate"]
    assert [e["reason"] for e in opened] == ["start", "retry 1 at 0.5 × the excitation"], agent.events
    refused = [e["t"] for e in agent.events if e["event"] == "emergency redesign refused"]
    assert len(refused) == 2 and opened[1]["t"] - refused[0] == pytest.approx(1.0, abs=0.02)


def test_refused_converged_redesign_stops_the_excitation_and_keeps_the_gain() -> None:
    env = _balance_env()
    agent = _Refusing(obs_mode="sensors", start_estimation=True, fixed=(), prior=0.9 * T1,
                      min_estimate_time=0.5, gate_window=200, retries=0)
    obs, _ = env.reset(seed=1, options={"state": [0.0, 0.0, 0.0, 0.0]})
    agent.reset()
    exc = []
    at = None
    for k in range(6000):
        a, _ = agent.predict(obs)
        exc.append(agent.sc[S_EXC])
        if at is None and any(e["event"] == "redesign refused" for e in agent.events):
            at = k
        obs, _, terminated, _, _ = env.step(a)
        assert not terminated
    assert at is not None, agent.events
    assert np.all(np.asarray(exc[at + 1:]) == 0.0)
    np.testing.assert_array_equal(agent.gain, agent.nominal_gain)
    np.testing.assert_array_equal(agent.sigma_hat, agent.sigma_nominal)  # the refused estimate is dropped


def test_hard_bound_latches_the_excitation_off_in_the_same_sample() -> None:
    agent = SelfTuningLQR(obs_mode="sensors", start_estimation=True)
    obs = np.zeros(4)
    for _ in range(400):  # the amplitude ramps up at 4 A/s
        agent.predict(obs)
    agent.predict(np.array([0.0, 0.01, 0.0, 0.0]))
    assert agent.sc[S_EXC] != 0.0 and agent.sc[S_STOPPED] == 0.0
    hard = agent.config.excitation.theta2_hard
    agent.predict(np.array([0.0, hard + 0.01, 0.0, 0.0]))
    assert agent.sc[S_EXC] == 0.0 and agent.sc[S_STOPPED] == 1.0
    for _ in range(50):  # back inside the bounds: it stays off, and the window closes
        agent.predict(np.array([0.0, 0.0, 0.0, 0.0]))
        assert agent.sc[S_EXC] == 0.0
    assert agent.phase == "balance"
    assert any("excitation stopped" in e["reason"] for e in agent.events)


# ---------------------------------------------------------------------------- fixed entries from this plant
def test_first_window_holds_the_fixed_entries_at_this_plants_estimate() -> None:
    # arm inertia +20 %: σ1 is 12 % above nominal; the nominal-fixed agent would hold it wrong
    plant = PlantParams().replace(arm_inertia=PlantParams().arm_inertia * 1.2)
    true = np.array(rip_env.params.sigma(plant, 0.0))
    env = _balance_env(params=plant)
    # the paper's full excitation (bounds widened, as benchmarks/paper.py's Table 3 at d = 0):
    # this test is about where the held values come from, not about the excitation's bounds
    wide = ExcitationConfig(theta2_soft=0.35, theta2_hard=0.45, theta1_soft=2.5, theta1_hard=3.0)
    agent = SelfTuningLQR(obs_mode="sensors", start_estimation=True, tau_f=0.01, excitation=wide,
                          emergency_theta2=0.3)
    assert agent.rls.free.tolist() == [0, 1, 2, 3, 4, 5]
    obs, _ = env.reset(seed=3, options={"state": [0.0, 0.0, 0.0, 0.0]})
    agent.reset()
    for _ in range(9000):
        a, _ = agent.predict(obs)
        obs, _, terminated, _, _ = env.step(a)
        assert not terminated
    kinds = [e["event"] for e in agent.events]
    assert "hold" in kinds, agent.events
    assert agent.rls.free.tolist() == [1, 2, 3, 4]
    assert abs(agent.sigma_hat[0] / true[0] - 1) < 0.02  # held at this plant's σ1, not the nominal
    assert abs(agent.sigma_hat[0] / T1[0] - 1) > 0.08
    assert np.all(np.abs(agent.sigma_hat[1:3] / true[1:3] - 1) < 0.03)


def _family_episode(index: int, duration: float, **kw: object) -> tuple[SelfTuningLQR, float, np.ndarray]:
    """One episode of ``benchmarks/mismatch.py`` (tuning family member ``index``, realistic
    sensors, extension step at 3 s, the agent told only ``PlantParams()``): the agent, its
    worst σ̂2, σ̂3 error at the end and the true σ then (the truth read here, by the test, never
    by the agent)."""
    from benchmarks.families import TUNING_SEED, family
    from benchmarks.scenarios import get_scenario

    m = family(TUNING_SEED, index + 1)[index]
    env = gym.make("RotaryPendulumExtensible-v0", obs_mode="sensors", max_episode_steps=10**6)
    options = get_scenario("nominal").reset_options()
    options.update({"params": m.params, "extension": m.extension(3.0)})
    obs, info = env.reset(seed=m.seed, options=options)
    agent = SelfTuningLQR(obs_mode="sensors", **kw)
    agent.reset()
    for _ in range(int(round(duration / 1e-3))):
        a, _ = agent.predict(obs)
        obs, _, terminated, _, info = env.step(a)
        assert not terminated
    true = np.asarray(info["sigma"])
    return agent, float(np.max(np.abs(agent.sigma_hat[1:3] / true[1:3] - 1))), true


def test_best_window_hold_replaces_a_poorly_determined_first_window() -> None:
    # tuning plant 36: the first accepted window ran at half the excitation (a retry) and its σ̂1 is
    # 2.4 % low, which the first-window hold carries into σ̂2, σ̂3 (−17 %); the refining window
    # determines σ1 better and takes over (the episodes of the agent before the Coulomb guard,
    # which changes the windows' data and so which window is accepted when)
    agent, err, _ = _family_episode(36, 20.0, coulomb_guard=0.0)
    assert err < 0.05, agent.events
    assert any(e["event"] == "hold" and "standard error" in e["reason"] for e in agent.events)
    _, err_first, _ = _family_episode(36, 20.0, hold="first-window", coulomb_guard=0.0)
    assert err_first > 0.10


def test_emergency_backoff_lets_a_window_converge() -> None:
    # tuning plant 71: under the full excitation |θ2| passes 0.10 rad in every window, whatever the
    # gain; without the backoff every window of the episode ends in an emergency redesign (the
    # episodes of the agent before the Coulomb guard, as above)
    def converged(a: SelfTuningLQR) -> int:
        return sum(e["event"] == "redesign" and e["reason"].startswith("gate converged") for e in a.events)

    agent, err, _ = _family_episode(71, 16.0, coulomb_guard=0.0)
    assert converged(agent) >= 1, agent.events
    assert any(e["reason"] == "confirm the emergency redesign at 0.5 × the excitation" for e in agent.events)
    before, _, _ = _family_episode(71, 16.0, emergency_backoff=False, coulomb_guard=0.0)
    assert converged(before) == 0
    assert sum("emergency at" in e["reason"] for e in before.events) >= 4


def _first_hold_errors(agent: SelfTuningLQR, true: np.ndarray) -> np.ndarray:
    """|σ̂/σ − 1| (6,) of the first window whose fit was held (its σ̂1, σ̂6 are held after)."""
    hold = next(e for e in agent.events if e["event"] == "hold")
    return np.abs(np.asarray(hold["sigma_hat"]) / true - 1)


@pytest.mark.parametrize("index", [6, 24, 26, 30])
def test_coulomb_guard_removes_the_resting_arms_bias_from_the_held_fit(index: int) -> None:
    # the first four tuning plants with an arm Coulomb friction of ×1.8 or more (×1.99, 1.81,
    # 1.81, 1.80): the samples where the arm rests or reverses, whose friction is not σ6·sgn θ̇1,
    # bias the friction entries of the first held window's all-free fit (σ̂4 −7 to −41 %,
    # σ̂6 +0.6 to +6.3 % without the guard); the guard leaves them out, and both errors shrink
    # (2026-12-24: σ̂4 −2.7 to −23 %, σ̂6 0.4 to 3.9 %). Which plant ends where at 30 s moves
    # with last-bit changes of the gains (the end errors are benchmarks/mismatch.py's figures:
    # σ̂2,3 within 5 % on 99 % of the 100 tuning plants with the guard, 97 % without).
    guarded, err, true = _family_episode(index, 30.0)
    unguarded, _, _ = _family_episode(index, 16.0, coulomb_guard=0.0)
    with_guard = _first_hold_errors(guarded, true)
    without = _first_hold_errors(unguarded, true)
    assert with_guard[3] < without[3] and with_guard[5] < without[5], (with_guard, without)
    assert err < 0.05, guarded.events


def test_model_hold_keeps_the_given_model() -> None:
    sig = T1 * np.array([1.1, 1.0, 1.0, 1.0, 1.0, 0.8])
    agent = SelfTuningLQR(obs_mode="sensors", sigma0=sig, hold="model")
    assert agent.rls.free.tolist() == [1, 2, 3, 4]
    np.testing.assert_array_equal(agent.sigma_hat, sig)
    np.testing.assert_allclose(agent.nominal_gain, design_gain(sig, 0.435, 9.81))


# ---------------------------------------------------------------------------- credibility
def _stats(sig: np.ndarray, n: int, seed: int, noise: float = 0.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    stats = np.zeros((4, N_STAT))
    for k in range(n):
        phi = rng.normal(size=(6, 2))
        y = phi.T @ sig + noise * rng.normal(size=2)
        accumulate(stats, k * 4 // n, phi, y)
    return stats


def test_squared_error_from_the_statistics_equals_the_direct_sum() -> None:
    from agents.credibility import least_squares, squared_error

    rng = np.random.default_rng(0)
    stats = np.zeros((1, N_STAT))
    phis, ys = [], []
    for _ in range(200):
        phi, y = rng.normal(size=(6, 2)), rng.normal(size=2)
        accumulate(stats, 0, phi, y)
        phis.append(phi)
        ys.append(y)
    sig = rng.normal(size=6)
    direct = sum(float(np.sum((y - p.T @ sig) ** 2)) for p, y in zip(phis, ys))
    assert squared_error(stats[0], sig) == pytest.approx(direct, rel=1e-10)
    # least squares over the free entries against numpy's lstsq on the stacked rows
    free = np.array([1, 2, 3, 4])
    a = np.vstack([p.T for p in phis])
    b = np.concatenate(ys)
    ref = sig.copy()
    rhs = b - a[:, [0, 5]] @ sig[[0, 5]]
    ref[free] = np.linalg.lstsq(a[:, free], rhs, rcond=None)[0]
    np.testing.assert_allclose(least_squares(stats[0], sig, free), ref, rtol=1e-6)


def test_assess_accepts_the_truth_and_refuses_a_worse_model() -> None:
    cfg = CredibilityConfig()
    stats = _stats(T1, 800, 1, noise=1e-3)
    f_true = design_gain(T1, 0.435, 9.81)
    free = np.arange(6)
    ok = assess(cfg, T1, f_true, 0.8 * T1, f_true, stats, [0, 1, 2, 3], free, 0.435, 9.81)
    assert ok.ok, ok.reason
    bad = T1 * np.array([1.0, 0.7, 0.7, 1.0, 1.0, 1.0])
    worse = assess(cfg, bad, design_gain(bad, 0.435, 9.81), T1, f_true, stats, [0, 1, 2, 3], free, 0.435, 9.81)
    assert not worse.ok and "prediction error" in worse.reason
    # two halves from different plants disagree
    mixed = np.vstack([_stats(T1, 400, 2)[:2], _stats(T1 * np.array([1, 1.5, 1.3, 1, 1, 1]), 400, 3)[2:]])
    split = assess(cfg, T1, f_true, 0.5 * T1, f_true, mixed, [0, 1, 2, 3], free, 0.435, 9.81)
    assert not split.ok and "half-window" in split.reason
    assert closed_loop_margin(T1, np.zeros(4), 0.435, 9.81) < 0  # no feedback: unstable upright
    assert closed_loop_margin(T1, f_true, 0.435, 9.81) > 0


# ---------------------------------------------------------------------------- hand-over
def test_enter_balance_keeps_the_velocity_estimate_continuous() -> None:
    # θ2 swings about the hanging position; the agent tracks it with the hanging reference,
    # then switches to upright: its x̂ must equal that of an estimator that used the upright
    # reference from the start (the filters are linear, so shifting their state is exact)
    dt = 1e-3
    t = np.arange(600) * dt
    th1 = 0.2 * np.sin(3.0 * t)
    th2 = np.pi + 0.3 * np.sin(5.0 * t)
    agent = SelfTuningLQR(obs_mode="sensors", task="hanging")
    ref = StateEstimator(agent.config.tau_v, dt, 0.0)
    for k in range(300):
        agent.track(np.array([th1[k], th2[k], 0.0, 0.0]))
        ref.update(th1[k], th2[k])
    f = design_gain(T1, 0.435, 9.81)
    agent.enter_balance(f)
    assert agent.phase == "balance"
    for k in range(300, 600):
        x = agent.track(np.array([th1[k], th2[k], 0.0, 0.0]))
        xr = ref.update(th1[k], th2[k])
        np.testing.assert_allclose(x, xr, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(agent.gain, f)
    with pytest.raises(InvalidOptionError, match="gain: expected 4 finite numbers"):
        agent.enter_balance([1.0, 2.0])


def test_enter_balance_takes_a_full_stroke_reading_in_float32() -> None:
    # the wire's float32 reads full stroke as 0.6000000238 m (the pipeline refused it at the catch)
    agent = SelfTuningLQR(obs_mode="sensors", task="hanging")
    f = design_gain(T1, 0.435, 9.81)
    full = float(np.float32(agent.params.stroke))
    assert full > agent.params.stroke
    agent.enter_balance(f, extension=full)
    assert agent.phase == "balance"
    with pytest.raises(InvalidOptionError, match="extension: expected a finite number in"):
        agent.enter_balance(f, extension=agent.params.stroke + 0.01)
