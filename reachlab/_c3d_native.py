"""The one place ezc3d parses a C3D file: light to import (numpy and ezc3d only), because it is
what a reader process of ``backend.sandbox`` loads."""

from __future__ import annotations

from typing import Any

import numpy as np


def load(path: str) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Points, residuals and the POINT parameters.  Through ezc3d's SWIG layer when it is
    there, which skips converting the analog channels (most of a C3D's samples) to numpy."""
    import ezc3d

    swig = getattr(ezc3d, "ezc3d", None)
    if swig is not None and hasattr(swig, "c3d") and hasattr(swig, "Options"):
        c = swig.c3d(path, swig.Options(False, False))
        params = ezc3d.c3d.Parameters(c.parameters())["POINT"]
        return c.get_points(), c.get_point_residuals(), params
    c = ezc3d.c3d(path)
    return c["data"]["points"], c["data"]["meta_points"]["residuals"], c["parameters"]["POINT"]
