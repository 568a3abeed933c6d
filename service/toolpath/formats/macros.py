"""What a control runs before it moves: variables, expressions, jumps, loops and subprograms,
expanded into the plain blocks the G-code reader reads, each with the line it came from.

- Fanuc macro B: `#1`–`#33` (local to a call), `#100`–`#199`, `#500`–`#999`, `#n=expr`,
  `[ ]` expressions with + - * / MOD, EQ NE GT GE LT LE, AND OR XOR and SIN COS TAN ASIN ACOS
  ATAN SQRT ABS ROUND FIX FUP LN EXP (degrees); `X#24`, `X-[#1+2]` in any word; `GOTO n`,
  `IF [c] GOTO n`, `IF [c] THEN #i=e`, `WHILE [c] DO m … END m`; `M98 P<n> [L<count>]` to an
  `O<n>` … `M99` in the same file, `G65 P<n> A… B…` (the letters to #1… as Fanuc assigns
  them), Haas `M97 P<N label>`.
- LinuxCNC: `o<n>`/`o<name>` `sub`/`endsub`/`call [args]`/`return`, `if`/`elseif`/`else`/
  `endif`, `while`/`endwhile`, `do`/`while`, `repeat [n]`/`endrepeat`, `break`, `continue`;
  `#<name>` (local to a call) and `#<_name>` (global); `**` power, `ATAN[y]/[x]`.
- Bounded and strict: a variable read before it is set, a division by zero, a call to a
  program the file does not hold, a recursion deeper than the controls allow, a loop that does
  not end (more than a budget of executed blocks) are refused with line and column, before
  any move is made of them.

`expand` is only used when the text has such constructs (`needs_expansion`): a plain program
goes to the reader as it is, at its full speed.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

from service.errors import LimitError, ParseError, ParseIssue

MAX_DEPTH = 10  # calls nested deeper than this are a recursion (Fanuc allows 4 or 5, LinuxCNC 10)
MIN_BUDGET = 200_000  # executed blocks every program may run
BUDGET_PER_BYTE = 50  # and this many per byte of the file, up to
MAX_BUDGET = 50_000_000

_NEEDS = re.compile(
    r"#|\bM\s*0*9[789]\b|\bG\s*65\b|\bWHILE\b|\bGOTO\b|\bIF\s*\[|^\s*(?:N\d+\s*)?O\s*(?:<[^>]*>|\d+)\s+[A-Z]"
    r"|^\s*(?:N\d+\s*)?(?:END|DO)\s*\d",
    re.I | re.M,
)


# what every line `_NEEDS` matches holds (upper case): found with str.find, the regex then runs
# on those lines only (on the whole of a 28 MB program it takes seconds)
# (an o-word's sub, repeat, else, break, continue and return go with an END…, IF or WHILE)
_KEYS = ("M9", "G65", "WHILE", "GOTO", "IF", "END", "DO", "CALL", "SUB")


def needs_expansion(text: str) -> bool:
    """The program has variables, control flow or calls: what `expand` runs."""
    if "#" in text:
        return True
    up = text.upper()
    for key in _KEYS:
        i = up.find(key)
        while i >= 0:
            a, b = up.rfind("\n", 0, i) + 1, up.find("\n", i)
            b = len(up) if b < 0 else b
            if _NEEDS.search(up, a, b) is not None:
                return True
            i = up.find(key, b)
    return False


class ExpansionError(ParseError):
    """A problem the control's run of the program met (its line and column)."""


class MacroError(Exception):
    def __init__(self, col: int, code: str, message: str):
        super().__init__(message)
        self.col, self.code, self.message = col, code, message


# ------------------------------------------------------------------------------ expressions

_TOKEN = re.compile(
    r"\s*(?:(?P<num>\d+\.?\d*|\.\d+)|(?P<var>#)|(?P<name><[^>]*>)|(?P<word>[A-Za-z_][A-Za-z_0-9]*)"
    r"|(?P<op>\*\*|[-+*/\[\],=]))"
)
_FUNCS: dict[str, Callable[[float], float]] = {
    "SIN": lambda v: math.sin(math.radians(v)),
    "COS": lambda v: math.cos(math.radians(v)),
    "TAN": lambda v: math.tan(math.radians(v)),
    "ASIN": lambda v: math.degrees(math.asin(v)),
    "ACOS": lambda v: math.degrees(math.acos(v)),
    "ATAN": lambda v: math.degrees(math.atan(v)),
    "SQRT": math.sqrt,
    "ABS": abs,
    "ROUND": lambda v: float(math.floor(v + 0.5)) if v >= 0 else -float(math.floor(-v + 0.5)),
    "FIX": lambda v: float(math.floor(v)),
    "FUP": lambda v: float(math.ceil(v)),
    "LN": math.log,
    "EXP": math.exp,
}
_BINARY = {  # precedence: higher binds tighter
    "OR": 1, "XOR": 1, "AND": 2,
    "EQ": 3, "NE": 3, "GT": 3, "GE": 3, "LT": 3, "LE": 3,
    "+": 4, "-": 4, "*": 5, "/": 5, "MOD": 5, "**": 6,
}  # fmt: skip

