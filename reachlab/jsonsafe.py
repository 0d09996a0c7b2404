"""The one JSON sanitiser of the project (library results, the API's rows and the worker's
payloads): NumPy to Python and NaN/inf to None, since strict JSON (and PostgreSQL's JSON
columns) have no NaN."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any


def json_safe(obj: Any) -> Any:
    """A JSON-ready copy of ``obj``: mappings (keys as str), lists and tuples copied, NumPy
    arrays and scalars made Python, non-finite floats None, objects with ``to_dict`` converted,
    anything else its ``str``."""
    if isinstance(obj, Mapping):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if obj is None or isinstance(obj, bool | str | int):
        return obj
    if isinstance(obj, float):  # np.float64 too
        value = float(obj)
        return value if math.isfinite(value) else None
    if hasattr(obj, "tolist"):  # NumPy arrays and scalars
        return json_safe(obj.tolist())
    if hasattr(obj, "to_dict"):
        return json_safe(obj.to_dict())
    return str(obj)
