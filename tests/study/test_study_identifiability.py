"""The study's recovery outcomes with the identifiability profile: recovered / missed but not
identifiable / missed, and the coverage of the bootstrap intervals, on mixes whose answers are
known by construction (a fitted mix and a true one that differ by a chosen shift)."""

from __future__ import annotations

from reachlab.aggregate import TABLE2_FEATURES, aggregate
from reachlab.compare import PARAMETERS
from reachlab.costs import COST_NAMES
from reachlab.report import html_report

FIT = {n: 0.0 for n in COST_NAMES} | {"angle_acceleration": 0.4, "energy": 0.6}


def _subject(shift: float, ranges: dict[str, tuple[float, float]]) -> dict:
    """A subject whose true mix moves ``shift`` of energy's share to angle jerk; the profile
    ranges and the bootstrap intervals are ``ranges`` (``FIT``'s value ± 1 pp elsewhere)."""
    truth = FIT | {"energy": FIT["energy"] - shift, "angle_jerk": shift}
    span = {n: ranges.get(n, (max(0.0, FIT[n] - 0.01), FIT[n] + 0.01)) for n in COST_NAMES}
    return {
        "features": {"P1": {k: 1.0 for k in TABLE2_FEATURES}},
        "ioc": {
            "table3_error": 0.01,
            "phi": 0.002,
            "contributions": {"P1": FIT},
            "uncertainty": {
                "contributions": {
                    n: {"median": FIT[n], "low": lo, "high": hi} for n, (lo, hi) in span.items()
                }
            },
            "identifiability": {n: {"min": lo, "max": hi} for n, (lo, hi) in span.items()}
            | {"phi_threshold": 0.0025},
        },
        "compare": {
            "models": [],
            "delta_paths_mean_cm2": {},
            "parameters": {p: {} for p in PARAMETERS},
        },
        "generating": {"contributions": {"P1": truth}, "phi": 0.0022, "atypical": False},
    }


def test_misses_inside_the_identifiability_ranges_are_told_apart_from_real_misses() -> None:
    wide = {"energy": (0.44, 0.62), "angle_jerk": (0.0, 0.16)}
    rec = aggregate(
        {
            "recovered": _subject(0.02, wide),
            "not_identifiable": _subject(0.15, wide),
            "missed": _subject(0.15, {}),
        }
    )["recovery"]
    per = rec["per_subject"]
    assert per["recovered"]["outcome"] == "recovered"
    assert per["not_identifiable"]["outcome"] == "missed_not_identifiable"
    assert per["missed"]["outcome"] == "missed"
    assert rec["outcomes"] == {"recovered": 1, "missed_not_identifiable": 1, "missed": 1}
    # coverage counts only costs with a true share >= 5 %: angle jerk in the two 15 pp shifts
    assert rec["coverage"]["angle_jerk"]["subjects"] == 2
    assert rec["coverage"]["angle_jerk"]["covered"] == 1
    # energy: 0.58 and 0.45 inside the wide ranges, 0.45 outside the narrow ones
    assert (rec["coverage"]["energy"]["covered"], rec["coverage"]["energy"]["subjects"]) == (2, 3)
    html = html_report({**aggregate({"a": _subject(0.15, wide)}), "recovery": rec})
    assert "1 missed but not identifiable" in html


def test_the_truth_is_judged_by_its_own_threshold_where_each_mix_has_one() -> None:
    # Φ of the truth 2.2 mm: above the threshold at the optimum (2.0 mm) but under its own
    # (2.4 mm, its noise term larger away from the optimum); without its own threshold, a
    # per-mix floor cannot be judged from the optimum's and the answer is "not judged" (None)
    subject = _subject(0.15, {})
    ident = subject["ioc"]["identifiability"]
    ident |= {"phi_threshold": 0.0020, "noise_per_mix": True}

    def within() -> bool | None:
        return aggregate({"s": subject})["recovery"]["per_subject"]["s"]["true_within_phi_floor"]

    assert within() is None
    ident["generating_phi_threshold"] = 0.0024
    assert within() is True
    ident["generating_phi_threshold"] = 0.0021
    assert within() is False
    # a constant floor (no per-mix term): the optimum's threshold is everyone's
    del ident["generating_phi_threshold"], ident["noise_per_mix"]
    ident["phi_threshold"] = 0.0025
    assert within() is True
