"""Pydantic request and response models of the HTTP API."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable
from datetime import UTC, datetime
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    GetJsonSchemaHandler,
    JsonValue,
    StrictBool,
    ValidationError,
    ValidationInfo,
    create_model,
    field_validator,
    model_validator,
)
from pydantic.json_schema import JsonSchemaValue
from pydantic_core import CoreSchema, PydanticCustomError
from starlette.responses import Response

from backend.types import Finite, SafeStr

MAX_ID = 2**31 - 1  # ids are 32-bit integers in PostgreSQL: larger ones are a 422, not a 500


def _utc(value: datetime) -> datetime:
    # SQLite returns naive datetimes: every stored time is UTC, so say so.
    return value.replace(tzinfo=UTC) if value.tzinfo is None else value


Timestamp = Annotated[datetime, AfterValidator(_utc)]


def _json_number(v: Any) -> Any:
    # Lax mode would read true as 1 and "5" as 5; the schema says number, so only numbers pass.
    if isinstance(v, bool | str):
        raise PydanticCustomError("number_type", "Input should be a number")
    return v


# Put after a type's bounds (so they stay the schema's minimum/maximum): checked before them.
JsonNumber = BeforeValidator(_json_number)
Real = Annotated[Finite, JsonNumber]
Id = Annotated[int, Field(ge=1, le=MAX_ID), JsonNumber]


def json_bytes(model: type[BaseModel], obj: Any, extra: bytes = b"") -> bytes:
    """``obj`` (an ORM row or a dict) as ``model``'s JSON, serialised by pydantic-core in one
    step; ``extra`` is spliced in as more members (``b'"key":<json>'``, already JSON text)."""
    body = model.model_validate(obj).model_dump_json().encode()
    return body[:-1] + b"," + extra + b"}" if extra else body


def json_response(model: type[BaseModel], obj: Any, extra: bytes = b"") -> Response:
    return Response(json_bytes(model, obj, extra), media_type="application/json")


JobKind = Literal["simulate", "ioc", "compare", "study"]
JobStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]

# The same bounds as reachlab.arm.Subject.from_anthropometry, so bad values are a 422 up front.
Mass = Annotated[float, Field(ge=20.0, le=300.0), JsonNumber]
Height = Annotated[float, Field(ge=0.5, le=2.5), JsonNumber]
Segment = Annotated[float, Field(ge=0.05, le=1.5), JsonNumber]


class Problem(BaseModel):
    """RFC 9457 problem details."""

    type: str = "about:blank"
    title: str
    status: int
    detail: str | None = None
    instance: str | None = None
    errors: list[dict[str, Any]] | None = None
    existing_trial_id: int | None = Field(
        default=None, description="a duplicate upload (409): the trial that has these bytes"
    )


class Page(BaseModel):
    total: int
    limit: int
    offset: int


# --- names from the library -------------------------------------------------------------


class _Choices:
    """The JSON Schema ``enum`` of a name from one of the library's lists, read when the schema
    is built (reachlab.costs loads casadi: not at import time).  The validators below check the
    same lists and name what they do not know."""

    def __init__(self, names: Callable[[], Iterable[str]]) -> None:
        self.names = names

    def __get_pydantic_json_schema__(
        self, schema: CoreSchema, handler: GetJsonSchemaHandler
    ) -> JsonSchemaValue:
        out = handler(schema)
        out["enum"] = list(self.names())
        return out


def _model_names() -> Iterable[str]:
    from reachlab.costs import MODELS

    return MODELS  # the eight single costs in the paper's order, then the hybrid


def _cost_names() -> Iterable[str]:
    from reachlab.costs import COST_NAMES

    return COST_NAMES  # C1 ... C8


def _posture_names() -> Iterable[str]:
    from reachlab.arm import POSTURES

    return POSTURES


ModelName = Annotated[str, _Choices(_model_names)]
CostName = Annotated[str, _Choices(_cost_names)]
PostureName = Annotated[str, _Choices(_posture_names)]


def _known(what: str, names: Callable[[], Iterable[str]], *, sort: bool = False) -> Callable:
    """A validator of a list of names (None passes) that names the ones it does not know."""

    def check(v: list[str] | None) -> list[str] | None:
        if v is None:
            return v
        known = list(names())
        unknown = [n for n in v if n not in known]
        if unknown:
            expected = sorted(known) if sort else known
            raise ValueError(f"unknown {what}(s) {unknown}; expected some of {expected}")
        return v

    return check


_check_models = _known("model", _model_names, sort=True)
_check_costs = _known("cost", _cost_names)


# --- subjects ------------------------------------------------------------------------------

MAX_ATTRIBUTES = 50
MAX_ATTRIBUTES_BYTES = 16 * 1024  # the attributes as compact UTF-8 JSON


class GeneratingMix(BaseModel):
    """The cost weights a subject's movements were generated with (a synthetic subject's ground
    truth), as reachlab.study.run_subject(generating=...) takes them."""

    model_config = ConfigDict(extra="forbid")

    weights: dict[CostName, Annotated[float, Field(ge=0.0, allow_inf_nan=False), JsonNumber]] = (
        Field(
            min_length=1,
            description="cost name -> weight α (finite, >= 0, one of them > 0)",
            # "one of them > 0" in JSON Schema: not every weight <= 0
            json_schema_extra={"not": {"additionalProperties": {"maximum": 0}}},
        )
    )
    atypical: StrictBool = Field(
        default=False, description="generated as one of the study's atypical subjects"
    )

    @field_validator("weights")
    @classmethod
    def _known_costs(cls, v: dict[str, float]) -> dict[str, float]:
        _check_costs(list(v))
        if not any(w > 0 for w in v.values()):
            raise ValueError("at least one weight must be positive")
        return v


def _check_attributes(v: dict[str, Any]) -> dict[str, Any]:
    if "generating_mix" in v:
        try:
            mix = GeneratingMix.model_validate(v["generating_mix"])
        except ValidationError as exc:
            named = "; ".join(
                ".".join(["generating_mix", *map(str, e["loc"])])
                + ": "
                + e["msg"].removeprefix("Value error, ")
                for e in exc.errors()
            )
            raise ValueError(named) from None
        v = {**v, "generating_mix": mix.model_dump()}
    try:
        text = json.dumps(v, allow_nan=False, ensure_ascii=False, separators=(",", ":"))
    except ValueError:
        raise ValueError("attributes must not hold NaN or Infinity (not JSON)") from None
    size = len(text.encode())
    if size > MAX_ATTRIBUTES_BYTES:
        raise ValueError(f"attributes take {size} bytes as JSON; at most {MAX_ATTRIBUTES_BYTES}")
    return v


def _attributes_schema(schema: dict[str, Any]) -> None:
    # The reserved key's shape, in the schema (built when asked: the cost names load casadi).
    schema["properties"] = {"generating_mix": GeneratingMix.model_json_schema()}


ATTRIBUTES_DOC = (
    "free-form subject metadata (age, sex, handedness, group, ...): a JSON object of at most "
    f"{MAX_ATTRIBUTES} keys of 1-64 characters, at most {MAX_ATTRIBUTES_BYTES} bytes as JSON. "
    'The reserved key generating_mix = {"weights": {cost_name: weight, ...}, "atypical": bool} '
    "holds a known generating cost mix (synthetic subjects): study jobs compare the IOC result "
    "against it"
)
AttributeKey = Annotated[str, Field(min_length=1, max_length=64)]
Attributes = Annotated[
    dict[AttributeKey, JsonValue],
    Field(
        max_length=MAX_ATTRIBUTES,
        description=ATTRIBUTES_DOC,
        json_schema_extra=_attributes_schema,
    ),
    AfterValidator(_check_attributes),
]


class SubjectCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: SafeStr = Field(min_length=1, max_length=200)
    mass: Mass = Field(description="body mass, kg")
    height: Height = Field(description="body height, m")
    upper_arm_length: Segment | None = None
    forearm_hand_length: Segment | None = None
    notes: SafeStr | None = Field(default=None, max_length=10_000)
    attributes: Attributes = Field(default_factory=dict)


class SubjectUpdate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: SafeStr | None = Field(default=None, min_length=1, max_length=200)
    mass: Mass | None = None
    height: Height | None = None
    upper_arm_length: Segment | None = None
    forearm_hand_length: Segment | None = None
    notes: SafeStr | None = Field(default=None, max_length=10_000)
    attributes: Attributes | None = Field(
        default=None, description="replaces the subject's attributes (null: unchanged)"
    )


class SubjectOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    name: str
    mass: float
    height: float
    upper_arm_length: float | None
    forearm_hand_length: float | None
    notes: str | None
    attributes: dict[str, Any] = Field(
        description=ATTRIBUTES_DOC, json_schema_extra=_attributes_schema
    )
    created_at: Timestamp
    updated_at: Timestamp


class SubjectList(Page):
    items: list[SubjectOut]


# --- trials --------------------------------------------------------------------------------


UpAxis = Literal["x", "y", "z", "-x", "-y", "-z"]
ArmSide = Literal["left", "right"]
UP_DOC = "the lab's vertical axis (null: the format's convention, e.g. Y for TRC, Z for Vicon)"
ARM_DOC = "the arm analysed (null: the side whose fingertip travels)"
OnsetRule = Literal["paper", "ue-adl"]  # reachlab.analysis.ONSET_RULES
ONSET_DOC = (
    "how movement onset and offset are found: paper (the default) or ue-adl, as the UE-ADL "
    "database's processed files do (null: the library's default)"
)


class TrialOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    subject_id: int
    condition: str | None = Field(description="the label the user gave (it wins), or null")
    posture_group: str | None = Field(
        description="an unlabelled trial's start-posture group: P1-P5 within 15° of one, else "
        "S1, S2, ... (reachlab.ioc.group_by_posture over the subject's unlabelled trials)"
    )
    condition_used: str | None = Field(
        description="the condition ioc, compare and study jobs put this trial in: condition, "
        "else posture_group"
    )
    filename: str
    size: int
    sha256: str
    fmt: str
    rate: float
    n_frames: int
    bar_distance: float | None
    marker_map: dict[str, Any] | None
    up: UpAxis | None = Field(description=UP_DOC)
    arm: ArmSide | None = Field(description=ARM_DOC)
    onset_rule: OnsetRule | None = Field(default=None, description=ONSET_DOC)
    static_filename: str | None
    features: dict[str, Any]
    created_at: Timestamp


class TrialDetail(TrialOut):
    analysis: dict[str, Any] = Field(
        description="reachlab.analysis.TrialAnalysis.to_dict(): trajectory and parameters"
    )


class TrialList(Page):
    items: list[TrialOut]


MarkerRole = Annotated[SafeStr, Field(max_length=100)]
MarkerSpec = Annotated[SafeStr, Field(max_length=1000)]


class TrialUpdate(BaseModel):
    """``PATCH /trials/{id}``: a field left out is unchanged.  Changing ``up``, ``arm``,
    ``onset_rule`` or ``marker_map`` (null: back to the default) analyses the stored file(s)
    again."""

    model_config = ConfigDict(extra="forbid")

    condition: SafeStr | None = Field(
        default=None, max_length=100, description="the condition label (null or empty: none)"
    )
    up: UpAxis | None = Field(default=None, description=UP_DOC)
    arm: ArmSide | None = Field(default=None, description=ARM_DOC)
    onset_rule: OnsetRule | None = Field(default=None, description=ONSET_DOC)
    marker_map: dict[MarkerRole, MarkerSpec] | None = Field(
        default=None,
        max_length=20,
        description='role -> marker spec, e.g. {"elbow": "RLEP+RMEP@RUAR"} (null: detect)',
    )


# --- jobs ----------------------------------------------------------------------------------
# A request is one model per kind (``POST /jobs`` takes their union, told apart by ``kind``), so
# every kind's parameters, defaults and bounds are in the OpenAPI schema: the dashboard builds
# its launch forms from there.


Evaluations = Annotated[int, Field(ge=1, le=100_000), JsonNumber]
Target = Literal["bar", "point"]
Metric = Annotated[
    Literal["phi1", "phi2"],
    Field(description="phi1: Φ1 = E_Cart + E_Curv (path errors); phi2: Φ2, a GMM likelihood"),
]
IocMethod = Annotated[
    Literal["bilevel", "fast"],
    Field(
        description="bilevel: the paper's bi-level search (each evaluation one OCP per "
        "condition); fast: a trust region on the inner solutions' first-order model"
    ),
]
Nodes = Annotated[
    Annotated[int, Field(ge=10, le=400), JsonNumber] | None,
    Field(description="collocation nodes of each OCP (default: the library's)"),
]
TrialIds = list[Id]


# Some of the models (None: each kind's default); the error names those it does not know.
ModelList = Annotated[
    list[ModelName], Field(min_length=1, max_length=20), AfterValidator(_check_models)
]


class SimulateParams(BaseModel):
    """Models x conditions (starting postures) solved for the job's subject (or the default)."""

    model_config = ConfigDict(extra="forbid")

    models: ModelList = Field(
        default=["hybrid"],
        json_schema_extra={"uniqueItems": True},
        description="the cost models to solve, one part per model and posture",
    )
    conditions: list[PostureName] = Field(
        default=["P1"],
        min_length=1,
        max_length=10,
        json_schema_extra={"uniqueItems": True},
        description="starting postures of Table 2 (case and surrounding spaces are ignored)",
    )
    target: Target = Field(
        default="bar", description="bar: end anywhere on the bar x = 0.85 L; point: at end_point"
    )
    end_point: tuple[Real, Real] | None = Field(
        default=None, description="hand end point (x, y) in m; required for target='point'"
    )
    nodes: Nodes = None
    energy: Literal["smooth", "exact"] = Field(
        default="smooth",
        description="|mechanical work| in C7: smooth (tanh smoothing) or exact (with slacks)",
    )
    duration: Annotated[float, Field(ge=0.1, le=5.0), JsonNumber] | None = Field(
        default=None, description="movement time, s (default: Table 2's)"
    )

    @field_validator("models")
    @classmethod
    def _models_once(cls, v: list[str]) -> list[str]:
        if len(set(v)) != len(v):
            raise ValueError("models must not repeat")
        return v

    @field_validator("conditions")
    @classmethod
    def _known_postures(cls, v: list[str]) -> list[str]:
        postures = list(_posture_names())
        norm = [c.strip().upper() for c in v]
        unknown = [c for c, n in zip(v, norm, strict=True) if n not in postures]
        if unknown:
            raise ValueError(f"unknown posture(s) {unknown}; expected some of {postures}")
        if len(set(norm)) != len(norm):
            raise ValueError("conditions must not repeat")
        return norm

    @field_validator("end_point")
    @classmethod
    def _finite_end(cls, v: tuple[float, float] | None) -> tuple[float, float] | None:
        # JSON text may carry NaN / Infinity (or 1e999): refused here, not in the worker.
        if v is not None and not all(math.isfinite(c) for c in v):
            raise ValueError(f"end_point must be two finite numbers (m), not {list(v)}")
        return v

    @model_validator(mode="after")
    def _point_needs_end(self) -> SimulateParams:
        if self.target == "point" and self.end_point is None:
            raise ValueError("target 'point' needs end_point")
        return self