Expr = Callable[["Frame"], float]


@dataclass
class Frame:
    """The variables a block sees: the call's locals (#1–#33, #<name>) and the globals."""

    locals: dict[int | str, float]
    globals: dict[int | str, float]


class _Parser:
    """An expression of the text from `pos`: compiled into a closure of a Frame."""

    def __init__(self, text: str, pos: int, col0: int):
        self.text, self.pos, self.col0 = text, pos, col0
        self._m: re.Match | None = None
        self._at = -1  # where _m was matched

    def col(self) -> int:
        return self.col0 + self.pos + 1

    def _match(self) -> re.Match | None:
        if self._at != self.pos:
            self._m, self._at = _TOKEN.match(self.text, self.pos), self.pos
        return self._m

    def peek(self) -> tuple[str, str] | None:
        m = self._match()
        if not m or m.end() == m.start():
            return None
        kind = m.lastgroup or ""
        return kind, m.group(kind)

    def take(self) -> tuple[str, str]:
        m = self._match()
        if not m or m.lastgroup is None:
            raise MacroError(self.col(), "expression", f"cannot read the expression at {self.text[self.pos :][:20]!r}")
        self.pos = m.end()
        return m.lastgroup, m.group(m.lastgroup)

    def expect(self, op: str) -> None:
        at = self.col()
        kind, v = self.take()
        if v != op:
            raise MacroError(at, "expression", f"expected {op!r}, found {v!r}")

    def expression(self, level: int = 1) -> Expr:
        left = self.unary()
        while True:
            t = self.peek()
            if t is None:
                return left
            kind, v = t
            op = v.upper() if kind == "word" else v
            prec = _BINARY.get(op)
            if prec is None or prec < level:
                return left
            self.take()
            right = self.expression(prec + 1 if op != "**" else prec)
            left = _binary(op, left, right, self.col())

    def unary(self) -> Expr:
        at = self.col()
        kind, v = self.take()
        if v in "+-" and kind == "op":
            inner = self.unary()
            return (lambda f: -inner(f)) if v == "-" else inner
        if kind == "num":
            value = float(v)
            return lambda f: value
        if v == "[":
            inner = self.expression()
            self.expect("]")
            return inner
        if kind == "var":
            return self.variable(at)
        if kind == "word":
            name = v.upper()
            if name == "EXISTS":
                self.expect("[")
                ref = self.reference()
                self.expect("]")
                return lambda f: 1.0 if _lookup(f, ref(f)) is not None else 0.0
            if name in _FUNCS:
                self.expect("[")
                arg = self.expression()
                self.expect("]")
                if name == "ATAN" and self.peek() == ("op", "/"):  # LinuxCNC's and Fanuc's ATAN[y]/[x]
                    self.take()
                    self.expect("[")
                    x = self.expression()
                    self.expect("]")
                    return lambda f: math.degrees(math.atan2(arg(f), x(f)))
                return _function(name, arg, at)
        raise MacroError(at, "expression", f"cannot read the expression at {v!r}")

    def reference(self) -> Callable[[Frame], int | str]:
        """What follows a #: a number, an expression in [ ] (#[#1+1]), a <name>, or # again."""
        at = self.col()
        t = self.peek()
        if t is not None and t[0] == "name":
            self.take()
            name = t[1][1:-1].strip().lower()
            return lambda f: name
        if t is not None and t[0] == "num":
            self.take()
            if "." in t[1]:
                raise MacroError(at, "variable", f"#{t[1]}: a variable's number is a whole number")
            n = int(t[1])
            return lambda f: n
        inner = self.unary()

        def number(f: Frame) -> int:
            v = inner(f)
            if v != int(v) or v < 0:
                raise MacroError(at, "variable", f"#[{v:g}]: a variable's number is a whole number")
            return int(v)

        return number

    def variable(self, at: int) -> Expr:
        ref = self.reference()

        def read(f: Frame) -> float:
            key = ref(f)
            v = _lookup(f, key)
            if v is None:
                raise MacroError(at, "variable-undefined", f"#{_name(key)} is read before it is set")
            return v

        return read


