"""Reader speed: lines per second on a 1-million-line finishing program (G-code), with the
same program in APT CLDATA, against a plain `str.split` walk of the same text as the
in-process reference (the floor any reader pays)."""

from __future__ import annotations

import random
import time

from service.toolpath.formats import read_toolpath


def finishing_program(n_lines: int = 1_000_000, seed: int = 1) -> tuple[str, str]:
    rng = random.Random(seed)
    g = ["%", "(millcert bench: zig-zag finishing, 200 points a pass)", "G21 G90 G17", "G0 X0 Y0 Z10"]
    a = ["UNITS/MM", "CUTTER/10,5", "FROM/0,0,10"]
    k = 0
    while len(g) < n_lines:
        y = 0.5 * k
        g.append(f"G1 X0.0000 Y{y:.4f} Z{rng.uniform(-1, 1):.4f} F1200")
        a.append(f"GOTO/0.0000,{y:.4f},{rng.uniform(-1, 1):.4f}")
        for i in range(1, 200):
            z = rng.uniform(-1, 1)
            g.append(f"X{0.5 * i:.4f} Y{y:.4f} Z{z:.4f}")
            a.append(f"GOTO/{0.5 * i:.4f},{y:.4f},{z:.4f}")
        k += 1
    g += ["M30", "%"]
    a.append("FINI")
    return "\n".join(g) + "\n", "\n".join(a) + "\n"


def timed(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    gcode, apt = finishing_program()
    gb, ab = gcode.encode(), apt.encode()
    n_g, n_a = gcode.count("\n"), apt.count("\n")
    floor = timed(lambda: [ln.split() for ln in gcode.split("\n")])
    tg = timed(lambda: read_toolpath(gb, format="gcode"))
    ta = timed(lambda: read_toolpath(ab, format="apt"))
    print(f"reference walk (split lines, split words): {n_g / floor:12,.0f} lines/s")
    print(
        f"G-code reader, {n_g:,} lines ({len(gb) / 1e6:.1f} MB): {n_g / tg:12,.0f} lines/s  "
        f"({tg:.2f} s, {tg / floor:.1f}x the reference walk; goal >= 300,000 lines/s)"
    )
    print(f"APT reader,    {n_a:,} lines ({len(ab) / 1e6:.1f} MB): {n_a / ta:12,.0f} lines/s  ({ta:.2f} s)")


if __name__ == "__main__":
    main()
