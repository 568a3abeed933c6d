"""What the G-code reader accepts, and where the controls disagree: the codes (G and M, with
their modal groups, and those refused with their reason), and the dialects.

A dialect is detected from the file where it can be (a Haas-only code, a LinuxCNC o-word, a
Fanuc program number) and can always be given. Where controls disagree, the dialect decides:
G80 is a motion code on LinuxCNC and grbl (`G0 G80` in one block is a modal-group error) but
has its own group on Fanuc, Haas and Mach3 (`G00 G40 G80 G90` is one legal block); a canned
cycle repeats by L on LinuxCNC, by K on Fanuc and Haas; before any G98/G99 a cycle retracts to
the initial level on Fanuc, to the R plane on LinuxCNC.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Literal, get_args

from service.toolpath.formats.cycles import CYCLES

DialectName = Literal["fanuc", "haas", "mach3", "linuxcnc", "grbl", "sinumerik"]


@dataclass(frozen=True)
class Dialect:
    name: str
    title: str
    g80_group: str  # "motion" (LinuxCNC, grbl) or "cycle_cancel" (Fanuc, Haas, Mach3)
    repeat_word: str  # the canned-cycle repeat count: L (LinuxCNC) or K (Fanuc, Haas)
    extra_g: frozenset[int] = frozenset()  # codes (tenths) only this dialect has, taken as settings
    feed_out_to_clear: frozenset[int] = frozenset()  # cycles that feed out to the clearance plane (LinuxCNC)
    lacks_g: frozenset[int] = frozenset()  # codes (tenths) this dialect means otherwise: refused
    default_retract: int = 980  # a cycle's retract before any G98/G99: the initial level (Fanuc) or R (LinuxCNC)
    aliases: dict[int, int] = field(default_factory=dict)  # codes (tenths) read as their ISO equivalents
    sinumerik: bool = False  # the Sinumerik pre-pass (formats.sinumerik) runs on each block


FANUC_MODES = frozenset({51, 50, 80, 150, 501})  # Fanuc's mode words without geometry (SETTINGS_ONLY)
# G70/G700 inch, G71/G710 mm, G642/G641 continuous path, G60 exact stop, G500 (no settable frame)
SINUMERIK_ALIASES = {700: 200, 7000: 200, 710: 210, 7100: 210, 6420: 640, 6410: 640, 600: 610, 5000: 540}

DIALECTS: dict[str, Dialect] = {
    d.name: d
    for d in (
        Dialect("fanuc", "Fanuc and Fanuc-style posts", "cycle_cancel", "K", frozenset(FANUC_MODES)),
        Dialect(
            "haas",
            "Haas (Fanuc-style; G187 smoothing, G103 look-ahead)",
            "cycle_cancel",
            "K",
            frozenset(FANUC_MODES | {1870, 1030}),
        ),
        Dialect("mach3", "Mach3 / Mach4", "cycle_cancel", "L"),
        Dialect(
            "linuxcnc",
            "LinuxCNC (rs274ngc)",
            "motion",
            "L",
            feed_out_to_clear=frozenset({740, 840, 890}),
            default_retract=990,
            lacks_g=frozenset({760}),
        ),
        Dialect("grbl", "grbl", "motion", "L", lacks_g=frozenset(CYCLES - {800})),
        Dialect(
            "sinumerik",
            "Siemens Sinumerik 840D",
            "motion",
            "L",
            lacks_g=frozenset(CYCLES | {800}),
            aliases=SINUMERIK_ALIASES,
            sinumerik=True,
        ),
    )
}
if tuple(DIALECTS) != get_args(DialectName):
    raise ImportError("DialectName and DIALECTS disagree")

_SINUMERIK = re.compile(
    r"\bMSG\s*\(|\bTRAORI\b|\bSUPA\b|\bCYCLE8\d\d\b|\bG64[12]\b|\bA?TRANS\b|\bTRAFOOF\b|"
    r"\bMCALL\b|\bG[67][01]0\b|\bTURN\s*=",
    re.I,
)
_HAAS = re.compile(r"\bG\s*(187|103)\b|\bHAAS\b", re.I)
_LINUXCNC = re.compile(
    r"^\s*(N\d+\s*)?o\s*(<[^>]*>|\d+)\s*(sub|endsub|call|if|elseif|else|endif|do|while|endwhile|repeat|endrepeat|"
    r"return|break|continue)\b|\bG\s*64\s*P|\bLINUXCNC\b",
    re.I | re.M,
)
_FANUC = re.compile(r"^\s*(O\s*\d+|:\s*\d+)", re.I | re.M)
_MACH3 = re.compile(r"\bMACH\s*[34]\b", re.I)
_GRBL = re.compile(r"^\s*\$[A-Z0-9]|\bGRBL\b", re.I | re.M)


def detect_dialect(text: str) -> str:
    """The dialect a program's own words tell (its first 2000 lines); fanuc when none does."""
    head = "\n".join(text.split("\n", 2000)[:2000])
    for name, pattern in (
        ("sinumerik", _SINUMERIK),
        ("haas", _HAAS),
        ("linuxcnc", _LINUXCNC),
        ("mach3", _MACH3),
        ("grbl", _GRBL),
        ("fanuc", _FANUC),
    ):
        if pattern.search(head):
            return name
    return "fanuc"


