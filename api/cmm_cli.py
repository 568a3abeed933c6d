"""`millcert cmm simulate` (a virtual CMM) and `millcert measure` (the three-way split): the
command line of the machining-process link, on the folder `millcert probe-plan` writes."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from api.params import add_options, from_options
from service.check.params import CheckRequest

PLAN_SKIP = ("grid_step", "chordal", "scallop", "lower", "upper", "iso_t", "region", "features", "part", "origin")


def _load(args: argparse.Namespace) -> tuple:
    """(nominal part, plan dict, toolpath, tool radius) from a plan folder and its toolpath."""
    from service.check.admission import prepare
    from service.geometry.nominal import nominal_part

    plan = json.loads((Path(args.plan) / "plan.json").read_text())
    path, check = prepare(Path(args.toolpath).read_bytes(), from_options(args, CheckRequest))
    return nominal_part(check.part), plan, path, check.tool_radius


def _simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from service.cmm.measure import machine_error, virtual_cmm, write_results
    from service.cmm.simulated import simulated_for
    from service.errors import MillcertError

    try:
        part, plan, path, radius = _load(args)
        P = np.array([q["P"] for q in plan["points"]])
        n = np.array([q["n"] for q in plan["points"]])
        e_s = simulated_for(path, P, n, radius)
        ok = np.isfinite(e_s)
        M = virtual_cmm(
            P, n, np.where(ok, e_s, 0.0), machine_error(args.field, args.amount, P, n), args.sigma, args.seed
        )
    except (MillcertError, OSError, KeyError, ValueError) as exc:
        print(f"millcert cmm simulate: {exc}", file=sys.stderr)
        return 2
    labels = [q["label"] for q, k in zip(plan["points"], ok, strict=True) if k]
    title = f"virtual CMM: {args.field} {args.amount:g} mm, sigma {args.sigma:g} mm"
    Path(args.out).write_text(write_results(labels, M[ok], n[ok], title))
    print(f"{args.out}: {len(labels)} points measured on the simulated surface ({(~ok).sum()} where it was not cut)")
    return 0


def _measure(args: argparse.Namespace) -> int:
    import numpy as np

    from cad.layout import layout
    from service.check.params import Band
    from service.cmm.maps import points_csv, write_split_maps
    from service.cmm.measure import read_measurements, surface_points, three_way
    from service.errors import MillcertError

    try:
        part, plan, path, radius = _load(args)
        labels = {q["label"] for q in plan["points"]}
        measured = read_measurements(Path(args.results).read_text(), labels, args.results_units)
        P = {q["label"]: np.array(q["P"]) for q in plan["points"]}
        n = {q["label"]: np.array(q["n"]) for q in plan["points"]}
        tip = plan["parameters"]["tip_diameter"] / 2
        surface = surface_points(measured, P, n, tip, args.points)
        band = Band.from_params(args.chordal, args.scallop)
        rep = three_way(part, plan, surface, path, radius, (band.lower, band.upper), args.machine_tolerance)
    except (MillcertError, OSError, KeyError, ValueError) as exc:
        print(f"millcert measure: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "measurement.json").write_text(json.dumps(rep, indent=2))
    (out / "points.csv").write_text(points_csv(rep))
    write_split_maps(rep, out / "maps.png", layout(part.part.params.tool_radius), Path(args.results).name)
    v = rep["summary"]["verdicts"]
    m = rep["summary"]["machine"]
    print(f"part {v['part']}, CAM {v['cam']}, process {v['process']} (machine error rms {m['rms']:.4f} mm)")
    print(f"{len(rep['points'])} points, {len(rep['missing'])} missing, {len(rep['off_face'])} off their face")
    print(out / "measurement.json")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    from service.cmm.measure import FIELDS

    c = sub.add_parser("cmm", help="a virtual CMM: measure the simulated surface with a known machine error")
    cs = c.add_subparsers(dest="cmm_command", required=True)
    s = cs.add_parser("simulate", help="DMIS results of a plan, measured on the simulated surface")
    s.add_argument("plan", help="the folder millcert probe-plan wrote")
    s.add_argument("toolpath", help="the toolpath of the plan")
    s.add_argument("--out", default="results.dmi")
    s.add_argument("--field", choices=FIELDS, default="none", help="the machine error field")
    s.add_argument("--amount", type=float, default=0.01, help="its size, mm (per 100 mm for thermal and scale)")
    s.add_argument("--sigma", type=float, default=0.002, help="probe noise, mm")
    s.add_argument("--seed", type=int, default=0)
    add_options(s, CheckRequest, skip=PLAN_SKIP)
    s.set_defaults(func=_simulate)
    m = sub.add_parser("measure", help="measured points against the plan: part, CAM and machine errors")
    m.add_argument("plan", help="the folder millcert probe-plan wrote")
    m.add_argument("toolpath", help="the toolpath of the plan")
    m.add_argument("results", help="DMIS results or CSV label,x,y,z[,i,j,k]")
    m.add_argument("--out", default="measurement")
    m.add_argument("--points", choices=("surface", "tip_centre"), default="surface", help="what the file's points are")
    m.add_argument("--machine-tolerance", type=float, default=0.01, help="|m| allowed, mm")
    m.add_argument("--results-units", choices=("mm", "inch"), help="the results' units when the file does not say")
    add_options(m, CheckRequest, skip=("grid_step", "lower", "upper", "iso_t", "region", "features", "part", "origin"))
    m.set_defaults(func=_measure)
