"""Trials: read and update."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
)

from backend.schemas.common import (
    Page,
    Timestamp,
)
from backend.types import NUL_FREE, SafeStr

UpAxis = Literal["x", "y", "z", "-x", "-y", "-z"]
ArmSide = Literal["left", "right"]
UP_DOC = "the lab's vertical axis (null: the format's convention, e.g. Y for TRC, Z for Vicon)"
ARM_DOC = "the arm analysed (null: the side whose fingertip travels)"
OnsetRule = Literal["paper", "ue-adl"]  # reachlab.onset.ONSET_RULES
Task = Literal["bar", "point"]
TASK_DOC = (
    "the reaching task: bar (a vertical bar, at bar_distance or the paper's 0.85 L) or point "
    "(point targets: jobs fit each condition's measured end point); null: not said (a "
    "bar_distance given says bar; jobs then read the task from the end points)"
)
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
    task: Task | None = Field(default=None, description=TASK_DOC)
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
        # pydantic writes the keys' pattern as patternProperties, which leaves other keys
        # unconstrained: the key rule itself (Schemathesis sent a NUL key as schema-valid)
        json_schema_extra={"propertyNames": {"maxLength": 100, "pattern": NUL_FREE}},
    )
