"""The parameters of a check: the numerical tolerances of the checking means, the tolerance
band on the deviation, the check's own parameters and its limits."""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field
from typing import Literal

from cad.layout import MAX_TOOL_RADIUS, MIN_TOOL_RADIUS, TestPartParams
from service.errors import ParameterError
from service.fields import check_fields, param
from service.toolpath.formats.arcs import MIN_CHORD_TOLERANCE
from service.toolpath.formats.dialects import DialectName
from service.toolpath.formats.frames import parse_work_offsets
from service.toolpath.formats.registry import FormatName, Units
from service.toolpath.model import Reference


@dataclass(frozen=True)
class Tolerances:
    """Numerical tolerances of the checking means, each with its reason."""

    # a nominal face is "vertical" for a vertical line below this |n_z| (0.57 deg from
    # vertical): the line meets it at a grazing angle and e is not a check of that face
    not_checkable_nz: float = 0.01
    # reachability: the ball at C = P + R n cannot be there in 3 axes when a ball dropped
    # over C stops more than this above it (it is in the solid, or under an overhang); the
    # slack absorbs the round-off of P, n and the drop (~1e-9)
    reach_slack: float = 1e-7
    # a rapid "removes material" where it goes this much below what the feed moves leave
    rapid_cut: float = 1e-6


TOLERANCES = Tolerances()

# how a check is cut up (and so what its memory is: service.check.cost)
TILE_POINTS = 1 << 21  # grid points of a tile by default (2 million: rows of 1,000 to 10,000 points)
RASTER_POINTS = 1 << 22  # cells of the maps' raster at most (2048 × 2048): the whole grid up to 0.1 mm


@dataclass(frozen=True)
class Band:
    """The tolerance band [lower, upper] on e, mm, and how it was given."""

    lower: float
    upper: float
    source: str  # "cam" (Mt, hc), "explicit", "iso"

    @classmethod
    def from_params(
        cls,
        chordal: float | None = None,
        scallop: float | None = None,
        lower: float | None = None,
        upper: float | None = None,
        iso_t: float | None = None,
    ) -> Band:
        styles = [chordal is not None or scallop is not None, lower is not None or upper is not None, iso_t is not None]
        if sum(styles) > 1:
            raise ParameterError("band", "give the band as chordal/scallop, or lower/upper, or iso_t — one of them")
        for name, v in (
            ("chordal", chordal),
            ("scallop", scallop),
            ("lower", lower),
            ("upper", upper),
            ("iso_t", iso_t),
        ):
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ParameterError(name, f"must be a finite number of mm, got {v!r}")
        if styles[1]:
            if lower is None or upper is None:
                raise ParameterError("lower" if lower is None else "upper", "lower and upper go together")
            if not lower < upper:
                raise ParameterError("lower", f"lower ({lower}) must be below upper ({upper})")
            if lower > 0 or upper < 0:
                raise ParameterError("lower", "the band must contain 0 (the nominal surface)")
            return cls(float(lower), float(upper), "explicit")
        if iso_t is not None:
            if not iso_t > 0:
                raise ParameterError("iso_t", f"must be > 0 mm, got {iso_t}")
            # ISO 1101 profile tolerance: a zone of total width t centred on the nominal
            return cls(-iso_t / 2, iso_t / 2, "iso")
        mt = 0.01 if chordal is None else chordal
        hc = 0.01 if scallop is None else scallop
        if mt < 0:
            raise ParameterError("chordal", f"must be >= 0 mm, got {mt}")
        if hc < 0:
            raise ParameterError("scallop", f"must be >= 0 mm, got {hc}")
        if mt == 0 and hc == 0:
            raise ParameterError("chordal", "chordal and scallop cannot both be 0: the band would be empty")
        # Tournier 1996: respecting Mt and hc keeps the surface within [-Mt, Mt + hc]
        return cls(-float(mt), float(mt + hc), "cam")


