"""Where a check's tiles are computed: one interface, two engines.

- `LocalTiles` (the default): one tile after the other in this process (each tile's kernels use
  every core through numba's threads).
- `DaskTiles`: each tile a task of a Dask distributed cluster (`MILLCERT_DASK_SCHEDULER`). A
  task carries its tile's input whole (service.check.run.TileInput: plain arrays, no OCC
  object), so that a worker that dies takes nothing with it: the scheduler runs the task again
  on another worker, and `retries` more times when the task itself fails. Each worker builds
  the nominal part once (its process keeps it) and shares the nominal heights through the cache
  folder. The scheduler unreachable, or lost during a check: an EngineError naming it — the
  job fails with that reason; the API goes on.

Either hands the tiles to the caller in the grid's order (service.check.run.run_tiles: a sink
that writes them as they come, or keeps them to merge): the same tiles taken the same way,
whatever the engine, so a report is the same bit for bit through either.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from service.check.params import CheckParams, Tolerances
from service.errors import EngineError

log = logging.getLogger("millcert.engines")
COUNTERS = ("zbuffer_pairs", "projected_points", "projected_by_occ", "reachability_checks")
TILE_RETRIES = 2  # a tile whose task fails is run again this often (a dead worker: always)


def compute_tile(inp, params: CheckParams, tol: Tolerances, cache_dir: str | None):
    """One tile where it runs: (its _Tile, its timings, its counters). The part is built once
    per process (nominal_part keeps it)."""
    from service.check.run import check_tile
    from service.geometry.nominal import nominal_part
    from service.geometry.nominal_cache import NominalCache

    part = nominal_part(params.part)
    timings: dict[str, float] = {}
    counters = dict.fromkeys(COUNTERS, 0.0)
    last = [time.perf_counter()]

    def clock(name: str) -> None:
        now = time.perf_counter()
        timings[name] = timings.get(name, 0.0) + now - last[0]
        last[0] = now

    cache = NominalCache(Path(cache_dir)) if cache_dir else None
    tile = check_tile(inp, params, part, tol, clock, counters, cache)
    return tile, timings, counters


class Engine(Protocol):
    """Where tiles are computed: `run` computes each of `inputs` (service.check.run.TileInput)
    and hands them to `take` in their order, calling `on_done(tiles finished)` as they end;
    stage times go to `clock`, counts to `counters`."""

    name: str

    def run(self, inputs: list, params: CheckParams, part: Any, tol: Tolerances, cache: Any, clock: Any,
            counters: dict[str, float], on_done: Callable[[int], None],
            take: Callable[[Any], None]) -> None: ...  # fmt: skip


class LocalTiles:
    """The tiles one after the other, here."""

    name = "local"

    def run(self, inputs: list, params, part, tol, cache, clock, counters, on_done: Callable[[int], None],
            take: Callable[[Any], None]) -> None:  # fmt: skip
        from service.check.run import check_tile

        for n, inp in enumerate(inputs):
            take(check_tile(inp, params, part, tol, clock, counters, cache))
            on_done(n + 1)


class DaskTiles:
    """The tiles as tasks of a Dask distributed cluster (the scheduler at `address`)."""

    name = "dask"

    def __init__(self, address: str, connect_timeout_s: float = 10.0, cache_dir: Path | None = None):
        self.address = address
        self.connect_timeout_s = connect_timeout_s
        self.cache_dir = str(cache_dir) if cache_dir is not None else None
        self._client: Any = None
        self._lock = threading.Lock()

    def client(self) -> Any:
        """The connection to the scheduler, made once and kept (made again after a loss)."""
        from distributed import Client

        with self._lock:
            if self._client is not None and self._client.status in ("running", "connecting"):
                return self._client
            try:
                self._client = Client(self.address, timeout=self.connect_timeout_s, set_as_default=False)
            except (OSError, TimeoutError) as exc:
                self._client = None
                raise EngineError(f"the Dask scheduler at {self.address} cannot be reached ({exc})") from None
            return self._client

    def run(self, inputs: list, params, part, tol, cache, clock, counters, on_done: Callable[[int], None],
            take: Callable[[Any], None]) -> None:  # fmt: skip
        """Every tile submitted at once; each taken in order as soon as it and those before it
        are done (a tile that comes early waits, on its worker, for its turn)."""
        from distributed import as_completed

        client = self.client()
        cache_dir = self.cache_dir if cache is None else str(cache.folder)
        futures = [
            client.submit(compute_tile, inp, params, tol, cache_dir, retries=TILE_RETRIES, pure=False) for inp in inputs
        ]
        finished: set = set()
        following = 0  # the next tile to take
        try:
            for fut in as_completed(futures, loop=client.loop):
                finished.add(fut.key)
                while following < len(futures) and futures[following].key in finished:
                    tile, timings, tile_counters = futures[following].result()
                    futures[following].release()  # its result is taken: the cluster may forget it
                    for k, v in timings.items():
                        clock.add(k, v)
                    for k, v in tile_counters.items():
                        counters[k] = counters.get(k, 0.0) + v
                    take(tile)
                    following += 1
                on_done(len(finished))
        except EngineError:
            raise
        except (OSError, TimeoutError) as exc:
            raise EngineError(f"the Dask cluster at {self.address} was lost during the check ({exc})") from None
        except Exception as exc:
            if type(exc).__name__ in ("CancelledError", "CommClosedError", "FutureCancelledError", "KilledWorker"):
                raise EngineError(
                    f"the Dask cluster at {self.address} could not compute a tile ({type(exc).__name__}: {exc})"
                ) from None
            raise
        finally:
            for fut in futures:
                fut.release()

    def close(self) -> None:
        with self._lock:
            if self._client is not None:
                try:
                    self._client.close()
                except Exception:  # noqa: BLE001 — a lost connection closes as it can
                    pass
                self._client = None
