"""Pydantic request and response models of the HTTP API."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    field_validator,
    model_validator,
)
from starlette.responses import Response

MAX_ID = 2**31 - 1  # ids are 32-bit integers in PostgreSQL: larger ones are a 422, not a 500


def _utc(value: datetime) -> datetime:
    # SQLite returns naive datetimes: every stored time is UTC, so say so.
    return value.replace(tzinfo=UTC) if value.tzinfo is None else value


Timestamp = Annotated[datetime, AfterValidator(_utc)]


def json_response(model: type[BaseModel], obj: Any, extra: bytes = b"") -> Response:
    """``obj`` (an ORM row) as ``model``'s JSON, serialised by pydantic-core in one step;
    ``extra`` is spliced in as more members (``b'"key":<json>'``, already JSON text)."""
    body = model.model_validate(obj).model_dump_json().encode()
    if extra:
        body = body[:-1] + b"," + extra + b"}"
    return Response(body, media_type="application/json")


JobKind = Literal["simulate", "ioc", "compare", "study"]
JobStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]

# The same bounds as reachlab.arm.Subject.from_anthropometry, so bad values are a 422 up front.
Mass = Field(ge=20.0, le=300.0, description="body mass, kg")
Height = Field(ge=0.5, le=2.5, description="body height, m")


class Problem(BaseModel):
    """RFC 9457 problem details."""

    type: str = "about:blank"
    title: str
    status: int
    detail: str | None = None
    instance: str | None = None
    errors: list[dict[str, Any]] | None = None


class Page(BaseModel):
    total: int
    limit: int
    offset: int


# --- subjects ------------------------------------------------------------------------------


class SubjectCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, max_length=200)
    mass: float = Mass
    height: float = Height
    upper_arm_length: float | None = Field(default=None, ge=0.05, le=1.5)
    forearm_hand_length: float | None = Field(default=None, ge=0.05, le=1.5)
    notes: str | None = Field(default=None, max_length=10_000)


class SubjectUpdate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str | None = Field(default=None, min_length=1, max_length=200)
    mass: float | None = Field(default=None, ge=20.0, le=300.0)
    height: float | None = Field(default=None, ge=0.5, le=2.5)
    upper_arm_length: float | None = Field(default=None, ge=0.05, le=1.5)
    forearm_hand_length: float | None = Field(default=None, ge=0.05, le=1.5)
    notes: str | None = Field(default=None, max_length=10_000)


class SubjectOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    name: str
    mass: float
    height: float
    upper_arm_length: float | None
    forearm_hand_length: float | None
    notes: str | None
    created_at: Timestamp
    updated_at: Timestamp


class SubjectList(Page):
    items: list[SubjectOut]


# --- trials --------------------------------------------------------------------------------


class TrialOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    subject_id: int
    condition: str | None
    filename: str
    size: int
    sha256: str
    fmt: str
    rate: float
    n_frames: int
    bar_distance: float | None
    marker_map: dict[str, Any] | None
    static_filename: str | None
    features: dict[str, Any]
    created_at: Timestamp


class TrialDetail(TrialOut):
    analysis: dict[str, Any] = Field(
        description="reachlab.analysis.TrialAnalysis.to_dict(): trajectory and parameters"
    )


class TrialList(Page):
    items: list[TrialOut]


# --- jobs ----------------------------------------------------------------------------------


class SimulateParams(BaseModel):
    """Models x conditions (starting postures) solved for the job's subject (or the default)."""

    model_config = ConfigDict(extra="forbid")

    models: list[str] = Field(default=["hybrid"], min_length=1, max_length=20)
    conditions: list[str] = Field(default=["P1"], min_length=1, max_length=10)
    target: Literal["bar", "point"] = "bar"
    end_point: tuple[float, float] | None = Field(
        default=None, description="hand end point (x, y) in m; required for target='point'"
    )
    nodes: int | None = Field(default=None, ge=10, le=400)
    energy: Literal["smooth", "exact"] = "smooth"
    duration: float | None = Field(default=None, gt=0.05, le=5.0)

    @field_validator("models")
    @classmethod
    def _known_models(cls, v: list[str]) -> list[str]:
        from reachlab.costs import MODELS

        unknown = [m for m in v if m not in MODELS]
        if unknown:
            raise ValueError(f"unknown model(s) {unknown}; expected some of {sorted(MODELS)}")
        if len(set(v)) != len(v):
            raise ValueError("models must not repeat")
        return v

    @field_validator("conditions")
    @classmethod
    def _known_postures(cls, v: list[str]) -> list[str]:
        from reachlab.arm import POSTURES

        norm = [c.strip().upper() for c in v]
        unknown = [c for c, n in zip(v, norm, strict=True) if n not in POSTURES]
        if unknown:
            raise ValueError(f"unknown posture(s) {unknown}; expected some of {list(POSTURES)}")
        if len(set(norm)) != len(norm):
            raise ValueError("conditions must not repeat")
        return norm

    @model_validator(mode="after")
    def _point_needs_end(self) -> SimulateParams:
        if self.target == "point" and self.end_point is None:
            raise ValueError("target 'point' needs end_point")
        return self


TrialIds = list[Annotated[int, Field(ge=1, le=MAX_ID)]]


def _check_costs(v: list[str] | None) -> list[str] | None:
    if v is None:
        return v
    from reachlab.costs import COST_NAMES

    unknown = [c for c in v if c not in COST_NAMES]
    if unknown:
        raise ValueError(f"unknown cost(s) {unknown}; expected some of {list(COST_NAMES)}")
    return v


