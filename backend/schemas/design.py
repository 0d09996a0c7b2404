"""The parameters of a design job (``reachlab.design``): which recordings would tell rival cost
mixes apart.  Pydantic only; the science runs in the worker (``worker.runners.design``)."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from backend.schemas.common import (
    CostName,
    JsonNumber,
    ModelName,
    Nodes,
    _check_costs,
    _check_models,
)

Weight = Annotated[float, Field(ge=0.0, le=1e9, allow_inf_nan=False), JsonNumber]
Degrees = Annotated[float, Field(ge=-180.0, le=180.0, allow_inf_nan=False), JsonNumber]
MAX_DESIGN_CANDIDATES = 200  # grid starts × durations: two OCPs and sensitivities each per rival


class DesignParams(BaseModel):
    """Which recordings would tell rival cost mixes apart (reachlab.design): start postures on a
    grid over the workspace ranked by the information of the path sensitivities, a recommended
    set of conditions with trials per condition for a budget, and the predicted interval
    widths (against the paper's five postures with the same budget)."""

    model_config = ConfigDict(extra="forbid")

    rivals: dict[
        Annotated[str, Field(min_length=1, max_length=60)], ModelName | dict[CostName, Weight]
    ] = Field(
        default_factory=lambda: {
            "hybrid": "hybrid",
            "angle_jerk+energy": {"angle_jerk": 0.0015, "energy": 1.0},
        },
        min_length=1,
        max_length=6,
        description="name → a model name or SI weights by cost; the first is the hypothesised "
        "mix, the others its rivals (each taken as the truth in turn)",
    )
    costs: list[CostName] | None = Field(
        default=None, min_length=2, max_length=8,
        description="the costs the IOC will search (default: those the rivals use)",
    )  # fmt: skip
    shoulder_deg: list[Degrees] = Field(
        default=[-120.0, -90.0, -60.0, -30.0, 0.0, 30.0], min_length=1, max_length=25,
        description="grid of start shoulder angles θ1, degrees",
    )  # fmt: skip
    elbow_deg: list[Annotated[float, Field(ge=0.0, le=180.0), JsonNumber]] = Field(
        default=[15.0, 45.0, 75.0, 105.0, 135.0], min_length=1, max_length=25,
        description="grid of start elbow angles θ2, degrees",
    )  # fmt: skip
    durations: list[Annotated[float, Field(ge=0.1, le=5.0), JsonNumber]] = Field(
        default=[0.72], min_length=1, max_length=5, description="candidate durations, s"
    )
    budget: Annotated[int, Field(ge=1, le=1000), JsonNumber] = Field(
        default=15, description="trials to record"
    )
    conditions: Annotated[int, Field(ge=1, le=10), JsonNumber] = Field(
        default=5, description="conditions to recommend (5, as many as the paper: bench/design.py)"
    )
    min_trials: Annotated[int, Field(ge=1, le=100), JsonNumber] = Field(
        default=3, description="least trials per recommended condition"
    )
    level: Annotated[float, Field(ge=0.5, le=0.99), JsonNumber] = Field(
        default=0.9, description="level of the predicted intervals"
    )
    noise_mm: Annotated[float, Field(gt=0.0, le=50.0), JsonNumber] | None = Field(
        default=None,
        description="path noise per coordinate, mm (default: measured from the subject's "
        "trials when a condition has two, else 2 mm)",
    )
    floor_mm: Annotated[float, Field(ge=0.0, le=50.0), JsonNumber] = Field(
        default=0.0,
        description="model-error floor per path sample that averaging trials does not remove, mm",
    )
    nodes: Nodes = None

    _costs = field_validator("costs")(classmethod(lambda cls, v: _check_costs(v)))

    @field_validator("rivals")
    @classmethod
    def _rivals(cls, v: dict[str, Any]) -> dict[str, Any]:
        for name, mix in v.items():
            if isinstance(mix, str):
                _check_models([mix])
                continue
            _check_costs(list(mix))
            if not any(w > 0 for w in mix.values()):
                raise ValueError(f"rival {name!r} needs a positive weight")
        return v

    @model_validator(mode="after")
    def _feasible(self) -> DesignParams:
        if self.min_trials * self.conditions > self.budget:
            raise ValueError(
                f"a budget of {self.budget} trials cannot give {self.conditions} conditions "
                f"{self.min_trials} trials each"
            )
        for name, mix in self.rivals.items():
            outside = (
                sorted(set(mix) - set(self.costs)) if self.costs and isinstance(mix, dict) else []
            )
            if outside:
                raise ValueError(f"rival {name!r} uses {outside}, outside the searched costs")
        n = len(self.shoulder_deg) * len(self.elbow_deg) * len(self.durations)
        if n > MAX_DESIGN_CANDIDATES:
            raise ValueError(f"{n} candidates: at most {MAX_DESIGN_CANDIDATES}")
        return self