def _name(key: int | str) -> str:
    return f"<{key}>" if isinstance(key, str) else str(key)


def _is_local(key: int | str) -> bool:
    return (isinstance(key, int) and 1 <= key <= 33) or (isinstance(key, str) and not key.startswith("_"))


def _lookup(f: Frame, key: int | str) -> float | None:
    return (f.locals if _is_local(key) else f.globals).get(key)


_SIMPLE: dict[str, Callable[[float, float], float]] = {
    "+": lambda x, y: x + y, "-": lambda x, y: x - y, "*": lambda x, y: x * y, "**": lambda x, y: x**y,
    "EQ": lambda x, y: float(x == y), "NE": lambda x, y: float(x != y), "GT": lambda x, y: float(x > y),
    "GE": lambda x, y: float(x >= y), "LT": lambda x, y: float(x < y), "LE": lambda x, y: float(x <= y),
    "AND": lambda x, y: float(bool(x) and bool(y)), "OR": lambda x, y: float(bool(x) or bool(y)),
    "XOR": lambda x, y: float(bool(x) != bool(y)),
}  # fmt: skip


def _binary(op: str, a: Expr, b: Expr, col: int) -> Expr:
    if op == "/":

        def div(f: Frame) -> float:
            d = b(f)
            if d == 0:
                raise MacroError(col, "division-by-zero", "division by zero")
            return a(f) / d

        return div
    if op == "MOD":

        def mod(f: Frame) -> float:
            d = b(f)
            if d == 0:
                raise MacroError(col, "division-by-zero", "MOD by zero")
            return math.fmod(a(f), d)

        return mod
    fn = _SIMPLE[op]

    def run(f: Frame) -> float:
        try:
            v = fn(a(f), b(f))
        except (OverflowError, ValueError, ZeroDivisionError):
            raise MacroError(col, "expression", f"{op} out of range") from None
        if not math.isfinite(v):
            raise MacroError(col, "expression", f"{op} out of range")
        return v

    return run


def _function(name: str, arg: Expr, col: int) -> Expr:
    fn = _FUNCS[name]

    def run(f: Frame) -> float:
        try:
            v = fn(arg(f))
        except (ValueError, OverflowError):
            raise MacroError(col, "expression", f"{name} of a value outside its domain") from None
        if not math.isfinite(v):
            raise MacroError(col, "expression", f"{name} out of range")
        return v

    return run


def compile_expression(text: str, col0: int = 0) -> Expr:
    p = _Parser(text, 0, col0)
    e = p.expression()
    if p.text[p.pos :].strip():
        raise MacroError(p.col(), "expression", f"unexpected {p.text[p.pos :][:20]!r} after the expression")
    return e


# ------------------------------------------------------------------------------ statements


@dataclass(slots=True)
class Stmt:
    ln: int
    kind: str  # "block", "assign", "goto", "if_goto", "if_then", "while", "end", "do",
    #            "o" (a LinuxCNC o-word), "program" (an O header)
    text: str = ""
    parts: list = field(default_factory=list)  # a block: literal strings and (Expr) values
    expr: Expr | None = None
    target: Expr | None = None  # assign: the variable reference; goto: the label
    arg: int | str | None = None  # WHILE/END identifier, o-word number, program number
    word: str = ""  # o-word keyword
    args: list = field(default_factory=list)  # call arguments (Exprs) or (letter, Expr)
    then: Stmt | None = None
    col: int = 1
    label: int | None = None  # its N number
    plain: bool = False  # a block without expressions, calls or an end: passed on as it is


_COMMENT = re.compile(r"\([^()]*\)")


class Plain:
    """A block the reader takes as it is (most of a program): its line, text and N label."""

    __slots__ = ("ln", "text", "label")
    kind = "block"
    plain = True
    word = ""
    arg = None
    col = 1

    def __init__(self, ln: int, text: str, label: int | None):
        self.ln, self.text, self.label = ln, text, label


def _strip_comments(raw: str) -> str:
    """( ) and ; comments out, columns kept; LinuxCNC's (print, …) and (debug, …) too."""
    if "(" not in raw and ";" not in raw:
        return raw
    if ";" not in raw:
        return _COMMENT.sub(lambda m: " " * len(m.group(0)), raw)
    out, depth = [], 0
    for ch in raw:
        if ch == "(":
            depth += 1
        if ch == ";" and depth == 0:
            break
        out.append(" " if depth else ch)
        if ch == ")" and depth:
            depth -= 1
    return "".join(out)


