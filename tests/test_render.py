"""Rendering: headless rgb_array frames that show θ1, θ2 and d, human mode on a dummy display,
a clear error without pygame, and the warning when no render_mode was given."""

from __future__ import annotations

import math
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import DependencyNotInstalled

from rip_env import ENV_ID, PlantParams
from rip_env.env import RotaryPendulumExtensibleEnv
from rip_env.render import HEIGHT, WIDTH, PANEL, Renderer, pendulum_geometry


@pytest.fixture(scope="module")
def renderer() -> Renderer:
    return Renderer("rgb_array", 50)


def frame(r: Renderer, th1: float = 0.0, th2: float = 0.0, d: float = 0.0, i: float = 0.0) -> np.ndarray:
    out = r.draw(th1, th2, d, PlantParams(), i)
    assert out is not None
    return out


def test_rgb_array_frame_shape_and_dtype(renderer: Renderer) -> None:
    f = frame(renderer)
    assert f.shape == (HEIGHT, WIDTH, 3)
    assert f.dtype == np.uint8
    # Not a blank canvas: drawing and background colours both present.
    assert len(np.unique(f.reshape(-1, 3), axis=0)) > 10


def test_theta2_moves_only_the_pendulum_panel_and_text(renderer: Renderer) -> None:
    a, b = frame(renderer, th2=0.0), frame(renderer, th2=0.4)
    changed = np.any(a != b, axis=2)
    assert changed[:PANEL, PANEL:].sum() > 500  # swing plane
    assert changed[PANEL:].sum() > 50  # θ2 text


def test_theta1_moves_the_arm_in_the_top_view(renderer: Renderer) -> None:
    a, b = frame(renderer, th1=0.0), frame(renderer, th1=1.0)
    changed = np.any(a != b, axis=2)
    assert changed[:PANEL, :PANEL].sum() > 500
    assert changed[:PANEL, PANEL:].sum() == 0  # the swing plane does not depend on θ1


def test_extension_lengthens_the_drawn_pendulum(renderer: Renderer) -> None:
    a, b = frame(renderer, d=0.0), frame(renderer, d=0.6)
    changed = np.any(a != b, axis=2)
    assert changed[:PANEL, PANEL:].sum() > 300
    # Upright pendulum: the extension colour reaches higher up the swing plane at full stroke.
    ext = np.array([205, 85, 35], dtype=np.uint8)

    def top_of_extension(f: np.ndarray) -> int:
        # The upright pendulum is the panel's centre column (the stroke band is 12 px aside).
        centre = PANEL + PANEL // 2
        column = f[:PANEL, centre - 2 : centre + 3]
        rows = np.nonzero(np.all(column == ext, axis=2).any(axis=1))[0]
        return int(rows.min())

    # Tip at 0.646 m and 1.246 m from the pivot, drawn at 170 px per 1.246 m: 82 px apart.
    assert top_of_extension(a) - top_of_extension(b) == pytest.approx(0.6 * 170 / 1.246, abs=4)


def test_current_changes_the_text_strip(renderer: Renderer) -> None:
    a, b = frame(renderer, i=0.0), frame(renderer, i=-8.0)
    changed = np.any(a != b, axis=2)
    assert changed[PANEL:].sum() > 100
    assert changed[:PANEL].sum() == 0


def test_pendulum_geometry_to_scale() -> None:
    p = PlantParams()
    base_end, inner, tip = pendulum_geometry(p, 0.0)
    assert base_end == pytest.approx(0.36)
    half = 0.5 * math.sqrt(12 * p.extension_inertia / p.extension_mass)
    assert tip == pytest.approx(p.extension_com + half)
    assert pendulum_geometry(p, p.stroke)[2] - tip == pytest.approx(p.stroke)
    assert inner == 0.0


def test_env_rgb_array_follows_the_state() -> None:
    env = RotaryPendulumExtensibleEnv(render_mode="rgb_array", sensors="ideal")
    env.reset(seed=0, options={"state": [0.0, 0.0, 0.0, 0.0], "extension": 0.0})
    f0 = env.render()
    env.reset(seed=0, options={"state": [0.0, 0.0, 0.3, 0.0], "extension": 0.0})
    f1 = env.render()
    env.reset(seed=0, options={"state": [0.0, 0.0, 0.3, 0.0], "extension": 0.5})
    f2 = env.render()
    assert f0 is not None and f1 is not None and f2 is not None
    assert f0.shape == (HEIGHT, WIDTH, 3) and f0.dtype == np.uint8
    assert not np.array_equal(f0, f1) and not np.array_equal(f1, f2)
    env.close()
    env.close()


def test_human_mode_draws_on_a_dummy_display(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = gym.make(ENV_ID, render_mode="human")
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros(1, dtype=np.float32))
    assert env.render() is None
    env.close()


def test_missing_pygame_raises_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    # sys.modules[name] = None makes `import name` raise ImportError.
    monkeypatch.setitem(sys.modules, "pygame", None)
    with pytest.raises(DependencyNotInstalled, match=r"pip install rip-env\[render\]"):
        Renderer("rgb_array")
    env = RotaryPendulumExtensibleEnv(render_mode="rgb_array")
    env.reset(seed=0)
    with pytest.raises(DependencyNotInstalled, match=r"pygame"):
        env.render()


def test_render_without_render_mode_warns_and_returns_none() -> None:
    env = RotaryPendulumExtensibleEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_render_before_reset_raises() -> None:
    env = RotaryPendulumExtensibleEnv(render_mode="rgb_array")
    with pytest.raises(gym.error.ResetNeeded):
        env.render()


