"""Analytic ray casts and signed distances against hand values and against dense sampling."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from jaxpursuit.env import geometry, scene
from jaxpursuit.env.params import EnvParams

PARAMS = EnvParams.create(lidar_range=60.0)  # arena [-50, 50]^2
K = 5


def obstacles(cx, cy, hx, hy, angles, kinds, mask=None):
    n = len(cx)
    mask = np.ones(n, bool) if mask is None else mask
    return scene.Obstacles.make(np.stack([cx, cy], -1), np.stack([hx, hy], -1), angles, kinds, mask)


_cast = jax.jit(lambda ox, oy, dx, dy, obs: scene.ray_cast(ox, oy, dx, dy, obs, PARAMS))
_clear = jax.jit(lambda px, py, obs: scene.clearance(px, py, obs, PARAMS))


def test_ray_circle_hand_cases():
    c = jnp.array([10.0]), jnp.array([0.0]), jnp.array([2.0])
    assert float(geometry.ray_circles(0.0, 0.0, 1.0, 0.0, *c)[0]) == pytest.approx(8.0)  # head on
    assert math.isinf(float(geometry.ray_circles(0.0, 0.0, -1.0, 0.0, *c)[0]))  # behind
    assert math.isinf(float(geometry.ray_circles(0.0, 3.0, 1.0, 0.0, *c)[0]))  # passes above
    assert float(geometry.ray_circles(10.5, 0.0, 1.0, 0.0, *c)[0]) == 0.0  # starts inside
    # Oblique: from (0, 1) along +x the chord entry is at x = 10 - sqrt(3).
    assert float(geometry.ray_circles(0.0, 1.0, 1.0, 0.0, *c)[0]) == pytest.approx(10 - math.sqrt(3), abs=1e-5)


def test_ray_box_hand_cases():
    # Box centred (10, 0), half-extents (1, 2), rotated 90 degrees: its x extent becomes 2.
    b = (jnp.array([10.0]), jnp.array([0.0]), jnp.array([1.0]), jnp.array([2.0]))
    rot = (jnp.array([0.0]), jnp.array([1.0]))
    assert float(geometry.ray_boxes(0.0, 0.0, 1.0, 0.0, *b, *rot)[0]) == pytest.approx(8.0, abs=1e-5)
    hit = geometry.ray_boxes(0.0, 0.0, 1.0, 0.0, *b, jnp.array([1.0]), jnp.array([0.0]))
    assert float(hit[0]) == pytest.approx(9.0)
    assert math.isinf(float(geometry.ray_boxes(0.0, 1.5, 1.0, 0.0, *b, *rot)[0]))  # parallel, outside slab
    assert float(geometry.ray_boxes(0.0, 0.5, 1.0, 0.0, *b, *rot)[0]) == pytest.approx(8.0, abs=1e-5)
    assert float(geometry.ray_boxes(10.0, 0.0, 0.0, 1.0, *b, *rot)[0]) == 0.0  # inside
    # 45 degree box (a diamond) hit on its corner.
    c45 = math.cos(math.pi / 4)
    t = geometry.ray_boxes(0.0, 0.0, 1.0, 0.0, jnp.array([10.0]), jnp.array([0.0]), jnp.array([1.0]),
                           jnp.array([1.0]), jnp.array([c45]), jnp.array([c45]))
    assert float(t[0]) == pytest.approx(10 - math.sqrt(2), abs=1e-5)


def test_walls_and_range():
    empty = scene.Obstacles.make(np.zeros((0, 2)), np.zeros((0, 2)), [], [], [])
    assert float(_cast(0.0, 0.0, 1.0, 0.0, empty)) == pytest.approx(50.0)
    d = math.sqrt(0.5)
    assert float(_cast(20.0, 20.0, d, d, empty)) == pytest.approx(30 * math.sqrt(2), abs=1e-4)
    assert float(_cast(60.0, 0.0, 1.0, 0.0, empty)) == 0.0  # outside the arena
    short = EnvParams.create(lidar_range=20.0)
    assert math.isinf(float(scene.ray_cast(0.0, 0.0, 1.0, 0.0, empty, short)))


def test_masked_obstacles_are_ignored():
    obs = obstacles([10.0], [0.0], [2.0], [2.0], [0.0], [0], mask=np.array([False]))
    assert float(_cast(0.0, 0.0, 1.0, 0.0, obs)) == pytest.approx(50.0)


def test_sdf_hand_cases():
    obs = obstacles([0.0, 20.0], [0.0, 0.0], [2.0, 1.0], [2.0, 3.0], [0.0, math.pi / 2], [0, 1])
    sdf = np.asarray(scene.obstacle_sdf(jnp.float32(5.0), jnp.float32(0.0), obs))
    assert sdf[0] == pytest.approx(3.0)
    assert sdf[1] == pytest.approx(12.0)  # rotated box: x half-extent 3
    sdf_in = np.asarray(scene.obstacle_sdf(jnp.float32(20.0), jnp.float32(0.5), obs))
    assert sdf_in[1] == pytest.approx(-0.5)  # inside: 0.5 from the nearer face (y half-extent 1)


# ---------------------------------------------------------------- brute force (independent NumPy, float64)
def np_sdf(p, cx, cy, hx, hy, ang, kinds):
    rx, ry = p[..., None, 0] - cx, p[..., None, 1] - cy
    circle = np.hypot(rx, ry) - hx
    c, s = np.cos(ang), np.sin(ang)
    lx, ly = c * rx + s * ry, -s * rx + c * ry
    qx, qy = np.abs(lx) - hx, np.abs(ly) - hy
    box = np.hypot(np.maximum(qx, 0), np.maximum(qy, 0)) + np.minimum(np.maximum(qx, qy), 0)
    return np.where(kinds == 1, box, circle)


def np_inside_any(p, scn):
    sdf = np_sdf(p, *scn).min(-1)
    outside_arena = (np.abs(p[..., 0]) > 50) | (np.abs(p[..., 1]) > 50)
    return sdf, outside_arena


scene_strategy = st.fixed_dictionaries(
    {
        "cx": st.lists(st.floats(-45, 45), min_size=K, max_size=K),
        "cy": st.lists(st.floats(-45, 45), min_size=K, max_size=K),
        "hx": st.lists(st.floats(0.5, 8), min_size=K, max_size=K),
        "hy": st.lists(st.floats(0.5, 8), min_size=K, max_size=K),
        "ang": st.lists(st.floats(-math.pi, math.pi), min_size=K, max_size=K),
        "kinds": st.lists(st.integers(0, 1), min_size=K, max_size=K),
        "origin": st.tuples(st.floats(-49, 49), st.floats(-49, 49)),
        "heading": st.floats(-math.pi, math.pi),
        "start_inside": st.booleans(),
    }
)


def _two_circles(second, origin):
    """Circles of radius 1 at the origin and (x, y, r) = `second`; a ray from `origin` along +x."""
    x, y, r = second
    return {"cx": [0.0, x, 0.0, 0.0, 0.0], "cy": [0.0, y, 0.0, 0.0, 0.0], "hx": [1.0, r, 1.0, 1.0, 1.0],
            "hy": [1.0] * 5, "ang": [0.0] * 5, "kinds": [0] * 5, "origin": origin, "heading": 0.0,
            "start_inside": False}


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scene_strategy)
# Found by hypothesis: a ray starting on a circle and tangent to it; an origin 0.002 inside a circle.
@example(_two_circles((2.0, 1.7662246795095946, 1.7662246795095946), (2.0, 0.0)))
@example(_two_circles((1.0, 1.765625, 1.767578125), (1.0, 0.0)))
def test_lidar_agrees_with_dense_sampling(s):
    cx, cy, hx, hy, ang = (np.array(s[k], np.float64) for k in ("cx", "cy", "hx", "hy", "ang"))
    kinds = np.array(s["kinds"])
    hy = np.where(kinds == 1, hy, hx)
    o = np.array(s["origin"])
    if s["start_inside"]:
        o = np.array([cx[0], cy[0]]) + 0.3 * np.array([hx[0], 0.0]) * (kinds[0] == 0)
    d = np.array([math.cos(s["heading"]), math.sin(s["heading"])])
    scn = (cx, cy, hx, hy, ang, kinds)
    t = float(_cast(*o.astype(np.float32), *d.astype(np.float32), obstacles(*[a.astype(np.float32) for a in scn])))

    h = 0.005
    ts = np.arange(0.0, PARAMS.lidar_range.item() + h, h)
    pts = o[None] + ts[:, None] * d[None]
    sdf, out = np_inside_any(pts, scn)
    tol = 2e-3
    if sdf[0] < -tol:
        assert t == 0.0, "a ray starting inside an obstacle reads 0"
        return
    if t == 0.0:
        # float32 may put an origin within tol of a surface on its inner side.
        assert sdf[0] <= tol or out[0], "a ray starting outside every obstacle reads 0"
        return
    if np.isinf(t):
        assert not np.any((sdf < -tol) | out), "analytic ray missed an obstacle the samples hit"
        return
    # Nothing is hit before t, and at t the ray is on an obstacle's surface or a wall. "Inside" means
    # by more than tol: float32 cannot resolve a ray grazing a surface at a tangent point.
    before = ts < t - h
    assert not np.any(((sdf < -tol) | out)[before]), "a sample before the analytic hit is inside"
    p = o + t * d
    on_obstacle = abs(np_sdf(p[None], *scn).min()) < 1e-3 * max(1.0, t)
    on_wall = abs(50 - max(abs(p[0]), abs(p[1]))) < 1e-3 * max(1.0, t)
    assert on_obstacle or on_wall


@settings(max_examples=100, deadline=None)
@given(scene_strategy)
def test_clearance_is_exact_distance(s):
    cx, cy, hx, hy, ang = (np.array(s[k], np.float64) for k in ("cx", "cy", "hx", "hy", "ang"))
    kinds = np.array(s["kinds"])
    hy = np.where(kinds == 1, hy, hx)
    o = np.array(s["origin"])
    scn = (cx, cy, hx, hy, ang, kinds)
    got = float(_clear(*o.astype(np.float32), obstacles(*[a.astype(np.float32) for a in scn])))
    expect = min(np_sdf(o[None], *scn).min(), 50 - abs(o[0]), 50 - abs(o[1]))
    assert got == pytest.approx(expect, abs=1e-3)
