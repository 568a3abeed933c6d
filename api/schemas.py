"""The API's bodies: requests (made from the service's parameter dataclasses) and responses
(typed field by field, so that openapi.json documents every field a client reads; a test
validates real reports against them)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from api.params import model_of
from service.check.params import CheckRequest
from service.check.statuses import STATUSES
from service.toolpath.generate.params import ToolpathRequest

# ---------------------------------------------------------------------------- requests

if TYPE_CHECKING:  # made at run time from the dataclasses; to a type checker, models
    CheckQuery = BaseModel
    BatchQuery = BaseModel
    ToolpathBody = BaseModel
else:
    CheckQuery = model_of(
        CheckRequest, "CheckQuery", "The parameters of a check (query parameters, or form fields from the web page)."
    )

    class BatchQuery(CheckQuery):
        """The shared parameters of a batch's checks, and the batch's name."""

        name: str = Field("", max_length=200, description="a label: the CI build, the post's version")

    ToolpathBody = model_of(
        ToolpathRequest, "ToolpathRequest", "A reference toolpath on the test part: the paper's technique a or b."
    )

# ---------------------------------------------------------------------------- problems


class Problem(BaseModel):
    """RFC 9457 problem details; `errors` lists a file's problems with line and column, `error_id`
    names an internal error in the server's log."""

    model_config = ConfigDict(extra="allow")
    type: str
    title: str
    status: int
    detail: str


class ParseIssueOut(BaseModel):
    line: int = Field(description="1-based")
    column: int = Field(description="1-based")
    code: str
    message: str
    parameter: str | None = Field(None, description="the request's parameter that fixes it, where one does")


# ---------------------------------------------------------------------------- jobs and reports

JobStatus = Literal["queued", "running", "done", "failed", "cancelled", "damaged"]
Verdict = Literal["certified", "not_certified"]
GroupVerdict = Literal["certified", "not_certified", "not_checked"]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class JobLinks(Strict):
    self: str
    events: str
    page: str
    cancel: str | None = None
    points: str | None = None
    points_parquet: str | None = None
    map: str | None = None
    render: str | None = None
    render_features: str | None = None
    html: str | None = None
    junit: str | None = Field(None, description="JUnit XML of the report (or of the problem it ended with)")
    certificate: str | None = Field(None, description="the printable certificate (PDF)")


class JobOut(Strict):
    """A report's job: its state while it is queued or runs, or why it failed."""

    id: str
    status: JobStatus
    progress: float = Field(ge=0, le=1)
    stage: str = ""
    error: dict | None = Field(None, description="problem details of a failed job")
    created: float = Field(description="Unix time, s")
    updated: float = Field(description="Unix time, s")
    filename: str = ""
    verdict: Verdict | None = None
    links: JobLinks


class Band(Strict):
    lower: float = Field(description="mm")
    upper: float = Field(description="mm")
    source: Literal["cam", "explicit", "iso"] = Field(
        description="cam: [-Mt, Mt + hc]; explicit: lower/upper; iso: ISO 1101 profile tolerance t, [-t/2, t/2]"
    )


class Stats(Strict):
    """Counts of grid points per status, and statistics of the deviation e (mm) over the
    evaluated ones (in band, excess, gouge, unreachable)."""

    evaluated: int
    in_band: int
    excess: int
    gouge: int
    unreachable: int
    uncut: int
    not_checkable: int
    min: float | None
    max: float | None
    mean: float | None
    std: float | None
    rms: float | None
    largest_gouge: float | None = Field(description="mm, > 0")
    largest_excess: float | None = Field(description="mm, > 0")
    share_in_band: float | None


class Summary(Stats):
    pass


class FeatureStats(Stats):
    feature: str
    verdict: GroupVerdict = Field(description="not_checked: no grid point of it was judged (vertical, left out)")
    worst_exceedance: float = Field(description="mm past the band, 0 when in band")


class FaceStats(FeatureStats):
    face: str = Field(description="face label <feature>:<role>[:k]")
    kind: str = Field(description="plane, cylinder, cone, sphere, torus or bspline")


class WorstPoint(Strict):
    x: float
    y: float
    z_machined: float
    z_nominal: float
    deviation: float = Field(description="e, mm: > 0 excess, < 0 gouge")
    exceedance: float = Field(description="mm past the band")
    face: str
    feature: str
    status: Literal[STATUSES]  # type: ignore[valid-type]
    toolpath_line: int = Field(description="the line of the toolpath file that made the machined point (0: none)")
    tool: int | None = Field(None, description="index into the report's tools of the cutter that made it")


class ToolOut(BaseModel):
    """A cutter of the check (service.toolpath.cutters): its shape and sizes, mm."""

    model_config = ConfigDict(extra="allow")
    index: int
    shape: Literal["ball", "flat", "bull", "tapered", "drill"]
    diameter: float
    description: str
    source: str | None = Field(
        None,
        description="where the check took it from: the file's CUTTER/TLDATA, the post's tool comment, the "
        "request's tools table, tool= or tool_radius (with the T number and the line of its first call)",
    )
    reachability: bool = Field(
        description="whether excess under it can be judged unreachable: true where the part has a drop-cutter "
        "for the tool (every shape, unless a face is one the tool's cone cannot be solved on)"
    )


