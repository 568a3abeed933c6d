"""What a measurement report shows beside its tables: the three deviations of every measured
point side by side on the part's top view — e_m (the part, as measured), e_s (the CAM, the
simulated surface) and m = e_m − e_s (the machining process) — and the CSV of every point.

e_m and e_s share the report's map colours (diverging, saturated at the band); m has its own
scale, symmetric about 0 and at least the machine tolerance, the points past the tolerance
ringed in black. The features' footprints are drawn under the points, labelled, so that a
pattern (a drift along X, a servo ripple) reads against the part."""

from __future__ import annotations

import csv
import io
import os
from typing import BinaryIO

import numpy as np

from service.csv_cells import text_cell

CSV_COLUMNS = (
    "label",
    "feature",
    "face",
    "landed_on",
    "x",
    "y",
    "z",
    "e_measured",
    "e_simulated",
    "machine_error",
)


def points_csv(rep: dict) -> str:
    """One row per measured point: its label, planned face and feature, the face it landed on,
    the nominal point (mm), e_m, e_s (empty where the toolpath did not cut) and m."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in rep["points"]:
        w.writerow([text_cell("" if r.get(k) is None else r[k]) for k in CSV_COLUMNS])
    return out.getvalue()


def write_split_maps(rep: dict, path: str | os.PathLike | BinaryIO, footprints: dict[str, tuple] | None = None,
                     title: str = "") -> None:  # fmt: skip
    """PNG: three top views of the measured points, coloured by e_m, e_s and m."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import TwoSlopeNorm
    from matplotlib.patches import Rectangle

    pts = rep["points"]
    x = np.array([p["x"] for p in pts])
    y = np.array([p["y"] for p in pts])

    def values(key: str) -> np.ndarray:
        return np.array([np.nan if p[key] is None else p[key] for p in pts], float)

    lower, upper = rep["band"]["lower"], rep["band"]["upper"]
    tol = rep["machine_tolerance"]
    m = values("machine_error")
    reach = max(tol, float(np.nanmax(np.abs(m))) if np.isfinite(m).any() else tol)
    panels = [
        ("e_m: the part as measured", values("e_measured"), TwoSlopeNorm(0.0, lower, upper), "deviation (mm)", None),
        ("e_s: the toolpath's simulated surface", values("e_simulated"), TwoSlopeNorm(0.0, lower, upper),
         "deviation (mm)", None),
        (f"m = e_m - e_s: the machining process (tolerance ±{tol:g} mm)", m, TwoSlopeNorm(0.0, -reach, reach),
         "machine error (mm)", tol),
    ]  # fmt: skip
    span_x = (np.nanmin(x), np.nanmax(x)) if len(x) else (0, 1)
    span_y = (np.nanmin(y), np.nanmax(y)) if len(y) else (0, 1)
    if footprints:
        span_x = (
            min(span_x[0], min(f[0] for f in footprints.values())),
            max(span_x[1], *(f[2] for f in footprints.values())),
        )
        span_y = (
            min(span_y[0], min(f[1] for f in footprints.values())),
            max(span_y[1], *(f[3] for f in footprints.values())),
        )
    aspect = (span_y[1] - span_y[0]) / max(1e-9, span_x[1] - span_x[0])
    fig, axes = plt.subplots(1, 3, figsize=(21, 6.2 * min(1.6, max(0.5, aspect)) + 1.4))
    size = max(6.0, min(40.0, 12000.0 / max(1, len(pts))))
    for ax, (name, v, norm, label, ring) in zip(axes, panels, strict=True):
        for fid, (x0, y0, x1, y1) in (footprints or {}).items():
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor="#eef0f3", edgecolor="#b8bec6", lw=0.6))
            ax.text(x0 + 0.5, y1 - 0.5, fid, fontsize=6, color="#6b7480", va="top")
        ok = np.isfinite(v)
        sc = ax.scatter(x[ok], y[ok], c=np.clip(v[ok], norm.vmin, norm.vmax), cmap="RdBu", norm=norm, s=size,
                        edgecolors="#8a929c", linewidths=0.3)  # fmt: skip
        if (~ok).any():
            ax.scatter(x[~ok], y[~ok], marker="x", c="#777777", s=size, lw=0.8, label="not cut by the toolpath")
            ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), fontsize=8, frameon=False)
        if ring is not None:
            out = ok & (np.abs(v) > ring)
            ax.scatter(x[out], y[out], facecolors="none", edgecolors="black", s=size * 2.2, lw=0.8)
        cb = fig.colorbar(sc, ax=ax, fraction=0.046, pad=0.02, extend="both")
        cb.set_label(label + ("" if ring is not None else ": > 0 excess, < 0 gouge"))
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_aspect("equal")
        ax.set_xlim(span_x[0] - 2, span_x[1] + 2)
        ax.set_ylim(span_y[0] - 2, span_y[1] + 2)
    v = rep["summary"]["verdicts"]
    fig.suptitle(
        (title + "  " if title else "")
        + f"part {v['part']}, CAM {v['cam']}, process {v['process']}; band [{lower:g}, {upper:g}] mm; "
        + f"{len(pts)} points"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100, format="png")
    plt.close(fig)
