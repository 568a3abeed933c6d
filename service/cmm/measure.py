"""Measured points in, and the three-way split (paper §4.2): per planned point, the measured
deviation e_m (the measured point's signed distance to the exact faces), the simulated one
e_s (the toolpath's machined surface along the same normal, service.cmm.simulated) and the
machining process's m = e_m − e_s; statistics and verdicts for the part, the CAM and the
process. And a virtual CMM that measures the simulated surface with a known machine error
and probe noise, for tests and demonstrations.

Measured files, read strictly: DMIS results (`FA(label)=FEAT/POINT,CART,x,y,z,i,j,k` in the
file's `UNITS`), or CSV `label,x,y,z[,i,j,k]` (units given with the request). The points are
surface points (compensated by the DME) or tip centres (compensated here, along the nominal
normal, by the tip radius)."""

from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass

import numpy as np

from service.cmm.dmis import LABEL_PATTERN, NUMBER_PATTERN, statements
from service.errors import ParameterError, ParseError, ParseIssue

INCH = 25.4
_N = NUMBER_PATTERN
_FA = re.compile(rf"FA\(({LABEL_PATTERN})\)=FEAT/POINT,CART,({_N}),({_N}),({_N})(?:,({_N}),({_N}),({_N}))?$", re.I)
_UNITS = re.compile(r"UNITS/(MM|INCH)(?:,ANGDEC|,ANGRAD)?$", re.I)


@dataclass
class Measured:
    points: dict[str, np.ndarray]  # label → (3,) mm
    units: str
    lines: dict[str, int]


def read_measurements(text: str, labels: set[str], units: str | None = None) -> Measured:
    """DMIS results or CSV (told apart by their first line); every label one of `labels`,
    once; every number finite; the units known (the file's, or `units`)."""
    first = text.lstrip().split("\n", 1)[0].strip().upper()
    if first.startswith(("DMISMN/", "FA(", "UNITS/", "$$")):
        return _read_dmis(text, labels, units)
    return _read_csv(text, labels, units)


def _finish(found: dict, lines: dict, units: str | None, issues: list[ParseIssue], fmt: str) -> Measured:
    if units is None:
        issues.append(ParseIssue(1, 1, "units-missing", "the units are not given: UNITS/MM in the file or units="))
    if issues:
        raise ParseError(sorted(issues, key=lambda i: i.line), fmt)
    if not found:
        raise ParseError([ParseIssue(1, 1, "no-points", "no measured point")], fmt)
    scale = INCH if units == "inch" else 1.0
    return Measured({k: np.array(v) * scale for k, v in found.items()}, str(units), lines)


def _take(label: str, values: list[str], line: int, labels: set[str], found: dict, lines: dict, issues: list) -> None:
    label = label.upper()
    if label not in labels:
        issues.append(ParseIssue(line, 1, "unknown-label", f"{label} is not a point of this plan"))
        return
    if label in found:
        issues.append(ParseIssue(line, 1, "duplicate-label", f"{label} measured twice (first on line {lines[label]})"))
        return
    try:
        xyz = [float(v) for v in values[:3]]
    except ValueError:
        issues.append(ParseIssue(line, 1, "bad-number", f"{label}: not numbers: {', '.join(values[:3])[:60]}"))
        return
    if not all(math.isfinite(v) and abs(v) < 1e5 for v in xyz):
        issues.append(ParseIssue(line, 1, "bad-number", f"{label}: a coordinate is not finite or out of range"))
        return
    found[label], lines[label] = xyz, line


def _read_dmis(text: str, labels: set[str], units: str | None) -> Measured:
    issues: list[ParseIssue] = []
    found: dict[str, list[float]] = {}
    lines: dict[str, int] = {}
    file_units = None
    for line, s in statements(text, "dmis-results"):
        up = s.upper()
        if m := _UNITS.match(s):
            file_units = m.group(1).lower()
        elif m := _FA.match(s):
            _take(m.group(1), list(m.groups()[1:4]), line, labels, found, lines, issues)
        elif up.startswith("DMISMN/") or up in ("ENDFIL",) or up.startswith(("FILNAM/", "DMESW/", "MODE/")):
            continue
        elif up.startswith("FA("):
            issues.append(ParseIssue(line, 1, "dmis-result", f"not FA(label)=FEAT/POINT,CART,x,y,z[,i,j,k]: {s[:50]}"))
        else:
            issues.append(ParseIssue(line, 1, "dmis-statement", f"not a statement of a results file: {s[:50]}"))
    if file_units and units and file_units != units:
        issues.append(ParseIssue(1, 1, "units-conflict", f"the file says {file_units}, the request {units}"))
    return _finish(found, lines, file_units or units, issues, "dmis-results")


