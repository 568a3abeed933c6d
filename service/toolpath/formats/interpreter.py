"""The G-code interpreter's state and its general path: the blocks the fast path of
`gcode.read_gcode` does not take (modal codes, arcs, canned cycles, machine moves, every
problem with its line and column). See gcode.py for what a program is taken to mean.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable

from service.errors import ParseError, ParseIssue
from service.toolpath.formats.arcs import PLANES, arc_centre, arc_chords, arc_points, circle_through
from service.toolpath.formats.compensation import TOLERANCE, CompensationError, Compensator, CompRadii, Segment
from service.toolpath.formats.cycles import CYCLES, Hole, hole_moves
from service.toolpath.formats.dialects import (
    CHAR_REJECT,
    G_GROUP,
    G_REJECT,
    LETTER_REJECT,
    M_GROUP,
    M_REJECT,
    SETTINGS_ONLY,
    VALUE_WORDS,
    Dialect,
)
from service.toolpath.formats.frames import EXTENDED, MAX_EXTENDED, SYSTEMS, system_name
from service.toolpath.formats.gcode_words import (
    MAX_NUMBER,
    TOKEN,
    Block,
    Issues,
    fmt_code,
    token_column,
)
from service.toolpath.formats.sinumerik import Prepared
from service.toolpath.formats.sinumerik_cycles import SinumerikCycle, SinumerikCycleError
from service.toolpath.model import INCH, Limits, PathBuilder, Toolpath

AXES = "XYZ"
CIP = 99990  # the motion code of Sinumerik's CIP, beyond every G code


def _posted_as_wear(text: str, number: int) -> bool:
    """Mastercam's tool comment says the post offset the path and the control adds the wear
    only (`( T1 | FLAT END MILL - 6 | H1 | D1 | WEAR COMP | TOOL DIA. - 6. )`)."""
    m = re.search(rf"\(\s*T{number}\s*\|[^)]*\|\s*(CONTROL|WEAR|REVERSE WEAR|COMPUTER)\s+COMP\s*\|", text, re.I)
    return m is not None and "WEAR" in m.group(1).upper()


class Reader:
    """The interpreter's state, and the general path for every block the fast path does not take."""

    def __init__(self, units: str | None, dialect: Dialect, chord_tolerance: float, limits: Limits, size: int = 0,
                 radii: CompRadii | None = None, text: str = "",
                 work_offsets: tuple[tuple[int, tuple[float, float, float]], ...] = (),
                 ijk: str = "start"):  # fmt: skip
        self.units, self.dialect, self.tol, self.limits = units, dialect, chord_tolerance, limits
        self.issues = Issues(limits)
        self.path = PathBuilder(limits, size)
        self.pos = [0.0, 0.0, 0.0]
        self.known = [False, False, False]
        self.all_known = False
        self.motion: int | None = None
        self.base_motion: int | None = None  # the last of G0 G1 G2 G3: what G80 returns to on Fanuc
        self.absolute, self.arc_absolute = True, ijk == "absolute"  # G90.1 / G91.1 switch it
        self.ijk_from_end = ijk == "end"  # the post measures I J K from the arc's end
        self.plane = 170
        self.file_units: str | None = None
        self.scale: float | None = None
        self.feed = math.nan
        self.ended = False
        self.tlo = False  # a tool length offset (G43) is active
        self.uses_tlo = False
        self.uncompensated: tuple[int, int] | None = None  # first feed move without G43: (line, column)
        self.retract = dialect.default_retract  # G98: back to the initial level; G99: to the R plane
        self.cycle_words: dict[str, float] = {}  # R, Z, Q, P: sticky within a cycle
        self.cycle_initial: float | None = None  # the level where the current cycle began
        self.lost_at: int | None = None  # the line where a machine move left the position unknown
        self.program: str | None = None
        self.warnings: list[str] = []
        self.settings_seen: dict[str, int] = {}  # codes without geometry -> first line
        self.frame = [0.0, 0.0, 0.0]  # added to absolute coordinates, mm: the work offset, G92/G52 and TRANS
        self.trans = [0.0, 0.0, 0.0]  # Sinumerik TRANS/ATRANS, mm
        self.work: dict[int, list[float]] = {540: [0.0, 0.0, 0.0]}  # each system's zero (part coordinates, mm)
        self.work.update({k: list(v) for k, v in work_offsets})
        self.system = 540  # the active work coordinate system (G54)
        self.shift = [0.0, 0.0, 0.0]  # G92 / G52 (LinuxCNC keeps both in one register), mm
        self.shift_on = True  # G92.2 suspends the shift, G92.3 restores it
        self.offsets_used: dict[str, int] = {}  # systems and shifts the program used -> first line
        # G68: (centre x, y in the work system, cos, sin): program XY turned about it into the work system
        self.rot: tuple[float, float, float, float] | None = None
        self.framed = False  # a frame or a modal call is on: the fast path (which knows neither) stands aside
        self.modal_call: SinumerikCycle | None = None  # Sinumerik MCALL CYCLE8x(…): drills after each move
        self.t_selected: int | None = None  # T: the tool made ready
        self.t_active: int | None = None  # the tool M6 put in the spindle
        self.tool_calls: list[tuple[int, int, int]] = []  # (first point, T number, line)
        self.t_words: list[tuple[int, int, int]] = []  # every T, for a program with no M6
        self.radii = radii or CompRadii()  # where G41/G42 take their radius (besides the tool comments)
        self.text = text  # the program: its tool comments give compensation radii
        self.comp: Compensator | None = None  # G41/G42 on: the moves go through it
        self.comp_exit = False  # G40 given: the next move leaves compensation
        self.comps: list[tuple[int, str, Compensator]] = []  # (line, what it took for the radius, the stretch)
        self._reframe()  # a G54 the request moved

    # -------------------------------------------------------------------- blocks

    def tokens(self, ln: int, body: str) -> Block | None:
        """The block's words, or None (an issue recorded) when a token cannot be read."""
        b = Block(ln, body)
        toks = TOKEN.findall(body)
        for t, (letter, num, junk) in enumerate(toks):
            if junk or not num:
                col = token_column(body, t)
                if junk:
                    why, msg = CHAR_REJECT.get(junk, ("unexpected-character", f"unexpected character {junk!r}"))
                    self.issues.add(ln, col, why, msg)
                else:
                    up = letter.upper()
                    self.issues.add(
                        ln, col, *LETTER_REJECT.get(up, ("missing-number", f"letter {up} without a number"))
                    )
                return None
            up = letter.upper()
            if (
                up == "E"
                and t
                and toks[t - 1][1]
                and body[token_column(body, t) - 2 : token_column(body, t) - 1] in "0123456789."
            ):
                self.issues.add(
                    ln,
                    token_column(body, t),
                    "bad-number",
                    f"{toks[t - 1][0]}{toks[t - 1][1]}{letter}{num}: G-code numbers have no exponent",
                )
                return None
            if up in VALUE_WORDS:
                if up in b.words:
                    self.issues.add(ln, token_column(body, t), "repeated-word", f"word {up} appears twice in the block")
                    return None
                v = float(num)
                if abs(v) > MAX_NUMBER:
                    self.issues.add(ln, token_column(body, t), "number-range", f"{up}{num} is out of range")
                    return None
                b.words[up] = v
                b.widx[up] = t
            elif up == "G":
                code = int(round(float(num) * 10))
                b.gcodes.append((self.dialect.aliases.get(code, code), t))
            elif up == "M":
                b.mcodes.append((int(round(float(num) * 10)), t))
            elif up == "N":
                if "." in num or num[0] in "+-":
                    self.issues.add(
                        ln, token_column(body, t), "bad-number", f"line number N{num} is not a whole number"
                    )
                    return None
            elif up in LETTER_REJECT:
                self.issues.add(ln, token_column(body, t), *LETTER_REJECT[up])
                return None
            else:
                self.issues.add(ln, token_column(body, t), "unsupported-word", f"word {up} is not supported")
                return None
        return b

    def codes(self, b: Block) -> tuple[dict[str, int], dict[str, int]]:
        """The block's accepted G codes by modal group, and M codes by group. A refused code is
        an issue and is left out: the block's other words still apply."""
        ln = b.ln
        groups: dict[str, int] = {}
        mgroups: dict[str, int] = {}
        for code, t in b.gcodes:
            col = token_column(b.body, t)
            if code in G_REJECT:
                self.issues.add(ln, col, *G_REJECT[code])
                continue
            if code in self.dialect.lacks_g:
                self.issues.add(
                    ln,
                    col,
                    "unsupported-code",
                    f"G{fmt_code(code)} is not a code of {self.dialect.title} (give the dialect if it is another)",
                )
                continue
            grp = self.dialect.g80_group if code == 800 else G_GROUP.get(code)
            if grp is None or (code in SETTINGS_ONLY and code not in self.dialect.extra_g):
                extra = f" on {self.dialect.title}" if code in SETTINGS_ONLY else ""
                self.issues.add(ln, col, "unsupported-code", f"G{fmt_code(code)} is not supported{extra}")
                continue
            if grp in groups and grp != "non_modal":
                self.issues.add(
                    ln,
                    col,
                    "modal-group",
                    f"G{fmt_code(groups[grp])} and G{fmt_code(code)} are in the same modal group ({grp})",
                )
                continue
            if grp == "non_modal" and "non_modal" in groups:
                self.issues.add(
                    ln, col, "modal-group", f"G{fmt_code(groups[grp])} and G{fmt_code(code)} cannot share a block"
                )
                continue
            groups[grp] = code
        for code, t in b.mcodes:
            col = token_column(b.body, t)
            mc = code // 10 if code % 10 == 0 else None
            if mc in M_REJECT:
                self.issues.add(ln, col, *M_REJECT[mc])
            elif mc is None:
                self.issues.add(ln, col, "unsupported-code", f"M{fmt_code(code)} is not supported")
            elif mc not in M_GROUP:
                self.settings_seen.setdefault(f"M{mc}", ln)
            elif M_GROUP[mc] in mgroups:
                self.issues.add(
                    ln, col, "modal-group", f"M{mgroups[M_GROUP[mc]]} and M{mc} are in the same modal group"
                )
            else:
                mgroups[M_GROUP[mc]] = mc
        return groups, mgroups

    def block(self, b: Block) -> None:
        issues, ln, words = self.issues, b.ln, b.words
        groups, mgroups = self.codes(b)
        for axis in "ABC":  # a rotary axis held at its zero is the setup of a 3-axis job
            if axis in words and words[axis] != 0.0:
                issues.add(
                    ln,
                    b.col(axis),
                    "rotary-axis",
                    f"rotary axis {axis} moves to {words[axis]:g}: only "
                    f"{axis}0, the setup's position, is accepted (3-axis milling)",
                )
        if "E" in words and words["E"] != 1.0:
            issues.add(
                ln,
                b.col("E"),
                "work-offset",
                f"E{words['E']:g} selects a work offset the file does not "
                "define; only the first (E1, like G54) is accepted",
            )
        tool_block = "tool_change" in mgroups or "T" in words  # registers named with the tool: no geometry
        if "T" in words:
            t = words["T"]
            if t != int(t) or t < 0:
                issues.add(ln, b.col("T"), "bad-tool-number", f"T{t:g}: a tool number is a whole number >= 0")
            else:
                self.t_selected = int(t)
                if not self.t_words or self.t_words[-1][1] != int(t):
                    self.t_words.append((len(self.path), int(t), ln))
        if "tool_change" in mgroups and self.comp is not None:
            col = next((token_column(b.body, t) for c, t in b.mcodes if c == 60), 1)
            issues.add(ln, col, "compensation-on", "a tool change with cutter compensation on (G40 first)")
        if "tool_change" in mgroups:
            if self.t_selected is None:
                col = next((token_column(b.body, t) for c, t in b.mcodes if c == 60), 1)
                issues.add(ln, col, "tool-change-without-t", "M6 changes to no tool: no T was given before it")
            elif self.t_selected != self.t_active:
                self.t_active = self.t_selected
                self.tool_calls.append((len(self.path), self.t_active, ln))
        for code in groups.values():
            if code in SETTINGS_ONLY:
                self.settings_seen.setdefault(f"G{fmt_code(code)}", ln)
        nonmodal = groups.get("non_modal")
        if b.machine:
            nonmodal = 530  # SUPA
        if b.cip is not None:
            self.motion = CIP  # modal, as G2/G3
        if "F" in words:
            if words["F"] < 0:
                issues.add(ln, b.col("F"), "bad-feed", "feed rate F must not be negative")
                return
            self.feed = words["F"]  # in file units per minute; scaled when units are known
        if "units" in groups and not self._units(b, groups["units"]):
            return
        if "plane" in groups:
            if self.comp is not None and groups["plane"] != self.plane:
                issues.add(ln, b.gcol(groups["plane"]), "compensation-on", "a plane change with cutter compensation on")
            self.plane = groups["plane"]
        if "distance" in groups:
            self.absolute = groups["distance"] == 900
        if "arc_distance" in groups:
            self.arc_absolute = groups["arc_distance"] == 901
        if "cycle_return" in groups:
            self.retract = groups["cycle_return"]
        if "tool_length" in groups:
            self._tool_length(b, groups["tool_length"])
        elif "H" in words and not tool_block:
            issues.add(ln, b.col("H"), "unsupported-word", "word H (tool length offset number) goes with G43")
        if "D" in words and self.dialect.sinumerik:  # D0 / Dn: Sinumerik's tool offset off / on (G49 / G43)
            self.tlo = words["D"] != 0.0
            self.uses_tlo |= self.tlo
        elif "D" in words and not tool_block and groups.get("cutter_comp") not in (410, 420, 411, 421):
            issues.add(ln, b.col("D"), "unsupported-word", "word D (cutter radius offset number) goes with G41/G42")
        if "cutter_comp" in groups:
            self._cutter_comp(b, groups["cutter_comp"])
        if nonmodal == 40:
            if "P" not in words:
                issues.add(ln, b.gcol(40), "dwell-without-p", "G4 needs its dwell time P")
            elif b.has("XYZIJKR"):
                issues.add(ln, b.gcol(40), "dwell-with-axes", "G4 takes no axis words")
            return
        if nonmodal == 100:
            self._g10(b)
            return
        if nonmodal in (520, 920, 921, 922, 923):
            self._shift(b, nonmodal)
            return
        if "coordinate_system" in groups and not self._system(b, groups["coordinate_system"]):
            return
        if "rotation" in groups and not self._rotation(b, groups["rotation"]):
            return
        if "mirror" in groups:  # G50.1 X… Y…: the mirror image cancelled on the axes named, no move
            return
        motion_code = groups.get("motion")
        if motion_code is not None or groups.get("cycle_cancel") == 800:
            new = None if motion_code in (None, 800) else motion_code
            if motion_code is None and self.dialect.g80_group == "cycle_cancel":
                new = self.base_motion  # Fanuc: the cycle group cancelled, group 01 goes on
            if new in (0, 10, 20, 30):
                self.base_motion = new
            if new in CYCLES and new != self.motion:
                self.cycle_initial = self.pos[2] if self.known[2] else None
            if new not in CYCLES:
                self.cycle_words, self.cycle_initial = {}, None
            self.motion = new
        if "P" in words and not (
            groups.get("path_control") == 640
            or groups.get("smoothing") == 1870
            or "high_speed" in groups
            or "look_ahead" in groups
            or self.motion in CYCLES
            or groups.get("coordinate_system") == EXTENDED
        ):
            issues.add(
                ln, b.col("P"), "unsupported-word", "word P is only accepted with G4, G64, G187 or a canned cycle"
            )
            return
        if "Q" in words and not (self.motion in (730, 830, 760) or groups.get("smoothing") == 51):
            issues.add(ln, b.col("Q"), "unsupported-word", "word Q is only accepted with G73, G83, G76 or G5.1")
            return
        if "L" in words and not (self.motion in CYCLES and self.dialect.repeat_word == "L"):
            issues.add(
                ln,
                b.col("L"),
                "canned-cycle" if self.motion in CYCLES else "unsupported-word",
                f"word L is not a canned cycle's repeat count on {self.dialect.title}",
            )
            return
        has_axes = b.has("XYZ")
        if nonmodal in (280, 300, 530):
            self._machine_move(b, nonmodal)
        elif has_axes or b.has("IJKR"):
            self._move(b)
        if "stop" in mgroups and mgroups["stop"] in (2, 30):
            self.ended = True
            self._end_compensation()

    def sinumerik(self, ln: int, p: Prepared) -> bool:
        """What the Sinumerik pre-pass found: a problem, a frame, settings. False when the block
        is done with (a frame, or a problem)."""
        for name in p.settings:
            self.settings_seen.setdefault(name, ln)
        if p.problem is not None:
            col, code, msg = p.problem
            self.issues.add(ln, col, code, msg)
            return False
        if p.frame is not None:
            kind, words = p.frame
            if words and self.scale is None:
                self.issues.add(ln, 1, "units-missing", f"{kind} before G70/G71: its offsets have no unit")
                return False
            base = self.trans if kind == "ATRANS" else [0.0, 0.0, 0.0]
            self.trans = [base[k] + words.get(a, 0.0) * (self.scale or 1.0) for k, a in enumerate(AXES)]
            self._reframe()
            return False
        return True

    def sinumerik_calls(self, ln: int, p: Prepared, moved: bool) -> None:
        """After a Sinumerik block: its drilling cycle called once where the tool is, or the
        modal call's after a block that moved; then MCALL's start or end for the blocks after."""
        if p.call is not None and not p.call.modal:
            self._drill(ln, p.call)
        elif moved and self.modal_call is not None and p.call is None:
            self._drill(ln, self.modal_call)
        if p.call is not None and p.call.modal:
            self.modal_call = p.call
        elif p.mcall_off:
            self.modal_call = None
        self._reframe()

    def _reframe(self) -> None:
        """The frame of absolute coordinates (the work offset, the shift, TRANS); the fast path
        stands aside while a frame, a modal call or compensation is on."""
        work, shift = self.work[self.system], self.shift if self.shift_on else [0.0, 0.0, 0.0]
        self.frame = [work[k] + shift[k] + self.trans[k] for k in range(3)]
        self.framed = (
            self.frame != [0.0, 0.0, 0.0]
            or self.modal_call is not None
            or self.comp is not None
            or self.rot is not None
        )

    def _drill(self, ln: int, call: SinumerikCycle) -> None:
        if self.plane != 170:
            self.issues.add(ln, call.col, "canned-cycle", "drilling cycles are accepted in the G17 plane only")
            return
        if not self.all_known:
            self.issues.add(ln, call.col, "position-unknown", f"{call.name} from an unknown position")
            return
        if self.comp is not None:
            self.issues.add(ln, call.col, "compensation-on", f"{call.name} with cutter compensation on (G40 first)")
            return
        try:
            hole = call.hole(self.pos[0], self.pos[1], self.scale or 1.0, self.frame[2])
        except SinumerikCycleError as exc:
            self.issues.add(ln, call.col, "canned-cycle", str(exc))
            return
        room = self._reserve(ln, call.col, call.name)
        for mx, my, mz, rapid in hole_moves(call.code, hole, (self.pos[0], self.pos[1], self.pos[2]), reserve=room):
            self._add((mx, my, mz), rapid, ln)
        self.pos = [hole.x, hole.y, hole.clear]

    def _units(self, b: Block, code: int) -> bool:
        u = "inch" if code == 200 else "mm"
        if self.units is not None and u != self.units:
            self.issues.add(b.ln, b.gcol(code), "units-conflict", f"the file says {u}, the request says {self.units}")
            return False
        if self.scale is not None and self.file_units is not None and u != self.file_units:
            self.issues.add(b.ln, b.gcol(code), "units-change", "units change in the middle of the program")
            return False
        self.file_units, self.scale = u, (INCH if u == "inch" else 1.0)
        return True

    def _tool_length(self, b: Block, code: int) -> None:
        if code == 490:
            self.tlo = False
            return
        if "H" not in b.words:
            self.issues.add(b.ln, b.gcol(430), "tool-length-offset", "G43 needs the offset number H")
            return
        self.tlo = self.uses_tlo = True

    def _g10(self, b: Block) -> None:
        """G10 L2 P n: system n's zero at X Y Z (part coordinates); G10 L20 P n: where the tool
        is, X Y Z in system n. P0 is the active system, P1-P9 G54-G59.3; other L: tool data."""
        words = b.words
        if words.get("L") not in (2.0, 20.0):
            self.settings_seen.setdefault("G10 (tool data)", b.ln)
            return
        self._units_known(b)
        p = words.get("P", 0.0)
        if p != int(p) or not 0 <= p <= len(SYSTEMS):
            self.issues.add(b.ln, b.col("P"), "work-offset", f"G10 L{words['L']:g} P{p:g}: P is 0 to {len(SYSTEMS)}")
            return
        if words.get("R", 0.0) != 0.0:
            self.issues.add(b.ln, b.col("R"), "transform", "G10 L2 R (a rotated coordinate system) is not supported")
            return
        key = SYSTEMS[int(p) - 1] if p else self.system
        scale = self.scale or 1.0
        zero = list(self.work.get(key, [0.0, 0.0, 0.0]))
        shift = self.shift if self.shift_on else [0.0, 0.0, 0.0]
        for k, a in enumerate(AXES):
            if a not in words:
                continue
            if words["L"] == 2.0:
                zero[k] = words[a] * scale
            elif not self.known[k]:
                self.issues.add(b.ln, b.col(a), "position-unknown", f"G10 L20 {a} from an unknown position")
                return
            else:  # the tool's position reads as the word in system n
                zero[k] = self.pos[k] - words[a] * scale - shift[k] - self.trans[k]
        self.work[key] = zero
        self.offsets_used.setdefault(f"{system_name(key)} (G10 line {b.ln})", b.ln)
        self._reframe()

    def _system(self, b: Block, code: int) -> bool:
        """G54-G59, G59.1-3, G54.1 P n: the work coordinate system of the coordinates after it."""
        key = code
        if code == EXTENDED:
            p = b.words.get("P", 0.0)
            if p != int(p) or not 1 <= p <= MAX_EXTENDED:
                self.issues.add(b.ln, b.gcol(code), "work-offset", f"G54.1 needs P1 to P{MAX_EXTENDED}")
                return False
            key = 5410 + int(p)
        if key not in self.work:
            self.issues.add(
                b.ln, b.gcol(code), "work-offset",
                f"{system_name(key)}: its offset is neither set in the file (G10 L2) nor given: give work_offsets="
                f'{{"{system_name(key)}": [x, y, z]}} (mm, where its zero is in the part\'s coordinates)',
            )  # fmt: skip
            return False
        if key != 540:
            self.offsets_used.setdefault(system_name(key), b.ln)
        self.system = key
        self._reframe()
        return True

    def _shift(self, b: Block, code: int) -> None:
        """G92 (the tool's position reads as X Y Z), G52 (a local shift of X Y Z), G92.1 (both
        cleared), G92.2 (suspended), G92.3 (restored): one register, as LinuxCNC keeps it."""
        self._units_known(b)
        scale, words = self.scale or 1.0, b.words
        if code in (920, 520):
            if not b.has(AXES):
                self.issues.add(b.ln, b.gcol(code), "transform", f"G{fmt_code(code)} needs an axis word")
                return
            work = self.work[self.system]
            for k, a in enumerate(AXES):
                if a not in words:
                    continue
                if code == 520:
                    self.shift[k] = words[a] * scale
                elif not self.known[k]:
                    self.issues.add(b.ln, b.col(a), "position-unknown", f"G92 {a} from an unknown position")
                    return
                else:
                    self.shift[k] = self.pos[k] - words[a] * scale - work[k] - self.trans[k]
            self.shift_on = True
            self.offsets_used.setdefault(f"G{fmt_code(code)}", b.ln)
        elif code == 921:
            self.shift, self.shift_on = [0.0, 0.0, 0.0], True
        else:
            self.shift_on = code == 923
        self._reframe()

    def _units_known(self, b: Block) -> None:
        """The units of the first move: the file's, else the request's, else the end (every issue so far)."""
        if self.scale is None:
            if self.units is None:
                self.issues.add(
                    b.ln,
                    b.col("XYZIJKR"),
                    "units-missing",
                    "no G20/G21 before the first move: the units are unknown (give them in the request)",
                )
                raise ParseError(self.issues.items, "gcode")
            self.scale, self.file_units = (INCH if self.units == "inch" else 1.0), self.units

    def _target(self, b: Block, incremental: bool | None = None) -> tuple[list[float], list[bool]] | None:
        """The position the block's X Y Z name, mm, and which axes are known there (absolute
        coordinates through the programmable frame, Sinumerik's TRANS)."""
        self._units_known(b)
        default = self.absolute if incremental is None else not incremental
        if self.rot is not None and b.has("XY"):
            return self._rotated_target(b, default)
        target, tknown = list(self.pos), list(self.known)
        scale = self.scale or 1.0
        max_abs = self.limits.max_abs_coordinate
        for k, letter in enumerate(AXES):
            if letter in b.words:
                v = b.words[letter] * scale
                absolute = {"abs": True, "inc": False}.get(b.per_word.get(letter, ""), default)
                if absolute:
                    target[k], tknown[k] = v + self.frame[k], True
                elif self.known[k]:
                    target[k] = self.pos[k] + v
                else:
                    self.issues.add(
                        b.ln, b.col(letter), "position-unknown", f"incremental {letter} from an unknown position"
                    )
                    return None
                if abs(target[k]) > max_abs:
                    self.issues.add(
                        b.ln,
                        b.col(letter),
                        "coordinate-range",
                        f"{letter} = {target[k]:g} mm is outside +-{max_abs:g} mm",
                    )
                    return None
        return target, tknown

    def _part_xy(self, px: float, py: float) -> tuple[float, float]:
        """Program XY (mm, the work system's, before G68) where they are in the part."""
        assert self.rot is not None
        cx, cy, c, s = self.rot
        return (self.frame[0] + cx + c * (px - cx) - s * (py - cy), self.frame[1] + cy + s * (px - cx) + c * (py - cy))

    def _program_xy(self, x: float, y: float) -> tuple[float, float]:
        """A part position in program XY (the inverse of _part_xy)."""
        assert self.rot is not None
        cx, cy, c, s = self.rot
        qx, qy = x - self.frame[0] - cx, y - self.frame[1] - cy
        return (cx + c * qx + s * qy, cy - s * qx + c * qy)

    def _rotated_target(self, b: Block, absolute: bool) -> tuple[list[float], list[bool]] | None:
        """The target of a block under G68: its words in the turned program frame (an axis not
        named keeps its program coordinate, not its part one), turned into the part's."""
        scale, max_abs = self.scale or 1.0, self.limits.max_abs_coordinate
        known = self.known[0] and self.known[1]
        prog: list[float | None] = list(self._program_xy(self.pos[0], self.pos[1])) if known else [None, None]
        for k, letter in enumerate("XY"):
            if letter in b.words:
                v = b.words[letter] * scale
                here = prog[k]
                if {"abs": True, "inc": False}.get(b.per_word.get(letter, ""), absolute):
                    prog[k] = v
                elif here is not None:
                    prog[k] = here + v
                else:
                    prog[k] = None
        px, py = prog
        if px is None or py is None:  # both are needed to turn either
            self.issues.add(b.ln, b.col("XY"), "position-unknown", "a move under G68 from an unknown X Y position")
            return None
        x, y = self._part_xy(px, py)
        target, tknown = [x, y, self.pos[2]], [True, True, self.known[2]]
        if "Z" in b.words:
            v = b.words["Z"] * scale
            if {"abs": True, "inc": False}.get(b.per_word.get("Z", ""), absolute):
                target[2], tknown[2] = v + self.frame[2], True
            elif self.known[2]:
                target[2] = self.pos[2] + v
            else:
                self.issues.add(b.ln, b.col("Z"), "position-unknown", "incremental Z from an unknown position")
                return None
        for k, letter in enumerate(AXES):
            if abs(target[k]) > max_abs:
                self.issues.add(b.ln, b.col(letter), "coordinate-range",
                                f"{letter} = {target[k]:g} mm is outside +-{max_abs:g} mm")  # fmt: skip
                return None
        return target, tknown

    def _rotation(self, b: Block, code: int) -> bool:
        """G68 X Y R: the program's XY turned by R degrees about X Y (the work system's; the
        tool's position when they are not given); G69 back. False: the block is done (G68's X Y
        are its centre, not a move)."""
        if code == 690:
            self.rot = None
            self._reframe()
            return True
        col = b.gcol(code)
        if self.plane != 170 or self.dialect.sinumerik or not self.absolute:
            why = "in the G17 plane and G90 only" if not self.dialect.sinumerik else "not a Sinumerik code (ROT)"
            self.issues.add(b.ln, col, "transform", f"G68 rotation is accepted {why}")
            return False
        if "R" not in b.words:
            self.issues.add(b.ln, col, "transform", "G68 needs its angle R (degrees)")
            return False
        self._units_known(b)
        scale = self.scale or 1.0
        if self.rot is not None:  # a new centre is in the work system: the old rotation first undone
            here = self._program_xy(self.pos[0], self.pos[1])
        else:
            here = (self.pos[0] - self.frame[0], self.pos[1] - self.frame[1])
        if not all(a in b.words for a in "XY") and not (self.known[0] and self.known[1]):
            self.issues.add(b.ln, col, "position-unknown", "G68 without its centre X Y, from an unknown position")
            return False
        cx = b.words["X"] * scale if "X" in b.words else here[0]
        cy = b.words["Y"] * scale if "Y" in b.words else here[1]
        a = math.radians(b.words["R"])
        self.rot = (cx, cy, math.cos(a), math.sin(a))
        self.offsets_used.setdefault(f"G68 R{b.words['R']:g} (line {b.ln})", b.ln)
        self._reframe()
        return False

    def _reserve(self, ln: int, col: int, what: str) -> Callable[[int], None]:
        """What an expansion at this block asks before it makes its points (PathBuilder.reserve)."""
        return lambda n: self.path.reserve(n, ln, col, what)

    def _add(self, p, rapid: bool, ln: int, brk: bool = False) -> None:
        fmm = self.feed * (self.scale or 1.0)
        self.path.add(p[0], p[1], p[2], rapid, fmm, ln, brk)
        if not rapid and not self.tlo and self.uncompensated is None:
            self.uncompensated = (ln, 1)

    def _arrive(self, target: list[float], tknown: list[bool], rapid: bool, ln: int) -> bool:
        """Moves whose start is unknown: the first fully known position starts a pass (with a
        warning), a move that leaves axes unknown only updates what is known. True when the
        move was taken care of here."""
        if self.all_known:
            return False
        before = self.known  # the axes moves before this one made known (none: it is the first)
        self.pos, self.known = target, tknown
        if all(tknown):
            self.all_known = True
            if self.lost_at is not None:
                self.warnings.append(
                    f"line {ln}: the path resumes here; the moves since line {self.lost_at} go "
                    "through machine positions the file does not give (G28, G30, G53)"
                )
                self.lost_at = None
            elif not len(self.path) and any(before):
                self.warnings.append(f"line {ln}: the path starts here; the moves before it reach no known position")
            self.path.add(target[0], target[1], target[2], rapid, self.feed * (self.scale or 1.0), ln, True)
        return True

    def _move(self, b: Block) -> None:
        ln, motion = b.ln, self.motion
        if self.ended:
            self.issues.add(ln, 1, "after-end", "motion after the end of the program (M2/M30)")
            return
        if motion is None:
            self.issues.add(
                ln,
                b.col("XYZIJKR"),
                "no-motion-mode",
                "coordinates without a motion mode (G0, G1, G2, G3 or a canned cycle)",
            )
            return
        if self.comp is not None and (motion in CYCLES or motion == CIP):
            self.issues.add(ln, b.col("XYZIJKR"), "compensation-on",
                            "a canned cycle or CIP with cutter compensation on (G40 first)")  # fmt: skip
            return
        if motion in CYCLES:
            self._cycle(b)
            return
        if motion == CIP:
            self._cip(b)
            return
        if b.has("IJKR") and motion in (0, 10):
            self.issues.add(ln, b.col("IJKR"), "arc-word-without-arc", "I, J, K or R given outside an arc (G2/G3)")
            return
        t = self._target(b)
        if t is None:
            return
        target, tknown = t
        if not self.all_known:
            if self.comp is not None:
                self.issues.add(ln, b.col("XYZ"), "position-unknown", "cutter compensation from an unknown position")
                return
            if motion in (20, 30) and all(tknown):
                self.issues.add(ln, 1, "position-unknown", "arc from an unknown position")
            self._arrive(target, tknown, motion == 0, ln)
            return
        if self.comp is not None:
            self._compensated(b, target, motion)
            self.pos = target
            return
        if motion in (0, 10):
            self._add(target, motion == 0, ln)
        else:
            pts = self._arc(b, target, motion == 30)
            if pts is None:
                return
            for p in pts:
                self._add(p, False, ln)
        self.pos = target

    def _cip(self, b: Block) -> None:
        """Sinumerik's arc through an intermediate point."""
        if b.cip is None:
            self.issues.add(b.ln, 1, "arc-centre-missing", "CIP needs its intermediate point I1= J1= K1= in each block")
            return
        t = self._target(b)
        if t is None:
            return
        target, tknown = t
        if not (self.all_known and all(tknown)):
            self.issues.add(b.ln, 1, "position-unknown", "CIP from an unknown position")
            return
        scale = self.scale or 1.0
        mid = [b.cip[a] * scale + self.frame[k] for k, a in enumerate("IJK")]
        pts = circle_through(self.pos, mid, target, self.tol, self._reserve(b.ln, 1, "this CIP"))
        if pts is None:
            self.issues.add(b.ln, 1, "arc-radius", "CIP: the start, intermediate and end points are on one line")
            return
        for p in pts:
            self._add(p, False, b.ln)
        self.pos = target

    def _machine_move(self, b: Block, code: int) -> None:
        """G28/G30: through the intermediate point the axis words give (in the current distance
        mode) to a home position the file does not know; G53: to machine coordinates. The axes
        named (all of them for a bare G28/G30) are unknown afterwards."""
        self._units_known(b)
        if self.comp is not None:
            self.issues.add(b.ln, b.gcol(code), "compensation-on",
                            f"G{fmt_code(code)} with cutter compensation on (G40 and a move first)")  # fmt: skip
            return
        named = [k for k, a in enumerate(AXES) if a in b.words]
        if code in (280, 300) and named and self.all_known:  # the intermediate point, when it is known
            t = self._target(b)
            if t is None:
                return
            self._add(t[0], True, b.ln)
            self.pos = t[0]
        if code == 530 and not named and not b.has("ABC"):
            self.issues.add(b.ln, b.gcol(code), "machine-move", "G53 without axis words moves nothing")
            return
        for k in named or range(3):
            self.known[k] = False
        if self.all_known:
            self.lost_at = b.ln
        self.all_known = False

    def _cycle(self, b: Block) -> None:
        """One block of a canned cycle: its holes (the repeats) expanded into moves."""
        ln, code, words = b.ln, self.motion, b.words
        assert code is not None
        self._units_known(b)
        if self.plane != 170:
            self.issues.add(ln, b.col("XYZR"), "canned-cycle", "canned cycles are accepted in the G17 plane only")
            return
        for k in "RZQP":
            if k in words:
                self.cycle_words[k] = words[k]
        missing = [k for k in ("RZ" + ("Q" if code in (730, 830) else "")) if k not in self.cycle_words]
        if missing:
            self.issues.add(
                ln,
                b.col("XYZR"),
                "canned-cycle",
                f"G{code // 10} needs {' and '.join(missing)} (none given since the cycle began)",
            )
            return
        if code in (730, 830) and not self.cycle_words["Q"] > 0:
            self.issues.add(ln, b.col("Q"), "canned-cycle", f"G{code // 10} needs a peck depth Q > 0")
            return
        if not (self.all_known and self.cycle_initial is not None):
            self.issues.add(
                ln,
                b.col("XYZR"),
                "position-unknown",
                "canned cycle from an unknown position: give X, Y and Z before it",
            )
            return
        if b.has("IJ"):
            self.issues.add(ln, b.col("IJ"), "canned-cycle", "I and J are not words of G81-G89 here")
            return
        repeat_word = self.dialect.repeat_word
        other = "K" if repeat_word == "L" else "L"
        if other in words:
            self.issues.add(
                ln,
                b.col(other),
                "canned-cycle",
                f"{self.dialect.title} repeats a canned cycle by {repeat_word}, not {other}",
            )
            return
        repeats = words.get(repeat_word, 1.0)
        if repeats != int(repeats) or not 0 <= repeats <= 10_000:
            self.issues.add(ln, b.col(repeat_word), "canned-cycle", f"{repeat_word} (repeats) must be a whole number")
            return
        scale = self.scale or 1.0
        cw = self.cycle_words
        if self.absolute:  # through the work offset and shift
            r, bottom = cw["R"] * scale + self.frame[2], cw["Z"] * scale + self.frame[2]
        else:  # R from the level the block starts at, the bottom from R
            r = self.pos[2] + cw["R"] * scale
            bottom = r + cw["Z"] * scale
        if bottom > r:
            self.issues.add(ln, b.col("Z"), "canned-cycle", "the hole's bottom Z lies above its R plane")
            return
        clear = r if self.retract == 990 else max(self.cycle_initial, r)
        xy = {k: v for k, v in words.items() if k in "XY"}
        for _ in range(int(repeats)):
            x, y = self.pos[0], self.pos[1]
            if self.rot is not None:  # the hole's X Y in the turned program frame
                px, py = self._program_xy(x, y)
                if self.absolute:
                    px, py = xy.get("X", px / scale) * scale, xy.get("Y", py / scale) * scale
                else:
                    px, py = px + xy.get("X", 0.0) * scale, py + xy.get("Y", 0.0) * scale
                x, y = self._part_xy(px, py)
            elif self.absolute:
                x = xy["X"] * scale + self.frame[0] if "X" in xy else x
                y = xy["Y"] * scale + self.frame[1] if "Y" in xy else y
            else:
                x, y = x + xy.get("X", 0.0) * scale, y + xy.get("Y", 0.0) * scale
            moves = hole_moves(
                code,
                Hole(x, y, r, bottom, clear, cw.get("Q", 0.0) * scale),
                (self.pos[0], self.pos[1], self.pos[2]),
                self.dialect.feed_out_to_clear,
                self._reserve(ln, b.col("Q" if code in (730, 830) else "XYZR"), f"this G{code // 10} hole"),
            )
            for mx, my, mz, rapid in moves:
                self._add((mx, my, mz), rapid, ln)
            self.pos = [x, y, clear]

    def _arc_words(self, b: Block) -> dict[str, float]:
        """The block's words, its I J K in the arc mode of the program (Sinumerik's AC()/IC() turned)."""
        words, scale = b.words, self.scale or 1.0
        centre_words = {k: v for k, v in b.per_word.items() if k in "IJK"}
        if centre_words:  # Sinumerik I=AC(…) / I=IC(…): this coordinate of the centre in the other mode
            words = dict(words)
            for letter, mode in centre_words.items():
                k = "IJK".index(letter)
                if mode == "abs" and not self.arc_absolute:  # through the frame, as from the start
                    words[letter] = (words[letter] * scale + self.frame[k] - self.pos[k]) / scale
                elif mode == "inc" and self.arc_absolute:
                    words[letter] = (self.pos[k] + words[letter] * scale) / scale
        if self.rot is not None and ("I" in words or "J" in words):  # G68: the centre turned with the program
            words = dict(words)
            i, j = words.get("I", 0.0), words.get("J", 0.0)
            if self.arc_absolute:
                ci, cj = self._part_xy(i * scale, j * scale)
                words["I"], words["J"] = ci / scale, cj / scale
            else:
                _, _, c, s = self.rot
                words["I"], words["J"] = c * i - s * j, s * i + c * j
            return words
        if self.arc_absolute and self.frame != [0.0, 0.0, 0.0]:  # G90.1: an absolute centre, through the frame
            words = dict(words)
            for k, letter in enumerate("IJK"):
                if letter in words and b.per_word.get(letter) != "inc":
                    words[letter] += self.frame[k] / scale
        return words

    def _arc(self, b: Block, end: list[float], ccw: bool) -> list[list[float]] | None:
        words, scale = self._arc_words(b), self.scale or 1.0
        room = self._reserve(b.ln, b.col("IJKR"), "this arc")
        pts, problem = arc_points(
            words,
            self.pos,
            end,
            self.plane,
            ccw,
            self.arc_absolute,
            scale,
            self.tol,
            b.turns,
            room,
            self.ijk_from_end,
        )
        if problem is not None:
            code, letters, msg = problem
            self.issues.add(b.ln, b.col(letters), code, msg)
        return pts

    # -------------------------------------------------------------------- compensation

    def _cutter_comp(self, b: Block, code: int) -> None:
        """G40, or G41/G42 (G41.1/G42.1) with the radius they take: the moves after go through a
        Compensator until the move after G40."""
        if code == 400:
            if self.comp is not None and self.comp.entered:
                self.comp_exit = True
            elif self.comp is not None:  # on and off with no move between: nothing happened
                self.comp = None
                self._reframe()
            return
        col = b.gcol(code)
        if self.comp is not None:
            why = "the move after G40 first" if self.comp_exit else "G40 and a move first"
            self.issues.add(b.ln, col, "compensation-on", f"G{fmt_code(code)} while cutter compensation is on ({why})")
            return
        if self.plane != 170:
            self.issues.add(b.ln, col, "compensation-plane", "cutter compensation is accepted in the G17 plane only")
            return
        found = self._comp_radius(b, code)
        if found is None:
            return
        radius, source = found
        self.comp = Compensator(1 if code in (410, 411) else -1, radius, self._emit)
        self.comp_exit = False
        self.comps.append((b.ln, source, self.comp))
        self._reframe()

    def _comp_radius(self, b: Block, code: int) -> tuple[float, str] | None:
        """(the radius, mm, and where it came from) of a G41/G42 block, or None (an issue said)."""
        self._units_known(b)
        scale, words, radii, name = self.scale or 1.0, b.words, self.radii, f"G{fmt_code(code)}"
        if code in (411, 421):  # LinuxCNC's dynamic compensation: D is the diameter itself
            if "D" not in words or words["D"] < 0:
                self.issues.add(b.ln, b.gcol(code), "compensation-radius", f"{name} needs the tool's diameter D >= 0")
                return None
            return words["D"] * scale / 2, f"D{words['D']:g} (the diameter)"
        if radii.mode == "wear":
            return radii.wear, "the wear only (cutter_comp=wear: the post offset the path)"
        if "D" in words and not self.dialect.sinumerik:
            d = words["D"]
            if d != int(d) or d < 0:
                self.issues.add(b.ln, b.col("D"), "compensation-radius", f"D{d:g}: an offset number is a whole number")
                return None
            number: int | None = int(d)
            if number == 0:
                return radii.wear, "D0 (no radius)"
        else:  # LinuxCNC's G41 alone, Sinumerik's D (the edge of the tool in the spindle): the tool's
            number = self.t_active if self.t_active is not None else self.t_selected
        if radii.mode is None and number is not None and _posted_as_wear(self.text, number):
            return radii.wear, f"the wear only (T{number}'s comment says WEAR COMP: the post offset the path)"
        table = dict(radii.tools)
        if number is not None and number in table:
            return table[number] / 2 + radii.wear, f"T{number}'s {table[number]:g} mm diameter (the tool table)"
        if number is not None:
            from service.toolpath.cutters import diameters_from_comments

            comments = diameters_from_comments(self.text, scale)
            if number in comments:
                return comments[number] / 2 + radii.wear, f"T{number}'s {comments[number]:g} mm diameter (its comment)"
        if radii.one is not None and len({t for _, t, _ in self.t_words}) <= 1:
            return radii.one / 2 + radii.wear, f"the {radii.one:g} mm diameter of the request's tool"
        said = f"D{number}" if "D" in words else f"the tool in the spindle (T{number})" if number else "no tool"
        self.issues.add(
            b.ln, b.col("D") if "D" in words else b.gcol(code), "compensation-radius",
            f"{name} compensates by {said}, whose radius nothing gives: give tools= (T{number or 1}), or tool= / "
            "tool_radius= for a program's only tool; or cutter_comp=wear if the post already offset the path",
        )  # fmt: skip
        return None

    def _compensated(self, b: Block, target: list[float], motion: int) -> None:
        """A move with compensation on (or the move that leaves it)."""
        comp = self.comp
        assert comp is not None
        feed = self.feed * (self.scale or 1.0)
        col = b.col("XYZIJKR")
        try:
            if self.comp_exit:
                if motion not in (0, 10):
                    self.issues.add(b.ln, col, "compensation-exit",
                                    "the move just after G40 must be straight, not an arc")  # fmt: skip
                    return
                comp.exit_line(target, motion == 0, feed, b.ln)
                self.comp, self.comp_exit = None, False
                self._reframe()
            elif motion in (0, 10):
                comp.line(self.pos, target, motion == 0, feed, b.ln)
            else:
                if b.turns:
                    self.issues.add(b.ln, col, "compensation-on", "TURN= with cutter compensation on")
                    return
                centre, full, problem = arc_centre(self._arc_words(b), self.pos, target, self.plane, motion == 30,
                                                   self.arc_absolute, self.scale or 1.0, self.ijk_from_end)  # fmt: skip
                if centre is None:
                    assert problem is not None
                    self.issues.add(b.ln, b.col(problem[1]), problem[0], problem[2])
                    return
                comp.arc(self.pos, target, centre, motion == 30, bool(full), feed, b.ln)
        except CompensationError as exc:
            self.issues.add(b.ln, col, exc.code, exc.message)

    def _emit(self, seg: Segment) -> None:
        """A compensated segment into the path: a line's end, or an arc's chords."""
        if seg.centre is None:
            pts = [seg.end]
        else:
            room = self._reserve(seg.ln, 1, "this compensated arc")
            pts = arc_chords(seg.start, seg.end, seg.centre, PLANES[170], seg.ccw, seg.full, self.tol, 0, room)
        for p in pts:
            self.path.add(p[0], p[1], p[2], seg.rapid, seg.feed, seg.ln, False)
            if not seg.rapid and not self.tlo and self.uncompensated is None:
                self.uncompensated = (seg.ln, 1)

    def _end_compensation(self) -> None:
        """The program ends (M2/M30, or its text) with compensation on: the held moves out."""
        if self.comp is not None:
            self.comp.flush()
            self.comp, self.comp_exit = None, False
            self._reframe()

    def _compensation_warnings(self) -> list[str]:
        out = []
        for ln, source, comp in self.comps:
            side = "left (G41)" if comp.side > 0 else "right (G42)"
            out.append(f"line {ln}: the contour is compensated to the {side} by {comp.r:g} mm, {source}")
            if comp.entry_turn is not None and abs(comp.entry_turn) > TOLERANCE and self.dialect.name != "linuxcnc":
                out.append(
                    f"line {ln}: the compensation's entry move is not in line with the move after it "
                    f"({math.degrees(comp.entry_turn):.3g} deg): its end is computed as LinuxCNC does (offset across "
                    f"the entry); a {self.dialect.name.capitalize()} control's start-up type may end it elsewhere"
                )
        return out

    # -------------------------------------------------------------------- the end

    def finish(self, n_lines: int, percent_open: bool, percent_closed: bool, reference: str) -> Toolpath:
        self._end_compensation()
        if percent_open and not percent_closed and not self.issues.items:
            self.issues.add(n_lines, 1, "unclosed-percent", "the program opened with % is not closed by %")
        if self.uses_tlo and self.uncompensated is not None and not self.issues.items:
            ln, col = self.uncompensated
            self.issues.add(
                ln,
                col,
                "no-length-offset",
                "a feed move without a tool length offset, in a program "
                "that uses them (G43 H): its coordinates are not the tip's",
            )
        if self.issues.items:
            raise ParseError(self.issues.items, "gcode")
        if len(self.path) == 0:
            raise ParseError(
                [ParseIssue(max(1, n_lines), 1, "no-motion", "the program has no move from a known position")], "gcode"
            )
        self.warnings[:0] = self._compensation_warnings()
        if self.offsets_used:
            named = ", ".join(f"{k} (line {v})" if "line" not in k else k for k, v in self.offsets_used.items())
            self.warnings.insert(0, f"coordinates through work offsets and shifts: {named}")
        if self.settings_seen:
            named = ", ".join(f"{k} (line {v})" for k, v in sorted(self.settings_seen.items(), key=lambda kv: kv[1]))
            self.warnings.append(f"taken as machine settings without geometry, ignored: {named}")
        return self.path.build(
            reference=reference,
            source_format="gcode",
            source_units=self.file_units or "mm",
            warnings=self.warnings,
            program=self.program,
            dialect=self.dialect.name,
            # a program with no M6 at all (manual changes: Mach3, grbl) changes with its T words
            tool_calls=self.tool_calls or self.t_words or None,
        )
