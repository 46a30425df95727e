"""Episode pictures: the recorder plays exactly the evaluation's episodes, and each figure and the
animation come out as valid, non-trivial image files (PNG, GIF; MP4 through ffmpeg's pipe)."""

import os
import stat

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from PIL import Image

from jaxpursuit import evaluate
from jaxpursuit.env import PursuitEnv
from jaxpursuit.viz import animation, draw, figures, record

PNG, GIF = b"\x89PNG\r\n\x1a\n", b"GIF89a"


def steer(params, obs):
    """A scripted A: fixed throttle, steering from the observation so that episodes differ."""
    return jnp.stack([jnp.full(obs.shape[:-1], 0.4), jnp.tanh(obs[..., 0])], axis=-1)


@pytest.fixture(scope="module")
def episodes():
    env = PursuitEnv(max_steps=120)
    params = env.make_params(n_obstacles_min=4, n_obstacles_max=8, obstacle_size_min=3.0, obstacle_size_max=8.0,
                             start_size=50.0, b_mix=(0.0, 0.5, 0.5, 0.0))
    key = jax.random.key(7)
    eps = record.record(env, steer, None, params, record.episode_keys(key, 6, episodes=6))
    counts = jax.jit(evaluate.make_evaluator(env, steer, 6))(None, params, key)
    return eps, jax.device_get(counts), env


def test_recorder_plays_the_evaluations_episodes(episodes):
    eps, counts, env = episodes
    for i, ep in enumerate(eps):
        T = ep.steps
        assert T == counts["steps"][i] and 1 <= T <= env.max_steps
        assert ep.pos.shape == (2, T + 1, 2) and ep.lidar.shape == (2, T + 1, env.n_rays) and ep.i1.shape == (2, T)
        assert np.sum(ep.delta_i1 > 0) == counts["m1"][i] and np.sum(ep.delta_i1 < 0) == counts["m3"][i]
        assert np.isclose(np.sum(ep.reward), counts["return"][i], rtol=1e-5, atol=1e-4)
        assert ep.collided == (bool(counts["collision_A"][i]), bool(counts["collision_B"][i]))
        assert ep.collided != (False, False) or T == env.max_steps  # only a collision ends it early
        assert np.all(np.isfinite(ep.pos)) and np.all((ep.attack_angle >= 0) & (ep.attack_angle <= np.pi))
        assert 4 <= len(ep.obstacles["centers"]) <= 8
    assert len({ep.steps for ep in eps}) > 1 or len({float(ep.reward.sum()) for ep in eps}) > 1


def test_best_attack_point_is_attack_dist_behind(episodes):
    ep = episodes[0][0]
    gap = ep.pos[1] - ep.best_attack_point(1)
    assert np.allclose(np.linalg.norm(gap, axis=-1), ep.params["attack_dist"], atol=1e-4)
    assert np.allclose(np.arctan2(gap[:, 1], gap[:, 0]), np.arctan2(np.sin(ep.psi[1]), np.cos(ep.psi[1])), atol=1e-4)


def test_box_corners_and_sector_angles():
    corners = draw.box_corners(np.array([1.0, 2.0]), np.array([2.0, 1.0]), np.pi / 2)
    assert np.allclose(sorted(map(tuple, corners.round(6))), sorted([(2, 0), (2, 4), (0, 0), (0, 4)]))
    lo, hi = draw.sector_angles(0.0, {"attack_angle": np.pi / 6})  # behind a car heading +x: about 180 deg
    assert np.isclose(lo, 150.0) and np.isclose(hi, 210.0)


@pytest.mark.parametrize("kind", ["trajectory", "timeseries", "snapshot"])
def test_figures_write_pngs(episodes, tmp_path, kind):
    ep = max(episodes[0], key=lambda e: e.steps)
    out = getattr(figures, kind)(ep, tmp_path / "plots" / f"{kind}.png")
    data = out.read_bytes()
    assert data.startswith(PNG) and len(data) > 20_000
    with Image.open(out) as im:
        assert im.size[0] > 500 and len(np.unique(np.asarray(im.convert("L")))) > 20  # drawn on, not blank
    assert not list(out.parent.glob(".*"))  # no temporary file left behind


def test_animation_writes_a_gif_with_one_frame_per_stride(episodes, tmp_path):
    ep = max(episodes[0], key=lambda e: e.steps)
    out = animation.animate(ep, tmp_path / "ep.gif", stride=3)
    assert out.read_bytes().startswith(GIF)
    with Image.open(out) as im:
        assert im.n_frames == len(range(0, ep.steps + 1, 3)) + (ep.steps % 3 != 0)
        im.seek(0)
        first = np.asarray(im.convert("RGB"))
        im.seek(im.n_frames - 1)
        last = np.asarray(im.convert("RGB"))
    assert np.mean(first != last) > 0.001  # the cars moved
    for bad, match in ((tmp_path / "ep.png", "must end in"), (tmp_path / "ep.gif", "stride")):
        with pytest.raises(ValueError, match=match):
            animation.animate(ep, bad, stride=0 if bad.suffix == ".gif" else 1)


def test_mp4_goes_through_ffmpeg_or_says_it_is_missing(episodes, tmp_path, monkeypatch):
    ep, path = episodes[0][0], os.environ["PATH"]
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    with pytest.raises(ValueError, match="needs ffmpeg"):
        animation.animate(ep, tmp_path / "ep.mp4")
    # A stand-in ffmpeg that stores the raw frames it is piped: the contract of the real one.
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    fake = bin_dir / "ffmpeg"
    fake.write_text(f'#!/bin/sh\nfor a; do last="$a"; done\ncat > "$last"\necho "$@" > {tmp_path / "args"}\n')
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{path}")
    out = animation.animate(ep, tmp_path / "ep.mp4", stride=5)
    args = (tmp_path / "args").read_text().split()
    w, h = map(int, args[args.index("-s") + 1].split("x"))
    frames = len(range(0, ep.steps + 1, 5)) + (ep.steps % 5 != 0)
    assert out.stat().st_size == w * h * 3 * frames
