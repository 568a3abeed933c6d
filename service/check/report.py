"""The report of a check: statistics per face, per feature and overall, the verdict and the
worst points, as the report's JSON (docs/contract.md). What is stored beside it is
service.check.stored; the files made from them, service.check.derived; the maps,
service.check.maps."""

from __future__ import annotations

from service import __version__
from service.check.statuses import STATUSES
from service.check.tally import Chunk, Tally


def tally_of(res) -> Tally:
    """The statistics of a check: gathered as its tiles came (a streamed check), or over its
    arrays now, the same way (service.check.tally)."""
    tally = getattr(res, "tally", None)
    if tally is not None:
        return tally
    band = res.params.band
    tally = Tally(res.part.face_features, band.lower, band.upper)
    jj, ii = res.ij[:, 0], res.ij[:, 1]
    tally.add(
        Chunk(jj, ii, res.xs[ii], res.ys[jj], res.z_machined[jj, ii], res.z_nominal, res.e, res.face, res.status,
              res.line, getattr(res, "tool", None))
    )  # fmt: skip
    return tally


def summarize(res, report_id: str | None = None, parameters: dict | None = None) -> dict:
    """The report's JSON (docs/contract.md; api/schemas.py types every field) of a CheckResult
    or a streamed check (service.check.stream)."""
    part = res.part
    band = res.params.band
    tally = tally_of(res)
    n_faces = tally.n_faces
    features = [{"feature": fid, **tally.stats(n_faces + k)} for k, fid in enumerate(tally.feature_ids)]
    faces = [
        {"face": lab.id, "feature": lab.feature, "kind": lab.kind, **tally.stats(k)}
        for k, lab in enumerate(part.part.labels)
    ]
    summary = tally.stats(-1, with_worst=False)
    points = tally.points
    verdict = summary.pop("verdict")
    if verdict == "not_checked":  # the toolpath evidenced nothing: not a certificate
        verdict = "not_certified"
    collisions = list(getattr(res, "collisions", []))
    if collisions:  # the shank or the holder in the part: no certificate, whatever the surface
        verdict = "not_certified"
    failing_features = sorted(
        (f for f in features if f["verdict"] == "not_certified"), key=lambda f: -f["worst_exceedance"]
    )
    failing_faces = sorted((f for f in faces if f["verdict"] == "not_certified"), key=lambda f: -f["worst_exceedance"])
    w = tally.worst
    worst_points = [
        {
            "x": float(w["x"][k]),
            "y": float(w["y"][k]),
            "z_machined": float(w["z_machined"][k]),
            "z_nominal": float(w["z_nominal"][k]),
            "deviation": float(w["e"][k]),
            "exceedance": float(w["over"][k]),
            "face": part.face_ids[w["face"][k]],
            "feature": part.face_features[w["face"][k]],
            "status": STATUSES[w["status"][k]],
            "toolpath_line": int(w["line"][k]),
            "tool": int(w["tool"][k]) if w["tool"][k] >= 0 else None,
        }
        for k in range(len(w.get("over", ())))
    ]
    sources = (parameters or {}).get("tool_sources") or []
    tools = [
        {"index": i, **t.as_json(), "source": sources[i] if i < len(sources) else None,
         "reachability": part.reach_known(t)}
        for i, t in enumerate(getattr(res, "tools", []))
    ]  # fmt: skip
    return {
        "id": report_id,
        "status": "done",
        "progress": 1.0,
        "error": None,
        "verdict": verdict,
        "band": {"lower": band.lower, "upper": band.upper, "source": band.source},
        "part_faces": part.fingerprint(),
        "sign_convention": "deviation e = (M - P) . n with n the outward normal at the nearest nominal point P: "
        "e > 0 is excess (material left), e < 0 is a gouge",
        "parameters": parameters
        if parameters is not None
        else {k: v for k, v in res.params.as_json().items() if k not in ("window", "features")},
        "software": {"name": "millcert", "version": __version__},
        "grid": {
            "x0": float(res.xs[0]),
            "y0": float(res.ys[0]),
            "step": res.params.grid_step,
            "nx": len(res.xs),
            "ny": len(res.ys),
            "points_on_part": points,
        },
        "toolpath": {"points": res.toolpath_points, "segments": res.toolpath_segments},
        "tools": tools,
        "coverage": {
            "region": list(res.params.window) if res.params.window else None,
            "features": list(res.params.features) if res.params.features else None,
            "points": points,
            "evaluated": summary["evaluated"],
            "uncut": summary["uncut"],
            "not_checkable": summary["not_checkable"],
            "share_evaluated": summary["evaluated"] / points if points else 0.0,
        },
        "summary": summary,
        "failing": {"features": [f["feature"] for f in failing_features], "faces": [f["face"] for f in failing_faces]},
        "worst_points": worst_points,
        "rapid_cuts": res.rapid_cuts,
        "collisions": collisions,
        "features": features,
        "faces": faces,
        "timings": {k: round(v, 4) for k, v in res.timings.items()},
    }
