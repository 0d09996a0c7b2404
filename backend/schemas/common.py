"""What every resource's schemas share: ids, numbers, times, problem details, pages, and the
library's names (models, costs, postures) as JSON Schema enums."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from datetime import UTC, datetime
from typing import Annotated, Any

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    Field,
    GetJsonSchemaHandler,
)
from pydantic.json_schema import JsonSchemaValue
from pydantic_core import CoreSchema, PydanticCustomError

from backend.types import Finite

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
Nodes = Annotated[
    Annotated[int, Field(ge=10, le=400), JsonNumber] | None,
    Field(description="collocation nodes of each OCP (default: the library's)"),
]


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
