"""Episode pictures: the recorder plays exactly the evaluation's episodes, and each figure and the
animation come out as valid, non-trivial image files (PNG, GIF; MP4 through ffmpeg's pipe)."""


import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from PIL import Image

from jaxpursuit import metrics
from jaxpursuit.env import PursuitEnv
from jaxpursuit.report import animation, draw, figures, record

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
    counts = jax.jit(metrics.make_evaluator(env, steer, 6))(None, params, key)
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


def test_a_rewarded_capture_is_recorded_and_named_as_how_the_episode_ended():
    """With capture_reward > 0 a capture ends the episode: the recording keeps who captured whom at its last
    step, equal to the evaluation's capture counts, and the figures' title names it instead of the time limit."""
    from jaxpursuit.baselines import controllers

    env = PursuitEnv(max_steps=120)
    params = env.make_params(n_obstacles_min=0, n_obstacles_max=2, obstacle_size_min=1.0, obstacle_size_max=2.0,
                             start_size=20.0, b_mix=(0.5, 0.5, 0.0, 0.0), capture_reward=100.0, capture_time=0.5,
                             attack_dist=15.0, attack_angle=1.2)
    key = jax.random.key(7)
    cp = controllers.make(env, params, "pure_pursuit")
    eps = record.record(env, controllers.act, cp, params, record.episode_keys(key, 8, episodes=8))
    counts = jax.device_get(jax.jit(metrics.make_evaluator(env, controllers.act, 8))(cp, params, key))
    for i, ep in enumerate(eps):
        assert ep.captured == (bool(counts["capture_A"][i]), bool(counts["capture_B"][i]))
        assert ep.steps == env.max_steps or ep.collided != (False, False) or ep.captured != (False, False)
        if ep.captured == (True, False) and ep.collided == (False, False):
            assert "(A captured B)" in figures.outcome(ep)
    assert sum(ep.captured[0] for ep in eps) >= 2 and any(ep.steps == env.max_steps for ep in eps)
    # where captures are only reported, the title does not claim one ended the episode
    unrewarded = dataclasses.replace(eps[0], captured=(True, False), params={**eps[0].params, "capture_reward": 0.0})
    assert "(time limit)" in figures.outcome(unrewarded)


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
    assert out.read_bytes().startswith(PNG)
    with Image.open(out) as im:
        assert im.size[0] > 500
    assert not list(out.parent.glob(".*"))  # no temporary file left behind


def labelled(ax, label):
    return next(line for line in ax.lines if line.get_label() == label)


def test_trajectory_draws_both_paths_where_the_cars_went(episodes):
    ep = max(episodes[0], key=lambda e: e.steps)
    ax = figures.trajectory_figure(ep).axes[0]
    for car, name in ((0, "Car A"), (1, "Car B")):
        np.testing.assert_allclose(labelled(ax, name).get_xydata(), ep.pos[car])
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    assert x0 <= ep.pos[..., 0].min() and ep.pos[..., 0].max() <= x1  # both paths inside the view
    assert y0 <= ep.pos[..., 1].min() and ep.pos[..., 1].max() <= y1
    assert len(ax.patches) >= len(ep.obstacles["kinds"])  # every obstacle drawn (besides arena and cars)


def test_timeseries_plots_distance_angles_and_shades_a_s_advantage(episodes):
    ep = max(episodes[0], key=lambda e: e.steps)
    ax_d, ax_a = figures.timeseries_figure(ep).axes
    np.testing.assert_allclose(labelled(ax_d, "distance").get_ydata(), ep.distance, rtol=1e-6)
    np.testing.assert_allclose(labelled(ax_a, "Car A").get_ydata(), np.degrees(ep.attack_angle[0]), rtol=1e-6)
    np.testing.assert_allclose(labelled(ax_a, "Car B").get_ydata(), np.degrees(ep.attack_angle[1]), rtol=1e-6)
    shaded = [c for c in ax_d.collections if c.get_label() == "A has the advantage"]
    assert len(shaded) == 1
    # the shaded stretches are where Delta I1 > 0: as many as the runs of advantage in the episode
    ahead = (ep.delta_i1 > 0).astype(int)
    runs = int(np.sum(np.diff(np.concatenate([[0], ahead])) == 1))
    assert len(shaded[0].get_paths()) == runs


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


def test_mp4_is_encoded_by_a_real_ffmpeg_or_says_it_is_missing(episodes, tmp_path, monkeypatch):
    import sys

    import imageio_ffmpeg

    ep = episodes[0][0]
    with monkeypatch.context() as m:  # no ffmpeg on PATH and no imageio-ffmpeg wheel: a clear refusal
        m.setenv("PATH", str(tmp_path / "empty"))
        m.setitem(sys.modules, "imageio_ffmpeg", None)
        with pytest.raises(ValueError, match="needs ffmpeg"):
            animation.animate(ep, tmp_path / "ep.mp4")
        assert not (tmp_path / "ep.mp4").exists()
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))  # the wheel's binary is found without PATH
    out = animation.animate(ep, tmp_path / "ep.mp4", stride=5)
    assert out.read_bytes()[4:8] == b"ftyp"  # an MP4 container
    reader = imageio_ffmpeg.read_frames(str(out))  # decoded by the real ffmpeg
    meta = next(reader)
    decoded = [np.frombuffer(f, np.uint8).reshape(meta["size"][1], meta["size"][0], 3) for f in reader]
    assert len(decoded) == len(range(0, ep.steps + 1, 5)) + (ep.steps % 5 != 0)
    gif = animation.animate(ep, tmp_path / "ep.gif", stride=5)  # the same frames through Pillow
    with Image.open(gif) as im:
        first = np.asarray(im.convert("RGB"), np.float32)
    h, w = first.shape[:2]
    assert np.mean(np.abs(decoded[0][:h, :w].astype(np.float32) - first)) < 12  # lossy, but the same picture
    assert np.mean(np.abs(decoded[-1].astype(np.float32) - decoded[0])) > 0.5  # and the cars moved
