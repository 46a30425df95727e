"""A figure over seeds: its mean, a bootstrap confidence interval, the worst seed, and the rule by which
a target counts as met.

The interval is the percentile interval of the stratified bootstrap (rliable's method, Agarwal et al.
2021): seeds are drawn with replacement within each stratum, here one stratum per figure, and the
interval holds the middle `level` of the resampled means. scipy.stats.bootstrap computes it; rliable
itself pins arch 5.3.0 and brings seaborn, for the same numbers on one task. Resampling is seeded, so
the same per-seed values always give the same interval.

A target is met when the mean over seeds is on its side and the worst seed is no further than `MARGIN`
beyond it: for "at least t" the mean >= t and every seed >= t - MARGIN; for "at most t" the mean <= t
and every seed <= t + MARGIN. One seed alone meets a target by its own value.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

LEVEL = 0.95  # the interval's confidence level
RESAMPLES = 10_000
MARGIN = 0.05  # how far the worst seed may fall short of a target: 5 points of a rate


def check_level(level: float) -> None:
    if not 0.0 < level < 1.0:
        raise ValueError(f"level: an interval's level must lie in (0, 1), got {level}")


def interval(values: Sequence[float], level: float = LEVEL, resamples: int = RESAMPLES) -> tuple[float, float]:
    """The stratified bootstrap's percentile interval of the mean of `values` (one per seed)."""
    from scipy.stats import bootstrap  # scipy comes with JAX; imported where an interval is asked for

    check_level(level)
    x = np.asarray(values, np.float64)
    if x.size < 2:
        raise ValueError(f"seeds: an interval needs at least 2 seeds, got {x.size}")
    if np.all(x == x[0]):  # every resample has the same mean
        return float(x[0]), float(x[0])
    res = bootstrap((x,), np.mean, confidence_level=level, n_resamples=resamples, method="percentile",
                    vectorized=True, rng=np.random.default_rng(0))
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def summary(values: Sequence[float], level: float = LEVEL) -> dict:
    """{mean, sd (ddof=1), ci: [low, high], level, min, max, per_seed} of one figure over seeds."""
    x = np.asarray(values, np.float64)
    low, high = interval(x, level)
    return {"mean": float(x.mean()), "sd": float(x.std(ddof=1)), "ci": [low, high], "level": level,
            "min": float(x.min()), "max": float(x.max()), "per_seed": [float(v) for v in x]}


def worst(per_seed: Sequence[float], target: dict) -> float:
    """The seed furthest from meeting `target` ({"min": t} or {"max": t})."""
    return float(min(per_seed)) if "min" in target else float(max(per_seed))


def met(per_seed: Sequence[float], target: dict) -> bool:
    """Whether the seeds meet `target` by the rule above."""
    mean, w = float(np.mean(per_seed)), worst(per_seed, target)
    if "min" in target:
        return mean >= target["min"] and w >= target["min"] - MARGIN
    return mean <= target["max"] and w <= target["max"] + MARGIN
