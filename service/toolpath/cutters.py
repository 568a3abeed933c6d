"""The cutters a 3-axis finishing program uses, as the check sees them: a vertical tool whose
cutting end is a solid of revolution, given by its profile — the height h(ρ) of its lowest
surface above the tip at the distance ρ from its axis, for ρ up to the cutting radius.

    ball       (D)                   h = R − √(R² − ρ²)                          ρ ≤ R = D/2
    flat       (D)                   h = 0                                        ρ ≤ R
    bull       (D, corner radius r)  h = 0 for ρ ≤ R − r, r − √(r² − (ρ − R + r)²) up to R
    tapered    (tip radius rt, taper half-angle α, flute length L): a ball of radius rt,
               then the cone tangent to it, h = h_t + (ρ − ρ_t) / tan α, ρ_t = rt cos α,
               up to the flute length
    drill      (D, point angle θ): the point's cone, h = ρ / tan(θ/2), ρ ≤ D/2 (a spot
               drill alike; the chisel edge taken as a point)

Every profile is convex and nondecreasing in ρ: the property the Z-buffer's kernels and
their slow twin rely on (a tool swept along a straight segment is lowest, over a vertical
line, at the minimum of a convex function of the segment's parameter).

A tool also has its shank (diameter, from the top of the flutes) and a holder, a stack of
cylinders and cones; they are what a collision check looks at, not the Z-buffer.

`reference`: a CL point is the tool's tip, or its "centre" — the centre of the ball (ball,
tapered), of the corner's circle (bull: r above the tip), the tip itself (flat).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from cad.kinds import CUTTER_SHAPES, T_CORNER, T_FLAT, T_H_T, T_R, T_REACH, T_RHO_T, T_SHAPE, T_SLOPE, TOOL_ROW
from service.errors import ParameterError

SHAPES = CUTTER_SHAPES  # cad.kinds names them once, for this model and the kernels
MAX_SIZE = 1000.0  # mm: no length of a milling tool or holder is above it


@dataclass(frozen=True)
class HolderPart:
    """One piece of the holder stack, from its bottom: a cylinder (d_bottom == d_top) or a
    cone, `length` mm tall."""

    d_bottom: float
    d_top: float
    length: float


@dataclass(frozen=True)
class Tool:
    shape: str = "ball"
    diameter: float = 10.0  # mm: the cutting diameter (tapered: at the end of the flutes)
    corner_radius: float = 0.0  # bull: r; ball: D/2; flat: 0
    tip_radius: float = 0.0  # tapered: the ball at the tip
    taper_angle: float = 0.0  # tapered: half-angle of the cone, degrees
    point_angle: float = 0.0  # drill, spot drill: the point's included angle, degrees (118, 90)
    flute_length: float = 0.0  # mm; 0: as long as it needs (the Z-buffer looks at the end only)
    shank_diameter: float = 0.0  # mm; 0: the cutting diameter
    holder: tuple[HolderPart, ...] = field(default=())
    stickout: float = 0.0  # mm from the tip to the holder's face (needed with a holder)
    number: int | None = None  # T number, where the file gives one
    name: str = ""

    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> None:
            raise ParameterError(f"tool.{name}", why)

        if self.shape not in SHAPES:
            bad("shape", f"one of {', '.join(SHAPES)}")
        for name in ("diameter", "corner_radius", "tip_radius", "taper_angle", "point_angle", "flute_length",
                     "shank_diameter"):  # fmt: skip
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)) or v < 0:
                bad(name, f"a finite number >= 0, got {v!r}")
            if v > MAX_SIZE and not name.endswith("angle"):
                bad(name, f"at most {MAX_SIZE:g} mm (a milling cutter), got {v:g}")
        if self.shape != "tapered" and not self.diameter > 0:
            bad("diameter", "must be > 0")
        R = self.diameter / 2
        if self.shape == "ball" and self.corner_radius and abs(self.corner_radius - R) > 1e-9 * max(1.0, R):
            bad("corner_radius", f"a ball-end tool's corner radius is D/2 = {R:g} mm")
        if self.shape == "flat" and self.corner_radius:
            bad("corner_radius", "a flat end mill has none (a bull-nose tool has one)")
        if self.shape == "bull" and not 0 < self.corner_radius < R:
            bad("corner_radius", f"a bull-nose tool's corner radius is in (0, D/2 = {R:g}) mm")
        if self.shape == "drill" and not 0 < self.point_angle < 180:
            bad("point_angle", "a drill's point angle is in (0, 180) degrees (118 for a twist drill)")
        if self.shape == "tapered":
            if not self.tip_radius > 0:
                bad("tip_radius", "a tapered ball mill's tip radius must be > 0")
            if not 0 < self.taper_angle < 45:
                bad("taper_angle", "the taper half-angle is in (0, 45) degrees")
            if not self.flute_length > self.tip_radius:
                bad("flute_length", "a tapered tool's flute length must be above its tip radius")
            if self.diameter and abs(self.diameter - 2 * self.rho_max) > 1e-6 * max(1.0, self.diameter):
                bad("diameter", f"the tip, taper and flute length give D = {2 * self.rho_max:.6g} mm")
        for k, part in enumerate(self.holder):
            sizes = (part.d_bottom, part.d_top, part.length)
            if not all(math.isfinite(v) and 0 < v <= MAX_SIZE for v in sizes):
                bad(f"holder[{k}]", f"diameters and length must be in (0, {MAX_SIZE:g}] mm")
        if not math.isfinite(self.stickout) or not 0 <= self.stickout <= MAX_SIZE:
            bad("stickout", f"a finite number in [0, {MAX_SIZE:g}] mm")
        if self.shape == "tapered" and self.rho_max > MAX_SIZE / 2:
            bad("flute_length", f"the taper reaches a diameter of {2 * self.rho_max:g} mm at the flutes' end")
        if self.holder and not self.stickout > max(self.flute_length, self.centre_height):
            bad("stickout", "with a holder, the tool's length out of it (above its flutes) is needed")
        if self.shank_diameter and not self.flute_length:
            bad("flute_length", "a shank starts where the flutes end: give the flute length")

    # the profile -------------------------------------------------------------------------
    @property
    def R(self) -> float:
        return self.rho_max

    @property
    def rho_max(self) -> float:
        """The cutting radius: the farthest the profile reaches from the axis."""
        if self.shape == "tapered":
            a = math.radians(self.taper_angle)
            rho_t, h_t = self.tip_radius * math.cos(a), self.tip_radius * (1 - math.sin(a))
            return rho_t + (self.flute_length - h_t) * math.tan(a)
        return self.diameter / 2

    @property
    def centre_height(self) -> float:
        """How far above the tip a 'centre' CL point is."""
        heights = {"ball": self.diameter / 2, "flat": 0.0, "bull": self.corner_radius, "tapered": self.tip_radius}
        return heights.get(self.shape, 0.0)

    def height(self, rho: float) -> float:
        """h(ρ): the tool's lowest surface above its tip at ρ from the axis; inf past the cut."""
        R = self.rho_max
        if rho > R * (1 + 1e-15) + 1e-15:
            return math.inf
        rho = min(rho, R)
        if self.shape == "ball":
            return R - math.sqrt(max(0.0, R * R - rho * rho))
        if self.shape == "flat":
            return 0.0
        if self.shape == "bull":
            r, r0 = self.corner_radius, R - self.corner_radius
            if rho <= r0:
                return 0.0
            return r - math.sqrt(max(0.0, r * r - (rho - r0) ** 2))
        if self.shape == "drill":
            return rho / math.tan(math.radians(self.point_angle / 2))
        rt, a = self.tip_radius, math.radians(self.taper_angle)
        rho_t = rt * math.cos(a)
        if rho <= rho_t:
            return rt - math.sqrt(max(0.0, rt * rt - rho * rho))
        return rt * (1 - math.sin(a)) + (rho - rho_t) / math.tan(a)

    def row(self) -> np.ndarray:
        """The kernels' description (TOOL_ROW floats, fields named in cad.kinds): shape, R,
        flat radius, corner or tip radius, the cone's start ρ_t and height h_t there, its slope
        1/tan α, the reach ρ_max."""
        R = self.rho_max
        out = np.zeros(TOOL_ROW)
        out[T_SHAPE], out[T_R], out[T_REACH] = SHAPES.index(self.shape), R, R
        if self.shape == "flat":
            out[T_FLAT] = R
        elif self.shape == "bull":
            out[T_FLAT], out[T_CORNER] = R - self.corner_radius, self.corner_radius
        elif self.shape == "ball":
            out[T_CORNER] = R
        elif self.shape == "drill":  # the tapered tool's cone from the axis, with no tip ball
            out[T_SLOPE] = 1 / math.tan(math.radians(self.point_angle / 2))
        else:
            a = math.radians(self.taper_angle)
            out[T_CORNER] = self.tip_radius
            out[T_RHO_T], out[T_H_T] = self.cone_start
            out[T_SLOPE] = 1 / math.tan(a)
        return out

    @property
    def cone_start(self) -> tuple[float, float]:
        """(ρ_t, h_t): where a tapered tool's cone leaves its tip ball, from the axis and above
        the tip (a drill's cone starts at its point: 0, 0)."""
        if self.shape != "tapered":
            return 0.0, 0.0
        a = math.radians(self.taper_angle)
        return self.tip_radius * math.cos(a), self.tip_radius * (1 - math.sin(a))

    @property
    def slope(self) -> float:
        """The cone's rise per mm from the axis (1 / tan α); 0 for a tool without one."""
        if self.shape == "drill":
            return 1 / math.tan(math.radians(self.point_angle / 2))
        if self.shape == "tapered":
            return 1 / math.tan(math.radians(self.taper_angle))
        return 0.0

    def assembly(self) -> list[tuple[str, float, float, float, float]]:
        """What stands above the flutes, as the collision check's primitives: (name, height
        above the tip, r_in, r_out, slope) — a disc of radius r_out at that height (r_in =
        r_out, slope 0), or a cone band from r_in to r_out rising `slope` mm per mm. The
        shank from the flutes up (its diameter, or the cut's), then the holder's stack from
        the stickout: a cylinder is a disc at its bottom; a cone widening upwards is a disc
        at its bottom and the cone band; one narrowing upwards, the disc at its bottom."""
        out: list[tuple[str, float, float, float, float]] = []
        if self.flute_length:
            rs = (self.shank_diameter or 2 * self.rho_max) / 2
            out.append(("shank", self.flute_length, rs, rs, 0.0))
        h = self.stickout
        for k, part in enumerate(self.holder):
            r0, r1 = part.d_bottom / 2, part.d_top / 2
            out.append((f"holder[{k}]", h, r0, r0, 0.0))
            if r1 > r0:
                out.append((f"holder[{k}]", h, r0, r1, part.length / (r1 - r0)))
            h += part.length
        return out

    def describe(self) -> str:
        if self.shape == "bull":
            return f"bull-nose D{self.diameter:g} r{self.corner_radius:g}"
        if self.shape == "tapered":
            return f"tapered ball r{self.tip_radius:g} {self.taper_angle:g}° L{self.flute_length:g}"
        if self.shape == "drill":
            return f"drill D{self.diameter:g} {self.point_angle:g}°"
        return f"{self.shape} D{self.diameter:g}"

    def as_json(self) -> dict:
        out = {"shape": self.shape, "diameter": self.diameter}
        if self.shape == "bull":
            out["corner_radius"] = self.corner_radius
        if self.shape == "tapered":
            out.update(tip_radius=self.tip_radius, taper_angle=self.taper_angle, flute_length=self.flute_length)
        if self.shape == "drill":
            out["point_angle"] = self.point_angle
        for k in ("flute_length", "shank_diameter"):
            if getattr(self, k) and k not in out:
                out[k] = getattr(self, k)
        if self.holder:
            out["holder"] = [{"d_bottom": h.d_bottom, "d_top": h.d_top, "length": h.length} for h in self.holder]
            out["stickout"] = self.stickout
        if self.number is not None:
            out["number"] = self.number
        if self.name:
            out["name"] = self.name
        out["description"] = self.describe()
        return out