class IocParams(BaseModel):
    """Inverse optimal control (reachlab.ioc.run_ioc) on a subject's trials, by condition."""

    model_config = ConfigDict(extra="forbid")

    trial_ids: TrialIds | None = Field(
        default=None,
        max_length=500,
        description="trials to fit (default: all the subject's trials; each in condition_used)",
    )
    metric: Metric = "phi1"
    method: IocMethod = "bilevel"
    costs: list[CostName] | None = Field(
        default=None,
        min_length=2,
        max_length=8,
        description="the costs whose weights are searched (default: all eight)",
    )
    fixed: str = Field(
        default="auto",
        max_length=40,
        description="the cost held at weight 1: a cost name, or auto (angle acceleration, "
        "swapped when it has no share)",
    )
    starts: Annotated[int, Field(ge=1, le=20), JsonNumber] = Field(
        default=1, description="searches: the paper's start plus random ones"
    )
    target: Target = Field(
        default="bar", description="bar: the bar (free height); point: each trial's end point"
    )
    max_evaluations: Evaluations | None = Field(
        default=None,
        description="cap on outer evaluations (each: 1 OCP/condition)",
    )
    nodes: Nodes = None

    _costs = field_validator("costs")(classmethod(lambda cls, v: _check_costs(v)))

    @field_validator("fixed")
    @classmethod
    def _fixed_searched(cls, v: str, info: ValidationInfo) -> str:
        # The library's rule (reachlab.ioc.bilevel.resolve_fixed), checked before the job runs.
        key = v.strip().lower()
        if key in ("auto", ""):
            return "auto"
        searched = info.data.get("costs") or list(_cost_names())
        if key not in searched:
            raise ValueError(
                f"fixed cost {v!r} is not among the searched costs; expected auto or one of "
                f"{list(searched)}"
            )
        return key


