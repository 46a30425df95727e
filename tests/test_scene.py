import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpursuit.env import hashrng, scene
from jaxpursuit.env.params import EnvParams

K = 12


def draw(params, n=2000, k=K):
    def one(key):
        u = hashrng.uniforms(key, scene.N_START_UNIFORMS + scene.n_obstacle_uniforms(k))
        x, y, phi, v = scene.sample_starts(u[: scene.N_START_UNIFORMS], params)
        return (x, y, phi, v), scene.sample_obstacles(u[scene.N_START_UNIFORMS :], params, k, x, y)

    return jax.jit(jax.vmap(one))(jax.random.split(jax.random.key(0), n))


def test_counts_sizes_kinds_follow_params():
    p = EnvParams.create(n_obstacles_min=3, n_obstacles_max=10, obstacle_size_min=3.0, obstacle_size_max=6.0,
                         box_fraction=0.25)
    _, obs = draw(p)
    count = np.asarray(obs.mask.sum(-1))
    assert count.min() == 3 and count.max() == 10
    # Uniform over the 8 possible counts.
    freq = np.bincount(count, minlength=11)[3:] / count.size
    assert np.all(np.abs(freq - 1 / 8) < 0.03)
    m = np.asarray(obs.mask)
    kinds = np.asarray(obs.kinds)[m]
    assert abs(kinds.mean() - 0.25) < 0.03
    hx, hy = np.asarray(obs.sizes[..., 0])[m], np.asarray(obs.sizes[..., 1])[m]
    # Size = diameter of a circle / side of a box.
    assert 3.0 - 1e-5 <= (2 * hx).min() and (2 * hx).max() <= 6.0 + 1e-5
    assert np.all((kinds == 1) | (hx == hy))
    assert 3.0 - 1e-5 <= (2 * hy).min() and (2 * hy).max() <= 6.0 + 1e-5
    cx, cy = np.asarray(obs.cx)[m], np.asarray(obs.cy)[m]
    assert np.all(np.abs(cx) <= 50) and np.all(np.abs(cy) <= 50)
    np.testing.assert_allclose(np.asarray(obs.cos), np.cos(np.asarray(obs.angles)), atol=1e-6)
    np.testing.assert_allclose(np.asarray(obs.cos**2 + obs.sin**2), 1.0, atol=1e-6)
    angles = np.asarray(obs.angles)[m & (np.asarray(obs.kinds) == 1)]
    assert angles.min() < -2.5 and angles.max() > 2.5  # box rotations cover (-pi, pi]
    np.testing.assert_allclose(np.asarray(obs.centers)[..., 1], np.asarray(obs.cy))


def test_obstacles_never_cover_a_start_and_starts_lie_in_start_area():
    p = EnvParams.create(n_obstacles_min=15, n_obstacles_max=15, obstacle_size_min=6.0, obstacle_size_max=20.0,
                         start_size=60.0)
    (x, y, phi, v), obs = draw(p, k=15)
    x, y = np.asarray(x), np.asarray(y)
    assert np.all(np.abs(x) <= 30 + 1e-5) and np.all(np.abs(y) <= 30 + 1e-5)
    assert np.all(np.abs(np.asarray(phi)) <= np.pi) and np.all((np.asarray(v) >= 0) & (np.asarray(v) <= 5))
    for car in range(2):
        sdf = jax.vmap(scene.obstacle_sdf)(jnp.asarray(x[:, car]), jnp.asarray(y[:, car]), obs)
        sdf = np.where(np.asarray(obs.mask), np.asarray(sdf), np.inf)
        assert sdf.min() > float(p.car_radius + p.start_clearance) - 1e-4
    # Table 1's largest scene still keeps nearly every obstacle (a slot is dropped only when no candidate fits).
    assert np.asarray(obs.mask).mean() > 0.995


def test_start_area_grows_with_start_size():
    small = np.asarray(draw(EnvParams.create(start_size=10.0), n=500)[0][0])
    assert np.abs(small).max() <= 5 + 1e-5
    big = np.asarray(draw(EnvParams.create(start_size=200.0), n=500)[0][0])
    assert np.abs(big).max() > 40 and np.abs(big).max() <= 48.5 + 1e-5  # a car radius inside the walls


def test_zero_obstacle_slots():
    (x, _, _, _), obs = draw(EnvParams.create(n_obstacles_min=0, n_obstacles_max=0), n=4, k=0)
    assert obs.cx.shape == (4, 0)
    assert float(scene.clearance(jnp.float32(0.0), jnp.float32(0.0), jax.tree.map(lambda a: a[0], obs),
                                 EnvParams.create())) == pytest.approx(50.0)


def test_ray_offsets():
    full = np.asarray(scene.ray_offsets(8, jnp.float32(2 * np.pi)))
    np.testing.assert_allclose(full, 2 * np.pi * np.arange(8) / 8, atol=1e-6)
    fan = np.asarray(scene.ray_offsets(5, jnp.float32(np.pi)))
    np.testing.assert_allclose(fan, [0.0, -np.pi / 2, -np.pi / 6, np.pi / 6, np.pi / 2], atol=1e-6)
    assert np.asarray(scene.ray_offsets(1, jnp.float32(1.0))).tolist() == [0.0]


def test_nearest_surface_is_the_clearance_and_points_at_the_closest_point():
    """Over random points among VI-sized circles and rotated boxes: the distance is `clearance`'s, the
    normal a unit vector, and the point moved that distance against the normal lands on a surface
    (clearance 0 there) -- the nearest point, as nothing lies closer."""
    p = EnvParams.create(n_obstacles_min=6, n_obstacles_max=12, obstacle_size_min=6.0, obstacle_size_max=20.0)
    _, obs = draw(p, n=400)
    pts = jax.random.uniform(jax.random.key(1), (400, 2), minval=-50.0, maxval=50.0)

    def one(pt, o):
        d, nx, ny = scene.nearest_surface(pt[0], pt[1], o, p)
        return d, nx, ny, scene.clearance(pt[0], pt[1], o, p), scene.clearance(pt[0] - d * nx, pt[1] - d * ny, o, p)

    d, nx, ny, clear, landed = map(np.asarray, jax.jit(jax.vmap(one))(pts, obs))
    outside = d > 0.0
    assert outside.mean() > 0.8
    np.testing.assert_allclose(d, clear, atol=1e-4)
    np.testing.assert_allclose(np.hypot(nx, ny), 1.0, atol=1e-5)
    np.testing.assert_allclose(landed[outside], 0.0, atol=2e-3)


def test_nearest_surface_of_walls_and_an_empty_arena():
    """With no obstacle slots the nearest surface is the nearest wall, its normal pointing into the arena."""
    p = EnvParams.create()
    empty = jax.tree.map(lambda x: x[0, :0], draw(p, n=1, k=1)[1])
    d, nx, ny = (float(v) for v in scene.nearest_surface(jnp.float32(45.0), jnp.float32(-10.0), empty, p))
    assert (d, nx, ny) == pytest.approx((5.0, -1.0, 0.0))
    d, nx, ny = (float(v) for v in scene.nearest_surface(jnp.float32(3.0), jnp.float32(-48.0), empty, p))
    assert (d, nx, ny) == pytest.approx((2.0, 0.0, 1.0))
