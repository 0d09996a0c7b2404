"""Jobs: one request model per kind, progress, status and results."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    ValidationInfo,
    create_model,
    field_validator,
    model_validator,
)

from backend.schemas.common import (
    MAX_ID,
    CostName,
    Id,
    JsonNumber,
    ModelName,
    Nodes,
    Page,
    PostureName,
    Real,
    Timestamp,
    _check_costs,
    _check_models,
    _cost_names,
    _posture_names,
)
from backend.schemas.design import DesignParams

JobKind = Literal["simulate", "ioc", "compare", "study", "design"]
JobStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]

# A request is one model per kind (``POST /jobs`` takes their union, told apart by ``kind``), so
# every kind's parameters, defaults and bounds are in the OpenAPI schema: the dashboard builds
# its launch forms from there.


Evaluations = Annotated[int, Field(ge=1, le=100_000), JsonNumber]
Target = Literal["bar", "point"]
TARGET_DOC = (
    "bar: the bar (free height); point: each condition's measured end point; null (the "
    "default): from the trials' task (backend.targets.resolve_target): point when they were "
    "recorded with point targets, the bar when they say bar; trials that do not say get the bar "
    "only when their conditions' end points show one (one forward distance, the model's 0.85 L, "
    "within 3 cm; heights 10 cm apart or more), else point; the stored params name the target "
    "chosen and why (target_reason)"
)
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
TrialIds = list[Id]


# Some of the models (None: each kind's default); the error names those it does not know.
ModelList = Annotated[
    list[ModelName], Field(min_length=1, max_length=20), AfterValidator(_check_models)
]


# "How sure are we?" (reachlab.ioc.uncertainty): B bootstrap resamples, each one job part.
MAX_BOOTSTRAP = 200  # resamples per fit (a study: per subject); B = 50 is ~2 min on 2 workers
PROFILE_BOOTSTRAP = 20  # resamples run for the profile's Φ floor when bootstrap is 0 (the CLI's)
MAX_BIAS = 20  # simulations of the bias check per fit; each is a fit from scratch (~20-45 s)


class AssessmentParams(BaseModel):
    """Bootstrap intervals, the identifiability profile and the cross-validation of a fit."""

    bootstrap: Annotated[int, Field(ge=0, le=MAX_BOOTSTRAP), JsonNumber] = Field(
        default=0,
        description="bootstrap resamples B of the trials within each condition (0: none; at "
        f"least 2, at most {MAX_BOOTSTRAP}), each one job part on the batch lane, warm-started "
        "from the fit (a study: per subject, at most 4000 resamples in all)",
    )
    level: Annotated[float, Field(ge=0.5, le=0.99), JsonNumber] = Field(
        default=0.9, description="level of the bootstrap's percentile intervals"
    )
    profile: StrictBool = Field(
        default=False,
        description="range of each contribution over the mixes within the bootstrap's Φ floor "
        f"of the optimum (Φ1 only; bootstrap 0 runs {PROFILE_BOOTSTRAP} resamples for the floor)",
    )
    cross_validate: StrictBool = Field(
        default=False,
        description="leave each condition out, fit the rest, predict it: Φ1 of the fit against "
        "each single-cost model and the hybrid (needs two conditions)",
    )
    bias: Annotated[int, Field(ge=0, le=MAX_BIAS), JsonNumber] = Field(
        default=0,
        description="recordings simulated at the fit (its planned movements, fresh marker "
        "noise) and fitted from scratch, each one job part on the batch lane: the fit's bias, "
        f"and the bootstrap's intervals corrected for it (0: none; at least 2, at most {MAX_BIAS})",
    )
    seed: Annotated[int, Field(ge=0, le=MAX_ID), JsonNumber] = Field(
        default=0, description="seed of the bootstrap resamples (resample k: (seed, k))"
    )

    @model_validator(mode="after")
    def _assessable(self) -> AssessmentParams:
        if self.bootstrap == 1:
            raise ValueError("bootstrap needs at least 2 resamples (or 0 for none)")
        if self.bias == 1:
            raise ValueError("bias needs at least 2 simulations (or 0 for none)")
        if self.profile and getattr(self, "metric", "phi1") != "phi1":
            raise ValueError("profile is defined on Φ1 (E_Cart + E_Curv): use metric phi1")
        if self.profile and self.bootstrap == 0:
            self.bootstrap = PROFILE_BOOTSTRAP  # stored so: the parts the job runs
        return self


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


class _IocFit(BaseModel):
    """Inverse optimal control (reachlab.ioc.run_ioc) on a subject's trials, by condition."""

    model_config = ConfigDict(extra="forbid")

    trial_ids: TrialIds | None = Field(
        default=None,
        max_length=500,
        description="trials to fit (default: all the subject's trials; each in condition_used)",
    )
    metric: Metric = "phi1"
    method: IocMethod = "fast"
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
    target: Target | None = Field(default=None, description=TARGET_DOC)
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


class IocParams(AssessmentParams, _IocFit):
    """Inverse optimal control (reachlab.ioc.run_ioc) on a subject's trials, by condition."""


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
    target: Target | None = Field(default=None, description=TARGET_DOC)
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


class _StudyFit(BaseModel):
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
    target: Target | None = Field(default=None, description=TARGET_DOC)
    models: ModelList | None = Field(
        default=None, description="the models compared (default: every model)"
    )
    max_evaluations: Evaluations | None = Field(
        default=None, description="cap on each subject's IOC evaluations"
    )
    costs: list[CostName] | None = Field(
        default=None,
        min_length=2,
        max_length=8,
        description="the costs whose weights every subject's fit searches (default: all eight)",
    )

    _costs = field_validator("costs")(classmethod(lambda cls, v: _check_costs(v)))


class StudyParams(AssessmentParams, _StudyFit):
    """Per-subject IOC + comparison (reachlab.study.run_subject, one part per subject), then
    the study-level aggregate."""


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
DesignJob = _job("design", DesignParams)
JobCreate = Annotated[
    SimulateJob | IocJob | CompareJob | StudyJob | DesignJob, Field(discriminator="kind")
]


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
