"""DMIS 5.2, the strict subset a probe plan needs, written and read back.

Written: `DMISMN/'…',05.2`, `UNITS/MM,ANGDEC`, `MODE/PROG,MAN`, the stylus
(`S(label)=SNSDEF/PROBE,FIXED,CART,…`, `SNSLCT`), `SNSET/APPRCH|RETRCT|CLRSRF`, then per point
`$$` comments naming its feature and face, `F(label)=FEAT/POINT,CART,x,y,z,i,j,k`, the
`GOTO/` moves of the planned route, `MEAS/POINT,F(label),1`, `PTMEAS/CART,x,y,z,i,j,k`,
`ENDMES`; then `OUTPUT/FA(label)` for every label and `ENDFIL`. Lines are at most 80
characters: a longer statement goes on with `$` at the end of a line.

Read (`read_program`): the same forms, strictly — every `F()` defined once and measured once
(`MEAS` with as many `PTMEAS` as it says, then `ENDMES`), every label output, lines within 80
characters, `DMISMN` first and `ENDFIL` last; a violation is a ParseError with its line and
column.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from service import __version__
from service.cmm.plan import Plan, route
from service.errors import ParseError, ParseIssue

LINE = 80
STYLUS = "STY1"
LABEL_PATTERN = r"[A-Za-z0-9_]{1,20}"


def format_number(v: float) -> str:
    s = f"{v:.6f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def wrap_statement(statement: str) -> list[str]:
    """A statement as lines of at most 80 characters, `$` ending each continued line; breaks
    after a comma."""
    lines, rest = [], statement
    while len(rest) > LINE:
        cut = rest.rfind(",", 0, LINE - 1) + 1
        if cut <= 0:
            raise ValueError(f"cannot wrap {statement[:40]}…")
        lines.append(rest[:cut] + "$")
        rest = rest[cut:]
    return lines + [rest]


def write_program(plan: Plan, title: str) -> str:
    """The plan as a DMIS program: the tip centre's route to each point, its measurement."""
    p = plan.params
    safe_title = re.sub(r"[^A-Za-z0-9 _.:-]", "_", title)[:60]
    out: list[str] = []

    def st(s: str) -> None:
        out.extend([s[:LINE]] if s.startswith("$$") else wrap_statement(s))  # a comment is cut, not continued

    st(f"DMISMN/'{safe_title}',05.2")
    st(f"$$ probe plan by millcert {__version__}: {len(plan.points)} points, {len(plan.left_out)} left out")
    st("UNITS/MM,ANGDEC")
    st("MODE/PROG,MAN")
    st(
        f"S({STYLUS})=SNSDEF/PROBE,FIXED,CART,0,0,{format_number(p.stylus_length)},0,0,-1,{format_number(p.tip_diameter)}"
    )
    st(f"SNSLCT/S({STYLUS})")
    st(f"SNSET/APPRCH,{format_number(p.approach)}")
    st(f"SNSET/RETRCT,{format_number(p.retract)}")
    st(f"SNSET/CLRSRF,{format_number(plan.z_clear)}")
    for q in plan.points:
        stations = route(np.array(q.P), np.array(q.n), plan.z_clear, p)
        xyz_ijk = ",".join(format_number(v) for v in (*q.P, *q.n))
        st(f"$$ {q.label}: feature {q.feature}, face {q.face}, toolpath line {q.toolpath_line}")
        st(f"F({q.label})=FEAT/POINT,CART,{xyz_ijk}")
        for name in ("above_approach", "approach"):
            st("GOTO/" + ",".join(format_number(v) for v in stations[name]))
        st(f"MEAS/POINT,F({q.label}),1")
        st(f"PTMEAS/CART,{xyz_ijk}")
        st("ENDMES")
        st("GOTO/" + ",".join(format_number(v) for v in stations["above_retract"]))
    for q in plan.points:
        st(f"OUTPUT/FA({q.label})")
    st("ENDFIL")
    return "\n".join(out) + "\n"


@dataclass
class ProgramPoint:
    label: str
    xyz: tuple[float, float, float]
    ijk: tuple[float, float, float]
    line: int


