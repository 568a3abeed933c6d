"""Reports as a CI gate: JUnit XML (one test suite per toolpath, one test case per feature of
the part, and one each for the tool assembly's collisions and the rapids through material) and
the summary table of a batch.

A feature certified passes; not certified fails, with what failed (the worst exceedance, the
counts of gouge, excess and uncut points, the worst point's line); not checked (no grid point of
it evaluated: left out, or vertical) is skipped. A toolpath the service refused, or whose check
failed, is one test case in error with the problem's detail, so that a build fails on it as on
a regression: a verdict is never better than the evidence.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Entry:
    """One toolpath of a batch: its name, and its report (report.json) or the problem it ended
    with (an RFC 9457 dict), and the seconds it took."""

    name: str
    report: dict[str, Any] | None = None
    problem: dict[str, Any] | None = None
    seconds: float = 0.0
    report_id: str | None = None
    row: dict[str, Any] | None = None  # row_fields of the report, when known without it


def _feature_failure(f: dict[str, Any], report: dict[str, Any]) -> tuple[str, str, str]:
    """(type, message, text) of a feature's failure."""
    worst = next((p for p in report.get("worst_points", []) if p.get("feature") == f["feature"]), None)
    message = (
        f"worst exceedance {f['worst_exceedance']:.4g} mm: {f['gouge']} gouge, {f['excess']} excess, "
        f"{f['uncut']} uncut of {f['evaluated'] + f['uncut']} points"
    )
    lines = [message, f"band [{report['band']['lower']:g}, {report['band']['upper']:g}] mm"]
    if worst is not None:
        lines.append(
            f"worst point ({worst['x']:g}, {worst['y']:g}): deviation {worst['deviation']:.4g} mm, "
            f"{worst['status']}, face {worst['face']}, toolpath line {worst['toolpath_line']}"
        )
    kind = "gouge" if f["gouge"] else "excess" if f["excess"] else "uncut"
    return kind, message, "\n".join(lines)


def _cases(entry: Entry) -> list[ET.Element]:
    classname = f"millcert.{entry.name}"
    if entry.report is None:
        case = ET.Element("testcase", classname=classname, name="toolpath", time=f"{entry.seconds:.3f}")
        p = entry.problem or {}
        detail = str(p.get("detail") or p.get("title") or "not checked")
        err = ET.SubElement(case, "error", message=detail[:300], type=str(p.get("title", "error")))
        err.text = detail + "".join(
            f"\nline {i.get('line')}, column {i.get('column')}: {i.get('message')} [{i.get('code')}]"
            for i in p.get("errors", [])[:50]
        )
        return [case]
    report = entry.report
    out = []
    for f in report["features"]:
        case = ET.Element("testcase", classname=classname, name=f["feature"], time="0")
        if f["verdict"] == "not_certified":
            kind, message, text = _feature_failure(f, report)
            ET.SubElement(case, "failure", message=message, type=kind).text = text
        elif f["verdict"] == "not_checked":
            ET.SubElement(case, "skipped", message="no grid point of this feature was evaluated")
        out.append(case)
    for name, items, what in (
        ("tool assembly", report.get("collisions", []), "the shank or holder enters the part"),
        ("rapid moves", report.get("rapid_cuts", []), "a rapid move removes material"),
    ):
        case = ET.Element("testcase", classname=classname, name=name, time="0")
        if items:
            first = items[0]
            message = f"{what} on {len(items)} line(s); deepest {first['depth']:.4g} mm at line {first['line']}"
            ET.SubElement(case, "failure", message=message, type=name.replace(" ", "-")).text = "\n".join(
                f"line {c['line']}: {c['depth']:.4g} mm" for c in items
            )
        out.append(case)
    if out:
        out[0].set("time", f"{entry.seconds:.3f}")
    return out


def junit_xml(suite: str, entries: list[Entry]) -> str:
    """The JUnit XML document of a batch (or of one check), `suite` its name."""
    root = ET.Element("testsuites", name=suite)
    totals = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}
    seconds = 0.0
    for entry in entries:
        cases = _cases(entry)
        counts = {
            "tests": len(cases),
            "failures": sum(c.find("failure") is not None for c in cases),
            "errors": sum(c.find("error") is not None for c in cases),
            "skipped": sum(c.find("skipped") is not None for c in cases),
        }
        attrs = {"name": entry.name, "time": f"{entry.seconds:.3f}", **{k: str(v) for k, v in counts.items()}}
        ts = ET.SubElement(root, "testsuite", attrs)
        props = ET.SubElement(ts, "properties")
        if entry.report_id:
            ET.SubElement(props, "property", name="report", value=f"/v1/reports/{entry.report_id}")
        if entry.report is not None:
            ET.SubElement(props, "property", name="verdict", value=entry.report["verdict"])
            band = entry.report["band"]
            ET.SubElement(props, "property", name="band", value=f"[{band['lower']:g}, {band['upper']:g}] mm")
        ts.extend(cases)
        for k in totals:
            totals[k] += counts[k]
        seconds += entry.seconds
    for k, v in totals.items():
        root.set(k, str(v))
    root.set("time", f"{seconds:.3f}")
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


SUMMARY_COLUMNS = (
    "name",
    "status",
    "verdict",
    "failing_features",
    "largest_gouge_mm",
    "largest_excess_mm",
    "share_in_band",
    "collisions",
    "rapid_cuts",
    "report",
    "problem",
)


ROW_FIELDS = (
    "verdict", "failing_features", "largest_gouge_mm", "largest_excess_mm", "share_in_band", "collisions", "rapid_cuts",
)  # fmt: skip


def row_fields(report: dict[str, Any] | None) -> dict[str, Any]:
    """What a batch's summary table shows of a report (kept with the report's record when its
    check ends, so that a batch's view reads no report.json)."""
    r = report
    return {
        "verdict": r["verdict"] if r else None,
        "failing_features": list(r["failing"]["features"]) if r else [],
        "largest_gouge_mm": r["summary"]["largest_gouge"] if r else None,
        "largest_excess_mm": r["summary"]["largest_excess"] if r else None,
        "share_in_band": r["summary"]["share_in_band"] if r else None,
        "collisions": len(r.get("collisions", [])) if r else None,
        "rapid_cuts": len(r.get("rapid_cuts", [])) if r else None,
    }


def summary_row(entry: Entry, status: str) -> dict[str, Any]:
    """One line of a batch's summary table."""
    fields = entry.row if entry.row is not None else row_fields(entry.report)
    return {
        "name": entry.name,
        "status": status,
        **{k: fields[k] for k in ROW_FIELDS},
        "report": f"/v1/reports/{entry.report_id}" if entry.report_id else None,
        "problem": (entry.problem or {}).get("detail") if entry.problem else None,
    }