_LABEL = re.compile(r"\s*N\s*(\d+)\s*", re.I)
_OWORD = re.compile(r"\s*O\s*(<[^>]*>|\d+)\s*([A-Za-z]+)\b", re.I)
_OHEAD = re.compile(r"\s*(?:O|:)\s*(\d+)\s*$", re.I)
_ASSIGN = re.compile(r"\s*#")
_KEYWORD = re.compile(r"\s*(IF|WHILE|GOTO|END|DO)(?![A-Z])", re.I)
_VALUE = re.compile(r"([A-Za-z])\s*(?=[#\[]|[-+]\s*[#\[])")
# G65's argument letters to locals as Fanuc assigns them (argument specification I)
G65_ARGS = {"A": 1, "B": 2, "C": 3, "I": 4, "J": 5, "K": 6, "D": 7, "E": 8, "F": 9, "H": 11, "M": 13, "Q": 17,
            "R": 18, "S": 19, "T": 20, "U": 21, "V": 22, "W": 23, "X": 24, "Y": 25, "Z": 26}  # fmt: skip


def _block_parts(body: str, col0: int) -> list:
    """A block's text as literal strings and the expressions of its words' values (X#24, X-[…])."""
    parts: list = []
    pos = 0
    for m in _VALUE.finditer(body):
        if m.start() < pos:
            continue
        parts.append(body[pos : m.end()])
        p = _Parser(body, m.end(), col0)
        sign = ""
        t = p.peek()
        if t is not None and t[1] in "+-" and t[0] == "op":
            p.take()
            sign = t[1]
        at = p.col()
        kind, v = p.take()
        if v == "[":
            inner = p.expression()
            p.expect("]")
        elif kind == "var":
            inner = p.variable(at)
        else:
            raise MacroError(at, "expression", f"cannot read the value at {v!r}")
        parts.append((lambda e: lambda f: -e(f))(inner) if sign == "-" else inner)
        pos = p.pos
    parts.append(body[pos:])
    if any(isinstance(x, str) and ("#" in x or "[" in x) for x in parts):
        col = next(col0 + len("".join(y for y in parts[:k] if isinstance(y, str))) + x.find("#" if "#" in x else "[") + 1
                   for k, x in enumerate(parts) if isinstance(x, str) and ("#" in x or "[" in x))  # fmt: skip
        raise MacroError(col, "expression", "a variable or expression where no word takes it")
    return parts


# what a line without any of these is: a block the reader takes as it is (most of a program)
# (a character of # [ : O W I E D: the words, o-words, GOTO, WHILE, IF, END, DO; an arc's I too)
_NOT_PLAIN = re.compile(r"[#\[:OoWwIiEeDd]|[Mm]\s*0*[239]|[Gg]\s*0*65")


def parse_statement(ln: int, raw: str) -> Stmt | Plain | None:
    """One line as the expander sees it, or None when it holds nothing (a comment, blank)."""
    if _NOT_PLAIN.search(raw) is None and raw.strip():
        m = _LABEL.match(raw) if "N" in raw or "n" in raw else None
        return Plain(ln, raw, int(m.group(1)) if m else None)
    body = _strip_comments(raw)
    if not body.strip():
        return None
    label = None
    m = _LABEL.match(body)
    col0 = 0
    if m:
        label = int(m.group(1))
        col0 = m.end()
    rest = body[col0:]
    s = Stmt(ln, "block", raw, label=label, col=col0 + 1)
    if not rest.strip():
        s.parts = [raw]
        return s
    mo = _OWORD.match(rest)
    if mo and mo.group(2).lower() in {"sub", "endsub", "call", "return", "if", "elseif", "else", "endif", "while",
                                       "endwhile", "do", "repeat", "endrepeat", "break", "continue"}:  # fmt: skip
        s.kind, s.word = "o", mo.group(2).lower()
        tag = mo.group(1)
        s.arg = tag[1:-1].strip().lower() if tag.startswith("<") else int(tag)
        tail = rest[mo.end() :]
        tcol = col0 + mo.end()
        if s.word == "call":
            s.args = _bracketed(tail, tcol)
        elif s.word in ("if", "elseif", "while", "repeat") or (s.word in ("endsub", "return") and tail.strip()):
            exprs = _bracketed(tail, tcol)
            if len(exprs) != 1:
                raise MacroError(tcol + 1, "expression", f"o{_name(s.arg)} {s.word} takes one [expression]")
            s.expr = exprs[0]
        return s
    mh = _OHEAD.match(rest)
    if mh:
        s.kind, s.arg = "program", int(mh.group(1))
        return s
    if _ASSIGN.match(rest):
        return _assignment(s, rest, col0)
    mk = _KEYWORD.match(rest)
    if mk:
        return _control(s, mk.group(1).upper(), rest, col0, mk.end())
    s.parts = _block_parts(body, 0)
    return s


