"""The parameters of a probe plan: spacing and counts, the stylus, the moves (light to
import: the command line and the API read them)."""

from __future__ import annotations

from dataclasses import dataclass

from service.errors import ParameterError
from service.fields import check_fields, param


@dataclass(frozen=True)
class PlanParams:
    spacing: float = param(5.0, "distance between measuring points, along and across the passes, mm", gt=0, le=100)
    min_per_feature: int = param(3, "at least this many points on every feature the toolpath touches", ge=0, le=1000)
    min_face_area: float = param(100.0, "a face at least this large (mm²) gets at least one point", ge=0)
    max_points: int = param(2000, "points in the plan at most", ge=1, le=100_000)
    tip_diameter: float = param(2.0, "stylus tip (ruby) diameter, mm", gt=0, le=50)
    shaft_diameter: float = param(1.4, "stylus shaft diameter (not above the tip's), mm", gt=0, le=50)
    stylus_length: float = param(30.0, "from the tip centre to the probe head, mm", gt=0, le=500)
    approach: float = param(2.0, "pre-travel: the approach starts this far from the surface, mm", gt=0, le=50)
    retract: float = param(2.0, "retract along the normal after the touch, mm", gt=0, le=50)
    clearance: float = param(10.0, "moves between points run this high above the part, mm", gt=0, le=500)
    margin: float = param(0.2, "no part of the stylus comes closer to the solid than this on a move, mm", gt=0, le=10)
    contact_tolerance: float = param(
        0.5,
        "a CL point is in contact when its tool is this close to the part (a flat or bull-nose end: "
        "dropped over the point's axis, it stops this close to the point's height), mm",
        gt=0,
    )

    def __post_init__(self) -> None:
        check_fields(self)
        if self.shaft_diameter > self.tip_diameter:
            raise ParameterError("shaft_diameter", "must not be above tip_diameter (a vertical stylus)")
        if self.margin >= self.approach:
            raise ParameterError("margin", "must be below the approach distance")