class CompareParams(BaseModel):
    """Every model (or the ones named) against a subject's trials (reachlab.compare)."""

    model_config = ConfigDict(extra="forbid")

    models: ModelList | None = Field(
        default=None, description="the models predicted (default: every model)"
    )
    trial_ids: TrialIds | None = Field(
        default=None,
        max_length=500,
        description="measured trials (default: all the subject's trials; each in condition_used)",
    )
    target: Target = Field(
        default="bar", description="bar: the bar (free height); point: the measured end point"
    )
    nodes: Nodes = None
    # Fig. 7: the cost of reaching each point of the bar, for these models (each one OCP per
    # bar point and condition, so few), the bar sampled every bar_step metres
    bar_cost_models: (
        Annotated[list[ModelName], Field(max_length=9), AfterValidator(_check_models)] | None
    ) = Field(
        default=None,
        description="models whose cost along the bar is computed (Fig. 7; default: none)",
    )
    bar_step: Annotated[float, Field(ge=0.01, le=0.2), JsonNumber] = Field(
        default=0.03, description="bar sampling step for bar_cost_models, m"
    )


class StudyParams(BaseModel):
    """Per-subject IOC + comparison (reachlab.study.run_subject, one part per subject), then
    the study-level aggregate."""

    model_config = ConfigDict(extra="forbid")

    subject_ids: list[Id] | None = Field(
        default=None,
        min_length=1,
        max_length=200,
        description="default: every subject with trials",
    )
    ioc_method: IocMethod = "fast"
    metric: Metric = "phi1"
    target: Target = Field(
        default="bar", description="bar: the bar (free height); point: the measured end points"
    )
    models: ModelList | None = Field(
        default=None, description="the models compared (default: every model)"
    )
    max_evaluations: Evaluations | None = Field(
        default=None, description="cap on each subject's IOC evaluations"
    )


