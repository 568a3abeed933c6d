"""`millcert` — the command line: build and export the part, check a toolpath, serve."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _build(args: argparse.Namespace) -> int:
    from service import parts

    try:
        files = parts.export_bundle(Path(args.out), args.tool_radius, args.tolerance, args.angle)
    except parts.CadError as exc:
        print(f"millcert build: {exc}", file=sys.stderr)
        return 2
    for f in files:
        print(f)
    return 0


def _check(args: argparse.Namespace) -> int:
    from service.certify import CheckRequest, certify, write_report_folder
    from service.errors import MillcertError, ParseError

    req = CheckRequest(format=args.format, units=args.units, reference=args.reference, tool_radius=args.tool_radius,
                       grid_step=args.grid_step, chordal=args.chordal, scallop=args.scallop, lower=args.lower,
                       upper=args.upper, iso_t=args.iso_t, part_tool_radius=args.part_tool_radius)
    try:
        data = Path(args.toolpath).read_bytes()
    except OSError as exc:
        print(f"millcert check: {exc}", file=sys.stderr)
        return 2
    try:
        result, report = certify(data, req)
    except ParseError as exc:
        print(f"millcert check: {args.toolpath}: {exc.format} is not valid:", file=sys.stderr)
        for issue in exc.issues:
            print(f"  {args.toolpath}:{issue.line}:{issue.column}: {issue.message} [{issue.code}]", file=sys.stderr)
        return 2
    except MillcertError as exc:
        print(f"millcert check: {exc}", file=sys.stderr)
        return 2
    files = write_report_folder(result, report, Path(args.out))
    s = report["summary"]
    print(f"verdict: {report['verdict']}  (band [{report['band']['lower']:g}, {report['band']['upper']:g}] mm, "
          f"{s['evaluated']:,} points: {s['in_band']:,} in band, {s['excess']:,} excess, {s['gouge']:,} gouge, "
          f"{s['unreachable']:,} unreachable, {s['uncut']:,} uncut)")
    for f in report["failing"]["features"]:
        print(f"  fails: {f}")
    for f in files:
        print(f)
    return 0 if report["verdict"] == "certified" else 1


def _toolpath(args: argparse.Namespace) -> int:
    from service.errors import MillcertError
    from service.toolpaths import FORMATS, GenerateParams, toolpath_file

    try:
        params = GenerateParams(technique=args.technique, tool_radius=args.tool_radius, chordal=args.chordal,
                                scallop=args.scallop, reference=args.reference, curvature_aware=not args.flat,
                                step_over=args.step_over, feed=args.feed,
                                window=tuple(args.window) if args.window else None)
        data, n = toolpath_file(params, args.format, args.part_tool_radius)
    except MillcertError as exc:
        print(f"millcert toolpath: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out or f"technique-{args.technique}.{FORMATS[args.format][1]}")
    out.write_bytes(data)
    print(f"{out}: technique {args.technique}, {n:,} CL points ({args.reference}), R {args.tool_radius:g} mm, "
          f"Mt {args.chordal:g} mm, hc {args.scallop:g} mm")
    return 0


def _serve(args: argparse.Namespace) -> int:
    import os

    import uvicorn

    if args.host:
        os.environ["MILLCERT_HOST"] = args.host
    if args.port:
        os.environ["MILLCERT_PORT"] = str(args.port)
    from pydantic import ValidationError

    from api.settings import get_settings

    try:
        settings = get_settings()
    except ValidationError as exc:
        print(f"millcert serve: invalid settings:\n{exc}", file=sys.stderr)
        return 2
    print(f"millcert: serving on http://{settings.host}:{settings.port} (data in {settings.data_dir.resolve()})")
    uvicorn.run("api.main:app", host=settings.host, port=settings.port, log_level="info")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="millcert", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="build the test part and write STEP, STL, feature map and picture")
    b.add_argument("--tool-radius", type=float, default=5.0, help="ball-end tool radius R, mm (default 5)")
    b.add_argument("--out", default="out", help="output folder (default ./out)")
    b.add_argument("--tolerance", type=float, default=0.01, help="STL chordal tolerance, mm")
    b.add_argument("--angle", type=float, default=5.0, help="STL angular tolerance, degrees")
    b.set_defaults(func=_build)
    c = sub.add_parser("check", help="check a toolpath file against the test part and write the report folder")
    c.add_argument("toolpath", help="G-code, APT CLDATA, JSON or CSV CL points")
    c.add_argument("--out", default="report", help="report folder (default ./report)")
    c.add_argument("--format", choices=["gcode", "apt", "json", "csv"], help="detected when absent")
    c.add_argument("--units", choices=["mm", "inch"], help="required where the file does not say")
    c.add_argument("--reference", choices=["tip", "center"], help="CL reference (G-code and APT: tip)")
    c.add_argument("--tool-radius", type=float, help="mm; from the file's CUTTER/TLDATA when absent")
    c.add_argument("--grid-step", type=float, default=0.5, help="Z-buffer grid step, mm (default 0.5)")
    c.add_argument("--chordal", type=float, help="Mt, mm (default 0.01)")
    c.add_argument("--scallop", type=float, help="hc, mm (default 0.01)")
    c.add_argument("--lower", type=float, help="explicit band lower limit, mm")
    c.add_argument("--upper", type=float, help="explicit band upper limit, mm")
    c.add_argument("--iso-t", type=float, help="ISO 1101 profile tolerance t (zone of total width t), mm")
    c.add_argument("--part-tool-radius", type=float, help="R of the test part (default: the tool radius)")
    c.set_defaults(func=_check)
    t = sub.add_parser("toolpath", help="generate a reference toolpath on the test part (the paper's techniques a and b)")
    t.add_argument("--technique", choices=["a", "b"], default="a",
                   help="a: drop-cutter zig-zag (inverse offset); b: offset surfaces CL = CC + R n, no interference check")
    t.add_argument("--format", choices=["gcode", "apt", "json", "csv"], default="gcode", help="default gcode")
    t.add_argument("--out", help="output file (default technique-<a|b>.<ext>)")
    t.add_argument("--tool-radius", type=float, default=5.0, help="ball-end tool radius R, mm (default 5)")
    t.add_argument("--chordal", type=float, default=0.01, help="Mt: chordal deviation along a pass, mm (default 0.01)")
    t.add_argument("--scallop", type=float, default=0.01, help="hc: scallop height between passes, mm (default 0.01)")
    t.add_argument("--reference", choices=["tip", "center"], default="tip", help="CL point written out (default tip)")
    t.add_argument("--flat", action="store_true", help="technique a: the flat step-over everywhere (not curvature-aware)")
    t.add_argument("--step-over", type=float, help="a fixed step-over, mm, instead of one from hc")
    t.add_argument("--feed", type=float, default=1000.0, help="feed rate, mm/min (default 1000)")
    t.add_argument("--window", type=float, nargs=4, metavar=("X0", "Y0", "X1", "Y1"), help="only this XY window, mm")
    t.add_argument("--part-tool-radius", type=float, help="R of the test part (default: the tool radius)")
    t.set_defaults(func=_toolpath)
    s = sub.add_parser("serve", help="run the web service (settings from MILLCERT_* variables)")
    s.add_argument("--host", help="default 127.0.0.1 (MILLCERT_HOST)")
    s.add_argument("--port", type=int, help="default 8000 (MILLCERT_PORT)")
    s.set_defaults(func=_serve)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
