"""The toolpaths the tests make: CL points as a Toolpath, zig-zags over a plane or over the
whole part, a drop-cutter finishing path over any part, and a post's three-tool program."""

import numpy as np

from service.toolpath.cutters import Tool, ball
from service.toolpath.model import Toolpath


def path_of(pts, reference: str = "tip", rapid=None, feed: float = 1000.0, tools=None, tool=None) -> Toolpath:
    """CL points (n, 3) as a toolpath of feed moves (or `rapid` (n,)), their lines 1..n."""
    pts = np.asarray(pts, float)
    n = len(pts)
    rapid = np.zeros(n, bool) if rapid is None else rapid
    return Toolpath(pts, rapid, np.full(n, feed), np.arange(1, n + 1), np.zeros(n, bool), reference=reference,
                    tools=tools, tool=tool)  # fmt: skip


def plane_zigzag(x0, x1, y0, y1, z, s, dx=1.0) -> list[list[float]]:
    """Passes along X every s mm at height z, a CL point every dx."""
    pts = []
    for k, y in enumerate(np.arange(y0, y1 + 1e-9, s)):
        xs = np.arange(x0, x1 + 1e-9, dx)
        pts += [[x, y, z] for x in (xs if k % 2 == 0 else xs[::-1])]
    return pts


def part_zigzag(z: float, step: float = 7.0) -> np.ndarray:
    """Passes along X over the whole part, tip at height z: they gouge, leave material and
    miss, so that every status shows."""
    pts = []
    ys = [y for y in np.arange(-5.0, 206.0, step) if not 100 < y < 130]  # a band left uncut
    for k, y in enumerate(ys):
        xs = np.arange(-5.0, 206.0, 2.5)
        pts += [[x, y, z] for x in (xs if k % 2 == 0 else xs[::-1])]
    return np.array(pts)


def part_paths() -> dict[str, Toolpath]:
    """The whole-part zig-zag at z = -2 with rapids through the block: with one ball, and with
    tool changes (flat, bull-nose, ball)."""
    pts = part_zigzag(-2.0)
    n = len(pts)
    rapid = np.zeros(n, bool)
    rapid[n // 3 : n // 3 + 20] = True  # rapids through the block: counted per segment, across tiles
    tools = [Tool("flat", 10.0), Tool("bull", 8.0, corner_radius=2.0), ball(3.0)]
    changes = np.minimum(np.arange(n) * 3 // n, 2)
    return {"ball": path_of(pts, rapid=rapid), "tool changes": path_of(pts, rapid=rapid, tools=tools, tool=changes)}


def three_tool_gcode(comments: bool = True) -> bytes:
    """Three zones (flat, bull-nose, ball) as a Fusion-style Fanuc post writes them: the tool
    list in comments, T… M6 and G43 H… per tool."""
    out = ["%", "O1234 (THREE TOOLS)"]
    if comments:
        out += [
            "(T1 D=10. CR=0. - ZMIN=0. - FLAT END MILL)",
            "(T2 D=10. CR=2. - ZMIN=0. - BULL NOSE END MILL)",
            "(T3 D=10. CR=5. - ZMIN=0. - BALL END MILL)",
        ]
    out.append("G21 G90 G17 G40 G49 G54")
    zones = [(1, 2, 14, 4.0), (2, 20, 28, 8.0), (3, 36, 44, 1.0)]
    for t, x0, x1, s in zones:
        out += [f"T{t} M6", "S10000 M3", f"G0 X{x0:.3f} Y30. ", f"G43 Z10. H{t}"]
        for k, y in enumerate(np.arange(30, 62 + 1e-9, s)):
            xa, xb = (x0, x1) if k % 2 == 0 else (x1, x0)
            out += [f"G1 X{xa:.3f} Y{y:.3f} Z0. F1000.", f"X{xb:.3f}"]
        out += ["G0 Z10.", "G49 G28 G91 Z0.", "G90"]
    out += ["M30", "%"]
    return ("\n".join(out) + "\n").encode()


STEP_OVER = 1.0  # mm between the passes of drop_path


def drop_path(part, R: float, lower: float = 0.0, chord: float = 2e-4) -> np.ndarray:
    """A zigzag of a ball's tip along X over the part's box (a NominalPart) on passes STEP_OVER
    apart, at the drop-cutter's height (minus `lower`), its moves halved until each is within
    `chord` of the drop-cutter's height at its middle (as a CAM system's finishing path is)."""
    x0, y0, _, x1, y1, _ = part.box
    low = part.box[2] - 40.0  # off the part: below its bottom

    def tip(xs, y):
        z = part.drop(xs, np.full_like(xs, y), R) - R
        return np.where(np.isfinite(z), z, low)

    rows = []
    for j, y in enumerate(np.arange(y0, y1 + 1e-9, STEP_OVER)):
        xs = np.arange(x0 - R, x1 + R + 1e-9, 0.5)
        for _ in range(16):
            z = tip(xs, y)
            mid = (xs[1:] + xs[:-1]) / 2
            far = np.abs(tip(mid, y) - (z[1:] + z[:-1]) / 2) > chord
            if not far.any():
                break
            xs = np.sort(np.concatenate([xs, mid[far]]))
        xs = xs if j % 2 == 0 else xs[::-1]
        rows.append(np.column_stack([xs, np.full_like(xs, y), tip(xs, y) - lower]))
    return np.vstack(rows)


def gcode_of(pts: np.ndarray, safe_z: float = 50.0) -> bytes:
    """A program of the tip points (mm): a rapid above the first, then feed moves through all."""
    lines = ["%", "G21 G90 G17", f"G0 Z{safe_z:g}", f"G0 X{pts[0, 0]:.5f} Y{pts[0, 1]:.5f}"]
    lines += [f"G1 X{x:.5f} Y{y:.5f} Z{z:.5f} F1500" for x, y, z in pts]
    lines += [f"G0 Z{safe_z:g}", "M30", "%"]
    return ("\n".join(lines) + "\n").encode()