def ball(radius: float, number: int | None = None) -> Tool:
    return Tool("ball", 2 * radius, corner_radius=radius, number=number)


def tool_from_json(doc: object, where: str = "tool") -> Tool:
    """A tool from its JSON: {"shape": "bull", "diameter": 10, "corner_radius": 2, ...}."""
    if not isinstance(doc, dict):
        raise ParameterError(where, "a JSON object: {shape, diameter, corner_radius, ...}")
    known = {"shape", "diameter", "corner_radius", "tip_radius", "taper_angle", "point_angle", "flute_length",
             "shank_diameter", "holder", "stickout", "number", "name", "description"}  # fmt: skip
    unknown = set(doc) - known
    if unknown:
        raise ParameterError(where, f"unknown field(s) {', '.join(sorted(unknown))}")
    kw = {k: v for k, v in doc.items() if k not in ("holder", "description")}
    for k, v in kw.items():
        if k in ("shape", "name"):
            if not isinstance(v, str):
                raise ParameterError(f"{where}.{k}", "a string")
        elif k == "number":
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise ParameterError(f"{where}.{k}", "an integer >= 0")
        elif not isinstance(v, (int, float)) or isinstance(v, bool):
            raise ParameterError(f"{where}.{k}", "a number")
    holder = doc.get("holder", [])
    if not isinstance(holder, list):
        raise ParameterError(f"{where}.holder", "a list of {d_bottom, d_top, length}")
    parts = []
    for k, h in enumerate(holder):
        if not isinstance(h, dict) or set(h) - {"d_bottom", "d_top", "length", "diameter"}:
            raise ParameterError(f"{where}.holder[{k}]", "{d_bottom, d_top, length} or {diameter, length}")
        try:
            d0 = float(h.get("d_bottom", h.get("diameter")))  # type: ignore[arg-type]
            d1 = float(h.get("d_top", h.get("diameter")))  # type: ignore[arg-type]
            parts.append(HolderPart(d0, d1, float(h["length"])))
        except (TypeError, KeyError, ValueError):
            raise ParameterError(f"{where}.holder[{k}]", "{d_bottom, d_top, length} or {diameter, length}") from None
    if kw.get("shape", "ball") == "ball" and "corner_radius" not in kw and "diameter" in kw:
        kw["corner_radius"] = float(kw["diameter"]) / 2
    if kw.get("shape") == "tapered" and "diameter" not in kw:
        kw["diameter"] = 0.0  # from the tip, the taper and the flutes
    tool = Tool(**kw, holder=tuple(parts))
    if tool.shape == "tapered" and not tool.diameter:
        tool = Tool(**{**kw, "diameter": 2 * tool.rho_max}, holder=tuple(parts))
    return tool