def _read_csv(text: str, labels: set[str], units: str | None) -> Measured:
    issues: list[ParseIssue] = []
    found: dict[str, list[float]] = {}
    lines: dict[str, int] = {}
    rows = list(csv.reader(io.StringIO(text)))
    if not rows or [c.strip().lower() for c in rows[0][:4]] != ["label", "x", "y", "z"]:
        raise ParseError([ParseIssue(1, 1, "csv-header", "the first line must be label,x,y,z[,i,j,k]")], "csv-results")
    width = len(rows[0])
    if width not in (4, 7):
        raise ParseError([ParseIssue(1, 1, "csv-header", "4 or 7 columns: label,x,y,z[,i,j,k]")], "csv-results")
    for k, row in enumerate(rows[1:], 2):
        if not row or not "".join(row).strip():
            continue
        if len(row) != width:
            issues.append(ParseIssue(k, 1, "csv-columns", f"{len(row)} columns, the header has {width}"))
            continue
        _take(row[0].strip(), [c.strip() for c in row[1:4]], k, labels, found, lines, issues)
    return _finish(found, lines, units, issues, "csv-results")


def surface_points(measured: Measured, P: dict[str, np.ndarray], n: dict[str, np.ndarray], tip_radius: float,
                   reference: str) -> dict[str, np.ndarray]:  # fmt: skip
    """The measured surface points: as given ("surface"), or tip centres moved back by the tip
    radius along the nominal normal ("tip_centre")."""
    if reference not in ("surface", "tip_centre"):
        raise ParameterError("reference", "surface or tip_centre")
    if reference == "surface":
        return measured.points
    return {k: v - tip_radius * n[k] for k, v in measured.points.items()}


FIELDS = ("none", "offset", "thermal", "scale", "servo")


def machine_error(name: str, amount: float, P: np.ndarray, n: np.ndarray, period: float = 20.0) -> np.ndarray:
    """A named machine error field at the nominal points, along their normals, mm: a constant
    offset of the surface; a thermal drift along X (amount per 100 mm from x = 0); a scale
    error of every axis (amount per 100 mm from the origin); a periodic servo pattern along
    X (amplitude, `period` mm)."""
    if name == "none":
        return np.zeros(len(P))
    if name == "offset":
        return np.full(len(P), amount)
    if name == "thermal":
        return amount * P[:, 0] / 100.0
    if name == "scale":
        return (amount / 100.0) * (P * n).sum(axis=1)
    if name == "servo":
        return amount * np.sin(2 * math.pi * P[:, 0] / period)
    raise ParameterError("field", f"one of {', '.join(FIELDS)}")


def virtual_cmm(P: np.ndarray, n: np.ndarray, e_s: np.ndarray, error: np.ndarray, sigma: float,
                seed: int = 0) -> np.ndarray:  # fmt: skip
    """The surface points a CMM would measure on the milled part: the simulated surface along
    each normal, moved by the machine error, plus Gaussian probe noise σ along the normal."""
    noise = np.random.default_rng(seed).normal(0.0, sigma, len(P)) if sigma > 0 else np.zeros(len(P))
    return P + (e_s + error + noise)[:, None] * n


def write_results(labels: list[str], M: np.ndarray, n: np.ndarray, title: str) -> str:
    """A DMIS results file: FA(label)=FEAT/POINT,CART,x,y,z,i,j,k per point (mm)."""
    from service.cmm.dmis import format_number, wrap_statement

    out = [f"DMISMN/'{re.sub(r'[^A-Za-z0-9 _.:-]', '_', title)[:60]}',05.2", "UNITS/MM,ANGDEC"]
    for label, m, v in zip(labels, M, n, strict=True):
        out += wrap_statement(f"FA({label})=FEAT/POINT,CART," + ",".join(format_number(x) for x in (*m, *v)))
    out.append("ENDFIL")
    return "\n".join(out) + "\n"


