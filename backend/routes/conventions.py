"""The science conventions the dashboard draws with: the costs C1…C8 in the paper's order, the
models as their weights, and where the bar stands.  Read-only, the library's own constants."""

from __future__ import annotations

from fastapi import APIRouter
from pydantic import BaseModel, Field

from reachlab import arm
from reachlab.costs import COST_NAMES, MODELS

router = APIRouter(tags=["conventions"])


class Conventions(BaseModel):
    costs: list[str] = Field(description="the eight costs, C1 … C8 in the paper's order")
    models: dict[str, dict[str, float]] = Field(
        description="each model's non-zero weights by cost (a single cost: weight 1)"
    )
    bar_fraction: float = Field(description="the bar stands at x = bar_fraction · L")


@router.get("/conventions", response_model=Conventions)
def conventions() -> Conventions:
    return Conventions(
        costs=list(COST_NAMES),
        models={
            name: {c: float(w) for c, w in zip(COST_NAMES, weights, strict=True) if w}
            for name, weights in MODELS.items()
        },
        bar_fraction=arm.BAR_FRACTION,
    )