@dataclass(frozen=True)
class CheckLimits:
    max_grid_points: int = 110_000_000  # the whole part at 0.02 mm (100 million): memory is the tile's
    max_segments: int = 10_000_000
    # the work a job may ask (service.check.cost.job_cost): grid points, plus the grid cells
    # under the tool along every segment; about 4 min of one worker on the 2-core machine
    # it was measured on (~8e7 cells/s)
    max_cost: float = 2e10
    # the resident memory of a worker on one job (its estimate: service.check.cost)
    max_memory_bytes: int = 6 << 30


TESTPART = "testpart"  # the built-in part's id among the parts (service.runtime.parts keeps the others)


@dataclass(frozen=True)
class PartModel:
    """A customer's part a check is against (service.runtime.parts keeps it): what the check
    needs of it before the part is built, and what the report says of it. `origin` is where
    the program zero is, in model coordinates; `box` is the model's (model coordinates);
    `features` the ids its faces have (known at admission only, not stored with the job)."""

    id: str
    sha256: str  # of model.step: the worker checks against these bytes, or fails the job
    name: str
    box: tuple[float, float, float, float, float, float]
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    features: tuple[str, ...] = ()

    def program_box(self) -> tuple[float, ...]:
        """The box in program coordinates."""
        o = self.origin
        return tuple(v - o[k % 3] for k, v in enumerate(self.box))

    def as_json(self) -> dict:
        return {"id": self.id, "name": self.name, "sha256": self.sha256, "box": list(self.box),
                "origin": list(self.origin)}  # fmt: skip


@dataclass(frozen=True)
class CheckParams:
    """A check as the checking means run it: the tool, the grid, the band, the part."""

    tool_radius: float = param(MISSING, "ball-end tool radius R, mm", gt=0)
    grid_step: float = param(0.5, "Z-buffer grid step, mm", ge=0.001, le=50)
    band: Band = field(default_factory=Band.from_params)
    stock_allowance: float = param(1.0, "stock top above the part's highest point, mm", gt=0)
    part: TestPartParams | PartModel = field(default_factory=TestPartParams)
    window: tuple[float, float, float, float] | None = None  # x0, y0, x1, y1 of the grid, mm
    features: tuple[str, ...] | None = None  # only the points whose nominal face is of these

    def __post_init__(self) -> None:
        check_fields(self)

    def as_json(self) -> dict:
        """The parameters as a report shows them and a stored job keeps them (from_json reads
        them back): plain values only."""
        return {
            "tool_radius": self.tool_radius,
            "grid_step": self.grid_step,
            "band": {"lower": self.band.lower, "upper": self.band.upper, "source": self.band.source},
            "part": self.part.as_json() if isinstance(self.part, PartModel) else {"tool_radius": self.part.tool_radius},
            "stock_allowance": self.stock_allowance,
            "window": list(self.window) if self.window else None,
            "features": list(self.features) if self.features else None,
        }

    @classmethod
    def from_json(cls, d: dict) -> CheckParams:
        return cls(
            tool_radius=d["tool_radius"],
            grid_step=d["grid_step"],
            band=Band(**d["band"]),
            stock_allowance=d["stock_allowance"],
            part=_part_of(d),
            window=tuple(d["window"]) if d.get("window") else None,
            features=tuple(d["features"]) if d.get("features") else None,
        )


def _part_of(d: dict) -> TestPartParams | PartModel:
    """The part of a stored check: a customer's (its id), or the test part of its R."""
    part = d.get("part")
    if part is None:  # (a job stored before the parameters had one form kept the part's R beside them)
        return TestPartParams(d["part_tool_radius"])
    if "id" in part:
        return PartModel(part["id"], part["sha256"], part["name"], tuple(part["box"]), tuple(part["origin"]))
    return TestPartParams(part["tool_radius"])


CutterComp = Literal["control", "wear"]


