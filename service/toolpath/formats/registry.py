"""The toolpath formats, named once: per format its reader, writer, media type and file
extension. Detection, the writers, the API's literals and the CLI's choices all come from
here; adding a format is one entry (see docs/architecture.md)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, get_args

from service.errors import ParameterError
from service.toolpath.formats.apt import read_apt, write_apt
from service.toolpath.formats.compensation import CompRadii
from service.toolpath.formats.dialects import DialectName
from service.toolpath.formats.gcode import read_gcode, write_gcode
from service.toolpath.formats.heidenhain import read_heidenhain
from service.toolpath.formats.heidenhain_text import write_heidenhain
from service.toolpath.formats.points import read_csv, read_json, write_csv, write_json
from service.toolpath.model import DEFAULT_LIMITS, Limits, Toolpath

FormatName = Literal["gcode", "heidenhain", "apt", "json", "csv"]
Units = Literal["mm", "inch"]

# the request's parameter that fixes a file's problem, by the problem's code: told with the
# problem (the API's `parameter`, the page's field, the command line's flag)
FIXED_BY = {
    "units-missing": "units",
    "apt-units-missing": "units",
    "units-conflict": "units",
    "format-unknown": "format",
    "format-ambiguous": "format",
    "not-a-toolpath": "format",
    "reference-missing": "reference",
    "tool-undefined": "tools",
    "tool-unsupported": "skip_tools",
    "compensation-radius": "tools",
    "apt-tool-missing": "tool_radius",
    "json-tool-radius": "tool_radius",
    "tool-radius-conflict": "tool_radius",
    "work-offset": "work_offsets",
    "arc-radius-mismatch": "ijk",
}


@dataclass(frozen=True)
class ReadOptions:
    """What a reader may need besides the text; None where the file must say it."""

    units: Units | None = None
    reference: str | None = None  # tip or center; G-code and APT default to the tip
    tool_radius: float | None = None  # mm, for APT files without CUTTER/TLDATA
    chord_tolerance: float = 0.001  # mm: arcs are cut into chords within this
    limits: Limits = DEFAULT_LIMITS
    dialect: DialectName | None = None  # G-code: detected from the file when None
    radii: CompRadii | None = None  # G-code: where G41/G42 take their radius besides the tool comments
    work_offsets: tuple[tuple[int, tuple[float, float, float]], ...] = ()  # G-code: G55… zeros (formats.frames)
    ijk: str = "start"  # G-code: what I J K are measured from (start, end, absolute)


@dataclass(frozen=True)
class Format:
    name: FormatName
    title: str
    media_type: str
    extension: str
    read: Callable[[str, ReadOptions], Toolpath]
    write: Callable[[Toolpath], str]


FORMATS: dict[str, Format] = {
    f.name: f
    for f in (
        Format(
            "gcode",
            "G-code (RS274 / ISO 6983)",
            "text/x-gcode",
            "nc",
            lambda t, o: read_gcode(
                t,
                o.units,
                o.reference or "tip",
                o.chord_tolerance,
                o.limits,
                o.dialect,
                o.radii,
                o.work_offsets,
                o.ijk,
            ),
            write_gcode,
        ),
        Format(
            "heidenhain",
            "Heidenhain conversational (TNC)",
            "text/plain",
            "h",
            lambda t, o: read_heidenhain(t, o.units, o.reference or "tip", o.chord_tolerance, o.limits),
            write_heidenhain,
        ),
        Format(
            "apt",
            "APT CLDATA source",
            "text/plain",
            "aptsource",
            lambda t, o: read_apt(
                t,
                o.units,
                o.reference or "tip",
                o.tool_radius,
                o.chord_tolerance,
                o.limits,
                o.radii.mode if o.radii else None,
                o.radii.wear if o.radii else 0.0,
            ),  # fmt: skip
            write_apt,
        ),
        Format(
            "json",
            "JSON CL points",
            "application/json",
            "json",
            lambda t, o: read_json(t, o.units, o.reference, o.tool_radius, o.limits),
            write_json,
        ),
        Format(
            "csv",
            "CSV CL points",
            "text/csv",
            "csv",
            lambda t, o: read_csv(t, o.units, o.reference, o.limits),
            write_csv,
        ),
    )
}
NAMES: tuple[str, ...] = tuple(FORMATS)
if NAMES != get_args(FormatName):  # the Literal serves type checkers and the OpenAPI document
    raise ImportError(f"FormatName {get_args(FormatName)} disagrees with the registry {NAMES}")


def get(name: str) -> Format:
    """The format of this name, or a ParameterError naming the known ones."""
    try:
        return FORMATS[name]
    except KeyError:
        raise ParameterError("format", f"must be one of {', '.join(NAMES)}, got {name!r}") from None


def write(path: Toolpath, name: str) -> str:
    """The path written in the named format."""
    return get(name).write(path)
