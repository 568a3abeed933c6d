"""The nominal heights of a grid kept on disk: they depend on the part and the grid only (not
the toolpath, not the tool), so every check of the same region at the same step, by any
worker, reads them instead of dropping the zero-radius cutter again. Beside them, per tool,
whether the tool reaches each nominal point asked so far (the reachability test's first
question depends on the part, the grid and the tool's shape only, not on the toolpath).

Files are content-addressed: the key hashes the part's exact faces (every array the kernels
see), the source of the code that computes the heights, and the grid's coordinates as stored
floats — a changed part, a changed kernel or another grid is another file, never a stale
answer. A file is written whole or not at all (a temporary name, then a rename); one that
cannot be read is dropped and computed again; a full disk only means no caching. The folder is
kept under its size by removing the files read longest ago.
"""

from __future__ import annotations

import hashlib
import logging
import os
import uuid
from functools import lru_cache
from pathlib import Path

import numpy as np

log = logging.getLogger("millcert.cache")
VERSION = 1  # of the file's layout
# the code whose output is kept: a change to any of it is another key
SOURCES = ("nominal.py", "ball_drop.py", "projection.py", "kernels")


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    here = Path(__file__).parent
    h = hashlib.sha256()
    for name in SOURCES:
        p = here / name
        for f in sorted(p.rglob("*.py")) if p.is_dir() else [p]:
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()


@lru_cache(maxsize=1)
def reach_fingerprint() -> str:
    """The heights' code and the other cutters' drop-cutters', whose answers the reach grids keep."""
    here = Path(__file__).parent
    sources = "".join((here / name).read_text() for name in ("flat_drop.py", "cone_drop.py"))
    return hashlib.sha256((code_fingerprint() + sources).encode()).hexdigest()


def part_fingerprint(projector) -> str:
    """A hash of the exact faces the kernels see (surfaces, trims, B-splines)."""
    h = hashlib.sha256()
    for group in (projector.surf, projector.trim, projector.edges, projector.nurbs):
        for arr in group:
            a = np.ascontiguousarray(arr)
            h.update(str(a.dtype).encode() + str(a.shape).encode())
            h.update(a.tobytes())
    return h.hexdigest()


class NominalCache:
    """Nominal heights (z, face, normal) per (part, grid), in `folder`, at most `max_bytes`."""

    def __init__(self, folder: Path, max_bytes: int = 4 << 30):
        self.folder = Path(folder)
        self.max_bytes = max_bytes
        self.hits = self.misses = 0
        self.reach_hits = 0  # reach grids read

    def key(self, part_key: str, xs: np.ndarray, ys: np.ndarray) -> str:
        h = hashlib.sha256(f"v{VERSION}:{code_fingerprint()}:{part_key}".encode())
        h.update(np.ascontiguousarray(xs, np.float64).tobytes())
        h.update(b"|")
        h.update(np.ascontiguousarray(ys, np.float64).tobytes())
        return h.hexdigest()

    def get(self, key: str, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        path = self.folder / f"{key}.npz"
        try:
            with np.load(path) as d:
                z, face, n = d["z"], d["face"], d["n"]
            if z.shape != shape or face.shape != shape or n.shape != (*shape, 3):
                raise ValueError("shape")
            os.utime(path)  # read now: the last to go
        except FileNotFoundError:
            self.misses += 1
            return None
        except (OSError, ValueError, KeyError, EOFError) as exc:  # damaged: computed again
            log.warning("nominal cache: %s unreadable (%s); computed again", path.name, type(exc).__name__)
            _remove(path)
            self.misses += 1
            return None
        self.hits += 1
        return z, face, n

    def put(self, key: str, z: np.ndarray, face: np.ndarray, n: np.ndarray) -> None:
        path = self.folder / f"{key}.npz"
        tmp = self.folder / f".{key}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp"
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            with open(tmp, "wb") as f:
                np.savez(f, z=z, face=face, n=n)
            os.replace(tmp, path)
            self._trim()
        except OSError as exc:  # a full or read-only disk: the check goes on without the cache
            _remove(tmp)
            log.warning("nominal cache: not written (%s)", exc.strerror or type(exc).__name__)

    def reach_key(self, grid_key: str, tool_row: np.ndarray, slack: float) -> str:
        """The key of a tool's reach at the nominal points of a grid (the grid's key, the
        tool's cutting shape, the slack, and the tool drop-cutter's source)."""
        h = hashlib.sha256(f"reach:v{VERSION}:{reach_fingerprint()}:{grid_key}:{slack!r}".encode())
        h.update(np.ascontiguousarray(tool_row, np.float64).tobytes())
        return h.hexdigest()

    def get_reach(self, key: str, shape: tuple[int, int]) -> np.ndarray | None:
        """The reach grid kept under key (int8: 0 not asked yet, 1 reachable, 2 blocked)."""
        path = self.folder / f"{key}.npy"
        try:
            grid = np.load(path, allow_pickle=False)
            if grid.shape != shape or grid.dtype != np.int8:
                raise ValueError("shape")
            os.utime(path)
            self.reach_hits += 1
        except FileNotFoundError:
            return None
        except (OSError, ValueError, EOFError) as exc:
            log.warning("reach cache: %s unreadable (%s); computed again", path.name, type(exc).__name__)
            _remove(path)
            return None
        return grid

    def put_reach(self, key: str, grid: np.ndarray) -> None:
        path = self.folder / f"{key}.npy"
        tmp = self.folder / f".{key}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp"
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            with open(tmp, "wb") as f:
                np.save(f, grid.astype(np.int8), allow_pickle=False)
            os.replace(tmp, path)  # two workers: the last one's answers (each exact) are kept
            self._trim()
        except OSError as exc:
            _remove(tmp)
            log.warning("reach cache: not written (%s)", exc.strerror or type(exc).__name__)

    def _trim(self) -> None:
        files = []
        for f in [*self.folder.glob("*.npz"), *self.folder.glob("*.npy")]:
            try:
                st = f.stat()
            except FileNotFoundError:
                continue
            files.append((st.st_mtime, st.st_size, f))
        total = sum(size for _, size, _ in files)
        for _, size, f in sorted(files, key=lambda t: t[0]):
            if total <= self.max_bytes:
                break
            _remove(f)
            total -= size


def _remove(path: Path) -> None:
    try:
        path.unlink(missing_ok=True)
    except OSError:
        pass