class _JobRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    kind: JobKind
    subject_id: Id | None = Field(
        default=None,
        description="the subject (needed by ioc and compare; simulate uses its body, default a "
        "70 kg, 1.76 m one; a study names its subjects in params)",
    )


def _job(kind: str, params: type[BaseModel]) -> Any:
    """The request of one kind: ``kind`` its tag, ``params`` all defaults when left out."""
    return create_model(
        f"{params.__name__.removesuffix('Params')}Job",
        __base__=_JobRequest,
        __module__=__name__,
        kind=(Literal[kind], ...),
        params=(params, Field(default_factory=params)),
    )


SimulateJob = _job("simulate", SimulateParams)
IocJob = _job("ioc", IocParams)
CompareJob = _job("compare", CompareParams)
StudyJob = _job("study", StudyParams)
JobCreate = Annotated[SimulateJob | IocJob | CompareJob | StudyJob, Field(discriminator="kind")]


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
    outcome: Literal["converged", "not_converged"] | None = Field(
        description="whether the finished job's science converged: not_converged for an IOC at "
        "its evaluation cap or with a failed step, or predictions that did not converge "
        "(outcome_detail says which), over the parts finished so far; null before the first "
        "part's result and for a failed job"
    )
    outcome_detail: str | None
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


class ResultItemHead(BaseModel):
    """A result row without its payload (the route splices the stored payload text in)."""

    model_config = ConfigDict(from_attributes=True)

    part: str
    kind: str
    model: str | None
    condition: str | None
    worker: str | None
    created_at: Timestamp


class ResultItem(ResultItemHead):
    payload: dict[str, Any]


class JobResultHead(BaseModel):
    job_id: int
    kind: str
    status: JobStatus
    complete: bool = Field(description="true once every part of the job has its result")


class JobResult(JobResultHead):
    items: list[ResultItem]


class Health(BaseModel):
    status: Literal["ok", "degraded"]
    database: str
    broker: str
