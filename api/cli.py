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
    s = sub.add_parser("serve", help="run the web service (settings from MILLCERT_* variables)")
    s.add_argument("--host", help="default 127.0.0.1 (MILLCERT_HOST)")
    s.add_argument("--port", type=int, help="default 8000 (MILLCERT_PORT)")
    s.set_defaults(func=_serve)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
