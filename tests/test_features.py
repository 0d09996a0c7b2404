"""Path features against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from reachlab.features import (
    area_between_paths,
    cartesian_error,
    curvature_error,
    movement_vector_deg,
    path_features,
    sipc,
)


def test_minimum_jerk_profile_has_its_textbook_ratios() -> None:
    t = np.linspace(0, 1, 2001)
    s = 10 * t**3 - 15 * t**4 + 6 * t**5
    path = np.column_stack([0.1 + 0.3 * s, -0.2 + 0.4 * s])
    f = path_features(t, path, 0.8)
    assert f.vpeak_vmean == pytest.approx(1.875, rel=1e-4)
    assert f.tpv == pytest.approx(0.5, abs=1e-3)
    assert f.cd == pytest.approx(0.5, rel=1e-9)
    assert f.mv_deg == pytest.approx(np.degrees(np.arctan2(0.4, 0.3)))
    assert f.rp == pytest.approx(0.2 / 0.8)


def test_sipc_sign_and_size_for_a_circular_arc() -> None:
    phi = np.linspace(0, np.pi, 501)
    arc_up = np.column_stack([np.cos(np.pi - phi), np.sin(phi)])  # from (-1,0) over the top
    assert sipc(arc_up) == pytest.approx(0.5, rel=1e-6)  # height 1 over chord 2, concave
    assert sipc(arc_up * [1, -1]) == pytest.approx(-0.5, rel=1e-6)
    assert sipc(arc_up[::-1]) == pytest.approx(0.5, rel=1e-6)  # backwards: same shape
    assert movement_vector_deg(arc_up) == pytest.approx(0.0, abs=1e-9)


def test_area_between_crossing_paths_adds_both_lobes() -> None:
    x = np.linspace(0, 2 * np.pi, 4001)
    a = np.column_stack([x, np.sin(x)])
    b = np.column_stack([x, np.zeros_like(x)])
    assert area_between_paths(a, b) == pytest.approx(4.0, rel=1e-5)  # ∫|sin| = 4


def test_errors_between_a_path_and_a_shifted_copy() -> None:
    x = np.linspace(0, 1, 200)
    meas = np.column_stack([x, 0.1 * np.sin(np.pi * x)])
    sim = meas + np.array([0.0, 0.02])
    assert cartesian_error(sim, meas) == pytest.approx(0.02, rel=0.05)
    assert curvature_error(sim, meas) == pytest.approx(0.0, abs=1e-12)  # same shape


def test_distance_and_direction_to_a_polyline_match_the_geometry() -> None:
    """Against hand-computed distances to an L-shaped polyline (both sides, beyond its end,
    before its start and on it), and the unit directions the fast IOC linearises along."""
    from reachlab.features import point_to_polyline_distance
    from reachlab.ioc.fast import _nearest_direction

    line = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    pts = np.array([[0.5, 0.2], [1.3, 0.5], [2.0, 2.0], [-1.0, 0.0], [0.5, 0.0], [0.8, 0.5]])
    expected = np.array([0.2, 0.3, np.sqrt(2.0), 1.0, 0.0, 0.2])
    assert np.allclose(point_to_polyline_distance(pts, line), expected, atol=1e-15)
    u, d = _nearest_direction(pts, line)
    assert np.allclose(d, expected, atol=1e-15)
    root = np.sqrt(0.5)
    # on the first segment: its normal (0, 1); the last point is nearest to the second segment
    assert np.allclose(u, [[0, 1], [1, 0], [root, root], [-1, 0], [0, 1], [-1, 0]], atol=1e-12)