@dataclass(frozen=True)
class CheckRequest:
    """The parameters of a check as users give them (query parameters and form fields of the
    API, options of `millcert check`): defaults and bounds are these."""

    format: FormatName | None = param(None, "detected when absent")
    units: Units | None = param(None, "required where the file does not say")
    reference: Reference | None = param(None, "CL reference; G-code and APT: tip")
    tool_radius: float | None = param(None, "mm; from the file's CUTTER/TLDATA when absent", gt=0, le=100)
    grid_step: float = param(0.5, "Z-buffer grid step, mm", ge=0.01, le=50)
    chordal: float | None = param(None, "Mt, mm (default 0.01)", ge=0, le=10)
    scallop: float | None = param(None, "hc, mm (default 0.01)", ge=0, le=10)
    lower: float | None = param(None, "explicit band, mm", ge=-10, le=10)
    upper: float | None = param(None, "explicit band, mm", ge=-10, le=10)
    iso_t: float | None = param(None, "ISO 1101 profile tolerance (total width t), mm", gt=0, le=10)
    part: str | None = param(None, "the part to check against: a part's id (POST /v1/parts), or testpart (the default)")
    origin: str | None = param(None, "x,y,z: where the program zero is on the part, in its model's coordinates, mm")
    part_tool_radius: float | None = param(
        None, "R of the test part (default: the tool radius)", ge=MIN_TOOL_RADIUS, le=MAX_TOOL_RADIUS
    )
    chord_tolerance: float = param(
        0.001, "the file's arcs are cut into chords within this, mm", ge=MIN_CHORD_TOLERANCE, le=1
    )
    dialect: DialectName | None = param(
        None, "G-code dialect (fanuc, haas, mach3, linuxcnc, grbl); detected when absent"
    )
    region: str | None = param(None, "x0,y0,x1,y1: certify only this XY window of the part, mm")
    features: str | None = param(None, "comma-separated feature ids: certify only these features")
    tool: str | None = param(
        None, "the cutter of a one-tool file: shape,D[,r] (ball,10 flat,10 bull,10,2 tapered,1,5,30) or JSON"
    )
    tools: str | None = param(
        None, 'JSON tool table for the T numbers of a G-code program: {"1": "flat,10", "2": {...}}'
    )
    cutter_comp: CutterComp | None = param(
        None,
        "G41/G42 in a G-code program: control (the default) compensates the contour by D's tool radius; "
        "wear: the post already offset the path, D holds the wear only",
    )
    comp_wear: float = param(
        0.0, "mm added to every G41/G42 radius (the D register's wear; negative: a smaller radius)", ge=-5, le=5
    )
    ijk: Literal["start", "end", "absolute"] | None = param(
        None,
        "G-code arcs: what I J K are measured from before any G90.1/G91.1 — start (RS274, the default), end "
        "(posts for controls that measure them from the end point) or absolute (the centre itself)",
    )
    work_offsets: str | None = param(
        None,
        "JSON: where the zero of each work offset a G-code program selects is, in the part's coordinates, mm: "
        '{"G55": [x, y, z], "G54.1 P2": [...]} (G54 is the part\'s zero unless given)',
    )
    skip_tools: str | None = param(
        None,
        "T numbers whose moves are left out of the check (a tap, a chamfer mill, a spot drill): 3,25; "
        "the report says which and how many",
    )

    def __post_init__(self) -> None:
        check_fields(self)
        skip_numbers(self.skip_tools)
        parse_work_offsets(self.work_offsets)

    def band(self) -> Band:
        return Band.from_params(self.chordal, self.scallop, self.lower, self.upper, self.iso_t)


def skip_numbers(text: str | None) -> set[int]:
    """The T numbers of skip_tools ("3,25", "T3 T25"), each a whole number."""
    if not text:
        return set()
    out = set()
    for tok in text.replace(",", " ").split():
        tok = tok.upper().removeprefix("T")
        if not tok.isdigit() or len(tok) > 6:
            raise ParameterError("skip_tools", f"T numbers separated by commas (3,25), got {text!r}")
        out.add(int(tok))
    return out
