"""What the HTTP tests ask and expect: a small program to post, and an answer that must be a
problem+json of a given status."""

import numpy as np

from service.toolpath.formats.gcode import write_gcode
from service.toolpath.model import Toolpath

PROBLEM = "application/problem+json"
SMALL = {"tool_radius": 5, "grid_step": 1}  # a check the server answers at once (201)


def flat_zigzag_gcode(x0=2.0, x1=12.0, y0=2.0, y1=6.0, s=0.5, z=0.0) -> bytes:
    """A zig-zag over the block's top at height z (tip), passes along X every s mm, as G-code."""
    pts = []
    for k, y in enumerate(np.arange(y0, y1 + 1e-9, s)):
        xs = np.arange(x0, x1 + 1e-9, 1.0)
        pts += [[x, y, z] for x in (xs if k % 2 == 0 else xs[::-1])]
    pts = np.array(pts)
    n = len(pts)
    tp = Toolpath(pts, np.zeros(n, bool), np.full(n, 1200.0), np.arange(1, n + 1), np.zeros(n, bool), reference="tip")
    return write_gcode(tp).encode()


def assert_problem(r, status: int) -> dict:
    """The answer is an RFC 9457 problem of this status; its body."""
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith(PROBLEM)
    body = r.json()
    assert {"type", "title", "status", "detail"} <= set(body) and body["status"] == status
    return body
