"""Where does the fit's bias come from, and who can see it?  Recordings simulated by reachlab's
own recording model (``reachlab.ioc.uncertainty.bias.simulated_conditions``), fitted three ways.

For one set of the second generator (default: angle jerk + energy 50/50): the default fit, then
``--n`` simulations each of
- ``refit_at_fit``: recorded at the fit, refitted *from the fit* as a bootstrap refit is (warm,
  the refits' iteration cap): can a refit see a bias?
- ``scratch_at_fit``: recorded at the fit, fitted from scratch (the bias check's arm);
- ``scratch_at_truth``: recorded at the generating mix, fitted from scratch: does reachlab's
  recording model reproduce the bias the second generator's recordings give?
Per arm the mean contributions and their shift from the mix recorded.  Prints JSON.

Usage: nice .venv/bin/python bench/studies/bias_mechanism.py SET_DIR [--n 3]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from bench.calibration import load_set  # noqa: E402
from reachlab.costs import COST_NAMES, weights_vector  # noqa: E402
from reachlab.ioc import run_ioc  # noqa: E402
from reachlab.ioc.inner import InnerConfig, InnerEvaluator  # noqa: E402
from reachlab.ioc.metrics import Phi1  # noqa: E402
from reachlab.ioc.result import IocResult  # noqa: E402
from reachlab.ioc.uncertainty.bias import bias_fit, simulated_conditions  # noqa: E402
from reachlab.ioc.uncertainty.bootstrap import (  # noqa: E402
    REFIT_MAX_ITERATIONS,
    _refit,
    bootstrap_setup,
)


def at_weights(subject, conds, weights: np.ndarray) -> IocResult:
    """The generating mix as a result: its measured predictions (planned rest and duration)."""
    ev = InnerEvaluator(subject, conds, [Phi1(c.paths) for c in conds], InnerConfig())
    records = ev.solve_all(weights)
    return IocResult(
        cost_names=COST_NAMES, weights=weights, phi=float(np.mean([r.phi for r in records])),
        status="converged", method="truth", metric="phi1", n_solves=0, wall_time_s=0.0,
        outer_iterations=0, contributions={r.name: r.contributions for r in records},
        fitted={r.name: r.fitted for r in records}, searched=COST_NAMES,
    )  # fmt: skip


def named(c) -> dict[str, float]:
    return {n: round(100 * float(v), 2) for n, v in zip(COST_NAMES, c, strict=True) if v > 5e-4}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("set_dir", type=Path)
    ap.add_argument("--n", type=int, default=3)
    args = ap.parse_args()
    truth, subject, conds = load_set(args.set_dir)
    t0 = time.perf_counter()
    fit = run_ioc(subject, conds, processes=2)
    out = {
        "benchmark": "bias_mechanism", "set": args.set_dir.name, "fit_s": time.perf_counter() - t0,
        "truth": named([truth["mean_contributions"].get(n, 0.0) for n in COST_NAMES]),
        "fit": named(fit.mean_contributions()), "arms": {},
    }  # fmt: skip
    true_result = at_weights(subject, conds, weights_vector(weights=truth["mix"]))
    setup = bootstrap_setup(subject, conds, fit)
    for arm, origin in (("refit_at_fit", fit), ("scratch_at_fit", fit),
                        ("scratch_at_truth", true_result)):  # fmt: skip
        ends, t1 = [], time.perf_counter()
        for k in range(args.n):
            if arm == "refit_at_fit":
                sims = simulated_conditions(subject, conds, fit, k)
                row = _refit(f"mechanism-{k}", setup, sims, REFIT_MAX_ITERATIONS, 0.5)
            else:
                row = bias_fit(subject, conds, origin, k, processes=2)
            ends.append(np.asarray(row["mean_contributions"], dtype=float))
        mean = np.mean(ends, axis=0)
        out["arms"][arm] = {
            "recorded_at": named(origin.mean_contributions()),
            "ends": [named(e) for e in ends],
            "mean": named(mean),
            "shift_pp": {
                n: round(100 * float(d), 2)
                for n, d in zip(COST_NAMES, mean - origin.mean_contributions(), strict=True)
                if abs(d) > 5e-4
            },
            "wall_s": time.perf_counter() - t1,
        }
        print(json.dumps({arm: out["arms"][arm]["shift_pp"]}), file=sys.stderr, flush=True)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
