"""Learned-policy agents: numpy export against SB3's predict, the decimating agent, shipped models."""

from __future__ import annotations

import copy
import json
import math

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch  # noqa: E402
from stable_baselines3 import PPO, SAC  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402
from stable_baselines3.common.evaluation import evaluate_policy  # noqa: E402

import rip_env  # noqa: E402,F401
from agents.base import InvalidObservationError  # noqa: E402
from agents.numpy_policy import NumpyPolicy  # noqa: E402
from agents.policy import MODELS_DIR, PolicyAgent, decimation, load_agent, make_ppo, make_sac  # noqa: E402
from agents.registry import make_agent  # noqa: E402
from rip_env.errors import InvalidOptionError  # noqa: E402
from rip_env.params import PlantParams  # noqa: E402

torch.set_num_threads(1)
SCALE = np.array([1.0, 0.2, 5.0, 0.5, 2.0, 0.1])
I_MAX = 10.0


def _env(control_dt: float = 0.01, obs_mode: str = "state", seconds: float = 20.0) -> gym.Env:
    return gym.make(
        rip_env.ENV_ID, obs_mode=obs_mode, control_dt=control_dt, physics_dt=1e-3,
        max_episode_steps=int(round(seconds / control_dt)),
    )


def _observations(n: int, seed: int = 0) -> np.ndarray:
    """Random observations spanning well past the balancing region, so outputs saturate too."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 6)) * np.array([0.5, 3.0, 0.3, 3.0, 0.2, 4.0])
    x[:, 4] = np.abs(x[:, 4])
    return x.astype(np.float32)


@pytest.fixture(scope="module")
def fresh_models() -> dict[str, object]:
    """Untrained PPO and SAC with output layers enlarged so the clip and the squash both act."""
    env = _env()
    ppo = PPO("MlpPolicy", env, seed=1, device="cpu", n_steps=64, policy_kwargs={"net_arch": [16, 16]})
    sac = SAC("MlpPolicy", env, seed=1, device="cpu", learning_starts=0, policy_kwargs={"net_arch": [16, 16]})
    with torch.no_grad():
        ppo.policy.action_net.weight.mul_(3000.0)
        sac.policy.actor.mu.weight.mul_(10.0)
    return {"ppo": ppo, "sac": sac}


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_numpy_export_matches_sb3_predict(fresh_models: dict[str, object], algo: str) -> None:
    model = fresh_models[algo]
    raw = _observations(2000)
    expected, _ = model.predict(raw * SCALE.astype(np.float32), deterministic=True)  # type: ignore[attr-defined]
    policy = NumpyPolicy.from_sb3(model, SCALE)
    got = policy(raw)
    # float32 torch against float64 numpy: agreement to 1e-6 of the 20 A range.
    np.testing.assert_allclose(got, expected, rtol=0, atol=2e-5)
    # Both regimes are exercised: some actions saturate (clip) or sit deep in tanh (squash).
    assert np.mean(np.abs(expected) > 0.95 * I_MAX) > 0.05
    assert np.mean(np.abs(expected) < 0.9 * I_MAX) > 0.05
    for k in range(10):
        np.testing.assert_allclose(policy(raw[k]), expected[k], rtol=0, atol=2e-5)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_numpy_export_matches_sb3_forward_in_float64(fresh_models: dict[str, object], algo: str) -> None:
    # SB3's own actor modules run in float64 (its predict casts inputs to float32), then
    # predict's post-processing: clip for PPO, tanh and unscale for SAC.
    model = fresh_models[algo]
    policy64 = copy.deepcopy(model.policy).double()  # type: ignore[attr-defined]
    raw = _observations(500, seed=11).astype(np.float64)
    x = torch.as_tensor(raw * SCALE)
    with torch.no_grad():
        if algo == "ppo":
            z = policy64.action_net(policy64.mlp_extractor.forward_actor(x)).numpy()
        else:
            z = torch.tanh(policy64.actor.mu(policy64.actor.latent_pi(x))).numpy()
    space = model.action_space  # type: ignore[attr-defined]
    expected = np.clip(z, space.low, space.high) if algo == "ppo" else policy64.unscale_action(z)
    np.testing.assert_allclose(NumpyPolicy.from_sb3(model, SCALE)(raw), expected, rtol=0, atol=1e-9)


def test_export_folds_scale_and_round_trips(fresh_models: dict[str, object], tmp_path) -> None:
    model = fresh_models["ppo"]
    raw = _observations(100, seed=3)
    unscaled = NumpyPolicy.from_sb3(model)
    scaled = NumpyPolicy.from_sb3(model, SCALE)
    np.testing.assert_allclose(scaled(raw), unscaled(raw * SCALE), rtol=1e-12, atol=1e-12)
    scaled.save(tmp_path / "p.npz")
    back = NumpyPolicy.load(tmp_path / "p.npz")
    np.testing.assert_array_equal(back(raw), scaled(raw))
    assert (back.activation, back.output) == ("tanh", "clip")
    assert NumpyPolicy.from_sb3(fresh_models["sac"]).activation == "relu"


def test_numpy_policy_rejects_bad_shapes() -> None:
    w = [np.ones((1, 6))]
    b = [np.zeros(1)]
    with pytest.raises(InvalidOptionError, match="expected one of"):
        NumpyPolicy(w, b, "sigmoid", "clip", [-1.0], [1.0])
    with pytest.raises(InvalidOptionError, match=r"expected W of shape"):
        NumpyPolicy([np.ones((4, 6)), np.ones((1, 5))], [np.zeros(4), np.zeros(1)], "tanh", "clip", [-1.0], [1.0])
    p = NumpyPolicy(w, b, "tanh", "clip", [-1.0], [1.0])
    with pytest.raises(InvalidObservationError, match=r"expected shape \(6,\) or \(n, 6\), found \(5,\)"):
        p(np.zeros(5))


def _probe(index: int, gain: float = 1.0) -> NumpyPolicy:
    """A one-layer 'policy' whose action is gain × input[index] (bounds wide enough not to clip)."""
    w = np.zeros((1, 6))
    w[0, index] = gain
    return NumpyPolicy([w], [np.zeros(1)], "tanh", "clip", [-1e6], [1e6])


def test_agent_decimates_and_differentiates_over_its_own_period() -> None:
    # At 1 ms with a 10 ms policy: decide on calls 0, 10, 20, ... with θ̇2 = Δθ2 / 10 ms
    # between decisions (wrapped), and hold the command in between.
    agent = PolicyAgent(_probe(3), obs_mode="sensors", control_dt=1e-3, policy_dt=1e-2)
    assert agent.k == 10
    # θ2 sweeps through +π, where the encoder reading wraps to −π (decision 20 straddles it).
    theta2 = np.linspace(2.95, 3.25, 30)
    theta2 = (theta2 + math.pi) % (2 * math.pi) - math.pi
    assert theta2[10] > 3.0 and theta2[20] < -3.0
    actions = []
    for th in theta2:
        a, _ = agent.predict(np.array([0.0, th, 0.0, 0.0], dtype=np.float32))
        actions.append(float(a[0]))
    th32 = theta2.astype(np.float32).astype(np.float64)
    expected = np.empty_like(theta2)
    prev = th32[0]
    for k in range(theta2.size):
        if k % 10 == 0:
            d = (th32[k] - prev + math.pi) % (2 * math.pi) - math.pi
            held = d / 1e-2
            prev = th32[k]
        expected[k] = held
    np.testing.assert_allclose(actions, expected, rtol=1e-6, atol=1e-4)
    assert actions[0] == 0.0 and actions[9] == 0.0 and actions[10] != 0.0
    # The wrapped difference across ±π is the true rate, ~0.1 rad / 10 ms, not ~−2π / 10 ms.
    assert actions[20] == pytest.approx(0.3 / 29 * 10 / 1e-2, rel=1e-4)
    # reset() restarts the decision clock and the difference.
    agent.reset()
    a, _ = agent.predict(np.array([0.0, 1.0, 0.0, 0.0], dtype=np.float32))
    assert a[0] == 0.0


def test_agent_maps_both_observation_layouts() -> None:
    # Each raw measurement reaches the right policy input in both layouts.
    state = np.array([0.1, 9.0, 0.2, 9.0, 0.3, 0.4], dtype=np.float32)
    sensors = np.array([0.1, 0.2, 0.4, 0.3], dtype=np.float32)
    for index, value in ((0, 0.1), (2, 0.2), (4, 0.3), (5, 0.4)):
        for obs_mode, obs in (("state", state), ("sensors", sensors)):
            agent = PolicyAgent(_probe(index), obs_mode=obs_mode, control_dt=1e-3, policy_dt=1e-2)
            a, _ = agent.predict(obs)
            assert a[0] == pytest.approx(value, rel=1e-6), (obs_mode, index)
    # At its own period in "state" mode the env's observation goes in unchanged.
    agent = PolicyAgent(_probe(1), obs_mode="state", control_dt=1e-2, policy_dt=1e-2)
    assert agent.passthrough and agent.predict(state)[0][0] == pytest.approx(9.0)


def test_batch_path_equals_single_path() -> None:
    rng = np.random.default_rng(5)
    policy = NumpyPolicy(
        [rng.normal(size=(8, 6)), rng.normal(size=(1, 8))], [rng.normal(size=8), rng.normal(size=1)],
        "tanh", "clip", [-10.0], [10.0],
    )
    obs = rng.normal(size=(25, 3, 4)).astype(np.float32) * 0.1
    batch = PolicyAgent(policy, obs_mode="sensors", control_dt=2e-3, policy_dt=1e-2)
    singles = [PolicyAgent(policy, obs_mode="sensors", control_dt=2e-3, policy_dt=1e-2) for _ in range(3)]
    start = np.zeros((25, 3), dtype=bool)
    start[0] = True
    start[12, 1] = True  # env 1 starts a new episode at step 12
    for t in range(25):
        a, _ = batch.predict(obs[t], episode_start=start[t])
        for j in range(3):
            if start[t, j]:
                singles[j].reset()
            aj, _ = singles[j].predict(obs[t, j])
            np.testing.assert_allclose(a[j], aj, rtol=1e-6)


def test_control_period_must_divide_the_policy_period() -> None:
    assert decimation(0.01, 0.001) == 10 and decimation(0.01, 0.01) == 1
    with pytest.raises(InvalidOptionError, match=r"expected the policy's period 0.01 s divided by a whole number.*found 0.003 s"):
        decimation(0.01, 0.003)
    with pytest.raises(InvalidOptionError, match="found 0.02 s"):
        decimation(0.01, 0.02)
    with pytest.raises(InvalidOptionError, match="unknown argument"):
        make_ppo(obs_mode="state", control_dt=0.01, params=PlantParams(), gain=3)


# ---------------------------------------------------------------------- shipped models
SHIPPED = [a for a in ("ppo", "sac") if (MODELS_DIR / f"{a}.npz").exists()]


@pytest.mark.parametrize("algo", SHIPPED)
def test_shipped_metadata_is_complete(algo: str) -> None:
    meta = json.loads((MODELS_DIR / f"{algo}.json").read_text())
    for key in ("command", "seed", "timesteps", "wall_time_s", "versions", "evaluation", "obs_mode", "control_dt"):
        assert key in meta, key
    assert meta["obs_mode"] == "state" and meta["control_dt"] == 0.01
    assert meta["command"].startswith("python -m agents.train --algo " + algo)


@pytest.mark.parametrize("algo", SHIPPED)
def test_shipped_numpy_weights_equal_the_sb3_model(algo: str) -> None:
    zip_path = MODELS_DIR / f"{algo}.zip"
    if not zip_path.exists():
        pytest.skip("no .zip shipped")
    model = (PPO if algo == "ppo" else SAC).load(zip_path, device="cpu")
    meta = json.loads((MODELS_DIR / f"{algo}.json").read_text())
    scale = np.asarray(meta["obs_scale"], dtype=np.float32)
    raw = _observations(500, seed=7) * np.float32(0.2)
    expected, _ = model.predict(raw * scale, deterministic=True)
    np.testing.assert_allclose(NumpyPolicy.load(MODELS_DIR / f"{algo}.npz")(raw), expected, rtol=0, atol=1e-5)


@pytest.mark.parametrize("algo", SHIPPED)
@pytest.mark.parametrize(("obs_mode", "control_dt"), [("state", 0.01), ("sensors", 0.001)])
def test_shipped_policy_balances(algo: str, obs_mode: str, control_dt: float) -> None:
    # One 5 s nominal episode, at the training period and decimated on the 1 kHz env.
    agent = make_agent(algo, obs_mode=obs_mode, control_dt=control_dt)
    env = _env(control_dt, obs_mode, seconds=5.0)
    obs, _ = env.reset(seed=123)
    agent.reset()
    terminated = truncated = False
    peak = 0.0
    while not (terminated or truncated):
        action, _ = agent.predict(obs)
        assert action.shape == (1,) and action.dtype == np.float32
        assert -I_MAX <= action[0] <= I_MAX
        obs, _, terminated, truncated, info = env.step(action)
        peak = max(peak, abs(float(info["state"][2])))
    assert not terminated and truncated
    assert peak < 0.2


@pytest.mark.parametrize("algo", SHIPPED)
def test_evaluate_policy_runs_with_the_policy_agent(algo: str) -> None:
    venv = make_vec_env(lambda: _env(0.001, "sensors", seconds=0.5), n_envs=2, seed=0)
    agent = load_agent(MODELS_DIR / algo, obs_mode="sensors", control_dt=0.001)
    rewards, lengths = evaluate_policy(agent, venv, n_eval_episodes=4, return_episode_rewards=True)
    assert lengths == [500] * 4
    # Upright throughout: every step earns between dt and 2·dt.
    assert all(0.5 <= r <= 1.0 for r in rewards)
    venv.close()


@pytest.mark.parametrize("algo", SHIPPED)
def test_shipped_zip_loads_in_plain_sb3_on_its_recorded_env(algo: str) -> None:
    # The .json names the env (id, env_kwargs, wrappers); PPO.load(zip, env=...) checks the
    # spaces, and SB3's own evaluate_policy keeps the pendulum up: 3 episodes of 3 s, each
    # returning between 3 (upright, worst cost) and 6 (perfect), 40 per 20 s as documented.
    meta = json.loads((MODELS_DIR / f"{algo}.json").read_text())
    rec = meta["sb3_env"]
    assert rec["env_id"] == "RotaryPendulumExtensibleRL-v0" and rec["env_kwargs"] == {} and rec["wrappers"] == []
    env = gym.make(rec["env_id"], **rec["env_kwargs"], episode_seconds=3.0)
    model = (PPO if algo == "ppo" else SAC).load(MODELS_DIR / f"{algo}.zip", env=env, device="cpu")
    env.reset(seed=10_000)
    rewards, lengths = evaluate_policy(model, env, n_eval_episodes=3, return_episode_rewards=True)
    assert lengths == [300] * 3
    assert all(5.8 <= r <= 6.0 for r in rewards), rewards
    # The 'equivalent' record builds the same env from the plain id and one wrapper.
    from rip_env.rl import ScaledObservation

    eq = rec["equivalent"]
    ((name, kwargs),) = eq["wrappers"][0].items()
    assert name == "rip_env.rl.ScaledObservation"
    plain = ScaledObservation(gym.make(eq["env_id"], **eq["env_kwargs"]), **kwargs)
    assert plain.observation_space == env.observation_space and plain.action_space == env.action_space
    # The plain default env (1 ms, unscaled) is not what the zip takes.
    with pytest.raises(ValueError, match="Observation spaces do not match"):
        (PPO if algo == "ppo" else SAC).load(MODELS_DIR / f"{algo}.zip", env=gym.make(eq["env_id"]), device="cpu")


def test_make_sac_and_make_ppo_share_the_loader(tmp_path) -> None:
    if not SHIPPED:
        pytest.skip("no shipped model")
    with pytest.raises(InvalidOptionError, match="expected metadata at"):
        make_sac(obs_mode="state", control_dt=0.01, params=PlantParams(), model=tmp_path / "missing")


def test_agent_rejects_bad_observations() -> None:
    agent = PolicyAgent(_probe(0), obs_mode="sensors", control_dt=1e-3, policy_dt=1e-2)
    with pytest.raises(InvalidObservationError, match=r"expected shape \(4,\) or \(n, 4\) for obs_mode='sensors', found shape \(6,\)"):
        agent.predict(np.zeros(6, dtype=np.float32))
    with pytest.raises(InvalidObservationError, match="expected finite values"):
        agent.predict(np.array([np.nan, 0.0, 0.0, 0.0], dtype=np.float32))
    agent.reset()
    with pytest.raises(InvalidObservationError, match="expected finite values"):
        agent.predict(np.array([[np.inf, 0.0, 0.0, 0.0]], dtype=np.float32))
    with pytest.raises(InvalidObservationError, match="expected 2 flags"):
        agent.predict(np.zeros((2, 4), dtype=np.float32), episode_start=np.ones(3, dtype=bool))
