"""What QA files: a report as a printable certificate (PDF, A4). Page one: the verdict, what
was checked (the toolpath file and its SHA-256, the part and the SHA-256 of its exact faces,
the tools, the band and where it came from, the grid, the coverage), the counts, the table per
feature, the report's id, the date and the service's version. Page two: the status and
deviation maps, the worst points with their toolpath lines, the warnings.

Drawn by matplotlib's PDF backend (its text is text: a PDF reader finds and copies it), from
the report's own files: report.json and map.png."""

from __future__ import annotations

import datetime as dt
from pathlib import Path
from typing import Any

A4 = (8.27, 11.69)  # inches
INK, MUTED = "#1d232a", "#66707a"
VERDICT_COLOURS = {"certified": "#1e7d3c", "not_certified": "#b3261e"}
FEATURE_COLUMNS = ("feature", "verdict", "evaluated", "in band", "excess", "gouge", "unreachable", "uncut",
                   "min e", "max e")  # fmt: skip


def _when(seconds: float | None) -> str:
    t = dt.datetime.fromtimestamp(seconds, dt.UTC) if seconds else dt.datetime.now(dt.UTC)
    return t.strftime("%Y-%m-%d %H:%M:%S UTC")


def _part_text(rep: dict[str, Any]) -> list[tuple[str, str]]:
    part = rep["parameters"].get("part") or {}
    rows = []
    if part.get("id"):
        rows.append(("Part", f"{part['name']} (your model, id {part['id']})"))
        rows.append(("Model SHA-256", part["sha256"]))
        o = part.get("origin") or [0, 0, 0]
        rows.append(("Program zero", f"({o[0]:g}, {o[1]:g}, {o[2]:g}) mm in the model's coordinates"))
    else:
        r = part.get("tool_radius", rep["parameters"].get("tool_radius"))
        rows.append(("Part", f"the test part of Thiebaut, Lartigue & Duc (1999), R = {r:g} mm"))
    if rep.get("part_faces"):
        rows.append(("Exact faces SHA-256", rep["part_faces"]))
    return rows


def _band_text(rep: dict[str, Any]) -> str:
    b, p = rep["band"], rep["parameters"]
    if b["source"] == "cam":
        mt = p.get("chordal") if p.get("chordal") is not None else 0.01
        hc = p.get("scallop") if p.get("scallop") is not None else 0.01
        why = f"[−Mt, Mt + hc], Mt = {mt:g} mm, hc = {hc:g} mm"
    elif b["source"] == "iso":
        why = f"ISO 1101 profile tolerance t = {p.get('iso_t'):g} mm"
    else:
        why = "as given"
    return f"[{b['lower']:g}, {b['upper']:g}] mm ({why})"


def certificate_rows(rep: dict[str, Any], about: dict[str, Any]) -> list[tuple[str, str]]:
    """The certificate's facts, in order (label, text)."""
    p, cov, s = rep["parameters"], rep["coverage"], rep["summary"]
    tools = "; ".join(f"{t['description']}" + (f" ({t['source']})" if t.get("source") else "") for t in rep["tools"])
    region = cov.get("region")
    where = f"x {region[0]:g}–{region[2]:g}, y {region[1]:g}–{region[3]:g} mm" if region else "the whole part"
    if cov.get("features"):
        where += ", features " + ", ".join(cov["features"])
    rows = [
        ("Toolpath file", about.get("filename") or "(sent without a name)"),
        ("File SHA-256", about.get("upload_sha256") or "—"),
        ("Read as", f"{p.get('format')}" + (f", {p['dialect']} G-code" if p.get("dialect") else "")
         + f", {p.get('units')}, CL point at the tool {'tip' if p.get('reference') == 'tip' else 'centre'}"),
        *_part_text(rep),
        ("Tools", tools or "—"),
        ("Band", _band_text(rep)),
        ("Grid", f"step {rep['grid']['step']:g} mm over {where}"),
        ("Coverage", f"{cov['evaluated']:,} of {cov['points']:,} grid points judged, {cov['uncut']:,} uncut"),
        ("Points", ", ".join(f"{s[k]:,} {k.replace('_', ' ')}" for k in
                             ("in_band", "excess", "gouge", "unreachable", "uncut", "not_checkable"))),
        ("Largest gouge / excess", f"{s['largest_gouge']:.4g} / {s['largest_excess']:.4g} mm"),
        ("Collisions, rapids in material", f"{len(rep.get('collisions', []))}, {len(rep.get('rapid_cuts', []))}"),
        ("Report", f"{about.get('report_id') or '—'}"),
        ("Checked", f"{_when(about.get('created'))} by millcert {rep['software']['version']}"),
    ]  # fmt: skip
    return rows


def _feature_rows(rep: dict[str, Any]) -> list[list[str]]:
    out = []
    for f in rep["features"]:
        never = f["evaluated"] == 0 and f["uncut"] > 0
        verdict = "never machined" if never else f["verdict"].replace("_", " ")
        extremes = [f"{f['min']:.4f}", f"{f['max']:.4f}"] if f["evaluated"] else ["—", "—"]
        counts = [f"{f[k]:,}" for k in ("evaluated", "in_band", "excess", "gouge", "unreachable", "uncut")]
        out.append([f["feature"], verdict, *counts, *extremes])
    return out


