"""`millcert` — the command line: build and export the part, check a toolpath, serve."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from api.params import add_options, from_options
from service.check.params import CheckRequest
from service.toolpath.generate import ToolpathRequest


def _build(args: argparse.Namespace) -> int:
    from cad import catalog as parts

    try:
        files = parts.export_bundle(Path(args.out), args.tool_radius, args.tolerance, args.angle)
    except parts.CadError as exc:
        print(f"millcert build: {exc}", file=sys.stderr)
        return 2
    for f in files:
        print(f)
    return 0


def _check(args: argparse.Namespace) -> int:
    from service.check.certify import certify, write_report_folder
    from service.check.params import CheckRequest
    from service.errors import MillcertError, ParseError

    try:
        req = from_options(args, CheckRequest)
        data = Path(args.toolpath).read_bytes()
    except OSError as exc:
        print(f"millcert check: {exc}", file=sys.stderr)
        return 2
    except MillcertError as exc:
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
    print(
        f"verdict: {report['verdict']}  (band [{report['band']['lower']:g}, {report['band']['upper']:g}] mm, "
        f"{s['evaluated']:,} points: {s['in_band']:,} in band, {s['excess']:,} excess, {s['gouge']:,} gouge, "
        f"{s['unreachable']:,} unreachable, {s['uncut']:,} uncut)"
    )
    for f in report["failing"]["features"]:
        print(f"  fails: {f}")
    for f in files:
        print(f)
    return 0 if report["verdict"] == "certified" else 1


def _toolpath(args: argparse.Namespace) -> int:
    from service.errors import MillcertError
    from service.toolpath.formats import registry
    from service.toolpath.generate import ToolpathRequest, toolpath_file

    try:
        req = from_options(args, ToolpathRequest)
        data, n = toolpath_file(req.generate_params(), req.format, req.part_tool_radius)
    except MillcertError as exc:
        print(f"millcert toolpath: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out or f"technique-{req.technique}.{registry.get(req.format).extension}")
    out.write_bytes(data)
    print(
        f"{out}: technique {req.technique}, {n:,} CL points ({req.reference}), R {req.tool_radius:g} mm, "
        f"Mt {req.chordal:g} mm, hc {req.scallop:g} mm"
    )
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
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s[%(process)d]: %(message)s")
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
    add_options(c, CheckRequest)
    c.set_defaults(func=_check)
    t = sub.add_parser(
        "toolpath", help="generate a reference toolpath on the test part (the paper's techniques a and b)"
    )
    t.add_argument("--out", help="output file (default technique-<a|b>.<ext>)")
    add_options(t, ToolpathRequest)
    t.add_argument(
        "--flat",
        dest="curvature_aware",
        action="store_false",
        help="technique a: the flat step-over everywhere (same as --no-curvature-aware)",
    )
    t.set_defaults(func=_toolpath)
    s = sub.add_parser("serve", help="run the web service (settings from MILLCERT_* variables)")
    s.add_argument("--host", help="default 127.0.0.1 (MILLCERT_HOST)")
    s.add_argument("--port", type=int, help="default 8000 (MILLCERT_PORT)")
    s.set_defaults(func=_serve)
    args = parser.parse_args(argv)
    code: int = args.func(args)
    return code


if __name__ == "__main__":
    sys.exit(main())
