"""The vector env against its references: N single envs, and Gymnasium's own SyncVectorEnv.

The single env is the reference: env k of a vector env seeded s must be, step for step, a
single env reset with seed s + k and autoreset by hand as ``AutoresetMode.NEXT_STEP`` says.
Everything is compared bitwise except ``sigma``, which the vector env takes from the kernels'
σ(d) polynomials (a few ulp from ``rip_env.params.sigma``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import rip_env  # noqa: F401  (registers the env)
from rip_env.errors import InvalidActionError, InvalidOptionError
from rip_env.vector import RotaryPendulumExtensibleVectorEnv

ENV_ID = "RotaryPendulumExtensible-v0"

# Four different scenarios, one per env: constant, ramp, sinusoid and random steps.
EXTENSIONS: list[Any] = [
    0.05,
    {"profile": "ramp", "start": 0.0, "end": 0.4, "t0": 0.02, "duration": 0.1},
    {"profile": "sinusoid", "mean": 0.3, "amplitude": 0.2, "period": 0.08},
    {"profile": "random_steps", "low": 0.0, "high": 0.5, "interval": 0.03, "count": 6},
]
N = len(EXTENSIONS)


def _make_vec(**kwargs: Any) -> RotaryPendulumExtensibleVectorEnv:
    env = gym.make_vec(ENV_ID, num_envs=kwargs.pop("num_envs", N),
                       vectorization_mode="vector_entry_point", **kwargs)
    assert isinstance(env, RotaryPendulumExtensibleVectorEnv)
    return env


def _assert_info_equal(vec_info: dict[str, Any], k: int, info: dict[str, Any]) -> None:
    assert set(info) | {"_" + key for key in info} == set(vec_info)
    for key, value in info.items():
        assert vec_info["_" + key][k]
        if key == "sigma":
            np.testing.assert_allclose(vec_info[key][k], value, rtol=1e-12, atol=0)
        else:
            np.testing.assert_array_equal(vec_info[key][k], value, err_msg=key)


def _run_against_singles(
    vec: RotaryPendulumExtensibleVectorEnv,
    singles: list[gym.Env],
    seed: int,
    options: dict[str, Any] | None,
    single_options: list[dict[str, Any] | None],
    actions: np.ndarray,
) -> tuple[int, int]:
    """Step both for len(actions) steps; return (terminations, truncations) seen."""
    obs, info = vec.reset(seed=seed, options=options)
    for k, env in enumerate(singles):
        o, i = env.reset(seed=seed + k, options=single_options[k])
        np.testing.assert_array_equal(obs[k], o)
        _assert_info_equal(info, k, i)
    done = [False] * len(singles)
    n_term = n_trunc = 0
    for t, a in enumerate(actions):
        obs, rew, term, trunc, info = vec.step(a)
        assert obs.dtype == np.float32 and rew.dtype == np.float64
        for k, env in enumerate(singles):
            if done[k]:
                o, i = env.reset()
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, i = env.step(a[k])
            done[k] = te or tr
            np.testing.assert_array_equal(obs[k], o, err_msg=f"step {t}, env {k}")
            assert (rew[k], term[k], trunc[k]) == (r, te, tr), f"step {t}, env {k}"
            _assert_info_equal(info, k, i)
        n_term += int(term.sum())
        n_trunc += int(trunc.sum())
    return n_term, n_trunc


def test_make_vec_builds_the_vector_env() -> None:
    vec = _make_vec()
    assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert vec.max_episode_steps == rip_env.MAX_EPISODE_STEPS
    single = gym.make(ENV_ID)
    assert vec.single_observation_space == single.observation_space
    assert vec.single_action_space == single.action_space
    assert vec.observation_space.shape == (N, 6)
    assert vec.action_space.shape == (N, 1)
    obs, _ = vec.reset(seed=0)
    assert vec.observation_space.contains(obs)
    obs, rew, term, trunc, _ = vec.step(vec.action_space.sample())
    assert vec.observation_space.contains(obs)
    assert rew.shape == term.shape == trunc.shape == (N,)


@pytest.mark.parametrize("task", ["balance", "swingup"])
def test_vector_env_equals_single_envs_with_autoreset(task: str) -> None:
    # A held current topples envs 0 and 2 (balance) or turns their arm past its travel
    # (swingup), both terminations; small random currents leave envs 1 and 3 going until the
    # short horizon truncates them, so both autoreset paths run (swingup: the hanging start
    # with its four draws, in the batch kernel).
    steps, horizon = (900, 250) if task == "balance" else (1200, 400)
    vec = _make_vec(extension=EXTENSIONS, episode_seconds=horizon * 1e-3, task=task)
    singles = [gym.make(ENV_ID, extension=e, episode_seconds=horizon * 1e-3, task=task)
               for e in EXTENSIONS]
    actions = np.random.default_rng(1).uniform(-0.2, 0.2, size=(steps, N, 1)).astype(np.float32)
    scale = 1.0 if task == "balance" else 2.0
    actions[:, 0] += 4.0 * scale
    actions[:, 2] -= 3.0 * scale
    n_term, n_trunc = _run_against_singles(vec, singles, 7, None, [None] * N, actions)
    assert n_term >= 3 and n_trunc >= 3


def test_per_env_reset_options_match_single_envs() -> None:
    # Per-env profiles and sensor overrides (one env with a one-sample delay) given at reset,
    # an (N, 4) initial state and a shared randomization drawn from each env's own generator.
    states = np.array([[0.0, 0.0, 0.1 * k, 0.0] for k in range(N)])
    sensors = [{}, {"delay_samples": 1}, {"current_noise_std": 0.1}, {}]
    plants = [{}, {"extension_mass": 0.25}, {"current_time_constant": 1e-3}, {"arm_travel": 3.0}]
    options = {
        "extension": EXTENSIONS,
        "sensors": sensors,
        "params": plants,
        "state": states,
        "randomize": {"arm_coulomb": (0.0, 0.1)},
    }
    single_options = [
        {"extension": EXTENSIONS[k], "sensors": sensors[k], "params": plants[k],
         "state": states[k], "randomize": {"arm_coulomb": (0.0, 0.1)}}
        for k in range(N)
    ]
    vec = _make_vec(episode_seconds=0.08)
    singles = [gym.make(ENV_ID, episode_seconds=0.08) for _ in range(N)]
    actions = np.random.default_rng(2).uniform(-1, 1, size=(200, N, 1))
    _run_against_singles(vec, singles, 11, options, single_options, actions)


def test_sensors_mode_and_hanging_task_over_many_steps() -> None:
    # Each env draws its noise from its own generator at every step, over many steps; the
    # hanging task keeps going without terminating.
    steps = 400
    kwargs: dict[str, Any] = {"task": "hanging", "obs_mode": "sensors"}
    vec = _make_vec(num_envs=2, max_episode_steps=None, **kwargs)
    singles = [gym.make(ENV_ID, max_episode_steps=None, **kwargs) for _ in range(2)]
    actions = np.random.default_rng(3).uniform(-0.05, 0.05, size=(steps, 2, 1))
    n_term, n_trunc = _run_against_singles(vec, singles, 5, None, [None, None], actions)
    assert n_term == n_trunc == 0


@pytest.mark.parametrize("task", ["hanging", "swingup"])
def test_batched_autoreset_matches_single_envs_hanging_and_delayed(task: str) -> None:
    # Autoresets of the hanging task (a fixed initial state, no draw) and of the swing-up task
    # (hanging plus four draws) with one-sample-delayed sensors given to the constructor,
    # reset inside the batch kernel; the random_steps profile, which draws at every reset,
    # keeps its single-env reset.
    from rip_env.params import SensorParams

    kwargs: dict[str, Any] = {"task": task, "sensors": SensorParams(delay_samples=1)}
    vec = _make_vec(extension=EXTENSIONS, episode_seconds=0.03, **kwargs)
    assert vec._fast_reset.tolist() == [True, True, True, False]
    singles = [gym.make(ENV_ID, extension=e, episode_seconds=0.03, **kwargs) for e in EXTENSIONS]
    actions = np.random.default_rng(4).uniform(-0.5, 0.5, size=(100, N, 1))
    n_term, n_trunc = _run_against_singles(vec, singles, 3, None, [None] * N, actions)
    assert n_trunc >= 3 * N


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"control_dt": 2e-3, "physics_dt": 5e-4, "obs_mode": "sensors", "theta2_limit": 0.3},
     {"task": "swingup", "obs_mode": "sensors"}],
)
def test_vector_env_equals_gymnasium_sync_vector_env(kwargs: dict[str, Any]) -> None:
    # Gymnasium's SyncVectorEnv over single envs is an independent implementation of the
    # seeding (s + k), the NEXT_STEP autoreset and the info batching.
    horizon, steps = 60, 250
    vec = _make_vec(episode_seconds=horizon * 1e-3, **kwargs)
    sync = gym.make_vec(ENV_ID, num_envs=N, vectorization_mode="sync", episode_seconds=horizon * 1e-3,
                        **kwargs)
    assert sync.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    o1, i1 = vec.reset(seed=3)
    o2, i2 = sync.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(4)
    for _ in range(steps):
        a = rng.uniform(-5, 5, size=(N, 1)).astype(np.float32)
        r1, r2 = vec.step(a), sync.step(a)
        for x1, x2 in zip(r1[:4], r2[:4]):
            np.testing.assert_array_equal(x1, x2)
        assert set(r1[4]) == set(r2[4])
        for key in r2[4]:
            if key == "sigma":
                np.testing.assert_allclose(r1[4][key], r2[4][key], rtol=1e-12, atol=0)
            else:
                np.testing.assert_array_equal(r1[4][key], r2[4][key], err_msg=key)


def _assert_same_steps(vec_1: Any, vec_2: Any, seed: int, actions_seed: int, steps: int = 150) -> None:
    """Reset both with ``seed`` and step them with the same random currents, every output equal."""
    o1, _ = vec_1.reset(seed=seed)
    o2, _ = vec_2.reset(seed=seed)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(actions_seed)
    for _ in range(steps):
        a = rng.uniform(-4, 4, size=(vec_1.num_envs, 1))
        r1, r2 = vec_1.step(a), vec_2.step(a)
        for x1, x2 in zip(r1[:4], r2[:4]):
            np.testing.assert_array_equal(x1, x2)
        for key in r1[4]:
            np.testing.assert_array_equal(r1[4][key], r2[4][key])


def test_parallel_kernel_gives_the_same_results() -> None:
    vec_s = _make_vec(num_envs=8, episode_seconds=0.05, parallel=False)
    vec_p = _make_vec(num_envs=8, episode_seconds=0.05, parallel=True)
    _assert_same_steps(vec_s, vec_p, seed=9, actions_seed=5)


def test_auto_threads_switching_every_step_gives_the_same_results() -> None:
    # parallel="auto" may change kernels at any step (rip_env.faster_of): here it alternates
    # at every step, through autoresets, against one thread.
    from rip_env.core import batch_step, batch_step_parallel
    from rip_env.faster_of import FasterOf

    vec_s = _make_vec(num_envs=8, episode_seconds=0.05, parallel=False)
    vec_a = _make_vec(num_envs=8, episode_seconds=0.05, parallel=False)
    vec_a._kernels = (batch_step, batch_step_parallel)
    vec_a._faster_of_options = {"probe": 1, "every": 0}
    _assert_same_steps(vec_s, vec_a, seed=4, actions_seed=6)
    assert isinstance(vec_a._call, FasterOf)
    assert vec_a._call.probes == 75  # each kernel ran 75 of the 150 steps


def test_auto_threads_only_from_auto_min_envs(monkeypatch: pytest.MonkeyPatch) -> None:
    import rip_env.vector as vector
    from rip_env.core import batch_step, batch_step_parallel
    from rip_env.faster_of import FasterOf

    small = _make_vec(num_envs=8)
    assert small.parallel == "auto" and small._kernels == (batch_step,)
    assert not small.threads_in_use
    assert _make_vec(num_envs=8, parallel=True).threads_in_use
    monkeypatch.setattr(vector, "AUTO_MIN_ENVS", 8)
    monkeypatch.setattr(vector, "_threads_available", lambda: True)
    auto = _make_vec(num_envs=8)
    assert auto._kernels == (batch_step, batch_step_parallel)
    auto.reset(seed=0)
    auto.step(np.zeros((8, 1)))
    assert isinstance(auto._call, FasterOf)
    assert not auto.threads_in_use  # one thread until a probe finds the threads faster
    monkeypatch.setattr(vector, "_threads_available", lambda: False)
    assert _make_vec(num_envs=8)._kernels == (batch_step,)


@pytest.mark.parametrize("auto", [False, True])
@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_a_copy_draws_from_its_own_generators(
    how: str, auto: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The kernel draws through addresses of the envs' generators (rip_env.bitgen): a copy must
    # take its own, or it would advance (or, once the original is gone, read freed) state.
    # With parallel="auto" (``auto``) its compiled code and timing state stay behind too: the
    # copy compiles (loads) its own.
    import copy
    import pickle

    import rip_env.vector as vector

    if auto:
        monkeypatch.setattr(vector, "AUTO_MIN_ENVS", 4)
        monkeypatch.setattr(vector, "_threads_available", lambda: True)
    vec = _make_vec(num_envs=4, episode_seconds=0.04)
    vec.reset(seed=3)
    rng = np.random.default_rng(1)
    for _ in range(30):
        vec.step(rng.uniform(-4, 4, size=(4, 1)))
    twin = copy.deepcopy(vec) if how == "deepcopy" else pickle.loads(pickle.dumps(vec))
    assert twin._call is None and vec._call is not None
    assert len(twin._kernels) == (2 if auto else 1)
    actions = rng.uniform(-4, 4, size=(600, 4, 1))  # autoresets and noise refills included
    first = [vec.step(a)[0] for a in actions]
    del vec
    second = [twin.step(a)[0] for a in actions]
    np.testing.assert_array_equal(np.array(first), np.array(second))


def test_returned_arrays_are_not_reused() -> None:
    vec = _make_vec()
    obs0, info0 = vec.reset(seed=0)
    a = np.zeros((N, 1), dtype=np.float32)
    obs1, rew1, _, _, info1 = vec.step(a)
    saved = obs1.copy(), rew1.copy(), info1["state"].copy()
    vec.step(a + 1.0)
    np.testing.assert_array_equal(obs1, saved[0])
    np.testing.assert_array_equal(rew1, saved[1])
    np.testing.assert_array_equal(info1["state"], saved[2])
    assert not np.shares_memory(obs0, obs1)


@pytest.mark.parametrize(
    ("actions", "match"),
    [
        (np.zeros(N), r"expected shape \(4, 1\), found shape \(4,\)"),
        (np.zeros((N, 2)), r"expected shape \(4, 1\), found shape \(4, 2\)"),
        (np.array([[0.0], [np.nan], [0.0], [0.0]]), r"actions\[1\]: expected a finite current"),
        (np.array([[0.0], [0.0], [np.inf], [0.0]], dtype=np.float32), r"actions\[2\]: expected a finite"),
        (np.array([["a"]] * N), r"expected a real numeric array"),
        ([[0.0], [0.0], [0.0], [None]], r"expected a real numeric array"),
    ],
)
def test_bad_actions_raise_and_change_nothing(actions: Any, match: str) -> None:
    vec = _make_vec()
    ref = _make_vec()
    vec.reset(seed=1)
    ref.reset(seed=1)
    with pytest.raises(InvalidActionError, match=match):
        vec.step(actions)
    a = np.full((N, 1), 0.3)
    np.testing.assert_array_equal(vec.step(a)[0], ref.step(a)[0])


def test_integer_actions_are_currents() -> None:
    vec, ref = _make_vec(), _make_vec()
    vec.reset(seed=2)
    ref.reset(seed=2)
    np.testing.assert_array_equal(
        vec.step(np.ones((N, 1), dtype=np.int64))[0], ref.step(np.ones((N, 1)))[0]
    )


def test_step_before_reset_raises() -> None:
    with pytest.raises(gym.error.ResetNeeded):
        _make_vec().step(np.zeros((N, 1)))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"num_envs": 0}, r"num_envs: expected an integer >= 1, found 0"),
        ({"extension": [0.0, 0.1]}, r"extension: expected one value for all envs or a list of 4, found a list of 2"),
        ({"max_episode_steps": 0}, r"max_episode_steps: expected None or an integer >= 1, found 0"),
        ({"render_mode": "human"}, r"render_mode: expected None or .rgb_array., found .human."),
        ({"parallel": 1}, r"parallel: expected True, False or 'auto', found 1"),
        ({"parallel": "fast"}, r"parallel: expected True, False or 'auto', found 'fast'"),
        ({"task": "swing"}, r"task: expected one of"),
    ],
)
def test_bad_constructor_arguments(kwargs: dict[str, Any], match: str) -> None:
    kwargs = {"num_envs": N, **kwargs}
    with pytest.raises(InvalidOptionError, match=match):
        RotaryPendulumExtensibleVectorEnv(**kwargs)


@pytest.mark.parametrize(
    ("seed", "options", "match"),
    [
        ([1, 2], None, r"seed: expected None, an int or a list of 4 seeds"),
        (0, {"extension": [0.1] * 3}, r"options\['extension'\]: expected one value for all envs or a list of 4"),
        (0, {"state": np.zeros((3, 4))}, r"options\['state'\]: expected shape \(4,\) or \(4, 4\), found \(3, 4\)"),
        (0, {"bogus": 1}, r"unknown reset option"),
        (0, [1], r"options: expected a mapping"),
    ],
)
def test_bad_reset_arguments(seed: Any, options: Any, match: str) -> None:
    with pytest.raises(InvalidOptionError, match=match):
        _make_vec().reset(seed=seed, options=options)