def _page_one(fig, rep: dict[str, Any], about: dict[str, Any]) -> None:
    fig.text(0.07, 0.955, "millcert", fontsize=11, weight="bold", color=INK)
    fig.text(0.07, 0.935, "Certificate of a toolpath check against the exact B-rep", fontsize=10, color=MUTED)
    verdict = rep["verdict"]
    fig.text(0.07, 0.885, verdict.replace("_", " ").upper(), fontsize=26, weight="bold",
             color=VERDICT_COLOURS.get(verdict, INK))  # fmt: skip
    never = {f["feature"] for f in rep["features"] if f["evaluated"] == 0 and f["uncut"] > 0}
    failing = [f for f in rep["failing"]["features"] if f not in never]
    said = ("failing, worst first: " + ", ".join(failing[:8]) + (" …" if len(failing) > 8 else "")) if failing else ""
    if never:
        said += ("; " if said else "") + f"{len(never)} feature(s) never machined"
    if said:
        fig.text(0.07, 0.865, said, fontsize=8, color=MUTED)
    y = 0.835
    for label, text in certificate_rows(rep, about):
        fig.text(0.07, y, label, fontsize=8, color=MUTED)
        for k, chunk in enumerate(_wrap(text, 92)):
            fig.text(
                0.31, y - 0.013 * k, chunk, fontsize=8, color=INK, family="DejaVu Sans Mono" if "SHA" in label else None
            )
        y -= 0.013 * max(1, len(_wrap(text, 92))) + 0.006
    rows = _feature_rows(rep)
    ax = fig.add_axes((0.07, 0.05, 0.86, max(0.05, y - 0.08)))
    ax.axis("off")
    ax.set_title("Per feature (e in mm: > 0 material left, < 0 gouge)", fontsize=9, loc="left", color=INK)
    table = ax.table(cellText=rows, colLabels=FEATURE_COLUMNS, loc="upper left", cellLoc="right", colLoc="right")
    table.auto_set_font_size(False)
    table.set_fontsize(7)
    for (r, c), cell in table.get_celld().items():
        cell.set_edgecolor("#dde2e8")
        cell.set_height(0.9 / max(len(rows) + 1, 14))
        if c in (0, 1):
            cell.get_text().set_horizontalalignment("left")
        if r > 0 and c == 1:
            v = rows[r - 1][1]
            cell.get_text().set_color(VERDICT_COLOURS.get(v.replace(" ", "_"), MUTED))
    table.auto_set_column_width(list(range(len(FEATURE_COLUMNS))))


def _page_two(fig, rep: dict[str, Any], map_png: Path | None) -> None:
    import matplotlib.image as mpimg

    fig.text(0.07, 0.955, "Maps: status of each grid point, signed deviation", fontsize=10, color=INK)
    if map_png is not None and map_png.exists():
        img = mpimg.imread(str(map_png))
        h, w = img.shape[:2]
        width = 0.86
        height = min(0.5, width * h / w * A4[0] / A4[1])
        ax = fig.add_axes((0.07, 0.94 - height, width, height))
        ax.imshow(img)
        ax.axis("off")
        y = 0.92 - height
    else:
        y = 0.9
    worst = rep.get("worst_points", [])[:12]
    if worst:
        fig.text(0.07, y, "Worst points", fontsize=9, color=INK)
        y -= 0.018
        head = f"{'x':>9} {'y':>9} {'e':>9}  {'status':<12} {'line':>7}  face"
        fig.text(0.07, y, head, fontsize=7, family="DejaVu Sans Mono", color=MUTED)
        for w in worst:
            y -= 0.012
            row = (f"{w['x']:9.3f} {w['y']:9.3f} {w['deviation']:9.4f}  {w['status']:<12} "
                   f"{w['toolpath_line']:>7}  {w['face']}")  # fmt: skip
            fig.text(0.07, y, row, fontsize=7, family="DejaVu Sans Mono", color=INK)
        y -= 0.02
    warnings = rep.get("warnings", [])
    fig.text(0.07, y, f"Warnings ({len(warnings)})" if warnings else "No warnings", fontsize=9, color=INK)
    for text in warnings[:12]:
        for k, chunk in enumerate(_wrap(text, 120)):
            y -= 0.012
            fig.text(0.09 if k else 0.07, y, ("" if k else "• ") + chunk, fontsize=7, color=INK)
    if len(warnings) > 12:
        fig.text(0.07, y - 0.014, f"and {len(warnings) - 12} more in report.json", fontsize=7, color=MUTED)


def _wrap(text: str, width: int) -> list[str]:
    import textwrap

    return textwrap.wrap(text, width, break_long_words=True) or [""]


def write_certificate(rep: dict[str, Any], about: dict[str, Any], map_png: Path | None, out: Path) -> None:
    """The certificate of report `rep` (report.json) to `out`; `about`: report_id, filename,
    upload_sha256, created (epoch seconds; none: now)."""
    from matplotlib.backends.backend_pdf import PdfPages
    from matplotlib.figure import Figure

    meta = {"Title": f"millcert certificate {about.get('report_id') or ''}".strip(), "Creator": "millcert",
            "Subject": f"{rep['verdict']}: {about.get('filename') or ''}"}  # fmt: skip
    with PdfPages(out, metadata=meta) as pdf:
        for draw in (lambda f: _page_one(f, rep, about), lambda f: _page_two(f, rep, map_png)):
            fig = Figure(figsize=A4)
            draw(fig)
            fig.text(0.07, 0.02, f"report {about.get('report_id') or '—'} · {_when(about.get('created'))}",
                     fontsize=6, color=MUTED)  # fmt: skip
            pdf.savefig(fig)
