"""A check's request made checkable without the part, so that it can run where the upload is
read (a reader process, the command line): the toolpath read strictly, its tools resolved,
the parameters validated and the check's cost estimated (refused before it is queued)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict

import numpy as np

from cad.layout import FEATURES, TestPartParams
from service.check.cost import check_cost
from service.check.params import TESTPART, CheckLimits, CheckParams, CheckRequest, PartModel, skip_numbers
from service.check.sanity import sanity_warnings
from service.errors import ParameterError, ParseError, ParseIssue
from service.toolpath.cutters import ball, parse_tool, parse_tool_table, tools_from_comments
from service.toolpath.formats import read_toolpath
from service.toolpath.formats.compensation import CompRadii
from service.toolpath.model import DEFAULT_LIMITS, Limits, Toolpath, tool_indices


def admit(
    data: bytes, req: CheckRequest, limits: Limits = DEFAULT_LIMITS, check_limits: CheckLimits = CheckLimits(),
    model: dict | None = None,
) -> tuple[Toolpath, dict, int]:  # fmt: skip
    """(the toolpath, the job's stored request, its grid points) of a file and a request, or the
    error that refuses them (ParseError, ParameterError, LimitError); `model`: the customer's
    part req.part names (service.runtime.parts.Parts.model)."""
    path, params = prepare(data, req, limits, model)
    n_grid = check_cost(path, params, check_limits)  # known before the part is built
    request_doc = {"check": params.as_json(), "parameters": parameters_of(req, path, params),
                   "warnings": path.warnings[:50]}  # fmt: skip
    return path, request_doc, n_grid


def prepare(
    data: bytes, req: CheckRequest, limits: Limits = DEFAULT_LIMITS, model: dict | None = None
) -> tuple[Toolpath, CheckParams]:
    """Read and validate (the request's own bounds were checked when it was made): raises
    ParseError, ParameterError, LimitError, GeometryError."""
    band = req.band()
    path = read_toolpath(
        data,
        format=req.format,
        units=req.units,
        reference=req.reference,
        tool_radius=req.tool_radius,
        chord_tolerance=req.chord_tolerance,
        limits=limits,
        dialect=req.dialect,
        radii=compensation_radii(req),
        work_offsets=req.work_offsets,
        ijk=req.ijk,
    )
    resolve_tools(path, req, data)
    if path.tools:
        first = path.tools[0]
        if req.tool_radius is not None and abs(first.rho_max - req.tool_radius) > 1e-6:
            raise ParameterError(
                "tool_radius", f"the tool is {first.describe()} (radius {first.rho_max:g} mm): give no other"
            )
        path.tool_radius = first.rho_max
    radius = req.tool_radius if req.tool_radius is not None and not path.tools else path.tool_radius
    if radius is None:
        raise ParameterError("tool_radius", "required: the file does not give its tool (no CUTTER/TLDATA record)")
    if req.tool_radius is None:  # the file's value is held to the bounds of the parameter
        try:
            dataclasses.replace(req, tool_radius=radius)
        except ParameterError as exc:
            raise ParameterError("tool_radius", f"the file's tool: {exc.message}") from None
    part = part_of(req, radius, model)
    params = CheckParams(
        tool_radius=float(radius),
        grid_step=float(req.grid_step),
        band=band,
        part=part,
        window=region_of(req.region),
        features=features_of(req.features, part.features if isinstance(part, PartModel) else None),
    )
    path.warnings[:0] = sanity_warnings(path, params, req.units is not None)  # first: the report keeps 50
    return path, params


def part_of(req: CheckRequest, radius: float, model: dict | None) -> TestPartParams | PartModel:
    """The part a request is against: the test part of R part_tool_radius (default: the tool's),
    or the customer's part `model` that req.part names, placed by req.origin."""
    if req.part in (None, TESTPART):
        if req.origin is not None:
            why = "the test part's program zero is its block's corner: origin is for a customer's part"
            raise ParameterError("origin", why)
        try:
            return TestPartParams(req.part_tool_radius if req.part_tool_radius is not None else radius)
        except ValueError as exc:
            raise ParameterError(
                "part_tool_radius", f"{exc} (give part_tool_radius to check against another part)"
            ) from None
    if model is None or model["id"] != req.part:
        raise ParameterError("part", f"no part {req.part[:40]!r}: give a part's id (GET /v1/parts) or {TESTPART}")
    if req.part_tool_radius is not None:
        raise ParameterError("part_tool_radius", "the test part's only: a customer's part is as its model is")
    return PartModel(
        model["id"], model["sha256"], model["name"], tuple(model["box"]), origin_of(req.origin),
        tuple(model["features"]),
    )  # fmt: skip


def origin_of(text: str | None) -> tuple[float, float, float]:
    """`x,y,z` (mm, model coordinates) as the program zero: three finite numbers within 100 m."""
    if text is None:
        return (0.0, 0.0, 0.0)
    try:
        x, y, z = (float(v) for v in text.split(","))
    except ValueError:
        raise ParameterError("origin", f"give three numbers x,y,z in mm, got {text[:60]!r}") from None
    if not all(math.isfinite(v) and abs(v) <= 1e5 for v in (x, y, z)):
        raise ParameterError("origin", "the numbers must be finite and within 100 m")
    return (x, y, z)


def compensation_radii(req: CheckRequest) -> CompRadii:
    """Where a program's G41/G42 take their radius from the request: its tool table's diameters
    by T number, its one tool (tool=, or tool_radius's ball), cutter_comp and comp_wear."""
    table = parse_tool_table(req.tools) if req.tools else {}
    one = parse_tool(req.tool).diameter if req.tool else 2 * req.tool_radius if req.tool_radius else None
    return CompRadii(tuple((n, t.diameter) for n, t in sorted(table.items())), one, req.comp_wear,
                     req.cutter_comp)  # fmt: skip


def resolve_tools(path: Toolpath, req: CheckRequest, data: bytes) -> None:
    """The cutter of every point: the file's own (APT CUTTER), a G-code program's T numbers
    through the request's tool table or else the post's tool comments, or the request's one
    tool; sets path.tools and path.tool (none of them: one ball of tool_radius, as before).
    A T number nothing defines is a 422 with its line."""
    tool = parse_tool(req.tool) if req.tool else None
    table = parse_tool_table(req.tools) if req.tools else None
    given = "the request's tool (tool=)" if tool is not None else "the request's tool_radius (a ball)"
    if path.tools:
        if tool is not None or table is not None:
            raise ParameterError("tool" if tool else "tools", "the file defines its cutters (CUTTER/TLDATA): give none")
        path.tool_sources = ["the file's CUTTER/TLDATA record"] * len(path.tools)
        return
    calls = path.tool_calls or []
    if not calls:
        if table is not None:
            raise ParameterError("tools", "the program changes no tool (no T… M6): give one tool with tool=")
        if tool is not None:
            path.tools, path.tool = [tool], np.zeros(len(path), np.int64)
        path.tool_sources = [given if tool is not None or req.tool_radius is not None else "the file"]
        return
    scale = 25.4 if path.source_units == "inch" else 1.0
    comments = tools_from_comments(data.decode("utf-8", "replace"), scale) if table is None else {}
    numbers = {n for _, n, _ in calls}
    skip = skip_numbers(req.skip_tools)
    if skip - numbers:
        listed = ", ".join(f"T{n}" for n in sorted(numbers))
        raise ParameterError(
            "skip_tools", f"{', '.join(f'T{n}' for n in sorted(skip - numbers))}: not in the program ({listed})"
        )
    tools: list = []
    sources: list[list[str]] = []
    changes: list[tuple[int, int]] = []
    issues = []
    for first, number, line in calls:
        if number in skip:
            changes.append((first, SKIPPED))
            continue
        found = table.get(number) if table is not None else comments.get(number)
        source = "the request's tools table" if table is not None else "the post's tool comment"
        if isinstance(found, str) and len(numbers) == 1 and tool is not None:
            found = None  # a comment that cannot define the only tool: the request's tool is it
        if found is None and len(numbers) == 1 and (tool is not None or req.tool_radius is not None):
            # one tool in the program: the request's tool is that tool (or its ball of tool_radius)
            found = tool if tool is not None else ball(float(req.tool_radius))  # type: ignore[arg-type]
            source = given
        if found is None and len(numbers) == 1 and table is None:
            # the program's only tool, undescribed: as for a file without any tool
            raise ParameterError(
                "tool_radius",
                f"required: the program's only tool, T{number} (line {line}), has no definition and no tool "
                "comment of the post names it: give tool_radius for a ball, or tool= for another cutter",
            )
        if isinstance(found, str) or found is None:
            why = found or f"T{number} has no definition: give it in the tools table"
            if found is None and table is None:
                why += " (no tool comment of the post names it"
                why += "; tool and tool_radius stand for a program's only tool)"
            why += f"; or skip_tools={number} leaves its moves out of the check"
            issues.append(ParseIssue(line, 1, "tool-undefined" if found is None else "tool-unsupported", why))
            continue
        if found not in tools:
            tools.append(found)
            sources.append([])
        said = f"T{number}: {source}"
        if not any(s.startswith(f"T{number}: ") for s in sources[tools.index(found)]):
            sources[tools.index(found)].append(f"{said} (first called on line {line})")
        changes.append((first, tools.index(found)))
    if issues:
        raise ParseError(issues, path.source_format or "gcode")
    if changes[0][0] > 0:  # moves before the first change: the tool already in the spindle
        before = np.nonzero(~path.rapid[: changes[0][0]])[0]
        if len(before):
            line = int(path.line[before[0]])
            if tool is None:
                raise ParseError(
                    [
                        ParseIssue(
                            line,
                            1,
                            "tool-unknown",
                            "a feed move before the first tool change (T… M6): give the tool in the spindle with tool=",
                        )
                    ],  # fmt: skip
                    path.source_format or "gcode",
                )
            tools.insert(0, tool)
            sources.insert(0, [f"the request's tool (tool=), in the spindle before the first T… M6 (line {line})"])
            changes = [(0, 0)] + [(f, i + 1 if i != SKIPPED else i) for f, i in changes]
    path.tools, path.tool = tools, tool_indices(changes, len(path))
    path.tool_sources = ["; ".join(s) for s in sources]
    if skip:
        _leave_out(path, skip, calls)


SKIPPED = -1  # the tool index of the moves of a skipped tool


def _leave_out(path: Toolpath, skip: set[int], calls: list[tuple[int, int, int]]) -> None:
    """Remove the moves of the skipped tools (a kept move after them starts a new pass: no
    segment joins across them), with one warning per tool saying what was left out."""
    assert path.tool is not None
    keep = path.tool != SKIPPED
    if not keep.any():
        raise ParameterError("skip_tools", "every move of the program is of a skipped tool: nothing left to check")
    said: list[str] = []
    for number in sorted(skip):
        firsts = [f for f, n, _ in calls if n == number]
        mine = np.zeros(len(path), bool)
        for f in firsts:
            nxt = [g for g, _, _ in calls if g > f]
            mine[f : min(nxt) if nxt else len(path)] = True
        mine &= ~keep
        lines = path.line[mine]
        if len(lines):
            said.append(
                f"T{number} left out as asked (skip_tools): {int(mine.sum()):,} moves, lines "
                f"{int(lines.min())}-{int(lines.max())}, not checked"
            )
    path.warnings[:0] = said  # first: the report keeps the first 50 warnings
    after = np.zeros(len(path), bool)
    after[1:] = ~keep[:-1]
    path.breaks = (path.breaks | after)[keep]
    path.points, path.rapid, path.feed, path.line = (
        path.points[keep],
        path.rapid[keep],
        path.feed[keep],
        path.line[keep],
    )
    path.tool = path.tool[keep]
    path.tool_calls = None
    if len(path.breaks):
        path.breaks[0] = True


def region_of(text: str | None) -> tuple[float, float, float, float] | None:
    """`x0,y0,x1,y1` (mm) as a window, checked: four finite numbers, x0 < x1, y0 < y1."""
    if text is None:
        return None
    try:
        x0, y0, x1, y1 = (float(v) for v in text.split(","))
    except ValueError:
        raise ParameterError("region", f"give four numbers x0,y0,x1,y1 in mm, got {text[:60]!r}") from None
    if not all(math.isfinite(v) and abs(v) <= 1e5 for v in (x0, y0, x1, y1)):
        raise ParameterError("region", "the numbers must be finite and within 100 m")
    if not (x0 < x1 and y0 < y1):
        raise ParameterError("region", f"needs x0 < x1 and y0 < y1, got {text[:60]!r}")
    return x0, y0, x1, y1


def features_of(text: str | None, known: tuple[str, ...] | None = None) -> tuple[str, ...] | None:
    """Comma-separated feature ids, each one of the part's (`known`; None: the test part's)."""
    if text is None:
        return None
    ids = list(known) if known is not None else [f.id for f in FEATURES]
    wanted = tuple(dict.fromkeys(f.strip() for f in text.split(",") if f.strip()))
    bad = [f for f in wanted if f not in ids]
    if bad or not wanted:
        listed = ", ".join(ids[:40]) + (f" and {len(ids) - 40} more" if len(ids) > 40 else "")
        raise ParameterError("features", f"unknown feature {bad[0] if bad else '(none)'!r}: one of {listed}")
    return wanted


def parameters_of(req: CheckRequest, path: Toolpath, params: CheckParams) -> dict:
    return {
        **{k: v for k, v in asdict(req).items() if k not in ("part", "origin") or v is not None},
        "format": path.source_format,
        "units": path.source_units,
        "reference": path.reference,
        "dialect": path.dialect,
        "program": path.program,
        "tool_sources": path.tool_sources,
        # where the reading's assumptions came from: the request, or the file (its format by
        # detection, its units as it says them, the format's own CL reference, the dialect its
        # words tell, Fanuc when none does)
        "assumed": {
            "format": "request" if req.format else "detected",
            "units": "request" if req.units else "file",
            "reference": "request" if req.reference else "format",
            "dialect": None if path.dialect is None else "request" if req.dialect else "detected",
        },
        **{k: v for k, v in params.as_json().items() if k not in ("window", "features")},  # coverage has those
    }
