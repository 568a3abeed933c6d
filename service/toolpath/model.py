"""The toolpath model every reader produces: CL points in mm with their move kind, feed,
source line and pass breaks."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal, get_args

import numpy as np

from service.errors import LimitError

Reference = Literal["center", "tip"]  # the CL point: the ball's centre or the tool's tip
REFERENCES: tuple[str, ...] = get_args(Reference)
INCH = 25.4


@dataclass(frozen=True)
class Limits:
    """Limits on inputs, each a guard against a runaway or hostile file."""

    max_bytes: int = 64 * 1024 * 1024  # a 1-million-line G-code file is ~30 MB
    max_line_length: int = 256  # characters (spec)
    max_points: int = 5_000_000
    # and at most this many per byte of the file (never fewer than MIN_POINTS): a few bytes
    # cannot expand into millions of points (pecks of a nanometre, a million turns, repeats)
    points_per_byte: int = 100
    max_abs_coordinate: float = 100_000.0  # mm: 100 m, far outside any milling machine
    max_errors: int = 50  # stop collecting parse issues after this many

    def points_for(self, size: int) -> int:
        """The points a file of `size` bytes may make, expanded (arcs, cycles, splines)."""
        return min(self.max_points, max(MIN_POINTS, self.points_per_byte * size))


MIN_POINTS = 100_000  # what any file may make, however short (a helix of a hundred turns at 1 µm)
DEFAULT_LIMITS = Limits()


@dataclass
class Toolpath:
    """A sequence of cutter-location (CL) points joined by straight segments.

    points : (n, 3) float64, mm — the CL points, in `reference` (ball centre or tool tip)
    rapid : (n,) bool — the move that ends at point i is a rapid (G0, APT RAPID)
    feed : (n,) float64, mm/min — feed rate of that move, NaN where the file gives none
    line : (n,) int64 — the source line that produced point i (1-based)
    breaks : (n,) bool — point i starts a new pass: there is no segment from i-1 to i
    tool_radius : mm, when the file gives it (APT CUTTER/TLDATA)
    """

    points: np.ndarray
    rapid: np.ndarray
    feed: np.ndarray
    line: np.ndarray
    breaks: np.ndarray
    reference: str = "tip"
    tool_radius: float | None = None
    source_format: str = ""
    source_units: str = "mm"
    warnings: list[str] = field(default_factory=list)
    program: str | None = None  # the program number or name the file gives (O1001, :1234)
    dialect: str | None = None  # the G-code dialect the file was read as
    # how a program written from it starts the machine (a reference toolpath's): the spindle's
    # speed (rpm; None: a path written as bare moves, no machine code) and the coolant
    spindle: float | None = None
    coolant: bool = False
    # the cutters, where the file names them (APT CUTTER, a G-code program's tool changes) and
    # they are not one ball: service.toolpath.cutters.Tool each; tool[i] the one that makes the
    # move ending at point i
    tools: list[Any] | None = None
    tool: np.ndarray | None = None
    # where each of `tools` (or the one ball) came from, as the report says it: "T3, line 12:
    # the post's tool comment"; set by service.check.admission.resolve_tools
    tool_sources: list[str] | None = None
    # a G-code program's tool changes as the file gives them, before their tools are known:
    # (first point, T number, line); service.check.certify resolves them into tools and tool
    tool_calls: list[tuple[int, int, int]] | None = None

    def __post_init__(self) -> None:
        self.points = np.asarray(self.points, dtype=np.float64).reshape(-1, 3)
        n = len(self.points)
        self.rapid = np.asarray(self.rapid, dtype=bool).reshape(n)
        self.feed = np.asarray(self.feed, dtype=np.float64).reshape(n)
        self.line = np.asarray(self.line, dtype=np.int64).reshape(n)
        self.breaks = np.asarray(self.breaks, dtype=bool).reshape(n)
        if n:
            self.breaks[0] = True
        if self.tool is not None:
            self.tool = np.asarray(self.tool, dtype=np.int64).reshape(n)
        if self.reference not in REFERENCES:
            raise ValueError(f"reference must be one of {REFERENCES}, got {self.reference!r}")

    def __len__(self) -> int:
        return len(self.points)

    def centers(self, tool_radius: float) -> np.ndarray:
        """(n, 3) ball centres, mm."""
        if self.reference == "center":
            return self.points
        return np.asarray(self.points + np.array([0.0, 0.0, tool_radius]))

    def segments(self) -> tuple[np.ndarray, np.ndarray]:
        """Indices (a, b) of the segments a -> b: consecutive points not across a break."""
        idx = np.nonzero(~self.breaks[1:])[0]
        return idx, idx + 1


def tool_indices(changes: list[tuple[int, int]], n: int) -> np.ndarray:
    """(n,) the tool index of each point from (first point, tool index) changes, in order."""
    out = np.zeros(n, np.int64)
    for start, index in changes:
        out[start:] = index
    return out


class PathBuilder:
    """Accumulates points while a reader walks a file (plain lists: fast appends), never more
    than `cap`: what expands (an arc, a cycle's pecks, a spline) asks for its count first
    (`reserve`), before it makes any of them."""

    __slots__ = ("x", "y", "z", "rapid", "feed", "line", "brk", "cap", "size", "max_points")

    def __init__(self, limits: Limits | None = None, size: int = 0) -> None:
        """limits : the reader's (DEFAULT_LIMITS); size : the file's, in bytes (0: unknown, and
        then only max_points holds)."""
        limits = limits or DEFAULT_LIMITS
        self.cap = limits.points_for(size) if size else limits.max_points
        self.size, self.max_points = size, limits.max_points
        self.x: list[float] = []
        self.y: list[float] = []
        self.z: list[float] = []
        self.rapid: list[bool] = []
        self.feed: list[float] = []
        self.line: list[int] = []
        self.brk: list[bool] = []

    def add(self, x: float, y: float, z: float, rapid: bool, feed: float, line: int, brk: bool = False) -> None:
        self.x.append(x)
        self.y.append(y)
        self.z.append(z)
        self.rapid.append(rapid)
        self.feed.append(feed)
        self.line.append(line)
        self.brk.append(brk)
        if len(self.x) > self.cap:
            raise self.over(0, line)

    def __len__(self) -> int:
        return len(self.x)

    def reserve(self, n: int, line: int, column: int = 1, what: str = "this block") -> None:
        """Room for `n` more points, or LimitError at the block that asks (line, column): what
        it would have made and the limit it meets."""
        if len(self.x) + n > self.cap:
            raise self.over(n, line, column, what)

    def over(self, n: int, line: int, column: int = 1, what: str = "this block") -> LimitError:
        made = len(self.x)
        if self.cap < self.max_points:
            cap = f"{self.cap:,} points, what a file of {self.size:,} bytes may make (points_per_byte)"
            limit = "points_per_byte"
        else:
            cap, limit = f"{self.cap:,} points (max_points)", "max_points"
        if n <= 0:  # one point more, of a plain move
            told = "the toolpath goes on"
        else:
            told = f"{what} would make {n:,} points" + (f" (and {made:,} before it)" if made else "")
        return LimitError(limit, f"line {line}: {told}, over the limit of {cap}", line=line, column=column)

    def build(self, **kw: Any) -> Toolpath:
        pts = (
            np.column_stack(
                [np.asarray(self.x, np.float64), np.asarray(self.y, np.float64), np.asarray(self.z, np.float64)]
            )
            if self.x
            else np.empty((0, 3))
        )
        return Toolpath(
            pts,
            np.asarray(self.rapid, bool),
            np.asarray(self.feed, np.float64),
            np.asarray(self.line, np.int64),
            np.asarray(self.brk, bool),
            **kw,
        )
