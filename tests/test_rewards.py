import math

import jax.numpy as jnp
import pytest

from jaxpursuit.env import rewards
from jaxpursuit.env.params import EnvParams

P = EnvParams.create(w1=0.7, w2=1.3, d0=2.0, attack_dist=4.0, k1=3.0, k2=0.5, k3=2.0, w4=1.5, collision_penalty=7.0,
                     attack_angle=math.pi / 6)
f = jnp.float32


def unit(a):
    return math.cos(a), math.sin(a)


def test_attack_index_eq6_hand_computed():
    # A at (0, 0) heading 30 deg; B at (10, 5) heading 90 deg.
    ua, ub = unit(math.pi / 6), unit(math.pi / 2)
    i1 = rewards.attack_index(f(0), f(0), *map(f, ua), f(10), f(5), *map(f, ub), P)
    cos_vv = math.cos(math.pi / 6 - math.pi / 2)
    los = (10 / math.hypot(10, 5), 5 / math.hypot(10, 5))
    cos_los = ua[0] * los[0] + ua[1] * los[1]
    p0 = (10 - 4 * ub[0], 5 - 4 * ub[1])
    expect = (0.7 * cos_vv + 1.3 * cos_los) / (math.hypot(p0[0], p0[1]) + 2.0)
    assert float(i1) == pytest.approx(expect, rel=1e-5)


def test_attack_index_peaks_at_best_attack_point():
    ub = unit(0.3)
    bx, by = 3.0, -2.0
    best = rewards.attack_index(f(bx - 4 * ub[0]), f(by - 4 * ub[1]), *map(f, ub), f(bx), f(by), *map(f, ub), P)
    assert float(best) == pytest.approx((0.7 + 1.3) / 2.0, rel=1e-5)


def test_coincident_cars_give_finite_index():
    i1 = rewards.attack_index(f(1), f(1), f(1), f(0), f(1), f(1), f(0), f(1), P)
    assert math.isfinite(float(i1))
    # cos<v_A, p_B - p_A> is 0 there, so I1 = w1 cos<v_A, v_B> / (attack_dist + d0).
    assert float(i1) == pytest.approx(0.7 * 0.0 / (4 + 2), abs=1e-6)


def test_obstacle_index_eq7():
    assert float(rewards.obstacle_index(f(6.0), f(4.0), P.d0)) == pytest.approx(-1.0)
    assert float(rewards.obstacle_index(f(-6.0), f(4.0), P.d0)) == pytest.approx(-1.0)  # |v|
    assert float(rewards.obstacle_index(f(6.0), f(jnp.inf), P.d0)) == 0.0
    assert float(rewards.obstacle_index(f(0.0), f(0.0), P.d0)) == 0.0


def test_total_index_penalty_and_reward():
    assert float(rewards.total_index(f(0.2), f(-0.4), P)) == pytest.approx(3.0 * 0.2 + 0.5 * -0.4)
    half_diag = 0.5 * math.hypot(100, 100)
    assert float(rewards.distance_penalty(f(half_diag + 0.1), P)) == pytest.approx(-1.5)
    assert float(rewards.distance_penalty(f(half_diag - 0.1), P)) == 0.0
    r = rewards.reward(f(0.2), f(-0.4), f(-1.5), jnp.bool_(True), P)
    assert float(r) == pytest.approx(3.0 * 0.2 + 0.5 * -0.4 + 2.0 * -1.5 - 7.0)
    r0 = rewards.reward(f(0.2), f(-0.4), f(0.0), jnp.bool_(False), P)
    assert float(r0) == pytest.approx(0.4)


def test_attack_sector():
    # B at origin heading +x; A behind it pointing at it: in sector. A beside it: not.
    args_b = (f(0), f(0), f(1), f(0))
    assert bool(rewards.in_attack_sector(f(-5), f(0.5), f(1), f(0), *args_b, P))
    assert not bool(rewards.in_attack_sector(f(0), f(-5), f(0), f(1), *args_b, P))
    assert not bool(rewards.in_attack_sector(f(-5), f(0), f(-1), f(0), *args_b, P))  # behind but facing away
    assert not bool(rewards.in_attack_sector(f(5), f(0), f(-1), f(0), *args_b, P))  # in front, head on
