"""What the reference-toolpath generators take: the technique, the tool, the tolerances and
options (GenerateParams), the limits on what one generation may cost (GenerateLimits), and
the conversion of their CL points into a Toolpath."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Literal, get_args

import numpy as np

from cad.layout import MAX_TOOL_RADIUS, MIN_TOOL_RADIUS
from service.errors import ParameterError
from service.fields import check_fields, param
from service.toolpath.cutters import Tool, tool_from_json
from service.toolpath.formats.registry import FormatName
from service.toolpath.model import REFERENCES, Reference, Toolpath

Technique = Literal["a", "b"]
ToolShape = Literal["ball", "flat", "bull", "tapered", "drill"]
TECHNIQUES: tuple[str, ...] = get_args(Technique)
BASE_SPACING = 0.25  # mm: first sampling along a pass (technique a), or along a plane (b)
MAX_WINDOW = 100_000.0  # mm: a window's coordinates within this (a machine's reach, and then some)


@dataclass(frozen=True)
class GenerateLimits:
    """Limits on one generation, each a guard against a request that would never end."""

    max_cl_points: int = 4_000_000
    max_passes: int = 4000  # technique a: passes at the smallest step-over (hc near 0)
    max_cc_samples: int = 20_000_000  # technique b: UV samples over all faces


def flat_step_over(tool_radius: float, scallop: float, corner_radius: float | None = None) -> float:
    """Step-over leaving a scallop of height hc between passes on a plane: a ball's, or a
    bull-nose's of corner radius r (its flat 2(R - r) and its corners' 2 sqrt(2 r hc - hc^2));
    a flat end's (r = 0) is its diameter."""
    r = tool_radius if corner_radius is None else corner_radius
    h = min(scallop, r)
    return 2.0 * (tool_radius - r) + 2.0 * math.sqrt(max(0.0, 2.0 * r * h - h * h))


def plane_scallop(tool_radius: float, step: float, corner_radius: float | None = None) -> float:
    """The cusp left between passes `step` apart on a plane (the inverse of flat_step_over): a
    ball's R − sqrt(R² − s²/4), a bull-nose's from its corners beyond the flat 2(R − r) (r when
    the corners no longer overlap); a flat end leaves none."""
    r = tool_radius if corner_radius is None else corner_radius
    u = step / 2 - (tool_radius - r)  # how far past the flat each corner must reach
    if u <= 0:
        return 0.0
    return r - math.sqrt(max(r * r - u * u, 0.0))


@dataclass(frozen=True)
class GenerateParams:
    """What a generator needs: the technique, the tool, the tolerances Mt (chordal) and hc
    (scallop) in mm, the CL reference written out, and options."""

    technique: Technique = param(
        "a",
        "a: drop-cutter zig-zag on the exact faces (inverse offset); "
        "b: offset surfaces CL = CC + R n, parametric normal, no interference check",
    )
    tool_radius: float = param(
        5.0, "tool radius R (D/2), mm; a tapered ball's tip radius", ge=MIN_TOOL_RADIUS, le=MAX_TOOL_RADIUS
    )
    tool_shape: ToolShape = param(
        "ball",
        "the cutter: ball, flat, bull (give corner_radius), tapered (taper_angle, flute_length) or drill (point_angle)",
    )
    corner_radius: float = param(0.0, "bull-nose corner radius r, mm (0 < r < R)", ge=0.0, le=MAX_TOOL_RADIUS)
    taper_angle: float = param(0.0, "tapered ball: the taper's half-angle, degrees (0 < a < 45)", ge=0.0, le=45.0)
    flute_length: float = param(0.0, "tapered ball: the flutes' length from the tip, mm", ge=0.0, le=1000.0)
    point_angle: float = param(0.0, "drill: the point's included angle, degrees (118, 90)", ge=0.0, le=180.0)
    chordal: float = param(0.01, "Mt: chordal deviation along a pass, mm", ge=0.0001, le=1)
    scallop: float = param(0.01, "hc: scallop height between passes, mm", ge=0.0001, le=1)
    reference: Reference = param("tip", "the CL point written out")
    curvature_aware: bool = param(
        True, "technique a: step-over fitted to the surface, ball or bull-nose (else the flat one)"
    )
    step_over: float | None = param(
        None, "a fixed step-over, mm, instead of one from hc", ge=0.001, le=2 * MAX_TOOL_RADIUS
    )
    feed: float = param(1000.0, "feed rate, mm/min", gt=0, le=100_000)
    spindle: float = param(10000.0, "spindle speed, rpm (G-code: S… M3 after the tool change)", gt=0, le=100_000)
    coolant: bool = param(True, "coolant on while cutting (G-code: M8 … M9)")
    window: tuple[float, float, float, float] | None = param(None, "x0, y0, x1, y1: only this XY window, mm")

    def __post_init__(self) -> None:
        if self.technique not in TECHNIQUES:
            raise ParameterError("technique", f"must be one of {', '.join(TECHNIQUES)}, got {self.technique!r}")
        if self.reference not in REFERENCES:
            raise ParameterError("reference", f"must be one of {', '.join(REFERENCES)}, got {self.reference!r}")
        if self.tool_shape not in get_args(ToolShape):
            raise ParameterError(
                "tool_shape", f"must be one of {', '.join(get_args(ToolShape))}, got {self.tool_shape!r}"
            )
        check_fields(self)
        if self.tool_shape == "bull" and not 0 < self.corner_radius < self.tool_radius:
            raise ParameterError(
                "corner_radius", f"a bull-nose tool's corner radius is in (0, R = {self.tool_radius:g}) mm"
            )
        if self.tool_shape != "bull" and self.corner_radius:
            raise ParameterError("corner_radius", f"only a bull-nose tool has one (tool_shape is {self.tool_shape})")
        if self.tool_shape != "ball" and self.technique == "b":
            raise ParameterError(
                "tool_shape", "technique b offsets the surfaces by a ball's radius: any other tool takes technique a"
            )
        for name, shape in (("taper_angle", "tapered"), ("flute_length", "tapered"), ("point_angle", "drill")):
            if getattr(self, name) and self.tool_shape != shape:
                raise ParameterError(name, f"only a {shape} tool has one (tool_shape is {self.tool_shape})")
        tool_of(self)  # the tool model's own checks (a tapered tool's angle and flutes, a drill's point)
        if self.scallop >= self.tool_radius:
            raise ParameterError("scallop", "must be below the tool radius")
        if self.step_over is not None and self.step_over > 2 * self.tool_radius:
            raise ParameterError("step_over", f"must lie in [0.001, 2R] mm, got {self.step_over!r}")
        if self.window is not None:
            x0, y0, x1, y1 = self.window
            if not all(math.isfinite(w) and abs(w) <= MAX_WINDOW for w in self.window):
                raise ParameterError("window", f"must be four finite numbers within +-{MAX_WINDOW:g} mm")
            if not (x1 > x0 and y1 > y0):
                raise ParameterError("window", "must be (x0, y0, x1, y1) with x1 > x0 and y1 > y0")