def tool_from_apt(values: list[float]) -> Tool:
    """APT CUTTER/d[,r[,e,f,a,b,h]] (mm): the seven-parameter cutter, the cases a finishing
    program uses — d, r = d/2: ball; r = 0: flat; 0 < r < d/2: bull-nose (e = d/2 − r, f = r,
    a = 0); a tapered ball (r, a > 0). Others are refused with what they are."""
    d = values[0]
    r = values[1] if len(values) > 1 else 0.0
    e = values[2] if len(values) > 2 else 0.0
    f = values[3] if len(values) > 3 else 0.0
    a = values[4] if len(values) > 4 else 0.0
    h = values[6] if len(values) > 6 else 0.0
    if d <= 0:
        raise ParameterError("CUTTER", f"diameter must be > 0, got {d:g}")
    R = d / 2
    if a:  # a taper: a ball tip of radius r with the cone of half-angle a
        if not r > 0:  # a pointed end: its side makes a with the horizontal, its point 180 − 2a
            return Tool("drill", d, point_angle=180.0 - 2 * a, flute_length=h)
        if not h:
            raise ParameterError("CUTTER", "a tapered cutter needs its flute length h, the seventh number")
        return tool_from_json({"shape": "tapered", "tip_radius": r, "taper_angle": a, "flute_length": h})
    centred = e == 0 and f == 0  # posts write 0, 0 (or nothing) for "the usual"
    if not centred and (abs(e - (R - r)) > 1e-6 * max(1, d) or abs(f - r) > 1e-6 * max(1, d)):
        raise ParameterError("CUTTER", f"e = {e:g}, f = {f:g}: a corner not centred at (d/2 − r, r) is not supported")
    if abs(r - R) <= 1e-6 * max(1.0, d):
        return ball(R)
    if r == 0:
        return Tool("flat", d, flute_length=h)
    if 0 < r < R:
        return Tool("bull", d, corner_radius=r, flute_length=h)
    raise ParameterError("CUTTER", f"corner radius {r:g} is above half the diameter {d:g}")


