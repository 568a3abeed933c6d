"""numba kernels of the checking means: projection, drop-cutter, Z-buffer, nominal heights,
NURBS evaluation, in-face tests, path decimation. They take the named tuples of `data`.

numba's on-disk cache checks only the timestamp of a function's own file, not those of the
kernels it calls from other modules (nor of the constants they fold in, cad/kinds.py), so an
edited kernel could leave a stale compiled caller behind. The cache therefore lives in a
folder named by a hash of all kernel sources and of cad/kinds.py (under MILLCERT_CACHE_DIR,
default ~/.cache/millcert), unless NUMBA_CACHE_DIR says otherwise.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

_HERE = Path(__file__).parent
_SOURCES = [*sorted(_HERE.glob("*.py")), _HERE.parents[2] / "cad" / "kinds.py"]
KERNEL_DIGEST = hashlib.sha256(b"".join(p.read_bytes() for p in _SOURCES)).hexdigest()[:16]

if not os.environ.get("NUMBA_CACHE_DIR"):
    _base = Path(os.environ.get("MILLCERT_CACHE_DIR") or Path.home() / ".cache" / "millcert")
    numba.config.CACHE_DIR = str(_base / f"numba-{numba.__version__}-{KERNEL_DIGEST}")
