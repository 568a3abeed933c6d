"""What a check's report warns of when its toolpath and its part do not look like each other,
before a single point is computed: cutting moves far larger than the part (a mm program read
as inch), a part-sized program shrunk 25.4 times (a program that says no unit, in inch, read as
mm as the request said), every cutting
move above the part (air: the program zero, the tool's length), below it, or beside it in XY
(the program zero is not the part's datum). Warnings, not refusals: the check still runs, and
its coverage tells what the tool reached; the warning says what to look at and what fixes it."""

from __future__ import annotations

import numpy as np

from cad.layout import BLOCK, FOOTPRINT
from service.check.params import CheckParams, PartModel
from service.toolpath.model import Toolpath

INCH = 25.4
TOO_LARGE = 3.0  # cutting moves over this many times the part's size, in X or Y
ABOVE_MM = 0.5  # the lowest cutting tip this far above the part's top: it cuts air


def part_box(params: CheckParams) -> tuple[float, float, float, float, float, float]:
    """The part's box in program coordinates: a customer's model as placed by its origin, the
    test part's block and its tallest features (3R above the datum)."""
    if isinstance(params.part, PartModel):
        x0, y0, z0, x1, y1, z1 = params.part.program_box()
        return x0, y0, z0, x1, y1, z1
    fx0, fy0, fx1, fy1 = FOOTPRINT
    return fx0, fy0, -BLOCK[2], fx1, fy1, 3 * params.part.tool_radius


def _cutting_tips(path: Toolpath, radius: float) -> np.ndarray:
    """The tool tips of the feed moves' ends and starts (`radius`: the one ball's, when the
    path names no tools)."""
    feed = ~path.rapid
    if len(feed) and path.breaks is not None:
        feed = feed & ~path.breaks  # a pass's first point is reached by no move of its own
    ends = np.nonzero(feed)[0]
    if len(ends) == 0:
        return np.zeros((0, 3))
    idx = np.unique(np.concatenate([ends, np.maximum(ends - 1, 0)]))
    pts = path.points[idx]
    if path.reference == "center":  # a centre CL point: its tool's centre height above the tip
        if path.tools and path.tool is not None:
            lift = np.array([t.centre_height for t in path.tools])[path.tool[idx]]
        else:
            lift = np.full(len(idx), radius)
        pts = pts - np.column_stack([np.zeros(len(pts)), np.zeros(len(pts)), lift])
    return pts


def sanity_warnings(path: Toolpath, params: CheckParams, units_given: bool) -> list[str]:
    """The warnings of a path that does not fit its part (none for one that does)."""
    tips = _cutting_tips(path, params.tool_radius)
    if len(tips) == 0:
        return []
    x0, y0, z0, x1, y1, z1 = part_box(params)
    sx, sy = x1 - x0, y1 - y0
    lo, hi = tips.min(axis=0), tips.max(axis=0)
    ex, ey = hi[0] - lo[0], hi[1] - lo[1]
    units = path.source_units
    said = "as the request said" if units_given else "as the file says"
    span = f"the cutting moves span {ex:,.1f} × {ey:,.1f} mm"
    part = f"the part's {sx:,.1f} × {sy:,.1f} mm"
    out = []
    if max(ex / sx, ey / sy) > TOO_LARGE:
        fix = " If the program is in mm, give units=mm (the form's Units, --units)." if units == "inch" else ""
        out.append(
            f"{span}, {max(ex / sx, ey / sy):.0f} times {part} (read in {units}, {said}): the units, or another "
            f"part's program?{fix}"
        )
    elif units_given and units == "mm" and 0.6 * sx <= ex * INCH <= 1.3 * sx and 0.6 * sy <= ey * INCH <= 1.3 * sy:
        # a program that says no unit, read in mm as asked, whose moves in inch would span the part
        out.append(
            f"{span}, about 1/25 of {part} (read in mm, {said}): if the program is in inch, give units=inch "
            "(the form's Units, --units)"
        )
    r = params.tool_radius
    beside = hi[0] + r < x0 or lo[0] - r > x1 or hi[1] + r < y0 or lo[1] - r > y1
    if beside:
        out.append(
            f"every cutting move is beside the part in XY (x {lo[0]:,.1f} to {hi[0]:,.1f}, y {lo[1]:,.1f} to "
            f"{hi[1]:,.1f} mm; the part x {x0:,.1f} to {x1:,.1f}, y {y0:,.1f} to {y1:,.1f} mm): is the program "
            "zero the part's datum?"
            + (" Give origin=x,y,z, where the program zero is in the model." if isinstance(params.part, PartModel)
               else " The test part's is its block's corner, top face z = 0.")
        )  # fmt: skip
    elif lo[2] > z1 + ABOVE_MM:
        out.append(
            f"every cutting move stays above the part: the lowest tool tip is at z = {lo[2]:,.3f} mm, the part's "
            f"top at z = {z1:,.3f} mm, so the tool cuts air (the program zero in Z, the tool's length, or the CL "
            "reference: tip or centre?)"
        )
    elif hi[2] < z0:
        out.append(
            f"every cutting move is below the part: the highest tool tip is at z = {hi[2]:,.3f} mm, the part's "
            f"bottom at z = {z0:,.3f} mm (the program zero in Z?)"
        )
    return out
