"""Settings from environment variables prefixed MILLCERT_, validated at start-up."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from cad.limits import PartLimits
from service.check.params import CheckLimits
from service.runtime.readers import ReaderConfig
from service.toolpath.generate.params import GenerateLimits
from service.toolpath.model import Limits

# the limits' defaults are the service's own (each documented where it is defined)
_READ, _CHECK, _GENERATE, _READER, _PART = Limits(), CheckLimits(), GenerateLimits(), ReaderConfig(), PartLimits()


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="MILLCERT_", extra="ignore", frozen=True)

    data_dir: Path = Field(Path("millcert-data"), description="reports database and files")
    nominal_cache_dir: Path | None = Field(
        None,
        description="the nominal heights the workers share and may recompute (default: data_dir/cache/nominal; "
        "the compiled kernels are under MILLCERT_CACHE_DIR, default ~/.cache/millcert)",
    )
    host: str = "127.0.0.1"
    port: int = Field(8000, ge=1, le=65535)
    workers: int = Field(2, ge=1, le=64, description="worker processes computing checks")
    readers: int = Field(2, ge=1, le=64, description="reader processes reading uploaded files off the API process")
    read_memory_bytes: int = Field(
        _READER.memory_bytes, ge=256 << 20, description="address space of a reader process (a file needing more: 422)"
    )
    read_timeout_s: float = Field(_READER.timeout_s, gt=0, description="one file's reading (longer: 422)")
    queue_size: int = Field(16, ge=1, le=10_000, description="queued + running jobs before 503")
    max_upload_bytes: int = Field(_READ.max_bytes, ge=1024)
    max_toolpath_points: int = Field(_READ.max_points, ge=10)
    max_grid_points: int = Field(_CHECK.max_grid_points, ge=100)
    max_segments: int = Field(_CHECK.max_segments, ge=1)
    max_generated_points: int = Field(_GENERATE.max_cl_points, ge=100, description="CL points of a reference toolpath")
    max_generated_passes: int = Field(_GENERATE.max_passes, ge=1, description="passes of technique a")
    max_generated_cc_samples: int = Field(_GENERATE.max_cc_samples, ge=100, description="CC samples of technique b")
    job_timeout_s: float = Field(900.0, gt=0)
    job_memory_bytes: int = Field(
        _CHECK.max_memory_bytes, ge=256 << 20, description="resident memory of a worker on one job"
    )
    max_job_cost: float = Field(
        _CHECK.max_cost, gt=0, description="work a job may ask: grid points + the grid cells under the tool"
    )
    max_body_bytes: int = Field(1 << 20, ge=1024, description="a JSON or form body other than an upload")
    max_part_faces: int = Field(_PART.max_faces, ge=1, description="faces of a customer's part")
    max_part_extent_mm: float = Field(_PART.max_extent_mm, gt=0, description="the longest side of a part's box, mm")
    max_batch_files: int = Field(200, ge=1, le=10_000, description="toolpaths in one batch")
    max_batch_bytes: int = Field(256 << 20, ge=1024, description="a batch's files together (unpacked)")
    min_free_bytes: int = Field(64 << 20, ge=0, description="below this free space the store counts as full")
    database_url: str | None = Field(
        None,
        description="the store's database: sqlite:///PATH, or postgresql://… for many API processes on one store "
        "(default: the SQLite file in data_dir)",
        pattern=r"^(sqlite:///|postgres(ql)?://).+",
    )
    dispatcher_dead_after_s: float = Field(
        30.0, ge=1, description="another API process silent this long is gone: its queued jobs are taken over"
    )
    dask_scheduler: str | None = Field(
        None, description="tcp://host:port of a Dask distributed scheduler: checks' tiles on its cluster"
    )
    # tenants (with API tokens; see `millcert token`)
    tenant_jobs: int = Field(0, ge=0, description="queued + running jobs of one tenant (0: the queue's bound)")
    tenant_quota_bytes: int = Field(0, ge=0, description="stored bytes of one tenant (0: no quota)")
    rate_per_minute: int = Field(0, ge=0, description="submissions a minute of one tenant (0: no limit)")
    retention_days: float = Field(0, ge=0, description="ended reports older than this are deleted (0: kept)")
    docs: bool = Field(True, description="serve /docs, /redoc and /openapi.json")
    # connections
    header_timeout_s: float = Field(10.0, gt=0, description="time for a request's headers to arrive")
    idle_timeout_s: float = Field(30.0, gt=0, description="a request body silent this long is dropped")
    keep_alive_s: float = Field(5.0, gt=0, description="an idle kept-alive connection is closed after this")
    max_connections: int = Field(4096, ge=16, description="open connections before 503")
    # a job this small is waited for and answered 201 with its report; larger ones 202
    sync_max_grid_points: int = Field(300_000, ge=0)
    sync_max_toolpath_points: int = Field(200_000, ge=0)
    sync_timeout_s: float = Field(60.0, gt=0)


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    return Settings()