# G codes in tenths (G90.1 -> 901) and the modal group of each accepted one
G_GROUP = {
    0: "motion",
    10: "motion",
    20: "motion",
    30: "motion",
    **{c: "motion" for c in CYCLES},
    170: "plane",
    180: "plane",
    190: "plane",
    200: "units",
    210: "units",
    900: "distance",
    910: "distance",
    901: "arc_distance",
    911: "arc_distance",
    400: "cutter_comp",
    410: "cutter_comp",
    420: "cutter_comp",
    411: "cutter_comp",
    421: "cutter_comp",
    430: "tool_length",
    490: "tool_length",
    **{c: "coordinate_system" for c in (540, 541, 550, 560, 570, 580, 590, 591, 592, 593)},
    610: "path_control",
    611: "path_control",
    640: "path_control",
    940: "feed_mode",
    680: "rotation",
    690: "rotation",
    500: "scaling",
    980: "cycle_return",
    990: "cycle_return",
    970: "spindle_mode",
    40: "non_modal",
    280: "non_modal",
    300: "non_modal",
    530: "non_modal",
    520: "non_modal",
    920: "non_modal",
    921: "non_modal",
    922: "non_modal",
    923: "non_modal",
    100: "non_modal",
    51: "smoothing",
    50: "high_speed",
    80: "look_ahead",
    150: "polar",
    501: "mirror",
    1870: "smoothing",
    1030: "look_ahead",
}
# machining-mode settings: no geometry (a warning): Fanuc's G5.1 Q (AI contour), G5 P (HPCC),
# G8 P (look-ahead), G15 (polar coordinates off), G50.1 (mirror image off); Haas's G187, G103
SETTINGS_ONLY = frozenset({51, 50, 80, 150, 501, 1870, 1030})
G_REJECT = {
    160: ("transform", "polar coordinates (G16) are not supported"),
    511: ("transform", "programmable mirror image (G51.1) is not supported"),
    440: ("tool-length-offset", "a negative tool length offset (G44) is not supported: use G43"),
    510: ("transform", "scaling (G51) is not supported"),
    930: ("inverse-time", "inverse-time feed (G93) is not supported"),
    950: ("unsupported-code", "feed per revolution (G95) is not supported"),
    870: ("canned-cycle", "back boring (G87) goes under the part through a bore the nominal part has not got"),
    434: ("five-axis", "G43.4 (tool centre point control) is 5-axis: not supported"),
}

# M codes: the accepted ones by group; others a machine function without geometry (warned)
M_GROUP = {
    0: "stop",
    1: "stop",
    2: "stop",
    30: "stop",
    3: "spindle",
    4: "spindle",
    5: "spindle",
    6: "tool_change",
    7: "coolant",
    8: "coolant",
    9: "coolant",
    19: "spindle_orient",
    29: "rigid_tap",
}
M_REJECT = {
    98: ("subprogram", "subprogram call (M98) is not supported: send the program expanded"),
    99: ("subprogram", "subprogram return (M99) is not supported"),
    97: ("subprogram", "local subprogram call (M97) is not supported: send the program expanded"),
    128: ("five-axis", "M128 (tool centre point management) is 5-axis: not supported"),
}

# words taken as values; D and H are checked against G41/G43 so that those are named first
VALUE_WORDS = frozenset("XYZIJKRFSTPDHQLABCE")
LETTER_REJECT = {
    "O": (
        "subprogram",
        "O words (subprograms, o-codes) are not supported but as the program number on its own first block",
    ),
    "U": ("extra-axis", "axis U is not supported"),
    "V": ("extra-axis", "axis V is not supported"),
    "W": ("extra-axis", "axis W is not supported"),
}
CHAR_REJECT = {
    "#": ("variable", "variables (#) are not supported"),
    "[": ("expression", "expressions ([ ]) are not supported"),
    "/": ("block-delete", "block delete (/) is not supported: the path would depend on a switch"),
}
