"""RS274 / ISO 6983 G-code reader (Fanuc, Haas, Mach3, LinuxCNC and grbl style) and writer.

Strict: everything the reader does not understand is a `ParseIssue` with line and column —
transforms, subprograms, variables, rotary axes, inverse-time feed,
repeated words, modal-group conflicts, malformed numbers, long lines, unclosed comments —
never skipped, never guessed. A refused block still carries the modal state on (its valid
words apply), so that the list of problems is the list of real problems, not their echoes.

What it takes a program to mean (docs/formats.md):
- arcs (G2/G3, I J K or R, planes G17/G18/G19, helical) cut into chords within
  `chord_tolerance`; canned cycles (service.toolpath.formats.cycles) expanded into moves;
- G43 H: the programmed point is the tool tip (G49 cancels); a program that uses G43 and
  feeds without it active is refused;
- G41/G42 (G41.1/G42.1) … G40: the programmed contour is compensated by the tool's radius as
  LinuxCNC does it (service.toolpath.formats.compensation), D n taking tool n's diameter;
- G54-G59, G59.1-3, G54.1 P n: the work offsets the request gives or G10 L2/L20 sets; G92,
  G52, G92.1/.2/.3: one shift register, as LinuxCNC keeps it;
- G28/G30 (through their intermediate point) and G53 move to machine positions the file does
  not know: the axes they name become unknown, and the path resumes, as a new pass with a
  warning, where the file gives every axis again;
- the program number (`O1001`, `:1234`), tool changes, spindle, coolant, and settings without
  geometry (G187, G5.1, G103, unknown M codes: a warning naming them).
The programmed point is the tool tip unless the caller says it is the ball centre.
"""

from __future__ import annotations

from collections.abc import Iterable

from service.errors import ParseError
from service.toolpath.cutters import ball
from service.toolpath.formats.compensation import CompRadii
from service.toolpath.formats.dialects import DIALECTS, detect_dialect
from service.toolpath.formats.gcode_words import FAST, MAX_NUMBER, PROGRAM_NUMBER, strip_comments
from service.toolpath.formats.interpreter import Reader
from service.toolpath.formats.macros import ExpansionError, expand, needs_expansion
from service.toolpath.formats.sinumerik import prepare
from service.toolpath.formats.text import split_lines
from service.toolpath.model import DEFAULT_LIMITS, Limits, Toolpath


def read_gcode(
    text: str,
    units: str | None = None,
    reference: str = "tip",
    chord_tolerance: float = 0.001,
    limits: Limits = DEFAULT_LIMITS,
    dialect: str | None = None,
    radii: CompRadii | None = None,
    work_offsets: tuple[tuple[int, tuple[float, float, float]], ...] = (),
    ijk: str = "start",
) -> Toolpath:
    """Read G-code text into a Toolpath (mm).

    units : "mm" or "inch" when the caller knows them; the file's G20/G21 must agree.
    dialect : one of DIALECTS, or None to detect it from the file.
    radii : where cutter compensation (G41/G42) takes its radius besides the tool comments.
    work_offsets : ((system key, (x, y, z) mm), …) (service.toolpath.formats.frames): where the
        zero of each work coordinate system the program selects is, in the part's coordinates.
    ijk : what an arc's I J K are measured from before any G90.1/G91.1: "start" (RS274), "end"
        (posts for controls that measure them from the end point), or "absolute" (the centre).
    """
    r = Reader(units, DIALECTS[dialect or detect_dialect(text)], chord_tolerance, limits, len(text), radii, text,
               work_offsets, ijk)  # fmt: skip
    lines = split_lines(text, limits, "gcode")
    source: Iterable[tuple[int, str]] = enumerate(lines, start=1)
    if not r.dialect.sinumerik and needs_expansion(text):  # variables, loops, subprograms: run first
        source = expand(lines, len(text))
    try:
        return _read(r, source, len(lines), reference)
    except ExpansionError as exc:  # the run's problem, after what the reader found before it
        if r.issues.items:
            raise ParseError((r.issues.items + exc.issues)[: limits.max_errors], "gcode") from None
        raise


