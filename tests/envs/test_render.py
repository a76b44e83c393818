"""Rendering: real, non-empty pictures of the expected size."""

import gymnasium as gym
import matplotlib
import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

import posture_gym  # noqa: F401
from posture_gym.envs.render import StickFigure, save_gif, snapshot_strip
from posture_gym.model import FourLinkModel


def test_rgb_array_frames_show_the_robot_and_move_with_it():
    env = gym.make("FourLinkImpulse-v0", render_mode="rgb_array", render_size=(120, 100))
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (100, 120, 3) and first.dtype == np.uint8
    dark = (first < 100).all(axis=-1).mean()
    assert 0.005 < dark < 0.5  # links drawn, but not a black image
    for _ in range(25):
        env.step(np.zeros(4, np.float32))
    assert np.abs(env.render().astype(int) - first).sum() > 0


def test_push_arrow_is_drawn_only_while_pushed():
    fig = StickFigure(FourLinkModel(), 100, 100)
    q = FourLinkModel().upright_q
    orange = lambda img: ((img[..., 0] > 200) & (img[..., 1] > 100) & (img[..., 2] < 80)).sum()  # noqa: E731
    assert orange(fig.rgb(q, push_force=20.0)) > orange(fig.rgb(q, push_force=0.0)) + 5


def test_human_mode_draws_without_a_display():
    assert matplotlib.get_backend().lower() == "agg"
    env = gym.make("FourLinkImpulse-v0", render_mode="human", render_size=(64, 64))
    env.reset(seed=0)  # renders
    env.step(np.zeros(4, np.float32))
    assert env.render() is None
    env.close()
    env.close()


def test_render_without_mode_warns():
    env = gym.make("FourLinkImpulse-v0").unwrapped
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="without a render_mode"):
        assert env.render() is None


def test_snapshot_strip_and_gif(tmp_path):
    model = FourLinkModel()
    fig = Figure(figsize=(4, 1.5), dpi=50)
    ax = fig.add_subplot()
    qs = np.tile(model.upright_q, (5, 1)) + np.linspace(0, 0.3, 5)[:, None]
    snapshot_strip(model, qs, np.arange(5) * 0.2, ax, title="strip")
    fig.savefig(tmp_path / "strip.png")
    with Image.open(tmp_path / "strip.png") as im:
        img = np.asarray(im.convert("RGB"))
    assert img.shape == (75, 200, 3) and img.min() < 100
    renderer = StickFigure(model, 40, 40)
    path = save_gif([renderer.rgb(q) for q in qs], tmp_path / "a.gif", fps=10)
    with Image.open(path) as gif:
        assert gif.n_frames == 5 and gif.size == (40, 40)
    with pytest.raises(ValueError, match="no frames"):
        save_gif([], tmp_path / "b.gif", fps=10)
    with pytest.raises(ValueError, match="at least 16x16"):
        StickFigure(model, 8, 8)
