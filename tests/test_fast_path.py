"""The compiled fast path equals the reference paths, bit for bit.

References: (1) the whole package run as Python with ``NUMBA_DISABLE_JIT=1`` in a subprocess,
(2) the task formulas of the env's manual written out here in plain Python, (3) the separate
plant and sensor kernels that ``rip_env.core.sim_step`` fuses, and (4) the kernels' ``py_func``.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from rip_env.bitgen import generator_pointers
from rip_env.core import first_nonfinite, sigma_at, sim_step
from rip_env.dynamics import advance
from rip_env.params import PlantParams, SensorParams, kernel_coefficients, sigma
from rip_env.sensors import measure, normal_quantile, sensor_coefficients
from rip_env.task import evaluate, reward, task_config, terminated, write_observation

# Runs a single env and a vector env with realistic sensors, a moving extension and a
# one-sample delay in one env, and saves everything they return.
_ROLLOUT = textwrap.dedent(
    """
    import sys
    import numpy as np
    import gymnasium as gym
    import rip_env

    ext = {"profile": "ramp", "start": 0.0, "end": 0.5, "t0": 0.01, "duration": 0.15}
    env = gym.make("RotaryPendulumExtensible-v0", extension=ext, max_episode_steps=150)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-3, 3, size=(300, 1)).astype(np.float32)
    obs, info = env.reset(seed=4)
    rows = [np.concatenate([obs, [0.0, 0.0, 0.0], info["sigma"], info["state"]])]
    for a in acts:
        o, r, te, tr, info = env.step(a)
        rows.append(np.concatenate([o, [r, te, tr], info["sigma"], info["state"]]))
        if te or tr:
            o, info = env.reset()
            rows.append(np.concatenate([o, [0.0, 0.0, 0.0], info["sigma"], info["state"]]))
    vec = gym.make_vec("RotaryPendulumExtensible-v0", num_envs=3,
                       vectorization_mode="vector_entry_point", max_episode_steps=60,
                       extension=[0.1, ext, {"profile": "sinusoid", "mean": 0.3,
                                             "amplitude": 0.1, "period": 0.05}])
    vobs, _ = vec.reset(seed=8, options={"sensors": [{}, {"delay_samples": 1}, {}]})
    vrows = [vobs]
    for t in range(150):
        o, r, te, tr, info = vec.step(rng.uniform(-4, 4, size=(3, 1)))
        vrows.append(np.column_stack([o, r, te, tr, info["sigma"], info["state"]]))
    # The swing-up task: hanging starts drawn in the batch kernel's autoresets.
    sw = gym.make_vec("RotaryPendulumExtensible-v0", num_envs=2, task="swingup",
                      vectorization_mode="vector_entry_point", max_episode_steps=40)
    sobs, _ = sw.reset(seed=2)
    for t in range(100):
        o, r, te, tr, info = sw.step(rng.uniform(-4, 4, size=(2, 1)))
        vrows.append(np.column_stack([o, r, te, tr, info["state"]]))
    np.savez(sys.argv[1], single=np.array(rows), vector=np.concatenate(
        [v.reshape(-1) for v in vrows]))
    """
)


def _rollout(path: Path, disable_jit: bool) -> dict[str, np.ndarray]:
    env = dict(os.environ)
    env["NUMBA_DISABLE_JIT"] = "1" if disable_jit else "0"
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    subprocess.run(
        [sys.executable, "-c", _ROLLOUT, str(path)], check=True, env=env, timeout=300
    )
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def test_compiled_rollout_equals_pure_python_rollout(tmp_path: Path) -> None:
    jit = _rollout(tmp_path / "jit.npz", disable_jit=False)
    ref = _rollout(tmp_path / "nojit.npz", disable_jit=True)
    assert jit["single"].shape[0] > 300  # includes at least one reset after termination
    np.testing.assert_array_equal(jit["single"], ref["single"])
    np.testing.assert_array_equal(jit["vector"], ref["vector"])


def _task_reference(
    cfg_args: tuple, prev: tuple[float, float], m: tuple[float, float, float, float], u: float
) -> tuple[np.ndarray, float, bool]:
    """The observation, reward and termination of the env's manual, in plain Python."""
    dt, (w1, w2, wi), limit, travel, task, state_obs = cfg_args

    def wrap(a: float) -> float:
        return (a + math.pi) % (2.0 * math.pi) - math.pi

    th1, th2, i, d = m
    r1 = (th1 - prev[0]) / dt
    r2 = wrap(th2 - prev[1]) / dt
    obs = np.array([th1, r1, th2, r2, d, i] if state_obs else [th1, th2, i, d], dtype=np.float32)
    dev = wrap(th2 - math.pi) if task == "hanging" else th2
    cost = w1 * th1 * th1 + w2 * dev * dev + wi * u * u
    rew = dt * (2.0 - min(cost, 1.0))
    term = abs(th1) > travel or (task == "balance" and abs(th2) > limit)
    return obs, rew, term