def _read(r: Reader, source: Iterable[tuple[int, str]], n_lines: int, reference: str) -> Toolpath:
    limits = r.limits
    issues = r.issues
    percent_open = percent_closed = False
    first_content = True
    max_abs = limits.max_abs_coordinate
    cap = r.path.cap
    fast = FAST.fullmatch
    path = r.path
    ax, ay, az = path.x.append, path.y.append, path.z.append
    arap, afeed, aline, abrk = path.rapid.append, path.feed.append, path.line.append, path.brk.append
    for ln, raw in source:
        m = fast(raw)
        if (
            m is not None
            and r.all_known
            and r.scale is not None
            and not r.ended
            and not percent_closed
            and not r.framed
        ):
            g, xs, ys, zs, fs = m.groups()
            mode = r.motion if g is None else (0 if g == "0" else 10)
            if (xs or ys or zs) and (mode == 0 or mode == 10):
                scale = r.scale
                x, y, z = r.pos
                try:
                    if r.absolute:
                        if xs is not None:
                            x = float(xs) * scale
                        if ys is not None:
                            y = float(ys) * scale
                        if zs is not None:
                            z = float(zs) * scale
                    else:
                        if xs is not None:
                            x += float(xs) * scale
                        if ys is not None:
                            y += float(ys) * scale
                        if zs is not None:
                            z += float(zs) * scale
                    f = r.feed if fs is None else float(fs)
                except ValueError:
                    f = -1.0  # not a number: the general reader says where
                if (
                    -max_abs <= x <= max_abs
                    and -max_abs <= y <= max_abs
                    and -max_abs <= z <= max_abs
                    and 0 <= f <= MAX_NUMBER
                ):
                    if g is not None and mode != r.motion:
                        r.cycle_words, r.cycle_initial = {}, None
                        r.base_motion = mode
                    r.feed = f
                    r.motion = mode
                    r.pos = [x, y, z]
                    ax(x)
                    ay(y)
                    az(z)
                    arap(mode == 0)
                    afeed(f * scale)
                    aline(ln)
                    abrk(False)
                    if mode == 10 and not r.tlo and r.uncompensated is None:
                        r.uncompensated = (ln, 1)
                    if len(path.x) > cap:
                        raise path.over(0, ln)
                    continue
        stripped = raw.strip()
        if not stripped:
            continue
        if percent_closed:
            issues.add(ln, raw.find(stripped[0]) + 1, "after-percent", "content after the closing %")
            break
        if stripped[0] == "%":
            if stripped != "%" and not stripped[1:].lstrip().startswith("("):
                issues.add(ln, 2, "percent-line", "a % line holds nothing but %")
            if first_content:
                percent_open = True
            elif percent_open:
                percent_closed = True
            else:
                issues.add(ln, 1, "unmatched-percent", "closing % without an opening % on the first line")
            first_content = False
            continue
        first_content = False
        pm = PROGRAM_NUMBER.match(raw)
        if pm and r.program is None and not len(path) and not any(r.known):
            r.program = pm.group(1) + (f" {pm.group(2)}" if pm.group(2) else "")
            continue
        prepared = None
        if r.dialect.sinumerik:  # comments are ; only: ( ) belong to MSG(), AC(), CYCLE832()
            cut = raw.find(";")
            prepared = prepare(raw if cut < 0 else raw[:cut])
            if not r.sinumerik(ln, prepared):
                continue
            body = prepared.body
        elif "(" in raw or ";" in raw or ")" in raw:
            stripped_body = strip_comments(raw, ln, issues)
            if stripped_body is None:
                continue
            body = stripped_body
        else:
            body = raw
        b = r.tokens(ln, body)
        if b is not None and prepared is not None:
            b.per_word, b.machine, b.cip, b.turns = prepared.per_word, prepared.machine, prepared.cip, prepared.turns
        if prepared is not None and prepared.word_problems:  # said first: the block may stop the read
            for col, code, msg in prepared.word_problems:
                r.issues.add(ln, col, code, msg)
        if b is not None and (b.words or b.gcodes or b.mcodes):
            r.block(b)
        if prepared is not None and (prepared.call is not None or prepared.mcall_off or r.modal_call is not None):
            r.sinumerik_calls(ln, prepared, b is not None and b.has("XYZ"))
    return r.finish(n_lines, percent_open, percent_closed, reference)


