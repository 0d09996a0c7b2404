"""The bridge from stored rows to ``reachlab`` objects, shared by the API and the worker."""

from __future__ import annotations

import json
import re
from collections.abc import Iterable
from typing import Any

from backend.models import Subject as SubjectRow
from backend.models import Trial as TrialRow
from reachlab.jsonsafe import json_safe

# The API's and the worker's name for the library's one sanitiser.
jsonable = json_safe


def subject_model(
    row: SubjectRow | None, *, plane: str = "vertical", side: str | None = None
) -> Any:
    """reachlab Subject from a subjects row (the library's default subject when there is none);
    ``side="left"``: the left arm's segment lengths where the row has them."""
    from reachlab.arm import Subject

    if row is None:
        return Subject.from_anthropometry(plane=plane)
    upper, forearm = row.upper_arm_length, row.forearm_hand_length
    left = (
        getattr(row, "left_upper_arm_length", None),
        getattr(row, "left_forearm_hand_length", None),
    )
    if side == "left" and any(v is not None for v in left):
        upper, forearm = left
    return Subject.from_anthropometry(
        row.mass, row.height, upper_arm_length=upper, forearm_hand_length=forearm, plane=plane
    )


def side_of(trials: Iterable[Any]) -> str | None:
    """The arm the trials' analyses (TrialAnalysis or its dict) read: "left" when every one is
    a left-arm reach, else None (the right arm's lengths)."""
    sides = set()
    for t in trials:
        arm = (t.get("arm") if isinstance(t, dict) else getattr(t, "arm", None)) or {}
        sides.add(arm.get("side") if isinstance(arm, dict) else arm)
    return "left" if sides == {"left"} else None


# CLI flags that a library message may name, and the API's field for each (others: the flag's
# name as a parameter, "--max-gap" -> "max_gap").
API_FIELDS = {"static": "static", "markers": "marker_map", "bar-distance": "bar_distance"}
_FLAG = re.compile(r"(?<![\w-])--(?P<flag>[a-z][a-z-]*)(?:[ =](?P<value>-?[xyz]|left|right)\b)?")
# "shoulder=RSHO,elbow=...,finger=RFTP": the CLI's marker-map syntax; the API takes JSON.
_ROLE_LIST = re.compile(r"\b[a-z]+=[^\s,;]+(?:,[a-z]+=[^\s,;]+)+")


def _api_flag(match: re.Match[str]) -> str:
    flag, value = match["flag"], match["value"]
    name = API_FIELDS.get(flag, flag.replace("-", "_"))
    if value is not None:
        return f"{name}={json.dumps(value)}"
    return f"the {name} field" if flag in API_FIELDS else name


def _api_roles(match: re.Match[str]) -> str:
    return json.dumps(dict(item.split("=", 1) for item in match[0].split(",")))


def api_text(message: str) -> str:
    """A library message in the API's words: form fields and JSON, never CLI flags (the library
    writes for both; "need --static" means nothing to a client of the upload route)."""
    return _ROLE_LIST.sub(_api_roles, _FLAG.sub(_api_flag, message))


def in_api_words(exc: Exception) -> Exception:
    """``exc`` with its message (and an InputError's ``problem``) in :func:`api_text` words."""
    if exc.args and isinstance(exc.args[0], str):
        exc.args = (api_text(exc.args[0]), *exc.args[1:])
    problem = getattr(exc, "problem", None)
    if isinstance(problem, str):
        exc.problem = api_text(problem)  # type: ignore[attr-defined]
    return exc


def analyse(
    content: bytes,
    filename: str,
    *,
    static: bytes | None = None,
    static_filename: str | None = None,
    marker_map: dict[str, str] | None = None,
    subject: SubjectRow | None = None,
    bar_distance: float | None = None,
    up: str | None = None,
    arm: str | None = None,
    onset_rule: str | None = None,
) -> Any:
    """reachlab.analysis.load_trial on uploaded bytes; raises ReachlabError (in the API's words)
    on a bad file.  ``up`` / ``arm`` / ``onset_rule`` None: the format's vertical axis, the arm
    that moved, the library's onset rule."""
    from reachlab.analysis import load_trial
    from reachlab.errors import ReachlabError

    # Only what the client chose is passed: the library's defaults decide the rest.
    reading: dict[str, str] = {}
    if up is not None:
        reading["up"] = up
    if arm is not None:
        reading["arm"] = arm
    if onset_rule is not None:
        reading["onset_rule"] = onset_rule
    try:
        return load_trial(
            content,
            filename=filename,
            static=static,
            static_filename=static_filename,
            marker_map=marker_map,
            subject=subject_model(subject, side=arm) if subject is not None else None,
            bar_distance=bar_distance,
            **reading,
        )
    except ReachlabError as exc:
        raise in_api_words(exc) from None


def reanalyse(trial: TrialRow, subject: SubjectRow | None) -> Any:
    """The TrialAnalysis of a stored trial, rebuilt from its original bytes (for IOC)."""
    return analyse(
        trial.content,
        trial.filename,
        static=trial.static_content,
        static_filename=trial.static_filename,
        marker_map=trial.marker_map,
        subject=subject,
        bar_distance=trial.bar_distance,
        up=trial.up,
        arm=trial.arm,
        onset_rule=trial.onset_rule,
    )