def _check_models(v: list[str] | None) -> list[str] | None:
    if v is None:
        return v
    from reachlab.costs import MODELS

    unknown = [m for m in v if m not in MODELS]
    if unknown:
        raise ValueError(f"unknown model(s) {unknown}; expected some of {sorted(MODELS)}")
    return v


class IocParams(BaseModel):
    """Inverse optimal control (reachlab.ioc.run_ioc) on a subject's labelled trials."""

    model_config = ConfigDict(extra="forbid")

    trial_ids: TrialIds | None = Field(
        default=None,
        max_length=500,
        description="trials to fit (default: all the subject's trials with a condition label)",
    )
    metric: Literal["phi1", "phi2"] = "phi1"
    method: Literal["bilevel", "fast"] = "bilevel"
    costs: list[str] | None = Field(default=None, min_length=2, max_length=8)
    fixed: str = Field(default="auto", max_length=40)
    starts: int = Field(default=1, ge=1, le=20)
    target: Literal["bar", "point"] = "bar"
    max_evaluations: int | None = Field(
        default=None,
        ge=1,
        le=100_000,
        description="cap on outer evaluations (each: 1 OCP/condition)",
    )
    nodes: int | None = Field(default=None, ge=10, le=400)

    _costs = field_validator("costs")(classmethod(lambda cls, v: _check_costs(v)))


class CompareParams(BaseModel):
    """Every model (or the ones named) against a subject's trials (reachlab.compare)."""

    model_config = ConfigDict(extra="forbid")

    models: list[str] | None = Field(default=None, min_length=1, max_length=20)
    trial_ids: TrialIds | None = Field(default=None, max_length=500)
    target: Literal["bar", "point"] = "bar"
    nodes: int | None = Field(default=None, ge=10, le=400)
    # Fig. 7: the cost of reaching each point of the bar, for these models (each one OCP per
    # bar point and condition, so few), the bar sampled every bar_step metres
    bar_cost_models: list[str] | None = Field(default=None, max_length=9)
    bar_step: float = Field(default=0.03, ge=0.01, le=0.2)

    _models = field_validator("models")(classmethod(lambda cls, v: _check_models(v)))
    _bar_models = field_validator("bar_cost_models")(classmethod(lambda cls, v: _check_models(v)))


class StudyParams(BaseModel):
    """Per-subject IOC + comparison (reachlab.study.run_subject, one part per subject), then
    the study-level aggregate."""

    model_config = ConfigDict(extra="forbid")

    subject_ids: list[Annotated[int, Field(ge=1, le=MAX_ID)]] | None = Field(
        default=None, min_length=1, max_length=200, description="default: every subject"
    )
    ioc_method: Literal["bilevel", "fast"] = "fast"
    metric: Literal["phi1", "phi2"] = "phi1"
    target: Literal["bar", "point"] = "bar"
    models: list[str] | None = Field(default=None, min_length=1, max_length=20)
    max_evaluations: int | None = Field(default=None, ge=1, le=100_000)

    _models = field_validator("models")(classmethod(lambda cls, v: _check_models(v)))


PARAMS_BY_KIND: dict[str, type[BaseModel]] = {
    "simulate": SimulateParams,
    "ioc": IocParams,
    "compare": CompareParams,
    "study": StudyParams,
}


class JobCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    kind: JobKind
    subject_id: int | None = Field(default=None, ge=1, le=MAX_ID)
    params: dict[str, Any] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _params_for_kind(self) -> JobCreate:
        self.params = PARAMS_BY_KIND[self.kind].model_validate(self.params).model_dump()
        return self


class Progress(BaseModel):
    fraction: float = 0.0
    message: str = ""
    iteration: int | None = None
    phi: float | None = None

    @model_validator(mode="before")
    @classmethod
    def _lenient(cls, v: Any) -> Any:
        # Stored progress is written by workers: drop what does not fit rather than fail a read.
        if not isinstance(v, dict):
            return {}
        out = dict(v)
        for key, types in (
            ("fraction", (int, float)),
            ("iteration", (int,)),
            ("phi", (int, float)),
        ):
            if key in out and (isinstance(out[key], bool) or not isinstance(out[key], types)):
                out.pop(key)
        if not isinstance(out.get("message", ""), str):
            out["message"] = str(out["message"])
        if out.get("fraction") is None:
            out.pop("fraction", None)
        return out


class JobOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    kind: str
    subject_id: int | None
    params: dict[str, Any]
    status: JobStatus
    progress: Progress
    error: str | None
    attempts: int
    cancel_requested: bool
    parts_total: int
    parts_done: int
    worker: str | None
    created_at: Timestamp
    started_at: Timestamp | None
    finished_at: Timestamp | None
    heartbeat_at: Timestamp

    @field_validator("progress", mode="before")
    @classmethod
    def _progress(cls, v: Any) -> Any:
        return v or {}


class JobList(Page):
    items: list[JobOut]


class ResultItem(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    part: str
    kind: str
    model: str | None
    condition: str | None
    payload: dict[str, Any]
    worker: str | None
    created_at: Timestamp


class JobResult(BaseModel):
    job_id: int
    kind: str
    status: JobStatus
    complete: bool = Field(description="true once every part of the job has its result")
    items: list[ResultItem]


class Health(BaseModel):
    status: Literal["ok", "degraded"]
    database: str
    broker: str