# ---------------------------------------------------------------------------- writer


SAFE_ABOVE = 5.0  # mm: a machine-ready program's clearance above its highest CL point
APPROACH = 2.0  # mm: it is rapid down to this above its first point, then fed


def write_gcode(path: Toolpath, digits: int = 4, line_numbers: bool = False, feed: float | None = None) -> str:
    """G-code (G21, G90, G17) of a toolpath: G0 for rapids, G1 for feed moves; a pass break
    is a rapid to the new pass start (so it reads back as a rapid move). Its one tool (or its
    ball of tool_radius) is named in a comment as Fusion/HSM's posts write it, read back. A path
    that says how to start the machine (`spindle`: a reference toolpath) is machine-ready: the
    tool change with its length offset, the spindle and the coolant on, a rapid to the
    clearance height over the first point, down to the approach height and fed to it; at the
    end back to the clearance height, coolant and spindle off, M30."""
    fmt = f"{{:.{digits}f}}"
    out = ["%", "(millcert toolpath, reference " + path.reference + ")"]
    tool = path.tools[0] if path.tools and len(path.tools) == 1 else None
    if tool is None and not path.tools and path.tool_radius:
        tool = ball(path.tool_radius)
    if tool is not None:  # the tool as Fusion/HSM's posts name it, read back
        t = tool
        # (a tapered mill's flute length is in no post's comment: its check needs the tool given)
        kind = {"flat": "FLAT END MILL", "bull": "BULL NOSE END MILL", "ball": "BALL END MILL",
                "tapered": "TAPERED MILL", "drill": "DRILL"}[t.shape]  # fmt: skip
        cr = {"ball": t.diameter / 2, "tapered": t.tip_radius}.get(t.shape, t.corner_radius)
        taper = {"tapered": t.taper_angle, "drill": t.point_angle}.get(t.shape)
        out.append(f"(T1 D={t.diameter:g} CR={cr:g}{f' TAPER={taper:g}DEG' if taper else ''} - {kind})")
    out.append("G21 G90 G17 G40 G49 G54")
    machine = path.spindle is not None and len(path) > 0
    if tool is not None:
        out.append("T1 M6")
    last_mode = None
    last_feed = None
    if machine:
        safe = float(path.points[:, 2].max()) + SAFE_ABOVE
        x0, y0, z0 = path.points[0]
        out.append(f"S{path.spindle:g} M3")
        out.append(f"G0 G43 H1 X{fmt.format(x0)} Y{fmt.format(y0)} Z{fmt.format(safe)}")
        if path.coolant:
            out.append("M8")
        out.append(f"Z{fmt.format(z0 + APPROACH)}")
        f0 = feed if feed is not None else next((f for f in path.feed if f == f), 1000.0)
        out.append(f"G1 Z{fmt.format(z0)} F{f0:g}")
        last_mode, last_feed = "G1", f0
    for i, (p, rapid, brk) in enumerate(zip(path.points, path.rapid, path.breaks, strict=True)):
        mode = "G0" if (rapid or brk) else "G1"
        words = []
        if mode != last_mode:
            words.append(mode)
            last_mode = mode
        words += [f"X{fmt.format(p[0])}", f"Y{fmt.format(p[1])}", f"Z{fmt.format(p[2])}"]
        f = feed if feed is not None else path.feed[i]
        if mode == "G1" and f == f and f != last_feed:
            words.append(f"F{f:g}")
            last_feed = f
        if line_numbers:
            words.insert(0, f"N{10 * (i + 1)}")
        out.append(" ".join(words))
    if machine:
        out.append(f"G0 Z{fmt.format(safe)}")
        out += ["M9", "M5"] if path.coolant else ["M5"]
    out += ["M30", "%"]
    return "\n".join(out) + "\n"
