"""Reader speed: lines per second on a 1-million-line finishing program (G-code), with the
same program in APT CLDATA, and on a 1-million-line program as a Fanuc post writes it (program
number, G43 H, a G28 retract between operations, arcs, canned drilling cycles), against a plain
`str.split` walk of the same text as the in-process reference (the floor any reader pays)."""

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


def posted_program(n_lines: int = 1_000_000, seed: int = 2) -> str:
    """Operations as a Fanuc post writes them: a finishing pass of G1 blocks with N numbers and
    an arc at each end, then a drilling operation of G83 holes, each started from G28 and G43."""
    rng = random.Random(seed)
    g = ["%", "O1001 (BENCH)", "N10 G90 G94 G17 G49 G40 G80", "N15 G21"]
    n = 20
    while len(g) < n_lines:
        g += [
            f"N{n} G28 G91 Z0.",
            f"N{n + 5} G90",
            f"N{n + 10} T1 M06",
            f"N{n + 15} S8000 M03",
            f"N{n + 20} G00 X0. Y0.",
            f"N{n + 25} G43 Z15. H01",
            f"N{n + 30} G01 Z0. F300.",
        ]
        n += 35
        for k in range(40):
            y = 0.5 * k
            for i in range(1, 120):
                g.append(f"N{n} X{0.5 * i if k % 2 == 0 else 60 - 0.5 * i:.3f} Y{y:.3f} Z{rng.uniform(-1, 0):.4f}")
                n += 5
            g.append(f"N{n} G0{3 - k % 2} X{59.5 if k % 2 == 0 else 0.5:.3f} Y{y + 0.5:.3f} R0.25")
            g.append(f"N{n + 5} G01")
            n += 10
        g += [f"N{n} G00 Z15.", f"N{n + 5} G98 G83 X5. Y5. Z-10. R2. Q3. F100."]
        n += 10
        for h in range(200):
            g.append(f"N{n} X{5 + (h % 20) * 2.5:.3f} Y{5 + (h // 20) * 2.5:.3f}")
            n += 5
        g += [f"N{n} G80", f"N{n + 5} G00 Z15."]
        n += 10
    g += [f"N{n} G28 G91 Z0.", f"N{n + 5} G90", f"N{n + 10} M30", "%"]
    return "\n".join(g) + "\n"


def heidenhain_program(n_lines: int = 1_000_000, seed: int = 3) -> str:
    """A finishing program as a TNC post writes it: numbered L blocks, R0, FMAX retracts, feeds."""
    rng = random.Random(seed)
    h = [
        "0 BEGIN PGM BENCH MM",
        "1 BLK FORM 0.1 Z X+0 Y+0 Z-40",
        "2 BLK FORM 0.2 X+200 Y+200 Z+0",
        "3 TOOL CALL 1 Z S8000",
        "4 L X+0 Y+0 R0 FMAX M3",
        "5 L Z+10 R0 FMAX",
        "6 L Z+0 R0 F300",
    ]
    n = 7
    while len(h) < n_lines:
        h.append(f"{n} L X{rng.uniform(0, 200):+.4f} Y{rng.uniform(0, 200):+.4f} Z{rng.uniform(-1, 0):+.4f}")
        n += 1
    h.append(f"{n} END PGM BENCH MM")
    return "\n".join(h) + "\n"


def subprogram_program(n_lines: int = 1_000_000) -> str:
    """A 1-million-line program as a macro-writing post makes it: passes of literal G1 blocks,
    each pass's depth a macro variable (`#101=[…]`, `Z#101`), every pass ending in `M98 P2000
    L2` to a 10-move subprogram at the end of the file, with a WHILE loop in the subprogram."""
    g = ["%", "O1000 (BENCH SUBPROGRAMS)", "G21 G90 G17", "G0 X0 Y0 Z5", "#100=0"]
    k = 0
    while len(g) < n_lines - 20:
        g += [f"#101=[-0.01*{k % 7}]", f"G90 G0 X0 Y{0.5 * k:.3f} Z0", "G1 Z#101 F1200"]
        g += [f"X{0.5 * i:.3f}" for i in range(1, 150)]
        g.append("M98 P2000 L2")
        k += 1
    g += ["M30", "O2000 (STEP)", "#1=0", "WHILE [#1 LT 5] DO 1", "G91 G1 X0.1", "Y0.01", "#1=#1+1", "END 1", "G90",
          "M99", "%"]  # fmt: skip
    return "\n".join(g) + "\n"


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
    posted = posted_program()
    pb, n_p = posted.encode(), posted.count("\n")
    tp = timed(lambda: read_toolpath(pb, format="gcode", dialect="fanuc"))
    path = read_toolpath(pb, format="gcode", dialect="fanuc")
    print(
        f"G-code as posted (G43, G28, arcs, G83), {n_p:,} lines ({len(pb) / 1e6:.1f} MB): {n_p / tp:12,.0f} lines/s  "
        f"({tp:.2f} s, {len(path):,} CL points; goal >= 300,000 lines/s)"
    )
    subs, newline = subprogram_program().encode(), b"\n"
    ts = timed(lambda: read_toolpath(subs, format="gcode", dialect="fanuc"), repeat=1)
    run = read_toolpath(subs, format="gcode", dialect="fanuc")
    print(
        f"G-code with subprograms and macro variables, {subs.count(newline):,} lines run as {len(run):,} moves: "
        f"{len(run) / ts:12,.0f} blocks/s ({ts:.2f} s; goal: 1 M blocks within 10 s)"
    )
    tnc = heidenhain_program().encode()
    n_h = tnc.count(b"\n")
    th = timed(lambda: read_toolpath(tnc, format="heidenhain"))
    print(
        f"Heidenhain reader, {n_h:,} lines ({len(tnc) / 1e6:.1f} MB): {n_h / th:12,.0f} lines/s  "
        f"({th:.2f} s; goal >= 200,000 lines/s)"
    )


if __name__ == "__main__":
    main()
