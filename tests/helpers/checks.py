"""What the tests assert of two checks: the same numbers, bit for bit, and the same report."""

import json

import numpy as np

from service.check.report import summarize

ARRAYS = ("xs", "ys", "z_machined", "ij", "z_nominal", "e", "face", "status", "line", "tool")


def assert_same_check(res, ref) -> None:
    """Every array of the two checks equal (NaN where NaN), their rapid cuts, and their reports
    but for the timings."""
    for n in ARRAYS:
        a, b = getattr(res, n), getattr(ref, n)
        assert a.dtype == b.dtype and a.shape == b.shape, n
        assert np.array_equal(a, b, equal_nan=True), n
    assert res.rapid_cuts == ref.rapid_cuts
    ja, jb = summarize(res, "r"), summarize(ref, "r")
    ja.pop("timings"), jb.pop("timings")
    assert json.dumps(ja, sort_keys=True) == json.dumps(jb, sort_keys=True)