def tool_from_tldata(values: list[float]) -> Tool:
    """NX's TLDATA/MILL,d,r,length,taper,tip (mm, degrees): a taper makes a tapered ball of
    tip radius r; else the shape follows r as for CUTTER."""
    d, r = values[0], values[1] if len(values) > 1 else 0.0
    length = values[2] if len(values) > 2 else 0.0
    taper = values[3] if len(values) > 3 else 0.0
    if taper:
        return tool_from_apt([d, r, 0.0, r, taper, 0.0, length])
    return tool_from_apt([d, r, 0.0, 0.0, 0.0, 0.0, length])


def parse_tool(spec: str, where: str = "tool") -> Tool:
    """A tool as the request gives it: JSON ({"shape": "bull", "diameter": 10, ...}) or the
    short form shape,D[,r] — ball,10 · flat,10 · bull,10,2 · tapered,rt,angle,flute length."""
    import json

    spec = spec.strip()
    if spec.startswith("{"):
        try:
            doc = json.loads(spec)
        except ValueError as exc:
            raise ParameterError(where, f"not JSON: {exc}") from None
        return tool_from_json(doc, where)
    parts = [p.strip() for p in spec.split(",")]
    try:
        nums = [float(p) for p in parts[1:]]
    except ValueError:
        raise ParameterError(where, f"{spec!r}: shape,D[,r] (ball,10 · flat,10 · bull,10,2 · tapered,1,5,30)") from None
    shape = parts[0].lower()
    forms = {"ball": 1, "flat": 1, "bull": 2, "tapered": 3, "drill": 2}
    if shape not in forms or len(nums) != forms[shape]:
        raise ParameterError(where, f"{spec!r}: shape,D[,r] (ball,10 · flat,10 · bull,10,2 · tapered,1,5,30)")
    if shape == "tapered":
        return tool_from_json(
            {"shape": shape, "tip_radius": nums[0], "taper_angle": nums[1], "flute_length": nums[2]}, where
        )
    doc = {"shape": shape, "diameter": nums[0]}
    if shape == "bull":
        doc["corner_radius"] = nums[1]
    if shape == "drill":
        doc["point_angle"] = nums[1]
    return tool_from_json(doc, where)


