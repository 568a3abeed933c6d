"""Canned drilling cycles (G73, G76, G81–G86, G88, G89) expanded into the moves they stand for,
as LinuxCNC's rs274ngc does it (and Fanuc means it): per hole, a rapid across at the current
level (up to the R plane first when below it), a rapid down to the R plane, the cycle's feeds,
pecks and dwells, and a retract to the clearance plane (the initial level after G98, the R
plane after G99).

Where the two disagree, the dialect says: LinuxCNC's G84 (tapping) and G89 (boring with a dwell)
feed out straight to the clearance plane, Fanuc's to the R plane and then rapid; G76 is fine boring on Fanuc and a lathe
threading cycle on LinuxCNC (refused there).

Pecks: G83 retracts to the R plane after each peck of depth Q and comes back down to PECK_CLEARANCE
above the previous depth; G73 (chip breaking) backs off by PECK_CLEARANCE only. Both are machine
parameters on a Fanuc (No. 5114, 5115) that the file does not give: LinuxCNC's fixed 0.010 inch
(0.254 mm) is taken for every dialect. G76 (fine boring) shifts the tool off the wall by Q before
its rapid out, in a direction the machine's parameters set: the shift is towards the bore's
inside and cuts nothing, so the rapid out is taken straight up. G88's manual retraction is taken
as a rapid straight up.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

PECK_CLEARANCE = 0.254  # mm (0.010 inch): G73 back-off, G83 stop short of the previous depth
CYCLES = frozenset({730, 760, 810, 820, 830, 840, 740, 850, 860, 880, 890})  # G codes in tenths
# the cycles that leave the bottom of the hole by a feed back to the R plane (tapping, reaming,
# boring with a dwell); the others by a rapid. A dwell (P) is time, not geometry.
FEED_OUT = frozenset({740, 840, 850, 890})

Move = tuple[float, float, float, bool]  # x, y, z (mm), rapid


@dataclass(frozen=True)
class Hole:
    """One hole of a cycle, mm: its XY, the R plane, the bottom, the clearance plane the
    retract goes to, the peck depth Q (G73, G83; 0 elsewhere) and, where the pecks after the
    first differ from it (APT's SUBPECK), theirs."""

    x: float
    y: float
    r: float
    bottom: float
    clear: float
    q: float = 0.0
    q_next: float = 0.0  # 0: every peck is q
    degression: float = 0.0  # Sinumerik's DAM: each peck this less than the last, not below it


MOST_PECKS = 1_000_000  # counted one by one (a degression) no further: more is more than any file may make


def peck_count(depth: float, first: float, then: float, less: float = 0.0, floor: float = 0.0) -> int:
    """How many pecks drill `depth` mm: the first `first` deep, each next `then` deep or, with
    `less`, that much shorter than the last but not under `floor` (counted up to MOST_PECKS + 1
    only). Every peck is > 0 deep."""
    if depth <= 0:
        return 0
    if not (first > 0 and then > 0 and (floor > 0 or not less)):
        raise ValueError("a peck must be deeper than 0")
    if not less:
        more = (depth - first) / then  # infinite for a subnormal peck (5e-324): over the count
        return 1 + max(0, math.ceil(more - 1e-9)) if more <= MOST_PECKS else MOST_PECKS + 1
    n, done, peck = 0, 0.0, first
    while done < depth - 1e-12 and n <= MOST_PECKS:
        n, done, peck = n + 1, done + peck, max(peck - less, floor)
    return n


def hole_moves(
    code: int,
    hole: Hole,
    start: tuple[float, float, float],
    feed_out_to_clear: frozenset[int] = frozenset(),
    reserve: Callable[[int], None] | None = None,
) -> Iterator[Move]:
    """The moves of one hole of cycle `code` (in tenths: 810 for G81) from `start`, one at a
    time. G84 and G89 feed out to the R plane on Fanuc, straight to the clearance plane on
    LinuxCNC (the codes in `feed_out_to_clear`). `reserve` is told how many moves, at most,
    before any is made."""
    if reserve is not None:
        pecks = 1
        if code in (730, 830):
            q = hole.q
            pecks = peck_count(hole.r - hole.bottom, q, hole.q_next or q, hole.degression, hole.degression)
        reserve(5 + 3 * pecks)
    x, y, z0 = start
    level = z0
    if level < hole.r:  # below the R plane: up to it first, where the tool is
        yield (x, y, hole.r, True)
        level = hole.r
    yield (hole.x, hole.y, level, True)  # across at the current level
    if level != hole.r:
        yield (hole.x, hole.y, hole.r, True)
    if code in (730, 830):
        yield from _pecks(code, hole)
    else:
        yield (hole.x, hole.y, hole.bottom, False)
        if code in feed_out_to_clear:
            yield (hole.x, hole.y, hole.clear, False)
            return
        if code in FEED_OUT:
            yield (hole.x, hole.y, hole.r, False)
    yield (hole.x, hole.y, hole.clear, True)


def _pecks(code: int, hole: Hole) -> Iterator[Move]:
    """Pecks of depth Q down to the bottom: G83 rapids out to the R plane between them and back
    down to PECK_CLEARANCE above the depth reached; G73 only backs off by PECK_CLEARANCE."""
    depth, peck = hole.r, hole.q
    while depth > hole.bottom:
        if depth != hole.r:
            if code == 830:
                yield (hole.x, hole.y, hole.r, True)
            yield (hole.x, hole.y, depth + PECK_CLEARANCE, True)
            if hole.degression:
                peck = max(peck - hole.degression, hole.degression)
            else:
                peck = hole.q_next or hole.q
        depth = max(depth - peck, hole.bottom)
        yield (hole.x, hole.y, depth, False)


def heidenhain_drilling(
    number: int,
    q: dict[int, float],
    scale: float,
    shift_z: float = 0.0,
    reserve: Callable[[int], None] | None = None,
) -> Iterator[tuple[float, bool]]:
    """The Z moves (mm, rapid) of a Heidenhain CYCL DEF 200 or 203 at one hole, from its Q
    parameters (file units): to the set-up clearance above the surface (Q203 + Q200), pecks of
    Q202 fed (203: less Q212 each time, not under Q205), between pecks back to the set-up clearance
    and down to the set-up clearance above the depth reached (203 with Q213 > 0: back by Q256 only,
    a full retract every Q213 breaks), then to the 2nd set-up clearance (Q203 + Q204).
    `reserve` is told how many moves, at most, before any is made."""
    s = scale
    surface = q[203] * s + shift_z
    setup, bottom = surface + q[200] * s, surface + q[201] * s
    second = surface + max(q[204], q[200]) * s
    peck = (q.get(202, 0.0) or -q[201]) * s
    depth, breaks = surface, 0
    dec, min_peck = q.get(212, 0.0) * s, q.get(205, 0.0) * s
    if not peck > 0:
        raise ValueError("Q202 (the peck depth) must be > 0")
    if reserve is not None:
        less = dec if number == 203 else 0.0
        reserve(3 + 3 * peck_count(surface - bottom, peck, peck, less, min_peck or dec))
    yield (setup, True)
    while depth > bottom + 1e-12:
        depth = max(depth - peck, bottom)
        yield (depth, False)
        if depth <= bottom + 1e-12:
            break
        breaks += 1
        if number == 203 and q.get(213, 0.0) > 0 and breaks % int(q[213]) != 0:
            yield (depth + q.get(256, 0.2) * s, True)  # chip breaking: back off only
        else:
            yield (setup, True)
            yield (depth + q[200] * s, True)
        if number == 203 and dec:
            peck = max(peck - dec, min_peck or dec)
    yield (setup, True)
    yield (second, True)
