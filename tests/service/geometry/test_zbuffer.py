"""The Z-buffer (kernels/zbuffer.py) and the ball's capsule (kernels/capsule.py) against their
brute-force twins and closed forms: heights, the columns a row visits, feed and rapid apart."""

import math

import numpy as np
import pytest

from service.geometry.kernels.capsule import capsule_low, shadow_on_row
from service.geometry.kernels.zbuffer import zbuffer, zbuffer_reference

R = 5.0


def test_capsule_closed_form_against_brute_force():
    rng = np.random.default_rng(3)
    a = rng.uniform(0, 15, (14, 3))
    b = a + rng.normal(0, 4, (14, 3))
    b[0, :2] = a[0, :2]  # vertical
    b[1, 2] = a[1, 2]  # horizontal
    b[2] = a[2]  # a ball at rest
    b[3] = a[3] + np.array([1e-7, 0, 3])  # nearly vertical
    xs = np.arange(-2, 17.01, 0.75)
    ys = np.arange(-2, 17.01, 0.75)
    zf, zr, sf, sr, pairs = zbuffer(a, b, np.zeros(len(a), bool), R, xs[0], ys[0], 0.75, len(xs), len(ys))
    brute = zbuffer_reference(a, b, R, xs, ys)
    fin = np.isfinite(brute)
    assert (np.isfinite(zf) == fin).all()
    assert np.abs(zf[fin] - brute[fin]).max() < 1e-9
    assert pairs > 0


def test_zbuffer_on_a_zigzag_against_brute_force():
    """Passes along X on the grid's rows and columns (the shadows' ends fall on grid
    points exactly), with slopes, against the brute force."""
    xs = np.arange(0, 30.01, 0.5)
    ys = np.arange(0, 20.01, 0.5)
    pts = [(x, y, 3 + 0.1 * x + (y % 2)) for y in np.arange(0, 20.01, 2.5) for x in (0.0, 7.5, 15.0, 30.0)]
    a, b = np.array(pts[:-1]), np.array(pts[1:])
    zf, _, _, _, _ = zbuffer(a, b, np.zeros(len(a), bool), R, 0.0, 0.0, 0.5, len(xs), len(ys))
    brute = zbuffer_reference(a, b, R, xs, ys)
    fin = np.isfinite(brute)
    assert (np.isfinite(zf) == fin).all() and np.abs(zf[fin] - brute[fin]).max() < 1e-9


def test_the_columns_visited_hold_every_point_the_capsule_reaches():
    """shadow_on_row (the columns the Z-buffer visits on a row) against the capsule itself,
    sampled along the row: axis-aligned, degenerate and sloped segments."""
    rng = np.random.default_rng(5)
    xs = np.linspace(-10, 10, 801)
    for _ in range(1500):
        ax, ay, bx, by = rng.uniform(-5, 5, 4)
        kind = rng.integers(4)
        if kind == 0:
            by = ay
        elif kind == 1:
            bx = ax
        elif kind == 2:
            bx, by = ax, ay
        r, y = rng.uniform(0.5, 3), rng.uniform(-9, 9)
        lo, hi = shadow_on_row(y, ax, ay, bx, by, r)
        reached = np.isfinite([capsule_low(x, y, ax, ay, 1.0, bx, by, rng.uniform(-3, 3), r) for x in xs])
        if reached.any():
            assert lo <= xs[reached].min() and xs[reached].max() <= hi
            assert hi - lo <= 2 * r + math.hypot(bx - ax, by - ay) + 1e-6


def test_capsule_low_on_simple_cases():
    # horizontal segment at height 10: the lowest point under its axis is 10 - R
    assert capsule_low(5.0, 0.0, 0, 0, 10, 10, 0, 10, R) == pytest.approx(10 - R)
    # 3 mm to the side: 10 - sqrt(R^2 - 9)
    assert capsule_low(5.0, 3.0, 0, 0, 10, 10, 0, 10, R) == pytest.approx(10 - 4.0)
    assert capsule_low(5.0, 5.5, 0, 0, 10, 10, 0, 10, R) == math.inf


def test_rapid_and_feed_are_kept_apart():
    a = np.array([[0.0, 0.0, 10.0], [0.0, 0.0, 20.0]])
    b = np.array([[10.0, 0.0, 10.0], [10.0, 0.0, 20.0]])
    zf, zr, sf, sr, _ = zbuffer(a, b, np.array([False, True]), R, 0.0, 0.0, 1.0, 11, 1)
    assert zf[0, 5] == pytest.approx(5.0) and zr[0, 5] == pytest.approx(15.0)
