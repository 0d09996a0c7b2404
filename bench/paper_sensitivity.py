"""Sensitivity of the hybrid model's P2/P3 curvature (sIPC) and direction (MV); prints JSON.

One value at a time moved from the nominal participant (70 kg, 1.76 m, the nominal start
posture, Table 2's mean duration, α3 = 0.1, the paper's tanh(10z)z smoothing): body mass and
height by ± one sd of the paper's participants (8.4 kg, 0.06 m), the duration by ± Table 2's sd
(0.08 s), each start angle by ± 3° (the posture spread assumed in
reachlab/data/paper_population.json), the angle-acceleration weight α3 to 0.05 and 0.2
(energy : acceleration 20 : 1 and 5 : 1) and the exact |·| instead of the smoothing. Each row
also gives the path's two lobes (largest deviation above and below the chord, over its length:
sIPC is the larger one, signed).  Then, on the seeded population of ``reachlab paper``, whether
four extra starts (``multistart=4``) change any participant's P2/P3 optimum (a local optimum
would be a cause of the sign, not the cost).  ``--markdown`` prints the tables of
docs/paper_population.md instead.  Run:
``nice .venv/bin/python bench/paper_sensitivity.py [--markdown] [--no-multistart]``.
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from reachlab import arm
from reachlab.costs import COST_NAMES, MODELS
from reachlab.ocp import get_solver
from reachlab.paper.population import draw_population
from reachlab.paper.simulate import lobes

POSTURES = ("P2", "P3")


def hybrid(alpha3: float = 0.1) -> np.ndarray:
    w = np.zeros(len(COST_NAMES))
    w[COST_NAMES.index("angle_acceleration")] = alpha3
    w[COST_NAMES.index("energy")] = 1.0
    return w


def cases() -> list[tuple[str, dict]]:
    out: list[tuple[str, dict]] = [("nominal", {})]
    for sign, word in ((-1, "−"), (1, "+")):
        out += [
            (f"mass {word}8.4 kg", {"mass": 70.0 + sign * 8.4}),
            (f"height {word}0.06 m", {"height": 1.76 + sign * 0.06}),
            (f"duration {word}0.08 s", {"dT": sign * 0.08}),
            (f"shoulder start {word}3°", {"dth": (sign * 3.0, 0.0)}),
            (f"elbow start {word}3°", {"dth": (0.0, sign * 3.0)}),
        ]
    out += [
        ("α3 0.05 (energy : acc. 20 : 1)", {"alpha3": 0.05}),
        ("α3 0.2 (energy : acc. 5 : 1)", {"alpha3": 0.2}),
        ("exact |·| (no smoothing)", {"energy": "exact"}),
    ]
    return out


def population_multistart(n: int = 20, seed: int = 0) -> dict:
    """The hybrid from P2 and P3 of each participant, default start against multistart=4."""
    solver = get_solver("bar")
    changed, largest_cost_drop, count = [], 0.0, 0
    for p in POSTURES:
        for person in draw_population(n, seed):
            args = (MODELS["hybrid"], person.subject, person.theta0[p], person.duration[p])
            a, b = solver.solve(*args), solver.solve(*args, multistart=4)
            count += 1
            drop = (a.cost - b.cost) / a.cost
            largest_cost_drop = max(largest_cost_drop, drop)
            if abs(a.features.sipc - b.features.sipc) > 1e-3 or drop > 1e-4:
                changed.append(
                    {
                        "posture": p,
                        "participant": person.index,
                        "sipc": [a.features.sipc, b.features.sipc],
                        "cost_drop": drop,
                    }
                )
    return {"solves": count, "changed": changed, "largest_relative_cost_drop": largest_cost_drop}


def population_spread_and_seeds() -> list[dict]:
    """The hybrid's P2/P3 over the 20-participant population with the assumed start-posture
    spread at 0, 3 (the data file's) and 6°, and with other seeds: whether the population's
    findings hang on the assumption or on the draw."""
    solver = get_solver("bar")
    out = []
    for sd, seed in ((0.0, 0), (3.0, 0), (6.0, 0), (3.0, 1), (3.0, 2)):
        people = draw_population(20, seed, posture_sd_deg=sd)
        row: dict = {"posture_sd_deg": sd, "seed": seed}
        for p in POSTURES:
            sols = [
                solver.solve(MODELS["hybrid"], q.subject, q.theta0[p], q.duration[p])
                for q in people
            ]
            sipc = np.array([x.features.sipc for x in sols])
            row[p] = {
                "converged": sum(x.converged for x in sols),
                "sipc_mean": float(sipc.mean()),
                "sipc_sd": float(sipc.std(ddof=1)),
                "concave": int((sipc > 0).sum()),
                "mv_mean": float(np.mean([x.features.mv_deg for x in sols])),
            }
        out.append(row)
    return out


def geometry_at_p2() -> list[dict]:
    """The angle-jerk model's MV from P2 (it depends only on the start posture and L) as the
    start elbow angle is flexed further: which start posture the experimental 25° needs."""
    solver = get_solver("bar")
    subject = arm.Subject.from_anthropometry()
    post = arm.POSTURES["P2"]
    out = []
    for d_elbow in (0.0, 5.0, 10.0, 15.0, 20.0):
        theta0 = post.theta + np.radians([0.0, d_elbow])
        sol = solver.solve(MODELS["angle_jerk"], subject, theta0, post.duration)
        out.append({"elbow_offset_deg": d_elbow, "mv_deg": sol.features.mv_deg})
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--no-multistart", action="store_true", help="skip the population checks")
    args = ap.parse_args()
    t0 = time.perf_counter()
    rows = []
    for label, c in cases():
        subject = arm.Subject.from_anthropometry(c.get("mass", 70.0), c.get("height", 1.76))
        solver = get_solver("bar", None, c.get("energy", "smooth"))
        row: dict = {"case": label}
        for p in POSTURES:
            post = arm.POSTURES[p]
            theta0 = post.theta + np.radians(c.get("dth", (0.0, 0.0)))
            sol = solver.solve(hybrid(c.get("alpha3", 0.1)), subject, theta0,
                               post.duration + c.get("dT", 0.0))  # fmt: skip
            concave, convex = lobes(sol.hand)
            row[p] = {"converged": bool(sol.converged), "sipc": sol.features.sipc,
                      "mv_deg": sol.features.mv_deg, "rp": sol.features.rp,
                      "concave_lobe": concave, "convex_lobe": convex}  # fmt: skip
        rows.append(row)
    geometry = geometry_at_p2()
    multistart = None if args.no_multistart else population_multistart()
    spread = None if args.no_multistart else population_spread_and_seeds()
    result = {
        "what": "hybrid 0.1 C3 + C7, one value moved at a time from the nominal participant",
        "rows": rows,
        "multistart": multistart,
        "angle_jerk_mv_p2_by_elbow_offset": geometry,
        "population_by_posture_spread_and_seed": spread,
        "seconds": time.perf_counter() - t0,
        "load_average_1min": os.getloadavg()[0],
    }
    if not args.markdown:
        print(json.dumps(result, indent=1))
        return
    print("| moved | sIPC P2 | lobes P2 (+/−) | sIPC P3 | lobes P3 (+/−) | MV P2 (°) | MV P3 (°) |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        cells = [
            x
            for p in POSTURES
            for x in (
                f"{r[p]['sipc']:+.3f}",
                f"{r[p]['concave_lobe']:.3f} / {r[p]['convex_lobe']:.3f}",
            )
        ] + [f"{r[p]['mv_deg']:+.1f}" for p in POSTURES]
        flag = "" if all(r[p]["converged"] for p in POSTURES) else " (not converged)"
        case = r["case"].replace("|", "\\|")  # a pipe in a label would end the cell
        print(f"| {case}{flag} | " + " | ".join(cells) + " |")
    print(
        "\nangle jerk, MV from P2 by start elbow offset: "
        + ", ".join(f"{g['elbow_offset_deg']:+.0f}° → {g['mv_deg']:.1f}°" for g in geometry)
    )
    if spread is not None:
        print(
            "\n| posture sd (°), seed | sIPC P2 | concave P2 | sIPC P3 | concave P3 | MV P2 (°) |"
        )
        print("|---|---|---|---|---|---|")
        for r in spread:
            cells = [
                f"{r[p]['sipc_mean']:+.3f} ± {r[p]['sipc_sd']:.3f} | {r[p]['concave']}/20"
                for p in POSTURES
            ]
            print(
                f"| {r['posture_sd_deg']:.0f}, {r['seed']} | "
                + " | ".join(cells)
                + f" | {r['P2']['mv_mean']:+.1f} |"
            )
    if multistart is not None:
        print(
            f"\nmultistart=4 on the population's P2/P3: {len(multistart['changed'])} of "
            f"{multistart['solves']} optima changed, largest relative cost drop "
            f"{multistart['largest_relative_cost_drop']:.1e}; {result['seconds']:.0f} s"
        )


if __name__ == "__main__":
    main()
