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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="millcert", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="build the test part and write STEP, STL, feature map and picture")
    b.add_argument("--tool-radius", type=float, default=5.0, help="ball-end tool radius R, mm (default 5)")
    b.add_argument("--out", default="out", help="output folder (default ./out)")
    b.add_argument("--tolerance", type=float, default=0.01, help="STL chordal tolerance, mm")
    b.add_argument("--angle", type=float, default=5.0, help="STL angular tolerance, degrees")
    b.set_defaults(func=_build)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
