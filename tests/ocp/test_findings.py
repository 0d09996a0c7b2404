"""The paper's qualitative findings (Berret et al. 2011, Results; science.md §8)."""

from __future__ import annotations

import numpy as np
import pytest

from reachlab import arm
from reachlab.ocp import simulate
from reachlab.paper.population import draw_population
from reachlab.paper.simulate import simulate_population

from ._cache import cached_simulate

SUBJECT = arm.Subject.from_anthropometry(70.0, 1.76)
DIRECTIONS = {"P1": -1, "P2": 1, "P3": 1, "P4": 1, "P5": -1}  # down, up, up, up, down


@pytest.mark.parametrize("model", ["angle_jerk", "angle_acceleration", "hybrid"])
def test_movement_directions_are_down_up_up_up_down(model) -> None:
    for posture, sign in DIRECTIONS.items():
        sol = cached_simulate(model, posture)
        assert sol.converged
        assert np.sign(sol.features.mv_deg) == sign, (posture, sol.features.mv_deg)
        assert abs(sol.features.mv_deg) > 5


def test_hand_jerk_moves_horizontally_where_the_horizontal_meets_the_bar() -> None:
    for posture in arm.POSTURES:
        sol = cached_simulate("hand_jerk", posture)
        y0 = sol.hand[0, 1]
        if abs(y0) < SUBJECT.bar_reach:
            assert abs(sol.features.mv_deg) < 1.0, posture
            assert sol.hand[-1, 1] == pytest.approx(y0, abs=5e-3)
        else:  # the nearest reachable point: the end of the bar's reachable part
            assert abs(sol.hand[-1, 1]) > 0.95 * SUBJECT.bar_reach, posture


# --- Fig. 9C and 9B on the paper's population (issue 22) ----------------------------------
# Twenty participants drawn (seed 0, the command's default) from what the paper reports about
# its own (reachlab/data/paper_population.json); docs/paper_population.md states the findings.


@pytest.fixture(scope="module")
def population() -> tuple[list, dict]:
    people = draw_population(seed=0)
    sim = simulate_population(
        people, models=["angle_acceleration", "energy", "hybrid"], postures=["P2", "P3"]
    )
    assert not sim["not_converged"], sim["not_converged"]
    return people, sim["features"]


def _values(features: dict, model: str, posture: str, name: str) -> np.ndarray:
    return np.array([row[name] for row in features[model][posture]])


@pytest.mark.slow
@pytest.mark.parametrize("posture", ["P2", "P3"])
def test_from_p2_p3_the_hybrid_lies_between_its_two_extremes_for_every_participant(
    population, posture
) -> None:
    """The paper: angle acceleration predicts convex paths, energy very concave ones
    (overestimating the concavity), and the hybrid relies on the two extremes."""
    _, features = population
    acc = _values(features, "angle_acceleration", posture, "sipc")
    energy = _values(features, "energy", posture, "sipc")
    hybrid = _values(features, "hybrid", posture, "sipc")
    assert (acc < 0).all()
    assert (energy > 0.1).all()
    assert (acc < hybrid).all() and (hybrid < energy).all()


@pytest.mark.slow
def test_the_hybrids_concave_paths_from_p2_p3_do_not_come_out_documented_deviation(
    population,
) -> None:
    """The paper: the hybrid predicts concave paths from P2 and P3 (Fig. 9C). On the
    population it does not: at P3 the mean is convex and most participants' paths are; at P2
    the participants split (README, docs/paper_population.md)."""
    _, features = population
    p2 = _values(features, "hybrid", "P2", "sipc")
    p3 = _values(features, "hybrid", "P3", "sipc")
    assert p3.mean() < 0 and (p3 < 0).mean() >= 0.75
    assert 0.2 <= (p2 > 0).mean() <= 0.8  # neither sign holds for four participants in five
    assert abs(p2.mean()) < 0.03  # near zero, not the energy-like concavity (> 0.1)


@pytest.mark.slow
@pytest.mark.parametrize("posture", ["P2", "P3"])
def test_the_cause_the_hybrids_path_is_s_shaped_and_its_sign_follows_the_duration(
    population, posture
) -> None:
    """Why the sign is a knife edge: most of the hybrid's paths have a convex lobe (the
    smoothness term's) and a concave one (the energy's), and sIPC is the larger, signed;
    longer movements grow the concave one. The angle-acceleration path, for contrast, has one
    lobe."""
    people, features = population
    concave = _values(features, "hybrid", posture, "concave_lobe")
    convex = _values(features, "hybrid", posture, "convex_lobe")
    sipc = _values(features, "hybrid", posture, "sipc")
    assert (np.minimum(concave, convex) > 0.005).mean() >= 0.75  # S-shaped
    np.testing.assert_array_equal(np.sign(sipc), np.sign(concave - convex))
    acc_concave = _values(features, "angle_acceleration", posture, "concave_lobe")
    assert (acc_concave < 0.005).all()
    duration = np.array([p.duration[posture] for p in people])
    assert np.corrcoef(duration, sipc)[0, 1] > 0.5
    mass = np.array([p.subject.mass for p in people])  # not the body mass: weaker
    assert abs(np.corrcoef(mass, sipc)[0, 1]) < np.corrcoef(duration, sipc)[0, 1]


@pytest.mark.slow
def test_the_papers_4_degree_mv_error_cannot_come_from_the_nominal_postures(population) -> None:
    """The paper: the hybrid's MV error is 4° (RMS over P1-P5, Fig. 9B). The geometry-only
    angle-jerk model misses P2's experimental 25° by more than 10° from these start postures,
    and the hybrid's P2 direction follows its smoothness term's: that one posture alone puts
    the RMS over the five above 4° (documented deviation: the start postures)."""
    people, features = population
    aj = [
        simulate("angle_jerk", "P2", subject=p.subject, theta0=p.theta0["P2"],
                 duration=p.duration["P2"]).features.mv_deg
        for p in people
    ]  # fmt: skip
    hybrid = _values(features, "hybrid", "P2", "mv_deg")
    acc = _values(features, "angle_acceleration", "P2", "mv_deg")
    assert np.mean(aj) - 25.0 > 10.0
    assert abs(hybrid.mean() - acc.mean()) < 3.0
    assert (hybrid.mean() - 25.0) / np.sqrt(5) > 4.0


@pytest.mark.parametrize("model", ["energy", "hybrid"])
def test_absolute_work_models_converge_from_every_posture(model) -> None:
    for posture in arm.POSTURES:
        sol = cached_simulate(model, posture)
        assert sol.converged, (posture, sol.status)
        assert sol.hand[-1, 0] == pytest.approx(SUBJECT.bar_x, abs=1e-6)
        np.testing.assert_allclose(sol.dtheta[-1], 0.0, atol=1e-7)
