import numpy as np

from jaxpursuit.env import fastmath


def test_sincos_matches_float64_reference_over_wide_range():
    x = np.linspace(-1000.0, 1000.0, 400_001).astype(np.float32)
    s, c = fastmath.sincos(x)
    ref = x.astype(np.float64)
    assert np.max(np.abs(np.asarray(s) - np.sin(ref))) < 4e-7
    assert np.max(np.abs(np.asarray(c) - np.cos(ref))) < 4e-7


def test_sincos_exact_points_and_quadrants():
    x = np.array([0.0, np.pi / 2, np.pi, -np.pi, 3 * np.pi / 2, -np.pi / 2, 1e-8], np.float32)
    s, c = fastmath.sincos(x)
    np.testing.assert_allclose(np.asarray(s), np.sin(x.astype(np.float64)), atol=3e-7)
    np.testing.assert_allclose(np.asarray(c), np.cos(x.astype(np.float64)), atol=3e-7)
    assert np.all(np.abs(np.asarray(s) ** 2 + np.asarray(c) ** 2 - 1) < 1e-6)