def split_stats(e_m: np.ndarray, e_s: np.ndarray, m: np.ndarray, lower: float, upper: float, tol: float) -> dict:
    """Statistics of e_m, e_s and m over some points, and the three verdicts."""

    def st(x: np.ndarray) -> dict:
        x = x[np.isfinite(x)]
        if not len(x):
            return {"count": 0, "min": None, "max": None, "mean": None, "rms": None}
        return {
            "count": int(len(x)),
            "min": float(x.min()),
            "max": float(x.max()),
            "mean": float(x.mean()),
            "rms": float(np.sqrt(np.mean(x * x))),
        }

    def within(x: np.ndarray, lo: float, hi: float) -> str:
        x = x[np.isfinite(x)]
        return "not_checked" if not len(x) else ("certified" if ((x >= lo) & (x <= hi)).all() else "not_certified")

    return {
        "measured": st(e_m),
        "simulated": st(e_s),
        "machine": st(m),
        "verdicts": {
            "part": within(e_m, lower, upper),
            "cam": within(e_s, lower, upper),
            "process": within(m, -tol, tol),
        },
    }


def three_way(part, plan: dict, surface: dict[str, np.ndarray], path, tool_radius: float, band: tuple[float, float],
              machine_tolerance: float) -> dict:  # fmt: skip
    """The measurement report of a plan (plan_json) and its measured surface points: per point
    e_m, e_s, m, the face the measured point lands on; per feature and overall their
    statistics and the verdicts of the part, the CAM and the process; the plan's points with no
    measurement, listed."""
    from service.cmm.simulated import simulated_for

    pts = [q for q in plan["points"] if q["label"] in surface]
    missing = [q["label"] for q in plan["points"] if q["label"] not in surface]
    if not pts:
        raise ParameterError("measurements", "no point of the plan was measured")
    P = np.array([q["P"] for q in pts])
    n = np.array([q["n"] for q in pts])
    M = np.array([surface[q["label"]] for q in pts])
    proj = part.projector.project(M)
    e_m = proj.e
    e_s = simulated_for(path, P, n, tool_radius)
    landed_ids = part.face_ids[proj.face]
    off = landed_ids != np.array([q["face"] for q in pts])
    # m compares two deviations of the same point: e_s lies along the planned normal, and so
    # does e_m while the measured point lands on its planned face. One that lands on another
    # face (a gouge deeper than the way to a neighbouring face) has its projection measured
    # from that face: there m takes the measured deviation along the planned normal, the line
    # the stylus probed and e_s was computed on.
    along = ((M - P) * n).sum(axis=1)
    m = np.where(off, along, e_m) - e_s
    lower, upper = band
    rows = []
    for k, q in enumerate(pts):
        landed = str(landed_ids[k])
        rows.append(
            {
                "label": q["label"],
                "feature": q["feature"],
                "face": q["face"],
                "x": float(P[k, 0]),
                "y": float(P[k, 1]),
                "z": float(P[k, 2]),
                "landed_on": landed,
                "off_face": bool(off[k]),
                "e_along_normal": float(along[k]),
                "e_measured": float(e_m[k]),
                "e_simulated": float(e_s[k]) if np.isfinite(e_s[k]) else None,
                "machine_error": float(m[k]) if np.isfinite(m[k]) else None,
            }
        )
    feats = np.array([q["feature"] for q in pts])
    per_feature = [
        {"feature": f, **split_stats(e_m[feats == f], e_s[feats == f], m[feats == f], lower, upper, machine_tolerance)}
        for f in dict.fromkeys(feats.tolist())
    ]
    return {
        "band": {"lower": lower, "upper": upper},
        "machine_tolerance": machine_tolerance,
        "summary": split_stats(e_m, e_s, m, lower, upper, machine_tolerance),
        "features": per_feature,
        "missing": missing,
        "off_face": [r["label"] for r in rows if r["off_face"]],
        "points": rows,
    }