def _bracketed(text: str, col0: int) -> list[Expr]:
    """The [expr] [expr] … after an o-word."""
    out = []
    p = _Parser(text, 0, col0)
    while p.text[p.pos :].strip():
        p.expect("[")
        out.append(p.expression())
        p.expect("]")
    return out


def _assignment(s: Stmt, rest: str, col0: int) -> Stmt:
    """#i=e (several on a LinuxCNC line: the values read first, then set)."""
    p = _Parser(rest, 0, col0)
    pairs = []
    while p.text[p.pos :].strip():
        at = p.col()
        p.take()  # the #
        ref = p.reference()
        p.expect("=")
        pairs.append((ref, p.expression(), at))
        t = p.peek()
        if t is not None and t[0] != "var":
            raise MacroError(p.col(), "expression", f"unexpected {p.text[p.pos :][:20]!r} after an assignment")
    s.kind, s.args = "assign", pairs
    return s


def _control(s: Stmt, word: str, rest: str, col0: int, end: int) -> Stmt:
    p = _Parser(rest, end, col0)
    if word == "GOTO":
        s.kind, s.target = "goto", p.expression()
        return s
    if word in ("END", "DO"):
        s.kind = "end" if word == "END" else "do"
        at = p.col()
        kind, v = p.take()
        if kind != "num":
            raise MacroError(at, "expression", f"{word} needs its loop's number (1-3)")
        s.arg = int(float(v))
        return s
    p.expect("[")
    cond = p.expression()
    p.expect("]")
    s.expr = cond
    after = p.text[p.pos :]
    m = re.match(r"\s*(GOTO|THEN|DO)(?![A-Z])", after, re.I)
    if word == "WHILE":
        if not m or m.group(1).upper() != "DO":
            raise MacroError(p.col(), "expression", "WHILE [condition] needs DO n")
        q = _Parser(rest, p.pos + m.end(), col0)
        kind, v = q.take()
        s.kind, s.arg = "while", int(float(v))
        return s
    if not m:
        raise MacroError(p.col(), "expression", "IF [condition] needs GOTO n or THEN …")
    tail_at = p.pos + m.end()
    if m.group(1).upper() == "GOTO":
        s.kind, s.target = "if_goto", compile_expression(rest[tail_at:], col0 + tail_at)
        return s
    if m.group(1).upper() == "THEN":
        then = Stmt(s.ln, "assign", s.text)
        s.kind, s.then = "if_then", _assignment(then, rest[tail_at:], col0 + tail_at)
        return s
    raise MacroError(p.col(), "expression", "IF [condition] needs GOTO n or THEN …")


# ------------------------------------------------------------------------------ the run


_WORDS = re.compile(r"([A-Za-z])\s*([-+]?(?:\d+\.?\d*|\.\d+))")


def _fmt(v: float) -> str:
    if v != v or abs(v) > 1e12:
        raise ValueError(v)
    s = f"{v:.10f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