def test_bad_render_mode_for_the_renderer() -> None:
    from rip_env import InvalidOptionError

    with pytest.raises(InvalidOptionError, match=r"expected 'rgb_array' or 'human', found 'ansi'"):
        Renderer("ansi")


def test_no_warning_from_a_normal_rgb_array_episode() -> None:
    env = RotaryPendulumExtensibleEnv(render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.reset(seed=0)
        for _ in range(5):
            env.step(np.zeros(1, dtype=np.float32))
            env.render()
    env.close()


# ------------------------------------------------------------- frame rate, video, vector env
class _Clip:
    """Stands in for moviepy's ImageSequenceClip: records what RecordVideo hands it."""

    calls: list[tuple[int, float]] = []

    def __init__(self, frames: list[np.ndarray], fps: float) -> None:
        _Clip.calls.append((len(frames), fps))

    def write_videofile(self, path: str, logger: object = None) -> None:
        pass


def _fake_moviepy(monkeypatch: pytest.MonkeyPatch) -> None:
    import types

    for name in ("moviepy", "moviepy.video", "moviepy.video.io"):
        monkeypatch.setitem(sys.modules, name, types.ModuleType(name))
    clip = types.ModuleType("moviepy.video.io.ImageSequenceClip")
    clip.ImageSequenceClip = _Clip  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "moviepy.video.io.ImageSequenceClip", clip)
    _Clip.calls = []


@pytest.mark.parametrize("dt", [1e-3, 0.01])
def test_record_video_gets_render_fps_frames_per_simulated_second(
    monkeypatch: pytest.MonkeyPatch, tmp_path: object, dt: float
) -> None:
    # N simulated seconds give N·render_fps frames (+ the reset frame), whatever control_dt:
    # a real-time video whose memory grows with seconds, not steps.
    _fake_moviepy(monkeypatch)
    seconds = 2.0
    env = gym.make(ENV_ID, render_mode="rgb_array_list", control_dt=dt, episode_seconds=seconds,
                   task="hanging", sensors="ideal")
    env = gym.wrappers.RecordVideo(env, str(tmp_path), episode_trigger=lambda _: True)
    env.reset(seed=0)
    truncated = False
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # RecordVideo notes the steps without a new frame
        while not truncated:
            _, _, terminated, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
            assert not terminated
        env.close()
    assert _Clip.calls == [(int(seconds * 50) + 1, 50)]


def test_human_mode_draws_at_render_fps_of_simulated_time(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    drawn: list[float] = []
    original = Renderer.draw

    def counting(self: Renderer, *args: object, **kwargs: object) -> object:
        drawn.append(float(kwargs["time"]))  # type: ignore[arg-type]
        monkeypatch.setattr(self, "_show", lambda: None)  # no pacing in a test
        return original(self, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(Renderer, "draw", counting)
    env = gym.make(ENV_ID, render_mode="human", task="hanging")
    env.reset(seed=0)
    for _ in range(100):  # 0.1 s at 1 ms: the reset frame and one every 20 ms
        env.step(np.zeros(1, dtype=np.float32))
    env.close()
    assert drawn == pytest.approx([0.0, 0.02, 0.04, 0.06, 0.08, 0.1])


def test_frame_shows_simulated_time_and_extension_target(renderer: Renderer) -> None:
    p = PlantParams()
    a = renderer.draw(0.0, 0.0, 0.1, p, 0.0, time=1.0, extension_target=0.3)
    b = renderer.draw(0.0, 0.0, 0.1, p, 0.0, time=2.5, extension_target=0.3)
    c = renderer.draw(0.0, 0.0, 0.1, p, 0.0, time=1.0, extension_target=0.5)
    none = renderer.draw(0.0, 0.0, 0.1, p, 0.0)
    assert a is not None and b is not None and c is not None and none is not None
    time_changed = np.any(a != b, axis=2)
    assert time_changed[PANEL:].sum() > 50 and time_changed[:PANEL].sum() == 0
    target_changed = np.any(a != c, axis=2)
    assert target_changed[PANEL:].sum() > 20 and target_changed[:PANEL].sum() == 0
    assert np.any(a != none)


def test_env_frame_carries_its_time() -> None:
    env = RotaryPendulumExtensibleEnv(render_mode="rgb_array", task="hanging", sensors="ideal")
    env.reset(seed=0)
    f0 = env.render()
    for _ in range(500):
        env.step(np.zeros(1, dtype=np.float32))
    f1 = env.render()
    assert f0 is not None and f1 is not None
    # the time label (the strip's third line, rows from PANEL + 70) moved from 0.00 to 0.50 s
    changed = np.any(f0 != f1, axis=2)
    assert changed[PANEL + 56 :, :PANEL].sum() > 50


def test_vector_env_renders_one_rgb_array_per_env() -> None:
    vec = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point",
                       render_mode="rgb_array", extension=[0.0, 0.3, 0.6])
    vec.reset(seed=0)
    vec.step(np.zeros((3, 1), dtype=np.float32))
    frames = vec.render()
    assert isinstance(frames, list) and len(frames) == 3
    assert all(f.shape == (HEIGHT, WIDTH, 3) and f.dtype == np.uint8 for f in frames)
    assert not np.array_equal(frames[0], frames[2])
    # env k's frame is the single env's drawing of env k's state
    single = RotaryPendulumExtensibleEnv(render_mode="rgb_array", extension=0.6)
    single.reset(seed=2)
    single.step(np.zeros(1, dtype=np.float32))
    r = Renderer("rgb_array")
    s = single.backend.truth()
    assert s is not None
    expected = r.draw(float(s.state[0]), float(s.state[2]), s.extension, single.episode_params, 0.0,
                      time=single.control_dt)
    np.testing.assert_array_equal(frames[2], expected)
    vec.close()
