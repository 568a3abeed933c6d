"""Two runs side by side (post v1 against post v2, before and after a CAM change): the same
part on the same grid, point by point from their points.parquet — both verdicts per feature
and face, the points whose status changed or whose deviation moved by more than a threshold,
the largest changes with the toolpath lines on either side, and a map of the difference.

Comparable are reports against the same part (the same exact faces) at the same grid step:
their grid points then coincide, whatever region each checked (only the points both have are
compared, the others counted). Anything else is refused with what differs."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from service.check.statuses import STATUSES
from service.errors import ParameterError

# how bad a status is, to call a change worse or better (unreachable and not_checkable are the
# part's, neither the toolpath's fault nor its credit)
RANK = {"in_band": 0, "unreachable": 0, "not_checkable": 0, "excess": 1, "uncut": 1, "gouge": 2}
LARGEST = 20
MAX_POINTS = 20_000_000  # of each report: a finer grid is compared on a coarser check


def comparable(a: dict[str, Any], b: dict[str, Any]) -> None:
    """ParameterError unless reports a and b (report.json) are of the same part on one grid."""
    pa, pb = a["parameters"].get("part") or {}, b["parameters"].get("part") or {}
    same_part = (a.get("part_faces") == b.get("part_faces")) if a.get("part_faces") and b.get("part_faces") else (
        pa.get("id") == pb.get("id") and pa.get("sha256") == pb.get("sha256")
        and pa.get("tool_radius") == pb.get("tool_radius")
    )  # fmt: skip
    if not same_part:
        what = lambda p: p.get("name") or f"the test part of R = {p.get('tool_radius')} mm"  # noqa: E731
        raise ParameterError(
            "b", f"the reports are against different parts ({what(pa)}, {what(pb)}): no point is shared"
        )
    ga, gb = a["grid"], b["grid"]
    if ga["step"] != gb["step"]:
        raise ParameterError(
            "b", f"the grids differ (step {ga['step']:g} and {gb['step']:g} mm): check both at one step"
        )
    for rep in (a, b):
        if rep["grid"]["points_on_part"] > MAX_POINTS:
            raise ParameterError("b", f"a report of {rep['grid']['points_on_part']:,} points is over the "
                                 f"{MAX_POINTS:,} compared: compare checks at a coarser step")  # fmt: skip


def _points(parquet: Path, x0: float, y0: float, step: float) -> dict[str, Any]:
    import pyarrow.parquet as pq

    t = pq.read_table(parquet, columns=["x", "y", "deviation", "status", "face", "feature", "toolpath_line"])
    x, y = t["x"].to_numpy(), t["y"].to_numpy()
    i = np.rint((x - x0) / step).astype(np.int64)
    j = np.rint((y - y0) / step).astype(np.int64)
    status = t["status"].combine_chunks()
    face = t["face"].combine_chunks()
    feature = t["feature"].combine_chunks()
    e = t["deviation"].to_numpy(zero_copy_only=False)
    return {
        "key": (j + (1 << 30)) * (1 << 31) + (i + (1 << 30)),
        "x": x, "y": y, "e": np.asarray(e, np.float64),
        "status": np.array([STATUSES.index(s) for s in status.dictionary.to_pylist()], np.int8)[
            status.indices.to_numpy()],
        "face": np.asarray(face.indices.to_numpy(zero_copy_only=False)), "faces": face.dictionary.to_pylist(),
        "feature": np.asarray(feature.indices.to_numpy(zero_copy_only=False)),
        "features": feature.dictionary.to_pylist(),
        "line": t["toolpath_line"].to_numpy(),
    }  # fmt: skip


def _side(p: dict[str, Any], k: int) -> dict[str, Any]:
    e = float(p["e"][k])
    return {"e": e if np.isfinite(e) else None, "status": STATUSES[int(p["status"][k])],
            "toolpath_line": int(p["line"][k])}  # fmt: skip


def compare(
    a_folder: Path, b_folder: Path, a_about: dict[str, Any], b_about: dict[str, Any], threshold: float,
    map_png: Path | None = None,
) -> dict[str, Any]:  # fmt: skip
    """The comparison of report b against report a (`*_about`: id, filename, created), with
    `threshold` the |Δe| (mm) over which a point has changed; the difference map to `map_png`."""
    a = json.loads((a_folder / "report.json").read_text())
    b = json.loads((b_folder / "report.json").read_text())
    comparable(a, b)
    g = a["grid"]
    pa = _points(a_folder / "points.parquet", g["x0"], g["y0"], g["step"])
    pb = _points(b_folder / "points.parquet", g["x0"], g["y0"], g["step"])
    _, ia, ib = np.intersect1d(pa["key"], pb["key"], assume_unique=True, return_indices=True)
    sa, sb = pa["status"][ia], pb["status"][ib]
    ea, eb = pa["e"][ia], pb["e"][ib]
    delta = eb - ea  # NaN where either is not evaluated
    moved = np.abs(np.nan_to_num(delta, nan=0.0)) > threshold
    status_changed = sa != sb
    changed = status_changed | moved
    rank = np.array([RANK[s] for s in STATUSES])
    worse, better = rank[sb] > rank[sa], rank[sb] < rank[sa]
    transitions: dict[str, int] = {}
    if status_changed.any():
        pairs, counts = np.unique(np.stack([sa[status_changed], sb[status_changed]], 1), axis=0, return_counts=True)
        transitions = {f"{STATUSES[p]}->{STATUSES[q]}": int(n) for (p, q), n in zip(pairs, counts, strict=True)}

    def grouped(ids_a: np.ndarray, names: list[str], groups_a: list[dict], groups_b: list[dict], key: str):
        by_b = {f[key]: f for f in groups_b}
        count = np.bincount(ids_a[changed], minlength=len(names)) if len(names) else np.zeros(0, int)
        worse_n = np.bincount(ids_a[changed & worse], minlength=len(names)) if len(names) else count
        absd = np.abs(np.nan_to_num(delta, nan=0.0))
        largest = np.zeros(len(names))
        if len(absd):
            np.maximum.at(largest, ids_a, absd)
        index = {n: k for k, n in enumerate(names)}
        out = []
        for f in groups_a:
            k = index.get(f[key])
            other = by_b.get(f[key], {})
            row = {key: f[key], "a": f["verdict"], "b": other.get("verdict"),
                   "changed_points": int(count[k]) if k is not None else 0,
                   "worse_points": int(worse_n[k]) if k is not None else 0,
                   "largest_delta": float(largest[k]) if k is not None else 0.0}  # fmt: skip
            if key == "face":
                row["feature"] = f["feature"]
            out.append(row)
        return out

    features = grouped(pa["feature"][ia], pa["features"], a["features"], b["features"], "feature")
    faces = [
        f
        for f in grouped(pa["face"][ia], pa["faces"], a["faces"], b["faces"], "face")
        if f["changed_points"] or f["a"] != f["b"]
    ]
    absd = np.abs(np.nan_to_num(delta, nan=0.0))
    order = np.argsort(-absd, kind="stable")[: min(LARGEST, int(moved.sum()))]
    flips = np.nonzero(status_changed)[0]
    flips = flips[np.lexsort((-np.nan_to_num(np.abs(eb[flips]), nan=0.0), -(rank[sb[flips]] - rank[sa[flips]])))]

    def point(k: int) -> dict[str, Any]:
        ka, kb = int(ia[k]), int(ib[k])
        d = float(delta[k])
        return {"x": float(pa["x"][ka]), "y": float(pa["y"][ka]), "feature": pa["features"][pa["feature"][ka]],
                "face": pa["faces"][pa["face"][ka]], "a": _side(pa, ka), "b": _side(pb, kb),
                "delta": d if np.isfinite(d) else None}  # fmt: skip

    doc = {
        "a": {**a_about, "verdict": a["verdict"]},
        "b": {**b_about, "verdict": b["verdict"]},
        "verdict_changed": a["verdict"] != b["verdict"],
        "threshold": threshold,
        "grid": {"step": g["step"]},
        "points": {
            "compared": int(len(ia)),
            "only_a": int(len(pa["key"]) - len(ia)),
            "only_b": int(len(pb["key"]) - len(ia)),
            "changed": int(changed.sum()),
            "status_changed": int(status_changed.sum()),
            "worse": int(worse.sum()),
            "better": int(better.sum()),
            "moved": int(moved.sum()),
            "largest_delta": float(absd.max()) if len(absd) else 0.0,
        },
        "transitions": transitions,
        "features": features,
        "faces": faces,
        "largest_changes": [point(int(k)) for k in order],
        "status_changes": [point(int(k)) for k in flips[:LARGEST]],
    }
    if map_png is not None:
        _write_map(map_png, pa, ia, delta, sa, sb, rank, g["step"], threshold, doc)
    return doc


def _write_map(out: Path, pa, ia, delta, sa, sb, rank, step: float, threshold: float, doc) -> None:
    """Two panels over the points both have: Δe = e_b − e_a, and the status changes (worse,
    better)."""
    from matplotlib.colors import ListedColormap, TwoSlopeNorm
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    x, y = pa["x"][ia], pa["y"][ia]
    fig = Figure(figsize=(13, 6), dpi=100)
    fig.suptitle(
        f"{doc['b'].get('filename') or 'b'} against {doc['a'].get('filename') or 'a'}: "
        f"{doc['points']['changed']:,} of {doc['points']['compared']:,} points changed (|Δe| > {threshold:g} mm "
        f"or another status)",
        fontsize=10,
    )
    if len(x) == 0:
        fig.savefig(out)
        return
    i = np.rint((x - x.min()) / step).astype(int)
    j = np.rint((y - y.min()) / step).astype(int)
    shape = (j.max() + 1, i.max() + 1)
    extent = (x.min() - step / 2, x.max() + step / 2, y.min() - step / 2, y.max() + step / 2)
    d = np.full(shape, np.nan)
    d[j, i] = delta
    lim = float(np.nanpercentile(np.abs(delta), 99)) if np.isfinite(delta).any() else threshold
    lim = max(lim, threshold, 1e-6)
    ax = fig.add_subplot(1, 2, 1)
    im = ax.imshow(d, origin="lower", extent=extent, cmap="RdBu", norm=TwoSlopeNorm(0, -lim, lim),
                   interpolation="nearest")  # fmt: skip
    ax.set_title("Δe = e_b − e_a (mm): > 0 more material left in b, < 0 deeper", fontsize=9)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    fig.colorbar(im, ax=ax, shrink=0.8, extend="both")
    s = np.full(shape, np.nan)
    change = np.where(rank[sb] > rank[sa], 2, np.where(rank[sb] < rank[sa], 1, np.where(sa != sb, 3, 0)))
    s[j, i] = change
    colours = ["#e6e8eb", "#3a9d5d", "#d62728", "#f2c744"]
    ax = fig.add_subplot(1, 2, 2)
    ax.imshow(s, origin="lower", extent=extent, cmap=ListedColormap(colours), vmin=-0.5, vmax=3.5,
              interpolation="nearest")  # fmt: skip
    ax.set_title("status changes", fontsize=9)
    ax.set_xlabel("x (mm)")
    counts = [int((change == k).sum()) for k in range(4)]
    labels = ["same status", "better in b", "worse in b", "other status, neither worse nor better"]
    ax.legend(handles=[Patch(color=c, label=f"{t} ({n:,})") for c, t, n in zip(colours, labels, counts, strict=True)],
              loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, fontsize=8, frameon=False)  # fmt: skip
    fig.savefig(out, bbox_inches="tight")