@pytest.mark.parametrize("task", ["balance", "hanging", "swingup"])
@pytest.mark.parametrize("state_obs", [True, False])
def test_task_kernels_equal_the_manual(task: str, state_obs: bool) -> None:
    rng = np.random.default_rng(10)
    cfg_args = (2e-3, (0.01, 1.0, 0.01), 0.5, math.pi, task, state_obs)
    cfg = task_config(*cfg_args)
    obs = np.zeros(6 if state_obs else 4, dtype=np.float32)
    n_term = 0
    for _ in range(500):
        prev = tuple(rng.uniform(-3.5, 3.5, size=2))
        m = (rng.uniform(-3.5, 3.5), rng.uniform(-math.pi, math.pi), rng.normal(0, 5),
             rng.uniform(0, 0.6))
        u = float(rng.uniform(-10, 10))
        want_obs, want_rew, want_term = _task_reference(cfg_args, prev, m, u)
        rew, term = evaluate(cfg, prev[0], prev[1], *m, u, obs)
        np.testing.assert_array_equal(obs, want_obs)
        assert rew == want_rew and term == want_term
        assert evaluate.py_func(cfg, prev[0], prev[1], *m, u, obs) == (rew, term)
        assert reward.py_func(cfg, m[0], m[1], u) == rew
        assert terminated.py_func(cfg, m[0], m[1]) == term
        n_term += term
    assert 0 < n_term < 500
    out = np.zeros_like(obs)
    write_observation.py_func(cfg, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, out)
    np.testing.assert_array_equal(out, [1, 2, 3, 4, 6, 5] if state_obs else [1, 3, 5, 6])


@pytest.mark.parametrize("delay", [False, True])
def test_sim_step_equals_plant_then_sensors(delay: bool) -> None:
    # What SimBackend.step did before the fusion: advance, keep the old sample, measure.
    c = kernel_coefficients(PlantParams(current_time_constant=2e-3))
    sc = sensor_coefficients(SensorParams())
    noise = np.random.default_rng(11).random(200)  # uniforms: the noise is Φ⁻¹(u)
    # sim_step draws its uniform from a generator (rip_env.bitgen): two twins of the above.
    g2, g3 = np.random.default_rng(11), np.random.default_rng(11)
    p2, p3 = generator_pointers(g2), generator_pointers(g3)
    x1, e1, o1, h1 = np.array([0.1, 0.0, 0.05, 0.2]), np.zeros(3), np.zeros(4), np.zeros(4)
    x2, e2, o2, h2 = x1.copy(), e1.copy(), o1.copy(), h1.copy()
    x3, e3, o3, h3 = x1.copy(), e1.copy(), o1.copy(), h1.copy()
    i1 = i2 = i3 = 0.0
    for k in range(200):
        u, target = 3.0 * math.sin(0.05 * k), 0.3
        i1 = advance(c, x1, e1, i1, u, target, 5e-4, 2)
        if delay:
            h1[:] = o1
        measure(sc, x1, i1, e1[0], normal_quantile(noise[k]), o1)
        want = (i1, *(h1 if delay else o1))
        got = sim_step(c, sc, x2, e2, i2, u, target, 5e-4, 2, *p2, o2, h2, delay)
        ref = sim_step.py_func(c, sc, x3, e3, i3, u, target, 5e-4, 2, *p3, o3, h3, delay)
        i2, i3 = got[0], ref[0]
        assert got == want == ref
    np.testing.assert_array_equal(x1, x2)
    np.testing.assert_array_equal(e1, e2)


def test_sigma_at_equals_params_sigma() -> None:
    p = PlantParams()
    c = kernel_coefficients(p)
    out = np.zeros(6)
    for d in np.linspace(0.0, p.stroke, 13):
        sigma_at(c, d, out)
        np.testing.assert_allclose(out, sigma(p, d), rtol=1e-14, atol=0)


