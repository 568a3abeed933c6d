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

Either hands the tiles in the grid's order to what merges them (service.check.run.run_tiles):
`run` to a sink here (a check kept in memory); `merge` to a merge that is a task of its own
(a report, service.check.stream) — here, after each tile; on Dask, a task of the cluster
submitted with the tiles, which takes each tile's result from the worker that holds it as
soon as it and those before it are done, and writes the report's files to the shared folder
(MILLCERT_DATA_DIR) where the API finds them. The API then holds futures, not points: its
memory and its time do not grow with the grid. The tiles' results stay in the cluster until
the merge has ended, so that a merge whose worker dies starts again on another one (the
workers spill them to disk past their memory target). The same tiles are taken the same way,
whatever the engine, so a report is the same bit for bit through either.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Protocol

from service.check.params import CheckParams, Tolerances
from service.errors import EngineError

log = logging.getLogger("millcert.engines")
COUNTERS = ("zbuffer_pairs", "projected_points", "projected_by_occ", "reachability_checks")
TILE_RETRIES = 2  # a tile whose task fails is run again this often (a dead worker: always)


def compute_tile(inp, params: CheckParams, tol: Tolerances, cache_dir: str | None, source: tuple | None = None):
    """One tile where it runs: (its _Tile, its timings, its counters). The part is built once
    per process (nominal_part keeps the test part, customer_nominal a customer's of `source`)."""
    from service.check.run import check_tile
    from service.geometry.nominal import customer_nominal, nominal_part
    from service.geometry.nominal_cache import NominalCache

    part = customer_nominal(*source) if source is not None else nominal_part(params.part)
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


class Held:
    """The tiles' futures, handed to the merge task inside an object of their own: Dask then
    does not take them for the task's inputs (it would wait for them all before starting it)."""

    def __init__(self, futures: list):
        self.futures = futures


def merge_task(held: Held, merge: Callable[[Iterator[Any]], Any]):
    """The merge where it runs on the cluster: each tile's result, in the grid's order, taken
    as soon as it is done, from the worker that holds it; (the merge's result, the tiles'
    timings, their counters). Seceded (worker_client): waiting for the tiles, it holds no
    thread of its worker."""
    from distributed import worker_client

    timings: dict[str, float] = {}
    counters = dict.fromkeys(COUNTERS, 0.0)
    with worker_client(separate_thread=True) as client:
        # the futures came unbound: bound to this worker's client, which tells the scheduler
        # it wants them (what Client.get_dataset does with a published dataset's futures)
        for fut in held.futures:
            fut.bind_client(client)
        client._inform_scheduler_of_futures()

        def tiles() -> Iterator[Any]:
            for fut in held.futures:
                tile, tile_timings, tile_counters = fut.result()
                fut.release()  # the API's own future keeps the result until the merge ends
                _add(timings, tile_timings)
                _add(counters, tile_counters)
                yield tile

        out = merge(tiles())
    return out, timings, counters


def _add(into: dict[str, float], more: dict[str, float]) -> None:
    for k, v in more.items():
        into[k] = into.get(k, 0.0) + v


class Engine(Protocol):
    """Where tiles are computed: `run` computes each of `inputs` (service.check.run.TileInput)
    and hands them to `take` in their order; `merge` hands them, in their order, to `merge`
    (a picklable callable of an iterator of tiles), run where the engine sees fit, and returns
    its result. Both call `on_done(tiles finished)` as they end; stage times go to `clock`,
    counts to `counters`."""

    name: str
    remote: bool  # the merge runs elsewhere: what it writes goes to the shared folder

    def run(self, inputs: list, params: CheckParams, part: Any, tol: Tolerances, cache: Any, clock: Any,
            counters: dict[str, float], on_done: Callable[[int], None],
            take: Callable[[Any], None]) -> None: ...  # fmt: skip

    def merge(self, inputs: list, params: CheckParams, part: Any, tol: Tolerances, cache: Any, clock: Any,
              counters: dict[str, float], on_done: Callable[[int], None],
              merge: Callable[[Iterator[Any]], Any]) -> Any: ...  # fmt: skip


class LocalTiles:
    """The tiles one after the other, here."""

    name = "local"
    remote = False

    def run(self, inputs: list, params, part, tol, cache, clock, counters, on_done: Callable[[int], None],
            take: Callable[[Any], None]) -> None:  # fmt: skip
        for tile in self._tiles(inputs, params, part, tol, cache, clock, counters, on_done):
            take(tile)

    def merge(self, inputs: list, params, part, tol, cache, clock, counters, on_done: Callable[[int], None],
              merge: Callable[[Iterator[Any]], Any]) -> Any:  # fmt: skip
        """The merge here, each tile computed when it asks for the next."""
        return merge(self._tiles(inputs, params, part, tol, cache, clock, counters, on_done))

    @staticmethod
    def _tiles(inputs: list, params, part, tol, cache, clock, counters, on_done) -> Iterator[Any]:
        from service.check.run import check_tile

        for n, inp in enumerate(inputs):
            yield check_tile(inp, params, part, tol, clock, counters, cache)
            on_done(n + 1)