def parse_tool_table(spec: str, where: str = "tools") -> dict[int, Tool]:
    """{"1": tool, "2": tool, ...}: T number → tool (each as tool_from_json takes it, or in
    the short form as a string)."""
    import json

    try:
        doc = json.loads(spec)
    except ValueError as exc:
        raise ParameterError(where, f"not JSON: {exc}") from None
    if not isinstance(doc, dict) or not doc:
        raise ParameterError(where, 'a JSON object of T numbers: {"1": {"shape": "flat", "diameter": 10}, ...}')
    table = {}
    for key, val in doc.items():
        if not str(key).isdigit():
            raise ParameterError(where, f"{key!r} is not a tool number")
        at = f"{where}.{key}"
        table[int(key)] = parse_tool(val, at) if isinstance(val, str) else tool_from_json(val, at)
    return table


# the tool list a post writes at the top of a program
_FUSION = re.compile(
    r"\(\s*T(\d+)\s+D=([0-9.]+)\s+CR=([0-9.]+)(?:\s+TAPER=([0-9.]+)DEG)?[^)]*?-\s*([A-Z][A-Z0-9 ]*?)\s*\)", re.I
)
_MASTERCAM = re.compile(r"\(\s*T(\d+)\s*\|\s*([^|)]*?)\s*\|[^)]*?TOOL DIA\.\s*-\s*([0-9.]+)\s*\)", re.I)
# hyperMILL's tool list (`; T626960718 | JJ-T4R0.5-N-ES_H63ZM6L120X / DM=4.01 CR=0.5 TL=145`, and
# the same after `* - ` before each call), in a comment of either format's
_HYPERMILL = re.compile(
    r"^[^\n]*?[;*(]\s*-?\s*T(\d+)\s*\|\s*([^/|\n]*?)\s*/\s*DM=([0-9.]+)\s+CR=([0-9.]+)", re.I | re.M
)