class Collision(Strict):
    """The shank or the holder inside the part on a move: the deepest grid point of a line."""

    line: int
    depth: float = Field(description="mm of the part above the piece's lowest point there")
    x: float
    y: float
    z: float = Field(description="the part's height there, mm")
    part: str = Field(description="shank, or holder[k] (k from the holder's bottom)")
    tool: int = Field(description="index into the report's tools")
    rapid: bool


class RapidCut(Strict):
    line: int
    grid_points: int
    depth: float = Field(description="mm below what the feed moves leave")


class Grid(Strict):
    x0: float
    y0: float
    step: float
    nx: int
    ny: int
    points_on_part: int


class Failing(Strict):
    features: list[str] = Field(description="worst first")
    faces: list[str] = Field(description="worst first")


class Coverage(Strict):
    """What the check covered: the region and features asked (null: the whole part), and how
    many of its grid points were judged. Uncut points count against the verdict."""

    region: list[float] | None = Field(description="x0, y0, x1, y1 (mm), or null for the whole part")
    features: list[str] | None = Field(description="the features certified, or null for all")
    points: int = Field(description="grid points on the part in the region and features")
    evaluated: int
    uncut: int
    not_checkable: int
    share_evaluated: float = Field(ge=0, le=1)


class ReportOut(JobOut):
    """A finished report: the verdict, the band, statistics overall, per feature and per face,
    the worst points with the toolpath line that made them."""

    verdict: Verdict
    band: Band
    part_faces: str | None = Field(
        None, description="SHA-256 of the part's exact faces as the check saw them: the same part, the same hash"
    )
    sign_convention: str
    parameters: dict = Field(description="the check's parameters as given and as used")
    software: dict[str, str]
    grid: Grid
    toolpath: dict[str, int] = Field(description="points and segments")
    tools: list[ToolOut] = Field(default_factory=list, description="the cutters the toolpath uses")
    coverage: Coverage
    summary: Summary
    failing: Failing
    worst_points: list[WorstPoint]
    rapid_cuts: list[RapidCut] = Field(description="rapids that remove material: a collision on a real machine")
    collisions: list[Collision] = Field(
        default_factory=list, description="the shank or the holder in the part (a failing verdict), deepest first"
    )
    features: list[FeatureStats]
    faces: list[FaceStats]
    timings: dict[str, float] = Field(description="s per stage")
    warnings: list[str] = Field(default_factory=list)


class ReportList(Strict):
    total: int
    items: list[JobOut]


class BatchItem(Strict):
    """One toolpath of a batch: its check's state and what it found, or why it was refused."""

    name: str = Field(description="the file's name (in the archive, its path there)")
    status: Literal["queued", "running", "done", "failed", "cancelled", "damaged", "refused", "deleted"]
    verdict: Verdict | None = None
    failing_features: list[str] = Field(default_factory=list)
    largest_gouge_mm: float | None = None
    largest_excess_mm: float | None = None
    share_in_band: float | None = None
    collisions: int | None = Field(None, description="lines whose shank or holder enters the part")
    rapid_cuts: int | None = Field(None, description="rapids that remove material")
    report: str | None = Field(None, description="its report's path; none for a refused file")
    problem: str | None = Field(None, description="why it was refused or failed")


class BatchOut(Strict):
    """A batch: many toolpaths checked with the same parameters. Its verdict, once every check
    has ended, is certified only when every toolpath is."""

    id: str
    name: str
    created: float = Field(description="Unix time, s")
    status: Literal["queued", "running", "done"]
    progress: float = Field(ge=0, le=1, description="share of the toolpaths whose check has ended")
    verdict: Verdict | None = None
    counts: dict[str, int] = Field(description="items per status")
    parameters: dict = Field(description="the shared parameters as given")
    items: list[BatchItem]
    links: dict[str, str] = Field(description="self, junit (JUnit XML), summary (CSV)")


class BatchList(Strict):
    total: int
    items: list[BatchOut]


COMPONENTS: dict[str, type[BaseModel]] = {"Problem": Problem, "ParseIssue": ParseIssueOut}
PROBLEM = {"content": {"application/problem+json": {"schema": {"$ref": "#/components/schemas/Problem"}}}}


# ---------------------------------------------------------------------------- comparisons


class ComparedPoint(BaseModel):
    model_config = ConfigDict(extra="allow")
    x: float
    y: float
    feature: str
    face: str
    a: dict[str, Any] = Field(description="e (null: not evaluated), status, toolpath_line in report a")
    b: dict[str, Any] = Field(description="the same in report b")
    delta: float | None = Field(description="e_b − e_a, mm (null where either is not evaluated)")


class CompareOut(BaseModel):
    """Report b against report a, point by point on the grid they share."""

    model_config = ConfigDict(extra="allow")
    a: dict[str, Any] = Field(description="id, filename, created, verdict")
    b: dict[str, Any]
    verdict_changed: bool
    threshold: float = Field(description="|Δe| (mm) over which a point counts as changed")
    points: dict[str, float] = Field(
        description="compared, only_a, only_b, changed, status_changed, worse, better, moved, largest_delta (mm)"
    )
    transitions: dict[str, int] = Field(description="points per status change, 'in_band->gouge': 12")
    features: list[dict[str, Any]] = Field(description="per feature: a's and b's verdicts, changed and worse points")
    faces: list[dict[str, Any]] = Field(description="the faces with a change of points or of verdict")
    largest_changes: list[ComparedPoint] = Field(description="the points whose deviation moved most, largest first")
    status_changes: list[ComparedPoint] = Field(description="points whose status changed, the worse changes first")
    links: dict[str, str]
