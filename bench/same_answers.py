"""Same answers before and after a change: the whole-part reports of techniques a and b and of
a checked-in G-code program, made through the `millcert` command line (whose interface does
not move with the code), kept in a folder and compared with another such folder.

    python bench/same_answers.py record OUT [--src DIR]   # DIR: another checkout (PYTHONPATH)
    python bench/same_answers.py compare A B

The generated toolpath files must be equal byte for byte, report.json equal as JSON but for
its timings, points.csv equal byte for byte (every deviation to 9 decimals)."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent
GRID = "0.25"
CASES = {
    # name: (toolpath command arguments or a checked-in file, check arguments)
    "technique-a": (["toolpath", "--technique", "a", "--format", "gcode"], ["--tool-radius", "5"]),
    "technique-b": (["toolpath", "--technique", "b", "--format", "apt"], ["--tool-radius", "5"]),
    "fanuc-arcs": (HERE / "tests" / "data" / "fanuc_arcs.nc", ["--tool-radius", "5"]),
}
VOLATILE = ("timings",)  # what differs from run to run by nature


def _millcert(args: list[str], src: Path | None) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = str(src)
    return subprocess.run(
        [sys.executable, "-m", "api.cli", *map(str, args)], env=env, cwd=src or HERE, capture_output=True, text=True
    )


def record(out: Path, src: Path | None) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for name, (made, check) in CASES.items():
        t = time.perf_counter()
        if isinstance(made, Path):
            toolpath = made
        else:
            toolpath = out / f"{name}.toolpath"
            r = _millcert([*made, "--out", toolpath], src)
            if r.returncode != 0:
                sys.exit(f"{name}: millcert toolpath failed:\n{r.stderr}")
        r = _millcert(["check", toolpath, *check, "--grid-step", GRID, "--out", out / name], src)
        if r.returncode not in (0, 1):
            sys.exit(f"{name}: millcert check failed:\n{r.stderr}")
        print(f"{name}: {r.stdout.splitlines()[0]}  ({time.perf_counter() - t:.1f} s)")


def _report(folder: Path) -> dict:
    rep = json.loads((folder / "report.json").read_text())
    for key in VOLATILE:
        rep.pop(key, None)
    return rep


def compare(a: Path, b: Path) -> int:
    bad = 0
    for name, (made, _) in CASES.items():
        checks = [
            ("report.json", _report(a / name) == _report(b / name)),
            ("points.csv", (a / name / "points.csv").read_bytes() == (b / name / "points.csv").read_bytes()),
        ]
        if not isinstance(made, Path):
            checks.append(("toolpath", (a / f"{name}.toolpath").read_bytes() == (b / f"{name}.toolpath").read_bytes()))
        for what, same in checks:
            print(f"{name:12} {what:12} {'same' if same else 'DIFFERENT'}")
            bad += not same
    return 1 if bad else 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("out", type=Path)
    r.add_argument("--src", type=Path, help="the checkout to run (default this one)")
    c = sub.add_parser("compare")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    args = p.parse_args()
    if args.cmd == "record":
        record(args.out, args.src.resolve() if args.src else None)
        return 0
    return compare(args.a, args.b)


if __name__ == "__main__":
    sys.exit(main())