def test_first_nonfinite() -> None:
    a = np.zeros((5, 1))
    assert first_nonfinite(a) == -1
    a[3, 0] = -np.inf
    assert first_nonfinite(a) == 3 == first_nonfinite.py_func(a)


def test_cached_entry_points_are_keyed_by_the_sources_they_compile_in(tmp_path: Path) -> None:
    # numba's cache watches only a kernel's own file; the entry points carry a stamp of the
    # other modules in their closure, which numba hashes into the cache key.
    from rip_env import bitgen, core, dynamics, extension, params, sensors, simd, task, vecmath
    from rip_env.jitcache import source_stamp

    stamp = source_stamp(bitgen, dynamics, extension, params, sensors, simd, task, vecmath)
    for kernel in (core.sim_step, core.batch_step, core.batch_step_parallel):
        assert [cell.cell_contents for cell in kernel.py_func.__closure__] == [stamp]
    for kernel in (task.evaluate, task.write_observation, sensors.measure):
        assert [cell.cell_contents for cell in kernel.py_func.__closure__] == [source_stamp(vecmath)]
    for kernel in (dynamics.accelerations, dynamics.energy, dynamics.rk4_step,
                   dynamics.drive_acceleration, dynamics.advance):
        assert [cell.cell_contents for cell in kernel.py_func.__closure__] == [
            source_stamp(params, vecmath)
        ]

    mod = tmp_path / "m.py"
    mod.write_text("x = 1\n")
    import importlib.util

    spec = importlib.util.spec_from_file_location("m", mod)
    assert spec is not None and spec.loader is not None
    m = importlib.util.module_from_spec(spec)
    before = source_stamp(m) if hasattr(m, "__file__") else None
    mod.write_text("x = 2\n")
    assert before is not None and source_stamp(m) != before


def test_advance_columns_equals_advance_per_plant() -> None:
    # The vector env's plant update (one plant per column, compiled as in the batch step:
    # noalias, so that it vectorizes) against the single env's advance, plant by plant: random
    # states and plants (τ_i = 0 and > 0), commands beyond saturation, targets past both ends
    # of the stroke (the drive clamps), two substeps, on a range lo:hi that leaves the other
    # columns untouched.
    import numba

    from rip_env.dynamics import advance_columns, current_decay
    from rip_env.simd import NoAliasCompiler

    @numba.njit(error_model="numpy", pipeline_class=NoAliasCompiler)
    def columns(c, x, ext, current, u, target, decay, h, n_sub, lo, hi):  # type: ignore[no-untyped-def]
        advance_columns(c, x, ext, current, u, target, decay, h, n_sub, lo, hi)

    rng = np.random.default_rng(5)
    n, lo, hi, h = 23, 2, 21, 5e-4
    plants = [PlantParams(current_time_constant=t, extension_mass=rng.uniform(0.1, 0.3))
              for t in rng.choice([0.0, 2e-3], size=n)]
    c = np.stack([kernel_coefficients(p) for p in plants], axis=1)
    decay = np.array([current_decay(p.current_time_constant, h) for p in plants]).T.copy()
    x = rng.uniform(-1.0, 1.0, size=(4, n))
    ext = np.vstack([rng.uniform(0.0, 0.6, n), rng.uniform(-0.5, 0.5, n), np.zeros(n)])
    current = rng.uniform(-2.0, 2.0, n)
    x_ref, ext_ref, cur_ref = x.copy(), ext.copy(), current.copy()
    for _ in range(40):
        u = rng.uniform(-15.0, 15.0, hi - lo)
        target = rng.uniform(-0.2, 0.8, hi - lo)
        columns(c, x, ext, current, u, target, decay, h, 2, lo, hi)
        for k in range(lo, hi):
            xk, ek = x_ref[:, k].copy(), ext_ref[:, k].copy()
            cur_ref[k] = advance(c[:, k].copy(), xk, ek, cur_ref[k], u[k - lo], target[k - lo], h, 2)
            x_ref[:, k], ext_ref[:, k] = xk, ek
    np.testing.assert_array_equal(x, x_ref)
    np.testing.assert_array_equal(ext, ext_ref)
    np.testing.assert_array_equal(current, cur_ref)
    assert not np.array_equal(x[:, lo:hi], x[:, lo:hi] * 0)