def statements(text: str, fmt: str = "dmis") -> list[tuple[int, str]]:
    """(first line, statement) with `$` continuations joined and `$$` comments dropped; lines
    over 80 characters are errors."""
    out, issues = [], []
    pending, start = "", 0
    for k, raw in enumerate(text.splitlines(), 1):
        line = raw.rstrip("\r")
        if len(line) > LINE:
            issues.append(ParseIssue(k, LINE + 1, "dmis-line-length", f"line of {len(line)} characters (80 at most)"))
        body = line.strip()
        if not pending and (not body or body.startswith("$$")):
            continue
        if not pending:
            start = k
        if body.endswith("$") and not body.endswith("$$"):
            pending += body[:-1]
            continue
        out.append((start, (pending + body).strip()))
        pending = ""
    if pending:
        issues.append(ParseIssue(start, 1, "dmis-continuation", "the file ends inside a continued statement"))
    if issues:
        raise ParseError(issues, fmt)
    return out


NUMBER_PATTERN = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_SIX = ",".join([f"({NUMBER_PATTERN})"] * 6)
_FEAT = re.compile(rf"F\(({LABEL_PATTERN})\)=FEAT/POINT,CART,{_SIX}$", re.I)
_MEAS = re.compile(rf"MEAS/POINT,F\(({LABEL_PATTERN})\),(\d+)$", re.I)
_PTMEAS = re.compile(rf"PTMEAS/CART,{_SIX}$", re.I)
_OUTPUT = re.compile(rf"OUTPUT/FA\(({LABEL_PATTERN})\)$", re.I)
_KNOWN = ("UNITS/", "MODE/", "SNSDEF", "SNSLCT/", "SNSET/", "GOTO/", "S(")


def read_program(text: str) -> list[ProgramPoint]:
    """The points of a DMIS probe program, checked strictly (module docstring)."""
    stmts = statements(text)
    issues: list[ParseIssue] = []

    def bad(line: int, code: str, msg: str) -> None:
        issues.append(ParseIssue(line, 1, code, msg))

    if not stmts or not stmts[0][1].upper().startswith("DMISMN/"):
        bad(stmts[0][0] if stmts else 1, "dmis-start", "the program must begin with DMISMN/")
    if not stmts or stmts[-1][1].upper() != "ENDFIL":
        bad(stmts[-1][0] if stmts else 1, "dmis-end", "the program must end with ENDFIL")
    if not any(s.upper().startswith("UNITS/MM") for _, s in stmts):
        bad(1, "dmis-units", "no UNITS/MM statement")
    feats: dict[str, ProgramPoint] = {}
    measured: set[str] = set()
    output: set[str] = set()
    open_meas: tuple[str, int, int] | None = None  # label, PTMEAS still due, line
    for line, s in stmts[1:-1]:
        up = s.upper()
        if m := _FEAT.match(s):
            label = m.group(1).upper()
            if label in feats:
                bad(line, "dmis-duplicate", f"F({label}) is defined twice")
            v = tuple(float(x) for x in m.groups()[1:])
            feats[label] = ProgramPoint(label, (v[0], v[1], v[2]), (v[3], v[4], v[5]), line)
        elif m := _MEAS.match(s):
            label = m.group(1).upper()
            if open_meas:
                bad(line, "dmis-meas", f"MEAS of F({label}) inside the MEAS of F({open_meas[0]})")
            if label not in feats:
                bad(line, "dmis-undefined", f"MEAS of F({label}), which is not defined before")
            if label in measured:
                bad(line, "dmis-duplicate", f"F({label}) is measured twice")
            measured.add(label)
            open_meas = (label, int(m.group(2)), line)
        elif _PTMEAS.match(s):
            if not open_meas or open_meas[1] <= 0:
                bad(line, "dmis-ptmeas", "PTMEAS outside a MEAS, or more than it announced")
            else:
                open_meas = (open_meas[0], open_meas[1] - 1, open_meas[2])
        elif up == "ENDMES":
            if not open_meas:
                bad(line, "dmis-endmes", "ENDMES without MEAS")
            elif open_meas[1] != 0:
                bad(line, "dmis-ptmeas", f"MEAS of F({open_meas[0]}) announced more PTMEAS than it has")
            open_meas = None
        elif m := _OUTPUT.match(s):
            label = m.group(1).upper()
            if label not in feats:
                bad(line, "dmis-undefined", f"OUTPUT of FA({label}), which is not defined")
            output.add(label)
        elif not up.startswith(_KNOWN):
            bad(line, "dmis-statement", f"unknown or malformed statement: {s[:50]}")
    if open_meas:
        bad(open_meas[2], "dmis-endmes", f"MEAS of F({open_meas[0]}) has no ENDMES")
    for label, q in feats.items():
        if label not in measured:
            bad(q.line, "dmis-unmeasured", f"F({label}) is never measured")
        if label not in output:
            bad(q.line, "dmis-output", f"FA({label}) is never output")
    if issues:
        raise ParseError(sorted(issues, key=lambda i: i.line), "dmis")
    return list(feats.values())