@dataclass(frozen=True)
class ToolpathRequest(GenerateParams):
    """A reference toolpath as users ask for it (API body, web form, `millcert toolpath`): the
    generator's parameters, the file format, and the part it is made on."""

    format: FormatName = param("gcode", "the file format")
    part: str | None = param(None, "the part it is made on: a part's id (POST /v1/parts), or testpart (the default)")
    part_tool_radius: float | None = param(
        None, "R of the test part (default: the tool radius)", ge=MIN_TOOL_RADIUS, le=MAX_TOOL_RADIUS
    )

    def generate_params(self) -> GenerateParams:
        return GenerateParams(**{f.name: getattr(self, f.name) for f in fields(GenerateParams)})


def tool_of(p: GenerateParams) -> Tool:
    """The generator's cutter as the check's tool model."""
    D = 2 * p.tool_radius
    if p.tool_shape == "bull":
        return Tool("bull", D, corner_radius=p.corner_radius, number=1)
    if p.tool_shape == "tapered":
        return tool_from_json({"shape": "tapered", "tip_radius": p.tool_radius, "taper_angle": p.taper_angle,
                               "flute_length": p.flute_length, "number": 1})  # fmt: skip
    if p.tool_shape == "drill":
        return Tool("drill", D, point_angle=p.point_angle, number=1)
    return Tool(p.tool_shape, D, number=1)


def profile_radius(tool: Tool, h: float) -> float:
    """The radius at which the tool's underside stands h above its tip (ρ_max where it never
    does): the profile inverted, by bisection (it is nondecreasing)."""
    lo, hi = 0.0, tool.rho_max
    if tool.height(hi) <= h:
        return hi
    for _ in range(200):
        mid = (lo + hi) / 2
        if tool.height(mid) <= h:
            lo = mid
        else:
            hi = mid
    return lo


def profile_step_over(tool: Tool, scallop: float) -> float:
    """The step-over leaving a cusp of hc between passes on a plane, for any profile: twice the
    radius at which the tool's underside stands hc above its tip (the two passes' profiles
    cross there) — flat_step_over's for a ball or a bull-nose, 2 hc tan α for a drill."""
    return 2 * profile_radius(tool, scallop)


def to_toolpath(pts, rapid, p: GenerateParams, fmt: str) -> Toolpath:
    """CL points of the tool's centre (the ball's, the bull-nose's corner circle's, the
    flat end's tip) into a Toolpath with its reference."""
    n = len(pts)
    tool = tool_of(p)
    if p.reference == "tip":
        pts = pts - np.array([0.0, 0.0, tool.centre_height])
    feed = np.where(rapid, np.nan, p.feed)
    return Toolpath(
        pts,
        rapid,
        feed,
        np.arange(1, n + 1),
        np.zeros(n, bool),
        reference=p.reference,
        tool_radius=p.tool_radius,
        source_format=fmt,
        tools=None if tool.shape == "ball" else [tool],
        tool=None if tool.shape == "ball" else np.zeros(n, np.int64),
        spindle=p.spindle,
        coolant=p.coolant,
    )