class DaskTiles:
    """The tiles as tasks of a Dask distributed cluster (the scheduler at `address`)."""

    name = "dask"
    remote = True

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

    def _submit(self, client: Any, inputs: list, params, part, tol, cache) -> list:
        cache_dir = self.cache_dir if cache is None else str(cache.folder)
        source = getattr(part, "source", None)  # a customer's part: its file (the cluster shares the data folder)
        return [
            client.submit(compute_tile, inp, params, tol, cache_dir, source, retries=TILE_RETRIES, pure=False)
            for inp in inputs
        ]

    @contextmanager
    def _cluster(self) -> Iterator[None]:
        """A lost scheduler or a tile the cluster could not compute as an EngineError naming
        the cluster; the check's own errors as they are."""
        try:
            yield
        except EngineError:
            raise
        except (OSError, TimeoutError) as exc:
            raise EngineError(f"the Dask cluster at {self.address} was lost during the check ({exc})") from None
        except Exception as exc:
            raise self._own(exc) from None

    def _own(self, exc: BaseException) -> BaseException:
        """A task's failure as the check's own error, or the cluster's (a worker that kept
        dying, a cancelled task) as an EngineError."""
        if type(exc).__name__ in ("CancelledError", "CommClosedError", "FutureCancelledError", "KilledWorker"):
            return EngineError(
                f"the Dask cluster at {self.address} could not compute a tile ({type(exc).__name__}: {exc})"
            )
        return exc

    def run(self, inputs: list, params, part, tol, cache, clock, counters, on_done: Callable[[int], None],
            take: Callable[[Any], None]) -> None:  # fmt: skip
        """Every tile submitted at once; each taken here in order as soon as it and those
        before it are done (a tile that comes early waits, on its worker, for its turn)."""
        from distributed import as_completed

        client = self.client()
        futures = self._submit(client, inputs, params, part, tol, cache)
        finished: set = set()
        following = 0  # the next tile to take
        own: BaseException | None = None
        try:
            with self._cluster():
                for fut in as_completed(futures, loop=client.loop):
                    finished.add(fut.key)
                    while following < len(futures) and futures[following].key in finished:
                        if futures[following].status == "error":  # the tile's own failure: as it is
                            own = futures[following].exception()
                            break
                        tile, timings, tile_counters = futures[following].result()
                        futures[following].release()  # its result is taken: the cluster may forget it
                        for k, v in timings.items():
                            clock.add(k, v)
                        _add(counters, tile_counters)
                        take(tile)
                        following += 1
                    if own is not None:
                        break
                    on_done(len(finished))
            if own is not None:
                raise self._own(own)
        finally:
            for fut in futures:
                fut.release()

    def merge(self, inputs: list, params, part, tol, cache, clock, counters, on_done: Callable[[int], None],
              merge: Callable[[Iterator[Any]], Any]) -> Any:  # fmt: skip
        """Every tile submitted at once, and the merge with them as a task of its own
        (merge_task); the tiles' futures held here until it has ended, for a merge that has to
        start again. A merge that fails ends the wait at once."""
        from distributed import as_completed

        client = self.client()
        futures = self._submit(client, inputs, params, part, tol, cache)
        merged = client.submit(merge_task, Held(futures), merge, retries=TILE_RETRIES, pure=False)
        own: BaseException | None = None
        try:
            with self._cluster():
                done = 0
                for fut in as_completed([*futures, merged], loop=client.loop):
                    if fut.key == merged.key:  # ended: after every tile, or failed
                        break
                    done += 1
                    on_done(done)
                if merged.status == "error":
                    own = merged.exception()
                else:
                    out, timings, tile_counters = merged.result()
            if own is not None:  # the merge's own failure (a tile's, a full disk): as it is
                raise self._own(own)
        finally:
            merged.release()
            for fut in futures:
                fut.release()
        for k, v in timings.items():
            clock.add(k, v)
        _add(counters, tile_counters)
        return out

    def close(self) -> None:
        with self._lock:
            if self._client is not None:
                try:
                    self._client.close()
                except Exception:  # noqa: BLE001 — a lost connection closes as it can
                    pass
                self._client = None
