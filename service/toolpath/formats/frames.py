"""Work offsets as a request gives them: where each coordinate system's zero is, in the part's
coordinates (mm), by its G code: {"G55": [x, y, z], "G54.1 P3": [...], "G59.2": [...]}. G54 is
the part's own frame (its zero at the part's zero) unless given."""

from __future__ import annotations

import json
import math
import re

from service.errors import ParameterError

# the codes (tenths) of the work coordinate systems and LinuxCNC's G10 L2 P numbers of them
SYSTEMS = (540, 550, 560, 570, 580, 590, 591, 592, 593)
EXTENDED = 541  # Fanuc's G54.1 P1..P48: the key is 5410 + P
MAX_EXTENDED = 48


def system_name(key: int) -> str:
    if key > 5410:
        return f"G54.1 P{key - 5410}"
    return f"G{key // 10}" if key % 10 == 0 else f"G{key // 10}.{key % 10}"


_NAME = re.compile(r"^\s*G\s*(5[4-9])(?:\.(\d))?\s*(?:P\s*(\d+))?\s*$", re.I)


def system_key(name: str) -> int | None:
    """The key of a system's name (G55, G59.1, G54.1 P7), or None."""
    m = _NAME.match(name)
    if not m:
        return None
    code = int(m.group(1)) * 10 + int(m.group(2) or 0)
    if code == EXTENDED:
        p = int(m.group(3) or 0)
        return 5410 + p if 1 <= p <= MAX_EXTENDED else None
    return code if code in SYSTEMS and m.group(3) is None else None


def parse_work_offsets(text: str | None) -> tuple[tuple[int, tuple[float, float, float]], ...]:
    """The request's work_offsets, checked: a JSON object of systems to three numbers (mm)."""
    if not text:
        return ()
    try:
        doc = json.loads(text)
    except ValueError as exc:
        raise ParameterError("work_offsets", f"not JSON: {exc}") from None
    if not isinstance(doc, dict) or not doc:
        raise ParameterError("work_offsets", 'a JSON object of systems: {"G55": [x, y, z], "G54.1 P2": [...]} (mm)')
    out = {}
    for name, value in doc.items():
        key = system_key(str(name))
        if key is None:
            raise ParameterError(
                "work_offsets", f"{str(name)[:20]!r} is no work offset (G54-G59, G59.1-3, G54.1 P1-48)"
            )
        ok = isinstance(value, list) and len(value) == 3
        ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value)
        if not ok or any(abs(v) > 1e5 for v in value):
            raise ParameterError("work_offsets", f"{name}: give [x, y, z], three finite numbers in mm within 100 m")
        out[key] = (float(value[0]), float(value[1]), float(value[2]))
    return tuple(sorted(out.items()))
