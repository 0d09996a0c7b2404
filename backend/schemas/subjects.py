"""Subjects: create, update, read, and the reserved attribute of a known generating mix."""

from __future__ import annotations

import json
from typing import Annotated, Any

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    JsonValue,
    StrictBool,
    ValidationError,
    field_validator,
)

from backend.schemas.common import (
    CostName,
    JsonNumber,
    Page,
    Timestamp,
    _check_costs,
)
from backend.types import SURROGATE_MESSAGE, SafeStr

# The same bounds as reachlab.arm.Subject.from_anthropometry, so bad values are a 422 up front.
Mass = Annotated[float, Field(ge=20.0, le=300.0), JsonNumber]
Height = Annotated[float, Field(ge=0.5, le=2.5), JsonNumber]
Segment = Annotated[float, Field(ge=0.05, le=1.5), JsonNumber]
LEFT_DOC = "the left arm's, m (a left-arm reach uses it; null: the right arm's serves both)"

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
    try:
        size = len(text.encode())
    except UnicodeEncodeError:
        raise ValueError(f"attributes {SURROGATE_MESSAGE}") from None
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
    left_upper_arm_length: Segment | None = Field(default=None, description=LEFT_DOC)
    left_forearm_hand_length: Segment | None = Field(default=None, description=LEFT_DOC)
    notes: SafeStr | None = Field(default=None, max_length=10_000)
    attributes: Attributes = Field(default_factory=dict)


class SubjectUpdate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: SafeStr | None = Field(default=None, min_length=1, max_length=200)
    mass: Mass | None = None
    height: Height | None = None
    upper_arm_length: Segment | None = None
    forearm_hand_length: Segment | None = None
    left_upper_arm_length: Segment | None = Field(default=None, description=LEFT_DOC)
    left_forearm_hand_length: Segment | None = Field(default=None, description=LEFT_DOC)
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
    left_upper_arm_length: float | None = Field(default=None, description=LEFT_DOC)
    left_forearm_hand_length: float | None = Field(default=None, description=LEFT_DOC)
    notes: str | None
    attributes: dict[str, Any] = Field(
        description=ATTRIBUTES_DOC, json_schema_extra=_attributes_schema
    )
    created_at: Timestamp
    updated_at: Timestamp


class SubjectList(Page):
    items: list[SubjectOut]
