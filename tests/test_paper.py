"""``reachlab paper``'s parts: the population data file, the seeded draw, the geodesic's
minimum-jerk time course, Fig. 9's statistics and the command line (issue 22)."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from reachlab import arm
from reachlab.features import path_features, sipc
from reachlab.paper import figures, population
from reachlab.paper import simulate as paper_simulate

PAPER = Path(__file__).resolve().parents[1] / ".." / "shared" / "seeds" / "paper_berret2011.md"
SOURCED = ("value", "mean", "values", "nominal_deg")


def _walk(node, trail=()):
    if isinstance(node, dict):
        yield trail, node
        for key, child in node.items():
            yield from _walk(child, (*trail, key))


def test_every_value_of_the_data_file_says_where_it_comes_from_or_what_is_assumed() -> None:
    spec = population.population_spec()
    checked = 0
    for trail, node in _walk(spec):
        if any(k in node for k in SOURCED):
            checked += 1
            assert "where" in node or "assumed" in node, trail
            if "assumed" in node:  # an assumption says why, not just what
                assert len(node["assumed"]) > 40, trail
    assert checked >= 15


def test_the_data_file_agrees_with_the_paper_text_and_the_arm_model() -> None:
    spec = population.population_spec()
    for name, posture in arm.POSTURES.items():
        assert spec["postures"]["nominal_deg"][name] == [posture.theta1_deg, posture.theta2_deg]
        assert spec["durations_s"]["mean"][name] == posture.duration
    if not PAPER.exists():
        pytest.skip(f"the paper's text is not at {PAPER}")
    text = PAPER.read_text(encoding="utf-8")
    assert "mass 69.9 ± 8.4 kg; height 1.76 ± 0.06 m" in text
    row = re.search(r"^Movement duration \(s\)\t(.*)$", text, re.M).group(1)
    pairs = re.findall(r"([\d.]+) ± ([\d.]+)", row)
    for posture, (mean, sd) in zip(population.POSTURES, pairs, strict=True):
        assert spec["durations_s"]["mean"][posture] == float(mean)
        assert spec["durations_s"]["sd"][posture] == float(sd)
    mv = spec["experimental_means"]["mv_deg"]["values"]
    assert "-35 and 50 degrees" in text and "about 25, 15, -14 degrees" in text
    assert (mv["P1"], mv["P4"], mv["P2"], mv["P3"], mv["P5"]) == (-35, 50, 25, 15, -14)


def test_the_population_is_seeded_and_drawn_from_the_reported_statistics() -> None:
    a, b, c = (
        population.draw_population(seed=3),
        population.draw_population(seed=3),
        population.draw_population(seed=4),
    )
    assert len(a) == 20  # the paper's twenty participants
    assert [p.to_dict() for p in a] == [p.to_dict() for p in b]
    assert [p.subject.mass for p in a] != [p.subject.mass for p in c]
    big = population.draw_population(1000, seed=1)
    mass = np.array([p.subject.mass for p in big])
    height = np.array([p.subject.height for p in big])
    se = 3 / math.sqrt(len(big))
    assert abs(mass.mean() - 69.9) < 8.4 * se and abs(mass.std() / 8.4 - 1) < 0.1
    assert abs(height.mean() - 1.76) < 0.06 * se and abs(height.std() / 0.06 - 1) < 0.1
    assert mass.min() >= 69.9 - 2.5 * 8.4 - 1e-9 and mass.max() <= 69.9 + 2.5 * 8.4 + 1e-9
    t3 = np.array([p.duration["P3"] for p in big])
    assert abs(t3.mean() - 0.78) < 0.08 * se and abs(t3.std() / 0.08 - 1) < 0.1
    offsets = np.degrees([p.theta0["P2"] - arm.POSTURES["P2"].theta for p in big])
    assert np.abs(offsets.mean(axis=0)).max() < 3.0 * se
    assert np.abs(offsets.std(axis=0) / 3.0 - 1).max() < 0.1
    # the arm follows each participant's anthropometry (Winter's table)
    assert big[0].subject.l1 == pytest.approx(0.186 * big[0].subject.height)


def _arc(timing: np.ndarray) -> SimpleNamespace:
    """A quarter-circle fingertip path (0.3 m radius) travelled with a given time course."""
    T = 0.7
    phi = 0.5 * math.pi * timing
    hand = np.column_stack([0.3 * np.sin(phi), 0.3 * (1 - np.cos(phi))])
    theta = np.column_stack([phi, 0.5 * phi**2])
    return SimpleNamespace(t=np.linspace(0, T, len(timing)), hand=hand, theta=theta)


def test_geodesic_minimum_jerk_keeps_the_path_and_gives_the_minimum_jerk_profile() -> None:
    s = np.linspace(0, 1, 400)
    sol = _arc(s**2)  # another time course: accelerating to the end
    subject = arm.Subject.from_anthropometry()
    before = path_features(sol.t, sol.hand, subject.L)
    assert abs(before.tpv - 0.5) > 0.05  # the negative control: not minimum-jerk timed
    out = paper_simulate.geodesic_minimum_jerk(sol, subject)
    f = out["features"]
    assert f.tpv == pytest.approx(0.5, abs=0.005)
    assert f.vpeak_vmean == pytest.approx(1.875, abs=1e-3)  # 15/8, the analytic value
    radius = np.hypot(out["hand"][:, 0], out["hand"][:, 1] - 0.3)
    np.testing.assert_allclose(radius, 0.3, atol=1e-5)  # still on the circle
    np.testing.assert_allclose(out["hand"][[0, -1]], sol.hand[[0, -1]], atol=1e-12)
    # the speed integrates to the path's length (a quarter circle)
    length = float(np.sum(0.5 * (out["speed"][1:] + out["speed"][:-1]) * np.diff(out["t"])))
    assert length == pytest.approx(0.5 * math.pi * 0.3, rel=1e-3)


def test_the_ocp_geodesic_is_retimed_to_text_s1s_profile_on_the_same_path() -> None:
    from reachlab.ocp import simulate

    sol = simulate("geodesic", "P2")
    subject = arm.Subject.from_anthropometry()
    assert abs(sol.features.tpv - 0.5) > 0.1  # the OCP's own timing is not minimum jerk
    out = paper_simulate.geodesic_minimum_jerk(sol, subject)
    assert out["features"].tpv == pytest.approx(0.5, abs=0.005)
    assert out["features"].vpeak_vmean == pytest.approx(1.875, abs=1e-3)
    assert out["features"].sipc == pytest.approx(sol.features.sipc, abs=1e-3)
    assert out["features"].mv_deg == pytest.approx(sol.features.mv_deg, abs=1e-6)


def test_lobes_say_which_side_of_the_chord_sipc_takes() -> None:
    x = np.linspace(0, 0.3, 300)
    for big, sign in ((0.012, 1), (0.008, -1)):  # an S: a lobe above, then one below
        y = np.where(x < 0.15, big, 0.01) * np.sin(2 * math.pi * x / 0.3)
        concave, convex = paper_simulate.lobes(np.column_stack([x, y]))
        assert concave == pytest.approx(big / 0.3, rel=1e-3)
        assert convex == pytest.approx(0.01 / 0.3, rel=1e-3)
        assert np.sign(sipc(np.column_stack([x, y]))) == sign


def test_mv_statistics_are_the_papers_d_and_r_with_intervals() -> None:
    measured = [-35.0, 25.0, 15.0, 50.0, -14.0]
    rng = np.random.default_rng(0)
    offsets = np.array([1.0, -2.0, 3.0, 0.0, 2.0])
    values = np.array(measured) + offsets + rng.normal(0, 1.0, (20, 5))
    st = figures.mv_statistics(values, measured)
    means = values.mean(axis=0)
    assert st["d"] == pytest.approx(float(((means - measured) ** 2).sum()))
    assert st["rms_error_deg"] == pytest.approx(math.sqrt(st["d"] / 5))
    assert st["r"] == pytest.approx(float(np.corrcoef(means, measured)[0, 1]))
    assert st["d_95"][0] < st["d"] < st["d_95"][1]
    # the true offsets' RMS (1.9°) is inside the interval; the noise is 1° per participant
    assert st["rms_error_95"][0] < math.sqrt((offsets**2).mean()) < st["rms_error_95"][1]
    exact = figures.mv_statistics(np.tile(measured, (20, 1)), measured)
    assert exact["d"] == 0.0 and exact["d_95"] == [0.0, 0.0] and exact["r"] == pytest.approx(1.0)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "reachlab", "paper", *args],
        capture_output=True, text=True, timeout=300, cwd=Path(__file__).resolve().parents[1],
    )  # fmt: skip


@pytest.mark.slow
def test_cli_paper_json_gives_the_claims_table() -> None:
    out = _cli("--subjects", "2", "--seed", "1", "--models", "hand_jerk,geodesic", "--json")
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert doc["n_participants"] == 2 and doc["seed"] == 1
    assert [p["index"] for p in doc["population"]] == [0, 1]
    assert set(doc["figure9"]["models"]) == {"hand_jerk", "geodesic", "geodesic_mj"}
    assert doc["claims"], "no claim checked"
    for claim in doc["claims"]:
        assert set(claim) == {"claim", "where", "paper", "reachlab", "agrees", "cause"}
        assert isinstance(claim["agrees"], bool)
        assert (claim["cause"] is None) == claim["agrees"]  # every "no" has its cause
    by_name = {c["claim"]: c for c in doc["claims"]}
    assert by_name["geodesic (Text S1 §2.2.2): minimum-jerk velocity profile along the path"][
        "agrees"
    ]


@pytest.mark.slow
def test_cli_paper_prints_the_claims_for_a_reader() -> None:
    out = _cli("--subjects", "1", "--models", "hand_jerk")
    assert out.returncode == 0, out.stderr
    assert "Figure 9B" in out.stdout and "\nClaims\n" in out.stdout
    assert "[NO ] hand jerk: Vpeak/Vmean = 1.875" in out.stdout  # with its cause below
    assert "cause: (Σ)'s equilibrium start and end" in out.stdout
    assert "Not checkable on a simulated population" in out.stdout
    assert "hand_jerk from P5" in out.stderr  # progress goes to stderr


@pytest.mark.slow
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--subjects", "0"), "1-1000 participants"),
        (("--models", "nonsense"), "unknown model"),
        (("--subjects", "two"), "invalid int value"),
        (("--seed", "-1"), "seed must be a whole number >= 0"),
        (("--nodes", "2"), "nodes must be between 4 and 400"),
    ],
)
def test_cli_paper_refuses_bad_input_with_one_line(args, message) -> None:
    out = _cli(*args)
    assert out.returncode == 2
    assert message in out.stderr and "Traceback" not in out.stderr
    assert out.stdout == ""


def test_speed_features_between_the_5_percent_thresholds_as_the_paper_measured() -> None:
    """The paper treated its simulations with its motion analysis (onset and offset at 5 % of
    peak speed): on a minimum-jerk movement that gives Vpeak/Vmean 1.66, not 1.875."""
    n, T, D = 4001, 0.7, 0.3
    tau = np.linspace(0, 1, n)
    hand = np.column_stack([D * (10 * tau**3 - 15 * tau**4 + 6 * tau**5), np.zeros(n)])
    speed = D * 30 * tau**2 * (1 - tau) ** 2 / T
    t = tau * T
    f = path_features(t, hand, 0.77, speed=speed)
    row = paper_simulate._row(f.to_dict(), t, hand, speed, 0.77)
    assert row["vpeak_vmean"] == pytest.approx(1.875, abs=1e-3)
    # independent: the threshold crossing τ0 solves 30 τ²(1-τ)² = 0.05 · 30/16
    tau0 = (1 - math.sqrt(1 - 4 * math.sqrt(0.05 / 16))) / 2
    s0 = 10 * tau0**3 - 15 * tau0**4 + 6 * tau0**5
    expected = (30 / 16) / ((1 - 2 * s0) / (1 - 2 * tau0))
    assert expected == pytest.approx(1.66, abs=0.005)
    assert row["vpeak_vmean_5pct"] == pytest.approx(expected, abs=2e-3)
    assert row["tpv_5pct"] == pytest.approx(0.5, abs=1e-3)


def test_without_posture_spread_the_participants_start_from_the_nominal_postures() -> None:
    for person in population.draw_population(3, seed=2, posture_sd_deg=0.0):
        for name, posture in arm.POSTURES.items():
            np.testing.assert_allclose(person.theta0[name], posture.theta, atol=1e-12)


@pytest.mark.slow
def test_the_sensitivity_bench_moves_each_value_the_issue_names() -> None:
    """bench/paper_sensitivity.py (docs/paper_population.md's table): mass, height, duration,
    start posture, weight ratio and energy smoothing, each moved alone; its nominal row is the
    library's nominal hybrid, and the P3 sign flips within one sd of a participant value."""
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run(
        [sys.executable, "bench/paper_sensitivity.py", "--no-multistart"],
        capture_output=True, text=True, timeout=600, cwd=root,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    cases = " ".join(r["case"] for r in doc["rows"])
    for word in ("mass", "height", "duration", "shoulder start", "elbow start", "α3", "exact"):
        assert word in cases
    assert all(r[p]["converged"] for r in doc["rows"] for p in ("P2", "P3"))
    from reachlab.ocp import simulate

    nominal = doc["rows"][0]
    assert nominal["case"] == "nominal"
    assert nominal["P3"]["sipc"] == pytest.approx(simulate("hybrid", "P3").features.sipc, abs=1e-6)
    flips = [
        r["case"]
        for r in doc["rows"]
        if r["case"].startswith(("mass", "duration"))
        and r["P3"]["sipc"] * nominal["P3"]["sipc"] < 0
    ]
    assert flips, "the P3 sign did not move within one sd of mass or duration"


def test_sipc_distance_between_two_models_population_means() -> None:
    rng = np.random.default_rng(1)
    base = np.array([0.1, 0.02, -0.03, -0.1, 0.14])
    shift = np.array([0.0, 0.0, 0.0, 0.0, 0.12])  # all of it at P5
    rows_a = {p: [{"sipc": base[k] + rng.normal(0, 0.01)} for _ in range(20)]
              for k, p in enumerate(population.POSTURES)}  # fmt: skip
    rows_b = {p: [{"sipc": r["sipc"] - shift[k]} for r in rows_a[p]]
              for k, p in enumerate(population.POSTURES)}  # fmt: skip
    dist, interval, share = figures.sipc_distance(rows_a, rows_b)
    assert dist == pytest.approx(0.12)  # paired: the noise cancels
    assert interval[0] == pytest.approx(0.12) and interval[1] == pytest.approx(0.12)
    assert share.endswith("P5 100 %")