class _Program:
    """The statements of the file, their labels, O programs, LinuxCNC subs and blocks."""

    def __init__(self, stmts: list[Stmt]):
        self.stmts = stmts
        self.labels: dict[tuple[int, int], int] = {}  # (program start, N) -> index
        self.programs: dict[int, int] = {}  # O number -> index of its first statement
        self.subs: dict[int | str, tuple[int, int]] = {}  # LinuxCNC sub -> (sub, endsub) indices
        self.match: dict[int, int] = {}  # if/else/elseif/while/do/repeat -> the index they jump to
        self.ends: dict[int, int] = {}  # Fanuc WHILE -> END and END -> WHILE
        # the main program's own number: an O line with nothing but % before it
        self.header = next((i for i, s in enumerate(stmts) if s.text.strip() != "%"), -1)
        if self.header >= 0 and stmts[self.header].kind != "program":
            self.header = -1
        self.owner: list[int] = []  # each statement's program (the index after its O line; 0: the main)
        start = 0
        for i, s in enumerate(stmts):
            if s.kind == "program" and i != self.header:
                start = i + 1
                self.programs.setdefault(int(s.arg), i + 1)  # type: ignore[arg-type]
            self.owner.append(start)
            if s.label is not None:
                self.labels.setdefault((start, s.label), i)
        self._structure()

    def program_of(self, i: int) -> int:
        return self.owner[i]

    def _structure(self) -> None:
        stack: list[tuple[str, int | str, int]] = []  # (word, tag, index)
        whiles: list[tuple[int, int]] = []  # Fanuc (id, index)
        chains: dict[int, list[int]] = {}
        for i, s in enumerate(self.stmts):
            if s.kind == "while":
                whiles.append((int(s.arg), i))  # type: ignore[arg-type]
            elif s.kind == "end":
                if not whiles or whiles[-1][0] != s.arg:
                    raise MacroError_at(s, "loop", f"END {s.arg} without its WHILE … DO {s.arg}")
                _, opened = whiles.pop()
                self.ends[opened], self.ends[i] = i, opened
            if s.kind != "o":
                continue
            w, tag = s.word, s.arg
            assert tag is not None
            if w in ("break", "continue"):
                loop = next((j for ww, tt, j in reversed(stack) if tt == tag and ww in ("while", "do", "repeat")), None)
                if loop is None:
                    raise MacroError_at(s, "o-word", f"o{_name(tag)} {w} outside its loop")
                self.match[i] = loop
                continue
            if w in ("sub", "if", "while", "do", "repeat"):
                if w == "while" and stack and stack[-1][:2] == ("do", tag):  # the end of a do … while
                    _, _, j = stack.pop()
                    self.match[i], self.match[j] = j, i
                    continue
                stack.append((w, tag, i))
                if w == "if":
                    chains[i] = [i]
            elif w in ("elseif", "else"):
                if not stack or stack[-1][:2] != ("if", tag):
                    raise MacroError_at(s, "o-word", f"o{_name(tag)} {w} without its if")
                chains[stack[-1][2]].append(i)
            elif w in ("endsub", "endif", "endwhile", "endrepeat"):
                opener = {"endsub": "sub", "endif": "if", "endwhile": "while", "endrepeat": "repeat"}[w]
                if not stack or stack[-1][:2] != (opener, tag):
                    raise MacroError_at(s, "o-word", f"o{_name(tag)} {w} without its {opener}")
                _, _, j = stack.pop()
                if w == "endsub":
                    self.subs[tag] = (j, i)
                elif w == "endif":
                    chain = chains.pop(j) + [i]
                    for a, b in zip(chain, chain[1:], strict=False):
                        self.match[a] = b  # each branch's test jumps to the next
                    for a in chain[1:-1]:
                        self.match[-a - 1] = i  # a branch that ran jumps to the endif
                else:
                    self.match[j], self.match[i] = i, j
        if stack:
            word, opener_tag, j = stack[-1]
            raise MacroError_at(self.stmts[j], "o-word", f"o{_name(opener_tag)} {word} is never closed")
        if whiles:
            raise MacroError_at(self.stmts[whiles[-1][1]], "loop", f"WHILE … DO {whiles[-1][0]} without its END")


def MacroError_at(s: Stmt, code: str, message: str) -> ExpansionError:  # noqa: N802 — an error with its line
    return ExpansionError([ParseIssue(s.ln, s.col, code, message)], "gcode")


def expand(lines: list[str], size: int) -> Iterator[tuple[int, str]]:
    """The blocks the control runs, in order, each (its line, its text with numbers for its
    expressions). The whole file is parsed first (every problem of it, with line and column,
    raised as one ParseError); the run raises at the first block that cannot run, or LimitError
    past the budget of executed blocks."""
    stmts: list = []  # Stmt and Plain
    issues: list[ParseIssue] = []
    for ln, raw in enumerate(lines, start=1):
        try:
            s = parse_statement(ln, raw)
        except MacroError as exc:
            issues.append(ParseIssue(ln, exc.col, exc.code, exc.message))
            continue
        if s is not None:
            stmts.append(s)
    if issues:
        raise ExpansionError(issues[:50], "gcode")
    prog = _Program(stmts)
    budget = min(MAX_BUDGET, max(MIN_BUDGET, BUDGET_PER_BYTE * size))
    return _Run(prog, budget).blocks()


_MCALL = re.compile(r"\bM\s*0*(97|98|99)(?![0-9.])|\bG\s*0*65(?![0-9.])", re.I)
_END = re.compile(r"\bM\s*0*(2|30)(?![0-9.])", re.I)


