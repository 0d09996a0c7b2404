"""IOC recovery of a mix without angle acceleration or energy from Y-up (OpenSim) TRC files.

One synthetic subject reaches from the five postures with hand jerk + torque change (the mix
issue 11 found recovered as 100 % hand jerk when a Y-up TRC was read Z-up); its trials are
written as OpenSim-convention TRC files (Y up, X forward), read back through the real reader
and analysis with the format's default axis, and fitted by the fast IOC over all eight costs.
Prints JSON: the true and recovered mean contributions, their largest gap, Φ1, and what the
analysis said about the axis.

    python bench/studies/yup_recovery.py [--trials 8] [--seed 3]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from reachlab.analysis import load_trial
from reachlab.arm import POSTURES, Subject
from reachlab.costs import COST_NAMES, weights_vector
from reachlab.errors import InputError
from reachlab.io import write_trc
from reachlab.ioc import conditions_from_trials, run_ioc
from reachlab.ocp import get_solver
from reachlab.synth import MARKERS, RATE_HZ, markers_from_angles, trial_angles

MIX = {"hand_jerk": 0.02, "torque_change": 1.0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=8)
    parser.add_argument("--seed", type=int, default=3)
    args = parser.parse_args()
    subject = Subject.from_anthropometry(70.0, 1.76)
    weights = weights_vector(weights=MIX)
    solver = get_solver("bar")
    rng = np.random.default_rng(args.seed)
    truth = []
    with tempfile.TemporaryDirectory() as tmp:
        files: dict[str, list[Path]] = {}
        for name, posture in POSTURES.items():
            nominal = solver.solve(weights, subject, posture.theta, posture.duration)
            assert nominal.converged, (name, nominal.status)
            truth.append(nominal.contributions)
            for k in range(args.trials):
                _, theta = trial_angles(nominal, subject, rng, endpoint_sd=0.01)
                positions = markers_from_angles(subject, theta, rng, up="y")
                path = Path(tmp) / f"{name}_{k:02d}.trc"
                write_trc(path, list(MARKERS), positions / 1e3, RATE_HZ)
                files.setdefault(name, []).append(path)
        labels = [c for c, ps in files.items() for _ in ps]
        trials = [load_trial(p, subject=subject) for ps in files.values() for p in ps]
        vertical = trials[0].vertical
        try:  # the same file read with the wrong axis is refused, not analysed
            load_trial(files["P1"][0], subject=subject, up="z")
            wrong_axis = "analysed"
        except InputError as exc:
            wrong_axis = f"refused: {exc}"
        conditions = conditions_from_trials(trials, labels)
        start = time.perf_counter()
        fit = run_ioc(subject, conditions, method="fast")
        wall = time.perf_counter() - start
    true_mean = np.mean(truth, axis=0)
    fitted = np.asarray(fit.mean_contributions())
    gap = np.abs(fitted - true_mean)
    print(
        json.dumps(
            {
                "mix": MIX,
                "trials_per_posture": args.trials,
                "vertical": vertical,
                "wrong_axis": wrong_axis,
                "status": fit.status,
                "true_contributions": dict(
                    zip(COST_NAMES, true_mean.round(4).tolist(), strict=True)
                ),
                "fitted_contributions": dict(
                    zip(COST_NAMES, fitted.round(4).tolist(), strict=True)
                ),
                "largest_gap_pp": round(100 * float(gap.max()), 2),
                "phi1_cm": round(100 * float(fit.phi), 3),
                "ioc_wall_s": round(wall, 1),
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
