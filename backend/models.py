"""SQLAlchemy 2 typed models: the schema the Alembic migrations create.

The jobs table is the source of truth for status and progress (a Celery ``PENDING`` means both
"queued" and "unknown").  A job is split into parts (one per model x condition for a simulation,
one for an IOC run); ``job_parts`` counts attempts per part and is the fan-out's counter, and the
unique constraint on ``results (job_id, part)`` makes a duplicate result impossible, whatever the
broker redelivers.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Text,
    UniqueConstraint,
    false,
    text,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

# Named constraints so that migrations are the same on SQLite (batch mode) and PostgreSQL.
NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}

JOB_KINDS = ("simulate", "ioc", "compare", "study", "design")
JOB_STATUSES = ("queued", "running", "succeeded", "failed", "cancelled")
TERMINAL = ("succeeded", "failed", "cancelled")


def utcnow() -> datetime:
    return datetime.now(UTC)


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING)


class Subject(Base):
    __tablename__ = "subjects"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    mass: Mapped[float] = mapped_column(Float)  # kg
    height: Mapped[float] = mapped_column(Float)  # m
    upper_arm_length: Mapped[float | None] = mapped_column(Float)  # m, measured, optional
    forearm_hand_length: Mapped[float | None] = mapped_column(Float)
    # The left arm's, when measured apart (UE-ADL's subjects.csv has both sides): a left-arm
    # reach uses them (backend.science.subject_model); None: the pair above serves both arms.
    left_upper_arm_length: Mapped[float | None] = mapped_column(Float)
    left_forearm_hand_length: Mapped[float | None] = mapped_column(Float)
    notes: Mapped[str | None] = mapped_column(Text)
    # Free-form metadata (age, sex, handedness, group, ...); the reserved key "generating_mix"
    # holds a known generating cost mix (synthetic subjects), see backend.schemas.GeneratingMix.
    attributes: Mapped[dict[str, Any]] = mapped_column(
        JSON, default=dict, server_default=text("'{}'")
    )
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(
        DateTime(timezone=True), default=utcnow, onupdate=utcnow
    )

    trials: Mapped[list[Trial]] = relationship(
        back_populates="subject", cascade="all, delete-orphan", passive_deletes=True
    )


class Trial(Base):
    __tablename__ = "trials"
    __table_args__ = (
        Index("ix_trials_subject_condition", "subject_id", "condition"),
        Index("ix_trials_subject_sha256", "subject_id", "sha256"),  # the duplicate check
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    subject_id: Mapped[int] = mapped_column(ForeignKey("subjects.id", ondelete="CASCADE"))
    condition: Mapped[str | None] = mapped_column(String(100))
    # The start-posture group of an unlabelled trial (P1-P5, S1...; None when labelled): the
    # condition jobs put it in (backend.conditions.regroup_subject keeps it current).
    posture_group: Mapped[str | None] = mapped_column(String(100))
    filename: Mapped[str] = mapped_column(String(255))
    size: Mapped[int] = mapped_column(Integer)
    sha256: Mapped[str] = mapped_column(String(64))
    # The original bytes, deferred so that lists and reads of the analysis never load them.
    content: Mapped[bytes] = mapped_column(LargeBinary, deferred=True)
    static_filename: Mapped[str | None] = mapped_column(String(255))
    static_sha256: Mapped[str | None] = mapped_column(String(64))
    static_content: Mapped[bytes | None] = mapped_column(LargeBinary, deferred=True)
    fmt: Mapped[str] = mapped_column(String(20))
    rate: Mapped[float] = mapped_column(Float)
    n_frames: Mapped[int] = mapped_column(Integer)
    bar_distance: Mapped[float | None] = mapped_column(Float)
    marker_map: Mapped[dict[str, Any] | None] = mapped_column(JSON)  # as given by the client
    # How to read the file, as given by the client (None: the format's vertical axis, the arm
    # that moved); the analysis says which axis and side were used and why.
    up: Mapped[str | None] = mapped_column(String(2))  # x, y, z, -x, -y, -z
    arm: Mapped[str | None] = mapped_column(String(5))  # left, right
    # The movement-onset rule (reachlab.onset.ONSET_RULES; None: the library's default).
    onset_rule: Mapped[str | None] = mapped_column(String(20))
    # The reaching task, as the client said: "bar" (a vertical bar, at bar_distance or the
    # paper's 0.85 L) or "point" (point targets: jobs use the measured end points); None: not said.
    task: Mapped[str | None] = mapped_column(String(10))
    # reachlab.analysis.TrialAnalysis.to_dict(): trajectory, parameters, the marker map used.
    analysis: Mapped[dict[str, Any]] = mapped_column(JSON, deferred=True)
    features: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)

    subject: Mapped[Subject] = relationship(back_populates="trials")

    @property
    def condition_used(self) -> str | None:
        """The condition jobs put this trial in: its label, else its start-posture group."""
        return self.condition or self.posture_group


class Job(Base):
    __tablename__ = "jobs"
    __table_args__ = (Index("ix_jobs_status_heartbeat", "status", "heartbeat_at"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    kind: Mapped[str] = mapped_column(String(20))
    # A participant's withdrawal takes their jobs (and so their results and reports) with them.
    subject_id: Mapped[int | None] = mapped_column(ForeignKey("subjects.id", ondelete="CASCADE"))
    params: Mapped[dict[str, Any]] = mapped_column(JSON)
    status: Mapped[str] = mapped_column(String(20), default="queued")
    progress: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    attempts: Mapped[int] = mapped_column(Integer, default=0)  # coordinator runs (incl. sweeps)
    error: Mapped[str | None] = mapped_column(Text)
    # Whether the finished job's science converged: "converged" / "not_converged" (an IOC at its
    # evaluation cap, a prediction that did not converge, ...), None while running or failed.
    outcome: Mapped[str | None] = mapped_column(String(20))
    outcome_detail: Mapped[str | None] = mapped_column(Text)
    cancel_requested: Mapped[bool] = mapped_column(Boolean, default=False)
    # The outbox: true from the row's insert until its first tasks reached the broker (the API
    # sends them after the commit; the broker may be down, the API may die between the two).
    # Every sweeper pass sends the unsent ones again (worker.sweeper.sweep_outbox).
    unsent: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())
    parts_total: Mapped[int] = mapped_column(Integer, default=0)
    parts_done: Mapped[int] = mapped_column(Integer, default=0)
    worker: Mapped[str | None] = mapped_column(String(200))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    # Last sign of life (enqueue, part start/end, progress); the sweeper's clock.
    heartbeat_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)

    parts: Mapped[list[JobPart]] = relationship(
        back_populates="job", cascade="all, delete-orphan", passive_deletes=True
    )


class JobPart(Base):
    __tablename__ = "job_parts"
    __table_args__ = (
        UniqueConstraint("job_id", "part"),
        Index("ix_job_parts_status_heartbeat", "status", "heartbeat_at"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"), index=True)
    part: Mapped[str] = mapped_column(String(200))
    model: Mapped[str | None] = mapped_column(String(100))
    condition: Mapped[str | None] = mapped_column(String(100))
    status: Mapped[str] = mapped_column(String(20), default="queued")
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    worker: Mapped[str | None] = mapped_column(String(200))
    started_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    # Written every heartbeat_interval s while the part runs (worker.heartbeat); the sweeper
    # re-sends a running part silent for part_stale_after s (its worker is gone).
    heartbeat_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))

    job: Mapped[Job] = relationship(back_populates="parts")


class Result(Base):
    __tablename__ = "results"
    __table_args__ = (UniqueConstraint("job_id", "part"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"), index=True)
    part: Mapped[str] = mapped_column(String(200))
    kind: Mapped[str] = mapped_column(String(20))
    model: Mapped[str | None] = mapped_column(String(100))
    condition: Mapped[str | None] = mapped_column(String(100))
    payload: Mapped[dict[str, Any]] = mapped_column(JSON)  # the library's to_dict()
    worker: Mapped[str | None] = mapped_column(String(200))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


KEY_SCOPES = ("read", "write", "admin")  # each includes the ones before it


class ApiKey(Base):
    """An API key: only the SHA-256 of its secret is kept (the secret is shown once, at
    creation).  Revoked keys stay, so that the audit log can still name them."""

    __tablename__ = "api_keys"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(100))
    scope: Mapped[str] = mapped_column(String(10))
    secret_sha256: Mapped[str] = mapped_column(String(64), unique=True)
    # The secret's first characters, to tell keys apart in a listing without the secret.
    prefix: Mapped[str] = mapped_column(String(16))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    revoked_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))


class AuditEntry(Base):
    """Who created, read the raw file of, changed or deleted what.  Ids only: a withdrawn
    participant's name must not survive in the log."""

    __tablename__ = "audit_log"
    __table_args__ = (Index("ix_audit_log_target", "target", "target_id"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    # null: the REACHLAB_API_TOKEN bootstrap key, or anonymous (no key configured)
    key_id: Mapped[int | None] = mapped_column(ForeignKey("api_keys.id", ondelete="SET NULL"))
    key_name: Mapped[str] = mapped_column(String(100))
    action: Mapped[str] = mapped_column(String(20))  # create, update, read_file, delete, cancel
    target: Mapped[str] = mapped_column(String(20))  # subject, trial, job
    target_id: Mapped[int] = mapped_column(Integer)
    detail: Mapped[dict[str, Any] | None] = mapped_column(JSON)