def _call_words(text: str) -> tuple[int, dict[str, float], str] | None:
    """A block's subprogram word (M97/M98/M99, G65): (its number, its block's words, the block
    without it and them) — None when it has none."""
    m = _MCALL.search(text)
    if m is None:
        return None
    kind = int(m.group(1)) if m.group(1) else 65
    words: dict[str, float] = {}
    rest = text[: m.start()] + " " * (m.end() - m.start()) + text[m.end() :]
    if kind == 99:
        return kind, words, rest if _WORDS.search(rest.replace("N", " ")) else ""
    keep = []
    for w in _WORDS.finditer(rest):
        words[w.group(1).upper()] = float(w.group(2))
    if kind == 65:  # every word of a G65 block is its argument
        return kind, words, ""
    for w in _WORDS.finditer(rest):
        if w.group(1).upper() not in "PLN":
            keep.append(w.group(0))
    return kind, words, " ".join(keep)


@dataclass
class _Call:
    back: int  # where it returns
    frame: Frame
    again: int  # M98 L: runs left after this one
    start: int


class _Run:
    """The control's run of a parsed program."""

    def __init__(self, prog: _Program, budget: int):
        self.prog, self.budget = prog, budget
        self.glob: dict[int | str, float] = {}
        self.main = self.frame = Frame({}, self.glob)
        self.calls: list[_Call] = []
        self.counters: dict[tuple[int, int], int] = {}  # (depth, repeat index) -> runs left

    def blocks(self) -> Iterator[tuple[int, str]]:
        stmts, n, i, executed = self.prog.stmts, len(self.prog.stmts), 0, 0
        while i < n:
            s = stmts[i]
            executed += 1
            if s.plain and executed <= self.budget:
                yield s.ln, s.text
                i += 1
                continue
            if executed > self.budget:
                raise LimitError(
                    "max_statements",
                    f"the program ran {self.budget:,} blocks without ending (an endless loop?), the last at line "
                    f"{s.ln}: the control's budget for a file of this size",
                    s.ln,
                    s.col,
                )
            try:
                out: list[tuple[int, str]] = []
                nxt = self.step(i, s, out)
            except MacroError as exc:
                raise ExpansionError([ParseIssue(s.ln, exc.col, exc.code, exc.message)], "gcode") from None
            yield from out
            if nxt < 0:  # the main program's end: what follows is its subprograms (and the closing %)
                yield from ((t.ln, "%") for t in stmts[i + 1 :] if t.text.strip() == "%")
                return
            i = nxt

    def step(self, i: int, s: Stmt, out: list[tuple[int, str]]) -> int:
        """Run statement i: its blocks into `out`; the next index (-1: the program ended)."""
        k, f = s.kind, self.frame
        if k == "block":
            if len(s.parts) == 1:
                text = s.text
            else:
                try:
                    text = "".join(p if isinstance(p, str) else _fmt(p(f)) for p in s.parts)
                except ValueError:
                    raise MacroError(s.col, "expression", "a value out of range in this block") from None
            call = _call_words(text)
            if call is None:
                out.append((s.ln, text))
                return -1 if _END.search(_strip_comments(text)) else i + 1
            kind, words, rest = call
            if rest.strip():
                out.append((s.ln, rest))
            return self.call(i, s, kind, words)
        if k in ("assign", "if_then"):
            if k == "if_then" and not s.expr(f):  # type: ignore[misc]
                return i + 1
            pairs = s.args if k == "assign" else s.then.args  # type: ignore[union-attr]
            values = [(ref(f), e(f)) for ref, e, _ in pairs]
            for key, v in values:
                if key == 0:
                    raise MacroError(s.col, "variable", "#0 is always empty: it cannot be set")
                (f.locals if _is_local(key) else self.glob)[key] = v
            return i + 1
        if k in ("goto", "if_goto"):
            if k == "if_goto" and not s.expr(f):  # type: ignore[misc]
                return i + 1
            label = s.target(f)  # type: ignore[misc]
            dest = self.prog.labels.get((self.prog.program_of(i), int(label))) if label == int(label) else None
            if dest is None:
                raise MacroError(s.col, "goto", f"GOTO {label:g}: no N{label:g} in this program")
            return dest
        if k == "while":
            return i + 1 if s.expr(f) else self.prog.ends[i] + 1  # type: ignore[misc]
        if k == "end":
            return self.prog.ends[i]
        if k == "program":
            if i == self.prog.header:
                out.append((s.ln, s.text))  # the program number, for the reader
                return i + 1
            raise MacroError(s.col, "subprogram", f"O{s.arg} begins where no M99 or M30 ended what runs before it")
        if k == "o":
            return self.oword(i, s)
        return i + 1

    def call(self, i: int, s: Stmt, kind: int, words: dict[str, float]) -> int:
        if kind == 99:
            if not self.calls:
                raise MacroError(s.col, "subprogram", "M99 in the main program repeats it without end")
            return self.back()
        target = words.get("P")
        if target is None or target != int(target):
            raise MacroError(s.col, "subprogram", f"{'G65' if kind == 65 else f'M{kind}'} needs the program number P")
        count = 1.0 if kind == 65 else words.get("L", 1.0)
        if count != int(count) or not 0 <= count <= 9999:
            raise MacroError(s.col, "subprogram", f"L{count:g}: a call's count is a whole number up to 9999")
        if kind == 97:  # Haas: a subprogram at an N label of this program
            dest = self.prog.labels.get((self.prog.program_of(i), int(target)))
            if dest is None:
                raise MacroError(s.col, "subprogram-missing", f"M97 P{int(target)}: no N{int(target)} in this program")
        else:
            dest = self.prog.programs.get(int(target))
            if dest is None:
                raise MacroError(
                    s.col, "subprogram-missing", f"P{int(target)}: program O{int(target)} is not in the file"
                )
        if count == 0:
            return i + 1
        frame = self.frame  # M98 and M97 share the caller's locals; G65 has its own, from its words
        if kind == 65:
            frame = Frame({G65_ARGS[c]: v for c, v in words.items() if c in G65_ARGS}, self.glob)
        return self.enter(i + 1, dest, frame, int(count) - 1, s)

    def enter(self, back: int, dest: int, frame: Frame, again: int, s: Stmt) -> int:
        if len(self.calls) >= MAX_DEPTH:
            raise MacroError(s.col, "recursion", f"calls nested more than {MAX_DEPTH} deep (a recursion?)")
        self.calls.append(_Call(back, frame, again, dest))
        self.frame = frame
        return dest

    def back(self) -> int:
        c = self.calls[-1]
        if c.again > 0:
            c.again -= 1
            return c.start
        self.calls.pop()
        self.frame = self.calls[-1].frame if self.calls else self.main
        return c.back

    def oword(self, i: int, s: Stmt) -> int:
        prog, f, w = self.prog, self.frame, s.word
        if w == "sub":  # a definition met on the way: over it
            return prog.subs[s.arg][1] + 1  # type: ignore[index]
        if w in ("endsub", "return"):
            if not self.calls:
                raise MacroError(s.col, "subprogram", f"o{_name(s.arg)} {w} outside a call")  # type: ignore[arg-type]
            return self.back()
        if w == "call":
            sub = prog.subs.get(s.arg)  # type: ignore[arg-type]
            if sub is None:
                tag = _name(s.arg if s.arg is not None else "")
                raise MacroError(s.col, "subprogram-missing", f"o{tag} call: no o{tag} sub in the file")
            frame = Frame({k + 1: a(f) for k, a in enumerate(s.args)}, self.glob)
            return self.enter(i + 1, sub[0] + 1, frame, 0, s)
        if w == "if":
            j = i
            while True:
                t = prog.stmts[j]
                if t.word == "else" or t.word == "endif" or (t.expr is not None and t.expr(f)):
                    return j + 1
                j = prog.match[j]
        if w in ("elseif", "else"):  # a branch that ran reaches the next one: to the endif
            return prog.match[-i - 1] + 1
        if w == "endif":
            return i + 1
        if w == "while":
            if i in prog.match and prog.stmts[prog.match[i]].word == "do":  # the end of a do … while
                return prog.match[i] + 1 if s.expr(f) else i + 1  # type: ignore[misc]
            return i + 1 if s.expr(f) else prog.match[i] + 1  # type: ignore[misc]
        if w == "endwhile":
            return prog.match[i]
        if w == "do":
            return i + 1
        if w == "repeat":
            times = s.expr(f)  # type: ignore[misc]
            if times != int(times) or times < 0:
                raise MacroError(s.col, "loop", f"repeat [{times:g}]: a count is a whole number")
            if times < 1:
                return prog.match[i] + 1
            self.counters[(len(self.calls), i)] = int(times)
            return i + 1
        if w == "endrepeat":
            key = (len(self.calls), prog.match[i])
            self.counters[key] -= 1
            return prog.match[i] + 1 if self.counters[key] > 0 else i + 1
        if w in ("break", "continue"):
            loop = prog.match[i]
            end = prog.match[loop]
            if w == "break":
                return end + 1
            return end if prog.stmts[loop].word != "while" else loop
        return i + 1
