"""Siemens Sinumerik (840D) words the ISO G-code reader does not have, turned into what it
does: a pre-pass over each block for the `sinumerik` dialect.

- `MSG("…")`, `T="NAME"`: text, dropped; `CYCLE832(…)` (a machining-mode setting): warned;
- `G70`/`G700` inch, `G71`/`G710` mm, `G642`/`G641`/`G64` continuous path, `G60` exact stop,
  `G500` (settable frames off): read as their ISO equivalents (dialects.SINUMERIK_ALIASES);
- `TRANS X Y Z` (a programmable translation, replacing the previous one), `ATRANS` (added to
  it), bare `TRANS`, `ROT`, `TRAFOOF`: applied (ROT only bare: no rotation);
- `CYCLE81`…`CYCLE89`, `CYCLE840` (drilling): called where the tool is, or with `MCALL` after
  every block that moves until a bare `MCALL` (sinumerik_cycles);
- `SUPA`: the block's coordinates are machine positions, as with G53;
- `X=AC(…)`, `X=IC(…)`: one axis absolute or incremental whatever G90/G91 say, and `I=AC(…)`…
  an arc centre's coordinate absolute (`IC`: from the start) whatever G90.1 says; `CR=`: an
  arc's radius (as R); `TURN=n`: a helix's n full turns before its arc (0 to 999);
- `D0`/`Dn`: the tool offset (length) off/on, Sinumerik's G49/G43;
- `CIP X Y Z I1= J1= K1=`: the arc through an intermediate point, in the plane the three
  points span (every CIP block gives its own intermediate point).
Refused: `TRAORI` and `ROT`/`AROT` with angles (5-axis, rotations), R parameters and other
assignments (`R1=…`), `AP=`/`RP=`/`AR=` words (not read yet), `ATRANS` with rotation words.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from service.toolpath.formats.sinumerik_cycles import SinumerikCycle, SinumerikCycleError, parse_call

MSG = re.compile(r"MSG\s*\(\s*\"[^\"]*\"\s*\)", re.I)
TOOL_NAME = re.compile(r"\bT\s*=\s*\"[^\"]*\"", re.I)
CYCLE832 = re.compile(r"\bCYCLE832\s*\([^)]*\)", re.I)
TURN = re.compile(r"\bTURN\s*=\s*([+-]?(?:\d+\.?\d*|\.\d+))", re.I)
CYCLE_CALL = re.compile(r"\b(MCALL\s+)?(CYCLE\d+)\s*\(([^)]*)\)", re.I)
ARC_RADIUS = re.compile(r"\bCR\s*=\s*([+-]?(?:\d+\.?\d*|\.\d+))", re.I)  # G2/G3 by radius: R
CIP_POINT = re.compile(r"\b([IJK])1\s*=\s*([+-]?(?:\d+\.?\d*|\.\d+))", re.I)
POLAR = re.compile(r"\b(AP|RP|AR|AX)\s*=", re.I)
PER_WORD = re.compile(r"\b([XYZIJK])\s*=\s*(AC|IC)\s*\(\s*([+-]?(?:\d+\.?\d*|\.\d+))\s*\)", re.I)
FRAME = re.compile(r"^\s*(?:N\d+\s+)?(A?TRANS)\b(.*)$", re.I)
KEYWORD = re.compile(
    r"\b(MCALL|ROT|AROT|TRAFOOF|TRAORI|SUPA|CIP|CYCLE\d+|RTLION|RTLIOF|FFWON|FFWOF|SOFT|BRISK)\b", re.I
)
ASSIGN = re.compile(r"\b(R\d+|[A-Z_][A-Z_0-9]{2,})\s*=", re.I)
AXIS_WORD = re.compile(r"\b([XYZ])\s*([+-]?(?:\d+\.?\d*|\.\d+))", re.I)


@dataclass
class Prepared:
    """A block after the pre-pass: what the ISO reader reads, and what the pre-pass found."""

    body: str
    machine: bool = False  # SUPA: as G53
    per_word: dict[str, str] = field(default_factory=dict)  # axis -> "abs" or "inc"
    frame: tuple[str, dict[str, float]] | None = None  # ("TRANS" | "ATRANS", axis -> mm in file units)
    settings: list[str] = field(default_factory=list)
    problem: tuple[int, str, str] | None = None  # (column, code, message)
    cip: dict[str, float] | None = None  # CIP: its intermediate point I1= J1= K1= (file units, absolute)
    call: SinumerikCycle | None = None  # a drilling cycle called (modal with MCALL)
    mcall_off: bool = False  # a bare MCALL: the modal call ends
    turns: int = 0  # TURN=: a helix's full turns before its arc
    # problems with one word whose block still moves the tool where it says (no cascade after it)
    word_problems: list[tuple[int, str, str]] = field(default_factory=list)


def prepare(body: str) -> Prepared:
    """Rewrite a Sinumerik block (comments already blanked) for the ISO reader, keeping columns."""
    out = Prepared(body)

    def blank(m: re.Match) -> str:
        return " " * (m.end() - m.start())

    text = MSG.sub(blank, body)
    text = TOOL_NAME.sub(blank, text)
    if CYCLE832.search(text):
        out.settings.append("CYCLE832")
        text = CYCLE832.sub(blank, text)
    call = CYCLE_CALL.search(text)
    if call:
        try:
            out.call = parse_call(call.group(2), call.group(3), bool(call.group(1)), call.start(2) + 1)
        except SinumerikCycleError as exc:
            out.problem = (call.start(2) + 1, "canned-cycle", str(exc))
        text = text[: call.start()] + " " * (call.end() - call.start()) + text[call.end() :]
    frame = FRAME.match(text)
    if frame:
        words = {a.upper(): float(v) for a, v in AXIS_WORD.findall(frame.group(2))}
        rest = AXIS_WORD.sub("", frame.group(2)).strip()
        if rest:
            out.problem = (
                frame.start(2) + 1,
                "transform",
                f"{frame.group(1).upper()} with {rest!r}: only translations by X, Y and Z are accepted",
            )
        out.frame = (frame.group(1).upper(), words)
        out.body = ""
        return out
    polar = POLAR.search(text)
    if polar:
        out.problem = (
            polar.start() + 1,
            "unsupported-word",
            f"{polar.group(1).upper()}= (polar and opening-angle words) is not read yet",
        )
    turn = TURN.search(text)
    if turn:
        n = float(turn.group(1))
        if n != int(n) or not 0 <= n <= 999:
            out.word_problems.append(
                (turn.start() + 1, "arc-turns", f"TURN={turn.group(1)}: the full turns are a whole number 0 to 999")
            )
        out.turns = int(n) if n == int(n) and 0 <= n <= 999 else 0  # refused: no turns made of it
        text = text[: turn.start()] + " " * (turn.end() - turn.start()) + text[turn.end() :]
    text = ARC_RADIUS.sub(lambda m: f"R{m.group(1)}".ljust(m.end() - m.start()), text)
    for m in PER_WORD.finditer(text):
        out.per_word[m.group(1).upper()] = "abs" if m.group(2).upper() == "AC" else "inc"
    text = PER_WORD.sub(lambda m: f"{m.group(1)}{m.group(3)}".ljust(m.end() - m.start()), text)
    for m in KEYWORD.finditer(text):
        word = m.group(1).upper()
        after = text[m.end() :]
        if word == "SUPA":
            out.machine = True
        elif word == "MCALL":
            out.mcall_off = True
        elif word == "TRAFOOF" or (
            word == "ROT" and not AXIS_WORD.search(after) and not re.search(r"\bRP[LR]\b", after, re.I)
        ):
            pass
        elif word == "TRAORI":
            out.problem = (m.start() + 1, "five-axis", "TRAORI (5-axis transformation) is not supported")
        elif word in ("ROT", "AROT"):
            out.problem = (m.start() + 1, "transform", f"{word} rotates the frame: not supported")
        elif word == "CIP":
            out.cip = {a.upper(): float(v) for a, v in CIP_POINT.findall(text)}
            if len(out.cip) != 3:
                out.problem = (m.start() + 1, "arc-centre-missing", "CIP needs its intermediate point I1= J1= K1=")
            text = CIP_POINT.sub(lambda c: " " * (c.end() - c.start()), text)
        elif word.startswith("CYCLE"):
            out.problem = (m.start() + 1, "canned-cycle", f"{word} is not supported: send its moves")
        else:
            out.settings.append(word)
        text = text[: m.start()] + " " * (m.end() - m.start()) + text[m.end() :]
    assign = ASSIGN.search(text)
    if assign and out.problem is None:
        out.problem = (assign.start() + 1, "variable", f"{assign.group(1)}= (R parameters, variables) is not supported")
    out.body = text
    return out
