"""The test part's specification as numbers: the block, the features and their sizes in
multiples of the tool radius R, their layout on the block, and the range of R they fit.
No geometry is built here (cad/pieces.py builds, cad/testpart.py assembles)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

from cad.errors import CadError

BLOCK = (200.0, 200.0, 40.0)  # x, y, depth below the datum z = 0 (spec: frame and block)
FOOTPRINT = (0.0, 0.0, BLOCK[0], BLOCK[1])  # the part's XY extent, mm: every feature stands on the block
MIN_TOOL_RADIUS = 1.0  # below this the 0.5 mm gap no longer fits between its neighbours


@dataclass(frozen=True)
class Feature:
    id: str
    defect_type: int | None  # the paper's 1-7; None for the block
    description: str


FEATURES: tuple[Feature, ...] = (
    Feature(
        "block",
        None,
        "base block 200 x 200 x 40; its sides x = 0 and x = 200 are where the paper saw unexplained deviations",
    ),
    Feature("cuboids.top", 6, "four small cuboids (0.1R, 0.2R, 0.5R, 1R) on the horizontal block top"),
    Feature("groove.small", 1, "semicircular groove of radius 0.6R < R, next to the small cuboids"),
    Feature(
        "groove.tangent",
        1,
        "slot of width exactly 2R with a half-cylinder bottom of radius R: the tool touches both walls",
    ),
    Feature(
        "groove.evolving",
        1,
        "half-cone groove whose radius grows from 0.4R to 1.6R along Y: smallest machinable concave radius",
    ),
    Feature("cuboids.side", 6, "the same four cuboids on the vertical -X face of a wall 2R x 8R x 3R"),
    Feature("smooth", 5, "convex cylinder (radius 12R, axis along X), ruled surface, concave cone (radius 6R to 10R)"),
    Feature(
        "normal.blend",
        3,
        "dome: sphere cap (radius 4R) blended into the block top by a concave torus (tube 1.5R); curvature jumps",
    ),
    Feature(
        "normal.butterfly",
        3,
        "bilinear B-spline patch between two oppositely oriented segments: its normal inverts; coplanar adjoined plane",
    ),
    Feature("discontinuity.pad", 2, "the pad 14R x 8R x 2R that carries the type-2 defects"),
    Feature("discontinuity.crossing", 2, "two planes crossing at a ridge (+-15 deg)"),
    Feature("discontinuity.hole", 2, "missing patches: square pockets 2R x 2R and 0.4R x 0.4R, depth 0.5R"),
    Feature("discontinuity.gap", 2, "narrow gaps 0.5, 0.1 and 0.02 mm wide between coplanar faces, depth 0.5R"),
    Feature("discontinuity.overlap", 2, "two coplanar faces overlapping over a 1R strip, the second 0.02 mm higher"),
    Feature(
        "normal.tetrahedron",
        3,
        "tetrahedron (base side 6R, height 3R) whose lateral faces are bilinear patches collapsed at the apex",
    ),
    Feature(
        "sharp.cylinder",
        7,
        "right cylinder (diameter 8R, height 3R) with a sharp top edge; -X side milled upwards, +X downwards",
    ),
    Feature("sharp.block", 7, "parallelepiped 8R x 6R x 3R with sharp edges and vertices"),
    Feature(
        "undercut",
        4,
        "block 6R x 6R x 3R whose +X face overhangs by 10 deg: the region under it is out of reach in 3 axes",
    ),
)
FEATURE_BY_ID = {f.id: f for f in FEATURES}

GAP_WIDTHS = (0.5, 0.1, 0.02)  # mm, not scaled by R (spec)
OVERLAP_RISE = 0.02  # mm
CUBE_EDGES = (0.1, 0.2, 0.5, 1.0)  # x R
CROSSING_ANGLE = 15.0  # deg
UNDERCUT_ANGLE = 10.0  # deg


@dataclass(frozen=True)
class TestPartParams:
    """Parameters of the test part. All lengths in mm.

    tool_radius : R, the ball-end tool radius every feature size is a multiple of (spec: 5).
    """

    __test__ = False  # not a pytest class, whatever its name

    tool_radius: float = 5.0

    def __post_init__(self) -> None:
        r = self.tool_radius
        if not isinstance(r, (int, float)) or isinstance(r, bool) or not math.isfinite(r):
            raise CadError(f"tool_radius must be a finite number of mm, got {r!r}")
        if r <= 0:
            raise CadError(f"tool_radius must be > 0 mm, got {r}")
        if r < MIN_TOOL_RADIUS:
            raise CadError(
                f"tool_radius {r} mm is below {MIN_TOOL_RADIUS} mm: the 0.5 mm gap of "
                "discontinuity.gap no longer fits between its neighbours"
            )
        layout(r)  # raises when the features no longer fit the block


# ---------------------------------------------------------------------------- layout

# footprints (x, y) in units of R, for the rows of the spec from the front (y small) back
ROWS: tuple[tuple[str, ...], ...] = (
    ("normal.tetrahedron", "sharp.cylinder", "sharp.block", "undercut"),
    ("normal.blend", "normal.butterfly", "discontinuity.pad"),
    ("smooth",),
    ("cuboids.top", "groove.small", "groove.tangent", "groove.evolving", "cuboids.side"),
)


def blend_radii(r: float) -> tuple[float, float, float]:
    """(sphere radius, torus tube radius, torus major radius) of normal.blend."""
    rs, rt, ztop = 4 * r, 1.5 * r, 2 * r
    zc = ztop - rs  # sphere centre height
    rho = math.sqrt((rs + rt) ** 2 - (rt - zc) ** 2)
    return rs, rt, rho


def _footprint(fid: str, r: float) -> tuple[float, float]:
    if fid == "normal.blend":
        d = 2 * blend_radii(r)[2]
        return d, d
    if fid == "undercut":
        return 6 * r + 3 * r * math.tan(math.radians(UNDERCUT_ANGLE)), 6 * r
    if fid == "normal.tetrahedron":
        return 6 * r, 3 * math.sqrt(3) * r
    sizes = {
        "sharp.cylinder": (8, 8),
        "sharp.block": (8, 6),
        "normal.butterfly": (6, 4),
        "discontinuity.pad": (14, 8),
        "smooth": (36, 8),
        "cuboids.top": (1, 8),
        "groove.small": (1.2, 8),
        "groove.tangent": (2, 8),
        "groove.evolving": (3.2, 8),
        "cuboids.side": (3, 8),
    }
    w, h = sizes[fid]
    return w * r, h * r


def max_tool_radius() -> float:
    """The largest R for which the features fit the block with 2R clearance (sizes and
    clearances scale with R, so the rows' needs are R times their needs at R = 1)."""
    rows = [[_footprint(fid, 1.0) for fid in row] for row in ROWS]
    need_y = sum(max(h for _, h in row) for row in rows) + 2 * (len(rows) - 1)
    need_x = max(sum(w for w, _ in row) + 2 * (len(row) - 1) for row in rows)
    return min(BLOCK[1] / need_y, BLOCK[0] / need_x)


@lru_cache(maxsize=32)
def layout(r: float) -> dict[str, tuple[float, float, float, float]]:
    """Footprint (x0, y0, x1, y1) of every feature: rows packed with 2R clearance, centred.

    Raises CadError when the features do not fit the 200 x 200 block with that clearance.
    """
    gap = 2 * r
    rows = [[(fid, *_footprint(fid, r)) for fid in row] for row in ROWS]
    heights = [max(h for _, _, h in row) for row in rows]
    total_h = sum(heights) + gap * (len(rows) - 1)
    if total_h > BLOCK[1]:
        raise CadError(
            f"tool_radius {r} mm: the feature rows need {total_h:.1f} mm along Y with 2R "
            f"clearance, the block has {BLOCK[1]:.0f} mm"
        )
    out: dict[str, tuple[float, float, float, float]] = {}
    y = (BLOCK[1] - total_h) / 2
    for row, h in zip(rows, heights, strict=True):
        total_w = sum(w for _, w, _ in row) + gap * (len(row) - 1)
        if total_w > BLOCK[0]:
            names = ", ".join(fid for fid, _, _ in row)
            raise CadError(
                f"tool_radius {r} mm: the row ({names}) needs {total_w:.1f} mm along X with "
                f"2R clearance, the block has {BLOCK[0]:.0f} mm"
            )
        x = (BLOCK[0] - total_w) / 2
        for fid, w, fh in row:
            y0 = y + (h - fh) / 2
            out[fid] = (x, y0, x + w, y0 + fh)
            x += w + gap
        y += h + gap
    return out


# the largest R the service offers, rounded down to a micrometre so that it stays within
# max_tool_radius() when written out and read back
MAX_TOOL_RADIUS = math.floor(max_tool_radius() * 1e6) / 1e6
