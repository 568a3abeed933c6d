"""G-code at the level of words: the tokens of a block with their columns, comments, the
issues a reader collects, and the patterns the fast path reads (gcode.py)."""

from __future__ import annotations

import re

from service.errors import ParseError, ParseIssue
from service.toolpath.model import Limits

TOKEN = re.compile(r"\s*(?:([A-Za-z])[ \t]*([+-]?(?:\d+\.?\d*|\.\d+))?|(\S))")
MAX_NUMBER = 1e9
# the dominant block of CAM output: [N] [G0|G1] [X] [Y] [Z] [F], in that order, read with a
# loose number pattern (float() rejects "1.2.3", and such a line goes through the general
# reader, which reports it); anything else goes through the general reader too
_NUM = r"([+-]?[0-9.]+)"
FAST = re.compile(
    rf"[ \t]*(?:[Nn][0-9]+[ \t]*)?(?:[Gg]0?([01])(?![0-9.])[ \t]*)?(?:[Xx]{_NUM}[ \t]*)?(?:[Yy]{_NUM}[ \t]*)?"
    rf"(?:[Zz]{_NUM}[ \t]*)?(?:[Ff]{_NUM}[ \t]*)?"
)
PROGRAM_NUMBER = re.compile(r"\s*(?:[Oo]\s*|:\s*)(\d+)\s*(\(.*\))?\s*$")


class Issues:
    def __init__(self, limits: Limits):
        self.items: list[ParseIssue] = []
        self.limits = limits

    def add(self, line: int, col: int, code: str, msg: str) -> None:
        self.items.append(ParseIssue(line, col, code, msg))
        if len(self.items) >= self.limits.max_errors:
            raise ParseError(self.items, "gcode")


def strip_comments(raw: str, ln: int, issues: Issues) -> str | None:
    """The line without ( ) and ; comments, or None after an issue was recorded."""
    out = []
    i, n = 0, len(raw)
    while i < n:
        ch = raw[i]
        if ch == ";":
            break
        if ch == "(":
            j = raw.find(")", i + 1)
            if j < 0:
                issues.add(ln, i + 1, "unclosed-comment", "comment opened with ( is not closed on this line")
                return None
            nested = raw.find("(", i + 1, j)
            if nested >= 0:
                issues.add(ln, nested + 1, "nested-comment", "a comment cannot contain (")
                return None
            out.append(" " * (j - i + 1))  # keep columns
            i = j + 1
            continue
        if ch == ")":
            issues.add(ln, i + 1, "unmatched-parenthesis", ") without (")
            return None
        out.append(ch)
        i += 1
    return "".join(out)


class Block:
    """One block's words, G and M codes, with their columns."""

    __slots__ = ("ln", "body", "words", "widx", "gcodes", "mcodes", "per_word", "machine", "cip", "turns")

    def __init__(self, ln: int, body: str):
        self.ln, self.body = ln, body
        self.per_word: dict[str, str] = {}  # Sinumerik AC()/IC(): axis -> "abs" or "inc"
        self.machine = False  # Sinumerik SUPA: the coordinates are machine positions
        self.cip: dict[str, float] | None = None  # Sinumerik CIP: the intermediate point (file units)
        self.turns = 0  # Sinumerik TURN=: full turns a helix makes before its arc
        self.words: dict[str, float] = {}
        self.widx: dict[str, int] = {}  # letter -> token ordinal, for columns
        self.gcodes: list[tuple[int, int]] = []  # (code in tenths, token ordinal)
        self.mcodes: list[tuple[int, int]] = []

    def col(self, letters: str) -> int:
        ts = [self.widx[k] for k in letters if k in self.widx]
        return token_column(self.body, min(ts)) if ts else 1

    def gcol(self, code: int) -> int:
        return next((token_column(self.body, t) for c, t in self.gcodes if c == code), 1)

    def has(self, letters: str) -> bool:
        return any(k in self.words for k in letters)


def fmt_code(code: int) -> str:
    return str(code // 10) if code % 10 == 0 else f"{code // 10}.{code % 10}"


def token_column(body: str, ordinal: int) -> int:
    """1-based column of the token with this ordinal (computed only when reporting)."""
    for k, m in enumerate(TOKEN.finditer(body)):
        if k == ordinal:
            return (m.start(1) if m.group(1) else m.start(3)) + 1
    return 1
