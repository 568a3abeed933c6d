"""The nominal part: a labelled part with its exact-face kernels ready (projection and
drop-cutters), built once per part and cached: the test part (per its parameters), or a
customer's model (per its STEP file's content and its placement)."""

from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path

import numpy as np

from cad.customer import LabelledModel, labelled, read_customer_part
from cad.errors import CadError
from cad.layout import TestPartParams
from cad.testpart import TestPart, build_testpart
from service.errors import GeometryError, StorageError
from service.geometry.ball_drop import DropCutter
from service.geometry.cone_drop import ConeDropper
from service.geometry.flat_drop import FlatDropper
from service.geometry.kernels.heights import nominal_heights
from service.geometry.nominal_cache import NominalCache, part_fingerprint
from service.geometry.projection import Projector

ROOT_STEP = 0.1  # mm: sampling step of nominal_reference's root bracketing on curved faces


class NominalPart:
    """A labelled part with its exact-face kernels ready (built once, cached)."""

    def __init__(self, part: TestPart | LabelledModel, source: tuple | None = None):
        self.part = part
        # how another process builds the same part (customer_nominal's arguments; None: the test
        # part, of the check's parameters)
        self.source = source
        self.projector = Projector(part.faces, part.shape)
        fs = self.projector.fs
        # the extent from the exact vertices; OCC's boxes carry the shape tolerance (1e-7)
        # and would shift the grid off the part's corner. A curved face bulging past the
        # vertices (a cylinder's side) widens it.
        lo, hi = fs.vert_xyz.min(axis=0), fs.vert_xyz.max(axis=0)
        blo, bhi = fs.box[:, :3].min(axis=0), fs.box[:, 3:].max(axis=0)
        lo = np.where(blo < lo - 1e-6, blo, lo)
        hi = np.where(bhi > hi + 1e-6, bhi, hi)
        self.box = (*map(float, lo), *map(float, hi))
        self.face_ids = np.array([lab.id for lab in part.labels])
        self.face_features = np.array([lab.feature for lab in part.labels])
        self._droppers: dict[float, DropCutter] = {}
        self._tool_droppers: dict[tuple, FlatDropper | ConeDropper | ValueError] = {}
        self._key: str | None = None  # the exact faces' fingerprint, for the nominal cache

    def dropper(self, tool_radius: float) -> DropCutter:
        """The drop-cutter of a ball of this radius (its index built once per radius)."""
        key = round(float(tool_radius), 12)
        if key not in self._droppers:
            if len(self._droppers) >= 8:
                self._droppers.pop(next(iter(self._droppers)))
            self._droppers[key] = DropCutter(self.projector, key)
        return self._droppers[key]

    def tool_dropper(self, tool) -> FlatDropper | ConeDropper:
        """The drop-cutter of a tool (service.toolpath.cutters.Tool), built once per cutting
        profile: a ball, flat or bull-nose end on the ball drop-cutter of its corner radius;
        a tapered tool or a drill on its tip ball's and the solid's height field. ValueError
        where the part has a face it cannot solve for that tool (cone_drop.ConeDropper)."""
        key = tuple(np.round(tool.row(), 12))
        if key not in self._tool_droppers:
            balls = self.dropper(tool.centre_height)  # the ball of the corner (tapered: of the tip)
            try:
                if tool.shape in ("tapered", "drill"):
                    kept: FlatDropper | ConeDropper | ValueError = ConeDropper(
                        self.projector, tool, balls, self.dropper(0.0)
                    )
                else:
                    kept = FlatDropper(self.projector, tool, balls)
            except ValueError as refused:
                kept = refused
            if len(self._tool_droppers) >= 8:
                self._tool_droppers.pop(next(iter(self._tool_droppers)))
            self._tool_droppers[key] = kept
        kept = self._tool_droppers[key]
        if isinstance(kept, ValueError):
            raise kept
        return kept

    def reach_known(self, tool) -> bool:
        """Whether this part has a drop-cutter for the tool: its reach can be checked."""
        try:
            self.tool_dropper(tool)
        except ValueError:
            return False
        return True

    def drop(self, xs, ys, tool_radius: float) -> np.ndarray:
        """Drop-cutter heights of the ball centre at (xs, ys), NaN off the part (see
        service.dropcutter)."""
        return self.dropper(tool_radius).drop(xs, ys).z

    def fingerprint(self) -> str:
        """The SHA-256 of the exact faces the kernels see (the same part, the same hash)."""
        if self._key is None:
            self._key = part_fingerprint(self.projector)
        return self._key

    def nominal(self, xs: np.ndarray, ys: np.ndarray, cache: NominalCache | None = None):
        """Nominal points of a grid (ny, nx): the height of the highest point of the solid on
        each vertical line (NaN where it misses the part), the face there (-1) and its outward
        normal (ny, nx, 3): the drop-cutter with R = 0. With a cache, read from it when this
        part's grid is there, and kept in it when not."""
        key = None
        if cache is not None:
            if self._key is None:
                self._key = part_fingerprint(self.projector)
            key = cache.key(self._key, xs, ys)
            kept = cache.get(key, (len(ys), len(xs)))
            if kept is not None:
                return kept
        X, Y = np.meshgrid(np.asarray(xs, float), np.asarray(ys, float))
        z, face, n = self.dropper(0.0).surface(X, Y)
        out = z.reshape(X.shape), face.reshape(X.shape), n.reshape(*X.shape, 3)
        if cache is not None and key is not None:
            cache.put(key, *out)
        return out

    def reaches_nominal(self, tool, xs, ys, jj, ii, N, n, slack: float, cache: NominalCache | None = None):
        """Whether `tool`, touching the nominal points N (k, 3) of grid lines (jj, ii) of the
        grid xs × ys with its surface's normal n (k, 3), comes down there from above
        (service.geometry.flat_drop); with a cache, each grid point's answer is kept and read
        again by later checks of the grid with the same tool."""
        dropper = self.tool_dropper(tool)
        if cache is None:
            return ~dropper.blocked(dropper.touching(N, n), slack)
        if self._key is None:
            self._key = part_fingerprint(self.projector)
        key = cache.reach_key(cache.key(self._key, xs, ys), tool.row(), slack)
        grid = cache.get_reach(key, (len(ys), len(xs)))
        if grid is None:
            grid = np.zeros((len(ys), len(xs)), np.int8)
        known = grid[jj, ii]
        todo = np.nonzero(known == 0)[0]
        if len(todo):
            ok = ~dropper.blocked(dropper.touching(N[todo], n[todo]), slack)
            known[todo] = np.where(ok, 1, 2)
            grid[jj[todo], ii[todo]] = known[todo]
            cache.put_reach(key, grid)
        return known == 1

    def nominal_reference(self, xs: np.ndarray, ys: np.ndarray, root_step: float = ROOT_STEP):
        """The slow twin of `nominal`: sign changes of the distance along each line, sampled
        every root_step mm and bisected (kernels.heights)."""
        p = self.projector
        zn, fn, nz, _ = nominal_heights(
            np.ascontiguousarray(xs, dtype=np.float64),
            np.ascontiguousarray(ys, dtype=np.float64),
            p.surf,
            p.trim,
            p.nurbs,
            root_step,
        )
        return np.where(np.isfinite(zn), zn, np.nan), fn, nz


@lru_cache(maxsize=4)
def nominal_part(params: TestPartParams = TestPartParams()) -> NominalPart:
    try:
        return NominalPart(build_testpart(params))
    except ValueError as exc:
        raise GeometryError(str(exc)) from exc


# customer parts kept per process by last use: a 300-face part and its kernels take ~100 MB
CUSTOMER_PARTS_KEPT = 3


@lru_cache(maxsize=CUSTOMER_PARTS_KEPT)
def customer_nominal(file: str, sha256: str, origin: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> NominalPart:
    """A customer's STEP model at `file`, placed with the program zero at `origin` (model
    coordinates): StorageError "damaged" when the file is not the one of `sha256`."""
    data = Path(file).read_bytes()
    if hashlib.sha256(data).hexdigest() != sha256:
        raise StorageError("damaged", "the part's model.step is not the file the check was accepted against")
    try:
        part = read_customer_part(data)
    except CadError as exc:
        raise GeometryError(str(exc)) from exc
    return NominalPart(labelled(part, origin), source=(file, sha256, tuple(origin)))