def _shape_of(name: str, d: float, cr: float) -> str | None:
    n = name.upper()
    if "TAPER" in n:
        return "tapered"
    if any(w in n for w in ("DRILL", "TAP", "REAMER", "BORING", "CHAMFER", "THREAD", "ENGRAV", "SPOT")):
        return None
    if "BALL" in n or (cr > 0 and abs(cr - d / 2) <= 1e-6 * max(1.0, d)):
        return "ball"
    if "BULL" in n or "CORNER" in n or "TORUS" in n or 0 < cr < d / 2:
        return "bull"
    if "FLAT" in n or "END MILL" in n or "FACE" in n or cr == 0:
        return "flat"
    return None


def _listed(number: int, name: str, shape: str, d: float, cr: float) -> Tool | str:
    """A post's listed tool (mm) of a known shape, or the reason its sizes make no cutter."""
    try:
        return Tool(shape, d, corner_radius=cr if shape != "flat" else 0.0, number=number, name=name.strip())
    except ParameterError as exc:
        return f"T{number}: {exc.message}"


def tools_from_comments(text: str, scale: float) -> dict[int, Tool | str]:
    """The tools a program's comments describe, by T number — Fusion/HSM's (T1 D=10. CR=2. -
    ZMIN=-5. - BULL NOSE END MILL), hyperMILL's (; T626960718 | NAME / DM=4.01 CR=0.5 TL=145) and
    Mastercam's ( T1 | FLAT END MILL - 6 | ... | TOOL DIA. - 6. ); sizes in the file's units
    (`scale` to mm). A tool that is no milling cutter (a drill, a tap) or whose shape the comment
    does not tell is kept as the reason it cannot be used."""
    out: dict[int, Tool | str] = {}
    for m in _FUSION.finditer(text):
        t, d, cr, taper, name = int(m.group(1)), float(m.group(2)), float(m.group(3)), m.group(4), m.group(5)
        shape = _shape_of(name, d, cr)
        if shape is None and taper and "DRILL" in name.upper() and 0 < float(taper) < 180:
            out.setdefault(t, Tool("drill", d * scale, point_angle=float(taper), number=t, name=name.strip()))
            continue
        if shape is None:
            out.setdefault(t, f"T{t} is a {name.strip().lower()}: not a milling cutter the check simulates")
            continue
        if shape == "tapered" or (taper and float(taper) > 0):
            out.setdefault(
                t,
                f"T{t} ({name.strip()}{f', taper {taper}°' if taper else ''}): a tapered tool needs its flute length, "
                "which no post's comment gives: give a tool table (or tool= for a program's only tool)",
            )
            continue
        out.setdefault(t, _listed(t, name, shape, d * scale, cr * scale))
    for m in _HYPERMILL.finditer(text):
        t, name, d, cr = int(m.group(1)), m.group(2), float(m.group(3)), float(m.group(4))
        shape = _shape_of(name, d, cr)
        if shape is None or shape == "tapered":
            out.setdefault(t, f"T{t} ({name.strip()}): not a milling cutter the check simulates from its list")
            continue
        out.setdefault(t, _listed(t, name, shape, d * scale, cr * scale))
    for m in _MASTERCAM.finditer(text):
        t, name, d = int(m.group(1)), m.group(2), float(m.group(3))
        shape = _shape_of(name, d, -1.0)
        if shape is None or shape == "bull":
            out.setdefault(
                t, f"T{t} ({name.strip()}): its shape or corner radius is not in the comment: give a tool table"
            )
            continue
        out.setdefault(t, Tool(shape, d * scale, corner_radius=d * scale / 2 if shape == "ball" else 0.0, number=t,
                               name=name.strip()))  # fmt: skip
    return out


def diameters_from_comments(text: str, scale: float) -> dict[int, float]:
    """The diameter (mm) of each tool a post's comments describe, whatever its shape: what a
    control's radius compensation (G41/G42 D…) takes of a tool."""
    out: dict[int, float] = {}
    for m in _FUSION.finditer(text):
        out.setdefault(int(m.group(1)), float(m.group(2)) * scale)
    for m in _HYPERMILL.finditer(text):
        out.setdefault(int(m.group(1)), float(m.group(3)) * scale)
    for m in _MASTERCAM.finditer(text):
        out.setdefault(int(m.group(1)), float(m.group(3)) * scale)
    return out
